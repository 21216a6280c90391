"""With VANTAGE_API_KEY set, the page asks for the key on a 401, remembers it, and sends it on
HTTP (Authorization: Bearer) and on the event socket (?access_token=)."""

from __future__ import annotations

import zipfile

import httpx
import pytest
from browser import open_frame, unfold_panel
from live_server import ServerProcess
from playwright.sync_api import expect

KEY = "console-test-key"


@pytest.fixture(scope="module")
def keyed_server(tmp_path_factory):
    server = ServerProcess(tmp_path_factory.mktemp("keyed"), {"VANTAGE_API_KEY": KEY}).start()
    yield server
    server.stop()


def test_key_is_asked_for_remembered_and_used(browser, keyed_server):
    headers = {"Authorization": f"Bearer {KEY}"}
    body = {"name": "keyed", "world": "lab", "planner": "angle", "robots": [{"name": "alpha"}]}
    created = httpx.post(f"{keyed_server.url}/api/missions", json=body, headers=headers)
    assert created.status_code == 201
    mission_id = created.json()["id"]

    context = browser.new_context()
    page = context.new_page()
    try:
        page.goto(f"{keyed_server.url}/#/missions/{mission_id}")
        dialog = page.locator("#key-dialog")
        expect(dialog).to_be_visible()
        expect(dialog).to_contain_text("missing or wrong API key")
        page.fill("#key-input", "wrong-key")
        page.click("#key-dialog button[type=submit]")
        expect(dialog).to_be_visible()  # the retry got a 401 too: asked again

        page.fill("#key-input", KEY)
        page.check("#key-remember")
        page.click("#key-dialog button[type=submit]")
        expect(dialog).to_be_hidden()
        expect(page.locator("#mission-title")).to_have_text("keyed")
        expect(page.locator("#stream-state")).to_have_text("live")  # ?access_token= accepted
        expect(page.locator(f"#mission-list li[data-mission-id='{mission_id}']")).to_be_visible()
        assert page.evaluate("() => localStorage.getItem('vantage.apiKey')") == KEY

        # A new page of the same browser profile already has the key.
        second = context.new_page()
        second.goto(f"{keyed_server.url}/#/missions/{mission_id}")
        expect(second.locator("#mission-title")).to_have_text("keyed")
        expect(second.locator("#key-dialog")).to_be_hidden()

        # Actions and images go through the key too.
        second.click("#action-start")
        expect(second.locator("#mission-status")).to_have_text("running")
        expect(second.locator("#gallery img.thumbnail").first).to_be_visible(timeout=60_000)
        # The thumbnail's pixels arrive through the key (wait: visible comes before loaded).
        second.wait_for_function(
            "() => { const img = document.querySelector('#gallery img.thumbnail');"
            " return img !== null && img.complete && img.naturalWidth > 0; }",
            timeout=30_000,
        )
        second.click("#action-stop")
        expect(second.locator("#mission-status")).to_have_text("stopped")

        # The archive link carries the key itself, so the browser streams the zip to disk.
        with second.expect_download() as download:
            second.click("#archive-link")
        with zipfile.ZipFile(download.value.path()) as archive:
            assert "manifest.json" in archive.namelist()
    finally:
        context.close()


def test_without_the_key_a_visitor_sees_a_key_screen_and_cancel_sticks(browser, keyed_server):
    headers = {"Authorization": f"Bearer {KEY}"}
    body = {"name": "hidden", "world": "lab", "planner": "angle", "robots": [{"name": "alpha"}]}
    mission_id = httpx.post(f"{keyed_server.url}/api/missions", json=body, headers=headers)
    mission_id = mission_id.json()["id"]
    context = browser.new_context()
    page = context.new_page()
    try:
        page.goto(keyed_server.url)
        dialog = page.locator("#key-dialog")
        expect(dialog).to_be_visible()
        page.click("#key-cancel")
        expect(page.locator("#key-screen")).to_contain_text("This server needs an API key")
        expect(page.locator("#mission-list")).to_contain_text("Enter the API key")
        expect(page.locator("body")).not_to_contain_text("No missions yet")
        expect(page.locator("body")).not_to_contain_text("Create the first mission")
        page.wait_for_timeout(4000)  # the list is asked for every 3 s
        expect(dialog).to_be_hidden()  # a cancel sticks

        # The key screen's button opens the dialog; the key sets an HttpOnly cookie.
        page.click("#key-screen-button")
        page.fill("#key-input", KEY)
        page.click("#key-dialog button[type=submit]")
        expect(page.locator(f"#mission-list li[data-mission-id='{mission_id}']")).to_be_visible()
        expect(page.locator("#welcome")).to_be_visible()
        page.wait_for_function("() => true")
        cookie = next(c for c in context.cookies() if c["name"] == "vantage_key")
        assert cookie["httpOnly"] and cookie["sameSite"] == "Strict"
        assert page.evaluate("() => document.cookie") == ""  # not readable by scripts

        # The 3D view opens through /viewer/ with the cookie alone.
        page.goto(f"{keyed_server.url}/#/missions/{mission_id}")
        frame, _ = open_frame(page, mission_id)
        unfold_panel(frame)
        expect(frame.get_by_text("hidden on lab: created")).to_be_visible()
        viewer_url = f"{keyed_server.url}/viewer/missions/{mission_id}/"
        assert page.request.get(viewer_url).status == 200  # the context's cookie
    finally:
        context.close()

    # Another browser, no key and no cookie: refused, nothing of the mission shown.
    stranger = browser.new_context()
    try:
        page = stranger.new_page()
        response = page.goto(f"{keyed_server.url}/viewer/missions/{mission_id}/")
        assert response.status == 401
        assert "hidden" not in page.content()
    finally:
        stranger.close()
