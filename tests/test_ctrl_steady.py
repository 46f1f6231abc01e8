"""Controllers on the quasi-static plant (steady state) and a closed-loop dynamic run.

The reference plant here is independent of models.modes: the raw orifice laws
(q = K sg(dp), eq. 5.12) and the force balance, solved with scipy's brentq for
the head pressure.  The controller's currents are turned back into
conductances with the valve's steady map (models.hydraulics.valve), the pump
delivers the requested pressure (capped at p_max) and the measured pressures
of the solution are fed back until the loop settles.
"""
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from models.control import make_controller
from models.control.base import FLOW_FORWARD
from models.hydraulics.valve import steady_conductance
from models.machines import load_machine

M = load_machine("backhoe_crowd")
CYL = M.cylinder
A_a, A_b, R = CYL.A_a, CYL.A_b, CYL.R
P_R = 0.7e6  # return pressure held by the back-pressure check (seed 3.2)
Q_MAX = M.pump.q_max


def sg(x):
    return math.copysign(math.sqrt(abs(x)), x)


def plant(K, F, p_s, p_r):
    """Steady (v, p_a, p_b, Q_s) of the four-valve actuator, raw equations + brentq."""
    K_sa, K_sb, K_at, K_bt = K

    def resid(p_a):
        p_b = (p_a * A_a - F) / A_b
        q_in = K_sa * sg(p_s - p_a) + K_at * sg(p_r - p_a)
        q_out = K_sb * sg(p_b - p_s) + K_bt * sg(p_b - p_r)
        return q_in / A_a - q_out / A_b

    p_a = brentq(resid, -1e9, 1e9, xtol=1e-6, rtol=1e-14, maxiter=500)
    p_b = (p_a * A_a - F) / A_b
    v = (K_sa * sg(p_s - p_a) + K_at * sg(p_r - p_a)) / A_a
    Q_s = K_sa * sg(p_s - p_a) + K_sb * sg(p_s - p_b)
    return v, p_a, p_b, Q_s


def settle(ctrl, v_cmd, F, p_r=P_R, x=0.4, n=150):
    """Run controller + quasi-static plant for n samples; returns the last state."""
    Ts = ctrl.params.sample_time
    p_b = p_r + max(0.0, -F) / A_b  # a held load: pressures that balance F
    p_a, p_s, v = (F + p_b * A_b) / A_a, M.pump.p_min, 0.0
    res = None
    for k in range(n):
        out = ctrl.step(k * Ts, dict(v_cmd=v_cmd, p_a=p_a, p_b=p_b, p_s=p_s, p_r=p_r, x=x, v=v))
        fwd = FLOW_FORWARD[out.mode]
        K = [steady_conductance(valve, i, forward=f) if i > 0 else 0.0
             for valve, i, f in zip(M.valves.as_tuple(), out.currents, fwd)]
        p_s = min(out.p_s_cmd, M.pump.p_max)
        if (K[0] + K[2] == 0.0) or (K[1] + K[3] == 0.0):
            v = 0.0
            continue
        v, p_a, p_b, Q_s = plant(K, F, p_s, p_r)
        res = dict(v=v, p_a=p_a, p_b=p_b, p_s=p_s, Q_s=Q_s, K=K, out=out)
    return res


def check_directions(res, p_r=P_R):
    """The valve curve the controller chose (forward/reverse) matches the solved flow."""
    p_s, p_a, p_b = res["p_s"], res["p_a"], res["p_b"]
    dps = (p_s - p_a, p_s - p_b, p_a - p_r, p_b - p_r)
    for k, dp, f in zip(res["K"], dps, FLOW_FORWARD[res["out"].mode]):
        if k > 0.0 and abs(dp) > 0.1 * M.control.P_min:  # a valve near zero drop passes ~no flow
            assert (dp > 0.0) == f, (res["out"].mode, dps)


# kind, parameters, v_cmd [m/s], load F [N] (> 0 resists extension), expected mode
INSIDE = [
    ("pe", {}, 0.1, 5e3, 1),
    ("pe", {}, 0.25, 50e3, 1),
    ("pe", {}, 0.15, -40e3, 1),  # overrunning: anti-cavitation ratio active
    ("pe", {}, -0.2, 20e3, 2),  # retraction in PR
    ("discrete_rt", {}, 0.2, 5e3, 3),
    ("discrete_rt", {}, 0.2, 90e3, 1),
    ("position_switch", {"switch_fraction": 0.25}, 0.2, 10e3, 3),
    ("discrete", {"mode_extend": 4}, 0.1, -5e3, 4),
    ("discrete", {"mode_retract": 5}, -0.1, 10e3, 5),
    ("ch9_1", {}, 0.139, 20e3, 1),
    ("ch9_2", {}, 0.139, -5e3, 4),
    ("ch9_2", {}, 0.139, 20e3, 1),
    ("ch9_3", {}, 0.139, -5e3, 4),
    ("ch9_3", {}, 0.139, 13.5e3, 8),
    ("ch9_3", {}, 0.139, 20e3, 1),
    ("ch9_4", {}, 0.139, -5e3, 8),
    ("ch9_4", {}, 0.139, 2e3, 8),
    ("ch9_4", {}, 0.139, 30e3, 8),
    ("phsre", {}, 0.3, 10e3, 6),
    ("phsre", {}, 0.2, 25e3, 6),
    ("phsre", {}, 0.2, 50e3, 6),
    ("phsre", {}, 0.2, 90e3, 6),
    ("plsrr", {}, -0.1, 0.0, 7),
    ("plsrr", {}, -0.1, 3e3, 7),
    ("plsrr", {}, -0.1, 10e3, 7),
    ("pcls", {}, 0.1, 30e3, 9),
    ("pcls", {}, 0.2, 5e3, 9),
    ("pcls", {}, -0.1, 10e3, 9),
]


@pytest.mark.parametrize("kind,params,v_cmd,F,mode", INSIDE)
def test_reaches_commanded_velocity_within_1pct(kind, params, v_cmd, F, mode):
    ctrl = make_controller(kind, M, **params)
    res = settle(ctrl, v_cmd, F)
    _check(res, kind, v_cmd, mode)


@pytest.mark.parametrize("kind,F,mode", [("ch9_2", 10.0e3, 4), ("ch9_3", 12.0e3, 8),
                                         ("ch9_3", 15.0e3, 8), ("ch9_4", 12.0e3, 8)])
def test_chapter9_with_high_return_pressure(kind, F, mode):
    """Return line at 5 MPa (other functions / a return-pressure set point, 2.44-2.46):
    LSRE can then carry loads up to (R - 1) A_b p_r = 15.6 kN, the range of chapter 9."""
    res = settle(make_controller(kind, M), 0.139, F, p_r=5e6)
    _check(res, kind, 0.139, mode, p_r=5e6)


def _check(res, kind, v_cmd, mode, p_r=P_R):
    assert res is not None
    assert res["out"].mode == mode
    assert abs(res["v"] - v_cmd) <= 0.01 * abs(v_cmd), (kind, res["v"], v_cmd)
    assert res["Q_s"] <= Q_MAX * 1.01
    check_directions(res, p_r)


SATURATE = [
    # PE: pump flow limit q_max / A_a (eq. 4.66)
    ("pe", 1.0, 5e3, Q_MAX / A_a),
    # HSRE (real-time schedule at a light load): the smaller of the pump limit
    # q_max / (A_a - A_b) (eq. 4.67) = 0.741 m/s and the valve limit at p_max:
    # 90 % of the largest K_eq on the alpha_opt line, A_b v = K_eq sqrt((R - 1) p_max - F/A_b)
    ("discrete_rt", 2.0, 5e3, min(Q_MAX / (A_a - A_b), 0.9 * M.valves.sa.K_max ** 2 / R ** 0.75
                                  / math.sqrt(M.valves.sa.K_max ** 2 * (1 + R ** 1.5))
                                  * math.sqrt((R - 1) * M.pump.p_max - 5e3 / A_b) / A_b)),
    ("pcls", 1.0, 20e3, Q_MAX / A_a),
]


@pytest.mark.parametrize("kind,v_cmd,F,v_env", SATURATE)
def test_saturates_at_the_envelope(kind, v_cmd, F, v_env):
    ctrl = make_controller(kind, M)
    res = settle(ctrl, v_cmd, F, n=200)
    assert abs(res["v"] - v_env) <= 0.01 * v_env, (res["v"], v_env)
    assert res["Q_s"] <= Q_MAX * 1.01


def test_saturates_at_pressure_limit():
    """PE against 180 kN: the speed is what full valves give at p_max, and the pump
    request never exceeds p_max; the envelope velocity is recomputed here from
    the raw orifice equations (fully open K_sa on the alpha_opt line at p_max)."""
    F = 180e3
    ctrl = make_controller("pe", M)
    res = settle(ctrl, 0.3, F, n=200)
    assert res["p_s"] <= M.pump.p_max
    # envelope: K_eq of the controller's set-point opening (90 % of the largest on the
    # alpha_opt line) at P_eq = R p_max - p_r - F/A_b
    a = R ** 0.75
    K_a, K_b = M.valves.sa.K_max, M.valves.sa.K_max / a
    keq = 0.9 * K_a * K_b / math.sqrt(K_a ** 2 + R ** 3 * K_b ** 2)
    v_env = keq * math.sqrt(R * M.pump.p_max - P_R - F / A_b) / A_b
    assert v_env < 0.3
    assert abs(res["v"] - v_env) <= 0.01 * v_env


# ----------------------------------------------------------- chapter 4 savings
ALPHA = R ** 0.75
P_M = 1.7e6


def pcls_ps_eq416(F):
    """Eq. 4.16 re-derived: p_s - p_a = P_m, p_b - p_r = (alpha/R)^2 P_m, force balance."""
    return (ALPHA ** 2 + R ** 3) / R ** 3 * P_M + F / (R * A_b) + P_R / R


@pytest.mark.parametrize("F,v", [(30e3, 0.1), (60e3, 0.2), (15e3, 0.05)])
def test_pcls_reproduces_eq_4_16(F, v):
    res = settle(make_controller("pcls", M, P_m=P_M), v, F)
    assert res["p_s"] == pytest.approx(pcls_ps_eq416(F), rel=1e-4)
    assert res["p_s"] - res["p_a"] == pytest.approx(P_M, rel=1e-4)
    assert res["v"] == pytest.approx(v, rel=1e-3)


@pytest.mark.parametrize("F,v", [(30e3, 0.1), (60e3, 0.08)])
def test_independent_metering_saving_eq_4_63(F, v):
    """Discrete PE controller (set point 2 dominates at these speeds) against the
    spool at the same alpha: Delta p_s = (alpha^2 + R^3)/R^3 P_m - (R + 1) P_min / R."""
    spool = settle(make_controller("pcls", M, P_m=P_M), v, F)
    im = settle(make_controller("pe", M), v, F)
    dp = (ALPHA ** 2 + R ** 3) / R ** 3 * P_M - (R + 1.0) * M.control.P_min / R
    assert spool["p_s"] - im["p_s"] == pytest.approx(dp, rel=1e-3)
    assert im["v"] == pytest.approx(spool["v"], rel=1e-2)
    # pump power saved at the same flow (eq. 4.30)
    assert spool["p_s"] * spool["Q_s"] - im["p_s"] * im["Q_s"] == pytest.approx(dp * im["Q_s"], rel=2e-2)


@pytest.mark.parametrize("P_0", [1.0e6, 1.4e6])
def test_back_pressure_saving_eq_4_29(P_0):
    F, v = 30e3, 0.1
    spool = settle(make_controller("pcls", M, P_m=P_M), v, F)
    im = settle(make_controller("pcls_im", M, P_m=P_M, back_pressure=P_0), v, F)
    assert im["p_b"] == pytest.approx(P_0, rel=1e-4)
    dp = ALPHA ** 2 / R ** 3 * P_M + (P_R - P_0) / R
    assert spool["p_s"] - im["p_s"] == pytest.approx(dp, rel=1e-3)


def test_anti_cavitation_ratio_with_overrunning_load():
    """PE with a 60 kN overrunning load: on alpha_opt the head chamber would
    cavitate (eq. 3.16: F_cav(alpha_opt) < 60 kN at this p_s); the controller
    opens K_sa relative to K_bt beyond the critical ratio of eq. 3.17 and the
    head pressure stays at or above p_cav."""
    F = -60e3
    res = settle(make_controller("pe", M), 0.15, F)
    p_s = res["p_s"]
    F_cav_opt = (ALPHA / R) ** 2 * A_b * p_s + P_R * A_b  # eq. 3.16, F_f = 0
    assert F_cav_opt < 60e3
    alpha_crit = R * math.sqrt((60e3 - P_R * A_b) / (p_s * A_b))  # eq. 3.17
    K = res["K"]
    assert K[0] / K[3] > alpha_crit
    assert res["p_a"] >= M.control.p_cav * (1 - 1e-6)
    assert abs(res["v"] - 0.15) <= 0.0015


# ------------------------------------------------------ closed loop, dynamic
@pytest.mark.parametrize("kind,v_cmd,F_ext", [("pe", 0.1, 5e3), ("ch9_4", 0.139, 8e3),
                                              ("pcls", 0.1, 20e3), ("discrete_rt", 0.3, 5e3)])
def test_closed_loop_dynamic_reaches_command(kind, v_cmd, F_ext):
    """FourValveActuator (rigid load, dt = 1 ms) driven by the sampled controller."""
    from models.hydraulics.actuator import FourValveActuator

    act = FourValveActuator(M, mechanics=True, x0=0.05)
    ctrl = make_controller(kind, M)
    out = act.outputs()
    vs = []
    for k in range(1500):
        meas = {n: out[n] for n in ("p_a", "p_b", "p_s", "p_r", "x", "v")}
        meas["v_cmd"] = v_cmd
        o = ctrl.step(k * 1e-3, meas)
        out = act.step(1e-3, dict(i_sa=o.i_sa, i_sb=o.i_sb, i_at=o.i_at, i_bt=o.i_bt,
                                  p_s_cmd=o.p_s_cmd, F_ext=F_ext))
        vs.append(out["v"])
    v_end = np.mean(vs[-200:])
    assert abs(v_end - v_cmd) <= 0.01 * v_cmd, (kind, v_end)
    assert not ctrl.fault
