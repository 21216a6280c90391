"""A panorama's camera model (SPEC 3) and its pose T_map_panorama, as plain documents.

The panorama frame: origin at the camera (the robot's position, camera height above the
floor), x along the robot's heading, y to its left, z up (REP-103). In it, column u looks at
azimuth pi - 2 pi (u + 0.5) / W and row v at tan(elevation) = tan(vfov / 2) (1 - 2 (v + 0.5)
/ H), so T_map_panorama rotates by the robot's yaw about z and the SPEC 3 formula follows.
"""

from __future__ import annotations

import math

import numpy as np


def T_map_panorama(x_m: float, y_m: float, yaw_rad: float, camera_height_m: float) -> np.ndarray:  # noqa: N802
    """float64 (4, 4): a point in the panorama frame to the map frame."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array(
        [[c, -s, 0.0, x_m], [s, c, 0.0, y_m], [0.0, 0.0, 1.0, camera_height_m], [0, 0, 0, 1.0]]
    )


def projection_note() -> str:
    """The SPEC 3 projection in one line, for files that carry a text note."""
    return (
        "cylindrical: column u looks at azimuth yaw + pi - 2*pi*(u + 0.5)/W (map frame, "
        "counter-clockwise from +x; the centre column faces the robot's heading); row v at "
        "tan(elevation) = tan(vfov/2)*(1 - 2*(v + 0.5)/H); depth = range along the ray, mm"
    )


def camera_model(width: int, height: int, vertical_fov_deg: float) -> dict:
    """The cylindrical camera of a W x H panorama, in the panorama frame."""
    tan_half = math.tan(math.radians(vertical_fov_deg) / 2)
    return {
        "model": "cylindrical",
        "frame": "panorama: x = robot heading, y = left, z = up (REP-103)",
        "width": width,
        "height": height,
        "vertical_fov_deg": vertical_fov_deg,
        "azimuth_of_column_rad": "pi - 2*pi*(u + 0.5)/W",
        "azimuth_of_column_0_rad": math.pi - math.pi / width,
        "pixel_width_rad": 2 * math.pi / width,
        "tan_elevation_of_row": "tan(vertical_fov/2) * (1 - 2*(v + 0.5)/H)",
        "tan_half_vertical_fov": tan_half,
        "horizon_row": height / 2 - 0.5,
        "focal_length_px": {"columns": width / (2 * math.pi), "rows": height / (2 * tan_half)},
        "depth": {"unit": "mm", "scale": 1000, "kind": "range along the ray", "no_return": 0},
    }


def panorama_documents(
    x_m: float, y_m: float, yaw_rad: float, width: int, height: int, vfov_deg, camera_height_m
) -> dict:
    """{"camera": the model, "T_map_panorama": 4x4 rows}: what each panorama's JSON adds."""
    T = T_map_panorama(x_m, y_m, yaw_rad, camera_height_m)
    return {
        "camera": camera_model(width, height, vfov_deg),
        "T_map_panorama": np.round(T, 9).tolist(),
    }
