"""Load shedding for a sample callback that cannot keep up with its input (no ROS import).

rclpy's events executor queues one event per arriving message and each event takes one
message, so a callback slower than its input makes that queue grow without bound: memory
grows, and the timers (``/diagnostics``) wait behind the queue. The cure is to make most of
the events cheap: when the callback has been saturated for ``max_behind`` seconds, only a
share ``kept`` of the samples, spread evenly, is processed and the others are *skipped*
(recorded, counted, not answered). ``kept`` is multiplied by ``cut`` for every further
saturated window and raised by ``regain`` (up to 1) for every window busy less than
``busy_low``: between the two thresholds it holds (a quick regain would saturate again). A
burst the node works off within ``max_behind`` is never shed.

A window counts as saturated when the callback took at least ``busy_high`` of it (the wall
time in the callback plus the gaps shorter than ``gap`` between two callbacks: the
executor's own overhead between back-to-back events), or when it took at least
``busy_low`` and half of its samples or more had waited ``wait_high`` seconds before their
callback (the wait is the sample's lag behind its stamp less the smallest lag of the last
``baseline`` seconds: transport and clock offset taken out). The second reading holds when
other processes take the CPU, which makes the wall-time share look idle between callbacks;
it asks for a busy callback too because a sender that runs late (its samples already old
when sent) looks the same from here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["LoadShedder"]


@dataclass
class LoadShedder:
    """``admit()`` at the start of each callback (False: skip this sample), ``done(t0, t1)``
    at its end with the callback's start and end [s, a monotonic clock]."""
    max_behind: float = 3.0      # s saturated before samples are skipped
    window: float = 0.25         # s per saturation reading
    gap: float = 1e-4            # s: a shorter gap between callbacks counts as busy
    busy_high: float = 0.9       # saturated at or above this share of a window
    busy_low: float = 0.7        # room to spare below it
    wait_high: float = 0.05      # s a sample waited: saturated if half of a window's did
    baseline: float = 5.0        # s over which the smallest lag is the no-wait reference
    cut: float = 0.8             # kept *= cut per saturated window
    regain: float = 0.02         # kept += regain per window busy < busy_low
    min_kept: float = 1.0 / 64
    kept: float = 1.0            # share of the samples processed (1: all)
    busy: float = 0.0            # share of the last window
    _credit: float = 0.0
    _t0: float | None = None
    _last_end: float | None = None
    _busy_s: float = 0.0
    _saturated_s: float = 0.0
    _n_window: int = 0
    _n_waited: int = 0
    _lag_min: float = math.inf   # smallest lag of this baseline block [s]
    _lag_prev: float = math.inf  # ... of the previous block
    _block_t0: float = 0.0

    def admit(self) -> bool:
        """Process this sample (True) or skip it (False)."""
        if self.kept >= 1.0:
            return True
        self._credit += self.kept
        if self._credit >= 1.0:
            self._credit -= 1.0
            return True
        return False

    def done(self, t0: float, t1: float, lag: float = math.nan) -> None:
        """Account one callback that ran from ``t0`` to ``t1``; ``lag`` [s] is its sample's
        receipt (``t0``, on the stamps' clock) less its stamp (nan: unknown)."""
        if self._t0 is None:
            self._t0 = self._block_t0 = t0
        busy = t1 - t0
        if self._last_end is not None and 0.0 <= t0 - self._last_end < self.gap:
            busy += t0 - self._last_end
        self._busy_s += busy
        self._last_end = t1
        if lag == lag:
            self._n_window += 1
            if t0 - self._block_t0 >= self.baseline:
                self._lag_prev, self._lag_min, self._block_t0 = self._lag_min, lag, t0
            elif lag < self._lag_min:
                self._lag_min = lag
            if lag - min(self._lag_min, self._lag_prev) >= self.wait_high:
                self._n_waited += 1
        span = t1 - self._t0
        if span < self.window:
            return
        self.busy = min(1.0, self._busy_s / span)
        waited = self._n_window > 0 and 2 * self._n_waited >= self._n_window \
            and self.busy >= self.busy_low
        if self.busy >= self.busy_high or waited:
            self._saturated_s += span
            if self._saturated_s >= self.max_behind:
                self.kept = max(self.min_kept, self.kept * self.cut)
        else:
            self._saturated_s = 0.0
            if self.busy < self.busy_low:
                self.kept = min(1.0, self.kept + self.regain)
        self._t0, self._busy_s, self._n_window, self._n_waited = t1, 0.0, 0, 0
