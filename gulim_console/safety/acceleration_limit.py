"""Joint acceleration limit: the target's velocity changes by at most ``a_max·dt`` a cycle."""

from __future__ import annotations

import numpy as np

from gulim_console.math.quat import F64


def bounds(v_prev_rad_s: F64, a_max_rad_s2: F64 | float, dt_s: float) -> tuple[F64, F64]:
    """Velocity window ``v_prev ± a_max·dt`` [rad/s], shape (7,) each.

    Args:
        v_prev_rad_s: velocity of the last target step, shape (7,) [rad/s].
        a_max_rad_s2: acceleration limit, scalar or shape (7,) [rad/s²].
        dt_s: cycle time [s].
    """
    dv = np.asarray(a_max_rad_s2, float) * dt_s
    return v_prev_rad_s - dv, v_prev_rad_s + dv
