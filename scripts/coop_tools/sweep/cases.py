"""Expansion of a sweep spec into cases, each validated by the scenario schema.

A case is one scenario (the base with the spec's overrides, one grid point, one Monte Carlo draw,
the law as ``control.law`` and the duration as ``duration_s``) plus the parameters that made it.
Its id is the hash of that expanded scenario (:func:`case_id`): the same physics, gains, law and
duration give the same id whatever the spec's name, the order of its axes or the case's index,
which is what lets a rerun skip finished cases.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
from dataclasses import dataclass
from typing import Any

import numpy as np
from coop_stewart_sim.scenario import (
    Scenario,
    ScenarioError,
    load_scenario_data,
    scenario_from_data,
)

from coop_tools.sweep.spec import Distribution, SpecError, SweepSpec

__all__ = ["Case", "apply_key", "case_id", "expand", "get_key"]

#: Scenario fields left out of the case id (labels, not physics).
_ID_EXCLUDED = ("name", "description")
_ID_HEX = 16


@dataclass(frozen=True)
class Case:
    """One run of a sweep. ``scenario_json`` is the expanded scenario (sorted JSON)."""

    index: int
    case_id: str
    law: str
    params: dict[str, Any]
    scenario_json: str

    @property
    def label(self) -> str:
        shown = ", ".join(f"{k}={_short(v)}" for k, v in self.params.items())
        return f"case {self.index} ({self.case_id}: law={self.law}" + (
            f", {shown})" if shown else ")"
        )


def _short(v: Any) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def case_id(scn: Scenario) -> str:
    """Hash (hex, 16 digits of SHA-256) of the expanded scenario without its name/description."""
    data = scn.model_dump(mode="json")
    for k in _ID_EXCLUDED:
        data.pop(k, None)
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:_ID_HEX]


def _walk(data: Any, key: str) -> tuple[Any, str | int]:
    """The container holding dotted ``key`` and the last part (an index for lists)."""
    node = data
    parts = key.split(".")
    path = ""
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        where = f"{path}.{part}" if path else part
        if isinstance(node, dict):
            if part not in node:
                raise KeyError(f"no key {part!r}" + (f" in {path}" if path else ""))
            sel: str | int = part
        elif isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise KeyError(f"{path} has {len(node)} entries, no entry {part!r}")
            sel = int(part)
        else:
            raise KeyError(f"{path} is {node!r}, not a mapping or a list (no {part!r})")
        if last:
            return node, sel
        node = node[sel]
        path = where
    raise KeyError("empty key")  # pragma: no cover - split never gives an empty list


def apply_key(data: dict[str, Any], key: str, value: Any) -> None:
    """Set dotted ``key`` (list entries by index) in a full scenario mapping.

    Raises:
        KeyError: the key does not exist in the scenario (message names the missing part).
    """
    node, sel = _walk(data, key)
    node[sel] = _plain(value)


def get_key(data: dict[str, Any], key: str) -> Any:
    """The value at dotted ``key``. Raises: KeyError as :func:`apply_key`."""
    node, sel = _walk(data, key)
    return node[sel]


def _plain(value: Any) -> Any:
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, np.generic):
        return value.item()
    return value


def _scaled(value: Any, factor: float, key: str) -> Any:
    if isinstance(value, bool) or value is None:
        raise SpecError(f"scale_uniform on {key}: its value {value!r} is not a number")
    if isinstance(value, int | float):
        return float(value) * factor
    if isinstance(value, list):
        return [_scaled(v, factor, key) for v in value]
    raise SpecError(f"scale_uniform on {key}: its value {value!r} is not a number")


def _draw(
    name: str, dist: Distribution, rng: np.random.Generator, data: dict[str, Any]
) -> dict[str, Any]:
    """Apply one draw to ``data``; returns the table columns it makes."""
    keys = dist.keys or (name,)
    kind = dist.kind
    if kind == "uniform":
        lo, hi = dist.uniform  # type: ignore[misc]
        value: Any = float(rng.uniform(lo, hi))
    elif kind == "normal":
        mean, std = dist.normal  # type: ignore[misc]
        value = float(rng.normal(mean, std))
    elif kind == "integers":
        lo_i, hi_i = dist.integers  # type: ignore[misc]
        value = int(rng.integers(lo_i, hi_i))
    elif kind == "choice":
        options = dist.choice or ()
        value = _plain(options[int(rng.integers(len(options)))])
    elif kind == "scale_uniform":
        lo, hi = dist.scale_uniform  # type: ignore[misc]
        factor = float(rng.uniform(lo, hi))
        for key in keys:
            apply_key(data, key, _scaled(get_key(data, key), factor, key))
        return {name: factor}
    else:  # ball
        radius = float(dist.ball)  # type: ignore[arg-type]
        direction = rng.normal(size=3)
        offset = direction / np.linalg.norm(direction) * radius * float(rng.uniform()) ** (1 / 3)
        for key in keys:
            base = get_key(data, key)
            if not (isinstance(base, list) and len(base) == 3):
                raise SpecError(f"ball on {key}: needs a 3-vector, the value is {base!r}")
            apply_key(data, key, [float(b) + float(o) for b, o in zip(base, offset, strict=True)])
        cols = {name: float(np.linalg.norm(offset))}
        cols.update({f"{name}.{ax}": float(o) for ax, o in zip("xyz", offset, strict=True)})
        return cols
    for key in keys:
        apply_key(data, key, value)
    return {name: value}


def _column_value(v: Any) -> Any:
    """A parameter as a table cell: scalars as they are, anything else as JSON text."""
    if isinstance(v, bool | int | float | str):
        return v
    return json.dumps(_plain(v))


def expand(spec: SweepSpec) -> list[Case]:
    """Every case of ``spec``, in order (grid points, then draws, then laws), validated.

    Raises:
        SpecError: the base scenario is invalid, or a case has a key the scenario does not have
            or a value the schema rejects; the message names the case and the key.
    """
    assert spec.base_path is not None, "load the spec with load_spec()"
    try:
        base_scn = scenario_from_data(load_scenario_data(spec.base_path), source=str(spec.base))
    except ScenarioError as exc:
        raise SpecError(f"sweep {spec.name}: base: {exc}") from None
    base = base_scn.model_dump(mode="json")
    if spec.duration_s is not None:
        base["duration_s"] = spec.duration_s
    for key, value in spec.overrides.items():
        try:
            apply_key(base, key, value)
        except KeyError as exc:
            raise SpecError(f"sweep {spec.name}: overrides.{key}: {exc.args[0]}") from None
    axes = spec.axes
    mc = spec.monte_carlo
    cases: list[Case] = []
    index = 0
    for point in itertools.product(*(spec.grid[a] for a in axes)):
        for draw in range(mc.cases if mc else 1):
            for law in spec.laws:
                data = copy.deepcopy(base)
                params: dict[str, Any] = {}
                label = f"case {index} (law={law}" + "".join(
                    f", {a}={_short(v)}" for a, v in zip(axes, point, strict=True)
                )
                label += f", draw {draw})" if mc else ")"
                where = f"sweep {spec.name}: {label}"
                for axis, value in zip(axes, point, strict=True):
                    try:
                        apply_key(data, axis, value)
                    except KeyError as exc:
                        raise SpecError(f"{where}: grid.{axis}: {exc.args[0]}") from None
                    params[axis] = _column_value(value)
                if mc is not None:
                    rng = np.random.default_rng([mc.seed, draw])
                    params["draw"] = draw
                    for name, dist in mc.draws.items():
                        try:
                            params.update(_draw(name, dist, rng, data))
                        except KeyError as exc:
                            raise SpecError(
                                f"{where}: monte_carlo.draws.{name}: {exc.args[0]}"
                            ) from None
                        except SpecError as exc:
                            raise SpecError(f"{where}: {exc}") from None
                data["control"]["law"] = law
                try:
                    scn = scenario_from_data(data, source=f"of sweep {spec.name}, {label}")
                    _reject_kills(scn)
                except ScenarioError as exc:
                    raise SpecError(str(exc)) from None
                text = json.dumps(scn.model_dump(mode="json"), sort_keys=True, allow_nan=False)
                # Two cases with the same scenario (a repeated choice) share one id and result.
                cases.append(Case(index, case_id(scn), law, params, text))
                index += 1
    return cases


def _reject_kills(scn: Scenario) -> None:
    from coop_tools.sim import reject_node_kills

    reject_node_kills(scn)
