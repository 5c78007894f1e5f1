"""Exceptions of the plant model (``coop_stewart_sim.model``).

Every exception subclasses :class:`ModelError`, which subclasses :class:`ValueError`, so callers
that only care about "bad numbers" can catch ``ValueError``. Messages always state the offending
value and the limit it broke.
"""

from __future__ import annotations

__all__ = ["ForwardKinematicsError", "InfeasiblePoseError", "ModelError", "PathError"]


class ModelError(ValueError):
    """A model, state or input is invalid (wrong shape, not finite, out of its physical range)."""


class PathError(ModelError):
    """A desired path (:mod:`.trajectory`) is invalid; the message names the key and the value."""


class InfeasiblePoseError(ModelError):
    """A platform pose violates a workspace limit.

    Attributes:
        limit_name: which limit, e.g. ``"leg 3 stroke"``, ``"leg 0 base cone"``, ``"cond(H)"``.
        value: the value that broke it (SI units: m, rad, or dimensionless for cond(H)).
        limit: the limit (same unit as ``value``).
        platform: name of the platform model, or ``""``.
    """

    def __init__(self, limit_name: str, value: float, limit: float, *, platform: str = "") -> None:
        self.limit_name = limit_name
        self.value = float(value)
        self.limit = float(limit)
        self.platform = platform
        where = f"platform {platform!r}: " if platform else ""
        super().__init__(f"{where}{limit_name} = {self.value:.6g} violates limit {self.limit:.6g}")

    def __reduce__(self) -> tuple[object, ...]:
        return (_rebuild_infeasible, (self.limit_name, self.value, self.limit, self.platform))


class ForwardKinematicsError(ModelError):
    """Newton iteration of the forward kinematics did not converge.

    Attributes:
        iterations: iterations performed.
        residual: final max-norm of the leg-length residual [m].
        tolerance: requested tolerance [m].
    """

    def __init__(
        self, iterations: int, residual: float, tolerance: float, reason: str = ""
    ) -> None:
        self.iterations = int(iterations)
        self.residual = float(residual)
        self.tolerance = float(tolerance)
        tail = f" ({reason})" if reason else ""
        super().__init__(
            f"forward kinematics did not converge after {self.iterations} iterations: "
            f"residual {self.residual:.3e} m > tolerance {self.tolerance:.3e} m{tail}"
        )

    def __reduce__(self) -> tuple[object, ...]:
        return (ForwardKinematicsError, (self.iterations, self.residual, self.tolerance))


def _rebuild_infeasible(
    limit_name: str, value: float, limit: float, platform: str
) -> InfeasiblePoseError:
    return InfeasiblePoseError(limit_name, value, limit, platform=platform)
