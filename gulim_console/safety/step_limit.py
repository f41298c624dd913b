"""Per-step change clamp (lerobot's ``max_relative_target``): a goal never jumps far.

An IK branch switch or a bad frame can move the goal by a large angle in one cycle; the
goal is clamped to within ``max_relative_target_rad`` of the last target per joint before
the velocity and acceleration limits see it, so such a jump becomes a slow slew that the
status reports (``STEP_CLAMP``).
"""

from __future__ import annotations

import numpy as np

from gulim_console.math.quat import F64


def clamp(q_prev: F64, q_goal: F64, max_relative_target_rad: float) -> tuple[F64, bool]:
    """``(q_goal clamped to q_prev ± max_relative_target_rad, whether it was clamped)``."""
    d = np.asarray(q_goal, float) - q_prev
    dc = np.minimum(np.maximum(d, -max_relative_target_rad), max_relative_target_rad)
    return q_prev + dc, bool((dc != d).any())
