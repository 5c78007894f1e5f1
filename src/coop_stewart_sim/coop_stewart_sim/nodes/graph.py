"""The process graph of a run as data: node names, parameter schemas, who publishes what.

Pure Python (no rclpy): the launcher builds and checks command lines from it before any process
starts, the nodes declare their parameters from it, and every node (and the recorder) derives
from :func:`wiring` how many peers it must have matched before it announces itself ready.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

from coop_stewart_sim import topics as tp

__all__ = [
    "CONTROL_NODES",
    "COORDINATOR",
    "INTERNAL_FORCE_CONTROLLER",
    "OBJECT_WORLD",
    "PARAMETERS",
    "PLATFORM_ROLE",
    "POSITION_CONTROLLER",
    "RECORDER",
    "ParamSpec",
    "Wiring",
    "derived_topics",
    "expected_publishers",
    "expected_subscribers",
    "live_topics",
    "lockstep_nodes",
    "recorded_topics",
    "role_of",
    "wiring",
]

OBJECT_WORLD = "object_world"
POSITION_CONTROLLER = "position_controller"
INTERNAL_FORCE_CONTROLLER = "internal_force_controller"
COORDINATOR = "coordinator"
RECORDER = "recorder"
PLATFORM_ROLE = "platform"
CONTROL_NODES = (POSITION_CONTROLLER, INTERNAL_FORCE_CONTROLLER, COORDINATOR)

ParamKind = Literal["string", "double", "integer", "bool"]


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter: declared once, with type, unit (in the description) and bounds."""

    name: str
    kind: ParamKind
    default: str | float | int | bool
    description: str
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = True

    def check(self, value: object, where: str) -> None:
        """Raise ValueError naming ``where``, the key, the value and the limit."""
        ok = {
            "string": isinstance(value, str),
            "double": isinstance(value, int | float) and not isinstance(value, bool),
            "integer": isinstance(value, int) and not isinstance(value, bool),
            "bool": isinstance(value, bool),
        }[self.kind]
        if not ok:
            raise ValueError(f"{where}: parameter {self.name}: {value!r} is not a {self.kind}")
        if self.choices and value not in self.choices:
            raise ValueError(
                f"{where}: parameter {self.name}: {value!r} is not one of {self.choices}"
            )
        if self.kind in ("double", "integer"):
            x = float(value)  # type: ignore[arg-type]
            if x != x or (self.minimum is not None and x < self.minimum):
                raise ValueError(
                    f"{where}: parameter {self.name}: {value!r} < minimum {self.minimum}"
                )
            if self.maximum is not None and x > self.maximum:
                raise ValueError(
                    f"{where}: parameter {self.name}: {value!r} > maximum {self.maximum}"
                )


_COMMON = (
    ParamSpec("scenario_file", "string", "paper", "scenario: built-in name or path of a YAML file"),
    ParamSpec(
        "duration_s",
        "double",
        0.0,
        "simulated duration (s); 0 = the scenario's duration_s",
        0.0,
        3600.0,
    ),
    ParamSpec(
        "step_timeout_s",
        "double",
        5.0,
        "wall-clock deadline (s) on each wait for a step's inputs",
        0.01,
        3600.0,
    ),
    ParamSpec(
        "discovery_timeout_s",
        "double",
        30.0,
        "wall-clock deadline (s) for discovery: peers matched and announced ready",
        0.1,
        3600.0,
    ),
    ParamSpec(
        "record",
        "bool",
        True,
        "a recorder subscribes to every topic: publishers wait until it is matched",
    ),
    ParamSpec(
        "timing_log",
        "string",
        "",
        "if set: CSV file of per-step monotonic wall-clock times (ns), for benchmarks",
    ),
    ParamSpec(
        "kill_at_step",
        "integer",
        -1,
        "fault injection (the scenario's kill fault, set by the launcher): the process is "
        "SIGKILLed when step k = this value is due (-); -1 = never",
        -1,
        2**62,
    ),
)
_LAW = ParamSpec(
    "law",
    "string",
    "",
    "control law; empty = the scenario's control.law",
    choices=("", "paper", "distributed"),
)

PARAMETERS: dict[str, tuple[ParamSpec, ...]] = {
    OBJECT_WORLD: (
        *_COMMON,
        ParamSpec(
            "real_time_factor",
            "double",
            0.0,
            "pace the loop to this multiple of real time (-); 0 = as fast as possible",
            0.0,
            1000.0,
        ),
        ParamSpec(
            "wait_for",
            "string",
            "",
            "comma-separated extra node names (observers) whose RunStatus RUNNING the "
            "first step waits for",
        ),
    ),
    POSITION_CONTROLLER: (*_COMMON, _LAW),
    INTERNAL_FORCE_CONTROLLER: _COMMON,
    COORDINATOR: _COMMON,
    PLATFORM_ROLE: (
        *_COMMON,
        ParamSpec(
            "platform_index",
            "integer",
            1,
            "1-based index of this platform in the scenario's platforms list (-)",
            1,
            64,
        ),
    ),
    RECORDER: (
        *(p for p in _COMMON if p.name not in ("record", "timing_log", "kill_at_step")),
        _LAW,
        ParamSpec("bag_path", "string", "bag", "directory of the new bag (must not exist)"),
        ParamSpec(
            "storage", "string", "mcap", "rosbag2 storage plugin", choices=("mcap", "sqlite3")
        ),
        ParamSpec(
            "flush_period_s",
            "double",
            0.5,
            "wall-clock period (s) of closing a chunk / committing to disk",
            0.01,
            60.0,
        ),
        ParamSpec(
            "quiet_s",
            "double",
            0.5,
            "after the end of the run, close once no message came for this long (s)",
            0.01,
            60.0,
        ),
        ParamSpec(
            "progress_file",
            "string",
            "",
            "if set: JSON file rewritten every flush period with the steps recorded so far and "
            "their sim time (the launcher's progress display)",
        ),
    ),
}


def lockstep_nodes(platforms: Sequence[str]) -> list[str]:
    """Names of the lockstep nodes of a run with these platforms (recorder excluded)."""
    return [OBJECT_WORLD, *CONTROL_NODES, *platforms]


def role_of(name: str, platforms: Sequence[str]) -> str:
    """Role (key of :data:`PARAMETERS`) of node ``name``; ValueError for an unknown name."""
    if name in platforms:
        return PLATFORM_ROLE
    if name in (OBJECT_WORLD, *CONTROL_NODES, RECORDER):
        return name
    known = [*lockstep_nodes(platforms), RECORDER]
    raise ValueError(f"unknown node {name!r}: the nodes of this scenario are {known}")


@dataclass(frozen=True)
class Wiring:
    """What a node publishes and subscribes to at every step.

    ``publishes``: its step-tagged topics (``/diagnostics`` and ``/clock`` included): what the
    lockstep needs and what the recorder records (``/clock`` aside: :func:`recorded_topics`).
    ``subscribes``: its per-step inputs.
    ``live``: the standard-typed topics for people and tools, which the node publishes only
    while something subscribes to them; the recorder writes them into the bag from the
    step-tagged messages (``coop_tools.derived``), so they are on no one's critical path.
    """

    publishes: tuple[str, ...]
    subscribes: tuple[str, ...]
    live: tuple[str, ...] = ()


def wiring(platforms: Sequence[str]) -> dict[str, Wiring]:
    """Node name -> :class:`Wiring` (``/run_status`` and ``/clock`` subscriptions excluded)."""
    pt = tp.platform_topic
    out = {
        OBJECT_WORLD: Wiring(
            (tp.CLOCK, tp.OBJECT_STATE, tp.OBJECT_CONTACT_WRENCHES),
            tuple(pt(p, "contribution") for p in platforms),
            (
                tp.OBJECT_POSE,
                tp.OBJECT_INERTIA_TRUE,
                *(pt(p, w) for p in platforms for w in ("grasp_wrench", "internal_wrench")),
            ),
        ),
        POSITION_CONTROLLER: Wiring(
            (tp.MOTION_FORCES, tp.POSITION_STATE, tp.DIAGNOSTICS),
            (tp.OBJECT_STATE, tp.OBJECT_CONTACT_WRENCHES),
            (tp.ESTIMATE, tp.OBJECT_POSE_DESIRED, tp.OBJECT_WRENCH_COMMAND),
        ),
        INTERNAL_FORCE_CONTROLLER: Wiring(
            (tp.INTERNAL_FORCES, tp.INTERNAL_STATE, tp.DIAGNOSTICS),
            (tp.OBJECT_STATE, tp.OBJECT_CONTACT_WRENCHES),
        ),
        COORDINATOR: Wiring(
            (*(pt(p, "command") for p in platforms), tp.DIAGNOSTICS),
            (tp.MOTION_FORCES, tp.INTERNAL_FORCES),
            (tp.COMMAND_FORCES,),
        ),
    }
    for p in platforms:
        out[p] = Wiring(
            (pt(p, "contribution"), tp.DIAGNOSTICS),
            (tp.OBJECT_STATE, pt(p, "command")),
            (pt(p, "legs"),),
        )
    return out


def recorded_topics(graph: Mapping[str, Wiring]) -> tuple[str, ...]:
    """The topics the recorder subscribes to and writes as they come: every node's step-tagged
    ``publishes`` (in the graph's order) but ``/clock``, and ``/run_status``. The ``live``
    topics and ``/clock`` (:func:`derived_topics`) it writes itself, derived from these.

    ``object_world`` publishes ``/clock`` at every step, for tools and for nodes of a user's
    own with ``use_sim_time``; the bag's ``/clock`` is the stamp of every recorded step
    instead of what came on the topic, so that it holds one message per step however the
    processes end (a ``/clock`` sample lost as its publisher died once left the bag's
    ``/clock`` shorter than its other topics) and the recorder has one delivery less a step.
    """
    seen = dict.fromkeys(t for w in graph.values() for t in w.publishes if t != tp.CLOCK)
    return (*seen, tp.RUN_STATUS)


def derived_topics(graph: Mapping[str, Wiring]) -> tuple[str, ...]:
    """The topics the recorder writes into the bag from the recorded ones
    (``coop_tools.derived``): ``/clock`` and every node's ``live`` topics."""
    return (tp.CLOCK, *live_topics(graph))


def live_topics(graph: Mapping[str, Wiring]) -> tuple[str, ...]:
    """The standard-typed topics the nodes publish only while something subscribes."""
    return tuple(dict.fromkeys(t for w in graph.values() for t in w.live))


def expected_subscribers(graph: Mapping[str, Wiring], topic: str, *, record: bool) -> int:
    """Subscriptions a publisher of ``topic`` must have matched before the first step.

    The lockstep nodes' clocks follow the steps, so no node subscribes to ``/clock``
    (``nodes.lockstep.follow_steps``); the recorder, when there is one, subscribes to every
    topic but ``/clock`` (:func:`recorded_topics`).
    """
    n = sum(topic in w.subscribes for w in graph.values())
    return n + (1 if record and topic in recorded_topics(graph) else 0)


def expected_publishers(graph: Mapping[str, Wiring], topic: str) -> int:
    """Publishers a subscription to ``topic`` must have matched before the first step."""
    return sum(topic in w.publishes for w in graph.values())
