"""Hand and fingertip frames of one skeleton frame: gesture indicators and the hand pose.

Gesture indicator: the finger's bend along its joint chain
-----------------------------------------------------------
The paper calls a finger bent when "the z component of the quaternion of the fingertip frame
relative to {F_rhand}" drops below a threshold (``Tz_ind = 0.2`` closes the gripper,
``Tz_mid = 0.5`` engages the clutch). Read on the tip's total rotation θ relative to the
hand, that component is ``cos(θ/2)`` (with a half turn about the curl axis folded in), and
it folds back past θ = 180°: the index read as bent only between about 157° and 203° of
total curl, and a real tight fist (250–280°: MCP 90°, PIP 100–110°, DIP 70–80°) read as an
open hand, opening the gripper and releasing the clutch.

So the bend is measured along the finger's joint chain, joint by joint::

    bend = Σ_j φ_j,   φ_j = 2 atan2(v_j · a, w_j),   (w_j, v_j) = canonical(q_parent⁻¹ ⊗ q_j)

over the joints from the hand to the fingertip bone (``RightInHandIndex``, ``…Index1``,
``…Index2``, ``…Index3``): each joint's flexion is the twist of its rotation relative to its
parent about the curl axis ``a`` (the parent frame's Z: ``+Z`` on the right hand, ``-Z`` on
the left; in the Perception Neuron template every bone frame is parallel to the world in
the T-pose, the fingers point along -X (right) / +X (left) and the palm faces -Y).
Abduction (the finger swinging sideways) does not count; a joint bending backwards (a
hyperextended or mis-tracked segment) counts negative. Each joint stays well within ±180°,
so the sum never wraps: more curl always reads as more bend, up to a full fist and beyond.

The indicator keeps the paper's thresholds for a normal bend::

    z = cos(clip(bend, 0°, 180°) / 2)

1.0 straight (and hyperextended), falling monotonically to 0 at 180° of total curl and
staying 0 for a tighter fist: ``Tz_mid = 0.5`` engages the clutch past 120° of middle
finger curl, ``Tz_ind = 0.2`` closes the gripper past about 157° of index curl, as before,
and clenching harder keeps both. For a planar curl below 180° it is the same number as the
tip's total rotation gave.

Measured on ``pn_sit_stand_axis.bvh`` (a real Axis export, the relaxed hand, fingers not
moved on purpose): see ``docs/gestures.md`` for the figures and plots on every recording.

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

import itertools

import numpy as np

from gulim_console.capture.skeleton import Finger, Side, Skeleton, fingertip_bone, hand_bone
from gulim_console.errors import CaptureError
from gulim_console.math import quat
from gulim_console.math.quat import F64

P_BVH_TO_ROBOT: F64 = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
"""Axis relabelling BVH -> robot: robot (X, Y, Z) = BVH (Z, X, Y)."""
P_BVH_TO_ROBOT.flags.writeable = False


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


CURL_AXIS: dict[str, F64] = {"r": np.array([0.0, 0.0, 1.0]), "l": np.array([0.0, 0.0, -1.0])}
"""The curl (flexion) axis of a finger joint in its parent bone's frame, per side (BVH)."""
for _axis in CURL_AXIS.values():
    _axis.flags.writeable = False

MAX_CHAIN = 6
"""Most joints between the hand and a fingertip bone that the bend measure follows."""


def finger_joint_chain(skel: Skeleton, side: Side, finger: Finger) -> tuple[int, ...]:
    """Bone indices from the hand to the fingertip bone: the hand first, the tip last.

    Raises:
        CaptureError: the skeleton has no such hand or fingertip bone, the tip does not
            hang from the hand, or more than ``MAX_CHAIN`` joints lie between them.
    """
    hand, tip = hand_bone(side), fingertip_bone(side, finger)
    for name in (hand, tip):
        if name not in skel.names:
            raise CaptureError(f"skeleton has no bone {name!r}")
    i_hand = skel.index(hand)
    chain = [skel.index(tip)]
    while chain[-1] != i_hand:
        parent = skel.parents[chain[-1]]
        if parent < 0 or len(chain) > MAX_CHAIN:
            raise CaptureError(
                f"bone {tip!r} does not hang from {hand!r} within {MAX_CHAIN} joints"
            )
        chain.append(parent)
    return tuple(reversed(chain))


def fingertip_relative_q(skel: Skeleton, q_world: F64, side: Side, finger: Finger) -> F64:
    """Fingertip orientation relative to the hand, in the BVH hand-bone frame.

    ``canonical(inverse(q_hand) ⊗ q_tip)`` (w >= 0), shape (4,): the tip's total rotation,
    which the paper's indicator reads (and which folds back past 180°; the gesture uses
    ``finger_bend_rad`` instead).

    Raises:
        CaptureError: on a wrong shape, NaN / infinite or zero quaternions, an unknown
            side or finger.
    """
    q = _checked_q(skel, q_world)
    q_hand = q[skel.index(hand_bone(side))]
    q_tip = q[skel.index(fingertip_bone(side, finger))]
    return quat.canonical(quat.normalize(quat.multiply(quat.inverse(q_hand), q_tip)))


def finger_bend_rad(skel: Skeleton, q_world: F64, side: Side, finger: Finger) -> float:
    """Total flexion of one finger along its joint chain [rad] (see the module docstring).

    0 for a straight finger, about π/2 for a relaxed curl, 4–5 rad for a tight fist;
    negative when the finger is bent backwards.

    Args:
        skel: the hierarchy the frame belongs to.
        q_world: world orientations of all bones, wxyz, shape (n, 4).
        side: "r" or "l".
        finger: "index" or "middle".

    Raises:
        CaptureError: on a wrong shape, NaN / infinite or zero quaternions, a skeleton
            without the finger's bones.
    """
    q = _checked_q(skel, q_world)
    chain = finger_joint_chain(skel, side, finger)
    axis = CURL_AXIS[side]
    total = 0.0
    for parent, child in itertools.pairwise(chain):
        rel = quat.canonical(quat.normalize(quat.multiply(quat.inverse(q[parent]), q[child])))
        total += 2.0 * float(np.arctan2(rel[1:] @ axis, rel[0]))
    return total


def indicator_from_bend(bend_rad: float) -> float:
    """The gesture indicator of a bend [rad]: ``cos(clip(bend, 0, π) / 2)``, in [0, 1]."""
    return float(np.cos(min(max(bend_rad, 0.0), np.pi) / 2.0))


def finger_indicator(skel: Skeleton, q_world: F64, side: Side, finger: Finger) -> float:
    """The gesture indicator ``z`` of one finger (see the module docstring).

    1.0 for a straight finger, ``cos(bend/2)`` for a bend below 180°, 0 beyond; the finger
    is bent when ``z < T`` (``Tz_ind = 0.2``, ``Tz_mid = 0.5``).

    Raises:
        CaptureError: on a wrong shape, NaN / infinite or zero quaternions, a skeleton
            without the finger's bones.
    """
    return indicator_from_bend(finger_bend_rad(skel, q_world, side, finger))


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
    bad = ~np.isfinite(p).all(axis=-1)
    if bad.any():
        name = skel.names[int(np.argmax(bad))]
        raise CaptureError(f"bone {name!r}: bone positions contain NaN or infinite values")
    return p


def _checked_q(skel: Skeleton, q_world: F64) -> F64:
    q = np.asarray(q_world, dtype=float)
    if q.shape != (len(skel), 4):
        raise CaptureError(f"orientations must have shape ({len(skel)}, 4), got {q.shape}")
    bad = ~np.isfinite(q).all(axis=-1)
    if bad.any():
        name = skel.names[int(np.argmax(bad))]
        raise CaptureError(f"bone {name!r}: bone orientations contain NaN or infinite values")
    zero = np.linalg.norm(q, axis=-1) < 1e-9
    if zero.any():
        name = skel.names[int(np.argmax(zero))]
        raise CaptureError(f"bone {name!r}: bone orientations contain a zero quaternion")
    return q
