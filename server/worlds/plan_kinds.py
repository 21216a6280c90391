"""The five kinds of generated floor plan, each drawn on a Canvas from one random stream:
offices, corridor networks, halls, curved walls and cluttered rooms."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from server.worlds.plan_canvas import (
    CLEAR_M,
    RES_M,
    Canvas,
    Door,
    spanning_edges,
    split_span,
    uniform,
    wall_thickness,
)

DOOR_MIN_M = 0.85


def _office(rng) -> Canvas:
    """Rooms on both sides of a corridor, each with a door onto it, some with a door to the
    next room, a desk in a far corner; sometimes a lobby across one end."""
    t = wall_thickness(rng)
    width, corridor = uniform(rng, 12.0, 17.0), uniform(rng, 1.4, 2.0)
    depth_s, depth_n = uniform(rng, 3.0, 4.5), uniform(rng, 3.0, 4.5)
    height = round(depth_s + corridor + depth_n + 2 * t, 2)
    c = Canvas(width, height)
    yc0, yc1 = round(depth_s + t, 2), round(depth_s + t + corridor, 2)
    c.carve(c.box(0, yc0, width, yc1))
    x_rooms = 0.0
    if rng.random() < 0.5:
        lobby = uniform(rng, 3.0, 4.5)
        c.carve(c.box(0, 0, lobby, height))
        x_rooms = round(lobby + t, 2)
        if rng.random() < 0.5:
            c.place(
                0.0, 0.0, uniform(rng, 1.2, 2.0), uniform(rng, 0.6, 0.8), touching="ws"
            )  # reception
    # Per side of the corridor: the rooms' y0, y1, the wall strip their doors cut, the far wall.
    bands = ((0.0, depth_s, (depth_s, yc0), "s"), (round(yc1 + t, 2), height, (yc1, yc1 + t), "n"))
    desks = []
    for y0, y1, (w0, w1), far in bands:
        rooms = split_span(rng, x_rooms, width, 2.6, 4.5, t)
        desks += [(x0, x1, y0, y1, far) for x0, x1 in rooms]
        for i, (x0, x1) in enumerate(rooms):
            c.carve(c.box(x0, y0, x1, y1))
            dw = uniform(rng, DOOR_MIN_M, 1.1)
            dx = uniform(rng, x0 + 0.15, max(x0 + 0.15, x1 - 0.15 - dw))
            c.door(dx, w0, dx + dw, w1, "x")
            if i and rng.random() < 0.35:
                dw = uniform(rng, DOOR_MIN_M, 1.0)
                dy = uniform(rng, y0 + 0.3, y1 - 0.3 - dw)
                c.door(rooms[i - 1][1], dy, x0, dy + dw, "y")
    for x0, x1, y0, y1, far in desks:  # after every door, so none is blocked
        if rng.random() < 0.6:
            dw, dd = uniform(rng, 1.2, 1.6), uniform(rng, 0.6, 0.8)
            ys = (y0, y0 + dd) if far == "s" else (y1 - dd, y1)
            if rng.random() < 0.5:
                c.place(x0, ys[0], x0 + dw, ys[1], touching="w" + far)
            else:
                c.place(x1 - dw, ys[0], x1, ys[1], touching="e" + far)
    return c


def _corridors(rng) -> Canvas:
    """A lattice of nodes joined by straight corridors of varied widths along a random
    spanning tree and a few loops; most dead ends open through a door into a room, and
    some junctions widen into small halls."""
    t = wall_thickness(rng)
    nx, ny = (int(v) for v in rng.choice([(3, 4), (4, 3), (4, 4)]))
    xs = np.round(2.0 + np.cumsum([0.0] + [uniform(rng, 3.6, 4.8) for _ in range(nx - 1)]), 2)
    ys = np.round(2.0 + np.cumsum([0.0] + [uniform(rng, 3.6, 4.8) for _ in range(ny - 1)]), 2)
    c = Canvas(round(xs[-1] + 2.0, 2), round(ys[-1] + 2.0, 2))
    nodes = [(i, j) for i in range(nx) for j in range(ny)]
    lattice = [((i, j), (i + 1, j)) for i in range(nx - 1) for j in range(ny)]
    lattice += [((i, j), (i, j + 1)) for i in range(nx) for j in range(ny - 1)]
    edges = spanning_edges(rng, nodes, lattice, extra=int(rng.integers(1, 4)))
    width = {e: 2 * uniform(rng, 0.6, 0.9) for e in edges}  # even cells: halves on the grid
    degree = {n: sum(n in e for e in edges) for n in nodes}
    room = {n: (uniform(rng, 1.2, 1.6), uniform(rng, 1.2, 1.6)) for n in nodes if degree[n] == 1}
    room = {n: h for n, h in room.items() if rng.random() < 0.8}
    for n, (hx, hy) in room.items():
        px, py = xs[n[0]], ys[n[1]]
        c.carve(c.box(px - hx, py - hy, px + hx, py + hy))
    for n in nodes:
        # A junction as wide as its widest corridor, so turns have no notch; some halls.
        h = max((w for e, w in width.items() if n in e), default=0.0) / 2
        if degree[n] > 1 and rng.random() < 0.2:
            h = uniform(rng, 1.1, 1.4)
        if n not in room:
            c.carve(c.box(xs[n[0]] - h, ys[n[1]] - h, xs[n[0]] + h, ys[n[1]] + h))
    for (a, b), w in width.items():
        (ax, ay), (bx, by) = (xs[a[0]], ys[a[1]]), (xs[b[0]], ys[b[1]])
        x0, x1, y0, y1 = (
            min(ax, bx) - w / 2,
            max(ax, bx) + w / 2,
            min(ay, by) - w / 2,
            max(ay, by) + w / 2,
        )
        horizontal = ay == by
        dw = 2 * uniform(rng, 0.45, min(0.6, w / 2))
        for n, low_end in ((a, True), (b, False)):  # a is the west / south end
            if n not in room:
                continue
            hx, hy = room[n]
            px, py = xs[n[0]], ys[n[1]]
            if horizontal and low_end:  # the room is west of the corridor
                x0 = px + hx + t
                c.door(px + hx, py - dw / 2, x0, py + dw / 2, "y")
            elif horizontal:
                x1 = px - hx - t
                c.door(x1, py - dw / 2, px - hx, py + dw / 2, "y")
            elif low_end:
                y0 = py + hy + t
                c.door(px - dw / 2, py + hy, px + dw / 2, y0, "x")
            else:
                y1 = py - hy - t
                c.door(px - dw / 2, y1, px + dw / 2, py - hy, "x")
        c.carve(c.box(x0, y0, x1, y1))
    return c


def _hall(rng) -> Canvas:
    """A large open hall with a grid of pillars, free-standing and L-shaped partitions,
    and a room or two walled off in its corners."""
    t = wall_thickness(rng)
    width, height = uniform(rng, 12.0, 16.0), uniform(rng, 9.0, 12.5)
    c = Canvas(width, height)
    c.carve(c.inside)
    for corner in rng.permutation(4)[: int(rng.integers(1, 3))]:
        dx, dy, dw = uniform(rng, 3.0, 4.5), uniform(rng, 2.6, 3.5), uniform(rng, 0.9, 1.2)
        east, north = bool(corner & 1), bool(corner & 2)

        def flip(x0, y0, x1, y1, east=east, north=north):
            if east:
                x0, x1 = width - x1, width - x0
            if north:
                y0, y1 = height - y1, height - y0
            return x0, y0, x1, y1

        c.add(c.box(*flip(0, dy, dx + t, dy + t)))
        c.add(c.box(*flip(dx, 0, dx + t, dy)))
        if rng.random() < 0.5:
            d0 = uniform(rng, 0.3, dx - 0.3 - dw)
            c.door(*flip(d0, dy, d0 + dw, dy + t), "x")
        else:
            d0 = uniform(rng, 0.3, dy - 0.3 - dw)
            c.door(*flip(dx, d0, dx + t, d0 + dw), "y")
    spacing, size, round_ = uniform(rng, 3.0, 4.2), uniform(rng, 0.4, 0.7), rng.random() < 0.5
    nx, ny = int((width - 3.6) // spacing) + 1, int((height - 3.6) // spacing) + 1
    for i in range(nx):  # a grid centred in the hall, 1.8 m or more from its walls
        for j in range(ny):
            px = (width - (nx - 1) * spacing) / 2 + i * spacing
            py = (height - (ny - 1) * spacing) / 2 + j * spacing
            x0, y0 = round(px - size / 2, 2), round(py - size / 2, 2)
            c.place(x0, y0, x0 + size, y0 + size, shape="disc" if round_ else "box")
    for _ in range(int(rng.integers(2, 5))):
        for _try in range(40):
            length, along_x = uniform(rng, 2.0, 4.0), rng.random() < 0.5
            x0, y0 = uniform(rng, 1.0, width - 1.0), uniform(rng, 1.0, height - 1.0)
            legs = [(x0, y0, x0 + length, y0 + t) if along_x else (x0, y0, x0 + t, y0 + length)]
            if rng.random() < 0.35:
                leg = uniform(rng, 1.0, 2.0)
                legs.append((x0, y0, x0 + t, y0 + leg) if along_x else (x0, y0, x0 + leg, y0 + t))
            around = [
                c.box(a - CLEAR_M, b - CLEAR_M, e + CLEAR_M, f + CLEAR_M) for a, b, e, f in legs
            ]
            blocked = any((c.box(*leg) & c.keep_out).any() for leg in legs)
            if not blocked and all(c.is_free(m) for m in around):
                for leg in legs:
                    c.furnish(c.box(*leg))
                break
    return c


def _curved(rng) -> Canvas:
    """A round room inside a circular corridor, inside a square whose corners are rooms
    split by radial walls; doors through the curved walls, an arc partition or a round
    pillar in the round room, and some rounded corners."""
    t = wall_thickness(rng)
    ring, w, band = uniform(rng, 4.2, 5.6), uniform(rng, 1.4, 1.8), uniform(rng, 1.2, 1.9)
    side = round(2 * (ring + t + band), 2)
    c = Canvas(side, side)
    c.carve(c.inside)
    cx = cy = side / 2
    inner = ring - w  # the corridor's inner edge; the round room is inside inner - t
    c.add(c.annulus(cx, cy, ring, ring + t))
    c.add(c.annulus(cx, cy, inner - t, inner))
    for sx, sy in ((0, 0), (1, 0), (1, 1), (0, 1)):
        if rng.random() < 0.5:
            r = uniform(rng, 0.8, 1.8)
            ox, oy = (r, side - r)[sx], (r, side - r)[sy]
            corner = c.box(*((0, side - r)[sx], (0, side - r)[sy]), *((r, side)[sx], (r, side)[sy]))
            c.add(corner & ~c.disc(ox, oy, r))
    radial = [a for a in (0.0, 0.5, 1.0, 1.5) if rng.random() < 0.6]
    for a in radial:
        dx, dy = round(math.cos(a * math.pi)), round(math.sin(a * math.pi))
        reach = ring + t / 2
        if dx:
            x0, x1 = sorted((cx + dx * reach, side if dx > 0 else 0.0))
            c.add(c.box(x0, cy - t / 2, x1, cy + t / 2))
        else:
            y0, y1 = sorted((cy + dy * reach, side if dy > 0 else 0.0))
            c.add(c.box(cx - t / 2, y0, cx + t / 2, y1))
    # Door bearings: one per room of the band between radial walls, two if it is one room.
    angles = [a * math.pi for a in radial] or [rng.uniform(0, 2 * math.pi)]
    bearings = []
    for i, a0 in enumerate(angles):
        span = (angles[(i + 1) % len(angles)] - a0) % (2 * math.pi) or 2 * math.pi
        picks = (0.5,) if len(angles) > 1 else (0.25, 0.75)
        bearings += [a0 + span * (f + rng.uniform(-0.2, 0.2)) for f in picks]
    inner_bearings = list(rng.uniform(0, 2 * math.pi, size=int(rng.integers(1, 3))))
    if (
        len(inner_bearings) == 2
        and abs(math.remainder(inner_bearings[1] - inner_bearings[0], 2 * math.pi)) < 1.5
    ):
        inner_bearings[1] += math.pi
    for r0, r1, list_ in ((ring, ring + t, bearings), (inner - t, inner, inner_bearings)):
        for b in list_:
            dw = uniform(rng, 0.95, 1.2)
            half = math.asin(dw / 2 / r0)
            c.carve(
                c.annulus(cx, cy, r0 - RES_M, r1 + RES_M) & c.sector(cx, cy, b - half, b + half)
            )
            rm = (r0 + r1) / 2
            centre = (round(cx + rm * math.cos(b), 3), round(cy + rm * math.sin(b), 3))
            c.doors.append(Door(*centre, dw, "arc"))
    room = inner - t
    pillar = uniform(rng, 0.3, 0.5) if rng.random() < 0.5 else 0.0
    if pillar:
        c.furnish(c.disc(cx, cy, pillar))
    if room - 1.0 >= pillar + 1.2 and rng.random() < 0.7:
        r = uniform(rng, pillar + 1.2, room - 1.0)
        a0, span = rng.uniform(0, 2 * math.pi), rng.uniform(0.5 * math.pi, 1.1 * math.pi)
        c.furnish(c.annulus(cx, cy, r, r + t) & c.sector(cx, cy, a0, a0 + span))
    return c


def _clutter(rng) -> Canvas:
    """A grid of rooms joined by doors (a spanning tree and maybe a loop), furnished with
    shelves along walls, corner desks, tables and cabinets; some are stores with rows of
    shelving. Everything keeps CLEAR_M to everything else, or stands against a wall."""
    t = wall_thickness(rng)
    nx, ny = (3, 2) if rng.random() < 0.6 else (2, 2)
    lo, hi = (4.0, 5.4) if nx == 3 else (5.0, 6.5)
    wx = [uniform(rng, lo, hi) for _ in range(nx)]
    hy = [uniform(rng, 4.0, 5.0) if nx == 3 else uniform(rng, 4.5, 6.0) for _ in range(ny)]
    x0s = [round(sum(wx[:i]) + i * t, 2) for i in range(nx)]
    y0s = [round(sum(hy[:j]) + j * t, 2) for j in range(ny)]
    c = Canvas(round(x0s[-1] + wx[-1], 2), round(y0s[-1] + hy[-1], 2))
    rooms = {
        (i, j): (x0s[i], y0s[j], x0s[i] + wx[i], y0s[j] + hy[j])
        for i in range(nx)
        for j in range(ny)
    }
    for box in rooms.values():
        c.carve(c.box(*box))
    pairs = [((i, j), (i + 1, j)) for i in range(nx - 1) for j in range(ny)]
    pairs += [((i, j), (i, j + 1)) for i in range(nx) for j in range(ny - 1)]
    for a, b in spanning_edges(rng, list(rooms), pairs, extra=int(rng.random() < 0.6)):
        (ax0, ay0, ax1, ay1), (bx0, by0, _, _) = rooms[a], rooms[b]
        dw = uniform(rng, 0.9, 1.2)
        if a[1] == b[1]:
            d0 = uniform(rng, ay0 + 0.3, ay1 - 0.3 - dw)
            c.door(ax1, d0, bx0, d0 + dw, "y")
        else:
            d0 = uniform(rng, ax0 + 0.3, ax1 - 0.3 - dw)
            c.door(d0, ay1, d0 + dw, by0, "x")
    for x0, y0, x1, y1 in rooms.values():
        if rng.random() < 0.3:
            _store(rng, c, x0, y0, x1, y1)
        else:
            _furnish_room(rng, c, x0, y0, x1, y1)
    return c


def _store(rng, c: Canvas, x0, y0, x1, y1) -> None:
    """Rows of double-sided shelving along the room's longer side, aisles between."""
    along_x = (x1 - x0) >= (y1 - y0)
    across = (y1 - y0) if along_x else (x1 - x0)
    depth, aisle = uniform(rng, 0.45, 0.6), uniform(rng, 1.0, 1.3)
    end = uniform(rng, 1.0, 1.4)
    rows = int((across - aisle) // (depth + aisle))
    start = (across - rows * depth - (rows - 1) * aisle) / 2
    for k in range(rows):
        a = round(start + k * (depth + aisle), 2)
        if along_x:
            box = (x0 + end, y0 + a, x1 - end, y0 + a + depth)
        else:
            box = (x0 + a, y0 + end, x0 + a + depth, y1 - end)
        c.place(*box)


def _furnish_room(rng, c: Canvas, x0, y0, x1, y1) -> None:
    """Three to six pieces, drawn until they fit (or 30 tries): shelves and cabinets against a
    wall, flush with a corner or CLEAR_M from it; a desk in a corner; a table or a round bin
    standing free."""
    wanted, placed = int(rng.integers(3, 7)), 0
    for _ in range(30):
        if placed == wanted:
            break
        piece = rng.choice(["shelf", "desk", "table", "cabinet", "bin"])
        side = "wesn"[int(rng.integers(4))]
        if piece == "shelf":
            long, deep = uniform(rng, 1.5, 3.0), uniform(rng, 0.35, 0.5)
        elif piece == "desk":
            long, deep = uniform(rng, 1.2, 1.8), uniform(rng, 0.6, 0.8)
        elif piece == "cabinet":
            long, deep = uniform(rng, 0.5, 1.0), uniform(rng, 0.4, 0.6)
        else:
            long = deep = uniform(rng, 0.8, 1.6) if piece == "table" else uniform(rng, 0.35, 0.6)
        if piece in ("table", "bin"):
            px = uniform(rng, x0 + CLEAR_M, x1 - CLEAR_M - long)
            py = uniform(rng, y0 + CLEAR_M, y1 - CLEAR_M - deep)
            placed += c.place(
                px, py, px + long, py + deep, shape="disc" if piece == "bin" else "box"
            )
            continue
        flush = piece == "desk" or rng.random() < 0.5  # into a corner
        run0, run1 = (x0, x1) if side in "sn" else (y0, y1)
        if flush and rng.random() < 0.5:
            a, touch_end = run1 - long, "e" if side in "sn" else "n"
        elif flush:
            a, touch_end = run0, "w" if side in "sn" else "s"
        else:
            a, touch_end = (
                uniform(rng, run0 + CLEAR_M, max(run0 + CLEAR_M, run1 - CLEAR_M - long)),
                "",
            )
        if side == "s":
            box = (a, y0, a + long, y0 + deep)
        elif side == "n":
            box = (a, y1 - deep, a + long, y1)
        elif side == "w":
            box = (x0, a, x0 + deep, a + long)
        else:
            box = (x1 - deep, a, x1, a + long)
        placed += c.place(*box, touching=side + touch_end)


DRAW: dict[str, Callable[[np.random.Generator], Canvas]] = {
    "office": _office,
    "corridors": _corridors,
    "hall": _hall,
    "curved": _curved,
    "clutter": _clutter,
}
