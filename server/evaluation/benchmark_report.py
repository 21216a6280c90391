"""The benchmark's report: report.json, report.md (Table 1, the blind-spot table, the paper's
figures beside ours, panorama efficiency, targets) and its figures."""

from __future__ import annotations

import json
import os
from pathlib import Path

from server.evaluation.aggregate import (
    PLANNER_LABEL,
    PLANNER_ORDER,
    PLANNER_SHORT,
    aggregate,
    fmt_spread,
    matched_counts,
    paper_rows,
    targets,
)
from server.evaluation.figures import (
    SERIES_COLORS,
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


def table_targets(checks: list[dict]) -> list[str]:
    header = ["world", "robots", "target", "angle-aware", "bound", "seeds", "met (mean)"]
    header.append("met in single seeds")
    body = [
        [
            c["world"],
            str(c["robots"]),
            c["target"],
            _pct(c["value"]),
            _pct(c["bound"]),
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
    names = write_figures(rows, summaries, root, figures)
    doc = {
        **meta,
        "rows": rows,
        "targets": checks,
        "matched_panoramas": matched,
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
