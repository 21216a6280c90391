"""Console benchmark: the page's first render and how fast live status reaches the page.

    python -m server.bench.console [--loads 10] [--cycles 6] [--time-scale 0.2]

Starts `vantage serve` on a free loopback port with a temporary data directory, drives
Debian's chromium with Playwright, and prints JSON:

- first render, over fresh browser contexts (cold cache, after one warm-up load that is
  not counted): first contentful paint, and the
  time until the mission list is rendered from GET /api/missions (the page's
  `vantage:missions-listed` performance mark), both from navigation start;
- live latency: while a simulated mission runs, the operator pauses and resumes it from the
  API; for every status and panorama event, the time from the event's server timestamp to
  the DOM showing it (a MutationObserver in the page), and, for status changes, from the
  HTTP action returning to the DOM. Browser and server read the same clock.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING

from server.bench.harness import ServeProcess, launch_chromium, optional

if TYPE_CHECKING:
    import httpx

MISSION = {
    "name": "console bench",
    "world": "lab",
    "planner": "angle",
    "robots": [{"name": "alpha"}, {"name": "bravo"}],
    "panorama_width": 256,
    "max_panoramas": 40,
}
# Page-side probes: every event frame with its arrival time, and when the DOM first shows
# each status text and each panorama thumbnail.
PROBES = """
window.__bench = {frames: [], statuses: [], panoramas: {}};
const NativeSocket = window.WebSocket;
window.WebSocket = class extends NativeSocket {
  constructor(...args) {
    super(...args);
    this.addEventListener("message", (m) => {
      try {
        const e = JSON.parse(m.data);
        __bench.frames.push({id: e.id, type: e.type, time: e.time, data: e.data, at: Date.now()});
      } catch {}
    });
  }
};
new MutationObserver(() => {
  const now = Date.now();
  const status = document.querySelector("#mission-status");
  const text = status ? status.textContent : null;
  const last = __bench.statuses[__bench.statuses.length - 1];
  if (text && (!last || last.text !== text)) __bench.statuses.push({text, at: now});
  for (const item of document.querySelectorAll("#gallery li[data-panorama-id]")) {
    const id = item.dataset.panoramaId;
    if (!(id in __bench.panoramas)) __bench.panoramas[id] = now;
  }
}).observe(document, {subtree: true, childList: true, characterData: true});
"""


def _server_ms(iso: str) -> float:
    t = datetime.fromisoformat(iso)
    if t.tzinfo is None:
        t = t.replace(tzinfo=UTC)
    return t.timestamp() * 1000


def _summary(values_ms: list[float]) -> dict:
    if not values_ms:
        return {"n": 0}
    ordered = sorted(values_ms)
    p95 = ordered[min(len(ordered) - 1, round(0.95 * (len(ordered) - 1)))]
    return {
        "n": len(ordered),
        "median_ms": round(statistics.median(ordered), 1),
        "p95_ms": round(p95, 1),
        "max_ms": round(ordered[-1], 1),
    }


def first_render(browser, url: str, loads: int) -> dict:
    paints, listed = [], []
    for load in range(loads + 1):
        context = browser.new_context(viewport={"width": 1280, "height": 800})
        page = context.new_page()
        page.goto(url)
        page.wait_for_function("performance.getEntriesByName('vantage:missions-listed').length")
        page.wait_for_function("performance.getEntriesByName('first-contentful-paint').length")
        timing = page.evaluate(
            """() => ({
                fcp: performance.getEntriesByName('first-contentful-paint')[0].startTime,
                listed: performance.getEntriesByName('vantage:missions-listed')[0].startTime,
            })"""
        )
        context.close()
        if load == 0:
            continue  # warm-up: the server's first requests after its start
        paints.append(timing["fcp"])
        listed.append(timing["listed"])
    return {"first_contentful_paint": _summary(paints), "mission_list_rendered": _summary(listed)}


def _pause_and_resume(page, client: httpx.Client, mid: int, cycles: int) -> list:
    """Start, pause and resume the mission from the API, waiting each time until the page
    shows the status; returns (status, wall ms when the HTTP call returned) per action."""
    actions = []
    for action, status in [("start", "running")] + [
        ("pause", "paused"),
        ("resume", "running"),
    ] * cycles:
        response = client.post(f"/api/missions/{mid}/{action}")
        if response.status_code != 200:
            break  # the mission completed meanwhile
        actions.append((status, time.time() * 1000))
        page.wait_for_function(
            f"__bench.statuses.length && __bench.statuses.at(-1).text === '{status}'",
            timeout=10_000,
        )
        time.sleep(1.5 if status == "running" else 0.5)
    client.post(f"/api/missions/{mid}/stop")
    page.wait_for_function(
        "['stopped', 'completed', 'failed'].includes(__bench.statuses.at(-1).text)", timeout=20_000
    )
    page.wait_for_timeout(500)
    return actions


def _latencies(probes: dict, actions: list) -> dict:
    """Event to DOM, HTTP return to DOM and event to socket, in ms, from the page's probes."""
    status_event, status_action, panorama_event, wire = [], [], [], []
    shown = list(probes["statuses"])
    frames = [f for f in probes["frames"] if f["id"] is not None and f["time"]]
    # Only events made after the first action: earlier ones are replays of stored events.
    live = [f for f in frames if _server_ms(f["time"]) >= actions[0][1] - 1000] if actions else []
    cursor = 0
    for frame in live:
        event_ms = _server_ms(frame["time"])
        wire.append(frame["at"] - event_ms)
        if frame["type"] == "status":
            text = frame["data"]["status"]
            match = next(
                (
                    i
                    for i in range(cursor, len(shown))
                    if shown[i]["text"] == text and shown[i]["at"] >= event_ms
                ),
                None,
            )
            if match is not None:
                status_event.append(shown[match]["at"] - event_ms)
                cursor = match + 1
        elif frame["type"] == "panorama":
            seen = probes["panoramas"].get(str(frame["data"]["id"]))
            if seen is not None:
                panorama_event.append(seen - event_ms)
    for status, returned_ms in actions:
        later = [s["at"] for s in shown if s["text"] == status and s["at"] >= returned_ms - 1000]
        if later:
            status_action.append(later[0] - returned_ms)
    return {
        "status_event_to_dom": _summary(status_event),
        "panorama_event_to_dom": _summary(panorama_event),
        "status_http_return_to_dom": _summary(status_action),
        "event_to_browser_socket": _summary(wire),
    }


def live_latency(browser, client: httpx.Client, url: str, cycles: int) -> dict:
    mission = client.post("/api/missions", json=MISSION).json()
    mid = mission["id"]
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    context.add_init_script(PROBES)
    page = context.new_page()
    page.goto(f"{url}/#/missions/{mid}")
    page.wait_for_function("document.querySelector('#stream-state')?.textContent === 'live'")
    actions = _pause_and_resume(page, client, mid, cycles)
    probes = page.evaluate("() => __bench")
    context.close()
    if os.environ.get("BENCH_DEBUG"):
        print(json.dumps(probes, indent=1)[:3000], actions, file=sys.stderr)
    return {"mission": mid, **_latencies(probes, actions)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--loads", type=int, default=10, help="page loads for first render")
    parser.add_argument("--cycles", type=int, default=6, help="pause/resume cycles")
    parser.add_argument("--time-scale", type=float, default=0.2, help="VANTAGE_SIM_TIME_SCALE")
    args = parser.parse_args(argv)
    httpx = optional("httpx")
    sync_playwright = optional("playwright.sync_api").sync_playwright

    with tempfile.TemporaryDirectory(prefix="vantage-console-bench-") as tmp:
        env = {"VANTAGE_SIM_TIME_SCALE": str(args.time_scale)}
        server = ServeProcess(Path(tmp), env).start()
        try:
            with (
                sync_playwright() as playwright,
                httpx.Client(base_url=server.url, timeout=60) as client,
            ):
                browser = launch_chromium(playwright)
                # One finished mission, so the list has something to render.
                client.post("/api/missions", json={**MISSION, "name": "listed"})
                result = {
                    "first_render": first_render(browser, server.url, args.loads),
                    "live": live_latency(browser, client, server.url, args.cycles),
                    "targets": {"first_render_ms": 1000, "live_status_ms": 500},
                    "load_average": os.getloadavg(),
                    "cpus": os.cpu_count(),
                }
                browser.close()
        finally:
            server.stop()
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
