"""Cylindrical panoramas: the SPEC 3 geometry, stitching against direct rendering, PNGs."""

from __future__ import annotations

import dataclasses
import io
import math

import numpy as np
import pytest
from PIL import Image

from server.robots.camera import Camera, capture_frames, render_frames
from server.robots.stitch import (
    Panorama,
    column_azimuths,
    decode_color_png,
    decode_depth_png,
    encode_color_png,
    encode_depth_png,
    panorama_height,
    render_panorama,
    row_tangents,
    stitch,
)
from server.worlds.builtin import builtin_world
from server.worlds.posters import FACE_WEST, Poster

W = 2048


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float(10 * np.log10(255.0**2 / mse))


def block_mean(a: np.ndarray, k: int = 4) -> np.ndarray:
    h, w = a.shape[0] - a.shape[0] % k, a.shape[1] - a.shape[1] % k
    return a[:h, :w].astype(np.float64).reshape(h // k, k, w // k, k, -1).mean(axis=(1, 3))


def red_poster() -> Poster:
    """A red 0.4 x 0.4 m square on the east wall (x = 2) of the box room, centred at
    y = 0, z = 0.5: straight ahead of a camera at the origin facing +x."""
    texture = np.zeros((80, 80, 3), dtype=np.uint8)
    texture[:] = (255, 0, 0)
    return Poster(FACE_WEST, 2.0, 0.0, 0.4, 0.3, 0.4, texture, "RED")


def test_panorama_sizes():
    assert panorama_height(2048) == 270
    assert panorama_height(8229) == 1085
    p = render_panorama(builtin_world("lab"), -2.0, 0.0, 0.0, 512)
    assert (p.width, p.height) == (512, 68)
    assert p.color.shape == (68, 512, 3) and p.color.dtype == np.uint8
    assert p.depth_m.shape == (68, 512) and p.depth_m.dtype == np.float32
    assert (p.vertical_fov_deg, p.camera_height_m) == (45.0, 0.5)


def test_column_azimuths_follow_spec_3():
    theta = column_azimuths(4, 0.0)
    # theta = yaw + pi - 2 pi (u + 0.5) / W: left edge looks behind-left, centre ahead.
    assert theta == pytest.approx(np.array([0.75, 0.25, -0.25, -0.75]) * math.pi)
    tan_el = row_tangents(270)
    assert tan_el[0] == pytest.approx(math.tan(math.radians(22.5)) * (1 - 1 / 270))
    assert tan_el == pytest.approx(-tan_el[::-1])


@pytest.mark.parametrize("use_stitch", [False, True])
def test_centre_column_faces_the_heading_and_right_is_the_robots_right(box_room, use_stitch):
    world = box_room(posters=(red_poster(),))
    mid_row = 135  # the horizon, z = 0.5 m: the poster's centre

    def red_columns(yaw):
        if use_stitch:
            p = stitch(capture_frames(world, 0.0, 0.0, yaw), W)
        else:
            p = render_panorama(world, 0.0, 0.0, yaw, W)
        row = p.color[mid_row].astype(int)
        return np.flatnonzero((row[:, 0] > 200) & (row[:, 1] < 60) & (row[:, 2] < 60))

    ahead = red_columns(0.0)
    assert abs(ahead.mean() - (W / 2 - 0.5)) < 1.5
    # Heading north, the east wall is on the robot's right: three quarters across.
    right = red_columns(math.pi / 2)
    assert abs(right.mean() - (3 * W / 4 - 0.5)) < 1.5


def test_direct_panorama_depth_is_the_range_along_each_ray(box_room):
    p = render_panorama(box_room(), 0.0, 0.0, 0.0, W)
    theta = column_azimuths(W, 0.0)
    tan_el = row_tangents(p.height)
    for v, u in ((135, 1024), (20, 1100), (250, 900), (135, 1500)):
        c, s = math.cos(theta[u]), math.sin(theta[u])
        horizontal = min(2.0 / abs(c) if c else math.inf, 2.0 / abs(s) if s else math.inf)
        if tan_el[v] < 0:  # a floor pixel ends at z = 0 if that comes first
            horizontal = min(horizontal, 0.5 / -tan_el[v])
        expected = horizontal * math.sqrt(1 + tan_el[v] ** 2)
        assert p.depth_m[v, u] == pytest.approx(expected, abs=1e-4)


VIEWS = [("hallway", 0, math.pi / 2), ("lab", 1, 0.0), ("office", 1, 0.3)]


@pytest.mark.parametrize(("name", "start", "yaw"), VIEWS)
def test_stitched_panorama_matches_the_direct_rendering(name, start, yaw):
    """Stitching the 36 frames at W = 2048 against rendering the panorama directly.

    Measured (this commit, noise-free): colour PSNR 26.7-29.8 dB; after 4 x 4
    block means 35.0-38.0 dB; depth on pixels with a return in both: median
    under 0.01 mm, 99th percentile under 0.25 mm, under 0.05 % of pixels off by
    more than 5 cm (all at depth edges, where a pixel straddles two surfaces);
    pixels with a return in one and not the other under 4 %.

    Why colour PSNR is bounded near 28 dB: both images point-sample textures
    finer than their pixels (5 mm poster texels, 1 cm floor speckle; at
    W = 2048 a pixel spans 3 mm per metre of range), the direct render once per
    panorama pixel, the stitch bilinearly from 640-px frames 1.9x finer, so the
    two alias differently and the difference is the texture's fine detail.
    Block means remove that and keep registration: a one-column shift of the
    stitched image drops the block-mean PSNR to 30.8 dB, half a column to
    32.0 dB. Thresholds: 25 dB raw (1-px shift: 21.3 dB), 33 dB block mean.
    Depth: 1 mm median, 2 mm 99th percentile, 0.5 % beyond 5 cm. The returns
    differ where the gates differ: frames gate z-depth per frame, the direct
    render gates the distance along the column's heading, so pixels near
    0.5 m or 4.5 m change sides: 5 %.
    """
    world = builtin_world(name)
    x, y = world.starts[start]
    p = stitch(capture_frames(world, x, y, yaw), W)
    q = render_panorama(world, x, y, yaw, W)
    assert (p.x, p.y, p.yaw, p.width, p.height) == (x, y, yaw, W, q.height)
    assert psnr(p.color, q.color) >= 25.0
    assert psnr(block_mean(p.color), block_mean(q.color)) >= 33.0
    both = (p.depth_m > 0) & (q.depth_m > 0)
    error = np.abs(p.depth_m - q.depth_m)[both]
    assert np.median(error) < 0.001
    assert np.percentile(error, 99) < 0.002
    assert np.mean(error > 0.05) < 0.005
    assert np.mean((p.depth_m > 0) != (q.depth_m > 0)) < 0.05


def test_a_one_column_misregistration_fails_the_block_mean_threshold():
    world = builtin_world("office")
    x, y = world.starts[1]
    p = stitch(capture_frames(world, x, y, 0.3), W)
    q = render_panorama(world, x, y, 0.3, W)
    shifted = np.roll(p.color, 1, axis=1)
    assert psnr(block_mean(shifted), block_mean(q.color)) < 33.0


def test_stitch_uses_each_frames_own_intrinsics_and_yaw():
    """Frames as from a real camera: an off-centre principal point (cropped images) and
    headings 10 degrees +- 2 apart. Measured: PSNR 28.6 dB, block mean 36.4 dB."""
    world = builtin_world("hallway")
    x, y = world.starts[0]
    rng = np.random.default_rng(4)
    yaws = math.pi / 2 + np.radians(10 * np.arange(36) + rng.uniform(-2, 2, 36))
    frames = [
        dataclasses.replace(
            f,
            color=f.color[1:, 30:610],
            depth_m=f.depth_m[1:, 30:610],
            cx=f.cx - 30,
            cy=f.cy - 1,
            scan_row=None,
            scan_row_depth_m=None,
        )
        for f in render_frames(world, x, y, yaws, Camera())
    ]
    p = stitch(frames, W, yaw=math.pi / 2)
    q = render_panorama(world, x, y, math.pi / 2, W)
    assert psnr(p.color, q.color) >= 25.0
    assert psnr(block_mean(p.color), block_mean(q.color)) >= 33.0
    both = (p.depth_m > 0) & (q.depth_m > 0)
    assert np.percentile(np.abs(p.depth_m - q.depth_m)[both], 99) < 0.002


def test_no_return_is_zero_depth_in_the_panorama(box_room):
    """In a 12 m long room the far wall (6 m) is beyond range: 0 there, walls near."""
    world = box_room(half_x_m=6.0)
    p = stitch(capture_frames(world, 0.0, 0.0, 0.0), W)
    horizon = p.height // 2
    assert p.depth_m[horizon, W // 2] == 0.0  # ahead: the x = 6 wall
    assert p.depth_m[horizon, 3 * W // 4] == pytest.approx(2.0, abs=0.002)  # right: y = -2
    assert p.color[horizon, W // 2].any()


def test_stitch_rejects_mixed_frame_sizes(box_room):
    frames = capture_frames(box_room(), 0.0, 0.0, 0.0, count=2)
    small = dataclasses.replace(frames[1], color=frames[1].color[:, :320])
    with pytest.raises(ValueError, match="share one image size"):
        stitch([frames[0], small], W)


def test_png_round_trips(box_room):
    p = render_panorama(builtin_world("lab"), -2.0, 0.0, 0.0, 512)
    color_png = encode_color_png(p)
    assert Image.open(io.BytesIO(color_png)).mode == "RGB"
    assert (decode_color_png(color_png) == p.color).all()
    depth_png = encode_depth_png(p)
    image = Image.open(io.BytesIO(depth_png))
    assert image.mode.startswith("I") and np.asarray(image).max() > 255  # 16-bit
    depth = decode_depth_png(depth_png)
    mm = np.rint(p.depth_m.astype(np.float64) * 1000)
    assert (np.rint(depth.astype(np.float64) * 1000) == mm).all()  # millimetre exact
    assert ((depth == 0) == (p.depth_m == 0)).all()
    assert np.abs(depth - p.depth_m).max() <= 0.0005 + 1e-6


def test_depth_png_edge_values():
    depth = np.array([[0.0, 0.0004, 0.0006, 65.535, 70.0, np.inf]], dtype=np.float32)
    p = Panorama(np.zeros((1, 6, 3), np.uint8), depth, 0.0, 0.0, 0.0, 6, 1, 45.0, 0.5)
    back = decode_depth_png(encode_depth_png(p))
    assert back[0].tolist() == pytest.approx([0.0, 0.0, 0.001, 65.535, 0.0, 0.0])


def test_metadata_names_the_depth_convention(box_room):
    p = render_panorama(box_room(), 0.0, 0.0, 0.0, 64)
    meta = p.metadata()
    assert meta["depth_scale"] == 1000 and meta["depth_kind"] == "range"
    assert (meta["width"], meta["height"], meta["vertical_fov_deg"]) == (64, 8, 45.0)
