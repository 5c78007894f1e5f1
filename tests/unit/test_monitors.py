"""Runtime monitors: levels, messages and reactions of each check, and the embedded loop's stop.

Oracles: hand-made workspace reports and force vectors with known worst entries, the limits of
the reference hexapod, and for the closed loop the scenario's own thresholds.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from coop_stewart_sim.model.errors import ModelError
from coop_stewart_sim.model.platform import (
    WorkspaceReport,
    inverse_kinematics,
    reference_hexapod,
    workspace_report,
)
from coop_stewart_sim.runtime import monitors as mon
from coop_stewart_sim.scenario import (
    ScenarioError,
    load_scenario,
    load_scenario_data,
    scenario_from_data,
)
from coop_tools import sim
from coop_tools.sim import simulate

MODEL = reference_hexapod("platform1", (0.0, -1.10, -1.39))  # stroke 1.74-3.04 m, 2/3 kN
CFG = mon.MonitorConfig()


def _report(
    margins: list[float] | None = None,
    base_deg: float = 10.0,
    top_deg: float = 10.0,
    cond: float = 6.0,
) -> WorkspaceReport:
    m = np.array(margins if margins is not None else [0.5] * 6)
    base = np.full(6, math.radians(base_deg))
    top = np.full(6, math.radians(top_deg))
    return WorkspaceReport(
        stroke_margin_min_m=float(m.min()),
        base_cone_max_rad=float(base.max()),
        top_cone_max_rad=float(top.max()),
        cond_H=cond,
        stroke_margin_m=m,
        base_cone_rad=base,
        top_cone_rad=top,
    )


def _by(events: list[mon.MonitorEvent], monitor: str) -> mon.MonitorEvent:
    (e,) = [e for e in events if e.monitor == monitor]
    return e


@pytest.mark.unit
def test_stroke_message_names_platform_leg_value_and_limit() -> None:
    rep = _report([0.5, 0.4, -0.004, 0.3, 0.2, 0.6])
    e = _by(mon.check_workspace_limits("platform1", MODEL, rep, CFG), "stroke")
    assert (e.level, e.item, e.value, e.limit, e.reaction) == (
        mon.Level.ERROR, "leg 3", -0.004, 0.0, "stop"
    )  # fmt: skip
    assert e.message == "platform1 leg 3 stroke margin -0.004 m below limit 0 m"
    assert e.stops
    warn = _by(mon.check_workspace_limits("platform1", MODEL, _report([0.03] * 6), CFG), "stroke")
    assert warn.level is mon.Level.WARN and not warn.stops
    assert warn.message == "platform1 leg 1 stroke margin 0.03 m below warning 0.05 m"
    ok = _by(mon.check_workspace_limits("platform1", MODEL, _report(), CFG), "stroke")
    assert ok.level is mon.Level.OK and "within limit 0 m" in ok.message


@pytest.mark.unit
@pytest.mark.parametrize(
    ("kwargs", "monitor", "level"),
    [
        ({"base_deg": 31.0}, "base_cone", mon.Level.WARN),  # limit 32 deg, warning 30 deg
        ({"base_deg": 32.5}, "base_cone", mon.Level.ERROR),
        ({"top_deg": 20.0}, "top_cone", mon.Level.OK),  # limit 36 deg
        ({"top_deg": 36.5}, "top_cone", mon.Level.ERROR),
        ({"cond": 7.0}, "cond_H", mon.Level.OK),  # reference cond_max = 10, warning 8
        ({"cond": 9.0}, "cond_H", mon.Level.WARN),
        ({"cond": 11.0}, "cond_H", mon.Level.ERROR),
        ({"cond": math.inf}, "cond_H", mon.Level.ERROR),
        ({"cond": math.nan}, "cond_H", mon.Level.ERROR),
    ],
)
def test_cone_and_cond_levels(kwargs: dict, monitor: str, level: mon.Level) -> None:  # type: ignore[type-arg]
    e = _by(mon.check_workspace_limits("platform1", MODEL, _report(**kwargs), CFG), monitor)
    assert e.level is level, e.message
    if monitor.endswith("cone"):
        assert e.unit == "deg"


@pytest.mark.unit
def test_workspace_monitor_on_a_real_pose_is_ok() -> None:
    kin = inverse_kinematics(MODEL, (0.0, -1.10, 0.9), np.eye(3))
    events = mon.check_workspace_limits(
        "platform1", MODEL, workspace_report(MODEL, kin, np.eye(3)), CFG
    )
    assert {e.monitor for e in events} == {"stroke", "base_cone", "top_cone", "cond_H"}
    assert all(e.level is mon.Level.OK for e in events), [e.message for e in events]


@pytest.mark.unit
def test_actuator_force_saturation_levels() -> None:
    demand = np.array([100.0, -3500.0, 0.0, 0.0, 0.0, 0.0])
    command = np.clip(demand, -3000.0, 3000.0)
    e = _by(
        mon.check_actuators("platform1", MODEL, CFG, demand_N=demand, command_N=command),
        "actuator_force",
    )
    assert (e.level, e.item, e.value, e.limit, e.reaction) == (
        mon.Level.ERROR, "leg 2", 3500.0, 3000.0, "flag"
    )  # fmt: skip
    assert "clipped to 3000 N" in e.message and not e.stops
    demand2 = np.array([0.0, 0.0, 0.0, 0.0, 2500.0, 0.0])  # above the 2 kN continuous rating
    e2 = _by(
        mon.check_actuators("platform1", MODEL, CFG, demand_N=demand2, command_N=demand2),
        "actuator_force",
    )
    assert (e2.level, e2.item, e2.limit) == (mon.Level.WARN, "leg 5", 2000.0)
    e3 = _by(
        mon.check_actuators("platform1", MODEL, CFG, demand_N=np.full(6, 100.0)), "actuator_force"
    )
    assert e3.level is mon.Level.OK


@pytest.mark.unit
def test_actuator_tracking_catches_applied_not_commanded() -> None:
    command = np.array([100.0, 200.0, 300.0, 400.0, 500.0, 600.0])
    applied = command.copy()
    ok = _by(
        mon.check_actuators("p", MODEL, CFG, command_N=command, applied_N=applied),
        "actuator_tracking",
    )
    assert ok.level is mon.Level.OK and ok.value == 0.0
    applied[3] = 380.0
    e = _by(
        mon.check_actuators("p", MODEL, CFG, command_N=command, applied_N=applied),
        "actuator_tracking",
    )
    assert (e.level, e.item, e.value, e.limit, e.reaction) == (
        mon.Level.ERROR,
        "leg 4",
        20.0,
        10.0,
        "stop",
    )
    assert "commanded 400 N, applied 380 N" in e.message


@pytest.mark.unit
def test_internal_wrench_and_error_per_grasp() -> None:
    fi = np.zeros((2, 6))
    fi[0, :3] = [0.0, 1200.0, 0.0]  # > 0.5 x 2000 N: WARN
    fi[1, 3:] = [0.0, 0.0, 1600.0]  # > 1500 N m: ERROR
    ref = np.zeros((2, 6))
    ref[0, :3] = [0.0, 1190.0, 0.0]
    events = mon.check_internal_wrench(
        ["platform1", "platform2"], fi.reshape(-1), CFG, reference_W=ref
    )
    by = {(e.monitor, e.platform, e.item): e for e in events}
    assert by["internal_wrench", "platform1", "force"].level is mon.Level.WARN
    assert by["internal_wrench", "platform2", "moment"].level is mon.Level.ERROR
    assert by["internal_wrench", "platform2", "moment"].unit == "N m"
    assert by["internal_error", "platform1", "force"].value == pytest.approx(10.0)
    assert by["internal_error", "platform1", "force"].level is mon.Level.OK
    assert len(events) == 8  # 2 monitors x 2 grasps x (force, moment)


@pytest.mark.unit
def test_tracking_monitor() -> None:
    Rz = np.array(
        [[math.cos(0.3), -math.sin(0.3), 0.0], [math.sin(0.3), math.cos(0.3), 0.0], [0, 0, 1]]
    )
    events = mon.check_tracking(np.zeros(3), Rz, np.array([0.0, 0.06, 0.0]), np.eye(3), CFG)
    pos, ori = events
    assert (pos.item, pos.level, pos.value) == ("position", mon.Level.WARN, pytest.approx(0.06))
    assert (ori.item, ori.level, ori.value) == ("orientation", mon.Level.ERROR, pytest.approx(0.3))


@pytest.mark.unit
def test_non_finite_always_stops_and_comes_first() -> None:
    e = mon.check_finite({"a": np.ones(3), "b": np.array([1.0, math.nan, math.inf])})
    assert (e.level, e.value, e.reaction, e.item) == (mon.Level.ERROR, 2.0, "stop", "b[1] = nan")
    assert e.message == "2 non-finite value(s), first b[1] = nan, limit: all finite"
    rep = mon.evaluate(
        CFG,
        platforms=[mon.PlatformSignals("platform1", MODEL, workspace=_report([-1.0] * 6))],
        finite={"x": math.nan},
    )
    assert rep.stop is not None and rep.stop.monitor == "non_finite"
    assert rep.level is mon.Level.ERROR
    assert [e.monitor for e in rep.events] == [
        "non_finite",
        "stroke",
        "base_cone",
        "top_cone",
        "cond_H",
    ]


@pytest.mark.unit
def test_huge_finite_values_are_finite_and_floats_count() -> None:
    e = mon.check_finite({"a": np.full((3, 3), 1e300), "b": 2.0, "c": [1e200, -1e200]})
    assert (e.level, e.value) == (mon.Level.OK, 0.0)  # the squares overflow; the entries do not
    e = mon.check_finite({"a": np.full((3, 3), 1e300), "b": -math.inf})
    assert (e.level, e.value, e.item) == (mon.Level.ERROR, 1.0, "b = -inf")


@pytest.mark.unit
def test_flag_reaction_never_stops() -> None:
    cfg = mon.MonitorConfig(stroke=mon.StrokeMonitor(reaction="flag"))
    rep = mon.evaluate(
        cfg, platforms=[mon.PlatformSignals("p", MODEL, workspace=_report([-1.0] * 6))]
    )
    assert rep.level is mon.Level.ERROR and rep.stop is None
    assert [e.monitor for e in rep.problems] == ["stroke"]


@pytest.mark.unit
@pytest.mark.parametrize(
    ("make", "match"),
    [
        (
            lambda: mon.StrokeMonitor(reaction="panic"),  # type: ignore[arg-type]
            r"StrokeMonitor\nreaction\n.*'flag' or 'stop'.*input_value='panic'",
        ),
        (
            lambda: mon.StrokeMonitor(warn_margin_m=-1.0),
            r"warn_margin_m\n.*greater than or equal to 0.*input_value=-1\.0",
        ),
        (lambda: mon.CondMonitor(warn_fraction=math.nan), r"warn_fraction\n.*input_value=nan"),
        (
            lambda: mon.ActuatorTrackingMonitor(tolerance_N=0.0),
            r"tolerance_N\n.*greater than 0.*input_value=0\.0",
        ),
        (
            lambda: mon.WrenchBound(warn_fraction=2.0),
            r"warn_fraction\n.*less than or equal to 1.*input_value=2\.0",
        ),
        (
            lambda: mon.TrackingMonitor(orientation_max_rad=4.0),
            r"orientation_max_rad\n.*less than or equal to 3\.14.*input_value=4\.0",
        ),
        (lambda: mon.StrokeMonitor(enabled=1), r"enabled\n.*valid boolean.*input_value=1"),  # type: ignore[arg-type]
        (lambda: mon.StrokeMonitor(warn_margin_mm=1.0), r"warn_margin_mm\n.*Unexpected keyword"),  # type: ignore[call-arg]
    ],
)
def test_monitor_config_errors_name_key_and_value(make, match: str) -> None:  # type: ignore[no-untyped-def]
    # The monitors' configuration is the scenario's schema (pydantic): a ValueError naming the
    # field, the bound and the value given.
    with pytest.raises(ValueError, match=re.compile(match, re.DOTALL)):
        make()


@pytest.mark.unit
def test_event_log_needs_records() -> None:
    with pytest.raises(ModelError, match=r"max_records: 0"):
        mon.EventLog(max_records=0)


@pytest.mark.unit
def test_monitor_config_is_the_scenario_schema() -> None:
    # One type per concept: the scenario's monitors: section validates into the monitors' types,
    # the internal-error bound keeps its own name and defaults, degrees become radians once.
    scn = load_scenario("paper").with_overrides(
        **{"monitors.joint_cones.warn_margin_deg": 3.0, "monitors.internal_error.force_max_N": 7.0}
    )
    cfg = scn.monitors
    assert type(cfg) is mon.MonitorConfig
    assert cfg.joint_cones.warn_margin_rad == pytest.approx(math.radians(3.0))
    assert (cfg.internal_error.name, cfg.internal_error.force_max_N) == ("internal_error", 7.0)
    assert (
        cfg.internal_error.moment_max_Nm == 1000.0 and cfg.internal_wrench.name == "internal_wrench"
    )
    with pytest.raises(ScenarioError, match=r"monitors\.stroke\.warn_margn_m: Unexpected"):
        scenario_from_data(
            {**load_scenario_data("paper"), "monitors": {"stroke": {"warn_margn_m": 0.1}}},
            source="typo",
        )


@pytest.mark.unit
def test_event_log_records_transitions_not_every_step() -> None:
    log = mon.EventLog()
    sig = [mon.PlatformSignals("p", MODEL, workspace=_report([0.5] * 6))]
    warn = [mon.PlatformSignals("p", MODEL, workspace=_report([0.03] * 6))]
    err = [mon.PlatformSignals("p", MODEL, workspace=_report([-0.01] * 6))]
    seq = [sig, warn, warn, warn, err, err, warn, sig, sig]
    for k, s in enumerate(seq):
        log.update(k, k * 0.001, mon.evaluate(CFG, platforms=s))
    stroke = [(r.step, r.event.level) for r in log.records if r.event.monitor == "stroke"]
    assert stroke == [
        (1, mon.Level.WARN), (4, mon.Level.ERROR), (6, mon.Level.WARN), (7, mon.Level.OK)
    ]  # fmt: skip
    (summary,) = [s for s in log.summary() if s["monitor"] == "stroke"]
    assert (summary["level"], summary["step"], summary["steps_warn"], summary["steps_error"]) == (
        "ERROR", 4, 4, 2
    )  # fmt: skip


@pytest.mark.unit
def test_safe_hold_keeps_the_last_safe_command() -> None:
    hold = mon.SafeHold()
    ok = mon.evaluate(CFG, finite={"x": 1.0})
    bad = mon.evaluate(CFG, finite={"x": math.nan})
    assert np.array_equal(hold.update([1.0, 2.0], ok), [1.0, 2.0])
    held = hold.update([9.0, 9.0], bad)
    assert held is not None and np.array_equal(held, [1.0, 2.0])
    held = hold.update([5.0, 5.0], ok)  # a stop is final
    assert held is not None and np.array_equal(held, [1.0, 2.0])
    assert hold.stopped_by is not None and hold.stopped_by.monitor == "non_finite"
    assert mon.SafeHold().update([1.0], bad) is None  # nothing safe to hold yet


@pytest.mark.unit
def test_defaults_keep_the_reference_run_quiet() -> None:
    """The default thresholds raise nothing above WARN on the paper scenario's first 0.6 s."""
    series, out = simulate(load_scenario("paper"), steps=600)
    assert out.state == "FINISHED", out.message
    assert not [r for r in out.events if r.event.level is mon.Level.ERROR], out.events
    assert series.info.extra["monitor_events"] == [r.as_dict() for r in out.events]


@pytest.mark.unit
def test_stop_reaction_ends_the_run_with_message_and_keeps_completed_steps() -> None:
    # The longest leg grows from 2.527 m at t = 0 along the paper's path: an extended stroke
    # end moved to 2.57 m is reached after about two tenths of a second.
    scn = load_scenario("paper").with_overrides(**{"hexapod.leg_max_m": 2.57})
    series, out = simulate(scn, steps=1000)
    assert out.state == "STOPPED"
    ev = out.stopped_by
    assert ev is not None and ev.monitor == "stroke" and ev.level is mon.Level.ERROR
    k = out.steps_done
    assert 100 < k < 1000 and series.n_steps == k  # every completed step, not the stopped one
    assert out.message.startswith(f"step {k} (t = {k * scn.dt_s:.3f} s): monitor stroke: ")
    assert f"{ev.platform} {ev.item} stroke margin -" in out.message
    assert out.message.endswith("m below limit 0 m (reaction stop)")
    assert ev.value < 0.0 and ev.limit == 0.0
    # The completed steps were all inside the (moved) stroke.
    assert series.leg_length.max() <= 2.57
    # WARN from step 0 (within 5 cm of the end), then the ERROR: both transitions recorded.
    stroke = [r for r in out.events if r.event.key == ("stroke", ev.platform)]
    assert [(r.step, r.event.level) for r in stroke] == [(0, mon.Level.WARN), (k, mon.Level.ERROR)]
    assert series.info.extra["monitor_events"][-1]["monitor"] == "stroke"


@pytest.mark.unit
def test_main_exits_non_zero_on_a_stop(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scn = tmp_path / "stop.yaml"
    scn.write_text(
        "extends: paper\nname: stop_test\nduration_s: 0.2\n"
        "monitors:\n  tracking: {position_max_m: 0.005, reaction: stop}\n"
    )
    rc = sim.main(["--scenario", str(scn), "--out", str(tmp_path / "out"), "--no-report"])
    assert rc == 1
    text = capsys.readouterr().out
    assert "STOPPED after 0 steps" in text
    # the initial offset of the paper scenario: |(+10 mm, 0, -20 mm)| = 22.36 mm
    assert "monitor tracking: position tracking error 0.02236 m above limit 0.005 m" in text
