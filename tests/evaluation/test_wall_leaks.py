"""examples/06_wall_leaks.py: its report against the grid it reads, and the script end to end."""

import subprocess
import sys
from pathlib import Path

import pytest

from server.explore.geometry import OCCUPIED
from server.worlds.world import load_world

ROOT = Path(__file__).parents[2]
SCRIPT = ROOT / "examples" / "06_wall_leaks.py"


def test_the_report_counts_the_free_layers_of_known_walls_and_opaque_never_pays_more(example):
    leaks = example(SCRIPT.name)
    grid = leaks.capped_grid(load_world("hallway"), seed=0, budget=8)
    report = leaks.leak_report(grid)
    walls = grid.collapsed() == OCCUPIED
    free_sides = (grid.probabilities() < grid.model.p_free) & walls[None]
    assert report["wall_layers"] == 4 * int(walls.sum())
    assert report["wall_layers_reading_free"] == int(free_sides.sum()) > 0
    plain, opaque = report["plain"], report["opaque"]
    assert opaque["max_nats"] < plain["max_nats"]
    assert opaque["median_nats"] <= plain["median_nats"]
    assert opaque["at_refine_bar"] <= plain["at_refine_bar"]


def test_the_script_prints_one_line_per_budget():
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--world", "hallway", "--budgets", "2", "4"],
        capture_output=True, text=True, timeout=600, cwd=ROOT, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    assert [line.split(" ")[0] for line in lines] == ["2", "4"]
    assert all("known wall layers read free" in line for line in lines)


def test_a_traced_views_beams_sum_to_the_direct_reward_on_both_layers(example):
    from server.explore.reward import pose_reward

    leaks = example(SCRIPT.name)
    grid = leaks.capped_grid(load_world("hallway"), seed=0, budget=8)
    x, y = 1.325, 5.125
    for prob in (grid.probabilities(), grid.opaque_probabilities()):
        values, walls = leaks.beam_values(prob, grid, x, y)
        assert values.sum() == pytest.approx(pose_reward(prob, grid.geometry, x, y)[0], rel=1e-9)
        states = grid.collapsed()
        assert all(cell is None or states[cell] == OCCUPIED for cell in walls)
    lines = leaks.view_trace(grid, x, y, top=3)
    assert lines[0].startswith("view (1.325, 5.125): ") and len(lines) == 4
