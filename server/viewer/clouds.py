"""Panorama point clouds for the scene: back-projected from depth, voxel-downsampled each.

Every panorama's cloud is thinned by the archive's VoxelCloud at a coarser voxel than the
archive's; the scene then keeps of each only the voxels no earlier panorama filled (see
MissionDrawing.add_cloud). Built clouds are kept in a bounded cache by panorama id.
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from server.robots.stitch import decode_depth_png
from server.storage.pointcloud import VoxelCloud, back_project, decode_rgb_png, pixel_stride

log = logging.getLogger("vantage.viewer")


@dataclass(frozen=True)
class CloudOptions:
    """voxel_m: the scene clouds' voxel edge (the archive's PLY keeps 0.05 m);
    max_cached_points: points kept in memory across mission switches."""

    voxel_m: float = 0.08
    floor_m: float | None = 0.06
    """Points this close above the floor are dropped: the explored map already shows the
    floor, which is nearly half the points (office, 150 panoramas: 46 %). None keeps them."""
    max_cached_points: int = 12_000_000


def panorama_cloud(
    blobs, panorama, voxel_m: float, floor_m: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(points float32 (n, 3), colours uint8 (n, 3)) of one stored panorama, one per voxel."""
    color = decode_rgb_png(blobs.get(panorama.color_sha256))
    depth = decode_depth_png(blobs.get(panorama.depth_sha256))
    meta = panorama.meta
    fov, height = meta.get("vertical_fov_deg", 45.0), meta.get("camera_height_m", 0.5)
    stride = pixel_stride(panorama.width, voxel_m, panorama.z_max_m)
    points, colors = back_project(
        color, depth, panorama.x, panorama.y, panorama.yaw, fov, height, stride
    )
    if floor_m is not None:
        above = points[:, 2] > floor_m
        points, colors = points[above], colors[above]
    cloud = VoxelCloud(voxel_m)
    cloud.add(points, colors)
    return cloud.points, cloud.colors


class CloudCache:
    """Clouds by panorama id, least recently used dropped past max_cached_points."""

    def __init__(self, blobs, options: CloudOptions | None = None):
        self.blobs = blobs
        self.options = options or CloudOptions()
        self._clouds: OrderedDict[int, tuple[np.ndarray, np.ndarray]] = OrderedDict()
        self._points = 0
        self._lock = threading.Lock()

    def get(self, panorama) -> tuple[np.ndarray, np.ndarray]:
        with self._lock:
            if panorama.id in self._clouds:
                self._clouds.move_to_end(panorama.id)
                return self._clouds[panorama.id]
        try:
            cloud = panorama_cloud(self.blobs, panorama, self.options.voxel_m, self.options.floor_m)
        except Exception as exc:  # a stored file that cannot be read is that cloud's problem
            log.warning("panorama %s: no point cloud (%s)", panorama.id, exc)
            cloud = (np.zeros((0, 3), dtype=np.float32), np.zeros((0, 3), dtype=np.uint8))
        with self._lock:
            self._clouds[panorama.id] = cloud
            self._points += len(cloud[0])
            while self._points > self.options.max_cached_points and len(self._clouds) > 1:
                _, (points, _) = self._clouds.popitem(last=False)
                self._points -= len(points)
        return cloud
