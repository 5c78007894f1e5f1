"""The controller nodes' quiet steps in one compiled call (no rclpy), as
``coop_stewart_sim.runtime.quiet`` does for the plants: the same kernels as the checked
public steps, in the same order, on the same numbers; when a call says the step is not quiet,
nothing was changed and the node runs the checked step.

* :class:`PositionQuietStep`: :meth:`PositionController.step` with the compiled gradient law
  (``adapt_gradient``, the path sample, ``position_step``) and the controller's share of the
  monitors (``position_worst``);
* :class:`InternalQuietStep`: :meth:`InternalForceController.step` (``internal_step``) and its
  share of the monitors (``internal_worst``);
* :class:`CoordinatorQuietStep`: :meth:`Coordinator.step` (``coordinate``) and its share of the
  monitors (``coordinator_worst``).
"""

from __future__ import annotations

import numpy as np
from coop_stewart_sim.model import _kernels as pk
from coop_stewart_sim.model.integrator import ObjectState
from coop_stewart_sim.runtime import _grading, _levels
from coop_stewart_sim.runtime.quiet import at_rest
from numpy.typing import ArrayLike

from coop_stewart_sim import kernel_cache

from . import _kernels as ck
from .adaptation import gradient_result
from .controllers import Coordinator, InternalForceController, PositionController
from .internal_force import InternalForceState

__all__ = ["CoordinatorQuietStep", "InternalQuietStep", "PositionQuietStep"]

kernel_cache.drop_stale(
    __file__, [pk.__file__, ck.__file__, _grading.__file__, _levels.__file__, __file__]
)
kernel = ck.kernel
_finite = _levels._finite  # every entry finite (the monitors' test)


@kernel
def position_quiet(
    ctl: tuple,  # type: ignore[type-arg]
    mc: np.ndarray,
    t: float,
    dt: float,
    x: np.ndarray,
    has_prev: bool,
    x_prev: np.ndarray,
    xdd_prev: np.ndarray,
    F_recv: np.ndarray,
    theta: np.ndarray,
    theta_new: np.ndarray,
    E: np.ndarray,
    code: np.ndarray,
    ds: np.ndarray,
    F: np.ndarray,
    v_cmd: np.ndarray,
    wrench: np.ndarray,
) -> int:
    """The position controller's step k (``PositionController.step`` with the gradient law
    alone, ``fast_gradient``): the update from step k-1 when ``has_prev`` (its code into
    ``code[0]``, the new estimate into ``theta_new``), the path sample ``ds`` at ``t``, the
    motion leg forces ``F``, ``v_cmd`` and ``wrench``; then ``position_worst`` with the wrenches
    received ``F_recv`` (empty: none). Returns the worst level (0, 1, 2), or -1 when the step
    needs the checked one (a non-finite input, the exact inertia projection, a singular force
    map)."""
    (pp, gr, g, lam, law, ls, path, adapt, gains, dz, mmin, mmax, eps) = ctl
    off, amp, om, ph, ao, ao2 = path
    if not (_finite(x) and _finite(theta) and _finite(F_recv)):
        return -1
    c = 0
    if has_prev:
        if not (adapt and _finite(x_prev) and _finite(xdd_prev)):
            return -1
        c = ck.adapt_gradient(
            gr, x_prev, xdd_prev, F_recv, g, theta, gains, dt, dz, mmin, mmax, eps, theta_new, E
        )
        if c == 2:
            return -1
    code[0] = c
    th = theta_new if c == 1 else theta
    pk.path_sample(off, amp, om, ph, ao, ao2, t, ds)
    if not ck.position_step(pp, gr, x, ds, th, g, lam, law, ls, F, v_cmd, wrench):
        return -1
    return _levels.position_worst(mc, x, th, F, F_recv, ds[0:3], ds[9:18].reshape(3, 3))


class PositionQuietStep:
    """The quiet step of ``controller`` with its node's monitor gate ``gate``
    (``MonitorGate``: its ``mc``).

    ``__call__(t, state, previous, F_recv, dt)`` computes it (``previous`` and the wrenches
    received ``F_recv`` as the node hands them to :meth:`PositionController.step` and its gate)
    and changes nothing; :meth:`commit` then makes it the controller's step (the estimate's
    update). After the call, :attr:`F`, :attr:`v_cmd`, :attr:`wrench`, :attr:`theta` (the
    estimate the step used) and :attr:`ds` (the path sample: ``[p, v, a, R row-major, w,
    w_dot]``) hold its results until the next call. Call :meth:`refresh` after the
    controller's platforms change (a grasp-offset fault).
    """

    def __init__(self, controller: PositionController, gate: object) -> None:
        self.controller = controller
        self.mc = gate.mc  # type: ignore[attr-defined]
        n6 = 6 * controller._models.n
        self.F, self.v_cmd, self.wrench = np.empty(n6), np.empty(6), np.empty(6)
        self.ds, self.E = np.empty(pk.DS_SIZE), np.empty(6)
        self.code = np.zeros(1, dtype=np.int64)
        self.theta = self.theta_new = np.empty(7)
        self._none = np.zeros(0)
        self.refresh()
        # load the compiled step now (from the cache), not at the first step of a run: a dry
        # call at rest into scratch arrays (nothing is committed; each call sets what it uses)
        x, z6 = at_rest(), np.zeros(6)
        theta = np.array(controller.adapt.theta_hat, dtype=np.float64)
        position_quiet(
            self.ctl, self.mc, 0.0, 1e-3, x, True, x, z6, np.zeros(n6), theta, np.empty(7),
            np.empty(6), np.zeros(1, dtype=np.int64), np.empty(pk.DS_SIZE), np.empty(n6),
            np.empty(6), np.empty(6),
        )  # fmt: skip
        gate.position(  # type: ignore[attr-defined]  # and the gate's, for the checked step
            ObjectState.from_vector(x), theta, np.zeros(n6), np.zeros(3), np.eye(3),
            np.zeros(n6),
        )  # fmt: skip

    def refresh(self) -> None:
        """Take the controller's kernel arguments again (the gradient law's update on: each
        call looks at :attr:`PositionController.fast_gradient` itself)."""
        self.ctl = tuple(self.controller.kernel_args()._replace(adapt=True))

    def __call__(
        self,
        t: float,
        state: ObjectState,
        previous: tuple[ObjectState, ArrayLike, ArrayLike] | None,
        F_recv: np.ndarray | None,
        dt: float,
    ) -> int:
        """The worst level of the step (-1: it needs the checked step)."""
        c = self.controller
        if previous is not None and not c.fast_gradient:
            return -1
        self.theta = np.array(c.adapt.theta_hat, dtype=np.float64)
        self.theta_new = np.empty(7)
        recv = self._none if F_recv is None else pk.arg(F_recv).reshape(-1)
        has_prev = previous is not None
        x_prev, xdd_prev = (
            (pk.arg(previous[0].x), pk.arg(previous[1]))
            if previous is not None
            else (self._none, self._none)
        )
        worst: int = position_quiet(
            self.ctl, self.mc, float(t), float(dt), pk.arg(state.x),
            has_prev, x_prev, xdd_prev, recv, self.theta, self.theta_new, self.E, self.code,
            self.ds, self.F, self.v_cmd, self.wrench,
        )  # fmt: skip
        if worst >= 0 and self.code[0] == 1:
            self.theta = self.theta_new
        return worst

    def commit(self) -> None:
        """The step's update of the estimate, as :meth:`PositionController.adapt_from`."""
        c = self.controller
        c.adapt = gradient_result(c.adapt, c.cfg, int(self.code[0]), self.theta_new)


@kernel
def internal_quiet(
    ctl: tuple,  # type: ignore[type-arg]
    mc: np.ndarray,
    x: np.ndarray,
    y_O: np.ndarray,
    F_e: np.ndarray,
    measured: bool,
    dt: float,
    P: np.ndarray,
    y_next: np.ndarray,
    e_W: np.ndarray,
    ref: np.ndarray,
    meas: np.ndarray,
    out: np.ndarray,
    F: np.ndarray,
) -> int:
    """The internal-force controller's step (``InternalForceController.step``: ``F_e`` the
    wrenches received, zeros when none, ``measured`` False then), then ``internal_worst``.
    Returns the worst level (0, 1, 2), or -1 when the step needs the checked one (a
    non-finite input, a singular force map)."""
    pp, gr, ls, sp, kf = ctl
    if not (_finite(x) and _finite(F_e)):
        return -1
    if not ck.internal_step(pp, gr, x, ls, sp, kf, y_O, F_e, measured, dt, P, y_next, e_W, ref,
                            meas, out, F):  # fmt: skip
        return -1
    return _levels.internal_worst(mc, pp.shape[0], F, meas, ref, measured)


class InternalQuietStep:
    """The quiet step of ``controller`` with its node's monitor gate ``gate``: as
    :class:`PositionQuietStep`. After a call, :attr:`F` (the internal part of the leg forces),
    :attr:`reference_W`, :attr:`measured_W` and :attr:`output_W` hold its results until the
    next call; :meth:`commit` makes it the controller's step (the integral's update)."""

    def __init__(self, controller: InternalForceController, gate: object) -> None:
        self.controller = controller
        self.mc = gate.mc  # type: ignore[attr-defined]
        n6 = 6 * controller._models.n
        self.P = np.empty((n6, n6))
        self.F, self.reference_W, self.measured_W, self.output_W = (np.empty(n6) for _ in range(4))
        self.y_next, self.e_W = np.empty(n6), np.empty(n6)
        self._zeros = np.zeros(n6)
        self._measured = False
        self.refresh()
        # load the compiled step now (as PositionQuietStep does): a dry call at rest
        internal_quiet(
            self.ctl, self.mc, at_rest(), pk.arg(controller.state.y_O), np.zeros(n6), True,
            1e-3, np.empty((n6, n6)), np.empty(n6), np.empty(n6), np.empty(n6), np.empty(n6),
            np.empty(n6), np.empty(n6),
        )  # fmt: skip
        gate.internal(np.zeros(n6), np.zeros(n6), np.zeros(n6), True)  # type: ignore[attr-defined]

    def refresh(self) -> None:
        """Take the controller's kernel arguments again (after its platforms changed)."""
        self.ctl = tuple(self.controller.kernel_args())

    def __call__(self, state: ObjectState, F_recv: ArrayLike | None, dt: float) -> int:
        """The worst level of the step (-1: it needs the checked step)."""
        c = self.controller
        self._measured = F_recv is not None
        F_e = self._zeros if F_recv is None else pk.arg(F_recv).reshape(-1)
        if F_e.shape != self._zeros.shape:
            return -1
        self.y_next, self.e_W = np.empty(F_e.shape[0]), np.empty(F_e.shape[0])
        worst: int = internal_quiet(
            self.ctl, self.mc, pk.arg(state.x), pk.arg(c.state.y_O), F_e, self._measured,
            float(dt), self.P, self.y_next, self.e_W, self.reference_W, self.measured_W,
            self.output_W, self.F,
        )  # fmt: skip
        return worst

    def commit(self) -> None:
        """The step's update of the integral, as :meth:`InternalForceController.step`."""
        if self._measured:
            self.y_next.flags.writeable = False
            self.e_W.flags.writeable = False
            self.controller.state = InternalForceState(y_O=self.y_next, e_f_W=self.e_W)


@kernel
def coordinator_quiet(
    F_motion: np.ndarray, F_internal: np.ndarray, limits: np.ndarray, mc: np.ndarray,
    ml: np.ndarray, scratch: np.ndarray, F: np.ndarray, sat: np.ndarray,
) -> int:  # fmt: skip
    """The coordinator's step (``Coordinator.step``: ``coordinate`` of the two parts into the
    command ``F`` and its saturation flags ``sat``), then ``coordinator_worst``. Returns the
    worst level (0, 1, 2), or -1 for a non-finite part (the checked step names it)."""
    if not (_finite(F_motion) and _finite(F_internal)):
        return -1
    ck.coordinate(F_motion, F_internal, limits, F, sat)
    return _levels.coordinator_worst(mc, ml, F_motion, F_internal, F, scratch)


class CoordinatorQuietStep:
    """The quiet step of ``coordinator`` with its node's monitor gate ``gate`` (its ``mc`` and
    ``ml``, every platform): after a call, :attr:`F_command` and :attr:`saturated` hold the
    command (new arrays each call: the node's safe hold keeps the command)."""

    def __init__(self, coordinator: Coordinator, gate: object) -> None:
        self.coordinator = coordinator
        self.mc, self.ml = gate.mc, gate.ml  # type: ignore[attr-defined]
        self.n6 = 6 * coordinator.n
        self.scratch = np.empty(6)
        self.F_command, self.saturated = np.empty(self.n6), np.empty(self.n6, dtype=np.bool_)
        # load the compiled step now (as PositionQuietStep does): a dry call on zero parts
        z = np.zeros(self.n6)
        coordinator_quiet(
            z, z, coordinator.kernel_limits, self.mc, self.ml, np.empty(6), np.empty(self.n6),
            np.empty(self.n6, dtype=np.bool_),
        )  # fmt: skip
        gate.coordinator(z, z, z)  # type: ignore[attr-defined]

    def __call__(self, F_motion: ArrayLike, F_internal: ArrayLike) -> int:
        """The worst level of the step (-1: it needs the checked step)."""
        F_m, F_i = pk.arg(F_motion), pk.arg(F_internal)
        if F_m.shape != (self.n6,) or F_i.shape != (self.n6,):
            return -1
        self.F_command = np.empty(self.n6)
        self.saturated = np.empty(self.n6, dtype=np.bool_)
        worst: int = coordinator_quiet(
            F_m, F_i, self.coordinator.kernel_limits, self.mc, self.ml, self.scratch,
            self.F_command, self.saturated,
        )  # fmt: skip
        return worst
