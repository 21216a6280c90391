"""Quality curves over seeds: each planner's mean blind-spot curve by panoramas and by
mission time, shares at equal budgets and times, the area under the curves, the worst gap
to the best other planner, the targets read off the curves, and the generated set."""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

from server.evaluation.aggregate import (
    PLANNER_ORDER,
    TARGET_HALLWAY_PANORAMAS,
    TARGET_HALLWAY_SHARE,
    group_runs,
    spread,
    targets,
)
from server.worlds.generate import KINDS as PLAN_KINDS

CURVE_FRACTIONS = (0.25, 0.5, 0.75, 1.0)
"""The curve tables' budgets and mission times, as shares of frontier's mean finish."""
TARGET_GAP_PP = 2.0
"""Issue 11: at every budget from 1 panorama to its own finish, angle-aware's "all" share
is at most this many percentage points above the best other planner's at that budget."""
SEED_BY_SEED = "{}, seed by seed (seeds, not plans)"
"""The generated set's count of a curve target's single seeds."""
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


def ablation(runs: dict, budgets: list[dict], horizon: int) -> list[dict] | None:
    """The angle grid's ablation: angle minus occupancy CSQMI, seed by seed, in "all" share
    at the same panorama budgets (and at the horizon, where both have finished), mean and
    spread over the seeds both have; None without both planners."""
    if "angle" not in runs or "occupancy" not in runs:
        return None
    occupancy = {s["seed"]: s for s in runs["occupancy"]}
    pairs = [(s, occupancy[s["seed"]]) for s in runs["angle"] if s["seed"] in occupancy]
    out = []
    for n in [b["panoramas"] for b in budgets] + [horizon]:
        diffs = [float(curve_to(a, n)[-1] - curve_to(o, n)[-1]) for a, o in pairs]
        out.append({"panoramas": n, "angle_minus_occupancy": spread(diffs)})
    return out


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
                if "seeds_met" in check:
                    seeds = met[SEED_BY_SEED.format(check["target"])]
                    seeds[0] += check["seeds_met"]
                    seeds[1] += check["seeds_compared"]
    return {"plans": plans, "planners": planners, "targets_met": dict(met)}


def _first_time(times, shares, share: float) -> float | None:
    """The first of times whose share is at most `share`; None when none is."""
    return next((t for t, v in zip(times, shares, strict=True) if v <= share), None)


def reached_at(summary: dict, share: float) -> float | None:
    """The mission time (s) of the capture after which a run's "all" share is first at most
    `share` (0 when it starts there); None when it never is."""
    return _first_time([0.0, *summary["curve_t"]], summary["curve_all"], share)


def _time_seeds(runs: dict) -> tuple[int, int]:
    """(seeds in which the angle run reaches that seed's frontier run's final share by that
    run's finish, seeds both planners have)."""
    frontier = {s["seed"]: s for s in runs["frontier"]}
    pairs = [(a, frontier[a["seed"]]) for a in runs["angle"] if a["seed"] in frontier]
    met = 0
    for angle, front in pairs:
        reached = reached_at(angle, front["curve_all"][-1])
        met += reached is not None and reached <= front["curve_end_s"]
    return met, len(pairs)


def curve_targets(world: str, doc: dict, runs: dict | None = None) -> list[dict]:
    """Issue 11's targets read off the mean curves: the angle planner reaches frontier's
    final share in no more than frontier's mission time; on the hallway it has at most
    11.4 % of seen segments under 20 px by its 16th panorama.

    The time target compares angle's mean curve with frontier's mean final share and mean
    finish. Frontier's own mean curve reaches that share only once its last seed's share
    stops falling, usually after its mean finish, so the check also gives when it does
    (frontier_reached) and, with the runs, the seeds in which angle reaches its seed's
    frontier share by that seed's finish (seeds_met of seeds_compared)."""
    out = []
    angle, frontier = doc.get("angle"), doc.get("frontier")
    if angle and frontier:
        goal = frontier["by_time"]["mean"][-1]
        reached = _first_time(angle["by_time"]["t_s"], angle["by_time"]["mean"], goal)
        bound = frontier["finish_s"]["mean"]
        check = {
            "target": "angle reaches frontier's final share within frontier's mission time",
            "value": reached,
            "bound": bound,
            "unit": "s",
            "share": goal,
            "met": reached is not None and reached <= bound,
            "frontier_reached": _first_time(
                frontier["by_time"]["t_s"], frontier["by_time"]["mean"], goal
            ),
        }
        if runs and runs.get("angle") and runs.get("frontier"):
            check["seeds_met"], check["seeds_compared"] = _time_seeds(runs)
        out.append(check)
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
        layers = ablation(runs, budgets, horizon)
        gap = doc.get("angle", {}).get("worst_gap")
        target = None
        if gap is not None:
            met = gap["pp"] <= TARGET_GAP_PP
            target = {"target": GAP_TARGET, "bound_pp": TARGET_GAP_PP, **gap, "met": met}
        worlds.append(
            {
                "world": world,
                "robots": robots,
                "curve_targets": curve_targets(world, doc, runs),
                "ablation": layers,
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
