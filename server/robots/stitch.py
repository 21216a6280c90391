"""Cylindrical RGB-D panoramas (SPEC 3): stitching frames, direct rendering, PNG encoding.

Panorama geometry, W x H: column u looks at azimuth
theta = yaw + pi - 2 pi (u + 0.5) / W (the centre column faces the heading,
the image's right is the robot's right); row v at elevation
tan(el) = tan(fov / 2) * (1 - 2 (v + 0.5) / H) over the vertical field of view
fov (45 degrees), H = round(W / pi * tan(fov / 2)), so pixels are square at
the horizon. Depth is the range along each pixel's ray, metres, 0 = no return.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange
from PIL import Image

from server.robots.camera import Camera, Frame, wrap_angle
from server.worlds.render import render_views

DEFAULT_VERTICAL_FOV_DEG = 45.0
DEPTH_SCALE = 1000  # depth PNG units per metre
# Frames may be sampled this many pixels beyond their top and bottom edge (edge
# pixels repeated): between two frames' axes the panorama's first and last rows
# look about a pixel past the vertical field of view (it is 45 degrees only on the axis).
EDGE_TOLERANCE_PX = 2.0


@dataclass(frozen=True, eq=False)
class Panorama:
    """A cylindrical RGB-D panorama and where it was taken."""

    color: np.ndarray
    """uint8 (H, W, 3) RGB."""
    depth_m: np.ndarray
    """float32 (H, W) range along the pixel's ray, metres; 0 = no return."""
    x: float
    """Optical centre, map frame, metres."""
    y: float
    yaw: float
    """Heading of the centre column, radians, counter-clockwise from +x."""
    width: int
    height: int
    vertical_fov_deg: float
    camera_height_m: float

    def metadata(self) -> dict:
        """The panorama's <index>.json fields (SPEC 3), without the robot and index."""
        return {
            "x": self.x,
            "y": self.y,
            "yaw": self.yaw,
            "width": self.width,
            "height": self.height,
            "vertical_fov_deg": self.vertical_fov_deg,
            "camera_height_m": self.camera_height_m,
            "depth_scale": DEPTH_SCALE,
            "depth_kind": "range",
        }


def panorama_height(width: int, vertical_fov_deg: float = DEFAULT_VERTICAL_FOV_DEG) -> int:
    return round(width / math.pi * math.tan(math.radians(vertical_fov_deg) / 2))


def column_azimuths(width: int, yaw: float) -> np.ndarray:
    """float64 (W,): azimuth of each column's ray, radians, map frame (not wrapped)."""
    return yaw + math.pi - 2 * math.pi * (np.arange(width) + 0.5) / width


def row_tangents(height: int, vertical_fov_deg: float = DEFAULT_VERTICAL_FOV_DEG) -> np.ndarray:
    """float64 (H,): tan(elevation) of each row's ray, top row first."""
    top = math.tan(math.radians(vertical_fov_deg) / 2)
    return top * (1 - 2 * (np.arange(height) + 0.5) / height)


def _check_size(width: int, vertical_fov_deg: float) -> int:
    if width < 8:
        raise ValueError(f"panorama width must be at least 8, got {width}")
    if not 0 < vertical_fov_deg < 180:
        raise ValueError(f"vertical field of view must be in (0, 180), got {vertical_fov_deg}")
    return panorama_height(width, vertical_fov_deg)


def render_panorama(
    world,
    x: float,
    y: float,
    yaw: float,
    width: int,
    camera: Camera | None = None,
    vertical_fov_deg: float = DEFAULT_VERTICAL_FOV_DEG,
) -> Panorama:
    """The panorama rendered directly from the world (a reference for stitch), noise-free.

    Depth is gated like the camera's, on the distance along the column's heading
    (the z-depth of a camera facing it): 0 outside [min_depth_m, max_depth_m].
    Only the camera's mount height and range are used.
    """
    camera = Camera() if camera is None else camera
    height = _check_size(width, vertical_fov_deg)
    theta = column_azimuths(width, yaw)
    tan_el = row_tangents(height, vertical_fov_deg)
    color, t = render_views(
        world, x, y, camera.mount_height_m, np.cos(theta)[None], np.sin(theta)[None], tan_el
    )
    t = t[0]
    depth = t * np.sqrt(1 + tan_el * tan_el).astype(np.float32)[:, None]
    depth[(t < camera.min_depth_m) | (t > camera.max_depth_m)] = 0.0
    return Panorama(
        color[0],
        depth,
        float(x),
        float(y),
        float(yaw),
        width,
        height,
        float(vertical_fov_deg),
        camera.mount_height_m,
    )


def stitch(
    frames: list[Frame],
    width: int,
    yaw: float | None = None,
    vertical_fov_deg: float = DEFAULT_VERTICAL_FOV_DEG,
) -> Panorama:
    """Stitch level frames taken turning in place into a W-wide panorama.

    Works on any pinhole frames: each frame's own intrinsics and yaw place it;
    they are assumed level, rectified and sharing one optical centre (the
    panorama takes their mean position and height). Each panorama pixel samples
    every frame that sees it, bilinearly (depth: bilinearly on one surface, else
    the nearest pixel, so edges make no phantom depths), weighted by a feather
    falling off away from the frame's axis (_column_table); depth averages the frames
    with a return, converted to range along the panorama's ray, and is 0 where
    none has one. yaw defaults to the first frame's.
    """
    if not frames:
        raise ValueError("stitch needs at least one frame")
    height = _check_size(width, vertical_fov_deg)
    shapes = {f.color.shape for f in frames} | {(*f.depth_m.shape, 3) for f in frames}
    if len(shapes) != 1:
        raise ValueError(f"frames must share one image size, got {sorted(shapes)}")
    yaw = frames[0].yaw if yaw is None else float(yaw)
    colors = np.stack([f.color for f in frames])
    depths = np.stack([f.depth_m for f in frames]).astype(np.float32, copy=False)
    intr = np.array([(f.fx, f.fy, f.cx, f.cy) for f in frames], dtype=np.float64)
    theta = column_azimuths(width, yaw)
    tan_el = row_tangents(height, vertical_fov_deg)
    idx, u_f, inv_cos, weight = _column_table(theta, frames, intr)
    color = np.empty((height, width, 3), dtype=np.uint8)
    depth = np.empty((height, width), dtype=np.float32)
    _stitch_kernel(
        colors, depths, intr, idx, u_f, inv_cos, weight, tan_el, EDGE_TOLERANCE_PX, color, depth
    )
    return Panorama(
        color,
        depth,
        _mean([f.x for f in frames]),
        _mean([f.y for f in frames]),
        yaw,
        width,
        height,
        float(vertical_fov_deg),
        _mean([f.camera_height_m for f in frames]),
    )


def _mean(values) -> float:
    """The mean, and exactly the common value when all are equal (no rounding drift)."""
    return float(values[0]) if all(v == values[0] for v in values) else float(np.mean(values))


def _column_table(theta, frames, intr):
    """Per panorama column, the frames that blend into it: (W, K) frame index (-1 pad),
    frame column u, 1 / cos(angle off the frame's axis), feathering weight.

    The weight falls linearly from 1 on a frame's optical axis to 0 at the
    widest gap between neighbouring frames' headings (10 degrees for the
    paper's 36 frames), so each column cross-fades between the two frames that
    see it most centrally (least distortion and vignetting on a real lens), and
    costs two samples instead of six. A column no frame reaches that way (frames
    spread wider than their field of view) falls back to the distance to the
    frame's left or right edge.
    """
    yaws = np.array([f.yaw for f in frames])
    w_f = frames[0].color.shape[1]
    delta = wrap_angle(theta[:, None] - yaws[None, :])  # (W, F), positive = left of axis
    cos_d = np.cos(delta)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = intr[None, :, 2] - intr[None, :, 0] * np.tan(delta)
    seen = (cos_d > 1e-6) & (u >= -0.5) & (u <= w_f - 0.5)
    headings = np.sort(wrap_angle(yaws))
    gaps = np.diff(np.concatenate([headings, headings[:1] + 2 * math.pi]))
    band = 1.01 * float(gaps.max()) if len(frames) > 1 else math.pi
    w_axis = np.where(seen, np.maximum(0.0, 1.0 - np.abs(delta) / band), 0.0)
    w_edge = np.where(seen, np.minimum(u + 0.5, w_f - 0.5 - u) / (0.5 * w_f), 0.0)
    has_axis = (w_axis > 0).any(axis=1, keepdims=True)
    weight = np.where(has_axis, w_axis, w_edge)
    use = weight > 0
    k = max(1, int(use.sum(axis=1).max()))
    order = np.argsort(~use, axis=1, kind="stable")[:, :k]
    rows = np.arange(len(theta))[:, None]
    ok = use[rows, order]
    return (
        np.where(ok, order, -1).astype(np.int64),
        np.where(ok, u[rows, order], 0.0),
        np.where(ok, 1.0 / np.where(ok, cos_d[rows, order], 1.0), 0.0),
        np.where(ok, weight[rows, order], 0.0),
    )


@njit(cache=True, parallel=True, nogil=True)
def _stitch_kernel(colors, depths, intr, idx, u_f, inv_cos, weight, tan_el, edge_px, color, depth):
    _, h_f, w_f, _ = colors.shape
    height, width = depth.shape
    k_max = idx.shape[1]
    for v in prange(height):
        tau = tan_el[v]
        range_scale = math.sqrt(1.0 + tau * tau)
        for u in range(width):
            acc_r = 0.0
            acc_g = 0.0
            acc_b = 0.0
            acc_w = 0.0
            acc_d = 0.0
            acc_dw = 0.0
            for k in range(k_max):
                f = idx[u, k]
                if f < 0:
                    break
                vf = intr[f, 3] - intr[f, 1] * tau * inv_cos[u, k]
                if vf < -0.5 - edge_px or vf > h_f - 0.5 + edge_px:
                    continue
                uf = min(max(u_f[u, k], 0.0), w_f - 1.0)
                vf = min(max(vf, 0.0), h_f - 1.0)
                c0 = min(int(uf), w_f - 2)
                r0 = min(int(vf), h_f - 2)
                a = uf - c0
                b = vf - r0
                w00 = (1 - a) * (1 - b)
                w01 = a * (1 - b)
                w10 = (1 - a) * b
                w11 = a * b
                w = weight[u, k]
                acc_r += w * (
                    w00 * colors[f, r0, c0, 0]
                    + w01 * colors[f, r0, c0 + 1, 0]
                    + w10 * colors[f, r0 + 1, c0, 0]
                    + w11 * colors[f, r0 + 1, c0 + 1, 0]
                )
                acc_g += w * (
                    w00 * colors[f, r0, c0, 1]
                    + w01 * colors[f, r0, c0 + 1, 1]
                    + w10 * colors[f, r0 + 1, c0, 1]
                    + w11 * colors[f, r0 + 1, c0 + 1, 1]
                )
                acc_b += w * (
                    w00 * colors[f, r0, c0, 2]
                    + w01 * colors[f, r0, c0 + 1, 2]
                    + w10 * colors[f, r0 + 1, c0, 2]
                    + w11 * colors[f, r0 + 1, c0 + 1, 2]
                )
                acc_w += w
                d00 = depths[f, r0, c0]
                d01 = depths[f, r0, c0 + 1]
                d10 = depths[f, r0 + 1, c0]
                d11 = depths[f, r0 + 1, c0 + 1]
                lo = min(min(d00, d01), min(d10, d11))
                hi = max(max(d00, d01), max(d10, d11))
                if lo > 0.0 and hi - lo <= 0.05 + 0.05 * lo:
                    z = w00 * d00 + w01 * d01 + w10 * d10 + w11 * d11
                elif a < 0.5:
                    z = d00 if b < 0.5 else d10
                else:
                    z = d01 if b < 0.5 else d11
                if z > 0.0:
                    acc_d += w * z * range_scale * inv_cos[u, k]
                    acc_dw += w
            if acc_w > 0.0:
                color[v, u, 0] = np.uint8(min(255.0, acc_r / acc_w + 0.5))
                color[v, u, 1] = np.uint8(min(255.0, acc_g / acc_w + 0.5))
                color[v, u, 2] = np.uint8(min(255.0, acc_b / acc_w + 0.5))
            else:
                color[v, u, 0] = 0
                color[v, u, 1] = 0
                color[v, u, 2] = 0
            depth[v, u] = acc_d / acc_dw if acc_dw > 0.0 else 0.0


def encode_color_png(p: Panorama, compress_level: int = 6) -> bytes:
    """The colour image as an 8-bit RGB PNG."""
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(p.color, dtype=np.uint8)).save(
        buf, format="PNG", compress_level=compress_level
    )
    return buf.getvalue()


def encode_depth_png(p: Panorama, compress_level: int = 6) -> bytes:
    """The range image as a 16-bit greyscale PNG in millimetres, 0 = no return.

    Ranges round to the nearest millimetre; a range beyond 65.535 m (none from
    a 4.5 m sensor) is stored as 0, no return, rather than a wrong value.
    """
    mm = np.rint(np.asarray(p.depth_m, dtype=np.float64) * DEPTH_SCALE)
    mm[~np.isfinite(mm) | (mm < 0) | (mm > 65535)] = 0
    buf = io.BytesIO()
    Image.fromarray(mm.astype(np.uint16)).save(buf, format="PNG", compress_level=compress_level)
    return buf.getvalue()


def decode_color_png(data: bytes) -> np.ndarray:
    """uint8 (H, W, 3) from an RGB PNG."""
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def decode_depth_png(data: bytes) -> np.ndarray:
    """float32 (H, W) metres from a 16-bit millimetre PNG (0 stays 0, no return)."""
    image = Image.open(io.BytesIO(data))
    mm = np.asarray(image).astype(np.uint16) if image.mode.startswith("I") else None
    if mm is None:
        raise ValueError(f"depth PNG must be 16-bit greyscale, got mode {image.mode}")
    return (mm.astype(np.float32) / np.float32(DEPTH_SCALE)).astype(np.float32)
