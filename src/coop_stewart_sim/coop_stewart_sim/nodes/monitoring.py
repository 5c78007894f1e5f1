"""What a lockstep node does with its share of the runtime monitors and of the faults.

No math: :func:`~coop_stewart_sim.runtime.monitors.evaluate` judges a step,
:class:`~coop_stewart_sim.runtime.faults.FaultSchedule` says which faults start at it, and
:class:`~coop_stewart_sim.runtime.faults.MeasuredWrenches` turns the true contact wrenches into
what a controller receives. Here:

* :class:`DiagnosticsOutput` publishes a node's monitor events on ``/diagnostics`` (one status
  per platform) every :data:`~coop_stewart_sim.runtime.monitors.DIAGNOSTICS_PERIOD_STEPS`
  steps, at the last step and at a stop
  (:func:`~coop_stewart_sim.runtime.monitors.diagnostics_due`; the embedded bag holds the same
  messages);
* :func:`stop_message` words a stopping event as the embedded simulation does
  (``coop_tools.sim``), so that the launcher's summary and the embedded outcome read alike.
"""

from __future__ import annotations

from typing import Any

from coop_stewart_sim.nodes import convert as cv
from coop_stewart_sim.runtime import monitors as mon

__all__ = ["DiagnosticsOutput", "stop_message"]


def stop_message(k: int, dt: float, event: mon.MonitorEvent) -> str:
    """``step k (t = ... s): monitor <name>: <message> (reaction stop)``
    (:func:`~coop_stewart_sim.runtime.monitors.stop_outcome`, as coop_tools.sim)."""
    return mon.stop_outcome(k, dt, event)[1]


class DiagnosticsOutput:
    """Publishes one node's :class:`~coop_stewart_sim.runtime.monitors.MonitorReport` s."""

    def __init__(self, publisher: Any, node: str, dt: float, steps: int) -> None:
        self.publisher, self.node, self.dt, self.steps = publisher, node, dt, steps

    def update(self, k: int, report: mon.MonitorReport) -> None:
        due = mon.diagnostics_due(k, self.steps, report)
        if due and report.events:
            self.publisher.publish(cv.monitor_diagnostics(k, self.dt, self.node, report.events))
