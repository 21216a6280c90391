"""explore_order in a whole simulated mission: the drive order puts another view before
the best by reward / cost at least once on small_house, and each such goal explores, ranks
below the best recorded candidate, and says why in its decision record."""

from __future__ import annotations

from server.explore.registry import planner_spec
from server.missions.simulation import SimOptions, SimulatedMission
from server.worlds.world import load_world


def test_a_reordered_goal_says_why_and_ranks_below_the_best():
    options = planner_spec("angle").options(explore_order=3, explore_order_by="drive")
    sim = SimOptions(max_panoramas=8, planner_options=options)
    result = SimulatedMission(load_world("small_house"), sim).run()
    goals = [d for d in result.decisions if d.goal_xy is not None]
    reordered = [d for d in goals if d.order_detail is not None]
    assert reordered, "the drive order never put another view first on small_house"
    for d in reordered:
        assert d.phase == "explore"
        assert d.order_detail.startswith("first of ")
        assert "exploring views in the shortest drive through them" in d.order_detail
        assert d.ratio < max(c.ratio for c in d.candidates if not c.excluded)
        assert d.to_dict()["order_detail"] == d.order_detail
