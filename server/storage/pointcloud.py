"""Coloured point clouds back-projected from panoramas' depth, voxel-downsampled, as PLY."""

from __future__ import annotations

import io
import math
from collections.abc import Iterator

import numpy as np
from PIL import Image

PLY_VERTEX = np.dtype(
    [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")]
)


def pixel_stride(width: int, voxel_m: float, max_range_m: float = 4.5) -> int:
    """Take every k-th pixel so that sampled pixels stay under 2/3 voxel apart at max range,
    across a surface that faces the camera.

    Wide panoramas (where many pixels fall in one 5 cm voxel) cost a quarter of the work at
    W = 2048, but the cloud is sparser than every pixel's: a surface seen at a slant, or a
    voxel a surface only grazes, can get no point. An outside check counted 27,380 voxels
    for a 6-panorama office run at W = 2048 where every pixel would give 36,781 (74 %).
    """
    pitch_m = 2.0 * math.pi / width * max_range_m
    return max(1, int(voxel_m / (1.5 * pitch_m)))


def back_project(
    color: np.ndarray,
    depth_m: np.ndarray,
    x: float,
    y: float,
    yaw: float,
    vertical_fov_deg: float,
    camera_height_m: float,
    stride: int = 1,
):
    """(points float32 (n, 3) map frame z up, colours uint8 (n, 3)) of a panorama (SPEC 3).

    Pixel (v, u) looks at azimuth yaw + pi - 2 pi (u + 0.5) / W with tan(elevation) linear
    in v; its depth is the range along that ray. stride: every stride-th row and column.
    """
    h, w = depth_m.shape
    theta = (yaw + math.pi - 2.0 * math.pi * (np.arange(w) + 0.5) / w)[::stride]
    tan_el = math.tan(math.radians(vertical_fov_deg) / 2) * (1 - 2 * (np.arange(h) + 0.5) / h)
    tan_el = tan_el[::stride]
    depth_m, color = depth_m[::stride, ::stride], color[::stride, ::stride]
    rows, cols = np.nonzero(depth_m > 0)
    r = depth_m[rows, cols].astype(np.float64)
    t = tan_el[rows]
    horizontal = r / np.sqrt(1.0 + t * t)
    points = np.empty((len(r), 3), dtype=np.float32)
    points[:, 0] = x + horizontal * np.cos(theta[cols])
    points[:, 1] = y + horizontal * np.sin(theta[cols])
    points[:, 2] = camera_height_m + horizontal * t
    return points, color[rows, cols]


def decode_rgb_png(data: bytes) -> np.ndarray:
    """uint8 (H, W, 3); no conversion copy when the PNG is already RGB."""
    image = Image.open(io.BytesIO(data))
    return np.asarray(image if image.mode == "RGB" else image.convert("RGB"))


class VoxelCloud:
    """First point per voxel (edge voxel_m); memory grows with the scene, not the mission."""

    def __init__(self, voxel_m: float = 0.05):
        self.voxel_m = voxel_m
        self.keys = np.zeros(0, dtype=np.int64)
        self.points = np.zeros((0, 3), dtype=np.float32)
        self.colors = np.zeros((0, 3), dtype=np.uint8)

    def voxel_keys(self, points: np.ndarray) -> np.ndarray:
        cells = np.floor(points / self.voxel_m).astype(np.int64) + (1 << 20)
        return (cells[:, 0] << 42) | (cells[:, 1] << 21) | cells[:, 2]

    def add(self, points: np.ndarray, colors: np.ndarray) -> None:
        """Add points; a voxel keeps its earliest point."""
        keys = np.concatenate([self.keys, self.voxel_keys(points)])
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
