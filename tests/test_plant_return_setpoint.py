"""Monolithic plant with the return pressure request p_r_cmd (contract v2).

ActuatorLoadPlant (rigid load, one TR-BDF2 on hydraulics + mass) against the
FourValveActuator with its own rigid mechanics: the same physics integrated
by two different state layouts, so an LSRE run at p_r_cmd = 5 MPa must agree
to the integrators' tolerance, and the plant's energy balance (with the
reducer loss E_reducer) must close.
"""
import numpy as np
import pytest

from models.hydraulics import FourValveActuator, current_for_conductance
from models.machines import load_machine
from models.plant import PLANT_INPUT_NAMES, ActuatorLoadPlant

M = load_machine("backhoe_crowd")


def test_plant_lsre_with_return_request_matches_actuator_and_balances():
    assert "p_r_cmd" in PLANT_INPUT_NAMES
    x0 = 0.2 * M.cylinder.stroke
    F = 10e3
    u = dict(i_at=current_for_conductance(M.valves.at, 0.48 * M.valves.at.K_max, forward=False),
             i_bt=current_for_conductance(M.valves.bt, 0.4 * M.valves.bt.K_max, forward=True),
             p_s_cmd=5.4e6, p_r_cmd=5e6)
    plant = ActuatorLoadPlant(M, load="rigid", x0=x0, hold=False, ext0=F)
    act = FourValveActuator(M, mechanics=True, x0=x0)
    s0 = plant.get_state()
    vp, va = [], []
    for _ in range(800):
        op = plant.step(1e-3, {**u, "F_ext": F})
        oa = act.step(1e-3, {**u, "F_ext": F})
        vp.append(op["v"])
        va.append(oa["v"])
    vp, va = np.array(vp), np.array(va)
    assert vp[-1] > 0.08  # LSRE lifts the 10 kN load on the 5 MPa return line
    assert np.sqrt(np.mean((vp - va) ** 2)) < 2e-3 * np.abs(va).max()
    assert op["p_r"] == pytest.approx(oa["p_r"], rel=1e-3)
    eb = plant.energy_balance(s0, plant.get_state())
    assert eb["E_reducer"] > 0.0
    assert abs(eb["rel_residual"]) < 5e-3
    assert abs(eb["load_residual"]) < 5e-3 * eb["E_pump"]
