"""The mission page's views in a real browser: the embedded viser view, tablet width,
keyboard use, and the live event stream when its connection drops."""

from __future__ import annotations

import re

import httpx
import pytest
from browser import TABLET, screenshot
from live_server import wait_status
from playwright.sync_api import expect

LAB = {
    "name": "lab views",
    "world": "lab",
    "planner": "frontier",
    "robots": [{"name": "alpha"}, {"name": "bravo"}],
    "panorama_width": 256,
    "max_panoramas": 3,
}


@pytest.fixture(scope="module")
def finished_mission(client) -> dict:
    """A small completed lab mission, for views that only read."""
    mission = client.post("/api/missions", json=LAB).json()
    assert client.post(f"/api/missions/{mission['id']}/start").status_code == 200
    return wait_status(client, mission["id"], {"completed"})


def test_viewer_iframe_connects(page, server, client, finished_mission):
    page.goto(f"{server.url}/#/missions/{finished_mission['id']}")
    page.click("#tab-viewer")
    info = client.get("/api/viewer").json()
    assert info["enabled"], "the test server runs with VANTAGE_ENABLE_VISER=1"
    if info["port"] is None:
        expect(page.locator("#panel-viewer")).to_contain_text("did not report its port")
        pytest.xfail("GET /api/viewer says enabled but gives no port (server-side fix pending)")
    frame = page.frame_locator("#viewer-frame")
    expect(frame.get_by_text("Connected", exact=True)).to_be_visible(timeout=60_000)
    viser = next(f for f in page.frames if f.url.startswith(f"http://127.0.0.1:{info['port']}"))
    drawn = viser.wait_for_function(
        """() => [...document.querySelectorAll('canvas')].some(c => c.width > 0 && c.height > 0)""",
        timeout=60_000,
    )
    assert drawn.json_value()
    # Software WebGL keeps the CPU busy: no waiting for the frame to be "stable".
    page.eval_on_selector("#viewer-frame", "frame => frame.scrollIntoView()")
    page.wait_for_timeout(1500)  # let the scene draw before the screenshot
    screenshot(page, "06-viewer")
    page.goto("about:blank")  # stop rendering it


def test_viewer_disabled_is_explained(page, server, finished_mission):
    page.route("**/api/viewer", lambda route: route.fulfill(json={"enabled": False, "port": None}))
    page.goto(f"{server.url}/#/missions/{finished_mission['id']}")
    page.click("#tab-viewer")
    expect(page.locator("#panel-viewer")).to_contain_text("The 3D viewer is off on this server")
    expect(page.locator("#viewer-frame")).to_have_count(0)


def test_tablet_width_has_no_sideways_scroll(browser, server, finished_mission):
    context = browser.new_context(viewport=TABLET)
    page = context.new_page()
    try:
        for route in ("#/", "#/new", f"#/missions/{finished_mission['id']}"):
            page.goto(f"{server.url}/{route}")
            page.wait_for_load_state("networkidle")
            overflow = page.evaluate(
                "() => document.documentElement.scrollWidth - document.documentElement.clientWidth"
            )
            assert overflow <= 0, f"{route} scrolls sideways by {overflow} px at 768 px"
        expect(page.locator("#gallery img.thumbnail")).to_have_count(3)
        expect(page.locator("#gallery-count")).to_have_text("3 panoramas")
        screenshot(page, "07-tablet-mission")
        # The gallery shows one robot's panoramas on request.
        panoramas = httpx.get(
            f"{server.url}/api/missions/{finished_mission['id']}/panoramas"
        ).json()
        alphas = sum(p["robot"] == "alpha" for p in panoramas)
        page.select_option("#gallery-robot", "alpha")
        expect(page.locator("#gallery img.thumbnail:visible")).to_have_count(alphas)
        expect(page.locator("#gallery-count")).to_have_text(f"{alphas} of 3 panoramas (alpha)")
    finally:
        context.close()


def test_keyboard_reaches_controls_and_tabs(page, server, client, finished_mission):
    page.goto(f"{server.url}/#/")
    missions = client.get("/api/missions").json()
    expect(page.locator("#mission-list li[data-mission-id]")).to_have_count(len(missions))
    screenshot(page, "01-mission-list")
    page.goto(f"{server.url}/#/missions/{finished_mission['id']}")
    expect(page.locator("#mission-status")).to_have_text("completed")
    # Every control is labelled: inputs have a <label>, buttons have text or aria-label.
    page.goto(f"{server.url}/#/new")
    expect(page.locator("#robot-0-name")).to_be_visible()
    unlabelled = page.evaluate(
        """() => [...document.querySelectorAll('input, select, button, a[href]')]
            .filter(el => el.offsetParent !== null)
            .filter(el => !(el.labels?.length || el.getAttribute('aria-label')
                            || el.textContent.trim()))
            .map(el => el.outerHTML.slice(0, 80))"""
    )
    assert unlabelled == []
    # Tabs: focus the first tab with the keyboard, arrow to the decision log.
    page.goto(f"{server.url}/#/missions/{finished_mission['id']}")
    page.focus("#tab-panoramas")
    page.keyboard.press("ArrowRight")
    expect(page.locator("#tab-decisions")).to_be_focused()
    expect(page.locator("#tab-decisions")).to_have_attribute("aria-selected", "true")
    expect(page.locator("#panel-decisions")).to_be_visible()
    expect(page.locator("#panel-panoramas")).to_be_hidden()
    page.keyboard.press("ArrowRight")
    expect(page.locator("#tab-reward")).to_be_focused()
    # Focus is visible: the focused tab has an outline.
    outline = page.eval_on_selector("#tab-reward", "el => getComputedStyle(el).outlineStyle")
    assert outline != "none"
    page.keyboard.press("Home")
    expect(page.locator("#tab-panoramas")).to_be_focused()
    expect(page.locator("#panel-panoramas")).to_be_visible()
    # Tab from the page's start reaches the mission list, the controls and the results.
    page.locator("body").focus()
    reached = set()
    for _ in range(30):
        page.keyboard.press("Tab")
        reached.add(
            page.evaluate("() => document.activeElement.id || document.activeElement.className")
        )
    assert {"new-mission-link", "mission-link", "archive-link", "tab-panoramas"} <= reached
    # Roving tabindex: only the selected tab is in the Tab order.
    assert "tab-decisions" not in reached


def test_events_reconnect_with_backoff_and_resume_after_the_last_event(page, server, client):
    """The stream is cut (as by a network drop): the page says so, reconnects after its
    backoff with ?after=<last event id>, and shows what happened meanwhile."""
    sockets, frames = [], []

    def relay(route):
        to_server = route.connect_to_server()  # the page's frames go on to the real server

        def forward(message):
            frames.append(message)
            route.send(message)

        to_server.on_message(forward)
        sockets.append(route)

    page.route_web_socket(re.compile(r"/api/missions/\d+/events"), relay)
    mission = client.post("/api/missions", json={**LAB, "max_panoramas": 4}).json()
    page.goto(f"{server.url}/#/missions/{mission['id']}")
    state = page.locator("#stream-state")
    expect(state).to_have_text("live")
    assert "after=0" in sockets[0].url
    for _ in range(200):  # the stored 'created' status event is replayed first
        if frames:
            break
        page.wait_for_timeout(50)
    assert frames, "no stored event was replayed"
    sockets[0].close(code=1012, reason="server restarting")
    expect(state).to_have_text(re.compile(r"connection lost, retrying in \d"))
    # Meanwhile another operator starts the mission; the page learns of it on reconnecting.
    assert client.post(f"/api/missions/{mission['id']}/start").status_code == 200
    expect(state).to_have_text("live")
    expect(page.locator(".notice.info")).to_contain_text("Live updates are back")
    assert len(sockets) == 2
    after = int(re.search(r"after=(\d+)", sockets[1].url).group(1))
    assert after > 0  # the id of the last event it had: the created status
    expect(page.locator("#mission-status")).to_have_text("completed", timeout=60_000)
    expect(page.locator("#gallery img.thumbnail")).to_have_count(4)
    expect(page.locator("#mission-termination")).to_contain_text("panorama budget reached")


def test_map_starts_can_be_placed_with_the_keyboard(page, server, client):
    lab = next(w for w in client.get("/api/worlds").json() if w["name"] == "lab")
    page.goto(f"{server.url}/#/new")
    page.select_option("#world-select", "lab")
    canvas = page.locator(".map-canvas")
    expect(canvas).to_be_visible()
    expect(page.locator(".map-note")).to_contain_text("lab:")
    canvas.focus()
    page.keyboard.press("Enter")  # robot 1 at the view's centre
    x0 = float(page.input_value("#robot-0-x"))
    y0 = float(page.input_value("#robot-0-y"))
    low_x, low_y = lab["origin"]
    size = lab["cols"] * lab["resolution_m"]
    assert low_x < x0 < low_x + size and low_y < y0 < low_y + size
    expect(page.locator("#robot-1-place")).to_have_attribute("aria-pressed", "true")
    page.keyboard.press("Enter")
    page.keyboard.press("Shift+ArrowUp")  # robot 2, 1 m north of the centre
    page.keyboard.press("ArrowRight")
    assert float(page.input_value("#robot-1-x")) == pytest.approx(x0 + 0.1, abs=0.011)
    assert float(page.input_value("#robot-1-y")) == pytest.approx(y0 + 1.0, abs=0.011)
    assert float(page.input_value("#robot-0-x")) == pytest.approx(x0)  # robot 1 stayed
