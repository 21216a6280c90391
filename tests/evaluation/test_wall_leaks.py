"""examples/06_wall_leaks.py: its report against the grid it reads, and the script end to end."""

import math
import subprocess
import sys
from pathlib import Path

from server.explore.geometry import OCCUPIED
from server.explore.raycast import segment_cells
from server.explore.reward import pose_reward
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


def test_a_traced_view_names_each_beams_first_known_wall(example):
    """first_walls: along each beam, the first cell the collapsed view calls occupied, and
    no occupied cell before it; the trace's reward lines are the direct rewards' sums."""
    leaks = example(SCRIPT.name)
    grid = leaks.capped_grid(load_world("hallway"), seed=0, budget=8)
    x, y = 1.325, 5.125
    walls = grid.collapsed() == OCCUPIED
    firsts = leaks.first_walls(grid, x, y)
    g = grid.geometry
    gx, gy = (x - g.origin_x_m) / g.resolution_m, (y - g.origin_y_m) / g.resolution_m
    reach = 4.5 / g.resolution_m
    for b, first in enumerate(firsts[::30]):
        a = math.radians(30 * b)
        ex, ey = gx + reach * math.cos(a), gy + reach * math.sin(a)
        hits = [tuple(c) for c in segment_cells(gx, gy, ex, ey, *walls.shape) if walls[tuple(c)]]
        assert first == (hits[0] if hits else None)
    assert sum(f is not None for f in firsts) > 300  # a hallway's walls are in range
    lines = leaks.view_trace(grid, x, y, top=3)
    plain = pose_reward(grid.probabilities(), g, x, y)[0]
    opaque = pose_reward(grid.opaque_probabilities(), g, x, y)[0]
    assert lines[0] == f"view (1.325, 5.125): {plain:.1f} nats plain, {opaque:.1f} opaque"
    assert len(lines) == 4
