"""The split plant FMUs (Actuator, RigidMass, FlexibleBeam) equal their models/ objects.

Each FMU is driven by fmpy.simulate_fmu with an input table; the same
models/ object is stepped in plain Python with the inputs of the same rows
and fmpy's own step sizes (t[i+1] - t[i]).  Outputs must agree to 1e-9
relative (in practice bit for bit: the FMU only moves values).
"""
import numpy as np
import pytest

from models.beam import FlexibleBeamLoad, RigidMass, RigidMassParameters
from models.hydraulics.actuator import FourValveActuator
from models.machines import load_machine

DT = 1e-3
N = 400


def _table(cols: dict) -> np.ndarray:
    t = np.arange(N + 1) * DT
    sig = np.zeros(N + 1, dtype=[("time", float)] + [(k, float) for k in cols])
    sig["time"] = t
    for k, f in cols.items():
        sig[k] = f(t)
    return sig


def _close(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.all(np.abs(a - b) <= 1e-9 * np.maximum(np.abs(b), 1e-300) + 1e-300)


def _sim(path, sig, outputs, start):
    from fmpy import simulate_fmu

    return simulate_fmu(str(path), start_time=0.0, stop_time=N * DT, output_interval=DT, input=sig,
                        output=list(outputs), start_values=start)


def test_actuator_fmu_equals_four_valve_actuator(built_fmus):
    ramp = lambda t: np.clip((t - 0.02) / 0.05, 0, 1)  # noqa: E731
    sig = _table(dict(i_sa=lambda t: 1.1 * ramp(t), i_sb=lambda t: 0.0 * t, i_at=lambda t: 0.0 * t,
                      i_bt=lambda t: 1.2 * ramp(t), p_s_cmd=lambda t: np.where(t < 0.2, 14e6, 9e6),
                      p_r_cmd=lambda t: 0.0 * t, x=lambda t: 0.1 + 0.05 * t, v=lambda t: 0.05 + 0.0 * t))
    outs = ("p_a", "p_b", "p_s", "p_r", "F_cyl", "K_sa", "K_bt", "Q_pump", "P_pump", "E_pump", "E_throttle")
    res = _sim(built_fmus["Actuator"], sig, outs, {"machine": "backhoe_crowd", "x0": 0.1})
    act = FourValveActuator(load_machine("backhoe_crowd"), mechanics=False, x0=0.1)
    rows = [act.outputs()]
    t = res["time"]
    names = ("i_sa", "i_sb", "i_at", "i_bt", "p_s_cmd", "p_r_cmd", "x", "v")
    for i in range(len(t) - 1):
        # fmpy applies the inputs interpolated at t_i before the step t_i -> t_i+1
        u = {k: float(np.interp(t[i], sig["time"], sig[k])) for k in names}
        rows.append(act.step(t[i + 1] - t[i], u))
    assert np.max(np.abs(res["p_a"])) > 1e6  # the run does something
    for k in outs:
        ref = np.array([r[k] for r in rows])
        assert _close(res[k], ref), f"Actuator.{k}: max diff {np.max(np.abs(res[k] - ref))}"


def test_rigid_mass_fmu_equals_rigid_mass(built_fmus):
    sig = _table(dict(F_cyl=lambda t: 2e4 * np.sin(7 * t), F_ext=lambda t: 3e3 + 0 * t))
    res = _sim(built_fmus["RigidMass"], sig, ("x", "v"), {"machine": "backhoe_crowd", "x0": 0.2})
    m = load_machine("backhoe_crowd")
    rm = RigidMass(RigidMassParameters(m.load.mass, 0.0), x0=0.2)
    xs, vs = [rm.x], [rm.v]
    t = res["time"]
    for i in range(len(t) - 1):
        rm.step(t[i + 1] - t[i], float(np.interp(t[i], sig["time"], sig["F_cyl"])), 3e3)
        xs.append(rm.x)
        vs.append(rm.v)
    assert _close(res["x"], xs) and _close(res["v"], vs)


def test_flexible_beam_fmu_equals_flexible_beam_load(built_fmus):
    sig = _table(dict(F_cyl=lambda t: 9.0e4 + 2e4 * np.sin(20 * t), M_ext=lambda t: 0.0 * t))
    outs = ("x", "v", "theta", "omega", "w_tip", "w_tip_1", "w_tip_2")
    res = _sim(built_fmus["FlexibleBeam"], sig, outs, {"machine": "telehandler_boom", "x0": 0.3, "n_modes": 2})
    b = FlexibleBeamLoad.from_machine(load_machine("telehandler_boom"), x0=0.3, n_modes=2)
    rows = [(b.x, b.v, b.theta, b.omega, b.tip_deflection, *b.modal_tip_deflections)]
    t = res["time"]
    for i in range(len(t) - 1):
        b.step(t[i + 1] - t[i], float(np.interp(t[i], sig["time"], sig["F_cyl"])), 0.0)
        rows.append((b.x, b.v, b.theta, b.omega, b.tip_deflection, *b.modal_tip_deflections))
    ref = np.array(rows)
    assert np.max(np.abs(ref[:, 4])) > 1e-4  # the beam really vibrates
    for j, k in enumerate(outs):
        assert _close(res[k], ref[:, j]), f"FlexibleBeam.{k}: max diff {np.max(np.abs(res[k] - ref[:, j]))}"
