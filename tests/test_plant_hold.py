"""Static hold start of the actuator (FourValveActuator.reset_hold) and its inverse pressure map."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from models.hydraulics import chamber as ch
from models.hydraulics.actuator import IDX, FourValveActuator, state_for_pressure
from models.machines import ParameterError, load_machine


@settings(max_examples=40)
@given(p=st.one_of(st.floats(-0.099e6, 0.3e6), st.floats(0.3e6, 40e6)))
def test_state_for_pressure_inverts_the_chamber_map(p):
    fl = load_machine("telehandler_boom").fluid
    if p <= fl.p_vapour:
        with pytest.raises(ParameterError, match="vapour"):
            state_for_pressure(fl, p)
        return
    w = state_for_pressure(fl, p)
    assert ch.pressure_from_state(fl, w)[0] == pytest.approx(p, rel=1e-13, abs=1e-6)


@pytest.mark.parametrize("machine,F", [("telehandler_boom", 1.1e5), ("telehandler_boom", 250.0),
                                       ("backhoe_crowd", -2.0e4), ("backhoe_crowd", 0.0)])
def test_reset_hold_gives_the_force_at_rest_and_nothing_moves(machine, F):
    m = load_machine(machine)
    x0 = 0.3 * m.cylinder.stroke
    a = FourValveActuator(m, mechanics=False, x0=x0)
    a.reset_hold(x0, F)
    o = a.outputs()
    # F_cyl = p_a A_a - p_b A_b - friction(v = 0) + end stop, evaluated by the plant's own outputs
    assert o["F_cyl"] == pytest.approx(F, rel=1e-12, abs=1e-6)
    assert o["F_friction"] == 0.0 and o["F_stop"] == 0.0
    # the loaded side carries the force, the other stays at the floor offset P(0)
    p0 = ch.pressure_from_state(m.fluid, 0.0)[0]
    if F > 0:
        assert o["p_b"] == p0 and o["p_a"] == pytest.approx((F + p0 * m.cylinder.A_b) / m.cylinder.A_a)
    elif F < 0:
        assert o["p_a"] == p0
    assert all(o[k] == 0.0 for k in ("K_sa", "K_sb", "K_at", "K_bt"))  # valves closed
    # held still with closed valves (pump at standby, x and v inputs constant): pressures stay
    for _ in range(200):
        o = a.step(5e-3, dict(i_sa=0.0, i_sb=0.0, i_at=0.0, i_bt=0.0, p_s_cmd=m.pump.p_min, x=x0, v=0.0))
    assert o["F_cyl"] == pytest.approx(F, rel=1e-9, abs=1e-3)


def test_reset_hold_with_mechanics_holds_the_rigid_load():
    m = load_machine("backhoe_crowd")
    x0 = 0.2
    a = FourValveActuator(m, mechanics=True, x0=x0)
    a.set_inputs(F_ext=m.load.F_ext)
    a.reset_hold(x0, m.load.F_ext)
    for _ in range(100):
        o = a.step(1e-2, dict(i_sa=0.0, i_sb=0.0, i_at=0.0, i_bt=0.0, p_s_cmd=m.pump.p_min))
    assert abs(o["x"] - x0) < 1e-7 and abs(o["v"]) < 1e-6
    # without the hold the load falls onto the oil column
    b = FourValveActuator(m, mechanics=True, x0=x0)
    b.set_inputs(F_ext=m.load.F_ext)
    for _ in range(100):
        ob = b.step(1e-2, dict(i_sa=0.0, i_sb=0.0, i_at=0.0, i_bt=0.0, p_s_cmd=m.pump.p_min))
    assert abs(ob["x"] - x0) > 1e-4


def test_reset_hold_bad_input_names_it():
    a = FourValveActuator(load_machine("backhoe_crowd"), x0=0.1 * load_machine("backhoe_crowd").cylinder.stroke, mechanics=False)
    with pytest.raises(ParameterError, match="F_hold"):
        a.reset_hold(0.1, math.nan)
    with pytest.raises(ParameterError, match="x0"):
        a.reset_hold(math.inf, 1.0)


def test_plant_hold_uses_the_shared_helpers():
    """The monolithic plant's hold start is the load's static_hold plus the actuator's reset_hold."""
    from models.plant import ActuatorLoadPlant

    m = load_machine("telehandler_boom")
    p = ActuatorLoadPlant(m, "beam", x0=0.25, n_modes=2, ext0=1.5e3)
    yL, F = p.load.static_hold(0.25, 1.5e3)
    np.testing.assert_array_equal(p.y[:p.nL], yL)
    a = FourValveActuator(m, mechanics=False, x0=0.25)
    a.reset_hold(0.25, F)
    assert p.y[p.nL] == a.y[IDX["w_a"]] and p.y[p.nL + 1] == a.y[IDX["w_b"]]
    assert p.outputs()["F_cyl"] == pytest.approx(F, rel=1e-12)
