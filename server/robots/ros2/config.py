"""The adapter's YAML settings: topic and action names, frames and the camera, ROS defaults.

Every key is optional; an unknown key or a wrong type is refused with its path named
(`camera.frames: Input should be a valid integer`), never a traceback. See
docs/real-robots.md for a TurtleBot 4 example.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ZenohSettings(_Section):
    mode: Literal["client", "peer"] = "client"
    """client: through a router (zenohd, or the bridge's own); peer: straight to the bridge."""
    mapping: Literal["bridge"] = "bridge"
    """Key expressions of zenoh-bridge-ros2dds (docs/real-robots.md; rmw_zenoh's are
    documented there but not spoken yet)."""
    namespace: str = ""
    """The bridge's `namespace` (e.g. /bot1): every key starts with it."""


class FrameSettings(_Section):
    map: str = "map"
    """The frame Vantage's goals and poses are in (REP-105)."""
    odom: str = "odom"
    base: str = "base_link"


class PoseSettings(_Section):
    source: Literal["amcl_pose", "tf"] = "amcl_pose"
    """amcl_pose: geometry_msgs/PoseWithCovarianceStamped in the map frame; tf: map -> odom
    -> base chained from tf2_msgs/TFMessage."""
    amcl_topic: str = "/amcl_pose"
    tf_topic: str = "/tf"
    report_period_s: float = Field(0.3, gt=0)
    """How often the pose is sent to the server while driving."""


class ActionSettings(_Section):
    navigate_to_pose: str = "/navigate_to_pose"
    spin: str = "/spin"
    goal_tolerance_m: float = Field(0.25, ge=0)
    """A goal this close to the robot is captured where it stands, without Nav2."""
    reply_timeout_s: float = Field(5.0, gt=0)
    """The bridge's default queries_timeout for send_goal and cancel_goal."""
    goal_timeout_s: float = Field(600.0, gt=0)
    """The longest a goal may drive (the bridge's get_result timeout is 300 s by default)."""
    spin_allowance_s: float = Field(20.0, gt=0)


class CameraSettings(_Section):
    mode: Literal["spin", "panorama"] = "spin"
    """spin: turn in place with Nav2 Spin and shoot `frames` frames; panorama: one image
    pair from a 360 degree camera, already cylindrical (SPEC 3)."""
    color_topic: str = "/camera/color/image_raw"
    depth_topic: str = "/camera/aligned_depth_to_color/image_raw"
    """Depth registered to the colour image: 16UC1 millimetres or 32FC1 metres, z-depth."""
    info_topic: str = "/camera/color/camera_info"
    frames: int = Field(36, ge=1, le=360)
    """Frames a turn (36, 10 degrees apart, as in the paper)."""
    height_m: float = Field(0.5, ge=0, le=10)
    yaw_offset_rad: float = 0.0
    """The optical axis's heading relative to the base's."""
    min_depth_m: float = Field(0.5, ge=0)
    max_depth_m: float = Field(4.5, gt=0)
    frame_timeout_s: float = Field(3.0, gt=0)
    vertical_fov_deg: float = Field(45.0, gt=0, lt=180)


class RetrySettings(_Section):
    initial_s: float = Field(0.2, gt=0)
    max_s: float = Field(5.0, gt=0)
    topic_timeout_s: float = Field(5.0, gt=0)
    """Silence on a topic after which the adapter says which one is missing."""


class Ros2Config(_Section):
    zenoh: ZenohSettings = ZenohSettings()
    frames: FrameSettings = FrameSettings()
    pose: PoseSettings = PoseSettings()
    actions: ActionSettings = ActionSettings()
    camera: CameraSettings = CameraSettings()
    retry: RetrySettings = RetrySettings()


class ConfigError(ValueError):
    """A YAML file the adapter cannot use, with the key and the problem."""


def load_config(path: Path | str | None) -> Ros2Config:
    """The settings in the YAML file at path (None: every ROS default)."""
    if path is None:
        return Ros2Config()
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path} is not YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path} must hold a mapping of sections, not {type(data).__name__}")
    try:
        return Ros2Config.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise ConfigError(f"{path}: {where}: {first['msg']}") from None
