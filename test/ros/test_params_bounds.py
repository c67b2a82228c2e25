"""The plausibility bounds are node parameters: defaults are the estimator's, values reach it."""
from __future__ import annotations

import math
from dataclasses import fields

import pytest

from ullt_ros.estimation.estimator import EstimatorConfig, LoadEstimator
from ullt_ros.estimation.sample import RejectedSample, Sample
from ullt_ros.ros import params as P

BOUNDS = ("max_heave_chords", "max_heave_spans", "max_pitch", "max_flap", "max_heave_rate",
          "max_pitch_rate", "max_reduced_frequency", "max_speed")


def test_defaults_are_the_estimators():
    cfg = P.estimator_config(P.defaults())
    ref = {f.name: f.default for f in fields(EstimatorConfig)}
    for name in BOUNDS:
        assert getattr(cfg, name) == ref[name], name
    assert cfg.max_gap is None                      # 0 = adaptive


def test_values_reach_the_estimator():
    values = dict(P.defaults(), max_pitch=0.1, max_gap=0.25, max_speed=5.0)
    cfg = P.estimator_config(values)
    assert (cfg.max_pitch, cfg.max_gap, cfg.max_speed) == (0.1, 0.25, 5.0)
    est = LoadEstimator(cfg)
    est.push(Sample(0, pitch=0.05, speed=1.0))
    with pytest.raises(RejectedSample) as exc:
        est.push(Sample(1_000_000, pitch=0.2, speed=1.0))     # within the default pi/2
    assert exc.value.reason == "implausible"
    with pytest.raises(RejectedSample):
        est.push(Sample(2_000_000, pitch=0.0, speed=6.0))
    ok = LoadEstimator(P.estimator_config(P.defaults()))
    ok.push(Sample(0, pitch=0.05, speed=1.0))
    ok.push(Sample(1_000_000, pitch=0.2, speed=1.0))          # accepted by the defaults


@pytest.mark.parametrize("name", BOUNDS + ("max_gap",))
def test_bounds_are_declared_with_ranges_and_rebuild(name):
    p = P.BY_NAME[name]
    assert p.lo is not None and p.hi is not None and p.lo <= p.default <= p.hi
    assert p.rebuild and math.isfinite(p.hi)
