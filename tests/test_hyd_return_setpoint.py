"""Return pressure set point p_r_cmd (controller contract v2, thesis eq. 2.44-2.46, 2.3.4).

The plant holds the return line at the request with an electro-proportional
back-pressure valve (cracking at max(p_crack, p_r_cmd)) and feeds the LSRE
makeup from the supply node through a reducing valve set to p_r_cmd
(models/hydraulics/return_line.py).  Checked here: LSRE at 5 MPa carries a
10 kN opposing load (closed form of chapter 2 re-derived below, with the
measured p_r), mass and energy balance with the new reducer loss, the
powered modes unchanged for p_r_cmd <= p_crack, and the valve laws' properties.

LSRE closed form (re-derived): K_at reverse from the return node into a,
K_bt forward from b into the return node, A_a v = K_at sqrt(p_r - p_a),
A_b v = K_bt sqrt(p_b - p_r); eliminating p_a, p_b with the force balance
F_hyd = p_a A_a - p_b A_b: (A_b v)^2 (R^3/K_at^2 + 1/K_bt^2) = (R - 1) p_r - F_hyd/A_b,
i.e. A_b v = K_eq sqrt((R - 1) p_r - F_hyd/A_b), K_eq = K_at K_bt / sqrt(K_at^2 + R^3 K_bt^2).
"""
import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from models.energy import energy_balance
from models.hydraulics import IDX, FourValveActuator, current_for_conductance
from models.hydraulics.orifice import orifice_flow_scalar
from models.hydraulics.return_line import (CHECK_P_LAMINAR, back_pressure_setting, check_flow,
                                           default_reducer, reducer_flow)
from models.machines import ParameterError, load_machine

M = load_machine("backhoe_crowd")
CYL = M.cylinder
R, A_a, A_b = CYL.R, CYL.A_a, CYL.A_b


def keq(Ka, Kb):
    return Ka * Kb / math.sqrt(Ka**2 + R**3 * Kb**2)


def lsre_run(p_r_cmd=5e6, F=10e3, v_target=0.1, n=1500):
    """LSRE with openings designed for v_target at p_r = p_r_cmd (friction not included)."""
    P_eq = (R - 1) * p_r_cmd - F / A_b
    K_eq = A_b * v_target / math.sqrt(P_eq)
    Kb = 0.4 * M.valves.bt.K_max
    Ka = math.sqrt(K_eq**2 * R**3 * Kb**2 / (Kb**2 - K_eq**2))  # invert K_eq(Ka, Kb)
    act = FourValveActuator(M, x0=0.2 * CYL.stroke)
    u = dict(i_sa=0.0, i_sb=0.0, i_at=current_for_conductance(M.valves.at, Ka, forward=False),
             i_bt=current_for_conductance(M.valves.bt, Kb, forward=True),
             p_s_cmd=p_r_cmd + M.control.P_min, p_r_cmd=p_r_cmd, F_ext=F)
    s0 = act.get_state()
    for _ in range(n):
        o = act.step(1e-3, u)
    return act, s0, o, u


def test_lsre_at_5MPa_carries_10kN_at_the_commanded_speed():
    p_r_cmd, F, v_t = 5e6, 10e3, 0.1
    act, _, o, u = lsre_run(p_r_cmd, F, v_t)
    e0 = act.get_state()[IDX["E_reducer"]]
    for _ in range(100):
        o2 = act.step(1e-3, u)
    assert abs(o2["v"] - o["v"]) < 1e-4 * o["v"]  # steady
    o = o2
    # mean reducer flow over the last 0.1 s from its loss integral int (p_s - p_r) Q_red dt (the
    # instantaneous Q_reducer carries the stiff return node's tolerance-level error: a 25 Pa
    # offset of p_r inside the 2 kPa integrator tolerance moves it by 1 %)
    Q_red = (act.get_state()[IDX["E_reducer"]] - e0) / ((o["p_s"] - o["p_r"]) * 0.1)
    # the return line sits just below the request: the reducer regulates, relief and tank makeup shut
    rd = default_reducer(M.return_line)
    assert p_r_cmd - rd.p_band < o["p_r"] < p_r_cmd
    assert o["Q_check"] == 0.0 and o["Q_makeup"] == 0.0
    # makeup (A_a - A_b) v comes from the pump through the reducer
    assert Q_red == pytest.approx((A_a - A_b) * o["v"], rel=5e-3)  # (end-point p_s - p_r)
    assert o["Q_pump"] == pytest.approx(o["Q_reducer"], rel=1e-3)
    # all drops well above the laminar band; no cavitation
    assert o["p_r"] - o["p_a"] > 2 * M.valves.at.p_laminar and o["p_b"] - o["p_r"] > 2 * M.valves.bt.p_laminar
    assert not o["cavitation"]
    # steady force balance and the quasi-static closed form with the measured p_r
    assert o["F_hyd"] == pytest.approx(F + o["F_friction"], rel=1e-6)
    v_cf = keq(o["K_at"], o["K_bt"]) * math.sqrt((R - 1) * o["p_r"] - o["F_hyd"] / A_b) / A_b
    assert o["v"] == pytest.approx(v_cf, rel=1e-3)
    # the commanded speed, short only by the seal friction the design left out (about 5 %)
    v_design = keq(o["K_at"], o["K_bt"]) * math.sqrt((R - 1) * p_r_cmd - F / A_b) / A_b
    assert v_design == pytest.approx(v_t, rel=1e-2)  # the openings reached their targets
    assert 0.9 * v_t < o["v"] < v_t
    # with the plain check (p_r_cmd = 0) the same openings cannot hold the load: it falls
    act0 = FourValveActuator(M, x0=0.2 * CYL.stroke)
    for _ in range(300):
        o0 = act0.step(1e-3, {**u, "p_r_cmd": 0.0})
    assert o0["v"] < 0.0


def test_lsre_energy_balance_closes_with_the_reducer_loss():
    act, s0, o, _ = lsre_run(n=1200)
    eb = energy_balance(act, s0, act.get_state())
    assert eb["E_pump"] > 0.0 and eb["E_reducer"] > 0.0
    assert abs(eb["rel_residual"]) < 5e-3
    # the reducer loss is (p_s - p_r) Q_reducer: at steady state about P_min x makeup flow x time
    P = (o["p_s"] - o["p_r"]) * o["Q_reducer"]
    assert P == pytest.approx(M.control.P_min * (A_a - A_b) * o["v"], rel=0.05)


def test_request_at_or_below_p_crack_is_the_plain_check_bit_for_bit():
    """Powered modes unchanged: a PE stroke with p_r_cmd = p_crack (what the controllers
    send in the powered modes) or any lower value equals the default (p_r_cmd = 0)."""
    runs = []
    for prc in (0.0, M.return_line.p_crack, -1e6):
        act = FourValveActuator(M, x0=0.2 * CYL.stroke)
        u = dict(i_sa=1.2, i_bt=1.2, p_s_cmd=12e6, p_r_cmd=prc, F_ext=10e3)
        ys = [act.step(1e-3, u)["v"] for _ in range(300)]
        runs.append((np.array(ys), act.get_state()[:37]))
    for ys, st_ in runs[1:]:
        assert np.array_equal(ys, runs[0][0]) and np.array_equal(st_, runs[0][1])
    assert runs[0][0][-1] > 0.05


def test_back_pressure_valve_holds_the_request_in_PE():
    """PE with a 3 MPa return request: the outlet flow crosses the back-pressure valve at
    its setting (p_r just above 3 MPa), the reducer stays shut (p_r above its setting)."""
    act = FourValveActuator(M, x0=0.2 * CYL.stroke)
    u = dict(i_sa=1.2, i_bt=1.2, p_s_cmd=15e6, p_r_cmd=3e6, F_ext=10e3)
    for _ in range(800):
        o = act.step(1e-3, u)
    assert o["v"] > 0.05
    assert 3e6 < o["p_r"] < 3e6 + M.return_line.p_full_open
    assert o["Q_reducer"] == 0.0
    assert o["Q_check"] == pytest.approx(A_b * o["v"], rel=1e-3)
    assert o["p_r_set"] == 3e6


def test_nan_return_request_is_a_parameter_error():
    act = FourValveActuator(M, x0=0.1 * M.cylinder.stroke)
    with pytest.raises(ParameterError, match="p_r_cmd"):
        act.step(1e-3, {"p_r_cmd": float("nan")})


P = st.floats(-1e6, 30e6)


@given(prc=P, ps=P, pr=P)
def test_valve_laws_properties(prc, ps, pr):
    ret = M.return_line
    rd = default_reducer(ret)
    q = reducer_flow(rd, ret, prc, ps, pr)
    assert q >= 0.0 and math.isfinite(q)
    if prc <= ret.p_crack or pr >= prc or ps <= pr:
        assert q == 0.0
    pc = back_pressure_setting(ret, prc)
    assert pc == max(ret.p_crack, prc)
    qc = check_flow(ret, pr, pc)
    assert qc >= 0.0
    if pr - ret.p_tank <= pc:
        assert qc == 0.0
    # relief and reducer never both open: no pump flow straight to tank
    assert q == 0.0 or qc == 0.0
    # the reducer never passes more than its orifice fully open
    if ps > pr:
        assert q <= rd.K * orifice_flow_scalar(1.0, ps - pr, CHECK_P_LAMINAR) * (1 + 1e-12)
