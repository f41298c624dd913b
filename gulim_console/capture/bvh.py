"""BVH motion files: parse any hierarchy, forward kinematics for every frame.

Supported: any joint tree (``ROOT`` / ``JOINT`` / ``End Site``), any number and order of
channels per joint (``Xposition Yposition Zposition`` and ``Xrotation Yrotation Zrotation``
in any order, rotation-only joints or joints with position channels), several roots are
not (the file must have exactly one ``ROOT``).

Conventions
-----------
* Euler channels compose in the order they are listed, as intrinsic rotations:
  ``CHANNELS 3 Yrotation Xrotation Zrotation`` means ``R = Ry(y) · Rx(x) · Rz(z)``
  (degrees in the file). This is the BVH convention Axis Neuron and Blender follow.
* A joint's position channels *replace* its ``OFFSET`` (a missing axis keeps the offset's
  value). Axis Neuron writes 6 channels on every joint with the positions equal to the
  offsets in the reference frame (and the root's ``OFFSET`` equal to its reference
  position), so "offset + channel" would double them; Blender reads them the same way.
* FK as :func:`gulim_console.capture.skeleton.world_poses`: ``p_child = p_parent +
  R_parent @ t_child``, ``q_child = q_parent ⊗ q_local``, quaternions ``wxyz``, the BVH's
  own world frame (Y up for Axis Neuron).

Units
-----
Every length is converted to metres. ``unit_m`` (metres per file unit) overrides the
detection. Without it the unit is detected from the size of the reference pose: the
largest extent of the hierarchy's offsets-only pose (joints and end sites) is compared
with a person's height and the unit among metres (1), centimetres (0.01) and millimetres
(0.001) that makes it closest to 1.7 m (on a log scale) is taken. Axis Neuron exports
centimetres (the sit-to-stand recording spans 182 units → 0.01). A hierarchy with no
extent at all (every offset zero) is taken as metres.

Limits
------
Checked while the hierarchy is read, so a hostile file fails at the offending line, in
time and memory proportional to that line (the parser is a loop with a stack, never
recursive): at most :data:`MAX_DEPTH` nested joints (a chain ``ROOT`` … deepest joint)
and :data:`MAX_JOINTS` joints and as many End Sites. Axis Neuron's full skeleton has 59
joints 13 deep (``Hips`` … ``RightHandMiddle3``). The frames may hold at most
:data:`MAX_JOINT_FRAMES` joint poses (frames × joints): a joint without channels costs
memory in every frame without a byte in the file.

Whether the values are a human body (finite but absurd positions and angles) is not the
parser's business: :mod:`gulim_console.capture.plausibility` judges frames where they are
played (``BvhFileSource`` refuses a file with no plausible frame).

Errors
------
Every problem in a file raises :class:`BvhError` (a :class:`CaptureError`) whose message
starts with ``<file>:<line>:``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gulim_console.capture.skeleton import Skeleton, world_poses_translated
from gulim_console.errors import CaptureError
from gulim_console.math.quat import F64

_ROTATIONS = {"Xrotation": 0, "Yrotation": 1, "Zrotation": 2}
_POSITIONS = {"Xposition": 0, "Yposition": 1, "Zposition": 2}
_UNITS_M = (1.0, 0.01, 0.001)
_PERSON_HEIGHT_M = 1.7

MAX_DEPTH = 64
"""Most joints on one chain from the ``ROOT`` down (Axis Neuron: 13)."""
MAX_JOINTS = 512
"""Most joints in a hierarchy, and most End Sites (Axis Neuron: 59 joints, 13 End Sites)."""
MAX_JOINT_FRAMES = 16_000_000
"""Most frames × joints: about 45 minutes of the 59-joint suit at 100 Hz (some 1.8 GB of
poses, local and world)."""


class BvhError(CaptureError):
    """A BVH file (or text) is malformed; the message names the file and line."""


@dataclass(frozen=True, eq=False)
class Motion:
    """A parsed BVH: the hierarchy and every frame's local pose, in metres.

    Attributes:
        skeleton: the joints (End Sites excluded), offsets in metres.
        channels: per joint, the channel names in file order.
        end_sites: ``(parent joint index, offset [m] shape (3,))`` per End Site.
        frame_time_s: time between frames [s].
        unit_m: metres per file length unit that was applied.
        local_p_m: each joint's origin in its parent's frame (root: world) per frame [m],
            shape (n_frames, n, 3), read-only.
        local_q_wxyz: each joint's rotation relative to its parent per frame, shape
            (n_frames, n, 4), read-only.
        source: the file the motion came from (for messages).
        rotation_deg: each joint's rotation channel values as in the file [deg], in its
            channel order, 0 where it has fewer than three, shape (n_frames, n, 3),
            read-only (what a plausibility check of the angles needs).
    """

    skeleton: Skeleton
    channels: tuple[tuple[str, ...], ...]
    end_sites: tuple[tuple[int, F64], ...]
    frame_time_s: float
    unit_m: float
    local_p_m: F64
    local_q_wxyz: F64
    source: str = "<text>"
    rotation_deg: F64 | None = None
    _world: list[tuple[F64, F64]] = field(default_factory=list, repr=False)

    @property
    def bone_names(self) -> tuple[str, ...]:
        """Joint names in file order (parents before children)."""
        return self.skeleton.names

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.local_q_wxyz.shape[0])

    @property
    def rate_hz(self) -> float:
        """Frame rate [Hz]."""
        return 1.0 / self.frame_time_s

    def world_poses_all(self) -> tuple[F64, F64]:
        """World pose of every joint in every frame, computed once (vectorised).

        Returns:
            ``(p_world [m] shape (n_frames, n, 3), q_world wxyz shape (n_frames, n, 4))``,
            read-only.
        """
        if not self._world:
            # Absurd but finite values (1e308) overflow here; the plausibility check says so.
            with np.errstate(over="ignore", invalid="ignore"):
                p, q = world_poses_translated(self.skeleton, self.local_p_m, self.local_q_wxyz)
            p.flags.writeable = False
            q.flags.writeable = False
            self._world.append((p, q))
        return self._world[0]

    def frame_arrays(self, i: int) -> tuple[F64, F64]:
        """World pose arrays of frame ``i``: ``(p [m] (n, 3), q wxyz (n, 4))``."""
        if not -self.n_frames <= i < self.n_frames:
            raise CaptureError(f"{self.source}: frame {i} out of range ({self.n_frames} frames)")
        if self._world:
            p, q = self._world[0]
            return p[i], q[i]
        with np.errstate(over="ignore", invalid="ignore"):
            return world_poses_translated(self.skeleton, self.local_p_m[i], self.local_q_wxyz[i])

    def world_poses(self, i: int) -> dict[str, tuple[F64, F64]]:
        """World pose of every joint in frame ``i``.

        Returns:
            ``{joint name: (p_xyz_m shape (3,), q_wxyz shape (4,))}`` in the BVH world.
        """
        p, q = self.frame_arrays(i)
        return {name: (p[k], q[k]) for k, name in enumerate(self.skeleton.names)}


def load(path: str | os.PathLike[str], unit_m: float | None = None) -> Motion:
    """Read a BVH file.

    Args:
        path: the file.
        unit_m: metres per file unit; ``None`` detects it (see the module docstring).

    Raises:
        BvhError: the file is unreadable or malformed (message names file and line).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8", errors="strict")
    except UnicodeDecodeError as exc:
        line = p.read_bytes()[: exc.start].count(b"\n") + 1
        raise BvhError(f"{p}:{line}: not UTF-8 text ({exc.reason})") from None
    except OSError as exc:
        raise BvhError(f"{p}: cannot read: {exc.strerror or exc}") from None
    return loads(text, unit_m=unit_m, source=str(p))


@dataclass
class _Joint:
    name: str
    parent: int
    line: int
    offset: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    channels: tuple[str, ...] = ()


def loads(text: str, unit_m: float | None = None, source: str = "<text>") -> Motion:
    """Parse BVH ``text`` (see :func:`load`); ``source`` names it in error messages."""
    lines = text.splitlines()
    joints, end_sites, motion_line = _parse_hierarchy(lines, source)
    n_ch = sum(len(j.channels) for j in joints)
    frame_time_s, values = _parse_motion(lines, motion_line, n_ch, len(joints), source)

    offsets = np.array([j.offset for j in joints], dtype=float)
    ends = np.array([o for _, o in end_sites], dtype=float).reshape(-1, 3)
    if unit_m is None:
        unit_m = detect_unit_m(joints, end_sites)
    elif not (math.isfinite(unit_m) and unit_m > 0.0):
        raise BvhError(f"{source}: unit_m must be a positive number, got {unit_m!r}")

    n_frames, n = values.shape[0], len(joints)
    local_p = np.broadcast_to(offsets, (n_frames, n, 3)).copy()
    local_q = np.zeros((n_frames, n, 4))
    local_q[..., 0] = 1.0
    rotation_deg = np.zeros((n_frames, n, 3))
    col = 0
    for k, j in enumerate(joints):
        rot_axes: list[int] = []
        rot_cols: list[int] = []
        for name in j.channels:
            if name in _POSITIONS:
                local_p[:, k, _POSITIONS[name]] = values[:, col]
            else:
                rot_axes.append(_ROTATIONS[name])
                rot_cols.append(col)
            col += 1
        if rot_axes:
            rotation_deg[:, k, : len(rot_cols)] = values[:, rot_cols]
            local_q[:, k] = euler_to_quat(values[:, rot_cols], tuple(rot_axes))
    local_p *= unit_m
    for a in (local_p, local_q, rotation_deg):
        a.flags.writeable = False
    try:
        skel = Skeleton(
            names=tuple(j.name for j in joints),
            parents=tuple(j.parent for j in joints),
            offsets_m=offsets * unit_m,
        )
    except CaptureError as exc:
        raise BvhError(f"{source}:{joints[0].line}: {exc}") from None
    return Motion(
        skeleton=skel,
        channels=tuple(j.channels for j in joints),
        end_sites=tuple((parent, ends[i] * unit_m) for i, (parent, _) in enumerate(end_sites)),
        frame_time_s=frame_time_s,
        unit_m=float(unit_m),
        local_p_m=local_p,
        local_q_wxyz=local_q,
        source=source,
        rotation_deg=rotation_deg,
    )


def euler_to_quat(angles_deg: F64, axes: tuple[int, ...]) -> F64:
    """Quaternions (wxyz) of intrinsic Euler rotations composed in the listed order.

    Args:
        angles_deg: angles [deg], shape (..., k), column ``i`` about axis ``axes[i]``.
        axes: axis index per column (0 = X, 1 = Y, 2 = Z), length k.

    Returns:
        ``q = q_axes[0] ⊗ q_axes[1] ⊗ …``, shape (..., 4).
    """
    half = np.radians(np.asarray(angles_deg, dtype=float)) * 0.5
    c, s = np.cos(half), np.sin(half)
    w = c[..., 0]
    v = np.zeros((*w.shape, 3))
    v[..., axes[0]] = s[..., 0]
    for i in range(1, len(axes)):
        # (w, v) ⊗ (c, s·e_a) with e_a a unit axis: cheaper than a full Hamilton product;
        # v × e_a is (v[a2], -v[a1]) in the two other slots (a1, a2 cyclic after a).
        a = axes[i]
        a1, a2 = (a + 1) % 3, (a + 2) % 3
        ci, si = c[..., i], s[..., i]
        w_new = w * ci - v[..., a] * si
        v_new = v * ci[..., None]
        v_new[..., a1] += v[..., a2] * si
        v_new[..., a2] -= v[..., a1] * si
        v_new[..., a] += w * si
        v, w = v_new, w_new
    return np.concatenate([w[..., None], v], axis=-1)


def quat_to_euler(q_wxyz: F64, axes: tuple[int, ...]) -> F64:
    """Intrinsic Euler angles of rotations, the inverse of :func:`euler_to_quat`.

    ``euler_to_quat(quat_to_euler(q, axes), axes)`` is ``±q``. The middle angle is in
    [-90°, 90°], the outer two in (-180°, 180°]; at the singularity (middle angle ±90°) the
    last angle is 0 and the first takes the whole rotation about the shared axis.

    Args:
        q_wxyz: unit quaternions, shape (..., 4) (normalised here).
        axes: a permutation of (0, 1, 2) (0 = X, 1 = Y, 2 = Z), e.g. YXZ = (1, 0, 2).

    Returns:
        Angles [deg], shape (..., 3), column ``n`` about axis ``axes[n]``.

    Raises:
        CaptureError: ``axes`` is not a permutation of three distinct axes.
    """
    if sorted(axes) != [0, 1, 2]:
        raise CaptureError(f"Euler axes must be a permutation of (0, 1, 2), got {axes}")
    i, j, k = axes
    # +1 for the cyclic orders (XYZ, YZX, ZXY), -1 for the others: R = Ri(a)·Rj(b)·Rk(c)
    # has R[i, k] = e·sin b, R[j, k] = -e·sin a·cos b, R[i, j] = -e·cos b·sin c.
    e = 1.0 if (j - i) % 3 == 1 else -1.0
    q = np.asarray(q_wxyz, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)

    def r(row: int, col: int) -> F64:  # one element of the rotation matrix of q
        if row == col:
            o1, o2 = (row + 1) % 3 + 1, (row + 2) % 3 + 1
            return 1.0 - 2.0 * (q[..., o1] ** 2 + q[..., o2] ** 2)
        sign = 1.0 if (col - row) % 3 == 1 else -1.0
        other = 3 - row - col
        return 2.0 * (q[..., row + 1] * q[..., col + 1] - sign * q[..., 0] * q[..., other + 1])

    r_ii, r_ij = r(i, i), r(i, j)
    cos_b = np.hypot(r_ii, r_ij)
    b = np.arctan2(e * r(i, k), cos_b)
    a = np.arctan2(-e * r(j, k), r(k, k))
    c = np.arctan2(-e * r_ij, r_ii)
    locked = cos_b < 1e-9
    if np.any(locked):
        # c = 0 leaves R = Ri(a)·Rj(±90°), whose column j is Ri(a)·e_j.
        a = np.where(locked, np.arctan2(e * r(k, j), r(j, j)), a)
        c = np.where(locked, 0.0, c)
    return np.degrees(np.stack([a, b, c], axis=-1))


def detect_unit_m(
    joints: list[_Joint] | None = None,
    end_sites: list[tuple[int, list[float]]] | None = None,
    *,
    extent: float | None = None,
) -> float:
    """Metres per file unit from the reference pose's largest extent (module docstring)."""
    if extent is None:
        assert joints is not None and end_sites is not None
        pos = np.zeros((len(joints), 3))
        for k, j in enumerate(joints):
            pos[k] = (pos[j.parent] if j.parent >= 0 else 0.0) + np.array(j.offset)
        pts = [pos] + [pos[p] + np.array(o) for p, o in end_sites]
        allp = np.vstack([np.atleast_2d(x) for x in pts])
        extent = float(np.max(allp.max(axis=0) - allp.min(axis=0)))
    if not extent > 0.0 or not math.isfinite(extent):
        return 1.0
    return min(_UNITS_M, key=lambda u: abs(math.log(extent * u / _PERSON_HEIGHT_M)))


def _parse_hierarchy(
    lines: list[str], source: str
) -> tuple[list[_Joint], list[tuple[int, list[float]]], int]:
    """Joints, End Sites ``(parent, offset)`` and the index of the ``MOTION`` line."""

    def fail(i: int, msg: str) -> BvhError:
        return BvhError(f"{source}:{i + 1}: {msg}")

    joints: list[_Joint] = []
    seen_names: set[str] = set()
    end_sites: list[tuple[int, list[float]]] = []
    # Stack of open blocks: joint index, or -2 for an End Site.
    stack: list[int] = []
    pending: tuple[str, int] | None = None  # ("joint", index) | ("end", parent) awaiting "{"
    current_end: list[float] | None = None
    seen_root = False
    i = 0
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i == len(lines) or lines[i].strip() != "HIERARCHY":
        raise fail(min(i, max(len(lines) - 1, 0)), "expected 'HIERARCHY' at the start")
    i += 1
    while i < len(lines):
        tok = lines[i].split()
        if not tok:
            i += 1
            continue
        head = tok[0]
        if pending is not None and head != "{":
            raise fail(i, f"expected '{{' after the {pending[0]} declaration, got {head!r}")
        if head == "MOTION":
            if stack:
                raise fail(i, f"'MOTION' before the hierarchy's {len(stack)} open block(s) close")
            if not joints:
                raise fail(i, "the hierarchy has no joints")
            return joints, end_sites, i
        if head in ("ROOT", "JOINT"):
            if len(tok) != 2:
                raise fail(i, f"{head} needs exactly one name, got {len(tok) - 1} tokens")
            if head == "ROOT":
                if seen_root:
                    raise fail(i, "more than one ROOT (only one skeleton per file is supported)")
                if stack:
                    raise fail(i, "ROOT inside another block")
                seen_root = True
                parent = -1
            else:
                if not stack or stack[-1] < 0:
                    raise fail(i, "JOINT outside a joint block")
                parent = stack[-1]
                # Only joint blocks can be open here (an End Site holds no JOINT).
                if len(stack) >= MAX_DEPTH:
                    raise fail(
                        i,
                        f"joint {tok[1]!r} would be {len(stack) + 1} joints deep "
                        f"(limit {MAX_DEPTH})",
                    )
            if tok[1] in seen_names:
                raise fail(i, f"joint name {tok[1]!r} is used twice")
            if len(joints) >= MAX_JOINTS:
                raise fail(i, f"joint {tok[1]!r} is one more than the {MAX_JOINTS} joints allowed")
            seen_names.add(tok[1])
            joints.append(_Joint(tok[1], parent, i + 1))
            pending = ("joint", len(joints) - 1)
        elif head == "End":
            if len(tok) != 2 or tok[1] != "Site":
                raise fail(i, "expected 'End Site'")
            if not stack or stack[-1] < 0:
                raise fail(i, "End Site outside a joint block")
            if len(end_sites) >= MAX_JOINTS:
                raise fail(i, f"End Site: one more than the {MAX_JOINTS} End Sites allowed")
            pending = ("end", stack[-1])
        elif head == "{":
            if pending is None or len(tok) != 1:
                raise fail(i, "unexpected '{'")
            if pending[0] == "joint":
                stack.append(pending[1])
            else:
                stack.append(-2)
                current_end = [0.0, 0.0, 0.0]
                end_sites.append((pending[1], current_end))
            pending = None
        elif head == "}":
            if len(tok) != 1 or not stack:
                raise fail(i, "unbalanced '}'")
            stack.pop()
        elif head == "OFFSET":
            if not stack:
                raise fail(i, "OFFSET outside a block")
            off = _floats(tok[1:], 3, lambda m, i=i: fail(i, f"OFFSET: {m}"))
            if stack[-1] == -2:
                assert current_end is not None
                current_end[:] = off
            else:
                joints[stack[-1]].offset = off
        elif head == "CHANNELS":
            if not stack or stack[-1] < 0:
                raise fail(i, "CHANNELS outside a joint block")
            try:
                count = int(tok[1]) if len(tok) > 1 else -1
            except ValueError:
                raise fail(i, f"CHANNELS count {tok[1]!r} is not an integer") from None
            names = tuple(tok[2:])
            if count < 0 or count != len(names):
                raise fail(i, f"CHANNELS says {tok[1:2]} but lists {len(names)} names")
            bad = [c for c in names if c not in _ROTATIONS and c not in _POSITIONS]
            if bad:
                raise fail(i, f"unknown channel {bad[0]!r}")
            if len(set(names)) != len(names):
                raise fail(i, "a channel is listed twice")
            joints[stack[-1]].channels = names
        else:
            raise fail(i, f"unexpected {head!r} in the hierarchy")
        i += 1
    raise fail(max(len(lines) - 1, 0), "file ends before 'MOTION' (truncated hierarchy)")


def _parse_motion(
    lines: list[str], motion_line: int, n_channels: int, n_joints: int, source: str
) -> tuple[float, F64]:
    def fail(i: int, msg: str) -> BvhError:
        return BvhError(f"{source}:{i + 1}: {msg}")

    i = motion_line + 1

    def header(prefix: str) -> tuple[int, str]:
        nonlocal i
        while i < len(lines) and not lines[i].strip():
            i += 1
        if i >= len(lines):
            raise fail(len(lines) - 1, f"file ends before '{prefix}' (truncated)")
        line = lines[i].strip()
        if not line.startswith(prefix):
            raise fail(i, f"expected '{prefix}', got {line[:40]!r}")
        i += 1
        return i - 1, line[len(prefix) :].strip()

    li, frames_text = header("Frames:")
    try:
        n_frames = int(frames_text)
    except ValueError:
        raise fail(li, f"frame count {frames_text!r} is not an integer") from None
    if n_frames < 1:
        raise fail(li, f"frame count must be at least 1, got {n_frames}")
    if n_frames * n_joints > MAX_JOINT_FRAMES:
        raise fail(
            li,
            f"{n_frames} frames of {n_joints} joints is more than {MAX_JOINT_FRAMES} joint "
            "poses (limit)",
        )
    li, ft_text = header("Frame Time:")
    try:
        frame_time_s = float(ft_text)
    except ValueError:
        raise fail(li, f"frame time {ft_text!r} is not a number") from None
    if not (math.isfinite(frame_time_s) and frame_time_s > 0.0):
        raise fail(li, f"frame time must be a positive number, got {ft_text!r}")

    # Frame lines, with their file line numbers (blank lines allowed anywhere).
    rows = [(k, lines[k]) for k in range(i, len(lines)) if lines[k].strip()]
    if len(rows) < n_frames:
        last = rows[-1][0] if rows else len(lines) - 1
        raise fail(last, f"file ends after {len(rows)} of {n_frames} frames (truncated)")
    if len(rows) > n_frames:
        raise fail(rows[n_frames][0], f"more frame lines than 'Frames: {n_frames}'")
    if n_channels == 0:
        for k, line in rows:
            raise fail(k, f"frame has values but the hierarchy has no channels: {line[:40]!r}")
    # Fast path: all frames in one conversion; on any problem, find the line it is on.
    try:
        values = np.array(" ".join(line for _, line in rows).split(), dtype=float)
        ok = values.size == n_frames * n_channels and bool(np.all(np.isfinite(values)))
    except ValueError:
        ok = False
    if ok:
        return frame_time_s, values.reshape(n_frames, n_channels)
    out = np.empty((n_frames, n_channels))
    for r, (k, line) in enumerate(rows):
        out[r] = _floats(line.split(), n_channels, lambda m, k=k, r=r: fail(k, f"frame {r}: {m}"))
    return frame_time_s, out  # pragma: no cover - the fast path accepts what this accepts


def _floats(tokens: list[str], count: int, fail) -> list[float]:  # type: ignore[no-untyped-def]
    if len(tokens) != count:
        raise fail(f"expected {count} numbers, got {len(tokens)}")
    out: list[float] = []
    for t in tokens:
        try:
            v = float(t)
        except ValueError:
            raise fail(f"{t[:20]!r} is not a number") from None
        if not math.isfinite(v):
            raise fail(f"{t!r} is not a finite number")
        out.append(v)
    return out


AXIS_ROTATION_CHANNELS = ("Yrotation", "Xrotation", "Zrotation")
"""The rotation order Axis Neuron writes (``R = Ry · Rx · Rz``), used by :func:`dumps`."""


def dumps(
    skel: Skeleton,
    root_p_m: F64,
    local_q_wxyz: F64,
    frame_time_s: float,
    unit_m: float = 0.01,
    end_site_m: float = 0.02,
) -> str:
    """A BVH text of a motion on ``skel``, in Axis Neuron's layout (what :func:`loads` reads).

    The root has 6 channels (``Xposition Yposition Zposition`` then YXZ rotations), every
    other joint 3 (YXZ); every leaf joint gets an End Site ``end_site_m`` along its own
    offset's direction. Lengths are written in ``unit_m`` (centimetres by default, as Axis
    exports), angles in degrees with six decimals.

    Args:
        skel: the hierarchy; its bone order must list parents before children depth first
            (the built-in templates do).
        root_p_m: the root's position per frame [m], shape (frames, 3).
        local_q_wxyz: each joint's rotation relative to its parent per frame, wxyz, shape
            (frames, n, 4).
        frame_time_s: time between frames [s].

    Raises:
        CaptureError: on wrong shapes, non-finite values, or a bone order that is not
            depth first.
    """
    n = len(skel)
    root_p = np.asarray(root_p_m, dtype=float)
    local_q = np.asarray(local_q_wxyz, dtype=float)
    if root_p.ndim != 2 or root_p.shape[1] != 3 or local_q.shape != (len(root_p), n, 4):
        raise CaptureError(
            f"a motion needs root positions (frames, 3) and rotations (frames, {n}, 4), "
            f"got {root_p.shape} and {local_q.shape}"
        )
    if not (np.isfinite(root_p).all() and np.isfinite(local_q).all()):
        raise CaptureError("a motion to write has NaN or infinite values")
    if not frame_time_s > 0.0:
        raise CaptureError(f"frame time must be > 0 s, got {frame_time_s}")
    children: list[list[int]] = [[] for _ in range(n)]
    for i, parent in enumerate(skel.parents):
        if i > 0:
            children[parent].append(i)
    lines = ["HIERARCHY"]
    order: list[int] = []

    def fmt(v: F64) -> str:
        return " ".join(f"{x:.6f}" for x in v)

    stack: list[tuple[int, int, bool]] = [(0, 0, False)]
    while stack:  # depth first, without recursion
        i, depth, closing = stack.pop()
        pad = "  " * depth
        if closing:
            if not children[i]:
                off = skel.offsets_m[i]
                norm = float(np.linalg.norm(off))
                tip = off / norm * end_site_m if norm > 0.0 else np.array([0.0, end_site_m, 0.0])
                lines += [f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET {fmt(tip / unit_m)}"]
                lines.append(f"{pad}  }}")
            lines.append(pad + "}")
            continue
        order.append(i)
        offset = root_p[0] if i == 0 else skel.offsets_m[i]
        lines += [f"{pad}{'ROOT' if i == 0 else 'JOINT'} {skel.names[i]}", pad + "{"]
        lines.append(f"{pad}  OFFSET {fmt(np.asarray(offset) / unit_m)}")
        rot = " ".join(AXIS_ROTATION_CHANNELS)
        channels = f"6 Xposition Yposition Zposition {rot}" if i == 0 else f"3 {rot}"
        lines.append(f"{pad}  CHANNELS {channels}")
        stack.append((i, depth, True))
        for c in reversed(children[i]):
            stack.append((c, depth + 1, False))
    if order != list(range(n)):
        raise CaptureError("the skeleton's bone order is not depth first; BVH needs it")
    euler = quat_to_euler(local_q, (1, 0, 2))  # (frames, n, 3) in YXZ
    lines += ["MOTION", f"Frames: {len(root_p)}", f"Frame Time: {frame_time_s:.6f}"]
    for k in range(len(root_p)):
        row = np.concatenate([root_p[k] / unit_m, euler[k].reshape(-1)])
        lines.append(fmt(row))
    return "\n".join(lines) + "\n"
