"""The fast CDR codecs (``ullt_ros.formats.cdr``) against rclpy's own (de)serialization."""
from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from ullt_msgs.msg import WingKinematics, WingLoads

from ullt_ros.formats.cdr import (LOADS_ARRAYS, LOADS_SCALARS, decode_kinematics, encode_loads,
                                  encode_wrench, header_stamp, restamped)

pytestmark = pytest.mark.ros

KIN = ("freestream_speed", "heave", "pitch", "flap", "heave_rate", "pitch_rate", "flap_rate",
       "heave_accel", "pitch_accel", "flap_accel", "pitch_pivot")
SPECIAL = [math.nan, math.inf, -math.inf, 0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308,
           1.7976931348623157e308, -1.7976931348623157e308, 1.0, -1.0, 1e-300]
FRAMES = ["", "w", "wing", "ab", "abc", "abcd", "abcde", "abcdef", "abcdefg", "abcdefgh",
          "x" * 1000, "x" * 65537, "Flügel", "翼", "🚀 wing 翼", "a\u00e9\u4e2d\U0001f600b",
          "tab\tnew\nline"]


def bits(x: float) -> bytes:
    return struct.pack("<d", x)


def _rand_float(rng):
    r = rng.random()
    if r < 0.25:
        return SPECIAL[rng.integers(len(SPECIAL))]
    if r < 0.5:
        return float(rng.standard_normal())
    return float(rng.standard_normal() * 10.0 ** rng.integers(-300, 300))


def _rand_text(rng):
    if rng.random() < 0.5:
        return FRAMES[rng.integers(len(FRAMES))]
    n = int(rng.integers(0, 40))
    alphabet = "abcXYZ_/-09 äöü翼🚀"
    return "".join(alphabet[i] for i in rng.integers(0, len(alphabet), n))


def _rand_stamp(rng):
    sec = int(rng.choice([0, -1, 2**31 - 1, -2**31, int(rng.integers(-2**31, 2**31))]))
    nanosec = int(rng.choice([0, 999_999_999, 2**32 - 1, int(rng.integers(0, 2**32))]))
    return sec, nanosec


def test_field_lists_match_the_msg_files():
    assert tuple(WingKinematics.get_fields_and_field_types()) == ("header",) + KIN
    loads_fields = list(WingLoads.get_fields_and_field_types())
    assert loads_fields == (["header", "estimator_mode"] + list(LOADS_SCALARS)
                            + list(LOADS_ARRAYS) + ["lev_flags", "lev_warning", "status", "valid"])


def test_decode_kinematics_random():
    rng = np.random.default_rng(20240611)
    cases = 0
    for i in range(600):
        m = WingKinematics()
        sec, nanosec = _rand_stamp(rng)
        m.header.stamp.sec, m.header.stamp.nanosec = sec, nanosec
        m.header.frame_id = FRAMES[i % len(FRAMES)] if i < 3 * len(FRAMES) else _rand_text(rng)
        vals = [_rand_float(rng) for _ in KIN]
        for name, v in zip(KIN, vals):
            setattr(m, name, v)
        data = bytes(serialize_message(m))
        k = decode_kinematics(data)
        assert (k.header.stamp.sec, k.header.stamp.nanosec) == (sec, nanosec)
        assert k.header.frame_id == m.header.frame_id
        for name, v in zip(KIN, vals):
            assert bits(getattr(k, name)) == bits(v), (name, v, getattr(k, name))
        cases += 1
    assert cases == 600


def test_decode_kinematics_accepts_bytearray():
    m = WingKinematics()
    m.header.frame_id = "abc"
    m.heave = 0.125
    data = serialize_message(m)
    for d in (bytes(data), bytearray(data)):
        assert decode_kinematics(d).heave == 0.125


def _rand_loads(rng, n=None):
    n = int(rng.integers(0, 65)) if n is None else n

    def arr(m):
        return [_rand_float(rng) for _ in range(m)]
    same = rng.random() < 0.7                       # usually one length for all arrays
    lens = [n] * 5 if same else [int(x) for x in rng.integers(0, 65, 5)]
    sec, nanosec = _rand_stamp(rng)
    arrays = [np.array(arr(lens[0])), arr(lens[1]), tuple(arr(lens[2])), np.array(arr(lens[3])),
              arr(lens[4]), [] if rng.random() < 0.5 else arr(int(rng.integers(0, 65)))]
    return dict(
        sec=sec, nanosec=nanosec, frame_id=_rand_text(rng), mode=int(rng.integers(0, 256)),
        scalars=[_rand_float(rng) for _ in LOADS_SCALARS], arrays=arrays,
        lev_flags=[bool(b) for b in rng.integers(0, 2, int(rng.integers(0, 65)))],
        lev_warning=bool(rng.integers(0, 2)),
        status=int(rng.choice([0, 1, 16, 31, 65535, int(rng.integers(0, 65536))])),
        valid=bool(rng.integers(0, 2)))


def _check_loads(kw, msg):
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (kw["sec"], kw["nanosec"])
    assert msg.header.frame_id == kw["frame_id"]
    assert msg.estimator_mode == kw["mode"]
    for f, v in zip(LOADS_SCALARS, kw["scalars"]):
        assert bits(getattr(msg, f)) == bits(v), f
    for f, want in zip(LOADS_ARRAYS, kw["arrays"]):
        got = list(getattr(msg, f))
        assert len(got) == len(want), f
        assert [bits(x) for x in got] == [bits(float(x)) for x in want], f
    assert list(msg.lev_flags) == list(kw["lev_flags"])
    assert msg.lev_warning is kw["lev_warning"]
    assert msg.status == kw["status"]
    assert msg.valid is kw["valid"]


def test_encode_loads_random():
    rng = np.random.default_rng(7)
    for i in range(500):
        kw = _rand_loads(rng, n=i % 65 if i < 130 else None)
        data = encode_loads(**kw)
        assert isinstance(data, bytes) and data[:4] == b"\x00\x01\x00\x00"
        _check_loads(kw, deserialize_message(data, WingLoads))


def test_encode_loads_out_of_range_raises():
    rng = np.random.default_rng(1)
    kw = _rand_loads(rng, n=4)
    for bad in (dict(status=65536), dict(status=-1), dict(sec=2**31), dict(nanosec=-1)):
        with pytest.raises(struct.error):
            encode_loads(**dict(kw, **bad))


def test_decode_kinematics_malformed():
    m = WingKinematics()
    m.header.frame_id = "wing_frame"
    m.heave = 1.5
    data = bytes(serialize_message(m))
    for bad in (b"", b"\x00", b"\x00\x01\x00\x00", b"\x00\x00\x00\x00" + data[4:],
                b"\x01\x00\x00\x00" + data[4:], b"\x00\x03\x00\x00" + data[4:]):
        with pytest.raises((ValueError, struct.error)):
            decode_kinematics(bad)
    for cut in range(len(data)):
        with pytest.raises((ValueError, struct.error)):
            decode_kinematics(data[:cut])
    # a string length pointing past the end
    huge = data[:12] + struct.pack("<I", 2**32 - 1) + data[16:]
    with pytest.raises((ValueError, struct.error)):
        decode_kinematics(huge)
    # invalid UTF-8 in the frame
    raw = bytearray(data)
    raw[16] = 0xFF
    with pytest.raises(ValueError):
        decode_kinematics(bytes(raw))


@pytest.mark.parametrize("frame", FRAMES)
def test_encode_wrench_roundtrip_through_rclpy(frame):
    rng = np.random.default_rng(len(frame))
    force, torque = tuple(rng.normal(size=3)), tuple(rng.normal(size=3))
    sec, nsec = int(rng.integers(-2**31, 2**31)), int(rng.integers(0, 10**9))
    m = deserialize_message(encode_wrench(sec, nsec, frame, force, torque), WrenchStamped)
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (sec, nsec, frame)
    w = m.wrench
    assert (w.force.x, w.force.y, w.force.z) == force
    assert (w.torque.x, w.torque.y, w.torque.z) == torque
    # and the same length as rclpy's (whose padding bytes are uninitialised, so not compared)
    ref = WrenchStamped()
    ref.header.frame_id = frame
    assert len(serialize_message(ref)) == len(encode_wrench(sec, nsec, frame, force, torque))


@pytest.mark.parametrize("mode", ["harmonic", "state_space"])
def test_loads_arrays_have_one_entry_per_station_valid_or_not(mode):
    """WingLoads.msg: cl, cm, lesp, chordwise_force, suction and lev_flags have one entry per
    station in every answer (NaN when not valid); lesp_amplitude that many or none. (Invalid
    answers once carried a single NaN for chordwise_force and suction.)"""
    from ullt_ros.estimation.estimator import LoadEstimator
    from ullt_ros.estimation.sample import Sample
    from ullt_ros.formats.messages import loads_bytes
    from ullt_ros.ros import params as P
    est = LoadEstimator(P.estimator_config(dict(P.defaults(), default_speed=1.0,
                                                estimator_mode=mode, n_stations=8)))
    n = est.n_st
    seen = set()
    for i in range(500):
        h = 0.005 * math.cos(2 * math.pi * 10.0 * i * 1e-3)
        e = est.push(Sample(10**18 + i * 1_000_000, h, 0.0, 0.0, 1.0, (math.nan,) * 3,
                            (math.nan,) * 3, math.nan, "wing"))
        m = deserialize_message(loads_bytes(e, "wing"), WingLoads)
        seen.add(m.valid)
        for f in ("cl", "cm", "lesp", "chordwise_force", "suction", "lev_flags"):
            assert len(getattr(m, f)) == n, (f, m.valid)
        assert len(m.lesp_amplitude) in (0, n)
        if not m.valid:
            assert all(math.isnan(x) for x in m.chordwise_force) and not any(m.lev_flags)
    assert seen == {False, True}


def _sample_bits(s):
    return (s.stamp_ns, s.frame_id) + tuple(bits(x) for x in (s.heave, s.pitch, s.flap, s.speed,
                                                              *s.rates, *s.accels, s.pivot))


def test_kinematics_sample_cdr_equals_the_message_path():
    """The node's and replay's decoder (bytes -> Sample, no message objects) gives the Sample of
    ``kinematics_sample`` of the decoded message, bit for bit, and refuses what it refuses."""
    from ullt_ros.estimation.sample import RejectedSample
    from ullt_ros.formats.messages import kinematics_sample, kinematics_sample_cdr
    rng = np.random.default_rng(3)
    for _ in range(300):
        m = WingKinematics()
        m.header.stamp.sec, m.header.stamp.nanosec = _rand_stamp(rng)
        m.header.frame_id = _rand_text(rng)
        for name in KIN:
            setattr(m, name, _rand_float(rng))
        data = bytes(serialize_message(m))
        try:
            want = _sample_bits(kinematics_sample(decode_kinematics(data)))
        except RejectedSample as exc:              # nanosec >= 1e9: bad_stamp, both ways
            with pytest.raises(RejectedSample) as got:
                kinematics_sample_cdr(data)
            assert got.value.reason == exc.reason
            continue
        assert _sample_bits(kinematics_sample_cdr(data)) == want
    for cut in range(len(data)):
        with pytest.raises((ValueError, struct.error)):
            kinematics_sample_cdr(data[:cut])


@pytest.mark.parametrize("msg", [
    WingLoads(cl=[0.1, -0.2], lev_flags=[True, False]),
    WrenchStamped(),
    WingKinematics(heave=0.01, pitch_rate=-2.0),
])
def test_header_stamp_and_restamped_against_rclpy(msg):
    """Any message that starts with a std_msgs/Header: its stamp is read where rclpy wrote it,
    and a restamped copy deserializes to the new stamp with every other field unchanged."""
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_700_000_123, 456_789_012
    msg.header.frame_id = "wing_left"
    data = serialize_message(msg)
    assert header_stamp(data) == (1_700_000_123, 456_789_012)
    out = deserialize_message(restamped(data, 5 * 10**9 + 7), type(msg))
    assert (out.header.stamp.sec, out.header.stamp.nanosec) == (5, 7)
    out.header.stamp = msg.header.stamp
    assert out == msg
