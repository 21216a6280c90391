"""The decision log says why each goal was chosen when it is not the listed candidate with
the best reward / cost, and gives each planner's reward in its own unit."""

from __future__ import annotations

from live_server import lab_mission, wait_status
from playwright.sync_api import expect


def test_a_frontier_goal_is_explained_as_the_nearest_group_and_its_reward_is_cells(
    page, server, client
):
    body = lab_mission("why frontier", "alpha", planner="frontier")
    mission = client.post("/api/missions", json=body).json()
    client.post(f"/api/missions/{mission['id']}/start").raise_for_status()
    wait_status(client, mission["id"], {"completed"})
    decisions = client.get(f"/api/missions/{mission['id']}/decisions").json()
    goals = [d for d in decisions if d["goal"]]
    assert goals and all(" frontier group" in d["choice_detail"] for d in goals)
    page.goto(f"{server.url}/#/missions/{mission['id']}")
    page.click("#tab-decisions")
    rows = page.locator("#decision-log tbody tr")
    expect(rows).to_have_count(len(decisions))
    for k, decision in enumerate(reversed(decisions)):  # newest first
        if decision["goal"]:
            expect(rows.nth(k).locator("td.note-cell")).to_have_text(decision["choice_detail"])
            expect(rows.nth(k).locator("td").nth(3)).to_have_text(f"{decision['reward']:.1f} cells")
    expect(page.locator("#decision-log thead")).not_to_contain_text("nats")
