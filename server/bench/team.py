"""`vantage bench team`: how a team scales with its size, and greedy against auction.

One headless mission per (assignment, team size) on a world, without images: simulated
mission time, wall time, panoramas, idle time per robot, bytes shared, line-of-sight
coverage, the blind-spot share (the image-quality metric at the paper's 8229 px), the
planning decision wall times, and the speed-up in simulated time against one robot, with a
plot of it. Each run's summary is kept in OUT/runs/ and reused when asked again, so a long
sweep can be stopped and resumed.
"""

from __future__ import annotations

import json
import resource
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

DEFAULT_SIZES = (1, 2, 5, 10, 20)


def run_key(world: str, planner: str, assignment: str, robots: int) -> str:
    return f"{world}-{planner}-{assignment}-{robots}"


def measure_run(world_name: str, planner: str, assignment: str, robots: int) -> dict:
    """One mission's figures (runs in a worker process: it returns plain data)."""
    from server.evaluation.report import evaluate_captures
    from server.missions.outputs import captures_document, run_metrics
    from server.missions.simulation import SimOptions, SimulatedMission
    from server.worlds.world import load_world

    world = load_world(world_name)
    options = SimOptions(planner=planner, robots=robots, assignment=assignment)
    started = time.perf_counter()
    result = SimulatedMission(world, options).run()
    wall_s = time.perf_counter() - started
    metrics = run_metrics(result)
    quality = evaluate_captures(world, captures_document(result))
    sim_s = result.sim_seconds
    idle = [sim_s - r.busy_s for r in result.robots]
    per_call = [s for s, _ in result.decision_seconds]
    return {
        "world": world.name,
        "planner": planner,
        "assignment": assignment,
        "robots": robots,
        "sim_seconds": round(sim_s, 1),
        "wall_seconds": round(wall_s, 2),
        "panoramas": len(result.captures),
        "idle_seconds_per_robot": round(float(np.mean(idle)), 1),
        "idle_share": round(float(np.mean(idle)) / sim_s, 4) if sim_s else 0.0,
        "bytes_shared": result.bytes_shared,
        "coverage_line_of_sight": metrics["coverage_line_of_sight"],
        "blind_spot_share": quality["share_seen_under_threshold"],
        "unseen_or_under_share": quality["share_all_unseen_or_under"],
        "decision_p95_seconds": round(float(np.percentile(per_call, 95)), 4) if per_call else 0,
        "decision_max_seconds": round(max(per_call), 4) if per_call else 0,
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "termination": result.termination,
    }


def sweep(
    world: str,
    sizes,
    assignments,
    out: Path,
    planner: str = "angle",
    workers: int = 1,
    log: Callable[[str], None] = print,
) -> list[dict]:
    """Every (assignment, size) run, reusing OUT/runs/<key>.json; `workers` at a time."""
    runs = out / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    todo, rows = [], {}
    for assignment in assignments:
        for n in sizes:
            key = run_key(world, planner, assignment, n)
            path = runs / f"{key}.json"
            if path.exists():
                rows[key] = json.loads(path.read_text())
            else:
                todo.append((key, (world, planner, assignment, n)))

    def keep(key: str, row: dict) -> None:
        (runs / f"{key}.json").write_text(json.dumps(row, indent=1))
        rows[key] = row
        log(f"{key}: {row['panoramas']} panoramas, {row['sim_seconds']} s simulated, "
            f"{row['wall_seconds']} s wall")  # fmt: skip

    # Each run in a fresh process, so its peak RSS is its own and not an earlier run's.
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max(1, workers), max_tasks_per_child=1) as pool:
        futures = {key: pool.submit(measure_run, *args) for key, args in todo}
        for key, future in futures.items():
            keep(key, future.result())
    ordered = [rows[run_key(world, planner, a, n)] for a in assignments for n in sizes]
    return with_speedups(ordered)


def with_speedups(rows: list[dict]) -> list[dict]:
    """Each row's speed-up in simulated mission time over the same assignment's smallest
    team (one robot when it ran)."""
    out = []
    for row in rows:
        same = [r for r in rows if r["assignment"] == row["assignment"]]
        base = min(same, key=lambda r: r["robots"])
        speedup = base["sim_seconds"] / row["sim_seconds"] if row["sim_seconds"] else None
        out.append({**row, "speedup_vs": base["robots"], "speedup": round(speedup, 2)})
    return out


COLUMNS = (
    ("robots", "robots"),
    ("assignment", "assignment"),
    ("sim_seconds", "simulated s"),
    ("speedup", "speed-up"),
    ("wall_seconds", "wall s"),
    ("panoramas", "panoramas"),
    ("idle_seconds_per_robot", "idle s / robot"),
    ("bytes_shared", "bytes shared"),
    ("coverage_line_of_sight", "line-of-sight coverage"),
    ("blind_spot_share", "blind-spot share"),
    ("decision_p95_seconds", "decision p95 s"),
    ("peak_rss_mb", "peak RSS MB"),
)


def table_md(rows: list[dict]) -> list[str]:
    """The report's markdown table, one row per run."""
    lines = ["| " + " | ".join(h for _, h in COLUMNS) + " |"]
    lines.append("|" + " --- |" * len(COLUMNS))
    for row in rows:
        cells = []
        for key, _ in COLUMNS:
            value = row.get(key)
            if key in ("coverage_line_of_sight", "blind_spot_share") and value is not None:
                value = f"{100 * value:.1f} %"
            cells.append(str(value))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def write_report(rows: list[dict], out: Path, world: str) -> Path:
    """OUT/team.json, OUT/team.md and OUT/speedup.png; returns the markdown's path."""
    from server.evaluation.figures import speedup_png

    out.mkdir(parents=True, exist_ok=True)
    (out / "team.json").write_text(json.dumps({"world": world, "runs": rows}, indent=1))
    series = {}
    for row in rows:
        series.setdefault(row["assignment"], []).append((row["robots"], row["speedup"]))
    png = speedup_png(sorted(series.items()), title=f"{world}: speed-up in simulated time")
    (out / "speedup.png").write_bytes(png)
    md = [f"# Team scaling on {world}", "", *table_md(rows), "", "![speed-up](speedup.png)", ""]
    (out / "team.md").write_text("\n".join(md))
    return out / "team.md"
