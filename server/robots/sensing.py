"""What a simulated robot senses at a capture pose: the planning scan and the panorama."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from server.robots.camera import SCAN_BEAMS, Camera, capture_frames, planning_scan
from server.robots.lidar import ground_truth_scan
from server.robots.protocol import as_sent
from server.robots.stitch import Panorama, stitch
from server.worlds.world import World


def as_reported(angles_rad: np.ndarray, ranges_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A scan as a robot reports it, in the protocol's u16mm scan part (float32 angles, whole
    millimetres), so a simulated mission inserts exactly the scans the server stores."""
    return as_sent(angles_rad, ranges_m, "u16mm")


@dataclass(frozen=True)
class Observation:
    """One capture: the planning scan (map-frame angles, ranges) and, if rendered, the panorama."""

    angles_rad: np.ndarray
    ranges_m: np.ndarray
    panorama: Panorama | None


class SimulatedSensor:
    """Renders the 36 frames, takes the planning scan from their central rows and stitches.

    With panorama_width None nothing is rendered: the scan then comes from an exact 2D ray
    cast at the same pose. The walls are vertical prisms, so the camera's central rows see
    exactly those ranges; only the pixel sampling of the frames is skipped.
    """

    def __init__(
        self,
        world: World,
        camera: Camera,
        panorama_width: int | None,
        beams: int = SCAN_BEAMS,
        frames: int = 36,
        seed: int = 0,
    ):
        self.world = world
        self.camera = camera
        self.panorama_width = panorama_width
        self.beams = beams
        self.frames = frames
        self.rng = np.random.default_rng(seed)
        self.angles = 2.0 * math.pi * np.arange(beams) / beams

    def observe(self, x_m: float, y_m: float, yaw_rad: float) -> Observation:
        cam = self.camera
        if self.panorama_width is None:
            ranges = ground_truth_scan(
                self.world.solid, self.world.geometry, x_m, y_m, self.angles, cam.max_depth_m
            )
            ranges[ranges < cam.min_depth_m] = np.nan
            return Observation(*as_reported(self.angles, ranges), None)
        frames = capture_frames(self.world, x_m, y_m, yaw_rad, cam, self.frames, self.rng)
        ranges = planning_scan(frames, self.beams, cam.min_depth_m, cam.max_depth_m)
        panorama = stitch(frames, self.panorama_width, yaw_rad)
        return Observation(*as_reported(self.angles, ranges), panorama)
