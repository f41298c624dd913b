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
from numba import types

from gulim_console.jit import kernel
from gulim_console.math.quat import F64


def condition_number(J: F64) -> float:
    """``σ_max / σ_min`` of ``J``, shape (6, n ≥ 6); inf when non-finite or ``σ_min ≤ 1e-12``.

    From the eigenvalues of ``J Jᵀ`` (the squared singular values), by cyclic Jacobi
    rotations, compiled: the filter asks for it every moving cycle, and numpy's
    ``eigvalsh`` spent some 8 µs a call mostly in dispatch. Squaring costs accuracy only
    where ``κ`` is far beyond ``hard`` (relative error about ``1e-16 · κ²``; a Jacobian
    singular up to rounding reads about 1e8), where the answer is "halt" either way.
    """
    return float(_kappa(np.asarray(J, dtype=float)))


_SWEEPS = 30
"""Cyclic Jacobi sweeps at most; a 6×6 converges in 5–8."""


@kernel(types.float64(types.Array(types.float64, 2, "A", readonly=True)))
def _kappa(J: F64) -> float:
    m, n = J.shape
    a = np.empty((m, m))
    for i in range(m):
        for j in range(i, m):
            acc = 0.0
            for k in range(n):
                acc += J[i, k] * J[j, k]
            a[i, j] = acc
            a[j, i] = acc
            if not math.isfinite(acc):
                return math.inf
    for _ in range(_SWEEPS):
        rotated = False
        for p in range(m - 1):
            for q in range(p + 1, m):
                apq = a[p, q]
                # Negligible beside both diagonal entries (relative, so the smallest
                # eigenvalue keeps its accuracy): the pair is done.
                if abs(apq) <= 1e-17 * math.sqrt(abs(a[p, p] * a[q, q])):
                    continue
                rotated = True
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                tau = s / (1.0 + c)
                a[p, p] -= t * apq
                a[q, q] += t * apq
                a[p, q] = 0.0
                a[q, p] = 0.0
                for r in range(m):
                    if r != p and r != q:
                        arp, arq = a[r, p], a[r, q]
                        a[r, p] = a[p, r] = arp - s * (arq + tau * arp)
                        a[r, q] = a[q, r] = arq + s * (arp - tau * arq)
        if not rotated:
            break
    lo, hi = a[0, 0], a[0, 0]
    for i in range(1, m):
        lo = min(lo, a[i, i])
        hi = max(hi, a[i, i])
    return math.sqrt(hi / lo) if lo > 1e-24 else math.inf


def scale(kappa_now: float, kappa_next: float, lower: float, hard: float) -> float:
    """Step factor in [0, 1]: 1 when moving away or below ``lower``, 0 at ``hard``."""
    if not kappa_next > kappa_now or kappa_now <= lower:
        return 1.0
    if kappa_now >= hard:
        return 0.0
    return (hard - kappa_now) / (hard - lower)
