"""Joint position limit: a target always lies inside the joint range (with a margin).

Clamping the position alone would let a fast joint hit the limit and stop in one cycle,
breaking the acceleration limit. ``braking_velocity_bounds`` therefore caps the velocity
so that the joint can still brake to rest before the limit at ``a_max``: the next
velocity ``v`` must satisfy ``v·dt + v²/(2·a_max) ≤ d`` (``d`` = distance to the limit).
That set is invariant: from a state that satisfies it, braking at ``a_max`` keeps it.
"""

from __future__ import annotations

import numpy as np

from gulim_console.math.quat import F64


def clamp(q: F64, q_min: F64, q_max: F64, margin_rad: float = 0.0) -> F64:
    """``q`` clamped to ``[q_min + margin, q_max − margin]``, shape (7,) [rad]."""
    return np.clip(np.asarray(q, float), q_min + margin_rad, q_max - margin_rad)


def braking_velocity_bounds(
    q: F64, q_lo: F64, q_hi: F64, a_max: F64 | float, dt_s: float
) -> tuple[F64, F64]:
    """Velocity bounds [rad/s] from which the joints can still stop inside ``[q_lo, q_hi]``.

    Args:
        q: current target, shape (7,) [rad].
        q_lo: lower bound (limit + margin), shape (7,) [rad].
        q_hi: upper bound (limit − margin), shape (7,) [rad].
        a_max: acceleration limit, scalar or shape (7,) [rad/s²].
        dt_s: cycle time [s].

    Returns:
        ``(v_lo, v_hi)``, shape (7,) each, ``v_lo ≤ 0 ≤ v_hi``; 0 outside the range.
    """
    d_hi = np.maximum(q_hi - q, 0.0)
    d_lo = np.maximum(q - q_lo, 0.0)
    # Positive root of v²/(2a) + v·dt − d = 0.
    v_hi = a_max * (np.sqrt(dt_s * dt_s + 2.0 * d_hi / a_max) - dt_s)
    v_lo = -a_max * (np.sqrt(dt_s * dt_s + 2.0 * d_lo / a_max) - dt_s)
    return v_lo, v_hi
