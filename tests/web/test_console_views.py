"""The mission page's views in a real browser: the embedded viser view, tablet width,
keyboard use, and the live event stream when its connection drops."""

from __future__ import annotations

import re

import httpx
import pytest
from browser import DESKTOP, TABLET, open_frame, screenshot, unfold_panel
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


def test_two_pages_on_two_missions_each_frame_shows_and_acts_on_its_own(
    browser, server, client, finished_mission
):
    fresh = client.post("/api/missions", json={**LAB, "name": "fresh frame"}).json()
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    try:
        first, second = context.new_page(), context.new_page()
        first.goto(f"{server.url}/#/missions/{finished_mission['id']}")
        second.goto(f"{server.url}/#/missions/{fresh['id']}")
        frame_a, first_frame_s = open_frame(first, finished_mission["id"])
        frame_b, _ = open_frame(second, fresh["id"])
        print(f"embedded viewer: first frame {first_frame_s:.2f} s after the tab opened")
        assert first_frame_s < 15  # target 3 s (docs/console.md has the figures)
        # The legend is in the page, the panel folded in the frame until asked for.
        expect(first.locator("#viewer-legend-directions")).to_contain_text("E: seen from the east")
        expect(first.locator("#viewer-legend-quality")).to_contain_text("under 20 px")
        expect(frame_a.get_by_text("Wall colours", exact=True)).to_have_count(0)
        unfold_panel(frame_a)
        unfold_panel(frame_b)
        expect(frame_a.get_by_text("lab views on lab: completed")).to_be_visible()
        expect(frame_b.get_by_text("fresh frame on lab: created")).to_be_visible()
        # Buttons follow each frame's mission: all off for the completed one.
        for name in ("Start", "Pause", "Resume", "Stop"):
            expect(frame_a.get_by_role("button", name=name, exact=True)).to_be_disabled()
        expect(frame_b.get_by_role("button", name="Pause", exact=True)).to_be_disabled()
        frame_b.get_by_role("button", name="Stop", exact=True).click()
        expect(second.locator("#mission-status")).to_have_text("stopped")
        assert client.get(f"/api/missions/{fresh['id']}").json()["status"] == "stopped"
        assert client.get(f"/api/missions/{finished_mission['id']}").json()["status"] == "completed"
        expect(frame_b.get_by_role("button", name="Start", exact=True)).to_be_disabled()
        # The wall colour toggle: seen directions <-> best image resolution so far.
        frame_a.locator("input[value='seen directions']").first.click()
        frame_a.get_by_role("option", name="best image resolution so far").click()
        expect(frame_a.get_by_text("Walls by their best image so far")).to_be_visible()
        first.eval_on_selector("#viewer-frame", "frame => frame.scrollIntoView()")
        first.wait_for_timeout(1500)  # let the scene draw before the screenshot
        screenshot(first, "06-viewer")
    finally:
        context.close()


def test_quality_map_and_its_live_figure(page, server, client, finished_mission):
    mission_id = finished_mission["id"]
    quality = client.get(f"/api/missions/{mission_id}/quality").json()
    assert quality["panoramas"] == finished_mission["panorama_count"]
    page.goto(f"{server.url}/#/missions/{mission_id}")
    share = quality["share_seen_under_threshold"]
    expected = "–" if share is None else f"{100 * share:.1f} %"
    expect(page.locator("#figure-quality")).to_have_text(expected)
    page.click("#tab-quality")
    expect(page.locator("#quality-image")).to_be_visible()
    expect(page.locator("#quality-legend")).to_contain_text("under 20 px per 10 cm")
    expect(page.locator("#panel-quality")).to_contain_text(
        f"After {quality['panoramas']} panoramas"
    )
    # Red, green or grey walls are in the picture the page shows.
    colours = page.eval_on_selector(
        "#quality-image",
        """c => { const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
                  const seen = new Set();
                  for (let i = 0; i < d.length; i += 4) seen.add(`${d[i]},${d[i+1]},${d[i+2]}`);
                  return [...seen]; }""",
    )
    assert {"220,40,40", "40,170,70", "150,150,150"} & set(colours)
    screenshot(page, "08-quality-map")


def test_small_console_faults_are_fixed(page, server, client, finished_mission):
    """Newest panoramas first, the note column within 1280 px, the download's extras and
    their size."""
    mission_id = finished_mission["id"]
    page.goto(f"{server.url}/#/missions/{mission_id}")
    panoramas = client.get(f"/api/missions/{mission_id}/panoramas").json()
    newest = max(panoramas, key=lambda p: p["id"])
    expect(page.locator("#gallery li").first).to_have_attribute(
        "data-panorama-id", str(newest["id"])
    )
    link = page.locator("#archive-link")
    page.check("#archive-include-mcap")
    expect(link).to_have_attribute("href", f"/api/missions/{mission_id}/archive?include=mcap")
    page.check("#archive-include-e57")
    expect(link).to_have_attribute("href", f"/api/missions/{mission_id}/archive?include=mcap,e57")
    # The size shown follows the ticked extras (the server counts them exactly once built).
    plain = client.get(f"/api/missions/{mission_id}/archive/size").json()
    with_extras = client.get(
        f"/api/missions/{mission_id}/archive/size", params={"include": "mcap,e57"}
    ).json()
    assert with_extras["bytes"] > plain["bytes"]
    expect(link).to_have_attribute("data-bytes", str(with_extras["bytes"]), timeout=20_000)
    page.click("#tab-decisions")
    expect(page.locator("#decision-log tbody tr").first).to_be_visible()
    fits = page.eval_on_selector(
        "#decision-log", "t => t.scrollWidth <= t.parentElement.clientWidth + 1"
    )
    assert fits, "the decision log (with its note column) fits a 1280 px window"


def test_the_decision_note_says_why_a_robot_planned_at_half_its_clearance(
    page, server, finished_mission
):
    """A decision planned at half the clearance shows its ground note, a goal's after its
    phase and a stop's in brackets after its reason. No mission here has a robot the map
    shuts in, so the server's own decision records are served with a note added to each."""
    mission_id = finished_mission["id"]
    note = "shut in where it stands: no cell within 0.5 m is clear at 0.2 m clearance"
    served = []

    def with_note(route):
        response = route.fetch()
        decisions = response.json()
        assert decisions, "the finished mission has decisions"
        # And a stop, with its numbers, as a shut-in robot's may be.
        stop = {**decisions[0], "goal": None, "termination": "best reward below threshold"}
        decisions.append({**stop, "id": stop["id"] + 1000, "stop_detail": "9.1 nats"})
        for decision in decisions:
            decision["ground_detail"] = note
        served[:] = decisions
        route.fulfill(response=response, json=decisions)

    page.route(re.compile(rf"/api/missions/{mission_id}/decisions$"), with_note)
    page.goto(f"{server.url}/#/missions/{mission_id}")
    page.click("#tab-decisions")
    notes = page.locator("#decision-log tbody td.note-cell")
    expect(notes.first).to_be_visible()  # the log renders all its rows at once
    assert notes.count() == len(served) == 2
    texts = sorted(notes.all_inner_texts())
    stop = f"best reward below threshold: 9.1 nats ({note})"
    assert texts.count(stop) == 1
    goals = [t for t in texts if t != stop]
    assert len(goals) == len(served) - 1
    assert all(t == note or t.endswith(f", {note}") for t in goals), goals


def test_a_running_mission_keeps_its_figures_live(page, server, client):
    """The welcome text knows a mission runs; the archive size follows the panoramas; the
    elapsed time stands still while paused; the quality figure arrives with the panoramas."""
    body = {
        **LAB, "name": "live figures", "world": "office", "robots": [{"name": "alpha"}],
        "max_panoramas": 40, "panorama_width": 128,
    }  # fmt: skip
    mission_id = client.post("/api/missions", json=body).json()["id"]
    assert client.post(f"/api/missions/{mission_id}/start").status_code == 200
    page.goto(f"{server.url}/#/")
    expect(page.locator("#welcome")).to_contain_text("running now")
    expect(page.locator("#content")).not_to_contain_text("There are no missions yet")
    page.goto(f"{server.url}/#/missions/{mission_id}")
    size = page.locator("#archive-size")
    expect(page.locator("#figure-panoramas")).to_have_text(re.compile(r"^[1-9]"), timeout=60_000)
    expect(size).to_have_text(re.compile(r"\(about \d"))
    first_size = size.inner_text()
    expect(page.locator("#figure-panoramas")).to_have_text(re.compile(r"^[3-9]"), timeout=60_000)
    expect(size).not_to_have_text(first_size, timeout=10_000)  # asked again after panoramas
    expect(page.locator("#figure-quality")).to_have_text(re.compile(r"%"))
    page.click("#action-pause")
    expect(page.locator("#mission-status")).to_have_text("paused")
    paused_at = page.inner_text("#figure-elapsed")
    page.wait_for_timeout(2500)
    assert page.inner_text("#figure-elapsed") == paused_at  # pauses do not count
    page.click("#action-stop")
    expect(page.locator("#mission-status")).to_have_text("stopped")
    wait_status(client, mission_id, {"stopped"})
    exact = None
    for _ in range(60):
        exact = client.get(f"/api/missions/{mission_id}/archive/size").json()
        if exact["exact"]:
            break
        page.wait_for_timeout(500)
    assert exact["exact"]
    expect(page.locator("#archive-link")).to_have_attribute(
        "data-bytes", str(exact["bytes"]), timeout=20_000
    )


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
    # Tab from the page's start reaches the mission list, the controls and the results
    # (each listed mission is one stop: the session's server holds every test's missions).
    page.locator("body").focus()
    reached = set()
    for _ in range(30 + len(client.get("/api/missions").json())):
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
    # Robot 2's row starts on the world's second start: select it to place it by hand.
    page.click("#robot-1-place")
    expect(page.locator("#robot-1-place")).to_have_attribute("aria-pressed", "true")
    canvas.focus()
    page.keyboard.press("Enter")
    page.keyboard.press("Shift+ArrowUp")  # robot 2, 1 m north of the centre
    page.keyboard.press("ArrowRight")
    assert float(page.input_value("#robot-1-x")) == pytest.approx(x0 + 0.1, abs=0.011)
    assert float(page.input_value("#robot-1-y")) == pytest.approx(y0 + 1.0, abs=0.011)
    assert float(page.input_value("#robot-0-x")) == pytest.approx(x0)  # robot 1 stayed


def sideways(page) -> int:
    """How far the page scrolls sideways, px (0 when it fits the window)."""
    return page.evaluate(
        "() => document.documentElement.scrollWidth - document.documentElement.clientWidth"
    )


def test_a_long_mission_name_wraps_instead_of_scrolling_sideways(browser, server, client):
    """A 200-character name without a space (the API's limit) stays within 1280 and 768 px:
    the mission's heading wraps it, the list cuts it and tells it in full on hover."""
    name = "".join(f"Mission{i:03d}" for i in range(20))  # no space or hyphen to wrap at
    body = {"name": name, "world": "hallway", "planner": "angle", "robots": [{"name": "alpha"}]}
    mission_id = client.post("/api/missions", json=body).json()["id"]
    for viewport in (DESKTOP, TABLET):
        context = browser.new_context(viewport=viewport)
        page = context.new_page()
        try:
            entry = page.locator(f"#mission-list li[data-mission-id='{mission_id}'] .mission-name")
            title = page.locator("#mission-title")
            page.goto(f"{server.url}/#/")
            expect(entry).to_be_attached()
            assert sideways(page) <= 0, f"the list scrolls sideways at {viewport}"
            # The entry keeps its width (it was 2000 px in the 768 px row of entries), its
            # name cut: hovering shows it whole.
            assert entry.locator("xpath=ancestor::li").bounding_box()["width"] <= 300
            expect(entry).to_have_attribute("title", name)
            page.goto(f"{server.url}/#/missions/{mission_id}")
            expect(title).to_have_text(name)  # whole, on as many lines as it needs
            expect(page.locator("#stream-state")).to_have_text("live")  # the page is drawn
            assert sideways(page) <= 0, f"the mission page scrolls sideways at {viewport}"
            box = title.bounding_box()
            assert box["x"] + box["width"] <= viewport["width"]
        finally:
            context.close()


def test_a_mistyped_address_says_so_and_the_welcome_counts_once_listed(page, server, client):
    """An unknown address names what is not there (it showed "There are no missions yet"
    with missions listed); the welcome says nothing of the count before the list arrives."""
    body = {"name": "listed", "world": "hallway", "planner": "angle", "robots": [{"name": "a"}]}
    assert client.post("/api/missions", json=body).status_code == 201
    for address, text in (
        ("#/nope", "No such page: #/nope"),
        ("#/missions/abc", "No mission abc"),
        ("#/missions/-1", "No mission -1"),
        ("#/missions/99999999999999999999", "No mission 99999999999999999999"),
    ):
        page.goto("about:blank")
        page.goto(f"{server.url}/{address}")
        expect(page.locator("#server-state")).to_have_text("Server connected")  # listed
        expect(page.locator("#not-found")).to_contain_text(text)
        expect(page.locator("#content")).not_to_contain_text("no missions yet")
        assert page.title() == "Not found · Vantage"
    welcome = page.locator("#welcome")
    page.click(".brand a")
    expect(welcome).to_contain_text("Choose a mission on the left")

    held = []
    page.route("**/api/missions", lambda route: held.append(route))
    page.goto("about:blank")
    page.goto(f"{server.url}/#/")
    expect(welcome).to_contain_text("Loading the missions")
    for _ in range(200):  # the route's callback runs while Playwright waits
        if held:
            break
        page.wait_for_timeout(50)
    assert held, "the page asked for the list"
    held[0].continue_()
    page.unroute("**/api/missions")
    expect(welcome).to_contain_text("Choose a mission on the left")
