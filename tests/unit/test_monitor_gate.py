"""The nodes' monitor gates (``monitors.MonitorGate``) against the reports they stand in for.

A node builds its monitor report only when its gate says it must; a gate that graded lower than
the report would skip a stop. Oracle: the report itself (``monitors.*_report``, the events and
their levels built by the checked check functions), on signals drawn around every threshold
(at, just inside and just outside each WARN and ERROR bound, exact equality included), NaN and
infinities, each monitor enabled and disabled. Each gate's level must equal the report's worst
event level, every time.
"""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest
from coop_stewart_sim.model.integrator import ObjectState
from coop_stewart_sim.model.platform import WorkspaceReport, reference_hexapod
from coop_stewart_sim.model.so3 import exp_so3
from coop_stewart_sim.runtime import monitors as mon

MODELS = [
    reference_hexapod("platform1", (0.0, -1.10, -1.39)),
    reference_hexapod("platform2", (0.0, 1.10, -1.39)),
]
NAMES = [m.name for m in MODELS]
DRAWS = 400


def _configs() -> list[mon.MonitorConfig]:
    """The defaults, everything at "stop", and each monitor disabled in turn."""
    base = mon.MonitorConfig()
    out = [base]
    stop = {f.name: dataclasses.replace(getattr(base, f.name), reaction="stop")
            for f in dataclasses.fields(base) if f.name != "non_finite"}  # fmt: skip
    out.append(dataclasses.replace(base, **stop))
    for f in dataclasses.fields(base):
        if f.name == "non_finite":
            continue
        off = dataclasses.replace(getattr(base, f.name), enabled=False)
        out.append(dataclasses.replace(base, **{f.name: off}))
    return out


CONFIGS = _configs()


def _near(rng: np.random.Generator, marks: list[float], size: int) -> np.ndarray:
    """Values at, just inside and outside, and around the threshold ``marks``; now and then a
    NaN or an infinity."""
    out = np.empty(size)
    for j in range(size):
        m = marks[rng.integers(len(marks))]
        r = rng.random()
        if r < 0.25:
            out[j] = m
        elif r < 0.5:
            out[j] = np.nextafter(m, math.inf if rng.random() < 0.5 else -math.inf)
        else:
            out[j] = m + (abs(m) + 1e-3) * rng.normal(0.0, 0.3)
    bad = rng.random()
    if bad < 0.04:
        out[rng.integers(size)] = math.nan
    elif bad < 0.06:
        out[rng.integers(size)] = math.inf if rng.random() < 0.5 else -math.inf
    return out


def _draw(rng: np.random.Generator, safe: float, marks: list[float], size: int) -> np.ndarray:
    """``size`` values well inside the bounds (``safe``, jittered), of which, half the time, one
    is drawn around ``marks`` (:func:`_near`): so that each draw's worst level is OK, WARN or
    ERROR by turns."""
    out = safe * (1.0 + 0.01 * rng.random(size))
    if rng.random() < 0.5:
        out[rng.integers(size)] = _near(rng, marks, 1)[0]
    return out


def _worst(report: mon.MonitorReport) -> int:
    return max((int(e.level) for e in report.events), default=0)


@pytest.mark.unit
@pytest.mark.parametrize("c", range(len(CONFIGS)))
def test_the_platform_gate_grades_as_its_report(c: int) -> None:
    cfg = mon.platform_config(CONFIGS[c])
    rng = np.random.default_rng(100 + c)
    gate = mon.MonitorGate(cfg, MODELS, steps=10)
    for _ in range(DRAWS):
        i = int(rng.integers(2))
        m = MODELS[i]
        wm = cfg.stroke.warn_margin_m
        cw = cfg.joint_cones.warn_margin_rad
        margins = _draw(rng, wm + 0.3, [0.0, wm], 6)
        base = _draw(
            rng, m.base_cone_max_rad / 2, [m.base_cone_max_rad, m.base_cone_max_rad - cw], 6
        )
        top = _draw(rng, m.top_cone_max_rad / 2, [m.top_cone_max_rad, m.top_cone_max_rad - cw], 6)
        fc = cfg.cond_H.warn_fraction * m.cond_max
        cond = float(_draw(rng, fc / 2, [m.cond_max, fc], 1)[0])
        values = np.concatenate([margins, base, top])
        shared = rng.random() < 0.5  # as the plant's report_from: views of one array
        ws = WorkspaceReport(
            stroke_margin_min_m=float(margins.min()), base_cone_max_rad=float(base.max()),
            top_cone_max_rad=float(top.max()), cond_H=cond,
            stroke_margin_m=values[:6] if shared else margins,
            base_cone_rad=values[6:12] if shared else base,
            top_cone_rad=values[12:] if shared else top, values=values if shared else None,
        )  # fmt: skip
        command = _draw(rng, m.force_continuous_N / 2, [0.0, m.force_continuous_N], 6)
        tol = cfg.actuator_tracking.tolerance_N
        applied = command + _draw(rng, 0.0, [tol, -tol, 0.0], 6)
        out = SimpleNamespace(workspace=ws, leg_force=applied, leg_force_command=command)
        report = mon.platform_report(cfg, m.name, m, out)
        assert gate.platform(i, out) == _worst(report), report.problems


@pytest.mark.unit
@pytest.mark.parametrize("c", range(len(CONFIGS)))
def test_the_coordinator_gate_grades_as_its_report(c: int) -> None:
    cfg = CONFIGS[c]
    rng = np.random.default_rng(200 + c)
    gate = mon.MonitorGate(cfg, MODELS, steps=10)
    peak, cont = MODELS[0].force_peak_N, MODELS[0].force_continuous_N
    for _ in range(DRAWS):
        F_motion = _draw(rng, cont / 4, [peak / 2, cont / 2, -peak / 2], 12)
        F_internal = _draw(rng, cont / 8, [peak / 2, cont / 2, 0.0], 12)
        F_command = (
            np.clip(F_motion + F_internal, -peak, peak)
            if rng.random() < 0.7
            else _draw(rng, cont / 2, [cont, -cont, peak], 12)
        )
        report = mon.coordinator_report(
            cfg, NAMES, MODELS, F_motion, F_internal, [F_command[:6], F_command[6:]]
        )
        assert gate.coordinator(F_motion, F_internal, F_command) == _worst(report), report.problems


@pytest.mark.unit
@pytest.mark.parametrize("c", range(len(CONFIGS)))
def test_the_internal_force_gate_grades_as_its_report(c: int) -> None:
    cfg = CONFIGS[c]
    rng = np.random.default_rng(300 + c)
    gate = mon.MonitorGate(cfg, MODELS, steps=10)
    iw, ie = cfg.internal_wrench, cfg.internal_error
    named = [mon.PlatformSignals(name=n, model=m) for n, m in zip(NAMES, MODELS, strict=True)]
    for _ in range(DRAWS):
        marks = [iw.force_max_N, iw.warn_fraction * iw.moment_max_Nm, ie.force_max_N / 2]
        measured = _draw(rng, 10.0, marks, 12) / math.sqrt(3)
        error = _draw(rng, 1.0, [ie.force_max_N, 0.0, ie.warn_fraction * ie.moment_max_Nm], 12)
        reference = measured - error / math.sqrt(3)
        F_internal = _draw(rng, 100.0, [100.0], 12)
        received = rng.random() < 0.8
        shape = (2, 6) if rng.random() < 0.5 else (12,)
        report = mon.internal_report(
            cfg, named, F_internal, measured.reshape(shape), reference.reshape(shape), received
        )
        got = gate.internal(F_internal, measured.reshape(shape), reference.reshape(shape), received)
        assert got == _worst(report), report.problems


@pytest.mark.unit
@pytest.mark.parametrize("c", range(len(CONFIGS)))
def test_the_position_gate_grades_as_its_report(c: int) -> None:
    cfg = CONFIGS[c]
    rng = np.random.default_rng(400 + c)
    gate = mon.MonitorGate(cfg, [], steps=10)
    tr = cfg.tracking
    for _ in range(DRAWS):
        p_d = rng.normal(0.0, 1.0, 3)
        R_d = exp_so3(rng.normal(0.0, 1.0, 3))
        pm, om, frac = tr.position_max_m, tr.orientation_max_rad, tr.warn_fraction
        e_p = abs(float(_draw(rng, 0.1 * pm, [pm, frac * pm], 1)[0]))
        e_o = abs(float(_draw(rng, 0.1 * om, [om, frac * om], 1)[0]))
        e_p, e_o = (0.01 if not math.isfinite(e) else e for e in (e_p, e_o))  # a valid state
        u = rng.normal(0.0, 1.0, (2, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        state = ObjectState(
            p_W=p_d + e_p * u[0], R_WO=exp_so3(min(e_o, 3.0) * u[1]) @ R_d,
            v_W=rng.normal(0.0, 1.0, 3), w_W=rng.normal(0.0, 1.0, 3),
        )  # fmt: skip
        theta_hat = _draw(rng, 1.0, [1.0], 10)
        F_motion = _draw(rng, 100.0, [100.0], 12)
        F_recv = None if rng.random() < 0.2 else _draw(rng, 10.0, [10.0], 12).reshape(2, 6)
        report = mon.position_report(cfg, state, theta_hat, F_motion, p_d, R_d, F_recv)
        got = gate.position(state, theta_hat, F_motion, p_d, R_d, F_recv)
        assert got == _worst(report), report.problems


@pytest.mark.unit
def test_a_report_is_needed_at_an_error_and_at_the_diagnostics_steps_only() -> None:
    gate = mon.MonitorGate(mon.MonitorConfig(), MODELS, steps=250)
    due = [k for k in range(250) if gate.needs_report(k, 1)]
    assert due == [0, 100, 200, 249]
    assert due == [k for k in range(250) if mon.diagnostics_scheduled(k, 250)]
    assert all(gate.needs_report(k, 2) for k in range(250))
    # every stop is at ERROR: a skipped report (worst below ERROR) never skips a stop
    assert mon.QUIET.stop is None and mon.QUIET.events == ()
    built = mon.MonitorReport(events=())
    assert [k for k in range(250) if gate.report(k, 1, lambda: built) is built] == due
    assert gate.report(7, 1, lambda: built) is mon.QUIET
    assert gate.report(7, 2, lambda: built) is built
