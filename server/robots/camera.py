"""The simulated RGB-D camera (an Asus Xtion-like pinhole) and the planning scan from its frames.

Camera frame (OpenCV): x right, y down, z along the optical axis; pixel (u, v)
has its centre at image coordinates (u, v), so an ideal camera has
cx = (W - 1) / 2. The camera is level at mount height; yaw is the optical
axis's heading in the map frame (counter-clockwise from +x).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from server.worlds.render import render_views


@dataclass(frozen=True)
class Camera:
    """A level pinhole RGB-D camera; the defaults are the paper's Xtion."""

    width_px: int = 640
    height_px: int = 480
    hfov_deg: float = 58.0
    vfov_deg: float = 45.0
    min_depth_m: float = 0.5
    """Returns closer than this (z-depth) read 0, as on the real sensor."""
    max_depth_m: float = 4.5
    """Returns farther than this (z-depth) read 0."""
    mount_height_m: float = 0.5
    """Height of the optical centre above the floor."""
    depth_noise_m: float = 0.0
    """Standard deviation of Gaussian z-depth noise; the paper's sensor model uses 0.03."""

    def __post_init__(self) -> None:
        if self.width_px < 2 or self.height_px < 2:
            raise ValueError(f"camera image {self.width_px}x{self.height_px} is too small")
        if not (0 < self.hfov_deg < 180 and 0 < self.vfov_deg < 180):
            raise ValueError("camera fields of view must be in (0, 180) degrees")
        if not 0 <= self.min_depth_m < self.max_depth_m:
            raise ValueError("need 0 <= min_depth_m < max_depth_m")

    @property
    def fx(self) -> float:
        """Focal length in pixels: the image's edges (not its edge pixels' centres) span the
        field of view."""
        return 0.5 * self.width_px / math.tan(math.radians(self.hfov_deg) / 2)

    @property
    def fy(self) -> float:
        return 0.5 * self.height_px / math.tan(math.radians(self.vfov_deg) / 2)

    @property
    def cx(self) -> float:
        return 0.5 * (self.width_px - 1)

    @property
    def cy(self) -> float:
        return 0.5 * (self.height_px - 1)


@dataclass(frozen=True, eq=False)
class Frame:
    """One RGB-D frame and where it was taken: what a real robot's camera delivers."""

    color: np.ndarray
    """uint8 (H, W, 3) RGB."""
    depth_m: np.ndarray
    """float32 (H, W) z-depth along the optical axis, metres; 0 = no return."""
    x: float
    """Optical centre, map frame, metres."""
    y: float
    yaw: float
    """Heading of the optical axis, radians, counter-clockwise from +x."""
    camera_height_m: float
    fx: float
    """Intrinsics in pixels, OpenCV convention (pixel centres at integer coordinates)."""
    fy: float
    cx: float
    cy: float
    scan_row: int | None = None
    """Simulation only: the image row whose unclipped depths are kept in scan_row_depth_m."""
    scan_row_depth_m: np.ndarray | None = None
    """Simulation only: float32 (W,) z-depth of scan_row before the range cut-off (with
    noise), so planning_scan can tell 'nothing within range' from 'too close'."""

    @property
    def width(self) -> int:
        return int(self.color.shape[1])

    @property
    def height(self) -> int:
        return int(self.color.shape[0])


def wrap_angle(a):
    """Angles wrapped into [-pi, pi); those already inside are returned exactly."""
    a = np.asarray(a, dtype=np.float64)
    inside = (a >= -math.pi) & (a < math.pi)
    return np.where(inside, a, (a + math.pi) % (2 * math.pi) - math.pi)


def render_frames(world, x: float, y: float, yaws, camera: Camera, rng=None) -> list[Frame]:
    """Frames from (x, y) at the given headings (radians), rendered from the 2.5D world.

    Depth noise (camera.depth_noise_m > 0) is drawn from rng, a numpy Generator;
    None uses np.random.default_rng(0), so a call is reproducible.
    """
    yaws = np.atleast_1d(np.asarray(yaws, dtype=np.float64))
    a = (np.arange(camera.width_px) - camera.cx) / camera.fx  # right / forward, per column
    forward_x, forward_y = np.cos(yaws)[:, None], np.sin(yaws)[:, None]
    # right = (sin yaw, -cos yaw); a column's ray = forward + a * right, so t is z-depth.
    dir_x = forward_x + a[None, :] * forward_y
    dir_y = forward_y - a[None, :] * forward_x
    rise = -(np.arange(camera.height_px) - camera.cy) / camera.fy
    color, depth = render_views(world, x, y, camera.mount_height_m, dir_x, dir_y, rise)
    if camera.depth_noise_m > 0:
        rng = np.random.default_rng(0) if rng is None else rng
        noise = rng.standard_normal(depth.shape, dtype=np.float32)
        noise *= np.float32(camera.depth_noise_m)
        depth += np.where(depth > 0, noise, np.float32(0))
    scan_row = math.floor(camera.cy + 0.5)
    scan_depth = depth[:, scan_row, :].copy()
    depth[(depth < camera.min_depth_m) | (depth > camera.max_depth_m)] = 0.0
    return [
        Frame(
            color[i],
            depth[i],
            float(x),
            float(y),
            float(yaws[i]),
            camera.mount_height_m,
            camera.fx,
            camera.fy,
            camera.cx,
            camera.cy,
            scan_row,
            scan_depth[i],
        )
        for i in range(len(yaws))
    ]


def capture_frames(
    world, x: float, y: float, yaw0: float, camera: Camera | None = None, count: int = 36, rng=None
) -> list[Frame]:
    """The frames of one panorama: count frames turning in place counter-clockwise from yaw0,
    2 pi / count apart (36 frames, 10 degrees, as in the paper)."""
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    camera = Camera() if camera is None else camera
    yaws = wrap_angle(yaw0 + 2 * math.pi * np.arange(count) / count)
    return render_frames(world, x, y, yaws, camera, rng)


SCAN_BEAMS = 1440
"""Beams of a planning scan: one every 0.25 degrees. A 5 cm cell spans 0.25 degrees at 11.5 m,
past the camera's 4.5 m range, so a scan leaves no cell between its beams unseen; at one
beam a degree the gaps began at 2.9 m, and those unknown specks kept the robot's clearance
(and so its goals) about a metre short of what it had seen. The camera's central rows
hold 11 columns a degree."""


def planning_scan(
    frames, beams: int = SCAN_BEAMS, z_min: float = 0.5, z_max: float = 4.5
) -> np.ndarray:
    """The planning ranges from the frames' central rows, as the paper's robots spoofed a laser.

    Returns float64 (beams,): beam j points at 2 pi j / beams in the map frame
    from the frames' position, and holds the horizontal range in metres to the
    first surface. Each beam reads the frame whose optical axis is nearest,
    at the row nearest the principal point (scan_row when the frame has one),
    interpolating between the two neighbouring columns on a continuous surface
    (exact on planar walls; it also averages two pixels' noise, so the scan is a
    little less noisy than the depth image), and converts z-depth to range along
    the beam (range = z / cos(angle off axis)).

    No-return convention: +inf = nothing within z_max (free to z_max), NaN = no
    usable reading (closer than z_min, or no data): skip the beam. A simulated
    frame keeps its central row's unclipped depths (scan_row_depth_m) to tell
    these apart. A real camera reports 0 for both, so on its frames every 0
    reads NaN; a real robot should send the scan of its own range sensor.
    """
    if not frames:
        raise ValueError("planning_scan needs at least one frame")
    angles = 2 * math.pi * np.arange(beams) / beams
    yaws = np.array([f.yaw for f in frames])
    off_axis = wrap_angle(angles[:, None] - yaws[None, :])  # (beams, frames)
    pick = np.argmin(np.abs(off_axis), axis=1)
    ranges = np.full(beams, np.nan)
    for i, frame in enumerate(frames):
        mine = np.flatnonzero(pick == i)
        if len(mine) == 0:
            continue
        if frame.scan_row_depth_m is not None:
            z_row = np.asarray(frame.scan_row_depth_m, dtype=np.float64)
        else:
            row = min(frame.height - 1, max(0, math.floor(frame.cy + 0.5)))
            z_row = frame.depth_m[row].astype(np.float64)
            z_row[z_row <= 0] = np.nan
        delta = off_axis[mine, i]
        u = frame.cx - frame.fx * np.tan(delta)  # beams to the right of the axis: larger u
        ranges[mine] = _sample_row(z_row, u) / np.cos(delta)
    out = ranges.copy()
    out[ranges < z_min] = np.nan
    out[ranges > z_max] = np.inf
    out[~(ranges > 0)] = np.nan
    return out


def _sample_row(z_row: np.ndarray, u: np.ndarray) -> np.ndarray:
    """z at fractional columns u: linear between neighbours on one surface, else nearest."""
    w = len(z_row)
    out = np.full(len(u), np.nan)
    inside = (u >= -0.5) & (u <= w - 0.5)
    uc = np.clip(u, 0, w - 1)
    lo = np.minimum(np.floor(uc).astype(np.int64), w - 2) if w > 1 else np.zeros(len(u), int)
    frac = uc - lo
    z0, z1 = z_row[lo], z_row[np.minimum(lo + 1, w - 1)]
    smooth = np.isfinite(z0) & np.isfinite(z1) & (np.abs(z1 - z0) <= 0.05 + 0.05 * np.fmin(z0, z1))
    nearest = np.where(frac < 0.5, z0, z1)
    out[inside] = np.where(smooth, z0 + frac * (z1 - z0), nearest)[inside]
    return out
