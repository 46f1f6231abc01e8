"""dt = 1 ms TR-BDF2 stepper vs the scipy Radau (rtol 1e-9) reference; mass and energy balance."""
import numpy as np
import pytest

from models.energy import energy_balance
from models.hydraulics import IDX, FourValveActuator, current_for_conductance
from models.hydraulics.chamber import chamber_volumes
from models.hydraulics.reference import simulate_reference, simulate_stepper
from models.machines import load_machine


def schedule(m, mode):
    V = m.valves
    c = lambda vp, f, fwd=True: current_for_conductance(vp, f * vp.K_max, forward=fwd)  # noqa: E731
    if mode == "PE":
        on = dict(i_sa=c(V.sa, 0.6), i_bt=c(V.bt, 0.6), i_sb=0.0, i_at=0.0, p_s_cmd=12e6, F_ext=5e3)
    elif mode == "HSRE":  # wide open at small dp: the stiff regeneration case
        on = dict(i_sa=c(V.sa, 1.0), i_sb=c(V.sb, 1.0, False), i_at=0.0, i_bt=0.0, p_s_cmd=12e6, F_ext=5e3)
    else:  # LSRE, overrunning load
        on = dict(i_at=c(V.at, 0.9, False), i_bt=c(V.bt, 0.4), i_sa=0.0, i_sb=0.0, p_s_cmd=3e6, F_ext=-3e3)
    off = dict(i_sa=0.0, i_sb=0.0, i_at=0.0, i_bt=0.0, p_s_cmd=3e6, F_ext=on["F_ext"])
    return lambda t: on if t < 0.8 else off  # valves close at 0.8 s: start, run, stop


@pytest.mark.parametrize("machine", ["backhoe_crowd", "telehandler_extender"])
@pytest.mark.parametrize("mode", ["PE", "HSRE", "LSRE"])
def test_stepper_vs_radau(machine, mode):
    m = load_machine(machine)
    sch = schedule(m, mode)
    a = FourValveActuator(m, x0=0.1 * m.cylinder.stroke)
    y0 = a.get_state()
    _, Ys, _ = simulate_stepper(a, sch, 1.2, 1e-3)
    b = FourValveActuator(m, x0=0.1 * m.cylinder.stroke)
    _, Yr = simulate_reference(b, sch, 1.2, 1e-3)
    vpk = np.abs(Yr[:, 1]).max()
    assert vpk > 0.02
    rms = np.sqrt(np.mean((Ys[:, 1] - Yr[:, 1]) ** 2))
    assert rms < 0.005 * vpk
    Ep_s, Ep_r = Ys[-1, IDX["E_pump"]], Yr[-1, IDX["E_pump"]]
    assert abs(Ep_s - Ep_r) <= 0.005 * abs(Ep_r) + 1e-3
    # energy balance of the stepper run closes (whole stroke incl. start and stop)
    eb = energy_balance(a, y0, a.get_state())
    assert abs(eb["residual"]) < 0.005 * max(eb["E_pump"], 1.0)


def test_mass_balance_each_chamber():
    """int net inflow = dV + int V/B dp (quadrature of the recorded trajectory), within 0.1 %.

    Uses the model's own chamber_volumes, node states and Vin accumulators: it checks the
    integration, not the volumes (a wrong V0_b in chamber_volumes still balances here).  The
    independent balance, V from the geometry: tests/test_hyd_mass_balance.py.
    """
    m = load_machine("backhoe_crowd")
    a = FourValveActuator(m, x0=0.1 * m.cylinder.stroke)
    _, Y, _ = simulate_stepper(a, schedule(m, "PE"), 1.2, 1e-3)
    B = m.fluid.bulk_modulus  # air_fraction = 0 in the machine file: constant B
    assert m.fluid.air_fraction == 0.0
    vols = np.array([chamber_volumes(m.cylinder, x, 0.0)[:2] for x in Y[:, 0]])
    for k, (ip, iv) in enumerate(((2, "Vin_a"), (3, "Vin_b"))):
        V = vols[:, k]
        Vin = Y[-1, IDX[iv]] - Y[0, IDX[iv]]
        compressed = np.sum(0.5 * (V[1:] + V[:-1]) * np.diff(Y[:, ip])) / B
        dV = V[-1] - V[0]
        scale = max(abs(Vin), np.abs(np.diff(V)).sum())
        assert abs(Vin - (dV + compressed)) < 1e-3 * scale
        assert abs(compressed) > 1e-7  # the compressed volume is not negligible here


def test_state_roundtrip_reproduces_trajectory():
    m = load_machine("telehandler_extender")
    sch = schedule(m, "PE")
    a = FourValveActuator(m, x0=0.1 * m.cylinder.stroke)
    for k in range(200):
        a.step(1e-3, sch(k * 1e-3))
    s = a.get_state()
    outs = [a.step(1e-3, sch(0.2))["v"] for _ in range(50)]
    a.set_state(s)
    outs2 = [a.step(1e-3, sch(0.2))["v"] for _ in range(50)]
    # the stepper memory is part of the state: bit-identical (tests/test_hyd_state.py)
    assert outs2 == outs
    s[0] = np.nan
    with pytest.raises(Exception, match="x"):
        a.set_state(s)


def test_hydraulics_only_matches_rigid_load():
    """Feeding the rigid-load trajectory (x, v) into mechanics=False reproduces the pressures."""
    m = load_machine("backhoe_crowd")
    sch = schedule(m, "PE")
    a = FourValveActuator(m, x0=0.1 * m.cylinder.stroke)
    h = FourValveActuator(m, x0=0.1 * m.cylinder.stroke, mechanics=False)
    pa1, pa2 = [], []
    for k in range(400):
        x, v = a.y[0], a.y[1]
        o = a.step(1e-3, sch(k * 1e-3))
        o2 = h.step(1e-3, dict(sch(k * 1e-3), x=x, v=0.5 * (v + o["v"])))
        pa1.append(o["p_a"])
        pa2.append(o2["p_a"])
    pa1, pa2 = np.array(pa1), np.array(pa2)
    assert np.sqrt(np.mean((pa1 - pa2) ** 2)) < 0.02 * np.abs(pa1).max()
    assert "F_cyl" in o2 and np.isfinite(o2["F_cyl"])
