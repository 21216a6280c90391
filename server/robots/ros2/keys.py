"""Zenoh key expressions of ROS 2 names, as zenoh-bridge-ros2dds routes them.

The bridge (checked against zenoh-plugin-ros2dds 1.10.0, ros2_utils.rs `ros2_name_to_key_expr`
and route_action_srv.rs) maps a ROS name to its key by dropping the leading '/' and
prefixing the bridge's namespace; an action is five keys under `<name>/_action/`: three
queryables (send_goal, cancel_goal, get_result) and two publications (feedback, status).
docs/real-robots.md also gives rmw_zenoh's keys.
"""

from __future__ import annotations

from dataclasses import dataclass

ACTION_QUERYABLES = ("send_goal", "cancel_goal", "get_result")
ACTION_TOPICS = ("feedback", "status")


def key_of(ros_name: str, namespace: str = "") -> str:
    """`/amcl_pose` -> `amcl_pose`; with namespace `/bot1`, `bot1/amcl_pose`."""
    name = ros_name.strip("/")
    if not name:
        raise ValueError(f"{ros_name!r} is not a ROS name")
    ns = namespace.strip("/")
    return f"{ns}/{name}" if ns else name


@dataclass(frozen=True)
class ActionKeys:
    """The keys of one action."""

    send_goal: str
    cancel_goal: str
    get_result: str
    feedback: str
    status: str

    @classmethod
    def of(cls, ros_name: str, namespace: str = "") -> ActionKeys:
        base = key_of(ros_name, namespace)
        return cls(*(f"{base}/_action/{part}" for part in ACTION_QUERYABLES + ACTION_TOPICS))
