"""Online estimation of the object's inertial parameters (PHYSICS.md section 3).

The estimate ``theta_hat = [m, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]`` is updated from the prediction
error ``E = Y theta_hat - F*`` where ``F*`` is the measured object wrench (``G F_e`` from the
grasp sensors) and ``Y`` the regressor at the measured acceleration ("ideal" mode) or a
filtered pair ``(Y_f, F_f)`` that needs no acceleration ("filtered" mode, see
:class:`FilteredRegressor`).

Laws (``Gamma = diag(gains)``):

- ``"gradient"``: the paper's (22), ``theta_dot = -Gamma Y^T E``, explicit Euler over ``dt``.
- ``"rls"``: recursive least squares with a per-update forgetting factor ``lambda``:
  ``K = P Y^T (lambda I + Y P Y^T)^-1``, ``theta <- theta - K E``, ``P <- (P - K Y P) / lambda``.
- ``"none"``: the estimate is frozen (E is still reported).

Every update is followed by :func:`project_theta` (mass within bounds, inertia physically
consistent) and skipped while ``|E| <= dead_zone``. The gradient law projects its own estimate;
RLS keeps its unconstrained least-squares estimate (``theta_raw``) and reports the projection
of it, because a Euclidean projection inside the RLS recursion can make it diverge.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ConfigError, ControlError, as_finite_array, as_finite_scalar
from .regressor import N_PARAMS, inertia_from_theta

__all__ = [
    "AdaptationConfig",
    "AdaptationState",
    "FilteredRegressor",
    "adaptation_step",
    "adaptation_step_filtered",
    "is_physically_consistent",
    "project_inertia",
    "project_theta",
]

AdaptationLaw = Literal["gradient", "rls", "none"]
RegressorMode = Literal["ideal", "filtered"]
_LAWS: tuple[str, ...] = ("gradient", "rls", "none")
_MODES: tuple[str, ...] = ("ideal", "filtered")

#: Relative tolerance (times the inertia scale) of the consistency checks.
CONSISTENCY_RTOL = 1e-10
#: A projected inertia lands this far (relative to the input's scale) inside the consistent set.
_PROJECTION_MARGIN = 1e-12
_TINY = float(np.finfo(np.float64).tiny)


def _per_param(key: str, value: float | Sequence[float] | NDArray[np.float64]) -> tuple[float, ...]:
    if isinstance(value, (str, bytes, Mapping)):
        raise ConfigError(f"{key}: {value!r} given, expected a number or {N_PARAMS} numbers")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{key}: {value!r} given, expected {N_PARAMS} numbers") from exc
    if arr.ndim == 0:
        arr = np.full(N_PARAMS, float(arr))
    arr = as_finite_array(key, arr, (N_PARAMS,), error=ConfigError)
    for j, x in enumerate(arr):
        if x < 0.0:
            raise ConfigError(f"{key}[{j}]: {x} must be >= 0")
    return tuple(float(x) for x in arr)


@dataclass(frozen=True)
class AdaptationConfig:
    """Adaptation settings, validated on construction (ConfigError names the key).

    Attributes:
        law: ``"gradient"`` (default), ``"rls"`` or ``"none"``.
        gains: ``Gamma`` diagonal (7,) for the gradient law (a scalar is broadcast), each >= 0.
            Units ``[theta_j] / (s N^2)``; with explicit Euler keep ``dt gain |Y|^2 < 2``.
        mass_min, mass_max: bounds on the mass estimate [kg], ``0 < mass_min <= mass_max``.
        eps: floor of the inertia eigenvalues [kg m^2], >= 0.
        dead_zone: no update while ``|E| <= dead_zone`` [N, mixed with N m], >= 0.
        rls_forgetting: forgetting factor per update, in ``(0, 1]`` (1 = no forgetting).
        rls_initial_cov: initial covariance diagonal (7,) (a scalar is broadcast), each > 0.
        rls_cov_max_trace: if ``trace(P)`` exceeds it, P is scaled down to it (anti wind-up
            under forgetting without excitation); ``inf`` disables the cap.
        regressor: ``"ideal"`` (regressor at the measured acceleration) or ``"filtered"``.
        filter_bandwidth: ``a`` of the ``a/(s + a)`` regressor filter [rad/s], > 0.
    """

    law: AdaptationLaw = "gradient"
    gains: tuple[float, ...] = (1.0,) * N_PARAMS
    mass_min: float = 1e-3
    mass_max: float = math.inf
    eps: float = 1e-6
    dead_zone: float = 0.0
    rls_forgetting: float = 1.0
    rls_initial_cov: tuple[float, ...] = (1.0,) * N_PARAMS
    rls_cov_max_trace: float = math.inf
    regressor: RegressorMode = "ideal"
    filter_bandwidth: float = 10.0

    def __post_init__(self) -> None:
        if self.law not in _LAWS:
            raise ConfigError(f"law: {self.law!r} given, expected one of {_LAWS}")
        if self.regressor not in _MODES:
            raise ConfigError(f"regressor: {self.regressor!r} given, expected one of {_MODES}")
        object.__setattr__(self, "gains", _per_param("gains", self.gains))
        cov = _per_param("rls_initial_cov", self.rls_initial_cov)
        for j, x in enumerate(cov):
            if x <= 0.0:
                raise ConfigError(f"rls_initial_cov[{j}]: {x} must be > 0")
        object.__setattr__(self, "rls_initial_cov", cov)
        mass_min = as_finite_scalar(
            "mass_min", self.mass_min, minimum=0.0, strict_minimum=True, error=ConfigError
        )
        try:
            mass_max = float(self.mass_max)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"mass_max: {self.mass_max!r} is not a number") from exc
        if math.isnan(mass_max) or mass_max < mass_min:
            raise ConfigError(f"mass_max: {mass_max} must be >= mass_min = {mass_min}")
        object.__setattr__(self, "mass_min", mass_min)
        object.__setattr__(self, "mass_max", mass_max)
        for key in ("eps", "dead_zone"):
            x = as_finite_scalar(key, getattr(self, key), minimum=0.0, error=ConfigError)
            object.__setattr__(self, key, x)
        lam = as_finite_scalar(
            "rls_forgetting",
            self.rls_forgetting,
            minimum=0.0,
            strict_minimum=True,
            maximum=1.0,
            error=ConfigError,
        )
        object.__setattr__(self, "rls_forgetting", lam)
        try:
            cap = float(self.rls_cov_max_trace)
        except (TypeError, ValueError) as exc:
            raise ConfigError(
                f"rls_cov_max_trace: {self.rls_cov_max_trace!r} is not a number"
            ) from exc
        if math.isnan(cap) or cap <= 0.0:
            raise ConfigError(f"rls_cov_max_trace: {cap} must be > 0 (inf disables the cap)")
        object.__setattr__(self, "rls_cov_max_trace", cap)
        bw = as_finite_scalar(
            "filter_bandwidth",
            self.filter_bandwidth,
            minimum=0.0,
            strict_minimum=True,
            error=ConfigError,
        )
        object.__setattr__(self, "filter_bandwidth", bw)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, key: str = "adaptation") -> AdaptationConfig:
        """Build from a mapping of the attribute names; unknown keys raise ConfigError."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"{key}: {data!r} given, expected a mapping")
        names = [f.name for f in fields(cls)]
        for k in data:
            if k not in names:
                raise ConfigError(f"{key}.{k}: unknown key (allowed: {', '.join(names)})")
        try:
            return cls(**dict(data))
        except ConfigError as exc:
            raise ConfigError(f"{key}.{exc}") from exc


# --------------------------------------------------------------------------------------------
# Physical consistency and projection
# --------------------------------------------------------------------------------------------


def _tolerance(moments: NDArray[np.float64], eps: float) -> float:
    scale = max(max(abs(float(x)) for x in moments.tolist()), eps, _TINY)
    return CONSISTENCY_RTOL * scale


def _moments_consistent(moments: NDArray[np.float64], eps: float) -> bool:
    """Floors ``l_i >= eps`` and triangle inequalities ``2 l_i <= sum l``, both to ``tol``
    (scalar arithmetic: the same decisions as the vectorised test, at a fraction of the cost)."""
    l0, l1, l2 = moments.tolist()
    tol = CONSISTENCY_RTOL * max(abs(l0), abs(l1), abs(l2), eps, _TINY)
    floor = eps - tol
    top = (l0 + l1) + l2 + tol
    return bool(
        l0 >= floor
        and l1 >= floor
        and l2 >= floor
        and 2.0 * l0 <= top
        and 2.0 * l1 <= top
        and 2.0 * l2 <= top
    )


def is_physically_consistent(
    theta: ArrayLike,
    *,
    eps: float = 0.0,
    mass_min: float = 0.0,
    mass_max: float = math.inf,
) -> bool:
    """True if ``theta`` describes a realizable rigid body.

    Mass ``> 0`` and within ``[mass_min, mass_max]``; inertia eigenvalues ``>= eps`` and principal
    moments obeying the triangle inequality (each <= sum of the other two), both to a relative
    tolerance :data:`CONSISTENCY_RTOL`.
    """
    th = as_finite_array("theta", theta, (N_PARAMS,))
    m = float(th[0])
    if not (m > 0.0 and mass_min <= m <= mass_max):
        return False
    moments = np.asarray(np.linalg.eigvalsh(inertia_from_theta(th)), dtype=np.float64)
    return _moments_consistent(moments, eps)


#: Half-spaces ``A l >= b`` of consistent principal moments: three floors ``l_i >= eps`` and
#: three triangle inequalities ``l_j + l_k - l_i >= 0``.
_MOMENT_A = np.array(
    [
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [-1.0, 1.0, 1.0],
        [1.0, -1.0, 1.0],
        [1.0, 1.0, -1.0],
    ]
)


def _face_operators() -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """For every linearly independent active set S of 1-3 constraints: ``Q_S`` (3, 6) with
    ``x = l + Q_S (b - A l)`` the projection of ``l`` onto ``{A_S x = b_S}`` (zero columns off
    S), stacked as (n_sets, 3, 6), and the masks (n_sets, 6)."""
    ops: list[NDArray[np.float64]] = []
    masks: list[NDArray[np.float64]] = []
    for size in (1, 2, 3):
        for active in itertools.combinations(range(6), size):
            idx = list(active)
            A_s = _MOMENT_A[idx]
            gram = A_s @ A_s.T
            if abs(float(np.linalg.det(gram))) < 1e-9:
                continue
            Q = np.zeros((3, 6))
            Q[:, idx] = A_s.T @ np.linalg.inv(gram)
            mask = np.zeros(6)
            mask[idx] = 1.0
            ops.append(Q)
            masks.append(mask)
    return np.array(ops), np.array(masks)


_FACE_Q, _FACE_MASK = _face_operators()


def _project_moments(moments: NDArray[np.float64], eps: float) -> NDArray[np.float64]:
    """Euclidean projection of principal moments onto ``{l_i >= eps, l_i <= l_j + l_k}``.

    The feasible set is a polyhedron in R^3 with six half-spaces; its projection is the closest
    feasible one among the projections onto its faces (active sets of up to three independent
    constraints). Exhaustive, exact and vectorised over the 38 faces.
    """
    if _moments_consistent(moments, eps):
        return moments.copy()
    return _project_moments_outside(moments, eps)


def _project_moments_outside(moments: NDArray[np.float64], eps: float) -> NDArray[np.float64]:
    """:func:`_project_moments` of moments known to be inconsistent."""
    # Aim a hair inside the set so that round-off of the rebuild (relative to the INPUT's
    # scale, which may be far larger than the result's) cannot push the result outside.
    l0, l1, l2 = moments.tolist()
    margin = _PROJECTION_MARGIN * max(max(abs(l0), abs(l1), abs(l2)), eps)
    b = np.array([eps, eps, eps, 0.0, 0.0, 0.0]) + margin
    residual = b - _MOMENT_A @ moments  # (6,)
    candidates = moments + np.einsum("sij,sj->si", _FACE_Q, _FACE_MASK * residual)  # (S, 3)
    tol = 1e-3 * _tolerance(moments, eps)
    feasible = (candidates @ _MOMENT_A.T >= b - tol).all(axis=1)
    if not feasible.any():  # pragma: no cover - the set is non-empty for every eps >= 0
        raise ControlError(f"inertia projection found no feasible point for moments {moments}")
    d = candidates - moments
    dist = np.where(feasible, np.sqrt(np.add.reduce(d * d, axis=1)), np.inf)  # |d| per face
    out: NDArray[np.float64] = candidates[int(dist.argmin())]
    return out


def project_inertia(inertia_b: ArrayLike, eps: float = 0.0) -> NDArray[np.float64]:
    """Closest (Frobenius) physically consistent inertia matrix to ``inertia_b`` (3, 3).

    The matrix is symmetrised, diagonalised ``I = V diag(l) V^T``, its principal moments ``l``
    are moved minimally onto ``{l_i >= eps, l_i <= l_j + l_k}`` and it is rebuilt with the same
    principal axes (for a spectral convex set this is the Frobenius projection). A consistent
    input is returned unchanged.
    """
    i_b = as_finite_array("inertia_b", inertia_b, (3, 3))
    eps = as_finite_scalar("eps", eps, minimum=0.0)
    return _project_inertia_unchecked(i_b, eps)


def _project_inertia_unchecked(i_b: NDArray[np.float64], eps: float) -> NDArray[np.float64]:
    """:func:`project_inertia` of a finite float64 (3, 3) with ``eps >= 0``."""
    sym = 0.5 * (i_b + i_b.T)
    moments, axes = np.linalg.eigh(sym)
    if _moments_consistent(moments, eps):
        return sym
    fixed = _project_moments_outside(moments, eps)
    out: NDArray[np.float64] = (axes * fixed) @ axes.T
    return 0.5 * (out + out.T)


def project_theta(theta: ArrayLike, cfg: AdaptationConfig) -> NDArray[np.float64]:
    """Project ``theta`` onto physically consistent parameters under ``cfg``.

    Mass clipped to ``[cfg.mass_min, cfg.mass_max]``; inertia by :func:`project_inertia` with
    floor ``cfg.eps``. Parameters that are already consistent are returned unchanged (a copy).
    """
    th = as_finite_array("theta", theta, (N_PARAMS,)).copy()
    return _project_theta_exact(th, cfg)


def _project_theta_exact(th: NDArray[np.float64], cfg: AdaptationConfig) -> NDArray[np.float64]:
    """:func:`project_theta` of a finite float64 (7,) array, modified in place."""
    th[0] = min(max(th[0], cfg.mass_min), cfg.mass_max)
    _, ixx, ixy, ixz, iyy, iyz, izz = th.tolist()
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    moments = np.asarray(np.linalg.eigvalsh(inertia), dtype=np.float64)
    if not _moments_consistent(moments, cfg.eps):
        p = _project_inertia_unchecked(inertia, cfg.eps)
        th[1:] = [p[0, 0], p[0, 1], p[0, 2], p[1, 1], p[1, 2], p[2, 2]]
    return th


#: Safety margin of :func:`_surely_consistent`, relative to the Frobenius norm of the inertia.
#: It covers the round-off of ``eigvalsh`` (a few ulps of the norm) with a wide margin.
_FAST_TEST_MARGIN = 1e-13


def _positive_definite_3(
    m00: float, m01: float, m02: float, m11: float, m12: float, m22: float
) -> bool:
    """True if the symmetric 3x3 matrix is positive definite by an ``LDL^T`` without pivoting.

    Backward stable: success means ``M + dM`` is positive definite for a ``dM`` of a few ulps of
    ``|M|``, so ``lambda_min(M) > -(a few ulps)``. NaN entries give False.
    """
    d0 = m00
    if not d0 > 0.0:
        return False
    l10 = m01 / d0
    l20 = m02 / d0
    d1 = m11 - l10 * m01
    if not d1 > 0.0:
        return False
    t = m12 - l20 * m01
    d2 = m22 - l20 * m02 - (t / d1) * t
    return d2 > 0.0


def _surely_consistent(
    ixx: float, ixy: float, ixz: float, iyy: float, iyz: float, izz: float, eps: float
) -> bool:
    """Cheap SUFFICIENT test that :func:`_moments_consistent` holds for these inertia entries.

    No eigenvalues: with the tolerance ``tol_lo <= tol`` (from the largest column norm, a lower
    bound of the spectral radius) and a margin ``delta`` well above the round-off of
    ``eigvalsh``, it checks ``I - (eps - tol_lo + delta) 1`` (floor) and ``(tr/2 + tol_lo/2 -
    delta) 1 - I`` (triangle inequality ``2 l_max <= sum l + tol``) for positive definiteness.
    True implies that the exact test on ``eigvalsh`` moments is True; False means "run it".
    Entries must be finite.
    """
    c0 = ixx * ixx + ixy * ixy + ixz * ixz
    c1 = ixy * ixy + iyy * iyy + iyz * iyz
    c2 = ixz * ixz + iyz * iyz + izz * izz
    rho_lo = math.sqrt(max(c0, c1, c2))  # max column norm <= spectral radius
    tol_lo = CONSISTENCY_RTOL * max(rho_lo, eps, _TINY)
    delta = _FAST_TEST_MARGIN * max(math.sqrt(c0 + c1 + c2), eps)  # Frobenius >= radius
    lo = eps - tol_lo + delta
    if not _positive_definite_3(ixx - lo, ixy, ixz, iyy - lo, iyz, izz - lo):
        return False
    hi = 0.5 * (ixx + iyy + izz) + 0.5 * tol_lo - delta
    return _positive_definite_3(hi - ixx, -ixy, -ixz, hi - iyy, -iyz, hi - izz)


def _project_theta_unchecked(th: NDArray[np.float64], cfg: AdaptationConfig) -> NDArray[np.float64]:
    """:func:`project_theta` of a fresh float64 (7,) array, modified in place if possible.

    Consistent inertia (the usual case) is recognised by :func:`_surely_consistent` without an
    eigen-decomposition; anything else (including non-finite entries, which then raise) goes
    through :func:`project_theta` itself, so the result is the same in every case.
    """
    m, ixx, ixy, ixz, iyy, iyz, izz = th.tolist()
    finite = math.isfinite(m + ixx + ixy + ixz + iyy + iyz + izz)
    if not finite:
        return project_theta(th, cfg)  # raises, naming the entry
    if _surely_consistent(ixx, ixy, ixz, iyy, iyz, izz, cfg.eps):
        th[0] = min(max(th[0], cfg.mass_min), cfg.mass_max)
        return th
    return _project_theta_exact(th, cfg)


# --------------------------------------------------------------------------------------------
# Filtered regressor
# --------------------------------------------------------------------------------------------


def _readonly(arr: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.array(arr, dtype=np.float64, copy=True)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class FilteredRegressor:
    """``a/(s + a)``-filtered momentum-form regressor; no acceleration needed.

    From ``F_o = d/dt(Y1 theta) + Yg theta`` every signal is passed through ``a/(s + a)``:
    ``Y_f = a/(s+a)[d/dt Y1] + a/(s+a)[Yg]``, ``F_f = a/(s+a)[F*]``, so ``Y_f theta = F_f``.

    Discretisation (exact, zero-order hold): over a step ``[t_k, t_k + dt]`` the inputs are held
    at ``F*_k``, ``Yg_k`` and the mean derivative ``(Y1_{k+1} - Y1_k)/dt``, and each state moves
    as ``x <- phi x + (1 - phi) u`` with ``phi = exp(-a dt)``. For a plant whose object wrench
    is held over the step, momentum balance ``Y1_{k+1} theta - Y1_k theta = dt (F*_k - Yg_k
    theta)`` then gives ``Y_f theta - F_f = phi (previous mismatch) = 0`` exactly. The filter
    starts with zero states (the filter is switched on at the first sample), which satisfies
    the identity from the start: no hold-off time is needed.

    Instances are immutable; :meth:`step` returns the next one.
    """

    bandwidth: float
    dY1_f: NDArray[np.float64] = field(repr=False)
    Yg_f: NDArray[np.float64] = field(repr=False)
    F_f: NDArray[np.float64] = field(repr=False)
    Y1_held: NDArray[np.float64] = field(repr=False)
    Yg_held: NDArray[np.float64] = field(repr=False)
    F_held: NDArray[np.float64] = field(repr=False)
    elapsed: float = 0.0

    @classmethod
    def start(
        cls, bandwidth: float, Y1: ArrayLike, Yg: ArrayLike, F_star: ArrayLike
    ) -> FilteredRegressor:
        """Switch the filter on at the first sample ``(Y1, Yg, F*)`` (all filter states zero)."""
        a = as_finite_scalar("bandwidth", bandwidth, minimum=0.0, strict_minimum=True)
        zeros_y = np.zeros((6, N_PARAMS))
        return cls(
            bandwidth=a,
            dY1_f=_readonly(zeros_y),
            Yg_f=_readonly(zeros_y),
            F_f=_readonly(np.zeros(6)),
            Y1_held=_readonly(as_finite_array("Y1", Y1, (6, N_PARAMS))),
            Yg_held=_readonly(as_finite_array("Yg", Yg, (6, N_PARAMS))),
            F_held=_readonly(as_finite_array("F_star", F_star, (6,))),
        )

    def step(self, Y1: ArrayLike, Yg: ArrayLike, F_star: ArrayLike, dt: float) -> FilteredRegressor:
        """Advance by ``dt`` [s] to the new sample ``(Y1, Yg, F*)`` taken at the step's end.

        ``F*`` and ``Yg`` of the new sample are held over the NEXT step (they enter the filter
        output one call later), ``Y1`` enters now through the mean derivative.
        """
        dt = as_finite_scalar("dt", dt, minimum=0.0, strict_minimum=True)
        Y1_new = as_finite_array("Y1", Y1, (6, N_PARAMS))
        Yg_new = as_finite_array("Yg", Yg, (6, N_PARAMS))
        F_new = as_finite_array("F_star", F_star, (6,))
        return self._step_unchecked(_readonly(Y1_new), _readonly(Yg_new), _readonly(F_new), dt)

    def _step_unchecked(
        self,
        Y1: NDArray[np.float64],
        Yg: NDArray[np.float64],
        F_star: NDArray[np.float64],
        dt: float,
    ) -> FilteredRegressor:
        """:meth:`step` on checked inputs; the new sample's arrays are kept (made read-only),
        so the caller must not hold writable references to them."""
        phi = math.exp(-self.bandwidth * dt)
        gain = -math.expm1(-self.bandwidth * dt)  # 1 - phi, accurate for small a dt
        dY1_f = phi * self.dY1_f + gain * (Y1 - self.Y1_held) / dt
        Yg_f = phi * self.Yg_f + gain * self.Yg_held
        F_f = phi * self.F_f + gain * self.F_held
        for arr in (dY1_f, Yg_f, F_f, Y1, Yg, F_star):
            arr.flags.writeable = False
        return FilteredRegressor(
            bandwidth=self.bandwidth,
            dY1_f=dY1_f,
            Yg_f=Yg_f,
            F_f=F_f,
            Y1_held=Y1,
            Yg_held=Yg,
            F_held=F_star,
            elapsed=self.elapsed + dt,
        )

    @property
    def Y_f(self) -> NDArray[np.float64]:
        """Filtered regressor (6, 7)."""
        return np.asarray(self.dY1_f + self.Yg_f, dtype=np.float64)

    def pair(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(Y_f (6, 7), F_f (6,))`` with ``Y_f theta = F_f`` for the true theta."""
        return self.Y_f, np.array(self.F_f, dtype=np.float64)


# --------------------------------------------------------------------------------------------
# State and update
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class AdaptationState:
    """State of the estimator (immutable; every step returns a new one).

    Attributes:
        theta_hat: the estimate used by the controller (7,), always physically consistent.
        theta_raw: the law's own recursion variable (7,). For the gradient law it equals
            ``theta_hat`` (projection in place). For RLS it is the unconstrained least-squares
            estimate and ``theta_hat = project_theta(theta_raw)``: a Euclidean projection
            inside the RLS recursion breaks its ``P^-1``-metric contraction and can diverge.
        cov: RLS covariance (7, 7) (kept for every law).
        filter: the :class:`FilteredRegressor` in filtered mode (None until the first sample).
        updates: number of updates applied (dead-zone and "none" steps not counted).
    """

    theta_hat: NDArray[np.float64]
    theta_raw: NDArray[np.float64]
    cov: NDArray[np.float64]
    filter: FilteredRegressor | None = None
    updates: int = 0

    @classmethod
    def initial(
        cls, theta0: ArrayLike, cfg: AdaptationConfig, *, project: bool = True
    ) -> AdaptationState:
        """Start from ``theta0`` (projected onto consistent parameters unless ``project=False``)."""
        th = as_finite_array("theta0", theta0, (N_PARAMS,))
        if project:
            th = project_theta(th, cfg)
        return cls(
            theta_hat=_readonly(th),
            theta_raw=_readonly(th),
            cov=_readonly(np.diag(np.asarray(cfg.rls_initial_cov, dtype=np.float64))),
        )


def adaptation_step(
    state: AdaptationState,
    cfg: AdaptationConfig,
    Y: ArrayLike,
    F_star: ArrayLike,
    dt: float,
) -> tuple[AdaptationState, NDArray[np.float64]]:
    """One update from the pair ``(Y (6, 7), F* (6,))``; returns ``(new_state, E)``.

    ``E = Y theta_hat - F*`` (6,) is evaluated with the estimate before the update. In ideal
    mode ``Y`` is the regressor at the measured acceleration and ``F*`` the measured object
    wrench; in filtered mode pass :meth:`FilteredRegressor.pair` (or use
    :func:`adaptation_step_filtered`). ``dt`` [s] > 0 scales the gradient law; RLS uses a
    per-update forgetting factor and ignores ``dt``. No update while the law's own prediction
    error ``|Y theta_raw - F*|`` is within ``cfg.dead_zone``.
    """
    Y_arr = as_finite_array("Y", Y, (6, N_PARAMS))
    F_arr = as_finite_array("F_star", F_star, (6,))
    dt = as_finite_scalar("dt", dt, minimum=0.0, strict_minimum=True)
    return _adaptation_step_unchecked(state, cfg, Y_arr, F_arr, dt, np.asarray(cfg.gains))


def _adaptation_step_unchecked(
    state: AdaptationState,
    cfg: AdaptationConfig,
    Y_arr: NDArray[np.float64],
    F_arr: NDArray[np.float64],
    dt: float,
    gains: NDArray[np.float64],
) -> tuple[AdaptationState, NDArray[np.float64]]:
    """:func:`adaptation_step` on checked inputs; ``gains`` = ``np.asarray(cfg.gains)``.

    The gradient law keeps ``theta_hat`` and ``theta_raw`` as one (read-only) array, so the
    second prediction error is not recomputed while they are the same object.
    """
    theta_hat = np.asarray(state.theta_hat, dtype=np.float64)
    theta = np.asarray(state.theta_raw, dtype=np.float64)
    E = Y_arr @ theta_hat - F_arr
    E_raw = E if theta is theta_hat else Y_arr @ theta - F_arr
    if cfg.law == "none" or math.sqrt(float(E_raw.dot(E_raw))) <= cfg.dead_zone:
        return state, E
    cov = np.asarray(state.cov, dtype=np.float64)
    if cfg.law == "gradient":
        theta_raw = _project_theta_unchecked(theta - dt * gains * (Y_arr.T @ E_raw), cfg)
        theta_raw.flags.writeable = False
        theta_hat = theta_raw
        if cov.flags.writeable or cov is not state.cov:
            cov = _readonly(cov)
    else:  # rls
        lam = cfg.rls_forgetting
        S = lam * np.eye(6) + Y_arr @ cov @ Y_arr.T
        K = np.linalg.solve(S, Y_arr @ cov).T  # P Y^T S^-1 (S and P symmetric)
        theta_raw = theta - K @ E_raw
        cov = (cov - K @ Y_arr @ cov) / lam
        cov = 0.5 * (cov + cov.T)
        trace = float(np.trace(cov))
        if trace > cfg.rls_cov_max_trace:
            cov = cov * (cfg.rls_cov_max_trace / trace)
        theta_hat = _project_theta_unchecked(theta_raw.copy(), cfg)
        theta_hat.flags.writeable = False
        theta_raw.flags.writeable = False
        cov.flags.writeable = False
    new_state = AdaptationState(
        theta_hat=theta_hat,
        theta_raw=theta_raw,
        cov=cov,
        filter=state.filter,
        updates=state.updates + 1,
    )
    return new_state, E


def _gradient_step_ideal(
    state: AdaptationState,
    cfg: AdaptationConfig,
    gains: Sequence[float],
    R: NDArray[np.float64],
    w: NDArray[np.float64],
    xdd: NDArray[np.float64],
    g: NDArray[np.float64],
    F_star: NDArray[np.float64],
    dt: float,
) -> tuple[AdaptationState, NDArray[np.float64]] | None:
    """:func:`adaptation_step` of the gradient law on the ideal regressor ``Y(R, w, xdd)``,
    in scalars without forming ``Y``; checked inputs, ``gains`` = ``cfg.gains``.

    ``Y theta = [m (a - g); R (B theta_I)]`` and ``Y^T E = [(a - g).E_f; B^T R^T E_tau]`` with
    the (3, 6) bracket ``B = L(w_dot_B) + [w_B]x L(w_B)`` of the regressor. Returns None (use
    the general path) unless ``theta_raw`` is ``theta_hat`` (one array, as the gradient law
    keeps it after its first update).
    """
    if state.theta_raw is not state.theta_hat:
        return None
    m, t1, t2, t3, t4, t5, t6 = state.theta_hat.tolist()
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
    wx, wy, wz = w.tolist()
    ax, ay, az, dx, dy, dz = xdd.tolist()
    gx, gy, gz = g.tolist()
    fx, fy, fz, nx, ny, nz = F_star.tolist()
    a1 = r00 * wx + r10 * wy + r20 * wz  # R^T w
    a2 = r01 * wx + r11 * wy + r21 * wz
    a3 = r02 * wx + r12 * wy + r22 * wz
    d1 = r00 * dx + r10 * dy + r20 * dz  # R^T w_dot
    d2 = r01 * dx + r11 * dy + r21 * dz
    d3 = r02 * dx + r12 * dy + r22 * dz
    B0 = (d1, d2 - a3 * a1, d3 + a2 * a1, -a3 * a2, a2 * a2 - a3 * a3, a2 * a3)
    B1 = (a3 * a1, d1 + a3 * a2, a3 * a3 - a1 * a1, d2, d3 - a1 * a2, -a1 * a3)
    B2 = (-a2 * a1, a1 * a1 - a2 * a2, d1 - a2 * a3, a1 * a2, d2 + a1 * a3, d3)
    th = (t1, t2, t3, t4, t5, t6)
    # B theta_I (body frame)
    b0 = B0[0] * t1 + B0[1] * t2 + B0[2] * t3 + B0[3] * t4 + B0[4] * t5 + B0[5] * t6
    b1 = B1[0] * t1 + B1[1] * t2 + B1[2] * t3 + B1[3] * t4 + B1[4] * t5 + B1[5] * t6
    b2 = B2[0] * t1 + B2[1] * t2 + B2[2] * t3 + B2[3] * t4 + B2[4] * t5 + B2[5] * t6
    ux, uy, uz = ax - gx, ay - gy, az - gz
    E = [
        m * ux - fx,
        m * uy - fy,
        m * uz - fz,
        r00 * b0 + r01 * b1 + r02 * b2 - nx,
        r10 * b0 + r11 * b1 + r12 * b2 - ny,
        r20 * b0 + r21 * b1 + r22 * b2 - nz,
    ]
    E_arr = np.array(E)
    e_x, e_y, e_z, e_a, e_b, e_c = E
    norm_sq = e_x * e_x + e_y * e_y + e_z * e_z + e_a * e_a + e_b * e_b + e_c * e_c
    if math.sqrt(norm_sq) <= cfg.dead_zone:
        return state, E_arr
    e0 = r00 * E[3] + r10 * E[4] + r20 * E[5]  # R^T E_tau
    e1 = r01 * E[3] + r11 * E[4] + r21 * E[5]
    e2 = r02 * E[3] + r12 * E[4] + r22 * E[5]
    grad = [ux * E[0] + uy * E[1] + uz * E[2]]
    grad += [x * e0 + y * e1 + z * e2 for x, y, z in zip(B0, B1, B2, strict=True)]
    theta = [m, *th]
    stepped = [t - (dt * k) * d for t, k, d in zip(theta, gains, grad, strict=True)]
    theta_new = _project_theta_unchecked(np.array(stepped), cfg)
    theta_new.flags.writeable = False
    cov = state.cov
    if not isinstance(cov, np.ndarray) or cov.flags.writeable:
        cov = _readonly(np.asarray(cov, dtype=np.float64))
    new_state = AdaptationState(
        theta_hat=theta_new,
        theta_raw=theta_new,
        cov=cov,
        filter=state.filter,
        updates=state.updates + 1,
    )
    return new_state, E_arr


def adaptation_step_filtered(
    state: AdaptationState,
    cfg: AdaptationConfig,
    Y1: ArrayLike,
    Yg: ArrayLike,
    F_star: ArrayLike,
    dt: float,
) -> tuple[AdaptationState, NDArray[np.float64]]:
    """Filtered-mode update from the momentum regressor ``Y1``, ``Yg`` and ``F*`` of this sample.

    The first call switches the filter on and applies no update (E = 0); later calls advance the
    filter by ``dt`` and apply :func:`adaptation_step` to its pair. Raises ConfigError unless
    ``cfg.regressor == "filtered"``.
    """
    if cfg.regressor != "filtered":
        raise ConfigError(
            f"regressor: {cfg.regressor!r}, adaptation_step_filtered needs 'filtered'"
        )
    if state.filter is None:
        flt = FilteredRegressor.start(cfg.filter_bandwidth, Y1, Yg, F_star)
        return replace(state, filter=flt), np.zeros(6)
    flt = state.filter.step(Y1, Yg, F_star, dt)
    Y_f, F_f = flt.pair()
    new_state, E = adaptation_step(replace(state, filter=flt), cfg, Y_f, F_f, dt)
    return new_state, E


def _adaptation_step_filtered_unchecked(
    state: AdaptationState,
    cfg: AdaptationConfig,
    Y1: NDArray[np.float64],
    Yg: NDArray[np.float64],
    F_star: NDArray[np.float64],
    dt: float,
    gains: NDArray[np.float64],
) -> tuple[AdaptationState, NDArray[np.float64]]:
    """:func:`adaptation_step_filtered` on checked inputs (``cfg.regressor == "filtered"``).

    ``dt`` is checked here (as by the public path) only once the filter is running.
    """
    if state.filter is None:
        flt = FilteredRegressor.start(cfg.filter_bandwidth, Y1, Yg, F_star)
        return replace(state, filter=flt), np.zeros(6)
    dt = as_finite_scalar("dt", dt, minimum=0.0, strict_minimum=True)
    flt = state.filter._step_unchecked(Y1, Yg, F_star, dt)
    with_filter = AdaptationState(
        theta_hat=state.theta_hat,
        theta_raw=state.theta_raw,
        cov=state.cov,
        filter=flt,
        updates=state.updates,
    )
    Y_f = flt.dY1_f + flt.Yg_f
    F_f = np.array(flt.F_f, dtype=np.float64)
    return _adaptation_step_unchecked(with_filter, cfg, Y_f, F_f, dt, gains)
