"""Thrust, suction, power and efficiency (ullt_ros.core.thrust) against analytic limits:
Garrick's 2D closed forms (AR -> infinity), Prandtl's induced drag (steady elliptic wing), the
2D wake-energy identity, zero-circulation (feathered) motions, and exact symmetry/scaling
properties. Reference values are computed here from the literature formulas, never copied
from the module's output."""
import dataclasses
import functools
import math

import numpy as np
import pytest
from scipy import special

from ullt_ros import ULLTSolver, Wing, flap, heave, heave_shape, pitch
from ullt_ros.core.thrust import (
    ThrustMean,
    cycle_mean,
    instantaneous_thrust,
    limited_suction,
    section_thrust,
    section_thrust_2d,
    span_quadrature,
    thrust_mean,
    thrust_table,
)

K_GARRICK = [0.05, 0.1, 0.2, 0.4, 0.7, 1.0, 1.5, 2.0, 3.0]


@functools.cache
def solver(planform, ar, n_terms=24):
    return ULLTSolver(Wing.from_planform(planform, ar), n_terms=n_terms)


def theodorsen_FG(k):
    """F(k) = Re C(k), G(k) = Im C(k), C = H1(2)/(H1(2) + i H0(2)) (Theodorsen 1935)."""
    h0, h1 = special.hankel2(0, k), special.hankel2(1, k)
    c = h1 / (h1 + 1j * h0)
    return c.real, c.imag


# ----------------------------------------------------------------------------------------------
# Garrick, I. E. (1936), "Propulsion of a flapping and oscillating airfoil", NACA Report 567.
# Notation: semichord b, k = omega b / U (= omega c/(2U), ours), pitch axis at x = b a from
# mid-chord (a = -1 leading edge, a = 2 x_p - 1 for our chord fraction x_p), F + iG = C(k).
# Coefficients on rho b U^2 = (1/2) rho U^2 c (force) and rho b U^3 = (1/2) rho U^3 c (power).
#   pure plunge, amplitude h0 (h* = h0/c, h0/b = 2 h*):
#       C_T = pi k^2 (h0/b)^2 (F^2 + G^2) = 4 pi k^2 h*^2 (F^2 + G^2)
#       C_P = pi k^2 (h0/b)^2 F          = 4 pi k^2 h*^2 F         (so eta = (F^2 + G^2)/F)
#   pure pitch, amplitude alpha0 about a:
#       C_T = pi k^2 alpha0^2 [ (F^2 + G^2)(1/k^2 + (1/2 - a)^2) + (1/2 - a)(1/2 - F)
#                               - F/k^2 - (1/2 + a) G/k ]
#       C_P = pi k^2 alpha0^2 [ (1/2 - a)/2 - (1/2 + a)(G/k + (1/2 - a) F) ]
# The pitching forms are easily mis-transcribed (signs of the (1/2 - a) terms, k vs k^2); they
# were re-derived from Garrick's construction and are checked below against an independent
# time-domain evaluation of that construction (``garrick_time_domain``).
# ----------------------------------------------------------------------------------------------
def garrick_heave(k, h_star=1.0):
    F, G = theodorsen_FG(k)
    q = 4 * math.pi * k * k * h_star ** 2
    return q * (F * F + G * G), q * F


def garrick_pitch(k, x_p, alpha0=1.0):
    F, G = theodorsen_FG(k)
    a = 2 * x_p - 1
    b = 0.5 - a
    ct = math.pi * k * k * alpha0 ** 2 * ((F * F + G * G) * (1 / k ** 2 + b * b) + b * (0.5 - F)
                                         - F / k ** 2 - (0.5 + a) * G / k)
    cp = math.pi * k * k * alpha0 ** 2 * (0.5 * b - (0.5 + a) * (G / k + b * F))
    return ct, cp


def garrick_time_domain(k, h_down, alpha, a, n=64):
    """Garrick's construction in his and Theodorsen's own notation, sampled in time: rho = U =
    b = 1 (so c = 2 and coefficients are forces/powers per unit span), h positive DOWN, alpha
    nose-up about x = a; complex amplitudes (e^{i omega t}, omega = k). Theodorsen (1935):
        Q = h' + U alpha + b (1/2 - a) alpha'
        L = pi rho b^2 (h'' + U alpha' - b a alpha'') + 2 pi rho U b C Q            (up)
        M = pi rho b^2 (b a h'' - U b (1/2 - a) alpha' - b^2 (1/8 + a^2) alpha'')
            + 2 pi rho U b^2 (a + 1/2) C Q                                         (nose-up)
    Garrick: leading-edge suction S = (pi rho b / 2) (2 C Q - b alpha')^2, thrust T = S - L alpha,
    power supplied P = L h' - M alpha' (the wing moves up with -h')."""
    F, G = theodorsen_FG(k)
    C = F + 1j * G
    w = k
    hd, hdd = 1j * w * h_down, -w * w * h_down
    ad, add = 1j * w * alpha, -w * w * alpha
    Q = hd + alpha + (0.5 - a) * ad
    L = math.pi * (hdd + ad - a * add) + 2 * math.pi * C * Q
    M = (math.pi * (a * hdd - (0.5 - a) * ad - (0.125 + a * a) * add)
         + 2 * math.pi * (a + 0.5) * C * Q)
    sing = 2 * C * Q - ad
    t = 2 * math.pi * np.arange(n) / n / w
    re = lambda z: np.real(z * np.exp(1j * w * t))
    S = 0.5 * math.pi * re(sing) ** 2
    T = S - re(L) * re(alpha)
    P = re(L) * re(hd) - re(M) * re(ad)
    return float(np.mean(T)), float(np.mean(P))


# ------------------------------------------------------------------ Garrick transcription
@pytest.mark.parametrize("k", K_GARRICK)
def test_garrick_closed_forms_match_time_domain_construction(k):
    ct, cp = garrick_time_domain(k, 1.0, 0.0, 0.0)
    ref = garrick_heave(k, 0.5)               # h0 = 1 = b: h* = h0/c = 1/2
    assert ct == pytest.approx(ref[0], rel=1e-12) and cp == pytest.approx(ref[1], rel=1e-12)
    for x_p in (0.0, 0.25, 0.5, 0.75, 1.0):
        ct, cp = garrick_time_domain(k, 0.0, 1.0, 2 * x_p - 1)
        ref = garrick_pitch(k, x_p)
        assert ct == pytest.approx(ref[0], rel=1e-10, abs=1e-13)
        assert cp == pytest.approx(ref[1], rel=1e-10, abs=1e-13)


@pytest.mark.parametrize("k", K_GARRICK)
def test_2d_section_equals_garrick(k):
    r = section_thrust_2d(k, h_star=1.0)
    ct, cp = garrick_heave(k)
    assert r.CT == pytest.approx(ct, rel=1e-12) and r.CP == pytest.approx(cp, rel=1e-12)
    F, G = theodorsen_FG(k)
    assert r.efficiency == pytest.approx((F * F + G * G) / F, rel=1e-12)
    for x_p in (0.0, 0.25, 0.5, 1.0):
        r = section_thrust_2d(k, h_star=x_p - 0.5, alpha=1.0)     # pitch about x_p
        ct, cp = garrick_pitch(k, x_p)
        assert r.CT == pytest.approx(ct, rel=1e-11, abs=1e-13)
        assert r.CP == pytest.approx(cp, rel=1e-11, abs=1e-13)
    # combined heave (up) and pitch with a phase: Garrick's time-domain construction, h down
    h, al, x_p = 0.3, 0.2 * np.exp(1j * 1.1), 0.3
    r = section_thrust_2d(k, h_star=h + (x_p - 0.5) * al, alpha=al)
    ct, cp = garrick_time_domain(k, -2 * h, al, 2 * x_p - 1)      # h/b = 2 h/c, down
    assert r.CT == pytest.approx(ct, rel=1e-10) and r.CP == pytest.approx(cp, rel=1e-10)


def test_garrick_heave_limits():
    """Plunge: eta -> 1 as k -> 0 and -> 1/2 as k -> infinity (Garrick)."""
    assert section_thrust_2d(1e-4, h_star=1.0).efficiency == pytest.approx(1.0, abs=2e-3)
    assert section_thrust_2d(200.0, h_star=1.0).efficiency == pytest.approx(0.5, abs=2e-3)


# ------------------------------------------------------------------ AR -> infinity: Garrick
def _tol(r_ct, ref_ct, ref_cs):
    """0.5 % of the force scale: |C_T| or, where C_T crosses zero (pitch), the mean suction."""
    return 0.005 * max(abs(ref_ct), ref_cs)


@pytest.mark.parametrize("k", K_GARRICK)
def test_high_aspect_ratio_tends_to_garrick(k):
    S = solver("rectangular", 1e4, 96)
    F, G = theodorsen_FG(k)
    r = thrust_mean(S, k, heave())
    ct, cp = garrick_heave(k)
    assert abs(r.CT - ct) < 0.005 * ct
    assert abs(r.CP - cp) < 0.005 * cp
    assert abs(r.efficiency - (F * F + G * G) / F) < 0.005 * (F * F + G * G) / F
    for x_p in (0.25, 0.5):
        r = thrust_mean(S, k, pitch(x_p))
        ct, cp = garrick_pitch(k, x_p)
        a = 2 * x_p - 1
        lesp = abs((F + 1j * G) * (1 + 1j * k * (0.5 - a)) - 0.5j * k)   # 2D LESP per radian
        cs = math.pi * lesp ** 2
        assert abs(r.CT - ct) < _tol(r.CT, ct, cs), (x_p, r.CT, ct)
        assert abs(r.CP - cp) < 0.005 * abs(cp)
        assert abs(r.CS - cs) < 0.005 * cs


# ------------------------------------------------------------------ steady limit: Prandtl
@pytest.mark.parametrize("ar", [2, 4, 8, 12])
def test_steady_elliptic_induced_drag(ar):
    S = solver("elliptic", ar)
    cl_prandtl = 2 * math.pi / (1 + 2 / ar)
    for k in (0.0, 1e-3):
        r = thrust_mean(S, k, pitch(0.25))
        cl = S.solve(k, pitch(0.25)).CL
        drag = 0.5 * abs(cl) ** 2 / (math.pi * ar)            # mean of C_L(t)^2/(pi AR)
        assert abs(-r.CT - drag) < 0.005 * drag
        assert abs(-r.CT - 0.5 * cl_prandtl ** 2 / (math.pi * ar)) < 0.005 * drag
    assert math.isnan(thrust_mean(S, 0.0, pitch(0.25)).efficiency)     # C_P = 0: undefined
    # heave at unit quasi-steady angle amplitude (h0* = 1/(2k)): Knoller-Betz thrust = suction
    # 2 pi a_eff^2 (mean pi a_eff^2), and the power exceeds it by the induced drag
    k = 1e-3
    r = thrust_mean(S, k, heave() * (1 / (2 * k)))
    a_eff = 1 / (1 + 2 / ar)
    assert abs(r.CT - math.pi * a_eff ** 2) < 0.005 * math.pi * a_eff ** 2
    drag = 0.5 * cl_prandtl ** 2 / (math.pi * ar)
    assert abs((r.CP - r.CT) - drag) < 0.005 * drag


# ------------------------------------------------------------------ energy balance
@pytest.mark.parametrize("k", [0.01, 0.1, 0.4, 1.0, 3.0, 10.0])
def test_2d_wake_energy_identity(k):
    """2D: C_P - C_T = pi (F - F^2 - G^2) |W_3/4/U|^2 >= 0 for any (h, alpha), W_3/4 the
    three-quarter-chord upwash amplitude (derivation in docs/thrust.md); F - |C|^2 >= 0 since
    C(k) lies in the disc |C - 1/2| <= 1/2."""
    F, G = theodorsen_FG(k)
    assert F - F * F - G * G >= 0
    rng = np.random.default_rng(7)
    for _ in range(5):
        h, al = rng.normal(size=2) + 1j * rng.normal(size=2)
        r = section_thrust_2d(k, h_star=h, alpha=al)
        w34 = 2j * k * h - (1 + 0.5j * k) * al
        e = math.pi * (F - F * F - G * G) * abs(w34) ** 2
        assert (r.CP - r.CT) == pytest.approx(e, rel=1e-10, abs=1e-14)


def test_2d_steady_limit_no_wake_energy():
    """As k -> 0 the 2D wake energy vanishes relative to the power: C_P - C_T = o(C_P)."""
    ratios = []
    for k in (1e-2, 1e-3, 1e-4):
        r = section_thrust_2d(k, h_star=1.0)
        ratios.append((r.CP - r.CT) / r.CP)
    assert ratios[0] > ratios[1] > ratios[2] > 0 and ratios[2] < 2e-3


def _motions():
    ms = {"heave": heave(), "flap": flap()}
    for x_p in (0.0, 0.25, 0.5, 1.0):
        ms[f"pitch{x_p}"] = pitch(x_p)
    for ph in range(0, 360, 45):
        e = np.exp(1j * math.radians(ph))
        ms[f"heave+pitch@{ph}"] = heave() + 0.5 * e * pitch(0.25)
        ms[f"flap+pitch@{ph}"] = flap() + 0.3 * e * pitch(0.5)
        ms[f"heave+flap@{ph}"] = heave() + e * flap()
    return ms


def _energy_parts(S, k, motion):
    """(C_P - C_T, 2D wake part, induced part): per section the effective motion h - F is
    Theodorsen's, so c_p - c_t = pi (F_l - |C_l|^2)|W_eff|^2 - mean(c_n * iωF/U)."""
    st, w = span_quadrature(S)
    sol = S.solve(k, motion, stations=st)
    sec = section_thrust(sol, S.wing, motion, pivot=0.5)
    F, G = theodorsen_FG(np.maximum(k * sec.chord, 1e-300))
    w_eff = (sec.hdot - sol.downwash) - (1 + 0.5j * k * sec.chord) * sec.alpha
    wake2d = float(np.sum(w * math.pi * (F - F * F - G * G) * np.abs(w_eff) ** 2))
    induced = float(-np.sum(w * cycle_mean(sec.cn, sol.downwash)))
    r = thrust_mean(S, k, motion)
    return r.CP - r.CT, wake2d, induced, r


@pytest.mark.parametrize("planform,ar", [("rectangular", 2), ("rectangular", 4),
                                         ("elliptic", 2), ("tapered", 6)])
@pytest.mark.parametrize("k", [0.05, 0.8, 3.0])
def test_energy_decomposition_identity(planform, ar, k):
    S = solver(planform, ar)
    for name, m in list(_motions().items())[::3]:
        total, wake2d, induced, r = _energy_parts(S, k, m)
        assert wake2d >= 0
        scale = abs(r.CP) + abs(r.CT)
        assert total == pytest.approx(wake2d + induced, rel=1e-9, abs=1e-12 * scale), name


@pytest.mark.parametrize("planform,ar", [("rectangular", 4), ("rectangular", 8),
                                         ("elliptic", 2), ("elliptic", 4), ("elliptic", 8)])
def test_energy_balance_nonnegative(planform, ar):
    S = solver(planform, ar)
    for k in (0.05, 0.2, 0.8, 1.6, 3.0):
        for name, m in _motions().items():
            r = thrust_mean(S, k, m)
            assert r.CP - r.CT >= -1e-12 * abs(r.CP), (k, name, r.CP, r.CT)
            if r.CP > 0 and r.CT > 0:
                assert r.efficiency <= 1.0


def test_energy_balance_fails_outside_ullt_validity():
    """A finding, not a wish: on a rectangular AR 2 wing flapping at k = 3 (nu = 6) the ULLT's
    3D correction returns energy (-∫ l dF/dt dy < 0) faster than the 2D wake takes it, and
    C_P < C_T. The 2D part stays >= 0; the uniform-downwash strip model is outside its range
    (low AR, high nu, motion concentrated at square tips). docs/thrust.md discusses it."""
    total, wake2d, induced, _ = _energy_parts(solver("rectangular", 2), 3.0, flap())
    assert wake2d > 0 and induced < 0 and total < 0
    # the same motion on the elliptic wing, and AR >= 4, are fine
    assert _energy_parts(solver("elliptic", 2), 3.0, flap())[0] > 0
    assert _energy_parts(solver("rectangular", 4), 3.0, flap())[0] > 0


@pytest.mark.parametrize("k", [0.1, 1.0, 3.0])
def test_feathered_motion_sheds_nothing(k):
    """Heave and mid-chord pitch with W_3/4 = 0 (alpha = 2ik h*/(1 + ik/2)) carry no bound
    circulation on a rectangular wing, so F = 0, and no energy goes into the wake: C_P = C_T.
    Both vanish: the added-mass loads are reactive, and the suction (nonzero) is balanced
    exactly by the tilt of the normal force."""
    S = solver("rectangular", 3)
    m = heave() + (2j * k / (1 + 0.5j * k)) * pitch(0.5)
    r = thrust_mean(S, k, m)
    assert r.CS > 1e-4
    assert abs(r.CP) < 1e-12 * r.CS and abs(r.CT) < 1e-12 * r.CS
    assert np.max(np.abs(S.solve(k, m).gamma)) < 1e-12


# ------------------------------------------------------------------ quadratic scaling, symmetry
def test_quadratic_scaling_and_phase_invariance():
    S = solver("tapered", 5)
    m = heave() + (0.4 - 0.3j) * pitch(0.3) + 0.2j * flap()
    base = thrust_mean(S, 0.6, m)
    for w in (2.0, -2.0, 2j, 2 * np.exp(0.7j)):
        r = thrust_mean(S, 0.6, w * m)
        assert r.CT == pytest.approx(4 * base.CT, rel=1e-12)
        assert r.CP == pytest.approx(4 * base.CP, rel=1e-12)
        assert r.efficiency == pytest.approx(base.efficiency, rel=1e-12)
    r = thrust_mean(S, 0.6, np.exp(1.3j) * m)                     # a time shift
    assert r.CT == pytest.approx(base.CT, rel=1e-12)


def test_symmetric_and_antisymmetric_motions_do_not_interact():
    """On a symmetric wing the cross terms of a symmetric and an antisymmetric (roll) motion
    integrate to zero over the span, for any phase; the roll's c_t(y) is even in y."""
    S = solver("rectangular", 4)
    roll = heave_shape(lambda e: e)
    sym = heave() + 0.3 * pitch(0.25)
    rs, ra = thrust_mean(S, 0.5, sym), thrust_mean(S, 0.5, roll)
    assert ra.CT > 0 and ra.CP > 0
    for ph in (0.0, 0.9, 2.5):
        r = thrust_mean(S, 0.5, sym + np.exp(1j * ph) * roll)
        assert r.CT == pytest.approx(rs.CT + ra.CT, rel=1e-9)
        assert r.CP == pytest.approx(rs.CP + ra.CP, rel=1e-9)
    ct = ra.sections.ct_mean
    assert np.max(np.abs(ct - ct[::-1])) < 1e-10 * np.max(np.abs(ct))


def test_power_independent_of_reference_point_and_weights():
    S = solver("elliptic", 5)
    st, w = span_quadrature(S)
    assert w.sum() == pytest.approx(1.0, rel=1e-12)
    sol = S.solve(0.7, pitch(0.3) + heave(), stations=st, xm=0.25)
    assert np.sum(w * sol.cl) == pytest.approx(sol.CL, rel=1e-12)  # the solver's quadrature
    a = section_thrust(sol, S.wing, pitch(0.3) + heave(), pivot=0.0)
    b = section_thrust(sol, S.wing, pitch(0.3) + heave(), pivot=0.8)
    assert np.allclose(a.cp_mean, b.cp_mean, rtol=1e-12, atol=1e-14)
    assert np.allclose(a.ct_mean, b.ct_mean, rtol=0, atol=0)


# ------------------------------------------------------------------ LESP-limited suction
def test_lesp_limit_no_loss_above_peak():
    S = solver("rectangular", 3)
    r = thrust_mean(S, 0.4, heave() * 0.1)
    peak = np.max(np.abs(r.sections.lesp))
    q = thrust_mean(S, 0.4, heave() * 0.1, lesp_limit=1.0001 * peak)
    assert q.CT == pytest.approx(r.CT, rel=1e-14) and q.suction_loss == pytest.approx(0, abs=1e-15)
    assert q.CT_attached == r.CT and q.CP == r.CP


@pytest.mark.parametrize("motion", [heave() * 0.5, pitch(0.25) * 0.3,
                                    heave() * 0.5 - 0.2j * pitch(0.25)])
def test_lesp_limit_loses_suction(motion):
    S = solver("rectangular", 3)
    att = thrust_mean(S, 0.4, motion)
    lim = thrust_mean(S, 0.4, motion, lesp_limit=0.16)     # the paper's critical LESP
    assert np.max(np.abs(att.sections.lesp)) > 0.16
    assert lim.suction_loss > 0 and lim.CT < att.CT
    assert lim.CT_attached == pytest.approx(att.CT, rel=1e-13)
    assert lim.CP == att.CP                       # suction does no work
    # against time sampling of the realised suction at every section (independent route)
    th = 2 * np.pi * np.arange(2048) / 2048
    lt = np.real(att.sections.lesp[:, None] * np.exp(1j * th))
    cs = 2 * np.pi * np.mean(np.minimum(np.abs(lt), 0.16) ** 2, axis=1)
    _, w = span_quadrature(S)
    assert lim.CS == pytest.approx(np.sum(w * cs), rel=1e-6)
    # the module's own sampling option converges to its closed form
    sampled = thrust_mean(S, 0.4, motion, lesp_limit=0.16, n_phase=256).CS
    assert sampled == pytest.approx(lim.CS, rel=1e-4)
    # no suction at all
    zero = thrust_mean(S, 0.4, motion, lesp_limit=0.0)
    assert zero.CS == 0 and zero.CT == pytest.approx(att.CT - att.CS_attached, rel=1e-12)


def test_limited_suction_closed_form():
    a = np.array([0.0, 0.1, 0.5, 2.0]) * np.exp(0.4j)
    assert np.allclose(limited_suction(a), np.pi * np.abs(a) ** 2)
    assert np.allclose(limited_suction(a, 10.0), np.pi * np.abs(a) ** 2)
    # A = 2, limit = 1: theta_c = pi/3; mean over a quarter period of min(4 cos^2, 1)
    # = (2/pi)[pi/3 + 4 (pi/12 - sqrt(3)/8)] = 4/3 - sqrt(3)/pi
    ref = 2 * np.pi * (4 / 3 - math.sqrt(3) / np.pi)
    assert limited_suction(np.array([2.0j]), 1.0)[0] == pytest.approx(ref, rel=1e-13)
    with pytest.raises(ValueError):
        limited_suction(a, -0.1)


# ------------------------------------------------------------------ time-domain formulas
def test_instantaneous_formulas_average_to_the_means():
    S = solver("elliptic", 4)
    m = flap() + 0.2 * np.exp(0.6j) * pitch(0.25)
    r = thrust_mean(S, 0.8, m)
    sec = r.sections
    _, w = span_quadrature(S)
    cts, cps, css = [], [], []
    for th in 2 * np.pi * np.arange(16) / 16:
        e = np.exp(1j * th)
        it = instantaneous_thrust(*(np.real(z * e) for z in (sec.lesp, sec.cn, sec.cm, sec.alpha,
                                                               sec.hdot, sec.alphadot)), w)
        cts.append(it.CT)
        cps.append(it.CP)
        css.append(np.sum(w * it.cs))
    assert np.mean(cts) == pytest.approx(r.CT, rel=1e-12)
    assert np.mean(cps) == pytest.approx(r.CP, rel=1e-12)
    assert np.mean(css) == pytest.approx(r.CS, rel=1e-12)
    it = instantaneous_thrust([0.3, -0.3], [1.0, 1.0], [0.0, 0.0], [0.1, 0.1], [0.0, 0.0],
                              [0.0, 0.0], [0.5, 0.5], lesp_limit=0.2)
    assert np.allclose(it.cs, 2 * np.pi * 0.04) and it.CT == pytest.approx(2 * np.pi * 0.04 - 0.1)


def test_result_types_and_table():
    r = thrust_mean(solver("rectangular", 3), 0.4, heave())
    assert isinstance(r, ThrustMean)
    d = r.to_dict()
    assert d["CT_mean"] == r.CT and d["efficiency"] == r.efficiency
    assert thrust_mean(solver("rectangular", 3), 0.0, heave()).to_dict()["efficiency"] is None
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.CT = 0.0
    table = thrust_table(ks=(0.4,))
    assert "0.40" in table and "eta" in table
