"""examples/03_compare_settings.py: the targets it reads off hand-made curves, and its
option parser's errors."""

import argparse

import numpy as np
import pytest


@pytest.fixture(scope="module")
def compare(example):
    return example("03_compare_settings.py")


def _run(all_, seen, t, end_s):
    return {
        "all": np.asarray(all_, dtype=float),
        "seen": np.asarray(seen, dtype=float),
        "t": np.asarray(t, dtype=float),
        "end_s": end_s,
        "wall_s": 0.0,
    }


def test_judge_reads_gap_reach_and_budgets(compare):
    frontier = _run([1, 0.8, 0.5, 0.3, 0.2], [np.nan, 0.4, 0.3, 0.2, 0.1], [40, 80, 120, 160], 170)
    occupancy = _run([1, 0.7, 0.6], [np.nan, 0.5, 0.35], [40, 80], 90)
    angle = _run(
        [1, 0.7, 0.65, 0.35, 0.25, 0.15],
        [np.nan, 0.5, 0.45, 0.2, 0.1, 0.05],
        [40, 80, 120, 160, 200],
        210,
    )
    line = compare.judge("x", angle, {"frontier": frontier, "occupancy": occupancy})
    # Best other per k: 0.7, 0.5, 0.3, 0.2, 0.2 (frontier keeps 0.2 after its finish at 4).
    assert line["worst_gap_pp"] == 15.0 and line["gap_at"] == 2
    assert line["panoramas"] == 5 and line["frontier_panoramas"] == 4
    # Frontier's final 0.2 is first reached by angle's 5th capture, at 200 s.
    assert line["reaches_frontier_min"] == round(200 / 60, 1)
    assert line["at_frontier_fractions"] == [70.0, 65.0, 35.0, 25.0]
    assert line["frontier_at_fractions"] == [80.0, 50.0, 30.0, 20.0]
    assert line["seen"] == 5.0 and line["frontier_seen"] == 10.0 and line["occupancy_seen"] == 35.0
    assert line["seen_at_16"] == 5.0  # finished after 5: keeps its final share


def test_judge_never_reaching_frontier(compare):
    frontier = _run([1, 0.1], [np.nan, 0.1], [40], 40)
    angle = _run([1, 0.5], [np.nan, 0.2], [40], 40)
    line = compare.judge("x", angle, {"frontier": frontier, "occupancy": frontier})
    assert line["reaches_frontier_min"] is None
    assert line["worst_gap_pp"] == 40.0


def test_variant_errors_name_the_problem(compare):
    assert compare.parse_variant("r:refine_reward=75,explore_first=false") == (
        "r",
        {"refine_reward": 75.0, "explore_first": False},
    )
    with pytest.raises(argparse.ArgumentTypeError, match="no planner option 'nonsense'"):
        compare.parse_variant("r:nonsense=1")
    with pytest.raises(argparse.ArgumentTypeError, match="needs a name"):
        compare.parse_variant(":refine_reward=75")
