"""LoadShedder: a callback that keeps up is never decimated; one saturated for longer than
``max_behind`` is, more while it stays saturated (a smaller share kept), and less again once
it has room; a short stall, or a sender whose samples arrive late while the callback is
idle, is not a reason."""
from __future__ import annotations

import math

from ullt_ros.estimation.shedding import LoadShedder


def run(shed: LoadShedder, seconds: float, period: float, cost: float, t: float = 0.0,
        lag=lambda t: 0.001) -> tuple[float, int, int]:
    """Feed callbacks of ``cost`` s every ``period`` s (back to back when cost >= period);
    returns (end time, samples admitted, samples skipped)."""
    admitted = skipped = 0
    end = t + seconds
    while t < end:
        if shed.admit():
            admitted += 1
            busy = cost
        else:
            skipped += 1
            busy = cost * 0.05                   # a skipped sample is only recorded
        shed.done(t, t + busy, lag(t))
        t = max(t + period, t + busy + 2e-5)     # the executor's overhead between events
    return t, admitted, skipped


def test_a_callback_with_room_is_never_decimated():
    shed = LoadShedder()
    _, admitted, skipped = run(shed, 30.0, 1e-3, 0.5e-3)
    assert skipped == 0 and shed.kept == 1.0 and admitted > 29_000
    assert 0.4 < shed.busy < 0.6


def test_saturation_longer_than_max_behind_decimates_then_recovers():
    shed = LoadShedder(max_behind=1.0)
    t, _, skipped = run(shed, 0.9, 1e-3, 1.5e-3)        # saturated, but not for long enough
    assert skipped == 0 and shed.kept == 1.0
    t, admitted, skipped = run(shed, 5.0, 1e-3, 1.5e-3, t)
    assert skipped > 0 and shed.kept < 1.0
    # what is processed fits: the callback's busy share drops below saturation
    assert shed.busy < shed.busy_high
    t, _, _ = run(shed, 10.0, 1e-3, 0.3e-3, t)          # the load goes: every sample again
    assert shed.kept == 1.0
    _, _, skipped = run(shed, 2.0, 1e-3, 0.3e-3, t)
    assert skipped == 0


def test_the_step_grows_with_the_overload():
    light, heavy = LoadShedder(), LoadShedder()
    run(light, 6.0, 1e-3, 1.5e-3)
    run(heavy, 6.0, 1e-3, 6e-3)
    assert heavy.min_kept <= heavy.kept < light.kept < 1.0


def test_a_short_stall_is_not_shed():
    shed = LoadShedder(max_behind=1.0)
    t, _, _ = run(shed, 2.0, 1e-3, 0.4e-3)
    t, _, skipped = run(shed, 0.3, 1e-3, 2e-3, t)       # 0.3 s behind, then room again
    t, _, skipped2 = run(shed, 3.0, 1e-3, 0.4e-3, t)
    assert skipped == skipped2 == 0 and shed.kept == 1.0


def test_waiting_samples_with_a_busy_callback_count_as_saturation():
    # other processes take the CPU: gaps between callbacks look idle (busy ~0.75) but the
    # samples wait longer and longer before their callback
    shed = LoadShedder(max_behind=1.0)
    _, _, skipped = run(shed, 4.0, 1e-3, 0.75e-3, lag=lambda t: 0.001 + 0.1 * t)
    assert skipped > 0
    # the same callback with samples that do not wait is below saturation: nothing skipped
    _, _, none = run(LoadShedder(max_behind=1.0), 4.0, 1e-3, 0.75e-3)
    assert none == 0


def test_a_late_sender_with_an_idle_callback_is_not_shed():
    # the sender's samples are already 0.2 s old when they arrive (after a start with fresh
    # ones); the callback is idle: nothing here to shed
    shed = LoadShedder(max_behind=1.0)
    _, _, skipped = run(shed, 6.0, 1e-3, 0.2e-3, lag=lambda t: 0.001 if t < 1 else 0.2)
    assert skipped == 0 and shed.kept == 1.0


def test_unknown_lag_is_ignored():
    shed = LoadShedder()
    _, _, skipped = run(shed, 3.0, 1e-3, 0.5e-3, lag=lambda t: math.nan)
    assert skipped == 0
