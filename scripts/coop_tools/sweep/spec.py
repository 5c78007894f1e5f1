"""Sweep specification: a YAML file that names a base scenario, the laws, the duration, grid axes
and Monte Carlo draws over scenario keys, and the metrics to collect.

::

    name: gains
    base: paper                  # scenario name, or a path relative to this file
    laws: [paper, distributed]
    duration_s: 4.0              # optional: the base scenario's otherwise
    overrides:                   # optional: applied to every case before the axes and draws
      control.adaptation.gains: [0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02]
    grid:                        # axes: every combination of the values (dotted scenario keys;
      control.lambda_rad_s: [5.0, 10.0, 20.0]         # list entries by index: platforms.0.x)
      control.internal_gain_K_f: [5.0, 20.0]
    monte_carlo:                 # optional: `cases` draws per grid point, seeded
      cases: 200
      seed: 2026
      draws:                     # a draw name -> one distribution; `keys` (default: the name)
        payload:                 # are the scenario keys it sets
          keys: [object.mass_kg, object.inertia_O_kg_m2]
          scale_uniform: [0.8, 1.2]
    metrics: [tracking.pos_err_rms_last5s_m, estimate.mass_err_final_rel]

Distributions: ``uniform: [low, high]``, ``normal: [mean, std]``, ``scale_uniform: [low, high]``
(a factor on the key's value in the case without the draw; one factor for all its keys),
``ball: R`` (adds to a 3-vector key a vector drawn uniformly in the ball of radius R),
``integers: [low, high]`` (``low <= n < high``), ``choice: [a, b, ...]``.

Each Monte Carlo case ``i`` draws from its own stream ``default_rng([seed, i])``: adding cases
leaves the earlier ones unchanged, and every law and grid point sees the same draws.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from coop_stewart_sim.scenario import ScenarioError, resolve_scenario_path
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

__all__ = [
    "DEFAULT_METRICS",
    "Distribution",
    "MonteCarlo",
    "SpecError",
    "SweepSpec",
    "load_spec",
]

#: What the table holds when a spec names no metrics.
DEFAULT_METRICS = (
    "tracking.pos_err_final_m",
    "tracking.pos_err_rms_last5s_m",
    "tracking.ori_err_rms_last5s_rad",
    "internal_wrench.force_max_last5s_N",
    "estimate.mass_err_final_rel",
    "legs.force_abs_max_N",
    "legs.stroke_margin_min_m",
)
#: Upper bound on the cases one spec expands to.
MAX_CASES = 100_000
LAWS = ("paper", "distributed")
DISTRIBUTIONS = ("uniform", "normal", "scale_uniform", "ball", "integers", "choice")

Name = Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]{1,64}$")]
Key = Annotated[str, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z0-9_]+)*$", max_length=200)]
FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]


class SpecError(ValueError):
    """A sweep specification (or one of its cases) is invalid; the message names the key."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, allow_inf_nan=False)


class Distribution(_Strict):
    """Exactly one of :data:`DISTRIBUTIONS`, and the scenario keys it sets."""

    keys: tuple[Key, ...] | None = None
    uniform: tuple[FiniteFloat, FiniteFloat] | None = None
    normal: tuple[FiniteFloat, Annotated[float, Field(ge=0.0, allow_inf_nan=False)]] | None = None
    scale_uniform: tuple[FiniteFloat, FiniteFloat] | None = None
    ball: Annotated[float, Field(gt=0.0, allow_inf_nan=False)] | None = None
    integers: tuple[int, int] | None = None
    choice: Annotated[tuple[Any, ...], Field(min_length=1)] | None = None

    @model_validator(mode="after")
    def _one(self) -> Distribution:
        given = [k for k in DISTRIBUTIONS if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"a draw needs exactly one of {list(DISTRIBUTIONS)}, got {given}")
        for pair in ("uniform", "scale_uniform", "integers"):
            lo_hi = getattr(self, pair)
            if lo_hi is not None and not lo_hi[0] < lo_hi[1]:
                raise ValueError(f"{pair}: needs low < high, got {list(lo_hi)}")
        if self.keys is not None and len(self.keys) == 0:
            raise ValueError("keys: needs at least one scenario key")
        return self

    @property
    def kind(self) -> str:
        return next(k for k in DISTRIBUTIONS if getattr(self, k) is not None)


class MonteCarlo(_Strict):
    cases: Annotated[int, Field(ge=1, le=MAX_CASES)]
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)]
    draws: dict[Key, Distribution]

    @model_validator(mode="after")
    def _some(self) -> MonteCarlo:
        if not self.draws:
            raise ValueError("draws: needs at least one draw")
        return self


class SweepSpec(_Strict):
    """A whole study. ``base`` is kept as written; :attr:`base_path` is resolved."""

    name: Name
    description: str = ""
    base: Annotated[str, Field(min_length=1)]
    laws: Annotated[tuple[Literal["paper", "distributed"], ...], Field(min_length=1)] = ("paper",)
    duration_s: Annotated[float, Field(gt=0.0, le=3600.0)] | None = None
    overrides: dict[Key, Any] = Field(default_factory=dict)
    grid: dict[Key, Annotated[tuple[Any, ...], Field(min_length=1)]] = Field(default_factory=dict)
    monte_carlo: MonteCarlo | None = None
    metrics: Annotated[tuple[Key, ...], Field(min_length=1)] = DEFAULT_METRICS
    #: resolved path of the base scenario (set by :func:`load_spec`)
    base_path: Path | None = None

    @model_validator(mode="after")
    def _check(self) -> SweepSpec:
        if len(set(self.laws)) != len(self.laws):
            raise ValueError(f"laws: each law once, got {list(self.laws)}")
        if len(set(self.metrics)) != len(self.metrics):
            raise ValueError("metrics: a metric is named twice")
        for key, values in self.grid.items():
            if len(set(map(repr, values))) != len(values):
                raise ValueError(f"grid.{key}: a value is given twice")
        reserved = {"duration_s", "control.law"}
        for where, keys in (("grid", self.grid), ("overrides", self.overrides)):
            for key in keys:
                if key in reserved:
                    raise ValueError(f"{where}.{key}: set it with the spec's laws / duration_s")
        if self.monte_carlo is not None:
            grid_keys = set(self.grid)
            for name, dist in self.monte_carlo.draws.items():
                for key in dist.keys or (name,):
                    if key in reserved or key in grid_keys:
                        raise ValueError(
                            f"monte_carlo.draws.{name}: key {key} is also "
                            + ("a grid axis" if key in grid_keys else "set by laws / duration_s")
                        )
        n = self.n_cases
        if n > MAX_CASES:
            raise ValueError(f"the spec expands to {n} cases, more than the limit {MAX_CASES}")
        return self

    @property
    def n_cases(self) -> int:
        n = len(self.laws) * (self.monte_carlo.cases if self.monte_carlo else 1)
        for values in self.grid.values():
            n *= len(values)
        return n

    @property
    def axes(self) -> tuple[str, ...]:
        return tuple(self.grid)

    @property
    def draw_names(self) -> tuple[str, ...]:
        return tuple(self.monte_carlo.draws) if self.monte_carlo else ()


def _format(err: ValidationError, source: str) -> str:
    parts = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "(top level)"
        shown = repr(e.get("input"))
        parts.append(f"{loc}: {e['msg']} (got {shown[:77] + '...' if len(shown) > 80 else shown})")
    return f"sweep spec {source}: " + "; ".join(parts)


def _lists_to_tuples(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _lists_to_tuples(v) for k, v in x.items()}
    if isinstance(x, list):
        return tuple(_lists_to_tuples(v) for v in x)
    return x


def load_spec(path: Path | str) -> SweepSpec:
    """Read and validate a sweep spec; the base scenario must exist (not yet validated).

    Overrides, grid values and draw choices keep their YAML lists (scenario values).

    Raises:
        SpecError: unreadable file, malformed YAML, unknown key, bad value, unknown base.
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f"sweep spec {path}: cannot read: {exc}") from None
    except yaml.YAMLError as exc:
        raise SpecError(f"sweep spec {path}: malformed YAML: {exc}") from None
    if not isinstance(data, dict):
        raise SpecError(f"sweep spec {path}: top level must be a mapping")
    if "base_path" in data:
        raise SpecError(f"sweep spec {path}: base_path: not a spec key (use base)")
    # Scenario values stay lists (the scenario loader wants YAML-shaped data); the spec's own
    # lists become tuples for the strict schema.
    values = {k: data.pop(k) for k in ("overrides",) if k in data}
    if isinstance(data.get("grid"), dict):
        data["grid"] = {k: tuple(v) if isinstance(v, list) else v for k, v in data["grid"].items()}
    data = _lists_to_tuples(data)
    data.update(values)
    try:
        spec = SweepSpec.model_validate(data)
    except ValidationError as exc:
        raise SpecError(_format(exc, str(path))) from None
    base = Path(spec.base)
    if not base.is_absolute() and base.suffix in (".yaml", ".yml"):
        base = path.parent / base
    try:
        base_path = resolve_scenario_path(base if base.suffix else spec.base)
    except ScenarioError as exc:
        raise SpecError(f"sweep spec {path}: base: {exc}") from None
    return spec.model_copy(update={"base_path": base_path})
