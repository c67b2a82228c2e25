"""State space: the causal estimator strategy for any motion (``mode = "state_space"``).

Every transfer function H(p) of the table (p = ik, the Laplace variable in reduced time
s = 2Ut/cbar) is fitted in Roger's form

    H(p) = E0 + E1 p + E2 p^2 + sum_l G_l / (p + beta_l),   E0 = H(0) - sum_l G_l / beta_l,

with lag poles beta_l shared by all outputs (optimised once), realised as

    H(p) = H(0) + E1 p + E2 p^2 + sum_l C_l p / (p + beta_l),   C_l = -G_l / beta_l,

so the steady value H(0) is exact and no large lag terms cancel at low frequency. Lag states
x_l' = -beta_l x_l + u' are advanced exactly (for a step within 5e-4 of the sample's own ds:
the step matrices are cached on a log grid) for the cubic Hermite interpolant of displacements
and rates (so they always see the true displacement change); the rates and accelerations are
given, or estimated at the newest sample by a local polynomial fitted by least squares over
the last few nodes (one node per stamp or per burst), accelerations from given velocities
when there are. The E1 u' and E2 u'' terms use them directly. The lag states start at rest:
the wing is taken to be at rest before the first sample; if it was not (it moves at the first
samples), the estimates are WARMING_UP until the start-up transient's residue-weighted bound
has decayed to 1 %. Estimated derivatives are trusted only from nodes that look like a smooth
motion (the quartic through the older nodes lands near the newest; else IMPLAUSIBLE for a
window). Samples that jump away from the recent motion, or whose positions do not integrate
the given rates, are refused as outliers;
non-finite or implausible lag states reset the stepper. Theory: docs/estimation.md §3, §5.3.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import optimize
from scipy.linalg.lapack import dposv as _dposv

from ullt_ros.core.transfer import MODES, TransferTable
from ullt_ros.estimation.bounds import Bounds
from ullt_ros.estimation.outputs import Status, stack_outputs
from ullt_ros.estimation.sample import RejectedSample

__all__ = ["StateSpaceModel", "StateSpaceStepper", "Resync"]

#: step matrices are cached on a grid of log(ds) with this many points per unit: relative
#: spacing 1e-3, so jittered stamps reuse matrices (the step is exact for the grid value)
DS_QUANTUM = 1000.0
#: node positions of the derivative fit are rounded to 1/WEIGHT_QUANTUM of the fit span (a
#: relative change of the derivative weights of ~1e-7), so regular streams reuse weights
WEIGHT_QUANTUM = 1e7
#: derivative-weight sets kept
WEIGHT_CACHE_SIZE = 512
#: memory budget of the step-matrix cache [bytes]
STEP_CACHE_BYTES = 32 * 2 ** 20
#: below this b = beta ds the Hermite moments J_n use their power series (no cancellation)
SERIES_BELOW = 0.5
#: derivative estimate (rates / accelerations not given): a local polynomial of this degree,
#: fitted by least squares to the last DERIV_NODES nodes (distinct stamps) and differentiated
#: at the newest one: zero lag; error at 33 samples a cycle ~6e-4 (rate) and ~1e-2
#: (acceleration from positions), ~6e-4 (acceleration from given velocities), docs §3.4
DERIV_DEGREE = 4
#: nodes of the fit: one more than the degree, so one inconsistent node is averaged, not
#: interpolated
DERIV_NODES = 6
#: a sample closer than this fraction of the mean sample interval to the first sample of the
#: newest node joins it: one node per burst, at the burst's mean stamp and values (stamps
#: microseconds apart carry no derivative information), while +-20 % jitter never merges
CLUSTER_FRACTION = 0.25
#: ... and a sample within this reduced time (ds = 2U dt/cbar) of it, whatever the interval
#: history (the first samples of a bursty stream; a 5 kHz stream at 10 chords/s is not merged)
CLUSTER_DS = 1e-3
#: consistency of the derivative nodes: the quartic through the 5 older nodes, extrapolated to
#: the newest, must land within this fraction of the nodes' range (per channel estimated; the
#: one residual degree of freedom of the fit, = the fifth difference on uniform nodes). A
#: smooth motion misses by (2 pi / samples a cycle)^5 of its amplitude (2.5e-4 at 33 a cycle);
#: a glitch below the outlier threshold or a motion sampled too coarsely for estimated
#: accelerations misses by more: that estimate and the next ones, DERIV_NODES in all, are
#: IMPLAUSIBLE (docs §3.4; before, a heave glitch of 0.2 amplitude gave valid C_L 10-38x the
#: peak, 12 samples a cycle 13 % errors, 0.1 % position noise 10-300 %)
CONSISTENCY_TOL = 0.01
#: ... with this floor of the range, a fraction of the plausibility bound (a still channel's
#: rounding noise is not an inconsistency)
CONSISTENCY_FLOOR = 1e-6
#: outlier test: a sample farther than SPIKE_FACTOR x max(range of the derivative nodes,
#: SPIKE_FLOOR x the plausibility bound, the curvature allowance) from the linear extrapolation
#: of the last two nodes, in any mode, is rejected (a 10x glitch is > 4.5x the motion's range
#: away; the extrapolation error of a smooth motion sampled 33 times a cycle is 0.02 of its
#: amplitude). The curvature allowance is the linear extrapolation's own error, |q''| d (d + h)
#: / 2 over a distance d beyond nodes h apart, with |q''| the largest of the nodes' second
#: differences: it grows with the square of a gap of dropped samples, which the range does not
#: (before, 3 samples dropped near a motion's extreme made the next good one an "outlier")
SPIKE_FACTOR = 2.0
#: ... with this floor (fraction of the plausibility bound): small steps are never outliers
SPIKE_FLOOR = 0.05
#: given rates: a sample whose positions miss the Hermite integral of the given rates from the
#: last sample by more than this fraction of the motion's running range is an outlier too
RATES_TOL = 0.01
#: ... and never within this fraction of the plausibility bound (1.6e-4 rad of pitch by
#: default): a channel whose running range is within it is still, and not checked (its move
#: from rest, such as a step, is the linear test's), nor is a residual within it
RATES_FLOOR = 1e-4
#: ... the running range's bounds relax toward the motion with this time constant (reduced
#: time s = 2 U t / cbar; one cycle is 2 pi / k)
ENV_DECAY = 100.0
#: ... or than this many sample steps at the given rates, h max(|r0|, |r1|): a kink of the
#: motion (a triangle wave's reversal) misses by at most 4/3 of that, and a sinusoid sampled
#: n times a cycle by (2 pi / n)^2 / 12 of it
STEP_TOL = 1.5
#: ... or than this many times the running mean of the residuals (a noisy stream's own level),
#: the mean over the last RES_MEMORY accepted samples; the test starts after RES_WARM of them,
#: and a channel is WARMING_UP until the test has watched it move for RES_WARM samples (the
#: drift of wrong rates builds up over them)
RES_FACTOR = 10.0
RES_MEMORY = 32
RES_WARM = 12
#: systematic disagreement (rates in other units, of the wrong sign or scale, biased or shifted
#: in time): the leaky sum of the residuals, in which position noise telescopes, beyond
#: DRIFT_TOL of the running range and DRIFT_FACTOR x their roughness (the mean change from one
#: residual to the next, both scaled to the shorter of their two steps, since a systematic
#: error grows with the step and noise does not, and then to the noise variance of equal
#: steps: bursts of steps microseconds apart, whose residuals alternate between the noise and
#: the error, neither count the error as noise nor underrate the noise; noise alone reaches
#: up to 2.7 x it, 10 seeds, 33 to 1000 samples a cycle): IMPLAUSIBLE. A scale or
#: time-shift error that moves C_L by a fraction F of its peak drifts by about F / 2.6 of the
#: range, so 0.02 flags those worth more than about 5 % of C_L (docs/estimation.md §5.3). The
#: sum's time constant is DRIFT_SCALE time scales of the motion, range / (2 max speed) per
#: channel, the speed the smaller of the largest given rate and position change per second
#: (neither rates too large, as in deg/s, nor position noise shortens it; 1/k for a sinusoid
#: in reduced time: 10 at k = 0.4), so that a slow motion drifts as far as a fast one; never
#: below DRIFT_TIME_MIN nor above ENV_DECAY
DRIFT_SCALE = 4.0
DRIFT_TIME_MIN = 10.0
DRIFT_TOL = 0.02
DRIFT_FACTOR = 3.0
#: ... each residual entering the sum clipped to this many times the larger of the residuals'
#: running mean and the last residual if of the same sign: a kink of the motion misses in one
#: sample of many (a triangle wave's reversal: up to 2 / (samples a cycle) of the range, which
#: the sum would hold) and adds little, and a glitch's return cancels it; a systematic error
#: misses in every sample and is not clipped from its second sample on (a sinusoid's
#: residuals peak at pi/2 x their mean). What the clip cuts comes back with the next residual
#: if that has the other sign, so position noise still telescopes (without that, noise alone
#: drifted up to 4.6 x the roughness at 1000 samples a cycle)
DRIFT_CLIP = 3.0
#: that many outliers in a row are a real jump of the motion: resynchronise on it
SPIKE_CONFIRM = 3
#: start-up: estimates are WARMING_UP until the residue-weighted bound of the transient left by
#: the unknown history before the first sample is below this fraction of its initial value
STARTUP_DECAY = 0.01
#: samples (nodes) before the start is classified (from rest or under way) when the
#: derivatives are estimated
REST_NODES = 3
#: 'at rest': displacement range and derivatives below this fraction of their bounds
REST_TOL = 1e-9


class Resync(Exception):
    """The stepper asks the estimator to resynchronise on this sample (its state unchanged)."""


@dataclass
class StateSpaceModel:
    """Roger-form fit of every output (rows) of every mode; see the module docstring."""
    beta: np.ndarray            # (L,) lag poles in reduced time
    E0: np.ndarray              # (n_out, 3): H(0)
    E1: np.ndarray
    E2: np.ndarray
    C: np.ndarray               # (n_out, 3, L): lag residues of p/(p + beta_l)
    fit_error: float            # max over outputs and k of |H_fit - H| / max_k |H|
    fit_error_CL: float

    def response(self, k) -> np.ndarray:
        """H_fit(ik): (n_out, 3, nk)."""
        p = 1j * np.atleast_1d(np.asarray(k, dtype=float))
        lag = p[None, :] / (p[None, :] + self.beta[:, None])       # (L, nk)
        return (self.E0[..., None] + self.E1[..., None] * p + self.E2[..., None] * p * p
                + np.einsum("oml,lk->omk", self.C, lag))

    @classmethod
    def fit(cls, table: TransferTable, n_lags: int = 8) -> "StateSpaceModel":
        tv = table.evaluate(table.k_grid)
        H = stack_outputs(tv)                                      # (n_out, 3, nk)
        k = table.k_grid
        # optimise shared poles on the whole-wing outputs, then fit every output linearly
        probe = H[:2]
        x0 = np.log(np.geomspace(0.02, 1.5 * table.k_max, n_lags))
        res = optimize.least_squares(lambda lb: _lin_fit(np.exp(lb), k, probe)[1].ravel(),
                                     x0, method="lm", max_nfev=200 * n_lags)
        beta = np.sort(np.exp(res.x))
        coef, _ = _lin_fit(beta, k, H)
        E1, E2, C = coef[..., 0], coef[..., 1], -coef[..., 2:] / beta
        model = cls(beta, H[..., 0].real.copy(), E1, E2, C, 0.0, 0.0)
        err = np.abs(model.response(k) - H) / np.maximum(np.abs(H).max(axis=-1, keepdims=True),
                                                         1e-12)
        model.fit_error = float(err.max())
        model.fit_error_CL = float(err[0].max())
        return model


def _lin_fit(beta, k, H):
    """Real E1, E2, G_l minimising the pointwise relative error of H - H(0).

    Each output's rows are weighted by 1/max(|H(k)|, 1e-3 max|H|), so low-frequency phase
    (where displacement modes respond like ik) is fitted as well as the peak. Returns
    (coef (..., 2 + L), weighted residual (..., 2 nk))."""
    p = 1j * k
    basis = np.stack([p, p * p] + [-p / (b * (p + b)) for b in beta], axis=-1)   # (nk, nb)
    lead = H.shape[:-1]
    Hf = H.reshape(-1, H.shape[-1])
    rhs = Hf - Hf[:, :1].real
    w = 1.0 / np.maximum(np.abs(Hf), 1e-3 * np.abs(Hf).max(axis=1, keepdims=True) + 1e-300)
    coef = np.empty((Hf.shape[0], basis.shape[1]))
    for i in range(Hf.shape[0]):
        A = basis * w[i][:, None]
        coef[i] = np.linalg.lstsq(np.concatenate([A.real, A.imag]),
                                  np.concatenate([(rhs[i] * w[i]).real, (rhs[i] * w[i]).imag]),
                                  rcond=None)[0]
    resid = ((basis @ coef.T).T - rhs) * w
    return (coef.reshape(lead + (basis.shape[1],)),
            np.concatenate([resid.real, resid.imag], axis=-1).reshape(lead + (-1,)))


class StateSpaceStepper:
    """The lag states of a ``StateSpaceModel`` and their exact step over each sample's dt.

    ``step(t, q, U, rates, accels, dt_ref)`` takes one accepted sample (t [s] relative to the
    first, q = (heave/cbar, pitch, flap), rates and accelerations per second in the same
    scaling or None / NaN entries to estimate, ``dt_ref`` the mean sample interval [s]) and
    returns ``(outputs or None, status bits)``. Raises ``RejectedSample("outlier")`` (state
    unchanged but for the outlier count) for a sample that jumps away from the recent motion,
    and ``Resync`` when such jumps persist. Returns RESYNC (and has reset itself) if the lag
    states become non-finite or implausible. ``bounds`` (``estimation.bounds.Bounds``) scale
    the outlier test and the state and derivative checks."""

    def __init__(self, model: StateSpaceModel, cbar: float, bounds: Bounds | None = None):
        self.model = model
        self.cbar = cbar
        m = model
        L = m.beta.size
        # outputs = Mq [u, u', u''] + Mx x, with x the lag states (mode-major)
        self._Mq = np.ascontiguousarray(np.concatenate([m.E0, m.E1, m.E2], axis=1))
        self._Mx = np.ascontiguousarray(m.C.reshape(m.C.shape[0], 3 * L))
        self._beta3 = np.tile(m.beta, 3)
        self._n_out = self._Mq.shape[0]
        self._step_cache: dict[int, np.ndarray] = {}
        self._weight_cache: dict[tuple, np.ndarray] = {}
        self._powers = np.arange(DERIV_DEGREE + 1, dtype=float)
        self._Cabs = np.abs(m.C[:2])                 # (2, 3, L): C_L and C_M lag residues
        self.bounds = bounds
        self.reset()

    @property
    def bounds(self) -> Bounds | None:
        return self._bounds

    @bounds.setter
    def bounds(self, b: Bounds | None) -> None:
        self._bounds = b
        # (float tuples: no numpy scalars in the per-sample checks)
        if b is None:                                # no bounds: no outlier test, no checks
            self._cfloor = (0.0,) * 6
            self._rfloor = (0.0,) * 3
            self._floor = (math.inf,) * 3
            self._xmax = math.inf
            self._rmax_b = self._amax_b = (math.inf,) * 3
        else:
            self._floor = tuple((SPIKE_FLOOR * b.q).tolist())
            # consistency floors: positions, and velocities per second (per ts = cbar/(2U))
            self._cfloor = tuple((CONSISTENCY_FLOOR * np.concatenate([b.q, b.rate])).tolist())
            self._rfloor = tuple((RATES_FLOOR * b.q).tolist())
            self._xmax = float(b.state.max())          # (the largest mode's bound)
            self._rmax_b, self._amax_b = tuple(b.rate.tolist()), tuple(b.accel.tolist())

    def reset(self) -> None:
        """Back to rest (the step-matrix cache is kept: it depends on the model only)."""
        self._x: np.ndarray | None = None
        self._nt: list[float] = []                   # derivative nodes: times [s]
        self._ny: list[tuple] = []                   #   and (q, v) per node (v NaN: not given)
        self._Y = np.zeros((DERIV_NODES, 6))         #   the same (q, v), in its last rows
        self._t_first_of_node = self._t_last = 0.0   # the newest node's first, newest sample
        self._n_in_node = 0
        self._prev: Any = None                       # (t, q, u') of the last sample
        self.rates = (0.0, 0.0, 0.0)
        self._acc = (0.0, 0.0, 0.0)
        self._complete = False                       # the last sample's derivatives were
        self._outliers = 0                           # consecutive outliers
        self._given = False                          # the last accepted sample gave rates
        self._wake_res: tuple | None = None          # this sample's residuals, for the wake
        self._env_lo: list[float] = []               # running range of q (_envelope)
        self._env_hi: list[float] = []
        self._env_v = [0.0, 0.0, 0.0]                #   the largest |q change| / dt [1/s]
        self._t_env = 0.0
        self._still = [2, 2, 2]                      # channel still (see _envelope)
        self._checked = [2, 2, 2]                    #   and was checked: 1; not judged: 0
        self._env_r = [0.0, 0.0, 0.0]                # per channel: the largest |given rate|,
        self._res_mean = [0.0, 0.0, 0.0]             #   the running mean of the residuals,
        self._rough = [0.0, 0.0, 0.0]                #   of their change, sample to sample,
        self._res_last = [0.0, 0.0, 0.0]             #   the last one and its step [s],
        self._res_h = [0.0, 0.0, 0.0]
        self._res_cut = [0.0, 0.0, 0.0]              #   what the clip cut from it,
        self._drift = [0.0, 0.0, 0.0]                #   their leaky sum and its held peak,
        self._drift_peak = [0.0, 0.0, 0.0]
        self._n_res = [0, 0, 0]                      #   residuals and checks while moving,
        self._n_moving = [0, 0, 0]
        self._fresh = [True, True, True]             #   and "its next rate is the first"
        self._drifting: tuple[int, ...] = ()         # channels whose rates disagree
        self._suspect = 0                            # IMPLAUSIBLE for that many samples more
        self._s = 0.0                                # reduced time since the first sample
        self._start: bool | None = None              # None: not classified; True: from rest
        self._settled = False                        # start-up transient below STARTUP_DECAY
        self._q0: Any = None                         # first q, and the range of q so far
        self._lo: Any = None
        self._hi: Any = None
        self._rmax = np.zeros(3)

    def _forget_rates(self, m: int) -> None:
        """Channel m's positions-against-rates state, at its first rate after samples without
        (what was learnt of its rates before is stale)."""
        self._env_r[m] = self._res_mean[m] = self._rough[m] = self._res_last[m] = 0.0
        self._res_h[m] = self._res_cut[m] = 0.0
        self._drift[m] = self._drift_peak[m] = 0.0
        self._n_res[m] = self._n_moving[m] = 0

    @property
    def locked(self) -> bool:
        return self._x is not None

    @property
    def settled(self) -> bool:
        """The start-up transient has decayed (or the wing started from rest)."""
        return self._settled

    @property
    def rates_drifting(self) -> tuple[str, ...]:
        """The channels (``core.transfer.MODES``) whose positions drift from the integral of
        their given rates at the last sample (its estimate is IMPLAUSIBLE); () if none, or if
        that sample gave no rates."""
        return tuple(MODES[m] for m in self._drifting) if self._given else ()

    # -- one sample ------------------------------------------------------------------------
    def step(self, t, q, U, rates, accels, dt_ref=0.0) -> tuple[np.ndarray | None, int]:
        status = 0
        given = rates is not None and (rates[0] == rates[0] or rates[1] == rates[1]
                                       or rates[2] == rates[2])      # some rate not NaN
        ts = self.cbar / (2.0 * U)                   # d/ds = ts d/dt, s = 2 U t / cbar
        self._wake_res = None
        if given:
            c = self._checked                        # (2: the check did not judge it yet)
            c[0] = c[1] = c[2] = 2
        if self._prev is not None and self._complete:
            self._outlier_test(t, q, rates if given else None, accels, ts)
        if not given and self._given:                # (rates gone: each next one is a first)
            self._fresh = [True, True, True]
        self._given = given
        self._push_node(t, q, rates, max(CLUSTER_FRACTION * dt_ref, CLUSTER_DS * ts))
        r, acc = rates, accels
        complete = True
        if r is None or acc is None or _has_nan(r) or _has_nan(acc):
            est1, est2, complete, bad = self._derivatives(r, acc, ts)
            r = est1 if r is None else tuple(e if v != v else v for v, e in zip(r, est1))
            acc = est2 if acc is None else tuple(e if v != v else v for v, e in zip(acc, est2))
            if bad:                                  # nodes inconsistent with a smooth
                self._suspect = DERIV_NODES          # motion: not valid until the window has
            if not complete:                         # been consistent for a whole length
                status |= _WARMING_UP
            elif self._suspect:
                self._suspect -= 1
                status |= _IMPLAUSIBLE
        self._complete = complete
        young = given and self._envelope(t, q, ts, rates)   # (the motion's range, for
                                                            # _rates_disagree)
        self.rates = r                               # du/dt, for the power
        self._acc = acc
        r = (r[0] * ts, r[1] * ts, r[2] * ts)          # u' = du/ds
        ts2 = ts * ts
        a = (acc[0] * ts2, acc[1] * ts2, acc[2] * ts2)
        v = q + r + a
        if self._x is None:                          # at rest before the first sample
            self._x = np.zeros(self._beta3.size)
            out = self._Mq @ np.array(v)
            ds = 0.0
        else:
            t0, q0, r0 = self._prev
            ds = (t - t0) / ts
            e = self._wake_res
            if e is not None:        # the wake sees the integral of the given rates, not the
                q0 = (q0[0] + e[0], q0[1] + e[1], q0[2] + e[2])     # noise of the positions
            G = self._step_cache.get(round(math.log(ds) * DS_QUANTUM))
            if G is None:
                G = self._cached_step(ds)
            # one product gives the outputs and the new lag states:
            # [out; x1] = G [x0, u, u', u'', u'_0, u_0]
            res = G.dot(np.concatenate((self._x, v + r0 + q0)))
            out = res[:self._n_out]
            self._x = res[self._n_out:]
            if not np.abs(self._x).max() <= self._xmax:       # non-finite or implausible
                self.reset()
                return None, int(Status.RESYNC | Status.WARMING_UP)
        self._prev = (t, q, r)
        if not self._settled:
            status |= self._startup(q, r, a, ds, complete)
        rb, ab = self._rmax_b, self._amax_b
        if not (abs(r[0]) <= rb[0] and abs(r[1]) <= rb[1] and abs(r[2]) <= rb[2]
                and abs(a[0]) <= ab[0] and abs(a[1]) <= ab[1] and abs(a[2]) <= ab[2]):
            status |= _IMPLAUSIBLE                   # estimated derivative beyond its bound
        if given:
            if self._drifting:                       # the given rates are systematically wrong
                status |= _IMPLAUSIBLE
            elif young:                              # ... or not watched long enough to tell
                status |= _WARMING_UP
        return out, status

    def _outlier_test(self, t, q, rates=None, accels=None, ts=1.0) -> None:
        """Raise ``RejectedSample("outlier")`` if q is farther from the linear extrapolation of
        the last two nodes than ``SPIKE_FACTOR`` times the largest of the nodes' range,
        ``SPIKE_FLOOR`` of the plausibility bound and the extrapolation's curvature allowance
        (which grows with the square of a gap of dropped samples), in any mode, or, where
        ``rates`` are given, if the positions do not integrate them (``_rates_disagree``); the
        ``SPIKE_CONFIRM``-th outlier in a row is a real jump of the motion: raise ``Resync``
        (nothing changed).

        Linear, not the estimated derivatives: after an accepted step the extrapolation
        overshoots by the step at most, which the range (holding the step) covers, so a
        step never makes the samples after it outliers."""
        nt, ny = self._nt, self._ny
        if len(nt) < 2:
            return
        t0, t1 = nt[-2], nt[-1]
        y0, y1 = ny[-2], ny[-1]
        f = (t - t1) / (t1 - t0)
        fl = self._floor
        what = "jump away from the recent motion"
        for m in range(3):
            e = abs(q[m] - y1[m] - f * (y1[m] - y0[m]))
            if e > SPIKE_FACTOR * fl[m]:             # (the range is needed only then,
                col = [y[m] for y in ny]             # and the curvature only after that)
                if (e > SPIKE_FACTOR * (max(col) - min(col))
                        and e > SPIKE_FACTOR * _curvature_allowance(nt, col, t)):
                    break
        else:
            if rates is None or not self._rates_disagree(t, q, rates, accels, ts):
                self._outliers = 0
                return
            what = ("do not integrate the given rates from the last sample (a glitch, or "
                    "rates in other units or signs than the positions)")
        self._outliers += 1
        if self._outliers >= SPIKE_CONFIRM:
            raise Resync(f"{self._outliers} outliers in a row at t={t:.6f} s (relative)")
        raise RejectedSample("outlier", f"kinematics {tuple(q)!r} {what} at t={t:.6f} s "
                             f"(relative)")

    def _rates_disagree(self, t, q, rates, accels, ts) -> bool:
        """A channel whose rate is given misses the Hermite integral of the rates (and
        accelerations; where not given, a1 from the trapezoid rule on the rates) from the last
        sample by more than all of ``RATES_TOL`` of the motion's running range (``_envelope``),
        ``STEP_TOL`` sample steps, ``RES_FACTOR`` x the residuals' running mean and
        ``RATES_FLOOR`` of the bound: True (a glitch; nothing changed). For an accepted sample,
        the leaky sum of the signed residuals (each clipped to ``DRIFT_CLIP`` x the larger of
        their mean and the last if of its sign, what was cut coming back with the next residual
        if that has the other sign; time constant ``DRIFT_SCALE`` motion time scales) is the
        positions' drift from the integral of the rates; its held peak beyond ``DRIFT_TOL`` of
        the range, ``DRIFT_FACTOR`` x the residuals' roughness (their change from one to the
        next at the shorter of the two steps, scaled to the noise variance of equal steps) and
        the floor means rates
        systematically wrong (units, sign, scale, bias, time shift): ``_drifting`` (the
        estimates are IMPLAUSIBLE), from the first residual on. A channel still at the last
        sample (range within the floor), or at the one before, is not checked: its move from
        rest, such as a step, is the linear test's."""
        lo, hi = self._env_lo, self._env_hi
        t0, q0, _ = self._prev
        h = t - t0
        r0, a0 = self.rates, self._acc
        mean, n, fl, still = self._res_mean, self._n_res, self._rfloor, self._still
        fresh, checked = self._fresh, self._checked
        res: list[float | None] = []
        for m in range(3):
            r1 = rates[m]
            if r1 != r1:                             # (NaN: estimated; the next is a first)
                checked[m] = 0
                res.append(None)
                continue
            if fresh[m]:                             # a first rate after samples without (r0
                res.append(None)                     # was not given): not judged, and its
                continue                             # state forgotten if the sample is taken
            if still[m]:                             # (a still channel's move is not judged)
                checked[m] = 0
                res.append(None)
                continue
            a1 = math.nan if accels is None else accels[m]
            if a1 != a1:
                a1 = 2.0 * (r1 - r0[m]) / h - a0[m]
            e = q[m] - q0[m] - 0.5 * h * (r0[m] + r1) - h * h * (a0[m] - a1) / 12.0
            ae = abs(e)
            if not (ae <= RATES_TOL * (hi[m] - lo[m]) or ae <= fl[m]          # (cheap first;
                    or ae <= STEP_TOL * h * max(abs(r0[m]), abs(r1))         # NaN: disagree)
                    or ae <= RES_FACTOR * mean[m]) and n[m] >= RES_WARM:
                return True
            res.append(e)
        # accepted (a refused sample changed nothing): the residuals' running mean (their
        # typical size with this stream's noise), roughness (their change from sample to
        # sample: noise, not a smooth systematic error) and drift (their leaky sum: position
        # noise telescopes, a scale error accumulates)
        # (the wake integrates the given rates of the channels checked, once warm)
        e0, e1, e2 = res
        self._wake_res = (0.0 if e0 is None or n[0] < RES_WARM else e0,
                          0.0 if e1 is None or n[1] < RES_WARM else e1,
                          0.0 if e2 is None or n[2] < RES_WARM else e2)
        # the sum's decay per sample: h over DRIFT_SCALE time scales (hi - lo) / (2 max speed),
        # within h / DRIFT_TIME_MIN and h / ENV_DECAY (reduced time)
        w_slow, w_fast, k_r = h / (ts * ENV_DECAY), min(1.0, h / (ts * DRIFT_TIME_MIN)), \
            2.0 * h / DRIFT_SCALE
        rm, vm = self._env_r, self._env_v
        drift, peak, rough, last = self._drift, self._drift_peak, self._rough, self._res_last
        last_h, cut = self._res_h, self._res_cut
        drifting: tuple[int, ...] = ()
        for m in range(3):
            e = res[m]
            if e is None:                            # not judged: no cut to bring back; a
                cut[m] = 0.0                         # first rate after samples without starts
                if rates[m] != rates[m]:             # its channel's state afresh, and a NaN
                    fresh[m] = True                  # rate makes the next one a first
                elif fresh[m]:
                    fresh[m] = False
                    self._forget_rates(m)
                continue
            span = hi[m] - lo[m]
            checked[m] = 1
            w = 1.0 / min(n[m] + 1, RES_MEMORY)
            n[m] += 1
            # clip: DRIFT_CLIP x the larger of the mean before and the last residual if of the
            # same sign (a persistent error; a glitch's return, of the other sign, is clipped)
            c = last[m] if e * last[m] > 0.0 else 0.0
            c = DRIFT_CLIP * (abs(c) if abs(c) > mean[m] else mean[m])
            mean[m] += w * (abs(e) - mean[m])
            hl = last_h[m]                           # (the change at the shorter step: for
            if h != hl and hl > 0.0:                 # noise n, e_i - b e_i-1 is n_i - (1 + b)
                if h < hl:                           # n_i-1 + b n_i-2, scaled to the
                    b = h / hl                       # variance of equal steps, b = 1)
                    d = e - last[m] * b
                else:
                    b = hl / h
                    d = e * b - last[m]
                d *= math.sqrt(6.0 / (1.0 + (1.0 + b) ** 2 + b * b))
            else:                                    # (the same step, or the first residual)
                d = e - last[m]
            rough[m] += w * (abs(d) - rough[m])
            last[m], last_h[m] = e, h
            x = cut[m]                               # what the clip cut from the residual
            if x * e < 0.0:                          # before comes back with this one, of the
                e = e + x if abs(x) < abs(e) else 0.0    # other sign (noise telescopes)
            cl = c if e > c else (-c if e < -c else e)
            cut[m] = e - cl
            e = cl
            # (the motion's speed: the smaller of the largest given rate and position change
            # per second, so that neither rates too large nor position noise shortens it)
            wd = k_r * (rm[m] if rm[m] < vm[m] else vm[m]) / span
            wd = w_fast if wd > w_fast else (w_slow if wd < w_slow else wd)
            d = drift[m] = drift[m] + e - wd * drift[m]
            d = abs(d)                               # its peak, held with the same decay (the
            p = peak[m] = d if d > peak[m] else peak[m] * (1.0 - wd)    # drift crosses zero)
            if not (p <= DRIFT_TOL * span or p <= fl[m] or p <= DRIFT_FACTOR * rough[m]):
                drifting += (m,)
        self._drifting = drifting
        return False

    def _push_node(self, t, q, rates, merge) -> None:
        if rates is None:
            y = (q[0], q[1], q[2], math.nan, math.nan, math.nan)
        else:
            y = (q[0], q[1], q[2], float(rates[0]), float(rates[1]), float(rates[2]))
        nt, ny = self._nt, self._ny
        self._t_last = t
        if nt and t - self._t_first_of_node < merge:  # one node per burst: its mean
            k = self._n_in_node = self._n_in_node + 1
            nt[-1] += (t - nt[-1]) / k
            ny[-1] = tuple(a + (b - a) / k for a, b in zip(ny[-1], y))
            self._Y[-1] = ny[-1]
            return
        self._t_first_of_node = t
        self._n_in_node = 1
        nt.append(t)
        ny.append(y)
        Y = self._Y
        Y[:-1] = Y[1:]
        Y[-1] = y
        if len(nt) > DERIV_NODES:
            del nt[0]
            del ny[0]

    def _derivatives(self, rates, accels, ts):
        """(du/dt, d2u/dt2, complete, inconsistent) at the newest sample from the local
        polynomial (degree ``DERIV_DEGREE``, least squares over the last ``DERIV_NODES`` nodes);
        accelerations of channels whose velocities are given at every node come from the
        velocity fit. ``inconsistent``: a channel estimated here misses the extrapolation of
        its older nodes by more than ``CONSISTENCY_TOL`` of their range (``rates`` and
        ``accels`` as given to ``step``: which channels are estimated; ``ts`` = cbar/(2U))."""
        nt = self._nt
        n = len(nt)
        if n < 2:
            return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), False, False
        W, h = self._weights(nt)
        Yn = self._Y[DERIV_NODES - n:]
        c1, c2, miss = W.dot(Yn).tolist()            # (3, 6): c1, c2 of the fit; the miss
        f2 = 2.0 / (h * h)
        rate = (c1[0] / h, c1[1] / h, c1[2] / h)
        acc = tuple(c1[3 + m] / h if c1[3 + m] == c1[3 + m] else c2[m] * f2 for m in range(3))
        complete = n >= DERIV_NODES
        bad = False
        if complete:
            rng = None
            ny = self._ny
            for m in range(3):
                if rates is None or rates[m] != rates[m]:
                    col = m                          # rate and acceleration from positions
                elif accels is None or accels[m] != accels[m]:
                    col = m if c1[3 + m] != c1[3 + m] else 3 + m    # acceleration only
                else:
                    continue
                e = abs(miss[col])
                fl = self._cfloor[m] if col < 3 else self._cfloor[3 + m] / ts
                y1 = ny[-1][col]
                if e <= CONSISTENCY_TOL * max(abs(y1 - ny[-2][col]), abs(y1 - ny[0][col]), fl):
                    continue                         # (within a lower bound of the range)
                if rng is None:
                    rng = (Yn.max(axis=0) - Yn.min(axis=0)).tolist()
                if not e <= CONSISTENCY_TOL * max(rng[col], fl):         # (NaN: bad)
                    bad = True
                    break
        return rate, acc, complete, bad

    def _weights(self, nt):
        """Rows c1, c2 of the least-squares polynomial fit y(x) = sum c_j x^j on the nodes,
        x = (t - t_newest sample)/h in [-1, 0] (h the span): (2, n) weights and h. Normal equations
        by Cholesky (LAPACK dposv; the clustered nodes keep them well conditioned). The node
        positions x are rounded to ``WEIGHT_QUANTUM`` and the weights cached by them, so a
        regular stream computes them once."""
        tn = self._t_last                            # evaluated at the newest sample
        h = tn - nt[0]
        key = tuple([round((ti - tn) / h * WEIGHT_QUANTUM) for ti in nt])
        W = self._weight_cache.get(key)
        if W is None:
            if len(self._weight_cache) >= WEIGHT_CACHE_SIZE:
                self._weight_cache.pop(next(iter(self._weight_cache)))
            W = self._weight_cache[key] = self._fit_weights(
                np.array([k / WEIGHT_QUANTUM for k in key]))
        return W, h

    def _fit_weights(self, x):
        n = x.size
        deg = min(DERIV_DEGREE, n - 1)
        A = x[:, None] ** self._powers[:deg + 1]
        _, sol, info = _dposv(A.T.dot(A), A.T)
        if info:                                     # (not positive definite: never seen)
            sol = np.linalg.lstsq(A, np.eye(n), rcond=None)[0]
        W = np.zeros((3, n))
        W[0] = sol[1]
        if deg >= 2:
            W[1] = sol[2]
        if deg < n - 1:              # one residual degree of freedom (or more): the row that
            R = -A[-1].dot(sol)      # gives newest value - the fit of the others at it
            R[-1] += 1.0             # (the residual at the newest node over its own weight)
            if R[-1] > 1e-12:
                W[2] = R / R[-1]
        return W

    def _envelope(self, t, q, ts, rates) -> bool:
        """After each accepted sample with rates: the running range of q per channel, each bound
        relaxing toward q with the time constant ``ENV_DECAY`` (reduced time), so that a motion
        that stops is forgotten over a few cycles; the running largest |change of q| per second
        and |given rate|, relaxing alike; whether each channel is still (range within
        ``RATES_FLOOR`` of the bound) and whether it moved since the last sample (its position
        beyond that floor, or its given rate not 0), counted if checked.

        Returns whether the estimate is young: a channel whose rate is given moves, but the
        test has not yet watched it move for ``RES_WARM`` checks (a drift of wrong rates builds
        up over the samples in which the channel moves), including its first rate after
        samples without. A still channel's move from rest, such as a step, is not the rates
        test's (not judged, ``_checked`` 0), and a channel that does not move cannot drift."""
        lo, hi, still, fl = self._env_lo, self._env_hi, self._still, self._rfloor
        checked, n_mv = self._checked, self._n_moving
        if not lo:
            lo[:], hi[:] = q, q
            self._t_env = t
            return any(r == r and r != 0.0 and checked[m] and n_mv[m] < RES_WARM
                       for m, r in enumerate(rates))
        t0, q0 = self._prev[0], self._prev[1]
        dt = t - t0
        w = min(1.0, (t - self._t_env) / (ts * ENV_DECAY))
        self._t_env = t
        rm, vm = self._env_r, self._env_v
        young = False
        for m in range(3):
            x = q[m]
            lo[m] = x if x < lo[m] else lo[m] + w * (x - lo[m])
            hi[m] = x if x > hi[m] else hi[m] + w * (x - hi[m])
            d = abs(x - q0[m])
            v = d / dt
            vm[m] = v if v > vm[m] else vm[m] + w * (v - vm[m])
            r = rates[m]
            mv = d > fl[m] or (r == r and r != 0.0)
            if r == r:                               # (NaN: not given)
                if mv and checked[m]:
                    if checked[m] == 1:
                        n_mv[m] += 1
                    young = young or n_mv[m] < RES_WARM
                r = abs(r)
                rm[m] = r if r > rm[m] else rm[m] + w * (r - rm[m])
            # still: 2 (not checked); the sample after it moved: 1 (not checked either, a return
            # from a move of one sample); then 0 (checked)
            still[m] = 2 if hi[m] - lo[m] <= fl[m] else (still[m] - 1 if still[m] else 0)
        return young

    def _startup(self, q, r, a, ds, complete) -> int:
        """WARMING_UP until the start-up transient is below ``STARTUP_DECAY`` (see
        docs/estimation.md §3.3); 0 once settled."""
        self._s += ds
        qa = np.array(q)
        if self._q0 is None:
            self._q0 = qa
            self._lo = qa.copy()
            self._hi = qa.copy()
        else:
            np.minimum(self._lo, qa, out=self._lo)
            np.maximum(self._hi, qa, out=self._hi)
        np.maximum(self._rmax, np.abs(r), out=self._rmax)
        if self._start is None:
            if not complete and len(self._nt) < REST_NODES:
                return int(Status.WARMING_UP)
            b = self._bounds
            rest = bool(np.all(self._hi - self._lo <= REST_TOL * (b.q if b else 1.0)))
            if rest:
                rb = self._rmax_b if b else (1.0, 1.0, 1.0)
                ab = self._amax_b if b else (1.0, 1.0, 1.0)
                rest = all(abs(r[m]) <= REST_TOL * rb[m] and abs(a[m]) <= REST_TOL * ab[m]
                           for m in range(3))
            self._start = rest
            if rest:                                 # the model's assumption holds
                self._settled = True
                return 0
        beta = self.model.beta
        X = np.minimum(self._rmax[:, None] / beta, (self._hi - self._lo)[:, None])   # (3, L)
        Wt = (self._Cabs * X).sum(axis=1)                                           # (2, L)
        tot = Wt.sum(axis=1)
        decay = np.exp(-beta * self._s)
        left = Wt @ decay
        # (a weighted mean of the decays: never above the slowest, so the start-up ends at
        # s = ln(1/STARTUP_DECAY)/beta_min at the latest, even before any motion is seen)
        if (tot.all() and np.all(left <= STARTUP_DECAY * tot)) or decay[0] <= STARTUP_DECAY:
            self._settled = True
            return 0
        return int(Status.WARMING_UP)

    def _cached_step(self, ds):
        """Step matrix for ds, cached on a logarithmic grid of ds (``DS_QUANTUM``): exact for
        the grid value, within 5e-4 of the sample's. The cache holds ``STEP_CACHE_BYTES``."""
        key = round(math.log(ds) * DS_QUANTUM)
        cache = self._step_cache
        G = self._step_matrix(math.exp(key / DS_QUANTUM))
        if len(cache) * G.nbytes >= STEP_CACHE_BYTES:
            cache.pop(next(iter(cache)))
        cache[key] = G
        return G

    def _step_matrix(self, ds):
        """G with [outputs; x1] = G [x0, u, u', u'', u'_0, u_0] for one exact step of ds.

        x' = -beta x + u'(s), with u(s) the cubic Hermite interpolant of the displacements and
        rates at both ends (so the states see exactly the displacement change u_1 - u_0):
        x1 = phi x0 + ds [ (du/ds)(6 J1 - 6 J2) + u'_0 (3 J2 - 4 J1 + J0) + u'_1 (3 J2 - 2 J1) ]
        with J_n = int_0^1 e^{-b (1 - s)} s^n ds, b = beta ds."""
        beta = self._beta3
        nx, L = beta.size, beta.size // 3
        b = beta * ds
        phi = np.exp(-b)
        J0, J1, J2 = hermite_moments(b)
        c_du = 6.0 * (J1 - J2)                       # per (u_1 - u_0)
        c_r0 = ds * (3.0 * J2 - 4.0 * J1 + J0)
        c_r1 = ds * (3.0 * J2 - 2.0 * J1)
        mode = np.repeat(np.arange(3), L)
        rows = np.arange(nx)
        S = np.zeros((nx, nx + 15))                  # x1 = S [x0, u, u', u'', u'_0, u_0]
        S[rows, rows] = phi
        S[rows, nx + mode] = c_du
        S[rows, nx + 12 + mode] = -c_du
        S[rows, nx + 3 + mode] = c_r1
        S[rows, nx + 9 + mode] = c_r0
        Y = self._Mx @ S                             # outputs from the new states
        Y[:, nx:nx + 9] += self._Mq
        return np.ascontiguousarray(np.concatenate([Y, S], axis=0))


def hermite_moments(b):
    """J_n(b) = int_0^1 exp(-b (1 - s)) s^n ds, n = 0, 1, 2 (series for small b)."""
    b = np.asarray(b, dtype=float)
    J0 = np.empty_like(b)
    J1 = np.empty_like(b)
    J2 = np.empty_like(b)
    small = b < SERIES_BELOW
    if small.any():
        x = b[small]
        # J_n = sum_k (-x)^k n! / (n + k + 1)!
        s0 = np.zeros_like(x)
        s1 = np.zeros_like(x)
        s2 = np.zeros_like(x)
        term = np.ones_like(x)                       # (-x)^k
        for k in range(24):
            s0 += term / math.factorial(k + 1)
            s1 += term / math.factorial(k + 2)
            s2 += 2.0 * term / math.factorial(k + 3)
            term = term * -x
        J0[small], J1[small], J2[small] = s0, s1, s2
    big = ~small
    if big.any():
        x = b[big]
        j0 = -np.expm1(-x) / x
        j1 = (1.0 - j0) / x
        J0[big], J1[big], J2[big] = j0, j1, (1.0 - 2.0 * j1) / x
    return J0, J1, J2


_WARMING_UP = int(Status.WARMING_UP)                 # (ints: no enum arithmetic per sample)
_IMPLAUSIBLE = int(Status.IMPLAUSIBLE)


def _curvature_allowance(nt, col, t) -> float:
    """The error bound |q''| d (d + h) / 2 of the linear extrapolation from the last two nodes
    (h apart) to t (d beyond the last), with |q''| the largest second divided difference (x 2)
    of the nodes (times nt, values col)."""
    c = 0.0
    for i in range(len(nt) - 2):
        ta, tb, tc = nt[i], nt[i + 1], nt[i + 2]
        s1 = (col[i + 1] - col[i]) / (tb - ta)
        s2 = (col[i + 2] - col[i + 1]) / (tc - tb)
        c = max(c, 2.0 * abs(s2 - s1) / (tc - ta))
    d = t - nt[-1]
    return 0.5 * c * d * (d + nt[-1] - nt[-2])


def _has_nan(v) -> bool:
    return v[0] != v[0] or v[1] != v[1] or v[2] != v[2]
