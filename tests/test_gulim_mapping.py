"""GuLiM incremental mapping (eqs. 3–6), property-tested."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gulim_console.mapping import gulim
from gulim_console.math import quat

pos = arrays(np.float64, 3, elements=st.floats(-2.0, 2.0))
raw_q = arrays(np.float64, 4, elements=st.floats(-1.0, 1.0)).filter(
    lambda q: np.linalg.norm(q) > 0.1
)


def same_rotation(a: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> bool:
    return abs(abs(float(np.dot(quat.normalize(a), quat.normalize(b)))) - 1.0) < tol


@given(p_r=pos, q_r=raw_q, p_h=pos, q_h=raw_q)
def test_engaging_clutch_does_not_move_robot(p_r, q_r, p_h, q_h) -> None:
    s = gulim.step(gulim.start(p_r, q_r), True, p_h, q_h)
    assert s.engaged
    np.testing.assert_allclose(s.p_target_m, p_r)
    assert same_rotation(s.q_target_wxyz, q_r)


@given(p_r=pos, q_r=raw_q, p_h0=pos, q_h0=raw_q, p_h1=pos, q_h1=raw_q)
def test_engaged_displacement_and_rotation_follow_eqs_5_and_6_in_world_axes(
    p_r, q_r, p_h0, q_h0, p_h1, q_h1
) -> None:
    s = gulim.step(gulim.start(p_r, q_r), True, p_h0, q_h0)
    s = gulim.step(s, True, p_h1, q_h1)
    np.testing.assert_allclose(s.p_target_m - p_r, p_h1 - p_h0, atol=1e-12)
    # The hand's turn since the engage, in world axes, applied to the gripper in world axes.
    turn = quat.multiply(quat.normalize(q_h1), quat.inverse(quat.normalize(q_h0)))
    assert same_rotation(s.q_target_wxyz, quat.multiply(turn, quat.normalize(q_r)))


@given(p_r=pos, q_r=raw_q, p_h0=pos, q_h0=raw_q, p_h1=pos, q_h1=raw_q, p_h2=pos, q_h2=raw_q)
def test_releasing_holds_the_target(p_r, q_r, p_h0, q_h0, p_h1, q_h1, p_h2, q_h2) -> None:
    s = gulim.step(gulim.start(p_r, q_r), True, p_h0, q_h0)
    s = gulim.step(s, True, p_h1, q_h1)
    held_p, held_q = s.p_target_m.copy(), s.q_target_wxyz.copy()
    s = gulim.step(s, False, p_h2, q_h2)
    s = gulim.step(s, False, p_h0, q_h1)
    assert not s.engaged
    np.testing.assert_allclose(s.p_target_m, held_p)
    np.testing.assert_allclose(s.q_target_wxyz, held_q)


@given(p_r=pos, q_r=raw_q, p_h0=pos, q_h0=raw_q, p_h1=pos, q_h1=raw_q, p_h2=pos, q_h2=raw_q)
def test_reengaging_from_any_pose_causes_no_jump(
    p_r, q_r, p_h0, q_h0, p_h1, q_h1, p_h2, q_h2
) -> None:
    s = gulim.step(gulim.start(p_r, q_r), True, p_h0, q_h0)
    s = gulim.step(s, True, p_h1, q_h1)
    s = gulim.step(s, False, p_h1, q_h1)
    before_p, before_q = s.p_target_m.copy(), s.q_target_wxyz.copy()
    s = gulim.step(s, True, p_h2, q_h2)  # the operator re-indexed to a new pose
    np.testing.assert_allclose(s.p_target_m, before_p)
    assert same_rotation(s.q_target_wxyz, before_q)
    assert s.engage_count == 2


@given(p_r=pos, q_r=raw_q, p_h=pos, q_h=raw_q, other=st.lists(st.tuples(pos, raw_q), max_size=5))
def test_the_two_arms_never_influence_each_other(p_r, q_r, p_h, q_h, other) -> None:
    right = gulim.step(gulim.start(p_r, q_r), True, p_h, q_h)
    left = gulim.start(-p_r, q_r)
    for p, q in other:
        left = gulim.step(left, True, p, q)
    right2 = gulim.step(right, True, p_h + 0.1, q_h)
    right_alone = gulim.step(
        gulim.step(gulim.start(p_r, q_r), True, p_h, q_h), True, p_h + 0.1, q_h
    )
    np.testing.assert_array_equal(right2.p_target_m, right_alone.p_target_m)
    np.testing.assert_array_equal(right2.q_target_wxyz, right_alone.q_target_wxyz)
