"""06: how much of a refining view's CSQMI comes from beams that pass known walls.

Free updates reach every layer of a cell (SPEC 1.1), so a beam that grazes past a wall cell
leaves that cell free from its side. A beam predicted from that side then passes the wall
and counts the unknown space behind it (a wall's inside, the building's outside) as
information, which no view can map. `AngleGrid.opaque_probabilities` reads such a layer as
the cell's largest probability instead; `--set opaque_walls=true` scores refining
candidates on it.

For each budget k this runs the default planner's mission capped at k panoramas, then
prints how many known wall layers read free, and the CSQMI of panoramas at every 4th known
free cell on the plain layers and on the opaque ones (largest, median, and how many reach
the 90 nats refine bar):

    python examples/06_wall_leaks.py --world out/gen3/corridors-4.yaml --budgets 20 25 33
"""

from __future__ import annotations

import argparse

import numpy as np

from server.explore.beams import beam_templates
from server.explore.geometry import FREE, OCCUPIED
from server.explore.planning import candidate_cells
from server.explore.reward import reward_at_cells
from server.missions.simulation import SimOptions, SimulatedMission
from server.worlds.world import load_world

REFINE_BAR = 90.0


def leak_report(world, seed: int, budget: int) -> dict:
    """The capped mission's wall layers and view rewards, plain and opaque."""
    grid = SimulatedMission(world, SimOptions(seed=seed, max_panoramas=budget)).run().team_grid
    states = grid.collapsed()
    walls = states == OCCUPIED
    plain, opaque = grid.probabilities(), grid.opaque_probabilities()
    cells = candidate_cells(states == FREE, 4)
    templates = beam_templates(360, grid.geometry.resolution_m)
    report = {
        "budget": budget,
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
    args = parser.parse_args(argv)
    world = load_world(args.world)
    for budget in args.budgets:
        r = leak_report(world, args.seed, budget)
        p, o = r["plain"], r["opaque"]
        print(
            f"{budget} panoramas: {r['wall_layers_reading_free']} of {r['wall_layers']} known "
            f"wall layers read free; {r['views']} views: largest {p['max_nats']} -> "
            f"{o['max_nats']} nats, median {p['median_nats']} -> {o['median_nats']}, "
            f"at {REFINE_BAR:g} nats {p['at_refine_bar']} -> {o['at_refine_bar']}"
        )


if __name__ == "__main__":
    main()
