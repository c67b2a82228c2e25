"""Streaming ULLT load estimator: kinematics samples in, instantaneous loads and LEV warning out.

Feed samples ``(t, heave, pitch, flap, U)`` one at a time to ``LoadEstimator.update``; each
call returns a ``LoadEstimate`` for that instant. Two modes share one API:

``harmonic``
    For periodic flapping. The fundamental frequency is tracked from the kinematics (period
    from interpolated zero crossings, refined by a Gauss-Newton step of the least-squares fit),
    the fundamental and N harmonics of every channel are fitted over a sliding window of whole
    cycles, each harmonic gets the exact ULLT response from the transfer table, and the loads
    are reconstructed at the latest sample. Also reports the per-section LESP amplitude (the
    cycle peak of |LESP|, the paper's indicator of LEV strength) and the harmonic amplitudes.
    When the period changes the tracker drops the old cycles and reports ``UNLOCKED`` until a
    full window at the new frequency is in.

``state_space``
    Causal, for any motion. Every transfer function H(p) of the table (p = ik, the Laplace
    variable in reduced time s = 2Ut/cbar) is fitted in Roger's form

        H(p) = E0 + E1 p + E2 p^2 + sum_l G_l / (p + beta_l),   E0 = H(0) - sum_l G_l / beta_l,

    with lag poles beta_l shared by all outputs (optimised once), realised as

        H(p) = H(0) + E1 p + E2 p^2 + sum_l C_l p / (p + beta_l),   C_l = -G_l / beta_l,

    so the steady value H(0) is exact and no large lag terms cancel at low frequency. Lag
    states x_l' = -beta_l x_l + u' are advanced exactly over each sample's own ds for a rate
    linear over the step; the rates and accelerations are given, or estimated from the last
    four samples by the derivatives of their cubic interpolant.

Inputs are the modes of ``transfer.MODES``: heave h [m] (per h0* = h/cbar inside), pitch
alpha [rad] about ``pivot``, flap beta [rad]. All loads follow ``conventions``.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

from .conventions import LESP_CRITICAL_PAPER
from .geometry import Wing
from .transfer import MODES, TransferTable
from .ullt import DEFAULT_TERMS, default_stations

__all__ = ["Status", "EstimatorConfig", "LoadEstimate", "LoadEstimator", "StateSpaceModel",
           "RejectedSample"]


class Status(enum.IntFlag):
    """Validity bits of an estimate (0 = valid); the same values as ullt_msgs/WingLoads."""
    OK = 0
    WARMING_UP = 1
    FREQUENCY_OUT_OF_RANGE = 2
    SPEED_TOO_LOW = 4
    UNLOCKED = 8
    MODEL_REBUILDING = 16


class RejectedSample(ValueError):
    """A sample that cannot be used (non-finite, out of order, repeated stamp, bad speed)."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class EstimatorConfig:
    """What the estimator needs: a dimensional wing and the flow and model settings."""
    wing: Wing
    density: float = 1000.0          # rho [kg/m^3]
    speed: float = 0.1               # default U [m/s] when a sample carries none
    pivot: float = 0.25              # pitch axis x_p, chord fraction
    xm: float = 0.5                  # moment reference x_m, chord fraction
    lesp_critical: float = LESP_CRITICAL_PAPER
    n_stations: int = 32
    mode: str = "harmonic"           # "harmonic" | "state_space"
    n_harmonics: int = 3
    window_cycles: float = 2.0       # harmonic: fit window in cycles
    k_max: float = 4.0               # transfer table range
    n_k: int = 200
    n_terms: int = DEFAULT_TERMS
    n_lags: int = 8                  # state_space: lag poles
    min_speed: float = 1e-3          # [m/s]
    max_window_samples: int = 20000

    def __post_init__(self):
        checks = [("density", self.density > 0), ("speed", self.speed > 0),
                  ("pivot", 0 <= self.pivot <= 1), ("xm", 0 <= self.xm <= 1),
                  ("lesp_critical", self.lesp_critical > 0), ("n_stations", self.n_stations >= 1),
                  ("mode", self.mode in ("harmonic", "state_space")),
                  ("n_harmonics", 1 <= self.n_harmonics <= 16),
                  ("window_cycles", self.window_cycles >= 1), ("k_max", self.k_max > 0),
                  ("n_lags", 1 <= self.n_lags <= 12), ("min_speed", self.min_speed > 0)]
        for name, ok in checks:
            if not ok:
                raise ValueError(f"invalid estimator setting {name}={getattr(self, name)!r}")

    @property
    def stations(self) -> np.ndarray:
        return default_stations(self.n_stations)


@dataclass
class LoadEstimate:
    """Loads at one sample instant. Values are NaN where the estimate is not valid."""
    t: float
    CL: float
    CM: float
    lift: float                 # [N]
    moment: float               # [N m] about x_m, nose-up
    cl: np.ndarray
    cm: np.ndarray
    lesp: np.ndarray
    lev_flags: np.ndarray       # |LESP| > LESP_crit per section
    lev_warning: bool
    status: Status
    speed: float
    k: float                    # reduced frequency of the tracked fundamental (NaN if none)
    frequency: float            # [Hz] (NaN if none)
    lesp_amplitude: np.ndarray | None = None     # harmonic mode: cycle peak of |LESP|
    harmonics: np.ndarray | None = None          # harmonic mode: (3, N+1) complex per mode

    @property
    def valid(self) -> bool:
        return self.status == Status.OK


# ------------------------------------------------------------------------------------------
# state-space fit of the transfer functions
# ------------------------------------------------------------------------------------------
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
        H = _stack_outputs(tv)                                     # (n_out, 3, nk)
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


def _stack_outputs(tv) -> np.ndarray:
    """(n_out, 3, nk): CL, CM, cl_j, cm_j, lesp_j."""
    return np.concatenate([tv.CL[None], tv.CM[None], tv.cl.transpose(1, 0, 2),
                           tv.cm.transpose(1, 0, 2), tv.lesp.transpose(1, 0, 2)], axis=0)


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


# ------------------------------------------------------------------------------------------
# the estimator
# ------------------------------------------------------------------------------------------
class LoadEstimator:
    """Streaming estimator; one instance per wing. Not thread-safe: call from one thread."""

    def __init__(self, config: EstimatorConfig, table: TransferTable | None = None,
                 model: StateSpaceModel | None = None):
        self.config = config
        self.wing = config.wing
        self.cbar = config.wing.mean_chord
        self.table = table or TransferTable.build(
            config.wing, k_max=config.k_max, n_k=config.n_k, stations=config.stations,
            pivot=config.pivot, xm=config.xm, n_terms=config.n_terms)
        self.n_st = self.table.stations.size
        self.model = None
        if config.mode == "state_space":
            self.model = model or StateSpaceModel.fit(self.table, config.n_lags)
            m = self.model
            L = m.beta.size
            # output matrix acting on z = [u(3), u'(3), u''(3), x(3L)]
            self._M = np.concatenate([m.E0, m.E1, m.E2, m.C.reshape(m.C.shape[0], 3 * L)],
                                     axis=1)
        self.reset()

    # -- state ---------------------------------------------------------------------------
    def reset(self) -> None:
        cap = self.config.max_window_samples
        self._t = np.empty(cap)
        self._q = np.empty((cap, 3))
        self._u = np.empty(cap)
        self._n = 0                 # samples in the buffer
        self._last_t = -math.inf
        self._count = 0
        # harmonic
        self._omega = math.nan
        self._Z = None              # (n_out, N+1) complex output coefficients
        self._t_ref = 0.0
        self._since_fit = 0
        self._refit_every = 8
        self._locked = False
        self._status_h = Status.WARMING_UP
        self._lesp_amp = None
        self._harm = None
        self._period_hist = []
        # state space
        self._x = None
        self._hist = []             # last samples (t, q) for derivative estimates

    @property
    def n_outputs(self) -> int:
        return 2 + 3 * self.n_st

    # -- validation ----------------------------------------------------------------------
    def _check(self, t, q, U):
        if not math.isfinite(t):
            raise RejectedSample("non_finite", f"sample time {t!r} is not finite")
        if not all(math.isfinite(v) for v in q):
            raise RejectedSample("non_finite", f"kinematics {tuple(q)!r} not finite at t={t:.6f}")
        if not math.isfinite(U) or U <= 0:
            raise RejectedSample("bad_speed", f"freestream speed {U!r} m/s must be finite and > 0")
        if t == self._last_t:
            raise RejectedSample("repeated_stamp", f"repeated stamp t={t:.9f}")
        if t < self._last_t:
            raise RejectedSample("out_of_order",
                                 f"stamp t={t:.9f} is older than the last ({self._last_t:.9f})")

    def update(self, t: float, heave: float = 0.0, pitch: float = 0.0, flap: float = 0.0,
               speed: float | None = None, rates=None, accels=None) -> LoadEstimate:
        """Take one sample (SI units, radians) and return the loads at time ``t``.

        ``rates`` / ``accels``: optional (heave, pitch, flap) derivatives; NaN entries or None
        mean "estimate". Raises ``RejectedSample`` (the estimator state is unchanged) for a
        sample that cannot be used.
        """
        U = self.config.speed if speed is None or (isinstance(speed, float) and math.isnan(speed)) \
            else float(speed)
        t = float(t)
        q = (float(heave) / self.cbar, float(pitch), float(flap))
        self._check(t, q, U)
        self._last_t = t
        self._count += 1
        if self.config.mode == "harmonic":
            return self._update_harmonic(t, q, U)
        return self._update_state_space(t, q, U, rates, accels)

    # -- helpers ---------------------------------------------------------------------------
    def _dimensional(self, t, U, out, status, k, lesp_amp=None, harm=None) -> LoadEstimate:
        n = self.n_st
        CL, CM = out[0], out[1]
        cl, cm, lesp = out[2:2 + n], out[2 + n:2 + 2 * n], out[2 + 2 * n:]
        qS = 0.5 * self.config.density * U * U * self.wing.area
        if status & (Status.WARMING_UP | Status.UNLOCKED | Status.SPEED_TOO_LOW
                     | Status.FREQUENCY_OUT_OF_RANGE | Status.MODEL_REBUILDING):
            nan = np.full(n, np.nan)
            return LoadEstimate(t, math.nan, math.nan, math.nan, math.nan, nan, nan.copy(),
                                nan.copy(), np.zeros(n, bool), False, status, U, k,
                                _freq(k, U, self.cbar), None, None)
        flags = np.abs(lesp) > self.config.lesp_critical
        return LoadEstimate(t, float(CL), float(CM), float(qS * CL), float(qS * self.cbar * CM),
                            cl, cm, lesp, flags, bool(flags.any()), status, U, k,
                            _freq(k, U, self.cbar), lesp_amp, harm)

    def _push(self, t, q, U):
        cap = self._t.size
        if self._n == cap:                       # drop the oldest half (amortised O(1))
            h = cap // 2
            self._t[:cap - h] = self._t[h:]
            self._q[:cap - h] = self._q[h:]
            self._u[:cap - h] = self._u[h:]
            self._n = cap - h
        i = self._n
        self._t[i] = t
        self._q[i] = q
        self._u[i] = U
        self._n = i + 1

    # -- harmonic mode ----------------------------------------------------------------------
    def _update_harmonic(self, t, q, U) -> LoadEstimate:
        self._push(t, q, U)
        self._since_fit += 1
        if self._since_fit >= self._refit_every or self._Z is None:
            self._refit()
            self._since_fit = 0
        status = self._status_h
        if U < self.config.min_speed:
            status |= Status.SPEED_TOO_LOW
        k = self._omega * self.cbar / (2 * U) if math.isfinite(self._omega) else math.nan
        if self._Z is None or status:
            return self._dimensional(t, U, np.zeros(self.n_outputs),
                                     status or Status.WARMING_UP, k)
        N = self._Z.shape[1] - 1
        ph = np.exp(1j * self._omega * (t - self._t_ref) * np.arange(N + 1))
        out = (self._Z @ ph).real
        return self._dimensional(t, U, out, status, k, self._lesp_amp, self._harm)

    def _refit(self) -> None:
        cfg = self.config
        n = self._n
        t = self._t[:n]
        q = self._q[:n]
        self._Z = None
        if n < 16:
            self._status_h = Status.WARMING_UP
            return
        # dominant channel, measured in "load-equivalent" units (heave per h0*, angles in rad)
        dev = q - q.mean(axis=0)
        ch = int(np.argmax(np.abs(dev).max(axis=0)))
        x = dev[:, ch]
        amp = np.abs(x).max()
        if amp == 0.0:
            self._status_h = Status.WARMING_UP       # no motion: nothing periodic to lock on
            return
        tc = _upward_crossings(t, x, 0.1 * amp)
        if tc.size < 2:
            self._status_h = Status.WARMING_UP
            return
        periods = np.diff(tc)
        # a period change: keep only the cycles at the new period
        if periods.size >= 2:
            ref = np.median(periods[:-1])
            if abs(periods[-1] - ref) > 0.03 * ref:
                keep = t >= tc[-2] - 1e-12
                self._trim(keep)
                self._status_h = Status.UNLOCKED
                self._locked = False
                return
        T = float(np.mean(periods))
        omega = 2 * math.pi / T
        # window: the last window_cycles cycles
        span = t[-1] - t[0]
        need = cfg.window_cycles * T
        if span < need * 0.999:
            self._status_h = Status.UNLOCKED if self._locked else Status.WARMING_UP
            self._omega = omega
            return
        start = np.searchsorted(t, t[-1] - need)
        if start > 0 and start > n // 2:
            self._trim(np.arange(n) >= start - 1)
            n = self._n
            t, q = self._t[:n], self._q[:n]
            start = 1
        tw, qw = t[start:], q[start:]
        t_ref = float(tw[-1])
        N = cfg.n_harmonics
        omega, coef, rel_res = _harmonic_fit(tw - t_ref, qw, omega, N)
        Uw = float(self._u[start:n].mean())
        k0 = omega * self.cbar / (2 * Uw)
        ks = k0 * np.arange(N + 1)
        self._omega = omega
        self._t_ref = t_ref
        status = Status.OK
        if ks[1] > self.table.k_max or ks[1] <= 0:
            self._status_h = Status.FREQUENCY_OUT_OF_RANGE
            return
        if rel_res > 0.05:
            self._status_h = Status.UNLOCKED
            self._locked = False
            return
        # harmonics above the table's range are dropped if they carry (almost) nothing
        Q = coef                                            # (N+1, 3) complex amplitudes
        over = ks > self.table.k_max
        if over.any():
            if np.abs(Q[over]).max() > 0.01 * np.abs(Q[1:]).max():
                self._status_h = Status.FREQUENCY_OUT_OF_RANGE
                return
            Q = Q.copy()
            Q[over] = 0
        H = _stack_outputs(self.table.evaluate(ks))         # (n_out, 3, N+1)
        self._Z = Z = np.einsum("omn,nm->on", H, Q)         # output amplitude per harmonic
        # cycle peak of |LESP| per section
        phase = np.exp(1j * np.outer(np.arange(N + 1), np.linspace(0, 2 * math.pi, 64,
                                                                    endpoint=False)))
        lesp_t = (Z[2 + 2 * self.n_st:] @ phase).real
        self._lesp_amp = np.abs(lesp_t).max(axis=1)
        self._harm = Q.T.copy()
        self._locked = True
        self._status_h = status
        spc = max(1.0, (tw.size - 1) / (tw[-1] - tw[0]) * T)   # samples per cycle
        self._refit_every = int(max(1, min(256, spc // 16)))

    def _trim(self, keep: np.ndarray) -> None:
        idx = np.flatnonzero(keep)
        m = idx.size
        self._t[:m] = self._t[idx]
        self._q[:m] = self._q[idx]
        self._u[:m] = self._u[idx]
        self._n = m

    # -- state-space mode ----------------------------------------------------------------
    def _update_state_space(self, t, q, U, rates, accels) -> LoadEstimate:
        m = self.model
        u = np.asarray(q)
        status = Status.OK
        if U < self.config.min_speed:
            status |= Status.SPEED_TOO_LOW
        hist = self._hist
        hist.append((t, u))
        if len(hist) > 4:
            del hist[0]
        # derivatives in time, then in reduced time s = 2 U t / cbar
        d1 = _given(rates, self.cbar)
        d2 = _given(accels, self.cbar)
        if d1 is None or np.isnan(d1).any() or d2 is None or np.isnan(d2).any():
            if len(hist) < 4:
                status |= Status.WARMING_UP
                e1 = e2 = np.zeros(3)
            else:
                e1, e2 = _endpoint_derivatives(hist)
            d1 = e1 if d1 is None else np.where(np.isnan(d1), e1, d1)
            d2 = e2 if d2 is None else np.where(np.isnan(d2), e2, d2)
        ts = self.cbar / (2.0 * U)
        r = d1 * ts                               # u' = du/ds
        if self._x is None:                       # at rest before the first sample
            self._x = np.zeros((3, m.beta.size))
        else:
            t0, r0 = self._prev
            ds = (t - t0) / ts
            bd = m.beta * ds
            phi = np.exp(-bd)
            a = -np.expm1(-bd) / m.beta
            b = (ds - a) / bd
            self._x = phi * self._x + a * r0[:, None] + b * (r - r0)[:, None]
        self._prev = (t, r)
        z = np.concatenate([u, r, d2 * ts * ts, self._x.ravel()])
        out = self._M @ z
        return self._dimensional(t, U, out, status, math.nan)


def _freq(k, U, cbar):
    return k * 2 * U / cbar / (2 * math.pi) if math.isfinite(k) else math.nan


def _given(v, cbar):
    if v is None:
        return None
    a = np.array(v, dtype=float)
    a[0] /= cbar
    return a


def _endpoint_derivatives(hist):
    """First and second time derivatives at the last of four samples (cubic interpolant)."""
    t = np.array([h[0] for h in hist])
    Y = np.array([h[1] for h in hist])                 # (4, 3)
    x = t - t[-1]
    # Lagrange basis derivatives at x = 0 for nodes x_j (x_3 = 0)
    w1 = np.empty(4)
    w2 = np.empty(4)
    for j in range(4):
        others = [x[i] for i in range(4) if i != j]
        den = np.prod([x[j] - o for o in others])
        a, b, c = others
        # L_j(x) = (x-a)(x-b)(x-c)/den
        w1[j] = (a * b + a * c + b * c) / den           # derivative at 0
        w2[j] = -2.0 * (a + b + c) / den                # second derivative at 0
    return w1 @ Y, w2 @ Y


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


def _harmonic_fit(tau, q, omega, N, iters=3):
    """Least-squares fit q ~ sum_n Re(Q_n e^{i n omega tau}) with Gauss-Newton on omega.

    Returns (omega, Q (N+1, 3) complex, relative rms residual)."""
    n = np.arange(N + 1)
    for _ in range(iters + 1):
        wt = np.outer(tau, n * omega)
        A = np.concatenate([np.cos(wt), -np.sin(wt[:, 1:])], axis=1)   # (M, 2N+1)
        c, *_ = np.linalg.lstsq(A, q, rcond=None)
        a, b = c[:N + 1], np.concatenate([np.zeros((1, q.shape[1])), c[N + 1:]])
        # d/domega of sum a cos(n w t) - b sin(n w t) = -t n (a sin + b cos)
        J = (-tau[:, None, None] * n[None, :, None]
             * (a[None] * np.sin(wt)[..., None] + b[None] * np.cos(wt)[..., None])).sum(axis=1)
        r = q - A @ c
        num = float(np.sum(J * r))
        den = float(np.sum(J * J))
        if den == 0:
            break
        step = num / den
        omega += step
        if abs(step) < 1e-12 * omega:
            break
    wt = np.outer(tau, n * omega)
    A = np.concatenate([np.cos(wt), -np.sin(wt[:, 1:])], axis=1)
    c, *_ = np.linalg.lstsq(A, q, rcond=None)
    r = q - A @ c
    scale = np.sqrt(np.mean((q - q.mean(axis=0)) ** 2))
    rel = float(np.sqrt(np.mean(r ** 2)) / scale) if scale > 0 else 0.0
    Q = c[:N + 1].astype(complex)
    Q[1:] += 1j * c[N + 1:]
    return omega, Q, rel
