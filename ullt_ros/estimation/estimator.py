"""Streaming ULLT load estimator: kinematics samples in, instantaneous loads and LEV warning out.

Feed samples one at a time to ``LoadEstimator.push`` (a ``Sample`` with an integer-nanosecond
stamp) or ``LoadEstimator.update`` (float seconds); each call returns a ``LoadEstimate`` for
that instant. Two strategies share this facade, chosen by ``EstimatorConfig.mode``:

``harmonic`` (``estimation.harmonic``)
    For periodic flapping: tracks the fundamental, fits N harmonics over whole cycles and
    applies the exact ULLT response to each.
``state_space`` (``estimation.state_space``)
    Causal, for any motion: a Roger-form rational fit of every transfer function, stepped
    exactly over each sample's dt. Starts from rest.

The facade validates samples against the plausibility bounds (``RejectedSample`` leaves the
state unchanged), handles stamp jumps (held, then forgotten as a glitch or resynchronised on as
a new timeline), converts heave to h/cbar and a sample's own pitch axis to the model's, keeps
time relative to the first sample of the timeline and turns the strategy's stacked outputs into
a ``LoadEstimate``, valid only when every number is finite and within its bound (else
IMPLAUSIBLE). Inputs are the modes of
``core.transfer.MODES``: heave h [m], pitch alpha [rad] about ``pivot``, flap beta [rad]. All
loads follow ``core.conventions``; the theory is in docs/estimation.md.
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field

import numpy as np

from ullt_ros.core.conventions import LESP_CRITICAL_PAPER, frequency_hz
from ullt_ros.core.geometry import Wing
from ullt_ros.core.transfer import TransferTable
from ullt_ros.core.ullt import DEFAULT_TERMS, default_stations, station_weights
from ullt_ros.estimation.block import EstimateBlock, SampleBlock
from ullt_ros.estimation.bounds import Bounds
from ullt_ros.estimation.harmonic import HarmonicTracker
from ullt_ros.estimation.outputs import INVALID_BITS, Status
from ullt_ros.estimation.sample import NS_PER_S, RejectedSample, Sample
from ullt_ros.estimation.state_space import (SPIKE_CONFIRM, Resync, StateSpaceModel,
                                             StateSpaceStepper)

__all__ = ["Status", "EstimatorConfig", "LoadEstimate", "LoadEstimator", "ModelInfo",
           "RejectedSample", "Sample", "MODES"]

#: the estimator modes (strategies), in one place
MODES = ("harmonic", "state_space")

# -- stamp handling (docs/estimation.md §5), each with its reason ----------------------------
#: default gap limit: this many times the largest recent interval (jitter, drops and bursts
#: stay below it; a pause or a clock jump does not)
GAP_FACTOR = 4
#: ... over this many accepted intervals
GAP_HISTORY = 32
#: ... once this many are known; before, GAP_START_CHORDS chord lengths of travel (cbar/U each)
GAP_MIN_INTERVALS = 4
GAP_START_CHORDS = 100.0
#: the learned gap is never shorter than this many chord lengths of travel, so that a burst
#: of closely spaced stamps does not make every later sample of a normal stream a "jump"
GAP_FLOOR_CHORDS = 0.5
#: a held forward jump J is also confirmed by the next sample J later (+-this fraction of J):
#: the stream goes on at a rate lower than the gap limit allows (a 100 Hz stream now at 5 Hz)
RATE_DROP_TOLERANCE = 0.25
#: a speed that differs from the last accepted sample's by more than this fraction of the
#: larger of the two is refused ("outlier"): a freestream does not halve or double between
#: two samples (a glitch of 300 m/s inside the 340 m/s bound gave a valid lift of 2e5 N,
#: and in harmonic mode moved the window's mean speed, so k, for a whole window);
#: SPEED_CONFIRM of them in a row are a real change: the estimator resynchronises on it
SPEED_JUMP = 0.5
SPEED_CONFIRM = SPIKE_CONFIRM        # (the positions' rule: that many in a row are real)
#: stamps beyond +-MAX_STAMP_S (3,200 years) are garbage, refused ("bad_stamp")
MAX_STAMP_S = 1e11
MAX_STAMP_NS = round(MAX_STAMP_S * NS_PER_S)

# status bits as ints (no enum arithmetic per sample)
_WARMING_UP = int(Status.WARMING_UP)
_SPEED_TOO_LOW = int(Status.SPEED_TOO_LOW)
_RESYNC = int(Status.RESYNC)
_IMPLAUSIBLE = int(Status.IMPLAUSIBLE)
_TWO_PI = 2 * math.pi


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
    mode: str = "harmonic"           # one of MODES
    n_harmonics: int = 3
    window_cycles: float = 2.0       # harmonic: fit window in cycles
    k_max: float = 4.0               # transfer table range
    n_k: int = 200
    n_terms: int = DEFAULT_TERMS
    n_lags: int = 8                  # state_space: lag poles
    min_speed: float = 1e-3          # [m/s]
    max_window_samples: int = 20000
    lesp_limited_suction: bool = False   # suction above LESP_crit not realised (LEV)
    # plausibility bounds (estimation.bounds, docs/estimation.md §4): samples outside are
    # rejected as "implausible", estimates outside the derived output bounds are IMPLAUSIBLE
    max_heave_chords: float = 10.0   # |heave| <= max(max_heave_chords cbar, max_heave_spans b)
    max_heave_spans: float = 1.0
    max_pitch: float = math.pi / 2   # |pitch| [rad]
    max_flap: float = math.pi / 2    # |flap| [rad]
    max_heave_rate: float = 4.0      # |hdot| <= this x U; also the flap tip's |betadot| b/2
    max_pitch_rate: float = 4.0      # |alphadot| <= this x 2U/cbar (reduced pitch rate)
    max_reduced_frequency: float = 8.0   # accelerations <= rate bound x this x 2U/cbar
    max_speed: float = 340.0         # U [m/s] (incompressible theory)
    max_gap: float | None = None     # [s] stamp jump that resynchronises; None: adaptive (§5)
    use_input_rates: bool = True     # False: rates / accelerations of samples ignored (estimated)

    def __post_init__(self):
        checks = [("density", self.density > 0), ("speed", self.speed > 0),
                  ("pivot", 0 <= self.pivot <= 1), ("xm", 0 <= self.xm <= 1),
                  ("lesp_critical", self.lesp_critical > 0), ("n_stations", self.n_stations >= 1),
                  ("mode", self.mode in MODES),
                  ("n_harmonics", 1 <= self.n_harmonics <= 16),
                  ("window_cycles", self.window_cycles >= 1), ("k_max", self.k_max > 0),
                  ("n_lags", 1 <= self.n_lags <= 12), ("min_speed", self.min_speed > 0)]
        for name in ("max_heave_chords", "max_heave_spans", "max_pitch", "max_flap",
                     "max_heave_rate", "max_pitch_rate", "max_reduced_frequency", "max_speed"):
            v = getattr(self, name)
            checks.append((name, isinstance(v, (int, float)) and 0 < v < math.inf))
        checks.append(("max_speed", self.max_speed > self.min_speed))
        checks.append(("max_gap", self.max_gap is None or 0 < self.max_gap < math.inf))
        for name, ok in checks:
            if not ok:
                raise ValueError(f"invalid estimator setting {name}={getattr(self, name)!r}")

    @property
    def stations(self) -> np.ndarray:
        return default_stations(self.n_stations)


@dataclass(frozen=True)
class ModelInfo:
    """The per-model constants every consumer of an estimate needs (message encoders, the
    Rerun view, replay): one object per configuration, shared by its estimates."""
    mode: str
    stations: np.ndarray        # y/s
    xm: float                   # moment reference, chord fraction
    pivot: float                # pitch axis, chord fraction
    lesp_critical: float
    planform: str
    aspect_ratio: float
    span: float                 # [m]
    mean_chord: float           # cbar [m]
    area: float                 # S [m^2]
    density: float              # rho [kg/m^3]
    chords: np.ndarray          # c(y) [m] at the stations
    weights: np.ndarray         # chord weights: sum w f = (1/S) int f c dy

    @classmethod
    def of(cls, config: EstimatorConfig, stations: np.ndarray) -> "ModelInfo":
        w = config.wing
        return cls(config.mode, stations, config.xm, config.pivot, config.lesp_critical,
                   w.planform, w.aspect_ratio, w.span, w.mean_chord, w.area, config.density,
                   w.chord(stations * w.semispan), station_weights(w, stations))


@dataclass
class LoadEstimate:
    """Loads at one sample instant. Values are NaN where the estimate is not valid."""
    t: float                    # stamp [s] (absolute, as given)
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
    stamp_ns: int = 0           # the sample's stamp [ns]
    info: ModelInfo | None = field(default=None, repr=False)
    CT: float = math.nan        # thrust coefficient on 1/2 rho U^2 S, forward (LESP-limited
    CS: float = math.nan        #   when the option is on); CS: leading-edge suction (attached)
    CT_loss: float = math.nan   # thrust lost to the LESP limit (0 when the option is off)
    CP: float = math.nan        # power coefficient on 1/2 rho U^3 S (work done on the fluid)
    thrust: float = math.nan    # [N], forward
    power: float = math.nan     # [W]
    ct: np.ndarray | None = None    # sectional thrust (chordwise force) coefficient c_t(y)
    cs: np.ndarray | None = None    # sectional suction coefficient c_s(y)

    @property
    def valid(self) -> bool:
        return self.status == Status.OK


class LoadEstimator:
    """Streaming estimator; one instance per wing. Not thread-safe: call from one thread.

    Per-sample work is a few small numpy operations (the model-only constants, such as the
    weighted span sums of the power, are precomputed); the harmonic mode refits its window
    ``refits_per_cycle`` times a cycle (least squares over at most 256 samples).

    Robustness (docs/estimation.md §4-§5): samples outside the plausibility bounds are
    rejected ("implausible"); an estimate with a number outside the output bounds is
    IMPLAUSIBLE (values NaN); a stamp jump beyond the gap limit, an outlier run or a corrupted
    state resynchronises the strategy (reset), reported as RESYNC until valid again."""

    def __init__(self, config: EstimatorConfig, table: TransferTable | None = None,
                 model: StateSpaceModel | None = None, refits_per_cycle: int = 2):
        self.wing = config.wing
        self.cbar = config.wing.mean_chord
        self.table = table or TransferTable.build(
            config.wing, k_max=config.k_max, n_k=config.n_k, stations=config.stations,
            pivot=config.pivot, xm=config.xm, n_terms=config.n_terms)
        self.n_st = self.table.stations.size
        self.model: StateSpaceModel | None = None
        self._strategy: HarmonicTracker | StateSpaceStepper
        if config.mode == "state_space":
            self.model = model or StateSpaceModel.fit(self.table, config.n_lags)
            self._strategy = StateSpaceStepper(self.model, self.cbar)
        else:
            self._strategy = HarmonicTracker(
                self.table, self.cbar, n_harmonics=config.n_harmonics,
                window_cycles=config.window_cycles, capacity=config.max_window_samples,
                refits_per_cycle=refits_per_cycle)
        self.config = config
        self.reset()

    @property
    def config(self) -> EstimatorConfig:
        return self._config

    @config.setter
    def config(self, config: EstimatorConfig) -> None:
        """Flow settings (density, default speed, min speed, LESP_crit, the use of the input
        rates) and the plausibility bounds may change at any time; the geometry and model
        settings need a new estimator."""
        self._config = config
        self.info = ModelInfo.of(config, self.table.stations)
        self._qS = 0.5 * config.density * self.wing.area          # per U^2
        self._abs_y = np.abs(self.table.stations) * self.wing.semispan
        # the power is linear in the outputs: rows giving sum w C_l, sum w |y| C_l,
        # sum w c C_l and sum w c C_m of a stacked output vector (``_power``)
        n, w, c = self.n_st, self.info.weights, self.info.chords
        rows = np.zeros((4, 2 + 3 * n))
        rows[0, 2:2 + n] = w
        rows[1, 2:2 + n] = w * self._abs_y
        rows[2, 2:2 + n] = w * c
        rows[3, 2 + n:2 + 2 * n] = w * c
        self._power_rows = rows
        self._arm = self.info.xm - self.info.pivot
        self.bounds = b = Bounds.of(config, self.table)
        self._strategy.bounds = b
        # the input bounds as float tuples for the per-sample checks (no numpy scalars)
        self._bq = tuple(b.q.tolist())
        self._brate = tuple(b.rate.tolist())
        self._baccel = tuple(b.accel.tolist())
        self._out_bound = b.outputs
        self._max_gap_ns = None if config.max_gap is None else round(config.max_gap * NS_PER_S)
        self._use_rates = config.use_input_rates
        # a new default speed is a change, not a speed outlier: no speed screen for the next
        self._last_U: float | None = None

    # -- state ---------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget every sample (start from rest)."""
        self._restart()
        self._resyncing = False

    def _restart(self) -> None:
        self._strategy.reset()
        self._t0_ns: int | None = None
        self._last_ns: int | None = None
        self._pending: tuple | None = None           # a stamp jump awaiting confirmation
        self._intervals: collections.deque = collections.deque(maxlen=GAP_HISTORY)
        self._interval_sum = 0
        self._interval_max = 0                       # max(self._intervals), kept up to date
        self._last_U = None                          # the last accepted sample's speed
        self._speed_jumps = 0                        # speed outliers in a row

    def _resync(self) -> None:
        """Reset the strategy and the timeline; RESYNC until the next valid estimate."""
        self._restart()
        self._resyncing = True

    @property
    def locked(self) -> bool:
        return self._strategy.locked

    @property
    def rates_drifting(self) -> tuple[str, ...]:
        """State space: the channels ("heave", "pitch", "flap") whose positions drift from the
        integral of the rates given with them at the last sample, which made its estimate
        IMPLAUSIBLE (rates in other units, of the wrong sign or scale, biased or shifted in
        time; docs/estimation.md §5.3); () if none, and in harmonic mode."""
        s = self._strategy
        return s.rates_drifting if isinstance(s, StateSpaceStepper) else ()

    # -- input ---------------------------------------------------------------------------
    def update(self, t: float, heave: float = 0.0, pitch: float = 0.0, flap: float = 0.0,
               speed: float | None = None, rates=None, accels=None,
               pivot: float | None = None) -> LoadEstimate:
        """``push`` of a sample stamped ``t`` seconds (rounded to the nanosecond)."""
        if not math.isfinite(t):
            raise RejectedSample("non_finite", f"sample time {t!r} is not finite")
        if abs(t) > MAX_STAMP_S:
            raise RejectedSample("bad_stamp", f"sample time {t!r} s is beyond +-{MAX_STAMP_S:g} s")
        return self._take(round(t * NS_PER_S), float(heave), float(pitch), float(flap), speed,
                          rates, accels, pivot)

    def push(self, s: Sample) -> LoadEstimate:
        """Take one sample (SI units, radians) and return the loads at its stamp.

        ``speed`` None or NaN: the configured default; ``rates`` / ``accels`` None or NaN
        entries are estimated; ``pivot`` None or NaN: the configured one, else ``heave`` is the
        displacement of that axis. Raises ``RejectedSample`` (the state is unchanged) for a
        sample that cannot be used: reasons ``non_finite``, ``bad_speed``, ``bad_stamp``,
        ``implausible`` (outside the plausibility bounds), ``repeated_stamp``, ``out_of_order``
        (older than the last), ``outlier`` (state_space: a jump away from the recent motion),
        ``pivot``. A stamp jump beyond the gap limit is held: forward, it is answered with
        status RESYNC and no values; backward, it is refused (``out_of_order``). The next
        sample decides: back on the timeline, the jump was a glitch (forgotten); following
        the jumped stamp, it was a new timeline and the estimator resynchronises on it."""
        return self._take(s.stamp_ns, s.heave, s.pitch, s.flap, s.speed, s.rates, s.accels,
                          s.pivot)

    def _take(self, stamp, heave, pitch, flap, speed, rates, accels, pivot) -> LoadEstimate:
        """``push`` of a sample's fields."""
        cfg = self._config
        U = cfg.speed if speed is None or speed != speed else float(speed)
        heave = float(heave)
        if not self._use_rates:                      # (estimated from the positions)
            rates = accels = None
        if pivot is not None and pivot == pivot and pivot != cfg.pivot:
            heave, rates, accels = self._repivot(float(pivot), heave, pitch, rates, accels)
        q = (heave / self.cbar, float(pitch), float(flap))
        self._check(stamp, q, U, rates, accels)
        last = self._last_ns
        if last is not None:
            d = stamp - last
            gap = self._gap_ns(U)
            if d == 0:
                raise RejectedSample("repeated_stamp", f"repeated stamp t={stamp * 1e-9:.9f}")
            if -gap <= d < 0:
                raise RejectedSample("out_of_order", f"stamp t={stamp * 1e-9:.9f} is older "
                                     f"than the last ({last * 1e-9:.9f})")
            if d > gap or d < -gap:                  # a jump: glitch or new timeline?
                p = self._pending
                if p is not None:
                    dp = stamp - p[0]
                    jump = p[0] - last
                    # the jumped timeline continues (within the gap after the held stamp, or
                    # about the held jump later: the rate dropped more than GAP_FACTOR-fold)
                    if 0 < dp <= gap or 0 < jump and abs(dp - jump) <= RATE_DROP_TOLERANCE * jump:
                        self._resync()
                        if p[5]:                     # (a forward jump was answered: use it)
                            self._process(*p[:5])
                        return self._process(stamp, q, U, rates, accels)
                    if dp == 0:
                        raise RejectedSample("repeated_stamp",
                                             f"repeated stamp t={stamp * 1e-9:.9f}")
                forward = d > 0
                self._pending = (stamp, q, U, rates, accels, forward)
                if forward:
                    return self._estimate(stamp, U, None, _RESYNC, math.nan, q, (0.0, 0.0, 0.0))
                raise RejectedSample("out_of_order", f"stamp t={stamp * 1e-9:.9f} is older "
                                     f"than the last ({last * 1e-9:.9f}) by more than the gap "
                                     f"limit: a new timeline if the next sample follows it")
        est = self._process(stamp, q, U, rates, accels)
        self._pending = None        # back on the timeline: the held jump was a glitch (cleared
        return est                  # only now: a refused sample leaves it held)

    # -- blocks ----------------------------------------------------------------------------
    def push_block(self, block: SampleBlock) -> EstimateBlock:
        """``push`` of every sample of ``block`` in turn, as columns: row i of the result is,
        bit for bit, what ``push(block.sample(i))`` would return at that point (refused
        samples: ``accepted`` False and their reason). The same state results.

        In harmonic mode, the runs of samples that need nothing but the tracked fit (locked,
        no refit due, on the timeline, inside every bound) are evaluated as arrays, with the
        same floating-point operations as ``push`` (``np.matmul`` of a stack of vectors is the
        same BLAS gemv / dot per row); every other sample goes through ``push``."""
        n = len(block)
        out = EstimateBlock.empty(n, self.n_st)
        fast = isinstance(self._strategy, HarmonicTracker) and n > 1
        screen = self._screen_block(block) if fast else None
        i = 0
        while i < n:
            m = self._fast_run(block, screen, i) if screen is not None else 0
            if m:
                assert screen is not None
                self._run_block(block, screen, i, i + m, out)
                out.vectorized += m
                i += m
                continue
            try:
                e = self.push(block.sample(i))
            except RejectedSample as exc:
                out.reject(i, exc.reason)
            else:
                out.put(i, e)
                if e.status & _IMPLAUSIBLE:
                    drift = self.rates_drifting
                    if drift:
                        out.drifting[i] = drift
            i += 1
        return out

    def _screen_block(self, block: SampleBlock) -> dict:
        """What of ``_take`` and ``_check`` does not depend on the state, for every row: U,
        q (heave/cbar, pitch, flap), and ``ok``: the row passes every input check and needs
        no repivot and no slow-flow handling (False: ``push`` decides)."""
        cfg = self._config
        b = self.bounds
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            sp = block.speed
            U = np.where(sp != sp, cfg.speed, sp)
            q = np.column_stack([block.heave / self.cbar, block.pitch, block.flap])
            piv = block.pivot
            ok = (piv != piv) | (piv == cfg.pivot)
            ok &= np.abs(block.stamp_ns) <= MAX_STAMP_NS
            ok &= np.isfinite(q).all(axis=1) & np.isfinite(U) & (U > 0) & (U <= b.max_speed)
            ok &= (np.abs(q) <= np.array(self._bq)).all(axis=1)
            ok &= U >= cfg.min_speed
            if self._use_rates:
                ts = self.cbar / (2.0 * U)
                lim_scale = np.array([self.cbar, 1.0, 1.0])
                for v, lim, f in ((block.rates, self._brate, ts),
                                  (block.accels, self._baccel, ts * ts)):
                    a = np.abs(v)
                    ok &= ~(a == math.inf).any(axis=1)
                    ok &= ((v != v) | (a * f[:, None] <= np.array(lim) * lim_scale)).all(axis=1)
            hi = np.maximum(U[1:], U[:-1])
            jump = (np.abs(U[1:] - U[:-1]) > SPEED_JUMP * hi) & (hi >= cfg.min_speed)
        return {"U": U, "q": q, "ok": ok, "jump": jump, "d": np.diff(block.stamp_ns)}

    def _fast_run(self, block: SampleBlock, screen: dict, i: int) -> int:
        """How many rows from ``i`` on can be evaluated as arrays (0: ``push`` row i)."""
        st = self._strategy
        assert isinstance(st, HarmonicTracker)
        last = self._last_ns
        iv = self._intervals
        if (not screen["ok"][i] or st.status & _RESYNC or self._pending is not None
                or last is None
                or (self._max_gap_ns is None and len(iv) < GAP_MIN_INTERVALS)):
            return 0
        end = min(len(block), i + st.steps_before_refit)
        if end - i < 2:
            return 0
        ok = screen["ok"][i:end].copy()
        U = screen["U"]
        lu = self._last_U
        u0 = float(U[i])
        hi = u0 if lu is None or u0 > lu else lu
        if lu is not None and abs(u0 - lu) > SPEED_JUMP * hi and hi >= self._config.min_speed:
            ok[0] = False
        ok[1:] &= ~screen["jump"][i:end - 1]
        d = np.empty(end - i, dtype=np.int64)
        d[0] = int(block.stamp_ns[i]) - last
        d[1:] = screen["d"][i:end - 1]
        if self._max_gap_ns is not None:
            ok &= (d > 0) & (d <= self._max_gap_ns)
        else:
            # each interval against GAP_FACTOR x the largest of the GAP_HISTORY before it
            # (those of the run included): within the gap limit of ``_gap_ns`` (whose floor
            # only raises it), so on the timeline
            hist = np.array(iv, dtype=np.int64)
            before = np.concatenate([np.zeros(GAP_HISTORY - hist.size, np.int64), hist, d])
            window = np.lib.stride_tricks.sliding_window_view(before, GAP_HISTORY)
            ok &= (d > 0) & (d <= GAP_FACTOR * window[:d.size].max(axis=1))
        bad = np.flatnonzero(~ok)
        return int(bad[0]) if bad.size else end - i

    def _run_block(self, block: SampleBlock, screen: dict, i: int, j: int,
                   out: EstimateBlock) -> None:
        """Rows i..j-1 (``_fast_run``): ``_process`` and ``_estimate`` over arrays."""
        st = self._strategy
        assert isinstance(st, HarmonicTracker) and self._t0_ns is not None \
            and self._last_ns is not None
        stamps = block.stamp_ns[i:j]
        U = screen["U"][i:j]
        t = (stamps - self._t0_ns) * 1e-9
        y, k = st.step_block(t, screen["q"][i:j], U)
        # the facade's bookkeeping of _process for an accepted run
        iv = self._intervals
        d = np.diff(stamps, prepend=self._last_ns).tolist()
        iv.extend(d)
        self._interval_sum = sum(iv)
        self._interval_max = max(iv)
        self._last_ns = int(stamps[-1])
        self._last_U = float(U[-1])
        self._speed_jumps = 0
        rows = slice(i, j)
        out.accepted[rows] = True
        out.stamp_ns[rows] = stamps
        sc = out.scalars
        sc["t"][rows] = stamps * 1e-9
        sc["speed"][rows] = U
        sc["k"][rows] = k
        sc["frequency"][rows] = frequency_hz(k, U, self.cbar)
        if y is None:                                # no fit in use: every row says why
            out.status[rows] = st.status | (_RESYNC if self._resyncing else 0)
            return
        # _estimate
        n, n_out = self.n_st, 2 + 3 * self.n_st
        o = y[:, :n_out]
        alpha, qdot = y[:, n_out + 1], y[:, n_out + 3:]
        cfg, b, w = self._config, self.bounds, self.info.weights
        with np.errstate(invalid="ignore", over="ignore"):
            mag = np.abs(o)
            ok = np.count_nonzero(mag <= self._out_bound, axis=1) == n_out
            cl, lesp = o[:, 2:2 + n], o[:, 2 + 2 * n:]
            cs = (_TWO_PI * lesp) * lesp
            ct = cs - cl * alpha[:, None]
            CT = _dots(ct, w)
            s = np.matmul(self._power_rows, o[:, :, None])[:, :, 0]
            CP = -(qdot[:, 0] * self.cbar * s[:, 0] + qdot[:, 2] * s[:, 1]
                   + qdot[:, 1] * (s[:, 3] - self._arm * s[:, 2])) / U
            valid = ok & (np.abs(CT) <= b.ct) & (np.abs(CP) <= b.cp)
        status = np.where(valid, 0, _IMPLAUSIBLE)
        v = np.flatnonzero(valid)
        if self._resyncing:                          # RESYNC until the first valid estimate
            status[:v[0] if v.size else j - i] |= _RESYNC
            self._resyncing = not v.size
        out.status[rows] = status
        if not v.size:
            return
        r = i + v
        CL, CM = o[v, 0], o[v, 1]
        lesp_mag = mag[v, 2 + 2 * n:]
        flags = lesp_mag > cfg.lesp_critical
        qS = self._qS * U[v] * U[v]
        CTv = CT[v]
        CT_attached, loss = CTv, np.zeros(v.size)
        if cfg.lesp_limited_suction:
            lim = np.minimum(lesp_mag, cfg.lesp_critical)
            CTv = _dots((_TWO_PI * lim) * lim - cl[v] * alpha[v, None], w)
            loss = CT_attached - CTv
        for name, col in (("CL", CL), ("CM", CM), ("lift", qS * CL),
                          ("moment", qS * self.cbar * CM), ("CT", CTv), ("CS", _dots(cs[v], w)),
                          ("CT_loss", loss), ("CP", CP[v]), ("thrust", qS * CTv),
                          ("power", qS * U[v] * CP[v])):
            sc[name][r] = col
        sp = out.spans
        sp["cl"][r] = cl[v]
        sp["cm"][r] = o[v, 2 + n:2 + 2 * n]
        sp["lesp"][r] = lesp[v]
        sp["ct"][r] = ct[v]
        sp["cs"][r] = cs[v]
        sp["lesp_amplitude"][r] = st.lesp_amplitude
        out.has_amplitude[r] = st.lesp_amplitude is not None
        out.lev_flags[r] = flags
        out.lev_warning[r] = np.count_nonzero(flags, axis=1) > 0

    def _gap_ns(self, U: float) -> int:
        """The stamp jump [ns] that resynchronises: ``max_gap``, else GAP_FACTOR x the largest
        of the last GAP_HISTORY intervals but at least GAP_FLOOR_CHORDS chord lengths of travel
        (once GAP_MIN_INTERVALS are known), else GAP_START_CHORDS chord lengths of travel."""
        if self._max_gap_ns is not None:
            return self._max_gap_ns
        iv = self._intervals
        # (a speed below min_speed counts as min_speed: 1e-300 m/s must not overflow)
        chord_time = self.cbar / max(U, self._config.min_speed) * NS_PER_S
        if len(iv) >= GAP_MIN_INTERVALS:
            return max(GAP_FACTOR * self._interval_max, round(GAP_FLOOR_CHORDS * chord_time))
        return round(GAP_START_CHORDS * chord_time)

    def _process(self, stamp, q, U, rates, accels) -> LoadEstimate:
        """One sample on the current timeline: step the strategy, then commit the stamp."""
        cfg = self._config
        lu = self._last_U
        if lu is not None:
            hi = U if U > lu else lu                 # (both below min_speed: no flow anyway)
            if abs(U - lu) > SPEED_JUMP * hi and hi >= cfg.min_speed:
                self._speed_jumps += 1
                if self._speed_jumps < SPEED_CONFIRM:
                    raise RejectedSample("outlier", f"freestream speed {U:g} m/s jumps from "
                                         f"{lu:g} m/s at t={stamp * 1e-9:.6f}")
                self._resync()                       # a real change of the speed: start again
                return self._process(stamp, q, U, rates, accels)
        self._speed_jumps = 0
        t0 = stamp if self._t0_ns is None else self._t0_ns
        t = (stamp - t0) * 1e-9                      # float only relative to the first sample
        iv = self._intervals
        dt_ref = self._interval_sum * 1e-9 / len(iv) if iv else 0.0
        lesp_amp = harm = None
        strategy = self._strategy
        slow = U < cfg.min_speed
        if isinstance(strategy, StateSpaceStepper):
            if slow:                                 # no wake model without a freestream
                strategy.reset()
                out, status = None, 0
            else:
                try:
                    out, status = strategy.step(t, q, U, _scaled(rates, self.cbar),
                                                _scaled(accels, self.cbar), dt_ref)
                except Resync:                       # the motion jumped: start again here
                    self._resync()
                    return self._process(stamp, q, U, rates, accels)
            k = math.nan
            qdot = strategy.rates
        else:
            out, status, k = strategy.step(t, q, U)
            lesp_amp, harm = strategy.lesp_amplitude, strategy.harmonics
            if out is not None:
                q, qdot = strategy.fitted            # the fitted motion, not a raw glitch
            else:
                qdot = (0.0, 0.0, 0.0)
        self._t0_ns = t0                             # commit (the strategy accepted it)
        last = self._last_ns
        if last is not None:
            d = stamp - last
            dropped = None
            if len(iv) == iv.maxlen:
                dropped = iv[0]
                self._interval_sum -= dropped
            iv.append(d)
            self._interval_sum += d
            if d >= self._interval_max:
                self._interval_max = d
            elif dropped == self._interval_max:
                self._interval_max = max(iv)
        self._last_ns = stamp
        self._last_U = U
        if slow:
            status |= _SPEED_TOO_LOW
        if status & _RESYNC:                         # the strategy found its state corrupted
            self._resync()                           # and reset: the next sample starts afresh
        return self._estimate(stamp, U, out, status, k, q, qdot, lesp_amp, harm)

    def _check(self, stamp_ns, q, U, rates, accels):
        b = self.bounds
        if not -MAX_STAMP_NS <= stamp_ns <= MAX_STAMP_NS:
            raise RejectedSample("bad_stamp", f"stamp {stamp_ns} ns is beyond +-{MAX_STAMP_S:g} s")
        for name, v in (("rates", rates), ("accelerations", accels)):
            if v is not None and (abs(v[0]) == math.inf or abs(v[1]) == math.inf
                                  or abs(v[2]) == math.inf):
                raise RejectedSample("non_finite", f"{name} {tuple(v)!r} not finite at "
                                     f"t={stamp_ns * 1e-9:.6f} (NaN means 'not given')")
        if not (math.isfinite(q[0]) and math.isfinite(q[1]) and math.isfinite(q[2])):
            raise RejectedSample("non_finite", f"kinematics {tuple(q)!r} not finite at "
                                 f"t={stamp_ns * 1e-9:.6f}")
        if not math.isfinite(U) or U <= 0:
            raise RejectedSample("bad_speed", f"freestream speed {U!r} m/s must be finite and > 0")
        bq = self._bq
        if not (abs(q[0]) <= bq[0] and abs(q[1]) <= bq[1] and abs(q[2]) <= bq[2]):
            raise RejectedSample("implausible", f"kinematics (heave {q[0] * self.cbar:.6g} m, "
                                 f"pitch {q[1]:.6g}, flap {q[2]:.6g} rad) outside the bounds "
                                 f"({b.heave_m:.6g} m, {bq[1]:.6g}, {bq[2]:.6g} rad)")
        if U > b.max_speed:
            raise RejectedSample("implausible", f"freestream speed {U!r} m/s above max_speed "
                                 f"{b.max_speed:g}")
        if rates is not None or accels is not None:
            ts = self.cbar / (2.0 * U)               # to reduced units: heave per cbar, d/ds
            for name, v, lim, f in (("rates", rates, self._brate, ts),
                                    ("accelerations", accels, self._baccel, ts * ts)):
                if v is None:
                    continue
                x0, x1, x2 = v[0], v[1], v[2]
                if not ((x0 != x0 or abs(x0) * f <= lim[0] * self.cbar)
                        and (x1 != x1 or abs(x1) * f <= lim[1])
                        and (x2 != x2 or abs(x2) * f <= lim[2])):
                    raise RejectedSample("implausible", f"{name} {tuple(v)!r} outside the "
                                         f"bounds at t={stamp_ns * 1e-9:.6f}")

    def _repivot(self, pivot, heave, pitch, rates, accels):
        """Pitch about another axis x_p' = pitch about the model's x_p plus a heave of the
        model's axis: h = h' + alpha c (x_p' - x_p). Exact for a uniform chord only."""
        if not (0.0 <= pivot <= 1.0) or self.wing.planform != "rectangular":
            raise RejectedSample("pivot", f"sample pitch axis {pivot:g} differs from the "
                                 f"model's {self._config.pivot:g} (set the pitch pivot)")
        arm = self.cbar * (pivot - self._config.pivot)
        heave = heave + float(pitch) * arm
        if rates is not None:
            rates = (rates[0] + rates[1] * arm, rates[1], rates[2])
        if accels is not None:
            accels = (accels[0] + accels[1] * arm, accels[1], accels[2])
        return heave, rates, accels

    # -- output --------------------------------------------------------------------------
    def _estimate(self, stamp_ns, U, out, status, k, q, qdot, lesp_amp=None,
                  harm=None) -> LoadEstimate:
        n = self.n_st
        t = stamp_ns * 1e-9
        freq = frequency_hz(k, U, self.cbar) if k == k else math.nan
        valid = False
        if out is not None and not status & INVALID_BITS:
            mag = np.abs(out)                   # (a count, not .all(): cheaper on tiny arrays)
            if np.count_nonzero(mag <= self._out_bound) != mag.size:     # also catches NaN
                status |= _IMPLAUSIBLE
            else:
                cl, lesp = out[2:2 + n], out[2 + 2 * n:]
                cs, ct, CT = self._thrust(q[1], cl, lesp)
                CP = self._power(U, qdot, out)
                # sections' c_t, c_s, c_p are bounded by construction (bounded inputs, rates
                # and outputs); the wing's means (positive weights) catch any NaN or inf
                b = self.bounds
                valid = abs(CT) <= b.ct and abs(CP) <= b.cp
                if not valid:
                    status |= _IMPLAUSIBLE
        if self._resyncing:
            if not valid:
                status |= _RESYNC
            else:
                self._resyncing = False
        if not valid:
            nan = np.full(n, np.nan)
            return LoadEstimate(t, math.nan, math.nan, math.nan, math.nan, nan, nan, nan,
                                np.zeros(n, bool), False, _status(status or _WARMING_UP),
                                U, k, freq, stamp_ns=stamp_ns, info=self.info, ct=nan, cs=nan)
        cfg = self._config
        CL, CM = out[:2].tolist()
        cm = out[2 + n:2 + 2 * n]
        lesp_mag = mag[2 + 2 * n:]
        flags = lesp_mag > cfg.lesp_critical
        qS = self._qS * U * U
        CT_attached, loss = CT, 0.0
        if cfg.lesp_limited_suction:
            CT = self._thrust(q[1], cl, np.minimum(lesp_mag, cfg.lesp_critical))[2]
            loss = CT_attached - CT
        CS = float(self.info.weights.dot(cs))
        lev = bool(np.count_nonzero(flags))                # (cheaper than flags.any())
        return LoadEstimate(t, CL, CM, qS * CL, qS * self.cbar * CM, cl, cm, lesp, flags, lev,
                            _status(status), U, k, freq, lesp_amp, harm, stamp_ns, self.info,
                            CT, CS, loss, CP, qS * CT, qS * U * CP, ct, cs)

    def _thrust(self, alpha, cl, lesp):
        """Instantaneous suction and chordwise force per section and the wing's thrust
        (``core.thrust.instantaneous_thrust``): c_s = 2 pi L^2, c_t = c_s - C_l alpha (the
        pitch alpha tilts the normal force), C_T = sum w c_t. Returns (c_s, c_t, C_T); ``lesp``
        already limited to LESP_crit for the LESP-limited thrust."""
        cs = (_TWO_PI * lesp) * lesp
        ct = cs - cl * alpha
        return cs, ct, float(self.info.weights.dot(ct))

    def _power(self, U, qdot, out) -> float:
        """Instantaneous power C_P = sum w c_p, c_p = -(C_l hdot_m/U + C_m alphadot c/U)
        (``core.thrust.instantaneous_thrust``), from the stacked outputs: the moment reference
        x_m moves with the pitch axis's heave, the flap and the pitch rate, hdot_m = hdot_p +
        beta_dot |y| - alpha_dot (x_m - x_p) c, so C_P is linear in the outputs and needs only
        their weighted span sums (one product with the precomputed ``_power_rows``)."""
        s_cl, s_ycl, s_ccl, s_ccm = self._power_rows.dot(out).tolist()
        hdot, alpha_dot, beta_dot = qdot
        return -(hdot * self.cbar * s_cl + beta_dot * s_ycl
                 + alpha_dot * (s_ccm - self._arm * s_ccl)) / U


_STATUS: dict[int, Status] = {}


def _status(bits: int) -> Status:
    s = _STATUS.get(bits)
    if s is None:
        s = _STATUS[bits] = Status(bits)
    return s


def _dots(a: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``w.dot(row)`` of every row of ``a`` (the same BLAS dot per row)."""
    return np.matmul(a[:, None, :], w[:, None])[:, 0, 0]


def _scaled(v, cbar):
    """(heave/cbar, pitch, flap) derivative tuple, or None."""
    if v is None:
        return None
    return (float(v[0]) / cbar, float(v[1]), float(v[2]))
