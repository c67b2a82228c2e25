"""The streaming load estimator (ullt_ros.estimation.estimator) against the frequency-domain
ULLT solution
(sinusoidal steady state, superposition, LEV indicator), Wagner's indicial response, the steady
lifting-line limit, and its streaming contract (status bits, rejected samples, causality).

Amplitudes and phases of a simulated output are measured by a least-squares fit of
a + Re(A e^{i w t}) over the last whole periods, so that non-uniform stamps work too; for
uniform sampling over whole periods this is the projection on e^{-i w t}.
"""
import functools
import math

import numpy as np
import pytest

from ullt_ros import ULLTSolver, Wing, flap, heave, pitch
from ullt_ros.estimation.estimator import EstimatorConfig, LoadEstimator, RejectedSample, Status
from ullt_ros.estimation.state_space import StateSpaceModel
from ullt_ros.core.transfer import TransferTable

U = 0.1                 # m/s
CHORD = 0.1             # m (mean chord)
N_PER = 100             # samples per period
LESP_CRIT = 0.16

WINGS = {
    "rect6": lambda: Wing.rectangular(6, CHORD),
    "rect3": lambda: Wing.rectangular(3, CHORD),
    "rect1.5": lambda: Wing.rectangular(1.5, CHORD),
    "rect1": lambda: Wing.rectangular(1, CHORD),
    "ell3": lambda: Wing.elliptic(3, CHORD),
    "ell6": lambda: Wing.elliptic(6, CHORD),
}
MODE_NAMES = ("heave", "pitch", "flap")


# ------------------------------------------------------------------------------ builders
@functools.lru_cache(maxsize=None)
def wing(name):
    return WINGS[name]()


@functools.lru_cache(maxsize=None)
def table(name, pivot=0.25):
    return TransferTable.build(wing(name), stations=EstimatorConfig(wing(name)).stations,
                               pivot=pivot)


@functools.lru_cache(maxsize=None)
def model(name, pivot=0.25):
    return StateSpaceModel.fit(table(name, pivot), 8)


@functools.lru_cache(maxsize=None)
def solver(name):
    return ULLTSolver(wing(name))


def estimator(name, mode, pivot=0.25, **kw):
    """A fresh estimator sharing the cached table (and state-space fit)."""
    cfg = EstimatorConfig(wing(name), speed=U, pivot=pivot, mode=mode, **kw)
    return LoadEstimator(cfg, table=table(name, pivot),
                         model=model(name, pivot) if mode == "state_space" else None)


def solution(name, k, mode, pivot=0.25):
    mo = {"heave": heave(), "pitch": pitch(pivot), "flap": flap()}[mode]
    return solver(name).solve(k, mo, stations=table(name, pivot).stations, xm=0.5)


def omega_of(k, cbar=CHORD, speed=U):
    return 2 * speed * k / cbar


# ------------------------------------------------------------------------------ driving
def sinusoid(mode, amp, omega, phase=0.0):
    """Kinematics (q, qdot, qddot) of amp cos(omega t + phase) in one mode (heave amp in m)."""
    i = MODE_NAMES.index(mode)

    def f(t):
        q, r, a = np.zeros(3), np.zeros(3), np.zeros(3)
        th = omega * t + phase
        q[i] = amp * math.cos(th)
        r[i] = -amp * omega * math.sin(th)
        a[i] = -amp * omega ** 2 * math.cos(th)
        return q, r, a
    return f


def add(*fs):
    def f(t):
        parts = [g(t) for g in fs]
        return tuple(sum(p[j] for p in parts) for j in range(3))
    return f


def drive(est, times, kin, give_rates=False, speed=None):
    out = []
    for t in times:
        q, r, a = kin(t)
        out.append(est.update(t, *q, speed=speed, rates=r if give_rates else None,
                              accels=a if give_rates else None))
    return out


def uniform_times(omega, n_cycles, n_per=N_PER):
    return np.arange(int(round(n_cycles * n_per))) * (2 * math.pi / omega / n_per)


def measure(t, x, omega):
    """Complex A with x(t) ~ a0 + Re(A e^{i omega t}) (least squares over the given samples)."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    assert np.all(np.isfinite(x))
    M = np.stack([np.ones_like(t), np.cos(omega * t), -np.sin(omega * t)], axis=1)
    c = np.linalg.lstsq(M, x, rcond=None)[0]
    return complex(c[1], c[2])


def last_periods(t, omega, n=2):
    """Mask of the samples in the last n whole periods (t > t_end - n T)."""
    t = np.asarray(t)
    return t > t[-1] - n * 2 * math.pi / omega + 1e-9 * t[-1]


def assert_amp_phase(got, ref, what, amp_tol=0.01, deg_tol=1.0):
    ratio = got / ref
    assert abs(abs(ratio) - 1) < amp_tol, f"{what}: amplitude ratio {abs(ratio):.5f}"
    assert abs(math.degrees(np.angle(ratio))) < deg_tol, \
        f"{what}: phase error {math.degrees(np.angle(ratio)):.3f} deg"


def station_indices(stations):
    """(centre-most, outboard near y/s = 0.8) on the positive half."""
    pos = np.flatnonzero(stations > 0)
    ic = int(pos[np.argmin(stations[pos])])
    io = int(np.argmin(np.abs(stations - 0.8)))
    return ic, io


def unit_scale(mode):
    """Input amplitude per unit mode amplitude: heave per h0* = h/cbar."""
    return CHORD if mode == "heave" else 1.0


VARIANTS = [("harmonic", False), ("state_space", True), ("state_space", False)]
VARIANT_IDS = ["harmonic", "ss-rates-given", "ss-rates-estimated"]


# ============================================================ 1. sinusoidal steady state
@pytest.mark.parametrize("variant", VARIANTS, ids=VARIANT_IDS)
@pytest.mark.parametrize("k", [0.1, 0.4, 1.5])
@pytest.mark.parametrize("mode", MODE_NAMES)
@pytest.mark.parametrize("name", ["rect6", "rect1.5", "ell3"])
def test_sinusoidal_steady_state_matches_frequency_domain(name, mode, k, variant):
    est_mode, give = variant
    est = estimator(name, est_mode)
    amp_star = 0.2 if mode == "heave" else 0.05          # h0* or rad
    om = omega_of(k)
    t = uniform_times(om, 10)
    out = drive(est, t, sinusoid(mode, amp_star * unit_scale(mode), om), give_rates=give)
    m = last_periods(t, om)
    assert all(e.valid for e, keep in zip(out, m) if keep)
    sol = solution(name, k, mode)
    ic, io = station_indices(est.table.stations)
    tm = t[m]
    sel = [e for e, keep in zip(out, m) if keep]
    series = {"CL": ([e.CL for e in sel], sol.CL), "CM": ([e.CM for e in sel], sol.CM),
              "lesp[centre]": ([e.lesp[ic] for e in sel], sol.lesp[ic]),
              "lesp[outboard]": ([e.lesp[io] for e in sel], sol.lesp[io])}
    for what, (x, ref) in series.items():
        assert_amp_phase(measure(tm, x, om), amp_star * ref, what)
    # dimensional loads follow the coefficients
    e = sel[-1]
    qS = 0.5 * 1000.0 * U * U * wing(name).area
    assert e.lift == pytest.approx(qS * e.CL, rel=1e-12)
    assert e.moment == pytest.approx(qS * CHORD * e.CM, rel=1e-12)
    assert e.speed == U


# ============================================================ 2. Wagner
def jones_phi(s):
    return 1 - 0.165 * np.exp(-0.0455 * s) - 0.335 * np.exp(-0.3 * s)


@functools.lru_cache(maxsize=None)
def wagner_parts():
    w = Wing.rectangular(1000, 1.0)
    cfg = EstimatorConfig(w, speed=1.0, pivot=0.75, mode="state_space")
    est = LoadEstimator(cfg)
    return cfg, est.table, est.model


def wagner_run(rates_after_step):
    """Pitch step alpha0 at t = 0 (5 rest samples before); CL/(2 pi alpha0) and s."""
    cfg, tab, mod = wagner_parts()
    est = LoadEstimator(cfg, table=tab, model=mod)
    a0, dt = 0.01, 0.01                      # ds = 2 U dt / c = 0.02
    zero = (0.0, 0.0, 0.0)
    s, ratio = [], []
    for i in range(-5, 7501):                # up to s = 150
        t = i * dt
        if i < 0:
            e = est.update(t, 0.0, 0.0, 0.0, rates=zero, accels=zero)
        elif rates_after_step:
            e = est.update(t, 0.0, a0, 0.0, rates=zero, accels=zero)
        else:
            e = est.update(t, 0.0, a0, 0.0)
        s.append(2 * t)
        ratio.append(e.CL / (2 * math.pi * a0))
    return np.array(s), np.array(ratio)


def test_wagner_step_rates_estimated():
    """The fitted model reproduces Wagner (Jones' approximation) when the rates are estimated
    from the samples (the derivative estimates then integrate to the step)."""
    s, ratio = wagner_run(rates_after_step=False)
    m = s > 2
    err = np.abs(ratio[m] - jones_phi(s[m]))
    assert err.max() < 0.02, \
        f"max |CL/(2 pi a) - phi| = {err.max():.4f} at s = {s[m][err.argmax()]}"
    assert np.all(ratio[s < 0] == 0)


def test_wagner_step_rates_given_zero():
    """The issue's case: the step, with rates/accelerations given as 0 from the step on (the
    exact right-hand derivatives of a step). Circulatory lift must follow 2 pi alpha phi(s).

    FAILS with the current estimator (real bug): the lag states are driven by the *given rate*
    u', not by the displacement, so a displacement change the rates do not account for never
    excites the wake; CL jumps to the steady value 0.996 * 2 pi alpha at once."""
    s, ratio = wagner_run(rates_after_step=True)
    m = s > 2
    err = np.abs(ratio[m] - jones_phi(s[m]))
    assert err.max() < 0.02, \
        f"max |CL/(2 pi a) - phi| = {err.max():.4f} at s = {s[m][err.argmax()]}"
    # valid throughout, the step's first instants too: a still channel's move from rest is not
    # the rates test's to hold back, and a channel that does not move cannot drift
    assert np.isfinite(ratio).all(), s[~np.isfinite(ratio)][:5]


# ============================================================ 3. steady limit
def test_steady_limit_state_space_slow_ramp():
    est = estimator("ell6", "state_space")
    ref = 2 * math.pi / (1 + 2 / 6)
    ts = CHORD / (2 * U)                        # t per unit s
    S = 4000.0                                  # ramp length in s: alpha' alpha^-1 -> 1/S
    n = 4000
    t = np.linspace(0.0, S * ts, n + 1)
    a_max = 0.05
    last = None
    for ti in t:
        last = est.update(ti, 0.0, a_max * ti / t[-1], 0.0)
    k_equiv = (a_max / S) / a_max               # reduced pitch rate / alpha at the end
    assert k_equiv < 1e-3
    assert last.valid
    assert abs(last.CL / a_max / ref - 1) < 0.005


def test_steady_limit_harmonic_low_k():
    est = estimator("ell6", "harmonic")
    k = 0.005
    om = omega_of(k)
    t = uniform_times(om, 4)
    a0 = 0.05
    out = drive(est, t, sinusoid("pitch", a0, om))
    m = last_periods(t, om, 1)
    assert out[-1].valid
    got = measure(t[m], [e.CL for e, keep in zip(out, m) if keep], om)
    assert abs(abs(got) / a0 / (2 * math.pi / (1 + 2 / 6)) - 1) < 0.01


# ============================================================ 4. superposition
@pytest.mark.parametrize("give", [True, False], ids=["rates-given", "rates-estimated"])
def test_superposition_state_space_two_frequencies(give):
    name = "rect3"
    est = estimator(name, "state_space")
    k1, k2 = 0.2, 0.7
    w1, w2 = omega_of(k1), omega_of(k2)
    h1, h2 = 0.2, 0.1                                    # h0*
    kin = add(sinusoid("heave", h1 * CHORD, w1), sinusoid("heave", h2 * CHORD, w2, 0.9))
    dt = 2 * math.pi / w2 / N_PER
    t = np.arange(int(10 * 2 * math.pi / w1 / dt)) * dt
    out = drive(est, t, kin, give_rates=give)
    s1, s2 = solution(name, k1, "heave"), solution(name, k2, "heave")
    ic, _ = station_indices(est.table.stations)
    m = last_periods(t, w1, 2)
    tm = t[m]
    e2 = np.exp(1j * (w2 * tm + 0.9))
    e1 = np.exp(1j * w1 * tm)
    for what, got, r1, r2 in (
            ("CL", [e.CL for e in out], s1.CL, s2.CL),
            ("CM", [e.CM for e in out], s1.CM, s2.CM),
            ("lesp[centre]", [e.lesp[ic] for e in out], s1.lesp[ic], s2.lesp[ic])):
        ref = (h1 * r1 * e1 + h2 * r2 * e2).real
        err = np.abs(np.asarray(got)[m] - ref).max() / np.abs(ref).max()
        assert err < 0.01, f"{what}: max error {err:.4f} of the peak"


def test_superposition_harmonic_fundamental_and_second():
    name = "rect3"
    est = estimator(name, "harmonic")
    k = 0.3
    om = omega_of(k)
    h1, h2 = 0.2, 0.05
    kin = add(sinusoid("heave", h1 * CHORD, om), sinusoid("heave", h2 * CHORD, 2 * om, 0.7))
    t = uniform_times(om, 6)
    out = drive(est, t, kin)
    m = last_periods(t, om, 2)
    assert all(e.valid for e, keep in zip(out, m) if keep)
    s1, s2 = solution(name, k, "heave"), solution(name, 2 * k, "heave")
    tm = t[m]
    e1, e2 = np.exp(1j * om * tm), np.exp(1j * (2 * om * tm + 0.7))
    for what, got, r1, r2 in (("CL", [e.CL for e in out], s1.CL, s2.CL),
                              ("CM", [e.CM for e in out], s1.CM, s2.CM)):
        ref = (h1 * r1 * e1 + h2 * r2 * e2).real
        err = np.abs(np.asarray(got)[m] - ref).max() / np.abs(ref).max()
        assert err < 0.01, f"{what}: max error {err:.4f} of the peak"
    assert out[-1].k == pytest.approx(k, rel=1e-6)


# ============================================================ 5. frequency step (harmonic)
def frequency_step_run():
    name = "rect6"
    est = estimator(name, "harmonic")
    k1, k2 = 0.3, 0.45
    w1, w2 = omega_of(k1), omega_of(k2)
    T1, T2 = 2 * math.pi / w1, 2 * math.pi / w2
    t_change = 8.3 * T1
    h0 = 0.2 * CHORD
    t, ph, rows = 0.0, 0.0, []                  # phase-continuous change of frequency
    while t < t_change + 8 * T2:
        new = t >= t_change
        rows.append((t, ph, est.update(t, h0 * math.cos(ph))))
        dt = (T2 if new else T1) / N_PER
        ph += (w2 if new else w1) * dt
        t += dt
    return name, k2, w2, T2, t_change, h0, rows


def test_frequency_step_unlocks_and_relocks():
    name, k2, w2, T2, t_change, h0, rows = frequency_step_run()
    before = [e for t, _, e in rows if t_change - 3 * T2 < t < t_change]
    assert all(e.valid for e in before)
    after = [(t, ph, e) for t, ph, e in rows if t >= t_change]
    first_bad = next(i for i, (_, _, e) in enumerate(after) if not e.valid)
    t_bad = after[first_bad][0]
    assert (t_bad - t_change) / T2 < 1.5, "change not detected within 1.5 new cycles"
    assert after[first_bad][2].status & Status.UNLOCKED
    assert math.isnan(after[first_bad][2].CL)
    relock = next(i for i in range(first_bad, len(after)) if after[i][2].valid)
    assert (after[relock][0] - t_change) / T2 < 4.0, "no re-lock within 4 new cycles"
    assert all(e.valid for _, _, e in after[relock:])
    tail = after[-2 * N_PER:]
    sol = solution(name, k2, "heave")
    ic, io = station_indices(table(name).stations)
    tt = np.array([ph for _, ph, _ in tail]) / w2        # phase time of the new sinusoid
    for what, x, ref in (("CL", [e.CL for *_, e in tail], sol.CL),
                         ("CM", [e.CM for *_, e in tail], sol.CM),
                         ("lesp[outboard]", [e.lesp[io] for *_, e in tail], sol.lesp[io])):
        assert_amp_phase(measure(tt, x, w2), (h0 / CHORD) * ref, what)
    assert tail[-1][2].k == pytest.approx(k2, rel=1e-4)


def test_frequency_step_reports_unlocked_until_relock():
    """Module docstring: 'reports UNLOCKED until a full window at the new frequency is in'.

    FAILS with the current estimator (real bug): after the first UNLOCKED refit ``_locked`` is
    False, so the next refits report WARMING_UP instead of UNLOCKED until the re-lock."""
    _, _, _, _, t_change, _, rows = frequency_step_run()
    after = [e for t, _, e in rows if t >= t_change]
    first_bad = next(i for i, e in enumerate(after) if not e.valid)
    relock = next(i for i in range(first_bad, len(after)) if after[i].valid)
    seen = sorted({repr(e.status) for e in after[first_bad:relock]})
    assert all(e.status & Status.UNLOCKED for e in after[first_bad:relock]), seen


# ============================================================ 6. dropped, jittered, rejected
@pytest.mark.parametrize("variant", VARIANTS, ids=VARIANT_IDS)
@pytest.mark.parametrize("mode", ["heave", "pitch"])
@pytest.mark.parametrize("defect", ["dropped", "jittered"])
def test_dropped_and_jittered_samples(defect, mode, variant):
    est_mode, give = variant
    name, k = "rect6", 0.4
    est = estimator(name, est_mode)
    om = omega_of(k)
    rng = np.random.default_rng(1234)
    t = uniform_times(om, 10)
    dt = t[1] - t[0]
    if defect == "dropped":
        t = t[np.sort(rng.permutation(t.size)[: int(0.8 * t.size)])]
    else:
        t = t + rng.uniform(-0.2, 0.2, t.size) * dt
    amp_star = 0.2 if mode == "heave" else 0.05
    out = drive(est, t, sinusoid(mode, amp_star * unit_scale(mode), om), give_rates=give)
    m = last_periods(t, om)
    assert all(e.valid for e, keep in zip(out, m) if keep)
    sol = solution(name, k, mode)
    ic, io = station_indices(est.table.stations)
    sel = [e for e, keep in zip(out, m) if keep]
    for what, x, ref in (("CL", [e.CL for e in sel], sol.CL), ("CM", [e.CM for e in sel], sol.CM),
                         ("lesp[centre]", [e.lesp[ic] for e in sel], sol.lesp[ic]),
                         ("lesp[outboard]", [e.lesp[io] for e in sel], sol.lesp[io])):
        assert_amp_phase(measure(t[m], x, om), amp_star * ref, what)


def _same(a, b):
    assert a.t == b.t and a.status == b.status and a.lev_warning == b.lev_warning
    for f in ("CL", "CM", "lift", "moment", "k"):
        x, y = getattr(a, f), getattr(b, f)
        assert x == y or (math.isnan(x) and math.isnan(y)), f
    for f in ("cl", "cm", "lesp", "lev_flags"):
        assert np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True), f


BAD = [  # (kind, reason, sample builder from the last good stamp t0 and the next one t1)
    ("repeated", "repeated_stamp", lambda t0, t1: dict(t=t0, heave=0.003, pitch=0.1)),
    ("out_of_order", "out_of_order", lambda t0, t1: dict(t=t0 - 0.3 * (t1 - t0), heave=0.0)),
    ("nan_heave", "non_finite", lambda t0, t1: dict(t=t1, heave=math.nan)),
    ("inf_pitch", "non_finite", lambda t0, t1: dict(t=t1, pitch=math.inf)),
    ("nan_flap", "non_finite", lambda t0, t1: dict(t=t1, flap=math.nan)),
    ("nan_stamp", "non_finite", lambda t0, t1: dict(t=math.nan)),
    ("zero_speed", "bad_speed", lambda t0, t1: dict(t=t1, speed=0.0)),
    ("negative_speed", "bad_speed", lambda t0, t1: dict(t=t1, speed=-0.1)),
    ("inf_speed", "bad_speed", lambda t0, t1: dict(t=t1, speed=math.inf)),
]


@pytest.mark.parametrize("variant", VARIANTS, ids=VARIANT_IDS)
def test_rejected_samples_leave_state_unchanged(variant):
    est_mode, give = variant
    name, k = "rect6", 0.4
    om = omega_of(k)
    t = uniform_times(om, 6)
    kin = add(sinusoid("heave", 0.2 * CHORD, om), sinusoid("pitch", 0.05, om, 1.0))
    clean = drive(estimator(name, est_mode), t, kin, give_rates=give)
    est = estimator(name, est_mode)
    where = {}                                   # bad sample kind -> index it precedes
    for j, (_kind, *_rest) in enumerate(BAD):
        where[60 + 47 * j] = j                   # some while warming up, most after lock
    seen = []
    for i, ti in enumerate(t):
        if i in where and i > 0:
            kind, reason, build = BAD[where[i]]
            kw = dict(heave=0.0, pitch=0.0, flap=0.0)
            kw.update(build(t[i - 1], ti))
            with pytest.raises(RejectedSample) as exc:
                est.update(kw.pop("t"), **kw)
            assert exc.value.reason == reason, kind
            assert isinstance(exc.value, ValueError) and str(exc.value)
            seen.append(kind)
        q, r, a = kin(ti)
        got = est.update(ti, *q, rates=r if give else None, accels=a if give else None)
        _same(got, clean[i])
    assert len(seen) == len(BAD)
    assert clean[-1].valid


# ============================================================ 7. causality
@pytest.mark.parametrize("variant", VARIANTS, ids=VARIANT_IDS)
def test_causality(variant):
    est_mode, give = variant
    name, k = "rect6", 0.4
    om = omega_of(k)
    t = uniform_times(om, 6)
    n = 437
    base = add(sinusoid("heave", 0.2 * CHORD, om), sinusoid("flap", 0.02, om, 0.4))
    other = add(sinusoid("heave", 0.5 * CHORD, 1.7 * om, 2.0), sinusoid("pitch", 0.1, om))
    # (with the rates given, the new motion starts where the old one is: a jump of the
    # positions would be refused, since the rates do not integrate to it; the rates change.
    # Without them, the positions jump)
    shift = base(t[n])[0] - other(t[n])[0] if give else 0.0

    def changed(ti):
        if ti <= t[n]:
            return base(ti)
        q, r, a = other(ti)
        return q + shift, r, a
    a = drive(estimator(name, est_mode), t, base, give_rates=give)
    est = estimator(name, est_mode)
    b = drive(est, t, changed, give_rates=give)
    for i in range(n + 1):
        _same(a[i], b[i])
    assert a[n].valid
    # the change is visible a cycle later (the harmonic mode refits a few times a cycle)
    assert not np.isclose(a[n + N_PER].CL, b[n + N_PER].CL)
    # reset() forgets everything: the same run again gives the same estimates
    est.reset()
    c = drive(est, t[: n + 1], base, give_rates=give)
    for i in range(n + 1):
        _same(a[i], c[i])


# ============================================================ 8. LEV flags (paper's cases)
@pytest.mark.parametrize("est_mode", ["harmonic", "state_space"])
@pytest.mark.parametrize("h0", [0.05, 0.5, 1.0])
@pytest.mark.parametrize("name", ["rect6", "rect3", "rect1"])
def test_lev_flags_paper_cases(name, h0, est_mode):
    k = 0.4
    est = estimator(name, est_mode)
    om = omega_of(k)
    t = uniform_times(om, 8)
    out = drive(est, t, sinusoid("heave", h0 * CHORD, om))
    sol = solution(name, k, "heave")
    amp = np.abs(sol.lesp) * h0
    m = last_periods(t, om, 1)
    cyc = [e for e, keep in zip(out, m) if keep]
    assert len(cyc) == N_PER and all(e.valid for e in cyc)
    expect = amp.max() > LESP_CRIT
    assert any(e.lev_warning for e in cyc) == expect
    assert all(e.lev_warning == bool(e.lev_flags.any()) for e in cyc)
    # per station, where the amplitude is not within 1 % of the threshold
    ever = np.any([e.lev_flags for e in cyc], axis=0)
    clear = np.abs(amp / LESP_CRIT - 1) > 0.01
    assert np.array_equal(ever[clear], (amp > LESP_CRIT)[clear])
    if est_mode == "harmonic":
        la = cyc[-1].lesp_amplitude
        assert la is not None and la.shape == amp.shape
        assert np.max(np.abs(la / amp - 1)) < 0.01
    else:
        assert cyc[-1].lesp_amplitude is None


# ============================================================ 9. status bits
def test_status_values():
    assert [int(Status.WARMING_UP), int(Status.FREQUENCY_OUT_OF_RANGE), int(Status.SPEED_TOO_LOW),
            int(Status.UNLOCKED), int(Status.MODEL_REBUILDING)] == [1, 2, 4, 8, 16]
    assert int(Status.OK) == 0


def _invalid_and_empty(e):
    assert not e.valid
    assert math.isnan(e.CL) and math.isnan(e.CM) and math.isnan(e.lift) and math.isnan(e.moment)
    assert np.all(np.isnan(e.cl)) and np.all(np.isnan(e.lesp))
    assert e.lev_warning is False and not e.lev_flags.any()


def test_warming_up_before_lock_harmonic():
    est = estimator("rect6", "harmonic")
    om = omega_of(0.4)
    t = uniform_times(om, 4)
    out = drive(est, t, sinusoid("heave", 1.0 * CHORD, om))   # strong LEV once locked
    first_valid = next(i for i, e in enumerate(out) if e.valid)
    assert first_valid >= 2 * N_PER - 1                       # a 2-cycle window is needed
    for e in out[:first_valid]:
        assert e.status & Status.WARMING_UP
        _invalid_and_empty(e)
    assert any(e.lev_warning for e in out[-N_PER:])


def test_warming_up_state_space_estimated_rates():
    est = estimator("rect6", "state_space")
    om = omega_of(0.4)
    out = drive(est, uniform_times(om, 3), sinusoid("heave", 0.2 * CHORD, om))
    assert all(e.status == Status.WARMING_UP for e in out[:3])
    # joining a motion under way: warming up until the start-up transient has decayed
    # (docs/estimation.md), then valid for good, within two cycles
    first = next(i for i, e in enumerate(out) if e.valid)
    assert first < 2 * len(out) // 3
    assert all(e.valid for e in out[first:])


@pytest.mark.parametrize("est_mode", ["harmonic", "state_space"])
def test_speed_too_low(est_mode):
    est = estimator("rect6", est_mode, min_speed=1e-3)
    slow = 5e-4
    om = omega_of(0.4, speed=slow)
    t = uniform_times(om, 4)
    out = drive(est, t, sinusoid("heave", 0.2 * CHORD, om), give_rates=True, speed=slow)
    for e in out:
        assert e.status & Status.SPEED_TOO_LOW
        assert e.speed == slow
        _invalid_and_empty(e)


def test_frequency_out_of_range():
    est = estimator("rect6", "harmonic")
    assert est.table.k_max == pytest.approx(4.0)
    om = omega_of(6.0)
    t = uniform_times(om, 5)
    out = drive(est, t, sinusoid("pitch", 0.05, om))
    assert out[-1].status & Status.FREQUENCY_OUT_OF_RANGE
    assert out[-1].k == pytest.approx(6.0, rel=1e-3)
    assert sum(bool(e.status & Status.FREQUENCY_OUT_OF_RANGE) for e in out) >= N_PER
    assert not any(e.valid for e in out)
    for e in out[-N_PER:]:
        _invalid_and_empty(e)


# ============================================================ 10. state-space fit
@pytest.mark.parametrize("name", ["rect6", "rect1.5", "ell3"])
def test_state_space_fit(name):
    tab, mod = table(name), model(name)
    assert mod.fit_error_CL < 1e-3
    assert mod.fit_error < 2e-2
    assert np.all(mod.beta > 0) and np.all(np.diff(mod.beta) > 0)
    k = tab.k_grid
    kk = np.sort(np.concatenate([k, 0.5 * (k[1:] + k[:-1])]))       # grid and midpoints
    tv = tab.evaluate(kk)
    n = tab.stations.size
    H = np.concatenate([tv.CL[None], tv.CM[None], tv.cl.transpose(1, 0, 2),
                        tv.cm.transpose(1, 0, 2), tv.lesp.transpose(1, 0, 2)], axis=0)
    R = mod.response(kk)
    assert R.shape == H.shape == (2 + 3 * n, 3, kk.size)
    err = np.abs(R - H) / np.abs(H).max(axis=-1, keepdims=True)
    assert err[0].max() < 1e-3
    assert err.max() < 2e-2
    # steady value exact
    assert np.max(np.abs(R[..., 0] - H[..., 0])) < 1e-12 * np.abs(H).max()


# --- review regressions ---------------------------------------------------------------------
def test_infinite_rates_rejected_and_state_unchanged():
    cfg = EstimatorConfig(Wing.rectangular(3, 0.1), mode="state_space", speed=0.1)
    est, twin = LoadEstimator(cfg), LoadEstimator(cfg)
    for i in range(5):
        for e in (est, twin):
            e.update(i * 0.01, heave=0.001 * i, rates=(0.1, 0, 0), accels=(0, 0, 0))
    with pytest.raises(RejectedSample) as exc:
        est.update(0.05, heave=0.005, rates=(math.inf, 0, 0), accels=(0, 0, 0))
    assert exc.value.reason == "non_finite"
    with pytest.raises(RejectedSample):
        est.update(0.05, heave=0.005, rates=(0, 0, 0), accels=(0, -math.inf, 0))
    a = est.update(0.05, heave=0.005, rates=(0.1, 0, 0), accels=(0, 0, 0))
    b = twin.update(0.05, heave=0.005, rates=(0.1, 0, 0), accels=(0, 0, 0))
    assert a.status == b.status and math.isfinite(a.CL) == math.isfinite(b.CL)
    np.testing.assert_array_equal(a.lesp, b.lesp)     # the rejections left no trace
    assert a.CL == b.CL or (math.isnan(a.CL) and math.isnan(b.CL))


def test_harmonic_locks_when_the_window_exceeds_the_buffer():
    """More samples per window than the buffer holds: the buffer thins itself, the span of
    whole cycles stays, and the tracker still locks onto the right amplitude."""
    wing = Wing.rectangular(3, 0.1)
    est = LoadEstimator(EstimatorConfig(wing, mode="harmonic", speed=0.1,
                                        max_window_samples=1000))
    k, U, c, h0 = 0.4, 0.1, 0.1, 0.005
    om = 2 * k * U / c
    T = 2 * math.pi / om
    t = np.arange(0, 5 * T, T / 2000)          # 2 cycles = 4000 samples > 1000
    out = [est.update(float(x), heave=h0 * math.cos(om * x)) for x in t]
    last = out[-2000:]                         # the last cycle: locked throughout
    assert all(o.valid for o in last), [int(o.status) for o in last if not o.valid][:5]
    sol = ULLTSolver(wing).solve(k, heave(), stations=est.table.stations)
    amp = np.max(np.abs([o.CL for o in last]))
    assert amp == pytest.approx(abs(sol.CL) * h0 / c, rel=1e-2)


# -- the harmonic tracker's order statistics, against numpy's definitions ----------------------
def test_percentiles_are_numpys_linear_percentiles():
    """``harmonic.percentiles`` (one sort) gives exactly ``np.percentile``'s numbers, ties,
    single rows and the 0 / 100 ends included: the tracker's thresholds do not move."""
    from ullt_ros.estimation.harmonic import percentiles
    rng = np.random.default_rng(3)
    for n in [*range(1, 70), 255, 256, 2548, 6283]:
        x = rng.standard_normal((n, 3)) * rng.uniform(0.01, 10.0)
        if n % 3 == 0:
            x = np.round(x, 1)                     # ties
        for pcts in ((5.0, 95.0), (0.0, 100.0), (50.0,), (90.0, 10.0)):
            assert np.array_equal(percentiles(x, pcts), np.percentile(x, pcts, axis=0)), \
                (n, pcts)


def test_median5_is_the_median_of_five():
    """The selection network's median of five arrays, every 5-tuple of 5 values (ties
    included) and random ones, is ``np.median`` of them."""
    import itertools

    from ullt_ros.estimation.harmonic import median5
    v = np.array(list(itertools.product(range(5), repeat=5)), dtype=float)
    assert np.array_equal(median5(*v.T), np.median(v, axis=1))
    x = np.random.default_rng(4).standard_normal((5, 1000, 3))
    assert np.array_equal(median5(*x), np.median(x, axis=0))


def test_refit_crossings_with_the_screens_amplitude_are_the_recomputed_ones(monkeypatch):
    """The refit hands the crossings the Hampel screen's robust amplitude of the buffer when
    the screen changed nothing: at every refit of a stream with glitches (some screens drop
    samples, most do not), it is the amplitude of the samples the crossings get, and so are
    the crossings those computed afresh."""
    from ullt_ros.estimation import harmonic as H
    calls = {"reused": 0, "fresh": 0}
    original = H.dominant_crossings

    def checked(t, q, amps=None):
        got = original(t, q, amps)
        if amps is None:
            calls["fresh"] += 1
            return got
        calls["reused"] += 1
        lo, hi = H.percentiles(q, H.AMPLITUDE_PERCENTILES)     # the amplitude of these q
        assert np.array_equal(amps, 0.5 * (hi - lo))
        again = original(t, q)
        assert np.array_equal(got[0], again[0]) and np.array_equal(got[1], again[1])
        return got

    monkeypatch.setattr(H, "dominant_crossings", checked)
    est = LoadEstimator(EstimatorConfig(Wing.rectangular(3.0, 0.1), speed=1.0, n_stations=8))
    w = 8.0
    for i in range(12000):
        t = i * 1e-3
        h = 0.005 * math.cos(w * t) + (0.003 if i % 997 == 500 else 0.0)   # glitches
        try:
            est.update(t, heave=h)
        except RejectedSample:
            pass
    assert calls["reused"] > 10 and calls["fresh"] > 0, calls
