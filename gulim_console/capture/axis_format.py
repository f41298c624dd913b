"""Axis Neuron's BVH broadcast, string format: encode, split, parse, pose. Pure code.

Wire format (Axis Neuron "BVH data broadcasting", format *String*, default TCP port 7001)
-----------------------------------------------------------------------------------------
Frames follow each other on the stream, each terminated by ``||`` (usually followed by a
line break)::

    <avatar index> <avatar name> <f0> <f1> … <fN-1> ||

The floats are the BVH channel values of the 59 bones in the standard Axis Neuron order
(:data:`~gulim_console.capture.skeleton.PN59`: ``… Spine2, Spine3, Neck, Head …``):

* *with displacement*: 6 per bone, 354 in all: the bone's position in its parent's frame
  (``X Y Z``, the BVH position channels, centimetres by default) then its rotation;
* *without displacement*: the root's 6, then 3 rotations per bone, 180 in all; the bone
  translations then come from the hierarchy (``--skeleton FILE.bvh`` exported by the same
  Axis Neuron, or the built-in template).

Rotations are Euler angles in degrees in the broadcast's rotation order, ``YXZ`` by
default (Axis Neuron's setting; the values come in that order and compose in that order,
as BVH channels do: ``R = Ry · Rx · Rz``).

How Axis Neuron writes a number: its values are single precision (float32) and printed in
C's ``%f`` form, six decimals. That is what its BVH export shows (``97.119995`` for a
97.12 cm hip height, ``-42.057999``, ``-0.000000`` in ``pn_sit_stand_axis.bvh``), and
:func:`format_axis_frame` writes exactly that. The SDK recording
``pn_unity_stream_capture.txt`` carries the same float32 values at seven significant
digits (C#'s float formatting): the same precision, printed by another program.

Bad frames are rejected with a reason and counted, never fatal: wrong float count, a
token that is not a number, NaN / infinity, non-ASCII bytes, a frame longer than
:data:`MAX_FRAME_BYTES` without a terminator (over-long), and a frame cut by a dropped
connection (truncated). The count is checked before any number is converted, and a frame
is never longer than :data:`MAX_FRAME_BYTES`, so a frame of a million values costs no more
than a good one. Whether good numbers are a human body (finite but absurd values) is judged
downstream, by :mod:`gulim_console.capture.plausibility` in the capture stage.

Not implemented: the binary broadcast format (64-byte header with tokens 0xDDFF / 0xEEFF).
Its header layout is only known from Noitom's SDK header ``NeuronDataReader.h``, which we
could not pin down from a public copy with certainty; the string format carries the same
values.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from gulim_console.capture import bvh
from gulim_console.capture.bvh import euler_to_quat, quat_to_euler
from gulim_console.capture.skeleton import PN59, Skeleton, world_poses_translated
from gulim_console.errors import CaptureError
from gulim_console.math.quat import F64

DEFAULT_PORT = 7001
N_BONES = 59
FLOATS_WITH_DISPLACEMENT = 6 * N_BONES  # 354
FLOATS_WITHOUT_DISPLACEMENT = 6 + 3 * (N_BONES - 1)  # 180
TERMINATOR = b"||"
MAX_FRAME_BYTES = 16384
"""A frame of 354 floats is about 3.5 kB; anything past this without ``||`` is garbage."""
STREAM_UNIT_M = 0.01
"""Axis Neuron broadcasts centimetres."""
AXIS_FLOAT_FORMAT = "%.6f"
"""How Axis Neuron prints a (float32) value: C ``%f``, six decimals."""


class StreamError(CaptureError):
    """One frame of the live stream is unusable; the message is the reason."""


class StreamFrame(NamedTuple):
    """One parsed broadcast frame: ``values`` are the floats as sent, shape (354,) or (180,)."""

    avatar_index: int
    avatar_name: str
    values: F64


def parse_frame(text: str) -> StreamFrame:
    """Parse one frame (the text before its ``||``).

    Raises:
        StreamError: with the reason (``overlong: …``, ``count: …``, ``number: …``,
            ``nonfinite: …``, ``header: …``); the text before the colon is the reason's
            category.
    """
    if len(text) > MAX_FRAME_BYTES:  # the splitter never yields one; a direct caller might
        raise StreamError(f"overlong: frame of {len(text)} characters (limit {MAX_FRAME_BYTES})")
    tokens = text.split()
    if len(tokens) < 3:
        raise StreamError(f"header: expected '<index> <name> <floats…>', got {text[:40]!r}")
    try:
        index = int(tokens[0])
    except ValueError:
        raise StreamError(f"header: avatar index {tokens[0][:20]!r} is not an integer") from None
    n = len(tokens) - 2
    if n not in (FLOATS_WITH_DISPLACEMENT, FLOATS_WITHOUT_DISPLACEMENT):
        raise StreamError(
            f"count: {n} floats, expected {FLOATS_WITH_DISPLACEMENT} (with displacement) "
            f"or {FLOATS_WITHOUT_DISPLACEMENT} (without)"
        )
    try:
        values = np.array(tokens[2:], dtype=float)
    except ValueError:
        bad = next(t for t in tokens[2:] if not _is_float(t))
        raise StreamError(f"number: {bad[:20]!r} is not a number") from None
    # Elementwise, not "is the sum finite": a sum overflows (and warns) on huge finite
    # values such as 1e308, which are the plausibility check's to refuse, with a reason.
    if not np.isfinite(values).all():
        raise StreamError("nonfinite: frame contains NaN or infinite values")
    return StreamFrame(index, tokens[1], values)


def format_frame(values: F64, avatar_index: int = 0, avatar_name: str = "Avatar00") -> bytes:
    """One frame in the broadcast's string form (``repr`` floats: exact round trip)."""
    body = " ".join(repr(float(v)) for v in np.asarray(values).ravel())
    return f"{avatar_index} {avatar_name} {body} ||\n".encode("ascii")


def format_axis_frame(values: F64, avatar_index: int = 0, avatar_name: str = "Avatar00") -> bytes:
    """One frame exactly as Axis Neuron writes it: float32 values, ``%f`` (six decimals).

    Args:
        values: the broadcast floats, shape (354,) or (180,).
    """
    v = np.asarray(values, dtype=np.float32).ravel()
    # One %-operation over a tuple: several times faster than a join over a generator.
    body = ((AXIS_FLOAT_FORMAT + " ") * v.size) % tuple(v.tolist())
    return f"{avatar_index} {avatar_name} {body}||\n".encode("ascii")


def _is_float(t: str) -> bool:
    try:
        float(t)
    except ValueError:
        return False
    return True


@dataclass(frozen=True)
class StreamLayout:
    """How broadcast floats map onto a hierarchy.

    Attributes:
        skeleton: the 59-bone hierarchy (offsets used when displacement is off, and as the
            bone translations when encoding with displacement).
        rotation_order: Euler order of the rotation floats, e.g. "YXZ".
        unit_m: metres per stream length unit (Axis Neuron: centimetres).
    """

    skeleton: Skeleton = PN59
    rotation_order: str = "YXZ"
    unit_m: float = STREAM_UNIT_M

    def __post_init__(self) -> None:
        order = self.rotation_order.upper()
        if sorted(order) != ["X", "Y", "Z"]:
            raise CaptureError(f"rotation order must be a permutation of XYZ, got {order!r}")
        if len(self.skeleton) != N_BONES:
            raise CaptureError(
                f"the broadcast has {N_BONES} bones, the skeleton {len(self.skeleton)}"
            )
        object.__setattr__(self, "rotation_order", order)

    @property
    def axes(self) -> tuple[int, ...]:
        return tuple("XYZ".index(c) for c in self.rotation_order)

    def local_pose(self, values: F64) -> tuple[F64, F64]:
        """Local translations [m] (..., 59, 3) and rotations wxyz (..., 59, 4) of frames.

        Args:
            values: broadcast floats, shape (..., 354) or (..., 180).
        """
        v = np.asarray(values, dtype=float)
        n = v.shape[-1]
        batch = v.shape[:-1]
        rot = rotation_deg(v)
        if n == FLOATS_WITH_DISPLACEMENT:
            local_p = v.reshape(*batch, N_BONES, 6)[..., :3] * self.unit_m
        else:
            local_p = np.broadcast_to(self.skeleton.offsets_m, (*batch, N_BONES, 3)).copy()
            local_p[..., 0, :] = v[..., :3] * self.unit_m
        return local_p, euler_to_quat(rot, self.axes)

    def world_pose(self, values: F64) -> tuple[F64, F64]:
        """World pose ``(p [m] (..., 59, 3), q wxyz (..., 59, 4))`` of broadcast frames."""
        return world_poses_translated(self.skeleton, *self.local_pose(values))

    def encode(self, root_p_m: F64, local_q_wxyz: F64, displacement: bool = True) -> F64:
        """Broadcast floats of a BVH-style pose: the inverse of :meth:`local_pose`.

        The pose is the one :func:`~gulim_console.capture.skeleton.world_poses` takes:
        root position plus every bone's rotation relative to its parent. With displacement
        each bone's translation is its offset in ``skeleton`` (what Axis Neuron sends: the
        calibrated avatar's bone vectors) and the root's is its world position.

        Args:
            root_p_m: root position [m], shape (..., 3) (the root bone's offset is added,
                as ``world_poses`` does).
            local_q_wxyz: local rotations, shape (..., 59, 4).
            displacement: 354 floats (with) or 180 (without).

        Returns:
            The floats in stream units and degrees, shape (..., 354) or (..., 180).
        """
        root = (np.asarray(root_p_m, dtype=float) + self.skeleton.offsets_m[0]) / self.unit_m
        rot = quat_to_euler(local_q_wxyz, self.axes)
        batch = rot.shape[:-2]
        if displacement:
            per_bone = np.empty((*batch, N_BONES, 6))
            per_bone[..., :3] = self.skeleton.offsets_m / self.unit_m
            per_bone[..., 0, :3] = root
            per_bone[..., 3:] = rot
            return per_bone.reshape(*batch, FLOATS_WITH_DISPLACEMENT)
        return np.concatenate([root, rot.reshape(*batch, 3 * N_BONES)], axis=-1)


def rotation_deg(values: F64) -> F64:
    """The Euler angles [deg] of broadcast frames, per bone in the floats' order.

    Args:
        values: broadcast floats, shape (..., 354) or (..., 180).

    Returns:
        Shape (..., 59, 3); a view of ``values`` with displacement (no copy).

    Raises:
        StreamError: neither float count.
    """
    v = np.asarray(values, dtype=float)
    n = v.shape[-1]
    batch = v.shape[:-1]
    if n == FLOATS_WITH_DISPLACEMENT:
        return v.reshape(*batch, N_BONES, 6)[..., 3:]
    if n == FLOATS_WITHOUT_DISPLACEMENT:
        return np.concatenate(
            [v[..., None, 3:6], v[..., 6:].reshape(*batch, N_BONES - 1, 3)], axis=-2
        )
    raise StreamError(f"count: {n} floats")


def layout_from_bvh(path: str | Path, unit_m: float = STREAM_UNIT_M) -> StreamLayout:
    """A layout whose hierarchy and rotation order come from a BVH Axis Neuron exported.

    The export may use the ``Neck, Neck1`` naming (shoulders under ``Spine2``); the bone
    slots are the broadcast's either way.

    Raises:
        CaptureError: the file is not a 59-joint hierarchy or its joints disagree on the
            rotation order.
    """
    m = bvh.load(path, unit_m=unit_m)
    orders = {"".join(c[0] for c in ch if c.endswith("rotation")) for ch in m.channels}
    if len(orders) != 1:
        raise CaptureError(f"{path}: joints use different rotation orders {sorted(orders)}")
    return StreamLayout(m.skeleton, orders.pop(), unit_m)


class FrameSplitter:
    """Cuts a byte stream into frames at ``||``; rejects over-long and non-ASCII frames.

    Pure: bytes in, ``(text | None, reason | None)`` items out.
    """

    def __init__(self, max_frame_bytes: int = MAX_FRAME_BYTES) -> None:
        self._buf = bytearray()
        self._max = max_frame_bytes
        self._skipping = False  # inside an over-long frame: drop until the next ``||``

    def feed(self, data: bytes) -> Iterator[tuple[str | None, str | None]]:
        """Yield ``(frame_text, None)`` or ``(None, reason)`` for each complete frame."""
        self._buf += data
        start = 0
        while True:
            end = self._buf.find(TERMINATOR, start)
            if end < 0:
                break
            chunk = bytes(self._buf[start:end])
            start = end + len(TERMINATOR)
            if self._skipping:
                self._skipping = False
                continue
            if len(chunk) > self._max:
                yield None, f"overlong: frame of {len(chunk)} bytes (limit {self._max})"
                continue
            try:
                text = chunk.decode("ascii")
            except UnicodeDecodeError:
                yield None, "garbage: frame contains non-ASCII bytes"
                continue
            if text.strip():
                yield text, None
        del self._buf[:start]
        if len(self._buf) > self._max:
            if not self._skipping:
                yield None, f"overlong: more than {self._max} bytes without '||'"
            self._skipping = True
            self._buf.clear()

    def reset(self) -> str | None:
        """Forget a partial frame (connection lost); returns a reason if one was pending."""
        pending = bytes(self._buf).strip()
        self._buf.clear()
        self._skipping = False
        return (
            f"truncated: connection closed {len(pending)} bytes into a frame" if pending else None
        )


class DecodedFrame(NamedTuple):
    """One accepted broadcast frame and the world pose of its bones.

    Attributes:
        frame: the parsed frame (``values`` as sent).
        p_world_m: bone origins in the BVH world [m], shape (59, 3).
        q_world_wxyz: bone world orientations, wxyz, shape (59, 4).
    """

    frame: StreamFrame
    p_world_m: F64
    q_world_wxyz: F64


class StreamDecoder:
    """The receiver's whole pure path: broadcast bytes in, posed frames out.

    :class:`FrameSplitter` → :func:`parse_frame` → :meth:`StreamLayout.world_pose`. The
    live client (``NeuronStream``) and the synthetic source's wire round trip both use it,
    so a synthetic frame goes through exactly the code a suit's frame goes through.
    """

    def __init__(self, layout: StreamLayout, max_frame_bytes: int = MAX_FRAME_BYTES) -> None:
        self.layout = layout
        self._splitter = FrameSplitter(max_frame_bytes)

    def feed(self, data: bytes) -> Iterator[DecodedFrame | str]:
        """Yield a :class:`DecodedFrame` per good frame, or the reason (str) per bad one."""
        for text, reason in self._splitter.feed(data):
            if text is None:
                yield reason or "unknown"
                continue
            try:
                frame = parse_frame(text)
                p, q = self.layout.world_pose(frame.values)
            except CaptureError as exc:
                yield str(exc)
                continue
            yield DecodedFrame(frame, p, q)

    def reset(self) -> str | None:
        """Forget a partial frame (connection lost); returns a reason if one was pending."""
        return self._splitter.reset()


def load_stream_capture(path: str | Path) -> tuple[F64, F64]:
    """Read a recording of the stream's values, one frame a line: ``<t_ms> f0,f1,…,``.

    (The format Noitom's SDK samples are saved in, e.g. ``pn_unity_stream_capture.txt``.)

    Returns:
        ``(t_ms shape (F,), values shape (F, 354 or 180))``.

    Raises:
        CaptureError: naming the file and line of a malformed frame.
    """
    p = Path(path)
    try:
        lines = p.read_text(encoding="ascii").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise CaptureError(f"{p}: cannot read: {exc}") from None
    times: list[float] = []
    rows: list[F64] = []
    for i, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        head, _, rest = line.strip().partition(" ")
        if rest.count(",") > FLOATS_WITH_DISPLACEMENT + 1:  # before converting a million
            raise CaptureError(f"{p}:{i}: more than {FLOATS_WITH_DISPLACEMENT} floats")
        try:
            t = float(head)
            vals = np.array([x for x in rest.split(",") if x.strip()], dtype=float)
        except ValueError as exc:
            raise CaptureError(f"{p}:{i}: {exc}") from None
        if vals.size not in (FLOATS_WITH_DISPLACEMENT, FLOATS_WITHOUT_DISPLACEMENT):
            raise CaptureError(f"{p}:{i}: {vals.size} floats, expected 354 or 180")
        if rows and vals.size != rows[0].size:
            raise CaptureError(f"{p}:{i}: {vals.size} floats, earlier lines had {rows[0].size}")
        if not (math.isfinite(t) and np.all(np.isfinite(vals))):
            raise CaptureError(f"{p}:{i}: NaN or infinite value")
        times.append(t)
        rows.append(vals)
    if not rows:
        raise CaptureError(f"{p}: no frames")
    return np.array(times), np.vstack(rows)
