"""Steady state of the ODE model vs the quasi-static closed forms of chapter 2 (eq. 2.12-2.26).

Closed forms re-derived here from the orifice law and continuity (not imported
from models.modes): e.g. PE, q_a = A_a v = K_sa sqrt(p_s - p_a),
q_b = A_b v = K_bt sqrt(p_b - p_r) => R (p_s - p_a) + (p_b - p_r) = (A_b v)^2
(R^3/K_sa^2 + 1/K_bt^2), i.e. A_b v = K_eq sqrt(P_eq) with
K_eq = K_sa K_bt / sqrt(K_sa^2 + R^3 K_bt^2), P_eq = R p_s - p_r - (R p_a - p_b).
"""
import math
from dataclasses import replace

import pytest

from models.hydraulics import FourValveActuator, current_for_conductance
from models.machines import Valves, load_machine


def keq(Ka, Kb, R):
    return Ka * Kb / math.sqrt(Ka**2 + R**3 * Kb**2)


def closed_form_v(mode, o, R, A_b):
    ps, pa, pb, pr = o["p_s"], o["p_a"], o["p_b"], o["p_r"]
    if mode == "PE":
        return keq(o["K_sa"], o["K_bt"], R) * math.sqrt(R * ps - pr - (R * pa - pb)) / A_b
    if mode == "PR":
        return -keq(o["K_at"], o["K_sb"], R) * math.sqrt(ps - R * pr + R * pa - pb) / A_b
    if mode == "HSRE":
        return keq(o["K_sa"], o["K_sb"], R) * math.sqrt((R - 1) * ps - R * pa + pb) / A_b
    if mode == "LSRE":
        return keq(o["K_at"], o["K_bt"], R) * math.sqrt((R - 1) * pr - R * pa + pb) / A_b
    if mode == "LSRR":
        return -keq(o["K_at"], o["K_bt"], R) * math.sqrt(-(R - 1) * pr + R * pa - pb) / A_b
    raise ValueError(mode)


def friction_by_hand(fr, o):
    """Eq. 5.20 as this project applies it (seal terms against the motion, smooth sign):
    F_f = tanh(v/v_s) (a1 |p_a - p_b| + a2 |p_b|) + C v."""
    v = o["v"]
    return math.tanh(v / fr.v_smooth) * (fr.a1 * abs(o["p_a"] - o["p_b"]) + fr.a2 * abs(o["p_b"])) + fr.C * v


def closed_form_v_from_load(mode, o, R, A_b, F_total):
    """The same closed forms with P_eq from the LOAD (force balance R p_a - p_b = F/A_b at rest
    of acceleration), not from the simulated chamber pressures: F_ext and friction enter."""
    ps, pr, f = o["p_s"], o["p_r"], F_total / A_b
    if mode == "PE":
        return keq(o["K_sa"], o["K_bt"], R) * math.sqrt(R * ps - pr - f) / A_b
    if mode == "PR":
        return -keq(o["K_at"], o["K_sb"], R) * math.sqrt(ps - R * pr + f) / A_b
    if mode == "HSRE":
        return keq(o["K_sa"], o["K_sb"], R) * math.sqrt((R - 1) * ps - f) / A_b
    if mode == "LSRE":
        return keq(o["K_at"], o["K_bt"], R) * math.sqrt((R - 1) * pr - f) / A_b
    if mode == "LSRR":
        return -keq(o["K_at"], o["K_bt"], R) * math.sqrt(-(R - 1) * pr + f) / A_b
    raise ValueError(mode)


# mode: (open valves with (fraction of K_max, forward?)), p_s_cmd, F_ext, x0 fraction
CASES = {
    "PE": ({"sa": (0.3, True), "bt": (0.3, True)}, 15e6, 20e3, 0.2),
    "PR": ({"sb": (0.3, True), "at": (0.3, True)}, 15e6, -10e3, 0.8),
    "HSRE": ({"sa": (0.3, True), "sb": (0.5, False)}, 12e6, 10e3, 0.2),
    "LSRE": ({"at": (0.97, False), "bt": (0.3, True)}, 3e6, -1200.0, 0.2),
    "LSRR": ({"at": (0.12, True), "bt": (0.07, False)}, 3e6, 5e3, 0.8),
}


@pytest.mark.parametrize("mode", list(CASES))
def test_steady_state_matches_closed_form(mode):
    m = load_machine("backhoe_crowd")
    if mode == "LSRE":
        # LSRE runs at small valve drops (makeup from tank): shrink the laminar band
        # so that every drop is well above p_laminar and eq. 5.12 holds exactly.
        vs = {n: replace(getattr(m.valves, n), p_laminar=2e3) for n in ("sa", "sb", "at", "bt")}
        m = replace(m, valves=Valves(**vs))
    opened, p_cmd, F, x0 = CASES[mode]
    act = FourValveActuator(m, x0=x0 * m.cylinder.stroke)
    inputs = {"i_sa": 0.0, "i_sb": 0.0, "i_at": 0.0, "i_bt": 0.0, "p_s_cmd": p_cmd, "F_ext": F}
    want = {}
    for n, (frac, fwd) in opened.items():
        vp = getattr(m.valves, n)
        inputs[f"i_{n}"] = current_for_conductance(vp, frac * vp.K_max, forward=fwd)
        want[n] = frac * vp.K_max
    o = None
    for _ in range(1200):
        o = act.step(1e-3, inputs)
    o2 = act.step(1e-3, inputs)
    # steady: velocity no longer changes
    assert abs(o2["v"] - o["v"]) < 1e-5 * max(abs(o["v"]), 1e-3)
    o = o2
    for n, k in want.items():
        assert o[f"K_{n}"] == pytest.approx(k, rel=1e-2)  # direction blend tanh(dp/p_l)
    # all active drops well above the laminar band
    dps = {"sa": o["p_s"] - o["p_a"], "sb": o["p_s"] - o["p_b"], "at": o["p_a"] - o["p_r"],
           "bt": o["p_b"] - o["p_r"]}
    for n in opened:
        assert abs(dps[n]) > 2 * getattr(m.valves, n).p_laminar, (n, dps[n])
    assert not o["cavitation"]
    v_cf = closed_form_v(mode, o, m.cylinder.R, m.cylinder.A_b)
    assert abs(o["v"]) > 0.01
    assert o["v"] == pytest.approx(v_cf, rel=1e-3)
    # the load side: force balance and the closed form driven by F_ext + friction
    cyl, fr = m.cylinder, m.friction
    F_f = friction_by_hand(fr, o)
    assert o["p_a"] * cyl.A_a - o["p_b"] * cyl.A_b - F_f == pytest.approx(F, rel=1e-3, abs=5.0)
    v_load = closed_form_v_from_load(mode, o, cyl.R, cyl.A_b, F + F_f)
    assert o["v"] == pytest.approx(v_load, rel=1e-3)
    # sign of motion is the mode's direction
    assert (o["v"] > 0) == (mode in ("PE", "HSRE", "LSRE"))
