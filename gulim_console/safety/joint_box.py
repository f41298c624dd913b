"""The safety filter's joint-space arithmetic, compiled: a few calls a step instead of ~60.

On (7,) arrays every numpy call costs about a microsecond of dispatch, more than its
arithmetic; the filter's joint box made some 60 of them per arm and cycle. Here the same
arithmetic runs as one loop over the joints, compiled by numba (``cache=True``: compiled
once per machine, then loaded from the cache). The limits themselves are defined, and
documented, by ``joint_limit``, ``step_limit``, ``velocity_limit`` and
``acceleration_limit``; these kernels compute exactly what composing those functions
computes (a property test holds them to it, bit for bit), in the order ``filter.apply``
documents.

Every input is finite here (``filter.apply`` replaces a non-finite goal first; its state
is finite by construction), so Python's ``min``/``max`` and numpy's ``minimum``/``maximum``
agree.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import types

from gulim_console.jit import kernel
from gulim_console.math.quat import F64
from gulim_console.safety.codes import SafetyCode

_POSITION = int(SafetyCode.JOINT_POSITION_LIMIT)
_STEP = int(SafetyCode.STEP_CLAMP)
_VELOCITY = int(SafetyCode.JOINT_VELOCITY_LIMIT)
_ACCELERATION = int(SafetyCode.JOINT_ACCELERATION_LIMIT)

# Signatures given (see ``jit``): compiled or loaded from the cache at import.
_V = types.float64[:]
_F = types.float64


class Box(NamedTuple):
    """One step's joint-space box (``box``'s result)."""

    v_rad_s: F64
    """The wanted velocity, boxed, shape (7,) [rad/s]."""
    lo: F64
    """Lower velocity bound of every joint limit together, shape (7,) [rad/s]."""
    hi: F64
    """Upper velocity bound of every joint limit together, shape (7,) [rad/s]."""
    keep_lo: F64
    """Lower bound of the position and speed limits alone (they win over acceleration)."""
    keep_hi: F64
    """Upper bound of the position and speed limits alone."""
    flags: int
    """``SafetyCode`` bits of the limits that acted."""


@kernel(types.boolean(_V, _V, _V, _V, _V))
def at_rest_on_goal(q: F64, v_prev: F64, goal: F64, q_lo: F64, q_hi: F64) -> bool:
    """Standing still, on ``goal``, inside ``[q_lo, q_hi]``: no bound can move the arm."""
    for i in range(q.shape[0]):
        if v_prev[i] != 0.0 or goal[i] != q[i] or q[i] < q_lo[i] or q[i] > q_hi[i]:
            return False
    return True


@kernel(
    types.Tuple((_V, _V, _V, _V, _V, types.int64))(
        _V, _V, _V, _V, _V, _V, _F, _F, _F, types.boolean
    )
)
def box(
    q: F64,
    v_prev: F64,
    goal: F64,
    q_lo: F64,
    q_hi: F64,
    v_max: F64,
    a_max: float,
    dt: float,
    max_rel: float,
    halt: bool,
) -> tuple[F64, F64, F64, F64, F64, int]:
    """The step towards ``goal`` from ``q`` (velocity ``v_prev``), boxed by the joint limits:
    the fields of ``Box``, in its order (``Box(*box(...))``).

    Args:
        q: last target, shape (7,) [rad]; v_prev: its velocity [rad/s].
        goal: wanted target, finite, shape (7,) [rad].
        q_lo: lower position bound (limit + margin), q_hi: upper, shape (7,) [rad].
        v_max: joint speed limits, shape (7,) [rad/s]; a_max: acceleration limit [rad/s²].
        dt: cycle time [s], > 0.
        max_rel: largest goal change accepted in one cycle [rad].
        halt: brake to rest whatever the goal.
    """
    n = q.shape[0]
    v = np.empty(n)
    lo = np.empty(n)
    hi = np.empty(n)
    keep_lo = np.empty(n)
    keep_hi = np.empty(n)
    flags = 0
    dv = a_max * dt
    for i in range(n):
        # joint_limit.clamp, then step_limit.clamp.
        g = min(max(goal[i], q_lo[i]), q_hi[i])
        if g != goal[i]:
            flags |= _POSITION
        d = g - q[i]
        dc = min(max(d, -max_rel), max_rel)
        if dc != d:
            flags |= _STEP
        g = q[i] + dc
        # Approach the goal no faster than one can brake to rest on it: no overshoot.
        if halt:
            w = 0.0
        else:
            e = g - q[i]
            e_abs = abs(e)
            v_stop = a_max * (math.sqrt(dt * dt + 2.0 * e_abs / a_max) - dt)
            w = np.sign(e) * min(e_abs / dt, v_stop)
        # velocity_limit.bounds, acceleration_limit.bounds, joint_limit.braking_velocity_bounds.
        box_lo, box_hi = -v_max[i], v_max[i]
        a_lo, a_hi = v_prev[i] - dv, v_prev[i] + dv
        d_hi = max(q_hi[i] - q[i], 0.0)
        d_lo = max(q[i] - q_lo[i], 0.0)
        b_hi = a_max * (math.sqrt(dt * dt + 2.0 * d_hi / a_max) - dt)
        b_lo = -a_max * (math.sqrt(dt * dt + 2.0 * d_lo / a_max) - dt)
        if w < box_lo or w > box_hi:
            flags |= _VELOCITY
        w = min(max(w, box_lo), box_hi)
        if w < a_lo or w > a_hi:
            flags |= _ACCELERATION
        va_lo, va_hi = max(box_lo, a_lo), min(box_hi, a_hi)
        lo[i], hi[i] = max(va_lo, b_lo), min(va_hi, b_hi)
        w = min(max(w, va_lo), va_hi)
        if w < b_lo or w > b_hi:
            flags |= _POSITION
        v[i] = min(max(w, lo[i]), hi[i])
        keep_lo[i], keep_hi[i] = max(box_lo, b_lo), min(box_hi, b_hi)
    return v, lo, hi, keep_lo, keep_hi, flags


@kernel(_V(_V, _F, _V, _V))
def rebox(v: F64, scale: float, lo: F64, hi: F64) -> F64:
    """``clip(scale · v, lo, hi)``: a step shortened by a Cartesian limit, boxed again."""
    out = np.empty(v.shape[0])
    for i in range(v.shape[0]):
        out[i] = min(max(scale * v[i], lo[i]), hi[i])
    return out


@kernel(types.UniTuple(_V, 2)(_V, _V, _V, _V, _V, _V, _F))
def finish(
    q: F64, v: F64, keep_lo: F64, keep_hi: F64, q_lo: F64, q_hi: F64, dt: float
) -> tuple[F64, F64]:
    """``(q_next, v_next)``: the step kept in the position and speed box, and in the range
    (or no further out of it than ``q`` already is)."""
    n = q.shape[0]
    q_next = np.empty(n)
    v_next = np.empty(n)
    for i in range(n):
        w = min(max(v[i], keep_lo[i]), keep_hi[i])
        q_next[i] = min(max(q[i] + w * dt, min(q[i], q_lo[i])), max(q[i], q_hi[i]))
        v_next[i] = (q_next[i] - q[i]) / dt
    return q_next, v_next
