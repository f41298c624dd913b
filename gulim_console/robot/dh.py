"""YuMi arm kinematics from the paper's Appendix: Table A1 (standard D-H) and A4/A5 (bases).

Pure numpy, no I/O. Every length is in metres and every angle in radians here; the paper
prints millimetres and degrees (Table A1) and metres (A4/A5).

Frames: ``yumi_base_link`` is the paper's F_base (+Z up, X forward, Y left). D-H frame 0
of an arm (``yumi_link_0_{s}``) sits at ``T_base_arm0(side)``; D-H frame j
(``yumi_link_{j}_{s}``) follows eq. (A1),
``T_{j-1,j} = Rz(θ_j + off_j) · Tz(d_j) · Tx(a_j) · Rx(α_j)``, and frame 7 is the flange.

Errata applied (the paper's appendix as printed, corrected):

* A4 as printed is not a rotation; element (1, 2) (1-based) is corrected from 0.107 to
  −0.107, which makes it the mirror of A5 about the XZ plane.
* The printed 3-decimal matrices are only approximately orthonormal. Each is projected to
  the nearest rotation (polar decomposition) and the projected rotation is the one used
  everywhere (this module, ``yumi.urdf``, ``yumi.xml``), so all three agree to 1e-9.
  ``projection_error`` measures how far the printed digits are from that rotation.
* Table A1's limit columns are listed by ABB axis number, the D-H rows by chain order; the
  chain visits physical axes 1, 2, 7, 3, 4, 5, 6, so the limits are re-ordered per row.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from gulim_console.math import se3
from gulim_console.math.quat import F64

SIDES: tuple[str, str] = ("r", "l")
"""Arm sides: ``"r"`` (right, −Y) and ``"l"`` (left, +Y)."""

N_ARM_JOINTS = 7


def _frozen(a: ArrayLike) -> F64:
    """``a`` as a read-only float array, so module constants cannot be mutated."""
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


# --- Table A1, chain order (rows j = 1..7) -------------------------------------------------

DH_D_M: F64 = _frozen(np.array([0.0, 0.0, 251.5, 0.0, 265.0, 0.0, 36.0]) * 1e-3)
"""Link offsets d_j [m], shape (7,)."""
DH_THETA_OFFSET_RAD: F64 = _frozen(np.deg2rad([0.0, 0.0, 0.0, -90.0, 180.0, 0.0, 0.0]))
"""Joint angle offsets off_j [rad] (θ_j of Table A1 is ``q_j + off_j``), shape (7,)."""
DH_A_M: F64 = _frozen(np.array([-30.0, 30.0, 40.5, 40.5, 27.0, -27.0, 0.0]) * 1e-3)
"""Link lengths a_j [m], shape (7,)."""
DH_ALPHA_RAD: F64 = _frozen(np.deg2rad([-90.0, 90.0, -90.0, -90.0, -90.0, 90.0, 0.0]))
"""Link twists α_j [rad], shape (7,)."""

ABB_AXIS_OF_ROW: tuple[int, ...] = (1, 2, 7, 3, 4, 5, 6)
"""Physical ABB axis number of each chain row 1..7."""

Q_MIN_RAD: F64 = _frozen(np.deg2rad([-168.5, -143.5, -168.5, -123.5, -290.0, -88.0, -229.0]))
"""Lower joint limits [rad] per chain row, shape (7,) (erratum: re-ordered by ABB axis)."""
Q_MAX_RAD: F64 = _frozen(np.deg2rad([168.5, 43.5, 168.5, 80.0, 290.0, 138.0, 229.0]))
"""Upper joint limits [rad] per chain row, shape (7,)."""

ARM_JOINT_NAMES: dict[str, tuple[str, ...]] = {
    s: tuple(f"yumi_joint_{axis}_{s}" for axis in ABB_AXIS_OF_ROW) for s in SIDES
}
"""Arm joint names per side in chain order (``yumi_joint_1, 2, 7, 3, 4, 5, 6``)."""

# --- Gripper (ABB SmartGripper, servo module only) ------------------------------------------

TCP_OFFSET_M = 0.136
"""Flange → gripper TCP distance along the flange z axis [m].

ABB's tool data for the servo-only SmartGripper (``tool_YuMiGripper_S``) puts the TCP
136 mm along tool0 z, between the finger pads; we use the same value.
"""
GRIPPER_OPENING_MAX_M = 0.025
"""Travel of each finger [m]: 0 = closed, 0.025 = fully open (50 mm between jaws)."""


def gripper_joint_names(side: str) -> tuple[str, str]:
    """(driven finger joint, mimic finger joint) of ``side``'s gripper."""
    _check_side(side)
    return (f"gripper_{side}_joint", f"gripper_{side}_joint_m")


def link_name(side: str, j: int) -> str:
    """Name of D-H frame ``j`` (0 = arm base, 7 = flange) of ``side``."""
    _check_side(side)
    if not 0 <= j <= N_ARM_JOINTS:
        raise ValueError(f"D-H frame index must be 0..7, got {j}")
    return f"yumi_link_{j}_{side}"


def tcp_name(side: str) -> str:
    """Name of the gripper TCP frame (URDF link, MJCF body and site) of ``side``."""
    _check_side(side)
    return f"gripper_{side}_tcp"


# --- Base transforms A4 (right) and A5 (left) ----------------------------------------------

A4_PRINTED: F64 = _frozen(
    [
        [0.571, 0.107, 0.814, 0.135],
        [0.619, 0.707, -0.342, -0.107],
        [-0.539, 0.700, 0.470, 0.462],
        [0.0, 0.0, 0.0, 1.0],
    ]
)
"""Right-arm base ``T_base_r0`` exactly as printed (eq. A4); its rotation is not orthonormal."""
A4_CORRECTED: F64 = _frozen(
    [
        [0.571, -0.107, 0.814, 0.135],
        [0.619, 0.707, -0.342, -0.107],
        [-0.539, 0.700, 0.470, 0.462],
        [0.0, 0.0, 0.0, 1.0],
    ]
)
"""A4 with the erratum fixed: element (1, 2) (1-based) 0.107 → −0.107."""
A5_PRINTED: F64 = _frozen(
    [
        [0.571, 0.107, 0.814, 0.135],
        [-0.619, 0.707, 0.342, 0.107],
        [-0.539, -0.699, 0.470, 0.462],
        [0.0, 0.0, 0.0, 1.0],
    ]
)
"""Left-arm base ``T_base_l0`` as printed (eq. A5, last row ``0 0 0 1`` added)."""


def nearest_rotation(M: F64) -> F64:
    """Nearest rotation matrix to ``M`` in the Frobenius norm (SVD polar decomposition).

    Args:
        M: any 3×3 matrix, shape (3, 3).

    Returns:
        Proper rotation (det +1), shape (3, 3).
    """
    U, _, Vt = np.linalg.svd(np.asarray(M, dtype=float))
    D = np.diag([1.0, 1.0, float(np.sign(np.linalg.det(U @ Vt)))])
    return np.asarray(U @ D @ Vt, dtype=float)


def _project(T_printed: F64) -> F64:
    return _frozen(se3.make(nearest_rotation(T_printed[:3, :3]), T_printed[:3, 3]))


_T_BASE_ARM0: dict[str, F64] = {"r": _project(A4_CORRECTED), "l": _project(A5_PRINTED)}
_T_BASE_ARM0_PRINTED: dict[str, F64] = {"r": A4_CORRECTED, "l": A5_PRINTED}


class ProjectionError(NamedTuple):
    """How far a printed base rotation is from the rotation used in the model."""

    max_abs: float
    """Largest element difference printed − projected [-]."""
    frobenius: float
    """Frobenius norm of printed − projected [-]."""
    orthonormality: float
    """``max |RᵀR − I|`` of the printed rotation [-]."""


def projection_error(side: str) -> ProjectionError:
    """Difference between the printed base rotation of ``side`` and its projection."""
    R_printed = _T_BASE_ARM0_PRINTED[_check_side(side)][:3, :3]
    R_proj = _T_BASE_ARM0[side][:3, :3]
    diff = R_printed - R_proj
    return ProjectionError(
        max_abs=float(np.max(np.abs(diff))),
        frobenius=float(np.linalg.norm(diff)),
        orthonormality=float(np.max(np.abs(R_printed.T @ R_printed - np.eye(3)))),
    )


def T_base_arm0(side: str) -> F64:
    """Pose of D-H frame 0 of ``side`` in ``yumi_base_link`` (projected A4/A5), (4, 4)."""
    return _T_BASE_ARM0[_check_side(side)].copy()


def T_base_arm0_printed(side: str) -> F64:
    """The printed base transform of ``side`` (A4 with the sign erratum fixed, or A5)."""
    return _T_BASE_ARM0_PRINTED[_check_side(side)].copy()


# --- Forward kinematics --------------------------------------------------------------------


def T_offset(j: int) -> F64:
    """Joint-free part of row ``j`` (1..7): ``Rz(off_j) Tz(d_j) Tx(a_j) Rx(α_j)``, (4, 4).

    ``T_{j-1,j}(q_j) = Rz(q_j) · T_offset(j)``: the joint rotates about z_{j-1} through the
    origin of frame j-1. The URDF's fixed ``_axis`` joints and the MJCF body poses use it.
    """
    i = j - 1
    return (
        se3.rot_z(float(DH_THETA_OFFSET_RAD[i]))
        @ se3.trans(0.0, 0.0, float(DH_D_M[i]))
        @ se3.trans(float(DH_A_M[i]), 0.0, 0.0)
        @ se3.rot_x(float(DH_ALPHA_RAD[i]))
    )


def T_joint(j: int, q_j: float) -> F64:
    """D-H transform ``T_{j-1,j}`` of row ``j`` (1..7) at joint angle ``q_j`` [rad], (4, 4)."""
    return se3.rot_z(q_j) @ T_offset(j)


def fk_frames(side: str, q: F64) -> list[F64]:
    """Poses of D-H frames 0..7 of ``side`` in ``yumi_base_link``.

    Args:
        side: ``"r"`` or ``"l"``.
        q: arm joint angles [rad], shape (7,), chain order.

    Returns:
        Eight 4×4 transforms ``T_base_j``, j = 0 (arm base) .. 7 (flange).
    """
    q = _check_q(q)
    frames = [T_base_arm0(side)]
    for j in range(1, N_ARM_JOINTS + 1):
        frames.append(frames[-1] @ T_joint(j, float(q[j - 1])))
    return frames


def fk_flange(side: str, q: F64) -> F64:
    """``T_base_flange`` (D-H frame 7, ``yumi_link_7_{s}``) of ``side`` at ``q`` [rad], (4, 4)."""
    return fk_frames(side, q)[-1]


def T_flange_tcp() -> F64:
    """Gripper TCP in the flange frame: ``TCP_OFFSET_M`` along flange z, (4, 4)."""
    return se3.trans(0.0, 0.0, TCP_OFFSET_M)


def fk_tcp(side: str, q: F64) -> F64:
    """``T_base_tcp`` (``gripper_{s}_tcp``) of ``side`` at ``q`` [rad], (4, 4)."""
    return fk_flange(side, q) @ T_flange_tcp()


def within_limits(q: F64, margin_rad: float = 0.0) -> bool:
    """True if every joint of ``q`` [rad] is at least ``margin_rad`` inside its limits."""
    q = _check_q(q)
    return bool(np.all(q >= Q_MIN_RAD + margin_rad) and np.all(q <= Q_MAX_RAD - margin_rad))


# --- Home configuration --------------------------------------------------------------------

MIRROR_JOINT_SIGNS: F64 = _frozen([-1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
"""``q_l = MIRROR_JOINT_SIGNS * q_r`` mirrors the right arm's frames about the XZ plane.

Because A5 ≈ mirror(A4), every D-H frame origin of the left arm at the mirrored joints is
the XZ-mirror of the right arm's, and so is the orientation of frames 0, 2, 4, 6, 7 (flange)
and the TCP (``R_l = M R_r M``, ``M = diag(1, −1, 1)``); frames 1, 3, 5 come out turned by
an extra half turn about their x axis. Exact up to the 3-digit rounding of the printed
bases (≈ 2e-4 m at the flange).
"""


def mirror_q(q: F64) -> F64:
    """Joint vector [rad] of the other arm that mirrors ``q`` about the XZ plane, (7,)."""
    return np.asarray(MIRROR_JOINT_SIGNS * _check_q(q), dtype=float)


# Found offline by damped least squares on this module's FK, then polished with Newton
# steps on the TCP task alone: right TCP at (0.40, -0.20, 0.12) m in yumi_base_link
# (TCP error < 1e-10 m), gripper z straight down, gripper x forward (fingers open along Y),
# elbow (D-H frame 4) out to the side at about (0.25, -0.40, 0.43) m, joints near the middle
# of their ranges. ≥ 40° inside every limit; smallest singular value of the 6×7 TCP Jacobian
# 0.16 (m or rad per rad). The left arm is its mirror (MIRROR_JOINT_SIGNS).
_Q_HOME_R = [
    0.9402881954,
    -1.1033394627,
    -1.1589496195,
    0.6844717453,
    -1.9856707444,
    1.1248101356,
    -2.2153183976,
]
Q_HOME_RAD: dict[str, F64] = {
    "r": _frozen(_Q_HOME_R),
    "l": _frozen(MIRROR_JOINT_SIGNS * np.array(_Q_HOME_R)),
}
"""Home configuration per side [rad], shape (7,), chain order."""


def _check_side(side: str) -> str:
    if side not in SIDES:
        raise ValueError(f"side must be 'r' or 'l', got {side!r}")
    return side


def _check_q(q: F64) -> F64:
    q = np.asarray(q, dtype=float)
    if q.shape != (N_ARM_JOINTS,):
        raise ValueError(f"arm joint vector must have shape (7,), got {q.shape}")
    return q
