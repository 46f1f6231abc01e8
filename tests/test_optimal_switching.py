"""Chapter 6 optimal switching (models/optimal): the costate gradient of a switched system.

(a) closed-form switched systems: the costate gradient equals the analytic dJ/dtau, for a fixed
    end time (lambda(T) = 0, eq. 6.13) and for a terminal surface (the transversality condition);
(b) the extender (chapter 5 dynamic model): costate gradient = central finite difference of J(tau)
    within 1 % over a range of tau, and for two switching times (two actuators on one pump);
(c) the SLSQP optimum against a brute-force sweep of the switch fraction of the same model.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from models.machines import ParameterError, load_machine
from models.optimal.optimize import gradient_check, on_front, optimize_switch, supported_front, sweep_fractions
from models.optimal.stroke import ModeInputs, StrokeProblem
from models.optimal.switched import Mode, Terminal, cost_and_gradient, terminal_costate


# ------------------------------------------------------------------ (a) closed forms
def _scalar(a, q):
    return Mode(f"a={a}", lambda x: (np.array([a * x[0]]), q * x[0]), np.array([1.0]),
                jac=None)


@pytest.mark.parametrize("tau", [0.1, 0.7, 1.3, 1.9])
def test_linear_fixed_horizon_matches_closed_form(tau):
    """x' = a_i x, L_i = q_i x on [0, T]: J(tau) = q1 x0 (e^{a1 tau} - 1)/a1
    + q2 x0 e^{a1 tau} (e^{a2 (T - tau)} - 1)/a2; dJ/dtau differentiated by hand:
    q1 x0 e^{a1 tau} + x0 e^{a1 tau} [(a1 q2/a2)(e^{a2 s} - 1) - q2 e^{a2 s}],  s = T - tau."""
    a1, a2, q1, q2, x0, T = -0.5, -2.0, 3.0, 1.0, 1.5, 2.0
    r = cost_and_gradient([_scalar(a1, q1), _scalar(a2, q2)], [tau], [x0], Terminal(T), rtol=1e-10,
                          atol=1e-12, costate_rtol=1e-10, costate_atol=1e-12)
    e1, s = math.exp(a1 * tau), T - tau
    J = q1 * x0 * (e1 - 1) / a1 + q2 * x0 * e1 * (math.exp(a2 * s) - 1) / a2
    dJ = q1 * x0 * e1 + x0 * e1 * ((a1 * q2 / a2) * (math.exp(a2 * s) - 1) - q2 * math.exp(a2 * s))
    assert r["J"] == pytest.approx(J, rel=1e-8)
    assert r["grad"][0] == pytest.approx(dJ, rel=1e-6)


def test_linear_two_dimensional_terminal_cost():
    """x' = A_i x with a terminal cost phi = c^T x(T) and no running cost: J = c^T e^{A2 (T-tau)}
    e^{A1 tau} x0, dJ/dtau = c^T e^{A2 s} (A1 - A2) e^{A1 tau} x0 (matrix exponentials commute
    with their own matrix); lambda(T) = c."""
    from scipy.linalg import expm

    A1 = np.array([[0.0, 1.0], [-4.0, -0.4]])
    A2 = np.array([[-1.0, 0.5], [0.0, -3.0]])
    c = np.array([2.0, -1.0])
    x0 = np.array([1.0, 0.5])
    T, tau = 1.5, 0.6
    modes = [Mode(n, (lambda A: lambda x: (A @ x, 0.0))(A), np.ones(2), jac=(lambda A: lambda x: (A, np.zeros(2)))(A))
             for n, A in (("1", A1), ("2", A2))]
    term = Terminal(T, phi=lambda x: float(c @ x), phi_x=lambda x: c)
    r = cost_and_gradient(modes, [tau], x0, term, rtol=1e-11, atol=1e-13, costate_rtol=1e-11, costate_atol=1e-13)
    E1, E2 = expm(A1 * tau), expm(A2 * (T - tau))
    assert r["J"] == pytest.approx(float(c @ E2 @ E1 @ x0), rel=1e-8)
    assert r["grad"][0] == pytest.approx(float(c @ E2 @ (A1 - A2) @ E1 @ x0), rel=1e-6)


@pytest.mark.parametrize("w", [0.0, 3.0])
def test_terminal_surface_matches_closed_form(w):
    """x' = v_i (constant), running cost P_i + w until x = 1: t_f = tau + (1 - v1 tau)/v2, J = (P1 + w)
    tau + (P2 + w)(t_f - tau), so dJ/dtau = (P1 + w) - (P2 + w) v1/v2 (transversality condition)."""
    v1, v2, P1, P2 = 0.4, 0.8, 8.0, 21.0
    modes = [Mode(str(v), (lambda v, P: lambda x: (np.array([v]), P + w))(v, P), np.ones(1))
             for v, P in ((v1, P1), (v2, P2))]
    term = Terminal(20.0, s=lambda x: float(x[0] - 1.0), s_x=np.array([1.0]))
    tau = 1.0
    r = cost_and_gradient(modes, [tau], [0.0], term)
    t_f = tau + (1 - v1 * tau) / v2
    assert r["t_f"] == pytest.approx(t_f, rel=1e-9)
    assert r["J"] == pytest.approx((P1 + w) * tau + (P2 + w) * (t_f - tau), rel=1e-9)
    assert r["grad"][0] == pytest.approx((P1 + w) - (P2 + w) * v1 / v2, rel=1e-7)
    # a switch after the surface is reached never happens: no gradient
    late = cost_and_gradient(modes, [3.0], [0.0], term)
    assert late["grad"][0] == 0.0 and late["t_f"] == pytest.approx(2.5)


def test_terminal_costate_rejects_a_tangent_surface():
    with pytest.raises(ParameterError, match="s_x f"):
        terminal_costate(1.0, np.array([0.0, 1.0]), s_x=np.array([1.0, 0.0]))


# ------------------------------------------------------------------ (b) the extender
@pytest.fixture(scope="module")
def extender():
    return StrokeProblem.for_machine("telehandler_extender")


def test_mode_inputs_are_the_controllers_steady_modes(extender):
    """PE opens sa and bt, HSRE sa and sb; HSRE needs the higher supply request (eq. 2.38/2.43)."""
    pe, hs = extender.pe, extender.hsre
    assert pe.currents[1] == 0.0 and pe.currents[2] == 0.0 and pe.currents[0] > 1.0 and pe.currents[3] > 1.0
    assert hs.currents[2] == 0.0 and hs.currents[3] == 0.0 and hs.currents[0] > 1.0 and hs.currents[1] > 0.5
    assert hs.p_s_cmd > 2.0 * pe.p_s_cmd


@pytest.mark.parametrize("w", [0.0, 10000.0])
def test_extender_costate_gradient_matches_finite_difference(extender, w):
    """Over the PE phase (early, middle, late switches) within 1 %; measured 2e-5 .. 1.6e-3."""
    p = extender.with_weight(w)
    T = p.tau_max
    for c in gradient_check(p, [0.1 * T, 0.5 * T, 0.85 * T], h=0.01):
        assert c["rel_error"] < 0.01, c


def test_two_switching_times_costate_gradient_matches_finite_difference():
    """Two extenders on one pump, the second with a heavier load (35 kN), fixed horizon 2 s, a
    distance reward; both components of the gradient within 1 % of central differences."""
    from models.optimal.two_actuators import TwoActuatorProblem

    m = load_machine("telehandler_extender")
    mb = dataclasses.replace(m, load=dataclasses.replace(m.load, F_ext=35.0e3))
    tp = TwoActuatorProblem(StrokeProblem.for_machine(m), StrokeProblem.for_machine(mb), T=2.0,
                            distance_weight=5000.0)
    ta, tb, h = 1.4, 0.8, 0.01
    r = tp.evaluate(ta, tb)
    fa = (tp.evaluate(ta + h, tb, False)["J"] - tp.evaluate(ta - h, tb, False)["J"]) / (2 * h)
    fb = (tp.evaluate(ta, tb + h, False)["J"] - tp.evaluate(ta, tb - h, False)["J"]) / (2 * h)
    assert r["grad"][0] == pytest.approx(fa, rel=0.01)
    assert r["grad"][1] == pytest.approx(fb, rel=0.01)
    assert r["grad"][1] < 0.0  # switching the loaded actuator later saves energy: PE is cheaper for it


# ------------------------------------------------------------------ (c) optimiser vs sweep
@pytest.fixture(scope="module")
def model_sweep(extender):
    return sweep_fractions(extender, np.round(np.arange(0.0, 1.0001, 0.1), 2))


@pytest.mark.parametrize("w", [2000.0, 8000.0])
def test_optimum_lies_on_the_swept_front(extender, model_sweep, w):
    r = optimize_switch(extender.with_weight(w))
    chk = on_front(r, model_sweep, w)
    assert chk["ok"], (r, chk)
    assert r["J"] <= chk["J_sweep_min"] * (1 + 1e-6)
    assert r["capability_margin"] >= 0.0


def test_sweep_is_a_trade_off(model_sweep):
    """Earlier switches are faster and cost more energy (Table 6.1's direction), all PE cheapest."""
    t = [s["stroke_time"] for s in model_sweep[:-1]]
    E = [s["energy"] for s in model_sweep]
    assert all(b > a for a, b in zip(t, t[1:]))
    assert all(b < a for a, b in zip(E, E[1:]))


def test_supported_front_is_the_lower_convex_hull():
    t = [3.0, 4.0, 5.0, 6.0, 4.5]
    E = [60.0, 58.0, 52.0, 47.0, 50.0]  # (4.0, 58) lies above the hull, (4.5, 50) on it
    assert supported_front(t, E) == [0, 4, 3]


def test_bad_inputs_name_the_parameter(extender):
    with pytest.raises(ParameterError, match="time_weight"):
        extender.with_weight(-1.0)
    with pytest.raises(ParameterError, match="starts"):
        optimize_switch(extender, starts=(1.5,))
    with pytest.raises(ParameterError, match="i_sb"):
        ModeInputs("PE", (1.0, -0.1, 0.0, 1.0), 5e6)
    with pytest.raises(ParameterError, match="inputs"):
        StrokeProblem.for_machine(extender.machine, inputs="half")
