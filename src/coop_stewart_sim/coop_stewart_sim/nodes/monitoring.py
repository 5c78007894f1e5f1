"""What a lockstep node does with its share of the runtime monitors and of the faults.

No math: :func:`~coop_stewart_sim.model.monitors.evaluate` judges a step,
:class:`~coop_stewart_sim.model.faults.FaultSchedule` says which faults start at it. Here:

* :class:`DiagnosticsOutput` publishes a node's monitor events on ``/diagnostics`` (one status
  per platform) every :data:`~.convert.DIAGNOSTICS_PERIOD_STEPS` steps, at the last step, at a
  stop and whenever a status' level changed since the last message;
* :class:`MeasuredWrenches` turns the true contact wrenches into what a controller receives
  (F/T noise and bias, dropped and delayed messages);
* :func:`stop_message` words a stopping event as the embedded simulation does
  (``coop_tools.sim``), so that the launcher's summary and the embedded outcome read alike.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from coop_stewart_sim.model import faults as fl
from coop_stewart_sim.model import monitors as mon
from coop_stewart_sim.nodes import convert as cv

__all__ = ["DiagnosticsOutput", "MeasuredWrenches", "stop_message"]


def stop_message(k: int, dt: float, event: mon.MonitorEvent) -> str:
    """``step k (t = ... s): monitor <name>: <message> (reaction stop)``, as coop_tools.sim."""
    t = k * dt
    return f"step {k} (t = {t:.3f} s): monitor {event.monitor}: {event.message} (reaction stop)"


class DiagnosticsOutput:
    """Publishes one node's :class:`~coop_stewart_sim.model.monitors.MonitorReport` s."""

    def __init__(self, publisher: Any, node: str, dt: float, steps: int) -> None:
        self.publisher, self.node, self.dt, self.steps = publisher, node, dt, steps
        self._levels: dict[str, int] = {}

    def update(self, k: int, report: mon.MonitorReport) -> None:
        levels: dict[str, int] = {}
        for e in report.events:
            who = e.platform or "object"
            levels[who] = max(levels.get(who, 0), int(e.level))
        due = (
            k % cv.DIAGNOSTICS_PERIOD_STEPS == 0
            or k == self.steps - 1
            or report.stop is not None
            or levels != self._levels
        )
        if due and report.events:
            self.publisher.publish(cv.monitor_diagnostics(k, self.dt, self.node, report.events))
            self._levels = levels


class MeasuredWrenches:
    """What a controller node makes of the true contact wrenches it receives: the F/T sensor
    faults and the dropped or delayed messages of the scenario, exactly as the embedded loop.

    ``/object/contact_wrenches`` carries the true wrenches of step k-1 (they are what the bag
    records, as the embedded bag's ``F_e``); at step k, :meth:`receive` passes them through
    :func:`~coop_stewart_sim.model.faults.measure_wrenches` (noise and bias, grasp frames of
    state k-1) and a :class:`~coop_stewart_sim.model.faults.WrenchChannel` (drops, delays), and
    returns what the controller holds (None before the first delivery). Both controllers hold
    the same wrenches: the noise is a stateless function of (seed, grasp, step).
    """

    def __init__(self, schedule: fl.FaultSchedule, R_OG: Sequence[Any], dt: float) -> None:
        self.channel = fl.WrenchChannel(schedule.drops, schedule.delays, dt=dt)
        self.sensors = schedule.sensors
        self.R_OG = list(R_OG)
        self.dt = dt

    def receive(self, k: int, F_true_prev: Any, state_prev: Any) -> Any:
        if k == 0:
            return None
        R_WG = [state_prev.R_WO @ R for R in self.R_OG]
        measured = fl.measure_wrenches(F_true_prev, R_WG, self.sensors, k - 1, self.dt)
        self.channel.send(k - 1, measured)
        return self.channel.receive(k).wrenches
