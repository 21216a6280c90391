"""2.5D ray casting of a world (Wolfenstein style), shared by the camera and the panoramas.

A level view is a set of image columns, each a vertical fan of rays sharing one
horizontal direction. One exact grid traversal per column finds the first
solid cell and the face it enters by; per row, the elevation of that hit says
whether the ray meets the wall, or first the floor (z = 0) or the ceiling
(z = wall height). Rays are parametrised by t: the point is
(x + t dx, y + t dy, h + t rise), so with dx, dy = forward + a * right for a
pinhole camera, t is the z-depth, and with a unit (dx, dy) it is the horizontal
distance.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from server.worlds.posters import FACE_NORMALS, poster_face_index

OUTSIDE_RGB = (96, 96, 96)  # a ray leaving the grid meets this wall
_NORMALS = np.array(FACE_NORMALS, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class Scene:
    """A world packed for the kernels."""

    solid: np.ndarray  # uint8 (rows, cols)
    base_color: np.ndarray  # uint8 (rows, cols, 3)
    poster_index: np.ndarray  # int16 (rows, cols, 4), -1 none
    poster_params: np.ndarray  # float64 (P, 7): left, width, bottom, height, offset, tw, th
    atlas: np.ndarray  # uint8 (texels, 3): the posters' textures, row-major, concatenated
    params: np.ndarray  # float64: ox, oy, res, wall height, floor rgb, ceiling rgb


_scenes: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def scene_of(world) -> Scene:
    """The packed scene of a world, built once per world object."""
    scene = _scenes.get(world)
    if scene is None:
        scene = _pack(world)
        _scenes[world] = scene
    return scene


def _pack(world) -> Scene:
    g = world.geometry
    params = np.zeros((max(1, len(world.posters)), 7))
    textures = []
    offset = 0
    for i, p in enumerate(world.posters):
        th, tw = p.texture.shape[:2]
        params[i] = (p.left_m, p.width_m, p.bottom_m, p.height_m, offset, tw, th)
        textures.append(p.texture.reshape(-1, 3))
        offset += th * tw
    atlas = np.concatenate(textures) if textures else np.zeros((1, 3), dtype=np.uint8)
    scalars = np.array(
        [
            g.origin_x_m,
            g.origin_y_m,
            g.resolution_m,
            world.wall_height_m,
            *world.floor_rgb,
            *world.ceiling_rgb,
        ],
        dtype=np.float64,
    )
    return Scene(
        np.ascontiguousarray(world.solid, dtype=np.uint8),
        np.ascontiguousarray(world.base_color),
        poster_face_index(world.posters, g),
        params,
        np.ascontiguousarray(atlas, dtype=np.uint8),
        scalars,
    )


@njit(cache=True, inline="always")
def _hash01(i, j, salt):
    """A deterministic value in [0, 1) for integer lattice points."""
    h = (i * 73856093) ^ (j * 19349663) ^ (salt * 83492791)
    h = (h ^ (h >> 13)) * 1274126177
    h = h ^ (h >> 16)
    return (h & 0xFFFF) / 65536.0


@njit(cache=True, inline="always")
def _axis_start(d, cell, origin, res, p):
    """One axis of the grid walk: a ray from p (metres) in cell, direction component d: the
    cell step (-1, 0, 1), the ray parameter at the first cell edge it crosses, and the
    parameter per cell."""
    if d > 0:
        return 1, (origin + (cell + 1) * res - p) / d, res / d
    if d < 0:
        return -1, (origin + cell * res - p) / d, -res / d
    return 0, math.inf, math.inf


@njit(cache=True, parallel=True, nogil=True)
def _cast(solid, ox, oy, res, px, py, dir_x, dir_y, t_hit, r_hit, c_hit, face_hit):
    """First solid cell along each column's horizontal ray: t, (row, col) (-1 when the
    ray left the grid) and the face entered (0 E, 1 N, 2 W, 3 S); t = 0 when the
    viewpoint itself is solid or off the grid."""
    n_views, n_cols = dir_x.shape
    rows, cols = solid.shape
    c0 = math.floor((px - ox) / res)
    r0 = math.floor((py - oy) / res)
    blocked = not (0 <= r0 < rows and 0 <= c0 < cols) or solid[r0, c0] != 0
    for j in prange(n_views * n_cols):
        f = j // n_cols
        u = j % n_cols
        if blocked:
            t_hit[f, u] = 0.0
            r_hit[f, u] = -1
            c_hit[f, u] = -1
            face_hit[f, u] = -1
            continue
        dx = dir_x[f, u]
        dy = dir_y[f, u]
        col = c0
        row = r0
        step_c, t_max_x, t_dx = _axis_start(dx, col, ox, res, px)
        step_r, t_max_y, t_dy = _axis_start(dy, row, oy, res, py)
        t = 0.0
        face = -1
        for _ in range(rows + cols + 2):
            if t_max_x < t_max_y:
                col += step_c
                t = t_max_x
                t_max_x += t_dx
                face = 2 if step_c > 0 else 0
            else:
                row += step_r
                t = t_max_y
                t_max_y += t_dy
                face = 3 if step_r > 0 else 1
            if row < 0 or row >= rows or col < 0 or col >= cols:
                row = -1
                col = -1
                break
            if solid[row, col] != 0:
                break
        t_hit[f, u] = t
        r_hit[f, u] = row
        c_hit[f, u] = col
        face_hit[f, u] = face


@njit(cache=True, inline="always")
def _wall_rgb(base_color, poster_index, poster_params, atlas, normals, row, col, face, hx, hy, z):
    nx = normals[face, 0]
    ny = normals[face, 1]
    along = -ny * hx + nx * hy
    if row < 0:
        r, g, b = float(OUTSIDE_RGB[0]), float(OUTSIDE_RGB[1]), float(OUTSIDE_RGB[2])
    else:
        pid = poster_index[row, col, face]
        if pid >= 0:
            left = poster_params[pid, 0]
            width = poster_params[pid, 1]
            bottom = poster_params[pid, 2]
            height = poster_params[pid, 3]
            uu = (along - left) / width
            vv = (bottom + height - z) / height
            if 0.0 <= uu < 1.0 and 0.0 <= vv < 1.0:
                tw = int(poster_params[pid, 5])
                th = int(poster_params[pid, 6])
                k = int(poster_params[pid, 4]) + int(vv * th) * tw + int(uu * tw)
                return float(atlas[k, 0]), float(atlas[k, 1]), float(atlas[k, 2])
        r = float(base_color[row, col, 0])
        g = float(base_color[row, col, 1])
        b = float(base_color[row, col, 2])
    # E/W faces a shade darker, as in Wolfenstein, so corners read; plaster grain, skirting.
    shade = 0.86 if face == 0 or face == 2 else 1.0
    shade *= 0.95 + 0.1 * _hash01(math.floor(along * 50.0), math.floor(z * 50.0), face)
    if z < 0.08:
        shade *= 0.55
    return r * shade, g * shade, b * shade


@njit(cache=True, inline="always")
def _floor_rgb(params, x, y):
    ti = math.floor(x * 2.0)  # 0.5 m tiles
    tj = math.floor(y * 2.0)
    fx = x * 2.0 - ti
    fy = y * 2.0 - tj
    if fx < 0.02 or fy < 0.02:  # 1 cm grout
        shade = 0.6
    else:
        shade = 0.88 + 0.2 * _hash01(ti, tj, 7)
        shade *= 0.94 + 0.12 * _hash01(math.floor(x * 100.0), math.floor(y * 100.0), 3)
    return params[4] * shade, params[5] * shade, params[6] * shade


@njit(cache=True, inline="always")
def _ceiling_rgb(params, x, y):
    pi = math.floor(x / 0.6)
    pj = math.floor(y / 0.6)
    fx = x / 0.6 - pi
    fy = y / 0.6 - pj
    if fx < 0.03 or fy < 0.03:
        shade = 0.7
    elif _hash01(pi, pj, 11) < 0.12:
        return 250.0, 250.0, 238.0  # a light
    else:
        shade = 0.95 + 0.05 * _hash01(pi, pj, 13)
    return params[7] * shade, params[8] * shade, params[9] * shade


@njit(cache=True, inline="always")
def _to_u8(v):
    return np.uint8(min(255.0, max(0.0, v + 0.5)))


@njit(cache=True, parallel=True, nogil=True)
def _shade(
    base_color,
    poster_index,
    poster_params,
    atlas,
    normals,
    params,
    px,
    py,
    h,
    dir_x,
    dir_y,
    rise,
    hits,
):
    """Colour uint8 (n_views, n_rows, n_cols, 3) and t float32 (n_views, n_rows, n_cols) of
    the first surface each pixel's ray meets: the wall _cast found (hits: its t, row, col
    and face per view and column), or the floor or ceiling before it."""
    t_hit, r_hit, c_hit, face_hit = hits
    n_views, n_cols = dir_x.shape
    n_rows = rise.shape[0]
    color = np.empty((n_views, n_rows, n_cols, 3), dtype=np.uint8)
    depth = np.empty((n_views, n_rows, n_cols), dtype=np.float32)
    wall_h = params[3]
    for j in prange(n_views * n_rows):
        f = j // n_rows
        v = j % n_rows
        k = rise[v]
        for u in range(n_cols):
            tw = t_hit[f, u]
            if tw <= 0.0:
                color[f, v, u, 0] = 0
                color[f, v, u, 1] = 0
                color[f, v, u, 2] = 0
                depth[f, v, u] = 0.0
                continue
            dx = dir_x[f, u]
            dy = dir_y[f, u]
            z = h + k * tw
            if 0.0 <= z <= wall_h:
                t = tw
                r, g, b = _wall_rgb(
                    base_color,
                    poster_index,
                    poster_params,
                    atlas,
                    normals,
                    r_hit[f, u],
                    c_hit[f, u],
                    face_hit[f, u],
                    px + t * dx,
                    py + t * dy,
                    z,
                )
            elif z < 0.0:
                t = -h / k
                r, g, b = _floor_rgb(params, px + t * dx, py + t * dy)
            else:
                t = (wall_h - h) / k
                r, g, b = _ceiling_rgb(params, px + t * dx, py + t * dy)
            color[f, v, u, 0] = _to_u8(r)
            color[f, v, u, 1] = _to_u8(g)
            color[f, v, u, 2] = _to_u8(b)
            depth[f, v, u] = t
    return color, depth


def render_views(world, x_m: float, y_m: float, height_m: float, dir_x, dir_y, rise):
    """Render n_views level views from one point.

    dir_x, dir_y: float64 (n_views, n_cols), each column's horizontal ray direction
    per unit t; rise: float64 (n_rows,), dz/dt per row (row 0 at the top).
    Returns colour uint8 (n_views, n_rows, n_cols, 3) and t float32
    (n_views, n_rows, n_cols) of the first surface (0 when the viewpoint is inside
    a wall or off the map).
    """
    scene = scene_of(world)
    dir_x = np.ascontiguousarray(dir_x, dtype=np.float64)
    dir_y = np.ascontiguousarray(dir_y, dtype=np.float64)
    rise = np.ascontiguousarray(rise, dtype=np.float64)
    n_views, n_cols = dir_x.shape
    if not 0.0 < height_m < world.wall_height_m:
        raise ValueError(f"camera height {height_m} m must be inside (0, {world.wall_height_m})")
    # The first wall along each column's ray: its t, row and column (-1 off the map), face.
    hits = (
        np.empty((n_views, n_cols)),
        np.empty((n_views, n_cols), dtype=np.int64),
        np.empty((n_views, n_cols), dtype=np.int64),
        np.empty((n_views, n_cols), dtype=np.int64),
    )
    ox, oy, res = scene.params[0], scene.params[1], scene.params[2]
    _cast(scene.solid, ox, oy, res, float(x_m), float(y_m), dir_x, dir_y, *hits)
    return _shade(
        scene.base_color,
        scene.poster_index,
        scene.poster_params,
        scene.atlas,
        _NORMALS,
        scene.params,
        float(x_m),
        float(y_m),
        float(height_m),
        dir_x,
        dir_y,
        rise,
        hits,
    )
