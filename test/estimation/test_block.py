"""``LoadEstimator.push_block`` against ``push``: for streams with every kind of fault, the
block path gives, row for row and bit for bit, what ``push`` of each sample in turn gives, and
mostly as arrays (the point of it)."""
import numpy as np
import pytest

from ullt_ros import Wing
from ullt_ros.estimation.block import ESTIMATE_SCALARS, ESTIMATE_SPANS, EstimateBlock, SampleBlock
from ullt_ros.estimation.estimator import EstimatorConfig, LoadEstimator, RejectedSample
from ullt_ros.estimation.sample import Sample
from support.streams import CHORD, U, faulty_stream as stream


def reference(est, samples):
    ref = EstimateBlock.empty(len(samples), est.n_st)
    for i, s in enumerate(samples):
        try:
            ref.put(i, est.push(s))
        except RejectedSample as exc:
            ref.reject(i, exc.reason)
    return ref


def blocks(samples, rng):
    i = 0
    while i < len(samples):
        m = int(rng.choice([1, 2, 7, 64, 333, 1024]))
        part = samples[i:i + m]
        b = SampleBlock.of(part)
        b.samples = None                      # the rows themselves, not the Sample objects
        yield b
        i += m


def bits(a):
    a = np.ascontiguousarray(a)
    return a.view(np.int64) if a.dtype == np.float64 else a


CONFIGS = {"default": {}, "lesp_limited": dict(lesp_limited_suction=True),
           "max_gap": dict(max_gap=30.0), "no_rates": dict(use_input_rates=False),
           "state_space": dict(mode="state_space")}


@pytest.mark.parametrize("name", CONFIGS)
def test_push_block_is_push_bit_for_bit(name):
    cfg = EstimatorConfig(Wing.rectangular(3, CHORD), speed=U, n_stations=8, **CONFIGS[name])
    a = LoadEstimator(cfg)
    b = LoadEstimator(cfg, table=a.table, model=a.model)
    samples = stream()
    ref = reference(a, samples)
    rng = np.random.default_rng(0)
    got = [b.push_block(blk) for blk in blocks(samples, rng)]
    cat = {k: np.concatenate([getattr(g, k) for g in got]) for k in
           ("stamp_ns", "status", "lev_warning", "lev_flags", "accepted", "has_amplitude")}
    for k, v in cat.items():
        assert np.array_equal(v, getattr(ref, k)), k
    for k in ESTIMATE_SCALARS + ESTIMATE_SPANS:
        v = np.concatenate([getattr(g, k) for g in got])
        assert np.array_equal(bits(v), bits(getattr(ref, k))), k
    reasons, off = {}, 0
    for g in got:
        reasons.update({off + i: r for i, r in g.reasons.items()})
        off += len(g)
    assert reasons == ref.reasons
    expected = {"non_finite", "outlier", "repeated_stamp", "out_of_order"}
    if CONFIGS[name].get("use_input_rates", True):
        expected.add("implausible")            # (the rate out of bounds)
    assert expected <= set(reasons.values())
    valid = int((ref.status == 0).sum())
    assert valid > len(samples) // 2           # the stream is mostly valid estimates
    fast = sum(g.vectorized for g in got)
    if name == "state_space":
        assert fast == 0                       # (no array path: every row through push)
    else:
        # most rows evaluated as arrays, warm-up and relock (no fit in use) included
        assert fast > max(0.8 * len(samples), valid), (fast, valid)
    # the same state: the next sample gives the same estimate
    nxt = Sample(samples[-1].stamp_ns + 10**8, 0.0, 0.0, 0.0, U, frame_id="wing")
    ea, eb = a.push(nxt), b.push(nxt)
    assert ea.status == eb.status and np.array_equal(bits(ea.cl), bits(eb.cl))


def test_sample_block_keeps_its_samples():
    samples = stream(n=20)
    blk = SampleBlock.of(samples)
    assert len(blk) == 20 and blk.sample(3) is samples[3]
    blk.samples = None
    s = blk.sample(3)
    assert s == samples[3] or (s.stamp_ns == samples[3].stamp_ns and s.heave == samples[3].heave)
    with pytest.raises(ValueError):
        SampleBlock.of([samples[0], Sample(1, frame_id="other")])
