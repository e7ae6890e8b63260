"""Fixed-layout CDR for the per-tick messages the graph publishes itself (no rclpy import).

rclpy turns every received message into Python objects (a JointState: header, a list of
``str``, three ``array('d')``) and every published one back: at 1 kHz that conversion was a
large part of a node's CPU. The per-tick JointState, PoseStamped and Clock messages of the
graph always carry the same joint names, frame and sequence lengths, so their serialised
bytes are a fixed template in which only the stamp and the doubles change. A layout builds
that template once; :meth:`encode` writes stamp and values into a copy, :meth:`decode` checks
that received bytes have exactly that shape (same length, same constant bytes) and reads the
stamp and the values. Bytes of any other shape (other names, order or frame, big endian,
truncated) are not ours: :meth:`decode` returns None and the caller deserialises them with
rclpy (``messages.RawReader``).

The diagnostics (``/diagnostics``, ``/platform/setpoint_status``) are encoded here too, without
a template (their strings vary): :func:`encode_diagnostic_array`.

The encoding is plain CDR (XCDR version 1, little endian) as Fast DDS puts it on the wire for
ROS 2: the encapsulation header ``00 01 00 00``, then the members in order; each primitive is
aligned to its size (at most 8) counted from the end of the header; a string is a uint32
length including the terminating NUL, then its bytes and the NUL; a sequence is a uint32
count, then the elements (an empty sequence of doubles has no alignment padding). Padding
bytes are zero, as on the wire, so the same values give the same bytes (lockstep bags).
"""

from __future__ import annotations

import struct
from typing import NamedTuple

import numpy as np

from smc_stewart.interfaces import NS_PER_S

__all__ = [
    'ENCAPSULATION_CDR_LE',
    'encode_diagnostic_array',
    'encode_diagnostic_status',
    'ClockLayout',
    'JointStateLayout',
    'JointStateSample',
    'PoseStampedLayout',
    'PoseSample',
]

ENCAPSULATION_CDR_LE = b'\x00\x01\x00\x00'  # representation CDR_LE, options 0
_HEADER_BYTES = len(ENCAPSULATION_CDR_LE)
_STAMP = struct.Struct('<iI')  # builtin_interfaces/Time: int32 sec, uint32 nanosec
_DOUBLE = np.dtype('<f8')


class JointStateSample(NamedTuple):
    """A decoded JointState: stamp (ns) and read-only float64 views of the sequences."""

    stamp_ns: int
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


class PoseSample(NamedTuple):
    """A decoded PoseStamped: stamp (ns), position_m (3,), quaternion_xyzw (4,)."""

    stamp_ns: int
    position_m: np.ndarray
    quaternion_xyzw: np.ndarray


class _Template:
    """Builds a template: constant bytes, zero padding, and the offsets of the variable fields."""

    def __init__(self) -> None:
        self.data = bytearray(ENCAPSULATION_CDR_LE)
        self.constant: list[tuple[int, int]] = [(0, _HEADER_BYTES)]
        self.variable: list[tuple[int, int]] = []

    def _align(self, size: int) -> None:
        self.data += bytes(-(len(self.data) - _HEADER_BYTES) % size)

    def _add(self, chunk: bytes, ranges: list[tuple[int, int]]) -> int:
        start = len(self.data)
        self.data += chunk
        ranges.append((start, len(self.data)))
        return start

    def uint32(self, value: int) -> None:
        self._align(4)
        self._add(struct.pack('<I', value), self.constant)

    def string(self, text: str) -> None:
        encoded = text.encode('utf-8')
        if b'\x00' in encoded:
            raise ValueError(f'CDR strings cannot contain NUL: {text!r}')
        self.uint32(len(encoded) + 1)
        self._add(encoded + b'\x00', self.constant)

    def stamp(self) -> int:
        self._align(4)
        return self._add(bytes(_STAMP.size), self.variable)

    def doubles(self, count: int) -> int:
        """A fixed number of doubles (an array member, no count); its byte offset."""
        self._align(8)
        return self._add(bytes(8 * count), self.variable)

    def double_sequence(self, count: int) -> int | None:
        """A sequence<double> of ``count`` elements; its first element's offset (None: empty)."""
        if count < 0:
            raise ValueError(f'sequence length must be >= 0: {count}')
        self.uint32(count)
        return self.doubles(count) if count else None

    def finish(self):
        """(template, blocks, constants, variable): ``blocks`` are the runs between variable
        fields (constants with their zero padding, the quick check); ``constants`` the
        constant bytes alone (the check for a sender whose padding bytes are not zero);
        ``variable`` the stamp and value ranges."""
        size = len(self.data)
        blocks, start = [], 0
        for begin, end in self.variable:
            if begin > start:
                blocks.append((start, begin))
            start = end
        if size > start:
            blocks.append((start, size))
        merged: list[tuple[int, int]] = []
        for begin, end in self.constant:
            if merged and merged[-1][1] == begin:
                merged[-1] = (merged[-1][0], end)
            else:
                merged.append((begin, end))
        return bytes(self.data), tuple(blocks), tuple(merged), tuple(self.variable)


class _Layout:
    """What every fixed layout shares: the template and the shape check.

    The last message encoded and the last decoded are remembered, by identity: in a composed
    process a message is handed, as the same bytes object, to the nodes that read it
    (:mod:`smc_stewart.nodes.intra_process`), so the bytes this layout has just encoded need
    no shape check, and of the seven nodes reading one state sample only the first decodes
    it. (The result is not stored on the bytes: its arrays are views of them, and that cycle
    would leave every message to the garbage collector.)
    """

    _last_data: bytes | None = None
    _last_decoded = None
    _last_encoded: bytes | None = None

    def _known(self, data: bytes) -> bool:
        """``data`` has this layout: encoded here just now, or checked byte by byte."""
        return data is self._last_encoded or self.matches(data)

    def _encoded(self, out: bytearray) -> bytes:
        data = bytes(out)
        self._last_encoded = data
        return data

    _template: bytes
    _blocks: tuple[tuple[int, int], ...]
    _constants: tuple[tuple[int, int], ...]
    _variable: tuple[tuple[int, int], ...]
    _stamp_offset: int

    @property
    def size(self) -> int:
        """Bytes of one serialised message, encapsulation header included."""
        return len(self._template)

    def padding_ranges(self) -> tuple[tuple[int, int], ...]:
        """Byte ranges of alignment padding (zero here; unspecified in CDR)."""
        covered = sorted(self._constants + self._variable)
        gaps, start = [], 0
        for begin, end in covered:
            if begin > start:
                gaps.append((start, begin))
            start = max(start, end)
        return tuple(gaps)

    def matches(self, data: bytes) -> bool:
        """True if ``data`` has this layout (length and every constant byte)."""
        if len(data) != len(self._template):
            return False
        template = self._template
        for begin, end in self._blocks:
            if data[begin:end] != template[begin:end]:
                break
        else:
            return True
        # Padding bytes carry no information: a sender may leave them non-zero.
        return all(data[begin:end] == template[begin:end] for begin, end in self._constants)

    def _remember(self, data: bytes, decoded):
        self._last_data, self._last_decoded = data, decoded
        return decoded

    def _new(self, stamp_ns: int) -> bytearray:
        out = bytearray(self._template)
        sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
        try:
            _STAMP.pack_into(out, self._stamp_offset, sec, nanosec)
        except struct.error as exc:
            raise ValueError(
                f'stamp {stamp_ns} ns does not fit builtin_interfaces/Time (int32 seconds)'
            ) from exc
        return out

    def _stamp_of(self, data: bytes) -> int:
        sec, nanosec = _STAMP.unpack_from(data, self._stamp_offset)
        return sec * NS_PER_S + nanosec


def _put_doubles(out: bytearray, offset: int | None, count: int, values, what: str) -> None:
    array = np.asarray(() if values is None else values, dtype=_DOUBLE)
    if array.shape != (count,):
        raise ValueError(f'{what}: expected {count} values, got shape {array.shape}')
    if count:
        out[offset : offset + 8 * count] = array.tobytes()


def _get_doubles(data: bytes, offset: int | None, count: int) -> np.ndarray:
    if not count:
        return np.empty(0)
    return np.frombuffer(data, dtype=_DOUBLE, count=count, offset=offset)


class JointStateLayout(_Layout):
    """sensor_msgs/JointState with fixed names, frame and sequence lengths.

    Parameters
    ----------
    names : sequence of str
        Joint names, in order.
    frame_id : str
        ``header.frame_id``.
    n_position, n_velocity, n_effort : int
        Lengths of the three sequences (0: empty).
    """

    def __init__(
        self,
        names,
        frame_id: str = '',
        n_position: int = 0,
        n_velocity: int = 0,
        n_effort: int = 0,
    ) -> None:
        self.names = tuple(names)
        self.frame_id = frame_id
        self.counts = (int(n_position), int(n_velocity), int(n_effort))
        t = _Template()
        self._stamp_offset = t.stamp()
        t.string(frame_id)
        t.uint32(len(self.names))
        for name in self.names:
            t.string(name)
        self._offsets = tuple(t.double_sequence(n) for n in self.counts)
        self._template, self._blocks, self._constants, self._variable = t.finish()

    SEQUENCES = ('position', 'velocity', 'effort')

    def picker(self, picks):
        """A reader of chosen doubles: ``picks`` is ``[(sequence, first, count), ...]``
        (sequence ``'position'``, ``'velocity'`` or ``'effort'``); the reader returns
        ``(stamp_ns, value, ...)`` as Python floats for bytes of this layout, None for any
        other. The per-tick path of a node that needs a few values of a message (one limb's
        of ``/limbs/state``), without building arrays."""
        parts = []
        for sequence, first, count in picks:
            index = self.SEQUENCES.index(sequence)
            if not 0 <= first <= first + count <= self.counts[index]:
                raise ValueError(f'{sequence}[{first}:{first + count}] is not in {self.describe()}')
            parts.append((struct.Struct(f'<{count}d'), self._offsets[index] + 8 * first))
        stamp_offset = self._stamp_offset

        def read(data: bytes):
            if data is not self._last_encoded and not self.matches(data):
                return None
            sec, nanosec = _STAMP.unpack_from(data, stamp_offset)
            values = [sec * NS_PER_S + nanosec]
            for packer, offset in parts:
                values.extend(packer.unpack_from(data, offset))
            return tuple(values)

        return read

    def describe(self) -> str:
        n_pos, n_vel, n_eff = self.counts
        return (
            f"JointState frame '{self.frame_id}', names {list(self.names)}, "
            f'{n_pos} position / {n_vel} velocity / {n_eff} effort'
        )

    def encode(self, stamp_ns: int, position=None, velocity=None, effort=None) -> bytes:
        """Serialised message; ``position``/``velocity``/``effort`` of the layout's lengths."""
        out = self._new(stamp_ns)
        for offset, count, values, what in zip(
            self._offsets,
            self.counts,
            (position, velocity, effort),
            ('position', 'velocity', 'effort'),
            strict=True,
        ):
            if count:
                _put_doubles(out, offset, count, values, what)
            elif values is not None and len(values):
                raise ValueError(f'{what}: expected 0 values, got {len(values)}')
        return self._encoded(out)

    def encode_values(self, stamp_ns: int, *values: float) -> bytes:
        """Serialised message of a layout with one non-empty sequence (a limb's command:
        ``effort``), its values given as numbers: the per-tick path, without arrays."""
        offset, packer = self._single_sequence()
        out = self._new(stamp_ns)
        try:
            packer.pack_into(out, offset, *values)
        except struct.error as exc:
            raise ValueError(f'{self.describe()}: {exc} ({len(values)} values given)') from exc
        return self._encoded(out)

    def _single_sequence(self) -> tuple[int, struct.Struct]:
        single = getattr(self, '_single', None)
        if single is None:
            filled = [i for i, n in enumerate(self.counts) if n]
            if len(filled) != 1:
                raise ValueError(f'{self.describe()}: encode_values needs one sequence')
            index = filled[0]
            single = self._single = (self._offsets[index], struct.Struct(f'<{self.counts[index]}d'))
        return single

    def decode(self, data: bytes) -> JointStateSample | None:
        """Stamp and sequences of ``data``, or None if it does not have this layout."""
        if data is self._last_data:
            return self._last_decoded
        if not self._known(data):
            return None
        pos, vel, eff = (
            _get_doubles(data, offset, count)
            for offset, count in zip(self._offsets, self.counts, strict=True)
        )
        return self._remember(data, JointStateSample(self._stamp_of(data), pos, vel, eff))


class PoseStampedLayout(_Layout):
    """geometry_msgs/PoseStamped with a fixed ``header.frame_id``."""

    def __init__(self, frame_id: str = '') -> None:
        self.frame_id = frame_id
        t = _Template()
        self._stamp_offset = t.stamp()
        t.string(frame_id)
        self._pose_offset = t.doubles(7)  # position x y z, orientation x y z w
        self._template, self._blocks, self._constants, self._variable = t.finish()

    def describe(self) -> str:
        return f"PoseStamped frame '{self.frame_id}'"

    def encode(self, stamp_ns: int, position_m, quaternion_xyzw) -> bytes:
        out = self._new(stamp_ns)
        pose = np.concatenate(
            (np.asarray(position_m, dtype=_DOUBLE), np.asarray(quaternion_xyzw, dtype=_DOUBLE))
        )
        _put_doubles(out, self._pose_offset, 7, pose, 'position_m (3,) + quaternion_xyzw (4,)')
        return self._encoded(out)

    def decode(self, data: bytes) -> PoseSample | None:
        if data is self._last_data:
            return self._last_decoded
        if not self._known(data):
            return None
        pose = _get_doubles(data, self._pose_offset, 7)
        return self._remember(data, PoseSample(self._stamp_of(data), pose[:3], pose[3:]))


class ClockLayout(_Layout):
    """rosgraph_msgs/Clock (one builtin_interfaces/Time)."""

    def __init__(self) -> None:
        t = _Template()
        self._stamp_offset = t.stamp()
        self._template, self._blocks, self._constants, self._variable = t.finish()

    def describe(self) -> str:
        return 'Clock'

    def encode(self, stamp_ns: int) -> bytes:
        return bytes(self._new(stamp_ns))

    def decode(self, data: bytes) -> int | None:
        """The clock in ns, or None if ``data`` is not a little-endian Clock."""
        if not self.matches(data):
            return None
        return self._stamp_of(data)


class _Writer:
    """Plain CDR (little endian) of variable-length messages, member by member."""

    def __init__(self) -> None:
        self.data = bytearray(ENCAPSULATION_CDR_LE)

    def _align(self, size: int) -> None:
        pad = -(len(self.data) - _HEADER_BYTES) % size
        if pad:
            self.data += bytes(pad)

    def uint32(self, value: int) -> None:
        self._align(4)
        self.data += _UINT32.pack(value)

    def stamp(self, stamp_ns: int) -> None:
        self._align(4)
        self.data += _STAMP.pack(*divmod(int(stamp_ns), NS_PER_S))

    def octet(self, value: int) -> None:
        self.data.append(value)

    def string(self, text: str) -> None:
        encoded = text.encode('utf-8')
        data = self.data
        pad = -(len(data) - _HEADER_BYTES) % 4
        data += _STRING_PAD[pad]
        data += _UINT32.pack(len(encoded) + 1)
        data += encoded
        data.append(0)


_UINT32 = struct.Struct('<I')
_STRING_PAD = (b'', bytes(1), bytes(2), bytes(3))


def _diagnostic_status(w: _Writer, status) -> None:
    level, name, message, hardware_id, values = status
    w.octet(level)
    w.string(name)
    w.string(message)
    w.string(hardware_id)
    w.uint32(len(values))
    for key, value in values:
        w.string(key)
        w.string(value)


def encode_diagnostic_status(status) -> bytes:
    """diagnostic_msgs/DiagnosticStatus of ``(level, name, message, hardware_id, values)``,
    ``values`` a sequence of ``(key, value)`` strings: the bytes rclpy would serialise, without
    building the message objects (tens of microseconds each for a status of 25 values)."""
    w = _Writer()
    _diagnostic_status(w, status)
    return bytes(w.data)


def encode_bool(value: bool) -> bytes:
    """std_msgs/Bool, padded with zeros to a multiple of 4 bytes as Fast DDS sends it (rclpy's
    ``serialize_message`` leaves those padding bytes unwritten: not the same bytes twice)."""
    return ENCAPSULATION_CDR_LE + (b'\x01' if value else b'\x00') + bytes(3)


def encode_diagnostic_array(stamp_ns: int, frame_id: str, statuses) -> bytes:
    """diagnostic_msgs/DiagnosticArray (header stamp and frame, the statuses as in
    :func:`encode_diagnostic_status`)."""
    w = _Writer()
    w.stamp(stamp_ns)
    w.string(frame_id)
    w.uint32(len(statuses))
    for status in statuses:
        _diagnostic_status(w, status)
    return bytes(w.data)
