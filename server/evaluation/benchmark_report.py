"""The benchmark's report: report.json, report.md (Table 1, the blind-spot table, the paper's
figures beside ours, panorama efficiency, targets, the quality curves' tables) and its
figures."""

from __future__ import annotations

import json
import os
from pathlib import Path

from server.evaluation.aggregate import (
    PLANNER_LABEL,
    PLANNER_ORDER,
    PLANNER_SHORT,
    TARGET_GAP_PP,
    aggregate,
    fmt_spread,
    generated_summary,
    matched_counts,
    paper_rows,
    quality_curves,
    targets,
)
from server.evaluation.figures import (
    SERIES_COLORS,
    curves_png,
    efficiency_png,
    overlaid_histogram_png,
    side_by_side_png,
)

FIG4_ORDER = ("frontier", "augmented-frontier", "angle")
PLANNER_COLOR = dict(zip(PLANNER_ORDER, SERIES_COLORS, strict=False))
"""One colour per planner in every figure, whichever planners a world has."""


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
    for check in world.get("curve_targets", []):
        verdict = "met" if check["met"] else "**not met**"
        if check["unit"] == "s":
            value = "never" if check["value"] is None else f"{check['value'] / 60:.1f} min"
            lines.append(
                f"Target, {check['target']} ({100 * check['share']:.1f} %): {verdict}; "
                f"reached at {value}, frontier finished at {check['bound'] / 60:.1f} min."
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


def write_curve_figures(curves: list[dict], summaries, figures: Path) -> dict[str, list[str]]:
    """Per world: the planners' mean "all" curves overlaid, against panoramas and against
    mission time (minutes), each seed a thin line. Returns {world key: [file names]}."""
    figures.mkdir(parents=True, exist_ok=True)
    names: dict[str, list[str]] = {}
    for world in curves:
        key = f"{world['world']}-{world['robots']}r"
        by_k, by_t = [], []
        for planner, info in world["planners"].items():
            runs = [
                s
                for s in summaries
                if (s["world"], s["robots"], s["planner"])
                == (world["world"], world["robots"], planner)
                and "error" not in s
                and s.get("curve_all")
            ]
            color, label = PLANNER_COLOR[planner], PLANNER_SHORT[planner]
            mean = info["by_panoramas"]["mean"]
            seeds = [(list(range(len(s["curve_all"]))), s["curve_all"]) for s in runs]
            last = info["finish_panoramas"]["max"]
            by_k.append((label, color, (list(range(len(mean))), mean), seeds, last))
            minutes = [t / 60 for t in info["by_time"]["t_s"]]
            seeds = [
                (
                    [0.0, *(t / 60 for t in s["curve_t"]), s["curve_end_s"] / 60],
                    [*s["curve_all"], s["curve_all"][-1]],
                )
                for s in runs
            ]
            end = info["finish_s"]["max"] / 60
            by_t.append((label, color, (minutes, info["by_time"]["mean"]), seeds, end))
        title = f"{world['world']}, {world['robots']} robot(s): mean over seeds (thin: each seed)"
        (figures / f"{key}_curves_panoramas.png").write_bytes(curves_png(by_k, "panoramas", title))
        (figures / f"{key}_curves_time.png").write_bytes(
            curves_png(by_t, "mission time (min)", title, steps=True)
        )
        names[key] = [f"{key}_curves_panoramas.png", f"{key}_curves_time.png"]
    return names


def write_figures(rows, summaries, root: Path, figures: Path) -> dict[str, list[str]]:
    """Per world: overlaid histograms and the Fig. 4 row of seed 0's maps; one efficiency
    figure for all worlds. Returns {world key: [file names]} ("" for the shared figure)."""
    figures.mkdir(parents=True, exist_ok=True)
    names: dict[str, list[str]] = {}
    by_world: dict = {}
    for r in rows:
        if r["panoramas"] is not None:
            by_world.setdefault((r["world"], r["robots"]), []).append(r)
    panels = []
    for (world, robots), world_rows in by_world.items():
        key = f"{world}-{robots}r"
        series = [
            (PLANNER_LABEL[r["planner"]], r["histogram_share_mean"], PLANNER_COLOR[r["planner"]])
            for r in world_rows
        ]
        edges = world_rows[0]["histogram_edges_px"]
        title = f"{world}, {robots} robot(s): pixels per decimetre, mean over seeds"
        (figures / f"{key}_histograms.png").write_bytes(
            overlaid_histogram_png(series, edges, 20.0, title)
        )
        names[key] = [f"{key}_histograms.png"]
        maps, titles = [], []
        for planner in FIG4_ORDER:
            path = root / "runs" / key / planner / "seed0" / "map.png"
            if path.exists():
                maps.append(path.read_bytes())
                titles.append(f"{PLANNER_LABEL[planner]} (seed 0)")
        if maps:
            (figures / f"{key}_maps.png").write_bytes(side_by_side_png(maps, titles))
            names[key].append(f"{key}_maps.png")
        points = []
        for r in world_rows:
            runs = [
                (s["panoramas"], s["share_seen_under_threshold"])
                for s in summaries
                if (s["world"], s["robots"], s["planner"]) == (world, robots, r["planner"])
                and "error" not in s
                and s["share_seen_under_threshold"] is not None
            ]
            points.append((PLANNER_SHORT[r["planner"]], runs, PLANNER_COLOR[r["planner"]]))
        panels.append((f"{world}, {robots} robot(s)", points))
    if panels:
        (figures / "efficiency.png").write_bytes(efficiency_png(panels))
        names[""] = ["efficiency.png"]
    return names


def write_benchmark_report(
    summaries: list[dict], root: Path, meta: dict, figures: Path | None = None
) -> dict:
    """Write root/report.json, root/report.md and the figures (root/figures by default)."""
    root.mkdir(parents=True, exist_ok=True)
    figures = figures or root / "figures"
    order = [w["label"] for w in meta.get("worlds", [])]

    def rank(s: dict) -> tuple:
        world = order.index(s["world"]) if s["world"] in order else len(order)
        return world, s["robots"], PLANNER_ORDER.index(s["planner"]), s["seed"]

    summaries = sorted(summaries, key=rank)
    rows = aggregate(summaries)
    checks = targets(rows)
    matched = matched_counts(summaries)
    curves = quality_curves(summaries)
    generated = generated_summary(rows, curves)
    names = write_figures(rows, summaries, root, figures)
    for key, files in write_curve_figures(curves, summaries, figures).items():
        names.setdefault(key, []).extend(files)
    doc = {
        **meta,
        "rows": rows,
        "targets": checks,
        "matched_panoramas": matched,
        "curves": curves,
        "generated_set": generated,
        "runs": summaries,
    }
    (root / "report.json").write_text(json.dumps(doc, indent=1))
    link = Path(os.path.relpath(figures.resolve(), root.resolve()))
    run_seconds = sum(s.get("wall_seconds", 0.0) for s in summaries)
    md = [
        "# Vantage benchmark",
        "",
        f"Command: `{meta.get('command', '')}`  ",
        f"Code: {meta.get('code')}, finished {meta.get('finished_utc')}  ",
        (
            "Report only (nothing run by this command); "
            if meta.get("report_only")
            else f"Wall time: {meta.get('wall_seconds', 0):.0f} s, {meta.get('jobs')} processes; "
        )
        + f"{len(summaries)} runs ({sum(bool(s.get('reused')) for s in summaries)} reused from "
        f"earlier invocations), {run_seconds:.0f} s of run wall time in all.",
        "",
        "Means ± sample standard deviation over seeds. Seed 0 starts at the world's default "
        f"starts; seed k >= 1 moves every start by up to {meta.get('start_jitter_m')} m. "
        "Area covered: m² of free cells known in the team's explored map.",
        "",
        "## Table 1: area covered and panoramas",
        "",
        *table_area(rows),
        "",
        "## Blind spots: share of 10 cm wall segments under 20 px (W = 8229)",
        "",
        *table_blind_spots(rows),
        "",
        "## Targets",
        "",
        *table_targets(checks),
        "",
        "Augmented frontier matched to the angle-aware panorama count: "
        + (
            "yes in every run."
            if all(m["ok"] for m in matched)
            else "**no** in "
            + ", ".join(f"{m['world']} seed {m['seed']}" for m in matched if not m["ok"])
        ),
        "",
    ]
    if curves:
        md += [
            "## Quality curves: all segments unseen or under 20 px, by panoramas and by time",
            "",
            "Each run's share after its first k captures in time order (the team's state at "
            "mission time t is the captures made by t); means ± sd over seeds, a run that has "
            "finished keeping its final share.",
            "",
        ]
        for world in curves:
            md += tables_curves(world)
    if generated:
        md += table_generated(generated)
    md += [
        "## Figures",
        "",
    ]
    for files in names.values():
        md += [f"![{name}]({link / name})" for name in files] + [""]
    missing = [s for s in summaries if "error" in s]
    if missing:
        md += ["## Runs not done", ""]
        md += [f"- {s['world']} {s['planner']} seed {s['seed']}: {s['error']}" for s in missing]
        md += [""]
    md += ["## Runs", "", *table_runs([s for s in summaries if "error" not in s]), ""]
    (root / "report.md").write_text("\n".join(md))
    return doc
