"""The viser scene of `vantage serve`: one shared 3D view of the selected mission.

The viser server runs in the API's process on its own port (settings.viser_port; viser
moves to the next free port when that one is taken, and `.port` is the bound one), on the
same host, started and stopped with the app's lifespan. A refresh thread polls the
database twice a second for the selected mission's changes (status, panorama and decision
counts) and the live runner for poses, so live and stored missions are drawn the same way.
Only what changed is resent; a panorama's cloud is added once and then only shown or hidden.
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from dataclasses import dataclass, field

from server.missions import snapshot as snapshots
from server.missions.states import IllegalTransitionError
from server.settings import Settings
from server.viewer.clouds import CloudCache, CloudOptions
from server.viewer.drawing import MissionDrawing
from server.viewer.gui import ControlPanel
from server.viewer.layers import map_center

log = logging.getLogger("vantage.viewer")


@dataclass(frozen=True)
class ViewerOptions:
    """poll_s: how often the selected mission is checked; list_s: the mission list;
    clouds_per_tick: panorama clouds built between two checks (about 50 ms each)."""

    poll_s: float = 0.5
    list_s: float = 2.0
    clouds_per_tick: int = 8
    clouds: CloudOptions = field(default_factory=CloudOptions)


class Viewer:
    """The running viewer: `.port` (bound), `.stop()`, and the drawing of the selection."""

    def __init__(
        self, settings: Settings, service, loop=None, options: ViewerOptions | None = None
    ):
        import viser

        self.service = service
        self.options = options or ViewerOptions()
        self.loop = loop
        self.actions_allowed = not settings.api_key
        """With an API key the panel has no operator buttons: the viewer port has no key."""
        self.server = viser.ViserServer(host=settings.host, port=settings.viser_port, verbose=False)
        self.port = self.server.get_port()
        self.server.gui.configure_theme(control_width="large")
        self.selected: int | None = None
        self.ground: str | None = None
        self._version = None
        self._reward_key = None
        self._poses = None
        self._listed_at = 0.0
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self.drawing = MissionDrawing(
            self.server.scene, CloudCache(service.blobs, self.options.clouds),
            on_capture=self._capture_clicked, on_candidate=self._candidate_clicked,
        )  # fmt: skip
        self.panel = ControlPanel(self.server.gui, self)
        self._thread = threading.Thread(target=self._run, name="viewer-refresh", daemon=True)
        self._thread.start()

    @property
    def api_url(self) -> str:
        return self.service.robot_url.replace("ws://", "http://", 1).removesuffix(
            "/api/robots/connect"
        )

    # -- operator input (viser's callback threads) ----------------------------------------

    def select(self, mission_id: int | None) -> None:
        if mission_id != self.selected:
            self.selected, self._version, self._reward_key = mission_id, None, None
            self._wake.set()

    def set_ground(self, grid: str | None) -> None:
        """None: the explored map; "angle" / "occupancy": that grid's reward heat map."""
        self.ground = grid
        self.drawing.set_layer("explored", grid is None)
        self.drawing.set_layer("reward", grid is not None)
        self._reward_key = None
        self._wake.set()

    def set_cloud_voxel(self, voxel_m: float) -> None:
        self.drawing.set_voxel(voxel_m)
        self.panel.show_detail(voxel_m)
        self._wake.set()

    def set_layer(self, layer: str, visible: bool) -> None:
        self.drawing.set_layer(layer, visible)

    def act(self, action: str) -> str:
        """Start, pause, resume or stop the selected mission; returns a line for the panel."""
        if not self.actions_allowed:
            return "Operator actions need the API key: use the console."
        if self.selected is None:
            return "Select a mission first."
        if self.loop is None:
            return "Operator actions need the server's event loop."
        future = asyncio.run_coroutine_threadsafe(
            self.service.act(self.selected, action), self.loop
        )
        try:
            future.result(timeout=30)
        except (IllegalTransitionError, LookupError) as exc:
            return f"Cannot {action}: {exc}"
        self._wake.set()
        return f"{action.title()}: done."

    def _capture_clicked(self, index: int) -> None:
        s = self.drawing.snapshot
        if s is None or index >= len(s.panoramas):
            return
        p = s.panoramas[index]
        robot = s.robot_names.get(s.robot_index.get(p.robot_id, 0), "robot")
        png = self.service.blobs.get(p.color_sha256)
        self.panel.show_panorama(p, robot, png, self.drawing.cloud_visible(p.id))

    def _candidate_clicked(self, info: dict) -> None:
        self.panel.show_candidate(info)

    # -- refresh thread -------------------------------------------------------------------

    def _run(self) -> None:
        while not self._stopping.is_set():
            self._wake.wait(self.options.poll_s)
            self._wake.clear()
            if self._stopping.is_set():
                return
            try:
                self.refresh()
            except Exception:
                log.exception("viewer refresh failed")

    def refresh(self) -> None:
        """One check: mission list, the selection's snapshot, reward, poses, a few clouds."""
        now = time.monotonic()
        if now - self._listed_at >= self.options.list_s or self.selected is None:
            self._listed_at = now
            missions = snapshots.list_missions(self.service)
            if self.selected is None and missions:
                self.select(missions[0][0])
            self.panel.set_missions(missions, self.selected)
        mission_id = self.selected
        if mission_id is None:
            return
        version = snapshots.mission_version(self.service, mission_id)
        if version is None:
            self.drawing.clear()
            return
        if version != self._version:
            s = snapshots.load_snapshot(self.service, mission_id)
            if self.drawing.mission_id != s.id:
                self._aim_camera(s.grid.geometry)
            self.drawing.show(s)
            self._version = version
            self.panel.show_mission(s, self.api_url, self._archive_size(mission_id, s))
        if self.ground is not None and self._reward_key != (mission_id, self.ground, version):
            self.drawing.show_reward(self.service.reward_map(mission_id, self.ground))
            self._reward_key = (mission_id, self.ground, version)
        poses = snapshots.live_poses(self.service, mission_id)
        if poses and poses != self._poses:
            self._poses = poses
            order = self.drawing.snapshot.robots if self.drawing.snapshot else ()
            self.drawing.show_poses(tuple(poses.get(r.name, r) for r in order))
        for panorama in self.drawing.missing_clouds()[: self.options.clouds_per_tick]:
            if self._wake.is_set() or self._stopping.is_set():
                break  # a new selection or a stop: answer it first
            self.drawing.add_cloud(panorama)
        if self.drawing.missing_clouds():
            self._wake.set()

    def _aim_camera(self, geometry) -> None:
        """Look at the whole map from the south, about 50 degrees up."""
        g = geometry
        cx, cy = map_center(g)
        span = max(g.rows, g.cols) * g.resolution_m
        position, look_at = (cx, cy - 0.75 * span, 0.9 * span), (cx, cy, 0.0)
        initial = self.server.initial_camera
        initial.up, initial.position, initial.look_at = (0.0, 0.0, 1.0), position, look_at
        for client in self.server.get_clients().values():
            client.camera.position, client.camera.look_at = position, look_at

    def _archive_size(self, mission_id: int, s) -> dict | None:
        if not self.service.is_final(s.status):
            return None  # an estimate that changes with every panorama; the console shows it
        try:
            return self.service.archive_size(mission_id)
        except Exception:
            log.exception("archive size of mission %s", mission_id)
            return None

    def wait_idle(self, timeout_s: float = 30.0) -> bool:
        """Block until the selection is drawn with all its clouds (tests, benchmarks)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            version = snapshots.mission_version(self.service, self.selected or -1)
            drawn = self.drawing.snapshot is not None and version == self._version
            if drawn and not self.drawing.missing_clouds() and not self._wake.is_set():
                return True
            time.sleep(0.05)
        return False

    def stop(self) -> None:
        self._stopping.set()
        self._wake.set()
        self._thread.join(timeout=10)
        self.server.stop()


def start_viewer(settings: Settings, service) -> Viewer:
    """Start the viewer for the server's missions; the result has .stop() and .port."""
    try:
        loop = asyncio.get_running_loop()
    except RuntimeError:
        loop = None
    return Viewer(settings, service, loop)
