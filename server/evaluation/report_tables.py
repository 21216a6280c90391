"""The benchmark report's markdown tables: Table 1, blind spots, targets, runs, the quality
curves of each world, and the generated set."""

from __future__ import annotations

from server.evaluation.aggregate import PLANNER_LABEL, fmt_spread, paper_rows
from server.evaluation.curves import TARGET_GAP_PP


def _pct(value) -> str:
    return "-" if value is None else f"{100 * value:.1f} %"


def _paper(row: dict, key: str, scale: float = 1.0, unit: str = "") -> str:
    figure = paper_rows(row["world"], row["robots"]).get(row["planner"], {}).get(key)
    if figure is None:
        return "-"
    return f"{scale * figure:g}{unit}"


def _name(row: dict) -> str:
    text = PLANNER_LABEL[row["planner"]]
    if row["capped"]:
        text += f" (capped in {row['capped']} of {row['panoramas']['n']})"
    return text


def _table(header: list[str], body: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    return lines + ["| " + " | ".join(cells) + " |" for cells in body]


def _run_rows(rows: list[dict]) -> list[dict]:
    return [r for r in rows if r["panoramas"] is not None]


def table_area(rows: list[dict]) -> list[str]:
    header = ["world", "robots", "planner", "seeds", "area covered (m²)", "paper"]
    header += ["panoramas", "paper", "path (m)", "run wall time (s)"]
    body = [
        [
            r["world"],
            str(r["robots"]),
            _name(r),
            str(r["panoramas"]["n"]),
            fmt_spread(r["area_known_m2"]),
            _paper(r, "area_covered_m2"),
            fmt_spread(r["panoramas"]),
            _paper(r, "panoramas"),
            fmt_spread(r.get("path_length_m"), digits=0),
            fmt_spread(r["wall_seconds"], digits=0),
        ]
        for r in _run_rows(rows)
    ]
    return _table(header, body)


def table_blind_spots(rows: list[dict]) -> list[str]:
    header = ["world", "robots", "planner", "panoramas", "seen segments under 20 px", "paper"]
    header += ["all segments unseen or under 20 px", "well-imaged segments per panorama"]
    header += ["pp of blind-spot share saved per 10 panoramas beyond frontier's"]
    body = []
    for r in _run_rows(rows):
        saved = r["saved_pp_per_10_extra_panoramas"]
        body.append(
            [
                r["world"],
                str(r["robots"]),
                _name(r),
                fmt_spread(r["panoramas"]),
                fmt_spread(r["share_seen"], 100.0) + " %",
                _paper(r, "share_seen_under_threshold", 100.0, " %"),
                fmt_spread(r["share_all"], 100.0) + " %",
                fmt_spread(r["well_imaged_per_panorama"]),
                "-" if saved is None else f"{saved:.2f}",
            ]
        )
    return _table(header, body)


def _target_value(check: dict, value) -> str:
    if check.get("unit") == "panoramas":
        return f"{value:.1f}"
    return _pct(value)


def table_targets(checks: list[dict]) -> list[str]:
    header = ["world", "robots", "target", "angle-aware", "bound", "seeds", "met (mean)"]
    header.append("met in single seeds")
    body = [
        [
            c["world"],
            str(c["robots"]),
            c["target"],
            _target_value(c, c["value"]),
            _target_value(c, c["bound"]),
            str(c["seeds"]),
            "yes" if c["met"] else "**no**",
            f"{c['seeds_met']} of {c['seeds_compared']}",
        ]
        for c in checks
    ]
    return _table(header, body)


def table_runs(summaries: list[dict]) -> list[str]:
    header = ["world", "planner", "seed", "starts", "panoramas", "under 20 px", "wall (s)"]
    body = []
    for s in summaries:
        cells = [s["world"], s["planner"], str(s["seed"])]
        if "error" in s:
            body.append([*cells, "", "", "", "", s["error"]])
            continue
        starts = "; ".join(f"{x:.2f},{y:.2f}" for x, y in s["starts"][:2])
        starts += " ..." if len(s["starts"]) > 2 else ""
        cells += [starts, str(s["panoramas"]), _pct(s["share_seen_under_threshold"])]
        body.append([*cells, f"{s['wall_seconds']:.0f}", s["termination"]])
    return _table([*header, "stop"], body)


def _curve_name(planner: str, info: dict) -> str:
    text = PLANNER_LABEL[planner]
    if info["capped"]:
        text += f" (capped in {info['capped']} of {info['finish_panoramas']['n']})"
    return text


def _share(value: dict | None) -> str:
    return "-" if value is None else fmt_spread(value, 100.0) + " %"


def _minutes(seconds: float) -> str:
    return f"{seconds / 60:.1f}"


def tables_curves(world: dict) -> list[str]:
    """One world's curve tables: "all" shares at equal budgets and at equal mission times,
    the mean share to the common horizon and each planner's worst gap to the best other."""
    planners = world["planners"]
    ref = world["reference"]
    basis = f"{PLANNER_LABEL[ref]}'s mean finish" if ref else "the largest finish (no frontier run)"
    header = ["planner"] + [
        f"{b['panoramas']} panorama{'s' * (b['panoramas'] != 1)} ({100 * b['fraction']:.0f} %)"
        for b in world["at_panoramas"]
    ]
    body = [
        [_curve_name(p, info)] + [_share(b["shares"].get(p)) for b in world["at_panoramas"]]
        for p, info in planners.items()
    ]
    lines = [
        f"### {world['world']}, {world['robots']} robot(s)",
        "",
        f"All segments unseen or under 20 px after n panoramas, n = 25-100 % of {basis} "
        f"({world['reference_panoramas']:.1f} panoramas):",
        "",
        *_table(header, body),
        "",
    ]
    header = ["planner"] + [
        f"{_minutes(t['t_s'])} min ({100 * t['fraction']:.0f} %)" for t in world["at_time"]
    ]
    body = [
        [_curve_name(p, info)] + [_share(t["shares"].get(p)) for t in world["at_time"]]
        for p, info in planners.items()
    ]
    lines += [
        f"The same share at mission time t (captures made by t), t = 25-100 % of {basis} in "
        f"time ({_minutes(world['reference_s'])} min):",
        "",
        *_table(header, body),
        "",
    ]
    n, t = world["horizon_panoramas"], _minutes(world["horizon_s"])
    header = ["planner", "panoramas", "mission time (min)", f"mean share, panoramas 1-{n}"]
    header += [f"mean share, 0-{t} min", "worst gap to the best other (pp)", "at panoramas"]
    header.append("best other there")
    body = []
    for p, info in planners.items():
        gap = info["worst_gap"]
        body.append(
            [
                _curve_name(p, info),
                fmt_spread(info["finish_panoramas"]),
                fmt_spread(info["finish_s"], 1 / 60),
                _share(info["mean_all_to_horizon"]),
                _share(info["time_mean_all_to_horizon"]),
                "-" if gap is None else f"{gap['pp']:+.2f}",
                "-" if gap is None else str(gap["panoramas"]),
                "-" if gap is None else PLANNER_LABEL[gap["best_other"]],
            ]
        )
    lines += [
        f"Mean share over the curve (the area under it) to the common horizon: {n} panoramas "
        f"(the largest finish) and {t} min (the longest run); the worst gap is the mean "
        "curve's largest lead over the lowest of the other planners' mean curves at any "
        "budget from 1 panorama to its own last seed's finish (positive: more blind spots):",
        "",
        *_table(header, body),
        "",
    ]
    return lines + _ablation_lines(world) + _curve_target_lines(world)


def _ablation_lines(world: dict) -> list[str]:
    """Angle minus occupancy at equal budgets: the angle grid's ablation."""
    rows = world.get("ablation")
    if not rows:
        return []
    header = ["", *(f"{r['panoramas']} panoramas" for r in rows)]
    body = [
        [
            "angle - occupancy (pp)",
            *(fmt_spread(r["angle_minus_occupancy"], 100.0, 1) for r in rows),
        ]
    ]
    return [
        "The angle grid's ablation, the same planner on 4 layers and on 1: the difference in "
        "all segments unseen or under 20 px, seed by seed, at the budgets above and where both "
        "have finished (negative: the angle layers leave fewer blind spots):",
        "",
        *_table(header, body),
        "",
    ]


def _curve_target_lines(world: dict) -> list[str]:
    """The targets read off one world's curves, a sentence each."""
    lines = []
    for check in world.get("curve_targets", []):
        verdict = "met" if check["met"] else "**not met**"
        if check["unit"] == "s":
            value = "never" if check["value"] is None else f"{check['value'] / 60:.1f} min"
            own = check.get("frontier_reached")
            own = "" if own is None else f" (its mean curve reaches it at {own / 60:.1f} min)"
            seeds = ""
            if "seeds_met" in check:
                seeds = (
                    f" Seed by seed (its frontier run's final share by that run's finish): "
                    f"met in {check['seeds_met']} of {check['seeds_compared']}."
                )
            lines.append(
                f"Target, {check['target']} ({100 * check['share']:.1f} %): {verdict}; "
                f"reached at {value}, frontier finished at {check['bound'] / 60:.1f} min"
                f"{own}.{seeds}"
            )
        else:
            lines.append(
                f"Target, {check['target']}: {verdict}; {_pct(check['value'])} "
                f"(bound {100 * check['bound']:.1f} %)."
            )
        lines.append("")
    target = world["gap_target"]
    if target is not None:
        verdict = "met" if target["met"] else "**not met**"
        lines += [
            f"Target, {target['target']}: {verdict}; its worst gap is "
            f"{target['pp']:+.2f} pp (bound {TARGET_GAP_PP:g}) at "
            f"{target['panoramas']} panoramas ({100 * target['share']:.1f} % against "
            f"{PLANNER_LABEL[target['best_other']]}'s {100 * target['best_other_share']:.1f} %).",
            "",
        ]
    return lines


def table_generated(summary: dict) -> list[str]:
    """The generated plans as one set: means over plans, and targets met per plan."""
    header = ["planner", "plans", "panoramas", "seen under 20 px", "all unseen or under 20 px"]
    header.append("mean share over the curve")
    body = [
        [
            PLANNER_LABEL[p],
            str(info["plans"]),
            fmt_spread(info["panoramas"]),
            _share(info["share_seen"]),
            _share(info["share_all"]),
            _share(info["mean_all_to_horizon"]),
        ]
        for p, info in summary["planners"].items()
    ]
    met = [[t, f"{m} of {n}"] for t, (m, n) in summary["targets_met"].items()]
    return [
        f"## The generated set: {len(summary['plans'])} plans ({', '.join(summary['plans'])})",
        "",
        "Each plan's means over seeds, then the mean ± sd over the plans:",
        "",
        *_table(header, body),
        "",
        "Targets met, counted over the plans:",
        "",
        *_table(["target", "plans met"], met),
        "",
    ]
