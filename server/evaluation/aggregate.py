"""Benchmark runs summarised over seeds: means, spreads, the paper's figures and the targets."""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

from server.evaluation.report import PAPER_FIGURES
from server.explore.registry import PLANNER_NAMES, PLANNERS
from server.worlds.generate import KINDS as PLAN_KINDS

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
    return checks


def _panorama_check(world: str, robots: int, planners: dict) -> dict:
    """The angle planner's panoramas against TARGET_PANORAMA_FACTOR x frontier's."""
    angle = planners["angle"]["panoramas_by_seed"]
    frontier = planners["frontier"]["panoramas_by_seed"]
    common = sorted(set(angle) & set(frontier))
    value = planners["angle"]["panoramas"]["mean"]
    bound = TARGET_PANORAMA_FACTOR * planners["frontier"]["panoramas"]["mean"]
    return {
        "world": world,
        "robots": robots,
        "target": f"angle panoramas <= {TARGET_PANORAMA_FACTOR:g} x frontier's",
        "value": value,
        "bound": bound,
        "unit": "panoramas",
        "met": bool(value <= bound),
        "seeds": planners["angle"]["panoramas"]["n"],
        "seeds_met": sum(angle[k] <= TARGET_PANORAMA_FACTOR * frontier[k] for k in common),
        "seeds_compared": len(common),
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
CURVE_FRACTIONS = (0.25, 0.5, 0.75, 1.0)
"""The curve tables' budgets and mission times, as shares of frontier's mean finish."""
TARGET_GAP_PP = 2.0
"""Issue 11: at every budget from 1 panorama to its own finish, angle-aware's "all" share
is at most this many percentage points above the best other planner's at that budget."""
GAP_TARGET = (
    "angle-aware within 2 pp of the best other planner at every budget from 1 panorama "
    "to its finish"
)


def _with_curve(runs: list[dict]) -> list[dict]:
    return [s for s in runs if "error" not in s and s.get("curve_all")]


def finish(summary: dict) -> int:
    """The panoramas a run took (its curve has one more entry, k = 0)."""
    return len(summary["curve_all"]) - 1


def curve_to(summary: dict, panoramas: int) -> np.ndarray:
    """float (panoramas + 1,): a run's "all" curve up to a budget; a run that has finished
    keeps its final share beyond its end."""
    curve = np.asarray(summary["curve_all"], dtype=float)
    return curve[np.minimum(np.arange(panoramas + 1), len(curve) - 1)]


def curve_at_times(summary: dict, times_s) -> np.ndarray:
    """float (m,): a run's "all" share at each mission time, from the captures made at or
    before it (its final share after its end)."""
    k = np.searchsorted(np.asarray(summary["curve_t"], dtype=float), times_s, side="right")
    return np.asarray(summary["curve_all"], dtype=float)[k]


def time_mean_to(summary: dict, horizon_s: float) -> float | None:
    """The time-weighted mean of a run's "all" share from t = 0 to horizon_s (its final
    share after its end)."""
    if horizon_s <= 0:
        return None
    t = np.clip(np.asarray(summary["curve_t"], dtype=float), 0.0, horizon_s)
    widths = np.diff(np.concatenate([[0.0], t, [horizon_s]]))
    return float(np.dot(np.asarray(summary["curve_all"], dtype=float), widths) / horizon_s)


def _band(curves: np.ndarray, digits: int = 4) -> dict:
    """Mean, sample sd (0 for one seed), min and max over seeds (rows) of curves (m, n)."""
    sd = curves.std(axis=0, ddof=1) if len(curves) > 1 else np.zeros(curves.shape[1])
    stats = {"mean": curves.mean(axis=0), "sd": sd}
    stats |= {"min": curves.min(axis=0), "max": curves.max(axis=0)}
    return {k: np.round(v, digits).tolist() for k, v in stats.items()}


def _seen_mean(runs: list[dict], panoramas: int) -> list[float | None]:
    """The mean "seen" curve over seeds (finished runs keep their final share); None while
    no seed sees a segment."""
    rows = []
    for s in runs:
        seen = [np.nan if v is None else v for v in s["curve_seen"]]
        rows.append(np.asarray(seen, dtype=float)[np.minimum(np.arange(panoramas + 1), finish(s))])
    stacked = np.array(rows)
    counts = np.sum(~np.isnan(stacked), axis=0)
    sums = np.nansum(stacked, axis=0)
    return [round(float(x / c), 4) if c else None for x, c in zip(sums, counts, strict=True)]


def worst_gap(means: dict[str, np.ndarray], planner: str, to: int) -> dict | None:
    """The largest amount (percentage points) by which planner's mean "all" curve lies
    above the best (lowest) of the other planners' at budgets 1..to; where, and whose.
    means: {planner: mean curve (>= to + 1,), finished runs extended by their final share}."""
    others = [p for p in means if p != planner]
    if not others or to < 1:
        return None
    budgets = np.arange(1, to + 1)
    theirs = np.array([means[p][budgets] for p in others])
    best = theirs.min(axis=0)
    gap = means[planner][budgets] - best
    j = int(np.argmax(gap))
    return {
        "pp": round(100.0 * float(gap[j]), 2),
        "panoramas": int(budgets[j]),
        "share": float(means[planner][budgets[j]]),
        "best_other": others[int(np.argmin(theirs[:, j]))],
        "best_other_share": float(best[j]),
    }


def _nearest(x: float) -> int:
    return math.floor(x + 0.5)


def _planner_curves(runs: list[dict], horizon: int, horizon_s: float) -> dict:
    """One planner's seeds on the world's common axes: its mean curves and their spread by
    panoramas (0..horizon) and by mission time (every seed's capture times, to horizon_s),
    its finish, and its mean share to the horizons."""
    by_k = np.array([curve_to(s, horizon) for s in runs])
    times = np.unique(np.concatenate([[0.0, horizon_s], *(s["curve_t"] for s in runs)]))
    return {
        "seeds": [s["seed"] for s in runs],
        "capped": sum(s["termination"] == "panorama budget reached" for s in runs),
        "finish_panoramas": spread(map(finish, runs)),
        "finish_s": spread(s["curve_end_s"] for s in runs),
        "by_panoramas": {**_band(by_k), "seen_mean": _seen_mean(runs, horizon)},
        "by_time": {
            "t_s": times.tolist(),
            **_band(np.array([curve_at_times(s, times) for s in runs])),
        },
        "mean_all_to_horizon": spread(float(c[1:].mean()) for c in by_k if horizon),
        "time_mean_all_to_horizon": spread(time_mean_to(s, horizon_s) for s in runs),
    }


def _shares_at(runs: dict, ref_n: float, ref_s: float) -> tuple[list[dict], list[dict]]:
    """Each planner's "all" share over seeds at CURVE_FRACTIONS of a panorama count and of
    a mission time: ([{fraction, panoramas, shares}], [{fraction, t_s, shares}])."""
    budgets, times = [], []
    for f in CURVE_FRACTIONS:
        n = max(1, _nearest(f * ref_n))
        shares = {p: spread(float(curve_to(s, n)[-1]) for s in r) for p, r in runs.items()}
        budgets.append({"fraction": f, "panoramas": n, "shares": shares})
        t = round(f * ref_s, 3)
        shares = {p: spread(float(curve_at_times(s, [t])[0]) for s in r) for p, r in runs.items()}
        times.append({"fraction": f, "t_s": t, "shares": shares})
    return budgets, times


def is_generated(world: str) -> bool:
    """Whether a world label names a generated plan (`<kind>-<seed>`, worlds/generate.py)."""
    kind, _, seed = world.rpartition("-")
    return kind in PLAN_KINDS and seed.isdigit()


def generated_summary(rows: list[dict], curves: list[dict]) -> dict | None:
    """The generated plans as one set: per planner the mean over plans of its mean final
    shares, panoramas and area under the curve; how many plans meet each target."""
    plans = sorted({r["world"] for r in rows if is_generated(r["world"])})
    if not plans:
        return None
    planners: dict = {}
    for planner in PLANNER_ORDER:
        mine = [r for r in rows if r["world"] in plans and r["planner"] == planner]
        mine = [r for r in mine if r["panoramas"] is not None]
        if not mine:
            continue
        areas = [
            w["planners"][planner]["mean_all_to_horizon"]["mean"]
            for w in curves
            if w["world"] in plans and planner in w["planners"]
        ]
        planners[planner] = {
            "plans": len(mine),
            "share_all": spread(r["share_all"]["mean"] for r in mine),
            "share_seen": spread(r["share_seen"]["mean"] for r in mine),
            "panoramas": spread(r["panoramas"]["mean"] for r in mine),
            "mean_all_to_horizon": spread(areas),
        }
    met: dict = defaultdict(lambda: [0, 0])
    for check in targets([r for r in rows if r["world"] in plans]):
        met[check["target"]][0] += check["met"]
        met[check["target"]][1] += 1
    for w in curves:
        if w["world"] in plans:
            for check in [*w["curve_targets"], *([w["gap_target"]] if w["gap_target"] else [])]:
                met[check["target"]][0] += check["met"]
                met[check["target"]][1] += 1
    return {"plans": plans, "planners": planners, "targets_met": dict(met)}


def curve_targets(world: str, doc: dict) -> list[dict]:
    """Issue 11's targets read off the mean curves: the angle planner reaches frontier's
    final share in no more than frontier's mission time; on the hallway it has at most
    11.4 % of seen segments under 20 px by its 16th panorama."""
    out = []
    angle, frontier = doc.get("angle"), doc.get("frontier")
    if angle and frontier:
        goal = frontier["by_time"]["mean"][-1]
        t, mean = angle["by_time"]["t_s"], angle["by_time"]["mean"]
        reached = next((t[i] for i, v in enumerate(mean) if v <= goal), None)
        bound = frontier["finish_s"]["mean"]
        out.append(
            {
                "target": "angle reaches frontier's final share within frontier's mission time",
                "value": reached,
                "bound": bound,
                "unit": "s",
                "share": goal,
                "met": reached is not None and reached <= bound,
            }
        )
    if angle and world == "hallway":
        seen = angle["by_panoramas"]["seen_mean"]
        value = seen[min(TARGET_HALLWAY_PANORAMAS, len(seen) - 1)]
        out.append(
            {
                "target": f"angle <= 11.4 % of seen by {TARGET_HALLWAY_PANORAMAS} panoramas",
                "value": value,
                "bound": TARGET_HALLWAY_SHARE,
                "unit": "share",
                "met": value is not None and value <= TARGET_HALLWAY_SHARE,
            }
        )
    return out


def quality_curves(summaries: list[dict]) -> list[dict]:
    """Per world: each planner's mean curves over seeds (by panoramas up to the world's
    largest finish, by mission time up to its longest run), the "all" shares at 25-100 %
    of frontier's mean finish in panoramas and in mission time (the world's largest when it
    has no frontier run), the mean share up to the common horizon, each planner's worst gap
    to the best other planner and, with an angle-aware run, the issue's target."""
    worlds = []
    for (world, robots), planners in group_runs(summaries).items():
        runs = {p: _with_curve(planners[p]) for p in sorted(planners, key=PLANNER_ORDER.index)}
        runs = {p: r for p, r in runs.items() if r}
        if not runs:
            continue
        every = [s for r in runs.values() for s in r]
        horizon = max(map(finish, every))
        horizon_s = max(s["curve_end_s"] for s in every)
        doc = {p: _planner_curves(r, horizon, horizon_s) for p, r in runs.items()}
        means = {
            p: np.array([curve_to(s, horizon) for s in r]).mean(axis=0) for p, r in runs.items()
        }
        for planner, r in runs.items():
            doc[planner]["worst_gap"] = worst_gap(means, planner, max(map(finish, r)))
        reference = "frontier" if "frontier" in runs else None
        if reference:
            ref_n = doc[reference]["finish_panoramas"]["mean"]
            ref_s = doc[reference]["finish_s"]["mean"]
        else:
            ref_n, ref_s = horizon, horizon_s
        budgets, times = _shares_at(runs, ref_n, ref_s)
        gap = doc.get("angle", {}).get("worst_gap")
        target = None
        if gap is not None:
            met = gap["pp"] <= TARGET_GAP_PP
            target = {"target": GAP_TARGET, "bound_pp": TARGET_GAP_PP, **gap, "met": met}
        worlds.append(
            {
                "world": world,
                "robots": robots,
                "curve_targets": curve_targets(world, doc),
                "reference": reference,
                "reference_panoramas": ref_n,
                "reference_s": ref_s,
                "horizon_panoramas": horizon,
                "horizon_s": horizon_s,
                "planners": doc,
                "at_panoramas": budgets,
                "at_time": times,
                "gap_target": target,
            }
        )
    return worlds
