"""One mission core: `vantage explore`'s simulation and the server with simulated robots run
the same policy.

With one robot the two must choose the same goals in the same order: the server's robot is
a `vantage robot --sim` process that renders the same frames (same camera, seed and width),
reports its scan as float32 like the simulation's sensor, and ends each drive exactly at the
goal the core chose. With a team, the server's robots drive at their own pace (no simulated
clock), so the order in which they arrive differs; the test then compares what timing
cannot change: the termination reasons (without the numbers each robot's last decision
carries), the total under a budget, and that each robot's first panorama is taken where it
starts.
"""

from __future__ import annotations

import httpx
import pytest
from live_server import wait_status

from server.missions.core import BUDGET_REACHED
from server.missions.simulation import SimOptions, SimulatedMission
from server.worlds.world import load_world

WIDTH = 128


def _serve_mission(client: httpx.Client, robots: int, max_panoramas: int | None, world="lab"):
    body = {
        "name": f"sim-live {robots}",
        "world": world,
        "planner": "angle",
        "robots": [{"name": f"r{i}", "kind": "sim"} for i in range(robots)],
        "panorama_width": WIDTH,
        "max_panoramas": max_panoramas,
        "seed": 0,
    }
    created = client.post("/api/missions", json=body)
    assert created.status_code == 201, created.text
    mid = created.json()["id"]
    assert client.post(f"/api/missions/{mid}/start").status_code == 200
    done = wait_status(client, mid, {"completed", "failed"}, timeout_s=240)
    assert done["status"] == "completed", done
    panoramas = client.get(f"/api/missions/{mid}/panoramas").json()
    return done, panoramas


def _simulate(robots: int, max_panoramas: int | None, world="lab"):
    options = SimOptions(
        planner="angle", robots=robots, max_panoramas=max_panoramas, panorama_width=WIDTH
    )
    return SimulatedMission(load_world(world), options).run()


@pytest.mark.parametrize(("world", "budget"), [("lab", 3), ("hallway", 14)])
def test_one_robot_chooses_the_same_goals_in_the_same_order(client, world, budget):
    done, panoramas = _serve_mission(client, 1, budget, world)
    result = _simulate(1, budget, world)
    served = [(p["x"], p["y"]) for p in panoramas]
    simulated = [(c.x, c.y) for c in result.captures]
    assert len(simulated) == budget
    assert served == simulated  # exactly: the same cells, the same float arithmetic
    assert done["termination"] == result.termination == BUDGET_REACHED


def test_one_robot_to_its_own_finish_stops_for_the_same_reason(client):
    done, panoramas = _serve_mission(client, 1, None)
    result = _simulate(1, None)
    assert done["termination"] == result.termination != BUDGET_REACHED
    assert [(p["x"], p["y"]) for p in panoramas] == [(c.x, c.y) for c in result.captures]


def test_a_team_under_a_budget_ends_with_the_budget_and_first_captures_at_the_starts(client):
    # The office: a team can map the lab in about 7 panoramas, which would race the budget.
    world = load_world("office")
    done, panoramas = _serve_mission(client, 2, 7, "office")
    result = _simulate(2, 7, "office")
    assert done["termination"] == result.termination == BUDGET_REACHED
    assert len(panoramas) == len(result.captures) == 7
    firsts = {p["robot"]: (p["x"], p["y"]) for p in reversed(panoramas) if p["index"] == 0}
    assert firsts == {f"r{i}": pytest.approx(world.starts[i]) for i in range(2)}
    assert {c.robot: (c.x, c.y) for c in result.captures if c.index == 0} == {
        i: pytest.approx(world.starts[i]) for i in range(2)
    }


def _reasons(termination: str) -> set[str]:
    """The robots' stop reasons without their numbers, which follow each side's timing."""
    return {reason.split(":")[0] for reason in termination.split("; ")}


def test_a_team_to_its_finish_stops_for_the_same_reason(client):
    done, panoramas = _serve_mission(client, 2, None)
    result = _simulate(2, None)
    assert _reasons(done["termination"]) == _reasons(result.termination)
    assert result.termination != BUDGET_REACHED
    assert {p["robot"] for p in panoramas} == {"r0", "r1"}
    assert {c.robot for c in result.captures} == {0, 1}
