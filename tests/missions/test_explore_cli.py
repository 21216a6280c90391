"""`vantage explore` (SPEC 2.4): its files, determinism, the augmented baseline, bad input."""

from __future__ import annotations

import json
import math
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from server.cli import main
from server.explore.geometry import FREE, OCCUPIED
from server.missions.core import BUDGET_REACHED
from server.missions.simulation import SimOptions, SimulatedMission
from server.robots.stitch import decode_depth_png
from server.worlds.rosmap import load_map
from server.worlds.shipped import MAPS_DIR
from server.worlds.world import check_starts, load_world

VANTAGE = Path(sys.executable).with_name("vantage")
SHARED_MAPS = MAPS_DIR
CAPTURE_KEYS = {"robot", "index", "x", "y", "yaw", "t"}


def explore(out: Path, *args: str) -> Path:
    """Run `vantage explore` in this process; the output folder."""
    assert main(["explore", *args, "--quiet", "--out", str(out)]) == 0
    return out


def read_json(path: Path) -> dict:
    return json.loads(path.read_text())


def png_header(path: Path) -> tuple[int, int, int, int]:
    """(width, height, bit depth, colour type) from a PNG's IHDR chunk."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    width, height, depth, kind = struct.unpack(">IIBB", data[16:26])
    return width, height, depth, kind


@pytest.fixture(scope="module")
def lab_images(tmp_path_factory):
    """The lab, both robots, two panoramas rendered at 512 px."""
    out = tmp_path_factory.mktemp("lab_images")
    return explore(
        out, "--world", "lab", "--robots", "2", "--max-panoramas", "2", "--panorama-width", "512"
    )


@pytest.fixture(scope="module")
def lab_scans(tmp_path_factory):
    """The lab, both robots, six panoramas, exact scans and no images."""
    out = tmp_path_factory.mktemp("lab_scans")
    return explore(out, "--world", "lab", "--robots", "2", "--max-panoramas", "6", "--no-images")


def test_captures_json_has_the_spec_schema(lab_scans):
    doc = read_json(lab_scans / "captures.json")
    assert set(doc) == {"world", "planner", "seed", "start", "captures", "termination"}
    assert (doc["world"], doc["planner"], doc["seed"]) == ("lab", "angle", 0)
    # Without --start the robots take the world's default starts, in order.
    assert doc["start"] == [[-2.0, 0.0], [-2.0, 1.5]]
    assert doc["termination"] == BUDGET_REACHED
    assert len(doc["captures"]) == 6
    world = load_world("lab")
    for capture in doc["captures"]:
        assert set(capture) == CAPTURE_KEYS
        assert capture["robot"] in (0, 1) and isinstance(capture["index"], int)
        assert not world.solid[world.geometry.cell_of_point(capture["x"], capture["y"])]
        assert -math.pi <= capture["yaw"] <= math.pi and capture["t"] > 0
    first = doc["captures"][:2]
    assert [(c["x"], c["y"]) for c in first] == [(-2.0, 0.0), (-2.0, 1.5)]


def test_metrics_json_has_paths_bytes_time_panoramas_and_area(lab_scans):
    metrics = read_json(lab_scans / "metrics.json")
    assert metrics["panoramas"] == 6
    assert len(metrics["path_length_m"]) == 2 and all(p > 0 for p in metrics["path_length_m"])
    assert metrics["bytes_shared"] > 0 and metrics["messages_shared"] > 0
    assert metrics["wall_seconds"] > 0 and metrics["sim_seconds"] > 0
    assert 0 < metrics["area_covered_m2"] <= metrics["reachable_free_m2"] <= 25.0
    assert 0 < metrics["coverage_line_of_sight"] <= 1
    assert metrics["termination"] == BUDGET_REACHED


def test_metrics_json_holds_the_spec_quality_metric_as_evaluate_scores_it(lab_scans):
    """SPEC 2.4: metrics.json holds 1.6 (the shares under 20 px and the histogram) as well
    as the run statistics; the same numbers as `vantage evaluate` on captures.json."""
    from server.evaluation.report import evaluate_captures

    metrics = read_json(lab_scans / "metrics.json")
    report = evaluate_captures(load_world("lab"), read_json(lab_scans / "captures.json"))
    for key in ("segments", "segments_seen", "share_seen_under_threshold",
                "share_all_unseen_or_under", "histogram_edges_px", "histogram_counts"):  # fmt: skip
        assert metrics[key] == report[key], key
    assert (metrics["width_px"], metrics["threshold_px"], metrics["segment_m"]) == (8229, 20, 0.1)
    assert 0 < metrics["segments_seen"] <= metrics["segments"]
    assert sum(metrics["histogram_counts"]) == metrics["segments_seen"]
    assert 0 <= metrics["share_seen_under_threshold"] <= metrics["share_all_unseen_or_under"] <= 1


def test_no_images_writes_no_panoramas(lab_scans):
    assert not (lab_scans / "panoramas").exists()


def test_the_explored_map_loads_back_on_the_worlds_grid(lab_scans):
    world = load_world("lab")
    explored = load_map(lab_scans / "map.yaml")
    assert explored.geometry == world.geometry
    assert (lab_scans / "map.pgm").is_file()
    free = explored.states == FREE
    occupied = explored.states == OCCUPIED
    # Walls are seen where they are, or on the cell in front of a face that lies on a
    # cell boundary; known floor is floor, but for the odd wall cell at a face that an
    # exact scan ending on a cell corner frees (test_exact_scans_never_free_a_wall_cell).
    solid = world.solid
    near_solid, near_floor = _grow(solid), _grow(~solid)
    assert occupied.any() and not (occupied & ~near_solid).any()
    assert (free & solid).sum() <= 2 and not (free & solid & ~near_floor).any()
    area_m2 = free.sum() * world.geometry.resolution_m**2
    assert area_m2 == pytest.approx(
        read_json(lab_scans / "metrics.json")["area_covered_m2"], abs=0.01
    )


def _grow(mask: np.ndarray) -> np.ndarray:
    """mask and its 4-neighbours."""
    out = mask.copy()
    out[1:] |= mask[:-1]
    out[:-1] |= mask[1:]
    out[:, 1:] |= mask[:, :-1]
    out[:, :-1] |= mask[:, 1:]
    return out


def test_panoramas_are_8_bit_rgb_and_16_bit_depth_of_the_spec_size(lab_images):
    width = 512
    height = round(width / math.pi * math.tan(math.radians(22.5)))
    doc = read_json(lab_images / "captures.json")
    assert len(doc["captures"]) == 2
    for capture in doc["captures"]:
        folder = lab_images / "panoramas" / str(capture["robot"])
        k = capture["index"]
        assert png_header(folder / f"{k}_color.png") == (width, height, 8, 2)  # RGB
        assert png_header(folder / f"{k}_depth.png") == (width, height, 16, 0)  # grey
        with Image.open(folder / f"{k}_color.png") as image:
            assert image.mode == "RGB"
            assert np.asarray(image).std() > 5, "the panorama shows something"
        depth_m = decode_depth_png((folder / f"{k}_depth.png").read_bytes())
        assert 0.5 <= np.median(depth_m[depth_m > 0]) <= 4.5
        meta = read_json(folder / f"{k}.json")
        assert (meta["robot"], meta["index"], meta["t"]) == (capture["robot"], k, capture["t"])
        assert (meta["x"], meta["y"]) == pytest.approx((capture["x"], capture["y"]))
        assert (meta["width"], meta["height"]) == (width, height)
        assert meta["vertical_fov_deg"] == 45
        assert meta["depth_scale"] == 1000 and meta["depth_kind"] == "range"
        assert meta["camera_height_m"] > 0


def test_the_same_seed_gives_the_same_captures(tmp_path):
    args = ("--world", "hallway", "--max-panoramas", "4", "--no-images", "--seed", "3")
    a, b = explore(tmp_path / "a", *args), explore(tmp_path / "b", *args)
    assert read_json(a / "captures.json")["seed"] == 3
    assert (a / "captures.json").read_bytes() == (b / "captures.json").read_bytes()
    assert (a / "map.pgm").read_bytes() == (b / "map.pgm").read_bytes()
    ma, mb = read_json(a / "metrics.json"), read_json(b / "metrics.json")
    ma.pop("wall_seconds"), mb.pop("wall_seconds")
    assert ma == mb


def test_rendered_panoramas_are_deterministic(lab_images, tmp_path):
    again = explore(
        tmp_path / "again",
        "--world",
        "lab",
        "--robots",
        "2",
        "--max-panoramas",
        "2",
        "--panorama-width",
        "512",
    )
    pngs = sorted(p.relative_to(lab_images) for p in lab_images.glob("panoramas/*/*.png"))
    assert len(pngs) == 4
    assert pngs == sorted(p.relative_to(again) for p in again.glob("panoramas/*/*.png"))
    for name in pngs:
        assert (lab_images / name).read_bytes() == (again / name).read_bytes(), name
    assert (lab_images / "captures.json").read_bytes() == (again / "captures.json").read_bytes()


def _distance_to_polyline(point, path: np.ndarray) -> float:
    a, b = path[:-1], path[1:]
    ab = b - a
    length2 = np.maximum((ab**2).sum(axis=1), 1e-18)
    s = np.clip(((np.asarray(point) - a) * ab).sum(axis=1) / length2, 0.0, 1.0)
    return float(np.hypot(*(a + s[:, None] * ab - point).T).min())


def test_augmented_frontier_places_the_matched_count_on_the_frontier_path(tmp_path):
    out = explore(
        tmp_path,
        "--world",
        "lab",
        "--planner",
        "augmented-frontier",
        "--match-panoramas",
        "5",
        "--no-images",
    )
    doc = read_json(out / "captures.json")
    metrics = read_json(out / "metrics.json")
    assert doc["planner"] == "augmented-frontier"
    assert len(doc["captures"]) == 5 == metrics["panoramas"] == metrics["matched_panoramas"]
    world = load_world("lab")
    frontier = SimulatedMission(world, SimOptions(planner="frontier")).run()
    assert metrics["frontier_panoramas"] == len(frontier.captures)
    path = np.array(frontier.robots[0].trajectory)
    assert len(path) > 1
    for capture in doc["captures"]:
        xy = (capture["x"], capture["y"])
        assert _distance_to_polyline(xy, path) <= world.geometry.resolution_m, xy
    # Evenly spaced from the start to where the frontier robot stopped.
    assert (doc["captures"][0]["x"], doc["captures"][0]["y"]) == pytest.approx(path[0])
    assert (doc["captures"][-1]["x"], doc["captures"][-1]["y"]) == pytest.approx(path[-1])
    times = [c["t"] for c in doc["captures"]]
    assert times == sorted(times)


def vantage(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(VANTAGE), *args], capture_output=True, text=True, timeout=timeout, check=False
    )


def test_the_command_prints_a_one_line_summary(tmp_path):
    done = vantage(
        "explore",
        "--world",
        "lab",
        "--robots",
        "2",
        "--start",
        "-2,0",
        "--start",
        "-2,1.5",
        "--max-panoramas",
        "3",
        "--no-images",
        "--quiet",
        "--out",
        str(tmp_path),
    )
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("lab: angle, 2 robot(s), 3 panoramas")
    assert str(tmp_path) in lines[0]
    assert read_json(tmp_path / "captures.json")["start"] == [[-2.0, 0.0], [-2.0, 1.5]]


@pytest.mark.parametrize(
    ("args", "names"),
    [
        (("--world", "atlantis"), ["unknown world 'atlantis'"]),
        (("--world", "/nonexistent/atlantis.yaml"), ["/nonexistent/atlantis.yaml", "not found"]),
        (("--world", "lab", "--start", "100,100"), ["start 0", "outside the map"]),
        (("--world", "lab", "--start", "0.6,-0.4"), ["start 0", "inside a wall"]),
        (("--world", "lab", "--start", "2.55,0"), ["start 0", "inside a wall"]),
        (("--world", "lab", "--robots", "2", "--start", "-2,0"), ["--start", "2 robots"]),
        (("--world", "lab", "--robots", "0"), ["at least one robot"]),
        (("--world", "lab", "--robots", "200"), ["starts fit 1.0 m apart", "not 200"]),
        (("--world", "lab", "--max-panoramas", "0"), ["max_panoramas"]),
        (("--world", "lab", "--seed", "-5"), ["argument --seed: must be >= 0, got -5"]),
        (
            ("--world", "lab", "--planner", "augmented-frontier", "--match-panoramas", "0"),
            ["--match-panoramas"],
        ),
    ],
    ids=[
        "unknown-world",
        "missing-yaml",
        "start-off-map",
        "start-in-table",
        "start-in-wall",
        "start-count",
        "no-robots",
        "too-many-robots",
        "zero-budget",
        "negative-seed",
        "zero-match",
    ],
)
def test_bad_input_is_one_line_naming_the_problem(tmp_path, args, names):
    done = vantage("explore", *args, "--no-images", "--quiet", "--out", str(tmp_path / "out"))
    assert done.returncode != 0
    assert done.stdout == ""
    assert "Traceback" not in done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    # argparse's own refusals name the subcommand: "vantage explore: error: ...".
    assert lines[0].startswith(("vantage: error: ", "vantage explore: error: "))
    for name in names:
        assert name in lines[0]
    assert not (tmp_path / "out" / "captures.json").exists()


def test_an_out_path_that_is_a_file_is_refused(tmp_path):
    taken = tmp_path / "taken"
    taken.write_text("")
    done = vantage("explore", "--world", "lab", "--no-images", "--out", str(taken))
    assert done.returncode != 0 and "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines() == [
        f"vantage: error: --out {taken} is a file, not a folder"
    ]


@pytest.mark.parametrize("world", [str(SHARED_MAPS / "lse_arena.yaml"), "small_house"])
def test_a_shared_ros_map_is_a_world(tmp_path, world):
    done = vantage(
        "explore",
        "--world",
        world,
        "--max-panoramas",
        "3",
        "--no-images",
        "--quiet",
        "--out",
        str(tmp_path),
    )
    assert done.returncode == 0, done.stderr
    assert len(done.stdout.strip().splitlines()) == 1
    name = Path(world).stem
    doc = read_json(tmp_path / "captures.json")
    assert doc["world"] == name and 1 <= len(doc["captures"]) <= 3
    source = load_map(SHARED_MAPS / f"{name}.yaml")
    assert load_map(tmp_path / "map.yaml").geometry == source.geometry
    assert read_json(tmp_path / "metrics.json")["area_covered_m2"] > 5


def test_more_robots_than_default_starts_and_the_auction(tmp_path):
    """The lab has 2 default starts: a third robot is placed beside the first."""
    out = explore(
        tmp_path, "--world", "lab", "--robots", "3", "--assignment", "auction",
        "--max-panoramas", "5", "--no-images",
    )  # fmt: skip
    doc = read_json(out / "captures.json")
    assert doc["start"][:2] == [[-2.0, 0.0], [-2.0, 1.5]] and len(doc["start"]) == 3
    check_starts(load_world("lab"), [tuple(s) for s in doc["start"]])
    assert len(doc["captures"]) == 5 and {c["robot"] for c in doc["captures"]} == {0, 1, 2}
