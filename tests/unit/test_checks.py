"""model.checks.all_finite against numpy's entry-by-entry isfinite."""

from __future__ import annotations

import numpy as np
import pytest
from coop_stewart_sim.model.checks import all_finite


@pytest.mark.unit
def test_all_finite_equals_isfinite_all_on_every_kind_of_entry() -> None:
    rng = np.random.default_rng(11)
    specials = [np.nan, np.inf, -np.inf, 1e200, -1e200, 1.7e308, 5e-324, 0.0, -0.0]
    cases = [np.zeros(0), np.zeros((0, 6)), np.full(3, 1.7e308)]  # empty; squares overflow
    for _ in range(400):
        shape = [(6,), (2, 6), (4, 3, 3), (1,)][int(rng.integers(4))]
        a = rng.normal(scale=10.0 ** rng.integers(-3, 4), size=shape)
        for _ in range(int(rng.integers(0, 3))):
            a.reshape(-1)[rng.integers(a.size)] = specials[rng.integers(len(specials))]
        cases.append(a)
    kinds = set()
    for a in cases:
        expected = bool(np.isfinite(a).all())
        assert all_finite(a) is expected, a
        kinds.add((expected, bool(np.isfinite(a.reshape(-1).dot(a.reshape(-1))))))
    # the cases reach every branch: finite (quick), not finite, finite with an overflowing sum
    assert kinds == {(True, True), (False, False), (True, False)}
