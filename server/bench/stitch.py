"""Times the simulated camera and the stitcher: `vantage bench stitch [--json]`.

    python -m server.bench.stitch [--world hallway] [--widths 2048 8229] [--repeats 5] [--json]

Capture is 36 frames at 640x480 from a world's first start; stitching is one
panorama per width from those frames. Each figure is the median of --repeats
runs after a warm-up (which also compiles the numba kernels on a cold cache).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numba

from server.robots.camera import Camera, capture_frames
from server.robots.stitch import render_panorama, stitch
from server.worlds.world import load_world


def _median_seconds(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def measure(world_name: str = "hallway", widths=(2048, 8229), repeats: int = 5) -> dict:
    world = load_world(world_name)
    x, y = world.starts[0]
    camera = Camera(depth_noise_m=0.03)
    out = {"world": world_name, "threads": numba.get_num_threads(), "repeats": repeats}
    out["capture_36_s"] = _median_seconds(lambda: capture_frames(world, x, y, 0.0, camera), repeats)
    frames = capture_frames(world, x, y, 0.0, camera)
    for w in widths:
        out[f"stitch_{w}_s"] = _median_seconds(lambda w=w: stitch(frames, w), repeats)
        out[f"render_panorama_{w}_s"] = _median_seconds(
            lambda w=w: render_panorama(world, x, y, 0.0, w), repeats
        )
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--world", default="hallway")
    parser.add_argument("--widths", type=int, nargs="+", default=[2048, 8229])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", action="store_true", help="one JSON line only")
    args = parser.parse_args(argv)
    result = measure(args.world, tuple(args.widths), args.repeats)
    if not args.json:
        for key, value in result.items():
            print(f"{key:>24}: {value:.3f}" if isinstance(value, float) else f"{key:>24}: {value}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
