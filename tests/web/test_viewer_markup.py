"""The 3D view's panel shows a mission's name as the text it is: viser renders its panels
as Markdown with raw HTML, and a mission's name is anyone's text."""

from __future__ import annotations

from browser import open_frame, unfold_panel
from playwright.sync_api import expect

NAME = (
    "md [click me](javascript:alert(1)) ![x](/api/health?probe=markdown-image) "
    "[ok](http://example.invalid/) www.example.org <b>bold</b> _a_ & **b**"
)


def test_a_mission_name_with_markup_is_shown_as_plain_text(page, server, client):
    body = {"name": NAME, "world": "lab", "planner": "frontier", "robots": [{"name": "a_b_"}]}
    mission = client.post("/api/missions", json=body).json()
    page.goto(f"{server.url}/#/missions/{mission['id']}")
    frame, _ = open_frame(page, mission["id"])
    unfold_panel(frame)
    expect(frame.get_by_text(f"{NAME} on lab: created")).to_be_visible()
    expect(frame.get_by_text("a_b_ offline")).to_be_visible()
    viser = next(f for f in page.frames if f"/viewer/missions/{mission['id']}/" in f.url)
    # No link, image or bold tag came from the name; the panel's archive link stays (and
    # viser's own logo link has no address).
    links = viser.evaluate(
        "[...document.querySelectorAll('a')].map(a => [a.textContent, a.getAttribute('href')])"
    )
    assert [text for text, href in links if href] == ["Download archive"]
    sources = viser.evaluate("[...document.querySelectorAll('img')].map(i => i.src)")
    assert not any("probe" in s for s in sources)
    assert viser.evaluate("document.querySelectorAll('b').length") == 0
