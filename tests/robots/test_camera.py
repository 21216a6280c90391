"""The simulated RGB-D camera in box rooms with known distances, and the planning scan."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from server.robots.camera import SCAN_BEAMS, Camera, capture_frames, planning_scan, render_frames
from server.worlds.posters import FACE_WEST, Poster

CAM = Camera()


def test_intrinsics_of_the_default_camera():
    assert (CAM.width_px, CAM.height_px) == (640, 480)
    assert CAM.fx == pytest.approx(320 / math.tan(math.radians(29)))
    assert CAM.fy == pytest.approx(240 / math.tan(math.radians(22.5)))
    assert (CAM.cx, CAM.cy) == (319.5, 239.5)


def test_centre_pixel_sees_the_wall_two_metres_ahead(box_room):
    """4 x 4 m room, camera at the centre facing +x: the wall x = 2 is 2 m away."""
    (frame,) = render_frames(box_room(), 0.0, 0.0, [0.0], CAM)
    assert frame.depth_m.shape == (480, 640) and frame.depth_m.dtype == np.float32
    assert frame.color.shape == (480, 640, 3) and frame.color.dtype == np.uint8
    assert frame.depth_m[240, 320] == pytest.approx(2.0, abs=0.01)
    assert frame.depth_m[239, 319] == pytest.approx(2.0, abs=1e-4)


def test_z_depth_is_constant_on_a_fronto_parallel_wall(box_room):
    (frame,) = render_frames(box_room(), 0.0, 0.0, [0.0], CAM)
    # Column 600 looks 25.9 degrees right, row 100 13.5 degrees up: still the x = 2 wall.
    assert frame.depth_m[100, 600] == pytest.approx(2.0, abs=1e-4)
    assert frame.depth_m[300, 40] == pytest.approx(2.0, abs=1e-4)
    # The ray's range is longer than its z-depth.
    a, b = (600 - CAM.cx) / CAM.fx, (100 - CAM.cy) / CAM.fy
    assert math.sqrt(1 + a * a + b * b) * 2.0 > 2.2


def test_floor_and_ceiling_pixels_at_their_distances(box_room):
    (frame,) = render_frames(box_room(), 0.0, 0.0, [0.0], CAM)
    for v in (420, 479):  # below the horizon, before the wall: the floor
        expected = CAM.mount_height_m / ((v - CAM.cy) / CAM.fy)
        assert expected < 2.0
        assert frame.depth_m[v, 320] == pytest.approx(expected, abs=1e-4)
    # A 1 m ceiling: the top rows meet it before the wall.
    (low,) = render_frames(box_room(wall_height_m=1.0), 0.0, 0.0, [0.0], CAM)
    v = 10
    expected = (1.0 - CAM.mount_height_m) / ((CAM.cy - v) / CAM.fy)
    assert low.depth_m[v, 320] == pytest.approx(expected, abs=1e-4)


def test_walls_in_other_directions(box_room):
    """Facing +y in a 6 x 4 m room: the wall is 2 m ahead; facing -x it is 3 m."""
    world = box_room(half_x_m=3.0)
    north, west = render_frames(world, 0.0, 0.0, [math.pi / 2, math.pi], CAM)
    assert north.depth_m[239, 319] == pytest.approx(2.0, abs=1e-4)
    assert west.depth_m[239, 319] == pytest.approx(3.0, abs=1e-4)


def test_depth_outside_the_range_is_no_return(box_room):
    world = box_room(half_x_m=6.0)
    near, far = render_frames(world, 5.7, 0.0, [0.0, math.pi], CAM)
    assert near.depth_m[239, 319] == 0.0  # 0.3 m: closer than 0.5
    assert far.depth_m[239, 319] == 0.0  # 11.7 m: beyond 4.5
    assert far.color[239, 319].any()  # the colour camera still sees it
    assert far.scan_row_depth_m[319] == pytest.approx(11.7, abs=1e-4)


def test_posters_face_the_viewer_unmirrored(box_room):
    """A poster on the wall ahead, red on its left half and blue on its right, as seen."""
    texture = np.zeros((80, 200, 3), dtype=np.uint8)
    texture[:, :100] = (255, 0, 0)
    texture[:, 100:] = (0, 0, 255)
    poster = Poster(FACE_WEST, 2.0, 0.0, 1.0, 0.3, 0.4, texture, "RB")
    (frame,) = render_frames(box_room(posters=(poster,)), 0.0, 0.0, [0.0], CAM)
    assert tuple(frame.color[240, 250]) == (255, 0, 0)
    assert tuple(frame.color[240, 390]) == (0, 0, 255)
    assert tuple(frame.color[240, 600]) != (0, 0, 255)  # off the poster: wall paint
    assert frame.depth_m[240, 250] == pytest.approx(2.0, abs=1e-4)


def test_capture_turns_counter_clockwise_in_ten_degree_steps(box_room):
    frames = capture_frames(box_room(), 0.3, -0.2, 3.0)
    assert len(frames) == 36
    yaws = np.array([f.yaw for f in frames])
    steps = (np.diff(yaws) + math.pi) % (2 * math.pi) - math.pi
    assert steps == pytest.approx(np.full(35, math.radians(10)))
    assert yaws[0] == pytest.approx(3.0)
    assert ((yaws >= -math.pi) & (yaws < math.pi)).all()
    f = frames[7]
    assert (f.x, f.y, f.camera_height_m) == (0.3, -0.2, 0.5)
    assert (f.fx, f.fy, f.cx, f.cy) == (CAM.fx, CAM.fy, CAM.cx, CAM.cy)


def test_depth_noise_is_seeded_gaussian(box_room):
    world = box_room()
    noisy_cam = Camera(depth_noise_m=0.03)
    clean = render_frames(world, 0.0, 0.0, [0.0], CAM)[0].depth_m
    a = render_frames(world, 0.0, 0.0, [0.0], noisy_cam, np.random.default_rng(1))[0].depth_m
    b = render_frames(world, 0.0, 0.0, [0.0], noisy_cam, np.random.default_rng(1))[0].depth_m
    c = render_frames(world, 0.0, 0.0, [0.0], noisy_cam, np.random.default_rng(2))[0].depth_m
    assert (a == b).all() and not (a == c).all()
    both = (a > 0) & (clean > 0)
    error = (a - clean)[both]
    assert error.std() == pytest.approx(0.03, rel=0.02)
    assert abs(error.mean()) < 1e-3


def test_camera_inside_a_wall_sees_nothing(box_room):
    (frame,) = render_frames(box_room(), 2.05, 0.0, [0.0], CAM)
    assert not frame.depth_m.any() and not frame.color.any()
    assert np.isnan(planning_scan([frame], beams=8)).all()


def true_box_range(x, y, angle, half_x, half_y):
    """Distance from (x, y) inside the box to its wall along the angle."""
    c, s = math.cos(angle), math.sin(angle)
    tx = ((half_x if c > 0 else -half_x) - x) / c if abs(c) > 1e-12 else math.inf
    ty = ((half_y if s > 0 else -half_y) - y) / s if abs(s) > 1e-12 else math.inf
    return min(tx, ty)


@pytest.mark.parametrize(("x", "y", "yaw0"), [(0.0, 0.0, 0.0), (0.7, -0.4, 0.3)])
def test_planning_scan_equals_the_distances_to_the_walls(box_room, x, y, yaw0):
    world = box_room()
    scan = planning_scan(capture_frames(world, x, y, yaw0))
    assert scan.shape == (SCAN_BEAMS,)
    angles = 2 * math.pi * np.arange(SCAN_BEAMS) / SCAN_BEAMS
    expected = np.array([true_box_range(x, y, a, 2.0, 2.0) for a in angles])
    assert np.isfinite(scan).all()
    assert np.abs(scan - expected).max() < 0.001  # measured 0.07 mm


def test_planning_scan_marks_far_as_inf_and_near_as_nan(box_room):
    """In a 12 x 1.6 m corridor at x = 5.7: the east wall is 0.3 m away (NaN), the west
    wall 11.7 m (inf: free to z_max); the side walls 0.8 m away are ranged."""
    world = box_room(half_x_m=6.0, half_y_m=0.8)
    frames = capture_frames(world, 5.7, 0.0, 0.0)
    scan = planning_scan(frames, beams=360)  # beam j at j degrees
    assert np.isnan(scan[0])
    assert scan[180] == math.inf
    assert scan[90] == pytest.approx(0.8, abs=0.005)
    assert scan[270] == pytest.approx(0.8, abs=0.005)


def test_planning_scan_from_real_frames_cannot_tell_far_from_near(box_room):
    """Without the simulator's unclipped row, a 0 is 'no reading' both ways: NaN."""
    world = box_room(half_x_m=6.0, half_y_m=0.8)
    frames = [
        dataclasses.replace(f, scan_row=None, scan_row_depth_m=None)
        for f in capture_frames(world, 5.7, 0.0, 0.0)
    ]
    scan = planning_scan(frames, beams=360)
    assert np.isnan(scan[0]) and np.isnan(scan[180])
    assert scan[90] == pytest.approx(0.8, abs=0.005)


def test_capture_is_deterministic_without_noise(box_room):
    world = box_room()
    a = capture_frames(world, 0.1, 0.2, 0.0, count=4)
    b = capture_frames(world, 0.1, 0.2, 0.0, count=4)
    for fa, fb in zip(a, b, strict=True):
        assert (fa.color == fb.color).all() and (fa.depth_m == fb.depth_m).all()
