"""A human-like synthetic operator wearing the Perception Neuron suit.

It performs a pick-and-place with GuLiM gestures on both hands, repeating every
``cycle_s``. Everything is a pure function of the time given in (no clock, no I/O) and of the
seed, so a frame at ``t`` is the same in every process and every run.

Schedule of one cycle for the right hand, nominal ``cycle_s = 12`` (all times scale with
``cycle_s / 12``; finger transitions always take ``transition_s``, 0.3 s by default). The
left hand runs the mirrored schedule ``left_lag_s`` (0.6 s) later.

=========  ==============  ======  =======  ===========================================
phase      t [s]           clutch  gripper  what the operator does
=========  ==============  ======  =======  ===========================================
idle       0.0 – 1.0       off     open     relaxed at the start pose, fingers straight
reach      1.0 – 3.0       on      open     bends the middle finger (1.0–1.3), then moves
                                            the hand forward/down by ``reach_m`` (1.4–3.0)
grasp      3.0 – 3.8       on      closed   bends the index finger (3.0–3.3), hand still
move       3.8 – 5.6       on      closed   moves the hand out and up by ``move_m``
release    5.6 – 6.2       on      open     straightens the index (5.6–5.9)
reindex    6.2 – 8.2       off     open     straightens the middle (6.2–6.5), brings the
                                            hand back to the start pose (6.6–8.2)
move       8.2 – 9.8       on      open     bends the middle (8.2–8.5), then brings the
                                            robot back: the hand moves by minus the
                                            first two moves (8.6–9.8)
release    9.8 – 10.4      off     open     straightens the middle (9.8–10.1)
reindex    10.4 – 11.4     off     open     returns to the start pose
idle       11.4 – 12.0     off     open     relaxed
=========  ==============  ======  =======  ===========================================

The ``clutch`` and ``gripper`` flags of :class:`Phase` are the operator's intent: they switch
at the start of a finger transition, and the finger crosses the paper's threshold within
``transition_s`` after that (curls: straight ``straight_curl_deg`` 20°, middle bent
``middle_bent_curl_deg`` 150° -> indicator 0.26 < 0.5, index bent ``index_bent_curl_deg``
170° -> indicator 0.09 < 0.2; straight reads 0.98). Between waypoints the hand follows
minimum-jerk profiles; a deterministic physiological tremor (8–12 Hz, ``tremor_m`` peak per
axis) and a slow postural sway of the hips are added.

With ``reaction_s`` set, the cycle is instead timed like a person doing it (the *timed*
schedule, used by the operator profiles of :mod:`.profiles`): the same actions in the same
order, but each finger gesture is followed by ``transition_s + reaction_s`` (plus the
nominal holds: 0.4 s after grasping, 0.2 s after each release) before the next action,
each hand movement by ``reaction_s``, the idle periods stay 1.0 s and 0.6 s, and the five
hand movements share what is left of ``cycle_s`` in their nominal proportions (1.6, 1.8,
1.6, 1.2, 1.0).

The arm posture is solved analytically per frame (shoulder ball joint, elbow hinge,
two-link IK with the template's upper-arm and forearm lengths, the elbow swivelled to hang
down and out); the forearm takes the twist about its axis and the wrist the rest, so the
FK'd hand bone lands exactly on the wanted pose.

:meth:`SyntheticOperator.stream_frame` gives a frame in the live stream's form: the bytes
Axis Neuron would broadcast for it (string format, with displacement, YXZ, centimetres,
float32 printed ``%f``; see :mod:`.axis_format`). The synthetic capture source decodes
those bytes with the live client's decoder, so nothing downstream can tell it from a suit.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from gulim_console.capture.axis_format import StreamLayout, format_axis_frame
from gulim_console.capture.skeleton import (
    DEFAULT_ROOT_P_M,
    PN59,
    Side,
    Skeleton,
    finger_chain,
    identity_rotations,
    world_poses,
)
from gulim_console.errors import ConfigError
from gulim_console.math import quat
from gulim_console.math.quat import F64

PhaseName = Literal["idle", "reach", "grasp", "move", "release", "reindex"]


class Phase(NamedTuple):
    """What one hand of the synthetic operator is doing.

    Attributes:
        name: "idle", "reach", "grasp", "move", "release" or "reindex".
        clutch_engaged: the operator means the middle finger to be bent (arm enabled).
        gripper_closed: the operator means the index finger to be bent (gripper closed).
    """

    name: PhaseName
    clutch_engaged: bool
    gripper_closed: bool


@dataclass(frozen=True)
class FingerCurls:
    """Total curl of each finger [deg], distributed over its joints."""

    thumb: float
    index: float
    middle: float
    ring: float
    pinky: float

    def as_array(self) -> F64:
        """The curls in field order (thumb, index, middle, ring, pinky) [deg], shape (5,)."""
        return np.array([self.thumb, self.index, self.middle, self.ring, self.pinky])


@dataclass(frozen=True)
class SyntheticOperatorConfig:
    """Parameters of the synthetic operator (defaults: an unhurried, steady operator).

    Attributes:
        cycle_s: period of the whole task [s]; the schedule scales with ``cycle_s / 12``.
        rate_hz: frame rate a capture stage should sample it at [Hz].
        reach_m: length of the forward/down reach [m], 0.05–0.25.
        move_m: length of the sideways/up move while grasping [m], 0.03–0.20.
        transition_s: duration of each finger bend or straightening [s].
        straight_curl_deg: total curl of a relaxed, "straight" finger [deg].
        index_bent_curl_deg: total index curl when grasping [deg].
        middle_bent_curl_deg: total middle curl when the clutch is engaged [deg].
        left_lag_s: how much later the left hand runs the schedule [s].
        tremor_m: peak tremor per axis of the wrist position [m].
        tremor_rad: peak tremor per axis of the hand orientation [rad].
        sway_m: peak postural sway of the hips in the horizontal plane [m].
        seed: seed of the pseudo-random tremor and sway phases.
        reaction_s: ``None``: the nominal schedule scaled by ``cycle_s / 12``. A number:
            the timed schedule (module docstring), the operator pausing this long [s]
            after each gesture and each movement before the next action.
    """

    cycle_s: float = 12.0
    rate_hz: float = 100.0
    reach_m: float = 0.12
    move_m: float = 0.12
    transition_s: float = 0.3
    straight_curl_deg: float = 20.0
    index_bent_curl_deg: float = 170.0
    middle_bent_curl_deg: float = 150.0
    left_lag_s: float = 0.6
    tremor_m: float = 0.001
    tremor_rad: float = 0.002
    sway_m: float = 0.002
    seed: int = 0
    reaction_s: float | None = None

    def __post_init__(self) -> None:
        if self.reaction_s is None:
            timing = (
                0.0 < self.transition_s <= 0.75 * _MIN_GAP_NOMINAL_S * self.cycle_s / 12.0,
                "transition_s must be positive and fit the schedule (<= 0.3 s per 12 s cycle)",
            )
        else:
            timing = (
                0.0 <= self.reaction_s <= 2.0
                and 0.0 < self.transition_s <= 1.0
                and _timed_movement_scale(self) * min(_TIMED_MOVES_NOMINAL_S) >= _MIN_TIMED_MOVE_S,
                "timed schedule: reaction_s must be within 0–2 s, transition_s within 0–1 s, "
                f"and cycle_s long enough that every hand movement lasts >= "
                f"{_MIN_TIMED_MOVE_S} s",
            )
        checks = [
            (self.cycle_s >= 6.0, "cycle_s must be >= 6 s"),
            (self.rate_hz > 0.0, "rate_hz must be positive"),
            (0.05 <= self.reach_m <= 0.25, "reach_m must be within 0.05–0.25 m"),
            (0.03 <= self.move_m <= 0.20, "move_m must be within 0.03–0.20 m"),
            timing,
            (
                0.0 <= self.straight_curl_deg < 100.0,
                "straight_curl_deg must be within 0–100°",
            ),
            (120.0 < self.middle_bent_curl_deg <= 180.0, "middle_bent_curl_deg must be 120–180°"),
            (157.0 < self.index_bent_curl_deg <= 180.0, "index_bent_curl_deg must be 157–180°"),
            (abs(self.left_lag_s) < 0.1 * self.cycle_s, "left_lag_s must be < cycle_s / 10"),
            (0.0 <= self.tremor_m <= 0.01, "tremor_m must be within 0–10 mm"),
            (0.0 <= self.tremor_rad <= 0.05, "tremor_rad must be within 0–0.05 rad"),
            (0.0 <= self.sway_m <= 0.02, "sway_m must be within 0–20 mm"),
        ]
        for ok, message in checks:
            if not ok:
                raise ConfigError(f"SyntheticOperatorConfig: {message}")


# Nominal schedule (12 s cycle): phase starts [s] with the intended finger states.
_PHASES_NOMINAL: tuple[tuple[float, Phase], ...] = (
    (0.0, Phase("idle", False, False)),
    (1.0, Phase("reach", True, False)),
    (3.0, Phase("grasp", True, True)),
    (3.8, Phase("move", True, True)),
    (5.6, Phase("release", True, False)),
    (6.2, Phase("reindex", False, False)),
    (8.2, Phase("move", True, False)),
    (9.8, Phase("release", False, False)),
    (10.4, Phase("reindex", False, False)),
    (11.4, Phase("idle", False, False)),
)
# Wrist waypoint knots (nominal time [s], waypoint): min-jerk between consecutive knots.
_HAND_KNOTS_NOMINAL: tuple[tuple[float, str], ...] = (
    (0.0, "start"),
    (1.4, "start"),
    (3.0, "reach"),
    (3.8, "reach"),
    (5.6, "move"),
    (6.6, "move"),
    (8.2, "start"),
    (8.6, "start"),
    (9.8, "second"),
    (10.4, "second"),
    (11.4, "start"),
    (12.0, "start"),
)
# Shortest nominal gap between a finger edge and the next event (hand motion or edge).
_MIN_GAP_NOMINAL_S = 0.4
_NOMINAL_CYCLE_S = 12.0

# The timed schedule (``reaction_s`` set): the same cycle as actions. ("wait", s);
# ("edge", phase, hold_s): a finger gesture starts, then transition + reaction + hold;
# ("phase", phase): the phase name changes, no gesture; ("move", waypoint, nominal_s).
_TimedAction = (
    tuple[Literal["wait"], float]
    | tuple[Literal["edge"], Phase, float]
    | tuple[Literal["phase"], Phase]
    | tuple[Literal["move"], str, float]
)
_TIMED_ACTIONS: tuple[_TimedAction, ...] = (
    ("wait", 1.0),
    ("edge", Phase("reach", True, False), 0.0),
    ("move", "reach", 1.6),
    ("edge", Phase("grasp", True, True), 0.4),
    ("phase", Phase("move", True, True)),
    ("move", "move", 1.8),
    ("edge", Phase("release", True, False), 0.2),
    ("edge", Phase("reindex", False, False), 0.0),
    ("move", "start", 1.6),
    ("edge", Phase("move", True, False), 0.0),
    ("move", "second", 1.2),
    ("edge", Phase("release", False, False), 0.2),
    ("phase", Phase("reindex", False, False)),
    ("move", "start", 1.0),
    ("phase", Phase("idle", False, False)),
    ("wait", 0.6),
)
_TIMED_MOVES_NOMINAL_S = tuple(a[2] for a in _TIMED_ACTIONS if a[0] == "move")
_MIN_TIMED_MOVE_S = 0.25


def timed_cycle_waits_s(cfg: SyntheticOperatorConfig) -> float:
    """Time of one cycle of the timed schedule not spent moving the hand [s].

    Idle periods, gestures (``transition_s + reaction_s`` + holds) and the reaction after
    each movement; ``cycle_s`` minus this is the hand's moving time.
    """
    reaction = cfg.reaction_s or 0.0
    total = 0.0
    for a in _TIMED_ACTIONS:
        if a[0] == "wait":
            total += a[1]
        elif a[0] == "edge":
            total += cfg.transition_s + reaction + a[2]
        elif a[0] == "move":
            total += reaction
    return total


def _timed_movement_scale(cfg: SyntheticOperatorConfig) -> float:
    """Hand movement durations of the timed schedule per nominal second."""
    return (cfg.cycle_s - timed_cycle_waits_s(cfg)) / sum(_TIMED_MOVES_NOMINAL_S)


def _timed_schedule(
    cfg: SyntheticOperatorConfig,
) -> tuple[tuple[tuple[float, Phase], ...], tuple[tuple[float, str], ...]]:
    """Phase starts and wrist knots of the timed schedule (see the module docstring)."""
    reaction = cfg.reaction_s or 0.0
    scale = _timed_movement_scale(cfg)
    phases: list[tuple[float, Phase]] = [(0.0, Phase("idle", False, False))]
    knots: list[tuple[float, str]] = [(0.0, "start")]
    t = 0.0
    for a in _TIMED_ACTIONS:
        if a[0] == "wait":
            t += a[1]
        elif a[0] == "edge":
            phases.append((t, a[1]))
            t += cfg.transition_s + reaction + a[2]
        elif a[0] == "phase":
            phases.append((t, a[1]))
        else:
            if t > knots[-1][0]:
                knots.append((t, knots[-1][1]))  # held still until now
            t += a[2] * scale
            knots.append((t, a[1]))
            t += reaction
    knots.append((cfg.cycle_s, knots[-1][1]))
    return tuple(phases), tuple(knots)


# Right-hand waypoints in the BVH world [m] (Y up, facing +Z, right = -X) for the template
# standing at DEFAULT_ROOT_P_M; the left hand is the mirror image (x -> -x).
_P_START_R = np.array([-0.20, 1.20, 0.22])
_DIR_REACH_R = np.array([0.0, -0.25, 1.0]) / np.linalg.norm([0.0, -0.25, 1.0])
_DIR_MOVE_R = np.array([-0.9, 0.4, 0.0]) / np.linalg.norm([-0.9, 0.4, 0.0])
# Neutral hand: palm down, fingers forward (+Z). Right-hand bone fingers point along -X.
_Q_NEUTRAL_R = quat.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.pi / 2)
# Orientation changes at the waypoints, applied in the world before the neutral rotation.
_Q_WAYPOINT_R: dict[str, F64] = {
    "start": quat.IDENTITY,
    "reach": quat.from_axis_angle(np.array([1.0, 0.0, 0.0]), np.radians(15.0)),
    "move": quat.multiply(
        quat.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.radians(-20.0)),
        quat.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.radians(10.0)),
    ),
    "second": quat.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.radians(-10.0)),
}
# Elbow swivel: the elbow hangs down, a little out and back.
_ELBOW_POLE_R = np.array([-0.35, -1.0, -0.25])
# Share of a finger's total curl taken by each of its joints (InHand, 1, 2, 3).
_CURL_SHARE = (0.05, 0.40, 0.35, 0.20)
_THUMB_SHARE = (0.30, 0.40, 0.30)
_PALM_NORMAL_HAND = np.array([0.0, -1.0, 0.0])
_N_TREMOR = 3


def min_jerk(u: float) -> float:
    """Minimum-jerk profile ``10u³ - 15u⁴ + 6u⁵`` for ``u`` clipped to [0, 1]."""
    u = min(1.0, max(0.0, u))
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def mirror_position(p: F64) -> F64:
    """Mirror a BVH position or vector across the body's sagittal plane (x -> -x)."""
    return np.asarray(p, dtype=float) * np.array([-1.0, 1.0, 1.0])


def mirror_rotation(q: F64) -> F64:
    """Mirror a rotation across the sagittal plane: ``(w, x, y, z) -> (w, x, -y, -z)``."""
    return np.asarray(q, dtype=float) * np.array([1.0, 1.0, -1.0, -1.0])


def slerp(a: F64, b: F64, s: float) -> F64:
    """Spherical interpolation of unit quaternions, ``s`` in [0, 1], shortest path."""
    a = quat.normalize(a)
    b = quat.normalize(b)
    if float(np.dot(a, b)) < 0.0:
        b = -b
    d = quat.multiply(quat.inverse(a), b)
    angle = 2.0 * float(np.arctan2(np.linalg.norm(d[1:]), d[0]))
    if angle < 1e-12:
        return a
    return quat.normalize(quat.multiply(a, quat.from_axis_angle(d[1:], s * angle)))


def solve_arm(
    skel: Skeleton,
    side: Side,
    p_world: F64,
    q_world: F64,
    p_wrist_wanted: F64,
    q_hand_wanted: F64,
    elbow_pole: F64,
) -> tuple[F64, F64, F64]:
    """Analytic arm IK: local rotations of Arm, ForeArm and Hand for a wanted hand pose.

    The shoulder is a ball joint, the elbow a hinge about the upper arm's local ±Y axis
    (flexing swings the forearm towards local +Z, i.e. forward in the T-pose), the forearm
    takes the twist about its own axis and the wrist the remaining swing.

    Args:
        skel: template whose arm bones lie along ∓X in the T-pose.
        side: "r" or "l".
        p_world: current world positions [m], shape (n, 3); only the shoulder chain is read.
        q_world: current world orientations wxyz, shape (n, 4); only ``*Shoulder`` is read.
        p_wrist_wanted: wanted origin of the hand bone in the BVH world [m], shape (3,).
        q_hand_wanted: wanted world orientation of the hand bone, wxyz, shape (4,).
        elbow_pole: world direction the elbow should point to, shape (3,).

    Returns:
        Local rotations (wxyz) of ``*Arm``, ``*ForeArm`` and ``*Hand``. If the wrist is out
        of reach the arm stretches towards it (the hand then misses the target).
    """
    c = _arm_constants(skel, side)
    q_sh = q_world[c.i_shoulder]
    S = p_world[c.i_shoulder] + quat.rotate(q_sh, skel.offsets_m[c.i_arm])
    L1, L2, b, hinge = c.upper_m, c.fore_m, c.bone_dir, c.hinge

    to_wrist = np.asarray(p_wrist_wanted, dtype=float) - S
    d_raw = _norm3(to_wrist)
    u = to_wrist / d_raw if d_raw > 1e-9 else quat.rotate(q_sh, b)
    d = min(max(d_raw, abs(L1 - L2) + 1e-6), (L1 + L2) * (1.0 - 1e-9))
    a = (L1 * L1 - L2 * L2 + d * d) / (2.0 * d)
    r = float(np.sqrt(max(L1 * L1 - a * a, 0.0)))
    n = _perpendicular(np.asarray(elbow_pole, dtype=float), u)
    E = S + a * u + r * n
    u1 = (E - S) / L1
    u2 = (S + d * u - E) / L2
    z_w = u2 - float(np.dot(u2, u1)) * u1
    z_norm = _norm3(z_w)
    z_w = z_w / z_norm if z_norm > 1e-9 else _perpendicular(-n, u1)
    phi = math.atan2(_norm3(_cross3(u1, u2)), float(np.dot(u1, u2)))

    M_world = np.column_stack([u1, z_w, _cross3(u1, z_w)])
    q_arm_world = quat.from_matrix(M_world @ c.bone_frame_t)
    q_arm_local = quat.multiply(quat.inverse(q_sh), q_arm_world)
    q_hinge = quat.from_axis_angle(hinge, phi)

    # Remainder after the hinge, split into twist about the forearm axis and wrist swing.
    rem = quat.multiply(
        quat.inverse(quat.multiply(q_arm_world, q_hinge)), quat.normalize(q_hand_wanted)
    )
    b_hand = c.hand_dir
    twist = np.concatenate([[rem[0]], float(np.dot(rem[1:], b_hand)) * b_hand])
    tn = float(np.sqrt(twist @ twist))
    twist = twist / tn if tn > 1e-9 else quat.IDENTITY.copy()
    swing = quat.multiply(quat.inverse(twist), rem)
    return q_arm_local, quat.multiply(q_hinge, twist), quat.canonical(quat.normalize(swing))


class _ArmConstants(NamedTuple):
    i_shoulder: int
    i_arm: int
    upper_m: float
    fore_m: float
    bone_dir: F64  # shared by upper arm and forearm
    hinge: F64
    bone_frame_t: F64  # (bone, flex, bone × flex) as rows
    hand_dir: F64


@functools.cache
def _arm_constants(skel: Skeleton, side: Side) -> _ArmConstants:
    """What :func:`solve_arm` needs of the template, once per skeleton and side."""
    prefix = "Right" if side == "r" else "Left"
    i_fa = skel.index(prefix + "ForeArm")
    i_hand = skel.index(prefix + "Hand")
    L1 = float(np.linalg.norm(skel.offsets_m[i_fa]))
    L2 = float(np.linalg.norm(skel.offsets_m[i_hand]))
    b = skel.offsets_m[i_fa] / L1
    hinge = np.array([0.0, 1.0, 0.0]) if side == "r" else np.array([0.0, -1.0, 0.0])
    flex = _cross3(hinge, b)  # where the forearm swings when the elbow flexes
    return _ArmConstants(
        i_shoulder=skel.index(prefix + "Shoulder"),
        i_arm=skel.index(prefix + "Arm"),
        upper_m=L1,
        fore_m=L2,
        bone_dir=b,
        hinge=hinge,
        bone_frame_t=np.array([b, flex, _cross3(b, flex)]),
        hand_dir=skel.offsets_m[i_hand] / L2,
    )


def _norm3(v: F64) -> float:
    """Length of a 3-vector (np.linalg.norm's generality costs more than the math)."""
    return math.sqrt(float(v @ v))


def _cross3(a: F64, b: F64) -> F64:
    """Cross product of two 3-vectors (np.cross's generality costs ~10 µs a call)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def _perpendicular(v: F64, axis: F64) -> F64:
    """Unit part of ``v`` perpendicular to unit ``axis`` (any perpendicular if parallel)."""
    w = v - float(np.dot(v, axis)) * axis
    nw = _norm3(w)
    if nw < 1e-9:
        helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        w = np.cross(axis, helper)
        nw = float(np.linalg.norm(w))
    return w / nw


class SyntheticOperator:
    """The synthetic operator: a deterministic function of time (see the module docstring).

    Instances hold only immutable data derived from the config and the seed.

    Args:
        config: behaviour parameters.
        skeleton: the 59-bone template to animate (:data:`PN59` or ``PN59_NECK1``).
    """

    def __init__(
        self, config: SyntheticOperatorConfig | None = None, skeleton: Skeleton = PN59
    ) -> None:
        self._cfg = config if config is not None else SyntheticOperatorConfig()
        self._skel = skeleton
        cfg = self._cfg
        if cfg.reaction_s is None:
            scale = cfg.cycle_s / _NOMINAL_CYCLE_S
            self._phases = tuple((t * scale, ph) for t, ph in _PHASES_NOMINAL)
            self._hand_knots = tuple((t * scale, w) for t, w in _HAND_KNOTS_NOMINAL)
        else:
            self._phases, self._hand_knots = _timed_schedule(cfg)
        self._clutch_edges = self._edges(lambda ph: ph.clutch_engaged)
        self._gripper_edges = self._edges(lambda ph: ph.gripper_closed)
        p_reach = _P_START_R + cfg.reach_m * _DIR_REACH_R
        self._p_waypoints_r: dict[str, F64] = {
            "start": _P_START_R,
            "reach": p_reach,
            "move": p_reach + cfg.move_m * _DIR_MOVE_R,
            # The second engaged move undoes the reach and the move, so the robot ends the
            # cycle where it began instead of walking out of its workspace cycle by cycle.
            "second": 2.0 * _P_START_R - (p_reach + cfg.move_m * _DIR_MOVE_R),
        }
        rng = np.random.default_rng(cfg.seed)
        # Per side: (position, orientation) × axis × component frequencies and phases.
        self._tremor_hz = rng.uniform(8.0, 12.0, size=(2, 2, 3, _N_TREMOR))
        self._tremor_phase = rng.uniform(0.0, 2.0 * np.pi, size=(2, 2, 3, _N_TREMOR))
        self._sway_hz = rng.uniform(0.15, 0.35, size=2)
        self._sway_phase = rng.uniform(0.0, 2.0 * np.pi, size=2)
        for arr in (self._tremor_hz, self._tremor_phase, self._sway_hz, self._sway_phase):
            arr.flags.writeable = False
        self._curl_joints = {s: self._finger_joints(s) for s in ("r", "l")}
        # The torso stays upright (identity rotations), so its bones only translate with the
        # hips: the shoulders come from one T-pose FK done here.
        self._p_tpose, self._q_tpose = world_poses(
            skeleton, np.zeros(3), identity_rotations(skeleton)
        )
        self._p_tpose.flags.writeable = False
        self._q_tpose.flags.writeable = False
        self._layout = StreamLayout(skeleton)

    @property
    def config(self) -> SyntheticOperatorConfig:
        """The behaviour parameters."""
        return self._cfg

    @property
    def stream_layout(self) -> StreamLayout:
        """How :meth:`stream_values` are laid out (this skeleton, YXZ, centimetres)."""
        return self._layout

    @property
    def skeleton(self) -> Skeleton:
        """The animated template."""
        return self._skel

    def frame_time_s(self, k: int) -> float:
        """Time [s] of frame ``k`` at ``rate_hz``."""
        return k / self._cfg.rate_hz

    def schedule(self, side: Side) -> tuple[tuple[float, float, Phase], ...]:
        """Phases of the first cycle as ``(start_s, end_s, phase)`` for ``side``.

        The left hand's times are shifted by ``left_lag_s``.
        """
        lag = self._lag(side)
        starts = [t for t, _ in self._phases] + [self._cfg.cycle_s]
        return tuple(
            (starts[k] + lag, starts[k + 1] + lag, ph) for k, (_, ph) in enumerate(self._phases)
        )

    def phase(self, t_s: float, side: Side) -> Phase:
        """What hand ``side`` is doing at time ``t_s`` [s]."""
        tau = self._cycle_time(t_s, side)
        current = self._phases[0][1]
        for start, ph in self._phases:
            if tau >= start:
                current = ph
        return current

    def curls_deg(self, t_s: float, side: Side) -> FingerCurls:
        """Total curl of each finger of hand ``side`` at ``t_s`` [deg]."""
        cfg = self._cfg
        tau = self._cycle_time(t_s, side)
        s_mid = self._ramp(tau, self._clutch_edges)
        s_ind = self._ramp(tau, self._gripper_edges)
        straight = cfg.straight_curl_deg
        middle = straight + (cfg.middle_bent_curl_deg - straight) * s_mid
        index = straight + (cfg.index_bent_curl_deg - straight) * s_ind
        return FingerCurls(
            thumb=10.0 + 0.3 * (index - straight),
            index=index,
            middle=middle,
            ring=0.65 * middle + 0.15 * index,
            pinky=0.55 * middle + 0.2 * index,
        )

    def hand_target(self, t_s: float, side: Side) -> tuple[F64, F64]:
        """Wanted pose of the hand bone at ``t_s`` [s], tremor included.

        Returns:
            ``(p_wrist, q_hand)``: hand-bone origin in the BVH world [m], shape (3,), and
            its world orientation wxyz, shape (4,).
        """
        tau = self._cycle_time(t_s, side)
        knots = self._hand_knots
        k = 0
        while k + 1 < len(knots) - 1 and tau >= knots[k + 1][0]:
            k += 1
        (t0, w0), (t1, w1) = knots[k], knots[k + 1]
        s = min_jerk((tau - t0) / (t1 - t0))
        p0, p1 = self._p_waypoints_r[w0], self._p_waypoints_r[w1]
        p = p0 + s * (p1 - p0)
        q_delta = slerp(_Q_WAYPOINT_R[w0], _Q_WAYPOINT_R[w1], s)
        q = quat.multiply(q_delta, _Q_NEUTRAL_R)
        j = 0 if side == "r" else 1
        if side == "l":
            p, q = mirror_position(p), mirror_rotation(q)
        p = p + self._cfg.tremor_m * self._tremor(t_s, j, 0)
        rot = self._cfg.tremor_rad * self._tremor(t_s, j, 1)
        angle = float(np.linalg.norm(rot))
        if angle > 0.0:
            q = quat.multiply(quat.from_axis_angle(rot, angle), q)
        return p, quat.canonical(quat.normalize(q))

    def root_position_m(self, t_s: float) -> F64:
        """Hips position in the BVH world at ``t_s`` [m], shape (3,), with postural sway."""
        sway = np.sin(2.0 * np.pi * self._sway_hz * t_s + self._sway_phase)
        return DEFAULT_ROOT_P_M + self._cfg.sway_m * np.array([sway[0], 0.0, sway[1]])

    def pose(self, t_s: float) -> tuple[F64, F64]:
        """BVH-style pose at ``t_s`` [s].

        Returns:
            ``(root_p, local_q)``: hips position [m], shape (3,), and each bone's rotation
            relative to its parent, wxyz, shape (n, 4).
        """
        skel = self._skel
        root_p = self.root_position_m(t_s)
        local_q = identity_rotations(skel)
        p_w = self._p_tpose + root_p
        q_w = self._q_tpose
        sides: tuple[tuple[Side, F64], ...] = (
            ("r", _ELBOW_POLE_R),
            ("l", mirror_position(_ELBOW_POLE_R)),
        )
        for side, pole in sides:
            prefix = "Right" if side == "r" else "Left"
            p_target, q_target = self.hand_target(t_s, side)
            q_arm, q_fa, q_hand = solve_arm(skel, side, p_w, q_w, p_target, q_target, pole)
            local_q[skel.index(prefix + "Arm")] = q_arm
            local_q[skel.index(prefix + "ForeArm")] = q_fa
            local_q[skel.index(prefix + "Hand")] = q_hand
            # All finger joints at once: joint angle = share of its finger's total curl.
            idx, axes, shares, finger_of = self._curl_joints[side]
            curls = np.radians(self.curls_deg(t_s, side).as_array())
            half = 0.5 * shares * curls[finger_of]
            local_q[idx, 0] = np.cos(half)
            local_q[idx, 1:] = np.sin(half)[:, None] * axes
        return root_p, local_q

    def frame(self, t_s: float) -> tuple[F64, F64]:
        """World pose of every bone at ``t_s`` [s].

        Returns:
            ``(p_world, q_world)``: bone origins in the BVH world [m], shape (n, 3), and
            world orientations wxyz, shape (n, 4).
        """
        return world_poses(self._skel, *self.pose(t_s))

    def stream_values(self, t_s: float) -> F64:
        """The pose at ``t_s`` [s] as Axis Neuron's broadcast floats, shape (354,).

        With displacement: per bone its translation in the parent's frame [cm] (the
        template offsets; the hips: their world position) and its rotation, Euler YXZ
        [deg], in :data:`PN59` slot order (see :mod:`.axis_format`).
        """
        return self._layout.encode(*self.pose(t_s))

    def stream_frame(
        self, t_s: float, avatar_index: int = 0, avatar_name: str = "Avatar00"
    ) -> bytes:
        """The frame at ``t_s`` [s] as the bytes Axis Neuron broadcasts (string format).

        Values are float32 printed ``%f`` as Axis Neuron writes them, so a receiver gets
        what it would get from the suit, rounding included.
        """
        return format_axis_frame(self.stream_values(t_s), avatar_index, avatar_name)

    # --- scripted poses (used by closed-loop operators, e.g. ``eval.operators``) -------
    def neutral_hand_pose(self, side: Side) -> tuple[F64, F64]:
        """The relaxed start pose of hand ``side``, without tremor.

        Returns:
            ``(p_wrist, q_hand)``: hand-bone origin in the BVH world for the hips at
            ``DEFAULT_ROOT_P_M`` [m], shape (3,), and its world orientation wxyz, shape (4,)
            (palm down, fingers forward).
        """
        p, q = _P_START_R.copy(), _Q_NEUTRAL_R.copy()
        if side == "l":
            p, q = mirror_position(p), mirror_rotation(q)
        return p, q

    def shoulder_position_m(self, side: Side, root_p: F64 | None = None) -> F64:
        """World position of the ``*Arm`` bone origin (the shoulder joint) [m], shape (3,)."""
        prefix = "Right" if side == "r" else "Left"
        root = DEFAULT_ROOT_P_M if root_p is None else np.asarray(root_p, dtype=float)
        i_sh = self._skel.index(prefix + "Shoulder")
        i_arm = self._skel.index(prefix + "Arm")
        return (
            self._p_tpose[i_sh]
            + root
            + quat.rotate(self._q_tpose[i_sh], self._skel.offsets_m[i_arm])
        )

    def arm_length_m(self, side: Side) -> float:
        """Upper arm plus forearm length of the template [m] (shoulder to wrist, stretched)."""
        prefix = "Right" if side == "r" else "Left"
        skel = self._skel
        return float(
            np.linalg.norm(skel.offsets_m[skel.index(prefix + "ForeArm")])
            + np.linalg.norm(skel.offsets_m[skel.index(prefix + "Hand")])
        )

    def movement_lengths_m(self) -> tuple[float, ...]:
        """Length of each hand movement of one cycle, in schedule order [m].

        Reach, move, back to the start, the second move, back to the start (the same for
        both hands; tremor excluded).
        """
        w = self._p_waypoints_r
        path = ("start", "reach", "move", "start", "second", "start")
        return tuple(float(np.linalg.norm(w[b] - w[a])) for a, b in itertools.pairwise(path))

    def comfortable_reach_m(self, radius_m: float) -> float:
        """Longest reach along the scripted reach direction within ``radius_m`` of the shoulder.

        The wrist starts at the neutral pose and moves forward/down (the ``reach`` phase);
        this is how far it can go before it is ``radius_m`` [m] from the shoulder joint
        (0 if the start pose already is that far).
        """
        v = _P_START_R - self.shoulder_position_m("r")
        b = float(np.dot(v, _DIR_REACH_R))
        disc = b * b - (float(np.dot(v, v)) - radius_m * radius_m)
        return max(0.0, -b + float(np.sqrt(disc))) if disc >= 0.0 else 0.0

    def frame_for_hands(
        self,
        hands: dict[Side, tuple[F64, F64, FingerCurls]],
        root_p: F64 | None = None,
    ) -> tuple[F64, F64]:
        """World pose of every bone for explicitly given hand poses and finger curls.

        The same arm and finger model as :meth:`frame`, but the hands are wherever the
        caller says (no schedule, no tremor, no sway): closed-loop operators decide the
        hand targets themselves.

        Args:
            hands: per side, ``(p_wrist, q_hand, curls)``: hand-bone origin in the BVH world
                [m], shape (3,), its world orientation wxyz, shape (4,), and finger curls.
            root_p: hips position [m], shape (3,); default ``DEFAULT_ROOT_P_M``.

        Returns:
            ``(p_world, q_world)`` as :meth:`frame`.
        """
        skel = self._skel
        root = DEFAULT_ROOT_P_M if root_p is None else np.asarray(root_p, dtype=float)
        local_q = identity_rotations(skel)
        p_w = self._p_tpose + root
        q_w = self._q_tpose
        for side, (p_target, q_target, curls) in hands.items():
            prefix = "Right" if side == "r" else "Left"
            pole = _ELBOW_POLE_R if side == "r" else mirror_position(_ELBOW_POLE_R)
            q_arm, q_fa, q_hand = solve_arm(skel, side, p_w, q_w, p_target, q_target, pole)
            local_q[skel.index(prefix + "Arm")] = q_arm
            local_q[skel.index(prefix + "ForeArm")] = q_fa
            local_q[skel.index(prefix + "Hand")] = q_hand
            idx, axes, shares, finger_of = self._curl_joints[side]
            half = 0.5 * shares * np.radians(curls.as_array())[finger_of]
            local_q[idx, 0] = np.cos(half)
            local_q[idx, 1:] = np.sin(half)[:, None] * axes
        return world_poses(skel, root, local_q)

    # --- internals -----------------------------------------------------------------------
    def _lag(self, side: Side) -> float:
        return self._cfg.left_lag_s if side == "l" else 0.0

    def _cycle_time(self, t_s: float, side: Side) -> float:
        return float(np.mod(t_s - self._lag(side), self._cfg.cycle_s))

    def _edges(self, flag: Callable[[Phase], bool]) -> tuple[tuple[float, bool], ...]:
        edges: list[tuple[float, bool]] = []
        state = False
        for start, ph in self._phases:
            value = flag(ph)
            if value != state:
                edges.append((start, value))
                state = value
        return tuple(edges)

    def _ramp(self, tau: float, edges: tuple[tuple[float, bool], ...]) -> float:
        # 0 = straight, 1 = bent; each edge starts a min-jerk transition of transition_s.
        # The cycle starts and ends straight, so before the first edge the finger is straight.
        s = 0.0
        for start, value in edges:
            if tau >= start:
                u = min_jerk((tau - start) / self._cfg.transition_s)
                s = u if value else 1.0 - u
        return s

    def _tremor(self, t_s: float, side_idx: int, kind: int) -> F64:
        hz = self._tremor_hz[side_idx, kind]
        ph = self._tremor_phase[side_idx, kind]
        return np.sum(np.sin(2.0 * np.pi * hz * t_s + ph), axis=-1) / _N_TREMOR

    def _finger_joints(self, side: Side) -> tuple[NDArray[np.intp], F64, F64, NDArray[np.intp]]:
        # Per finger joint: bone index, curl axis, share of the curl, finger (FingerCurls
        # field index). Curl axis = finger direction × palm normal, so a positive rotation
        # turns the finger towards the palm: +Z for the right hand, -Z for the left here.
        skel = self._skel
        idx: list[int] = []
        axes: list[F64] = []
        shares: list[float] = []
        finger_of: list[int] = []
        for k, finger in enumerate(f.name for f in fields(FingerCurls)):
            bones = finger_chain(side, finger)
            direction = skel.offsets_m[skel.index(bones[-1])]
            axis = np.cross(direction / np.linalg.norm(direction), _PALM_NORMAL_HAND)
            share = _THUMB_SHARE if finger == "thumb" else _CURL_SHARE
            for bone, sh in zip(bones, share, strict=True):
                idx.append(skel.index(bone))
                axes.append(axis / np.linalg.norm(axis))
                shares.append(sh)
                finger_of.append(k)
        return (
            np.array(idx, dtype=np.intp),
            np.array(axes),
            np.array(shares),
            np.array(finger_of, dtype=np.intp),
        )
