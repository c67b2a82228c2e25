"""``LoadEstimator.push_block`` against ``push``: for streams with every kind of fault, the
block path gives, row for row and bit for bit, what ``push`` of each sample in turn gives, and
mostly as arrays (the point of it)."""
import math

import numpy as np
import pytest

from ullt_ros import Wing
from ullt_ros.estimation.block import ESTIMATE_SCALARS, ESTIMATE_SPANS, EstimateBlock, SampleBlock
from ullt_ros.estimation.estimator import EstimatorConfig, LoadEstimator, RejectedSample
from ullt_ros.estimation.sample import Sample

U, CHORD = 0.1, 0.1
NAN3 = (math.nan,) * 3


def stream(n=2600, per=100, seed=3):
    """Heave + pitch at k ~ 0.4, ``per`` samples a period with jitter, and faults: a spike,
    NaN, a repeated and an out-of-order stamp, a forward stamp glitch, a speed outlier, a
    real speed change, a sample about another pitch axis, rates out of bounds, a frequency
    change, a pause that resynchronises."""
    rng = np.random.default_rng(seed)
    omega = 2 * 0.4 * U / CHORD
    dt = 2 * math.pi / omega / per
    t0 = 1_700_000_000 * 10**9
    out, t, speed = [], 0.0, U
    for i in range(n):
        if i == 1800:
            omega *= 1.3                               # a frequency change
        if i == 2200:
            t += 40 * dt                               # a pause: resync
        t += dt * (1 + 0.2 * (rng.random() - 0.5))
        if i == 1400:
            speed = 0.12                               # a real change (not an outlier)
        ph = omega * t
        s = dict(stamp_ns=t0 + round(t * 1e9), heave=0.02 * math.cos(ph),
                 pitch=0.05 * math.sin(ph), flap=0.0, speed=speed,
                 rates=(-0.02 * omega * math.sin(ph), math.nan, math.nan), accels=NAN3,
                 pivot=math.nan, frame_id="wing")
        if i == 500:
            s["heave"] = 0.05                          # a spike inside the bounds
        if i == 600:
            s["pitch"] = math.nan
        if i == 700:
            s["speed"] = 0.3                           # a speed outlier
        if i == 800:
            s["rates"] = (50.0, math.nan, math.nan)    # implausible rate
        if i == 900:
            s["pivot"] = 0.5                           # another pitch axis: repivoted
        out.append(Sample(**s))
        if i == 1000:
            out.append(Sample(**s))                    # a repeated stamp
        if i == 1100:
            out.append(Sample(**dict(s, stamp_ns=s["stamp_ns"] - round(dt * 0.5e9))))
        if i == 1200:
            out.append(Sample(**dict(s, stamp_ns=s["stamp_ns"] + 10**12)))   # a glitch
    return out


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
        assert fast > 0.6 * valid, (fast, valid)   # most of them evaluated as arrays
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
