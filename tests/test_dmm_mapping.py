"""DMM: one fixed hand-to-gripper transform from the first sample, never re-indexed."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gulim_console.mapping import dmm
from gulim_console.math import quat

vec = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).map(np.array)
unit_q = (
    st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4)
    .map(np.array)
    .filter(lambda q: np.linalg.norm(q) > 0.1)
    .map(quat.normalize)
)


@settings(max_examples=60, deadline=None)
@given(p_r=vec, q_r=unit_q, p_h0=vec, q_h0=unit_q, p_h1=vec, q_h1=unit_q, p_h2=vec, q_h2=unit_q)
def test_transform_is_taken_once_and_never_reindexed(p_r, q_r, p_h0, q_h0, p_h1, q_h1, p_h2, q_h2):
    s = dmm.start(p_r, q_r)
    s = dmm.step(s, True, p_h0, q_h0)
    # The first sample maps onto the robot's pose: no jump.
    assert np.allclose(s.p_target_m, p_r, atol=1e-9)
    assert quat.angle_between(s.q_target_wxyz, q_r) < 1e-6
    s = dmm.step(s, False, p_h1, q_h1)  # released, hand moved
    s = dmm.step(s, True, p_h2, q_h2)  # re-engaged: no new offset
    assert np.allclose(s.p_target_m - p_h2, p_r - p_h0, atol=1e-9)
    expected = quat.multiply(quat.multiply(q_h2, quat.inverse(q_h0)), q_r)
    assert quat.angle_between(s.q_target_wxyz, expected) < 1e-6


def test_released_dmm_holds() -> None:
    s = dmm.step(
        dmm.start(np.zeros(3), np.array([1.0, 0, 0, 0])),
        True,
        np.zeros(3),
        np.array([1.0, 0, 0, 0]),
    )
    s = dmm.step(s, True, np.array([0.1, 0, 0]), np.array([1.0, 0, 0, 0]))
    held = s.p_target_m.copy()
    s = dmm.step(s, False, np.array([0.5, 0, 0]), np.array([1.0, 0, 0, 0]))
    assert np.allclose(s.p_target_m, held) and not s.engaged
