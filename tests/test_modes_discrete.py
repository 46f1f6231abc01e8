"""Discrete modes: switching functions, K_eq/P_eq, velocity, valve control, set points
(thesis chapter II and section 5.2), checked against the raw-equation reference."""
import math

import pytest
from hypothesis import assume, given, settings, strategies as st
from scipy.optimize import minimize_scalar

from models.machines import ParameterError, load_machine
from models.modes import (
    DISCRETE_MODES, Mode, alpha_etpl, alpha_opt, chamber_pressures, k_eq, k_eq_gradient_norm,
    open_valves, p_eq, p_eq_measured, p_eq_min, return_setpoint, supply_setpoint, switching, valve_openings,
    velocity,
)
from test_modes_reference import K_UNIT, MPA, raw_solve, valves_of as _ks

A_B_ = st.floats(2e-4, 8e-3)
R_ = st.floats(1.2, 2.5)
K_ = st.floats(200.0, 10000.0).map(lambda k: k * K_UNIT)


def _nodes(mode, p_s, p_r):
    S_a, S_b, D = switching(mode)
    return (p_s if S_a > 0 else p_r), (p_s if S_b > 0 else p_r), D


# ------------------------------------------------------------------ enum / switching
def test_mode_values_match_controller_interface():
    assert [(m.name, int(m)) for m in Mode] == [
        ("OFF", 0), ("PE", 1), ("PR", 2), ("HSRE", 3), ("LSRE", 4), ("LSRR", 5),
        ("PHSRE", 6), ("PLSRR", 7), ("PLSRE", 8), ("SPOOL", 9)]


def test_switching_functions_reproduce_flows_and_valves():
    """eq. 5.1-5.4: Q_s = (S_a+1)/2 q_a - (S_b+1)/2 q_b, Q_r = (1-S_b)/2 q_b - (1-S_a)/2 q_a
    with q_a = A_a v, q_b = A_b v; K_a = K_sa if S_a = 1 else K_at, K_b = K_sb if S_b = 1
    else K_bt.  Compare with the supply flow of the raw reference solution."""
    A_a, A_b, p_s, p_r = 7854e-6, 4737e-6, 20 * MPA, 0.7 * MPA
    K = 3000 * K_UNIT
    loads = {Mode.PE: 20e3, Mode.PR: -20e3, Mode.HSRE: 10e3, Mode.LSRE: -20e3, Mode.LSRR: 30e3}
    for m in DISCRETE_MODES:
        S_a, S_b, D = switching(m)
        assert (m.S_a, m.S_b, m.D) == (S_a, S_b, D)
        head = "sa" if S_a > 0 else "at"
        rod = "sb" if S_b > 0 else "bt"
        assert open_valves(m) == (head, rod)
        v, pa, pb, Q_s = raw_solve(**_ks(m, K, K), F=loads[m], A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
        assert v * D > 0
        q_a, q_b = A_a * v, A_b * v
        assert (S_a + 1) / 2 * q_a - (S_b + 1) / 2 * q_b == pytest.approx(Q_s, rel=1e-9)
        # eq. 5.6-5.8: P_eq = R dP1 + dP2 with the unified drops
        R = A_a / A_b
        dP1 = D * ((S_a + 1) / 2 * (p_s - pa) + (1 - S_a) / 2 * (p_r - pa))
        dP2 = D * ((S_b + 1) / 2 * (pb - p_s) + (1 - S_b) / 2 * (pb - p_r))
        assert dP1 > 0 and dP2 > 0
        assert R * dP1 + dP2 == pytest.approx(
            p_eq(m, F=loads[m], A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r), rel=1e-9)
    assert Mode.PHSRE.valves == ("sa", "sb", "bt") and Mode.PLSRE.D == 1 and Mode.PLSRR.D == -1
    with pytest.raises(ParameterError, match="discrete"):
        switching(Mode.PHSRE)


# ------------------------------------------------------------------ closed forms vs raw
@given(m=st.sampled_from(DISCRETE_MODES), R=R_, A_b=A_B_, K_a=K_, K_b=K_,
       p_s=st.floats(1.0, 30.0), p_r=st.floats(0.0, 2.0), P_eq=st.floats(0.05, 30.0),
       fric=st.floats(0.0, 0.3))
def test_velocity_and_pressures_match_raw_solution(m, R, A_b, K_a, K_b, p_s, p_r, P_eq, fric):
    """A_b |v| = K_eq sqrt(P_eq) (eq. 2.11-2.26) and the chamber pressures on the alpha line
    agree with the scipy solution of the raw orifice/continuity/force equations."""
    A_a = R * A_b
    p_s, p_r, P_eq = p_s * MPA, p_r * MPA, P_eq * MPA
    p_na, p_nb, D = _nodes(m, p_s, p_r)
    if m not in (Mode.LSRE, Mode.LSRR):
        assume(p_s >= p_r)
    friction = fric * P_eq * A_b  # Coulomb friction smaller than the drive
    # load such that the mode's P_eq (with friction) is the drawn value
    F = A_b * (R * p_na - p_nb - D * P_eq) - D * friction
    assert p_eq(m, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r, friction=friction) == pytest.approx(P_eq, rel=1e-9)
    v = velocity(m, K_a, K_b, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r, friction=friction)
    v_ref, pa_ref, pb_ref, _ = raw_solve(**_ks(m, K_a, K_b), F=F + D * friction, A_a=A_a, A_b=A_b,
                                         p_s=p_s, p_r=p_r)
    assert v == pytest.approx(v_ref, rel=1e-6)
    assert v * D > 0
    assert D * A_b * v == pytest.approx(k_eq(m, K_a, K_b, R) * math.sqrt(P_eq), rel=1e-12)
    assert p_eq_measured(m, p_a=pa_ref, p_b=pb_ref, p_s=p_s, p_r=p_r, R=R) == pytest.approx(
        P_eq, rel=1e-6, abs=1e-6 * max(p_s, abs(pa_ref) * R))
    pa, pb = chamber_pressures(m, K_a / K_b, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r, friction=friction)
    scale = max(p_s, p_r, abs(pa_ref), 1.0)
    assert abs(pa - pa_ref) < 1e-6 * scale and abs(pb - pb_ref) < 1e-6 * max(scale, abs(pb_ref))


@given(m=st.sampled_from(DISCRETE_MODES), R=R_, A_b=A_B_, K_a=K_, K_b=K_, P_eq=st.floats(0.05, 30.0))
def test_velocity_reverses_when_mode_cannot_drive(m, R, A_b, K_a, K_b, P_eq):
    """P_eq < 0: the signed orifice law gives reverse flow through the same valves."""
    A_a, p_s, p_r = R * A_b, 20 * MPA, 0.7 * MPA
    p_na, p_nb, D = _nodes(m, p_s, p_r)
    F = A_b * (R * p_na - p_nb + D * P_eq * MPA)
    v = velocity(m, K_a, K_b, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
    v_ref = raw_solve(**_ks(m, K_a, K_b), F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)[0]
    assert v * D < 0 and v == pytest.approx(v_ref, rel=1e-6)


def test_k_eq_limits_and_symmetry():
    R = 1.658
    K = 5000 * K_UNIT
    assert k_eq(Mode.PE, K, 0.0, R) == 0.0
    # a very large inlet opening leaves the outlet valve alone: K_eq -> K_b
    assert k_eq(Mode.PE, 1e6 * K, K, R) == pytest.approx(K, rel=1e-6)
    # a very large outlet opening leaves the inlet valve seen through R^(3/2)
    assert k_eq(Mode.PE, K, 1e6 * K, R) == pytest.approx(K / R ** 1.5, rel=1e-6)
    for m in DISCRETE_MODES:
        assert k_eq(m, K, K, R) == k_eq(Mode.PE, K, K, R)


@pytest.mark.parametrize("R", [1.2, 1.5, 1.658, 2.0, 3.0])
def test_alpha_opt_minimises_gradient_along_contour(R):
    """Numerical |grad K_eq| (central differences of k_eq) along the contour K_eq = c is
    smallest at K_a / K_b = R^(3/4) (eq. 2.29-2.31), for two contour levels."""
    for c in (1000 * K_UNIT, 3000 * K_UNIT):
        def grad_norm(log_alpha):
            a = math.exp(log_alpha)
            K_b = c * math.sqrt(a * a + R ** 3) / a  # on the contour
            K_a = a * K_b
            h = 1e-6 * K_b
            ga = (k_eq(Mode.PE, K_a + h, K_b, R) - k_eq(Mode.PE, K_a - h, K_b, R)) / (2 * h)
            gb = (k_eq(Mode.PE, K_a, K_b + h, R) - k_eq(Mode.PE, K_a, K_b - h, R)) / (2 * h)
            assert k_eq(Mode.PE, K_a, K_b, R) == pytest.approx(c, rel=1e-12)
            return math.hypot(ga, gb)

        res = minimize_scalar(grad_norm, bounds=(math.log(0.05), math.log(50.0)), method="bounded",
                              options={"xatol": 1e-9})
        assert math.exp(res.x) == pytest.approx(alpha_opt(R), rel=1e-4)
        # the analytic sensitivity of eq. 2.29 agrees with the finite differences
        a = alpha_opt(R)
        K_b = c * math.sqrt(a * a + R ** 3) / a
        assert k_eq_gradient_norm(a * K_b, K_b, R) == pytest.approx(grad_norm(math.log(a)), rel=1e-6)
    assert alpha_etpl(R) == pytest.approx(alpha_opt(R) ** 2, rel=1e-12)


# ------------------------------------------------------------------ valve control
def _inlet_outlet(m, pa, pb):
    return (pa, pb) if switching(m)[2] > 0 else (pb, pa)


@settings(max_examples=40)
@given(m=st.sampled_from(DISCRETE_MODES), R=R_, A_b=A_B_, K_a_max=K_, K_b_max=K_,
       p_s=st.floats(5.0, 30.0), p_r=st.floats(0.0, 1.5), P_eq=st.floats(0.3, 30.0),
       v=st.floats(0.01, 2.0), p_min=st.floats(-0.05, 1.0), p_max=st.floats(5.0, 40.0),
       v_max=st.floats(0.05, 3.0))
def test_valve_openings_meets_command_or_names_the_limit(m, R, A_b, K_a_max, K_b_max, p_s, p_r,
                                                         P_eq, v, p_min, p_max, v_max):
    A_a = R * A_b
    p_s, p_r, P_eq, p_min, p_max = p_s * MPA, p_r * MPA, P_eq * MPA, p_min * MPA, p_max * MPA
    p_na, p_nb, D = _nodes(m, p_s, p_r)
    F = A_b * (R * p_na - p_nb - D * P_eq)
    res = valve_openings(m, D * v, F=F, p_s=p_s, p_r=p_r, A_a=A_a, A_b=A_b, K_a_max=K_a_max,
                         K_b_max=K_b_max, p_min=p_min, p_max=p_max, v_max=v_max)
    # physical opening is never violated (highest priority)
    assert 0.0 < res.K_a <= K_a_max * (1 + 1e-12) and 0.0 < res.K_b <= K_b_max * (1 + 1e-12)
    # the achieved velocity and pressures are those of the raw equations
    v_ref, pa_ref, pb_ref, _ = raw_solve(**_ks(m, res.K_a, res.K_b), F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
    assert res.v == pytest.approx(v_ref, rel=1e-6)
    assert res.p_a == pytest.approx(pa_ref, rel=1e-6, abs=1e-6 * p_s)
    assert res.p_b == pytest.approx(pb_ref, rel=1e-6, abs=1e-6 * p_s)
    assert abs(res.v) <= min(v, v_max) * (1 + 1e-9)
    tol = 1e-6 * p_s
    if "cavitation" not in res.limits:
        assert min(pa_ref, pb_ref) >= p_min - tol
    if "max_pressure" not in res.limits:
        assert max(pa_ref, pb_ref) <= p_max + tol
    if res.limit == "none":
        assert res.v == pytest.approx(D * v, rel=1e-9)
        assert res.alpha == pytest.approx(alpha_opt(R), rel=1e-9)
    if "opening" not in res.limits and "speed" not in res.limits:
        assert res.v == pytest.approx(D * v, rel=1e-9)
    if "speed" in res.limits and "opening" not in res.limits:
        assert abs(res.v) == pytest.approx(v_max, rel=1e-9)
    if "opening" in res.limits and not ({"cavitation", "max_pressure"} & set(res.limits)):
        # speed reduced by the openings: no ratio that keeps the pressures in bounds does
        # better than the chosen one (brute force over alpha with the raw equations)
        best = 0.0
        for i in range(121):
            a = alpha_opt(R) * 10 ** (-3 + 6 * i / 120)
            K_b = min(K_b_max, K_a_max / a)
            _, pa, pb, _ = raw_solve(**_ks(m, a * K_b, K_b), F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
            if min(pa, pb) >= p_min - tol and max(pa, pb) <= p_max + tol:
                best = max(best, abs(velocity(m, a * K_b, K_b, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)))
        assert abs(res.v) >= min(best, v, v_max) * (1 - 1e-9)


def test_valve_openings_cavitation_threshold_lsre():
    """LSRE with a light overrunning load on the extender: at alpha_opt the head pressure
    would fall below p_cav (0.2 MPa); the controller opens K_at more (larger alpha) and the
    head pressure sits exactly on the threshold (eq. 2.34, fig. 2.14)."""
    mach = load_machine("telehandler_extender")
    p_r = 0.7 * MPA
    F = -1500.0
    pa0, _ = chamber_pressures(Mode.LSRE, alpha_opt(mach.R), F=F, A_a=mach.cylinder.A_a,
                               A_b=mach.cylinder.A_b, p_s=20 * MPA, p_r=p_r)
    assert pa0 < mach.control.p_cav
    res = valve_openings(Mode.LSRE, 0.05, F=F, p_s=20 * MPA, p_r=p_r, machine=mach)
    assert res.limit == "cavitation" and res.alpha > alpha_opt(mach.R)
    assert res.p_a == pytest.approx(mach.control.p_cav, rel=1e-9)
    assert res.v == pytest.approx(0.05, rel=1e-12)


def test_valve_openings_no_drive_and_zero_command():
    mach = load_machine("telehandler_extender")
    res = valve_openings(Mode.HSRE, 0.2, F=80e3, p_s=20 * MPA, p_r=0.7 * MPA, machine=mach)
    assert res.limit == "no_drive" and res.v == 0.0 and res.K_a == 0.0
    res = valve_openings(Mode.PE, 0.0, F=1e3, p_s=20 * MPA, p_r=0.7 * MPA, machine=mach)
    assert res.K_a == res.K_b == 0.0 and res.limit == "none"


# ------------------------------------------------------------------ set points
@given(m=st.sampled_from([Mode.PE, Mode.PR, Mode.HSRE]), R=R_, A_b=A_B_, K_a=K_, K_b=K_,
       v=st.floats(0.01, 1.0), Fx=st.floats(-0.3, 0.8), P_min=st.floats(0.1, 1.5))
def test_supply_setpoint_gives_commanded_speed_and_pmin(m, R, A_b, K_a, K_b, v, Fx, P_min):
    """At the set point of eq. 2.36-2.43 the raw equations with the K_eq openings move at
    >= the commanded speed, and both valves see >= P_min; exactly one of the two is tight."""
    A_a, p_r, P_min = R * A_b, 0.5 * MPA, P_min * MPA
    D = switching(m)[2]
    F = D * Fx * 10 * MPA * A_b
    keq = k_eq(m, K_a, K_b, R)
    p_s = supply_setpoint(m, D * v, F=F, A_a=A_a, A_b=A_b, p_r=p_r, K_eq=keq, P_min=P_min)
    assume(p_r <= p_s <= 100 * MPA)
    vr, pa, pb, _ = raw_solve(**_ks(m, K_a, K_b), F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
    p_na, p_nb, _ = _nodes(m, p_s, p_r)
    dP1, dP2 = D * (p_na - pa), D * (pb - p_nb)
    R_dP = R * dP1 + dP2
    assert D * vr >= v * (1 - 1e-6)
    assert R_dP >= p_eq_min(R, P_min) * (1 - 1e-6)
    tight_speed = abs(D * vr - v) <= 1e-6 * v
    tight_pmin = abs(R_dP - (R + 1) * P_min) <= 1e-6 * R_dP
    assert tight_speed or tight_pmin


def test_return_setpoint_lsre_and_lsrr():
    A_a, A_b = 7854e-6, 4737e-6
    R = A_a / A_b
    K = 4000 * K_UNIT
    keq = k_eq(Mode.LSRE, K, K, R)
    F = -15e3
    p_r = return_setpoint(Mode.LSRE, 0.3, F=F, A_a=A_a, A_b=A_b, K_eq=keq, P_min=0.3 * MPA)
    v = velocity(Mode.LSRE, K, K, F=F, A_a=A_a, A_b=A_b, p_s=0.0, p_r=p_r)
    v_ref = raw_solve(K_at=K, K_bt=K, F=F, A_a=A_a, A_b=A_b, p_s=0.0, p_r=p_r)[0]
    assert v == pytest.approx(v_ref, rel=1e-6) and v >= 0.3 * (1 - 1e-9)
    assert return_setpoint(Mode.LSRR, -0.3, F=20e3, A_a=A_a, A_b=A_b, K_eq=keq, P_min=0.3 * MPA,
                           p_r_min=0.7 * MPA) == 0.7 * MPA
    assert supply_setpoint(Mode.LSRE, 0.3, F=F, A_a=A_a, A_b=A_b, p_r=p_r, K_eq=keq, P_min=1.0) == 0.0


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize("call, name", [
    (lambda: alpha_opt(0.8), "R"),
    (lambda: alpha_opt(-2.0), "R"),
    (lambda: k_eq(Mode.PE, -1.0, 1.0, 1.5), "K_a"),
    (lambda: k_eq(Mode.PHSRE, 1.0, 1.0, 1.5), "discrete"),
    (lambda: k_eq(42, 1.0, 1.0, 1.5), "mode"),
    (lambda: p_eq(Mode.PE, F=0.0, A_a=-1e-3, A_b=5e-4, p_s=1e7, p_r=0.0), "A_a"),
    (lambda: p_eq(Mode.PE, F=0.0, A_a=1e-3, A_b=2e-3, p_s=1e7, p_r=0.0), "A_b"),
    (lambda: p_eq(Mode.PE, F=0.0, A_a=2e-3, A_b=1e-3, p_s=1e5, p_r=1e6), "p_s"),
    (lambda: p_eq(Mode.HSRE, F=math.inf, A_a=2e-3, A_b=1e-3, p_s=1e7, p_r=1e6), "F"),
    (lambda: velocity(Mode.PR, 1e-7, 1e-7, F=0.0, A_a=2e-3, A_b=1e-3, p_s=1e6, p_r=2e6), "p_s"),
    (lambda: chamber_pressures(Mode.PE, 0.0, F=0.0, A_a=2e-3, A_b=1e-3, p_s=1e7, p_r=0.0), "alpha"),
    (lambda: valve_openings(Mode.PE, -0.1, F=0.0, p_s=1e7, p_r=0.0, A_a=2e-3, A_b=1e-3,
                            K_a_max=1e-6, K_b_max=1e-6), "v_cmd"),
    (lambda: valve_openings(Mode.PE, 0.1, F=0.0, p_s=1e7, p_r=0.0, A_a=2e-3, A_b=1e-3,
                            K_a_max=1e-6, K_b_max=-1e-6), "K_b_max"),
    (lambda: valve_openings(Mode.PE, 0.1, F=0.0, p_s=1e7, p_r=0.0, A_a=2e-3, A_b=1e-3,
                            K_a_max=1e-6, K_b_max=1e-6, alpha=0.0), "alpha"),
    (lambda: supply_setpoint(Mode.PE, 0.1, F=0.0, A_a=2e-3, A_b=1e-3, p_r=0.0, K_eq=0.0,
                             P_min=1e5), "K_eq"),
])
def test_nonphysical_input_raises_naming_parameter(call, name):
    with pytest.raises(ParameterError, match=name):
        call()
