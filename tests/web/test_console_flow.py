"""The operator's whole flow in a real browser: upload a map, create, run, pause, resume, stop,
look at the results and download the archive."""

from __future__ import annotations

import json
import re
import zipfile

import httpx
from browser import screenshot
from live_server import wait_status
from PIL import Image
from playwright.sync_api import expect

MAP_NAME = "house_web"


def click_world(page, world: dict, xy: tuple[float, float]) -> None:
    """Click the map preview at world metres xy.

    The preview has one pixel per cell, row 0 on top; the canvas shows the part of it given
    by its data-view-* attributes (image pixels), scaled to the canvas' box.
    """
    canvas = page.locator(".map-canvas")
    box = canvas.bounding_box()
    view = {k: float(canvas.get_attribute(f"data-view-{k}")) for k in ("x", "y", "width", "height")}
    res = world["resolution_m"]
    c = (xy[0] - world["origin"][0]) / res  # continuous column, 0 at the left edge
    r = world["rows"] - (xy[1] - world["origin"][1]) / res  # continuous row, 0 at the top
    page.mouse.click(
        box["x"] + (c - view["x"]) / view["width"] * box["width"],
        box["y"] + (r - view["y"]) / view["height"] * box["height"],
    )


def upload_house(page, house_map, name: str) -> None:
    yaml_path, image_path = house_map
    page.locator("#upload-box summary").click()
    page.fill("#upload-name", "")
    page.set_input_files("#upload-yaml", str(yaml_path))
    page.set_input_files("#upload-image", str(image_path))
    page.fill("#upload-name", name)
    page.click("#upload-map")
    expect(page.locator(".notice.info")).to_contain_text(f"Map {name} uploaded")
    expect(page.locator("#world-select")).to_have_value(name)


def test_operator_flow(page, server, client, house_map, tmp_path):
    page.goto(server.url)
    expect(page.locator("#server-state")).to_have_text("Server connected")
    before = client.get("/api/missions").json()
    expect(page.locator("#mission-list li[data-mission-id]")).to_have_count(len(before))

    page.click("#new-mission-link")
    expect(page.locator("#mission-form")).to_be_visible()
    upload_house(page, house_map, MAP_NAME)
    world = next(w for w in client.get("/api/worlds").json() if w["name"] == MAP_NAME)
    assert (world["rows"], world["cols"]) == (500, 500)

    # The rows default to the world's starts: one robot on each.
    rows = page.locator("#robot-rows .robot-row")
    expect(rows).to_have_count(len(world["starts"]))
    for index, xy in enumerate(world["starts"]):
        assert abs(float(page.input_value(f"#robot-{index}-x")) - xy[0]) < 1e-6
        assert abs(float(page.input_value(f"#robot-{index}-y")) - xy[1]) < 1e-6
    while rows.count() > 2:
        page.locator("#robot-rows .robot-row").last.locator(".danger").click()
    expect(rows).to_have_count(2)

    # Starts picked on the map: the world's first two default starts, which are reachable.
    starts = [tuple(world["starts"][0]), tuple(world["starts"][1])]
    expect(page.locator(".map-canvas")).to_be_visible()
    for index, xy in enumerate(starts):
        page.click(f"#robot-{index}-place")
        expect(page.locator(f"#robot-{index}-place")).to_have_attribute("aria-pressed", "true")
        click_world(page, world, xy)
        x = float(page.input_value(f"#robot-{index}-x"))
        y = float(page.input_value(f"#robot-{index}-y"))
        assert abs(x - xy[0]) <= 0.06 and abs(y - xy[1]) <= 0.06, (index, x, y, xy)
    page.fill("#mission-name", "house tour")
    page.check("input[name=planner][value=angle]")
    page.fill("#panorama-width", "256")
    page.fill("#max-panoramas", "30")
    # The upload's message closes itself after 6 s; close it now if it is still there.
    page.evaluate("() => document.querySelectorAll('#notices .notice').forEach(n => n.remove())")
    page.evaluate("window.scrollTo(0, 0)")
    screenshot(page, "02-new-mission", full_page=True)
    page.click("#create-mission")

    expect(page).to_have_url(re.compile(r"#/missions/\d+$"))
    mission_id = int(page.url.rsplit("/", 1)[1])
    mission = client.get(f"/api/missions/{mission_id}").json()
    assert mission["world"] == MAP_NAME and mission["planner"] == "angle"
    assert mission["panorama_width"] == 256 and mission["max_panoramas"] == 30
    for robot, xy in zip(mission["robots"], starts, strict=True):
        assert abs(robot["start"][0] - xy[0]) <= 0.06 and abs(robot["start"][1] - xy[1]) <= 0.06
    status = page.locator("#mission-status")
    expect(status).to_have_text("created")
    expect(page.locator("#action-pause")).to_be_disabled()

    page.click("#action-start")
    expect(status).to_have_text("running")
    expect(page.locator("#stream-state")).to_have_text("live")
    thumbnails = page.locator("#gallery img.thumbnail")
    expect(thumbnails.nth(3)).to_be_visible(timeout=60_000)
    expect(page.locator("#figure-panoramas")).not_to_have_text(re.compile(r"^0 "))
    screenshot(page, "03-running-mission")

    page.click("#action-pause")
    expect(status).to_have_text("paused")
    assert client.get(f"/api/missions/{mission_id}").json()["status"] == "paused"
    page.click("#action-resume")
    expect(status).to_have_text("running")
    page.click("#action-stop")
    expect(status).to_have_text("stopped")
    expect(page.locator("#mission-termination")).to_have_text("Ended: operator stop")
    final = wait_status(client, mission_id, {"stopped"})
    assert final["termination"] == "operator stop"

    # Every stored panorama is in the gallery, and the list shows the mission's end.
    panoramas = client.get(f"/api/missions/{mission_id}/panoramas").json()
    expect(thumbnails).to_have_count(len(panoramas))
    expect(page.locator("#figure-panoramas")).to_have_text(f"{len(panoramas)} / 30")
    entry = page.locator(f"#mission-list li[data-mission-id='{mission_id}']")
    expect(entry).to_contain_text("stopped")
    expect(entry).to_contain_text("operator stop")
    expect(entry).to_contain_text(f"{len(panoramas)} / 30 panoramas")

    # The full image opens on click, at its real size.
    thumbnails.first.click()
    dialog = page.locator("#panorama-dialog")
    expect(dialog).to_be_visible()
    natural = page.eval_on_selector("#panorama-dialog img", "img => img.naturalWidth")
    assert natural == 256
    page.keyboard.press("Escape")
    expect(dialog).to_be_hidden()

    # The archive: its size, then the download is a valid zip of this mission.
    link = page.locator("#archive-link")
    expect(page.locator("#archive-size")).to_have_text(re.compile(r"\(\d"))
    with page.expect_download() as download_info:
        link.click()
    path = tmp_path / "archive.zip"
    download_info.value.save_as(path)
    with zipfile.ZipFile(path) as archive:
        assert archive.testzip() is None
        captures = json.loads(archive.read("captures.json"))
        assert len(captures["captures"]) == len(panoramas)
        assert captures["termination"] == "operator stop"
    size = client.get(f"/api/missions/{mission_id}/archive/size").json()
    if size["exact"]:
        assert size["bytes"] == path.stat().st_size

    # Decision log: the page shows what the server recorded.
    page.click("#tab-decisions")
    decisions = client.get(f"/api/missions/{mission_id}/decisions").json()
    assert decisions
    expect(page.locator("#decision-log tbody tr")).to_have_count(len(decisions))
    newest = decisions[-1]
    first_row = page.locator("#decision-log tbody tr").first
    expect(first_row).to_contain_text(newest["robot"])
    if newest["goal"]:
        x, y = (_to_fixed(v) for v in newest["goal"])
        expect(first_row).to_contain_text(f"{x}, {y}")
    # Its note says why: the stop with its numbers, or the goal's phase and bar.
    if newest["termination"]:
        expect(first_row).to_contain_text(newest["stop_detail"] or newest["termination"])
    elif newest["phase"]:
        expect(first_row).to_contain_text(
            f"{newest['phase']}, worth ≥ {newest['threshold']:.0f} nats"
        )
    screenshot(page, "04-decision-log")

    page.click("#tab-reward")
    reward = page.locator("#reward-view canvas")
    expect(reward).to_be_visible()
    expect(page.locator("#panel-reward")).to_contain_text("CSQMI reward on the angle grid")
    source = page.eval_on_selector("#reward-image", "img => [img.naturalWidth, img.naturalHeight]")
    assert source == [500, 500]  # the server's image: one pixel per cell
    reward.scroll_into_view_if_needed()
    screenshot(page, "05-reward-surface")

    page.goto(f"{server.url}/#/")
    missions = client.get("/api/missions").json()
    expect(page.locator("#mission-list li[data-mission-id]")).to_have_count(len(missions))
    assert page.errors == []


def test_api_errors_are_shown_in_words(page, server, client, house_map):
    page.goto(f"{server.url}/#/new")
    yaml_path, _ = house_map
    page.locator("#upload-box summary").click()
    page.fill("#upload-name", "broken")
    page.set_input_files("#upload-yaml", str(yaml_path))
    page.set_input_files(
        "#upload-image",
        files=[{"name": "x.pgm", "mimeType": "image/x-portable-graymap", "buffer": b"P5 nonsense"}],
    )
    page.click("#upload-map")
    error = page.locator(".notice.error")
    expect(error).to_contain_text("The map upload failed")
    expected = httpx.post(
        f"{server.url}/api/maps",
        data={"name": "broken"},
        files={"yaml": yaml_path.read_bytes(), "image": b"P5 nonsense"},
    )
    assert expected.status_code == 422
    expect(error).to_contain_text(expected.json()["detail"])
    assert all(w["name"] != "broken" for w in client.get("/api/worlds").json())


def test_a_refused_mission_is_explained(page, server, client):
    """A start inside a wall: the server's 422 detail is shown, and no mission is made."""
    before = len(client.get("/api/missions").json())
    page.goto(f"{server.url}/#/new")
    expect(page.locator("#world-select")).to_have_value("hallway")
    world = next(w for w in client.get("/api/worlds").json() if w["name"] == "hallway")
    page.fill("#robot-0-x", str(world["origin"][0]))  # the map's corner: outside the building
    page.fill("#robot-0-y", str(world["origin"][1]))
    page.locator("#robot-0-y").blur()
    page.fill("#panorama-width", "256")
    page.click("#create-mission")
    error = page.locator(".notice.error")
    expect(error).to_contain_text("The mission was not created: ")
    body = {
        "name": "x",
        "world": "hallway",
        "planner": "angle",
        "robots": [{"name": "alpha", "kind": "sim", "start": world["origin"]}],
    }
    refused = client.post("/api/missions", json=body)
    assert refused.status_code == 422
    expect(error).to_contain_text(refused.json()["detail"])
    expect(page).to_have_url(re.compile(r"#/new$"))
    assert len(client.get("/api/missions").json()) == before
    # The form's defaults fit the world (one robot on hallway's one start): a plain Create
    # works, and the last form's 422 does not follow the operator to the new mission.
    page.fill("#robot-0-x", str(world["starts"][0][0]))
    page.fill("#robot-0-y", str(world["starts"][0][1]))
    page.locator("#robot-0-y").blur()
    page.click("#create-mission")
    expect(page).to_have_url(re.compile(r"#/missions/\d+$"))
    expect(page.locator(".notice.error")).to_have_count(0)
    created = client.get(f"/api/missions/{int(page.url.rsplit('/', 1)[1])}").json()
    assert created["world"] == "hallway" and len(created["robots"]) == 1


def test_a_plain_create_fits_the_world(page, server, client):
    """Untouched, the form has one robot row per default start of the world, on it."""
    page.goto(f"{server.url}/#/new")
    expect(page.locator("#world-select")).to_have_value("hallway")
    expect(page.locator("#robot-rows .robot-row")).to_have_count(1)
    page.select_option("#world-select", "lab")
    lab = next(w for w in client.get("/api/worlds").json() if w["name"] == "lab")
    expect(page.locator("#robot-rows .robot-row")).to_have_count(len(lab["starts"]))
    assert float(page.input_value("#robot-1-x")) == lab["starts"][1][0]
    page.select_option("#world-select", "hallway")
    expect(page.locator("#robot-rows .robot-row")).to_have_count(1)
    page.fill("#panorama-width", "128")
    page.fill("#max-panoramas", "1")
    page.click("#create-mission")
    expect(page).to_have_url(re.compile(r"#/missions/\d+$"))
    expect(page.locator("#mission-status")).to_have_text("created")


def test_a_refused_action_is_explained(page, server, client):
    """Another operator stopped the mission: a late Start gets the server's 409 in words."""
    body = {"name": "raced", "world": "lab", "planner": "angle", "robots": [{"name": "alpha"}]}
    mission_id = client.post("/api/missions", json=body).json()["id"]
    page.goto(f"{server.url}/#/missions/{mission_id}")
    expect(page.locator("#mission-status")).to_have_text("created")
    assert client.post(f"/api/missions/{mission_id}/stop").status_code == 200
    expect(page.locator("#mission-status")).to_have_text("stopped")
    expect(page.locator("#action-start")).to_be_disabled()
    # As if the page had not heard of the stop yet: the button is enabled by hand and
    # clicked in the same script, so that no re-render from the live feed disables it again
    # in between (a fresh-clone run caught that: the click fell on a disabled button).
    page.eval_on_selector("#action-start", "button => { button.disabled = false; button.click(); }")
    refused = client.post(f"/api/missions/{mission_id}/start")
    assert refused.status_code == 409
    error = page.locator(".notice.error")
    expect(error).to_contain_text(f"Could not start the mission: {refused.json()['detail']}")


def _to_fixed(value: float, digits: int = 2) -> str:
    """JavaScript's Number.toFixed, which the console uses: a tie on the exact binary value
    rounds away from zero (6.125 -> "6.13"), where Python's format rounds it to even."""
    from decimal import ROUND_HALF_UP, Decimal

    text = str(Decimal(value).quantize(Decimal(1).scaleb(-digits), rounding=ROUND_HALF_UP))
    return text.removeprefix("-") if Decimal(text) == 0 else text


def test_capture_numbers_are_the_numbers_the_inputs_hold(page, server, client):
    """Chromium's number inputs take "1e3" as 1000 (parseInt read 1: a budget of 1 was made
    of it without a word); a budget that is not a whole number is refused by the form."""
    posts = []
    page.on(
        "request",
        lambda r: posts.append(r) if r.method == "POST" and r.url.endswith("/api/missions") else 0,
    )

    def create() -> dict:
        page.click("#create-mission")
        expect(page).to_have_url(re.compile(r"#/missions/\d+$"))
        return client.get(f"/api/missions/{int(page.url.rsplit('/', 1)[1])}").json()

    page.goto(f"{server.url}/#/new")
    expect(page.locator("#robot-0-x")).not_to_have_value("")  # on hallway's default start
    page.fill("#max-panoramas", "1e3")
    assert create()["max_panoramas"] == 1000

    page.goto(f"{server.url}/#/new")
    expect(page.locator("#robot-0-x")).not_to_have_value("")
    page.fill("#panorama-width", "1.28e2")
    for refused in ("2.5", "100001"):  # the server takes 1 to 100 000
        page.fill("#max-panoramas", refused)
        page.click("#create-mission")
        message = page.eval_on_selector("#max-panoramas", "input => input.validationMessage")
        assert message, f"the form refuses a budget of {refused} itself"
    page.fill("#max-panoramas", "2")
    created = create()
    assert (created["max_panoramas"], created["panorama_width"]) == (2, 128)
    assert len(posts) == 2, "no refused budget reached the server"


def no_start_map(tmp_path) -> tuple[str, bytes]:
    """A map whose free space (20 x 20 cm) no robot fits in: the server gives it no default
    start. Returns (its YAML, its PGM image)."""
    image = Image.new("L", (80, 60), 0)  # occupied
    image.paste(254, (30, 20, 34, 24))  # 4 x 4 free cells at 5 cm
    path = tmp_path / "cramped.pgm"
    image.save(path, format="PPM")  # an L image is written as binary PGM (P5)
    yaml_text = "image: cramped.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
    yaml_text += "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    return yaml_text, path.read_bytes()


def test_a_world_without_default_starts_keeps_no_start_of_the_last_world(
    page, server, client, tmp_path
):
    """From office (five rows on its starts) to an uploaded map with no default start: the
    rows keep their robots' names and kinds, and their starts are blank (office's stayed,
    and the server then refused a start the operator never typed)."""
    yaml_text, pgm = no_start_map(tmp_path)
    uploaded = client.post(
        "/api/maps",
        data={"name": "cramped_web"},
        files={"yaml": yaml_text.encode(), "image": pgm},
    )
    assert uploaded.status_code == 201, uploaded.text
    assert uploaded.json()["starts"] == []
    office = next(w for w in client.get("/api/worlds").json() if w["name"] == "office")
    page.goto(f"{server.url}/#/new")
    expect(page.locator("#world-select")).to_have_value("hallway")
    page.select_option("#world-select", "office")
    rows = page.locator("#robot-rows .robot-row")
    expect(rows).to_have_count(len(office["starts"]))
    expect(page.locator("#robot-4-x")).to_have_value(str(office["starts"][4][0]))
    page.fill("#robot-0-name", "scout")
    page.locator("#robot-0-name").blur()
    page.select_option("#robot-1-kind", "remote")

    page.select_option("#world-select", "cramped_web")
    expect(rows).to_have_count(len(office["starts"]))
    for index in range(len(office["starts"])):
        expect(page.locator(f"#robot-{index}-x")).to_have_value("")
        expect(page.locator(f"#robot-{index}-y")).to_have_value("")
    expect(page.locator(".map-note")).to_contain_text("no default start")
    expect(page.locator("#robot-0-name")).to_have_value("scout")
    expect(page.locator("#robot-1-kind")).to_have_value("remote")
    # Back on a world with starts, the rows take its starts again, names and kinds kept.
    page.select_option("#world-select", "hallway")
    expect(rows).to_have_count(1)
    expect(page.locator("#robot-0-x")).not_to_have_value("")
    expect(page.locator("#robot-0-name")).to_have_value("scout")
