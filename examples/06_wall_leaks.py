"""06: how much of a refining view's CSQMI comes from beams that pass known walls.

Free updates reach every layer of a cell (SPEC 1.1), so a beam that grazes past a wall cell
leaves that cell free from its side. A beam predicted from that side then passes the wall
and counts the unknown space behind it (a wall's inside, the building's outside) as
information, which no view can map. `AngleGrid.opaque_probabilities` reads such a layer as
the cell's largest probability instead; the default planner scores refining candidates on
it (`opaque_walls`, since 2026-12-24).

For each budget k this runs the mission of the planner as it was before (the plain layers,
refine bars 90 / 75 nats, which is what docs/results.md traced) capped at k panoramas, then
prints how many known wall layers read free, and the CSQMI of panoramas at every 4th known
free cell on the plain layers and on the opaque ones (largest, median, and how many reach
the plain layers' 90 nats refine bar):

    python examples/06_wall_leaks.py --world out/gen3/corridors-4.yaml --budgets 20 25 33

`--view X Y` also traces one view (metres) at the last budget, beam by beam: its reward on
both, and for its most valuable beams each one's nats and the log-odds (east / north /
west / south) of the first known wall cell it crosses.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from server.explore.beams import beam_templates
from server.explore.csqmi import BeamModel
from server.explore.decision import PLAIN_LAYERS, PlannerOptions
from server.explore.geometry import FREE, OCCUPIED
from server.explore.planning import candidate_cells
from server.explore.raycast import segment_cells
from server.explore.reward import pose_beam_rewards, reward_at_cells
from server.missions.simulation import SimOptions, SimulatedMission
from server.worlds.world import load_world

PLAIN = PlannerOptions(**PLAIN_LAYERS)
"""The angle planner before 2026-12-24, whose missions the doc's figures trace."""
REFINE_BAR = PLAIN.refine_reward


def capped_grid(world, seed: int, budget: int):
    """The team grid of the plain-layer planner's mission capped at `budget` panoramas."""
    options = SimOptions(seed=seed, max_panoramas=budget, planner_options=PLAIN)
    return SimulatedMission(world, options).run().team_grid


def first_walls(grid, x_m: float, y_m: float, beams: int = 360) -> list:
    """Per beam of a panorama at (x_m, y_m): the first cell within the sensor's range that
    the collapsed view calls occupied, (row, col), or None."""
    g, reach = grid.geometry, BeamModel().z_max_m / grid.geometry.resolution_m
    gx, gy = (x_m - g.origin_x_m) / g.resolution_m, (y_m - g.origin_y_m) / g.resolution_m
    walls = grid.collapsed() == OCCUPIED
    out = []
    for angle in 2.0 * math.pi * np.arange(beams) / beams:
        cells = segment_cells(gx, gy, gx + reach * math.cos(angle), gy + reach * math.sin(angle),
                              *walls.shape)  # fmt: skip
        hit = np.flatnonzero(walls[cells[:, 0], cells[:, 1]])
        out.append(tuple(int(v) for v in cells[hit[0]]) if len(hit) else None)
    return out


def view_trace(grid, x_m: float, y_m: float, top: int = 5) -> list[str]:
    """Lines tracing one view: its reward plain and opaque, and its `top` beams."""
    g = grid.geometry
    plain, _ = pose_beam_rewards(grid.probabilities(), g, x_m, y_m)
    opaque, _ = pose_beam_rewards(grid.opaque_probabilities(), g, x_m, y_m)
    cells = first_walls(grid, x_m, y_m)
    lines = [f"view ({x_m:g}, {y_m:g}): {plain.sum():.1f} nats plain, {opaque.sum():.1f} opaque"]
    for b in np.argsort(-plain, kind="stable")[:top]:
        cell = cells[b]
        wall = "no known wall"
        if cell is not None:
            lo = "/".join(f"{v:+.0f}" for v in grid.log_odds[:, cell[0], cell[1]])
            wall = f"first known wall {cell} log-odds E/N/W/S {lo}"
        lines.append(f"  beam {b} deg: {plain[b]:.2f} nats plain, {opaque[b]:.2f} opaque; {wall}")
    return lines


def leak_report(grid) -> dict:
    """A grid's known wall layers and its view rewards, plain and opaque."""
    states = grid.collapsed()
    walls = states == OCCUPIED
    plain, opaque = grid.probabilities(), grid.opaque_probabilities()
    cells = candidate_cells(states == FREE, 4)
    templates = beam_templates(360, grid.geometry.resolution_m)
    report = {
        "wall_layers": int(walls.sum()) * grid.layers,
        "wall_layers_reading_free": int((opaque != plain).sum()),
        "views": len(cells),
    }
    for name, prob in (("plain", plain), ("opaque", opaque)):
        reward, _ = reward_at_cells(prob, cells, templates)
        report[name] = {
            "max_nats": round(float(reward.max()), 1),
            "median_nats": round(float(np.median(reward)), 1),
            "at_refine_bar": int((reward >= REFINE_BAR).sum()),
        }
    return report


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", required=True, help="a built-in world's name or a map YAML")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--budgets", type=int, nargs="+", required=True, metavar="K")
    parser.add_argument("--view", type=float, nargs=2, metavar=("X", "Y"))
    args = parser.parse_args(argv)
    world = load_world(args.world)
    for budget in args.budgets:
        grid = capped_grid(world, args.seed, budget)
        r = leak_report(grid)
        p, o = r["plain"], r["opaque"]
        print(
            f"{budget} panoramas: {r['wall_layers_reading_free']} of {r['wall_layers']} known "
            f"wall layers read free; {r['views']} views: largest {p['max_nats']} -> "
            f"{o['max_nats']} nats, median {p['median_nats']} -> {o['median_nats']}, "
            f"at {REFINE_BAR:g} nats {p['at_refine_bar']} -> {o['at_refine_bar']}"
        )
    if args.view:
        print("\n".join(view_trace(grid, *args.view)))


if __name__ == "__main__":
    main()
