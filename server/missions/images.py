"""Map pictures for the console: the ground truth and the reward heat map, in one pixel frame.

Pixel (c, r) of an image of H rows has its centre at x = ox + (c + 0.5) * s,
y = oy + (H - r - 0.5) * s, where s = X-Pixel-Metres: row 0 is the top (largest y), as in a
ROS map image. s is the grid's resolution times a whole downscale factor k, chosen so that
neither side exceeds MAX_SIDE_PX; the grid is padded at its top and right to a multiple of k.
"""

from __future__ import annotations

import io
import math

import numpy as np
from PIL import Image

from server.evaluation.figures import colormap
from server.explore.geometry import FREE, OCCUPIED, GridGeometry

MAX_SIDE_PX = 2048
FREE_GREY = 235
OCCUPIED_GREY = 40
UNKNOWN_GREY = 150
EXPLORED_FREE_GREY = 205
"""The explored map under a heat map is dimmer than the preview, so the colours stand out."""


def downscale_factor(geometry: GridGeometry, max_side_px: int = MAX_SIDE_PX) -> int:
    return max(1, math.ceil(max(geometry.rows, geometry.cols) / max_side_px))


def pixel_metres(geometry: GridGeometry, max_side_px: int = MAX_SIDE_PX) -> float:
    """X-Pixel-Metres: the edge of one image pixel, metres."""
    return geometry.resolution_m * downscale_factor(geometry, max_side_px)


def image_from_cells(values: np.ndarray, k: int, fill, reduce) -> np.ndarray:
    """(H, W, ...) image of a (rows, cols, ...) cell array: k x k blocks reduced, row 0 on top.

    fill: the value of the padding cells; reduce: np.max, np.min, ... over each block.
    """
    rows, cols = values.shape[:2]
    H, W = math.ceil(rows / k), math.ceil(cols / k)
    if k > 1:
        padded = np.full((H * k, W * k, *values.shape[2:]), fill, dtype=values.dtype)
        padded[:rows, :cols] = values
        blocks = padded.reshape(H, k, W, k, *values.shape[2:])
        values = reduce(reduce(blocks, axis=3), axis=1)
    return np.ascontiguousarray(values[::-1])


def first_of_block(blocks: np.ndarray, axis: int) -> np.ndarray:
    """A block reducer that keeps one cell, so colours are never mixed."""
    return np.take(blocks, 0, axis=axis)


def png_bytes(pixels: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(pixels).save(buffer, format="PNG", compress_level=6)
    return buffer.getvalue()


def preview_pixels(solid: np.ndarray, geometry: GridGeometry) -> np.ndarray:
    """uint8 (H, W) of a world's ground truth: free light, solid dark (a wall wins its block)."""
    k = downscale_factor(geometry)
    dark = image_from_cells(np.asarray(solid, dtype=bool), k, False, np.max)
    return np.where(dark, OCCUPIED_GREY, FREE_GREY).astype(np.uint8)


def explored_grey(states: np.ndarray) -> np.ndarray:
    """uint8 (rows, cols) grey levels of a collapsed grid (FREE / OCCUPIED / UNKNOWN)."""
    grey = np.full(states.shape, UNKNOWN_GREY, dtype=np.uint8)
    grey[states == FREE] = EXPLORED_FREE_GREY
    grey[states == OCCUPIED] = OCCUPIED_GREY
    return grey


def reward_cells_rgb(
    states: np.ndarray, cells: np.ndarray, rewards: np.ndarray, stride: int, vmax: float
) -> np.ndarray:
    """uint8 (rows, cols, 3): the explored map in grey, and each candidate's reward coloured
    over the free cells of the stride x stride block it stands for (blue low, red high)."""
    rgb = np.repeat(explored_grey(states)[..., None], 3, axis=2)
    if len(cells) == 0:
        return rgb
    painted = np.full(states.shape, -1, dtype=np.int64)
    lo = stride // 2
    for dr in range(-lo, stride - lo):
        for dc in range(-lo, stride - lo):
            r, c = cells[:, 0] + dr, cells[:, 1] + dc
            inside = (r >= 0) & (r < states.shape[0]) & (c >= 0) & (c < states.shape[1])
            painted[r[inside], c[inside]] = np.flatnonzero(inside)
    mask = (painted >= 0) & (states == FREE)
    rgb[mask] = colormap(rewards[painted[mask]], vmax=max(vmax, 1e-9))
    return rgb


def reward_pixels(
    states: np.ndarray,
    geometry: GridGeometry,
    cells: np.ndarray,
    rewards: np.ndarray,
    stride: int,
) -> np.ndarray:
    """uint8 (H, W, 3) heat map of rewards at candidate cells in the preview's pixel frame;
    colours run from 0 to the largest reward. A downscaled block shows its first cell."""
    vmax = float(rewards.max()) if len(rewards) else 1.0
    rgb = reward_cells_rgb(states, cells, rewards, stride, vmax)
    return image_from_cells(rgb, downscale_factor(geometry), UNKNOWN_GREY, first_of_block)
