"""Fault injection: each fault's defined behaviour, from the core helpers to the embedded loop.

Oracles: the message timing of the channel written out by hand; the seeded generator itself for
the sensor noise; the fault-free run of the same scenario; the true parameters after a payload
change; the internal projector of the controllers' grasp model at the recorded poses.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from coop_stewart_sim.model.errors import ModelError
from coop_stewart_sim.model.grasp import grasp_geometry
from coop_stewart_sim.model.integrator import ObjectState
from coop_stewart_sim.model.plant import GraspedPlatform, PlatformPlant
from coop_stewart_sim.model.platform import reference_hexapod
from coop_stewart_sim.model.rigid_object import ObjectModel
from coop_stewart_sim.runtime import faults as fl
from coop_stewart_sim.runtime import monitors as mon
from coop_stewart_sim.scenario import ScenarioError, load_scenario
from coop_tools import sim
from coop_tools.sim import simulate
from scipy.spatial.transform import Rotation

from coop_stewart_control import build
from coop_stewart_sim import build as plant_build

DT = 0.001


# --------------------------------------------------------------------------------------------
# core helpers
# --------------------------------------------------------------------------------------------
@pytest.mark.unit
def test_first_step_is_the_first_step_at_or_after_the_time() -> None:
    assert fl.first_step(0.0, DT) == 0
    assert fl.first_step(0.5, DT) == 500  # 0.5 / 0.001 is 499.99999999999994 in floats
    assert fl.first_step(0.5004, DT) == 501
    assert fl.first_step(math.inf, DT) > 10**12
    with pytest.raises(ModelError, match="dt: value 0"):
        fl.first_step(1.0, 0.0)


@pytest.mark.unit
def test_channel_nominal_drop_and_delay_timing() -> None:
    """Message j (measured at step j) normally arrives at j+1; the receiver holds the newest."""
    drop = fl.MessageDrop(at_s=3 * DT, steps=2)  # messages due at steps 3, 4 are lost
    delay = fl.MessageDelay(at_s=7 * DT, steps=2, duration_s=2 * DT)  # due at 7, 8: two late
    ch = fl.WrenchChannel([drop], [delay], dt=DT)
    got = []
    for k in range(13):
        if k > 0:
            d = ch.receive(k)
            got.append((k, d.measured_step, d.fresh))
        ch.send(k, np.full(12, float(k)))
    assert got == [
        (1, 0, True), (2, 1, True),
        (3, 1, False), (4, 1, False),  # dropped: the last one is reused
        (5, 4, True), (6, 5, True),
        (7, 5, False), (8, 5, False),  # message 6 (due at 7) arrives at 9, message 7 at 10
        (9, 8, True),  # 6 (late) and 8 (due at 9, after the window: on time) arrive: 8 is newer
        (10, 9, True),  # 7 arrives late but is older than 8: discarded
        (11, 10, True), (12, 11, True),
    ]  # fmt: skip
    assert ch.dropped == 2
    assert np.array_equal(ch.receive(13).wrenches, np.full(12, 12.0))


@pytest.mark.unit
def test_sensor_noise_is_seeded_stateless_and_in_the_grasp_frame() -> None:
    R = Rotation.from_rotvec([0.0, 0.0, 0.5 * math.pi]).as_matrix()  # grasp x = world y
    names = ["platform1", "platform2"]
    s = fl.SensorFault(at_s=0.0, bias=(10.0, 0.0, 0.0, 0.0, 0.0, 2.0), platform="platform2")
    F = np.arange(12.0)
    out = fl.measure_wrenches(F, [np.eye(3), R], [s], 5, DT, names)
    assert np.allclose(out[:6], F[:6])  # platform1's sensor is healthy
    assert np.allclose(out[6:] - F[6:], [0.0, 10.0, 0.0, 0.0, 0.0, 2.0])
    assert np.array_equal(F, np.arange(12.0))  # the true wrenches are not touched
    noisy = fl.SensorFault(at_s=0.0, noise_std=(3.0,) * 6, seed=11)
    a = fl.measure_wrenches(np.zeros(12), [np.eye(3)] * 2, [noisy], 42, DT, names)
    b = fl.measure_wrenches(np.zeros(12), [np.eye(3)] * 2, [noisy], 42, DT, names)
    assert np.array_equal(a, b)  # same (seed, grasp, step): same draw, in any process
    assert np.array_equal(a[6:], 3.0 * fl.sensor_noise(11, 1, 42, 43)[0])  # grasp 1's draw
    assert not np.array_equal(a[:6], a[6:])  # each grasp has its own stream
    c = fl.measure_wrenches(np.zeros(12), [np.eye(3)] * 2, [noisy], 43, DT, names)
    assert not np.array_equal(a, c)
    late = fl.SensorFault(at_s=0.1, duration_s=0.1, bias=(1.0,) * 6)
    assert np.array_equal(fl.measure_wrenches(F, [np.eye(3)] * 2, [late], 99, DT, names), F)
    assert not np.array_equal(fl.measure_wrenches(F, [np.eye(3)] * 2, [late], 100, DT, names), F)
    assert np.array_equal(fl.measure_wrenches(F, [np.eye(3)] * 2, [late], 200, DT, names), F)


@pytest.mark.unit
def test_sensor_noise_is_standard_normal_and_a_block_equals_its_steps() -> None:
    """The F/T noise is N(0, 1) (Kolmogorov-Smirnov against scipy's normal), uncorrelated
    across axes, grasps, seeds and steps, and a block of steps (the embedded loop) equals the
    steps drawn one at a time (each node) bit for bit."""
    from scipy import stats

    block = fl.sensor_noise(7, 0, 100, 20_100)
    assert block.shape == (20_000, 6)
    assert stats.kstest(block.ravel(), "norm").pvalue > 1e-3
    assert abs(block.mean()) < 0.02 and abs(block.std() - 1.0) < 0.02
    corr = np.corrcoef(block.T)
    assert np.max(np.abs(corr - np.eye(6))) < 0.05
    other_grasp = fl.sensor_noise(7, 1, 100, 20_100)
    other_seed = fl.sensor_noise(8, 0, 100, 20_100)
    for other in (other_grasp, other_seed, fl.sensor_noise(7, 0, 101, 20_101)):
        assert abs(np.corrcoef(block.ravel(), other.ravel())[0, 1]) < 0.03
    for k in (100, 101, 4_567, 20_099):
        np.testing.assert_array_equal(fl.sensor_noise(7, 0, k, k + 1)[0], block[k - 100])
    with pytest.raises(ModelError, match="steps"):
        fl.sensor_noise(7, 0, 5, 4)


@pytest.mark.unit
def test_sensor_errors_of_a_range_equal_those_of_each_step() -> None:
    """Bias and noise of overlapping faults, active windows cut inside the range."""
    names = ["platform1", "platform2"]
    faults = [
        fl.SensorFault(at_s=0.004, duration_s=0.005, noise_std=(2.0,) * 6, bias=(1.0,) * 6,
                       seed=3),
        fl.SensorFault(at_s=0.006, bias=(0.0, 1.0, 2.0, 3.0, 4.0, 5.0), platform="platform2"),
    ]  # fmt: skip
    rng = fl.sensor_errors_range(faults, names, 0, 12, DT)
    assert rng is not None and rng.shape == (12, 2, 6)
    for k in range(12):
        one = fl.sensor_errors(faults, names, k, DT)
        if one is None:
            assert not rng[k].any() and k < 4
        else:
            np.testing.assert_array_equal(one, rng[k])
    assert not rng[:4].any() and rng[4:9, 0].any() and not rng[9:, 0].any()
    np.testing.assert_array_equal(rng[9:, 1], np.broadcast_to(np.arange(6.0), (3, 6)))
    assert fl.sensor_errors_range(faults, names, 0, 4, DT) is None


def _plant() -> tuple[PlatformPlant, ObjectState]:
    gp = GraspedPlatform(
        model=reference_hexapod("platform1", (0.0, -1.10, -1.39)),
        grasp_O=np.array([0.0, -1.10, -0.10]),
        R_OG=np.eye(3),
    )
    state = ObjectState(
        p_W=np.array([0.0, 0.0, 1.0]), R_WO=np.eye(3), v_W=np.zeros(3), w_W=np.zeros(3)
    )
    return PlatformPlant(gp), state


@pytest.mark.unit
def test_stuck_leg_keeps_its_last_applied_force() -> None:
    plant, state = _plant()
    plant.step(state, np.full(6, 300.0))
    plant.set_actuator_fault(fl.ActuatorFault(at_s=0.0, platform="platform1", leg=3, mode="stuck"))
    out = plant.step(state, np.full(6, 500.0))
    assert np.array_equal(out.leg_force_command, np.full(6, 500.0))
    assert np.array_equal(out.leg_force, [500.0, 500.0, 300.0, 500.0, 500.0, 500.0])
    out2 = plant.step(state, np.full(6, -100.0))
    assert out2.leg_force[2] == 300.0
    # The contribution uses the applied force: H F_applied.
    healthy, _ = _plant()
    ref = healthy.step(state, out2.leg_force)
    assert np.allclose(out2.contribution.bias, ref.contribution.bias, rtol=0, atol=1e-9)
    plant.clear_actuator_faults()
    assert np.array_equal(plant.step(state, np.full(6, 1.0)).leg_force, np.full(6, 1.0))


@pytest.mark.unit
def test_stuck_before_any_step_freezes_the_first_command_and_weakened_scales() -> None:
    plant, state = _plant()
    plant.set_actuator_fault(fl.ActuatorFault(at_s=0.0, platform="p", leg=1, mode="stuck"))
    plant.set_actuator_fault(
        fl.ActuatorFault(at_s=0.0, platform="p", leg=6, mode="weakened", factor=0.25)
    )
    assert plant.step(state, np.full(6, 400.0)).leg_force.tolist() == [400.0] * 5 + [100.0]
    assert plant.step(state, np.full(6, 800.0)).leg_force.tolist() == [400.0] + [800.0] * 4 + [
        200.0
    ]


@pytest.mark.unit
@pytest.mark.parametrize(
    ("make", "match"),
    [
        (
            lambda: fl.PayloadChange(at_s=1.0, mass_kg=-5.0),
            r"mass_kg\n  Input should be greater than 0 .*input_value=-5\.0",
        ),
        (
            lambda: fl.PayloadChange(
                at_s=1.0, mass_kg=5.0, inertia_O_kg_m2=((1.0, 0, 0), (0, 1.0, 0), (0, 0, 5.0))
            ),
            r"inertia_O_kg_m2: inertia_B: principal moments .* triangle",
        ),
        (
            lambda: fl.PayloadChange(at_s=math.nan, mass_kg=5.0),
            r"at_s\n  Input should be a finite number .*input_value=nan",
        ),
        (
            lambda: fl.MessageDrop(at_s=1.0, steps=0),
            r"steps\n  Input should be greater than or equal to 1 .*input_value=0",
        ),
        (
            lambda: fl.MessageDelay(at_s=1.0, steps=2, duration_s=-0.5),
            r"duration_s\n  Input should be greater than 0 .*input_value=-0\.5",
        ),
        (
            lambda: fl.ActuatorFault(at_s=0.0, platform="p", leg=7, mode="stuck"),
            r"leg\n  Input should be less than or equal to 6 .*input_value=7",
        ),
        (
            lambda: fl.ActuatorFault(at_s=0.0, platform="p", leg=1, mode="weakened", factor=1.5),
            r"factor\n  Input should be less than or equal to 1 .*input_value=1\.5",
        ),
        (
            lambda: fl.SensorFault(at_s=0.0, noise_std=(-1.0,) * 6),
            r"noise_std\.0\n  Input should be greater than or equal to 0 .*input_value=-1\.0",
        ),
        (
            lambda: fl.SensorFault(at_s=0.0, noise_std=(0.0,) * 5),
            r"noise_std\.5\n  Field required",
        ),
        (
            lambda: fl.GraspOffsetError(at_s=0.0, platform="p", offset_O_m=(0.0, math.inf, 0.0)),
            r"offset_O_m\.1\n  Input should be a finite number .*input_value=inf",
        ),
    ],
)
def test_fault_values_are_checked(make, match: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match=match):
        make()


@pytest.mark.unit
def test_a_fault_on_an_unknown_platform_is_named() -> None:
    s = fl.SensorFault(platform="platform3", bias=(1.0,) * 6)
    with pytest.raises(ModelError, match=r"ft_sensor\.platform: 'platform3' is not one of"):
        fl.measure_wrenches(np.zeros(12), [np.eye(3)] * 2, [s], 0, DT, ["platform1", "platform2"])


# --------------------------------------------------------------------------------------------
# scenario schema
# --------------------------------------------------------------------------------------------
@pytest.mark.unit
@pytest.mark.parametrize(
    ("faults", "match"),
    [
        ([{"stuck": {"at_s": 1.0}}], r"faults\.0\.stuck: Extra inputs"),
        (
            [{"drop": {"at_s": 1.0}, "delay": {"at_s": 1.0, "steps": 2}}],
            r"faults\.0: Value error, a fault needs exactly one of .*got \['drop', 'delay'\]",
        ),
        (
            [{"actuator": {"at_s": 1.0, "platform": "platform3", "leg": 1, "mode": "stuck"}}],
            r"faults\.0\.actuator\.platform: 'platform3' is not one of "
            r"\['platform1', 'platform2'\]",
        ),
        (
            [{"actuator": {"at_s": 1.0, "platform": "platform1", "leg": 7, "mode": "stuck"}}],
            r"faults\.0\.actuator\.leg: Input should be less than or equal to 6 \(got 7\)",
        ),
        (
            [{"actuator": {"at_s": 1.0, "platform": "platform1", "leg": 1, "mode": "broken"}}],
            r"faults\.0\.actuator\.mode: Input should be 'stuck' or 'weakened' \(got 'broken'\)",
        ),
        (
            [{"kill": {"node": "planner", "at_s": 1.0}}],
            r"faults\.0\.kill\.node: 'planner' is not one of",
        ),
        (
            [{"payload": {"at_s": -1.0, "mass_kg": 240.0}}],
            r"faults\.0\.payload\.at_s: .*greater than",
        ),
        (
            [{"payload": {"at_s": 1.0, "mass_kg": math.nan}}],
            r"faults\.0\.payload\.mass_kg: .*finite",
        ),
        (
            [{"delay": {"at_s": 1.0, "steps": 2, "topic": "object_state"}}],
            r"faults\.0\.delay\.topic",
        ),
        ([{"ft_sensor": {"noise_std": [1.0, 1.0, 1.0, 1.0, 1.0, -1.0]}}], r"noise_std\.5"),
    ],
)
def test_fault_schema_errors_name_the_key(faults: list, match: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ScenarioError, match=match):
        load_scenario("paper").with_overrides(faults=faults)


@pytest.mark.unit
def test_unphysical_new_inertia_is_rejected_before_the_run() -> None:
    faults = [
        {
            "payload": {
                "at_s": 1.0,
                "mass_kg": 240.0,
                "inertia_O_kg_m2": [[1, 0, 0], [0, 1, 0], [0, 0, 5.0]],
            }
        }
    ]
    # the loader checks it (the fault is the runtime's own type): nothing can be built or run
    with pytest.raises(
        ScenarioError, match=r"faults\.0\.payload: Value error, inertia_O_kg_m2: .*triangle"
    ):
        load_scenario("paper").with_overrides(faults=faults)


@pytest.mark.unit
def test_every_fault_scenario_loads_and_existing_ones_have_none() -> None:
    for name in ("paper", "excited", "tri", "quad"):
        assert load_scenario(name).faults == ()
    kinds = {
        "faults_mass_step": ["payload"],
        "faults_stuck_leg": ["actuator"],
        "faults_sensor": ["ft_sensor", "drop", "delay"],
        "faults_grasp_offset": ["grasp_offset"],
        "faults_kill": ["kill"],
    }
    for name, expected in kinds.items():
        scn = load_scenario(name)
        assert [f.kind for f in scn.faults] == expected
        build.check_scenario(scn)


# --------------------------------------------------------------------------------------------
# closed loop
# --------------------------------------------------------------------------------------------
@pytest.mark.unit
@pytest.mark.slow
def test_mass_step_is_recovered_by_adaptation() -> None:
    scn = load_scenario("faults_mass_step")  # +40 kg at 0.5 s, estimate exact before it
    series, out = simulate(scn, steps=1600)
    assert out.state == "FINISHED", out.message
    assert [(f.step, f.kind) for f in out.faults] == [(500, "payload")]
    m_hat = series.theta_hat[:, 0]
    assert np.allclose(m_hat[:500], 200.0, atol=1e-6)
    assert abs(m_hat[520] - 200.0) < 0.5 * 40.0  # the estimate was really off after the step
    # Back within 1 % of the new 240 kg within 1 s of the step, and it stays there.
    assert np.all(np.abs(m_hat[1500:] - 240.0) < 0.01 * 240.0), m_hat[1500]
    # The true parameters recorded for the analysis change at the step.
    theta_true = np.asarray(series.info.extra["theta_true_series"])
    assert theta_true.shape == (1600, 7)
    assert theta_true[499, 0] == 200.0 and theta_true[500, 0] == 240.0
    assert np.array_equal(theta_true[500, 1:], theta_true[0, 1:])  # inertia kept
    # 40 kg (20 %) unmodelled for a fraction of a second on a path with 0.5 m/s^2 accelerations
    assert np.linalg.norm(series.p_W[-1] - series.p_d_W[-1]) < 3e-3


@pytest.mark.unit
@pytest.mark.slow
def test_grasp_offset_error_is_bounded_and_reported() -> None:
    scn = load_scenario("faults_grasp_offset")  # distributed law, exact parameters, 5 cm off
    healthy, out0 = simulate(scn.with_overrides(faults=[]), steps=2000)
    faulty, out = simulate(scn, steps=2000)
    assert out0.state == out.state == "FINISHED", (out0.message, out.message)
    # The plant keeps the true grasp; only the controllers' model moved.
    assert [gp.grasp_O[0] for gp in build.controller_grasped_platforms(scn)] == [0.05, 0.0]
    assert [gp.grasp_O[0] for gp in plant_build.grasped_platforms(scn)] == [0.0, 0.0]
    e = np.linalg.norm(faulty.p_W - faulty.p_d_W, axis=1)
    assert e[-300:].max() < 2e-3  # tracking bounded (22 mm initial offset, < 2 mm at the end)
    err_healthy = np.abs(healthy.int_meas - healthy.int_ref)[-300:].max()
    err_faulty = np.abs(faulty.int_meas - faulty.int_ref)[-300:].max()
    assert err_healthy < 1e-9 and err_faulty > 1e-3, (err_healthy, err_faulty)
    # Reported: internal_error is above its warning at the end of the faulty run, never healthy.
    assert not [r for r in out0.events if r.event.monitor == "internal_error"]
    last = {r.event.key: r.event for r in out.events if r.event.monitor == "internal_error"}
    assert last[("internal_error", "platform1")].level is mon.Level.WARN
    assert last[("internal_error", "platform2")].level is mon.Level.WARN


@pytest.mark.unit
@pytest.mark.slow
def test_sensor_and_message_faults_keep_the_run_bounded() -> None:
    scn = load_scenario("faults_sensor")
    series, out = simulate(scn, steps=1300)
    assert out.state == "FINISHED", out.message
    assert out.messages_dropped == 5
    assert [f.kind for f in out.faults] == ["ft_sensor", "drop", "delay"]
    healthy, _ = simulate(scn.with_overrides(faults=[]), steps=1300)
    e = np.linalg.norm(series.p_W - series.p_d_W, axis=1)
    e0 = np.linalg.norm(healthy.p_W - healthy.p_d_W, axis=1)
    assert np.abs(e - e0).max() < 5e-4, np.abs(e - e0).max()  # tracking barely notices
    R = Rotation.from_quat(series.q_WO).as_matrix()
    gps = build.controller_grasped_platforms(scn)

    def P(k: int) -> np.ndarray:
        return grasp_geometry(gps, R[k], 1.0).P

    F_e = series.F_e.reshape(series.n_steps, -1)
    meas = series.int_meas.reshape(series.n_steps, -1)
    # Before the sensor fault: the controllers see P_k F_e(k-1) exactly.
    for k in (50, 150):
        assert np.allclose(meas[k], P(k) @ F_e[k - 1], atol=1e-9)
    # Noise and bias: what the controllers see differs from the plant's wrenches ...
    noisy = meas[300] - P(300) @ F_e[299]
    assert 1.0 < np.abs(noisy).max() < 100.0
    # ... while the recorded plant wrenches are the true ones (no noise in the plant).
    assert np.abs(np.diff(series.F_e[250:350], axis=0)).max() < 5.0
    # Messages 499..503 (due at steps 500..504) are dropped: the controllers reuse 498.
    for k in range(500, 505):
        assert np.allclose(meas[k], P(k) @ _measured(scn, series, 498), atol=1e-9)
    assert np.allclose(meas[505], P(505) @ _measured(scn, series, 504), atol=1e-9)
    # Delay of 3 steps for messages due in [800, 1200): 798 held for 3 steps, then k-4.
    for k in (800, 802):
        assert np.allclose(meas[k], P(k) @ _measured(scn, series, 798), atol=1e-9)
    for k in (803, 1000, 1199):
        assert np.allclose(meas[k], P(k) @ _measured(scn, series, k - 4), atol=1e-9)
    assert np.allclose(meas[1203], P(1203) @ _measured(scn, series, 1202), atol=1e-9)


def _measured(scn, series, j: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    """What the F/T sensors reported at step j (plant wrench + the scenario's sensor faults)."""
    sensors = fl.FaultSchedule(plant_build.faults(scn), scn.dt_s).sensors
    R = Rotation.from_quat(series.q_WO[j]).as_matrix()
    R_WG = [R @ gp.R_OG for gp in plant_build.grasped_platforms(scn)]
    names = [p.name for p in scn.platforms]
    return fl.measure_wrenches(series.F_e[j].reshape(-1), R_WG, sensors, j, scn.dt_s, names)


@pytest.mark.unit
def test_stuck_leg_is_caught_and_stops_the_run() -> None:
    scn = load_scenario("faults_stuck_leg")  # platform1 leg 3 stuck at 0.3 s
    series, out = simulate(scn, steps=600)
    assert out.state == "STOPPED"
    ev = out.stopped_by
    assert ev is not None
    assert (ev.monitor, ev.platform, ev.item, ev.limit) == (
        "actuator_tracking",
        "platform1",
        "leg 3",
        10.0,
    )
    assert 300 < out.steps_done < 450 and series.n_steps == out.steps_done
    assert "monitor actuator_tracking: platform1 leg 3 applied - commanded force" in out.message
    assert "above limit 10 N" in out.message
    # Until the stop, the stuck leg applied its force of step 299 and nothing else.
    stuck = series.leg_force[300:, 0, 2]
    assert np.all(stuck == series.leg_force[299, 0, 2])


@pytest.mark.unit
def test_weakened_leg_flagged_run_goes_on() -> None:
    scn = load_scenario("paper").with_overrides(
        monitors={"actuator_tracking": {"reaction": "flag"}},
        faults=[
            {
                "actuator": {
                    "at_s": 0.2,
                    "platform": "platform2",
                    "leg": 3,
                    "mode": "weakened",
                    "factor": 0.5,
                }
            }
        ],
    )
    series, out = simulate(scn, steps=400)
    assert out.state == "FINISHED", out.message
    (rec,) = [r for r in out.events if r.event.monitor == "actuator_tracking"]
    assert rec.step == 200 and rec.event.level is mon.Level.ERROR and rec.event.item == "leg 3"
    assert rec.event.platform == "platform2" and not rec.event.stops
    # The series records the applied force: half the command (no clipping at these levels).
    command = series.leg_motion + series.leg_internal
    assert np.allclose(series.leg_force[200:, 1, 2], 0.5 * command[200:, 1, 2], rtol=1e-12)
    assert np.array_equal(series.leg_force[:200], command[:200])
    assert np.array_equal(series.leg_force[200:, 0], command[200:, 0])
    (summary,) = [s for s in out.monitor_summary if s["monitor"] == "actuator_tracking"]
    assert summary["steps_error"] == 200


@pytest.mark.unit
def test_node_kill_is_rejected_by_the_embedded_simulation(tmp_path: Path) -> None:
    scn = load_scenario("faults_kill")
    build.check_scenario(scn)  # valid for the multi-process run
    with pytest.raises(
        ScenarioError,
        match=r"faults\.0\.kill: node kill \(node 'position_controller' at 1 s\) needs the "
        r"multi-process run",
    ):
        simulate(scn, steps=10)
    rc = sim.main(["--scenario", "faults_kill", "--out", str(tmp_path / "out"), "--no-report"])
    assert rc == 2
    assert not (tmp_path / "out").exists()  # nothing was started


@pytest.mark.unit
def test_payload_change_keeps_inertia_unless_given() -> None:
    obj = ObjectModel(mass=200.0, inertia_B=np.diag([38.0, 17.0, 54.0]))
    assert np.array_equal(
        fl.PayloadChange(at_s=1.0, mass_kg=240.0).new_object(obj).inertia_B, obj.inertia_B
    )
    inertia = ((40.0, 0.0, 0.0), (0.0, 20.0, 0.0), (0.0, 0.0, 58.0))
    new = fl.PayloadChange(at_s=1.0, mass_kg=240.0, inertia_O_kg_m2=inertia).new_object(obj)
    assert new.mass == 240.0 and new.inertia_B[2, 2] == 58.0
