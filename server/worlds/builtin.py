"""The built-in worlds: three drawn with numpy at 0.05 m and the four shipped ROS maps.

Drawn:
- hallway: the paper's Fig. 3a, a curving hallway bending around an 8 x 14 m
  space, one robot.
- office: the paper's Fig. 3b, rooms off two corridors and a lobby, about
  570 m2 of free space, five robots.
- lab: the paper's 5 x 5 m live-experiment room (Fig. 6b), with its two starts.

Shipped maps (shipped.py, maps/NOTICE.md): small_house, willow, depot and
lse_arena, read from the package's maps/ folder when first asked for.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache, partial

import numpy as np

from server.explore.geometry import GridGeometry
from server.worlds.build import make_world, world_from_map
from server.worlds.errors import WorldError
from server.worlds.model import World
from server.worlds.rosmap import load_map
from server.worlds.shipped import SHIPPED_MAPS, map_path

RES_M = 0.05
WALL_M = 0.15  # interior walls
OUTER_WALL_M = 0.1

PAINT = (222, 216, 202)
BLUE = (186, 202, 220)
GREEN_PAINT = (196, 214, 188)
CONCRETE = (150, 150, 146)
WOOD = (142, 102, 64)
DARK = (88, 92, 100)
CARDBOARD = (172, 132, 84)
PLANT = (58, 118, 60)
RED = (160, 64, 56)


class _Plan:
    """A grid being drawn: everything starts solid; rooms are carved, objects added.

    A cell belongs to a shape when its centre does (half-open boxes).
    """

    def __init__(self, x0: float, y0: float, x1: float, y1: float, paint=PAINT):
        cols, rows = round((x1 - x0) / RES_M), round((y1 - y0) / RES_M)
        self.geometry = GridGeometry(x0, y0, RES_M, rows, cols)
        x, y = self.geometry.world_from_cell(np.arange(rows)[:, None], np.arange(cols)[None, :])
        self.x, self.y = np.broadcast_arrays(x, y)
        self.solid = np.ones((rows, cols), dtype=bool)
        self.color = np.empty((rows, cols, 3), dtype=np.uint8)
        self.color[:] = paint

    def _box(self, x0, y0, x1, y1):
        return (self.x >= x0) & (self.x < x1) & (self.y >= y0) & (self.y < y1)

    def carve(self, x0, y0, x1, y1) -> None:
        self.solid[self._box(x0, y0, x1, y1)] = False

    def box(self, x0, y0, x1, y1, rgb) -> None:
        mask = self._box(x0, y0, x1, y1)
        self.solid[mask] = True
        self.color[mask] = rgb

    def disc(self, cx, cy, r, rgb) -> None:
        mask = (self.x - cx) ** 2 + (self.y - cy) ** 2 < r * r
        self.solid[mask] = True
        self.color[mask] = rgb

    def fillet(self, cx, cy, sx, sy, r, rgb) -> None:
        """Round the room's corner at (cx, cy); (sx, sy) = +-1 point into the room."""
        ox, oy = cx + sx * r, cy + sy * r
        in_square = self._box(min(cx, ox), min(cy, oy), max(cx, ox), max(cy, oy))
        mask = in_square & ((self.x - ox) ** 2 + (self.y - oy) ** 2 > r * r)
        self.solid[mask] = True
        self.color[mask] = rgb

    def world(self, name: str, starts, description: str, seed: int) -> World:
        return make_world(
            name,
            self.geometry,
            self.solid,
            starts,
            base_color=self.color,
            poster_seed=seed,
            description=description,
        )


def hallway() -> World:
    """A hallway 1.85-2 m wide snaking through an 8 x 14 m space in four legs, with
    rounded bends, pillars, a bench, a cabinet and a planter. Free area ~103 m2."""
    w, h = 8.0, 14.0
    plan = _Plan(-OUTER_WALL_M, -OUTER_WALL_M, w + OUTER_WALL_M, h + OUTER_WALL_M)
    plan.carve(0.0, 0.0, w, h)
    leg = 1.85  # legs 1-3; leg 4 takes the rest (1.75 m)
    dividers = [i * (leg + WALL_M) + leg for i in range(3)]  # left faces, x
    for i, x in enumerate(dividers):
        # Dividers 0 and 2 rise from the south wall, 1 hangs from the north wall.
        y0, y1 = (0.0, h - leg) if i % 2 == 0 else (leg, h)
        plan.box(x, y0, x + WALL_M, y1, BLUE)
    # Rounded bends: the two outer corners of each U-turn.
    r = 1.0
    plan.fillet(0.0, h, 1, -1, r, PAINT)
    plan.fillet(dividers[1], h, -1, -1, r, PAINT)
    plan.fillet(dividers[0] + WALL_M, 0.0, 1, 1, r, PAINT)
    plan.fillet(dividers[2], 0.0, -1, 1, r, PAINT)
    plan.fillet(dividers[1] + WALL_M, h, 1, -1, r, PAINT)
    plan.fillet(w, h, -1, -1, r, PAINT)
    # Objects: pillars in two bends, a planter in the third, furniture along the legs.
    plan.box(dividers[0] - 0.075, 12.95, dividers[0] + 0.225, 13.25, CONCRETE)
    plan.box(dividers[1] - 0.075, 0.8, dividers[1] + 0.225, 1.1, CONCRETE)
    plan.disc(dividers[2] + 0.075, 13.05, 0.3, PLANT)
    plan.box(0.0, 5.0, 0.4, 6.2, WOOD)  # bench, leg 1
    plan.disc(dividers[0] + WALL_M + leg / 2, 6.5, 0.2, CONCRETE)  # column, mid leg 2
    plan.box(dividers[1] + WALL_M, 7.0, dividers[1] + WALL_M + 0.5, 7.9, DARK)  # cabinet
    plan.box(w - 0.6, 9.0, w, 9.6, CARDBOARD)  # boxes, leg 4
    return plan.world("hallway", [(0.95, 1.0)], hallway.__doc__.split("\n")[0], seed=3)


def _room_strip(plan: _Plan, x0, x1, y0, y1, door_side, rng, room_w=4.0) -> None:
    """Rooms room_w wide side by side in [x0, x1] x [y0, y1], each with a 1 m door in the
    wall on door_side ('south' / 'north', the wall just outside y0 / y1) and furniture."""
    n = max(1, round((x1 - x0 + WALL_M) / (room_w + WALL_M)))
    width = (x1 - x0 - (n - 1) * WALL_M) / n
    for i in range(n):
        rx0 = x0 + i * (width + WALL_M)
        rx1 = rx0 + width
        plan.carve(rx0, y0, rx1, y1)
        offset = 0.8 if i % 2 == 0 else -0.8
        dx = (rx0 + rx1) / 2 + offset
        if door_side == "south":
            plan.carve(dx - 0.5, y0 - WALL_M - 0.01, dx + 0.5, y0)
        else:
            plan.carve(dx - 0.5, y1, dx + 0.5, y1 + WALL_M + 0.01)
        if i % 3 == 1 and i + 1 < n:  # a connecting door to the next room
            ym = (y0 + y1) / 2
            plan.carve(rx1, ym - 0.5, rx1 + WALL_M, ym + 0.5)
        # Furniture against the back wall, away from the door.
        back = y1 if door_side == "south" else y0
        sign = -1 if door_side == "south" else 1
        kind = int(rng.integers(3))
        if kind == 0:  # two desks
            for k in range(2):
                cx = rx0 + width * (0.28 + 0.44 * k)
                ya, yb = sorted((back + sign * 0.05, back + sign * 0.75))
                plan.box(cx - 0.7, ya, cx + 0.7, yb, WOOD)
        elif kind == 1:  # a meeting table in the middle and a shelf on the back wall
            cy = (y0 + y1) / 2 + sign * 0.3
            plan.box(rx0 + 1.0, cy - 0.5, rx1 - 1.0, cy + 0.5, WOOD)
            ya, yb = sorted((back, back + sign * 0.4))
            plan.box(rx0 + 0.6, ya, rx0 + 2.2, yb, DARK)
        else:  # shelves along a side wall without a connecting door, a cabinet
            sx0 = rx1 - 0.4 if (i - 1) % 3 == 1 else rx0
            plan.box(sx0, y0 + 0.8, sx0 + 0.4, y1 - 0.8, DARK)
            ya, yb = sorted((back, back + sign * 0.6))
            plan.box(rx1 - 1.0, ya, rx1, yb, CARDBOARD)


def office() -> World:
    """Rooms off two long corridors joined by a lobby and an east corridor; about 570 m2
    of free space, five robots starting in the lobby."""
    length, depth = 33.2, 20.0
    plan = _Plan(-OUTER_WALL_M, -OUTER_WALL_M, length + OUTER_WALL_M, depth + OUTER_WALL_M)
    rng = np.random.default_rng(5)
    lobby, east = 6.0, 2.0
    south_c, north_c = (4.5, 6.5), (13.5, 15.5)  # corridor y ranges
    plan.carve(0.0, 0.0, lobby, depth)  # lobby, full height
    plan.carve(lobby, south_c[0], length, south_c[1])
    plan.carve(lobby, north_c[0], length, north_c[1])
    plan.carve(length - east, south_c[1], length, north_c[0])
    x0 = lobby + WALL_M
    _room_strip(plan, x0, length, 0.0, south_c[0] - WALL_M, "north", rng)
    _room_strip(plan, x0, length, north_c[1] + WALL_M, depth, "south", rng)
    mid = (south_c[1] + north_c[0]) / 2
    x1 = length - east - WALL_M
    _room_strip(plan, x0, x1, south_c[1] + WALL_M, mid - WALL_M / 2, "south", rng)
    _room_strip(plan, x0, x1, mid + WALL_M / 2, north_c[0] - WALL_M, "north", rng)
    # Lobby: a reception desk, sofas, plants; the robots start by the west wall.
    plan.box(3.2, 9.0, 3.9, 11.5, WOOD)
    plan.box(0.0, 2.0, 0.9, 4.2, RED)
    plan.box(0.0, 15.8, 0.9, 18.0, RED)
    for cx, cy in ((0.6, 0.6), (5.4, 0.6), (0.6, 19.4), (5.4, 19.4)):
        plan.disc(cx, cy, 0.35, PLANT)
    plan.box(4.6, 7.3, 5.0, 12.7, CONCRETE)  # a low partition wall
    starts = [(1.5, 7.0), (1.5, 8.5), (1.5, 10.0), (1.5, 11.5), (1.5, 13.0)]
    return plan.world("office", starts, office.__doc__.split("\n")[0], seed=7)


def lab() -> World:
    """The paper's 5 x 5 m lab with tables, shelves and a pillar; starts (-2, 0), (-2, 1.5)."""
    half = 2.5
    outer = half + WALL_M
    plan = _Plan(-outer, -outer, outer, outer, paint=GREEN_PAINT)
    plan.carve(-half, -half, half, half)
    plan.box(0.0, -0.8, 1.2, 0.0, WOOD)  # table
    plan.box(-0.5, 2.1, 1.5, half, DARK)  # shelf on the north wall
    plan.box(1.8, -1.8, half, -0.4, WOOD)  # desk on the east wall
    plan.box(-half, -half, -1.9, -1.9, CARDBOARD)  # cabinet, south-west corner
    plan.disc(-0.5, 1.0, 0.15, CONCRETE)
    return plan.world("lab", [(-2.0, 0.0), (-2.0, 1.5)], lab.__doc__.split("\n")[0], seed=11)


def shipped_map_world(name: str) -> World:
    """A shipped map as a world, as load_world makes one from its YAML (same starts)."""
    return world_from_map(load_map(map_path(name)))


BUILTIN_WORLDS: dict[str, Callable[[], World]] = {
    "hallway": hallway,
    "lab": lab,
    "office": office,
    **{name: partial(shipped_map_world, name) for name in SHIPPED_MAPS},
}
"""Every world a name stands for, in the order the console lists them: the drawn worlds
(hallway first, the form's default), then the shipped maps. Nothing is drawn or read
until builtin_world asks."""


@cache
def builtin_world(name: str) -> World:
    """A built-in world by name, drawn once per process (worlds are immutable)."""
    try:
        draw = BUILTIN_WORLDS[name]
    except KeyError:
        names = ", ".join(BUILTIN_WORLDS)
        raise WorldError(f"unknown built-in world '{name}'; the built-ins are {names}") from None
    return draw()
