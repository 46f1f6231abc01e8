"""Closed-form checks of the hydraulic component laws (independent of the code under test).

Every expected value here is derived by hand (formula in the test) from the
machine file's numbers (models/machines/backhoe_crowd.toml, written out again
below and checked against the loader), never by calling the function under
test.  Sources of the laws: thesis eq. 5.11 (valve dynamics), 5.13-5.17
(chamber compressibility), 5.20 (friction); pump lag and relief/check laws:
module docstrings of models.hydraulics.pump / return_line (assumed models).
"""
import dataclasses
import math
from dataclasses import replace

import numpy as np
import pytest

from models.hydraulics import FourValveActuator
from models.hydraulics.integrator import TRBDF2
from models.hydraulics.valve import valve_rates
from models.machines import load_machine

M = load_machine("backhoe_crowd")

# ---- machine numbers by hand (backhoe_crowd.toml), SI
LPH_PER_SQRT_MPA = 1e-3 / 3600.0 / math.sqrt(1e6)  # (L/h)/sqrt(MPa) -> m^3/(s sqrt(Pa))
K_MAX = 8000 * LPH_PER_SQRT_MPA  # every EHPV, fig 2.8 / 8.13
K_CHECK = 20000 * LPH_PER_SQRT_MPA  # return check (assumed in the toml)
OMEGA_N, ZETA = 72.05, 1.25  # seed 5.3.3, eq. 5.11
A_A, A_B, STROKE = 7854e-6, 4737e-6, 0.810  # seed 9.2
V0_A, V0_B = 0.3e-3, 0.3e-3
B_OIL = 700e6
P_ATM, N_POLY = 0.101325e6, 1.4
A1, A2, C_VISC, V_SMOOTH = 60e-6, 30e-6, 3000.0, 0.005
P_MIN, P_MAX, Q_MAX, TAU, V_SUPPLY = 3e6, 25e6, 8316e-3 / 3600.0, 0.05, 1.0e-3
P_CRACK, P_FULL_OPEN = 0.7e6, 0.3e6


def test_hand_numbers_are_the_machine_file():
    """Guards the hand-written constants above against a changed machine file."""
    for vp in M.valves.as_tuple():
        assert vp.K_max == pytest.approx(K_MAX, rel=1e-12)
        assert (vp.omega_n, vp.zeta) == (OMEGA_N, ZETA)
    c = M.cylinder
    assert (c.A_a, c.A_b, c.stroke, c.V0_a, c.V0_b) == pytest.approx((A_A, A_B, STROKE, V0_A, V0_B), rel=1e-12)
    assert M.fluid.bulk_modulus == pytest.approx(B_OIL) and M.fluid.air_fraction == 0.0
    assert (M.fluid.p_atm, M.fluid.polytropic_n) == pytest.approx((P_ATM, N_POLY))
    f = M.friction
    assert (f.a1, f.a2, f.C, f.v_smooth) == pytest.approx((A1, A2, C_VISC, V_SMOOTH), rel=1e-12)
    p = M.pump
    assert (p.p_min, p.p_max, p.q_max, p.tau, p.V_supply) == pytest.approx((P_MIN, P_MAX, Q_MAX, TAU, V_SUPPLY))
    r = M.return_line
    assert (r.p_crack, r.p_full_open, r.K_check, r.p_tank) == pytest.approx((P_CRACK, P_FULL_OPEN, K_CHECK, 0.0))


# =================================================================== 1. eq. 5.11
def step_response(K_f, t):
    """Overdamped step response of K'' + 2 zeta w K' + w^2 K = w^2 K_f from rest.

    Roots r1,2 = -w (zeta -/+ sqrt(zeta^2 - 1)) (real, zeta > 1);
    K = K_f (1 + c1 e^{r1 t} + c2 e^{r2 t}) with K(0) = 0, K'(0) = 0:
    c1 + c2 = -1, r1 c1 + r2 c2 = 0  ->  c1 = -r2/(r2 - r1), c2 = r1/(r2 - r1).
    """
    s = math.sqrt(ZETA * ZETA - 1.0)
    r1, r2 = -OMEGA_N * (ZETA - s), -OMEGA_N * (ZETA + s)
    t = np.asarray(t, dtype=float)
    return K_f * (1.0 - (r2 * np.exp(r1 * t) - r1 * np.exp(r2 * t)) / (r2 - r1))


def test_step_response_formula_solves_eq_5_11():
    """The hand formula itself: residual of the ODE by finite differences and the initial state."""
    K_f = 0.4 * K_MAX
    t = np.linspace(0.0, 0.2, 4001)
    K = step_response(K_f, t)
    h = t[1] - t[0]
    Kd = np.gradient(K, h, edge_order=2)
    Kdd = np.gradient(Kd, h, edge_order=2)
    res = Kdd + 2 * ZETA * OMEGA_N * Kd + OMEGA_N**2 * K - OMEGA_N**2 * K_f
    assert np.max(np.abs(res[5:-5])) < 1e-3 * OMEGA_N**2 * K_f
    # from rest K(0) = K'(0) = 0 and K''(0) = w^2 K_f, so K(h) = K_f w^2 h^2 / 2 (1 + O(zeta w h))
    h0 = 1e-5
    assert K[0] == 0.0
    assert float(step_response(K_f, h0)) == pytest.approx(K_f * OMEGA_N**2 * h0**2 / 2, rel=5 * ZETA * OMEGA_N * h0)
    assert np.all(np.diff(K) >= 0.0) and K[-1] < K_f  # over-damped: monotone, no overshoot


def test_valve_rates_integrated_by_trbdf2_match_step_response():
    """valve_rates (eq. 5.11 as two first-order equations) through the project's TR-BDF2."""
    K_f = 0.4 * K_MAX

    def fun(z):
        return np.array(valve_rates(z[0], z[1], K_f, OMEGA_N, ZETA)), np.zeros(0)

    st = TRBDF2(fun, np.array([1e-6 * K_MAX, 1e-4 * K_MAX]), 1e-7, np.array([1e-2 * K_MAX, 1e-1 * K_MAX]))
    z, q = np.zeros(2), np.zeros(0)
    dt = 2e-3
    for k in range(1, 101):
        z, q = st.integrate(z, q, dt)
        assert abs(z[0] - step_response(K_f, k * dt)) <= 1e-4 * K_f, k


@pytest.mark.parametrize("i_cmd, frac", [(1.0, 0.50), (0.9, 0.40), (1.6, 1.0)])
def test_actuator_conductance_step_with_large_constant_dp(i_cmd, frac):
    """Current step on K_sa in the actuator with a large, nearly constant dp = p_s - p_a.

    Target by hand from the toml table (forward curve): 1.0 A -> 0.50,
    0.9 A -> (0.30 + 0.50)/2 = 0.40 (linear interpolation), 1.6 A -> 1.0
    (i_max).  To keep dp constant the supply and head volumes are made huge
    (10 m^3): over 0.6 s p_s and p_a move by < 1 MPa while dp > 15 MPa,
    so the forward/reverse blend weight is 1 to machine precision.

    Tolerance: the actuator's error control holds the conductance states to an
    absolute 1e-4 K_max per step (FourValveActuator._atol, independent of
    rtol), which accumulates to 3.8e-4 K_f over the rise; the transient is
    therefore checked to 5e-4 K_f here (the stepper itself meets 1e-4 with a
    tighter atol, test above), the settled value to 1e-5 K_f.
    """
    big = replace(M, cylinder=replace(M.cylinder, V0_a=10.0), pump=replace(M.pump, V_supply=10.0))
    a = FourValveActuator(big, mechanics=False, x0=0.4, rtol=1e-6)
    a.reset(x0=0.4, p_a=3e6, p_s=20e6)
    K_f = frac * K_MAX
    dt = 5e-3
    for k in range(1, 121):
        o = a.step(dt, {"i_sa": i_cmd, "p_s_cmd": 20e6, "v": 0.0})
        assert abs(o["K_sa"] - float(step_response(K_f, k * dt))) <= 5e-4 * K_f, (k, o["K_sa"])
        assert o["p_s"] - o["p_a"] > 15e6
        assert o["K_sb"] == o["K_at"] == o["K_bt"] == 0.0
    # settled: e^{r1 t} = e^{-36.0 * 0.6} = 4e-10
    assert o["K_sa"] == pytest.approx(K_f, rel=1e-5)


# ============================================================ 2. eq. 5.13-5.17
def blocked_chamber_run(machine, x0, v, T, p_a0, p_b0, n=250, every=10):
    """All valves closed, piston driven at constant v (mechanics=False); yields (x, p_a, p_b) every few steps.

    2 ms co-simulation steps: the actuator's pressure atol is a fixed 2 kPa
    (FourValveActuator._atol, not scaled by rtol), so with 20 ms steps its
    internal steps grow until the error is kPa-sized (5 kPa of 4 MPa in the
    air case); at 2 ms it is below 30 Pa.
    """
    # a blocked chamber is compressed beyond the cylinder's rating here: lift the rating, so that
    # the port reliefs (which open 1 MPa below it) stay shut and the closed form holds
    machine = dataclasses.replace(machine, control=dataclasses.replace(machine.control, p_chamber_max=1e9))
    a = FourValveActuator(machine, mechanics=False, x0=x0, rtol=1e-7)
    a.reset(x0=x0, p_a=p_a0, p_b=p_b0)
    dt = T / n
    for k in range(n):
        o = a.step(dt, {"x": x0 + v * k * dt, "v": v, "p_s_cmd": P_MIN})
        assert o["K_sa"] == o["K_sb"] == o["K_at"] == o["K_bt"] == 0.0
        assert o["Q_sa"] == o["Q_sb"] == o["Q_at"] == o["Q_bt"] == 0.0
        if (k + 1) % every == 0:
            yield o["x"], o["p_a"], o["p_b"]


def V_a(x):
    return V0_A + A_A * x  # eq. 5.13


def V_b(x):
    return V0_B + A_B * (STROKE - x)  # eq. 5.14 (V0_b at full extension, models.machines.Cylinder)


@pytest.mark.parametrize("v", [-0.02, 0.02])
def test_blocked_chamber_constant_bulk_modulus_log_law(v):
    """dp/dt = -B/V dV/dt with constant B (eq. 5.16-5.17, no flow)  =>  p = p0 + B ln(V0/V1).

    Retraction (v < 0) compresses a and expands b; extension the reverse;
    Delta x = 1 cm gives |Delta p| ~ 16 MPa in a and 15 MPa in b.
    """
    x0, p_a0, p_b0 = 0.4, 20e6, 18e6
    n = 0
    for x, pa, pb in blocked_chamber_run(M, x0, v, 0.5, p_a0, p_b0):
        pa_ref = p_a0 + B_OIL * math.log(V_a(x0) / V_a(x))
        pb_ref = p_b0 + B_OIL * math.log(V_b(x0) / V_b(x))
        assert pa == pytest.approx(pa_ref, rel=1e-5, abs=100.0)
        assert pb == pytest.approx(pb_ref, rel=1e-5, abs=100.0)
        n += 1
    assert n == 25 and x == pytest.approx(x0 + 0.5 * v, rel=1e-12)
    assert abs(pa - p_a0) > 9e6 and abs(pb - p_b0) > 9e6  # the test moved the pressures a lot


def test_blocked_chamber_entrained_air_incompressible_oil_closed_form():
    """Entrained air with (nearly) incompressible oil: the polytropic gas law in closed form.

    Oil volume V_o fixed, air V_g = V_o a0/(1-a0) (P_atm/P)^(1/n) (P absolute);
    V = V_o (1 + r(P)), r = a0/(1-a0) (P_atm/P)^(1/n).  From V(x0) at P0:
    V_o = V(x0)/(1 + r0); at x: r(P) = V(x)/V_o - 1, so
    P = P_atm (a0/(1-a0) / r)^n.  (B_oil = 1e17 Pa: the oil term of the
    series compliance is < 1e-6 of the air term here.)
    """
    a0 = 0.01
    fl = replace(M.fluid, air_fraction=a0, bulk_modulus=1e17)
    mach = replace(M, fluid=fl)
    c = a0 / (1.0 - a0)

    def r_of(P):
        return c * (P_ATM / P) ** (1.0 / N_POLY)

    x0, v, T, p_a0, p_b0 = 0.4, -1e-3, 0.5, 1e6, 1e6
    Vo_a = V_a(x0) / (1.0 + r_of(p_a0 + P_ATM))
    Vo_b = V_b(x0) / (1.0 + r_of(p_b0 + P_ATM))
    for x, pa, pb in blocked_chamber_run(mach, x0, v, T, p_a0, p_b0):
        pa_ref = P_ATM * (c / (V_a(x) / Vo_a - 1.0)) ** N_POLY - P_ATM
        pb_ref = P_ATM * (c / (V_b(x) / Vo_b - 1.0)) ** N_POLY - P_ATM
        assert pa == pytest.approx(pa_ref, rel=2e-5)
        assert pb == pytest.approx(pb_ref, rel=2e-5)
    assert pa > 4e6 and pb < 0.5e6  # 0.5 mm of stroke: the air makes a 1 -> 4.2 MPa rise


def test_blocked_chamber_entrained_air_with_oil_compressibility_vs_quadrature():
    """Air + oil: ln(V0/V1) = int_{p0}^{p1} dp / B(p) solved with scipy (quad + brentq).

    B(p) written here from the volumes at P = p + P_atm (oil 1 - a0, air
    a0 (P_atm/P)^(1/n), in series): B = (V_oil + V_air) / (V_oil/B_oil + V_air/(n P)).
    """
    from scipy.integrate import quad
    from scipy.optimize import brentq

    a0 = 0.005
    mach = replace(M, fluid=replace(M.fluid, air_fraction=a0))

    def B_ref(p):
        P = p + P_ATM
        Vair = a0 * (P_ATM / P) ** (1.0 / N_POLY)
        Voil = 1.0 - a0
        return (Voil + Vair) / (Voil / B_OIL + Vair / (N_POLY * P))

    def p_after(p0, lnV):
        def g(p1):
            return quad(lambda p: 1.0 / B_ref(p), p0, p1, epsabs=0.0, epsrel=1e-12)[0] - lnV
        return brentq(g, -0.09e6, 60e6, xtol=1e-3, rtol=1e-14)

    x0, v, T, p_a0, p_b0 = 0.4, -0.01, 0.5, 0.5e6, 8e6
    for x, pa, pb in blocked_chamber_run(mach, x0, v, T, p_a0, p_b0, n=100):
        assert pa == pytest.approx(p_after(p_a0, math.log(V_a(x0) / V_a(x))), rel=2e-5, abs=100.0)
        assert pb == pytest.approx(p_after(p_b0, math.log(V_b(x0) / V_b(x))), rel=2e-5, abs=100.0)
    assert pa > 3e6 and pb < 6e6


# ==================================================================== 3. eq. 5.20
from hypothesis import given, strategies as st  # noqa: E402

from models.hydraulics.chamber import friction_force  # noqa: E402

E_SMOOTH = 10.0  # [N] band of the |.| rounding (models.hydraulics.chamber._ABS_EPS, documented there)


@pytest.mark.parametrize("pa, pb, v, F_hand", [
    # F = |a1 (pa - pb)| + |a2 pb| + C v (signs of the seal terms follow v), a1 = 60 mm^2, a2 = 30 mm^2
    (10e6, 4e6, 0.12, 360.0 + 120.0 + 360.0),  # 840 N: the reviewer's case (old smoothing: 820.9 N)
    (10e6, 4e6, -0.12, -(360.0 + 120.0 + 360.0)),
    (2e6, 12e6, 0.05, 600.0 + 360.0 + 150.0),  # p_a < p_b: |a1 (p_a - p_b)| = 600 N
    (2e6, 12e6, -0.30, -(600.0 + 360.0 + 900.0)),
    (25e6, 0.5e6, 0.2, 1470.0 + 15.0 + 600.0),  # a2 p_b = 15 N, just above the 10 N band
    (0.0, -0.05e6, 0.1, 3.0 + 1.5 + 300.0),  # both seal terms (3 N, 1.5 N) inside the 10 N band
])
def test_friction_equals_eq_5_20_magnitudes_away_from_zero(pa, pb, v, F_hand):
    """At |v| >= 10 v_smooth (tanh = 1 - 4e-9 at worst) each seal term whose size is >= 10 N is exact."""
    F = friction_force(M.friction, pa, pb, v)
    a1dp, a2pb = abs(A1 * (pa - pb)), abs(A2 * pb)
    if a1dp >= E_SMOOTH and a2pb >= E_SMOOTH:
        assert F == pytest.approx(F_hand, rel=1e-8)
    else:  # a term inside the band: only rounded down, by at most 4 e / 27 per term
        assert 0.0 <= abs(F_hand) - abs(F) <= 2 * 4 * E_SMOOTH / 27 + 1e-9


@given(st.floats(-3e7, 3e7), st.floats(-0.1e6, 3e7), st.floats(0.2, 2.0), st.sampled_from([-1.0, 1.0]))
def test_friction_bias_bounded_and_zero_outside_band(pa, pb, speed, sgn):
    """F - eq. 5.20 (magnitudes): 0 when both seal terms are >= 10 N, else within [-8e/27, 0]."""
    v = sgn * speed  # |v| >= 40 v_smooth: 1 - tanh < 1e-34
    F = friction_force(M.friction, pa, pb, v)
    s1, s2 = abs(A1 * (pa - pb)), abs(A2 * pb)
    F_520 = sgn * (s1 + s2) + C_VISC * v
    bias = sgn * (F - F_520)  # <= 0: the rounding only lowers a seal term
    tol = 1e-12 * (s1 + s2 + abs(C_VISC * v))
    bound = sum(4 * E_SMOOTH / 27 for s in (s1, s2) if s < E_SMOOTH)
    assert -bound - tol <= bias <= tol


def test_friction_seal_term_c1_at_band_edge():
    """The rounding is C1: dF/dp_a continuous through |a1 (p_a - p_b)| = e (slope a1 on both sides)."""
    v, pb = 0.1, 5e6
    pa_edge = pb + E_SMOOTH / A1
    h = 1.0  # [Pa]
    for pa in (pa_edge - 50 * h, pa_edge, pa_edge + 50 * h):
        d = (friction_force(M.friction, pa + h, pb, v) - friction_force(M.friction, pa - h, pb, v)) / (2 * h)
        assert d == pytest.approx(A1 * math.tanh(v / V_SMOOTH), rel=2e-2)
    # inside the band the slope falls to 0 at p_a = p_b (smooth through zero)
    d0 = (friction_force(M.friction, pb + h, pb, v) - friction_force(M.friction, pb - h, pb, v)) / (2 * h)
    assert abs(d0) < 1e-3 * A1


# ====================================================================== 4. pump lag
from models.hydraulics.pump import PUMP_CLIP_W, PUMP_CLIP_W_ZERO, pump_flow  # noqa: E402


@pytest.mark.parametrize("name", ["backhoe_crowd", "telehandler_extender"])
def test_pump_lag_with_closed_valves_is_the_exponential(name):
    """Valves closed, request step p_min -> 15 MPa: p_s = p_set - (p_set - p_min) e^{-t/tau}.

    With Q_out = 0 the compensator demand is (p_set - p_s) C_s/tau and dp_s/dt
    = (p_set - p_s)/tau exactly while the demand is within the exact range of
    the clip (pump module docstring): an exponential of time constant tau
    (0.05 s, both machines' toml files).  Checked to 0.5 % of the step over
    10 tau (before the fix the zero-flow rounding over 2 % of q_max gave a 1/t
    tail: 14.60 instead of 14.78 MPa at 0.2 s on the backhoe, 1.5 % of the step).
    """
    m = load_machine(name)
    p0, p_set, tau = m.pump.p_min, 15e6, 0.05
    assert m.pump.tau == tau
    a = FourValveActuator(m, mechanics=False, x0=0.4)
    assert a.outputs()["p_s"] == p0
    dt, worst = 2e-3, 0.0
    for k in range(1, 251):
        o = a.step(dt, {"p_s_cmd": p_set, "v": 0.0})
        ref = p_set - (p_set - p0) * math.exp(-k * dt / tau)
        worst = max(worst, abs(o["p_s"] - ref) / (p_set - p0))
        assert o["Q_s"] == 0.0 and o["Q_relief"] == 0.0
        if k == 100:  # t = 0.2 s = 4 tau: the model's p_s, 57 Pa (backhoe) / 62 Pa (extender) off the
            # exponential (measured 2026-12-15; the 1/t tail before the fix was 0.18 MPa)
            assert o["t"] == pytest.approx(0.2)
            assert o["p_s"] == pytest.approx(ref, abs=200.0)
            if name == "backhoe_crowd":  # the number of the docstring: 14.78 MPa (3 -> 15 MPa request)
                assert o["p_s"] == pytest.approx(14.78e6, abs=0.005e6)
    assert worst <= 0.005


def test_pump_cannot_lower_pressure_with_closed_valves():
    """Request below p_s, valves closed: Q_dem < 0, Q_pump = 0, nothing leaves the node: p_s holds."""
    a = FourValveActuator(M, mechanics=False, x0=0.4)
    a.reset(x0=0.4, p_s=12e6)
    for _ in range(50):
        o = a.step(2e-3, {"p_s_cmd": 5e6, "v": 0.0})
    assert o["Q_pump"] == 0.0 and o["p_s"] == pytest.approx(12e6, abs=1.0)


@given(st.floats(0.0, 1.0), st.floats(-5e6, 20e6), st.floats(3e6, 25e6))
def test_pump_flow_equals_demand_inside_exact_range(frac_out, dp, p_set):
    """pump_flow = Q_dem = Q_out + (p_set - p_s) C_s/tau whenever 2 w0 q_max <= Q_dem <= (1 - 2 w) q_max."""
    C_s = V_SUPPLY / B_OIL
    Q_out = frac_out * Q_MAX
    p_s = p_set - dp
    q_dem = Q_out + dp * C_s / TAU
    q = pump_flow(M.pump, p_set, p_s, Q_out, C_s)
    if 2 * PUMP_CLIP_W_ZERO * Q_MAX <= q_dem <= (1 - 2 * PUMP_CLIP_W) * Q_MAX:
        assert q == pytest.approx(q_dem, rel=1e-12)
    elif q_dem <= 0.0:
        assert q == 0.0
    elif q_dem >= Q_MAX:
        assert q == Q_MAX
    else:  # rounded corners: between 0 and the demand, or between the demand and q_max
        assert 0.0 <= q <= q_dem if q_dem < 0.5 * Q_MAX else q_dem <= q <= Q_MAX


# ============================================== 5. check, makeup check and relief flow laws
from models.hydraulics.pump import relief_flow  # noqa: E402
from models.hydraulics.return_line import check_flow, default_makeup, makeup_flow  # noqa: E402


def ramp_by_hand(z):
    """The documented C1 opening ramp (pump.ramp01, w = 0.1), written out piecewise.

    ramp(z) = smooth_clip01(-0.1 + 1.2 z, 0.1): 0 for z <= 0; 3.6 z^2 on [0, 1/6];
    1.2 z - 0.1 on [1/6, 5/6] (0.5 at z = 1/2); 1 - 3.6 (1 - z)^2 on [5/6, 1]; 1 above.
    """
    if z <= 0.0:
        return 0.0
    if z <= 1.0 / 6.0:
        return 3.6 * z * z
    if z <= 5.0 / 6.0:
        return 1.2 * z - 0.1
    if z < 1.0:
        return 1.0 - 3.6 * (1.0 - z) ** 2
    return 1.0


def test_ramp_by_hand_is_c1():
    for z0 in (0.0, 1 / 6, 5 / 6, 1.0):
        lo, hi = ramp_by_hand(z0 - 1e-9), ramp_by_hand(z0 + 1e-9)
        assert lo == pytest.approx(hi, abs=1e-8)
    assert ramp_by_hand(0.5) == 0.5 and ramp_by_hand(1.0) == 1.0


# (p_r [MPa], expected fraction of full opening): crack 0.7 MPa, full open 0.3 MPa above (toml)
@pytest.mark.parametrize("p_r, frac", [
    (0.3, 0.0), (0.7, 0.0),  # below / at cracking
    (0.725, 3.6 * (0.025 / 0.3) ** 2),  # in the rounded corner: z = 1/12
    (0.85, 0.5),  # half open: z = 1/2
    (0.9, 1.2 * (0.2 / 0.3) - 0.1),  # z = 2/3 (linear part, slope 1.2)
    (1.0, 1.0), (2.5, 1.0),  # fully open and beyond
])
def test_back_pressure_check_flow_law(p_r, frac):
    """Q = K_check ramp((p_r - p_tank - p_crack)/p_full_open) sqrt(p_r - p_tank), K_check = 20000 (L/h)/sqrt(MPa)."""
    p = p_r * 1e6
    q_hand = K_CHECK * frac * math.sqrt(p)
    assert frac == pytest.approx(ramp_by_hand((p - P_CRACK) / P_FULL_OPEN), abs=1e-12)
    assert check_flow(M.return_line, p) == pytest.approx(q_hand, rel=1e-12, abs=1e-18)
    # fully open at 1 MPa: 20000 L/h at sqrt(1 MPa) = 1 -> 5.556e-3 m^3/s
    if p_r == 1.0:
        assert check_flow(M.return_line, p) == pytest.approx(20000e-3 / 3600.0, rel=1e-12)
    # a raised setting (back_pressure_setting = 2 MPa) shifts the same law by 1.3 MPa
    assert check_flow(M.return_line, p + 1.3e6, 2.0e6) == pytest.approx(
        K_CHECK * frac * math.sqrt(p + 1.3e6), rel=1e-12, abs=1e-18)


@pytest.mark.parametrize("p_r, frac", [
    (0.0, 0.0), (-0.01e6, 0.0), (-0.02e6, 0.0),  # tank - p_r below / at the 0.02 MPa cracking
    (-0.025e6, 3.6 * 0.1**2),  # z = 0.1
    (-0.045e6, 0.5),  # half open: z = 1/2 of the 0.05 MPa opening band
    (-0.07e6, 1.0), (-0.09e6, 1.0),  # fully open
])
def test_makeup_check_flow_law(p_r, frac):
    """Q = K ramp((p_tank - p_r - 0.02 MPa)/0.05 MPa) sqrt(p_tank - p_r), K = K_check (assumed defaults)."""
    mk = default_makeup(M.return_line)
    assert (mk.K, mk.p_crack, mk.p_full_open) == pytest.approx((K_CHECK, 0.02e6, 0.05e6), rel=1e-12)
    dp = 0.0 - p_r
    q_hand = K_CHECK * frac * math.sqrt(dp)
    assert makeup_flow(mk, 0.0, p_r) == pytest.approx(q_hand, rel=1e-12, abs=1e-18)
    assert makeup_flow(mk, 0.0, -p_r) == 0.0  # one-way: return above tank never flows back through it


@pytest.mark.parametrize("p_s, frac", [
    (20.0, 0.0), (25.0, 0.0),  # below / at p_max
    (25.1, 3.6 * 0.1**2),  # z = 0.1
    (25.5, 0.5),  # half open (fully open 1 MPa above p_max, assumed)
    (26.0, 1.0), (28.0, 1.0),
])
def test_relief_flow_law(p_s, frac):
    """Q = K_check ramp((p_s - p_max)/1 MPa) sqrt(p_s - p_tank), p_max = 25 MPa (seed 9.2)."""
    p = p_s * 1e6
    q_hand = K_CHECK * frac * math.sqrt(p)
    q = relief_flow(M.pump, M.return_line.K_check, p, 0.0, M.valves.sa.p_laminar)
    assert q == pytest.approx(q_hand, rel=1e-12, abs=1e-18)
    if p_s == 26.0:  # 20000 L/h x sqrt(26) = 0.02833 m^3/s, 12x the pump's q_max: it holds p_s below 26 MPa
        assert q == pytest.approx(20000e-3 / 3600.0 * math.sqrt(26.0), rel=1e-12) and q > 12 * Q_MAX


def test_return_node_steady_pressure_through_the_actuator():
    """K_at open on a large, nearly constant head pressure: the return node settles where eq. 5.12
    through K_at equals the back-pressure check law (solved here with brentq on the hand laws).

    K_at = 0.14 K_max (0.6 A, forward table), p_a ~ 5 MPa, so Q ~ 0.7 L/s and
    p_r ~ 0.76 MPa, in the linear part of the check's opening ramp.
    """
    from scipy.optimize import brentq

    big = replace(M, cylinder=replace(M.cylinder, V0_a=10.0))
    a = FourValveActuator(big, mechanics=False, x0=0.4, rtol=1e-7)
    a.reset(x0=0.4, p_a=5e6, p_r=0.0)
    for _ in range(300):
        o = a.step(2e-3, {"i_at": 0.6, "v": 0.0})
    K_at = 0.14 * K_MAX
    assert o["K_at"] == pytest.approx(K_at, rel=1e-6)
    pa = o["p_a"]
    p_r = brentq(lambda p: K_at * math.sqrt(pa - p) - K_CHECK * ramp_by_hand((p - P_CRACK) / P_FULL_OPEN)
                 * math.sqrt(p), P_CRACK, pa, xtol=1e-6, rtol=1e-15)
    assert 0.72e6 < p_r < 0.8e6
    assert o["p_r"] == pytest.approx(p_r, abs=5.0)
    assert o["Q_at"] == pytest.approx(K_at * math.sqrt(pa - p_r), rel=1e-4)
    assert o["Q_check"] == pytest.approx(o["Q_at"], rel=1e-4) and o["Q_makeup"] == 0.0
