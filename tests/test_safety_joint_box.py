"""The compiled joint box computes exactly what composing the limit modules computes.

The limits are defined by ``joint_limit``, ``step_limit``, ``velocity_limit`` and
``acceleration_limit`` (numpy, documented there); ``joint_box`` is their composition in
``filter.apply``'s order, compiled. Here the composition is written out with those modules
and held to the kernel bit for bit, on any state, goal and limits.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from gulim_console.safety import (
    acceleration_limit,
    joint_box,
    joint_limit,
    step_limit,
    velocity_limit,
)
from gulim_console.safety.codes import SafetyCode

vec = st.lists(st.floats(-3.5, 3.5), min_size=7, max_size=7).map(np.array)
speeds = st.lists(st.floats(0.0, 3.0), min_size=7, max_size=7).map(np.array)


def reference(q, v_prev, goal, q_lo, q_hi, v_max, a_max, dt, max_rel, halt):
    """The joint box with the limit modules, as ``filter.apply`` composed them."""
    flags = SafetyCode.NONE
    clamped = joint_limit.clamp(goal, q_lo, q_hi)
    if (clamped != goal).any():
        flags |= SafetyCode.JOINT_POSITION_LIMIT
    goal, jumped = step_limit.clamp(q, clamped, max_rel)
    if jumped:
        flags |= SafetyCode.STEP_CLAMP
    if halt:
        v = np.zeros(7)
    else:
        e = goal - q
        v_stop = a_max * (np.sqrt(dt * dt + 2.0 * np.abs(e) / a_max) - dt)
        v = np.sign(e) * np.minimum(np.abs(e) / dt, v_stop)
    box_lo, box_hi = velocity_limit.bounds(v_max)
    a_lo, a_hi = acceleration_limit.bounds(v_prev, a_max, dt)
    b_lo, b_hi = joint_limit.braking_velocity_bounds(q, q_lo, q_hi, a_max, dt)
    if ((v < box_lo) | (v > box_hi)).any():
        flags |= SafetyCode.JOINT_VELOCITY_LIMIT
    v = np.clip(v, box_lo, box_hi)
    if ((v < a_lo) | (v > a_hi)).any():
        flags |= SafetyCode.JOINT_ACCELERATION_LIMIT
    va_lo, va_hi = np.maximum(box_lo, a_lo), np.minimum(box_hi, a_hi)
    lo, hi = np.maximum(va_lo, b_lo), np.minimum(va_hi, b_hi)
    v = np.clip(v, va_lo, va_hi)
    if ((v < b_lo) | (v > b_hi)).any():
        flags |= SafetyCode.JOINT_POSITION_LIMIT
    keep = (np.maximum(box_lo, b_lo), np.minimum(box_hi, b_hi))
    return np.clip(v, lo, hi), lo, hi, keep, flags


@given(
    q=vec, v_prev=vec, goal=vec, low=st.lists(st.floats(-3.0, 0.0), min_size=7, max_size=7),
    width=st.lists(st.floats(0.0, 6.0), min_size=7, max_size=7), v_max=speeds,
    a_max=st.floats(0.1, 50.0), dt=st.floats(1e-4, 0.02), max_rel=st.floats(0.0, 1.0),
    halt=st.booleans(),
)  # fmt: skip
def test_the_compiled_box_equals_the_limit_modules_composed(
    q, v_prev, goal, low, width, v_max, a_max, dt, max_rel, halt
) -> None:
    q_lo = np.array(low)
    q_hi = q_lo + np.array(width)
    got = joint_box.Box(
        *joint_box.box(q, v_prev, goal, q_lo, q_hi, v_max, a_max, dt, max_rel, halt)
    )
    v, lo, hi, (keep_lo, keep_hi), flags = reference(
        q, v_prev, goal, q_lo, q_hi, v_max, a_max, dt, max_rel, halt
    )
    np.testing.assert_array_equal(got.v_rad_s, v)
    np.testing.assert_array_equal(got.lo, lo)
    np.testing.assert_array_equal(got.hi, hi)
    np.testing.assert_array_equal(got.keep_lo, keep_lo)
    np.testing.assert_array_equal(got.keep_hi, keep_hi)
    assert SafetyCode(got.flags) == flags


@given(q=vec, v=vec, low=st.lists(st.floats(-3.0, 0.0), min_size=7, max_size=7),
       width=st.lists(st.floats(0.0, 6.0), min_size=7, max_size=7), v_max=speeds,
       dt=st.floats(1e-4, 0.02), s=st.floats(0.0, 1.0))  # fmt: skip
def test_rebox_and_finish_are_the_clips_they_stand_for(q, v, low, width, v_max, dt, s) -> None:
    q_lo = np.array(low)
    q_hi = q_lo + np.array(width)
    lo, hi = -v_max, v_max
    np.testing.assert_array_equal(joint_box.rebox(v, s, lo, hi), np.clip(s * v, lo, hi))
    q_next, v_next = joint_box.finish(q, v, lo, hi, q_lo, q_hi, dt)
    want = np.clip(q + np.clip(v, lo, hi) * dt, np.minimum(q, q_lo), np.maximum(q, q_hi))
    np.testing.assert_array_equal(q_next, want)
    np.testing.assert_array_equal(v_next, (want - q) / dt)


@given(q=vec, v_prev=vec, goal=vec)
def test_at_rest_on_goal_means_still_on_the_goal_and_inside(q, v_prev, goal) -> None:
    q_lo, q_hi = np.full(7, -3.0), np.full(7, 3.0)
    for vp, g in ((v_prev, goal), (np.zeros(7), goal), (np.zeros(7), q.copy()), (v_prev, q)):
        want = not vp.any() and (g == q).all() and (q >= q_lo).all() and (q <= q_hi).all()
        assert joint_box.at_rest_on_goal(q, vp, g, q_lo, q_hi) == want
