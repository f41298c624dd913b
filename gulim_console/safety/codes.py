"""Status codes of the safety filter, one bit per intervention (MoveIt Servo style).

Several limits can act in the same cycle, so the filter reports a set of flags. The
engine publishes them per arm in ``ArmStatus.safety_flags`` (the integer) and
``ArmStatus.safety`` (the names, for people); ``NONE`` means the target passed untouched.
"""

from __future__ import annotations

from enum import IntFlag


class SafetyCode(IntFlag):
    """One bit per intervention of the safety filter or the engine's halt logic."""

    NONE = 0
    JOINT_POSITION_LIMIT = 1 << 0
    """The target was clamped to the joint range minus the margin (or braked before it)."""
    JOINT_VELOCITY_LIMIT = 1 << 1
    """A joint would have moved faster than its speed limit."""
    JOINT_ACCELERATION_LIMIT = 1 << 2
    """A joint would have sped up or slowed down faster than its acceleration limit."""
    TCP_SPEED_LIMIT = 1 << 3
    """The gripper TCP would have moved faster than the TCP speed cap."""
    STEP_CLAMP = 1 << 4
    """The goal jumped further than ``max_relative_target_rad`` from the last target."""
    DECELERATE_FOR_SINGULARITY = 1 << 5
    """Moving towards a singularity: slowed down (condition number above the lower bound)."""
    HALT_FOR_SINGULARITY = 1 << 6
    """Moving towards a singularity past the hard bound: halted."""
    DECELERATE_FOR_COLLISION = 1 << 7
    """Approaching the other arm or the table: slowed down (closer than the slow distance,
    ``collision_slow_m`` / ``table_slow_m``; see ``safety.collision``)."""
    HALT_FOR_COLLISION = 1 << 8
    """Closer than the stop distance to the other arm or the table: halted (or braking now,
    as it would not stop before it). Only motion towards it; backing out is free, no latch."""
    STALE_INPUT_HALT = 1 << 9
    """No capture frame for longer than the timeout: halting; re-engage the clutch to resume."""
    ESTOP_HALT = 1 << 10
    """Emergency stop engaged (or not yet re-armed and re-engaged)."""
    NON_FINITE_INPUT = 1 << 11
    """A non-finite goal, hand pose or measurement was dropped."""
    IK_NOT_CONVERGED = 1 << 12
    """IK returned the closest feasible pose, not the requested one."""
    AWAITING_CLUTCH = 1 << 13
    """A halt is over; the arm stays still until the clutch is released and engaged again."""
    NO_OPERATOR_HALT = 1 << 14
    """No live operator lease on the bus (console gone, frozen, or nobody holds control)."""


HALTS = (
    SafetyCode.HALT_FOR_SINGULARITY
    | SafetyCode.HALT_FOR_COLLISION
    | SafetyCode.STALE_INPUT_HALT
    | SafetyCode.ESTOP_HALT
    | SafetyCode.AWAITING_CLUTCH
    | SafetyCode.NO_OPERATOR_HALT
)
"""Flags under which the arm is commanded to stop."""


def names(flags: int) -> tuple[str, ...]:
    """Names of the set flags, lowest bit first (``()`` for none)."""
    return tuple(c.name for c in SafetyCode if c is not SafetyCode.NONE and c.name and flags & c)
