"""Kinematics streams shared by the tests of the block path (estimation and encoding)."""
from __future__ import annotations

import math

import numpy as np

from ullt_ros.estimation.sample import Sample

U, CHORD = 0.1, 0.1
NAN3 = (math.nan,) * 3


def faulty_stream(n=2600, per=100, seed=3, slow=False):
    """Heave + pitch at k ~ 0.4, ``per`` samples a period with jitter, and faults: a spike,
    NaN, a repeated and an out-of-order stamp, a forward stamp glitch, a speed outlier, a
    real speed change, a sample about another pitch axis, rates out of bounds, a frequency
    change, a pause that resynchronises; ``slow``: also a stretch of samples 1600-1619 below
    the estimator's minimum speed (flow too slow)."""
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
        if slow and i == 1600:
            speed = 5e-4                               # below min_speed ...
        if slow and i == 1620:
            speed = 0.12                               # ... and back
        ph = omega * t
        s = dict(stamp_ns=t0 + round(t * 1e9), heave=0.02 * math.cos(ph),
                 pitch=0.05 * math.sin(ph), flap=0.0, speed=speed,
                 rates=(-0.02 * omega * math.sin(ph), math.nan, math.nan), accels=NAN3,
                 pivot=math.nan, frame_id="wing")
        if slow and 1600 <= i < 1620:
            s["rates"] = NAN3                          # (none given: they would be implausible)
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
