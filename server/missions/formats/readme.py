"""The archive's README.md: what each file is, its units and frames, the panorama projection
with this mission's numbers, and the planner's thresholds."""

from __future__ import annotations

import math

FILES = (
    ("manifest.json", "SHA-256 and size of every other member; mission parameters, including "
     "every planner option and threshold (`parameters.planner_options`); files that could not "
     "be used (`problems`)"),
    ("captures.json", "every panorama's robot (its index; manifest.json's `parameters.robots` "
     "names it), index, pose (x, y metres; yaw radians, map frame) and time t (seconds since "
     "the mission started, wall clock, pauses included); SPEC 2.4"),
    ("metrics.json", "area known free (m2), path lengths (m), bytes shared, decisions, "
     "termination"),
    ("map/map.yaml, map/map.pgm", "the team's explored grid as a ROS map_server map "
     "(trinary: 0 occupied, 254 free, 205 unknown; image row 0 at the top)"),
    ("map/layers.npy", "float32 (L, rows, cols) log-odds per angle layer, row 0 at the "
     "map origin (bottom); layer k covers incidence directions [k*90 - 45, k*90 + 45) deg"),
    ("panoramas/<robot>/<index>_color.png", "8-bit RGB cylindrical panorama, W x H"),
    ("panoramas/<robot>/<index>_depth.png", "16-bit range along each pixel's ray, "
     "millimetres, 0 = no return"),
    ("panoramas/<robot>/<index>.json", "the panorama's pose, size and camera; `camera`: the "
     "cylindrical camera model; `T_map_panorama`: 4x4 row-major, panorama frame to map frame"),
    ("pointcloud.ply", "binary little-endian PLY (float x y z metres, uchar red green blue), "
     "map frame, z up; the first point in each voxel of `voxel_m`"),
)  # fmt: skip
RUN_FILES = tuple(
    (name.removeprefix("map/").replace(", map/", ", "), text)
    for name, text in FILES
    if name not in ("map/layers.npy", "pointcloud.ply")
)
"""A `vantage explore` folder's files: the map at the top level, no layers or cloud."""
EXTRAS = {
    "mcap": ("mission.mcap", "a ROS 2 bag (MCAP, CDR, schemas embedded) for Foxglove and "
             "RViz: /map, /tf, goals, panoramas, clouds, scans, candidates; docs/formats.md"),
    "e57": ("mission.e57", "ASTM E57: one scan per panorama (pose + coloured points in the "
            "panorama frame), each colour panorama as a cylindrical image"),
}  # fmt: skip


def _size_line(widths: list[tuple[int, int, float]]) -> list[str]:
    lines = []
    for w, h, vfov in sorted(set(widths)):
        tan_half = math.tan(math.radians(vfov) / 2)
        lines += [
            f"For W = {w}, H = {h} (vertical field of view {vfov:g} deg):",
            "",
            f"- column u looks at azimuth `theta = yaw + pi - 2 pi (u + 0.5) / {w}`: column 0 at "
            f"yaw + {math.degrees(math.pi - math.pi / w):.4f} deg (behind the robot, to its "
            f"left), column {w // 2} at yaw - {math.degrees(math.pi / w):.4f} deg (ahead), "
            f"{360 / w:.5f} deg per column; the image's right is the robot's right;",
            f"- row v looks at `tan(elevation) = {tan_half:.6f} * (1 - 2 (v + 0.5) / {h})`; "
            f"the horizon lies at v = {h / 2 - 0.5:g};",
            "- a depth pixel d (mm) is the point `r = d / 1000` m along that ray: in the "
            "panorama frame `(r cos(el) cos(theta - yaw), r cos(el) sin(theta - yaw), "
            "r sin(el))`, and in the map frame `T_map_panorama` times that point.",
            "",
        ]
    return lines


def archive_readme(
    mission: dict, robots: list[str], panoramas, planner_options: dict, extras=(), files=FILES
) -> str:
    """mission: {"id", "name", "world", "planner", "status", "termination"}; panoramas:
    (width, height, vertical_fov_deg, camera_height_m) of each; files: (name, what) rows."""
    widths = [(w, h, vfov) for w, h, vfov, _ in panoramas]
    heights = sorted({height for *_, height in panoramas})
    out = [
        f"# {mission.get('kind', 'Mission')} {mission['id']}: {mission['name']}",
        "",
        f"World `{mission['world']}`, planner `{mission['planner']}`, robots "
        f"{', '.join(f'`{r}`' for r in robots) or '(none)'}; {len(panoramas)} panoramas; "
        f"status {mission['status']}, termination: {mission['termination'] or 'none'}.",
        "",
        "## Files",
        "",
        "| file | what it is |",
        "| --- | --- |",
    ]
    out += [f"| `{name}` | {text} |" for name, text in files]
    out += [f"| `{EXTRAS[k][0]}` | {EXTRAS[k][1]} |" for k in extras]
    out += [
        "",
        "## Units and frames",
        "",
        "Metres, radians, seconds. The map frame is the ROS map's (REP-103: x right, y up, "
        "z up, angles counter-clockwise from +x); the origin is the map YAML's `origin`. A "
        "robot's yaw is its heading in the map frame. Times are simulated seconds from the "
        "mission's start.",
        "",
        "The panorama frame has its origin at the camera (the robot's x, y and camera height "
        f"{', '.join(f'{h:g}' for h in heights) or '0.5'} m), x along the robot's heading, y to "
        "its left, z up: `T_map_panorama = [[cos yaw, -sin yaw, 0, x], [sin yaw, cos yaw, 0, "
        "y], [0, 0, 1, h], [0, 0, 0, 1]]`.",
        "",
        "## Panorama projection (cylindrical, SPEC 3)",
        "",
        "`H = round(W / pi * tan(vfov / 2))`, square pixels at the horizon.",
        "",
        *_size_line(widths),
        "## Planner parameters",
        "",
        "Every option the planner ran with, thresholds included (also in manifest.json, "
        "`parameters.planner_options`):",
        "",
        "| option | value |",
        "| --- | --- |",
    ]
    out += [f"| `{k}` | {v} |" for k, v in planner_options.items()]
    return "\n".join(out) + "\n"
