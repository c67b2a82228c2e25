"""Replay takes its messages in blocks (decoded as arrays, ``LoadEstimator.push_block``): for a
bag with every kind of bad record, its results are, bit for bit, those of the loop it
replaced, which took one message at a time (decode, time window, source check, ``push``)."""
import numpy as np
import pytest

from ullt_ros.cli.replay import replay
from ullt_ros.estimation.estimator import LoadEstimator, RejectedSample
from ullt_ros.estimation.source import SourceLock
from ullt_ros.formats.bag_reader import BagRecord
from ullt_ros.formats.messages import (KINEMATICS_TYPE, kinematics_block_cdr,
                                       kinematics_sample_cdr)
from ullt_ros.ros import params as P
from support.streams import faulty_stream

pytestmark = pytest.mark.ros          # (the messages are serialized by rclpy)


def records():
    from rclpy.serialization import serialize_message
    from ullt_ros.ros.kinematics_sim import kinematics_msg
    rng = np.random.default_rng(7)
    out = []
    for i, s in enumerate(faulty_stream(n=3000)):
        frame = "other" if 2500 <= i < 2510 else s.frame_id        # a second publisher
        data = bytearray(serialize_message(kinematics_msg(
            s.stamp_ns, (s.heave, s.pitch, s.flap), s.rates, s.accels, frame_id=frame,
            speed=s.speed, pivot=s.pivot)))
        if i % 97 == 5:                        # padding bytes (after the frame_id "wing\0"
            data[21:28] = b"\xff" * 7           # at 16..20) not zero, as rmw leaves them
        if i == 1300:
            data[8:12] = (2_000_000_000).to_bytes(4, "little")     # nanosec >= 1e9
        arrival = s.stamp_ns + int(rng.integers(0, 2_000_000))
        out.append(BagRecord("/k", KINEMATICS_TYPE, arrival, bytes(data)))
        if i == 400:
            out.append(BagRecord("/k", KINEMATICS_TYPE, arrival, bytes(rng.bytes(120))))
        if i == 401:
            out.append(BagRecord("/k", KINEMATICS_TYPE, arrival, bytes(data[:30])))
    return out


def one_at_a_time(recs, values, start=None, end=None):
    """The replay loop as it was: one message at a time."""
    est = LoadEstimator(P.estimator_config(values))
    source = SourceLock(values["input_sources"])
    rows, lesp, rejected, t0 = [], [], {}, None
    for rec in recs:
        try:
            sample = kinematics_sample_cdr(rec.data)
            if t0 is None:
                t0 = sample.stamp_ns
            rel = (sample.stamp_ns - t0) * 1e-9
            if (start is not None and rel < start) or (end is not None and rel > end):
                continue
            source.check(sample, rec.log_time_ns * 1e-9)
            e = est.push(sample)
        except RejectedSample as exc:
            rejected[exc.reason] = rejected.get(exc.reason, 0) + 1
            continue
        except Exception:
            rejected["undecodable"] = rejected.get("undecodable", 0) + 1
            continue
        rows.append((e.t, e.CL, e.CM, e.CT, e.CP, e.lift, e.moment, e.speed, e.status,
                     e.lev_warning, sample.heave / est.cbar, sample.pitch, sample.flap))
        lesp.append(e.lesp)
    return np.array(rows, dtype=float), np.array(lesp), rejected


def bits(a):
    return np.ascontiguousarray(a, dtype=float).view(np.int64)


@pytest.mark.parametrize("window", [(None, None), (50.0, 150.0)])
def test_block_replay_is_the_message_loop_bit_for_bit(window, monkeypatch):
    import ullt_ros.cli.replay as R
    arrays = []                                # the blocks the array decoder took

    def decoder(datas):
        got = kinematics_block_cdr(datas)
        if got is not None:
            arrays.append(int((~got[1]).sum()))
        return got
    monkeypatch.setattr(R, "kinematics_block_cdr", decoder)
    values = dict(P.defaults(), default_speed=0.1, chord=0.1)
    recs = records()
    res, _ = replay(recs, values, start=window[0], end=window[1])
    # chunk 0 (garbage, truncated) and chunk 2 (another frame) went one by one, chunk 1 (the
    # bad nanosec, non-zero padding) as arrays
    assert len(arrays) == 1 and arrays[0] == 1
    want, want_lesp, want_rejected = one_at_a_time(recs, values, *window)
    got = np.column_stack([res[k] for k in ("t", "CL", "CM", "CT", "CP", "lift", "moment",
                                            "speed", "status", "lev")] + [res["q"]])
    assert got.shape == want.shape and got.shape[0] > 500
    assert np.array_equal(bits(got), bits(want))
    assert np.array_equal(bits(res["lesp"]), bits(want_lesp))
    assert res["rejected"] == want_rejected
    if window[0] is None:
        assert {"undecodable", "bad_stamp", "other_source", "non_finite"} <= set(want_rejected)
    valid = int((res["status"] == 0).sum())
    assert valid > 100 and res["vectorized"] > valid      # the array path did the work


def test_a_first_block_of_bad_stamps_only():
    """A block with no sample left (every stamp refused) is skipped, not a crash."""
    from rclpy.serialization import serialize_message
    from ullt_ros.ros.kinematics_sim import kinematics_msg
    data = bytearray(serialize_message(kinematics_msg(10**9, (0.0, 0.0, 0.0))))
    data[8:12] = (2_000_000_000).to_bytes(4, "little")
    good = [serialize_message(kinematics_msg(10**9 + k * 10**7, (0.0, 0.0, 0.0)))
            for k in range(1, 4)]
    recs = [BagRecord("/k", KINEMATICS_TYPE, 0, bytes(data))] * 1030 + \
        [BagRecord("/k", KINEMATICS_TYPE, 0, g) for g in good]
    res, _ = replay(recs, dict(P.defaults()))
    assert res["rejected"] == {"bad_stamp": 1030} and res["t"].size == 3
