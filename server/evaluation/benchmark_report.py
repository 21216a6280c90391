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
    aggregate,
    matched_counts,
    targets,
)
from server.evaluation.curves import generated_summary, quality_curves
from server.evaluation.figures import (
    SERIES_COLORS,
    curves_png,
    efficiency_png,
    overlaid_histogram_png,
    side_by_side_png,
)
from server.evaluation.report_tables import (
    table_area,
    table_blind_spots,
    table_generated,
    table_runs,
    table_targets,
    tables_curves,
)

FIG4_ORDER = ("frontier", "augmented-frontier", "angle")
PLANNER_COLOR = dict(zip(PLANNER_ORDER, SERIES_COLORS, strict=False))
"""One colour per planner in every figure, whichever planners a world has."""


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
        title = f"{world}, {robots} robot(s): pixels per 10 cm segment, mean over seeds"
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
    md = _head(doc) + _curves_md(curves, generated) + _figures_md(names, link)
    missing = [s for s in summaries if "error" in s]
    if missing:
        md += ["## Runs not done", ""]
        md += [f"- {s['world']} {s['planner']} seed {s['seed']}: {s['error']}" for s in missing]
        md += [""]
    md += ["## Runs", "", *table_runs([s for s in summaries if "error" not in s]), ""]
    (root / "report.md").write_text("\n".join(md))
    return doc


def _options_line(options: dict | None) -> list[str]:
    """The planner options the runs were set with (`--set`), if any."""
    if not options:
        return []
    settings = ", ".join(f"`{name}={value}`" for name, value in sorted(options.items()))
    return ["", f"Planner options set for every planner that reads them: {settings}."]


def _head(doc: dict) -> list[str]:
    """The report up to the targets: what ran, Table 1, blind spots, targets."""
    meta, summaries, rows = doc, doc["runs"], doc["rows"]
    checks, matched = doc["targets"], doc["matched_panoramas"]
    run_seconds = sum(s.get("wall_seconds", 0.0) for s in summaries)
    return [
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
        *_options_line(meta.get("planner_options")),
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


def _curves_md(curves: list[dict], generated: dict | None) -> list[str]:
    md = []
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
    return md


def _figures_md(names: dict[str, list[str]], link: Path) -> list[str]:
    md = ["## Figures", ""]
    for files in names.values():
        md += [f"![{name}]({link / name})" for name in files] + [""]
    return md
