"""The mission's E57 read back with pye57: a scan per panorama at its pose, its points and
colours those of the archive's PLY, and the colour panorama as a cylindrical image."""

from __future__ import annotations

import math

import numpy as np
import pye57
import pytest

from server.storage.pointcloud import VoxelCloud


@pytest.fixture(scope="module")
def e57(mission):
    e = pye57.E57(str(mission["e57"]))
    yield e
    e.close()


def test_a_scan_per_panorama_at_its_pose(mission, e57):
    captures = mission["captures"]["captures"]
    assert e57.scan_count == len(captures)
    for k, c in enumerate(captures):
        header = e57.get_header(k)
        assert header["name"].value() == f"{mission['robot_names'][c['robot']]}/{c['index']}"
        np.testing.assert_allclose(header.translation, [c["x"], c["y"], 0.5], atol=1e-4)
        w, x, y, z = header.rotation
        assert (x, y) == (0.0, 0.0)
        assert 2 * math.atan2(z, w) == pytest.approx(c["yaw"], abs=1e-5)


def test_each_scans_bounds_are_its_points_box_in_its_own_frame(mission, e57):
    """cartesianBounds is an axis-aligned box in the scan's local frame (E57): the min and
    max of the scan's own points, whatever its yaw."""
    yaws = []
    for k in range(e57.scan_count):
        header = e57.get_header(k)
        data = e57.read_scan_raw(k)
        local = np.stack([data["cartesianX"], data["cartesianY"], data["cartesianZ"]], 1)
        bounds = header.node["cartesianBounds"]
        found = [bounds[f"{a}{m}"].value() for m in ("Minimum", "Maximum") for a in "xyz"]
        np.testing.assert_allclose(found, [*local.min(axis=0), *local.max(axis=0)], atol=1e-6)
        yaws.append(abs(header.rotation[3]))
    assert max(yaws) > 0.1, "some scan is turned, where a rotated box would show"


def test_merged_scans_are_the_archives_point_cloud(mission, e57):
    """Merging every scan in order with the PLY's rule (first point per 5 cm voxel) gives as
    many points as the PLY, and every PLY point is a scan point (within float32 rounding)
    with the same colour."""
    cloud = VoxelCloud(0.05)
    raw_points, raw_colors = [], []
    for k in range(e57.scan_count):
        scan = e57.read_scan(k, colors=True)  # to the map frame through the scan's pose
        points = np.stack([scan["cartesianX"], scan["cartesianY"], scan["cartesianZ"]], axis=1)
        colors = np.stack([scan["colorRed"], scan["colorGreen"], scan["colorBlue"]], axis=1)
        assert len(points) == e57.get_header(k).point_count > 0
        cloud.add(points.astype(np.float32), colors.astype(np.uint8))
        raw_points.append(points)
        raw_colors.append(colors)
    ply = mission["ply"]
    assert len(ply) == len(cloud)
    points, colors = np.concatenate(raw_points), np.concatenate(raw_colors)
    order = np.argsort(points[:, 0])
    points, colors = points[order], colors[order]
    ply_points = np.stack([ply["x"], ply["y"], ply["z"]], axis=1).astype(np.float64)
    ply_colors = np.stack([ply["red"], ply["green"], ply["blue"]], axis=1)
    lo = np.searchsorted(points[:, 0], ply_points[:, 0] - 1e-5)
    hi = np.searchsorted(points[:, 0], ply_points[:, 0] + 1e-5)
    for i in range(len(ply_points)):
        near = np.abs(points[lo[i] : hi[i]] - ply_points[i]).max(axis=1) < 1e-5
        assert near.any(), f"PLY point {ply_points[i]} is in no scan"
        assert (colors[lo[i] : hi[i]][near] == ply_colors[i]).all(axis=1).any()


def test_each_panorama_is_a_cylindrical_image_of_its_scan(mission, e57):
    images = e57.root["images2D"]
    captures = mission["captures"]["captures"]
    assert images.childCount() == len(captures)
    for k, c in enumerate(captures):
        image = images[k]
        assert image["associatedData3DGuid"].value() == e57.data3d[k]["guid"].value()
        cylinder = image["cylindricalRepresentation"]
        width, height = cylinder["imageWidth"].value(), cylinder["imageHeight"].value()
        assert width == 128
        assert cylinder["pixelWidth"].value() == pytest.approx(2 * math.pi / width)
        tan_half = math.tan(math.radians(22.5))
        assert cylinder["pixelHeight"].value() * height == pytest.approx(2 * tan_half)
        assert cylinder["principalPointY"].value() == pytest.approx(height / 2)
        png = bytes(cylinder["pngImage"].read_buffer())
        folder = f"panoramas/{mission['robot_names'][c['robot']]}/{c['index']}"
        assert png == mission["zip"].read(f"{folder}_color.png")
