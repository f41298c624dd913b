"""The Perception Neuron 59-bone skeleton template and its forward kinematics.

Conventions (BVH, as Axis Neuron streams and exports it):

* Lengths in metres (Axis Neuron writes centimetres; convert at the parser).
* World frame: Y up, the character faces +Z, the character's left is +X, so in the
  T-pose the right arm extends along -X and the left arm along +X.
* Every bone frame is parallel to the world frame in the T-pose (all local rotations
  identity); a bone's ``offset`` is the position of its origin in its parent's frame.
* Forward kinematics: ``p_child = p_parent + R_parent @ offset_child`` and
  ``q_child = q_parent ⊗ q_local_child`` (quaternions ``wxyz``).

Two bone orders exist for the 59-bone body. :data:`PN59` is the standard Axis Neuron
order that the live TCP stream uses (``... Spine2, Spine3, Neck, Head ...``, shoulders under
``Spine3``). Axis exports such as ``pn_sit_stand_axis.bvh`` name the same slots
``... Spine2, Neck, Neck1, Head ...`` with the shoulders under ``Spine2``: that is
:data:`PN59_NECK1`. All other indices (legs, arms, hands, fingers) are identical, so code
that addresses bones by :func:`Skeleton.index` works on both.

The offsets are our own, written for an average adult of about 1.75 m (hip height
0.95 m, shoulder joints 0.35 m apart at 1.45 m, upper arm 0.28 m, forearm 0.25 m, hand
0.18 m, arm span about 1.77 m); they are not taken from any recording.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from gulim_console.errors import CaptureError
from gulim_console.math.quat import F64

Side = Literal["r", "l"]
Finger = Literal["index", "middle"]

_SIDE_PREFIX: dict[str, str] = {"r": "Right", "l": "Left"}
_FINGERTIP_BONE: dict[str, str] = {"index": "HandIndex3", "middle": "HandMiddle3"}


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A bone hierarchy in BVH conventions (see the module docstring).

    Attributes:
        names: bone names, shape (n,), parents before children.
        parents: index of each bone's parent, shape (n,); -1 for the root.
        offsets_m: origin of each bone in its parent's frame [m], shape (n, 3), read-only.
            The root's offset is added to the root position given to FK.
    """

    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets_m: F64
    _index: dict[str, int] = field(init=False, repr=False, compare=False)
    _jumps: tuple[NDArray[np.intp], ...] = field(init=False, repr=False, compare=False)
    _ancestors: F64 = field(init=False, repr=False, compare=False)
    _child_parents: NDArray[np.intp] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = len(self.names)
        offsets = np.array(self.offsets_m, dtype=float)
        if offsets.shape != (n, 3) or len(self.parents) != n:
            raise CaptureError(
                f"skeleton needs n names, n parents and (n, 3) offsets; got {n} names, "
                f"{len(self.parents)} parents, offsets {offsets.shape}"
            )
        if len(set(self.names)) != n:
            raise CaptureError("skeleton bone names are not unique")
        if n == 0 or self.parents[0] != -1:
            raise CaptureError("skeleton bone 0 must be the root (parent -1)")
        for i, p in enumerate(self.parents[1:], start=1):
            if not 0 <= p < i:
                raise CaptureError(f"bone {self.names[i]!r}: parent {p} must come before it")
        offsets.flags.writeable = False
        object.__setattr__(self, "offsets_m", offsets)
        object.__setattr__(self, "_index", {name: i for i, name in enumerate(self.names)})
        # FK by pointer jumping: after round k each bone holds the product of its
        # 2**k nearest rotations up the chain, so depth d needs ceil(log2(d + 1)) rounds
        # of whole-skeleton products instead of one small product per level. Index n is
        # an identity sentinel above the root.
        up = np.array([n, *self.parents[1:]], dtype=np.intp)
        up = np.append(up, n)
        jumps = []
        while (up[:n] != n).any():
            jumps.append(up.copy())
            up = up[up]
        object.__setattr__(self, "_jumps", tuple(jumps))
        # Positions: p_i = p_root + sum over the chain root..i (root excluded) of each
        # bone's offset rotated by its parent; _ancestors[i, j - 1] = 1 for j on it.
        anc = np.zeros((n, n - 1))
        for i in range(1, n):
            j = i
            while j > 0:
                anc[i, j - 1] = 1.0
                j = self.parents[j]
        anc.flags.writeable = False
        object.__setattr__(self, "_ancestors", anc)
        object.__setattr__(self, "_child_parents", np.array(self.parents[1:], dtype=np.intp))

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of bone ``name``.

        Raises:
            CaptureError: if the skeleton has no such bone.
        """
        try:
            return self._index[name]
        except KeyError:
            raise CaptureError(f"skeleton has no bone named {name!r}") from None

    def bone_length_m(self, name: str) -> float:
        """Distance [m] from the parent's origin to bone ``name``'s origin."""
        return float(np.linalg.norm(self.offsets_m[self.index(name)]))


def hand_bone(side: Side) -> str:
    """Name of the hand (wrist) bone of ``side`` ("r" or "l"), e.g. ``RightHand``."""
    return f"{_side_prefix(side)}Hand"


def fingertip_bone(side: Side, finger: Finger) -> str:
    """Name of the bone whose frame is the fingertip frame of ``finger``.

    The distal phalanx bone (``RightHandIndex3`` / ``RightHandMiddle3`` and the ``Left``
    counterparts): its frame rotates with the last finger joint, and its origin is the
    last joint before the fingertip end site.
    """
    try:
        tip = _FINGERTIP_BONE[finger]
    except KeyError:
        raise CaptureError(f"finger must be 'index' or 'middle', got {finger!r}") from None
    return f"{_side_prefix(side)}{tip}"


def finger_chain(side: Side, finger: str) -> tuple[str, ...]:
    """Bones of one finger from the hand outwards, e.g. ``RightInHandIndex`` … ``Index3``.

    Args:
        side: "r" or "l".
        finger: "thumb", "index", "middle", "ring" or "pinky".
    """
    prefix = _side_prefix(side)
    name = finger.capitalize()
    if name == "Thumb":
        return tuple(f"{prefix}HandThumb{k}" for k in (1, 2, 3))
    if name not in ("Index", "Middle", "Ring", "Pinky"):
        raise CaptureError(f"unknown finger {finger!r}")
    return (f"{prefix}InHand{name}", *(f"{prefix}Hand{name}{k}" for k in (1, 2, 3)))


def world_poses(skel: Skeleton, root_p_m: F64, local_q_wxyz: F64) -> tuple[F64, F64]:
    """Forward kinematics: world pose of every bone.

    Leading batch dimensions are allowed (e.g. many frames at once).

    Args:
        skel: the hierarchy and offsets.
        root_p_m: root position in the BVH world [m], shape (..., 3); the root bone's
            offset is added to it.
        local_q_wxyz: each bone's rotation relative to its parent (the root's relative to
            the world), unit quaternions wxyz, shape (..., n, 4).

    Returns:
        ``(p_world, q_world)``: bone origins [m], shape (..., n, 3), and world
        orientations wxyz, shape (..., n, 4).

    Raises:
        CaptureError: on wrong shapes or non-finite input.
    """
    n = len(skel)
    root_p = np.asarray(root_p_m, dtype=float)
    local_q = np.asarray(local_q_wxyz, dtype=float)
    if local_q.shape[-2:] != (n, 4) or root_p.shape[-1:] != (3,):
        raise CaptureError(
            f"FK needs root (..., 3) and local rotations (..., {n}, 4); "
            f"got {root_p.shape} and {local_q.shape}"
        )
    if not np.all(np.isfinite(root_p)):
        raise CaptureError("FK input contains NaN or infinite values")
    return _fk(skel, root_p + skel.offsets_m[0], skel.offsets_m, local_q)


def world_poses_translated(skel: Skeleton, local_p_m: F64, local_q_wxyz: F64) -> tuple[F64, F64]:
    """Forward kinematics with a translation per bone and frame (BVH position channels).

    Same semantics as :func:`world_poses`, except that each bone's origin in its parent's
    frame is given per frame instead of taken from ``skel.offsets_m`` (the root's row is its
    world position; its offset is not added). Vectorised over leading batch dimensions.

    Args:
        skel: the hierarchy (its offsets are not used).
        local_p_m: each bone's origin in its parent's frame (the root's in the world) [m],
            shape (..., n, 3).
        local_q_wxyz: each bone's rotation relative to its parent, shape (..., n, 4).

    Returns:
        ``(p_world, q_world)``, shapes (..., n, 3) and (..., n, 4).

    Raises:
        CaptureError: on wrong shapes or non-finite input.
    """
    n = len(skel)
    local_p = np.asarray(local_p_m, dtype=float)
    local_q = np.asarray(local_q_wxyz, dtype=float)
    if local_q.shape[-2:] != (n, 4) or local_p.shape[-2:] != (n, 3):
        raise CaptureError(
            f"FK needs local translations (..., {n}, 3) and rotations (..., {n}, 4); "
            f"got {local_p.shape} and {local_q.shape}"
        )
    if not np.all(np.isfinite(local_p)):
        raise CaptureError("FK input contains NaN or infinite values")
    return _fk(skel, local_p[..., 0, :], local_p, local_q)


def _fk(skel: Skeleton, root_world_p: F64, local_p: F64, local_q: F64) -> tuple[F64, F64]:
    # local_p is (n, 3) (the template offsets) or (..., n, 3) (per frame); row 0 unused.
    n = len(skel)
    if not np.isfinite(local_q).all():
        raise CaptureError("FK input contains NaN or infinite values")
    norms_sq = np.einsum("...i,...i->...", local_q, local_q)
    if (norms_sq < 1e-18).any():
        raise CaptureError("FK input contains a zero quaternion")
    acc = np.empty((*local_q.shape[:-2], n + 1, 4))
    acc[..., :n, :] = local_q / np.sqrt(norms_sq)[..., None]
    acc[..., n, :] = (1.0, 0.0, 0.0, 0.0)
    for up in skel._jumps:
        acc = _qmul(acc[..., up, :], acc)
    q_world = acc[..., :n, :]
    R_world = _qmat(q_world)
    arms = (R_world[..., skel._child_parents, :, :] @ local_p[..., 1:, :, None])[..., 0]
    p_world = skel._ancestors @ arms + root_world_p[..., None, :]
    return p_world, q_world


def _hamilton_matrix() -> F64:
    """H with ``(a ⊗ b)_i = sum_jk a_j b_k H[4 j + k, i]``: a batched product is then one
    outer product and one matmul, cheaper than sixteen sliced multiplies at FK's sizes."""
    terms = (
        (0, 0, 0, 1), (0, 1, 1, -1), (0, 2, 2, -1), (0, 3, 3, -1),
        (1, 0, 1, 1), (1, 1, 0, 1), (1, 2, 3, 1), (1, 3, 2, -1),
        (2, 0, 2, 1), (2, 1, 3, -1), (2, 2, 0, 1), (2, 3, 1, 1),
        (3, 0, 3, 1), (3, 1, 2, 1), (3, 2, 1, -1), (3, 3, 0, 1),
    )  # fmt: skip
    H = np.zeros((16, 4))
    for i, j, k, sign in terms:
        H[4 * j + k, i] = sign
    H.flags.writeable = False
    return H


_HAMILTON = _hamilton_matrix()


def _qmul(a: F64, b: F64) -> F64:
    """Batched Hamilton product ``a ⊗ b`` of same-shape (..., 4) arrays."""
    outer = a[..., :, None] * b[..., None, :]
    return outer.reshape(*a.shape[:-1], 16) @ _HAMILTON


def _qmat(q: F64) -> F64:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) (no checks: FK's own)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty((*q.shape[:-1], 3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def identity_rotations(skel: Skeleton) -> F64:
    """Local rotations of the T-pose (all identity), shape (n, 4)."""
    q = np.zeros((len(skel), 4))
    q[:, 0] = 1.0
    return q


def template_for_names(names: tuple[str, ...] | list[str]) -> Skeleton:
    """The built-in template whose bone order is exactly ``names``.

    Raises:
        CaptureError: if neither :data:`PN59` nor :data:`PN59_NECK1` matches.
    """
    names = tuple(names)
    for skel in (PN59, PN59_NECK1):
        if skel.names == names:
            return skel
    raise CaptureError(
        f"bone order matches no built-in Perception Neuron template ({len(names)} bones)"
    )


def _side_prefix(side: str) -> str:
    try:
        return _SIDE_PREFIX[side]
    except KeyError:
        raise CaptureError(f"side must be 'r' or 'l', got {side!r}") from None


# --- The template -------------------------------------------------------------------------
# Right-side offsets [m]; the left side is the mirror image (x -> -x).
_LEG_R: tuple[tuple[str, tuple[float, float, float]], ...] = (
    ("UpLeg", (-0.090, 0.000, 0.000)),
    ("Leg", (0.000, -0.430, 0.000)),
    ("Foot", (0.000, -0.430, 0.000)),
)
_ARM_R: tuple[tuple[str, tuple[float, float, float]], ...] = (
    ("Shoulder", (-0.035, 0.060, 0.000)),
    ("Arm", (-0.140, 0.000, 0.000)),
    ("ForeArm", (-0.280, 0.000, 0.000)),
    ("Hand", (-0.250, 0.000, 0.000)),
)
# Hand, palm down in the T-pose: fingers along -X, back of the hand +Y, thumb forward +Z.
_FINGERS_R: tuple[tuple[str, tuple[tuple[float, float, float], ...]], ...] = (
    ("Thumb", ((-0.022, -0.012, 0.028), (-0.030, -0.004, 0.018), (-0.026, -0.002, 0.012))),
    ("Index", ((-0.012, 0.004, 0.020), (-0.068, -0.002, 0.010), (-0.040, 0.0, 0.0),
               (-0.024, 0.0, 0.0))),
    ("Middle", ((-0.012, 0.005, 0.006), (-0.070, 0.000, 0.002), (-0.045, 0.0, 0.0),
                (-0.028, 0.0, 0.0))),
    ("Ring", ((-0.012, 0.004, -0.007), (-0.065, -0.001, -0.005), (-0.042, 0.0, 0.0),
              (-0.026, 0.0, 0.0))),
    ("Pinky", ((-0.012, 0.002, -0.018), (-0.057, -0.004, -0.010), (-0.032, 0.0, 0.0),
               (-0.019, 0.0, 0.0))),
)  # fmt: skip


def _build(neck1: bool) -> Skeleton:
    names: list[str] = []
    parents: list[int] = []
    offsets: list[tuple[float, float, float]] = []

    def add(name: str, parent: str | None, offset: tuple[float, float, float]) -> None:
        names.append(name)
        parents.append(-1 if parent is None else names.index(parent))
        offsets.append(offset)

    def mirror(o: tuple[float, float, float], side: str) -> tuple[float, float, float]:
        return o if side == "Right" else (-o[0], o[1], o[2])

    add("Hips", None, (0.0, 0.0, 0.0))
    for side in ("Right", "Left"):
        parent = "Hips"
        for bone, off in _LEG_R:
            add(side + bone, parent, mirror(off, side))
            parent = side + bone
    add("Spine", "Hips", (0.0, 0.110, 0.0))
    add("Spine1", "Spine", (0.0, 0.110, 0.0))
    add("Spine2", "Spine1", (0.0, 0.110, 0.0))
    if neck1:
        # Same world positions as the Spine3 variant: Neck sits where Neck does there.
        add("Neck", "Spine2", (0.0, 0.180, 0.0))
        add("Neck1", "Neck", (0.0, 0.050, 0.0))
        add("Head", "Neck1", (0.0, 0.050, 0.0))
        chest, chest_to_shoulder_y = "Spine2", 0.170
    else:
        add("Spine3", "Spine2", (0.0, 0.110, 0.0))
        add("Neck", "Spine3", (0.0, 0.070, 0.0))
        add("Head", "Neck", (0.0, 0.100, 0.0))
        chest, chest_to_shoulder_y = "Spine3", 0.060
    for side in ("Right", "Left"):
        parent = chest
        for bone, off in _ARM_R:
            if bone == "Shoulder":
                off = (off[0], chest_to_shoulder_y, off[2])
            add(side + bone, parent, mirror(off, side))
            parent = side + bone
        hand = side + "Hand"
        for finger, segs in _FINGERS_R:
            if finger == "Thumb":
                bones = [f"{side}HandThumb{k}" for k in (1, 2, 3)]
            else:
                bones = [f"{side}InHand{finger}"] + [f"{side}Hand{finger}{k}" for k in (1, 2, 3)]
            parent = hand
            for bone, off in zip(bones, segs, strict=True):
                add(bone, parent, mirror(off, side))
                parent = bone
    return Skeleton(names=tuple(names), parents=tuple(parents), offsets_m=np.array(offsets))


PN59: Skeleton = _build(neck1=False)
"""Standard Axis Neuron 59-bone order (``Spine3``), as the live stream sends it."""

PN59_NECK1: Skeleton = _build(neck1=True)
"""The same body in the Axis export order (``Neck``, ``Neck1`` instead of ``Spine3``,
``Neck``; shoulders under ``Spine2``), as in ``pn_sit_stand_axis.bvh``."""

DEFAULT_ROOT_P_M: F64 = np.array([0.0, 0.95, 0.0])
DEFAULT_ROOT_P_M.flags.writeable = False
"""Hip height of the template standing upright [m] (BVH world, Y up)."""
