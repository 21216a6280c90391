"""Worlds: built-ins, ROS maps as worlds, start checks and default starts, posters."""

from __future__ import annotations

import math

import numpy as np
import pytest

from server.explore.distance import distance_to_mask_cells
from server.explore.geometry import GridGeometry
from server.worlds.builtin import BUILTIN_WORLDS, builtin_world, hallway, lab, office
from server.worlds.posters import FACE_NORMALS, place_posters
from server.worlds.rosmap import MapError, load_map
from server.worlds.shipped import MAPS_DIR
from server.worlds.starts import default_starts
from server.worlds.world import World, WorldError, check_starts, load_world, make_world

MAPS = MAPS_DIR
SHIPPED = ("lse_arena", "small_house", "depot", "willow")


def clearance_m(world: World, x: float, y: float) -> float:
    r, c = world.geometry.cell_of_point(x, y)
    return float(distance_to_mask_cells(world.solid)[r, c]) * world.geometry.resolution_m


def rooms_world(name="rooms", res=0.1) -> World:
    """Two 4 x 3 m rooms 1 m apart with no door between them, at 0.1 m:

    ##############
    #....#  #....#
    #....#  #....#     west room x 0..4, east room x 5..9, y 0..3
    ##############
    """
    geometry = GridGeometry(-0.1, -0.1, res, 32, 92)
    solid = np.ones(geometry.shape, dtype=bool)
    solid[1:31, 1:41] = False
    solid[1:31, 51:91] = False
    return make_world(name, geometry, solid, posters=())


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_map_is_a_world(name):
    m = load_map(f"{MAPS}/{name}.yaml")
    world = load_world(f"{MAPS}/{name}.yaml")
    assert world.geometry == m.geometry  # the map's own resolution, depot's 0.04 included
    assert (world.solid == (m.states != 0)).all()  # occupied and unknown are solid
    assert 1 <= len(world.starts) <= 5
    check_starts(world, world.starts)
    # The shipped maps all have room for the preferred 0.6 m of clearance.
    for x, y in world.starts:
        assert clearance_m(world, x, y) >= 0.6
    for (xa, ya), (xb, yb) in zip(world.starts, world.starts[1:], strict=False):
        assert math.hypot(xa - xb, ya - yb) >= 1.0 - 1e-9
    assert world.posters, "long straight walls carry posters"


def test_depot_keeps_its_resolution():
    world = load_world(f"{MAPS}/depot.yaml")
    assert world.geometry.resolution_m == 0.04
    assert world.free_area_m2 == pytest.approx(272.9, abs=0.5)


def test_builtin_hallway():
    world = builtin_world("hallway")
    g = world.geometry
    # An 8 x 14 m space inside 0.1 m outer walls.
    assert (g.cols * g.resolution_m, g.rows * g.resolution_m) == pytest.approx((8.2, 14.2))
    assert g.resolution_m == 0.05
    assert 100 <= world.free_area_m2 <= 115
    assert world.starts == ((0.95, 1.0),)
    check_starts(world, world.starts)


def test_builtin_office():
    world = builtin_world("office")
    assert world.geometry.resolution_m == 0.05
    assert world.free_area_m2 == pytest.approx(570, abs=15)
    assert len(world.starts) == 5
    check_starts(world, world.starts)


def test_builtin_lab():
    world = builtin_world("lab")
    g = world.geometry
    assert world.starts == ((-2.0, 0.0), (-2.0, 1.5))
    check_starts(world, world.starts)
    # The room is 5 x 5 m, centred on the origin: the cells just inside are free,
    # those just outside solid.
    for x, y in ((-2.45, -1.0), (2.45, 1.0), (-1.5, 2.45), (-1.0, -2.45)):
        assert not world.solid[g.cell_of_point(x, y)]
    for x, y in ((-2.55, 0.0), (2.55, 0.0), (0.0, 2.55), (0.0, -2.55)):
        assert world.solid[g.cell_of_point(x, y)]
    assert 18 <= world.free_area_m2 <= 25


@pytest.mark.parametrize("draw", [hallway, office, lab])
def test_builtin_worlds_are_deterministic(draw):
    a, b = draw(), draw()
    assert (a.solid == b.solid).all()
    assert (a.base_color == b.base_color).all()
    assert a.starts == b.starts
    assert len(a.posters) == len(b.posters) > 0
    for p, q in zip(a.posters, b.posters, strict=True):
        assert (p.face, p.center_x_m, p.center_y_m) == (q.face, q.center_x_m, q.center_y_m)
        assert p.title == q.title
        assert (p.texture == q.texture).all()


def test_world_arrays_are_read_only():
    world = builtin_world("lab")
    with pytest.raises(ValueError):
        world.solid[0, 0] = False


def test_load_world_names_and_errors(tmp_path):
    assert load_world("lab") is builtin_world("lab")
    with pytest.raises(WorldError, match="unknown world 'moon'") as info:
        load_world("moon")
    for name in BUILTIN_WORLDS:
        assert name in str(info.value)
    with pytest.raises(MapError, match="not found"):
        load_world(tmp_path / "missing.yaml")
    with pytest.raises(WorldError, match="unknown built-in world"):
        builtin_world("moon")


def test_check_starts_accepts_a_good_start():
    world = rooms_world()
    check_starts(world, [(1.0, 1.5), (3.0, 1.5)])


@pytest.mark.parametrize(
    ("starts", "message"),
    [
        ([], "no start given"),
        ([(20.0, 1.0)], r"start 0 \(20.00, 1.00\): outside the map"),
        ([(1.0, 1.5), (4.55, 1.5)], r"start 1 \(4.55, 1.50\): inside a wall"),
        ([(0.05, 1.5)], r"start 0 \(0.05, 1.50\): too close to a wall: clearance 0.10 m"),
        ([(1.0, 1.5), (1.2, 1.5)], r"start 1 \(1.20, 1.50\): overlaps start 0"),
        ([(1.0, 1.5), (7.0, 1.5)], r"start 1 \(7.00, 1.50\): unreachable from start 0"),
        ([(1.0, float("nan"))], "not a finite position"),
    ],
)
def test_check_starts_names_the_problem_and_the_start(starts, message):
    with pytest.raises(WorldError, match=message):
        check_starts(rooms_world(), starts)


def test_check_starts_rejects_a_closet():
    """A 1 x 1 m closet: traversable, but under 2 m2 to explore."""
    geometry = GridGeometry(0.0, 0.0, 0.1, 20, 20)
    solid = np.ones(geometry.shape, dtype=bool)
    solid[5:15, 5:15] = False
    world = make_world("closet", geometry, solid, posters=())
    with pytest.raises(WorldError, match=r"start 0 \(1.00, 1.00\): its reachable region is only"):
        check_starts(world, [(1.0, 1.0)])


def test_default_starts_prefer_clearance_and_stay_apart():
    world = rooms_world()
    assert len(world.starts) == 5
    check_starts(world, world.starts)
    for x, y in world.starts:
        assert clearance_m(world, x, y) >= 0.6
    for i, a in enumerate(world.starts):
        for b in world.starts[:i]:
            assert math.dist(a, b) >= 1.0 - 1e-9
    assert default_starts(world.solid, world.geometry) == world.starts


def test_default_starts_fall_back_in_narrow_corridors():
    """A 0.8 m corridor has no cell with 0.6 m clearance: starts take the best there is."""
    geometry = GridGeometry(0.0, 0.0, 0.1, 10, 100)
    solid = np.ones(geometry.shape, dtype=bool)
    solid[1:9, 1:99] = False
    starts = default_starts(solid, geometry)
    assert starts
    world = make_world("corridor", geometry, solid, starts, posters=())
    check_starts(world, starts)


def test_default_starts_empty_without_room():
    geometry = GridGeometry(0.0, 0.0, 0.1, 5, 5)
    assert default_starts(np.ones(geometry.shape, dtype=bool), geometry) == ()


def test_posters_sit_on_exposed_wall_faces_in_reach_of_the_camera():
    world = builtin_world("office")
    g = world.geometry
    res = g.resolution_m
    for p in world.posters:
        nx, ny = FACE_NORMALS[p.face]
        behind = g.cell_of_point(p.center_x_m - nx * res / 2, p.center_y_m - ny * res / 2)
        front = g.cell_of_point(p.center_x_m + nx * res / 2, p.center_y_m + ny * res / 2)
        assert world.solid[behind] and not world.solid[front]
        assert p.bottom_m >= 0.4 and p.bottom_m + p.height_m <= 1.5
        assert p.texture.shape[:2] == (round(p.height_m * 200), round(p.width_m * 200))


def test_poster_textures_have_print_scale_detail():
    """Neighbouring texels (5 mm) differ strongly somewhere on every poster: glyph strokes
    and bars, the detail whose legibility the paper measures."""
    for p in builtin_world("hallway").posters:
        grey = p.texture.astype(int).sum(axis=2)
        jumps = np.abs(np.diff(grey, axis=1)) > 200
        assert jumps.mean() > 0.01, p.title


def test_place_posters_is_deterministic_and_respects_its_cap():
    world = builtin_world("office")
    a = place_posters(world.solid, world.geometry, seed=1, max_posters=10)
    b = place_posters(world.solid, world.geometry, seed=1, max_posters=10)
    assert len(a) == 10
    assert [p.title for p in a] == [p.title for p in b]
