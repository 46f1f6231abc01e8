"""Controllers on the quasi-static plant (steady state) and a closed-loop dynamic run.

The reference plant here is independent of models.modes: the raw orifice laws
(q = K sg(dp), eq. 5.12) and the force balance, solved with scipy's brentq for
the head pressure.  The controller's currents are turned back into
conductances with the valve's steady map (models.hydraulics.valve), the pump
delivers the requested pressure (capped at p_max), the return line sits at the
requested return pressure p_r_cmd (contract v2: electro-proportional
back-pressure valve, makeup from the pump through a reducing valve) and the
measured pressures of the solution are fed back until the loop settles.
"""
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from models.control import kind_defaults, make_controller
from models.control.base import FLOW_FORWARD
from models.hydraulics.valve import steady_conductance
from models.machines import load_machine

M = load_machine("backhoe_crowd")
CYL = M.cylinder
A_a, A_b, R = CYL.A_a, CYL.A_b, CYL.R
P_R = 0.7e6  # return pressure held by the back-pressure check (seed 3.2)
assert M.return_line.p_crack == P_R
Q_MAX = M.pump.q_max


def sg(x):
    return math.copysign(math.sqrt(abs(x)), x)


def qs_controller(kind, machine, **params):
    """A controller for the quasi-static plant below: that plant has no mass (the speed jumps to
    its steady value within a sample), so the controllers' inertia compensation
    (models.control.estimation) would subtract the inertia of a mass that is not there: off."""
    if "inertia_compensation" in kind_defaults(kind):
        params.setdefault("inertia_compensation", False)
    return make_controller(kind, machine, **params)


def plant(K, F, p_s, p_r):
    """Steady (v, p_a, p_b, Q_s, Q_mk) of the four-valve actuator, raw equations + brentq;
    Q_mk = makeup the return line needs from the pump (K_at draws more than K_bt returns)."""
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
    Q_mk = max(0.0, K_at * sg(p_r - p_a) - K_bt * sg(p_b - p_r))
    return v, p_a, p_b, Q_s, Q_mk


def settle(ctrl, v_cmd, F, p_r=None, x=0.4, n=150):
    """Run controller + quasi-static plant for n samples; returns the last state.

    p_r None: the plant's return line follows the request (p_r = p_r_cmd of the last
    sample, starting at the check's cracking pressure); a number holds it there."""
    Ts = ctrl.params.sample_time
    follow = p_r is None
    p_r = P_R if follow else p_r
    p_b = p_r + max(0.0, -F) / A_b  # a held load: pressures that balance F
    p_a, p_s, v = (F + p_b * A_b) / A_a, M.pump.p_min, 0.0
    res = None
    for k in range(n):
        out = ctrl.step(k * Ts, dict(v_cmd=v_cmd, p_a=p_a, p_b=p_b, p_s=p_s, p_r=p_r, x=x, v=v))
        fwd = FLOW_FORWARD[out.mode]
        K = [steady_conductance(valve, i, forward=f) if i > 0 else 0.0
             for valve, i, f in zip(M.valves.as_tuple(), out.currents, fwd)]
        p_s = min(out.p_s_cmd, M.pump.p_max)
        if follow:
            p_r = out.p_r_cmd
        if (K[0] + K[2] == 0.0) or (K[1] + K[3] == 0.0):
            v = 0.0
            continue
        v, p_a, p_b, Q_s, Q_mk = plant(K, F, p_s, p_r)
        res = dict(v=v, p_a=p_a, p_b=p_b, p_s=p_s, p_r=p_r, Q_s=Q_s, Q_mk=Q_mk, K=K, out=out)
    return res


def check_directions(res):
    """The valve curve the controller chose (forward/reverse) matches the solved flow."""
    p_s, p_a, p_b, p_r = res["p_s"], res["p_a"], res["p_b"], res["p_r"]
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
    ctrl = qs_controller(kind, M, **params)
    res = settle(ctrl, v_cmd, F)
    _check(res, kind, v_cmd, mode)


def test_powered_modes_request_the_check_cracking_pressure():
    for kind, v, F in (("pe", 0.1, 30e3), ("phsre", 0.2, 25e3), ("plsrr", -0.1, 3e3),
                       ("pcls", 0.1, 30e3), ("ch9_2", 0.139, 20e3), ("discrete_rt", 0.2, 5e3),
                       ("ch9_4", 0.139, 30e3), ("ch9_3", 0.139, 20e3)):
        res = settle(qs_controller(kind, M), v, F)
        assert res["out"].p_r_cmd == M.return_line.p_crack, kind


@pytest.mark.parametrize("kind,F,mode", [("ch9_2", 5.0e3, 4), ("ch9_2", 10.0e3, 4),
                                         ("ch9_2", 13.4e3, 4), ("ch9_3", 12.0e3, 8),
                                         ("ch9_3", 15.0e3, 8), ("ch9_4", 10.0e3, 8),
                                         ("ch9_4", 13.4e3, 8), ("ch9_4", 15.0e3, 8)])
def test_chapter9_lsre_carries_loads_up_to_the_switching_load(kind, F, mode):
    """Contract v2: with the return line at the commanded p_r_cmd (eq. 2.44-2.46),
    LSRE (and the LSRE part of controllers 3 and 4) drives loads up to chapter 9's
    13.5 kN; with the 0.7 MPa check alone it could not move anything above
    (R - 1) A_b p_crack - (R + 1) P_min A_b = -3 kN."""
    assert (R - 1) * A_b * P_R - (R + 1) * M.control.P_min * A_b < 0.0
    res = settle(qs_controller(kind, M), 0.139, F)
    _check(res, kind, 0.139, mode)
    p_r = res["p_r"]
    assert p_r > 2.0 * P_R  # the return line really was raised
    # the pump can feed the makeup through the reducing valve (P_min across it)
    assert res["p_s"] >= p_r + M.control.P_min * (1 - 1e-12)
    assert res["Q_s"] + res["Q_mk"] <= Q_MAX * 1.01
    K = res["K"]
    assert K[2] > 0.0 and res["p_a"] < p_r  # K_at regenerates return -> head


@pytest.mark.parametrize("F", [2e3, 8e3, 13.4e3])
def test_lsre_return_setpoint_eq_2_45_on_raw_equations(F):
    """At 0.139 m/s the P_min branch of eq. 2.46 governs: the return pressure set
    point makes the mode's weighted valve drops R (p_r - p_a) + (p_b - p_r) equal to
    P_eq,min = (R + 1) P_min (eq. 2.37/2.45).  Checked on the brentq solution of the
    raw orifice equations with p_r = p_r_cmd; the speed branch (A_b v / K_eq)^2 is
    below it here, checked with the equivalent opening of the solved valves."""
    ctrl = qs_controller("discrete", M, mode_extend=4)
    res = settle(ctrl, 0.139, F)
    assert res["out"].mode == 4
    p_r, p_a, p_b = res["p_r"], res["p_a"], res["p_b"]
    weighted = R * (p_r - p_a) + (p_b - p_r)
    P_eq_min = (R + 1.0) * M.control.P_min
    assert weighted == pytest.approx(P_eq_min, rel=1e-6)
    assert p_r == pytest.approx((P_eq_min + F / A_b) / (R - 1.0), rel=1e-6)
    assert res["v"] == pytest.approx(0.139, rel=1e-2)


def test_lsre_return_setpoint_speed_branch():
    """At 0.3 m/s the speed branch governs: (R - 1) p_r - F/A_b = (A_b v / K_eq)^2 with
    K_eq the controller's set-point opening (90 % of the largest on alpha_opt,
    fig. 2.13: alpha_opt = 1.46 > K_at,max/K_bt,max = 1, so the line leaves the box at
    K_a = K_at,max, K_b = K_a / alpha_opt; K_eq = K_a K_b / sqrt(K_a^2 + R^3 K_b^2))."""
    F, v = 6e3, 0.3
    res = settle(qs_controller("discrete", M, mode_extend=4), v, F)
    a = R ** 0.75
    assert a > M.valves.at.K_max / M.valves.bt.K_max
    K_a = M.valves.at.K_max
    K_b = K_a / a
    keq = 0.9 * K_a * K_b / math.sqrt(K_a ** 2 + R ** 3 * K_b ** 2)
    peq = (A_b * v / keq) ** 2
    assert peq > (R + 1.0) * M.control.P_min
    assert res["p_r"] == pytest.approx((peq + F / A_b) / (R - 1.0), rel=1e-6)
    assert res["v"] == pytest.approx(v, rel=1e-2)
    assert res["Q_mk"] == pytest.approx((A_a - A_b) * res["v"], rel=1e-6)  # makeup flow


def test_lsrr_requests_the_minimum_return_pressure():
    res = settle(qs_controller("discrete", M, mode_retract=5), -0.1, 10e3)
    assert res["out"].mode == 5 and res["out"].p_r_cmd == M.return_line.p_crack


def _check(res, kind, v_cmd, mode):
    assert res is not None
    assert res["out"].mode == mode
    assert abs(res["v"] - v_cmd) <= 0.01 * abs(v_cmd), (kind, res["v"], v_cmd)
    assert res["Q_s"] + res["Q_mk"] <= Q_MAX * 1.01
    check_directions(res)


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
    ctrl = qs_controller(kind, M)
    res = settle(ctrl, v_cmd, F, n=200)
    assert abs(res["v"] - v_env) <= 0.01 * v_env, (res["v"], v_env)
    assert res["Q_s"] + res["Q_mk"] <= Q_MAX * 1.01


def test_saturates_at_pressure_limit():
    """PE against 180 kN: the speed is what full valves give at p_max, and the pump
    request never exceeds p_max; the envelope velocity is recomputed here from
    the raw orifice equations (fully open K_sa on the alpha_opt line at p_max)."""
    F = 180e3
    ctrl = qs_controller("pe", M)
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
    res = settle(qs_controller("pcls", M, P_m=P_M), v, F)
    assert res["p_s"] == pytest.approx(pcls_ps_eq416(F), rel=1e-4)
    assert res["p_s"] - res["p_a"] == pytest.approx(P_M, rel=1e-4)
    assert res["v"] == pytest.approx(v, rel=1e-3)


@pytest.mark.parametrize("F,v", [(30e3, 0.1), (60e3, 0.08)])
def test_independent_metering_saving_eq_4_63(F, v):
    """Discrete PE controller (set point 2 dominates at these speeds) against the
    spool at the same alpha: Delta p_s = (alpha^2 + R^3)/R^3 P_m - (R + 1) P_min / R."""
    spool = settle(qs_controller("pcls", M, P_m=P_M), v, F)
    im = settle(qs_controller("pe", M), v, F)
    dp = (ALPHA ** 2 + R ** 3) / R ** 3 * P_M - (R + 1.0) * M.control.P_min / R
    assert spool["p_s"] - im["p_s"] == pytest.approx(dp, rel=1e-3)
    assert im["v"] == pytest.approx(spool["v"], rel=1e-2)
    # pump power saved at the same flow (eq. 4.30)
    assert spool["p_s"] * spool["Q_s"] - im["p_s"] * im["Q_s"] == pytest.approx(dp * im["Q_s"], rel=2e-2)


@pytest.mark.parametrize("P_0", [1.0e6, 1.4e6])
def test_back_pressure_saving_eq_4_29(P_0):
    F, v = 30e3, 0.1
    spool = settle(qs_controller("pcls", M, P_m=P_M), v, F)
    im = settle(qs_controller("pcls_im", M, P_m=P_M, back_pressure=P_0), v, F)
    assert im["p_b"] == pytest.approx(P_0, rel=1e-4)
    dp = ALPHA ** 2 / R ** 3 * P_M + (P_R - P_0) / R
    assert spool["p_s"] - im["p_s"] == pytest.approx(dp, rel=1e-3)


def test_anti_cavitation_ratio_with_overrunning_load():
    """PE with a 60 kN overrunning load: on alpha_opt the head chamber would
    cavitate (eq. 3.16: F_cav(alpha_opt) < 60 kN at this p_s); the controller
    opens K_sa relative to K_bt beyond the critical ratio of eq. 3.17 and the
    head pressure stays at or above p_cav."""
    F = -60e3
    res = settle(qs_controller("pe", M), 0.15, F)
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
                                              ("pcls", 0.1, 20e3), ("discrete_rt", 0.3, 5e3),
                                              ("ch9_2", 0.139, 10e3)])
def test_closed_loop_dynamic_reaches_command(kind, v_cmd, F_ext):
    """FourValveActuator (rigid 2000 kg load, dt = 1 ms) driven by the sampled
    controller, with the return pressure request p_r_cmd connected to the plant
    (contract v2), default command ramp 2 m/s^2.

    ch9_2 (LSRE up to 13.5 kN, then PE) and ch9_4 (PLSRE) start from LSRE's hold
    (return line and rod chamber at the eq. 2.45 request at rest, (R - 1) p_r =
    (R + 1) P_min + F/A_b, head pressure carrying the load).  They must reach the
    command within 1 % in LSRE (ch9_2 without a mode change, although the 2000 kg
    inertia at the 2 m/s^2 ramp adds 4 kN to the raw estimate p_a A_a - p_b A_b),
    and hold it: velocity standard deviation over the last second < 2 % of the
    command (the unfiltered eq. 2.45 request oscillated with a growing amplitude,
    PLSRE: 13 % in the third second; tests/test_ctrl_closedloop.py shows that defect)."""
    from models.hydraulics.actuator import FourValveActuator

    act = FourValveActuator(M, mechanics=True, x0=0.05)
    lsre = kind in ("ch9_2", "ch9_4")
    if lsre:
        P_min = M.control.P_min
        p_r0 = ((R + 1) * P_min + F_ext / A_b) / (R - 1)
        act.reset(x0=0.05, p_a=(F_ext + p_r0 * A_b) / A_a, p_b=p_r0, p_r=p_r0, p_s=p_r0 + P_min)
    ctrl = make_controller(kind, M)
    out = act.outputs()
    vs, modes = [], []
    for k in range(2500):
        meas = {n: out[n] for n in ("p_a", "p_b", "p_s", "p_r", "x", "v")}
        meas["v_cmd"] = v_cmd
        o = ctrl.step(k * 1e-3, meas)
        out = act.step(1e-3, dict(i_sa=o.i_sa, i_sb=o.i_sb, i_at=o.i_at, i_bt=o.i_bt, p_s_cmd=o.p_s_cmd,
                                  p_r_cmd=o.p_r_cmd, F_ext=F_ext))
        vs.append(out["v"])
        modes.append(o.mode)
    v_end = np.mean(vs[-200:])
    assert abs(v_end - v_cmd) <= 0.01 * v_cmd, (kind, v_end)
    assert not ctrl.fault
    if lsre:
        assert np.std(vs[-1000:]) < 0.02 * v_cmd, (kind, np.std(vs[-1000:]))
        assert set(modes) == ({4} if kind == "ch9_2" else {8})  # LSRE / PLSRE throughout
        # the return line is held near the request by the back-pressure valve / reducer
        assert abs(out["p_r"] - o.p_r_cmd) < 0.05e6 and out["Q_reducer"] > 0.0
        assert o.p_r_cmd > 2.0 * P_R  # the raised return line carries the 8-10 kN load


@pytest.mark.parametrize("F", [3e3, 10e3, 13.4e3])
def test_plsre_return_request_keeps_the_regeneration_margin(F):
    """PLSRE below regen_load: the return request makes the raw-equation solution's
    K_at drop p_r - p_a equal to the full-regeneration margin d_hi (here P_min =
    0.4 MPa: min(3 P_min, 0.8 (p_crack - p_cav))), so the CVM runs as LSRE (K_sa closed)."""
    ctrl = qs_controller("plsre", M)
    res = settle(ctrl, 0.139, F)
    assert ctrl.d_hi == pytest.approx(min(3 * M.control.P_min, 0.8 * (P_R - M.control.p_cav)))
    assert res["p_r"] - res["p_a"] == pytest.approx(ctrl.d_hi, rel=1e-6)
    assert res["K"][0] == 0.0 and res["K"][2] > 0.0
    assert res["v"] == pytest.approx(0.139, rel=1e-2)
