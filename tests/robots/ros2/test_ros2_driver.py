"""Nav2Driver against the Nav2 stand-in over real Zenoh sessions on loopback (no server)."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time

import numpy as np
import pytest

from server.robots.camera import SCAN_BEAMS, wrap_angle
from server.robots.client import GoalFailedError
from server.robots.ros2.config import Ros2Config
from server.robots.ros2.driver import Nav2Driver
from server.robots.ros2.link import LinkError, ZenohLink
from server.robots.stitch import column_azimuths, render_panorama

FAST = {"retry": {"initial_s": 0.05, "max_s": 0.4, "topic_timeout_s": 1.0}}


def config(**sections) -> Ros2Config:
    data = {**FAST, "camera": {"frames": 8}, **sections}
    return Ros2Config.model_validate(data)


async def driver_for(s, cfg=None, width=128) -> Nav2Driver:
    link = ZenohLink(f"tcp/127.0.0.1:{s.port}")
    await link.open_with_retry(0.05, 0.4)
    driver = Nav2Driver(link, cfg or config(), width)
    driver.attach()
    return driver


def run(coro, timeout_s=30):
    return asyncio.run(asyncio.wait_for(coro, timeout_s))


def test_drives_to_the_goal_and_reports_poses(standin):
    s = standin()
    reported = []

    async def main():
        d = await driver_for(s)
        x, y, _ = await d.current_pose()
        assert (x, y) == pytest.approx(s.pose()[:2], abs=1e-9)

        async def report(*pose):
            reported.append(pose)

        await d.drive([(x, y), (x + 1.0, y), (x + 1.0, y + 0.5)], report)
        d.link.close()

    run(main())
    x0, y0 = 0, 0
    gx, gy, gyaw = s.pose()
    x0, y0 = s.events[0][2].split(",")
    assert (gx, gy) == pytest.approx((float(x0), float(y0)), abs=1e-6)
    assert gyaw == pytest.approx(math.pi / 2, abs=1e-6)  # the last segment's heading
    assert len(reported) >= 2 and reported[-1][0] > reported[0][0] - 1e-9


def test_aborted_goal_raises_goal_failed(standin):
    s = standin()
    s.abort_goals = {1}

    async def main():
        d = await driver_for(s)
        x, y, _ = await d.current_pose()

        async def report(*pose):
            pass

        with pytest.raises(GoalFailedError, match="Nav2 aborted the goal"):
            await d.drive([(x, y), (x + 1.0, y)], report)
        d.link.close()

    run(main())


def test_capture_stitches_the_turn_like_the_direct_rendering(standin, lab):
    s = standin()

    async def main():
        d = await driver_for(s)
        c = await d.capture()
        d.link.close()
        return c

    c = run(main())
    spins = [e for e in s.events if e[1] == "spin"]
    assert len(spins) == 7 and float(spins[0][2]) == pytest.approx(2 * math.pi / 8, abs=1e-3)
    from server.robots.stitch import decode_depth_png

    depth = decode_depth_png(c.depth_png).astype(float)  # metres
    ref = render_panorama(lab, c.x, c.y, c.yaw, 128, s.camera).depth_m
    both = (depth > 0) & (ref > 0)
    assert both.mean() > 0.5
    # Frames turned by a real spin (8 rad/s, 10 ms ticks): within a few centimetres.
    assert np.median(np.abs(depth[both] - ref[both])) < 0.05
    finite = np.isfinite(c.ranges_m)
    assert finite.mean() > 0.5 and np.all(c.ranges_m[finite] <= 4.5)


def test_360_camera_pair_is_resampled_not_stitched(standin, lab):
    s = standin(panorama_width=256)

    async def main():
        d = await driver_for(s, config(camera={"mode": "panorama"}), width=128)
        c = await d.capture()
        d.link.close()
        return c

    c = run(main())
    from server.robots.stitch import decode_color_png, decode_depth_png

    assert not [e for e in s.events if e[1] == "spin"]  # no turning for a 360 camera
    full = render_panorama(lab, c.x, c.y, c.yaw, 256, s.camera)
    # Every other column and row of the 256 x 34 pair.
    rows = np.arange(c.height) * full.height // c.height
    assert (c.width, c.height) == (128, 17) and rows.tolist() == list(range(0, 34, 2))
    assert np.array_equal(decode_color_png(c.color_png), full.color[rows][:, ::2])
    ref = full.depth_m[rows][:, ::2].copy()
    ref[(ref < 0.5) | (ref > 4.5)] = 0  # the adapter gates the sensor's range, min/max_depth_m
    assert np.allclose(decode_depth_png(c.depth_png), ref, atol=0.0006)
    # Beam j reads the central row at the column whose centre azimuth is nearest to it
    # (beams on a multiple of 11.25 degrees fall between two columns at yaw 0: not asked).
    azimuths = column_azimuths(128, c.yaw)
    assert len(c.ranges_m) == SCAN_BEAMS
    for j in (j for j in range(0, SCAN_BEAMS, 7) if j % 45):
        u = np.argmin(np.abs(wrap_angle(azimuths - 2 * math.pi * j / SCAN_BEAMS)))
        expected = ref[17 // 2, u] if ref[17 // 2, u] > 0 else np.nan
        assert c.ranges_m[j] == pytest.approx(expected, abs=0.0005, nan_ok=True)  # whole mm


def test_cancelled_drive_cancels_the_nav2_goal_within_a_second(standin):
    s = standin(speed_mps=0.2)

    async def main():
        d = await driver_for(s)
        x, y, _ = await d.current_pose()

        async def report(*pose):
            pass

        task = asyncio.create_task(d.drive([(x, y), (x + 1.5, y)], report))
        await asyncio.sleep(0.5)
        t0 = time.monotonic()
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        d.link.close()
        return t0

    t0 = run(main())
    cancels = [t for t, what, _ in s.events if what == "cancel"]
    assert cancels and cancels[0] - t0 < 1.0


def test_missing_pose_topic_is_waited_for_with_a_message(standin, caplog):
    s = standin()
    s.publish_pose = False

    async def main():
        d = await driver_for(s)
        waiting = asyncio.create_task(d.current_pose())
        await asyncio.sleep(1.0)
        assert not waiting.done()
        s.publish_pose = True
        pose = await waiting
        d.link.close()
        return pose

    with caplog.at_level(logging.WARNING, "vantage.ros2"):
        pose = run(main())
    assert pose[:2] == pytest.approx(s.pose()[:2], abs=1e-6)
    messages = [r.getMessage() for r in caplog.records]
    assert any("waiting for the robot's pose on /amcl_pose: no pose" in m for m in messages)
    assert any("retrying in" in m for m in messages)
    assert not any(r.exc_info for r in caplog.records)


def test_wrong_frame_is_named_and_waited_out(standin, caplog):
    s = standin()
    s.pose_frame = "odom"

    async def main():
        d = await driver_for(s)
        waiting = asyncio.create_task(d.current_pose())
        await asyncio.sleep(0.8)
        assert not waiting.done()
        s.pose_frame = "map"
        await waiting
        d.link.close()

    with caplog.at_level(logging.WARNING, "vantage.ros2"):
        run(main())
    messages = [r.getMessage() for r in caplog.records]
    assert any("in frame 'odom', not the map frame 'map'" in m for m in messages)


def test_tf_pose_chains_map_odom_base(standin):
    s = standin(pose_source="tf")

    async def main():
        d = await driver_for(s, config(pose={"source": "tf"}))
        await asyncio.sleep(0.7)  # map -> odom comes every 0.5 s
        pose = await d.current_pose()
        d.link.close()
        return pose

    x, y, yaw = run(main())
    assert (x, y, yaw) == pytest.approx(s.pose(), abs=1e-6)


def test_router_missing_at_start_and_lost_during_a_goal(standin, caplog, lab):
    from live_server import free_port

    port = free_port()

    async def main():
        link = ZenohLink(f"tcp/127.0.0.1:{port}")
        opening = asyncio.create_task(link.open_with_retry(0.05, 0.4))
        await asyncio.sleep(0.6)
        assert not opening.done()
        s = standin(port=port, speed_mps=1.0)
        await opening
        d = Nav2Driver(link, config(), 128)
        d.attach()
        x, y, _ = await d.current_pose()

        async def report(*pose):
            pass

        task = asyncio.create_task(d.drive([(x, y), (x + 1.5, y)], report))
        await asyncio.sleep(0.4)
        s.cut()
        await asyncio.sleep(1.0)
        s.restore()
        await task  # the robot drove on; the result is asked for again
        link.close()
        return s

    with caplog.at_level(logging.WARNING, "vantage.ros2"):
        s = run(main())
    messages = [r.getMessage() for r in caplog.records]
    assert any(f"no Zenoh router at tcp/127.0.0.1:{port}" in m for m in messages)
    assert any("NavigateToPose result" in m and "retrying in" in m for m in messages)
    assert not any(r.exc_info for r in caplog.records)
    assert [e[2] for e in s.events if e[1] == "navigate_result"][-1] == "succeeded"


def test_missing_action_server_is_named_and_retried(standin, caplog):
    s = standin()
    cfg = config(actions={"navigate_to_pose": "/navigate_elsewhere", "reply_timeout_s": 0.2})

    async def main():
        d = await driver_for(s, cfg)
        x, y, _ = await d.current_pose()

        async def report(*pose):
            pass

        task = asyncio.create_task(d.drive([(x, y), (x + 1.0, y)], report))
        await asyncio.sleep(1.0)
        assert not task.done()
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        d.link.close()

    with caplog.at_level(logging.WARNING, "vantage.ros2"):
        run(main())
    messages = [r.getMessage() for r in caplog.records]
    expected = "NavigateToPose goal: no reply on navigate_elsewhere/_action/send_goal within 0.2 s"
    assert sum(expected in m and "retrying in" in m for m in messages) >= 2
    assert not [e for e in s.events if e[1] == "navigate"]


def test_unreadable_camera_frames_fail_the_goal_with_a_message(standin):
    s = standin()
    s.color_encoding = "yuv422"

    async def main():
        d = await driver_for(s)
        with pytest.raises(GoalFailedError, match="no panorama: colour encoding 'yuv422'"):
            await d.capture()
        d.link.close()

    run(main())


def test_a_query_that_ends_after_the_link_closed_is_refused_quietly(standin, caplog):
    """Closing the link while a query waits (an operator's stop while a goal is asked for):
    the query fails with LinkError, and its end, reported on a Zenoh thread after close,
    logs no traceback (it read the closed session)."""
    s = standin()

    async def main():
        link = ZenohLink(f"tcp/127.0.0.1:{s.port}")
        await link.open_with_retry(0.05, 0.4)
        assert link.connected()
        waiting = asyncio.create_task(link.call("nobody/answers/this", b"", timeout_s=0.5))
        await asyncio.sleep(0.1)
        link.close()
        assert not link.connected()
        with pytest.raises(LinkError, match="no reply on nobody/answers/this"):
            await waiting

    with caplog.at_level(logging.DEBUG):
        run(main(), timeout_s=10)
    assert not [r for r in caplog.records if r.exc_info or "callback error" in r.getMessage()]
