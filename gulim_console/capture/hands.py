"""Hand and fingertip frames of one skeleton frame: gesture indicators and the hand pose.

Gesture indicator (the project's reading of section IV-A of the paper)
-----------------------------------------------------------------------
The paper calls a finger bent when "the z component of the quaternion of the fingertip frame
relative to {F_rhand}" drops below a threshold (``Tz_ind = 0.2`` closes the gripper,
``Tz_mid = 0.5`` engages the clutch). Its frames came from NeuronDataReader through ROS
tf, not from BVH bone frames. Read literally on BVH bone frames the indicator does the
opposite: in the real Axis export ``pn_sit_stand_axis.bvh`` the z component of
``RightHandMiddle3`` relative to ``RightHand`` is 0.0 for straight fingers and about 0.68
for the relaxed curl (-0.68 on the left hand), growing as the finger curls.

Our reading: the paper's fingertip frame differs from the BVH bone frame by a half turn
about the finger's curl axis. In this template every bone frame is parallel to the world
in the T-pose, the fingers point along -X (right) / +X (left), the palm faces -Y, so a
curl is a rotation about the hand frame's Z axis (+Z right, -Z left). We compute::

    q_rel = canonical(inverse(q_hand) ⊗ q_tip)        # w >= 0, in the BVH hand frame
    z     = (q_rel ⊗ q_half)[z],  q_half = (0, 0, 0, 1)  # half turn about the hand's Z

``q_half`` is the same rotation whether the curl axis is taken as +Z or -Z; using the one
quaternion ``(0, 0, 0, 1)`` for both hands makes the mirrored left curl give the same sign.
Working the product out, ``z == q_rel.w``: the indicator is ``cos(θ/2)`` where θ is the
total rotation of the fingertip relative to the hand, which makes it independent of the
bone axes and of mirroring. For a pure curl by θ it is 1.0 straight and falls
monotonically to 0 at θ = 180°, so "bent" is ``z < T`` exactly as the paper writes:
``Tz_mid = 0.5`` engages the clutch past about 120° of total middle-finger curl and
``Tz_ind = 0.2`` closes the gripper past about 157° of index curl.

Measured on ``pn_sit_stand_axis.bvh`` (every frame after the zero reference frame, the
relaxed hand, fingers not moved on purpose): middle 0.737, index 0.880 on both hands, so
the relaxed hand reads as NOT bent for either threshold. (The BVH-frame relative z of 0.68
quoted above corresponds to θ ≈ 86°.)

Hand frame in robot axes (section IV-B)
---------------------------------------
BVH coordinates (Z, X, Y) become robot (X, Y, Z): ``p_robot = P p_bvh`` and
``R_robot = P R_bvh Pᵀ`` with ``P = [[0,0,1],[1,0,0],[0,1,0]]`` (det +1, a proper
rotation). The modified hand frame is ``F_handM = F_hand · R_fix(side)`` with axes that
match the gripper TCP frame: ``z_M`` = approach = the direction the fingers point,
``x_M`` = palm normal (out of the palm), ``y_M = z_M × x_M`` (along which a two-finger
gripper opens). Each handM axis, in the BVH hand-bone frame, in the robot-relabelled hand
frame (``P`` applied to the BVH-local vector; the columns of :data:`R_FIX`), and in the robot
world for the neutral hand (palm down, fingers forward):

=====  ======  ===================  ==========  ===========  ===============
hand   axis    meaning              BVH local   robot local  robot, neutral
=====  ======  ===================  ==========  ===========  ===============
right  x_M     palm normal          -Y          -Z           -Z (down)
right  y_M     z_M × x_M (thumb)    +Z          +X           +Y (left)
right  z_M     fingers              -X          -Y           +X (forward)
left   x_M     palm normal          -Y          -Z           -Z (down)
left   y_M     z_M × x_M (pinky)    -Z          -X           +Y (left)
left   z_M     fingers              +X          +Y           +X (forward)
=====  ======  ===================  ==========  ===========  ===============

The left frame is the mirror of the right in the BVH local terms (x -> -x for vectors),
kept right-handed, so its ``y_M`` points from the thumb towards the little finger.
"""

from __future__ import annotations

import numpy as np

from gulim_console.capture.skeleton import Finger, Side, Skeleton, fingertip_bone, hand_bone
from gulim_console.errors import CaptureError
from gulim_console.math import quat
from gulim_console.math.quat import F64

P_BVH_TO_ROBOT: F64 = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
"""Axis relabelling BVH -> robot: robot (X, Y, Z) = BVH (Z, X, Y)."""
P_BVH_TO_ROBOT.flags.writeable = False

Q_HALF_TURN: F64 = np.array([0.0, 0.0, 0.0, 1.0])
"""Half turn about the hand frame's Z axis (the curl axis line of both hands)."""
Q_HALF_TURN.flags.writeable = False


def _handm_axes_bvh_local(side: Side) -> F64:
    # Columns x_M, y_M, z_M in the BVH hand-bone frame (T-pose bone axes of the template).
    fingers = np.array([-1.0, 0.0, 0.0]) if side == "r" else np.array([1.0, 0.0, 0.0])
    palm_normal = np.array([0.0, -1.0, 0.0])
    return np.column_stack([palm_normal, np.cross(fingers, palm_normal), fingers])


_A_HANDM: dict[str, F64] = {s: _handm_axes_bvh_local(s) for s in ("r", "l")}
for _a in _A_HANDM.values():
    _a.flags.writeable = False

R_FIX: dict[str, F64] = {s: P_BVH_TO_ROBOT @ a for s, a in _A_HANDM.items()}
"""``R_fix(side)``: handM axes (columns) in the robot-relabelled hand frame, shape (3, 3)."""
for _r in R_FIX.values():
    _r.flags.writeable = False


_Q_P: F64 = quat.from_matrix(P_BVH_TO_ROBOT)
_Q_P_INV_FIX: dict[str, F64] = {
    s: quat.multiply(quat.conjugate(_Q_P), quat.from_matrix(r)) for s, r in R_FIX.items()
}


def bvh_to_robot_position(p_bvh: F64) -> F64:
    """Relabel a BVH position [m], shape (..., 3), into robot axes."""
    return np.asarray(p_bvh, dtype=float) @ P_BVH_TO_ROBOT.T


def bvh_to_robot_rotation(R_bvh: F64) -> F64:
    """Relabel a BVH rotation matrix, shape (3, 3): ``P R Pᵀ``."""
    return P_BVH_TO_ROBOT @ np.asarray(R_bvh, dtype=float) @ P_BVH_TO_ROBOT.T


def fingertip_relative_q(skel: Skeleton, q_world: F64, side: Side, finger: Finger) -> F64:
    """Fingertip orientation relative to the hand, in the BVH hand-bone frame.

    Args:
        skel: the hierarchy the frame belongs to.
        q_world: world orientations of all bones, wxyz, shape (n, 4).
        side: "r" or "l".
        finger: "index" or "middle".

    Returns:
        ``canonical(inverse(q_hand) ⊗ q_tip)`` (w >= 0), shape (4,).

    Raises:
        CaptureError: on a wrong shape, NaN / infinite or zero quaternions, an unknown
            side or finger.
    """
    q = _checked_q(skel, q_world)
    q_hand = q[skel.index(hand_bone(side))]
    q_tip = q[skel.index(fingertip_bone(side, finger))]
    return quat.canonical(quat.normalize(quat.multiply(quat.inverse(q_hand), q_tip)))


def finger_indicator(skel: Skeleton, q_world: F64, side: Side, finger: Finger) -> float:
    """The paper's gesture indicator ``z`` for one finger (see the module docstring).

    ``z = (q_rel ⊗ q_half)[z]``: 1.0 for a straight finger, ``cos(θ/2)`` for a total curl θ,
    the same on both hands. The finger is bent when ``z < T`` (``Tz_ind = 0.2``,
    ``Tz_mid = 0.5``); the relaxed hand of a real Axis recording reads 0.74 (middle) and
    0.88 (index), i.e. not bent.

    Args:
        skel: the hierarchy the frame belongs to.
        q_world: world orientations of all bones, wxyz, shape (n, 4).
        side: "r" or "l".
        finger: "index" or "middle".

    Returns:
        The indicator in [0, 1].

    Raises:
        CaptureError: on a wrong shape, NaN / infinite or zero quaternions, an unknown
            side or finger.
    """
    q_rel = fingertip_relative_q(skel, q_world, side, finger)
    return float(quat.multiply(q_rel, Q_HALF_TURN)[3])


def hand_pose_robot(skel: Skeleton, p_world: F64, q_world: F64, side: Side) -> tuple[F64, F64]:
    """Pose of the modified hand frame F_handM in robot axes.

    Args:
        skel: the hierarchy the frame belongs to.
        p_world: world positions of all bones (BVH axes) [m], shape (n, 3).
        q_world: world orientations of all bones (BVH axes), wxyz, shape (n, 4).
        side: "r" or "l".

    Returns:
        ``(p_m, q_wxyz)``: the wrist position relabelled into robot axes [m], shape (3,),
        and the orientation of F_handM, ``P R_hand Pᵀ · R_fix(side)``, in robot axes,
        wxyz with w >= 0, shape (4,).

    Raises:
        CaptureError: on wrong shapes, non-finite values or an unknown side.
    """
    q = _checked_q(skel, q_world)
    p = _checked_p(skel, p_world)
    i = skel.index(hand_bone(side))
    return _hand_pose(p[i], q[i], side)


def _hand_pose(p_hand_bvh: F64, q_hand_bvh: F64, side: Side) -> tuple[F64, F64]:
    # P R_hand Pᵀ R_fix as quaternions: q_P ⊗ q_hand ⊗ (q_P* ⊗ q_fix), no matrices.
    q_m = quat.multiply(quat.multiply(_Q_P, q_hand_bvh), _Q_P_INV_FIX[side])
    return bvh_to_robot_position(p_hand_bvh), quat.canonical(quat.normalize(q_m))


def _checked_p(skel: Skeleton, p_world: F64) -> F64:
    p = np.asarray(p_world, dtype=float)
    if p.shape != (len(skel), 3):
        raise CaptureError(f"positions must have shape ({len(skel)}, 3), got {p.shape}")
    if not np.isfinite(p).all():
        raise CaptureError("bone positions contain NaN or infinite values")
    return p


def _checked_q(skel: Skeleton, q_world: F64) -> F64:
    q = np.asarray(q_world, dtype=float)
    if q.shape != (len(skel), 4):
        raise CaptureError(f"orientations must have shape ({len(skel)}, 4), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise CaptureError("bone orientations contain NaN or infinite values")
    if np.any(np.linalg.norm(q, axis=-1) < 1e-9):
        raise CaptureError("bone orientations contain a zero quaternion")
    return q
