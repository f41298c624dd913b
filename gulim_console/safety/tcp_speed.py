"""TCP speed cap (default 0.25 m/s, the ISO 10218 reduced speed)."""

from __future__ import annotations

import math

import numpy as np

from gulim_console.math.quat import F64


def scale(p_now_m: F64, p_next_m: F64, max_speed_m_s: float, dt_s: float) -> float:
    """Factor in [0, 1] by which to shorten a step so the TCP moves at most the cap.

    Args:
        p_now_m: TCP position at the current target, shape (3,) [m].
        p_next_m: TCP position at the wanted target, shape (3,) [m].
        max_speed_m_s: the cap [m/s].
        dt_s: cycle time [s].
    """
    d = np.asarray(p_next_m) - p_now_m
    dist = math.sqrt(float(d @ d))
    allowed = max_speed_m_s * dt_s
    if not math.isfinite(dist) or dist <= allowed:
        return 1.0 if math.isfinite(dist) else 0.0
    return allowed / dist
