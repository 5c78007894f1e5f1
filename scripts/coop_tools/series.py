"""Time series of one run, the in-memory twin of a bag.

The embedded simulation fills a :class:`RunSeries` step by step and writes it as a bag; the
analysis reads any bag (embedded or multi-process, mcap or sqlite3) back into a
:class:`RunSeries`; metrics and figures are pure functions of it. Arrays are indexed by step k
(time ``t[k] = k * dt_s``), platform i (scenario order) and leg j. Frames: world unless named.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["DECIMATED", "PLOT_ROWS_MAX", "Decimator", "RunInfo", "RunSeries", "run_steps"]

#: ``RunInfo.extra`` key of a decimated series: ``{"every": d, "steps": K}`` (rows are the
#: steps 0, d, 2d, ... and the run's last step K - 1).
DECIMATED = "decimated"
#: A decimated series keeps about this many rows at most (figures of a long run).
PLOT_ROWS_MAX = 10000

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class RunInfo:
    """What a bag says about its run (topic ``/run_info``, std_msgs/String with JSON)."""

    scenario: str  # scenario name
    law: str  # "paper" | "distributed"
    dt_s: float
    duration_s: float
    steps: int  # number of control steps the run was asked for
    platforms: tuple[str, ...]
    grasp_O_m: tuple[tuple[float, float, float], ...]  # r_i in the object frame
    leg_min_m: tuple[float, ...]  # per platform
    leg_max_m: tuple[float, ...]
    force_continuous_N: tuple[float, ...]
    force_peak_N: tuple[float, ...]
    theta_true: tuple[float, ...]  # [m, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]
    mode: str  # "embedded" | "ros"
    scenario_yaml: str = ""  # the scenario as run (re-loadable)
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass
class RunSeries:
    """K steps of a run with N platforms. Step k pairs state k with the inputs applied at it."""

    info: RunInfo
    t: F64  # (K,) s
    p_W: F64  # (K,3) object CoM position, m
    q_WO: F64  # (K,4) object orientation quaternion [x, y, z, w], body to world
    v_W: F64  # (K,3) CoM velocity, m/s
    w_W: F64  # (K,3) angular velocity, rad/s
    acc_W: F64  # (K,6) [p_ddot; w_dot] at state k (m/s^2, rad/s^2)
    p_d_W: F64  # (K,3) desired position, m
    q_d_WO: F64  # (K,4) desired orientation [x, y, z, w]
    F_e: F64  # (K,N,6) contact wrench by platform i on the object [f (N); tau about grasp (N m)]
    F_int: F64  # (K,N,6) internal part P F_e at grasp i
    wrench_cmd: F64  # (K,6) object wrench the position controller asks for, about the CoM
    theta_hat: F64  # (K,7) estimate used at step k
    leg_length: F64  # (K,N,6) m
    leg_velocity: F64  # (K,N,6) m/s
    leg_force: F64  # (K,N,6) applied (after limits), N
    leg_motion: F64  # (K,N,6) position controller part, N
    leg_internal: F64  # (K,N,6) internal-force controller part, N
    saturated: NDArray[np.bool_]  # (K,N,6) limit clipped the force
    cond_H: F64  # (K,N) scaled condition number of H_i
    contrib_inertia: F64  # (K,N,6,6) apparent inertia J_i at grasp i (PlatformContribution)
    contrib_bias: F64  # (K,N,6) bias wrench b_i (PlatformContribution)
    v_cmd: F64  # (K,6) commanded object acceleration v (position controller output)
    int_ref: F64  # (K,N,6) internal wrench set-point P F_int_d, world, at grasp i
    int_meas: F64  # (K,N,6) internal wrench the controller used (one step old), world
    int_out: F64  # (K,N,6) internal wrench command P (F_int_d - K_f y), world

    @property
    def n_steps(self) -> int:
        return int(self.t.shape[0])

    @property
    def n_platforms(self) -> int:
        return len(self.info.platforms)

    @classmethod
    def allocate(cls, info: RunInfo, n_steps: int) -> RunSeries:
        """Zero-filled arrays for ``n_steps`` steps (the embedded simulation fills them)."""
        k, n = n_steps, len(info.platforms)

        def z(*shape: int) -> F64:
            return np.zeros(shape, dtype=np.float64)

        return cls(
            info=info,
            t=z(k),
            p_W=z(k, 3),
            q_WO=z(k, 4),
            v_W=z(k, 3),
            w_W=z(k, 3),
            acc_W=z(k, 6),
            p_d_W=z(k, 3),
            q_d_WO=z(k, 4),
            F_e=z(k, n, 6),
            F_int=z(k, n, 6),
            wrench_cmd=z(k, 6),
            theta_hat=z(k, 7),
            leg_length=z(k, n, 6),
            leg_velocity=z(k, n, 6),
            leg_force=z(k, n, 6),
            leg_motion=z(k, n, 6),
            leg_internal=z(k, n, 6),
            saturated=np.zeros((k, n, 6), dtype=np.bool_),
            cond_H=z(k, n),
            contrib_inertia=z(k, n, 6, 6),
            contrib_bias=z(k, n, 6),
            v_cmd=z(k, 6),
            int_ref=z(k, n, 6),
            int_meas=z(k, n, 6),
            int_out=z(k, n, 6),
        )

    def truncated(self, n_steps: int) -> RunSeries:
        """The first ``n_steps`` steps (a run that stopped early)."""
        out = {}
        for name, value in vars(self).items():
            out[name] = value if name == "info" else value[:n_steps]
        return RunSeries(**out)


def run_steps(series: RunSeries) -> int:
    """Steps of the run ``series`` shows: ``n_steps``, or the run's own for a decimated one."""
    dec = series.info.extra.get(DECIMATED)
    return int(dec["steps"]) if isinstance(dec, dict) else series.n_steps


class Decimator:
    """Every ``every``-th step of a streamed run and its last step, for figures.

    ``every = ceil(info.steps / max_rows)`` (default :data:`PLOT_ROWS_MAX`), so a run of up to
    ``max_rows`` steps is kept whole and a longer one in about ``max_rows`` rows (allocated
    once). :meth:`update` takes the blocks in order, :meth:`series` gives the kept rows
    (``info.extra[DECIMATED]`` says how they were taken).
    """

    def __init__(self, info: RunInfo, *, max_rows: int | None = None) -> None:
        self.info = info
        rows = PLOT_ROWS_MAX if max_rows is None else max_rows  # read here: tests lower it
        self.every = max(1, math.ceil(info.steps / max(1, rows)))
        self.steps = 0
        self._buf = RunSeries.allocate(info, -(-info.steps // self.every) + 1)
        self._n = 0  # rows of _buf filled with kept steps
        self._last: RunSeries | None = None  # the last step so far, when it is not kept

    def update(self, block: RunSeries, k0: int) -> None:
        """Take steps ``k0 .. k0 + block.n_steps - 1``.

        Raises:
            ValueError: ``k0`` is not the next step, or the run is longer than ``info.steps``.
        """
        if k0 != self.steps:
            raise ValueError(f"block starts at step {k0}, expected step {self.steps}")
        m = block.n_steps
        if m == 0:
            return
        rows = np.arange((-k0) % self.every, m, self.every)
        if self._n + rows.size > self._buf.n_steps - 1:
            raise ValueError(f"the run is longer than the {self.info.steps} steps it asked for")
        self.steps += m
        for name, value in vars(block).items():
            if name != "info":
                getattr(self._buf, name)[self._n : self._n + rows.size] = value[rows]
        self._n += rows.size
        last_kept = rows.size and rows[-1] == m - 1
        self._last = None if last_kept else _rows(block, np.array([m - 1]))

    def series(self, info: RunInfo | None = None) -> RunSeries:
        """The kept rows, with ``info`` (default: the constructor's); a ``theta_true_series``
        in it is decimated alike. The run itself when ``every`` is 1."""
        info = self.info if info is None else info
        n = self._n
        if self._last is not None:
            for name, value in vars(self._last).items():
                if name != "info":
                    getattr(self._buf, name)[n : n + 1] = value
            n += 1
        fields = {name: v[:n] for name, v in vars(self._buf).items() if name != "info"}
        if self.every == 1:
            return RunSeries(info=info, **fields)
        K = self.steps
        steps = np.unique(np.append(np.arange(0, K, self.every), K - 1))
        extra = {**info.extra, DECIMATED: {"every": self.every, "steps": K}}
        raw = extra.get("theta_true_series")
        if raw is not None and len(raw) >= K:
            extra["theta_true_series"] = [raw[k] for k in steps.tolist()]
        return RunSeries(info=replace(info, extra=extra), **fields)


def _rows(series: RunSeries, rows: NDArray[np.int64]) -> RunSeries:
    """Copies of the rows ``rows`` of ``series``."""
    return RunSeries(**{n: v if n == "info" else v[rows].copy() for n, v in vars(series).items()})
