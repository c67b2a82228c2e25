"""What wrong given rates do to the state-space estimates (prints figures, asserts nothing).

Run: .venv/bin/python bench/bench_given_rates.py [--k 0.4 0.1] [--spc 33 100]
Case (the robustness tests' case): rectangular AR 3, chord 0.1 m, U 0.5 m/s, heave 0.5 chord
and pitch 5 deg (phase 1 rad), 10 cycles (3 at 1000 samples a cycle), the rates given
(``vel``) or the rates and accelerations (``both``). Each fault changes the given rates only;
the positions are exact. A row gives, per fault, the estimates left valid (of those valid in
the clean run) and the worst of them, |C_L - clean C_L| in % of the clean C_L peak: a valid
estimate that far off is what the positions-against-rates test (docs/estimation.md §5.3) is
there to prevent. The "drift 1e300" rows are the same with the drift tolerance at 1e300 (the
per-sample test and the warm-up still on). The "noise" rows add Gaussian position noise of 1 %
of each amplitude (seeds 0 to --seeds - 1, cells summed over them; the clean run has the same
noise, so a cell is what the rates' error adds to it), the "bursts" rows also stamp the
samples in pairs 20 us apart (values at the stamps, one pair every two sample intervals).
"""
import argparse
import math

import numpy as np

from ullt_ros import Wing
from ullt_ros.core.transfer import TransferTable
from ullt_ros.estimation import state_space as ss
from ullt_ros.estimation.estimator import (EstimatorConfig, LoadEstimator, RejectedSample,
                                           Sample)
from ullt_ros.estimation.state_space import StateSpaceModel

CHORD, U, H0, A0, PHASE = 0.1, 0.5, 0.05, math.radians(5.0), 1.0
#: fault: (heave rate scale, pitch rate scale, bias x peak rate, shift in samples, backward
#: difference of the positions instead of the rates)
FAULTS = {"heave x0.9": (0.9, 1, 0, 0, False), "heave x1.1": (1.1, 1, 0, 0, False),
          "heave x0.95": (0.95, 1, 0, 0, False),
          "heave x1.5": (1.5, 1, 0, 0, False), "sign": (-1, -1, 0, 0, False),
          "pitch deg/s": (1, 180 / math.pi, 0, 0, False), "bias 5 %": (1, 1, 0.05, 0, False),
          "1/2 step early": (1, 1, 0, 0.5, False), "1 step late": (1, 1, 0, -1.0, False),
          "backward diff.": (1, 1, 0, 0, True)}


def motion(t, omega):
    c1, s1 = math.cos(omega * t), math.sin(omega * t)
    c2, s2 = math.cos(omega * t + PHASE), math.sin(omega * t + PHASE)
    return ((H0 * c1, A0 * c2, 0.0), (-H0 * omega * s1, -A0 * omega * s2, 0.0),
            (-H0 * omega ** 2 * c1, -A0 * omega ** 2 * c2, 0.0))


def run(parts, k, spc, give, fault=None, noise=0.0, bursts=False, seed=7):
    wing, table, model = parts
    omega = 2 * U * k / CHORD
    dt = 2 * math.pi / omega / spc
    est = LoadEstimator(EstimatorConfig(wing, speed=U, mode="state_space"), table=table,
                        model=model)
    sh, sp, bias, shift, backward = fault or (1, 1, 0, 0, False)
    rng = np.random.default_rng(seed)
    out, prev = [], (-dt, motion(-dt, omega)[0])
    for i in range((3 if spc >= 1000 else 10) * spc):
        t = (i - i % 2) * dt + (i % 2) * 20e-6 if bursts else i * dt
        q = motion(t, omega)[0]
        n_h, n_a = noise * rng.standard_normal(2)
        q = (q[0] + n_h * H0, q[1] + n_a * A0, 0.0)
        _, r, a = motion(t + shift * dt, omega)
        if backward:                             # (of the positions as given)
            r = tuple((x - y) / (t - prev[0]) for x, y in zip(q, prev[1]))
        prev = (t, q)
        r = (r[0] * sh + bias * H0 * omega, r[1] * sp + bias * A0 * omega, 0.0)
        try:
            out.append(est.push(Sample(round(t * 1e9), *q, rates=r,
                                       accels=a if give == "both" else None)))
        except RejectedSample:
            out.append(None)
    return out


def row(parts, k, spc, give, seeds=(7,), **kw):
    n_clean, n_off, worst = 0, [0] * len(FAULTS), [0.0] * len(FAULTS)
    for seed in seeds:
        clean = run(parts, k, spc, give, seed=seed, **kw)
        peak = max(abs(e.CL) for e in clean[-spc:] if e is not None)
        n_clean += sum(e is not None and e.valid for e in clean)
        for j, fault in enumerate(FAULTS.values()):
            out = run(parts, k, spc, give, fault, seed=seed, **kw)
            off = [abs(a.CL - b.CL) / peak for a, b in zip(out, clean)
                   if a is not None and b is not None and a.valid and b.valid]
            n_off[j] += len(off)
            worst[j] = max(worst[j], max(off, default=0.0))
    return [f"{n:5d}/{n_clean:<5d}{100 * w:5.1f}%" for n, w in zip(n_off, worst)]


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--k", type=float, nargs="+", default=[0.4, 0.1])
    p.add_argument("--spc", type=int, nargs="+", default=[20, 33, 100, 1000])
    p.add_argument("--seeds", type=int, default=4, help="noise seeds of the noise rows")
    args = p.parse_args()
    wing = Wing.rectangular(3, CHORD)
    table = TransferTable.build(wing, stations=EstimatorConfig(wing).stations)
    parts = (wing, table, StateSpaceModel.fit(table, EstimatorConfig(wing).n_lags))
    print(__doc__.split("\n\n")[0])
    print("cells: estimates left valid / valid in the clean run, worst |dC_L| of them "
          "(% of the clean peak)")
    print(f"{'k':>5s} {'spc':>5s} {'given':>5s} " + " ".join(f"{n:>17s}" for n in FAULTS))
    for k in args.k:
        for spc in args.spc:
            for give in ("vel", "both"):
                print(f"{k:5.2f} {spc:5d} {give:>5s} " + " ".join(row(parts, k, spc, give)),
                      flush=True)
    seeds = tuple(range(args.seeds))
    for name, kw in (("noise", dict(noise=0.01)), ("bursts", dict(noise=0.01, bursts=True))):
        print(f"{name} (position noise 1 % of the amplitude, seeds 0-{seeds[-1]} summed), "
              "k 0.4, vel:")
        for spc in args.spc:
            print(f"{0.4:5.2f} {spc:5d} {'vel':>5s} "
                  + " ".join(row(parts, 0.4, spc, "vel", seeds=seeds, **kw)), flush=True)
    tol = ss.DRIFT_TOL
    ss.DRIFT_TOL = 1e300
    try:
        print("drift 1e300 (the drift tolerance off), k 0.4, vel:")
        for spc in args.spc:
            print(f"{0.4:5.2f} {spc:5d} {'vel':>5s} " + " ".join(row(parts, 0.4, spc, "vel")),
                  flush=True)
    finally:
        ss.DRIFT_TOL = tol


if __name__ == "__main__":
    main()
