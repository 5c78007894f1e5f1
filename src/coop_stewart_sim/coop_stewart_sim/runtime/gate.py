"""The step gate: the inputs of one lockstep node, collected per step (pure logic, no rclpy).

A lockstep node (:mod:`coop_stewart_sim.nodes.lockstep`) puts every step-tagged message it
receives into its :class:`StepGate` and runs step k once :meth:`StepGate.pop` returns its inputs
(DESIGN.md "Lockstep on sim time").
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["LockstepError", "StepGate"]


class LockstepError(RuntimeError):
    """The lockstep protocol was broken: a step out of order, or an input past its deadline."""


class StepGate:
    """The inputs of one node, collected per step.

    ``lags[topic] = 0`` means step k needs that topic's message of step k, ``1`` its message of
    step k-1 (none at step 0). Every topic must deliver steps 0, 1, 2, ... in order.
    """

    def __init__(self, owner: str, lags: Mapping[str, int]) -> None:
        self.owner = owner
        self.lags = dict(lags)
        self.k = 0  # next step to complete
        self._buffers: dict[str, dict[int, Any]] = {t: {} for t in self.lags}
        self._next: dict[str, int] = dict.fromkeys(self.lags, 0)
        #: (topic, lag, its buffer): what :meth:`pop` looks at, once per message received
        self._looks = [(t, lag, self._buffers[t]) for t, lag in self.lags.items()]

    def put(self, topic: str, step: int, value: Any) -> None:
        expected = self._next[topic]
        if step != expected:
            raise LockstepError(
                f"{topic} delivered step {step}, expected step {expected} (lost or out of order)"
            )
        self._buffers[topic][step] = value
        self._next[topic] = expected + 1

    def first(self, topic: str) -> bool:
        """No message of ``topic`` came yet."""
        return self._next[topic] == 0

    def pop(self) -> dict[str, Any] | None:
        """The inputs of step :attr:`k` if all are in (then :attr:`k` advances), else None."""
        k = self.k
        for _, lag, buf in self._looks:
            if k >= lag and k - lag not in buf:
                return None
        self.k = k + 1
        return {t: buf.pop(k - lag) for t, lag, buf in self._looks if k >= lag}

    def missing(self) -> list[str]:
        return [
            f"{t} step {self.k - lag}"
            for t, lag in self.lags.items()
            if self.k - lag >= 0 and (self.k - lag) not in self._buffers[t]
        ]
