"""Fault injection: what each scenario fault does, and the helpers that apply it (no rclpy).

Part of the runtime layer (faults, monitors, message channels): it uses the physics of
:mod:`coop_stewart_sim.model` and is used by the embedded simulation and the nodes. The fault
types themselves (frozen data, the scenario's ``faults:`` schema) are those of
:mod:`.fault_config`, re-exported here. A fault names its platform as ``platforms:`` does; the
helpers that need its index take the platform names in scenario order.

Time enters as floats: a fault with ``at_s`` acts from the first step ``k`` with
``k dt >= at_s`` (:func:`first_step`). Defined behaviour of each fault, the same in the embedded
simulation and in the multi-process run:

* :class:`PayloadChange`: from ``at_s`` the TRUE object (the plant) has the new mass, and the
  new inertia if one is given (else its inertia is unchanged). The controllers are not told; the
  adaptive law has to find the new mass.
* :class:`GraspOffsetError`: the CONTROLLERS' model of grasp ``platform`` is ``r_i_b + offset_O_m``
  (object frame) from ``at_s`` on; the plant keeps the true grasp. Tracking stays bounded, the
  internal wrench the controllers measure in their (wrong) null space is not what they want.
* :class:`SensorFault`: F/T sensor noise and bias on the contact wrenches the controllers
  RECEIVE (never on the plant): ``F_meas = F_e + blkdiag(R_WG, R_WG) (bias_G + std_G * n)`` with
  ``n ~ N(0, I6)`` a pure function of ``(seed, grasp, step)`` (:func:`sensor_noise`: the
  counter-based Philox generator at a counter given by the step), so every process that applies
  it draws the same numbers, one step or a whole block of steps at a time. Bias and std are in
  the grasp (sensor) frame ``[fx, fy, fz (N), tx, ty, tz (N m)]``.
* :class:`MessageDrop` / :class:`MessageDelay`: the contact-wrench messages from the object to
  the controllers (:class:`WrenchChannel`). Message ``j`` (wrenches measured at step ``j``)
  normally reaches the controllers at step ``j + 1``. A drop loses the messages that would arrive
  at steps ``[k0, k0 + steps)``; a delay makes those arriving in its window arrive ``steps``
  later. At each step the controllers use the newest message that has arrived and REUSE it while
  no newer one has (zero-order hold; the embedded stand-in for a missing or late DDS sample).
* :class:`ActuatorFault`: one leg of one platform. ``stuck``: the applied force stays at the
  force that leg applied on the step before the fault (at the first command if the fault is at
  step 0); ``weakened``: applied = ``factor`` x command. The command the coordinator sends is
  unchanged, so ``applied != commanded``: the ``actuator_tracking`` monitor catches it.
* :class:`NodeKill`: kills a process of the multi-process run (the launcher's business); the
  embedded simulation has no processes and rejects a scenario that asks for one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model import _kernels as kn
from ..model.errors import ModelError
from .fault_config import (
    FAULT_KINDS,
    ActuatorFault,
    Fault,
    GraspOffsetError,
    MessageDelay,
    MessageDrop,
    NodeKill,
    PayloadChange,
    SensorFault,
)

__all__ = [
    "FAULT_KINDS",
    "ActuatorFault",
    "Delivery",
    "Fault",
    "FaultSchedule",
    "GraspOffsetError",
    "MeasuredWrenches",
    "MessageDelay",
    "MessageDrop",
    "NodeKill",
    "PayloadChange",
    "SensorFault",
    "WrenchChannel",
    "first_step",
    "measure_wrenches",
    "message_window",
    "platform_index",
    "sensor_errors",
    "sensor_errors_range",
    "sensor_noise",
    "sensor_window",
]

FloatArray = NDArray[np.float64]
#: Slack (in steps) of :func:`first_step` against round-off in ``at_s / dt``.
_STEP_SLACK = 1e-9


def first_step(at_s: float, dt: float) -> int:
    """First step ``k`` with ``k dt >= at_s`` [s] (0 for ``at_s <= 0``)."""
    if not (math.isfinite(dt) and dt > 0.0):
        raise ModelError(f"dt: value {dt!r} violates limit > 0 (finite)")
    if math.isinf(at_s) and at_s > 0:
        return 2**62
    if not math.isfinite(at_s):
        raise ModelError(f"at_s: value {at_s!r} is not finite")
    return max(0, math.ceil(at_s / dt - _STEP_SLACK))


def sensor_window(s: SensorFault, dt: float) -> tuple[int, int]:
    """Steps ``[k0, k1)`` at which sensor fault ``s`` acts: ``first_step(at_s)`` to
    ``first_step(until_s)``."""
    return first_step(s.at_s, dt), first_step(s.until_s, dt)


def message_window(f: MessageDrop | MessageDelay, dt: float) -> tuple[int, int]:
    """Steps ``[k0, k1)`` at which the messages a drop loses or a delay holds back would have
    arrived: a drop's ``steps`` steps from ``at_s``, a delay's ``[at_s, until_s)``."""
    k0 = first_step(f.at_s, dt)
    if isinstance(f, MessageDrop):
        return k0, k0 + f.steps
    return k0, first_step(f.until_s, dt)


class FaultSchedule:
    """The faults of a run by step: which ones start at step k, and the time-windowed ones."""

    def __init__(self, faults: Sequence[Fault], dt: float) -> None:
        self.faults = tuple(faults)
        self.dt = float(dt)
        self._start: dict[int, list[Fault]] = {}
        for f in self.faults:
            self._start.setdefault(first_step(f.at_s, self.dt), []).append(f)

    def starting(self, step: int) -> list[Fault]:
        """Faults whose first step is ``step``, in scenario order."""
        return list(self._start.get(step, ()))

    # what each role does with the faults that start at step k: written once, for the nodes
    # and the embedded loop (coop_tools.sim); the grasp offsets are the controllers'
    # (coop_stewart_control.build.start_grasp_offsets)
    def start_actuator_faults(self, step: int, platform: str, plant: Any) -> list[ActuatorFault]:
        """Platform ``platform``'s actuator faults that start at ``step``, set on its
        ``plant`` (:class:`~coop_stewart_sim.model.plant.PlatformPlant`): from this step's
        command on, the leg is stuck or weakened."""
        out = [
            f
            for f in self.starting(step)
            if isinstance(f, ActuatorFault) and f.platform == platform
        ]
        for f in out:
            plant.set_actuator_fault(f)
        return out

    def start_payload_changes(self, step: int, world: Any) -> list[PayloadChange]:
        """The payload changes that start at ``step``, made on the true object of ``world``
        (:class:`~coop_stewart_sim.model.plant.ObjectWorld`; nothing reads it before)."""
        out = [f for f in self.starting(step) if isinstance(f, PayloadChange)]
        for f in out:
            world.set_object(f.new_object(world.obj))
        return out

    @property
    def sensors(self) -> tuple[SensorFault, ...]:
        return tuple(f for f in self.faults if isinstance(f, SensorFault))

    @property
    def drops(self) -> tuple[MessageDrop, ...]:
        return tuple(f for f in self.faults if isinstance(f, MessageDrop))

    @property
    def delays(self) -> tuple[MessageDelay, ...]:
        return tuple(f for f in self.faults if isinstance(f, MessageDelay))

    @property
    def kills(self) -> tuple[NodeKill, ...]:
        return tuple(f for f in self.faults if isinstance(f, NodeKill))


#: Philox4x64 draws per step of one sensor: two 64-bit words per Box-Muller normal, 6 normals.
_RAW_PER_STEP = 12
#: Philox4x64 yields 4 words per counter increment.
_RAW_PER_COUNTER = 4


def sensor_noise(seed: int, grasp: int, k0: int, k1: int) -> FloatArray:
    """Standard normal noise ``(k1 - k0, 6)`` of grasp ``grasp``'s sensor at steps
    ``k0 .. k1 - 1``: a pure function of ``(seed, grasp, step)``.

    Step ``k`` reads the 12 words of numpy's counter-based ``Philox`` generator (key
    ``(seed, grasp)``) at counter ``3 k`` and turns each pair into one normal (Box-Muller), so a
    block of steps is one vectorised draw and equals the steps drawn one by one.
    """
    if not 0 <= k0 <= k1:
        raise ModelError(f"sensor_noise: steps [{k0}, {k1}) must satisfy 0 <= k0 <= k1")
    bits = np.random.Philox(key=np.array([seed, grasp], dtype=np.uint64))
    state = bits.state
    state["state"]["counter"] = np.array(
        [k0 * (_RAW_PER_STEP // _RAW_PER_COUNTER), 0, 0, 0], dtype=np.uint64
    )
    state["buffer_pos"] = _RAW_PER_COUNTER  # empty buffer: the next word is at the counter
    bits.state = state
    raw = bits.random_raw(_RAW_PER_STEP * (k1 - k0)).reshape(k1 - k0, 6, 2)
    u = ((raw >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0**-53  # uniform in (0, 1)
    noise: FloatArray = np.sqrt(-2.0 * np.log(u[..., 0])) * np.cos(2.0 * np.pi * u[..., 1])
    return noise


def sensor_errors_range(
    sensors: Sequence[SensorFault], platforms: Sequence[str], k0: int, k1: int, dt: float
) -> FloatArray | None:
    """What the active sensor faults add at steps ``k0 .. k1 - 1``, per step and grasp in its
    sensor frame ``(k1 - k0, N, 6)`` for the N ``platforms`` (names, scenario order):
    ``bias + std * n`` summed over the faults, ``n`` from :func:`sensor_noise` (grasp ``i`` the
    platform's index); None when no fault is active in the range."""
    n = len(platforms)
    err: FloatArray | None = None
    for s in sensors:
        a, b = sensor_window(s, dt)
        a, b = max(k0, a), min(k1, b)
        if a >= b:
            continue
        if err is None:
            err = np.zeros((k1 - k0, n, 6))
        grasps = range(n) if s.platform is None else (_index(platforms, s.platform, s.kind),)
        std = np.asarray(s.noise_std, dtype=np.float64)
        for i in grasps:
            e = err[a - k0 : b - k0, i]
            e += np.asarray(s.bias, dtype=np.float64)
            if np.any(std > 0.0):
                e += std * sensor_noise(s.seed, i, a, b)
    return err


def sensor_errors(
    sensors: Sequence[SensorFault], platforms: Sequence[str], step: int, dt: float
) -> FloatArray | None:
    """What the active sensor faults add at ``step``, per grasp in its sensor frame (N, 6)
    (:func:`sensor_errors_range` of that one step); None when no fault is active."""
    err = sensor_errors_range(sensors, platforms, step, step + 1, dt)
    return None if err is None else err[0]


def _index(platforms: Sequence[str], name: str, kind: str) -> int:
    try:
        return list(platforms).index(name)
    except ValueError:
        raise ModelError(f"{kind}.platform: {name!r} is not one of {list(platforms)}") from None


def platform_index(
    f: GraspOffsetError | SensorFault | ActuatorFault, platforms: Sequence[str]
) -> int:
    """Index of the platform ``f`` names among ``platforms`` (names, scenario order).

    Raises:
        ModelError: ``f`` names no platform, or one not among ``platforms``.
    """
    if f.platform is None:
        raise ModelError(f"{f.kind}.platform: None names no single platform")
    return _index(platforms, f.platform, f.kind)


def measure_wrenches(
    F_e: ArrayLike,
    R_WG: Sequence[ArrayLike],
    sensors: Sequence[SensorFault],
    step: int,
    dt: float,
    platforms: Sequence[str],
) -> FloatArray:
    """What the F/T sensors report at ``step``: ``F_e`` (6N,) plus the active sensor faults.

    ``R_WG[i]`` is grasp i's frame in world at that step (``R_WO R_OG``), ``platforms[i]`` its
    platform's name. The active faults add ``blkdiag(R, R) e_i`` at grasp i, ``e`` from
    :func:`sensor_errors`. Returns a new array; ``F_e`` is not changed.
    """
    out = np.array(F_e, dtype=np.float64)
    n = len(R_WG)
    if out.shape != (6 * n,):
        raise ModelError(f"F_e: shape {out.shape} does not match required shape ({6 * n},)")
    if len(platforms) != n:
        raise ModelError(f"platforms: {len(platforms)} names for {n} grasps")
    err = sensor_errors(sensors, platforms, step, dt)
    if err is not None:
        R = np.array(R_WG, dtype=np.float64).reshape(n, 3, 3)
        kn.add_grasp_wrenches(out.copy(), R, err, out)
    return out


@dataclass(frozen=True, eq=False)
class Delivery:
    """What the controllers hold at a step: the newest contact wrenches that arrived (None
    before the first), the step they were measured at (-1 if none) and whether they arrived at
    this very step (``fresh``) or are being reused."""

    wrenches: FloatArray | None
    measured_step: int
    fresh: bool


class WrenchChannel:
    """Delivery of the step-tagged contact wrenches to the controllers, with drops and delays.

    ``send(j, F)`` after step j; ``receive(k)`` at step k returns the newest message that has
    arrived by then (see the module docstring for the timing).
    """

    def __init__(
        self, drops: Sequence[MessageDrop] = (), delays: Sequence[MessageDelay] = (), *, dt: float
    ) -> None:
        self.dt = float(dt)
        self._drops = [message_window(d, self.dt) for d in drops]
        self._delays = [(*message_window(d, self.dt), d.steps) for d in delays]
        self._pending: list[tuple[int, int, FloatArray]] = []  # (arrival step, measured, F)
        self._last: FloatArray | None = None
        self._last_step = -1
        self.dropped = 0

    def send(self, step: int, wrenches: ArrayLike) -> None:
        arrival = step + 1
        if any(a <= arrival < b for a, b in self._drops):
            self.dropped += 1
            return
        delay = max((d for a, b, d in self._delays if a <= arrival < b), default=0)
        self._pending.append((arrival + delay, step, np.array(wrenches, dtype=np.float64)))

    def receive(self, step: int) -> Delivery:
        arrived = [m for m in self._pending if m[0] <= step]
        self._pending = [m for m in self._pending if m[0] > step]
        fresh = False
        for _, measured, F in arrived:
            if measured > self._last_step:  # an older message arriving late is discarded
                self._last, self._last_step, fresh = F, measured, True
        return Delivery(wrenches=self._last, measured_step=self._last_step, fresh=fresh)


class MeasuredWrenches:
    """What a controller node makes of the true contact wrenches it receives: the F/T sensor
    faults and the dropped or delayed messages of the scenario, exactly as the embedded loop.

    ``/object/contact_wrenches`` carries the true wrenches of step k-1 (they are what the bag
    records, as the embedded bag's ``F_e``); at step k, :meth:`receive` passes them through
    :func:`measure_wrenches` (noise and bias, grasp frames of state k-1) and a
    :class:`WrenchChannel` (drops, delays), and returns what the controller holds (None before
    the first delivery). Both controllers hold the same wrenches: the noise is a stateless
    function of (seed, grasp, step). ``platforms`` and ``R_OG``: each grasp's platform name and
    grasp frame in the object, scenario order.
    """

    def __init__(
        self, schedule: FaultSchedule, R_OG: Sequence[Any], dt: float, *, platforms: Sequence[str]
    ) -> None:
        self.channel = WrenchChannel(schedule.drops, schedule.delays, dt=dt)
        self.sensors = schedule.sensors
        self.platforms = list(platforms)
        self.R_OG = list(R_OG)
        self.dt = dt
        self._unrotated = [np.eye(3)] * len(self.R_OG)
        if self.sensors:  # load the compiled kernel now (from the cache), not at a step
            n = len(self.R_OG)
            kn.add_grasp_wrenches(np.zeros(6 * n), np.tile(np.eye(3), (n, 1, 1)),
                                  np.zeros((n, 6)), np.empty(6 * n))  # fmt: skip

    def receive(self, k: int, F_true_prev: Any, state_prev: Any) -> Any:
        if k == 0:
            return None
        # the grasp frames turn the sensor errors into world; without sensor faults no
        # reading needs them (the identity stands in: 2 matrix products a step less)
        R_WG = [state_prev.R_WO @ R for R in self.R_OG] if self.sensors else self._unrotated
        measured = measure_wrenches(F_true_prev, R_WG, self.sensors, k - 1, self.dt, self.platforms)
        self.channel.send(k - 1, measured)
        return self.channel.receive(k).wrenches
