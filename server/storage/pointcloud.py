"""Coloured point clouds back-projected from panoramas' depth, voxel-downsampled, as PLY."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

PLY_VERTEX = np.dtype(
    [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")]
)


def back_project(
    color: np.ndarray,
    depth_m: np.ndarray,
    x: float,
    y: float,
    yaw: float,
    vertical_fov_deg: float,
    camera_height_m: float,
):
    """(points float32 (n, 3) map frame z up, colours uint8 (n, 3)) of a panorama (SPEC 3)."""
    h, w = depth_m.shape
    theta = yaw + math.pi - 2.0 * math.pi * (np.arange(w) + 0.5) / w
    tan_el = math.tan(math.radians(vertical_fov_deg) / 2) * (1 - 2 * (np.arange(h) + 0.5) / h)
    rows, cols = np.nonzero(depth_m > 0)
    r = depth_m[rows, cols].astype(np.float64)
    t = tan_el[rows]
    horizontal = r / np.sqrt(1.0 + t * t)
    points = np.empty((len(r), 3), dtype=np.float32)
    points[:, 0] = x + horizontal * np.cos(theta[cols])
    points[:, 1] = y + horizontal * np.sin(theta[cols])
    points[:, 2] = camera_height_m + horizontal * t
    return points, color[rows, cols]


class VoxelCloud:
    """First point per voxel (edge voxel_m); memory grows with the scene, not the mission."""

    def __init__(self, voxel_m: float = 0.05):
        self.voxel_m = voxel_m
        self.keys = np.zeros(0, dtype=np.int64)
        self.points = np.zeros((0, 3), dtype=np.float32)
        self.colors = np.zeros((0, 3), dtype=np.uint8)

    def add(self, points: np.ndarray, colors: np.ndarray) -> None:
        cells = np.floor(points / self.voxel_m).astype(np.int64) + (1 << 20)
        keys = (cells[:, 0] << 42) | (cells[:, 1] << 21) | cells[:, 2]
        keys = np.concatenate([self.keys, keys])
        points = np.concatenate([self.points, points])
        colors = np.concatenate([self.colors, colors])
        self.keys, first = np.unique(keys, return_index=True)
        self.points, self.colors = points[first], colors[first]

    def __len__(self) -> int:
        return len(self.keys)

    def ply_chunks(self, chunk: int = 65536) -> Iterator[bytes]:
        """Binary little-endian PLY (float x y z, uchar red green blue), in chunks."""
        yield (
            "ply\nformat binary_little_endian 1.0\ncomment Vantage panoramas, map frame, z up\n"
            f"element vertex {len(self)}\nproperty float x\nproperty float y\nproperty float z\n"
            "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
        ).encode()
        for start in range(0, len(self), chunk):
            block = np.empty(min(chunk, len(self) - start), dtype=PLY_VERTEX)
            p = self.points[start : start + chunk]
            c = self.colors[start : start + chunk]
            block["x"], block["y"], block["z"] = p[:, 0], p[:, 1], p[:, 2]
            block["red"], block["green"], block["blue"] = c[:, 0], c[:, 1], c[:, 2]
            yield block.tobytes()
