"""Fast CDR codecs for the two hot messages: decode ullt_msgs/WingKinematics, encode
ullt_msgs/WingLoads (little-endian XCDR1, as rmw_fastrtps serializes them).

Building and (de)serializing rclpy message objects costs ~100 µs each; these take a few µs.
The byte layout follows msg_defs/msg/*.msg field by field; the tests round-trip both codecs
through ``rclpy.serialization`` for many field values, so a change to the .msg files cannot go
unnoticed. (Padding bytes are zero here; rmw leaves them uninitialised.)
"""
from __future__ import annotations

import struct

import numpy as np

__all__ = ["Kinematics", "decode_kinematics", "encode_loads"]

_ENCAPSULATION = b"\x00\x01\x00\x00"         # CDR little endian, no options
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


def decode_kinematics(data: bytes) -> Kinematics:
    """A serialized ullt_msgs/WingKinematics to a ``Kinematics``."""
    if len(data) < 16 or data[:2] != b"\x00\x01":
        raise ValueError("not a little-endian CDR message")
    sec, nanosec, n = _HEAD.unpack_from(data, 4)
    end = 16 + n                              # offset 12 (+4 encapsulation) + string bytes
    frame = data[16:end - 1].decode() if n else ""
    pos = 4 + ((end - 4 + 7) & ~7)            # float64 aligned to 8 in the CDR body
    return Kinematics(_Header(_Stamp(sec, nanosec), frame), _KIN_VALUES.unpack_from(data, pos))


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


def encode_loads(sec: int, nanosec: int, frame_id: str, *, lift_coefficient, moment_coefficient,
                 lift, pitching_moment, moment_reference, freestream_speed, reduced_frequency,
                 span_stations, cl, cm, lesp, lesp_amplitude, lesp_critical, lev_flags,
                 lev_warning, estimator_mode, status, valid) -> bytes:
    """Serialize a ullt_msgs/WingLoads from its field values (arrays: any float sequence)."""
    b = _Buf()
    b.add(struct.pack("<iI", sec, nanosec))
    b.string(frame_id)
    b.align(8)
    b.add(struct.pack("<7d", lift_coefficient, moment_coefficient, lift, pitching_moment,
                      moment_reference, freestream_speed, reduced_frequency))
    for a in (span_stations, cl, cm, lesp, lesp_amplitude):
        b.doubles(a)
    b.align(8)
    b.add(struct.pack("<d", lesp_critical))
    flags = np.ascontiguousarray(lev_flags, dtype=np.uint8)
    b.add(struct.pack("<I", flags.size))      # already 4-aligned after a float64
    b.add(flags.tobytes())
    b.add(b"\x01" if lev_warning else b"\x00")
    b.string(estimator_mode)
    b.align(2)
    b.add(struct.pack("<H", status))
    b.add(b"\x01" if valid else b"\x00")
    return b"".join(b.parts)
