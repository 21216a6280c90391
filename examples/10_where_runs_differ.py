"""10: where two planners' runs image the walls differently, after the same number of
panoramas, on one plan of a finished benchmark folder.

docs/results.md traces the time target's misses to single runs (hall-5, seed 0). This
script draws one: the plan, each planner's first K captures in order with the path between
them, and the 10 cm wall segments that one run images at 20 px or more and the other does
not. It prints one JSON line with both runs' figures at K (mission time, drive between the
captures, the share of segments unseen or under 20 px) and how many segments only each
images well.

    python examples/10_where_runs_differ.py --run out/held6/runs/hall-5-1r --seed 0 \\
        [--panoramas K] [--planners angle frontier] [--world PLAN.yaml] [--out FIG.png]

K defaults to the second planner's panoramas (frontier's finish), capped at each run's own.
The plan is the runs' own (their summary's world, a built-in name or a YAML path read from
the folder the benchmark ran in) unless --world names it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from server.evaluation.metric import DEFAULT_THRESHOLD_PX
from server.evaluation.report import score_captures
from server.worlds.errors import WorldError
from server.worlds.world import load_world

PLANNER_COLOURS = ((40, 80, 220), (235, 130, 0))
ONLY_COLOURS = ((30, 160, 60), (220, 30, 30))
"""Segments well imaged only by the first planner (green) and only by the second (red)."""


def load_run(run_folder: Path, planner: str, seed: int) -> tuple[dict, dict]:
    """(captures.json, summary.json) of one stored run; SystemExit naming what is missing."""
    folder = run_folder / planner / f"seed{seed}"
    try:
        captures = json.loads((folder / "captures.json").read_text())
        summary = json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError) as exc:
        message = f"no finished {planner} run for seed {seed} in {run_folder}: {exc}"
        raise SystemExit(message) from None
    return captures, summary


def first(captures_doc: dict, k: int) -> dict:
    """The same captures document holding only its first k captures."""
    return {**captures_doc, "captures": captures_doc["captures"][:k]}


def compare(world, docs: dict[str, dict], k: int, threshold_px=DEFAULT_THRESHOLD_PX) -> dict:
    """Both runs scored at their first k captures: {"line": the JSON line, "draw": what
    draw() needs}."""
    line, scored = {"panoramas": k}, {}
    for planner, doc in docs.items():
        segments, pixels, xy, _ = score_captures(world, first(doc, k))
        scored[planner] = (pixels, xy)
        drive_m = float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0
        seen = pixels > 0
        under = np.count_nonzero(~seen | (pixels < threshold_px))
        line[planner] = {
            "mission_s": round(float(doc["captures"][k - 1]["t"]), 1),
            "straight_drive_m": round(drive_m, 1),
            "share_all_unseen_or_under": round(under / len(pixels), 4),
            "unseen": int(np.count_nonzero(~seen)),
        }
    (a, (pa, _)), (b, (pb, _)) = scored.items()
    only_a = (pa >= threshold_px) & (pb < threshold_px)
    only_b = (pb >= threshold_px) & (pa < threshold_px)
    line["segments"] = len(pa)
    line[f"well_imaged_only_by_{a}"] = int(only_a.sum())
    line[f"well_imaged_only_by_{b}"] = int(only_b.sum())
    return {"line": line, "draw": (segments, [xy for _, xy in scored.values()], only_a, only_b)}


def draw(world, segments, paths, only_a, only_b, title: str, max_side_px=1200) -> Image.Image:
    """The plan in grey, each planner's captures numbered along its straight-line path, and
    the segments only one of them images well."""
    g = world.geometry
    scale = max(2, min(12, max_side_px // max(g.rows, g.cols)))
    base = np.full((g.rows, g.cols, 3), 250, dtype=np.uint8)
    base[world.solid] = 150
    image = Image.fromarray(base[::-1]).resize((g.cols * scale, g.rows * scale), Image.NEAREST)
    top = 22
    canvas = Image.new("RGB", (image.width, image.height + top), (255, 255, 255))
    canvas.paste(image, (0, top))
    pen = ImageDraw.Draw(canvas)

    def to_image(xy) -> list[tuple[float, float]]:
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        u = (xy[:, 0] - g.origin_x_m) / g.resolution_m * scale
        v = top + (g.rows - (xy[:, 1] - g.origin_y_m) / g.resolution_m) * scale
        return list(zip(u.tolist(), v.tolist(), strict=True))

    for mask, colour in zip((only_a, only_b), ONLY_COLOURS, strict=True):
        for p, q in zip(to_image(segments.p0[mask]), to_image(segments.p1[mask]), strict=True):
            pen.line([p, q], fill=colour, width=max(3, scale))
    r = max(4, scale)
    for xy, colour in zip(paths, PLANNER_COLOURS, strict=True):
        points = to_image(xy)
        if len(points) > 1:
            pen.line(points, fill=colour, width=2)
        for i, (u, v) in enumerate(points, start=1):
            pen.ellipse([u - r, v - r, u + r, v + r], outline=colour, width=2)
            pen.text((u + r + 1, v - r - 2), str(i), fill=colour)
    pen.text((4, 4), title, fill=(30, 30, 30))
    return canvas


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run", type=Path, required=True, help="a benchmark run folder")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--panoramas", type=int, help="K (default: the second's finish)")
    parser.add_argument("--planners", nargs=2, default=("angle", "frontier"))
    parser.add_argument("--world", help="the plan, if not the runs' own")
    parser.add_argument("--out", type=Path, help="where to write the figure (PNG)")
    args = parser.parse_args(argv)
    runs = {p: load_run(args.run, p, args.seed) for p in args.planners}
    counts = [len(doc["captures"]) for doc, _ in runs.values()]
    k = min([counts[1] if args.panoramas is None else args.panoramas, *counts])
    if k < 1:
        raise SystemExit(f"--panoramas must be at least 1, got {k}")
    world_name = args.world or next(iter(runs.values()))[1]["settings"]["world"]
    try:
        world = load_world(world_name)
        scored = compare(world, {p: doc for p, (doc, _) in runs.items()}, k)
    except (WorldError, ValueError) as exc:
        raise SystemExit(f"cannot score {args.run} on {world_name}: {exc}") from None
    line = {"run": str(args.run), "seed": args.seed, **scored["line"]}
    if args.out:
        a, b = args.planners
        title = (
            f"{args.run.name}, seed {args.seed}, {k} panoramas: {a} (blue), {b} (orange); "
            f"walls at 20 px only for {a} (green) / only for {b} (red)"
        )
        draw(world, *scored["draw"], title).save(args.out)
        line["figure"] = str(args.out)
    print(json.dumps(line))
    return 0


if __name__ == "__main__":
    sys.exit(main())
