"""Mass (volume) balance of every hydraulic node, evaluated independently of the model's
pressure equations (issue 14 item 7, "independent checks of the pressure dynamics").

Why: the stepper-vs-Radau comparisons (test_hyd_reference.py) and the energy balance
(models/energy.py) integrate the same right-hand side as the model, so an error inside it
(a wrong volume in dp_b/dt, a wrong area in dV/dt) passes them all.  Here the law is
applied from outside, to what the public API of FourValveActuator exposes:

    oil mass in a node m = rho(p) V,   d rho / rho = dp / B(p)
    =>  int (Q_in - Q_out) dt  =  [V]  +  int V / B dp          (volumetric, per node)

* the port flows Q_* , pressures p_*, bulk moduli B_a, B_b and x come from
  ``outputs()``, sampled every DT (0.5 ms, the inputs held over each sample);
* the chamber volumes come from the cylinder geometry in this file:
  V_a = V0_a + A_a x, V_b = V0_b + A_b (stroke - x) (machine.cylinder; eq. 5.13-5.14 with the
  project's V0_b at full extension, models/hydraulics/chamber.py), never from the model's
  pressure equation; ``outputs()["V_a"]`` is only compared against them;
* both integrals are trapezoids over the samples; the residual
  r(t) = int Q_net dt - (V(t) - V(0)) - int V/B dp is checked over the whole run.

Valid only without cavitation and away from the soft floor of the node state (close to the
vapour pressure the state is a pseudo-pressure, models/hydraulics/chamber.py, and dp/dw < 1):
every case asserts V_void = 0 and p >= P_SAFE on the nodes it balances, and the piston stays
off the end stops and the minimum-volume rounding.

Runs: each of the five discrete metering modes (models/modes/core.py: which valves are open;
direction of flow per valve: models/hydraulics/valve.py) on two machines (backhoe crowd,
telehandler extender) and on the crowd with entrained air (B_a, B_b vary with pressure):
start at rest with held pressures, open the mode's two valves, run, then close the meter-out
valve and after it the meter-in valve (start, run, stop: the trapped chambers ring).
The supply node (pump -> K_sa, K_sb, relief, makeup reducer; V_supply) and the return node
(K_at, K_bt, port reliefs, makeup check, reducer -> back-pressure check; V_return) are
balanced the same way (constant B: the machine files have no air).

``test_the_balance_finds_a_planted_volume_error`` is the test of the test: it plants a 10 %
too large V_b (and, separately, a 5 % too large displacement dV_a/dt) into the model's
chamber_volumes and asserts that the balance then fails by far, in the planted chamber only.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from models.hydraulics import FourValveActuator, current_for_conductance
from models.machines import load_machine
from models.modes.core import DISCRETE_MODES, Mode, open_valves

DT = 5e-4  #: [s] sample step of outputs() (the stepper sub-steps inside it)
T_OPEN, T_CLOSE, T_END = 0.30, 0.15, 0.60  #: valves open until T_OPEN, ramp down over T_CLOSE
#: [Pa] lowest pressure of a balanced node: 0.35 MPa above p_vapour (-0.098 MPa), 17 CAV_BAND, where
#: the node state's dp/dw = 1 - 3e-8 (models/hydraulics/chamber.py pressure_from_state)
P_SAFE = 0.25e6
P_S = 12e6  #: [Pa] supply pressure request

#: per mode: the open valves with their flow direction (True forward; valve.py docstring:
#: reverse flow is K_sb in HSRE, K_at in LSRE and K_bt in LSRR), the meter-in valve (feeds the
#: growing chamber), the external load as a multiple of P_S A_b (> 0 opposes extension), the
#: opening (fraction of K_max), the return pressure request and the start position
CASES = {
    Mode.PE: dict(valves={"sa": True, "bt": True}, meter_in="sa", F=0.3, K=0.35, p_r_cmd=0.0, x0=0.25),
    Mode.PR: dict(valves={"sb": True, "at": True}, meter_in="sb", F=-0.1, K=0.35, p_r_cmd=0.0, x0=0.75),
    Mode.HSRE: dict(valves={"sa": True, "sb": False}, meter_in="sa", F=0.1, K=0.5, p_r_cmd=0.0, x0=0.25),
    Mode.LSRE: dict(valves={"at": False, "bt": True}, meter_in="at", F=-0.15, K=0.35, p_r_cmd=2e6, x0=0.25),
    Mode.LSRR: dict(valves={"at": True, "bt": False}, meter_in="bt", F=0.2, K=0.35, p_r_cmd=2e6, x0=0.75),
}
MACHINES = ("backhoe_crowd", "telehandler_extender")


def machine(name):
    """A machine by name; "backhoe_crowd+air": the crowd with 1 % entrained air (B(p) varies)."""
    if name.endswith("+air"):
        m = load_machine(name[:-4])
        return dataclasses.replace(m, fluid=dataclasses.replace(m.fluid, air_fraction=0.01))
    return load_machine(name)


def geometric_volumes(cyl, x):
    """Chamber volumes from the cylinder geometry alone (eq. 5.13-5.14, V0_b at full extension)."""
    x = np.asarray(x, dtype=float)
    return cyl.V0_a + cyl.A_a * x, cyl.V0_b + cyl.A_b * (cyl.stroke - x)


def run_case(m, mode: Mode, dt: float = DT, compiled: bool | None = None) -> dict[str, np.ndarray]:
    """Start at rest with held pressures, open the mode's valves, run, close; outputs() as arrays.
    ``compiled=False``: the plain-Python path (a monkeypatched physics function takes effect)."""
    spec = CASES[mode]
    cyl = m.cylinder
    x0 = spec["x0"] * cyl.stroke
    F = spec["F"] * P_S * cyl.A_b
    p_r0 = max(spec["p_r_cmd"], m.return_line.p_crack)  # at the back-pressure setting: at rest
    # static hold at x0: p_a A_a - p_b A_b = F with both chambers at 1.35 MPa or more
    p_b0 = max(1.5e6, (1.35e6 * cyl.A_a - F) / cyl.A_b)
    p_a0 = (F + p_b0 * cyl.A_b) / cyl.A_a
    a = FourValveActuator(m, x0=x0, compiled=compiled)
    a.reset(x0=x0, p_a=p_a0, p_b=p_b0, p_s=P_S, p_r=p_r0)
    vp = {n: getattr(m.valves, n) for n in spec["valves"]}
    i_open = {n: current_for_conductance(vp[n], spec["K"] * vp[n].K_max, forward=fw)
              for n, fw in spec["valves"].items()}
    i_edge = {n: current_for_conductance(vp[n], 0.0, forward=fw) for n, fw in spec["valves"].items()}

    def inputs(t):
        u = dict(i_sa=0.0, i_sb=0.0, i_at=0.0, i_bt=0.0, p_s_cmd=P_S, p_r_cmd=spec["p_r_cmd"], F_ext=F)
        for n in spec["valves"]:
            # meter-out valve closes first, the meter-in valve half a ramp later (no cavitation)
            t0 = T_OPEN + (0.5 * T_CLOSE if n == spec["meter_in"] else 0.0)
            g = min(max(1.0 - (t - t0) / T_CLOSE, 0.0), 1.0)
            u[f"i_{n}"] = i_edge[n] + g * (i_open[n] - i_edge[n]) if g > 0.0 else 0.0
        return u

    a.set_inputs(**inputs(0.0))  # the first sample with the inputs of the first step
    rows = [a.outputs()]
    for k in range(int(round(T_END / dt))):
        rows.append(a.step(dt, inputs(k * dt)))
    return {k: np.array([r[k] for r in rows], dtype=float) for k in rows[0]
            if isinstance(rows[0][k], (int, float, bool))}


def _cumtrapz(y, x):
    return np.concatenate(([0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(x))))


def chamber_balance(m, o, side):
    """(residual r(t), stored compressed volume int V/B dp, net inflow volume) of chamber a or b [m^3]."""
    V = geometric_volumes(m.cylinder, o["x"])[0 if side == "a" else 1]
    if side == "a":
        q = o["Q_sa"] - o["Q_at"] - o["Q_port_relief_a"]
    else:
        q = o["Q_sb"] - o["Q_bt"] - o["Q_port_relief_b"]
    inflow = _cumtrapz(q, o["t"])
    C = V / o[f"B_{side}"]  # hydraulic capacitance V/B [m^3/Pa]
    comp = np.concatenate(([0.0], np.cumsum(0.5 * (C[1:] + C[:-1]) * np.diff(o[f"p_{side}"]))))
    return inflow - (V - V[0]) - comp, comp, inflow


def node_balance(m, o, node):
    """(residual, compressed volume) of the supply ("s") or return ("r") node, constant B."""
    assert m.fluid.air_fraction == 0.0  # B(p) = bulk_modulus; the outputs give no B_s, B_r
    if node == "s":
        q = o["Q_pump"] - o["Q_sa"] - o["Q_sb"] - o["Q_relief"] - o["Q_reducer"]
        V = m.pump.V_supply
    else:
        q = (o["Q_at"] + o["Q_bt"] + o["Q_port_relief_a"] + o["Q_port_relief_b"] + o["Q_makeup"]
             + o["Q_reducer"] - o["Q_check"])
        V = m.return_line.V_return
    comp = V / m.fluid.bulk_modulus * (o[f"p_{node}"] - o[f"p_{node}"][0])
    return _cumtrapz(q, o["t"]) - comp, comp


def _check_preconditions(m, o, nodes="ab"):
    cyl = m.cylinder
    assert o["cavitation"].max() == 0.0 and o["V_void_a"].max() == 0.0 and o["V_void_b"].max() == 0.0
    for n in nodes:
        assert o[f"p_{n}"].min() >= P_SAFE, (n, o[f"p_{n}"].min())
    # off the end stops and the minimum-volume rounding (2 V_min = 10 % of V0 from the end caps)
    assert 0.0 < o["x"].min() and o["x"].max() < cyl.stroke
    assert np.all(o["F_stop"] == 0.0)
    # the model reports the geometric volumes (the balance below does not rely on it)
    Va, Vb = geometric_volumes(cyl, o["x"])
    np.testing.assert_allclose(o["V_a"], Va, rtol=1e-12)
    np.testing.assert_allclose(o["V_b"], Vb, rtol=1e-12)


def residuals(name, mode, dt=DT, compiled=None):
    """The measured quantities the bounds below are set from (also printed by ``__main__``)."""
    m = machine(name)
    o = run_case(m, mode, dt, compiled)
    out = {"o": o, "m": m}
    for side in "ab":
        r, comp, _ = chamber_balance(m, o, side)
        out[side] = (np.abs(r).max(), np.abs(comp).max())
    if m.fluid.air_fraction == 0.0:
        for node in "sr":
            r, comp = node_balance(m, o, node)
            out[node] = (np.abs(r).max(), np.abs(comp).max())
        out["reducer"] = _cumtrapz(o["Q_reducer"], o["t"])[-1]
        # all the oil that passes through the return node, in or out
        out["r_through"] = _cumtrapz(np.abs(o["Q_at"]) + np.abs(o["Q_bt"]) + o["Q_port_relief_a"]
                                     + o["Q_port_relief_b"] + o["Q_makeup"] + o["Q_reducer"] + o["Q_check"],
                                     o["t"])[-1]
    return out


# Bounds, 2-3x the values measured on 2026-12-15 with DT = 0.5 ms (worst case over the three
# machines; command: `.venv/bin/python tests/test_hyd_mass_balance.py` prints them).  The residual
# is the trapezoid error of the sampled outputs: it falls 4x at DT/2 in the powered modes.  In
# LSRE/LSRR the chambers exchange oil with the return node, whose back-pressure valve and makeup
# reducer both hold p_r at p_r_cmd = 2 MPa with time constants of microseconds (the reducer:
# K_check over its 0.05 MPa band against V_return/B, about 4 us): the flows sampled at the end
# of each step are not the step's mean flows (the return-node residual falls 15x at DT/5), and
# Q_at, Q_bt jitter with p_r.
#: chamber: max_t |r| / max_t |int V/B dp|, per mode; measured PE 3.1e-5, PR 3.1e-5,
#: HSRE 7.4e-5, LSRE 1.3e-3, LSRR 2.5e-3 (a 10 % volume error gives 0.1)
CHAMBER_REL_BOUND = {Mode.PE: 1e-4, Mode.PR: 1e-4, Mode.HSRE: 2e-4, Mode.LSRE: 4e-3, Mode.LSRR: 6e-3}
SUPPLY_BOUND = 1e-8  #: [m^3] max_t |r| of the supply node; measured 2.5e-9
RETURN_BOUND = 5e-9  #: [m^3] return node, check valve only (PE, PR, HSRE); measured 1.6e-9
#: return node with the makeup reducer feeding it (LSRE, LSRR): max_t |r| relative to the oil
#: passed through the node (int of |Q_at| + |Q_bt| + Q_reducer + Q_makeup + Q_check + reliefs);
#: measured 2.2e-3
RETURN_REDUCER_REL_BOUND = 5e-3


def test_mode_table_is_the_models():
    """The valves opened per mode are those of models.modes.core (which CASES encodes)."""
    assert set(CASES) == set(DISCRETE_MODES)
    for mode, spec in CASES.items():
        assert set(spec["valves"]) == set(open_valves(mode)), mode


@pytest.mark.parametrize("name", MACHINES + ("backhoe_crowd+air",))
@pytest.mark.parametrize("mode", DISCRETE_MODES, ids=lambda md: md.name)
def test_mass_balance(name, mode):
    """Chamber a, chamber b (V from the geometry), supply node and return node."""
    res = residuals(name, mode)
    m, o = res["m"], res["o"]
    _check_preconditions(m, o, "ab" + ("sr" if "s" in res else ""))
    assert np.abs(o["v"]).max() > 0.05  # it moved
    for side in "ab":
        r, comp = res[side]
        assert comp > 5e-7  # [m^3] the compressed volume is not negligible (>= 0.5 cm^3)
        assert r <= CHAMBER_REL_BOUND[mode] * comp, (side, r, comp)
    if "s" not in res:  # entrained air: B_s, B_r vary and are not outputs
        return
    assert res["s"][0] <= SUPPLY_BOUND, res["s"]
    if mode in (Mode.LSRE, Mode.LSRR):
        assert res["reducer"] > 0.0  # the reducer takes part
        assert res["r"][0] <= RETURN_REDUCER_REL_BOUND * res["r_through"], (res["r"], res["r_through"])
    else:
        assert res["reducer"] == 0.0
        assert res["r"][0] <= RETURN_BOUND, res["r"]


def test_supply_and_return_volumes_are_exercised():
    """The node balances see V_supply and V_return: a 10 % error in either would exceed the bound."""
    res = residuals("telehandler_extender", Mode.PE)
    assert 0.1 * res["s"][1] > 10 * SUPPLY_BOUND  # the pump flow limit drops p_s: 15 cm^3 stored
    assert 0.1 * res["r"][1] > 2 * RETURN_BOUND


def _planted(monkeypatch, which):
    """Plant a wrong volume into the model's chamber_volumes (what its pressure equations use)."""
    from models.hydraulics import chamber

    true = chamber.chamber_volumes
    calls = []

    def wrong(cyl, x, v):
        Va, Vb, dVa, dVb = true(cyl, x, v)
        calls.append(1)
        if which == "V_b":
            return Va, 1.1 * Vb, dVa, dVb  # 10 % too large rod-side volume (e.g. a wrong V0_b)
        return Va, Vb, 1.05 * dVa, dVb  # 5 % too large head-side displacement (a wrong A_a in dV_a/dt)

    monkeypatch.setattr(chamber, "chamber_volumes", wrong)
    return calls


@pytest.mark.parametrize("mode", DISCRETE_MODES, ids=lambda md: md.name)
@pytest.mark.parametrize("which", ["V_b", "dV_a"])
def test_the_balance_finds_a_planted_volume_error(monkeypatch, which, mode):
    """Self-check (a test of the test): with a wrong volume in the model's dp/dt the balance fails.

    The stepper-vs-Radau comparison and the energy balance cannot see this error (both
    integrate the planted right-hand side); the balance here flags the chamber that has it,
    measures the planted 10 % (V_b) and passes the other chamber.  Measured on the crowd: the
    V_b plant gives r / int V/B dp = 0.100 in chamber b in every mode, the dV_a plant 0.8-7.7 in
    chamber a.
    """
    calls = _planted(monkeypatch, which)
    res = residuals("backhoe_crowd", mode, compiled=False)  # the compiled kernels do not see the plant
    assert calls, "the plant no longer calls models.hydraulics.chamber.chamber_volumes: adapt _planted"
    bound = CHAMBER_REL_BOUND[mode]
    bad, good = ("b", "a") if which == "V_b" else ("a", "b")
    r, comp = res[bad]
    assert r > 10 * bound * comp, (which, r, comp)
    if which == "V_b":
        assert r / comp == pytest.approx(0.1, rel=0.02)  # the balance measures the planted error
        o = res["o"]
        Vb = geometric_volumes(res["m"].cylinder, o["x"])[1]
        np.testing.assert_allclose(o["V_b"], 1.1 * Vb, rtol=1e-12)  # the plant used the planted volume
    r, comp = res[good]
    assert r <= bound * comp, (which, r, comp)


if __name__ == "__main__":  # the measured values of the bounds above
    worst: dict = {}
    for name in MACHINES + ("backhoe_crowd+air",):
        for mode in DISCRETE_MODES:
            res = residuals(name, mode)
            line = f"{name:22s} {mode.name:5s}"
            for side in "ab":
                r, comp = res[side]
                line += f"  {side}: |r| {r:.2e} m^3 / {comp:.2e} = {r / comp:.2e}"
                worst[mode] = max(worst.get(mode, 0.0), r / comp)
            if "s" in res:
                line += f"  s: |r| {res['s'][0]:.2e}  r: |r| {res['r'][0]:.2e}"
                if res["reducer"] > 0.0:
                    line += f" = {res['r'][0] / res['r_through']:.2e} of the throughput"
            print(line, flush=True)
    print("worst chamber ratio per mode:", {md.name: f"{v:.2e}" for md, v in worst.items()})


@pytest.mark.parametrize("mechanics", [False, True])
def test_port_work_is_the_work_through_the_rod(mechanics):
    """W_port = W_hyd - W_fric - W_stop (int F_cyl v dt, F_cyl = F_hyd - F_friction + F_stop)
    against independent measures of the same work: without mechanics the kernel's own integral
    of F_cyl v_in (W_load) and a trapezoid quadrature of the published F_cyl times the given v;
    with mechanics the work-energy theorem of eq. 5.18, int F_cyl v = W_ext + the kinetic energy
    gained.  A PE stroke that ends on the end cap (the stop's work included)."""
    from models.beam import RigidMass
    from models.hydraulics.actuator import IDX

    m = load_machine("backhoe_crowd")
    u = dict(i_sa=1.0, i_sb=0.0, i_at=0.0, i_bt=1.2, p_s_cmd=12e6)
    F_ext, dt = 5000.0, 1e-3
    a = FourValveActuator(m, mechanics=mechanics, x0=0.6)
    load = RigidMass.from_machine(m, x0=0.6)
    W_quad, o = 0.0, a.outputs()
    for _ in range(3000):
        if mechanics:
            o1 = a.step(dt, dict(u, F_ext=F_ext))
        else:
            v = load.v
            o1 = a.step(dt, dict(u, x=load.x, v=v))
            load.step(dt, o1["F_cyl"], F_ext)
            W_quad += 0.5 * (o["F_cyl"] + o1["F_cyl"]) * v * dt
        o = o1
    s = a.get_state()
    W_port = o["W_port"]
    assert abs(W_port) > 1e3
    assert o["x"] >= m.cylinder.stroke - 0.01 and abs(s[IDX["W_stop"]]) > 0.0  # it reached the end cap
    if mechanics:
        # two quadratures of the integrator through the end-cap impact: measured 1.3e-4 apart
        # (2e-7 on a stroke that stays off the stop), bound about twice that
        assert W_port == pytest.approx(s[IDX["W_load"]] + 0.5 * m.load.mass * o["v"] ** 2, rel=3e-4)
    else:
        assert W_port == pytest.approx(s[IDX["W_load"]], rel=1e-12)
        # the 1 ms trapezoid of the sampled force misses the end-cap impact inside its step:
        # measured 0.24 % off, bound twice that
        assert W_port == pytest.approx(W_quad, rel=5e-3)
