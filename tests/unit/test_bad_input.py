"""Bad input: every user-facing entry point raises ONE specific error naming key, value, limit.

Property tests (hypothesis, derandomised, bounded example counts) feed the scenario loader and
the public core constructors malformed YAML, wrong types, NaN/inf, out-of-range values, unknown
keys, and geometry that cannot work. The oracle is the exception contract: a
:class:`ScenarioError` / :class:`ModelError` / :class:`ConfigError` (all ``ValueError``) whose
message names what was wrong, and never a bare numpy/scipy/pydantic/yaml exception.

``test_former_escapes`` holds the places where a core function once let a bare exception out or
accepted an impossible value silently, now ordinary tests of the exception contract.
"""

from __future__ import annotations

import copy
import math
import re
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from coop_stewart_control.core.adaptation import AdaptationConfig
from coop_stewart_control.core.errors import ConfigError
from coop_stewart_control.core.internal_force import InternalForceConfig
from coop_stewart_sim.model.errors import ForwardKinematicsError, ModelError, PathError
from coop_stewart_sim.model.grasp import grasp_map
from coop_stewart_sim.model.platform import (
    REFERENCE_BASE_ANGLES_DEG,
    REFERENCE_LEG_PAIRS,
    REFERENCE_PLATFORM_ANGLES_DEG,
    forward_kinematics,
    hexapod,
    inverse_kinematics,
    reference_hexapod,
    workspace_report,
)
from coop_stewart_sim.model.rigid_object import ObjectModel
from coop_stewart_sim.model.trajectory import MultisineAxis, MultisinePath
from coop_stewart_sim.scenario import ScenarioError, load_scenario, load_scenario_data
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from coop_stewart_control import build

SETTINGS = settings(
    max_examples=60,
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)

NAN, INF = math.nan, math.inf
BAD_FLOATS = st.sampled_from([NAN, INF, -INF, -1.0, 0.0, -1e-300, 1e300, -1e12, 1e12])
BAD_VALUES = st.one_of(
    BAD_FLOATS,
    st.text(max_size=6),
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**20), max_value=10**20),
    st.lists(st.integers(-5, 5), max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


# --------------------------------------------------------------------------------------------
# scenario loader
# --------------------------------------------------------------------------------------------
def _base() -> dict[str, Any]:
    data = load_scenario_data("paper")
    data["duration_s"] = 2.0  # keep the path check short
    return data


BASE = _base()


def _leaves(x: Any, path: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    """Paths of every value of the scenario: mappings' values, lists and their items."""
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(x, list):
        yield path
        for i, v in enumerate(x):
            yield from _leaves(v, (*path, i))
    else:
        yield path


def _mappings(x: Any, path: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    if isinstance(x, dict):
        yield path
        for k, v in x.items():
            yield from _mappings(v, (*path, k))
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _mappings(v, (*path, i))


LEAVES = sorted(set(_leaves(BASE)), key=str)
MAPPINGS = sorted(set(_mappings(BASE)), key=str)


def _set(data: Any, path: tuple[Any, ...], value: Any) -> None:
    node = data
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value


def _load_text(text: str | bytes) -> Any:
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "scenario.yaml"
        if isinstance(text, bytes):
            p.write_bytes(text)
        else:
            p.write_text(text)
        return load_scenario(p)


def _load(data: Any) -> Any:
    return _load_text(yaml.safe_dump(data))


def _load_and_check(data: Any) -> None:
    build.check_scenario(_load(data))


@pytest.mark.unit
@SETTINGS
@given(text=st.one_of(st.text(max_size=300), st.binary(max_size=300)))
def test_random_text_is_a_scenario_error(text: str | bytes) -> None:
    with pytest.raises(ScenarioError, match=r"^scenario "):
        _load_text(text)


@pytest.mark.unit
@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("name: [unclosed\n", "malformed YAML"),
        ("name: a\nname: b\n", "duplicate key 'name'"),
        ("? [1, 2]\n: 3\n", "is not a plain scalar"),
        ("a: &x [*x]\n", "nesting deeper than 32 levels"),
        ("a: " + "[" * 2000 + "]" * 2000 + "\n", "nesting deeper than 32 levels"),
        ("a: &x {b: *x}\n", "recursive node"),
        (
            "a: &a [1,1,1,1,1,1,1,1,1,1]\n"
            + "".join(
                f"{c}: &{c} [{', '.join([f'*{p}'] * 10)}]\n"
                for p, c in zip("abcdef", "bcdefg", strict=True)
            ),
            "more than 100000 values",
        ),  # an alias bomb of 10^7 values
        ("a: !!python/object:os.system ls\n", "could not determine a constructor"),
        ("- 1\n- 2\n", "top level must be a mapping, got list"),
        ("", "top level must be a mapping, got NoneType"),
        (b"name: \xff\xfe\n", "cannot read"),
    ],
)
def test_malformed_yaml_cases(text: str | bytes, match: str) -> None:
    with pytest.raises(ScenarioError, match=match):
        _load_text(text)


@pytest.mark.unit
@settings(SETTINGS, max_examples=200)
@given(path=st.sampled_from(LEAVES), value=BAD_VALUES)
def test_any_value_replaced_by_a_bad_one_is_named(path: tuple[Any, ...], value: Any) -> None:
    """Either the schema rejects the value naming its key and showing it, or the value is
    admissible there and the run-time checks pass or raise ScenarioError (nothing else)."""
    data = copy.deepcopy(BASE)
    _set(data, path, value)
    try:
        scn = _load(data)
    except ScenarioError as exc:
        key = ".".join(str(p) for p in path)
        last = next(str(p) for p in reversed(path) if isinstance(p, str))
        msg = str(exc)
        assert key in msg or last in msg, (path, value, msg)
        assert "got " in msg, msg  # the value is shown
        return
    try:
        build.check_scenario(scn)
    except ScenarioError as exc:
        assert str(exc).startswith("scenario "), exc


@pytest.mark.unit
@SETTINGS
@given(where=st.sampled_from(MAPPINGS), suffix=st.from_regex(r"[a-z0-9_]{1,10}", fullmatch=True))
def test_unknown_key_is_named(where: tuple[Any, ...], suffix: str) -> None:
    data = copy.deepcopy(BASE)
    node = data
    for p in where:
        node = node[p]
    key = f"x_{suffix}"
    node[key] = 1.0
    dotted = ".".join([*(str(p) for p in where), key])
    with pytest.raises(ScenarioError, match=rf"{dotted}: Extra inputs are not permitted"):
        _load(data)


@pytest.mark.unit
@SETTINGS
@given(
    key=st.sampled_from(
        [
            ("duration_s",),
            ("object", "mass_kg"),
            ("hexapod", "base_radius_m"),
            ("hexapod", "leg_min_m"),
            ("hexapod", "top_cone_max_deg"),
            ("hexapod", "force_peak_N"),
            ("control", "rate_hz"),
            ("control", "lambda_rad_s"),
            ("control", "adaptation", "mass_min_kg"),
            ("monitors", "stroke", "warn_margin_m"),
            ("monitors", "internal_wrench", "force_max_N"),
            ("monitors", "tracking", "warn_fraction"),
        ]
    ),
    value=st.sampled_from([NAN, INF, -INF, -1.0, 1e300]),
)
def test_non_finite_and_out_of_range_numbers(key: tuple[str, ...], value: float) -> None:
    data = copy.deepcopy(BASE)
    data.setdefault("monitors", {}).setdefault("stroke", {})
    data["monitors"].setdefault("internal_wrench", {})
    data["monitors"].setdefault("tracking", {})
    _set(data, key, value)
    with pytest.raises(ScenarioError, match=r"\.".join(key) + r": .*\(got "):
        _load(data)


@pytest.mark.unit
@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        pytest.param(
            {"initial.position_offset_W_m": [0.0, 0.0, 0.8]},
            r"initial pose: platform 'platform1': leg 1 length 3\.19\d* m outside the stroke "
            r"\[hexapod\.leg_min_m = 1\.74, hexapod\.leg_max_m = 3\.04\] m",
            id="infeasible start pose",
        ),
        pytest.param(
            {"path.z.terms": [{"amplitude": 1.0, "omega_rad_s": 1.0}]},
            r"desired path at t = \d\.\d\d s: platform 'platform\d': leg \d length .* outside the "
            r"stroke",
            id="path outside the workspace",
        ),
        pytest.param(
            {"hexapod.platform_angles_deg": [48.0] * 6},
            r"initial pose: platform 'platform1': cond\(H\) = \d.*e\+\d+ violates limit "
            r"hexapod\.cond_max = 10 \(singular geometry",
            id="all platform joints at one point",
        ),
        pytest.param(
            {"hexapod.base_angles_deg": [12.0] * 6},
            r"cond\(H\) = .* violates limit hexapod\.cond_max",
            id="all base joints at one point",
        ),
        pytest.param(
            {"hexapod.leg_pairs": [[0, 0], [0, 1], [2, 2], [2, 3], [4, 4], [4, 5]]},
            r"cond\(H\) = .* violates limit hexapod\.cond_max",
            id="legs paired on three base joints",
        ),
        pytest.param(
            {
                "hexapod.base_radius_m": 0.5,
                "hexapod.base_angles_deg": list(REFERENCE_PLATFORM_ANGLES_DEG),
                # the platform plane at t = 0 (no initial offset): the path's (0, 0.5, 1.0) m
                # plus the grasp offset (0, -+1.10, -0.10) m
                "initial.position_offset_W_m": [0.0, 0.0, 0.0],
                "initial.rotation_offset_W_rad": [0.0, 0.0, 0.0],
                "platforms": [
                    {
                        "name": "platform1",
                        "base_center_W_m": [0.0, -0.6, 0.9],
                        "grasp_O_m": [0.0, -1.1, -0.1],
                    },
                    {
                        "name": "platform2",
                        "base_center_W_m": [0.0, 1.6, 0.9],
                        "grasp_O_m": [0.0, 1.1, -0.1],
                    },
                ],
            },
            r"leg 1 length \d\.\d+e-\d+ m outside the stroke .* \(a platform joint coincides with "
            r"its base joint\)",
            id="base radius = platform radius, zero height",
        ),
        pytest.param(
            {"object.inertia_O_kg_m2": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 5.0]]},
            r"object: inertia_B: principal moments .* violate the triangle inequality",
            id="unphysical object inertia",
        ),
        pytest.param(
            {"object.inertia_O_kg_m2": [[38.0, 0.0, 0.0], [0.0, -17.0, 0.0], [0.0, 0.0, 54.0]]},
            r"object: inertia_B: smallest principal moment -17 violates > 0",
            id="negative object inertia",
        ),
        pytest.param(
            {"hexapod.body_inertia_com_kg_m2": [[7.0, 1.0, 0.0], [0.0, 7.0, 0.0], [0, 0, 12.0]]},
            r"hexapod: inertia_com_P: asymmetry 1\.000e\+00 violates limit",
            id="asymmetric platform inertia",
        ),
    ],
)
def test_scenarios_that_cannot_work_are_rejected_before_the_run(
    overrides: dict[str, Any], match: str
) -> None:
    scn = load_scenario("paper").with_overrides(duration_s=2.0, **overrides)
    with pytest.raises(ScenarioError, match=match):
        build.check_scenario(scn)


@pytest.mark.unit
@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"duration_s": "twenty"}, r"duration_s: Input should be a valid number"),
        ({"platforms": [BASE["platforms"][0]]}, r"platforms needs at least 2 entries"),
        ({"control": {**BASE["control"], "rate_hz": 1e5}, "duration_s": 3600.0}, "exceeds 1e7"),
        ({"hexapod": {**BASE["hexapod"], "leg_min_m": 3.5}}, r"leg_min_m=3\.5 must be < leg_max_m"),
        ({"hexapod": {**BASE["hexapod"], "leg_pairs": [[0, 0]] * 5}}, "leg_pairs needs 6 pairs"),
        ({"monitors": {"non_finite": {"reaction": "flag"}}}, r"monitors\.non_finite\.reaction"),
        ({"monitors": {"stroke": {"reaction": "ignore"}}}, r"monitors\.stroke\.reaction"),
        (
            {"faults": {"payload": {"at_s": 1.0, "mass_kg": 2.0}}},
            r"faults: Input should be a valid",
        ),
    ],
)
def test_schema_cases(change: dict[str, Any], match: str) -> None:
    data = copy.deepcopy(BASE)
    data.update(change)
    with pytest.raises(ScenarioError, match=match):
        _load(data)


# --------------------------------------------------------------------------------------------
# core constructors and functions
# --------------------------------------------------------------------------------------------
HEX_KW: dict[str, Any] = {
    "leg_length_min": 1.74,
    "leg_length_max": 3.04,
    "base_cone_max_rad": 0.55,
    "top_cone_max_rad": 0.62,
    "force_continuous_N": 2000.0,
    "force_peak_N": 3000.0,
    "mass": 80.0,
    "com_P": (0.0, 0.0, -0.05),
    "inertia_com_P": np.diag([7.0, 7.0, 12.0]),
    "cylinder_mass": 30.0,
    "cylinder_com_offset": 0.6,
    "cylinder_inertia": 7.2,
    "rod_mass": 10.0,
    "rod_com_offset": 0.75,
    "rod_inertia": 2.1,
    "cond_max": 10.0,
}
HEX_SCALARS = [k for k, v in HEX_KW.items() if isinstance(v, float)] + ["radius_m"]


def _hexapod(**kw: Any) -> Any:
    return hexapod(
        "p", (0.0, -1.1, -1.39), 0.9, REFERENCE_BASE_ANGLES_DEG, 0.5,
        REFERENCE_PLATFORM_ANGLES_DEG, REFERENCE_LEG_PAIRS, **{**HEX_KW, **kw},
    )  # fmt: skip


@pytest.mark.unit
@SETTINGS
@given(key=st.sampled_from(HEX_SCALARS), value=BAD_FLOATS)
def test_hexapod_scalars(key: str, value: float) -> None:
    try:
        model = _hexapod(**{key: value})
    except ModelError as exc:
        msg = str(exc)
        # Names the argument, or for a cross-field limit (leg_length_min > leg_length_max,
        # force_continuous_N > force_peak_N) the partner with this value as its limit.
        assert msg.startswith(f"{key}: value ") or (
            msg.split(":")[0] in HEX_SCALARS and f"{value:.6g}" in msg
        ), msg
        return
    assert math.isfinite(getattr(model, key)) and getattr(model, key) >= 0.0


@pytest.mark.unit
@SETTINGS
@given(
    key=st.sampled_from(["com_P", "inertia_com_P", "gravity_W"]),
    value=st.sampled_from([NAN, INF, -INF]),
    index=st.integers(0, 2),
)
def test_hexapod_arrays_with_a_non_finite_entry(key: str, value: float, index: int) -> None:
    arr = np.array(_hexapod().__getattribute__(key), dtype=np.float64)
    arr.reshape(-1)[index] = value
    with pytest.raises(ModelError, match=rf"^{key}: value .* is not finite"):
        _hexapod(**{key: arr})


@pytest.mark.unit
@SETTINGS
@given(
    lengths=st.lists(
        st.floats(min_value=1e-3, max_value=1e4, allow_nan=False), min_size=6, max_size=6
    )
)
def test_forward_kinematics_of_any_positive_lengths(lengths: list[float]) -> None:
    """Converges to a pose with those lengths, or raises ForwardKinematicsError: never another
    exception (impossible lengths are the common case here)."""
    model = reference_hexapod("p", (0.0, -1.1, -1.39))
    try:
        p, R = forward_kinematics(model, lengths, (0.0, -1.1, 0.94), np.eye(3))
    except ForwardKinematicsError as exc:
        assert "residual" in str(exc) and "tolerance" in str(exc)
        return
    assert np.allclose(inverse_kinematics(model, p, R).lengths, lengths, atol=1e-9)


@pytest.mark.unit
@pytest.mark.parametrize("bad", [NAN, INF])
def test_forward_kinematics_non_finite_lengths(bad: float) -> None:
    model = reference_hexapod("p", (0.0, -1.1, -1.39))
    with pytest.raises(ModelError, match=r"^lengths: value .* is not finite"):
        forward_kinematics(model, [2.0] * 5 + [bad], (0.0, -1.1, 0.94), np.eye(3))


FINITE = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
SPECIAL = st.sampled_from([NAN, INF, -INF, 0.0, -1.0])


@pytest.mark.unit
@SETTINGS
@given(
    mass=st.one_of(FINITE, SPECIAL),
    entries=st.lists(st.one_of(FINITE, SPECIAL), min_size=9, max_size=9),
)
def test_object_model_rejects_unphysical_inertia(mass: float, entries: list[float]) -> None:
    inertia = np.array(entries).reshape(3, 3)
    try:
        obj = ObjectModel(mass=mass, inertia_B=inertia)
    except ModelError as exc:
        assert str(exc).split(":")[0] in ("mass", "inertia_B"), exc
        return
    moments = np.linalg.eigvalsh(obj.inertia_B)
    assert obj.mass > 0 and moments[0] > 0 and moments[0] + moments[1] >= moments[2] * (1 - 1e-9)


ADAPT_FIELDS = [
    "law", "gains", "theta_initial", "mass_min_kg", "mass_max_kg", "inertia_eps_kg_m2",
    "dead_zone_N", "rls_forgetting", "rls_initial_cov", "rls_cov_max_trace", "regressor",
    "filter_rad_s",
]  # fmt: skip


@pytest.mark.unit
@SETTINGS
@given(key=st.sampled_from(ADAPT_FIELDS), value=BAD_VALUES)
def test_adaptation_config(key: str, value: Any) -> None:
    data = {"gains": (1.0,) * 7, "theta_initial": (1.0,) * 7, key: value}
    try:
        AdaptationConfig(**data)
    except ValidationError as exc:
        for e in exc.errors():  # the key, or (a check across keys) a message that names it
            assert (e["loc"] and e["loc"][0] == key) or key in e["msg"], exc


@pytest.mark.unit
@SETTINGS
@given(
    n=st.one_of(st.integers(-3, 5), BAD_FLOATS, st.none(), st.booleans()),
    K_f=st.one_of(BAD_FLOATS, st.lists(BAD_FLOATS, min_size=1, max_size=13)),
)
def test_internal_force_config(n: Any, K_f: Any) -> None:
    try:
        InternalForceConfig(n_grasps=n, K_f=K_f)
    except ConfigError as exc:
        assert str(exc).split(":")[0].split("[")[0] in ("n_grasps", "K_f"), exc


@pytest.mark.unit
@SETTINGS
@given(
    axis=st.sampled_from(["x", "y", "z", "alpha", "beta", "gamma"]),
    offset=st.one_of(FINITE, BAD_FLOATS),
    amplitude=st.lists(st.one_of(FINITE, BAD_FLOATS), max_size=3),
    omega=st.lists(st.one_of(st.floats(0, 100), BAD_FLOATS), max_size=3),
)
def test_multisine_path(
    axis: str, offset: float, amplitude: list[float], omega: list[float]
) -> None:
    try:
        path = MultisinePath(
            **{axis: MultisineAxis(offset=offset, amplitude=tuple(amplitude), omega=tuple(omega))}
        )
    except PathError as exc:
        assert str(exc).startswith(f"{axis}."), exc
        return
    assert all(np.isfinite(path.coordinates(1.0)[0]))


# --------------------------------------------------------------------------------------------
# former escapes of the plant model and the control core (all fixed)
# --------------------------------------------------------------------------------------------
def _model() -> Any:
    return reference_hexapod("p", (0.0, -1.1, -1.39))


def _coincident_leg() -> Any:
    """workspace_report of a pose where a platform joint sits on its base joint (l = 0)."""
    m = hexapod(
        "p", (0.0, 0.0, 0.0), 0.5, REFERENCE_PLATFORM_ANGLES_DEG, 0.5,
        REFERENCE_PLATFORM_ANGLES_DEG, REFERENCE_LEG_PAIRS, **HEX_KW,
    )  # fmt: skip
    with np.errstate(all="ignore"):
        kin = inverse_kinematics(m, (0.0, 0.0, 0.0), np.eye(3))
    return workspace_report(m, kin, np.eye(3))


FORMER_ESCAPES: list[tuple[str, Callable[[], object], type[Exception], str]] = [
    (
        "inverse_kinematics NaN pose",
        lambda: inverse_kinematics(_model(), (NAN, 0.0, 1.0), np.eye(3)),
        ModelError, "p_W",
    ),
    (
        "inverse_kinematics (2,) position",
        lambda: inverse_kinematics(_model(), (0.0, 1.0), np.eye(3)),
        ModelError, "p_W",
    ),
    (
        "forward_kinematics negative lengths",
        lambda: forward_kinematics(_model(), [-2.0] * 6, (0.0, -1.1, 0.94), np.eye(3)),
        ModelError, "lengths",
    ),
    (
        "forward_kinematics (2,) guess",
        lambda: forward_kinematics(_model(), [2.4] * 6, (0.0, -1.1), np.eye(3)),
        ModelError, "p_guess",
    ),
    (
        "hexapod base_radius NaN",
        lambda: hexapod("p", (0, 0, 0), NAN, REFERENCE_BASE_ANGLES_DEG, 0.5,
                        REFERENCE_PLATFORM_ANGLES_DEG, REFERENCE_LEG_PAIRS, **HEX_KW),
        ModelError, "base_radius",
    ),
    (
        "hexapod negative platform_radius",
        lambda: hexapod("p", (0, 0, 0), 0.9, REFERENCE_BASE_ANGLES_DEG, -0.5,
                        REFERENCE_PLATFORM_ANGLES_DEG, REFERENCE_LEG_PAIRS, **HEX_KW),
        ModelError, "platform_radius",
    ),
    (
        "hexapod base_radius str",
        lambda: hexapod("p", (0, 0, 0), "0.9", REFERENCE_BASE_ANGLES_DEG, 0.5,  # type: ignore[arg-type]
                        REFERENCE_PLATFORM_ANGLES_DEG, REFERENCE_LEG_PAIRS, **HEX_KW),
        ModelError, "base_radius",
    ),
    (
        "hexapod angles str",
        lambda: hexapod("p", (0, 0, 0), 0.9, ["a"] * 6, 0.5,  # type: ignore[list-item]
                        REFERENCE_PLATFORM_ANGLES_DEG, REFERENCE_LEG_PAIRS, **HEX_KW),
        ModelError, "base_angles_deg",
    ),
    (
        "hexapod leg_pairs of str",
        lambda: hexapod("p", (0, 0, 0), 0.9, REFERENCE_BASE_ANGLES_DEG, 0.5,
                        REFERENCE_PLATFORM_ANGLES_DEG, [("a", "b")] * 6, **HEX_KW),  # type: ignore[list-item]
        ModelError, "leg_pairs",
    ),
    (
        "hexapod inertia_com_P str",
        lambda: _hexapod(inertia_com_P="abc"),
        ModelError, "inertia_com_P",
    ),
    (
        "workspace_report with a zero-length leg",
        _coincident_leg,
        ModelError, "leg",
    ),
    (
        "grasp_map NaN grasp point",
        lambda: grasp_map(np.array([[NAN, 0.0, 0.0], [0.0, 1.0, 0.0]])),
        ModelError, "r_W",
    ),
    (
        "ObjectModel inertia_B str",
        lambda: ObjectModel(mass=200.0, inertia_B="abc"),  # type: ignore[arg-type]
        ModelError, "inertia_B",
    ),
    (
        "hexapod com_P huge: overflows the body inertia to inf",
        lambda: _hexapod(com_P=(1e200, 0.0, 0.0)),
        ModelError, "com_P",
    ),
    (
        "hexapod cylinder_com_offset huge: overflows the leg constants to inf",
        lambda: _hexapod(cylinder_com_offset=1e300),
        ModelError, "cylinder_com_offset",
    ),
    (
        "hexapod leg_pairs of floats",
        lambda: hexapod("p", (0, 0, 0), 0.9, REFERENCE_BASE_ANGLES_DEG, 0.5,
                        REFERENCE_PLATFORM_ANGLES_DEG, [(0.0, 0.5)] * 6, **HEX_KW),  # type: ignore[list-item]
        ModelError, "leg_pairs",
    ),
    (
        "inverse_kinematics (3, 1) position",
        lambda: inverse_kinematics(_model(), np.zeros((3, 1)), np.eye(3)),
        ModelError, "p_W",
    ),
    (
        "inverse_kinematics inf rotation",
        lambda: inverse_kinematics(_model(), (0.0, -1.1, 1.0), np.diag([1.0, INF, 1.0])),
        ModelError, "R_WP",
    ),
    (
        "inverse_kinematics (2, 3) rotation",
        lambda: inverse_kinematics(_model(), (0.0, -1.1, 1.0), np.eye(3)[:2]),
        ModelError, "R_WP",
    ),
    (
        "forward_kinematics zero length",
        lambda: forward_kinematics(_model(), [2.4] * 5 + [0.0], (0.0, -1.1, 0.94), np.eye(3)),
        ModelError, "lengths",
    ),
    (
        "forward_kinematics NaN rotation guess",
        lambda: forward_kinematics(_model(), [2.4] * 6, (0.0, -1.1, 0.94), np.full((3, 3), NAN)),
        ModelError, "R_guess",
    ),
    (
        "grasp_map text grasp points",
        lambda: grasp_map([["a", "b", "c"], ["d", "e", "f"]]),
        ModelError, "r_W",
    ),
    (
        "ObjectModel mass str",
        lambda: ObjectModel(mass="200", inertia_B=np.diag([1.0, 1.0, 1.0])),  # type: ignore[arg-type]
        ModelError, "mass",
    ),
    # control core (fixed after the plant model)
    (
        "InternalForceConfig K_f str",
        lambda: InternalForceConfig(n_grasps=2, K_f="20"),  # type: ignore[arg-type]
        ConfigError, "K_f",
    ),
    (
        "MultisineAxis amplitude as a scalar",
        lambda: MultisinePath(x=MultisineAxis(amplitude=0.1, omega=0.5)),  # type: ignore[arg-type]
        PathError, "x.amplitude",
    ),
    (
        "MultisinePath amplitude 1e300 at omega 1e300 (overflow)",
        lambda: MultisinePath(x=MultisineAxis(amplitude=(1e300,), omega=(1e300,))),
        PathError, "x.",
    ),
    (
        "MultisinePath.sample with a string time",
        lambda: MultisinePath().sample("1"),  # type: ignore[arg-type]
        PathError, "t",
    ),
]  # fmt: skip


@pytest.mark.unit
@pytest.mark.parametrize(
    ("call", "error", "name"),
    [pytest.param(c, e, n, id=i) for i, c, e, n in FORMER_ESCAPES],
)
def test_former_escapes(call: Callable[[], object], error: type[Exception], name: str) -> None:
    """Once escapes: now exactly ``error``, its message led by the argument."""
    with np.errstate(all="ignore"), pytest.raises(error, match=rf"^{re.escape(name)}\b") as info:
        call()
    assert info.type is error, info.value
