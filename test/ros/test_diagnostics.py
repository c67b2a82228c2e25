"""The /diagnostics status of loads_node, from the pure builder (no DDS): it reports the last
window and clears when the cause is gone."""
from __future__ import annotations

from collections import Counter

import numpy as np

from ullt_ros.ros.diagnostics import ERROR, OK, STALE, WARN, Window, build_status


def _window(prev, now, **kw):
    base = dict(seconds=1.0, counts=Counter(now), previous=Counter(prev), last_status=0,
                mode="state_space", locked=True)
    base.update(kw)
    return Window(**base)


def test_ok_when_valid_estimates_flow():
    level, msg, kv = build_status(_window({}, {"received": 1000, "published": 1000}))
    assert (level, msg) == (OK, "valid")
    assert kv["input_rate_hz"] == "1000.0" and kv["valid_in_window"] == "1000"


def test_a_rejection_warns_in_its_window_and_clears_in_the_next():
    c1 = {"received": 1000, "published": 999, "rejected": 1, "rejected_non_finite": 1}
    level, msg, _ = build_status(_window({}, c1))
    assert level == WARN and "rejected non_finite 1" in msg
    c2 = dict(c1, received=2000, published=1999)
    level, msg, _ = build_status(_window(c1, c2))
    assert (level, msg) == (OK, "valid")


def test_error_when_input_arrives_but_nothing_valid_is_published():
    c = {"received": 500, "published": 500, "published_invalid_values": 500}
    level, msg, _ = build_status(_window({}, c, last_status=2))      # frequency out of range
    assert level == ERROR and "no valid estimate" in msg
    # warming up is on the way to valid: a warning, not an error
    level, msg, _ = build_status(_window({}, c, last_status=1))
    assert level == WARN


def test_estimator_failures_are_an_error_although_answered_as_rebuilding():
    """An exception in the estimator is answered with MODEL_REBUILDING (no values): a
    transient status, but nothing will mend it: ERROR (before: WARN)."""
    c = {"received": 100, "published": 100, "published_invalid_values": 100,
         "rejected": 100, "rejected_estimator_error": 100}
    level, msg, _ = build_status(_window({}, c, last_status=16))
    assert level == ERROR and "the estimator failed on 100 samples" in msg
    level, _, _ = build_status(_window(c, dict(c, received=200, published=200,
                                               published_invalid_values=200), last_status=16))
    assert level == WARN                         # no failure in this window: rebuilding


def test_stale_without_input_and_build_errors_win():
    assert build_status(_window({}, {}))[0] == STALE
    level, msg, _ = build_status(_window({}, {}, build_error="model build failed: x"))
    assert level == ERROR and "model build failed" in msg


def test_two_publishers_and_missing_clock_are_named():
    c = {"received": 100, "published": 100}
    level, msg, kv = build_status(_window({}, c, publishers={"/loads_node/kinematics": 2},
                                          waiting_for_clock=True))
    assert level == WARN
    assert "2 publishers on /loads_node/kinematics" in msg and "/clock" in msg
    assert kv["publishers /loads_node/kinematics"] == "2"


def test_latency_percentiles():
    c = {"received": 100, "published": 100}
    _, _, kv = build_status(_window({}, c, latencies_ms=np.arange(1.0, 101.0)))
    assert float(kv["latency_p50_ms"]) == 50.5 and float(kv["latency_p99_ms"]) > 99


def test_given_rates_that_drift_from_the_positions_are_named():
    """The estimator's rates_drifting (state space: positions that do not integrate to the
    given rates) is named with the channel, beside the error of no valid estimate."""
    c = {"received": 100, "published": 100, "published_invalid_values": 100}
    level, msg, kv = build_status(_window({}, c, last_status=64, rates_drifting=("heave",)))
    assert level == ERROR and "no valid estimate" in msg
    assert "integral of the given heave rate:" in msg and kv["rates_drifting"] == "heave"
    _, msg, kv = build_status(_window({}, c, last_status=64,
                                      rates_drifting=("heave", "pitch")))
    assert "given heave and pitch rates:" in msg and kv["rates_drifting"] == "heave,pitch"
    _, msg, kv = build_status(_window({}, {"received": 100, "published": 100}))
    assert "integral" not in msg and kv["rates_drifting"] == "none"
    # the estimator's last state, with no input since: STALE, not a drift
    level, msg, kv = build_status(_window(c, c, rates_drifting=("heave",)))
    assert level == STALE and "integral" not in msg and kv["rates_drifting"] == "none"
