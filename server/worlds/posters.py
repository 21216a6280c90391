"""Posters and signs on wall faces: procedural fine-detail textures and their placement.

The paper's point is that a panorama should make the writing on walls legible,
so a world's walls carry textures with detail at the scale of print: 5x7 pixel
letters and bar charts 1-4 cm in period, 5 mm per texel. Everything is drawn
with numpy from a seed, so a world is the same on every run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from server.explore.geometry import GridGeometry

TEXELS_PER_M = 200  # 5 mm texels: a scale-1 letter is 2.5 x 3.5 cm

# Wall faces by their outward normal, the direction a viewer looks at them from.
FACE_EAST, FACE_NORTH, FACE_WEST, FACE_SOUTH = 0, 1, 2, 3
FACE_NORMALS = ((1, 0), (0, 1), (-1, 0), (0, -1))

# A 5x7 font: rows top to bottom, '#' ink.
_FONT_ROWS = {
    "A": ".###./#...#/#...#/#####/#...#/#...#/#...#",
    "B": "####./#...#/#...#/####./#...#/#...#/####.",
    "C": ".###./#...#/#..../#..../#..../#...#/.###.",
    "D": "####./#...#/#...#/#...#/#...#/#...#/####.",
    "E": "#####/#..../#..../####./#..../#..../#####",
    "F": "#####/#..../#..../####./#..../#..../#....",
    "G": ".###./#...#/#..../#.###/#...#/#...#/.####",
    "H": "#...#/#...#/#...#/#####/#...#/#...#/#...#",
    "I": ".###./..#../..#../..#../..#../..#../.###.",
    "J": "..###/...#./...#./...#./...#./#..#./.##..",
    "K": "#...#/#..#./#.#../##.../#.#../#..#./#...#",
    "L": "#..../#..../#..../#..../#..../#..../#####",
    "M": "#...#/##.##/#.#.#/#.#.#/#...#/#...#/#...#",
    "N": "#...#/#...#/##..#/#.#.#/#..##/#...#/#...#",
    "O": ".###./#...#/#...#/#...#/#...#/#...#/.###.",
    "P": "####./#...#/#...#/####./#..../#..../#....",
    "Q": ".###./#...#/#...#/#...#/#.#.#/#..#./.##.#",
    "R": "####./#...#/#...#/####./#.#../#..#./#...#",
    "S": ".####/#..../#..../.###./....#/....#/####.",
    "T": "#####/..#../..#../..#../..#../..#../..#..",
    "U": "#...#/#...#/#...#/#...#/#...#/#...#/.###.",
    "V": "#...#/#...#/#...#/#...#/#...#/.#.#./..#..",
    "W": "#...#/#...#/#...#/#.#.#/#.#.#/#.#.#/.#.#.",
    "X": "#...#/#...#/.#.#./..#../.#.#./#...#/#...#",
    "Y": "#...#/#...#/.#.#./..#../..#../..#../..#..",
    "Z": "#####/....#/...#./..#../.#.../#..../#####",
    "0": ".###./#...#/#..##/#.#.#/##..#/#...#/.###.",
    "1": "..#../.##../..#../..#../..#../..#../.###.",
    "2": ".###./#...#/....#/...#./..#../.#.../#####",
    "3": "#####/...#./..#../...#./....#/#...#/.###.",
    "4": "...#./..##./.#.#./#..#./#####/...#./...#.",
    "5": "#####/#..../####./....#/....#/#...#/.###.",
    "6": "..##./.#.../#..../####./#...#/#...#/.###.",
    "7": "#####/....#/...#./..#../.#.../.#.../.#...",
    "8": ".###./#...#/#...#/.###./#...#/#...#/.###.",
    "9": ".###./#...#/#...#/.####/....#/...#./.##..",
    "-": "...../...../...../#####/...../...../.....",
    ".": "...../...../...../...../...../.##../.##..",
    ":": "...../.##../.##../...../.##../.##../.....",
    ">": "...../..#../...#./#####/...#./..#../.....",
    " ": "...../...../...../...../...../...../.....",
}
FONT = {
    ch: np.array([[c == "#" for c in row] for row in rows.split("/")], dtype=bool)
    for ch, rows in _FONT_ROWS.items()
}
GLYPH_W, GLYPH_H = 5, 7

_PAPER = ((242, 238, 224), (250, 250, 246), (236, 242, 248), (248, 236, 220))
_INK = ((20, 20, 28), (30, 30, 90), (70, 20, 20))
_ACCENT = ((196, 40, 40), (30, 90, 170), (20, 130, 70), (220, 150, 20), (110, 50, 140))
_TITLES = (
    "ROOM {n}",
    "LAB {n}",
    "EXIT",
    "OFFICE {n}",
    "MEETING",
    "STAIRS",
    "WC {n}",
    "FIRE",
    "NOTICE",
    "KITCHEN",
    "ZONE {n}",
    "R-{n}",
)


@dataclass(frozen=True, eq=False)
class Poster:
    """A flat textured rectangle on a wall face, flush with the face."""

    face: int
    """The face's outward normal, FACE_EAST / NORTH / WEST / SOUTH (0..3): it is seen from there."""
    center_x_m: float
    """Map-frame x of the poster's centre on the face (the face's plane for E/W faces)."""
    center_y_m: float
    """Map-frame y of the poster's centre on the face (the face's plane for N/S faces)."""
    width_m: float
    bottom_m: float
    """Height of the poster's lower edge above the floor."""
    height_m: float
    texture: np.ndarray
    """uint8 (rows, cols, 3): row 0 at the top, column 0 at the left of a viewer facing it."""
    title: str
    """The large text printed on it, for people and tests."""

    @property
    def left_m(self) -> float:
        """The left edge's coordinate on the face's rightward axis (see along_wall_m)."""
        return along_wall_m(self.face, self.center_x_m, self.center_y_m) - 0.5 * self.width_m


def along_wall_m(face: int, x_m: float, y_m: float) -> float:
    """Coordinate of a point along a face, increasing to the right of a viewer facing it."""
    nx, ny = FACE_NORMALS[face]
    return -ny * x_m + nx * y_m


def draw_text(image: np.ndarray, text: str, row: int, col: int, scale: int, rgb) -> int:
    """Print text (upper-cased, unknown characters as blanks) at (row, col); returns the
    column after it. Glyphs falling off the image are clipped."""
    h, w = image.shape[:2]
    for ch in text.upper():
        glyph = np.kron(FONT.get(ch, FONT[" "]), np.ones((scale, scale), dtype=bool))
        r0, c0 = row, col
        r1, c1 = min(h, r0 + glyph.shape[0]), min(w, c0 + glyph.shape[1])
        if r0 < h and c0 < w and r1 > max(r0, 0) and c1 > max(c0, 0):
            patch = glyph[max(0, -r0) : r1 - r0, max(0, -c0) : c1 - c0]
            image[max(r0, 0) : r1, max(c0, 0) : c1][patch] = rgb
        col += (GLYPH_W + 1) * scale
    return col


def _bar_chart(image: np.ndarray, row0: int, row1: int, ink) -> None:
    """Groups of vertical bars, periods 2, 3, 4, 6 and 8 texels (1 to 4 cm)."""
    w = image.shape[1]
    col = 4
    for period in (2, 3, 4, 6, 8):
        span = period * 3
        if col + span > w - 4:
            break
        for c in range(col, col + span):
            if (c - col) % period < period / 2:
                image[row0:row1, c] = ink
        col += span + 3


def _random_word(rng: np.random.Generator) -> str:
    letters = "ABCDEFGHIJKLMNOPQRSTUVWXYZ"
    return "".join(letters[i] for i in rng.integers(0, 26, int(rng.integers(2, 8))))


def poster_texture(kind: str, width_m: float, height_m: float, title: str, seed: int) -> np.ndarray:
    """A deterministic texture for one poster: uint8 (rows, cols, 3) at TEXELS_PER_M.

    kind: "sign" (a coloured plate with large text), "notice" (title bar, lines of
    small print, a bar chart) or "chart" (bar groups, a checkerboard, a label).
    """
    rng = np.random.default_rng(seed)
    th = max(GLYPH_H * 2, round(height_m * TEXELS_PER_M))
    tw = max(GLYPH_W * 2, round(width_m * TEXELS_PER_M))
    paper = _PAPER[int(rng.integers(len(_PAPER)))]
    ink = _INK[int(rng.integers(len(_INK)))]
    accent = _ACCENT[int(rng.integers(len(_ACCENT)))]
    img = np.empty((th, tw, 3), dtype=np.uint8)
    if kind == "sign":
        img[:] = accent
        img[:2], img[-2:], img[:, :2], img[:, -2:] = (255, 255, 255), 255, 255, 255
        scale = max(1, min((th - 8) // GLYPH_H, (tw - 8) // ((GLYPH_W + 1) * max(len(title), 1))))
        text_w = (GLYPH_W + 1) * scale * len(title) - scale
        draw_text(
            img, title, (th - GLYPH_H * scale) // 2, (tw - text_w) // 2, scale, (255, 255, 255)
        )
        return img
    img[:] = paper
    img[:2], img[-2:], img[:, :2], img[:, -2:] = ink, ink, ink, ink
    if kind == "chart":
        half = th // 2
        _bar_chart(img, 6, half - 2, ink)
        for r in range(half + 2, th - 16):  # horizontal bars, periods 2 and 4 texels
            if (r // 2) % 2 == 0:
                img[r, 4 : tw // 2 - 2] = ink
            if (r // 4) % 2 == 0:
                img[r, tw // 2 + 2 : tw - 4] = accent
        rr, cc = np.mgrid[0:10, 0 : tw // 2 - 6]
        img[th - 14 : th - 4, 4 : tw // 2 - 2][((rr // 2 + cc // 2) % 2) == 0] = ink
        draw_text(img, title, th - 12, tw // 2 + 2, 1, accent)
        return img
    # notice: title bar, body text, bar chart
    bar = GLYPH_H * 2 + 8
    img[4 : 4 + bar, 4 : tw - 4] = accent
    draw_text(img, title, 8, 8, 2, (255, 255, 255))
    row = bar + 10
    while row + GLYPH_H < th - 30:
        col = 8
        while True:
            word = _random_word(rng)
            if col + (GLYPH_W + 1) * len(word) > tw - 8:
                break
            col = draw_text(img, word, row, col, 1, ink) + GLYPH_W + 1
        row += GLYPH_H + 3
    _bar_chart(img, th - 24, th - 6, ink)
    return img


def exposed_faces(solid: np.ndarray, face: int, depth_cells: int) -> np.ndarray:
    """Solid cells whose given face looks onto at least depth_cells free cells in a row.

    solid: (rows, cols) bool. Beyond the grid counts as solid (nothing stands there).
    Returns (rows, cols) bool.
    """
    nx, ny = FACE_NORMALS[face]
    rows, cols = solid.shape
    pad = depth_cells
    free = np.zeros((rows + 2 * pad, cols + 2 * pad), dtype=bool)
    free[pad : pad + rows, pad : pad + cols] = ~solid
    out = solid.copy()
    for k in range(1, depth_cells + 1):
        r0, c0 = pad + ny * k, pad + nx * k
        out &= free[r0 : r0 + rows, c0 : c0 + cols]
    return out


def _runs(mask_1d: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of the True runs of a 1-D bool array."""
    padded = np.concatenate(([False], mask_1d, [False])).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def wall_runs(solid: np.ndarray, min_cells: int, depth_cells: int):
    """Straight runs of exposed faces: (face, line, start, end) with end - start >= min_cells.

    line is the column (E/W faces) or row (N/S faces) of the solid cells, and
    [start, end) the rows or columns the run covers.
    """
    out = []
    for face in range(4):
        exposed = exposed_faces(solid, face, depth_cells)
        lines = exposed.T if face in (FACE_EAST, FACE_WEST) else exposed
        for line in range(lines.shape[0]):
            for start, end in _runs(lines[line]):
                if end - start >= min_cells:
                    out.append((face, line, start, end))
    return out


def place_posters(
    solid: np.ndarray,
    geometry: GridGeometry,
    *,
    seed: int = 0,
    spacing_m: float = 3.0,
    min_run_m: float = 1.2,
    margin_m: float = 0.2,
    clear_in_front_m: float = 0.6,
    max_posters: int = 240,
) -> tuple[Poster, ...]:
    """Posters on the long straight wall runs, deterministic.

    A run is a straight line of solid cells whose faces look onto at least
    clear_in_front_m of free space; runs of min_run_m or more get posters about
    spacing_m apart, margin_m clear of the run's ends. With more candidates than
    max_posters, the longest runs win. solid: (rows, cols) bool.
    """
    res = geometry.resolution_m
    depth_cells = max(1, round(clear_in_front_m / res))
    runs = wall_runs(solid, max(1, round(min_run_m / res)), depth_cells)
    runs.sort(key=lambda run: (-(run[3] - run[2]), run))
    rng = np.random.default_rng(seed)
    posters: list[Poster] = []
    for face, line, start, end in runs:
        length = (end - start) * res
        available = length - 2 * margin_m
        count = max(1, int((available + 0.2) // spacing_m) + 1)
        if available / count < 0.3:
            continue
        for i in range(count):
            if len(posters) >= max_posters:
                return tuple(posters)
            along = start * res + margin_m + available * (i + 0.5) / count
            slot = available / count - 0.1
            posters.append(_make_poster(rng, geometry, face, line, along, slot, len(posters)))
    return tuple(posters)


def _make_poster(rng, geometry: GridGeometry, face, line, along_m, slot_m, index) -> Poster:
    """One poster centred along_m into its run (metres from the grid's origin along the line)."""
    kind = ("sign", "notice", "notice", "chart")[int(rng.integers(4))]
    if kind == "sign":
        width, height, bottom = 0.5, 0.2, float(rng.uniform(0.85, 1.0))
    elif kind == "notice":
        width, height = ((0.5, 0.7), (0.8, 0.5))[int(rng.integers(2))]
        bottom = float(rng.uniform(0.55, 0.7))
    else:
        width, height, bottom = 0.5, 0.5, float(rng.uniform(0.5, 0.6))
    width = min(width, slot_m)
    title = _TITLES[int(rng.integers(len(_TITLES)))].format(n=int(rng.integers(1, 400)))
    if kind == "sign" and len(title) > 6:
        title = title.split()[0]
    res = geometry.resolution_m
    if face in (FACE_EAST, FACE_WEST):
        x = geometry.origin_x_m + (line + (1 if face == FACE_EAST else 0)) * res
        y = geometry.origin_y_m + along_m
    else:
        x = geometry.origin_x_m + along_m
        y = geometry.origin_y_m + (line + (1 if face == FACE_NORTH else 0)) * res
    texture = poster_texture(kind, width, height, title, seed=int(rng.integers(2**31)) + index)
    texture.flags.writeable = False
    return Poster(face, float(x), float(y), float(width), bottom, float(height), texture, title)


def poster_face_index(posters, geometry: GridGeometry) -> np.ndarray:
    """int16 (rows, cols, 4): per solid cell and face, the poster on it, -1 for none."""
    if len(posters) >= 2**15:
        raise ValueError(f"{len(posters)} posters is more than the render index holds")
    index = np.full((geometry.rows, geometry.cols, 4), -1, dtype=np.int16)
    res = geometry.resolution_m
    for i, p in enumerate(posters):
        nx, ny = FACE_NORMALS[p.face]
        # The solid cell behind the face: half a cell back along the normal.
        if p.face in (FACE_EAST, FACE_WEST):
            col = int(np.floor((p.center_x_m - nx * 0.5 * res - geometry.origin_x_m) / res))
            lo = p.center_y_m - 0.5 * p.width_m - geometry.origin_y_m
            hi = p.center_y_m + 0.5 * p.width_m - geometry.origin_y_m
            r0, r1 = max(0, int(np.floor(lo / res))), min(geometry.rows, int(np.ceil(hi / res)))
            if 0 <= col < geometry.cols:
                index[r0:r1, col, p.face] = i
        else:
            row = int(np.floor((p.center_y_m - ny * 0.5 * res - geometry.origin_y_m) / res))
            lo = p.center_x_m - 0.5 * p.width_m - geometry.origin_x_m
            hi = p.center_x_m + 0.5 * p.width_m - geometry.origin_x_m
            c0, c1 = max(0, int(np.floor(lo / res))), min(geometry.cols, int(np.ceil(hi / res)))
            if 0 <= row < geometry.rows:
                index[row, c0:c1, p.face] = i
    return index
