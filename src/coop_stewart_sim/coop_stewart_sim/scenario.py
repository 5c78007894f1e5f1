"""Scenario files: one strict YAML description of a run, loaded into typed, frozen objects.

Unknown keys, wrong types, NaN/inf and out-of-range values are errors that name the key, the value
and the limit (:class:`ScenarioError`). Built-in scenarios live in ``scenarios/`` at the project
root and are selected by name (``paper``) or by path.

Units are SI, angles in radians unless the key says ``_deg``. Frames: ``_W`` world, ``_O`` object
(CoM frame), ``_P`` platform (origin at the grasp point).
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import Field, ValidationError, model_validator

from coop_stewart_sim.control_config import ControlConfig
from coop_stewart_sim.runtime import fault_config as fc
from coop_stewart_sim.runtime.fault_config import FAULT_KINDS
from coop_stewart_sim.runtime.monitor_config import MonitorConfig
from coop_stewart_sim.schema import Angles6, Finite, Mat3, Vec3
from coop_stewart_sim.schema import StrictModel as _Strict

__all__ = [
    "FAULT_KINDS",
    "NODE_ROLES",
    "SCENARIO_DIR",
    "FaultEntry",
    "Scenario",
    "ScenarioError",
    "builtin_scenarios",
    "load_run_scenario",
    "load_scenario",
    "load_scenario_data",
    "resolve_scenario_path",
    "scenario_from_data",
]

SCENARIO_DIR = Path(__file__).resolve().parents[3] / "scenarios"


class ScenarioError(ValueError):
    """A scenario file is malformed or describes a run that cannot work; says key, value, limit."""


class SineTerm(_Strict):
    amplitude: Finite = Field(description="amplitude (m or rad)")
    omega_rad_s: Annotated[float, Field(ge=0.0, le=1000.0)] = Field(description="rad/s")
    phase_rad: Finite = 0.0


class AxisPath(_Strict):
    """offset + sum_j amplitude_j sin(omega_j t + phase_j)."""

    offset: Finite = 0.0
    terms: tuple[SineTerm, ...] = ()


class PathConfig(_Strict):
    """Desired object CoM position (world, m) and Z-Y-X Euler angles (rad) as multisines."""

    x: AxisPath = AxisPath()
    y: AxisPath = AxisPath()
    z: AxisPath = AxisPath()
    yaw: AxisPath = AxisPath()
    pitch: AxisPath = AxisPath()
    roll: AxisPath = AxisPath()


class LegConfig(_Strict):
    cylinder_mass_kg: Annotated[float, Field(ge=0.0, le=1e4)]
    cylinder_com_from_base_m: Annotated[float, Field(ge=0.0, le=100.0)]
    cylinder_inertia_kg_m2: Annotated[float, Field(ge=0.0, le=1e5)]
    rod_mass_kg: Annotated[float, Field(ge=0.0, le=1e4)]
    rod_com_from_top_m: Annotated[float, Field(ge=0.0, le=100.0)]
    rod_inertia_kg_m2: Annotated[float, Field(ge=0.0, le=1e5)]


class HexapodConfig(_Strict):
    """Geometry, limits and masses of one 6-UPS platform (PHYSICS.md section 5)."""

    base_radius_m: Annotated[float, Field(gt=0.0, le=100.0)]
    base_angles_deg: Angles6
    platform_radius_m: Annotated[float, Field(gt=0.0, le=100.0)]
    platform_angles_deg: Angles6
    leg_pairs: tuple[tuple[int, int], ...] = Field(
        default=((0, 0), (1, 1), (2, 2), (3, 3), (4, 4), (5, 5)),
        description="leg k joins base joint leg_pairs[k][0] to platform joint leg_pairs[k][1]",
    )
    leg_min_m: Annotated[float, Field(gt=0.0, le=100.0)]
    leg_max_m: Annotated[float, Field(gt=0.0, le=100.0)]
    base_cone_max_deg: Annotated[float, Field(gt=0.0, lt=90.0)]
    top_cone_max_deg: Annotated[float, Field(gt=0.0, lt=90.0)]
    force_continuous_N: Annotated[float, Field(gt=0.0, le=1e7)]
    force_peak_N: Annotated[float, Field(gt=0.0, le=1e7)]
    cond_max: Annotated[float, Field(gt=1.0, le=1e12)] = 1e3
    body_mass_kg: Annotated[float, Field(gt=0.0, le=1e5)]
    body_com_P_m: Vec3
    body_inertia_com_kg_m2: Mat3
    legs: LegConfig

    @model_validator(mode="after")
    def _check(self) -> HexapodConfig:
        if len(self.leg_pairs) != 6 or any(
            not (0 <= b < 6 and 0 <= q < 6) for b, q in self.leg_pairs
        ):
            raise ValueError(f"leg_pairs needs 6 pairs of joint indices 0..5, got {self.leg_pairs}")
        if self.leg_min_m >= self.leg_max_m:
            raise ValueError(f"leg_min_m={self.leg_min_m} must be < leg_max_m={self.leg_max_m}")
        if self.force_continuous_N > self.force_peak_N:
            raise ValueError(
                f"force_continuous_N={self.force_continuous_N} must be <= "
                f"force_peak_N={self.force_peak_N}"
            )
        return self


class PlatformConfig(_Strict):
    name: Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]{0,30}$")]
    base_center_W_m: Vec3
    grasp_O_m: Vec3 = Field(description="grasp point in the object frame r_i_b (m)")
    grasp_euler_zyx_rad: Vec3 = (0.0, 0.0, 0.0)
    hexapod: HexapodConfig | None = Field(default=None, description="overrides the shared one")


class ObjectConfig(_Strict):
    mass_kg: Annotated[float, Field(gt=0.0, le=1e5)]
    inertia_O_kg_m2: Mat3 = Field(description="body-frame inertia matrix about the CoM")


class InitialConfig(_Strict):
    """Initial object state: the desired pose at t = 0 plus offsets, and how it moves.

    ``velocity: path`` starts the object with the desired path's linear and angular velocity at
    t = 0 (on a path that is already moving, a start at rest asks for a velocity step that the
    legs may not be rated for); ``rest`` starts it at rest. The offsets are world-frame: a
    position offset (m) and a rotation vector (rad) applied before the desired orientation.
    """

    velocity: Literal["path", "rest"] = Field(
        default="path", description="initial twist: the path's at t = 0, or zero"
    )
    position_offset_W_m: Vec3 = (0.0, 0.0, 0.0)
    rotation_offset_W_rad: Vec3 = (0.0, 0.0, 0.0)


# --------------------------------------------------------------------------------------------
# runtime monitors: the monitors' own types (coop_stewart_sim.runtime.monitor_config)
# --------------------------------------------------------------------------------------------


class VisualizationConfig(_Strict):
    """What a run shows besides its data (``/scene``, ``/tf``: coop_tools.scene)."""

    #: /scene and /tf messages per second of sim time (Hz)
    scene_rate_hz: Annotated[float, Field(ge=1.0, le=1e4)] = 30.0


# --------------------------------------------------------------------------------------------
# fault injection: one single-key mapping per fault, validated into the runtime's own types
# (coop_stewart_sim.runtime.fault_config)
# --------------------------------------------------------------------------------------------
#: Fixed node names of the multi-process run; platform nodes are named like their platform.
NODE_ROLES = (
    "object_world",
    "position_controller",
    "internal_force_controller",
    "coordinator",
    "recorder",
)


class FaultEntry(_Strict):
    """One fault: a mapping with exactly one of :data:`FAULT_KINDS` as its key."""

    payload: fc.PayloadChange | None = None
    grasp_offset: fc.GraspOffsetError | None = None
    ft_sensor: fc.SensorFault | None = None
    drop: fc.MessageDrop | None = None
    delay: fc.MessageDelay | None = None
    actuator: fc.ActuatorFault | None = None
    kill: fc.NodeKill | None = None

    @model_validator(mode="after")
    def _one(self) -> FaultEntry:
        given = [k for k in FAULT_KINDS if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"a fault needs exactly one of {list(FAULT_KINDS)}, got {given}")
        return self

    @property
    def kind(self) -> str:
        return next(k for k in FAULT_KINDS if getattr(self, k) is not None)

    @property
    def spec(self) -> fc.Fault:
        """The fault itself (the runtime's type)."""
        fault: fc.Fault = getattr(self, self.kind)
        return fault


class Scenario(_Strict):
    """A whole run. See ``scenarios/paper.yaml`` for the reference values with comments."""

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]{1,64}$")]
    description: str = ""
    duration_s: Annotated[float, Field(gt=0.0, le=3600.0)]
    gravity_W_m_s2: Vec3 = (0.0, 0.0, -9.81)
    object: ObjectConfig
    hexapod: HexapodConfig
    platforms: tuple[PlatformConfig, ...]
    path: PathConfig
    initial: InitialConfig = InitialConfig()
    control: ControlConfig
    monitors: MonitorConfig = Field(default_factory=MonitorConfig)
    faults: tuple[FaultEntry, ...] = ()
    visualization: VisualizationConfig = VisualizationConfig()

    @model_validator(mode="after")
    def _check(self) -> Scenario:
        n = len(self.platforms)
        if n < 2:
            raise ValueError(f"platforms needs at least 2 entries, got {n}")
        names = [p.name for p in self.platforms]
        if len(set(names)) != n:
            raise ValueError(f"platforms: names must be unique, got {names}")
        for key in ("base_center_W_m", "grasp_O_m"):  # two in one place: not a physical setup
            seen: dict[tuple[float, ...], str] = {}
            for p in self.platforms:
                at = tuple(getattr(p, key))
                if at in seen:
                    raise ValueError(
                        f"platforms: {seen[at]} and {p.name} have the same {key} {list(at)}; "
                        "two platforms cannot stand or grasp at one point"
                    )
                seen[at] = p.name
        if self.control.internal_setpoint_O and len(self.control.internal_setpoint_O) != n:
            raise ValueError(
                f"control.internal_setpoint_O needs one 6-vector per platform ({n}), "
                f"got {len(self.control.internal_setpoint_O)}"
            )
        steps = self.duration_s * self.control.rate_hz
        if steps > 1e7:
            raise ValueError(f"duration_s * control.rate_hz = {steps:.0f} steps exceeds 1e7")
        nodes = {*NODE_ROLES, *names}
        for j, entry in enumerate(self.faults):
            spec = entry.spec
            where = f"faults.{j}.{entry.kind}"
            platform = getattr(spec, "platform", None)
            if platform is not None and platform not in names:
                raise ValueError(f"{where}.platform: {platform!r} is not one of {names}")
            node = getattr(spec, "node", None)
            if node is not None and node not in nodes:
                raise ValueError(f"{where}.node: {node!r} is not one of {sorted(nodes)}")
        return self

    @property
    def dt_s(self) -> float:
        return 1.0 / self.control.rate_hz

    @property
    def steps(self) -> int:
        return math.floor(self.duration_s * self.control.rate_hz + 1e-9)

    def hexapod_of(self, i: int) -> HexapodConfig:
        return self.platforms[i].hexapod or self.hexapod

    def with_overrides(self, **changes: Any) -> Scenario:
        """Copy with top-level or dotted changes (``{"control.law": "paper"}``), re-validated."""
        data = self.model_dump(mode="python")
        for key, value in changes.items():
            node = data
            parts = key.split(".")
            for part in parts[:-1]:
                if part not in node:
                    raise ScenarioError(f"override {key!r}: no key {part!r}")
                node = node[part]
            if parts[-1] not in node:
                raise ScenarioError(f"override {key!r}: no key {parts[-1]!r}")
            node[parts[-1]] = value
        return _validate(_tuples_to_lists(data), source=f"{self.name} (with overrides)")


def _tuples_to_lists(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _tuples_to_lists(v) for k, v in x.items()}
    if isinstance(x, tuple | list):
        return [_tuples_to_lists(v) for v in x]
    return x


def _format_errors(err: ValidationError, source: str) -> str:
    lines = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "(top level)"
        value = e.get("input")
        shown = repr(value)
        if len(shown) > 80:
            shown = shown[:77] + "..."
        lines.append(f"{loc}: {e['msg']} (got {shown})")
    return f"scenario {source}: " + "; ".join(lines)


def _validate(data: Any, *, source: str) -> Scenario:
    if not isinstance(data, dict):
        raise ScenarioError(
            f"scenario {source}: top level must be a mapping, got {type(data).__name__}"
        )
    # YAML lists arrive as lists; the schema wants tuples in strict mode.
    try:
        converted = _lists_to_tuples(data)
    except ScenarioError as exc:
        raise ScenarioError(f"scenario {source}: {exc}") from None
    try:
        return Scenario.model_validate(converted)
    except ValidationError as exc:
        raise ScenarioError(_format_errors(exc, source)) from None


#: Limits on what a scenario file may hold (a scenario has a few hundred values).
MAX_SCENARIO_BYTES = 1_000_000
MAX_NESTING = 32
MAX_VALUES = 100_000


def _lists_to_tuples(x: Any) -> Any:
    """Lists -> tuples, rejecting recursive (``&a [*a]``), too deep or alias-bombed data."""
    budget = [MAX_VALUES]

    def conv(v: Any, depth: int) -> Any:
        budget[0] -= 1
        if budget[0] < 0:
            raise ScenarioError(
                f"more than {MAX_VALUES} values (limit {MAX_VALUES}; YAML aliases?)"
            )
        if depth > MAX_NESTING:
            raise ScenarioError(f"nesting deeper than {MAX_NESTING} levels (recursive alias?)")
        if isinstance(v, dict):
            return {k: conv(w, depth + 1) for k, w in v.items()}
        if isinstance(v, list):
            return tuple(conv(w, depth + 1) for w in v)
        return v

    return conv(x, 0)


def builtin_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A built-in scenario name (``paper``) or a path to a YAML file."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        if not p.is_file():
            raise ScenarioError(f"scenario file {p} does not exist")
        return p
    cand = SCENARIO_DIR / f"{name_or_path}.yaml"
    if not cand.is_file():
        raise ScenarioError(
            f"unknown scenario {str(name_or_path)!r}: built-in ones are {builtin_scenarios()}, "
            "or give a path to a .yaml file"
        )
    return cand


class _UniqueKeyLoader(yaml.SafeLoader):  # type: ignore[misc]
    """SafeLoader that rejects a mapping with the same key twice (YAML would keep the last) and
    nesting deeper than :data:`MAX_NESTING` (before Python's recursion limit is reached)."""

    _depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        self._depth += 1
        try:
            if self._depth > MAX_NESTING:
                mark = self.peek_event().start_mark
                raise ScenarioError(
                    f"nesting deeper than {MAX_NESTING} levels (line {mark.line + 1})"
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> Any:
    seen: set[Any] = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError:
            raise ScenarioError(
                f"key {key!r} (line {key_node.start_mark.line + 1}) is not a plain scalar"
            ) from None
        if key in seen:
            raise ScenarioError(f"duplicate key {key!r} (line {key_node.start_mark.line + 1})")
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
    _construct_mapping,
)
# YAML 1.2 floats that YAML 1.1 (PyYAML) reads as strings: 1e3, -2E-4, 5.e2 (no dot needed).
_UniqueKeyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)?(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def _read_yaml(path: Path) -> Any:
    try:
        size = path.stat().st_size
        if size > MAX_SCENARIO_BYTES:
            raise ScenarioError(f"file size {size} bytes exceeds limit {MAX_SCENARIO_BYTES} bytes")
        return yaml.load(path.read_text(), Loader=_UniqueKeyLoader)
    except ScenarioError as exc:
        raise ScenarioError(f"scenario {path}: {exc}") from None
    except yaml.YAMLError as exc:
        raise ScenarioError(f"scenario {path}: malformed YAML: {exc}") from None
    except RecursionError:
        raise ScenarioError(
            f"scenario {path}: malformed YAML: nesting too deep (limit {MAX_NESTING} levels)"
        ) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"scenario {path}: cannot read: {exc}") from None
    except ValueError as exc:  # int('5000 digits'): Python's integer string conversion limit
        why = str(exc).split(":")[0]
        raise ScenarioError(f"scenario {path}: a number that cannot be read ({why})") from None


def _merge(base: Any, over: Any) -> Any:
    """Deep merge: mappings merge key by key, anything else (lists too) is replaced."""
    if isinstance(base, dict) and isinstance(over, dict):
        out = dict(base)
        for k, v in over.items():
            out[k] = _merge(base[k], v) if k in base else v
        return out
    return over


def load_scenario_data(name_or_path: str | Path, _chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The scenario's mapping with ``extends: <name or path>`` resolved (deep merge)."""
    path = resolve_scenario_path(name_or_path).resolve()
    if path in _chain:
        raise ScenarioError(f"scenario {path}: 'extends' cycle: {[str(p) for p in _chain]}")
    data = _read_yaml(path)
    if not isinstance(data, dict):
        raise ScenarioError(
            f"scenario {path}: top level must be a mapping, got {type(data).__name__}"
        )
    base_ref = data.pop("extends", None)
    if base_ref is None:
        return data
    if not isinstance(base_ref, str):
        raise ScenarioError(
            f"scenario {path}: extends: must be a scenario name or path, got {base_ref!r}"
        )
    ref = Path(base_ref)
    if not ref.is_absolute() and (path.parent / ref).suffix in (".yaml", ".yml"):
        ref = path.parent / ref
    base = load_scenario_data(ref if ref.suffix else base_ref, (*_chain, path))
    merged: dict[str, Any] = _merge(base, data)
    return merged


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a scenario; raises :class:`ScenarioError` naming key, value and limit.

    A scenario may start from another with ``extends: paper`` (a name or a path relative to the
    file) and give only what differs; mappings merge key by key, lists are replaced whole.
    """
    path = resolve_scenario_path(name_or_path)
    return _validate(load_scenario_data(path), source=str(path))


def load_run_scenario(scenario_file: str, duration_s: float) -> Scenario:
    """The scenario of a run's ``scenario_file`` parameter, with ``duration_s`` overriding its
    duration when > 0 (the nodes', the recorder's and its bag writer's)."""
    scn = load_scenario(scenario_file)
    return scn.with_overrides(duration_s=duration_s) if duration_s > 0.0 else scn


def scenario_from_data(data: Any, *, source: str) -> Scenario:
    """Validate a scenario mapping (as :func:`load_scenario_data` returns it, lists and all).

    ``source`` names the mapping in the error messages (a file, a sweep case).

    Raises:
        ScenarioError: naming the key, the value and the limit.
    """
    return _validate(data, source=source)
