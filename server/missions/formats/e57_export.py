"""A mission as an E57 file (ASTM E2807): one scan per panorama, its points coloured from the
panorama and stored in the panorama frame with the scan's pose, and the colour panorama as a
cylindrical image of that scan.

pye57 writes the scans; its libE57 bindings write the images (pye57 has no image API).
Points are the panorama's first point per 5 cm voxel, as in pointcloud.ply, so merging the
scans in order with the same voxel rule gives the archive's PLY.
"""

from __future__ import annotations

import errno
import math
import os
import re
import uuid
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pye57
from pye57 import libe57

from server.missions.formats.camera import T_map_panorama
from server.missions.formats.source import MissionRecord, panorama_cloud

VOXEL_M = 0.05


def _quaternion_wxyz(yaw_rad: float) -> np.ndarray:
    return np.array([math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2)])


def _open_error(exc: Exception, path: Path) -> OSError:
    """libE57's failure to create the file as an OSError with the system's reason, as the
    other writers raise it."""
    found = re.search(r"errno=(\d+)", str(exc))
    code = int(found.group(1)) if found else errno.EIO
    return OSError(code, os.strerror(code), str(path))


def _local_bounds(local: np.ndarray) -> SimpleNamespace:
    """The scan's cartesianBounds in its own frame, as E57 defines them. Without them pye57
    turns the local box's two corners by the pose, which is no box once the yaw is not 0
    (a minimum above its maximum)."""
    lo, hi = local.min(axis=0), local.max(axis=0)
    names = ("xMinimum", "yMinimum", "zMinimum", "xMaximum", "yMaximum", "zMaximum")
    return SimpleNamespace(**dict(zip(names, map(float, (*lo, *hi)), strict=True)))


def write_e57(record: MissionRecord, path: Path, voxel_m: float = VOXEL_M) -> dict:
    """Write the file; returns {"scans": n, "points": total, "images": n}. Panoramas whose
    images cannot be used have no scan."""
    path = Path(path)
    try:
        e57 = pye57.E57(str(path), mode="w")
    except libe57.E57Exception as exc:  # libE57's error: its text is a page of debug info
        raise _open_error(exc, path) from None
    scans = points_total = images = 0
    try:
        for p in record.panoramas:
            cloud = panorama_cloud(p, voxel_m)
            if cloud is None or not len(cloud[0]):
                continue
            points, colors = cloud
            T = T_map_panorama(p.x, p.y, p.yaw, p.camera_height_m)
            local = (points.astype(np.float64) - T[:3, 3]) @ T[:3, :3]  # R^T (p - t)
            name = f"{p.robot}/{p.index}"
            e57.write_scan_raw(
                {
                    "cartesianX": local[:, 0],
                    "cartesianY": local[:, 1],
                    "cartesianZ": local[:, 2],
                    "colorRed": np.ascontiguousarray(colors[:, 0]),
                    "colorGreen": np.ascontiguousarray(colors[:, 1]),
                    "colorBlue": np.ascontiguousarray(colors[:, 2]),
                    "cartesianInvalidState": np.zeros(len(points), dtype=np.int8),
                },
                name=name,
                rotation=_quaternion_wxyz(p.yaw),
                translation=T[:3, 3].copy(),
                scan_header=_local_bounds(local),
            )
            scans += 1
            points_total += len(points)
            if p.color_png is not None:
                scan_guid = e57.data3d[e57.scan_count - 1]["guid"].value()
                _add_image(e57, p, name, scan_guid)
                images += 1
    finally:
        e57.close()
    return {"scans": scans, "points": points_total, "images": images}


def _add_image(e57, p, name: str, scan_guid: str) -> None:
    """An images2D entry: the colour PNG as a cylindrical image with the pixel geometry of
    SPEC 3 (columns evenly spaced in azimuth, rows linear in tan(elevation): an E57
    cylinder of radius 1 m with pixelHeight = 2 tan(vfov/2) / H)."""
    imf = e57.image_file
    png = p.color_png()
    image = libe57.StructureNode(imf)
    image.set("guid", libe57.StringNode(imf, f"{{{uuid.uuid4()}}}"))
    image.set("name", libe57.StringNode(imf, name))
    image.set("description", libe57.StringNode(imf, "Vantage cylindrical panorama (SPEC 3)"))
    image.set("associatedData3DGuid", libe57.StringNode(imf, scan_guid))
    pose = libe57.StructureNode(imf)
    rotation = libe57.StructureNode(imf)
    for key, value in zip("wxyz", _quaternion_wxyz(p.yaw), strict=True):
        rotation.set(key, libe57.FloatNode(imf, float(value)))
    translation = libe57.StructureNode(imf)
    for key, value in zip("xyz", (p.x, p.y, p.camera_height_m), strict=True):
        translation.set(key, libe57.FloatNode(imf, float(value)))
    pose.set("rotation", rotation)
    pose.set("translation", translation)
    image.set("pose", pose)
    cylinder = libe57.StructureNode(imf)
    blob = libe57.BlobNode(imf, len(png))
    cylinder.set("pngImage", blob)
    cylinder.set("imageWidth", libe57.IntegerNode(imf, p.width))
    cylinder.set("imageHeight", libe57.IntegerNode(imf, p.height))
    cylinder.set("pixelWidth", libe57.FloatNode(imf, 2 * math.pi / p.width))
    tan_half = math.tan(math.radians(p.vertical_fov_deg) / 2)
    cylinder.set("pixelHeight", libe57.FloatNode(imf, 2 * tan_half / p.height))
    cylinder.set("radius", libe57.FloatNode(imf, 1.0))
    cylinder.set("principalPointY", libe57.FloatNode(imf, p.height / 2))
    image.set("cylindricalRepresentation", cylinder)
    e57.root["images2D"].append(image)
    blob.write(np.frombuffer(png, dtype=np.uint8), 0, len(png))  # once attached to the file
