"""Frame rate of the viewer in headless Chromium, with a mission's panoramas all loaded.

    python -m server.bench.viewer --data-dir DIR [--panoramas 150] [--voxel 0.08] [--json]

Serves DIR in this process (uvicorn and viser on free ports), takes the newest mission with
at least --panoramas panoramas (or runs one: office, 5 sim robots, W = 1024), waits until
the scene holds every panorama's cloud and the browser has received it all, then counts
animation frames while the mouse orbits the camera (so every frame is rendered).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from server.api.inprocess import InProcessServer
from server.bench.harness import launch_chromium, optional

WEBGL_ARGS = ("--enable-unsafe-swiftshader",)
"""SwiftShader (software WebGL) is what headless Chromium 156 picks by itself; the flag
keeps later releases from refusing it."""
COUNT_FRAMES_JS = """async (seconds) => {
  let frames = 0;
  const start = performance.now();
  const intervals = [];
  let last = start;
  await new Promise((done) => {
    const tick = (now) => {
      frames += 1;
      intervals.push(now - last);
      last = now;
      if (now - start < seconds * 1000) requestAnimationFrame(tick); else done();
    };
    requestAnimationFrame(tick);
  });
  intervals.sort((a, b) => a - b);
  return {frames, seconds: (last - start) / 1000,
          p95_ms: intervals[Math.floor(intervals.length * 0.95)] || null};
}"""


def ensure_mission(client, panoramas: int, world: str, robots: int, width: int) -> int:
    """The newest mission with at least `panoramas` panoramas, run first if there is none."""
    for m in reversed(client.get("/api/missions").json()):
        if m["panorama_count"] >= panoramas:
            return m["id"]
    body = {
        "name": f"viewer bench {panoramas}",
        "world": world,
        "planner": "angle",
        "robots": [{"name": f"r{i + 1}", "kind": "sim"} for i in range(robots)],
        "panorama_width": width,
        "max_panoramas": panoramas,
    }
    mission_id = client.post("/api/missions", json=body).json()["id"]
    client.post(f"/api/missions/{mission_id}/start")
    while (m := client.get(f"/api/missions/{mission_id}").json())["status"] == "running":
        time.sleep(2)
    if m["panorama_count"] < panoramas:
        raise SystemExit(f"mission {mission_id} stopped at {m['panorama_count']} panoramas")
    return mission_id


def orbit_fps(page, seconds: float) -> dict:
    """Frames counted while the mouse drags the camera round (each move asks for a frame)."""
    page.mouse.move(640, 400)
    page.mouse.down()
    page.evaluate(
        f"(s) => {{ window.vantageFps = null; ({COUNT_FRAMES_JS})(s)"
        ".then((r) => { window.vantageFps = r; }); }",
        seconds,
    )
    step = 0
    while (orbit := page.evaluate("window.vantageFps")) is None:
        page.mouse.move(640 + 200 * ((step % 40) / 40 - 0.5), 400 + 30 * ((step % 7) - 3))
        page.wait_for_timeout(50)
        step += 1
    page.mouse.up()
    return orbit


def empty_scene_fps(browser, seconds: float) -> float:
    """The same measurement on an empty viser scene: what this machine gives right now."""
    import viser

    empty = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(f"http://127.0.0.1:{empty.get_port()}/")
        page.wait_for_timeout(3000)
        orbit = orbit_fps(page, seconds)
        page.close()
    finally:
        empty.stop()
    return round(orbit["frames"] / orbit["seconds"], 2)


def measure(url: str, seconds: float, screenshot: Path | None, describe=dict) -> dict:
    """Frame rates of the page at url; describe() -> dict is added while it is open."""
    sync_playwright = optional("playwright.sync_api").sync_playwright

    with sync_playwright() as p:
        browser = launch_chromium(p, WEBGL_ARGS)
        baseline = empty_scene_fps(browser, min(seconds, 5.0))
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        received = {"frames": 0, "bytes": 0, "last": time.monotonic()}

        def on_frame(payload) -> None:
            received["frames"] += 1
            received["bytes"] += len(payload)
            received["last"] = time.monotonic()

        page.on("websocket", lambda ws: ws.on("framereceived", on_frame))
        t0 = time.monotonic()
        page.goto(url)
        while time.monotonic() - received["last"] < 3.0 or received["frames"] == 0:
            page.wait_for_timeout(250)
            if time.monotonic() - t0 > 600:
                raise SystemExit("the browser was still receiving the scene after 600 s")
        loaded_s = received["last"] - t0
        warm_up = orbit_fps(page, 5)  # first frames upload buffers and compile shaders
        idle = page.evaluate(COUNT_FRAMES_JS, 3)
        orbit = orbit_fps(page, seconds)
        if screenshot:
            page.screenshot(path=str(screenshot))
        described = describe()
        browser.close()
    return {
        **described,
        "scene_loaded_seconds": round(loaded_s, 1),
        "bytes_received": received["bytes"],
        "fps_orbiting": round(orbit["frames"] / orbit["seconds"], 2),
        "frame_p95_ms_orbiting": orbit["p95_ms"],
        "fps_idle": round(idle["frames"] / idle["seconds"], 2),
        "fps_warm_up": round(warm_up["frames"] / warm_up["seconds"], 2),
        "fps_orbiting_empty_scene": baseline,
    }


FIRST_FRAME_JS = """() => [...document.querySelectorAll('canvas')]
  .some(c => c.width > 0 && c.height > 0)"""


def first_frames(console_url: str, mission_id: int, runs: int) -> dict:
    """Seconds from clicking the console's "3D view" tab to the frame's first scene frame
    (its socket has delivered scene messages and its canvas is drawn), fresh contexts."""
    sync_playwright = optional("playwright.sync_api").sync_playwright
    seconds = []
    with sync_playwright() as p:
        browser = launch_chromium(p, WEBGL_ARGS)
        for _ in range(runs + 1):  # the first run warms the server's caches: not counted
            context = browser.new_context(viewport={"width": 1280, "height": 800})
            page = context.new_page()
            page.goto(f"{console_url}/#/missions/{mission_id}")
            page.wait_for_selector("#tab-viewer")
            scene = {"frames": 0}

            def count(ws, scene=scene) -> None:
                if "/viewer/" in ws.url:
                    ws.on("framereceived", lambda _: scene.update(frames=scene["frames"] + 1))

            page.on("websocket", count)
            t0 = time.monotonic()
            page.click("#tab-viewer")
            frame = page.wait_for_selector("#viewer-frame").content_frame()
            frame.wait_for_function(FIRST_FRAME_JS, timeout=60_000)
            while scene["frames"] == 0:
                page.wait_for_timeout(10)
            page.evaluate("() => new Promise(r => requestAnimationFrame(() => r()))")
            seconds.append(time.monotonic() - t0)
            context.close()
        browser.close()
    counted = sorted(seconds[1:])
    return {
        "runs": len(counted),
        "first_frame_median_s": round(counted[len(counted) // 2], 2),
        "first_frame_max_s": round(counted[-1], 2),
    }


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data-dir", type=Path, required=True)
    parser.add_argument("--panoramas", type=int, default=150)
    parser.add_argument("--world", default="office")
    parser.add_argument("--robots", type=int, default=5)
    parser.add_argument("--width", type=int, default=1024)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--voxel", type=float, default=0.08, help="cloud voxel edge, metres")
    parser.add_argument("--no-clouds", action="store_true", help="measure with clouds hidden")
    parser.add_argument("--screenshot", type=Path)
    parser.add_argument("--json", action="store_true")
    parser.add_argument(
        "--first-frame", type=int, metavar="RUNS",
        help="only time the console's 3D tab to its first frame, RUNS times",
    )  # fmt: skip
    args = parser.parse_args(argv)
    httpx = optional("httpx")
    optional("playwright.sync_api")  # before the mission runs, not after
    server = InProcessServer(args.data_dir).start()
    try:
        with httpx.Client(base_url=server.url, timeout=60) as client:
            mission_id = ensure_mission(client, args.panoramas, args.world, args.robots, args.width)
        viewer = server.viewer
        viewer.default_voxel_m = args.voxel
        if args.first_frame:
            report = {
                "mission": mission_id,
                **first_frames(server.url, mission_id, args.first_frame),
            }
            print(json.dumps(report) if args.json else report)
            return
        t0 = time.monotonic()

        def describe() -> dict:
            if not viewer.wait_idle(mission_id, 900):
                raise SystemExit("the viewer did not finish building the scene")
            drawing = viewer.views_of(mission_id)[-1].drawing
            drawing.set_all_clouds(not args.no_clouds)
            return {
                "mission": mission_id,
                "panoramas": len(drawing.snapshot.panoramas),
                "clouds": drawing.cloud_count(),
                "points": sum(len(h.points) for h in drawing._clouds.values()),
                "voxel_m": drawing.point_size_m,
                "clouds_shown": not args.no_clouds,
                "scene_nodes": len(drawing.node_names()),
                "scene_build_seconds": round(time.monotonic() - t0, 1),
            }

        # Through the API's proxy, as the console's frame opens it.
        url = f"{server.url}/viewer/missions/{mission_id}/"
        report = measure(url, args.seconds, args.screenshot, describe)
    finally:
        server.stop()
    print(json.dumps(report) if args.json else "\n".join(f"{k}: {v}" for k, v in report.items()))


if __name__ == "__main__":
    main()
