"""The report's pictures, drawn with numpy + Pillow: the histogram, a Fig. 4 style map and the
quality curves."""

from __future__ import annotations

import io
import math

import numpy as np
from PIL import Image, ImageDraw

from server.evaluation.metric import WallSegments

COLOR_MAX_PX = 100.0
"""Pixels per 10 cm segment at the red end of the colour bar; larger values stay red."""
BACKGROUND = (255, 255, 255)
INK = (30, 30, 30)
UNSEEN = (150, 150, 150)
CAPTURE = (20, 160, 40)


def colormap(values: np.ndarray, vmax: float = COLOR_MAX_PX) -> np.ndarray:
    """uint8 (n, 3): a blue -> cyan -> yellow -> red ramp of values / vmax (clamped)."""
    t = np.clip(np.asarray(values, dtype=float) / vmax, 0.0, 1.0)
    stops = np.array([(40, 60, 220), (0, 200, 220), (240, 220, 0), (220, 30, 30)], dtype=float)
    pos = t * (len(stops) - 1)
    i = np.minimum(pos.astype(int), len(stops) - 2)
    frac = (pos - i)[:, None]
    return np.round(stops[i] * (1 - frac) + stops[i + 1] * frac).astype(np.uint8)


def _png(image: Image.Image) -> bytes:
    buffer = io.BytesIO()
    image.save(buffer, format="PNG", optimize=False)
    return buffer.getvalue()


def histogram_png(counts, edges_px, threshold_px: float, title: str = "", size=(640, 400)) -> bytes:
    """Bars of the seen segments per bin of pixels; bins under threshold in blue."""
    width, height = size
    left, right, top, bottom = 60, 20, 30, 50
    image = Image.new("RGB", size, BACKGROUND)
    draw = ImageDraw.Draw(image)
    counts = np.asarray(counts, dtype=float)
    peak = max(1.0, float(counts.max()) if len(counts) else 1.0)
    n = max(1, len(counts))
    bar_w = (width - left - right) / n
    for k, count in enumerate(counts):
        x0 = left + k * bar_w + 2
        y0 = height - bottom - (height - top - bottom) * count / peak
        under = edges_px[k] < threshold_px
        draw.rectangle(
            [x0, y0, x0 + bar_w - 4, height - bottom],
            fill=(70, 110, 210) if under else (220, 90, 60),
        )
        draw.text((x0, height - bottom + 4), f"{edges_px[k]:g}", fill=INK)
    draw.line([left, height - bottom, width - right, height - bottom], fill=INK)
    draw.line([left, top, left, height - bottom], fill=INK)
    draw.text((left - 50, top - 4), f"{int(peak)}", fill=INK)
    draw.text((left - 50, height - bottom - 10), "0", fill=INK)
    draw.text((left, height - 20), "pixels per 10 cm segment (bin start)", fill=INK)
    draw.text((left, 8), title or "segments per bin (seen only)", fill=INK)
    return _png(image)


def map_png(
    world,
    reachable: np.ndarray,
    segments: WallSegments,
    pixels: np.ndarray,
    captures_xy: np.ndarray,
    paths=(),
    max_side_px: int = 1400,
    title: str = "",
) -> bytes:
    """The ground truth with walls coloured by best resolution, captures and paths (Fig. 4)."""
    g = world.geometry
    scale = max(2, min(12, max_side_px // max(g.rows, g.cols)))  # image pixels per cell
    base = np.full((g.rows, g.cols, 3), 225, dtype=np.uint8)
    base[reachable] = 246
    base[world.solid] = 205
    grid = Image.fromarray(base[::-1]).resize((g.cols * scale, g.rows * scale), Image.NEAREST)
    bar_w, margin = 90, 24
    image = Image.new("RGB", (grid.width + bar_w, max(grid.height, 260) + margin), BACKGROUND)
    image.paste(grid, (0, margin))
    draw = ImageDraw.Draw(image)

    def to_image(xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        px = (xy[:, 0] - g.origin_x_m) / g.resolution_m * scale
        py = margin + (g.rows - (xy[:, 1] - g.origin_y_m) / g.resolution_m) * scale
        return np.stack([px, py], axis=1)

    line_w = max(2, scale // 2)
    a, b = to_image(segments.p0), to_image(segments.p1)
    colors = colormap(pixels)
    order = np.argsort(pixels, kind="stable")  # well imaged segments drawn last, on top
    for i in order:
        fill = UNSEEN if pixels[i] <= 0 else tuple(int(c) for c in colors[i])
        draw.line([tuple(a[i]), tuple(b[i])], fill=fill, width=line_w)
    for path in paths:
        points = [tuple(p) for p in to_image(path)]
        if len(points) >= 2:
            draw.line(points, fill=(60, 140, 60), width=1)
    r = max(3, scale)
    for x, y in to_image(captures_xy):
        draw.ellipse([x - r, y - r, x + r, y + r], outline=CAPTURE, width=2)
    _colour_bar(draw, grid.width + 20, margin + 10, min(200, grid.height - 20))
    draw.text((4, 6), title, fill=INK)
    return _png(image)


def _colour_bar(draw: ImageDraw.ImageDraw, x: int, y: int, height: int) -> None:
    height = max(100, height)
    values = np.linspace(COLOR_MAX_PX, 0.0, height)
    for k, color in enumerate(colormap(values)):
        draw.line([x, y + k, x + 16, y + k], fill=tuple(int(c) for c in color))
    for v in (0, 20, 50, 100):
        ty = y + (1 - v / COLOR_MAX_PX) * (height - 1)
        draw.text((x + 20, ty - 5), f"{v}+" if v == COLOR_MAX_PX else f"{v}", fill=INK)
    draw.rectangle([x, y + height + 8, x + 16, y + height + 14], fill=UNSEEN)
    draw.text((x + 20, y + height + 5), "unseen", fill=INK)
    draw.text((x - 4, y - 14), "px", fill=INK)


SERIES_COLORS = ((220, 60, 50), (240, 160, 30), (40, 110, 210), (60, 170, 80), (140, 80, 180))


def _series_color(series, j: int):
    """A series' own colour (its third item) or the j-th of SERIES_COLORS."""
    item = series[j]
    return tuple(item[2]) if len(item) > 2 else SERIES_COLORS[j % len(SERIES_COLORS)]


def overlaid_histogram_png(
    series, edges_px, threshold_px: float, title: str = "", size=(720, 400)
) -> bytes:
    """Several histograms of pixels per 10 cm segment on one axis, as in Fig. 4's lower right.

    series: [(label, shares per bin[, rgb])], shares of each run's seen segments; bins side by
    side within each bin's slot, the bins under threshold on a shaded background.
    """
    width, height = size
    left, right, top, bottom = 60, 20, 50, 50
    image = Image.new("RGB", size, BACKGROUND)
    draw = ImageDraw.Draw(image)
    n_bins = max(1, len(edges_px))
    peak = max([1e-9, *(float(np.max(s)) for _, s, *_ in series if len(s))])
    slot = (width - left - right) / n_bins
    bar_w = max(1.0, (slot - 6) / max(1, len(series)))
    plot_h = height - top - bottom
    under = sum(1 for e in edges_px if e < threshold_px)
    draw.rectangle([left, top, left + under * slot, height - bottom], fill=(232, 238, 250))
    for j, (_, shares, *_) in enumerate(series):
        color = _series_color(series, j)
        for k, share in enumerate(shares):
            x0 = left + k * slot + 3 + j * bar_w
            y0 = height - bottom - plot_h * float(share) / peak
            draw.rectangle([x0, y0, x0 + bar_w - 1, height - bottom], fill=color)
    for k, edge in enumerate(edges_px):
        draw.text((left + k * slot + 3, height - bottom + 4), f"{edge:g}", fill=INK)
    draw.line([left, height - bottom, width - right, height - bottom], fill=INK)
    draw.line([left, top, left, height - bottom], fill=INK)
    draw.text((4, top - 4), f"{100 * peak:.0f} %", fill=INK)
    draw.text((4, height - bottom - 10), "0 %", fill=INK)
    draw.text((left, height - 20), "pixels per 10 cm segment (bin start); share of seen", fill=INK)
    draw.text((left, 6), title, fill=INK)
    x = left
    for j, (label, *_) in enumerate(series):
        draw.rectangle([x, 26, x + 12, 38], fill=_series_color(series, j))
        draw.text((x + 16, 26), label, fill=INK)
        x += 22 + 7 * len(label)
    return _png(image)


def efficiency_png(panels, size=(400, 320)) -> bytes:
    """Blind-spot share against panoramas captured, one panel per world.

    panels: [(title, [(label, [(panoramas, share), ...] per seed[, rgb])])]; each seed is a
    small dot, the mean over seeds a large one; colours in series order unless given.
    """
    w, h = size
    left, right, top, bottom = 50, 12, 44, 40
    image = Image.new("RGB", (w * max(1, len(panels)), h), BACKGROUND)
    draw = ImageDraw.Draw(image)
    for p, (title, series) in enumerate(panels):
        ox = p * w
        points = [pt for _, pts, *_ in series for pt in pts]
        x_max = max([1.0, *(pt[0] for pt in points)]) * 1.1
        y_max = max([0.01, *(pt[1] for pt in points)]) * 1.15

        def at(n, share, ox=ox, x_max=x_max, y_max=y_max):
            return (
                ox + left + (w - left - right) * n / x_max,
                h - bottom - (h - top - bottom) * share / y_max,
            )

        draw.line([ox + left, h - bottom, ox + w - right, h - bottom], fill=INK)
        draw.line([ox + left, top, ox + left, h - bottom], fill=INK)
        draw.text((ox + 4, top - 4), f"{100 * y_max:.0f}%", fill=INK)
        draw.text((ox + 4, h - bottom - 10), "0", fill=INK)
        draw.text((ox + w - right - 30, h - bottom + 4), f"{x_max:.0f}", fill=INK)
        draw.text((ox + left, h - bottom + 18), "panoramas; y: seen under 20 px", fill=INK)
        draw.text((ox + left, 6), title, fill=INK)
        for j, (_, pts, *_) in enumerate(series):
            color = _series_color(series, j)
            for n, share in pts:
                x, y = at(n, share)
                draw.ellipse([x - 2, y - 2, x + 2, y + 2], fill=color)
            if pts:
                x, y = at(*np.mean(pts, axis=0))
                draw.ellipse([x - 6, y - 6, x + 6, y + 6], outline=color, width=3)
        x = ox + left
        for j, (label, *_) in enumerate(series):
            draw.rectangle([x, 24, x + 8, 32], fill=_series_color(series, j))
            draw.text((x + 10, 22), label, fill=INK)
            x += 16 + 6 * len(label)
    return _png(image)


def side_by_side_png(pngs, titles=(), max_width_px: int = 1800) -> bytes:
    """PNG images in one row, scaled to a common height so the row fits max_width_px."""
    images = [Image.open(io.BytesIO(data)).convert("RGB") for data in pngs]
    height = min(im.height for im in images)
    images = [im.resize((max(1, im.width * height // im.height), height)) for im in images]
    total = sum(im.width for im in images)
    if total > max_width_px:
        f = max_width_px / total
        images = [
            im.resize((max(1, int(im.width * f)), max(1, int(im.height * f)))) for im in images
        ]
    row = Image.new("RGB", (sum(im.width for im in images), max(im.height for im in images) + 18))
    row.paste(BACKGROUND, (0, 0, row.width, row.height))
    draw = ImageDraw.Draw(row)
    x = 0
    for k, im in enumerate(images):
        row.paste(im, (x, 18))
        if k < len(titles):
            draw.text((x + 4, 2), titles[k], fill=INK)
        x += im.width
    return _png(row)


CURVE_FLOOR = 1e-3
"""Lowest share on the curve figures' log axis (0.1 %); lower shares are drawn on it."""


def _pale(color, keep: float = 0.35):
    return tuple(round(255 - keep * (255 - c)) for c in color)


def _nice_step(span: float, ticks: int = 6) -> float:
    """A 1, 2 or 5 times a power of ten step giving at most about `ticks` axis labels."""
    raw = max(span, 1e-9) / ticks
    magnitude = 10.0 ** math.floor(math.log10(raw))
    return next(m * magnitude for m in (1, 2, 5, 10) if m * magnitude >= raw)


def _step_points(x, y) -> list[tuple[float, float]]:
    """A step function's corners: y[k] holds from x[k] to x[k + 1]."""
    points = []
    for k in range(len(x)):
        if k:
            points.append((x[k], y[k - 1]))
        points.append((x[k], y[k]))
    return points


def curves_png(
    series, x_label: str, title: str = "", steps: bool = False, size=(760, 460)
) -> bytes:
    """Blind-spot shares against panoramas or mission time, several planners overlaid.

    series: [(label, rgb, (x, y) of the mean over seeds, [(x, y) per seed], finish x)], y in
    0..1. A log y axis from the decade under the smallest share (at least CURVE_FLOOR) to
    100 %; each seed a thin pale line, the mean a thick one, a dot where the planner's last
    seed finished (beyond it the curve keeps its final share). steps draws each y[k] flat
    from x[k] to x[k + 1] (shares over time); else the points are joined.
    """
    width, height = size
    left, right, top, bottom = 64, 20, 56, 46
    image = Image.new("RGB", size, BACKGROUND)
    draw = ImageDraw.Draw(image)
    xs = [float(v) for _, _, (x, _), seeds, _ in series for v in x]
    ys = [float(v) for _, _, (_, y), seeds, _ in series for v in y if v is not None and v > 0]
    ys += [float(v) for *_, seeds, _ in series for _, y in seeds for v in y if v and v > 0]
    x_max = max([1e-9, *xs])
    lo = 10.0 ** math.floor(math.log10(max(CURVE_FLOOR, min([1.0, *ys]))))
    span = -math.log10(lo)

    def at(x: float, y: float) -> tuple[float, float]:
        fy = (math.log10(max(lo, min(1.0, y))) - math.log10(lo)) / span if span else 0.0
        return (
            left + (width - left - right) * x / x_max,
            height - bottom - (height - top - bottom) * fy,
        )

    decade = lo
    while decade <= 1.0 + 1e-12:
        for m in (1, 2, 5):
            v = m * decade
            if v > 1.0 + 1e-12:
                break
            _, y = at(0.0, v)
            draw.line([left, y, width - right, y], fill=(235, 235, 235))
            draw.text((4, y - 6), f"{100 * v:g} %", fill=INK)
        decade *= 10.0
    tick = _nice_step(x_max)
    for k in range(int(x_max / tick + 1e-9) + 1):
        x, _ = at(k * tick, lo)
        draw.line([x, height - bottom, x, height - bottom + 3], fill=INK)
        draw.text((x - 8, height - bottom + 6), f"{k * tick:g}", fill=INK)
    draw.line([left, height - bottom, width - right, height - bottom], fill=INK)
    draw.line([left, top, left, height - bottom], fill=INK)

    def polyline(x, y, color, line_width: int) -> None:
        pairs = [(a, b) for a, b in zip(x, y, strict=True) if b is not None]
        if steps:
            pairs = _step_points([a for a, _ in pairs], [b for _, b in pairs])
        points = [at(a, b) for a, b in pairs]
        if len(points) >= 2:
            draw.line(points, fill=color, width=line_width)

    for _, color, _, seeds, _ in series:
        for x, y in seeds:
            polyline(x, y, _pale(color), 1)
    for _, color, (x, y), _, finish_x in series:
        polyline(x, y, tuple(color), 3)
        if finish_x is not None and len(x):
            k = min(range(len(x)), key=lambda j: abs(float(x[j]) - finish_x))
            cx, cy = at(float(x[k]), float(y[k]))
            draw.ellipse([cx - 5, cy - 5, cx + 5, cy + 5], outline=tuple(color), width=2)
    draw.text(
        (left, height - 18), f"x: {x_label}    y: all segments unseen or under 20 px", fill=INK
    )
    draw.text((left, 6), title, fill=INK)
    x = left
    for label, color, *_ in series:
        draw.rectangle([x, 28, x + 12, 40], fill=tuple(color))
        draw.text((x + 16, 28), label, fill=INK)
        x += 24 + 7 * len(label)
    return _png(image)


def speedup_png(series, title: str = "", size=(560, 420)) -> bytes:
    """Speed-up against team size, one line per series, and the ideal y = x dashed.

    series: [(label, [(team size, speed-up), ...])], linear axes from 0.
    """
    width, height = size
    left, right, top, bottom = 56, 20, 56, 46
    image = Image.new("RGB", size, BACKGROUND)
    draw = ImageDraw.Draw(image)
    points = [p for _, pts in series for p in pts]
    x_max = max([1.0, *(float(x) for x, _ in points)])
    y_max = max([1.0, *(float(y) for _, y in points if y is not None)])
    top_value = max(x_max, y_max)

    def at(x: float, y: float) -> tuple[float, float]:
        return (
            left + (width - left - right) * x / x_max,
            height - bottom - (height - top - bottom) * y / top_value,
        )

    tick = _nice_step(top_value)
    for k in range(int(top_value / tick + 1e-9) + 1):
        _, y = at(0.0, k * tick)
        draw.line([left, y, width - right, y], fill=(235, 235, 235))
        draw.text((8, y - 6), f"{k * tick:g}x", fill=INK)
    tick_x = _nice_step(x_max)
    for k in range(int(x_max / tick_x + 1e-9) + 1):
        x, _ = at(k * tick_x, 0.0)
        draw.line([x, height - bottom, x, height - bottom + 3], fill=INK)
        draw.text((x - 6, height - bottom + 6), f"{k * tick_x:g}", fill=INK)
    draw.line([left, height - bottom, width - right, height - bottom], fill=INK)
    draw.line([left, top, left, height - bottom], fill=INK)
    ideal = min(x_max, top_value)
    for k in range(20):  # the ideal, dashed
        a, b = ideal * k / 20, ideal * (k + 0.5) / 20
        draw.line([at(a, a), at(b, b)], fill=UNSEEN, width=1)
    for j, (label, pts) in enumerate(series):
        color = _series_color(series, j)
        xy = [at(float(x), float(y)) for x, y in sorted(pts) if y is not None]
        if len(xy) >= 2:
            draw.line(xy, fill=color, width=3)
        for cx, cy in xy:
            draw.ellipse([cx - 4, cy - 4, cx + 4, cy + 4], fill=color)
        draw.rectangle([left + 130 * j, 28, left + 130 * j + 12, 40], fill=color)
        draw.text((left + 130 * j + 16, 28), str(label), fill=INK)
    draw.text((left, height - 18), "x: robots    y: speed-up (grey: ideal)", fill=INK)
    draw.text((left, 6), title, fill=INK)
    return _png(image)
