"""Fast CDR codecs for the hot messages: decode ullt_msgs/WingKinematics, encode
ullt_msgs/WingLoads and geometry_msgs/WrenchStamped (little-endian XCDR1, as rmw_fastrtps
serializes them).

Building and (de)serializing rclpy message objects costs ~100 µs each; these take a few µs.
The byte layout follows msg_defs/msg/*.msg field by field; the tests round-trip both codecs
through ``rclpy.serialization`` for many field values, so a change to the .msg files cannot go
unnoticed. (Padding bytes are zero here; rmw leaves them uninitialised.)
"""
from __future__ import annotations

import struct

import numpy as np

__all__ = ["Kinematics", "decode_kinematics", "decode_kinematics_fields",
           "decode_kinematics_block", "encode_loads",
           "encode_loads_block", "encode_wrench", "encode_model", "header_stamp", "restamped",
           "LOADS_SCALARS", "LOADS_ARRAYS"]

_ENCAPSULATION = b"\x00\x01\x00\x00"         # CDR little endian, no options
_F8, _U8 = np.dtype("<f8"), np.dtype(np.uint8)
_KIN_FIELDS = ("freestream_speed", "heave", "pitch", "flap", "heave_rate", "pitch_rate",
               "flap_rate", "heave_accel", "pitch_accel", "flap_accel", "pitch_pivot")
_KIN_VALUES = struct.Struct("<11d")
_HEAD = struct.Struct("<iII")


class _Stamp:
    __slots__ = ("sec", "nanosec")

    def __init__(self, sec, nanosec):
        self.sec, self.nanosec = sec, nanosec


class _Header:
    __slots__ = ("stamp", "frame_id")

    def __init__(self, stamp, frame_id):
        self.stamp, self.frame_id = stamp, frame_id


class Kinematics:
    """A decoded WingKinematics: the same attribute names as the rclpy message."""
    __slots__ = ("header",) + _KIN_FIELDS

    def __init__(self, header, values):
        self.header = header
        (self.freestream_speed, self.heave, self.pitch, self.flap, self.heave_rate,
         self.pitch_rate, self.flap_rate, self.heave_accel, self.pitch_accel, self.flap_accel,
         self.pitch_pivot) = values


def _kinematics_layout(data: bytes) -> tuple[int, int, int, int]:
    """(sec, nanosec, the frame_id's end, the offset of the 11 float64 fields) of a
    serialized WingKinematics; ValueError or struct.error for bytes that are not one."""
    if len(data) < 16 or data[:2] != b"\x00\x01":
        raise ValueError("not a little-endian CDR message")
    sec, nanosec, n = _HEAD.unpack_from(data, 4)
    end = 16 + n                              # offset 12 (+4 encapsulation) + string bytes
    return sec, nanosec, end, 4 + ((end - 4 + 7) & ~7)   # float64 aligned to 8 in the body


def decode_kinematics_fields(data: bytes) -> tuple[int, int, str, tuple]:
    """(header.stamp.sec, header.stamp.nanosec, header.frame_id, the 11 float64 fields in
    message order) of a serialized ullt_msgs/WingKinematics; ValueError or struct.error for
    bytes that are not one."""
    sec, nanosec, end, pos = _kinematics_layout(data)
    frame = data[16:end - 1].decode() if end > 16 else ""
    return sec, nanosec, frame, _KIN_VALUES.unpack_from(data, pos)


def decode_kinematics_block(datas: list) -> tuple[np.ndarray, np.ndarray, str, np.ndarray] | None:
    """``decode_kinematics_fields`` of many messages at once: (sec (m,) int64, nanosec (m,)
    int64, the frame_id, the fields (m, 11)). None unless every message has the first one's
    length, encapsulation and frame_id (padding may differ: rmw leaves it uninitialised);
    ValueError or struct.error if the first is not a WingKinematics."""
    first = datas[0]
    frame = decode_kinematics_fields(first)[2]
    _, _, end, pos = _kinematics_layout(first)
    size = len(first)
    if any(len(d) != size for d in datas):
        return None
    a = np.frombuffer(b"".join(datas), np.uint8).reshape(len(datas), size)
    if not (a[:, :4] == a[0, :4]).all() or not (a[:, 12:end] == a[0, 12:end]).all():
        return None
    head = np.ascontiguousarray(a[:, 4:12]).view("<i4")
    sec = head[:, 0].astype(np.int64)
    nanosec = head[:, 1].view("<u4").astype(np.int64)
    values = np.ascontiguousarray(a[:, pos:pos + _KIN_VALUES.size]).view("<f8")
    return sec, nanosec, frame, values


def decode_kinematics(data: bytes) -> Kinematics:
    """A serialized ullt_msgs/WingKinematics to a ``Kinematics``."""
    sec, nanosec, frame, values = decode_kinematics_fields(data)
    return Kinematics(_Header(_Stamp(sec, nanosec), frame), values)


class _Buf:
    __slots__ = ("parts", "n")

    def __init__(self):
        self.parts = [_ENCAPSULATION]
        self.n = 0                            # body length (alignment origin)

    def align(self, k):
        pad = -self.n % k
        if pad:
            self.parts.append(b"\x00" * pad)
            self.n += pad

    def add(self, b: bytes):
        self.parts.append(b)
        self.n += len(b)

    def string(self, s: str):
        b = s.encode() + b"\x00"
        self.align(4)
        self.add(struct.pack("<I", len(b)))
        self.add(b)

    def doubles(self, a):
        a = np.ascontiguousarray(a, dtype="<f8")
        self.align(4)
        self.add(struct.pack("<I", a.size))
        if a.size:
            self.align(8)
            self.add(a.tobytes())


#: WingLoads fields in message order (msg_defs/msg/WingLoads.msg), by CDR kind
LOADS_SCALARS = ("lift_coefficient", "moment_coefficient", "thrust_coefficient",
                 "suction_coefficient", "thrust_loss_coefficient", "power_coefficient", "lift",
                 "pitching_moment", "thrust", "power", "freestream_speed", "reduced_frequency")
LOADS_ARRAYS = ("cl", "cm", "lesp", "chordwise_force", "suction", "lesp_amplitude")


class _LoadsLayout:
    """Byte offsets of one WingLoads layout (frame, array lengths): encoding then copies a
    template and fills it in place."""

    def __init__(self, frame_id: str, sizes: tuple, n_flags: int):
        b = _Buf()
        self.head = len(_ENCAPSULATION)                    # sec, nanosec
        b.add(b"\x00" * 8)
        b.string(frame_id)
        self.mode = 4 + b.n
        b.add(b"\x00")
        b.align(8)
        self.scalars = 4 + b.n
        b.add(b"\x00" * (8 * len(LOADS_SCALARS)))
        self.arrays = []
        for n in sizes:
            b.align(4)
            b.add(struct.pack("<I", n))
            if n:
                b.align(8)
            self.arrays.append(4 + b.n)
            b.add(b"\x00" * (8 * n))
        b.align(4)
        b.add(struct.pack("<I", n_flags))
        self.flags = 4 + b.n
        b.add(b"\x00" * n_flags)
        self.lev = 4 + b.n
        b.add(b"\x00")
        b.align(2)
        self.status = 4 + b.n
        b.add(b"\x00\x00\x00")
        self.template = b"".join(b.parts)
        # the arrays' doubles as indexes of a float64 view of the body (every double is
        # 8-aligned in it): one concatenation and one assignment fill all of them
        self.index = np.concatenate([(off - 4) // 8 + np.arange(n)
                                     for off, n in zip(self.arrays, sizes)]).astype(np.intp)
        self.n_doubles = (len(self.template) - 4) // 8


_LAYOUTS: dict = {}
_SCALARS = struct.Struct(f"<{len(LOADS_SCALARS)}d")
_STAMP = struct.Struct("<iI")
_STATUS_VALID = struct.Struct("<HB")
#: where the stamp of a message that starts with a std_msgs/Header is: after the encapsulation
_HEADER_STAMP = 4


def header_stamp(data) -> tuple[int, int]:
    """(sec, nanosec) of the header stamp of any serialized message that starts with a
    std_msgs/Header (WingKinematics, WingLoads, WrenchStamped, JointState, ...);
    ``struct.error`` if ``data`` is too short."""
    return _STAMP.unpack_from(data, _HEADER_STAMP)


def restamped(data: bytes, stamp_ns: int) -> bytes:
    """``data`` (a message that starts with a std_msgs/Header) with its header stamp set to
    ``stamp_ns`` [ns]."""
    buf = bytearray(data)
    _STAMP.pack_into(buf, _HEADER_STAMP, *divmod(stamp_ns, 1_000_000_000))
    return bytes(buf)


def _loads_layout(key: tuple) -> _LoadsLayout:
    """The layout of ``key`` = (frame_id, array sizes, flag count), made and cached (at most
    257 kept: garbage frame ids cannot grow the cache)."""
    if len(_LAYOUTS) > 256:
        _LAYOUTS.clear()
    lay = _LAYOUTS[key] = _LoadsLayout(*key)
    return lay


def encode_loads(sec: int, nanosec: int, frame_id: str, *, mode: int, scalars, arrays,
                 lev_flags, lev_warning: bool, status: int, valid: bool) -> bytes:
    """Serialize a ullt_msgs/WingLoads: ``scalars`` are the values of ``LOADS_SCALARS`` in
    order, ``arrays`` float sequences in the order of ``LOADS_ARRAYS``."""
    key = (frame_id, tuple([len(a) for a in arrays]), len(lev_flags))
    lay = _LAYOUTS.get(key) or _loads_layout(key)
    buf = bytearray(lay.template)
    _STAMP.pack_into(buf, lay.head, sec, nanosec)
    buf[lay.mode] = mode
    _SCALARS.pack_into(buf, lay.scalars, *scalars)
    if lay.index.size:
        np.frombuffer(buf, _F8, lay.n_doubles, 4)[lay.index] = np.concatenate(arrays)
    if key[2]:
        if isinstance(lev_flags, np.ndarray) and lev_flags.dtype == np.bool_:
            flags = lev_flags.tobytes()            # (numpy bools are the bytes 0 and 1)
        else:
            flags = np.asarray(lev_flags, dtype=_U8).tobytes()
        buf[lay.flags:lay.flags + key[2]] = flags
    buf[lay.lev] = 1 if lev_warning else 0
    _STATUS_VALID.pack_into(buf, lay.status, status, 1 if valid else 0)
    return bytes(buf)


def encode_loads_block(stamp_ns, frame_id: str, *, mode: int, scalars, arrays, lev_flags,
                       lev_warning, status, valid) -> tuple[bytes, int]:
    """``encode_loads`` of m messages of one layout at once: (the m messages back to back,
    the size of each). ``stamp_ns`` (m,) int [ns]; ``scalars`` (m, 12) in the order of
    ``LOADS_SCALARS``; ``arrays`` six (m, n_i) float arrays in the order of ``LOADS_ARRAYS``;
    ``lev_flags`` (m, n_f) bool; ``lev_warning``, ``status``, ``valid`` (m,). Each message is
    byte for byte what ``encode_loads`` gives for its row."""
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    m = stamp_ns.size
    lev_flags = np.asarray(lev_flags, dtype=bool).reshape(m, -1)
    key = (frame_id, tuple([int(a.shape[1]) for a in arrays]), int(lev_flags.shape[1]))
    lay = _LAYOUTS.get(key) or _loads_layout(key)
    size = len(lay.template)
    buf = np.tile(np.frombuffer(lay.template, _U8), (m, 1))

    def put(off: int, values: np.ndarray) -> None:
        v = np.ascontiguousarray(values)
        buf[:, off:off + v.itemsize * (v.size // m if m else 0)] = v.view(_U8).reshape(m, -1)
    sec, nsec = np.divmod(stamp_ns, 1_000_000_000)
    if m and not (-2**31 <= sec.min() and sec.max() < 2**31):
        raise ValueError("a stamp beyond the int32 seconds of builtin_interfaces/Time")
    put(lay.head, np.column_stack([sec.astype("<i4"), nsec.astype("<i4")]))
    buf[:, lay.mode] = mode
    put(lay.scalars, np.asarray(scalars, dtype="<f8").reshape(m, len(LOADS_SCALARS)))
    for a, (off, n) in zip(arrays, zip(lay.arrays, key[1])):
        if n:
            put(off, np.asarray(a, dtype="<f8"))
    if key[2]:
        buf[:, lay.flags:lay.flags + key[2]] = lev_flags
    buf[:, lay.lev] = np.asarray(lev_warning, dtype=bool)
    put(lay.status, np.asarray(status, dtype="<u2").reshape(m, 1))
    buf[:, lay.status + 2] = np.asarray(valid, dtype=bool)
    return buf.tobytes(), size


def encode_model(sec: int, nanosec: int, frame_id: str, *, mode: int, planform: str,
                 scalars, stations, chords) -> bytes:
    """Serialize a ullt_msgs/WingModel: ``scalars`` = (span, mean_chord, aspect_ratio, area,
    density, moment_reference, pitch_pivot, lesp_critical)."""
    b = _Buf()
    b.add(_STAMP.pack(sec, nanosec))
    b.string(frame_id)
    b.add(struct.pack("<B", mode))
    b.string(planform)
    b.align(8)
    b.add(struct.pack("<8d", *scalars))
    b.doubles(stations)
    b.doubles(chords)
    return b"".join(b.parts)


_WRENCH: dict[str, struct.Struct] = {}      # frame_id -> the whole message's layout


def _wrench_layout(frame_id: str) -> struct.Struct:
    """``struct`` of a WrenchStamped with this frame: stamp, frame_id (fixed bytes), padding,
    six doubles (the encapsulation header is prepended by ``encode_wrench``)."""
    name = frame_id.encode() + b"\x00"
    body = 8 + 4 + len(name)                       # stamp, string length, string
    pad = -body % 8
    if len(_WRENCH) > 256:
        _WRENCH.clear()
    st = _WRENCH[frame_id] = struct.Struct(f"<iII{len(name)}s{pad}x6d")
    return st


def encode_wrench(sec: int, nanosec: int, frame_id: str, force, torque) -> bytes:
    """Serialize a geometry_msgs/WrenchStamped."""
    st = _WRENCH.get(frame_id) or _wrench_layout(frame_id)
    name = frame_id.encode() + b"\x00"
    return _ENCAPSULATION + st.pack(sec, nanosec, len(name), name, *force, *torque)
