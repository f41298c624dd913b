"""Singularity handling (MoveIt Servo's scheme): slow down near, stop at, by condition number.

The condition number ``κ`` of the 6×7 TCP Jacobian (``LOCAL_WORLD_ALIGNED``, metres and
radians as they are) grows towards a singularity. Moving *towards* it (``κ`` larger at the
wanted target than at the current one) above ``lower`` scales the step linearly down to 0
at ``hard``; at or past ``hard`` the arm halts. Moving away is never slowed, so an arm
that stopped can always be backed out.
"""

from __future__ import annotations

import math

import numpy as np

from gulim_console.math.quat import F64


def condition_number(J: F64) -> float:
    """``σ_max / σ_min`` of ``J``, shape (6, n ≥ 6); inf when non-finite or ``σ_min ≤ 1e-12``.

    From the eigenvalues of ``J Jᵀ`` (the squared singular values): half the cost of an
    SVD. Squaring costs accuracy only where ``κ`` is far beyond ``hard`` (relative error
    about ``1e-16 · κ²``; a Jacobian singular up to rounding reads about 1e8), where the
    answer is "halt" either way.
    """
    JJt = J @ J.T
    if not np.isfinite(JJt).all():
        return math.inf
    lam = np.linalg.eigvalsh(JJt)
    return math.sqrt(lam[-1] / lam[0]) if lam[0] > 1e-24 else math.inf


def scale(kappa_now: float, kappa_next: float, lower: float, hard: float) -> float:
    """Step factor in [0, 1]: 1 when moving away or below ``lower``, 0 at ``hard``."""
    if not kappa_next > kappa_now or kappa_now <= lower:
        return 1.0
    if kappa_now >= hard:
        return 0.0
    return (hard - kappa_now) / (hard - lower)
