"""The monolithic ActuatorBeam FMU: equal to models.plant, and what the split co-simulation costs.

(i)  Driven by fmpy.simulate_fmu with an input table, the FMU gives the outputs
     of models.plant.ActuatorLoadPlant(load="beam") stepped in plain Python with
     the same inputs at the same communication points (1e-9 relative).
(ii) Co-simulation cost: a boom raise of 1.5 s (PE, fixed valve currents) as the
     split system DutyCycle -> Actuator -> FlexibleBeam through cosim.master
     (Gauss-Seidel, the actuator sees the beam's x, v of the previous 1 ms
     step) against the monolithic ActuatorBeam FMU.  Fair start: the
     FlexibleBeam FMU starts undeformed at the rigid angle of x0 and the
     Actuator FMU with zero gauge chamber pressures, so the ActuatorBeam FMU is
     run with hold = false, the same initial state (the boom first settles
     onto the oil column in both).  Measured (telehandler_boom, x0 = 0.2 m,
     i_sa = i_bt = 1.0 A, p_s_cmd = 18 MPa): velocity RMS error 0.28 % of peak,
     tip deflection max difference 0.085 mm (peak 45.5 mm), pump energy +0.03 %.
"""
import numpy as np
import pytest

from cosim.master import simulate
from cosim.system import Component, Connection, System
from models.machines import load_machine
from models.plant import ActuatorLoadPlant

DT = 1e-3
MACHINE = "telehandler_boom"
INPUTS = ("i_sa", "i_sb", "i_at", "i_bt", "p_s_cmd", "p_r_cmd", "M_ext")
OUTPUTS = ("p_a", "p_b", "p_s", "p_r", "F_cyl", "K_sa", "K_sb", "K_at", "K_bt", "Q_s", "Q_pump", "Q_r",
           "P_pump", "E_pump", "E_throttle", "x", "v", "theta", "omega", "w_tip", "w_tip_1", "w_tip_2")


def signal(n=300):
    """Raise then lower the boom: PE currents ramp in, a return request and an external moment."""
    t = np.arange(n + 1) * DT
    ramp = np.clip((t - 0.02) / 0.1, 0.0, 1.0)
    cols = dict(i_sa=1.1 * ramp * (t < 0.2), i_sb=np.zeros_like(t), i_at=0.9 * (t >= 0.2),
                i_bt=1.1 * ramp, p_s_cmd=np.where(t < 0.2, 16e6, 6e6),
                p_r_cmd=np.where(t < 0.2, 0.0, 1.5e6), M_ext=2e3 * np.sin(15.0 * t))
    sig = np.zeros(n + 1, dtype=[("time", float)] + [(k, float) for k in INPUTS])
    sig["time"] = t
    for k in INPUTS:
        sig[k] = cols[k]
    return sig


def test_fmu_equals_plain_plant(built_fmus):
    from fmpy import simulate_fmu

    sig = signal()
    n = len(sig) - 1
    x0 = 0.3
    res = simulate_fmu(str(built_fmus["ActuatorBeam"]), start_time=0.0, stop_time=n * DT, output_interval=DT,
                       input=sig, output=list(INPUTS) + list(OUTPUTS), start_values={"x0": x0})
    assert np.array_equal(res["time"], sig["time"])
    plant = ActuatorLoadPlant(load_machine(MACHINE), load="beam", n_modes=2, x0=x0, hold=True, ext0=0.0)
    rows = [plant.outputs()]
    # row i+1 holds the inputs applied at t_i and the outputs after the step; fmpy steps with
    # h = t_{i+1} - t_i of its grid (not exactly DT: the adaptive stepper would then differ at 1e-7)
    t = res["time"]
    for i in range(n):
        rows.append(plant.step(float(t[i + 1] - t[i]), {k: float(res[k][i + 1]) for k in INPUTS}))
    ref = np.array([[r[k] for k in OUTPUTS] for r in rows])
    got = np.array([res[k] for k in OUTPUTS], dtype=float).T
    assert np.allclose(got, ref, rtol=1e-9, atol=1e-300)
    # it did something: the boom rose, the flexural modes moved, the return request acted
    assert got[:, OUTPUTS.index("x")].max() > x0 + 5e-3
    assert np.ptp(got[:, OUTPUTS.index("w_tip_1")]) > 1e-3
    assert got[-1, OUTPUTS.index("p_r")] > 1.0e6


X0 = 0.2
T_RAISE = 1.5
CURRENTS = dict(i_sa=1.0, i_sb=0.0, i_at=0.0, i_bt=1.0)
P_S_CMD = 18e6


def _split(fmus):
    comps = (
        Component("duty", fmus["DutyCycle"], {"table": "0 0 0 0; 10 0 0 0"}),
        Component("actuator", fmus["Actuator"], {"machine": MACHINE, "x0": X0, **CURRENTS, "p_s_cmd": P_S_CMD}),
        Component("load", fmus["FlexibleBeam"], {"machine": MACHINE, "x0": X0}),
    )
    conns = (Connection("load.x", "actuator.x"), Connection("load.v", "actuator.v"),
             Connection("actuator.F_cyl", "load.F_cyl"), Connection("duty.M_ext", "load.M_ext"))
    return System("split", comps, conns, DT, T_RAISE)


def _monolithic(fmus):
    comps = (
        Component("duty", fmus["DutyCycle"], {"table": "0 0 0 0; 10 0 0 0"}),
        Component("boom", fmus["ActuatorBeam"], {"machine": MACHINE, "x0": X0, "hold": False, **CURRENTS,
                                                 "p_s_cmd": P_S_CMD}),
    )
    return System("mono", comps, (Connection("duty.M_ext", "boom.M_ext"),), DT, T_RAISE)


def test_cosimulation_cost_against_the_monolithic_fmu(built_fmus):
    split = simulate(_split(built_fmus), ["load.x", "load.v", "load.w_tip", "actuator.E_pump"])
    mono = simulate(_monolithic(built_fmus), ["boom.x", "boom.v", "boom.w_tip", "boom.E_pump"])
    v_s, v_m = split["load.v"], mono["boom.v"]
    peak = np.abs(v_m).max()
    assert peak > 0.1 and mono["boom.x"][-1] > X0 + 0.15  # a real raise
    v_rms = np.sqrt(np.mean((v_s - v_m) ** 2)) / peak
    w_s, w_m = split["load.w_tip"], mono["boom.w_tip"]
    w_peak_diff = abs(np.abs(w_s).max() - np.abs(w_m).max())
    w_max_diff = np.abs(w_s - w_m).max()
    dE = split["actuator.E_pump"][-1] / mono["boom.E_pump"][-1] - 1.0
    print(f"co-simulation cost (boom raise {T_RAISE} s, dt {DT} s): velocity RMS error "
          f"{100 * v_rms:.3f} % of peak {peak:.4f} m/s; tip deflection peak {1e3 * np.abs(w_m).max():.2f} mm, "
          f"peak difference {1e3 * w_peak_diff:.4f} mm, max difference {1e3 * w_max_diff:.4f} mm; "
          f"pump energy difference {100 * dE:+.3f} %")
    assert np.abs(w_m).max() > 0.02  # the boom really flexes (tens of mm at the tip)
    # measured 0.281 %, 0.011 mm / 0.085 mm, +0.030 % (module docstring); bounds about twice that
    assert v_rms < 0.006
    assert w_max_diff < 0.2e-3
    assert abs(dE) < 6e-4
