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


def test_kernel_arg_passes_only_writeable_c_contiguous_float64_through() -> None:
    """``model._kernels.arg``: the array itself when the kernels can take it as it is, else a
    writeable C-contiguous float64 copy with the same values (never a view of the input)."""
    from coop_stewart_sim.model import _kernels as kn

    ro = np.arange(6.0)
    ro.flags.writeable = False
    raw = bytearray(8 * 7)
    unaligned = np.frombuffer(memoryview(raw)[1:49], dtype=np.float64)  # writeable, odd address
    same = [np.zeros(6), np.ones((3, 3)), np.arange(4.0) + 1.0, np.eye(3)[1:]]
    copied = [
        ro, np.eye(3)[:, 0], np.arange(6, dtype=np.float32), np.arange(3.0).astype(">f8"),
        [1.0, 2.0], 3.0, np.asfortranarray(np.ones((3, 2))), unaligned,
    ]  # fmt: skip
    for a in same:
        assert kn.arg(a) is a
    for a in copied:
        out = kn.arg(a)
        assert out is not a and not np.shares_memory(out, np.asarray(a))
        assert out.dtype == np.float64 and out.flags.c_contiguous and out.flags.writeable
        assert np.array_equal(out, np.asarray(a, dtype=np.float64))
