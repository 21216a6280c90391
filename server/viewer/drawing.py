"""The scene nodes of one mission: built from snapshots, updated in place, clouds added once.

Node names (a flat catalogue, so tests and the console can name them):
/map/explored, /map/reward, /map/angle_marks, /map/quality (images on the ground, the marks
and the quality map RGBA overlays),
/goals/candidates (batched mesh), /robots/poses (batched mesh), /robots/labels/<name>,
/robots/paths (a ground overlay image), /captures (batched mesh, one instance per panorama),
/clouds/<robot>/<index> (per panorama, the voxels it saw first, placed at its capture point),
/clouds/solo (one panorama's whole cloud, on request).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from server.missions import images
from server.missions.snapshot import MissionSnapshot, RobotView
from server.storage.pointcloud import VoxelCloud
from server.viewer import layers
from server.viewer.clouds import CloudCache

LAYERS = (
    "explored", "reward", "angle_marks", "quality", "candidates", "robots", "paths", "captures"
)  # fmt: skip
GROUND_Z_M = {
    "explored": 0.0, "reward": 0.003, "angle_marks": 0.006, "quality": 0.006, "paths": 0.009
}  # fmt: skip
HIDDEN_AT_START = ("reward", "quality")
CAPTURE_MESH = layers.cylinder_mesh(0.09, 0.5)
CANDIDATE_MESH = layers.cylinder_mesh(0.07, 0.06, sides=8)
ROBOT_MESH = layers.arrow_mesh()


class MissionDrawing:
    """Draws one mission at a time into a viser scene; every method is thread-safe."""

    def __init__(
        self,
        scene,
        clouds: CloudCache,
        on_capture: Callable[[int], None] = lambda i: None,
        on_candidate: Callable[[dict], None] = lambda c: None,
        point_size_m: float | None = None,
    ):
        self.scene = scene
        self.clouds = clouds
        self.on_capture = on_capture
        self.on_candidate = on_candidate
        self.point_size_m = point_size_m or clouds.options.voxel_m
        self.visible = {name: name not in HIDDEN_AT_START for name in LAYERS}
        self.show_clouds = True
        self.cloud_hidden: set[int] = set()
        self.mission_id: int | None = None
        self.snapshot: MissionSnapshot | None = None
        self._nodes: dict[str, object] = {}
        self._clouds: dict[int, object] = {}
        self._robot_ids: dict[int, int] = {}
        self._voxels = VoxelCloud(clouds.options.voxel_m)
        self._filled = np.zeros(0, dtype=np.int64)
        """Sorted voxel keys the mission's cloud nodes already hold."""
        self._solo = None
        self._lock = threading.RLock()

    # -- nodes ----------------------------------------------------------------------------

    def node_names(self) -> list[str]:
        with self._lock:
            solo = ["/clouds/solo"] if self._solo is not None else []
            clouds = [self._cloud_name(p) for p in self._cloud_panos()]
            return sorted([*self._nodes, *clouds, *solo])

    def _cloud_panos(self):
        by_id = {p.id: p for p in (self.snapshot.panoramas if self.snapshot else ())}
        return [by_id[i] for i in self._clouds if i in by_id]

    def _cloud_name(self, panorama) -> str:
        robot = self.snapshot.robot_names.get(self._robot_index(panorama), "robot")
        return f"/clouds/{robot}/{panorama.index}"

    def _robot_index(self, panorama) -> int:
        return self._robot_ids.get(panorama.robot_id, 0)

    def _put(self, name: str, handle) -> None:
        self._nodes[name] = handle

    def _drop(self, name: str) -> None:
        handle = self._nodes.pop(name, None)
        if handle is not None:
            handle.remove()

    def clear(self) -> None:
        with self._lock:
            for name in list(self._nodes):
                self._drop(name)
            for handle in self._clouds.values():
                handle.remove()
            self._clouds.clear()
            self._filled = np.zeros(0, dtype=np.int64)
            if self._solo is not None:
                self._solo.remove()
                self._solo = None
            self.cloud_hidden.clear()
            self.mission_id, self.snapshot = None, None

    # -- drawing --------------------------------------------------------------------------

    def show(self, snapshot: MissionSnapshot) -> None:
        """Draw a snapshot; a new mission clears the old one, clouds stay until then."""
        with self._lock:
            if snapshot.id != self.mission_id:
                self.clear()
                self.mission_id = snapshot.id
            previous, self.snapshot = self.snapshot, snapshot
            self._robot_ids = snapshot.robot_index
            grew = previous is None or len(previous.panoramas) != len(snapshot.panoramas)
            if grew or "/map/explored" not in self._nodes:
                self._draw_ground(snapshot)
                self._draw_captures(snapshot)
            if previous is None or previous.decisions != snapshot.decisions:
                self._draw_decisions(snapshot)
            self._draw_robots(snapshot.robots)

    def _image(self, name: str, pixels: np.ndarray, geometry, flipped: bool = False) -> None:
        """A ground image over the whole map; pixels (rows, cols, 3|4) by cell, row 0 at the
        bottom, or already flipped (row 0 at the top) at any whole number of pixels per cell."""
        g = geometry
        cx, cy = layers.map_center(g)
        key = name.rsplit("/", 1)[1]
        self._put(
            name,
            self.scene.add_image(
                name,
                pixels if flipped else images.image_from_cells(pixels, 1, 0, np.max),
                g.cols * g.resolution_m,
                g.rows * g.resolution_m,
                format="png",
                cast_shadow=False,
                receive_shadow=False,
                position=(cx, cy, GROUND_Z_M[key]),
                visible=self.visible[key],
            ),
        )

    def _draw_ground(self, s: MissionSnapshot) -> None:
        grey = images.explored_grey(s.grid.collapsed())
        self._image("/map/explored", np.repeat(grey[..., None], 3, axis=2), s.grid.geometry)
        marks = layers.angle_marks_rgba(s.grid)
        self._image("/map/angle_marks", marks, s.grid.geometry, flipped=True)

    def show_reward(self, reward_map) -> None:
        """The reward heat map (server.missions.knowledge.RewardMap) as the /map/reward image."""
        with self._lock:
            if reward_map is None or reward_map.mission_id != self.mission_id:
                return
            m = reward_map
            vmax = float(m.rewards.max()) if len(m.rewards) else 1.0
            rgb = images.reward_cells_rgb(m.states, m.cells, m.rewards, m.stride, vmax)
            self._image("/map/reward", rgb, m.geometry)

    def show_quality(self, quality_map) -> None:
        """The live image-quality map (server.missions.quality_map) as /map/quality."""
        with self._lock:
            if quality_map is None or quality_map.mission_id != self.mission_id:
                return
            q = quality_map
            k = layers.marks_pixels_per_cell(q.geometry)
            rgba = layers.quality_rgba(q.cell_px, q.threshold_px, k)
            self._image("/map/quality", rgba, q.geometry, flipped=True)

    def _clickable_marks(self, name, mesh, positions, colors, layer, on_click, scales=None):
        """One batched mesh instance per position (n, 3), on layer `layer`; a click on
        instance i calls on_click(i)."""
        handle = self.scene.add_batched_meshes_simple(
            name,
            *mesh,
            batched_wxyzs=np.tile([1.0, 0, 0, 0], (len(positions), 1)),
            batched_positions=positions,
            batched_scales=scales,
            batched_colors=colors,
            lod="off",
            cast_shadow=False,
            receive_shadow=False,
            visible=self.visible[layer],
        )

        @handle.on_click
        def _(event) -> None:
            if event.instance_index is not None:
                on_click(int(event.instance_index))

        self._put(name, handle)

    def _draw_captures(self, s: MissionSnapshot) -> None:
        self._drop("/captures")
        if not s.panoramas:
            return
        xy = np.array([(p.x, p.y, 0.0) for p in s.panoramas], dtype=np.float32)
        colors = np.array([layers.robot_color(self._robot_index(p)) for p in s.panoramas])
        self._clickable_marks("/captures", CAPTURE_MESH, xy, colors, "captures", self.on_capture)

    def _draw_decisions(self, s: MissionSnapshot) -> None:
        marks = layers.candidate_marks(list(s.decisions), s.exclusion_radius_m)
        self._drop("/goals/candidates")
        if len(marks.positions):
            self._clickable_marks(
                "/goals/candidates",
                CANDIDATE_MESH,
                marks.positions,
                marks.colors,
                "candidates",
                lambda i: self.on_candidate(marks.info[i]),
                scales=marks.scales,
            )
        index = {r.name: r.index for r in s.robots}
        k = layers.marks_pixels_per_cell(s.grid.geometry)
        paths = layers.paths_rgba(list(s.decisions), index, s.grid.geometry, k)
        self._image("/robots/paths", paths, s.grid.geometry, flipped=True)

    def _draw_robots(self, robots: tuple[RobotView, ...]) -> None:
        positions = np.array([(r.x, r.y, 0.0) for r in robots], dtype=np.float32)
        wxyzs = layers.yaw_wxyz([r.yaw for r in robots])
        handle = self._nodes.get("/robots/poses")
        if handle is not None and len(handle.batched_positions) == len(robots):
            handle.batched_positions, handle.batched_wxyzs = positions, wxyzs
        else:
            self._put(
                "/robots/poses",
                self.scene.add_batched_meshes_simple(
                    "/robots/poses",
                    *ROBOT_MESH,
                    batched_wxyzs=wxyzs,
                    batched_positions=positions,
                    batched_colors=np.array([layers.robot_color(r.index) for r in robots]),
                    lod="off",
                    cast_shadow=False,
                    receive_shadow=False,
                    visible=self.visible["robots"],
                ),
            )
        for r in robots:
            name = f"/robots/labels/{r.name}"
            label = self._nodes.get(name)
            if label is None:
                label = self.scene.add_label(
                    name, r.name, position=(r.x, r.y, 0.6), visible=self.visible["robots"]
                )
                self._put(name, label)
            else:
                label.position = (r.x, r.y, 0.6)

    def show_poses(self, robots: tuple[RobotView, ...]) -> None:
        with self._lock:
            if self.snapshot is not None and robots:
                self._draw_robots(robots)

    # -- clouds ---------------------------------------------------------------------------

    def missing_clouds(self) -> list:
        with self._lock:
            if self.snapshot is None:
                return []
            return [p for p in self.snapshot.panoramas if p.id not in self._clouds]

    def add_cloud(self, panorama) -> bool:
        """Add a panorama's node: the voxels of its cloud that no earlier panorama filled.

        Together the nodes are the mission's cloud at one point per voxel (what the
        archive's PLY does at its finer voxel), 3-4 times fewer points than every panorama
        in full; `show_solo` shows one panorama's whole cloud. False if the mission moved on.
        """
        points, colors = self.clouds.get(panorama)
        keys = self._voxels.voxel_keys(points)
        with self._lock:
            s = self.snapshot
            if s is None or panorama.id in self._clouds or panorama not in s.panoramas:
                return False
            novel = self._novel(keys)
            new = np.unique(keys[novel])
            self._filled = np.insert(self._filled, np.searchsorted(self._filled, new), new)
            points, colors = points[novel], colors[novel]
            if len(points) == 0:
                # Nothing new (depot's later panoramas, often): one point at the capture
                # point's floor, because viser's client rejects an empty colour buffer
                # ("Invalid color buffer length, got 0") and the panorama keeps its node.
                points = np.array([[panorama.x, panorama.y, 0.0]], dtype=np.float32)
                colors = np.zeros((1, 3), dtype=np.uint8)
            self._clouds[panorama.id] = self._point_cloud(
                self._cloud_name(panorama), panorama, points, colors,
                self._cloud_shown(panorama.id),
            )  # fmt: skip
            return True

    def _novel(self, keys: np.ndarray) -> np.ndarray:
        """bool (n,): keys not yet filled (binary search in the sorted filled keys)."""
        filled = self._filled
        if len(filled) == 0:
            return np.ones(len(keys), dtype=bool)
        at = np.minimum(np.searchsorted(filled, keys), len(filled) - 1)
        return filled[at] != keys

    def _point_cloud(self, name: str, panorama, points, colors, visible: bool):
        # Offsets from the capture point keep float16 positions to millimetres.
        origin = np.array([panorama.x, panorama.y, 0.0], dtype=np.float32)
        return self.scene.add_point_cloud(
            name,
            points - origin,
            colors,
            point_size=self.point_size_m,
            point_shape="square",
            point_shading="flat",
            precision="float16",
            position=tuple(origin),
            visible=visible,
        )

    def set_voxel(self, voxel_m: float) -> None:
        """Rebuild every cloud at another voxel edge (the refresh adds them back): the one
        operation that resends clouds, for browsers too slow for the default detail."""
        with self._lock:
            if voxel_m == self.clouds.options.voxel_m:
                return
            self.show_solo(None)
            for handle in self._clouds.values():
                handle.remove()
            self._clouds.clear()
            options = replace(self.clouds.options, voxel_m=voxel_m)
            self.clouds = CloudCache(self.clouds.blobs, options)
            self._voxels = VoxelCloud(voxel_m)
            self._filled = np.zeros(0, dtype=np.int64)
            self.point_size_m = voxel_m

    def show_solo(self, panorama) -> None:
        """Only this panorama's whole cloud (/clouds/solo), or back to the mission's (None)."""
        with self._lock:
            if self._solo is not None:
                self._solo.remove()
                self._solo = None
            if panorama is not None:
                points, colors = self.clouds.get(panorama)
                self._solo = self._point_cloud("/clouds/solo", panorama, points, colors, True)
            for pid, handle in self._clouds.items():
                handle.visible = self._cloud_shown(pid)

    def _cloud_shown(self, panorama_id: int) -> bool:
        return self._solo is None and self.show_clouds and panorama_id not in self.cloud_hidden

    def cloud_count(self) -> int:
        with self._lock:
            return len(self._clouds)

    def cloud_visible(self, panorama_id: int) -> bool:
        with self._lock:
            handle = self._clouds.get(panorama_id)
            return bool(handle is not None and handle.visible)

    def set_cloud(self, panorama_id: int, visible: bool) -> None:
        with self._lock:
            (self.cloud_hidden.discard if visible else self.cloud_hidden.add)(panorama_id)
            handle = self._clouds.get(panorama_id)
            if handle is not None:
                handle.visible = self._cloud_shown(panorama_id)

    def set_all_clouds(self, visible: bool) -> None:
        with self._lock:
            self.show_clouds = visible
            if visible:
                self.cloud_hidden.clear()
            for pid, handle in self._clouds.items():
                handle.visible = self._cloud_shown(pid)

    def set_layer(self, layer: str, visible: bool) -> None:
        if layer not in self.visible:
            raise ValueError(f"unknown layer {layer!r}; choose one of {', '.join(LAYERS)}")
        with self._lock:
            self.visible[layer] = visible
            for name, handle in self._nodes.items():
                if _layer_of(name) == layer:
                    handle.visible = visible


def _layer_of(name: str) -> str:
    if name.startswith("/map/"):
        return name.split("/")[2]
    if name.startswith("/goals/"):
        return "candidates"
    if name == "/robots/paths":
        return "paths"
    if name.startswith("/robots/"):
        return "robots"
    return name.strip("/")
