"""Operator presence: the engine's deadman on the control side, pure.

The console announces a live operator with ``OperatorLease(held=True)`` every 100 ms while a
browser tab holds the control lease (and once ``held=False`` when it ends). The engine
moves an arm only while it has heard ``held=True`` within ``timeout_s``; otherwise it halts
both arms (``SafetyCode.NO_OPERATOR_HALT``), says why, and each arm waits for a fresh clutch
engage once an operator is back. So a killed, frozen or operator-less console, or none at
all, holds the robot, whatever the console process itself manages to do.

Runs with nobody at a console on purpose (``gulim engine --unattended``, the experiment, a
remapped replay, ``gulim demo --no-console``) say so with ``unattended``; nothing turns it
on implicitly.
"""

from __future__ import annotations

from typing import NamedTuple

DEFAULT_TIMEOUT_S = 0.25
"""Silence of the lease after which the arms halt [s]: 2.5 missed 100 ms announcements."""

UNATTENDED = "unattended"
"""The operator name reported when the engine runs without a lease on purpose."""


class Lease(NamedTuple):
    """What the newest ``OperatorLease`` on the bus said (the bus form stays in ``bus``)."""

    held: bool
    operator: str = ""
    reason: str = ""


class Presence(NamedTuple):
    """Whether the arms may move for lack of an operator, and why not."""

    present: bool
    operator: str
    """The lease holder ('' when none, ``UNATTENDED`` for an unattended engine)."""
    reason: str
    """Why the arms hold ('' while present): for the log, the status and the console."""


def judge(lease: Lease | None, age_s: float | None, timeout_s: float, unattended: bool) -> Presence:
    """Is a live operator holding control now?

    Args:
        lease: the newest lease message heard, or None when none ever was.
        age_s: time since it arrived, on the engine's own clock [s] (never the sender's:
            the console's clock may differ); None with ``lease`` None.
        timeout_s: a lease older than this is no lease [s].
        unattended: the run has no operator on purpose: always present.
    """
    if unattended:
        return Presence(True, UNATTENDED, "")
    if lease is None or age_s is None:
        return Presence(False, "", "no operator: no console has announced one")
    if not lease.held:
        why = f" ({lease.reason})" if lease.reason else ""
        return Presence(False, "", f"no operator: the console ended the lease{why}")
    if age_s > timeout_s:
        return Presence(
            False,
            "",
            f"no operator: the lease of {lease.operator or '?'} went silent "
            f"{age_s * 1e3:.0f} ms ago (console gone?)",
        )
    return Presence(True, lease.operator, "")
