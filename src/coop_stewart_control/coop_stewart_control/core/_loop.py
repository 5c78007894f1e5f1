"""The embedded closed loop, many steps per compiled call (private; driven by ``coop sim``).

:func:`run_steps` runs steps ``k0 .. k1-1`` of the lockstep order of DESIGN.md in one call,
with exactly the kernels beneath the public functions the nodes call: the position
controller's :func:`._kernels.adapt_gradient` and :func:`._kernels.position_step` (with
``model._kernels.path_sample``), the internal-force controller's :func:`._kernels.
internal_step`, the coordinator's :func:`._kernels.coordinate`, the plant's ``plant_step``,
the F/T sensors' ``add_grasp_wrenches`` and :func:`record_step`. It handles only the
uneventful steps: it stops BEFORE a step that needs the Python loop and returns that step's
index, having changed nothing for it. A step needs Python when

* a monitor's level would change (``coop_stewart_sim.runtime._levels.monitor_levels``, the
  kernel the nodes' monitor gates are made of, against the levels held): the Python
  monitors then build the event with its message, decide a stop and log the transition;
* a value is non-finite, a force map singular, a leg degenerate or the inertia not positive
  definite (the Python step raises or reports the error with its wording);
* the estimate needs the exact inertia projection (``adapt_gradient`` returned 2).

The steps at WARN / ERROR of a monitor whose level does not change are counted in ``counts``.
Monitor keys (``levels``, ``counts``): 0 ``non_finite``; ``1 + 8 i + m`` for platform i and
m = stroke, base_cone, top_cone, cond_H, actuator_force, actuator_tracking, internal_wrench,
internal_error; ``1 + 8 N`` tracking.
"""

from __future__ import annotations

import numpy as np
from coop_stewart_sim.model import _kernels as pk
from coop_stewart_sim.runtime import _grading, _levels
from coop_stewart_sim.runtime._levels import monitor_levels

from coop_stewart_sim import kernel_cache

from . import _kernels as ck

__all__: list[str] = []

kernel_cache.drop_stale(
    __file__, [pk.__file__, ck.__file__, _grading.__file__, _levels.__file__, __file__]
)
kernel = ck.kernel

# ---- return codes in ``status[1]`` ----
DONE = 0
NEEDS_PYTHON = 1
# ---- actuator modes ----
ACT_OK = 0
ACT_WEAKENED = 1
ACT_STUCK = 2


@kernel
def actuate(
    command: np.ndarray, mode: np.ndarray, factor: np.ndarray, stuck: np.ndarray, out: np.ndarray
) -> None:
    """Applied leg forces (N, 6) for the command (6N,): healthy legs apply it, a weakened one
    ``factor`` x it, a stuck one ``stuck`` (its command at its first step if ``stuck`` is NaN,
    which is then stored)."""
    for i in range(mode.shape[0]):
        for k in range(6):
            c = command[6 * i + k]
            if mode[i, k] == ACT_WEAKENED:
                out[i, k] = factor[i, k] * c
            elif mode[i, k] == ACT_STUCK:
                if stuck[i, k] != stuck[i, k]:
                    stuck[i, k] = c
                out[i, k] = stuck[i, k]
            else:
                out[i, k] = c


@kernel
def record_step(
    rec: tuple,  # type: ignore[type-arg]
    k: int,
    t: float,
    x: np.ndarray,
    ds: np.ndarray,
    xdd: np.ndarray,
    F_e: np.ndarray,
    wrench: np.ndarray,
    theta: np.ndarray,
    v_cmd: np.ndarray,
    applied: np.ndarray,
    sat: np.ndarray,
    F_motion: np.ndarray,
    F_internal: np.ndarray,
    ref: np.ndarray,
    meas: np.ndarray,
    out: np.ndarray,
    work: np.ndarray,
    P: np.ndarray,
) -> None:
    """Step k of the run into the series arrays ``rec`` (``coop_tools.sim.RECORDED``)."""
    n = applied.shape[0]
    rec[0][k] = t
    for j in range(3):
        rec[1][k, j] = x[j]
        rec[2][k, j] = x[12 + j]
        rec[3][k, j] = x[15 + j]
        rec[7][k, j] = ds[j]
        for c in range(3):
            rec[4][k, j, c] = x[3 + 3 * j + c]
            rec[5][k, j, c] = ds[9 + 3 * j + c]
    for j in range(6):
        rec[6][k, j] = xdd[j]
        rec[9][k, j] = wrench[j]
        rec[11][k, j] = v_cmd[j]
    for j in range(7):
        rec[10][k, j] = theta[j]
    for i in range(n):
        w = work[i]
        rec[21][k, i] = w[pk.PW_COND]
        for j in range(6):
            c = 6 * i + j
            rec[8][k, i, j] = F_e[c]
            rec[12][k, i, j] = applied[i, j]
            rec[13][k, i, j] = sat[c]
            rec[14][k, i, j] = F_motion[c]
            rec[15][k, i, j] = F_internal[c]
            rec[16][k, i, j] = ref[c]
            rec[17][k, i, j] = meas[c]
            rec[18][k, i, j] = out[c]
            rec[19][k, i, j] = w[pk.PW_LEN + j]
            rec[20][k, i, j] = w[pk.PW_LDOT + j]
            rec[23][k, i, j] = w[pk.PW_BIAS + j]
            acc = 0.0
            for q in range(P.shape[1]):
                acc += P[c, q] * F_e[q]
            rec[24][k, i, j] = acc
            for q in range(6):
                rec[22][k, i, j, q] = w[pk.PW_J + 6 * j + q]


@kernel
def _finite(a: np.ndarray) -> bool:
    s = 0.0
    for v in a.ravel():
        s += v * 0.0
    return s == 0.0


@kernel
def run_steps(
    k0: int,
    k1: int,
    dt: float,
    ctl: tuple,  # type: ignore[type-arg]
    plant: tuple,  # type: ignore[type-arg]
    io: tuple,  # type: ignore[type-arg]
    mon: tuple,  # type: ignore[type-arg]
    st: tuple,  # type: ignore[type-arg]
    record: bool,
    rec: tuple,  # type: ignore[type-arg]
    rec_base: int,
) -> int:
    """Steps ``k0 .. k1-1``; returns the first step not done (``k1`` when all are).

    The arguments are tuples of the kernels' arrays:

    * ``ctl``: (pp, gr, g, lam, law, length_scale_pos, path (6 arrays), adapt (False: the
      estimate is held, adaptation law ``none``), gains, dead_zone, mass_min, mass_max, eps,
      pp_int, gr_int, length_scale_int, setpoint_O, gains_f, limits): the position
      controller's models and parameters, the internal-force controller's, the
      coordinator's limits;
    * ``plant``: (pp, gr, op, g, act_mode, act_factor, act_stuck);
    * ``io``: (held (K,), meas (M, 6N): the readings of step j in row ``j % M`` (M larger
      than the oldest reading held), R_OG (N, 3, 3), sens_err (k1 - k0 or 0, N, 6): the
      sensor errors of steps k0..k1-1);
    * ``mon``: (mc, ml, levels, counts);
    * ``st``: (x, theta, y_O, e_W, x_prev, xdd_prev, applied (N, 6), updates (1,)), updated
      in place;
    * step k is recorded in row ``k - rec_base`` of the arrays of ``rec``.
    """
    (pp_c, gr_c, g_c, lam, law, ls_pos, path, adapt, gains, dz, mmin, mmax, eps,
     pp_i, gr_i, ls_int, sp, kf, lim) = ctl  # fmt: skip
    off, amp, om, ph, ao, ao2 = path
    pp_p, gr_p, op, g_p, act_mode, act_factor, act_stuck = plant
    held, meas, R_OG, sens_err = io
    mc, ml, levels, counts = mon
    x, theta, y_O, e_last, x_prev, xdd_prev, applied, updates = st
    n = pp_c.shape[0]
    n6 = 6 * n
    theta_new = np.empty(7)
    E = np.empty(6)
    ds = np.empty(ck.DS_SIZE)
    F_m = np.empty(n6)
    v_cmd = np.empty(6)
    wrench = np.empty(6)
    P = np.empty((n6, n6))
    r_true = np.empty((n, 3))  # the plant's (true) grasp geometry, for the recorded P F_e
    G_true = np.empty((6, n6))
    Gp_true = np.empty((n6, 6))
    P_true = np.empty((n6, n6))
    y_next = np.empty(n6)
    e_W = np.empty(n6)
    ref = np.empty(n6)
    meas_W = np.empty(n6)
    out_W = np.empty(n6)
    F_i = np.empty(n6)
    F_c = np.empty(n6)
    demand = np.empty(n6)
    sat = np.empty(n6, dtype=np.bool_)
    F_a = np.empty((n, 6))
    stuck = act_stuck.copy()
    work = np.empty((n, pk.PW_SIZE))
    xdd = np.empty(6)
    F_e = np.empty(n6)
    x_next = np.empty(pk.X_SIZE)
    lv = np.empty(levels.shape[0], dtype=np.int64)
    R_WG = np.empty((n, 3, 3))
    for k in range(k0, k1):
        t = k * dt
        h = held[k]
        if h < 0:
            return k
        F_recv = meas[h % meas.shape[0]]
        if not (_finite(x) and _finite(theta) and _finite(F_recv)):
            return k
        # position controller: the update from step k-1, then the motion part
        code = 0
        if adapt:
            code = ck.adapt_gradient(
                gr_c, x_prev, xdd_prev, F_recv, g_c, theta, gains, dt, dz, mmin, mmax, eps,
                theta_new, E,
            )  # fmt: skip
        if code == 2:
            return k
        th = theta_new if code == 1 else theta
        pk.path_sample(off, amp, om, ph, ao, ao2, t, ds)
        if not ck.position_step(pp_c, gr_c, x, ds, th, g_c, lam, law, ls_pos, F_m, v_cmd, wrench):
            return k
        # internal-force controller, coordinator
        if not ck.internal_step(
            pp_i, gr_i, x, ls_int, sp, kf, y_O, F_recv, True, dt, P, y_next, e_W, ref, meas_W,
            out_W, F_i,
        ):  # fmt: skip
            return k
        if not (_finite(F_m) and _finite(F_i)):
            return k
        ck.coordinate(F_m, F_i, lim, F_c, sat)
        for j in range(n6):
            demand[j] = F_m[j] + F_i[j]
        actuate(F_c, act_mode, act_factor, stuck, F_a)
        # plant: every platform, then the object
        if not pk.plant_step(pp_p, gr_p, op, g_p, x, F_a, dt, work, xdd, F_e, x_next):
            return k
        for i in range(n):
            if work[i, pk.PW_COND] != work[i, pk.PW_COND]:
                return k
        monitor_levels(mc, ml, work, demand, F_c, F_a, meas_W, ref, x, ds, lv)
        for j in range(lv.shape[0]):
            if lv[j] != levels[j]:
                return k
        if not (_finite(xdd) and _finite(F_e)):
            return k
        # ---- step k is uneventful: commit it ----
        for j in range(lv.shape[0]):
            if lv[j] > 0:
                counts[j, lv[j] - 1] += 1
        if code == 1:
            theta[:] = theta_new
            updates[0] += 1
        if record:  # F_int is P F_e with the TRUE grasps (the controllers' P may be off)
            pk.grasp_points(gr_p, x[3:12].reshape(3, 3), r_true)
            pk.grasp_map(r_true, G_true)
            pk.weighted_pinv(G_true, ls_int, Gp_true)
            pk.internal_projector(G_true, Gp_true, P_true)
            record_step(
                rec, k - rec_base, t, x, ds, xdd, F_e, wrench, theta, v_cmd, F_a, sat, F_m, F_i,
                ref, meas_W, out_W, work, P_true,
            )  # fmt: skip
        # the F/T sensors' reading of step k, delivered to the controllers later
        R = x[3:12].reshape(3, 3)
        for i in range(n):
            for r in range(3):
                for c in range(3):
                    R_WG[i, r, c] = (
                        R[r, 0] * R_OG[i, 0, c] + R[r, 1] * R_OG[i, 1, c] + R[r, 2] * R_OG[i, 2, c]
                    )
        if sens_err.shape[0]:
            pk.add_grasp_wrenches(F_e, R_WG, sens_err[k - k0], meas[k % meas.shape[0]])
        else:
            meas[k % meas.shape[0]] = F_e
        y_O[:] = y_next
        e_last[:] = e_W
        x_prev[:] = x
        xdd_prev[:] = xdd
        x[:] = x_next
        applied[:, :] = F_a
        act_stuck[:, :] = stuck
    return k1
