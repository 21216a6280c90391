"""Benchmark runs summarised over seeds: means, spreads, the paper's figures and the targets."""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

from server.evaluation.report import PAPER_FIGURES
from server.explore.registry import PLANNER_NAMES, PLANNERS

PLANNER_ORDER = PLANNER_NAMES
PLANNER_LABEL = {name: spec.label for name, spec in PLANNERS.items()}
PLANNER_SHORT = {name: spec.short for name, spec in PLANNERS.items()}
# docs/results.md's targets: angle-aware's share of seen segments under 20 px, averaged
# over seeds, at most this share of frontier's and below augmented frontier's; on the
# paper's hallway also at most the paper's own 11.4 %.
TARGET_RATIO_TO_FRONTIER = 0.7
TARGET_HALLWAY_SHARE = 0.114
TARGET_HALLWAY_PANORAMAS = 16
"""Issue 11: on the hallway, at most 11.4 % of seen segments under 20 px by 16 panoramas."""
TARGET_PANORAMA_FACTOR = 2.0


def spread(values) -> dict | None:
    """n, mean, sample standard deviation (0 for one value), min and max; None if empty."""
    v = np.asarray([x for x in values if x is not None], dtype=float)
    if not len(v):
        return None
    sd = float(v.std(ddof=1)) if len(v) > 1 else 0.0
    return {
        "n": len(v),
        "mean": float(v.mean()),
        "sd": sd,
        "min": float(v.min()),
        "max": float(v.max()),
    }


def histogram_shares(counts) -> np.ndarray:
    """A histogram of seen segments as shares of the seen segments (all zeros if none)."""
    counts = np.asarray(counts, dtype=float)
    total = counts.sum()
    return counts / total if total > 0 else counts


def group_runs(summaries: list[dict]) -> dict:
    """{(world, robots): {planner: [run summaries sorted by seed]}}, failed runs included."""
    groups: dict = defaultdict(lambda: defaultdict(list))
    for s in summaries:
        groups[(s["world"], s["robots"])][s["planner"]].append(s)
    for planners in groups.values():
        for runs in planners.values():
            runs.sort(key=lambda s: s["seed"])
    return groups


def matched_counts(summaries: list[dict]) -> list[dict]:
    """Per augmented run: its panoramas, the angle run's of the same world and seed, and
    whether they agree (SPEC 1.5: augmented frontier matches the angle-aware count)."""
    angle = {
        (s["world"], s["robots"], s["seed"]): s.get("panoramas")
        for s in summaries
        if s["planner"] == "angle" and "error" not in s
    }
    rows = []
    for s in summaries:
        if s["planner"] != "augmented-frontier" or "error" in s:
            continue
        want = angle.get((s["world"], s["robots"], s["seed"]))
        rows.append(
            {
                "world": s["world"],
                "seed": s["seed"],
                "augmented": s["panoramas"],
                "angle": want,
                "ok": want is not None and s["panoramas"] == want,
            }
        )
    return rows


def _saved_per_extra_panorama(row: dict, frontier: dict | None) -> float | None:
    """Percentage points of blind-spot share saved per 10 panoramas beyond frontier's."""
    if frontier is None or row["planner"] == "frontier":
        return None
    extra = row["panoramas"]["mean"] - frontier["panoramas"]["mean"]
    if extra <= 0 or row["share_seen"] is None or frontier["share_seen"] is None:
        return None
    return 1000.0 * (frontier["share_seen"]["mean"] - row["share_seen"]["mean"]) / extra


def aggregate(summaries: list[dict]) -> list[dict]:
    """One row per world and planner, in world order of first appearance and planner order."""
    rows = []
    for (world, robots), planners in group_runs(summaries).items():
        world_rows = {}
        for planner in sorted(planners, key=PLANNER_ORDER.index):
            runs = planners[planner]
            ok = [s for s in runs if "error" not in s]
            hist = [histogram_shares(s["histogram_counts"]) for s in ok]
            row = {
                "world": world,
                "robots": robots,
                "planner": planner,
                "seeds": [s["seed"] for s in ok],
                "failed": [{"seed": s["seed"], "error": s["error"]} for s in runs if s not in ok],
                "capped": sum(s["termination"] == "panorama budget reached" for s in ok),
                "panoramas": spread(s["panoramas"] for s in ok),
                "panoramas_by_seed": {s["seed"]: s["panoramas"] for s in ok},
                "area_known_m2": spread(s["area_known_m2"] for s in ok),
                "reachable_free_m2": spread(s["reachable_free_m2"] for s in ok),
                "share_seen": spread(s["share_seen_under_threshold"] for s in ok),
                "share_by_seed": {s["seed"]: s["share_seen_under_threshold"] for s in ok},
                "share_all": spread(s["share_all_unseen_or_under"] for s in ok),
                "well_imaged_per_panorama": spread(s["well_imaged_per_panorama"] for s in ok),
                "path_length_m": spread(s["path_length_m"] for s in ok),
                "wall_seconds": spread(s["wall_seconds"] for s in ok),
                "histogram_edges_px": ok[0]["histogram_edges_px"] if ok else [],
                "histogram_share_mean": np.mean(hist, axis=0).tolist() if hist else [],
            }
            world_rows[planner] = row
        frontier = world_rows.get("frontier")
        for row in world_rows.values():
            if row["panoramas"] is None:
                row["saved_pp_per_10_extra_panoramas"] = None
                continue
            row["saved_pp_per_10_extra_panoramas"] = _saved_per_extra_panorama(row, frontier)
            rows.append(row)
        rows.extend(r for r in world_rows.values() if r["panoramas"] is None)
    return rows


def _mean(rows: dict, planner: str) -> float | None:
    row = rows.get(planner)
    return row["share_seen"]["mean"] if row and row["share_seen"] else None


def _seed_checks(planners: dict, other: str, test) -> tuple[int, int]:
    """(seeds where test(angle, other's share) holds, seeds both planners have)."""
    a = planners["angle"]["share_by_seed"]
    b = planners[other]["share_by_seed"]
    common = [k for k in a if k in b and a[k] is not None and b[k] is not None]
    return sum(bool(test(a[k], b[k])) for k in common), len(common)


def targets(rows: list[dict]) -> list[dict]:
    """Per world with an angle-aware row: the targets on the means over seeds, and in how
    many single seeds they hold too."""
    by_world: dict = defaultdict(dict)
    for row in rows:
        by_world[(row["world"], row["robots"])][row["planner"]] = row
    ratio = TARGET_RATIO_TO_FRONTIER
    tests = {
        "frontier": ("angle <= 0.7 x frontier", lambda a, b: a <= ratio * b, ratio),
        "augmented-frontier": ("angle < augmented frontier", lambda a, b: a < b, 1.0),
        "occupancy": ("angle < occupancy CSQMI", lambda a, b: a < b, 1.0),
    }
    checks = []
    for (world, robots), planners in by_world.items():
        angle = _mean(planners, "angle")
        if angle is None:
            continue
        n = planners["angle"]["share_seen"]["n"]
        items = []
        if world == "hallway":
            alone = sum(
                v <= TARGET_HALLWAY_SHARE for v in planners["angle"]["share_by_seed"].values()
            )
            items.append(("angle <= 11.4 % of seen", angle, TARGET_HALLWAY_SHARE, (alone, n)))
        for other, (name, test, factor) in tests.items():
            mean = _mean(planners, other)
            if mean is not None:
                items.append((name, angle, factor * mean, _seed_checks(planners, other, test)))
        for name, value, bound, (held, of) in items:
            checks.append(
                {
                    "world": world,
                    "robots": robots,
                    "target": name,
                    "value": value,
                    "bound": bound,
                    "unit": "share",
                    "met": bool(value <= bound if "<=" in name else value < bound),
                    "seeds": n,
                    "seeds_met": held,
                    "seeds_compared": of,
                }
            )
        if "frontier" in planners and planners["angle"]["panoramas"]:
            checks.append(_panorama_check(world, robots, planners))
        if world == "hallway" and planners["angle"]["panoramas"]:
            checks.append(_hallway_count_check(world, robots, planners))
    return checks


def _hallway_count_check(world: str, robots: int, planners: dict) -> dict:
    """The hallway's "<= 16 panoramas at <= 11.4 %" read at the run's end, as the paper's
    11 panoramas are its whole run: the count here, the share in the row above. The share
    by 16 panoramas of a longer run is a curve target (curves.py), not this one."""
    by_seed = planners["angle"]["panoramas_by_seed"].values()
    held = sum(v <= TARGET_HALLWAY_PANORAMAS for v in by_seed), len(by_seed)
    target = f"angle panoramas <= {TARGET_HALLWAY_PANORAMAS} at its end"
    return _count_check(world, robots, planners, target, TARGET_HALLWAY_PANORAMAS, held)


def _panorama_check(world: str, robots: int, planners: dict) -> dict:
    """The angle planner's panoramas against TARGET_PANORAMA_FACTOR x frontier's."""
    angle = planners["angle"]["panoramas_by_seed"]
    frontier = planners["frontier"]["panoramas_by_seed"]
    common = sorted(set(angle) & set(frontier))
    held = sum(angle[k] <= TARGET_PANORAMA_FACTOR * frontier[k] for k in common), len(common)
    bound = TARGET_PANORAMA_FACTOR * planners["frontier"]["panoramas"]["mean"]
    target = f"angle panoramas <= {TARGET_PANORAMA_FACTOR:g} x frontier's"
    return _count_check(world, robots, planners, target, bound, held)


def _count_check(world, robots, planners, target: str, bound: float, held) -> dict:
    """A target on the angle planner's mean panoramas; held: (seeds met, seeds compared)."""
    value = planners["angle"]["panoramas"]["mean"]
    return {
        "world": world,
        "robots": robots,
        "target": target,
        "value": value,
        "bound": bound,
        "unit": "panoramas",
        "met": bool(value <= bound),
        "seeds": planners["angle"]["panoramas"]["n"],
        "seeds_met": held[0],
        "seeds_compared": held[1],
    }


def paper_rows(world: str, robots: int) -> dict:
    """The paper's figures for a world (SPEC 1.6), when it is one the paper used and the
    team size matches; {} otherwise."""
    paper = PAPER_FIGURES.get(world, {})
    if paper.get("robots", 1) != robots:
        return {}
    return {k: v for k, v in paper.items() if k != "robots"}


def fmt_spread(value: dict | None, scale: float = 1.0, digits: int = 1) -> str:
    """ "mean ± sd" (the sd only for two or more seeds); "-" when missing."""
    if value is None or value["mean"] is None or math.isnan(value["mean"]):
        return "-"
    text = f"{scale * value['mean']:.{digits}f}"
    if value["n"] > 1:
        text += f" ± {scale * value['sd']:.{digits}f}"
    return text


# Quality curves (issue 11): the blind-spot share of all segments after each panorama and at
# each mission time, compared at equal budgets rather than with --max-panoramas sweeps.
