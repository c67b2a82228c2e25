"""Robustness of the streaming estimator (issue 9): never a false valid, bounded recovery,
robust derivatives. Real estimators, no mocks.

The case is the paper's wing (rectangular AR 3, chord 0.1 m) at U = 0.5 m/s, heave h0 = 0.5
chord with pitch 5 deg (phase 1 rad) at k = 0.4: f = 0.64 Hz, sampled 33 times a cycle (21 Hz,
a 30 Hz-like stream). "Implausible" is defined here independently of the estimator's own
bounds: a C_L, C_M or C_T more than 3x the peak of the clean run, or not finite. Recovery is
counted from the first good sample after a fault to the first valid estimate again; the
documented bounds (docs/estimation.md §5.4) are checked.
"""
import dataclasses
import functools
import math
import sys
from collections import Counter

import numpy as np
import pytest

from ullt_ros import ULLTSolver, Wing, heave, pitch
from ullt_ros.core.transfer import TransferTable
from ullt_ros.estimation import state_space as ss
from ullt_ros.estimation.estimator import (EstimatorConfig, LoadEstimator, RejectedSample,
                                           Sample, Status)
from ullt_ros.estimation.outputs import INVALID_BITS
from ullt_ros.estimation.state_space import StateSpaceModel

CHORD, U, K = 0.1, 0.5, 0.4
OMEGA = 2 * U * K / CHORD
PERIOD = 2 * math.pi / OMEGA
SPC = 33                                  # samples per cycle
DT = PERIOD / SPC
H0, A0, PHASE = 0.5 * CHORD, math.radians(5.0), 1.0
CHORD_TIME = CHORD / U                    # one chord of travel [s]
MODES = ("harmonic", "state_space")
N_CLEAN = 12 * SPC                        # 12 cycles
I_FAULT = 7 * SPC                         # faults after 7 cycles (settled and locked)


@functools.lru_cache(maxsize=None)
def parts():
    wing = Wing.rectangular(3, CHORD)
    cfg = EstimatorConfig(wing, speed=U)
    tab = TransferTable.build(wing, stations=cfg.stations)
    return wing, tab, StateSpaceModel.fit(tab, cfg.n_lags)


def make(mode, **kw):
    wing, tab, mod = parts()
    cfg = EstimatorConfig(wing, speed=U, mode=mode, **kw)
    return LoadEstimator(cfg, table=tab, model=mod if mode == "state_space" else None)


def kin(t, give="none"):
    """(heave, pitch, flap), rates, accels of the clean motion at t (rates/accels per give)."""
    c1, s1 = math.cos(OMEGA * t), math.sin(OMEGA * t)
    c2, s2 = math.cos(OMEGA * t + PHASE), math.sin(OMEGA * t + PHASE)
    q = (H0 * c1, A0 * c2, 0.0)
    r = (-H0 * OMEGA * s1, -A0 * OMEGA * s2, 0.0)
    a = (-H0 * OMEGA ** 2 * c1, -A0 * OMEGA ** 2 * c2, 0.0)
    return q, (r if give in ("vel", "both") else None), (a if give == "both" else None)


def sample(t, give="none", stamp=None, **over):
    q, r, a = kin(t, give)
    kw = dict(heave=q[0], pitch=q[1], flap=q[2], rates=r, accels=a)
    kw.update(over)
    ns = round(t * 1e9) if stamp is None else stamp
    return Sample(ns, **kw)


def clean_times(n=N_CLEAN):
    return [i * DT for i in range(n)]


def feed(est, samples):
    """Push samples; returns [(estimate or RejectedSample)]."""
    out = []
    for s in samples:
        try:
            out.append(est.push(s))
        except RejectedSample as exc:
            out.append(exc)
    return out


@functools.lru_cache(maxsize=None)
def clean_run(mode, give="none"):
    est = make(mode)
    return feed(est, [sample(t, give) for t in clean_times()])


@functools.lru_cache(maxsize=None)
def clean_peaks(mode, give="none"):
    out = [e for e in clean_run(mode, give)[-3 * SPC:]]
    assert all(e.valid for e in out)
    return {f: max(abs(getattr(e, f)) for e in out) for f in ("CL", "CM", "CT")}


def implausible(e, peaks):
    """The test's own definition: a valid estimate with a non-finite number or a C_L, C_M
    or C_T more than 3x the clean run's peak."""
    nums = [e.CL, e.CM, e.CT, e.CP, e.lift, e.moment, e.thrust, e.power]
    arrays = [e.cl, e.cm, e.lesp, e.ct, e.cs]
    if not all(math.isfinite(x) for x in nums) or not all(np.isfinite(a).all() for a in arrays):
        return True
    return any(abs(getattr(e, f)) > 3 * peaks[f] for f in peaks)


def assert_no_false_valid(out, peaks, what):
    for i, e in enumerate(out):
        if isinstance(e, RejectedSample) or not e.valid:
            if not isinstance(e, RejectedSample):
                assert math.isnan(e.CL) and np.all(np.isnan(e.cl)), f"{what}: invalid with values"
            continue
        assert not implausible(e, peaks), (what, i, e.CL, e.CM, e.CT, peaks)


def recovery(out, first_good, times):
    """(samples, chords of travel) from the sample index first_good to the first valid
    estimate at or after it."""
    for i in range(first_good, len(out)):
        e = out[i]
        if not isinstance(e, RejectedSample) and e.valid:
            return i - first_good, (times[i] - times[first_good]) / CHORD_TIME
    return math.inf, math.inf


def beta_min():
    return float(parts()[2].beta[0])


def documented_bound(mode):
    """Recovery bound of docs/estimation.md §5.4, (samples, chords) from the first good sample:
    state_space: DERIV_NODES samples, then the start-up decay, which ends by
    s = ln(1/STARTUP_DECAY)/beta_min (s = 2 x chords); harmonic: one fit window (2 cycles)
    plus one warm-up refit interval (1/8 cycle)."""
    if mode == "state_space":
        return ss.DERIV_NODES, math.log(1 / ss.STARTUP_DECAY) / beta_min() / 2 + \
            ss.DERIV_NODES * DT / CHORD_TIME
    window = (2.0 + 1.0 / 8) * PERIOD
    return math.ceil(window / DT) + 1, window / CHORD_TIME


def same(a, b):
    assert a.stamp_ns == b.stamp_ns and a.status == b.status, (a.status, b.status)
    for f in ("CL", "CM", "CT", "CP", "lift", "moment"):
        x, y = getattr(a, f), getattr(b, f)
        assert x == y or (math.isnan(x) and math.isnan(y)), f
    assert np.array_equal(a.cl, b.cl, equal_nan=True)
    assert np.array_equal(a.lesp, b.lesp, equal_nan=True)


# ============================================================ status bits and bounds
def test_status_bits():
    assert int(Status.RESYNC) == 32 and int(Status.IMPLAUSIBLE) == 64
    assert INVALID_BITS & 32 and INVALID_BITS & 64
    assert INVALID_BITS == 127


def test_bounds_follow_the_configuration():
    wing, tab, _ = parts()
    est = make("state_space")
    b = est.bounds
    assert b.heave_m == pytest.approx(max(10 * CHORD, 1.0 * wing.span))
    assert b.q[1] == pytest.approx(math.pi / 2)
    assert b.rate[0] == pytest.approx(2.0) and b.rate[1] == pytest.approx(4.0)
    assert b.accel[1] == pytest.approx(32.0)
    # the output bounds hold the clean motion with a wide margin, and are not absurd
    peaks = clean_peaks("state_space")
    assert 3 * peaks["CL"] < b.outputs[0] < 1e4
    assert 3 * peaks["CM"] < b.outputs[1] < 1e4
    tighter = make("state_space", max_pitch=0.2, max_heave_rate=1.0, max_pitch_rate=1.0)
    assert tighter.bounds.outputs[0] < b.outputs[0]
    with pytest.raises(ValueError):
        EstimatorConfig(wing, max_pitch=0.0)
    with pytest.raises(ValueError):
        EstimatorConfig(wing, max_gap=-1.0)
    with pytest.raises(ValueError):
        EstimatorConfig(wing, max_speed=math.inf)


# ============================================================ single bad samples
SINGLE = [  # kind, reason, sample builder from the clean time t of the fault slot
    ("heave_1e300", "implausible", lambda t: sample(t, heave=1e300)),
    ("heave_-1e300", "implausible", lambda t: sample(t, heave=-1e300)),
    ("pitch_1e3", "implausible", lambda t: sample(t, pitch=1e3)),
    ("rates_1e300", "implausible", lambda t: sample(t, rates=(1e300, 0.0, 0.0))),
    ("accels_1e300", "implausible", lambda t: sample(t, accels=(0.0, 1e300, 0.0))),
    ("nan_heave", "non_finite", lambda t: sample(t, heave=math.nan)),
    ("inf_flap", "non_finite", lambda t: sample(t, flap=math.inf)),
    ("inf_rates", "non_finite", lambda t: sample(t, rates=(0.0, math.inf, 0.0))),
    ("speed_0", "bad_speed", lambda t: sample(t, speed=0.0)),
    ("speed_negative", "bad_speed", lambda t: sample(t, speed=-0.5)),
    ("speed_1e6", "implausible", lambda t: sample(t, speed=1e6)),
    ("stamp_1e30", "bad_stamp", lambda t: sample(t, stamp=10 ** 39)),
]


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("kind,reason,build", SINGLE, ids=[s[0] for s in SINGLE])
def test_single_bad_sample_is_rejected_and_costs_nothing(mode, kind, reason, build):
    """The bad sample is refused with its reason; every later estimate equals the clean
    run's (recovery 0 samples)."""
    times = clean_times()
    clean = clean_run(mode)
    est = make(mode)
    out = feed(est, [sample(t) for t in times[:I_FAULT]])
    with pytest.raises(RejectedSample) as exc:
        est.push(build(times[I_FAULT]))
    assert exc.value.reason == reason
    out += feed(est, [sample(t) for t in times[I_FAULT:]])
    for a, b in zip(out, clean):
        same(a, b)
    assert out[-1].valid


# ============================================================ glitches inside the bounds
GLITCHES = [  # kind, overrides of the fault sample (a single sample, inside the bounds)
    ("heave_0.5m", dict(heave=0.5)),                       # 10x the heave amplitude
    ("heave_-0.5m", dict(heave=-0.5)),
    ("pitch_10x", dict(pitch=10 * A0)),
    ("flap_0.8rad", dict(flap=0.8)),                       # a channel that does not move
    ("all_10x", dict(heave=10 * H0, pitch=-10 * A0, flap=0.5)),
]


@pytest.mark.parametrize("give", ["none", "vel"])
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("kind,over", GLITCHES, ids=[g[0] for g in GLITCHES])
def test_single_glitch(mode, give, kind, over):
    """No valid estimate is implausible; state_space refuses the glitch ("outlier") and
    continues exactly as if the sample had been dropped; harmonic drops it at the next refit
    and stays locked (recovery 0 samples in both)."""
    times = clean_times()
    peaks = clean_peaks(mode, give)
    clean = clean_run(mode, give)
    est = make(mode)
    samples = [sample(t, give) for t in times]
    samples[I_FAULT] = sample(times[I_FAULT], give, **over)
    out = feed(est, samples)
    assert_no_false_valid(out, peaks, kind)
    if mode == "state_space":                   # as if that sample had been dropped
        assert isinstance(out[I_FAULT], RejectedSample) and out[I_FAULT].reason == "outlier"
        dropped = feed(make(mode), samples[:I_FAULT] + samples[I_FAULT + 1:])
        for a, b in zip(out[I_FAULT + 1:], dropped[I_FAULT:]):
            same(a, b)
    else:
        assert est._strategy.outliers >= 1
        assert all(e.valid for e in out[I_FAULT:])            # recovery: 0 samples
        for a, b in zip(out[I_FAULT:], clean[I_FAULT:]):
            assert abs(a.CL - b.CL) <= 0.01 * peaks["CL"]


@pytest.mark.parametrize("size", [0.5, 10.0, 1e3, 1e6])
def test_harmonic_glitch_of_any_size_costs_at_most_one_window(size):
    """One heave glitch of any size (inside or outside the bounds) never unlocks the
    harmonic mode for more than one fit window (the issue: 17 s, or forever)."""
    times = clean_times(16 * SPC)
    est = make("harmonic", max_heave_chords=1e8, max_heave_spans=1e8)
    samples = [sample(t) for t in times]
    samples[I_FAULT] = sample(times[I_FAULT], heave=size * H0)
    out = feed(est, samples)
    assert_no_false_valid(out, clean_peaks("harmonic"), f"glitch {size}")
    bad = [i for i in range(I_FAULT, len(out)) if not out[i].valid]
    if bad:
        n, _ = recovery(out, bad[0], times)
        assert n <= documented_bound("harmonic")[0]
    assert all(e.valid for e in out[-4 * SPC:])


@pytest.mark.parametrize("mode", MODES)
def test_repeated_glitches_then_a_real_jump(mode):
    """A run of SPIKE_CONFIRM outliers is a real jump of the motion: state_space
    resynchronises on it (RESYNC until valid) and recovers within the bound."""
    times = clean_times(20 * SPC)
    peaks = clean_peaks(mode)
    samples = [sample(t) for t in times[:I_FAULT]]
    # the motion moves to a new mean heave of 5 chords (a real, permanent jump)
    samples += [sample(t, heave=kin(t)[0][0] + 5 * CHORD) for t in times[I_FAULT:]]
    est = make(mode)
    out = feed(est, samples)
    assert_no_false_valid(out, peaks, "jump")
    if mode == "state_space":
        refused = [e for e in out[I_FAULT:I_FAULT + 5] if isinstance(e, RejectedSample)]
        assert len(refused) == ss.SPIKE_CONFIRM - 1
        first = I_FAULT + ss.SPIKE_CONFIRM - 1
        assert out[first].status & Status.RESYNC
        n, chords = recovery(out, first, times)
        bn, bc = documented_bound(mode)
        assert chords <= bc, chords
        between = [e for e in out[first:first + n]]
        assert all(e.status & Status.RESYNC for e in between)
    assert out[-1].valid


# ============================================================ stamps
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("jump_s", [1e6, -1e6, 30.0, -5.0, 1e9])
def test_one_far_stamp_costs_one_sample(mode, jump_s):
    """A single sample stamped far in the future is answered RESYNC without values, one far
    in the past is refused (out_of_order); neither blocks: the next sample on the timeline
    continues exactly as the clean run (the issue: every later sample out_of_order)."""
    times = clean_times()
    clean = clean_run(mode)
    est = make(mode)
    out = feed(est, [sample(t) for t in times[:I_FAULT]])
    odd = sample(times[I_FAULT], stamp=round((times[I_FAULT] + jump_s) * 1e9))
    if jump_s > 0:
        e = est.push(odd)
        assert e.status == Status.RESYNC and math.isnan(e.CL)
    else:
        with pytest.raises(RejectedSample) as exc:
            est.push(odd)
        assert exc.value.reason == "out_of_order"
    out += feed(est, [sample(t) for t in times[I_FAULT:]])
    for a, b in zip(out, clean):
        same(a, b)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("kind", ["clock_back_1000s", "clock_forward_1e6s", "pause_10s",
                                  "pause_30_samples"])
def test_timeline_jump_resynchronises(mode, kind):
    """A persistent jump (clock reset, pause) resynchronises: the first jumped sample is held
    (forward: answered RESYNC; backward: refused), the next confirms it; RESYNC until valid,
    then the estimates equal those of a fresh estimator started at the new timeline; recovery
    within the documented bound."""
    times = clean_times(22 * SPC)
    shift = {"clock_back_1000s": -1000.0, "clock_forward_1e6s": 1e6, "pause_10s": 10.0,
             "pause_30_samples": 30 * DT}[kind]
    stamps = [t if i < I_FAULT else t + shift for i, t in enumerate(times)]
    samples = [sample(t, stamp=round(s * 1e9)) for t, s in zip(times, stamps)]
    est = make(mode)
    out = feed(est, samples)
    assert_no_false_valid(out, clean_peaks(mode), kind)
    if shift > 0:                                                   # the jump, held
        assert out[I_FAULT].status == Status.RESYNC
        start = I_FAULT                                             # ... and used
    else:
        assert isinstance(out[I_FAULT], RejectedSample)
        assert out[I_FAULT].reason == "out_of_order"
        start = I_FAULT + 1
    assert out[I_FAULT + 1].status & Status.RESYNC                 # confirmed: resync
    n, chords = recovery(out, I_FAULT, stamps)
    bn, bc = documented_bound(mode)
    assert chords <= bc, (chords, bc)
    assert all(isinstance(e, RejectedSample) or e.status & Status.RESYNC
               for e in out[I_FAULT:I_FAULT + n])
    fresh = feed(make(mode), samples[start:])
    for a, b in zip(out[I_FAULT + 1:], fresh[I_FAULT + 1 - start:]):
        if a.valid:
            same(a, b)
        else:
            assert (int(a.status) & ~32) == int(b.status) and math.isnan(b.CL)
    assert out[-1].valid


@pytest.mark.parametrize("mode", MODES)
def test_repeated_and_out_of_order_within_the_gap_stay_rejected(mode):
    times = clean_times(8 * SPC)
    est = make(mode)
    feed(est, [sample(t) for t in times[:100]])
    with pytest.raises(RejectedSample) as exc:
        est.push(sample(times[99]))
    assert exc.value.reason == "repeated_stamp"
    with pytest.raises(RejectedSample) as exc:
        est.push(sample(times[97]))
    assert exc.value.reason == "out_of_order"
    e = est.push(sample(times[100]))
    assert e.stamp_ns == round(times[100] * 1e9)


def test_gap_limit():
    """Default: 4x the largest of the last 32 intervals (100 chords until 4 are known);
    ``max_gap`` overrides it."""
    times = clean_times(3 * SPC)
    est = make("state_space")
    assert est._gap_ns(U) == round(100 * CHORD / U * 1e9)
    feed(est, [sample(t) for t in times])
    assert est._gap_ns(U) == pytest.approx(4 * DT * 1e9, rel=1e-6)
    e = est.push(sample(times[-1] + 3.9 * DT))                     # inside the limit
    assert e.status != Status.RESYNC
    fixed = make("state_space", max_gap=0.01)
    assert fixed._gap_ns(U) == 10_000_000



@pytest.mark.parametrize("mode", MODES)
def test_rate_drop_beyond_the_gap_limit_resynchronises(mode):
    """96 samples a cycle, then 12 (given rates and accelerations): each interval is beyond
    the learned gap limit. The first is held; the next, a held jump later, confirms a new
    timeline at the lower rate: RESYNC, then valid again (before: held and never confirmed,
    RESYNC for good)."""
    fast = [i * PERIOD / 96 for i in range(8 * 96)]
    slow = [fast[-1] + (i + 1) * PERIOD / 12 for i in range(12 * 12)]
    est = make(mode)
    out = feed(est, [sample(t, "both") for t in fast])
    assert out[-1].valid
    before = est._gap_ns(U)
    assert PERIOD / 12 * 1e9 > before                  # every slow interval is a "jump"
    out = feed(est, [sample(t, "both") for t in slow])
    assert out[0].status & Status.RESYNC and out[1].status & Status.RESYNC
    n, _ = recovery(out, 1, slow)
    assert n <= documented_bound(mode)[0] + 12, n
    assert all(e.valid for e in out[-3 * 12:])


def test_a_refused_sample_leaves_a_held_jump_held():
    """A held forward jump, then a sample on the old timeline refused as an outlier, then the
    jumped timeline: as without the refused sample (a RejectedSample changes nothing)."""
    times = clean_times(9 * SPC)
    jump = 1000.0
    head = [sample(t) for t in times[:I_FAULT]]
    jumped = [sample(t + jump) for t in times[I_FAULT:]]
    ref = make("state_space")
    feed(ref, head)
    want = feed(ref, jumped)
    est = make("state_space")
    feed(est, head)
    got = feed(est, jumped[:1])
    with pytest.raises(RejectedSample) as exc:
        est.push(sample(times[I_FAULT], heave=0.5))       # old timeline, far off: refused
    assert exc.value.reason == "outlier"
    got += feed(est, jumped[1:])
    for a, b in zip(got, want):
        same(a, b)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("speed", [1e-300, 5e-324, 1e-12])
def test_tiny_speeds_are_speed_too_low_and_never_raise(mode, speed):
    """Finite positive speeds far below min_speed: SPEED_TOO_LOW (before: 1e-300 m/s raised
    OverflowError in the gap limit)."""
    est = make(mode)
    out = feed(est, [sample(t, speed=speed) for t in clean_times(40)])
    assert all(not isinstance(e, RejectedSample) and e.status & Status.SPEED_TOO_LOW
               for e in out)
    assert est._gap_ns(speed) > 0


@pytest.mark.parametrize("spc", [5, 6, 7, 10, 16])
def test_harmonic_needs_enough_samples_per_cycle(spc):
    """Below harmonic.min_samples_per_cycle (8 for 3 harmonics) the harmonic mode never
    publishes a valid fit (before: the spike screen dropped genuine samples and aliased fits
    were valid, C_L off by up to 1.5x the peak); above it, valid and right."""
    from ullt_ros.estimation.harmonic import min_samples_per_cycle
    dt = PERIOD / spc
    times = [0.013 + i * dt for i in range(30 * spc)]
    out = feed(make("harmonic"), [sample(t) for t in times])
    if spc < min_samples_per_cycle(3):
        assert not any(e.valid for e in out)
        assert out[-1].status & (Status.FREQUENCY_OUT_OF_RANGE | Status.WARMING_UP)
    else:
        peak = clean_peaks("harmonic")["CL"]
        late = out[len(out) // 2:]
        assert all(e.valid for e in late)
        clean = make("harmonic")
        ref = feed(clean, [sample(i * DT / 4) for i in range(32 * SPC * 4)])
        td = np.array([e.t for e in ref if e.valid])
        cd = np.array([e.CL for e in ref if e.valid])
        assert max(abs(e.CL - np.interp(e.t, td, cd)) for e in late) <= 0.01 * peak

# ============================================================ bursts and jitter
def burst_times(t_end, pair=20e-6, gap=0.05):
    """Stamps in pairs pair [s] apart, one pair every gap [s] (a wall-clock-stamped sim)."""
    base = np.arange(0.0, t_end, gap)
    return list(np.sort(np.concatenate([base, base + pair])))


def first_harmonic(times, out, ref, omega=OMEGA):
    """C_L's first harmonic over the last two periods of valid estimates, over ref."""
    t = np.array([tt for tt, e in zip(times, out) if not isinstance(e, RejectedSample)
                  and e.valid])
    x = np.array([e.CL for e in out if not isinstance(e, RejectedSample) and e.valid])
    m = t > t[-1] - 4 * math.pi / omega
    M = np.stack([np.ones(m.sum()), np.cos(omega * t[m]), -np.sin(omega * t[m])], axis=1)
    c = np.linalg.lstsq(M, x[m], rcond=None)[0]
    return complex(c[1], c[2]) / ref


@functools.lru_cache(maxsize=None)
def reference(which, k=K):
    """The frequency-domain C_L amplitude of the single-mode motion (ULLTSolver)."""
    wing, tab, _ = parts()
    solver = ULLTSolver(wing)
    if which == "heave":
        return solver.solve(k, heave(), stations=tab.stations).CL * H0 / CHORD
    return solver.solve(k, pitch(0.25), stations=tab.stations).CL * A0


def single_mode_run(which, times, give, mode="state_space", omega=OMEGA, scale=1.0, noise=0.0,
                    seed=3):
    """Heave h0 cos(wt) alone, or pitch a0 cos(wt) alone, with rates / accels per give; the
    given rates scale x the true ones, the positions with Gaussian noise of that fraction of
    the amplitude (seeded). Refused samples are returned as their RejectedSample."""
    rng = np.random.default_rng(seed)
    est = make(mode)
    i, amp = (0, H0) if which == "heave" else (1, A0)
    out = []
    for t in times:
        c, s = math.cos(omega * t), math.sin(omega * t)
        q, r, a = [0.0] * 3, [0.0] * 3, [0.0] * 3
        q[i], r[i], a[i] = amp * c, -scale * amp * omega * s, -amp * omega ** 2 * c
        if noise:
            q[i] += noise * amp * rng.standard_normal()
        try:
            out.append(est.update(t, *q, rates=tuple(r) if give in ("vel", "both") else None,
                                  accels=tuple(a) if give == "both" else None))
        except RejectedSample as exc:
            out.append(exc)
    return out


@pytest.mark.parametrize("k", [0.4, 1.0, 2.0, 3.5])
@pytest.mark.parametrize("which", ["heave", "pitch"])
def test_33_samples_per_cycle_velocities_only(which, k):
    """JointState-like input (positions and velocities, no accelerations) at 33 samples a
    cycle: first-harmonic C_L within 0.5 % and 0.5 deg of the frequency domain (the issue:
    3.7 % high; the four-sample cubic gave +0.5 % / 0.65 deg at k = 0.4, +3.1 % at k = 2)."""
    omega = 2 * U * k / CHORD
    times = [i * 2 * math.pi / omega / SPC for i in range(12 * SPC)]
    out = single_mode_run(which, times, "vel", omega=omega)
    ratio = first_harmonic(times, out, reference(which, k), omega)
    assert abs(abs(ratio) - 1) < 0.005, abs(ratio)
    assert abs(math.degrees(np.angle(ratio))) < 0.5, math.degrees(np.angle(ratio))


@pytest.mark.parametrize("give", ["none", "vel"])
@pytest.mark.parametrize("which", ["heave", "pitch"])
def test_33_samples_per_cycle_jittered_stamps(which, give):
    """+-20 % random stamp jitter (values at the jittered stamps): within 3 %."""
    rng = np.random.default_rng(7)
    times = [t + rng.uniform(-0.2, 0.2) * DT for t in clean_times()]
    ratio = first_harmonic(times, single_mode_run(which, times, give), reference(which))
    assert abs(abs(ratio) - 1) < 0.03, abs(ratio)
    assert abs(math.degrees(np.angle(ratio))) < 3.0


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("give", ["none", "vel"])
@pytest.mark.parametrize("which", ["heave", "pitch"])
def test_bursts_values_at_stamps(which, give, mode):
    """Stamps 20 us apart then a 50 ms gap, values at the stamps: no valid estimate exceeds
    twice the clean peak |C_L| (the issue: 96...1114 for a true 4.9), and the steady state
    stays accurate."""
    clean = single_mode_run(which, clean_times(), give, mode)
    peak = max(abs(e.CL) for e in clean[-3 * SPC:])
    times = burst_times(12 * PERIOD)
    out = single_mode_run(which, times, give, mode)
    valid = [e for e in out if e.valid]
    assert len(valid) > len(out) / 2
    assert max(abs(e.CL) for e in valid) <= 2 * peak
    ratio = first_harmonic(times, out, reference(which))
    assert abs(abs(ratio) - 1) < 0.02 and abs(math.degrees(np.angle(ratio))) < 2.0


@pytest.mark.parametrize("which", ["heave", "pitch"])
def test_bursts_with_noise_and_wrong_given_rates_are_implausible(which):
    """Stamps in pairs 20 us apart (a pair every 1/31 and every 1/16 cycle), the rates given:
    right, most estimates are valid; 1.5x, none is, with or without position noise of 1 % of
    the amplitude; 0.9x under that noise, under 5 % of them (seeds 0-3). Over the 20 us steps
    the residuals are the noise, over the long ones the noise and the rates' error, so their
    unscaled change from one to the next was as large as the error itself and hid its drift
    as noise (before: 1.5x at 1/16 cycle, noise-free, left 347 of 384 valid with C_L 66 %
    off; with the noise at 1/31 cycle 14 samples at 48 %; 0.9x 349 samples at 10 %)."""
    def valid(out):
        return sum(not isinstance(e, RejectedSample) and e.valid for e in out)
    for gap in (0.05, PERIOD / 16):
        times = burst_times(12 * PERIOD, gap=gap)
        n_right = n_wrong = 0
        for seed in range(4):
            right = valid(single_mode_run(which, times, "vel", noise=0.01, seed=seed))
            assert right > 0.8 * len(times), (gap, seed)
            n_right += right
            n_wrong += valid(single_mode_run(which, times, "vel", scale=0.9, noise=0.01,
                                             seed=seed))
            assert not valid(single_mode_run(which, times, "vel", scale=1.5, noise=0.01,
                                                 seed=seed))
        assert n_wrong < 0.05 * n_right, (gap, n_wrong, n_right)
        assert not valid(single_mode_run(which, times, "vel", scale=1.5))


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("give", ["none", "vel", "both"])
def test_bursts_field_case(mode, give):
    """The field fault: a sim stepping the motion every 23 ms, published in pairs stamped
    17 us apart every 46 ms by the wall clock (values do not match the stamps): no false
    valid (3x the clean peak). Harmonic (a least-squares fit over whole cycles) and state
    space with given rates and accelerations are valid most of the time. State space with
    estimated derivatives is not: the first sample of each pair makes a half-formed node a
    step off the pair means, so the nodes never look like a smooth motion and the
    estimates are IMPLAUSIBLE (before: valid, C_L up to 1.9x the clean peak off)."""
    est = make(mode)
    out = []
    for i in range(int(12 * PERIOD / 0.023)):
        tv = i * 0.023
        ts = (i // 2) * 0.046 + (i % 2) * 17e-6
        out.append(est.push(sample(tv, give, stamp=round(ts * 1e9))))
    assert_no_false_valid(out, clean_peaks(mode, give), "field bursts")
    if mode == "state_space" and give != "both":
        late = out[len(out) // 3:]
        assert all(e.status & Status.IMPLAUSIBLE for e in late)
    else:
        assert sum(e.valid for e in out) > len(out) / 2



@pytest.mark.parametrize("over", [dict(heave=0.2 * H0), dict(heave=0.8 * H0),
                                  dict(pitch=0.3 * A0)], ids=["heave0.2", "heave0.8", "pitch0.3"])
def test_state_space_glitch_below_the_outlier_threshold_is_implausible(over):
    """A glitch too small for the outlier test (it is within twice the nodes' range) bends
    the estimated derivatives: the estimates whose derivative nodes hold it are IMPLAUSIBLE
    (the older nodes' quartic misses the newest), and every valid one stays within 6 % of
    the clean peak (before: valid, C_L 10-38x the peak)."""
    times = clean_times()
    clean = clean_run("state_space")
    peak = clean_peaks("state_space")["CL"]
    samples = [sample(t) for t in times]
    q = kin(times[I_FAULT])[0]
    samples[I_FAULT] = sample(times[I_FAULT], **{k: q[("heave", "pitch").index(k)] + v
                                                 for k, v in over.items()})
    out = feed(make("state_space"), samples)
    assert not isinstance(out[I_FAULT], RejectedSample)      # not an outlier: accepted
    assert not any(e.valid for e in out[I_FAULT:I_FAULT + ss.DERIV_NODES])
    for a, b in zip(out[I_FAULT:], clean[I_FAULT:]):
        if not isinstance(a, RejectedSample) and a.valid:
            assert abs(a.CL - b.CL) <= 0.06 * peak, (a.CL, b.CL)
    assert all(e.valid for e in out[I_FAULT + 3 * ss.DERIV_NODES:])


@pytest.mark.parametrize("spc", [10, 12, 20])
def test_state_space_estimated_derivatives_need_enough_samples_per_cycle(spc):
    """Accelerations estimated from positions sampled coarsely are wrong (13 % of the C_L
    peak at 12 samples a cycle, 44 % at 8): the nodes are inconsistent with a smooth motion
    and the estimates IMPLAUSIBLE; at 20 a cycle valid within 3 %."""
    dt = PERIOD / spc
    times = [i * dt for i in range(20 * spc)]
    out = feed(make("state_space"), [sample(t) for t in times])
    late = out[len(out) // 2:]
    if spc <= 12:
        assert not any(e.valid for e in out)
        return
    ref = feed(make("state_space"), [sample(t, "both") for t in times])
    peak = max(abs(e.CL) for e in ref[len(ref) // 2:])
    assert all(e.valid for e in late)
    assert max(abs(a.CL - b.CL) for a, b in zip(late, ref[len(ref) // 2:])) <= 0.03 * peak


@pytest.mark.parametrize("give", ["none", "both"])
def test_state_space_noisy_positions_need_given_derivatives(give):
    """Position noise of 0.1 % of the amplitude: differentiated twice it gives C_L errors of
    10-300 % of the peak at 33-99 samples a cycle; those estimates are IMPLAUSIBLE. With the
    rates and accelerations given nothing is differentiated: valid, within 1 %."""
    rng = np.random.default_rng(7)
    times = clean_times(16 * SPC)
    noisy = []
    for t in times:
        q = kin(t)[0]
        noisy.append(sample(t, give, heave=q[0] + 1e-3 * H0 * rng.standard_normal(),
                            pitch=q[1] + 1e-3 * A0 * rng.standard_normal()))
    out = feed(make("state_space"), noisy)
    late = out[len(out) // 2:]
    if give == "none":
        assert not any(e.valid for e in late)
        assert all(e.status & Status.IMPLAUSIBLE for e in late)
    else:
        ref = feed(make("state_space"), [sample(t, "both") for t in times])[len(out) // 2:]
        peak = clean_peaks("state_space", "both")["CL"]
        assert all(e.valid for e in late)
        assert max(abs(a.CL - b.CL) for a, b in zip(late, ref)) <= 0.01 * peak

# ============================================================ speeds and frequencies
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("k", [1e-5, 8.0, 60.0, 1e4])
def test_absurd_frequencies_never_valid_and_implausible(mode, k):
    """Motions far outside the model's range (k_max 4): never a valid estimate that is not
    finite or beyond the estimator's own bounds; above k_max in harmonic mode never valid."""
    om = 2 * U * k / CHORD
    dt = min(2 * math.pi / om / 33, 0.05)
    est = make(mode)
    out = []
    for i in range(1500):
        t = i * dt
        out.append(est.update(t, H0 * math.cos(om * t), A0 * math.cos(om * t + PHASE)))
    b = est.bounds
    for e in out:
        if e.valid:
            assert math.isfinite(e.CL) and abs(e.CL) <= b.outputs[0]
            assert np.all(np.abs(e.cl) <= b.outputs[2:2 + e.cl.size])
    if mode == "harmonic" and k > 4:
        assert not any(e.valid for e in out)


@pytest.mark.parametrize("mode", MODES)
def test_speed_too_low_then_back(mode):
    """A stretch at U below min_speed (a dropout of the speed reading): the first
    SPEED_CONFIRM - 1 samples are refused as speed outliers, then the estimator resyncs on
    the new speed, SPEED_TOO_LOW (state_space restarts: no wake without a freestream); when
    the speed returns, the same, and valid estimates resume within the documented bound and
    are right (before: harmonic stayed valid through it, C_L up to 56 % off for 70 samples:
    the slow speeds had entered the window's mean speed)."""
    from ullt_ros.estimation.estimator import SPEED_CONFIRM
    times = clean_times(20 * SPC)
    samples = [sample(t, speed=1e-9 if I_FAULT <= i < I_FAULT + 20 else None)
               for i, t in enumerate(times)]
    est = make(mode)
    out = feed(est, samples)
    k = SPEED_CONFIRM - 1
    for part in (out[I_FAULT:I_FAULT + k], out[I_FAULT + 20:I_FAULT + 20 + k]):
        assert all(isinstance(e, RejectedSample) and e.reason == "outlier" for e in part)
    assert all(e.status & Status.SPEED_TOO_LOW for e in out[I_FAULT + k:I_FAULT + 20])
    assert_no_false_valid(out, clean_peaks(mode), "low speed")
    n, chords = recovery(out, I_FAULT + 20, times)
    assert chords <= documented_bound(mode)[1]
    clean = clean_run(mode)
    for a, b in zip(out[I_FAULT + 20:], clean[I_FAULT + 20:]):
        if not isinstance(a, RejectedSample) and a.valid:
            assert abs(a.CL - b.CL) <= 0.01 * clean_peaks(mode)["CL"]


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("speed", [300.0, 5.0, 2e-3, 1e-9])
def test_one_speed_glitch_is_refused_and_costs_nothing(mode, speed):
    """One sample's speed far off (300 m/s is inside the 340 m/s bound): refused as an outlier,
    and the run continues exactly as if it had been dropped (before: valid, lift 2e5 N, and
    in harmonic mode C_L up to 109 % off for a window)."""
    times = clean_times()
    samples = [sample(t) for t in times]
    samples[I_FAULT] = sample(times[I_FAULT], speed=speed)
    out = feed(make(mode), samples)
    assert isinstance(out[I_FAULT], RejectedSample) and out[I_FAULT].reason == "outlier"
    dropped = feed(make(mode), samples[:I_FAULT] + samples[I_FAULT + 1:])
    for a, b in zip(out[I_FAULT + 1:], dropped[I_FAULT:]):
        same(a, b)


# ============================================================ corrupted state
def test_corrupted_state_space_state_resynchronises():
    """If the lag states become non-finite or implausible (injected here), the estimator
    resets itself and reports RESYNC | WARMING_UP until valid: it never publishes from it."""
    times = clean_times(20 * SPC)
    clean = clean_run("state_space")
    est = make("state_space")
    feed(est, [sample(t) for t in times[:I_FAULT]])
    for bad in (math.nan, 1e200):
        est._strategy._x[3] = bad
        e = est.push(sample(times[I_FAULT]))
        assert e.status == Status.RESYNC | Status.WARMING_UP and math.isnan(e.CL)
        out2 = feed(est, [sample(t) for t in times[I_FAULT + 1:I_FAULT + 4 * SPC]])
        assert all(x.status & Status.RESYNC for x in out2 if not x.valid)
        n, chords = recovery(out2, 0, times[I_FAULT + 1:])
        assert chords <= documented_bound("state_space")[1]
        # a fresh start at the next sample: the same estimates
        fresh = feed(make("state_space"), [sample(t) for t in times[I_FAULT + 1:I_FAULT + 4 * SPC]])
        for a, b in zip(out2[n:], fresh[n:]):
            same(a, b)
        est.reset()
        feed(est, [sample(t) for t in times[:I_FAULT]])
    assert clean[-1].valid


def test_step_with_estimated_rates_is_implausible_not_valid():
    """A pitch step sampled fast: its estimated acceleration is beyond the bound, so those
    estimates are IMPLAUSIBLE (no values); the state is kept and the Wagner response follows
    as valid estimates."""
    est = make("state_space")
    dt = 0.001
    for i in range(5):
        assert est.update(i * dt, 0.0, 0.0, 0.0, rates=(0, 0, 0), accels=(0, 0, 0)).valid
    out = [est.update((5 + i) * dt, 0.0, 0.05, 0.0) for i in range(400)]
    assert out[0].status & Status.IMPLAUSIBLE and math.isnan(out[0].CL)
    assert not any(e.status & Status.RESYNC for e in out)
    assert out[-1].valid and 0 < out[-1].CL < 2 * math.pi * 0.05


# ============================================================ start-up transient
@pytest.mark.parametrize("give", ["none", "vel", "both"])
@pytest.mark.parametrize("phase", [0.0, 1.3, 2.6, 4.0, 5.2])
@pytest.mark.parametrize("which", ["heave", "pitch"])
def test_state_space_startup_transient_is_flagged(which, phase, give):
    """Joining a motion under way: every valid estimate is within 1 % of the steady-state
    amplitude (the issue: ~15 % flagged valid in the first cycle); valid within the bound."""
    est = make("state_space")
    ref = reference(which)
    i, amp = (0, H0) if which == "heave" else (1, A0)
    out, times = [], []
    for n in range(10 * SPC):
        t = n * DT
        ph = OMEGA * t + phase
        q, r, a = [0.0] * 3, [0.0] * 3, [0.0] * 3
        q[i], r[i], a[i] = amp * math.cos(ph), -amp * OMEGA * math.sin(ph), \
            -amp * OMEGA ** 2 * math.cos(ph)
        e = est.update(t, *q, rates=tuple(r) if give != "none" else None,
                       accels=tuple(a) if give == "both" else None)
        out.append(e)
        times.append(t)
        if e.valid:
            err = abs(e.CL - (ref * np.exp(1j * ph)).real) / abs(ref)
            assert err < 0.01, (n, err)
        else:
            assert e.status & Status.WARMING_UP
    n, chords = recovery(out, 0, times)
    assert chords <= documented_bound("state_space")[1]
    assert all(e.valid for e in out[n:])


def test_state_space_start_from_rest_is_valid_at_once():
    """At rest at the first samples: the model's assumption holds, no start-up flag."""
    est = make("state_space")
    zero = (0.0, 0.0, 0.0)
    out = [est.update(i * DT, 0.0, 0.0, 0.0, rates=zero, accels=zero) for i in range(3)]
    assert all(e.valid and e.CL == 0.0 for e in out)
    est = make("state_space")
    out = [est.update(i * DT, 0.01, 0.02, 0.0) for i in range(ss.DERIV_NODES + 2)]
    assert [e.valid for e in out] == [False] * (ss.DERIV_NODES - 1) + [True] * 3


# ============================================================ fuzz
def hostile(rng, t_last, t_clean):
    """One hostile sample near the stream at t_clean (last accepted stamp about t_last)."""
    kind = rng.integers(12)
    q, r, a = kin(t_clean, "vel")
    base = dict(heave=q[0], pitch=q[1], flap=q[2])
    ns = round(t_clean * 1e9)
    if kind == 0:                               # finite extremes
        base[["heave", "pitch", "flap"][rng.integers(3)]] = float(rng.choice(
            [1e300, -1e300, 1e30, -1e12, 5e-324, 1.7e308]))
    elif kind == 1:                             # extreme or NaN rates / accelerations
        base["rates"] = (float(rng.choice([1e300, -1e9, math.nan, 0.0])),
                         float(rng.choice([1e6, math.nan, -1e300])), 0.0)
        base["accels"] = (float(rng.choice([1e300, math.nan])), 0.0, 0.0)
    elif kind == 2:                             # NaN / inf kinematics
        base["pitch"] = float(rng.choice([math.nan, math.inf, -math.inf]))
    elif kind == 3:                             # stamps far ahead or behind
        ns += round(float(rng.choice([1e6, -1e6, 1e3, -3e2, 40.0, -7.0, 1e10])) * 1e9)
    elif kind == 4:                             # repeated / slightly older stamps
        ns = round(t_last * 1e9) - int(rng.integers(0, 3)) * round(DT * 1e8)
    elif kind == 5:                             # glitch inside the bounds
        base["heave"] = float(rng.uniform(-0.9, 0.9))
        base["pitch"] = float(rng.uniform(-1.5, 1.5))
    elif kind == 6:                             # a burst: values at stamps 20 us apart
        ns = round(t_last * 1e9) + int(rng.integers(1, 40)) * 1000
        qq, _, _ = kin(ns * 1e-9)
        base.update(heave=qq[0], pitch=qq[1])
    elif kind == 7:                             # duplicated source with a stamp offset
        ns += round(float(rng.choice([0.3, -0.3, 0.011, 5.0])) * 1e9)
    elif kind == 8:                             # absurd speeds
        base["speed"] = float(rng.choice([0.0, -1.0, 1e6, 1e-12, math.inf, 339.0]))
    elif kind == 9:                             # a wrong-scale copy (degrees for radians)
        base["pitch"] = math.degrees(q[1])
    elif kind == 10:                            # wild but plausible velocities
        base["rates"] = (float(rng.uniform(-2, 2)), float(rng.uniform(-20, 20)), 0.0)
    else:                                       # huge stamps
        ns = int(rng.choice([10 ** 25, -(10 ** 25), 2 ** 63]))
    return Sample(ns, **base)


@pytest.mark.timeout(300)
@pytest.mark.parametrize("mode", MODES)
def test_fuzz_barrage_then_identical_to_fresh(mode):
    """2,400 hostile samples interleaved with a clean stream: no estimate is valid with a
    non-finite number or beyond the estimator's bounds, nothing raises but RejectedSample.
    After the barrage a gap longer than the gap limit, then a clean stream: the estimates
    equal (to 1e-9) those of a fresh estimator fed the same clean stream."""
    rng = np.random.default_rng(20240609)
    est = make(mode)
    b = est.bounds
    reasons = Counter()
    t_clean, t_last, n_hostile = 0.0, 0.0, 0
    held = []                                   # stamps the estimator answered (may hold)
    while n_hostile < 2400:
        batch = [hostile(rng, t_last, t_clean) for _ in range(int(rng.integers(0, 4)))]
        n_hostile += len(batch)
        batch.append(sample(t_clean, "vel" if rng.random() < 0.5 else "none"))
        order = rng.permutation(len(batch))
        for j in order:
            s = batch[j]
            try:
                e = est.push(s)
            except RejectedSample as exc:
                reasons[exc.reason] += 1
                continue
            held.append(s.stamp_ns)
            reasons[repr(e.status)] += 1
            if e.valid:
                t_last = e.t
                nums = np.array([e.CL, e.CM, e.CT, e.CP, e.lift, e.moment, e.thrust, e.power])
                assert np.all(np.isfinite(nums))
                assert abs(e.CL) <= b.outputs[0] and abs(e.CM) <= b.outputs[1]
                assert np.all(np.abs(e.ct) <= b.ct) and np.all(np.abs(e.lesp) <= b.outputs[-1])
        t_clean += DT
    assert sum(v for k, v in reasons.items() if not k.startswith("<")) > 1000
    assert {"implausible", "non_finite", "bad_speed", "bad_stamp", "out_of_order"} <= set(reasons)
    # the resync point: a gap beyond every stamp seen, then a clean stream
    t0 = max(max(held) * 1e-9, t_clean) + 10.0
    tail = [sample(t0 + i * DT) for i in range(6 * SPC)]
    a = feed(est, tail)
    f = feed(make(mode), tail)
    assert a[0].status == Status.RESYNC                            # the jump, pending
    for x, y in zip(a[1:], f[1:]):
        assert x.stamp_ns == y.stamp_ns
        assert (int(x.status) & ~int(Status.RESYNC)) == int(y.status)
        for fld in ("CL", "CM", "CT", "CP", "lift", "moment", "thrust", "power"):
            u, v = getattr(x, fld), getattr(y, fld)
            assert (math.isnan(u) and math.isnan(v)) or abs(u - v) <= 1e-9 * max(1, abs(v))
        assert np.allclose(x.cl, y.cl, rtol=1e-9, atol=1e-12, equal_nan=True)
        assert np.allclose(x.lesp, y.lesp, rtol=1e-9, atol=1e-12, equal_nan=True)
    assert a[-1].valid and f[-1].valid


def test_state_space_real_step_below_the_outlier_threshold_is_kept():
    """A genuine pitch step (0.07 rad, below twice SPIKE_FLOOR of the bound) mid-motion is
    accepted, and the samples after it are not outliers (the extrapolation that tests them is
    linear, so the step does not make them look like jumps): no resync."""
    times = clean_times(10 * SPC)
    est = make("state_space")
    out = feed(est, [sample(t, pitch=kin(t)[0][1] + (0.07 if i >= I_FAULT else 0.0))
                     for i, t in enumerate(times)])
    assert not any(isinstance(e, RejectedSample) for e in out)
    assert not any(e.status & Status.RESYNC for e in out)
    assert all(e.valid for e in out[I_FAULT + 2 * ss.DERIV_NODES:])


@pytest.mark.parametrize("give", ["none", "vel", "both"])
def test_state_space_samples_after_dropped_ones_are_not_outliers(give):
    """One to three samples dropped (the gap stays below the gap limit) at any phase of the
    cycle: the next good sample is accepted. The linear extrapolation that tests it misses a
    smooth motion by |q''| d (d + h) / 2 over the gap d, which near an extreme of the motion
    exceeds twice the nodes' range (before: refused as an "outlier", the CI case of a
    best-effort stream under load). Every valid estimate after the gap is within 5 % of the
    clean run's C_L peak, and all are valid for gaps of 1 or 2 (after 3, the derivative
    nodes' consistency test may flag a few IMPLAUSIBLE: conservative, not false). A 10x heave
    glitch after the same gap is still refused."""
    clean, peak = clean_run("state_space", give), clean_peaks("state_space", give)["CL"]
    for drop in (1, 2, 3):
        for start in range(I_FAULT, I_FAULT + SPC):
            times = clean_times(start + drop + 4)
            kept = times[:start] + times[start + drop:]
            out = feed(make("state_space"), [sample(t, give) for t in kept])
            bad = [e for e in out if isinstance(e, RejectedSample)]
            assert not bad, (drop, start, bad)
            for i, e in enumerate(out[start:]):
                assert e.valid or drop == 3, (drop, start, i)
                assert not e.valid or abs(e.CL - clean[start + drop + i].CL) < 0.05 * peak
            glitch = [sample(t, give) for t in kept[:start]]
            glitch.append(sample(kept[start], give, heave=10 * H0))
            out = feed(make("state_space"), glitch)
            assert isinstance(out[-1], RejectedSample) and out[-1].reason == "outlier", \
                (drop, start)


def given_rates_run(spc, give, n_cycles, over=None, motion=None, noise=0.0, scale=(1.0, 1.0),
                    bias=0.0, shift=0.0, seed=7, times=None):
    """State space over n_cycles of the clean motion (or motion(t) -> (q, rates)) sampled spc
    times a cycle with its rates (and accelerations: give "both") given; over: {index: field
    changes}; noise: Gaussian position noise, that fraction of each amplitude (seeded); the
    given heave and pitch rates multiplied by scale and offset by bias x their peak, and the
    rates and accelerations those of shift sample intervals later; times: the stamps [s]
    instead of i / spc cycles."""
    rng = np.random.default_rng(seed)
    dt, est, out = PERIOD / spc, make("state_space"), []
    for i in range(n_cycles * spc):
        t = i * dt if times is None else times[i]
        if motion is None:
            q = kin(t)[0]
            _, r, a = kin(t + shift * dt, give)
            r = (r[0] * scale[0] + bias * H0 * OMEGA, r[1] * scale[1] + bias * A0 * OMEGA, 0.0)
        else:
            q, r = motion(t)
            a = (0.0, 0.0, 0.0) if give == "both" else None
        kw = dict(heave=q[0] + noise * H0 * rng.standard_normal(),
                  pitch=q[1] + noise * A0 * rng.standard_normal(), flap=q[2],
                  rates=r, accels=a)
        kw.update((over or {}).get(i, {}))
        try:
            out.append(est.push(Sample(round(t * 1e9), **kw)))
        except RejectedSample as exc:
            out.append(exc)
    return out


@pytest.mark.parametrize("spc", [33, 1000])
@pytest.mark.parametrize("give", ["vel", "both"])
@pytest.mark.parametrize("field,size", [("pitch", 0.5), ("pitch", -1.4), ("heave", 0.5)])
def test_state_space_position_glitch_with_given_rates_is_refused(spc, give, field, size):
    """A position glitch too small for the linear outlier test, with the rates (and
    accelerations) given and clean: the positions miss the Hermite integral of the rates
    from the last sample, so the glitch is refused ("outlier") and the run goes on as if it
    had been dropped. Before: accepted and valid, C_L up to 49 % (33 a cycle) and 110 %
    (1000 a cycle) of the peak off."""
    n_cycles = 10 if spc == 33 else 3
    i = (n_cycles - 1) * spc - spc // 2
    amp = A0 if field == "pitch" else H0
    q = kin(i * PERIOD / spc)[0]
    bad = {i: {field: (q[1] if field == "pitch" else q[0]) + size * amp}}
    out = given_rates_run(spc, give, n_cycles, over=bad)
    assert isinstance(out[i], RejectedSample) and out[i].reason == "outlier"
    clean = given_rates_run(spc, give, n_cycles)
    peak = max(abs(e.CL) for e in clean[-spc:])
    assert all(e.valid for e in out[i + 1:])
    assert max(abs(a.CL - b.CL) for a, b in zip(out[i + 1:], clean[i + 1:])) < 0.01 * peak


@pytest.mark.parametrize("spc", [12, 33, 100, 1000])
@pytest.mark.parametrize("give", ["vel", "both"])
def test_state_space_given_rates_check_keeps_kinks_and_noise(spc, give):
    """The check of the positions against the given rates refuses or flags nothing that is a
    real motion: a triangle wave (rate reversals within a sample: the trapezoid misses by up to
    4/3 of a sample step, covered by STEP_TOL; with STEP_TOL 0 this fails at 33 and 100 a
    cycle), and a sinusoid with 0.1 % position noise (covered by the residuals' running mean;
    without it, half the samples at 1000 a cycle were refused)."""
    def triangle(t, amp, lag):
        x = (t / PERIOD + lag) % 1.0
        return (amp * (4 * x - 1), 4 * amp / PERIOD) if x < 0.5 else \
            (amp * (3 - 4 * x), -4 * amp / PERIOD)

    def motion(t):
        (h, hr), (p, pr) = triangle(t + 0.37 * PERIOD / spc, H0, 0.0), triangle(t, A0, 0.3)
        return (h, p, 0.0), (hr, pr, 0.0)
    n_cycles = 8 if spc < 1000 else 3
    for out in (given_rates_run(spc, give, n_cycles, motion=motion),
                given_rates_run(spc, give, n_cycles, noise=1e-3)):
        assert not [e for e in out if isinstance(e, RejectedSample)]
    # ... nor flagged by the drift test: with 1 % and 3 % position noise, and on the triangle
    # wave, valid exactly where they are without it (with DRIFT_CLIP 1e300 the triangle wave
    # is flagged at 33 a cycle: its reversals' misses, held in the sum)
    for kw in (dict(noise=1e-2), dict(noise=3e-2), dict(motion=motion)):
        out = given_rates_run(spc, give, n_cycles, **kw)
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(ss, "DRIFT_TOL", 1e300)
            ref = given_rates_run(spc, give, n_cycles, **kw)
        assert [e.valid for e in out] == [e.valid for e in ref], kw


#: systematically wrong given rates: given_rates_run keywords (the backward difference of the
#: positions is built per run)
WRONG_RATES = {"sign": dict(scale=(-1.0, -1.0)),
               "pitch_deg_per_s": dict(scale=(1.0, 180 / math.pi)),
               "heave_x1.5": dict(scale=(1.5, 1.0)), "heave_x0.5": dict(scale=(0.5, 1.0)),
               "heave_x0.9": dict(scale=(0.9, 1.0)), "heave_x1.1": dict(scale=(1.1, 1.0)),
               "bias_10pct": dict(bias=0.1), "bias_5pct": dict(bias=0.05),
               "half_step_early": dict(shift=0.5), "one_step_late": dict(shift=-1.0),
               "backward_difference": {}}


@pytest.mark.parametrize("spc", [20, 33, 1000])
@pytest.mark.parametrize("give", ["vel", "both"])
@pytest.mark.parametrize("case", list(WRONG_RATES))
def test_state_space_systematically_wrong_given_rates_are_implausible(spc, give, case):
    """Given rates in other units, of the wrong sign or scale, with a bias or shifted in time
    (a simulator's velocities half a step early, a filter's one step late; the backward
    difference of the positions, as a semi-implicit Euler simulator's velocity): each sample may
    pass the glitch test, but the positions drift from the integral of the rates (the leaky
    sum of the residuals, in which position noise telescopes): IMPLAUSIBLE. No valid estimate
    is more than 5 % of the clean C_L peak off. Before: all valid, C_L up to 10x the peak off
    (pitch rates in deg/s), 1.7x (wrong sign), 1x (heave rate x2); with the drift tolerance
    of 0.1 of the range, heave rates x0.9 or x1.1 13 %, half a step early 12 % (33 a cycle),
    one step late 15-24 % (20 to 50 a cycle)."""
    kw = dict(WRONG_RATES[case])
    n_cycles = 3 if spc == 1000 else 10
    if case == "backward_difference":
        dt = PERIOD / spc
        kw["over"] = {i: dict(rates=tuple((a - b) / dt for a, b in zip(kin(i * dt)[0],
                                                                          kin((i - 1) * dt)[0])))
                      for i in range(n_cycles * spc)}
    clean = given_rates_run(spc, give, n_cycles)
    peak = max(abs(e.CL) for e in clean[-spc:])
    out = given_rates_run(spc, give, n_cycles, **kw)
    off = [abs(a.CL - b.CL) / peak for a, b in zip(out, clean)
           if not isinstance(a, RejectedSample) and a.valid and b.valid]
    assert max(off, default=0.0) < 0.05, (len(off), max(off))
    assert all(isinstance(a, RejectedSample) or not a.valid or b.valid
               for a, b in zip(out, clean))        # (and none valid where the clean run is not)
    assert all(e.valid for e in clean[-spc:])      # (the clean run is valid: a test of them)


@pytest.mark.parametrize("spc", [20, 33])
@pytest.mark.parametrize("k", [0.05, 0.1, 2.0])
@pytest.mark.parametrize("case", ["sign", "heave_x0.9", "one_step_late", "pitch_deg_per_s"])
def test_state_space_wrong_given_rates_are_implausible_at_every_frequency(k, case, spc,
                                                                         monkeypatch):
    """The same motion at other reduced frequencies, 20 and 33 samples a cycle, rates given:
    the drift's time constant follows the motion's time scale (range / 2 max speed, the speed
    the smaller of the given rates' and the positions': pitch rates in deg/s do not shorten
    it), so that slow motions drift as far as fast ones, and a moving channel is WARMING_UP
    until the test
    has watched it move for RES_WARM checks (the drift builds up over them). No valid
    estimate is 5 % of the clean C_L peak off. Before, with the time constant fixed at 10:
    heave rates x0.9 valid with C_L 20 % off at k = 0.1 (55 of 190), and the wrong sign 120 %
    off in the first valid samples at k = 0.05; with the time scale from the given rates
    alone, pitch rates in deg/s 37 of 183 valid, 1258 % off (k = 0.1, 20 a cycle)."""
    omega = 2 * U * k / CHORD
    monkeypatch.setattr(sys.modules[__name__], "OMEGA", omega)
    monkeypatch.setattr(sys.modules[__name__], "PERIOD", 2 * math.pi / omega)
    kw = WRONG_RATES[case]
    clean = given_rates_run(spc, "vel", 6)
    peak = max(abs(e.CL) for e in clean[-spc:])
    out = given_rates_run(spc, "vel", 6, **kw)
    off = [abs(a.CL - b.CL) / peak for a, b in zip(out, clean)
           if not isinstance(a, RejectedSample) and a.valid and b.valid]
    assert max(off, default=0.0) < 0.05, (len(off), max(off))
    assert all(e.valid for e in clean[-2 * spc:])              # (the clean run is valid)


def test_state_space_names_the_channels_whose_given_rates_drift():
    """rates_drifting names the channel whose positions drift from its given rates while its
    estimates are IMPLAUSIBLE for it (heave rates x1.5, pitch rates right), nothing for the
    clean rates or in harmonic mode, and nothing once rates come back right after samples
    without any: what the test learnt of the wrong ones is forgotten (before, 52 of the 198
    samples after their return were IMPLAUSIBLE, `heave` still named)."""
    def run(mode, scale, n_wrong, n_none, n_cycles=16):
        est, out = make(mode), []
        for i, t in enumerate(clean_times(n_cycles * SPC)):
            q, r, _ = kin(t, "vel")
            if i < n_wrong:
                r = (scale * r[0], r[1], r[2])
            rates = None if n_wrong <= i < n_wrong + n_none else r
            out.append((est.push(Sample(round(t * 1e9), *q, rates=rates)), est.rates_drifting))
        return out
    for mode in MODES:
        for e, d in run(mode, 1.0, 0, 0):
            assert d == () and (e.valid or not e.status & Status.IMPLAUSIBLE), (mode, e.status)
    assert all(d == () for _, d in run("harmonic", 1.5, 4 * SPC, 0))
    out = run("state_space", 1.5, 4 * SPC, 10 * SPC)
    wrong = out[2 * SPC:4 * SPC]
    assert all(d == ("heave",) and not e.valid for e, d in wrong)
    assert {d for _, d in out[:4 * SPC]} <= {(), ("heave",)}
    back = out[14 * SPC:]
    assert all(d == () for _, d in back)
    assert all(e.valid for e, _ in back[ss.RES_WARM + 2:]), [int(e.status) for e, _ in back]


def test_state_space_rates_per_channel_coming_back_right_or_wrong():
    """Pitch rates 1.5x the true ones for 4 cycles, then none (NaN) for 4 while the heave
    rates stay given, then back: right, the estimates are valid again once the test has
    watched the channel move (what it learnt of the wrong ones is forgotten per channel);
    wrong, no estimate after their return is valid more than 5 % off (the channel is watched
    again from its first rate back, not taken as checked)."""
    clean = given_rates_run(SPC, "vel", 12)
    peak = max(abs(e.CL) for e in clean[-SPC:])
    for back in (1.0, 1.5):
        over = {}
        for i, t in enumerate(clean_times(12 * SPC)):
            r = kin(t, "vel")[1]
            scale = 1.5 if i < 4 * SPC else (math.nan if i < 8 * SPC else back)
            over[i] = dict(rates=(r[0], scale * r[1], 0.0))
        out = given_rates_run(SPC, "vel", 12, over=over)
        after = list(zip(out[8 * SPC:], clean[8 * SPC:]))
        assert not any(isinstance(a, RejectedSample) for a, _ in after)
        if back == 1.0:
            assert all(a.valid for a, _ in after[ss.RES_WARM + 2:]), \
                [int(a.status) for a, _ in after]
        else:
            off = [abs(a.CL - b.CL) / peak for a, b in after if a.valid]
            assert max(off, default=0.0) < 0.05, (len(off), max(off))


def test_state_space_accepted_glitch_with_given_rates_is_not_a_drift():
    """A pitch glitch small enough to pass the per-sample test (0.1 and 0.2 of the amplitude)
    with the rates given: its residual and its return's, of opposite signs, cancel in the
    drift sum, so nothing drifts and the estimates are valid again two samples on."""
    clean = given_rates_run(SPC, "vel", 10)
    i = 8 * SPC + 5
    for size in (0.1, 0.2):
        bad = {i: {"pitch": kin(i * DT)[0][1] + size * A0}}
        out = given_rates_run(SPC, "vel", 10, over=bad)
        assert all(a.valid for a in out[i + 2:]), (size, [int(a.status) for a in out[i:]])
        assert [a.valid for a in out[:i]] == [b.valid for b in clean[:i]]


@pytest.mark.parametrize("case", ["first_rate_back", "rates_gone"])
def test_state_space_refused_sample_leaves_the_rates_state_as_it_was(case):
    """A refused sample changes nothing (``push``'s contract), also of the given-rates test:
    a heave rate back after 2 cycles without, on a sample refused for its pitch glitch
    (0.5 of the amplitude: the positions miss the integral of the pitch rates), and a
    sample without rates refused for a heave glitch (10 amplitudes) in a stream with them,
    give the estimates, bit for bit, of the same run without that sample. Before, the first
    forgot the heave channel's state and the second made every channel's next rate a
    first (WARMING_UP for RES_WARM samples)."""
    i_bad = 4 * SPC + 3

    def samples(drop):
        for i, t in enumerate(clean_times(7 * SPC)):
            if drop and i == i_bad:
                continue
            q, r, _ = kin(t, "vel")
            if case == "first_rate_back" and 2 * SPC <= i < i_bad:
                r = (math.nan, r[1], r[2])
            if i == i_bad:
                if case == "first_rate_back":
                    q = (q[0], q[1] + 0.5 * A0, q[2])
                else:
                    q, r = (q[0] + 10 * H0, q[1], q[2]), (math.nan,) * 3
            yield i, Sample(round(t * 1e9), *q, rates=r)

    ref = {i: e for i, e in zip(
        (i for i, _ in samples(True)), feed(make("state_space"), [s for _, s in samples(True)]))}
    est = make("state_space")
    for i, s in samples(False):
        if i == i_bad:
            with pytest.raises(RejectedSample) as exc:
                est.push(s)
            assert exc.value.reason == "outlier"
            continue
        e, f = est.push(s), ref[i]
        assert (e.status, e.CL, e.CM, e.CT) == (f.status, f.CL, f.CM, f.CT) or \
            (not e.valid and not f.valid and e.status == f.status), (i, e.status, f.status)
    assert e.valid


def test_use_input_rates_false_estimates_them_from_the_positions():
    """use_input_rates=False: the rates and accelerations samples carry are ignored, so wrong
    ones (heave x1.5) give the estimates of the same samples without rates, valid, and
    nothing drifts; switched back on (a flow setting), they are used and flagged again."""
    est, ref = make("state_space", use_input_rates=False), make("state_space")
    for t in clean_times(6 * SPC):
        q, r, a = kin(t, "both")
        e = est.push(Sample(round(t * 1e9), *q, rates=(1.5 * r[0], r[1], r[2]), accels=a))
        f = ref.push(Sample(round(t * 1e9), *q))
        assert (e.status, e.CL, e.CM, e.CT) == (f.status, f.CL, f.CM, f.CT) or \
            (not e.valid and not f.valid)
    assert e.valid and est.rates_drifting == ()
    est.config = dataclasses.replace(est.config, use_input_rates=True)
    for t in clean_times(9 * SPC)[6 * SPC:]:
        q, r, a = kin(t, "both")
        e = est.push(Sample(round(t * 1e9), *q, rates=(1.5 * r[0], r[1], r[2]), accels=a))
    assert not e.valid and est.rates_drifting == ("heave",)


def test_state_space_rates_appearing_later_and_still_channels():
    """Rates given only from the 20th sample on (before: IndexError on every sample with a
    fixed gap limit, the running range was still empty); a still pitch channel with its rate
    given as 0 and a flicker of 1e-5 rad, or a move of 0.005 rad for one sample (a still
    channel's move is the linear test's: before, the return was refused twice and the
    estimator resynced, 65 samples lost); a creep of 1e-5 rad a cycle with the rate 0 (below
    the floor: not a drift)."""
    est = make("state_space", max_gap=100.0)
    for i, t in enumerate(clean_times(6 * SPC)):
        q, r, _ = kin(t, "vel")
        e = est.push(Sample(round(t * 1e9), *q, rates=r if i >= 20 else (math.nan,) * 3))
    assert e.valid
    clean = given_rates_run(SPC, "vel", 10, motion=lambda t: ((kin(t)[0][0], 0.0, 0.0),
                                                               (kin(t, "vel")[1][0], 0.0, 0.0)))
    i = 8 * SPC
    for over, creep in (({i: {"pitch": 1e-5}}, 0.0), ({i: {"pitch": 5e-3}}, 0.0),
                        (None, 1e-5 / PERIOD)):
        def motion(t, creep=creep):
            return (kin(t)[0][0], creep * t, 0.0), (kin(t, "vel")[1][0], 0.0, 0.0)
        out = given_rates_run(SPC, "vel", 10, over=over, motion=motion)
        assert not [e for e in out if isinstance(e, RejectedSample)], over
        assert [e.valid for e in out[i + 1:]] == [e.valid for e in clean[i + 1:]], over


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_state_space_position_noise_alone_is_not_a_drift_at_1000_a_cycle(seed):
    """1 % position noise with the right rates at 1000 samples a cycle, stamps uniform or in
    pairs 20 us apart: valid exactly where the same run without the drift test is. The clip
    of a large noise residual breaks the telescoping of the noise in the drift sum (its
    return, of the other sign and not clipped, is left over): noise alone drifted up to 4.6 x
    the residuals' roughness, under the factor 4 of before but not under 3 (with the factor
    3 and the cut not brought back, all three seeds fail). What the clip cuts now comes back
    with the next residual if that has the other sign."""
    n = 3 * 1000
    for times in ([i * PERIOD / 1000 for i in range(n)],
                  [(i - i % 2) * PERIOD / 1000 + (i % 2) * 20e-6 for i in range(n)]):
        got = given_rates_run(1000, "vel", 3, noise=0.01, seed=seed, times=times)
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(ss, "DRIFT_TOL", 1e300)
            ref = given_rates_run(1000, "vel", 3, noise=0.01, seed=seed, times=times)
        diff = [i for i, (a, b) in enumerate(zip(got, ref)) if a.valid != b.valid]
        assert not diff, (len(diff), diff[:3], times[1] - times[0])


@pytest.mark.parametrize("spc", [33, 100, 1000])
def test_state_space_wrong_given_rates_under_position_noise_are_implausible(spc):
    """1 % position noise, heave rates 0.9 x and 1.1 x the true ones (C_L about 13 % off):
    the drift must stand out of the noise's, DRIFT_FACTOR x the residuals' roughness. With 4
    (and the clip that broke the noise's telescoping) 20-37 % of the estimates stayed valid
    at 33 to 1000 a cycle (the mean over 8 seeds); now under 8 % over the seeds here (0.7-4 %
    in the mean over 8)."""
    n_cycles = 10 if spc < 1000 else 3
    n_clean, n_wrong = 0, {0.9: 0, 1.1: 0}
    for seed in range(4 if spc < 1000 else 2):
        clean = given_rates_run(spc, "vel", n_cycles, noise=0.01, seed=seed)
        n_clean += sum(e.valid for e in clean)
        assert sum(e.valid for e in clean) > 0.7 * len(clean), seed
        for scale in n_wrong:
            wrong = given_rates_run(spc, "vel", n_cycles, noise=0.01, scale=(scale, 1.0),
                                    seed=seed)
            n_wrong[scale] += sum(not isinstance(e, RejectedSample) and e.valid for e in wrong)
    assert all(n < 0.08 * n_clean for n in n_wrong.values()), (n_wrong, n_clean)


@pytest.mark.parametrize("spc", [33, 100, 1000])
def test_state_space_position_noise_with_given_rates_stays_out_of_the_wake(spc):
    """3 % position noise with the rates and accelerations given: the wake integrates the
    given rates, not the noisy displacement change. Heave noise moves no valid C_L by more
    than 1 % of the clean peak (the lift does not depend on the heave displacement) and pitch
    noise by no more than 5 % (its quasi-steady term). Before: heave noise 17 %, 35 % and
    75 % of the peak at 33, 100 and 1000 samples a cycle (this test's noise)."""
    n_cycles = 10 if spc == 33 else 3
    clean = given_rates_run(spc, "both", n_cycles)
    peak = max(abs(e.CL) for e in clean[-spc:])
    rng = np.random.default_rng(11)
    for field, amp, tol in (("heave", H0, 0.01), ("pitch", A0, 0.05)):
        times = [i * PERIOD / spc for i in range(n_cycles * spc)]
        noisy = {i: {field: kin(t)[0][0 if field == "heave" else 1]
                     + 0.03 * amp * rng.standard_normal()} for i, t in enumerate(times)}
        out = given_rates_run(spc, "both", n_cycles, over=noisy)
        off = [abs(a.CL - b.CL) for a, b in zip(out, clean)
               if not isinstance(a, RejectedSample) and a.valid and b.valid]
        assert len(off) > 0.5 * len(out) and max(off) < tol * peak, (field, max(off) / peak)
