"""Generated floor plans: deterministic files, closed and fully reachable plans, starts the
loader uses, the ROS map round trip, the benchmark set and `vantage worlds generate`."""

from __future__ import annotations

import math

import numpy as np
import pytest

from server.cli import main
from server.cli import worlds as worlds_cli
from server.evaluation.visibility import reachable_free
from server.explore.distance import distance_to_mask_cells
from server.explore.geometry import FREE, OCCUPIED, UNKNOWN
from server.missions.outputs import run_metrics
from server.missions.simulation import SimOptions, SimulatedMission
from server.worlds import generate
from server.worlds.generate import (
    BENCHMARK_PLANS,
    KIND_CHOICES,
    KINDS,
    MARGIN_CELLS,
    MAX_FREE_M2,
    MIN_FREE_M2,
    POCKET_REACH_M,
    generate_plan,
    generated_set,
    plan_files,
    write_plan,
)
from server.worlds.rosmap import MapError, load_map
from server.worlds.starts import label_regions, traversable_of
from server.worlds.world import WorldError, check_starts, load_world

SEEDS = (0, 1, 2)
RADIUS_M = 0.2


@pytest.fixture(scope="module")
def plans():
    return {(kind, seed): generate_plan(seed, kind) for kind in KINDS for seed in SEEDS}


def wall_runs(mask: np.ndarray):
    """Lengths of the runs of True along every row and column that have False on both sides."""
    for grid in (mask, mask.T):
        for line in grid:
            edges = np.flatnonzero(np.diff(np.concatenate([[0], line.astype(np.int8), [0]])))
            for a, b in zip(edges[::2], edges[1::2], strict=True):
                if a > 0 and b < len(line):
                    yield int(b - a)


def test_a_seed_and_kind_give_byte_identical_files_and_seeds_differ():
    for kind in KIND_CHOICES:
        first = plan_files(generate_plan(5, kind))
        assert plan_files(generate_plan(5, kind)) == first
        pgm = {name[-4:]: data for name, data in plan_files(generate_plan(6, kind)).items()}
        assert pgm[".pgm"] not in first.values()


def test_mixed_draws_every_kind_and_is_that_kind_with_that_seed():
    drawn = {generate.resolve_kind(seed) for seed in range(40)}
    assert drawn == set(KINDS)
    for seed in range(3):
        mixed = generate_plan(seed)
        assert mixed.name == f"{mixed.kind}-{seed}"
        assert plan_files(mixed) == plan_files(generate_plan(seed, mixed.kind))


def test_bad_seeds_and_kinds_are_value_errors():
    for seed in (-1, 1.5, True, "3"):
        with pytest.raises(ValueError, match="seed"):
            generate_plan(seed)
    with pytest.raises(ValueError, match="unknown plan kind 'maze'"):
        generate_plan(0, "maze")


def test_every_free_cell_is_reachable_from_the_start_by_a_robot(plans):
    for (kind, seed), plan in plans.items():
        where = f"{kind}-{seed}"
        free = ~plan.solid
        start = plan.starts[0]
        assert (reachable_free(plan.solid, plan.geometry, start) == free).all(), where
        traversable = traversable_of(plan.solid, RADIUS_M, plan.geometry.resolution_m)
        _, n = label_regions(traversable)
        assert n == 1, f"{where}: {n} regions a robot can stand in"
        # and the robot's body comes within POCKET_REACH_M of every free cell
        reach_m = distance_to_mask_cells(traversable) * plan.geometry.resolution_m
        assert reach_m[free].max() <= POCKET_REACH_M + 1e-9, where


def test_the_outer_wall_closes_every_plan(plans):
    for (kind, seed), plan in plans.items():
        states = plan.states
        border = np.concatenate([states[0], states[-1], states[:, 0], states[:, -1]])
        assert (border == UNKNOWN).all(), f"{kind}-{seed}"
        free = np.pad(states == FREE, 1)
        near_free = np.zeros_like(free)
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                near_free |= np.roll(np.roll(free, dr, 0), dc, 1)
        # no free cell touches unknown space, even diagonally: an occupied wall lies between
        assert not (near_free[1:-1, 1:-1] & (states == UNKNOWN)).any(), f"{kind}-{seed}"
        assert (plan.solid == (states != FREE)).all()


@pytest.mark.parametrize("kind", KINDS)
def test_free_areas_are_in_the_stated_range(kind):
    assert 80.0 <= MIN_FREE_M2 < MAX_FREE_M2 <= 250.0
    areas = [generate_plan(seed, kind).free_area_m2 for seed in range(8)]
    assert all(MIN_FREE_M2 <= a <= MAX_FREE_M2 for a in areas), areas
    assert len(set(areas)) == len(areas)


def test_walls_are_01_to_02_m_and_doors_at_least_08_m(plans):
    res = 0.05
    for (kind, seed), plan in plans.items():
        walls = plan.solid & ~plan.furniture
        if kind != "curved":  # arcs and their door jambs end in thin tips on the grid
            assert min(wall_runs(walls)) >= round(0.1 / res), f"{kind}-{seed}"
        if kind in ("office", "clutter", "hall"):  # all walls inside the footprint
            inside = np.zeros_like(walls)
            inside[MARGIN_CELLS:-MARGIN_CELLS, MARGIN_CELLS:-MARGIN_CELLS] = True
            to_space = distance_to_mask_cells(~walls)  # free or furniture set against it
            # 0.2 m is 4 cells: 2 from free space, 2 sqrt 2 where two such walls cross
            assert to_space[walls & inside].max() <= 2 * math.sqrt(2) + 1e-9, f"{kind}-{seed}"
        for door in plan.doors:
            assert door.width_m >= 0.8
            if door.along == "arc":
                continue
            r, c = plan.geometry.cell_of_point(door.x_m, door.y_m)
            line = ~plan.solid[r, :] if door.along == "x" else ~plan.solid[:, c]
            i = c if door.along == "x" else r
            lo, hi = i, i
            while line[lo - 1]:
                lo -= 1
            while line[hi + 1]:
                hi += 1
            assert (hi - lo + 1) * res >= 0.8 - 1e-9, f"{kind}-{seed}: {door}"
    for seed in SEEDS:
        office = plans[("office", seed)]
        assert len(office.doors) >= 4, "every office room has a door onto the corridor"


def test_every_kind_loads_as_a_world_with_the_generated_starts(tmp_path, plans):
    for kind in KINDS:
        plan = plans[(kind, 0)]
        path = write_plan(plan, tmp_path)
        assert path == tmp_path / f"{kind}-0.yaml"
        world = load_world(path)
        assert world.name == f"{kind}-0"
        assert world.starts == plan.starts and len(world.starts) == 5
        assert (world.solid == plan.solid).all()
        check_starts(world, world.starts)
        for x, y in world.starts:
            r, c = world.geometry.cell_of_point(x, y)
            clearance_m = distance_to_mask_cells(world.solid)[r, c] * 0.05
            assert clearance_m >= 0.6
        # the origin puts the building's lower-left corner at (0, 0)
        g = world.geometry
        assert (g.origin_x_m, g.origin_y_m) == (-MARGIN_CELLS * 0.05, -MARGIN_CELLS * 0.05)


def test_the_yaml_and_pgm_round_trip_through_the_map_reader(tmp_path, plans):
    plan = plans[("curved", 1)]
    path = write_plan(plan, tmp_path)
    m = load_map(path)
    assert m.geometry == plan.geometry
    assert (m.states == plan.states).all()
    assert m.metadata.mode == "trinary" and m.metadata.starts == plan.starts
    pgm = (tmp_path / "curved-1.pgm").read_bytes()
    assert pgm.startswith(f"P5\n{plan.geometry.cols} {plan.geometry.rows}\n255\n".encode())
    assert set(np.unique(np.frombuffer(pgm[-plan.states.size :], np.uint8))) == {0, 205, 254}
    # 0 occupied, 254 free, 205 unknown; image row 0 is the map's top row
    image = np.frombuffer(pgm[-plan.states.size :], np.uint8).reshape(plan.states.shape)
    grey = {FREE: 254, OCCUPIED: 0, UNKNOWN: 205}
    assert all((image[::-1][plan.states == s] == g).all() for s, g in grey.items())


def test_the_yaml_starts_key_is_checked(tmp_path, plans):
    plan = plans[("office", 0)]
    path = write_plan(plan, tmp_path)
    text = path.read_text()
    lines = [ln for ln in text.splitlines() if not ln.startswith("starts:")]
    path.write_text("\n".join([*lines, "starts: [[0.5, oops]]"]) + "\n")
    with pytest.raises(MapError, match="'starts' must be a list of"):
        load_map(path)
    path.write_text("\n".join([*lines, "starts: [[-0.2, -0.2]]"]) + "\n")
    with pytest.raises(WorldError, match=r"office-0.yaml: 'starts': start 0 .*inside a wall"):
        load_world(path)
    path.write_text("\n".join(lines) + "\n")  # without the key: the loader's own rule
    assert load_world(path).starts == plan.starts


def test_drop_pockets_fills_what_the_robot_cannot_reach():
    """A 3 x 2 m room with a 1 x 1 m closet behind a 0.25 m slot (0.05 m cells):

    ####################
    #..........#########
    #.................##   <- slot 0.25 m wide, 0.5 m long, into the closet
    #..........####...##
    ####################
    """
    solid = np.ones((60, 100), dtype=bool)
    solid[10:50, 10:70] = False  # the room
    solid[30:35, 70:80] = False  # the slot
    solid[20:40, 80:90] = False  # the closet
    out = generate._drop_pockets(solid)
    assert not out[10:50, 10:70].any()  # the room is untouched
    assert out[20:40, 80:90].all()  # the closet is filled
    # the slot's mouth, within POCKET_REACH_M of where the robot stands, is kept
    assert not out[30:35, 70:73].any() and out[30:35, 76:80].all()


def test_the_benchmark_set_is_two_of_each_kind_and_reused(tmp_path):
    paths = generated_set(tmp_path)
    assert [p.name for p in paths] == [f"{k}-{s}.yaml" for k, s in BENCHMARK_PLANS]
    assert sorted(k for k, _ in BENCHMARK_PLANS) == sorted(KINDS * 2)
    stamps = {p: p.stat().st_mtime_ns for p in tmp_path.iterdir()}
    changed = paths[0].with_suffix(".pgm")
    changed.write_bytes(b"stale")
    assert generated_set(tmp_path) == paths
    assert changed.read_bytes() == plan_files(generate_plan(1, "office"))[changed.name]
    assert all(p.stat().st_mtime_ns == t for p, t in stamps.items() if p != changed)
    assert generated_set(tmp_path, count=5) == paths[:5]
    with pytest.raises(ValueError, match="count"):
        generated_set(tmp_path, count=11)


def test_a_frontier_mission_sees_a_generated_plan(tmp_path, plans):
    world = load_world(write_plan(plans[("clutter", 1)], tmp_path))
    result = SimulatedMission(world, SimOptions(planner="frontier")).run()
    assert run_metrics(result)["coverage_line_of_sight"] >= 0.9


def test_the_cli_writes_plans_that_explore_takes(tmp_path, capsys):
    out = tmp_path / "plans"
    assert main(["worlds", "generate", "--seed", "3", "--kind", "office", "--out", str(out)]) == 0
    assert capsys.readouterr().out.split() == [
        str(out / "office-3.yaml"),
        str(out / "office-3.pgm"),
    ]
    assert main(["worlds", "generate", "--seed", "7", "--count", "3", "--out", str(out)]) == 0
    written = capsys.readouterr().out.split()
    assert [p.rsplit("-", 1)[1] for p in written[::2]] == ["7.yaml", "8.yaml", "9.yaml"]
    assert all(p.endswith(".pgm") for p in written[1::2])
    run = tmp_path / "run"
    argv = ["explore", "--world", str(out / "office-3.yaml"), "--planner", "frontier"]
    assert main([*argv, "--no-images", "--quiet", "--out", str(run)]) == 0
    assert (run / "captures.json").is_file()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--seed", "-1"], "--seed must be >= 0, got -1"),
        (["--seed", "1", "--kind", "maze"], "unknown --kind 'maze'; the kinds are office"),
        (["--seed", "1", "--count", "0"], "--count must be >= 1"),
        (["--seed", "1", "--out", "FILE"], "is a file, not a folder"),
    ],
)
def test_cli_errors_are_one_line_and_exit_2(tmp_path, capsys, argv, message):
    afile = tmp_path / "afile"
    afile.write_text("")
    argv = [str(afile) if a == "FILE" else a for a in argv]
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "out")]
    assert main(["worlds", "generate", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert not (tmp_path / "out").exists()


def test_the_cli_lists_the_generators_kinds():
    assert worlds_cli.KIND_CHOICES == KIND_CHOICES
    assert math.isclose(0.05, generate.RES_M)
