"""GuLiM incremental pose mapping for one arm (section IV-C, eqs. 3–6).

Algorithm 1 read edge-triggered: the offset is taken when the clutch *engages* and held
while it stays engaged. The rotation is read in world axes::

    on engage at i:   p_δ = p_r(i) − p_h(i)                 (3)
                      q_δ = q_h(i)⁻¹ ⊗ q_r(i)                (4, world reading)
    while engaged:    p_r(i+n) = p_h(i+n) + p_δ              (5)
                      q_r(i+n) = q_h(i+n) ⊗ q_δ              (6, world reading)
                               = [q_h(i+n) ⊗ q_h(i)⁻¹] ⊗ q_r(i)
    released:         p_r, q_r frozen

The bracket is the hand's turn since the engage, in world (robot base) axes; it is applied
to the gripper in the same axes. So turning the hand 20° about the world's +Z (a yaw to
the left) turns the gripper 20° about +Z, whatever the gripper's orientation and the
hand's: from YuMi's home pose (gripper pointing down) a yaw of the hand yaws the gripper,
a pitch pitches it, a roll rolls it about the same world axis.

The paper writes eq. 4 as ``q_δ = q_r ⊗ q_h⁻¹`` and eq. 6 as ``q_r = q_δ ⊗ q_h``, which
applies the hand's turn in its own frame to the gripper in the gripper's frame: right only
when F_handM happens to line up with the gripper (the two readings agree then). At YuMi's
home pose, with the hand palm down and fingers forward, that literal reading turned a yaw
of the hand into a sideways tilt of the gripper, a pitch into the opposite pitch and a roll
into a yaw. In the world reading the hand frame's fixed part (F_handM's ``R_fix``) cancels:
only how the hand turns matters, not how its frame is labelled.

``p_r(i)`` is the arm's current *commanded* pose, so engaging never moves the robot.
Quaternions are wxyz and normalised; ``q_h⁻¹`` is the true inverse. Positions in metres,
everything in ``yumi_base_link``; the hand pose is the operator's F_handM in robot axes.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from gulim_console.mapping.state import ArmMapping
from gulim_console.math import quat
from gulim_console.math.quat import F64

NAME = "gulim"


def start(p_robot_m: F64, q_robot_wxyz: F64) -> ArmMapping:
    """Initial state: the target is where the robot is, clutch released."""
    return ArmMapping(NAME, np.asarray(p_robot_m, float).copy(), quat.normalize(q_robot_wxyz))


def step(state: ArmMapping, clutch_engaged: bool, p_hand_m: F64, q_hand_wxyz: F64) -> ArmMapping:
    """Advance the mapping by one operator sample; pure.

    On the engage the offsets are taken: ``p_δ`` of eq. 3 and ``q_δ = q_h(i)⁻¹ ⊗ q_r(i)``
    (eq. 4, world reading); each engage re-indexes them.
    """
    if not clutch_engaged:
        if not state.engaged:
            return state
        return replace(state, engaged=False, p_delta_m=None, q_delta_wxyz=None)
    q_h = quat.normalize(q_hand_wxyz)
    p_h = np.asarray(p_hand_m, float)
    if not state.engaged or state.p_delta_m is None or state.q_delta_wxyz is None:
        return replace(
            state,
            engaged=True,
            p_delta_m=state.p_target_m - p_h,
            q_delta_wxyz=quat.multiply(quat.inverse(q_h), state.q_target_wxyz),
            engage_count=state.engage_count + 1,
        )
    return replace(
        state,
        p_target_m=p_h + state.p_delta_m,
        q_target_wxyz=quat.normalize(quat.multiply(q_h, state.q_delta_wxyz)),
    )


def hold_at(state: ArmMapping, p_m: F64, q_wxyz: F64) -> ArmMapping:
    """Re-base the held target (e.g. when IK could only reach a nearby pose)."""
    return replace(
        state, p_target_m=np.asarray(p_m, float).copy(), q_target_wxyz=quat.normalize(q_wxyz)
    )


def release(state: ArmMapping, p_m: F64, q_wxyz: F64) -> ArmMapping:
    """Released, the target frozen at ``(p_m, q_wxyz)``; the next engage re-indexes."""
    return hold_at(replace(state, engaged=False, p_delta_m=None, q_delta_wxyz=None), p_m, q_wxyz)
