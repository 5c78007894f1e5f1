"""Desired object paths: position plus Z-Y-X Euler angles, with exact first two derivatives.

A path is sampled into a :class:`PathSample` in world coordinates (p, v, a of the object CoM;
R body-to-world, w and w_dot world angular velocity and acceleration). Euler angles are used only
to describe the desired path (PHYSICS.md section 4): ``R = Rz(alpha) Ry(beta) Rx(gamma)``,
``w = T(alpha, beta) [gamma_dot, beta_dot, alpha_dot]`` and
``w_dot = T [gamma_ddot, beta_ddot, alpha_ddot] + T_dot [gamma_dot, beta_dot, alpha_dot]``.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _kernels as pk
from .errors import PathError
from .so3 import euler_rate_matrix_zyx, euler_rate_matrix_zyx_dot, rot_zyx

__all__ = ["AXIS_NAMES", "MultisineAxis", "MultisinePath", "PathSample"]

#: Axis names of a multisine path, in order: position [m] then Z-Y-X Euler angles [rad].
AXIS_NAMES: tuple[str, ...] = ("x", "y", "z", "alpha", "beta", "gamma")


def _finite_array(
    name: str, value: ArrayLike, shape: tuple[int | None, ...]
) -> NDArray[np.float64]:
    """``value`` as a float64 array of ``shape`` (None: any length); PathError naming ``name``."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise PathError(f"{name}: cannot convert {value!r} to a float array ({exc})") from exc
    fits = arr.ndim == len(shape) and all(
        e is None or e == n for e, n in zip(shape, arr.shape, strict=True)
    )
    if not fits:
        shown = tuple("n" if e is None else e for e in shape)
        raise PathError(f"{name}: shape {arr.shape} given, expected {shown}")
    if not np.all(np.isfinite(arr)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise PathError(f"{name}: entry {bad} is {arr[bad]}, must be finite")
    return arr


def _frozen(name: str, value: ArrayLike, shape: tuple[int, ...]) -> NDArray[np.float64]:
    arr = _finite_array(name, value, shape).copy()
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class PathSample:
    """Desired object state at one instant, world frame, SI units.

    Attributes: ``p`` CoM position [m] (3,), ``v`` velocity [m/s] (3,), ``a`` acceleration
    [m/s^2] (3,), ``R`` rotation body->world (3, 3), ``w`` angular velocity [rad/s] (3,),
    ``w_dot`` angular acceleration [rad/s^2] (3,). Arrays are copied and made read-only.
    """

    p: NDArray[np.float64]
    v: NDArray[np.float64]
    a: NDArray[np.float64]
    R: NDArray[np.float64]
    w: NDArray[np.float64]
    w_dot: NDArray[np.float64]

    def __post_init__(self) -> None:
        for name in ("p", "v", "a", "w", "w_dot"):
            object.__setattr__(self, name, _frozen(name, getattr(self, name), (3,)))
        object.__setattr__(self, "R", _frozen("R", self.R, (3, 3)))

    @classmethod
    def _trusted(
        cls,
        p: NDArray[np.float64],
        v: NDArray[np.float64],
        a: NDArray[np.float64],
        R: NDArray[np.float64],
        w: NDArray[np.float64],
        w_dot: NDArray[np.float64],
        packed: NDArray[np.float64] | None = None,
    ) -> PathSample:
        """Wrap read-only finite float64 arrays of the right shapes without copying (hot path);
        ``packed``: the (24,) buffer they are views of, in :attr:`packed`'s order."""
        out = object.__new__(cls)
        setattr_ = object.__setattr__
        setattr_(out, "_buffer", packed)
        setattr_(out, "p", p)
        setattr_(out, "v", v)
        setattr_(out, "a", a)
        setattr_(out, "R", R)
        setattr_(out, "w", w)
        setattr_(out, "w_dot", w_dot)
        return out

    @property
    def packed(self) -> NDArray[np.float64]:
        """The sample as the kernels take it: ``[p, v, a, R row-major, w, w_dot]`` (24,),
        read-only (the buffer of a :meth:`MultisinePath.sample`, else a new array)."""
        buf: NDArray[np.float64] | None = getattr(self, "_buffer", None)
        if buf is not None:
            return buf
        out = np.concatenate((self.p, self.v, self.a, self.R.reshape(9), self.w, self.w_dot))
        out.flags.writeable = False
        return out

    @property
    def twist(self) -> NDArray[np.float64]:
        """``xd_d = [v; w]`` (6,)."""
        return np.concatenate([self.v, self.w])

    @property
    def acceleration(self) -> NDArray[np.float64]:
        """``xdd_d = [a; w_dot]`` (6,)."""
        return np.concatenate([self.a, self.w_dot])


@dataclass(frozen=True)
class MultisineAxis:
    """One axis: ``q(t) = offset + sum_j amplitude_j sin(omega_j t + phase_j)``.

    Units are those of the axis (m for x, y, z; rad for alpha, beta, gamma); ``omega`` in rad/s
    (each >= 0), ``phase`` in rad. ``phase`` may be left empty, meaning all zeros.
    """

    offset: float = 0.0
    amplitude: tuple[float, ...] = ()
    omega: tuple[float, ...] = ()
    phase: tuple[float, ...] = ()

    def validate(self, key: str = "axis") -> None:
        """Raise PathError naming ``key`` if the axis is not a valid multisine."""
        if not isinstance(self.offset, (int, float)) or not math.isfinite(self.offset):
            raise PathError(f"{key}.offset: {self.offset!r} must be a finite number")
        for name in ("amplitude", "omega", "phase"):
            seq = getattr(self, name)
            if not isinstance(seq, (tuple, list)):
                raise PathError(f"{key}.{name}: {seq!r} must be a sequence of numbers")
            for j, x in enumerate(seq):
                if not isinstance(x, (int, float)) or not math.isfinite(x):
                    raise PathError(f"{key}.{name}[{j}]: {x!r} must be a finite number")
        n = len(self.amplitude)
        if len(self.omega) != n:
            raise PathError(
                f"{key}.omega: {len(self.omega)} entries given, expected {n} (one per amplitude)"
            )
        if self.phase and len(self.phase) != n:
            raise PathError(
                f"{key}.phase: {len(self.phase)} entries given, expected {n} (one per amplitude)"
                " or none"
            )
        for j, om in enumerate(self.omega):
            if om < 0.0:
                raise PathError(f"{key}.omega[{j}]: {om} rad/s must be >= 0")
            a = self.amplitude[j]
            # The path's second derivative is a omega^2: it must stay a finite number.
            w = max(om, 1.0)
            if not math.isfinite(abs(a) * w * w):
                raise PathError(
                    f"{key}.amplitude[{j}]: {a} at omega {om} rad/s makes the acceleration "
                    "amplitude |a| omega^2 overflow (limit: a finite float)"
                )


@dataclass(frozen=True)
class _AxisArrays:
    offset: NDArray[np.float64]  # (6,)
    amplitude: NDArray[np.float64]  # (6, K), zero-padded
    omega: NDArray[np.float64]  # (6, K)
    phase: NDArray[np.float64]  # (6, K)
    amp_omega: NDArray[np.float64]  # (6, K) amplitude * omega
    amp_omega2: NDArray[np.float64]  # (6, K) amplitude * omega**2


@dataclass(frozen=True)
class MultisinePath:
    """Position and Z-Y-X Euler angles, each a multisine :class:`MultisineAxis`.

    ``x, y, z`` give the CoM position in the world [m]; ``alpha`` (yaw about z), ``beta`` (pitch
    about y), ``gamma`` (roll about x) give ``R = Rz(alpha) Ry(beta) Rx(gamma)`` [rad].
    Derivatives are exact (analytic). Invalid axes raise PathError naming the axis key.
    """

    x: MultisineAxis = field(default_factory=MultisineAxis)
    y: MultisineAxis = field(default_factory=MultisineAxis)
    z: MultisineAxis = field(default_factory=MultisineAxis)
    alpha: MultisineAxis = field(default_factory=MultisineAxis)
    beta: MultisineAxis = field(default_factory=MultisineAxis)
    gamma: MultisineAxis = field(default_factory=MultisineAxis)
    _arrays: _AxisArrays = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        axes = [getattr(self, name) for name in AXIS_NAMES]
        for name, axis in zip(AXIS_NAMES, axes, strict=True):
            if not isinstance(axis, MultisineAxis):
                raise PathError(f"{name}: {axis!r} given, expected a MultisineAxis")
            axis.validate(name)
        k = max([1, *(len(a.amplitude) for a in axes)])
        amp = np.zeros((6, k))
        om = np.zeros((6, k))
        ph = np.zeros((6, k))
        for i, axis in enumerate(axes):
            n = len(axis.amplitude)
            amp[i, :n] = axis.amplitude
            om[i, :n] = axis.omega
            if axis.phase:
                ph[i, :n] = axis.phase
        offset = np.array([a.offset for a in axes], dtype=np.float64)
        arrays = _AxisArrays(offset, amp, om, ph, amp * om, amp * om**2)
        object.__setattr__(self, "_arrays", arrays)

    def coordinates(
        self, t: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Return ``(q, q_dot, q_ddot)`` (6,) each, in the order of :data:`AXIS_NAMES`."""
        arr = self._arrays
        arg = arr.omega * float(t) + arr.phase
        s = np.sin(arg)
        c = np.cos(arg)
        q = arr.offset + _row_sum(arr.amplitude * s)
        qd = _row_sum(arr.amp_omega * c)
        qdd = -_row_sum(arr.amp_omega2 * s)
        return q, qd, qdd

    def sample(self, t: float) -> PathSample:
        """Desired object state at time ``t`` [s].

        Raises:
            PathError: ``t`` is not a real number.
        """
        if isinstance(t, (str, bytes, bool)) or not isinstance(t, numbers.Real):
            raise PathError(f"t: {t!r} must be a real number of seconds")
        t = float(t)
        buf = np.empty(pk.DS_SIZE)
        self.sample_into(t, buf)
        if not math.isfinite(float(buf.sum())):
            # a non-finite t (or an overflow): PathSample's own checks name the entry
            return _sample_checked(*self.coordinates(t))
        buf.flags.writeable = False
        return PathSample._trusted(
            p=buf[0:3], v=buf[3:6], a=buf[6:9], R=buf[9:18].reshape(3, 3), w=buf[18:21],
            w_dot=buf[21:24], packed=buf,
        )  # fmt: skip

    def sample_into(self, t: float, out: NDArray[np.float64]) -> None:
        """The sample at ``t`` (a float) as the kernels take it, ``[p, v, a, R row-major, w,
        w_dot]`` (24,), written into ``out`` (unchecked: NaN for a non-finite ``t``)."""
        a = self._arrays
        pk.path_sample(a.offset, a.amplitude, a.omega, a.phase, a.amp_omega, a.amp_omega2, t, out)

    @property
    def kernel_arrays(self) -> tuple[NDArray[np.float64], ...]:
        """``(offset, amplitude, omega, phase, amp_omega, amp_omega2)``: the path as
        :func:`coop_stewart_sim.model._kernels.path_sample` takes it."""
        a = self._arrays
        return a.offset, a.amplitude, a.omega, a.phase, a.amp_omega, a.amp_omega2


def _row_sum(x: NDArray[np.float64]) -> NDArray[np.float64]:
    out: NDArray[np.float64] = np.add.reduce(x, axis=1)
    return out


def _sample_checked(
    q: NDArray[np.float64], qd: NDArray[np.float64], qdd: NDArray[np.float64]
) -> PathSample:
    alpha, beta, gamma = q[3], q[4], q[5]
    # Euler rates in the order T expects: [gamma_dot, beta_dot, alpha_dot].
    rate = qd[[5, 4, 3]]
    rate_dot = qdd[[5, 4, 3]]
    T = euler_rate_matrix_zyx(alpha, beta)
    T_dot = euler_rate_matrix_zyx_dot(alpha, beta, qd[3], qd[4])
    return PathSample(
        p=q[:3],
        v=qd[:3],
        a=qdd[:3],
        R=rot_zyx(alpha, beta, gamma),
        w=T @ rate,
        w_dot=T @ rate_dot + T_dot @ rate,
    )
