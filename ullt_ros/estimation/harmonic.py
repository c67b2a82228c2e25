"""Harmonic tracking: the estimator strategy for periodic flapping (``mode = "harmonic"``).

The fundamental frequency is tracked from the kinematics (period from interpolated upward zero
crossings of the dominant channel, refined by Gauss-Newton steps of the least-squares fit),
the fundamental and N harmonics of every channel are fitted over a sliding window of whole
cycles, each harmonic gets the exact ULLT response from the transfer table, and the loads are
reconstructed at the latest sample. Also gives the per-section LESP amplitude (the cycle peak
of |LESP|, the paper's indicator of LEV strength) and the harmonic amplitudes. When the period
changes the tracker drops the old cycles and reports ``UNLOCKED`` until a full window at the
new frequency is in. Glitches are removed before every refit (a Hampel screen against the
median of 5 neighbours, then a residual test of the fit against a MAD-scaled threshold, each
dropping its outliers from the buffer), and amplitudes for the channel choice and the crossing
hysteresis are robust (percentiles), so one glitch of any size never reaches a fit.
Theory: docs/estimation.md §2.
"""
from __future__ import annotations

import math

import numpy as np

from ullt_ros.core.transfer import TransferTable
from ullt_ros.estimation.outputs import Status, stack_outputs

__all__ = ["HarmonicTracker", "dominant_crossings", "harmonic_fit", "harmonic_eval"]

# -- thresholds, each with its reason ------------------------------------------------------
#: fewest samples before a fit is tried (a 3-harmonic fit of 3 channels needs > 7 per channel)
MIN_SAMPLES = 16
#: fewest samples a cycle a fit is published from: the spike screen's floor holds from 8 (a
#: smooth motion is then at most 0.29 of its amplitude from the median of 5 neighbours), and N
#: harmonics need more than 2N (Nyquist); below, screened and fitted at 5-7 a cycle, aliased
#: fits were valid with C_L errors up to 1.5x the peak (``min_samples_per_cycle``)
MIN_SAMPLES_PER_CYCLE = 8
#: zero-crossing hysteresis as a fraction of the channel amplitude (noise must not add crossings)
CROSSING_HYSTERESIS = 0.1
#: relative change of the last period that counts as a frequency change (and drops old cycles)
PERIOD_CHANGE_TOLERANCE = 0.03
#: no upward crossing for this many periods: the motion changed (a new mean, a stop): the
#: buffer is cut to the last window and the tracker relocks
STALE_PERIODS = 2.0
#: a window is complete at this fraction of ``window_cycles`` periods (stamp rounding slack)
WINDOW_SLACK = 0.999
#: most samples a fit uses (evenly thinned): the cost per refit stays bounded at kHz rates
MAX_FIT_SAMPLES = 256
#: samples between refits before the period is known
INITIAL_REFIT_INTERVAL = 8
#: while the motion has fewer than two crossings (not while nothing moves: a start is then
#: seen within 8 samples), a refit every 1/this of the buffer's samples (at least
#: INITIAL_REFIT_INTERVAL): this part of the warm-up costs time linear in its length (a refit
#: every 8 samples made it quadratic: 1,700 refits of up to 8,000 samples before a 0.13 Hz
#: motion at 1 kHz had its period), and the second crossing is seen at most 1/this later
WAITING_REFIT_DIVISOR = 32
#: refit interval bounds [samples] while warming up, and once locked
MAX_WARMUP_REFIT_INTERVAL = 64
MAX_REFIT_INTERVAL = 4096
#: relative rms residual of the harmonic fit above which the motion is not periodic enough
MAX_RELATIVE_RESIDUAL = 0.05
#: harmonics above the table's k_max must carry less than this fraction of the largest one
MAX_UNRESOLVED_HARMONIC = 0.01
#: phases per cycle at which the LESP amplitude (cycle peak of |LESP|) is sampled
LESP_AMPLITUDE_PHASES = 64
#: Gauss-Newton steps on omega: cold start, and warm start from the previous fit
GAUSS_NEWTON_STEPS_COLD = 2
GAUSS_NEWTON_STEPS_WARM = 1
#: robust amplitude of a channel: half the spread between these percentiles (a few glitches,
#: whatever their size, do not move it; a sinusoid's is 0.988 of its amplitude)
AMPLITUDE_PERCENTILES = (5.0, 95.0)
#: spike screen (Hampel): a sample farther from the median of its 5 neighbours (in index
#: order, so bursts are fine) than HAMPEL_K robust sigmas (1.4826 MAD of those distances) ...
HAMPEL_K = 6.0
#: ... and than this fraction of the robust amplitude (a smooth motion sampled 8 times a cycle
#: is at most 0.29 of it from that median) is an outlier: dropped from the buffer
HAMPEL_FLOOR = 0.5
#: fit residual test: a fitted sample whose residual exceeds FIT_OUTLIER_K robust sigmas of
#: the residuals and FIT_OUTLIER_FLOOR of the robust amplitude is an outlier: refit without it
#: (a glitch of g moves the fit by about g (2N+1)/n: below the floor it costs < 0.5 %)
FIT_OUTLIER_K = 6.0
FIT_OUTLIER_FLOOR = 0.05
#: refits without the outliers per refit, at most
FIT_OUTLIER_PASSES = 2
#: more outliers than this fraction of the samples: not glitches but a bad fit (none dropped;
#: the residual test decides)
MAX_OUTLIER_FRACTION = 0.1
#: an absolute floor of both tests, relative to the channel's plausibility bound (a channel
#: that does not move still has its glitches removed)
OUTLIER_ABS_FLOOR = 1e-9
#: fitted harmonic amplitudes above this multiple of the plausibility bound: corrupted state
MAX_HARMONIC_BOUND = 2.0


def min_samples_per_cycle(n_harmonics: int) -> int:
    """Samples a cycle below which a fit of ``n_harmonics`` is not published."""
    return max(MIN_SAMPLES_PER_CYCLE, 2 * n_harmonics + 2)


class HarmonicTracker:
    """Sliding-window harmonic fit of (heave/cbar, pitch, flap) samples; one per estimator.

    ``step(t, q, U)`` takes one accepted sample (t [s] relative to the first sample) and
    returns ``(outputs or None, status bits, k)``: the stacked outputs (C_L, C_M, c_l, c_m,
    LESP per station) reconstructed at t when locked; ``fitted`` is then (q, dq/dt) of the
    fitted kinematics at t (``kinematics``), from the same product."""

    def __init__(self, table: TransferTable, cbar: float, *, n_harmonics: int,
                 window_cycles: float, capacity: int, refits_per_cycle: int = 2):
        self.table = table
        self.cbar = cbar
        self.n_harmonics = int(n_harmonics)
        self.window_cycles = float(window_cycles)
        self.capacity = int(capacity)
        self.refits_per_cycle = int(refits_per_cycle)
        self.n_st = table.stations.size
        self.bounds = None                  # estimation.bounds.Bounds, set by the estimator
        self.reset()

    def reset(self) -> None:
        cap = self.capacity
        self._t = np.empty(cap)
        self._q = np.empty((cap, 3))
        self._u = np.empty(cap)
        self._n = 0                 # samples in the buffer
        self._screened = 0          # buffer samples [0, _screened) passed the spike screen
        self._omega = math.nan
        self._omega_fit = math.nan
        self._Z: np.ndarray | None = None   # (n_out, N+1) complex output coefficients
        self._t_ref = 0.0
        self._since_fit = 0
        self._refit_every = INITIAL_REFIT_INTERVAL
        self.locked = False
        self._relock = False
        self._status = int(Status.WARMING_UP)
        self.lesp_amplitude: np.ndarray | None = None
        self.harmonics: np.ndarray | None = None
        self._nh = np.arange(self.n_harmonics + 1, dtype=float)
        self._inh = 1j * self._nh
        # e^{i n phi} at the phases the LESP amplitude (cycle peak of |LESP|) is sampled at
        self._phases = np.exp(1j * np.outer(self._nh, np.linspace(
            0, 2 * math.pi, LESP_AMPLITUDE_PHASES, endpoint=False)))
        # [outputs; q; dq/dt] = M [Re e_n, Im e_n]_n with e_n = e^{i n omega (t - t_ref)}: the
        # harmonics' real and (negated) imaginary parts interleaved, set at each refit
        self._M: np.ndarray | None = None
        self.fitted: tuple[tuple, tuple] = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self.outliers = 0                   # samples dropped as outliers since the reset

    def step(self, t: float, q, U: float) -> tuple[np.ndarray | None, int, float]:
        self._push(t, q, U)
        self._since_fit += 1
        if self._since_fit >= self._refit_every:
            self._refit()
            self._since_fit = 0
        om = self._omega
        k = om * self.cbar / (2 * U) if om == om else math.nan
        if self._Z is None or self._M is None or self._status:     # (= ``status``, inline:
            return None, self._status or int(Status.WARMING_UP), k  # the node's hot path)
        e = np.exp(self._inh * (om * (t - self._t_ref)))        # e^{i n omega (t - t_ref)}
        y = self._M.dot(e.view(float))                            # (= Re of [Z; QD] e)
        n_out = self._Z.shape[0]
        v = y[n_out:].tolist()
        self.fitted = ((v[0], v[1], v[2]), (v[3], v[4], v[5]))
        return y[:n_out], 0, k

    @property
    def status(self) -> int:
        """The status bits ``step`` would answer with now (0: a fit is in use)."""
        if self._Z is None or self._M is None:
            return self._status or int(Status.WARMING_UP)
        return self._status

    @property
    def steps_before_refit(self) -> int:
        """Samples ``step`` can take before the one that refits (0 while the buffer is full:
        the next sample thins it)."""
        return min(self._refit_every - self._since_fit - 1, self._t.size - self._n)

    def step_block(self, t: np.ndarray, q: np.ndarray, U: np.ndarray):
        """``step`` of m samples (m <= ``steps_before_refit``): (y, k (m,)) with the same
        floating-point operations per row as ``step``; y: (m, n_out + 6) rows of [outputs,
        fitted q, fitted dq/dt] if a fit is in use (``status`` 0; ``fitted`` is then the last
        row's), else None (every row answered with ``status``)."""
        m = t.size
        i = self._n
        assert 0 < m <= self.steps_before_refit
        self._t[i:i + m] = t
        self._q[i:i + m] = q
        self._u[i:i + m] = U
        self._n = i + m
        self._since_fit += m
        om = self._omega
        k = om * self.cbar / (2 * U) if om == om else np.full(m, math.nan)
        if self.status:
            return None, k
        assert self._Z is not None and self._M is not None
        e = np.exp(self._inh[None, :] * (om * (t - self._t_ref))[:, None])
        y = np.matmul(self._M, e.view(float)[:, :, None])[:, :, 0]
        v = y[-1, self._Z.shape[0]:].tolist()
        self.fitted = ((v[0], v[1], v[2]), (v[3], v[4], v[5]))
        return y, k

    def rates(self, t: float) -> tuple[float, float, float]:
        """dq/dt of the fitted kinematics at t (valid while locked)."""
        return self.kinematics(t)[1]

    def kinematics(self, t: float) -> tuple[tuple, tuple]:
        """(q, dq/dt) of the fitted kinematics at t (valid while locked): a glitch between
        refits never reaches the thrust and power."""
        if self.harmonics is None:
            return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        v = (self._QD @ np.exp((1j * self._omega_fit * (t - self._t_ref)) * self._nh)).real
        v = v.tolist()
        return (v[0], v[1], v[2]), (v[3], v[4], v[5])

    def _push(self, t, q, U) -> None:
        cap = self._t.size
        if self._n == cap:     # full: keep every other sample, so the time span is kept
            h = (cap + 1) // 2             # (the fit uses <= MAX_FIT_SAMPLES a window anyway)
            self._t[:h] = self._t[:cap:2]
            self._q[:h] = self._q[:cap:2]
            self._u[:h] = self._u[:cap:2]
            self._n = h
            self._screened = (self._screened + 1) // 2
        i = self._n
        self._t[i] = t
        self._q[i] = q
        self._u[i] = U
        self._n = i + 1

    def _unlock(self) -> None:
        self._status = int(Status.UNLOCKED)
        self.locked = False
        self._relock = True                  # UNLOCKED (not warming up) until re-locked

    def _waiting(self) -> int:
        if self.locked:                              # was locked: the lock is lost
            self._unlock()
        return int(Status.UNLOCKED if self._relock else Status.WARMING_UP)

    def _refit(self) -> None:
        self._Z = None
        self._refit_every = INITIAL_REFIT_INTERVAL
        if self._n < MIN_SAMPLES:
            self._status = int(Status.WARMING_UP)
            return
        use, amp = self._screen()                    # drops spikes; edge suspects excluded
        n = self._n
        t = self._t[:n]
        q = self._q[:n]
        every = bool(use.all())                      # (then no copies of the buffer, and
        x, tc = dominant_crossings(t if every else t[use], q if every else q[use],  # the
                                   amp if every else None)        # screen's amplitude of it)
        if x is None:
            self._status = int(Status.WARMING_UP)   # no motion: nothing periodic to lock on
            return
        if math.isfinite(self._omega):              # no crossing for a while: the motion
            T_prev = 2 * math.pi / self._omega      # changed (a new mean, a stop): keep the
            last = tc[-1] if tc.size else t[0]      # last window only and relock on it
            if t[-1] - last > STALE_PERIODS * T_prev and t[-1] - t[0] > STALE_PERIODS * T_prev:
                self._trim(t >= t[-1] - self.window_cycles * T_prev)
                self._unlock()
                self._omega = math.nan               # forget it: acquire anew from crossings
                return
        if tc.size < 2:
            self._status = self._waiting()
            self._refit_every = max(INITIAL_REFIT_INTERVAL, n // WAITING_REFIT_DIVISOR)
            return
        periods = np.diff(tc)
        if periods.size >= 2:                        # a period change: keep the new cycles
            ref = float(np.median(periods[:-1]))
            if abs(periods[-1] - ref) > PERIOD_CHANGE_TOLERANCE * ref:
                self._trim(t >= tc[-2] - 1e-12)
                self._unlock()
                return
        T = float(np.mean(periods))
        omega = 2 * math.pi / T
        need = self.window_cycles * T
        self._omega = omega
        if t[-1] - t[0] < need * WINDOW_SLACK:
            self._status = self._waiting()
            self._refit_every = max(1, min(MAX_WARMUP_REFIT_INTERVAL,
                                           int(n / max(t[-1] - t[0], 1e-12) * T / 8)))
            return
        start = int(np.searchsorted(t, t[-1] - need))
        if start > n // 2:                           # bound the buffer to about one window
            keep = np.arange(n) >= max(start - 1, 0)
            use = use[keep]
            self._trim(keep)
            n = self._n
            t, q = self._t[:n], self._q[:n]
            start = 1
        span = t[-1] - t[start]
        spc = (n - 1 - start) / span * T if span > 0 else 0.0     # samples per cycle
        iw = start + np.flatnonzero(use[start:])     # buffer indices of the usable window
        stride = max(1, iw.size // MAX_FIT_SAMPLES)
        iw = iw[iw.size - 1 - stride * ((iw.size - 1) // stride)::stride]
        t_ref = float(t[-1])
        N = self.n_harmonics
        iters = GAUSS_NEWTON_STEPS_COLD
        if self.locked and math.isfinite(self._omega_fit):
            omega = self._omega_fit                  # warm start from the last fit
            iters = GAUSS_NEWTON_STEPS_WARM
        omega, Q, rel_res, iw = self._robust_fit(iw, t_ref, omega, N, iters)
        n = self._n
        t = self._t[:n]
        Uw = float(self._u[start:n].mean())
        ks = (omega * self.cbar / (2 * Uw)) * np.arange(N + 1)
        self._omega = omega
        self._t_ref = t_ref
        if not (math.isfinite(omega) and np.isfinite(Q).all() and self._plausible(Q)):
            self.reset()                             # a corrupted fit: start again
            self._status = int(Status.RESYNC | Status.WARMING_UP)
            return
        spc *= 2 * math.pi / omega / T
        self._refit_every = int(max(1, min(MAX_REFIT_INTERVAL, spc // self.refits_per_cycle))) \
            if math.isfinite(spc) else INITIAL_REFIT_INTERVAL
        if not (0 < ks[1] <= self.table.k_max) or not spc >= min_samples_per_cycle(N):
            self._status = int(Status.FREQUENCY_OUT_OF_RANGE)   # (or too few samples a cycle
            return                                              # to resolve the harmonics)
        if rel_res > MAX_RELATIVE_RESIDUAL:
            self._unlock()
            return
        over = ks > self.table.k_max                # harmonics above the table: must be ~empty
        if over.any():
            if np.abs(Q[over]).max() > MAX_UNRESOLVED_HARMONIC * np.abs(Q[1:]).max():
                self._status = int(Status.FREQUENCY_OUT_OF_RANGE)
                return
            Q = Q.copy()
            Q[over] = 0
        H = stack_outputs(self.table.evaluate(ks))          # (n_out, 3, N+1)
        self._Z = Z = np.einsum("omn,nm->on", H, Q)         # output amplitude per harmonic
        self.lesp_amplitude = np.abs((Z[2 + 2 * self.n_st:] @ self._phases).real).max(axis=1)
        self.harmonics = Q.T.copy()
        self._QD = np.concatenate([self.harmonics, self.harmonics * (1j * omega * self._nh)])
        ZQ = np.concatenate([Z, self._QD])
        self._M = np.stack([ZQ.real, -ZQ.imag], axis=-1).reshape(ZQ.shape[0], -1)
        self._omega_fit = omega
        self.locked = True
        self._relock = False
        self._status = 0

    def _robust_fit(self, iw, t_ref, omega, N, iters):
        """``harmonic_fit`` of the buffer samples ``iw``, refitted without residual outliers
        (``FIT_OUTLIER_*``), which are dropped from the buffer. Returns (omega, Q, relative
        residual, the buffer indices used, after the drop)."""
        t, q = self._t, self._q
        amp = self._amplitude(q[iw])
        om, Q, rel = harmonic_fit(t[iw] - t_ref, q[iw], omega, N, iters)
        dropped = np.zeros(0, dtype=int)
        for _ in range(FIT_OUTLIER_PASSES):
            if not np.isfinite(Q).all():
                break
            r = np.abs(q[iw] - harmonic_eval(t[iw] - t_ref, om, Q))
            sig = 1.4826 * np.median(np.abs(r - np.median(r, axis=0)), axis=0)
            thr = np.maximum(np.maximum(FIT_OUTLIER_K * sig, FIT_OUTLIER_FLOOR * amp),
                             self._abs_floor())
            bad = (r > thr).any(axis=1)
            nb = int(bad.sum())
            if nb == 0 or nb > MAX_OUTLIER_FRACTION * iw.size:
                break
            dropped = np.concatenate([dropped, iw[bad]])
            iw = iw[~bad]
            om, Q, rel = harmonic_fit(t[iw] - t_ref, q[iw], om, N, GAUSS_NEWTON_STEPS_WARM)
        if dropped.size:
            keep = np.ones(self._n, dtype=bool)
            keep[dropped] = False
            iw = np.cumsum(keep)[iw] - 1             # indices after the drop
            self._trim(keep)
            self.outliers += dropped.size
        return om, Q, rel, iw

    def _screen(self) -> tuple[np.ndarray, np.ndarray | None]:
        """Hampel screen of the samples added since the last screen: an interior sample
        farther from the median of its 5 neighbours than the thresholds (``HAMPEL_*``) is
        dropped; the last two, tested against the median of the last 5, are only excluded
        from this refit (the next screen sees them from both sides), and so are the first two
        of the buffer. Screened samples are not tested again (thinning spreads them).
        Returns the mask of usable samples and the buffer's robust amplitude (None if the
        screen dropped samples from it)."""
        n = self._n
        q = self._q[:n]
        use = np.ones(n, dtype=bool)
        if n < 5:
            return use, None
        amp = self._amplitude(q)
        floor = self._abs_floor()
        a = max(self._screened, 2)                   # interior samples a .. n - 3 are new
        m = n - 2 - a
        interior = np.zeros(n, dtype=bool)
        if m > 0:
            dev = np.abs(q[a:n - 2] - median5(*(q[a - 2 + j:n - 4 + j] for j in range(5))))
            sig = 1.4826 * np.median(dev, axis=0)
            thr = np.maximum(np.maximum(HAMPEL_K * sig, HAMPEL_FLOOR * amp), floor)
            interior[a:n - 2] = (dev > thr).any(axis=1)
        else:
            thr = np.maximum(HAMPEL_FLOOR * amp, floor)
        for edge, ref in ((slice(n - 2, n), q[n - 5:]), (slice(0, 2), q[:5])):
            use[edge] = ~(np.abs(q[edge] - median5(*ref)) > thr).any(axis=1)
        self._screened = n - 2
        nb = int(interior.sum())
        if nb == 0 or nb > MAX_OUTLIER_FRACTION * n:     # none, or not spikes: keep them all
            return use, amp                          # (the buffer is unchanged)
        self.outliers += nb
        keep = ~interior
        self._trim(keep)
        return use[keep], None

    def _abs_floor(self) -> np.ndarray:
        b = self.bounds
        return OUTLIER_ABS_FLOOR * (b.q if b is not None else np.ones(3))

    def _plausible(self, Q) -> bool:
        b = self.bounds
        return b is None or bool((np.abs(Q).sum(axis=0) <= MAX_HARMONIC_BOUND * b.q).all())

    @staticmethod
    def _amplitude(q) -> np.ndarray:
        lo, hi = percentiles(q, AMPLITUDE_PERCENTILES)
        return 0.5 * (hi - lo)

    def _trim(self, keep: np.ndarray) -> None:
        idx = np.flatnonzero(keep)
        m = idx.size
        self._screened = int(np.count_nonzero(keep[:self._screened]))
        self._t[:m] = self._t[idx]
        self._q[:m] = self._q[idx]
        self._u[:m] = self._u[idx]
        self._n = m


def dominant_crossings(t, q, amps=None):
    """The dominant kinematic channel of samples q (n, 3) (heave per h0*, angles in rad; the
    largest robust amplitude, ``AMPLITUDE_PERCENTILES``), as its deviation from the mean, and
    its upward zero crossings (hysteresis ``CROSSING_HYSTERESIS`` of that robust amplitude);
    (None, empty) if nothing moves. ``amps``: the robust amplitudes of q, if known."""
    if q.shape[0] == 0:
        return None, np.empty(0)
    if amps is None:
        lo, hi = percentiles(q, AMPLITUDE_PERCENTILES)
        amps = 0.5 * (hi - lo)
    ch = int(np.argmax(amps))
    amp = float(amps[ch])
    if not amp > 0:
        return None, np.empty(0)
    x = q[:, ch] - np.mean(q[:, ch])
    return x, _upward_crossings(t, x, CROSSING_HYSTERESIS * amp)


def percentiles(x, pcts) -> np.ndarray:
    """``np.percentile(x, pcts, axis=0)`` (method 'linear') of finite ``x`` (m, c), the same
    numbers from one sort: numpy selects each percentile's neighbours by partition, several
    times slower than sorting a few thousand rows. (len(pcts), c)."""
    m = x.shape[0]
    s = np.sort(x, axis=0)
    qs = np.asarray(pcts, dtype=float) / 100.0
    vi = (m - 1) * qs                               # (numpy's virtual index for 'linear')
    fl = np.floor(vi)
    top = vi >= m - 1
    i = np.where(top, m - 1, fl).astype(np.intp)
    j = np.where(top, m - 1, fl + 1).astype(np.intp)
    g = (vi - fl)[:, None]
    a, b = s[i], s[j]
    d = b - a                                       # (numpy's _lerp, its g >= 0.5 branch too)
    return np.where(g >= 0.5, b - d * (1.0 - g), a + d * g)


def median5(a, b, c, d, e):
    """Elementwise median of five arrays by a selection network (exact; what ``np.median``
    of them stacked gives, without its partition over a new axis)."""
    lo = np.maximum(np.minimum(a, b), np.minimum(d, e))    # (the min of the mins and the max
    hi = np.minimum(np.maximum(a, b), np.maximum(d, e))    # of the maxes are not the median)
    return np.maximum(np.minimum(lo, c), np.minimum(np.maximum(lo, c), hi))


def _upward_crossings(t, x, hyst):
    """Interpolated times where x crosses 0 upwards, with hysteresis +-hyst."""
    state = np.where(x > hyst, 1, np.where(x < -hyst, -1, 0))
    nz = np.flatnonzero(state)
    if nz.size < 2:
        return np.empty(0)
    s = state[nz]
    up = np.flatnonzero((s[:-1] < 0) & (s[1:] > 0))
    out = []
    for j in up:
        i0, i1 = nz[j], nz[j + 1]
        seg = np.arange(i0, i1)
        # the sign change of x between i0 and i1
        c = seg[(x[seg] <= 0) & (x[seg + 1] > 0)]
        i = int(c[-1]) if c.size else i0
        out.append(t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i]))
    return np.array(out)


def harmonic_fit(tau, q, omega, N, iters=GAUSS_NEWTON_STEPS_COLD):
    """Least-squares fit q ~ sum_n Re(Q_n e^{i n omega tau}) with Gauss-Newton on omega.

    Returns (omega, Q (N+1, 3) complex, relative rms residual)."""
    n = np.arange(N + 1)

    def design(omega):                 # columns cos(n w t), n = 0..N, then -sin(n w t), n >= 1
        wt = np.outer(tau, n * omega)
        cw, sw = np.cos(wt), np.sin(wt)
        return cw, sw, np.concatenate([cw, -sw[:, 1:]], axis=1)

    for _ in range(iters + 1):
        cw, sw, A = design(omega)
        c, *_ = np.linalg.lstsq(A, q, rcond=None)
        a, b = c[:N + 1], np.concatenate([np.zeros((1, q.shape[1])), c[N + 1:]])
        # d/domega of sum a cos(n w t) - b sin(n w t) = -t n (a sin + b cos)
        J = (-tau[:, None, None] * n[None, :, None]
             * (a[None] * sw[..., None] + b[None] * cw[..., None])).sum(axis=1)
        r = q - A @ c
        num = float(np.sum(J * r))
        den = float(np.sum(J * J))
        if den == 0:
            break
        step = num / den
        omega += step
        if abs(step) < 1e-10 * omega:
            break
    _, _, A = design(omega)
    c, *_ = np.linalg.lstsq(A, q, rcond=None)
    r = q - A @ c
    scale = np.sqrt(np.mean((q - q.mean(axis=0)) ** 2))
    rel = float(np.sqrt(np.mean(r ** 2)) / scale) if scale > 0 else 0.0
    Q = c[:N + 1].astype(complex)
    Q[1:] += 1j * c[N + 1:]
    return omega, Q, rel


def harmonic_eval(tau, omega, Q):
    """sum_n Re(Q_n e^{i n omega tau}) at tau (m,): (m, 3) for Q (N+1, 3) complex."""
    e = np.exp(1j * np.outer(tau, omega * np.arange(Q.shape[0])))
    return (e @ Q).real
