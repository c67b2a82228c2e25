"""Per-sample cost and fault recovery of the streaming load estimator (prints figures,
asserts nothing).

Run: .venv/bin/python bench/bench_estimator.py
Case: rectangular AR 3, cbar 0.1 m, U 0.1 m/s, 32 stations, heave h0* = 0.2 + pitch 3 deg at
k = 0.4. Each figure is the best of 3 runs of N_TIMED samples in steady state (an untimed
warm-up of 3 cycles first), in microseconds per sample; the baseline, measured in the same
run, is a quasi-steady strip estimate per sample (numpy: Cl_j = 2 pi (alpha - hdot/U) at the
32 stations and CL their mean), so figures are also given as ratios to it. Derivatives, when
not given, come from the local-polynomial estimator (state_space.DERIV_*); "velocities" gives
the rates (a JointState) and estimates the accelerations from them; jitter is +-20 % of the
interval, values at the jittered stamps.

Recovery: the same motion (33 and 100 samples a cycle), one fault after 7 cycles; the figure is
the count of samples, and the chord lengths of travel, from the first good sample after the
fault until the estimates are valid for good (0: the fault cost nothing); the bounds are in
docs/estimation.md §5.4.

Warm-up: the harmonic mode's first 3 s from rest at 1 and 5 kHz, with its refit spacing before
a period is known as it is and as it was (every 8 samples), in the same run.
"""
import math
import time

from ullt_ros.estimation.estimator import RejectedSample, Sample

import numpy as np

from ullt_ros import Wing
from ullt_ros.estimation.estimator import EstimatorConfig, LoadEstimator
from ullt_ros.estimation.state_space import StateSpaceModel
from ullt_ros.core.transfer import TransferTable

TARGET_US = 20.0          # issue: <= 20 us per sample
N_TIMED = 6000            # samples per timed run (>= 5000)
REPEATS = 3
CHORD, U, K = 0.1, 0.1, 0.4
N_ST = 32


def kinematics(n, per_cycle, jitter=0.0, seed=0):
    om = 2 * U * K / CHORD
    dt = 2 * math.pi / om / per_cycle
    t = np.arange(n) * dt
    if jitter:
        t = t + np.random.default_rng(seed).uniform(-jitter, jitter, n) * dt
    h0, a0 = 0.2 * CHORD, math.radians(3)
    c, s = np.cos(om * t), np.sin(om * t)
    c2, s2 = np.cos(om * t + 1.0), np.sin(om * t + 1.0)
    h, a = h0 * c, a0 * c2
    rates = [(float(x), float(y), 0.0) for x, y in zip(-h0 * om * s, -a0 * om * s2)]
    accels = [(float(x), float(y), 0.0) for x, y in zip(-h0 * om * om * c, -a0 * om * om * c2)]
    return ([float(v) for v in t], [float(v) for v in h], [float(v) for v in a],
            [float(v) for v in h0 * -om * s], rates, accels)


def time_estimator(est, per_cycle, give_rates, jitter=0.0):
    """give_rates: True (rates and accelerations), "velocities" (rates only) or False."""
    warm = 3 * per_cycle
    t, h, a, _, r, acc = kinematics(warm + N_TIMED, per_cycle, jitter)
    r = r if give_rates else [None] * len(t)
    acc = acc if give_rates is True else [None] * len(t)
    best = math.inf
    for _ in range(REPEATS):
        est.reset()
        upd = est.update
        for i in range(warm):
            upd(t[i], h[i], a[i], 0.0, None, r[i], acc[i])
        t0 = time.perf_counter()
        for i in range(warm, warm + N_TIMED):
            upd(t[i], h[i], a[i], 0.0, None, r[i], acc[i])
        best = min(best, time.perf_counter() - t0)
    return 1e6 * best / N_TIMED


def time_baseline(per_cycle, stations):
    """Quasi-steady strip estimate per sample: numpy at 32 stations + CL mean."""
    t, h, a, hd, _, _ = kinematics(N_TIMED, per_cycle)
    ones = np.ones(stations.size)
    two_pi = 2 * math.pi
    best = math.inf
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        for i in range(N_TIMED):
            cl = two_pi * (a[i] - hd[i] / U) * ones
            CL = float(cl.mean())
        best = min(best, time.perf_counter() - t0)
    return 1e6 * best / N_TIMED, CL


def main():
    wing = Wing.rectangular(3.0, CHORD)
    cfg_h = EstimatorConfig(wing, speed=U, n_stations=N_ST, mode="harmonic")
    cfg_s = EstimatorConfig(wing, speed=U, n_stations=N_ST, mode="state_space")
    t0 = time.perf_counter()
    table = TransferTable.build(wing, k_max=cfg_s.k_max, n_k=cfg_s.n_k, stations=cfg_s.stations,
                                pivot=cfg_s.pivot, xm=cfg_s.xm, n_terms=cfg_s.n_terms)
    t_table = time.perf_counter() - t0
    t0 = time.perf_counter()
    model = StateSpaceModel.fit(table, cfg_s.n_lags)
    t_fit = time.perf_counter() - t0
    est_h = LoadEstimator(cfg_h, table=table)
    est_s = LoadEstimator(cfg_s, table=table, model=model)

    print("ullt_ros streaming estimator: rectangular AR 3, 32 stations, heave + pitch, k = 0.4")
    print(f"  TransferTable.build (200 k, 3 modes)   {1e3 * t_table:8.1f} ms")
    print(f"  StateSpaceModel.fit ({cfg_s.n_lags} lags)          {1e3 * t_fit:8.1f} ms")
    print(f"  fit_error (all outputs)                {model.fit_error:.3e}")
    print(f"  fit_error_CL                           {model.fit_error_CL:.3e}")
    print("  lag poles beta (reduced time)          "
          + " ".join(f"{b:.3g}" for b in model.beta))
    print()
    print(f"per-sample cost, best of {REPEATS} runs of {N_TIMED} samples "
          f"(target <= {TARGET_US:g} us/sample)")
    hdr = (f"{'case':<40} {'spc':>5} {'us/sample':>10} {'x baseline':>11} "
           f"{'max rate [Hz]':>14} {'target':>8}")
    print(hdr)
    print("-" * len(hdr))
    for spc in (100, 1000):
        base, _ = time_baseline(spc, table.stations)
        cases = [("quasi-steady strip baseline (numpy)", base),
                 ("harmonic", time_estimator(est_h, spc, False)),
                 ("harmonic, jittered stamps", time_estimator(est_h, spc, False, jitter=0.2)),
                 ("state_space, rates given", time_estimator(est_s, spc, True)),
                 ("state_space, velocities", time_estimator(est_s, spc, "velocities")),
                 ("state_space, velocities, jittered",
                  time_estimator(est_s, spc, "velocities", jitter=0.2)),
                 ("state_space, rates estimated", time_estimator(est_s, spc, False)),
                 ("state_space, rates est., jittered stamps",
                  time_estimator(est_s, spc, False, jitter=0.2))]
        for name, us in cases:
            ok = "ok" if us <= TARGET_US else "MISSED"
            print(f"{name:<40} {spc:>5} {us:10.2f} {us / base:11.2f} {1e6 / us:14.0f} "
                  f"{'<=' + format(TARGET_US, 'g'):>5} {ok}")
        print()
    worst_case(wing)
    warm_up(wing)
    recovery_table(cfg_h, cfg_s, table, model)


# -- the worst sample: the harmonic mode's refits ----------------------------------------------
def worst_case(wing, rates=(1000.0, 2000.0), seconds=20.0):
    """Per-sample time distribution of the harmonic mode (the default) at the node bench's
    case (heave h0* 0.5 at k 0.4, U = 1 m/s: 785 samples a cycle at 1 kHz), each sample timed
    alone after 10 s of warm-up: the median is the sample path, the top the window refit that
    every refit interval's sample pays (what holds up the samples behind it in a node)."""
    print(f"harmonic mode, each sample timed alone ({seconds:g} s of samples after 10 s; U 1 m/s, "
          f"heave h0* 0.5, k 0.4)")
    print(f"{'rate [Hz]':>10} {'spc':>6} {'p50 us':>8} {'p99 us':>8} {'p99.9 us':>9} "
          f"{'max us':>8} {'samples over 300 us':>20}")
    u, k = 1.0, 0.4
    w = 2 * k * u / CHORD
    for rate in rates:
        est = LoadEstimator(EstimatorConfig(wing, speed=u, n_stations=N_ST, mode="harmonic"))
        n_warm, n = int(10 * rate), int(seconds * rate)
        upd = est.update
        for i in range(n_warm):
            upd(i / rate, 0.05 * math.cos(w * i / rate))
        dt = np.empty(n)
        clock = time.perf_counter_ns
        for j in range(n):
            i = n_warm + j
            t = i / rate
            h = 0.05 * math.cos(w * t)
            c0 = clock()
            upd(t, h)
            dt[j] = clock() - c0
        dt *= 1e-3
        p50, p99, p999 = np.percentile(dt, (50, 99, 99.9))
        print(f"{rate:10.0f} {2 * math.pi / w * rate:6.0f} {p50:8.1f} {p99:8.1f} {p999:9.1f} "
              f"{dt.max():8.1f} {int((dt > 300).sum()):>20d}")
    print()


# -- the warm-up: refits before a period is known --------------------------------------------
def warm_up(wing, rates=(1000.0, 5000.0), seconds=3.0):
    """The harmonic mode's first ``seconds`` of samples from rest (warm-up and lock), at the
    node bench's case, with the refit spacing before a period is known as it is (1/32 of the
    buffer, ``harmonic.WAITING_REFIT_DIVISOR``) and as it was (every 8 samples), in the same
    run: the CPU time, its share of a core, the first valid estimate and the worst sample."""
    from ullt_ros.estimation import harmonic
    print(f"harmonic mode, the first {seconds:g} s from rest (U 1 m/s, heave h0* 0.5, k 0.4): "
          f"refits before a period is known every 1/{harmonic.WAITING_REFIT_DIVISOR} of the "
          f"buffer, against every 8 samples (as before)")
    print(f"{'rate [Hz]':>10} {'spacing':>10} {'CPU s':>7} {'core %':>7} {'first valid':>12} "
          f"{'worst ms':>9} {'CPU ratio':>10}")
    u, k = 1.0, 0.4
    w = 2 * k * u / CHORD
    divisor = harmonic.WAITING_REFIT_DIVISOR
    try:
        for rate in rates:
            cpu = {}
            for label, d in (("every 8", 10**12), (f"1/{divisor}", divisor)):
                harmonic.WAITING_REFIT_DIVISOR = d
                est = LoadEstimator(EstimatorConfig(wing, speed=u, n_stations=N_ST,
                                                    mode="harmonic"))
                first, worst = None, 0.0
                clock = time.perf_counter
                t_all = clock()
                for i in range(int(seconds * rate)):
                    t = i / rate
                    c0 = clock()
                    e = est.update(t, 0.05 * math.cos(w * t))
                    worst = max(worst, clock() - c0)
                    if first is None and e.valid:
                        first = i
                cpu[label] = clock() - t_all
                ratio = cpu[label] / cpu["every 8"]
                print(f"{rate:10.0f} {label:>10} {cpu[label]:7.2f} "
                      f"{cpu[label] / seconds:7.0%} {str(first):>12} {worst * 1e3:9.2f} "
                      f"{ratio:10.2f}")
    finally:
        harmonic.WAITING_REFIT_DIVISOR = divisor
    print()


# -- recovery after faults -------------------------------------------------------------------
FAULT_CYCLE = 7
RECOVERY_CYCLES = 16


def _clean(i, dt, spc):
    om = 2 * U * K / CHORD
    t = i * dt
    return t, 0.2 * CHORD * math.cos(om * t), math.radians(3) * math.cos(om * t + 1.0)


def _faults(spc):
    """(fault slot i0, dt, {fault name: f(i, t, heave, pitch) -> [(Sample, good)]}): the
    samples pushed for slot i; good marks the samples of the motion's own timeline."""
    i0 = FAULT_CYCLE * spc
    dt = 2 * math.pi / (2 * U * K / CHORD) / spc

    def s(stamp, h, a, **kw):
        return Sample(round(stamp * 1e9), h, a, 0.0, **kw)

    def extra(build):                       # one bad sample inserted before slot i0's
        return lambda i, t, h, a: ([(build(t, h, a), False)] if i == i0 else []) + \
            [(s(t, h, a), True)]

    def replace(build):                     # slot i0's sample replaced by a bad one
        return lambda i, t, h, a: [(build(t, h, a), False) if i == i0 else (s(t, h, a), True)]

    def shifted(shift):                     # the timeline from slot i0 on moves by shift
        return lambda i, t, h, a: [(s(t + (shift if i >= i0 else 0.0), h, a), True)]
    return i0, dt, {
        "heave 1e300 (rejected)": extra(lambda t, h, a: s(t, 1e300, a)),
        "rates 1e300 (rejected)": extra(lambda t, h, a: s(t, h, a, rates=(1e300, 0, 0))),
        "NaN pitch (rejected)": extra(lambda t, h, a: s(t, h, math.nan)),
        "speed 1e6 (rejected)": extra(lambda t, h, a: s(t, h, a, speed=1e6)),
        "heave glitch 0.5 m (25x)": replace(lambda t, h, a: s(t, 0.5, a)),
        "heave glitch 10x": replace(lambda t, h, a: s(t, 10 * 0.2 * CHORD, a)),
        "pitch glitch 10x": replace(lambda t, h, a: s(t, h, 10 * math.radians(3))),
        "one stamp +1e6 s": extra(lambda t, h, a: s(t + 1e6, h, a)),
        "one stamp -1e3 s": extra(lambda t, h, a: s(t - 1e3, h, a)),
        "clock back 1e3 s (persistent)": shifted(-1e3),
        "clock ahead 1e6 s (persistent)": shifted(1e6),
        "pause 10 s": shifted(10.0),
        "pause 30 samples": shifted(30 * dt),
        "heave jumps +5 chords (real)":
            lambda i, t, h, a: [(s(t, h + (5 * CHORD if i >= i0 else 0.0), a), True)],
        "speed 1e-9 for 20 samples":
            lambda i, t, h, a: [(s(t, h, a, speed=1e-9 if i0 <= i < i0 + 20 else None),
                                 not i0 <= i < i0 + 20)],
    }


def recovery(cfg, table, model, spc, fault):
    """(samples, chords) from the first good sample at or after the fault slot until the
    estimates are valid for good (to the end of the run); None if they never are."""
    est = LoadEstimator(cfg, table=table, model=model)
    i0, dt, faults = _faults(spc)
    build = faults[fault]
    t_first, first_ok, n = None, None, 0
    for i in range(RECOVERY_CYCLES * spc):
        t, h, a = _clean(i, dt, spc)
        for smp, good in build(i, t, h, a):
            try:
                e = est.push(smp)
            except RejectedSample:
                e = None
            if i < i0 or (t_first is None and not good):
                continue
            if t_first is None:
                t_first = smp.stamp_ns * 1e-9
            if e is not None and e.valid:
                if first_ok is None:
                    first_ok = (n, (e.t - t_first) * U / CHORD)
            elif good:
                first_ok = None                     # not yet valid for good
            n += 1
    return first_ok


def recovery_table(cfg_h, cfg_s, table, model):
    print("recovery after one fault, 7 cycles in: samples / chords of travel from the first "
          "good sample until valid for good")
    hdr = f"{'fault':<34}" + "".join(f"{m + ' ' + str(spc) + ' spc':>22}"
                                      for m in ("harmonic", "state_space") for spc in (33, 100))
    print(hdr)
    print("-" * len(hdr))
    for fault in _faults(33)[2]:
        row = f"{fault:<34}"
        for cfg, mod in ((cfg_h, None), (cfg_s, model)):
            for spc in (33, 100):
                r = recovery(cfg, table, mod, spc, fault)
                row += f"{'never':>22}" if r is None else f"{r[0]:>12d} / {r[1]:6.1f} ch"
        print(row)
    print()


if __name__ == "__main__":
    main()
