"""Frames end to end: a hand turned about a world axis turns the gripper about that axis.

The chain under test is the real one: bone world poses (BVH, Y up) →
``capture.hands.hand_pose_robot`` (BVH (Z, X, Y) → robot (X, Y, Z), then F_hand → F_handM)
→ ``mapping.gulim`` / ``mapping.dmm`` (eqs. 3–6, rotation read in world axes). Rotations
are applied to the hand bone in the BVH world, expressed about robot axes (X forward,
Y left, Z up), and the gripper starts where YuMi's home pose puts it (pointing down), not
aligned with the hand: the case where the literal reading of eq. 6 turned the wrong way.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gulim_console.capture import hands
from gulim_console.capture.skeleton import PN59, hand_bone
from gulim_console.capture.synthetic import SyntheticOperator
from gulim_console.mapping import dmm, gulim
from gulim_console.math import quat
from gulim_console.robot import dh

P = hands.P_BVH_TO_ROBOT
OP = SyntheticOperator()
FRAME0 = OP.frame(0.0)
SIDES = ("r", "l")


def home_tcp_q(side: str) -> np.ndarray:
    """The TCP orientation of YuMi's home pose (``dh.Q_HOME_RAD``), wxyz."""
    return quat.from_matrix(dh.fk_tcp(side, dh.Q_HOME_RAD[side])[:3, :3])


def turned_hand(
    side: str, axis_robot: np.ndarray, angle_rad: float, frame=FRAME0
) -> tuple[np.ndarray, np.ndarray]:
    """``frame`` with hand ``side`` turned about a robot-frame (world) axis."""
    p, q = frame[0].copy(), frame[1].copy()
    i = PN59.index(hand_bone(side))  # type: ignore[arg-type]
    axis = np.asarray(axis_robot, float)
    q_turn_bvh = quat.from_axis_angle(P.T @ (axis / np.linalg.norm(axis)), angle_rad)
    q[i] = quat.multiply(q_turn_bvh, q[i])
    return p, q


def world_turn_of_gripper(
    side: str, axis_robot, angle_rad: float, q_robot0: np.ndarray, frame=FRAME0, mapping=gulim
) -> np.ndarray:
    """``R_r1 R_r0ᵀ``: the gripper's turn in world axes after engaging and turning the hand."""
    p_h0, q_h0 = hands.hand_pose_robot(PN59, *frame, side)  # type: ignore[arg-type]
    s = mapping.step(mapping.start(np.zeros(3), q_robot0), True, p_h0, q_h0)
    turned = turned_hand(side, axis_robot, angle_rad, frame)
    p_h1, q_h1 = hands.hand_pose_robot(PN59, *turned, side)  # type: ignore[arg-type]
    s = mapping.step(s, True, p_h1, q_h1)
    return quat.to_matrix(s.q_target_wxyz) @ quat.to_matrix(q_robot0).T


def axis_angle(R: np.ndarray) -> tuple[np.ndarray, float]:
    """Axis (unit) and angle [rad] of a rotation matrix."""
    q = quat.canonical(quat.from_matrix(R))
    angle = 2.0 * np.arctan2(np.linalg.norm(q[1:]), q[0])
    axis = q[1:] / max(np.linalg.norm(q[1:]), 1e-12)
    return axis, float(angle)


@pytest.mark.parametrize("side", SIDES)
def test_the_home_pose_gripper_points_down(side: str) -> None:
    # The premise of the tests below: at home the gripper is not aligned with the hand.
    R = quat.to_matrix(home_tcp_q(side))
    assert R[:, 2] @ [0, 0, -1] > 0.9


@pytest.mark.parametrize("side", SIDES)
def test_neutral_hand_maps_to_a_forward_handm_frame_with_its_palm_down(side: str) -> None:
    _, q = hands.hand_pose_robot(PN59, *FRAME0, side)  # type: ignore[arg-type]
    R = quat.to_matrix(q)
    assert R[:, 2] @ [1, 0, 0] > 0.95  # handM z (approach) points forward
    assert R[:, 0] @ [0, 0, -1] > 0.95  # handM x (out of the palm) points down


@pytest.mark.parametrize("mapping", [gulim, dmm], ids=["gulim", "dmm"])
@pytest.mark.parametrize("side", SIDES)
@pytest.mark.parametrize(
    ("name", "axis"),
    [("yaw left", [0, 0, 1]), ("fingers down", [0, 1, 0]), ("roll", [1, 0, 0])],
)
def test_a_20_degree_turn_at_the_home_pose_turns_the_gripper_about_the_same_world_axis(
    name: str, axis: list[float], side: str, mapping
) -> None:
    R = world_turn_of_gripper(side, axis, np.radians(20), home_tcp_q(side), mapping=mapping)
    got_axis, got_angle = axis_angle(R)
    assert np.degrees(np.arccos(np.clip(got_axis @ axis, -1, 1))) < 0.01, name
    assert got_angle == pytest.approx(np.radians(20), rel=1e-6)


@pytest.mark.parametrize("side", SIDES)
def test_yawing_the_hand_left_swings_a_forward_gripper_to_the_left(side: str) -> None:
    # What the operator sees: a gripper pointing forward swings its tip to the left (+Y).
    q_forward = quat.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.pi / 2)  # z -> +X
    R = world_turn_of_gripper(side, [0, 0, 1], np.radians(30), q_forward)
    approach = (R @ quat.to_matrix(q_forward))[:, 2]
    assert approach[1] == pytest.approx(np.sin(np.radians(30)), abs=1e-6)
    assert approach[2] == pytest.approx(0.0, abs=1e-6)


unit_axis = st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: np.linalg.norm(v) > 0.2)
any_q = st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda v: np.linalg.norm(v) > 0.2)


@settings(max_examples=80, deadline=None)
@given(
    axis=unit_axis,
    angle=st.floats(-2.5, 2.5),
    q_gripper=any_q,
    hand_axis=unit_axis,
    hand_angle=st.floats(-1.5, 1.5),
    side=st.sampled_from(SIDES),
)
def test_any_world_turn_of_any_hand_is_the_same_world_turn_of_any_gripper(
    axis, angle, q_gripper, hand_axis, hand_angle, side
) -> None:
    # Gripper anywhere, the hand first turned away from neutral, then turned again about
    # ``axis``: the gripper turns by exactly that world rotation.
    q_r0 = quat.normalize(np.array(q_gripper))
    start = turned_hand(side, hand_axis, hand_angle)
    R = world_turn_of_gripper(side, axis, angle, q_r0, frame=start)
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    expected = quat.to_matrix(quat.from_axis_angle(a, angle))
    np.testing.assert_allclose(R, expected, atol=1e-9)
