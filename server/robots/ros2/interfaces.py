"""The ROS 2 interfaces the adapter speaks, as CDR through a rosbags typestore.

Standard messages (geometry_msgs, sensor_msgs, tf2_msgs, action_msgs) come with rosbags'
Humble store. Nav2's actions are not in it: NAV2_DEFINITIONS holds the `NavigateToPose` and
`Spin` goal, result and feedback fields as nav2_msgs defines them (checked against
ros-navigation/navigation2 main), and ACTION_WRAPPERS the services and feedback message
that rosidl generates for every action (`<Action>_SendGoal_Request` and so on), which are what
travels over Zenoh. CDR payloads start with the 4-byte encapsulation header, as on DDS.
"""

from __future__ import annotations

import math
import struct
import uuid
from functools import cache

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

# Result fields differ between distros (Humble: std_msgs/Empty; Jazzy on: error codes). The
# adapter reads only GetResult's `status`, which precedes the result in every distro.
NAV2_DEFINITIONS = {
    "nav2_msgs/action/NavigateToPose_Goal": "geometry_msgs/PoseStamped pose\nstring behavior_tree",
    "nav2_msgs/action/NavigateToPose_Result": "uint16 error_code\nstring error_msg",
    "nav2_msgs/action/NavigateToPose_Feedback": (
        "geometry_msgs/PoseStamped current_pose\n"
        "builtin_interfaces/Duration navigation_time\n"
        "builtin_interfaces/Duration estimated_time_remaining\n"
        "int16 number_of_recoveries\n"
        "float32 distance_remaining"
    ),
    "nav2_msgs/action/Spin_Goal": (
        "float32 target_yaw\nbuiltin_interfaces/Duration time_allowance"
    ),
    "nav2_msgs/action/Spin_Result": (
        "builtin_interfaces/Duration total_elapsed_time\nuint16 error_code"
    ),
    "nav2_msgs/action/Spin_Feedback": "float32 angular_distance_traveled",
}

ACTION_WRAPPERS = {
    "{a}_SendGoal_Request": "unique_identifier_msgs/UUID goal_id\n{a}_Goal goal",
    "{a}_SendGoal_Response": "bool accepted\nbuiltin_interfaces/Time stamp",
    "{a}_GetResult_Request": "unique_identifier_msgs/UUID goal_id",
    "{a}_GetResult_Response": "int8 status\n{a}_Result result",
    "{a}_FeedbackMessage": "unique_identifier_msgs/UUID goal_id\n{a}_Feedback feedback",
}
# rosbags files a name with /srv/ under /srv/msg/; the name is only a typestore key here.
CANCEL_REQUEST = "action_msgs/msg/CancelGoal_Request"
CANCEL_RESPONSE = "action_msgs/msg/CancelGoal_Response"
CANCEL_DEFINITIONS = {
    CANCEL_REQUEST: "action_msgs/GoalInfo goal_info",
    CANCEL_RESPONSE: ("int8 return_code\naction_msgs/GoalInfo[] goals_canceling"),
}

NAVIGATE_TO_POSE = "nav2_msgs/action/NavigateToPose"
SPIN = "nav2_msgs/action/Spin"
POSE_WITH_COVARIANCE = "geometry_msgs/msg/PoseWithCovarianceStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"


class GoalStatus:
    """action_msgs/msg/GoalStatus codes."""

    UNKNOWN = 0
    ACCEPTED = 1
    EXECUTING = 2
    CANCELING = 3
    SUCCEEDED = 4
    CANCELED = 5
    ABORTED = 6


STATUS_NAMES = {0: "unknown", 1: "accepted", 2: "executing", 3: "canceling"}
STATUS_NAMES |= {4: "succeeded", 5: "canceled", 6: "aborted"}


class CdrError(ValueError):
    """A payload that is not the CDR of the expected type."""


@cache
def typestore():
    """Humble's standard types plus Nav2's two actions and their rosidl wrappers."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for name, text in NAV2_DEFINITIONS.items():
        types |= get_types_from_msg(text, name)
    for action in (NAVIGATE_TO_POSE, SPIN):
        for pattern, text in ACTION_WRAPPERS.items():
            types |= get_types_from_msg(text.format(a=action), pattern.format(a=action))
    for name, text in CANCEL_DEFINITIONS.items():
        types |= get_types_from_msg(text, name)
    store.register(types)
    return store


def warm_up() -> None:
    """Build rosbags' serializers for every type the adapter sends or reads now, so the
    first goal does not pay for their code generation (about 80 ms)."""
    gid = new_goal_id()
    decode(navigate_request(gid, "map", 0.0, 0.0, 0.0, 0.0), f"{NAVIGATE_TO_POSE}_SendGoal_Request")
    decode(spin_request(gid, 0.1, 1.0), f"{SPIN}_SendGoal_Request")
    decode(cancel_request(gid), CANCEL_REQUEST)
    for action in (NAVIGATE_TO_POSE, SPIN):
        decode(result_request(action, gid), f"{action}_GetResult_Request")
        response = make(f"{action}_SendGoal_Response", accepted=True, stamp=stamp(0.0))
        decode(encode(response, f"{action}_SendGoal_Response"), f"{action}_SendGoal_Response")


def encode(message, typename: str) -> bytes:
    return bytes(typestore().serialize_cdr(message, typename))


def decode(data: bytes, typename: str):
    """The message of `typename` in `data`; CdrError names the type when it does not fit."""
    try:
        return typestore().deserialize_cdr(data, typename)
    except Exception as exc:  # rosbags raises struct/index/assertion errors on bad bytes
        raise CdrError(f"{len(data)} bytes are not a CDR {typename} ({exc})") from None


def make(typename: str, **fields):
    return typestore().types[typename](**fields)


def goal_status(get_result_response: bytes) -> int:
    """GetResult's `status` (int8 right after the 4-byte CDR header), whatever the distro's
    result fields."""
    if len(get_result_response) < 5:
        raise CdrError(f"a GetResult response of {len(get_result_response)} bytes has no status")
    return struct.unpack_from("<b", get_result_response, 4)[0]


# -- building and reading the messages the adapter uses ------------------------------------


def new_goal_id() -> bytes:
    return uuid.uuid4().bytes


def _uuid(goal_id: bytes):
    import numpy as np

    return make("unique_identifier_msgs/msg/UUID", uuid=np.frombuffer(goal_id, dtype=np.uint8))


def stamp(t_s: float):
    sec = math.floor(t_s)
    return make("builtin_interfaces/msg/Time", sec=sec, nanosec=int((t_s - sec) * 1e9))


def duration(seconds: float):
    sec = math.floor(seconds)
    return make("builtin_interfaces/msg/Duration", sec=sec, nanosec=int((seconds - sec) * 1e9))


def header(frame_id: str, t_s: float):
    return make("std_msgs/msg/Header", stamp=stamp(t_s), frame_id=frame_id)


def pose_msg(x: float, y: float, yaw: float):
    """geometry_msgs/Pose at (x, y, 0) heading yaw (a rotation about z)."""
    position = make("geometry_msgs/msg/Point", x=float(x), y=float(y), z=0.0)
    q = make("geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
    return make("geometry_msgs/msg/Pose", position=position, orientation=q)


def yaw_of(q) -> float:
    """Heading of a quaternion (rotation about z), radians."""
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def navigate_request(goal_id: bytes, frame_id: str, x: float, y: float, yaw: float, t_s: float):
    stamped = make(
        "geometry_msgs/msg/PoseStamped", header=header(frame_id, t_s), pose=pose_msg(x, y, yaw)
    )
    goal = make(f"{NAVIGATE_TO_POSE}_Goal", pose=stamped, behavior_tree="")
    request = make(f"{NAVIGATE_TO_POSE}_SendGoal_Request", goal_id=_uuid(goal_id), goal=goal)
    return encode(request, f"{NAVIGATE_TO_POSE}_SendGoal_Request")


def spin_request(goal_id: bytes, target_yaw: float, time_allowance_s: float) -> bytes:
    goal = make(
        f"{SPIN}_Goal", target_yaw=float(target_yaw), time_allowance=duration(time_allowance_s)
    )
    request = make(f"{SPIN}_SendGoal_Request", goal_id=_uuid(goal_id), goal=goal)
    return encode(request, f"{SPIN}_SendGoal_Request")


def result_request(action: str, goal_id: bytes) -> bytes:
    request = make(f"{action}_GetResult_Request", goal_id=_uuid(goal_id))
    return encode(request, f"{action}_GetResult_Request")


def cancel_request(goal_id: bytes) -> bytes:
    info = make("action_msgs/msg/GoalInfo", goal_id=_uuid(goal_id), stamp=stamp(0.0))
    return encode(make(CANCEL_REQUEST, goal_info=info), CANCEL_REQUEST)


def accepted(send_goal_response: bytes, action: str) -> bool:
    return bool(decode(send_goal_response, f"{action}_SendGoal_Response").accepted)
