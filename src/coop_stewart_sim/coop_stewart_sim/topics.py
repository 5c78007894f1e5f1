"""Topic names, message types and frame names of a run (DESIGN.md "Topics").

One table serves the nodes, the embedded simulation's bag writer, the recorder and the analysis,
so that every tool agrees on them. Standard types wherever one fits; ``coop_stewart_msgs`` carries
the step-tagged lockstep data.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = [
    "DIAGNOSTICS_PERIOD_STEPS",
    "FRAME_OBJECT",
    "FRAME_WORLD",
    "base_frame",
    "grasp_frame",
    "leg_names",
    "run_topics",
]

FRAME_WORLD = "world"
FRAME_OBJECT = "object"

#: A node publishes its monitor events on /diagnostics every this many steps (and at the last
#: step and at a stop).
DIAGNOSTICS_PERIOD_STEPS = 100

CLOCK = "/clock"
OBJECT_POSE = "/object/pose"
OBJECT_POSE_DESIRED = "/object/pose_desired"
OBJECT_STATE = "/object/state"
OBJECT_CONTACT_WRENCHES = "/object/contact_wrenches"
OBJECT_WRENCH_COMMAND = "/object/wrench_command"
OBJECT_INERTIA_TRUE = "/object/inertia_true"
ESTIMATE = "/position_controller/estimate"
POSITION_STATE = "/position_controller/state"
MOTION_FORCES = "/position_controller/leg_forces"
INTERNAL_STATE = "/internal_force_controller/state"
INTERNAL_FORCES = "/internal_force_controller/leg_forces"
COMMAND_FORCES = "/coordinator/leg_forces"
DIAGNOSTICS = "/diagnostics"
RUN_STATUS = "/run_status"


def grasp_frame(platform: str) -> str:
    return f"{platform}_grasp"


def base_frame(platform: str) -> str:
    return f"{platform}_base"


def leg_names() -> list[str]:
    return [f"leg{k}" for k in range(1, 7)]


def platform_topic(platform: str, what: str) -> str:
    """``/<platform>/<what>``: grasp_wrench, internal_wrench, legs, contribution, command."""
    return f"/{platform}/{what}"


def run_topics(platforms: Sequence[str]) -> dict[str, str]:
    """Every topic of a run with its message type (ROS 2 ``pkg/msg/Type`` names)."""
    topics = {
        CLOCK: "rosgraph_msgs/msg/Clock",
        OBJECT_POSE: "geometry_msgs/msg/PoseStamped",
        OBJECT_POSE_DESIRED: "geometry_msgs/msg/PoseStamped",
        OBJECT_STATE: "coop_stewart_msgs/msg/ObjectState",
        OBJECT_CONTACT_WRENCHES: "coop_stewart_msgs/msg/ContactWrenches",
        OBJECT_WRENCH_COMMAND: "geometry_msgs/msg/WrenchStamped",
        OBJECT_INERTIA_TRUE: "geometry_msgs/msg/InertiaStamped",
        ESTIMATE: "geometry_msgs/msg/InertiaStamped",
        POSITION_STATE: "coop_stewart_msgs/msg/ControllerState",
        MOTION_FORCES: "coop_stewart_msgs/msg/LegForces",
        INTERNAL_STATE: "coop_stewart_msgs/msg/ControllerState",
        INTERNAL_FORCES: "coop_stewart_msgs/msg/LegForces",
        COMMAND_FORCES: "coop_stewart_msgs/msg/LegForces",
        DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
        RUN_STATUS: "coop_stewart_msgs/msg/RunStatus",
    }
    for p in platforms:
        topics[platform_topic(p, "grasp_wrench")] = "geometry_msgs/msg/WrenchStamped"
        topics[platform_topic(p, "internal_wrench")] = "geometry_msgs/msg/WrenchStamped"
        topics[platform_topic(p, "legs")] = "sensor_msgs/msg/JointState"
        topics[platform_topic(p, "contribution")] = "coop_stewart_msgs/msg/PlatformContribution"
        topics[platform_topic(p, "command")] = "coop_stewart_msgs/msg/LegForces"
    return topics
