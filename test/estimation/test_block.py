"""``LoadEstimator.push_block`` against ``push``: for streams with every kind of fault, the
block path gives, row for row and bit for bit, what ``push`` of each sample in turn gives,
leaves the same state after every block, and does most of it as arrays (the point of it)."""
from dataclasses import replace

import numpy as np
import pytest

from ullt_ros import Wing
from ullt_ros.estimation.block import ESTIMATE_SCALARS, ESTIMATE_SPANS, EstimateBlock, SampleBlock
from ullt_ros.estimation.estimator import EstimatorConfig, LoadEstimator, RejectedSample
from ullt_ros.estimation.harmonic import HarmonicTracker
from ullt_ros.estimation.outputs import Status
from ullt_ros.estimation.sample import Sample
from support.streams import CHORD, U, faulty_stream

CHANGE_AT = 1500                       # a mid-stream change of the flow settings


def bits(a):
    a = np.ascontiguousarray(a)
    return a.view(np.int64) if a.dtype == np.float64 else a


def state(est):
    """The estimator's and its tracker's bookkeeping, comparable bit for bit."""
    s = {k: getattr(est, k) for k in ("_t0_ns", "_last_ns", "_last_U", "_pending",
                                      "_interval_sum", "_interval_max", "_speed_jumps",
                                      "_resyncing")}
    s["_intervals"] = list(est._intervals)
    st = est._strategy
    if isinstance(st, HarmonicTracker):
        n = st._n
        s.update(n=n, since=st._since_fit, every=st._refit_every, fitted=st.fitted,
                 t=bits(st._t[:n]).tolist(), q=bits(st._q[:n]).tolist(),
                 u=bits(st._u[:n]).tolist(), status=st._status, omega=st._omega)
    return s


def cuts(n, rng):
    """Block boundaries: random sizes, one at CHANGE_AT."""
    out, i = [0], 0
    while i < n:
        i = min(n, i + int(rng.choice([1, 2, 7, 64, 333, 1024])))
        if out[-1] < CHANGE_AT < i:
            out.append(CHANGE_AT)
        out.append(i)
    return out


CONFIGS = {
    "default": {},
    "lesp_limited": dict(lesp_limited_suction=True, lesp_critical=0.05),    # LEV flags set
    "max_gap": dict(max_gap=30.0),
    "no_rates": dict(use_input_rates=False),
    "thinned": dict(max_window_samples=150),      # a buffer that fills and is thinned
    "tight_outputs": {},                          # a tight LESP bound: IMPLAUSIBLE rows
    "state_space": dict(mode="state_space"),
}


@pytest.mark.parametrize("keep_samples", [False, True])
@pytest.mark.parametrize("name", CONFIGS)
def test_push_block_is_push_bit_for_bit(name, keep_samples):
    cfg = EstimatorConfig(Wing.rectangular(3, CHORD), speed=U, n_stations=8, **CONFIGS[name])
    a = LoadEstimator(cfg)
    b = LoadEstimator(cfg, table=a.table, model=a.model)

    def tighten():
        if name == "tight_outputs":                # |LESP| above 0.12 (its peak: 0.14) is
            for e in (a, b):                       # beyond its bound: IMPLAUSIBLE rows
                e._out_bound = e._out_bound.copy()
                e._out_bound[2 + 2 * e.n_st:] = 0.12
    tighten()
    samples = faulty_stream(slow=True)
    ref = EstimateBlock.empty(len(samples), a.n_st)
    got = EstimateBlock.empty(len(samples), a.n_st)
    c = cuts(len(samples), np.random.default_rng(0))
    fast = 0
    for i, j in zip(c[:-1], c[1:]):
        if i == CHANGE_AT:                         # new flow settings, in both
            for e in (a, b):
                e.config = replace(e.config, density=998.0, speed=0.11)
            tighten()
        for k in range(i, j):
            try:
                ref.put(k, a.push(samples[k]))
            except RejectedSample as exc:
                ref.reject(k, exc.reason)
        blk = SampleBlock.of(samples[i:j])
        if not keep_samples:
            blk.samples = None                     # the rows, not the Sample objects
        g = b.push_block(blk)
        fast += g.vectorized
        for col in ("stamp_ns", "status", "lev_warning", "lev_flags", "accepted",
                    "has_amplitude"):
            getattr(got, col)[i:j] = getattr(g, col)
        for col in ESTIMATE_SCALARS + ESTIMATE_SPANS:
            getattr(got, col)[i:j] = getattr(g, col)
        got.reasons.update({i + r: why for r, why in g.reasons.items()})
        assert state(b) == state(a), (i, j)        # the same state after every block
    for col in ("stamp_ns", "status", "lev_warning", "lev_flags", "accepted", "has_amplitude"):
        assert np.array_equal(getattr(got, col), getattr(ref, col)), col
    for col in ESTIMATE_SCALARS + ESTIMATE_SPANS:
        assert np.array_equal(bits(getattr(got, col)), bits(getattr(ref, col))), col
    assert got.reasons == ref.reasons
    expected = {"non_finite", "outlier", "repeated_stamp", "out_of_order"}
    if CONFIGS[name].get("use_input_rates", True):
        expected.add("implausible")            # (the rate out of bounds)
    assert expected <= set(ref.reasons.values())
    status = ref.status[ref.accepted]
    assert np.any(status & int(Status.SPEED_TOO_LOW))
    valid = int((status == 0).sum())
    assert valid > len(samples) // 3           # the stream is mostly valid estimates
    if name == "state_space":
        assert fast == 0                       # (no array path: every row through push)
        return
    # most rows evaluated as arrays, warm-up and relock (no fit in use) included
    assert fast > max(0.7 * len(samples), valid), (fast, valid)
    if name == "lesp_limited":
        assert ref.lev_warning.sum() > 100 and np.nanmax(ref.CT_loss) > 0
    if name == "tight_outputs":
        assert np.count_nonzero(status == int(Status.IMPLAUSIBLE)) > 100


def test_sample_block_keeps_its_samples():
    samples = faulty_stream(n=20)
    blk = SampleBlock.of(samples)
    assert len(blk) == 20 and blk.sample(3) is samples[3]
    assert blk.select([3, 5]).sample(1) is samples[5]
    blk.samples = None
    s = blk.sample(3)
    assert (s.stamp_ns, s.heave, s.pitch, s.frame_id) == (samples[3].stamp_ns, samples[3].heave,
                                                          samples[3].pitch, "wing")
    with pytest.raises(ValueError):
        SampleBlock.of([samples[0], Sample(1, frame_id="other")])


def test_refused_rows_are_marked_not_valid():
    cfg = EstimatorConfig(Wing.rectangular(3, CHORD), speed=U, n_stations=8)
    est = LoadEstimator(cfg)
    s = faulty_stream(n=1250)
    got = est.push_block(SampleBlock.of(s))
    refused = ~got.accepted
    assert refused.sum() >= 4 and (got.status[refused] == -1).all()
    assert np.isnan(got.CL[refused]).all()
