"""11: what the best order of the angle planner's own views would buy the time target, seed
by seed, in finished benchmark folders.

docs/results.md finds that at frontier's finishing count the angle planner images about as
well as frontier but has driven farther: its views are taken back and forth across the
building. This script bounds that lever. For every one-robot seed with an angle and a
frontier run it takes the angle run's first m captures, m being the first count at which
its share of wall segments unseen or under 20 px is at most the frontier run's final share,
and asks how soon a robot could have taken those same m views in the shortest order: the
first at the start, then the shortest open path through the others on the ground truth's
traversable cells (the robot's clearance kept), at the simulated speed, plus 36 s a view.

    vantage benchmark --seeds 3 --out out/full
    python examples/11_order_oracle.py --bench out/full [more folders]

The order is exact (Held-Karp) for up to EXACT_MAX views after the first, and otherwise
the shorter of the recorded order and the nearest-neighbour order, each improved by 2-opt
and by moving single views until neither helps (an order at least that short exists). The
recorded order is also timed on the same ground-truth paths, so the two compare like with
like. No robot can plan like this: the views were chosen by a mission that took them in
its own order, on its own map. It prints one JSON line per seed, then a summary. Nothing is
written to disk.
"""

from __future__ import annotations

import argparse
import json
import sys
from itertools import pairwise
from pathlib import Path

import numpy as np

from server.evaluation.curves import reached_at
from server.evaluation.runs import one_robot_pairs
from server.explore.decision import PlannerOptions
from server.explore.planning import nearest_traversable, path_costs, traversable_mask
from server.worlds.errors import WorldError
from server.worlds.world import load_world

EXACT_MAX = 17
"""Held-Karp's table has 2^n x n entries: 17 views after the first take a few seconds."""
SNAP_CELLS = 10.0
"""How far a capture may lie from the ground truth's traversable cells (0.5 m at 5 cm)."""


def path_length(order, dist: np.ndarray) -> float:
    """Length of the open path 0, order[0], order[1], ... under dist (m x m)."""
    stops = [0, *order]
    return float(sum(dist[a, b] for a, b in pairwise(stops)))


def held_karp_order(dist: np.ndarray) -> tuple[int, ...]:
    """The shortest open path from view 0 through all the others (exact, 2^n x n table)."""
    n = len(dist) - 1
    if n <= 0:
        return ()
    full = (1 << n) - 1
    best = np.full((full + 1, n), np.inf)
    back = np.full((full + 1, n), -1, dtype=np.int64)
    for j in range(n):
        best[1 << j, j] = dist[0, j + 1]
    inner = dist[1:, 1:]
    for mask in range(1, full + 1):
        members = [j for j in range(n) if mask >> j & 1]
        if len(members) < 2:
            continue
        for j in members:
            prev = mask ^ (1 << j)
            via = best[prev] + inner[:, j]
            k = int(np.argmin(via))
            best[mask, j], back[mask, j] = via[k], k
    last = int(np.argmin(best[full]))
    order, mask = [], full
    while last >= 0:
        order.append(last + 1)
        mask, last = mask ^ (1 << last), int(back[mask, last])
    return tuple(reversed(order))


def _neighbours(order: list[int]):
    """Every order one 2-opt step (a stretch reversed) or one move (a view put elsewhere)
    away from order."""
    n = len(order)
    for i in range(n):
        for j in range(i + 1, n):
            yield [*order[:i], *order[i : j + 1][::-1], *order[j + 1 :]]
    for i in range(n):
        rest = [*order[:i], *order[i + 1 :]]
        for k in range(n):
            if k != i:
                yield [*rest[:k], order[i], *rest[k:]]


def improved_order(order, dist: np.ndarray) -> tuple[int, ...]:
    """order, made no longer: the first neighbour (_neighbours) that shortens the open path
    replaces it, until none does."""
    order, length = list(order), path_length(order, dist)
    improved = True
    while improved:
        improved = False
        for candidate in _neighbours(order):
            new = path_length(candidate, dist)
            if new < length - 1e-9:
                order, length, improved = candidate, new, True
                break
    return tuple(order)


def nearest_neighbour_order(dist: np.ndarray) -> list[int]:
    """From view 0, always the nearest view not yet taken (ties to the lower index)."""
    order, left, here = [], set(range(1, len(dist))), 0
    while left:
        here = min(left, key=lambda j: (dist[here, j], j))
        order.append(here)
        left.remove(here)
    return order


def shortest_order(dist: np.ndarray) -> tuple[tuple[int, ...], bool]:
    """(an open path from view 0 through all the others, whether it is the shortest)."""
    if len(dist) - 1 <= EXACT_MAX:
        return held_karp_order(dist), True
    tries = [improved_order(o, dist) for o in (range(1, len(dist)), nearest_neighbour_order(dist))]
    return min(tries, key=lambda o: path_length(o, dist)), False


def view_distances(world, xy: np.ndarray, radius_m: float) -> np.ndarray:
    """Ground-truth shortest paths (m) between the views (m x m), with the robot's clearance."""
    g = world.geometry
    # The same clearance the planner keeps, in cells: 0.2 m / 0.05 m is 4 cells.
    traversable = traversable_mask(world.ground_truth_states(), round(radius_m / g.resolution_m, 9))
    rows, cols = g.cell_from_world(xy[:, 0], xy[:, 1])
    cells = []
    for r, c in zip(rows.tolist(), cols.tolist(), strict=True):
        snapped = nearest_traversable(traversable, (r, c), SNAP_CELLS)
        if snapped is None:
            raise ValueError(f"a view at cell ({r}, {c}) is not near the traversable ground")
        cells.append(snapped)
    dist = np.empty((len(cells), len(cells)))
    for i, cell in enumerate(cells):
        costs = path_costs(traversable, cell, g.resolution_m)
        dist[i] = [costs[rc] for rc in cells]
    return np.minimum(dist, dist.T)  # the same path both ways, up to float rounding


def seed_line(world, angle: dict, captures: list[dict], frontier: dict, o: PlannerOptions) -> dict:
    """The recorded and the best-order time to frontier's final share for one seed."""
    share, finish_s = frontier["curve_all"][-1], frontier["curve_end_s"]
    reached = reached_at(angle, share)
    line = {
        "world": angle["world"], "seed": angle["seed"], "frontier_share": round(share, 4),
        "frontier_finish_s": round(finish_s, 1),
    }  # fmt: skip
    if reached is None:
        return {**line, "reached": False, "met": False, "met_in_best_order": False}
    m = next(k for k, v in enumerate(angle["curve_all"]) if v <= share)
    if m <= 1:
        met = reached <= finish_s
        return {
            **line,
            "views": m,
            "angle_s": round(reached, 1),
            "met": met,
            "met_in_best_order": met,
        }
    xy = np.array([[c["x"], c["y"]] for c in captures[:m]])
    dist = view_distances(world, xy, o.robot_radius_m)
    order, exact = shortest_order(dist)
    as_taken = path_length(range(1, m), dist)
    shortest = path_length(order, dist)
    time_s = lambda metres: m * o.capture_s + metres / o.speed_mps  # noqa: E731
    return {
        **line, "views": m, "angle_s": round(reached, 1),
        "as_taken_on_truth_s": round(time_s(as_taken), 1),
        "best_order_s": round(time_s(shortest), 1), "exact": exact,
        "met": reached <= finish_s, "met_in_best_order": time_s(shortest) <= finish_s,
    }  # fmt: skip


def folder_lines(folder: Path) -> list[dict]:
    """One line per one-robot seed of a benchmark folder with both planners' runs."""
    worlds, lines = {}, []
    for path, angle, frontier in one_robot_pairs(folder):
        name = angle["settings"]["world"]
        if name not in worlds:
            worlds[name] = load_world(name)  # once per plan, not per seed
        captures = json.loads((path / "captures.json").read_text())["captures"]
        options = PlannerOptions(**angle["settings"]["planner_options"])
        lines.append(seed_line(worlds[name], angle, captures, frontier, options))
    return lines


def summary_line(lines: list[dict]) -> dict:
    saved = [1 - s["best_order_s"] / s["as_taken_on_truth_s"] for s in lines if "exact" in s]
    return {
        "seeds": len(lines),
        "met": sum(s["met"] for s in lines),
        "met_in_best_order": sum(s["met_in_best_order"] for s in lines),
        "exact_orders": sum(s.get("exact", False) for s in lines),
        "time_saved_median": round(float(np.median(saved)), 4) if saved else None,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bench", type=Path, nargs="+", required=True)
    args = parser.parse_args(argv)
    lines = []
    for folder in args.bench:
        try:
            found = folder_lines(folder)
        except (OSError, ValueError, WorldError) as exc:
            raise SystemExit(f"cannot read {folder}: {exc}") from None
        if not found:
            raise SystemExit(f"{folder} holds no one-robot seed with angle and frontier runs")
        lines += found
    for line in lines:
        print(json.dumps(line))
    print(json.dumps(summary_line(lines)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
