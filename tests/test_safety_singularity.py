"""The condition number's compiled eigen-solve (safety/singularity.py) on known spectra."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gulim_console.safety import singularity


@settings(max_examples=300, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.integers(6, 9),
    st.floats(0.0, 6.0),
    st.floats(-3.0, 3.0),
)
def test_condition_number_is_the_ratio_of_the_singular_values_it_was_built_with(
    seed: int, n: int, log10_kappa: float, log10_scale: float
) -> None:
    # J = U diag(s) Vᵀ with chosen singular values: kappa is known exactly, at any scale
    # and however the spectrum is spread between its ends.
    rng = np.random.default_rng(seed)
    U = np.linalg.qr(rng.normal(size=(6, 6)))[0]
    V = np.linalg.qr(rng.normal(size=(n, n)))[0][:, :6]
    s = 10.0**log10_scale * np.concatenate(
        ([1.0], 10.0 ** -rng.uniform(0.0, log10_kappa, 4), [10.0**-log10_kappa])
    )
    J = U @ np.diag(s) @ V.T
    kappa = 10.0**log10_kappa
    got = singularity.condition_number(J)
    if kappa < 1e4:
        assert got == pytest.approx(kappa, rel=1e-8)
    else:  # squaring loses digits up there; the answer must still be "far past hard"
        assert got == pytest.approx(kappa, rel=1e-3)


def test_condition_number_of_a_diagonal_is_its_extremes_and_of_a_zero_row_infinite() -> None:
    J = np.zeros((6, 7))
    J[np.arange(6), np.arange(6)] = [3.0, 0.5, 2.0, 1.0, 0.25, 4.0]
    assert singularity.condition_number(J) == pytest.approx(16.0, rel=1e-14)
    J[2] = 0.0
    assert singularity.condition_number(J) == math.inf
    J[2, 2] = math.inf
    assert singularity.condition_number(J) == math.inf
