"""Pump FMU (fmu_src/imhyd_pump.py): several actuators on one pump, under fmpy.simulate_fmu.

References: models.hydraulics.multi.PumpStation stepped in plain Python (the
FMU must only move values: equal within 1e-9), and for one actuator the
single-pump equation of models/hydraulics/pump.py integrated independently
with scipy's Radau.
"""
import math

import numpy as np
import pytest
from fmu_logging import initialized_with_logger, instantiate_with_logger, value_references
from scipy.integrate import solve_ivp

from models.hydraulics.chamber import bulk_modulus
from models.hydraulics.multi import PumpStation
from models.hydraulics.pump import pressure_setpoint, pump_flow, relief_flow
from models.machines import load_machine

DT = 1e-3
M = load_machine("telehandler_extender")
QM = M.pump.q_max
SLOTS = 4


def _piecewise_input(segments, names, t_end):
    """fmpy input table for piecewise-constant signals.

    ``segments``: list of (t_start, {name: value}); a step at t_start is a pair
    of rows with equal time (fmpy applies the right-hand value from t_start on).
    Returns (structured array, reference function t -> {name: value}).
    """
    rows = []
    for j, (t0, vals) in enumerate(segments):
        t1 = segments[j + 1][0] if j + 1 < len(segments) else t_end + 1.0
        row = [vals[n] for n in names]
        rows.append((t0, *row))
        rows.append((t1, *row))
    sig = np.array(rows, dtype=[("time", float)] + [(n, float) for n in names])

    def at(t):
        cur = segments[0][1]
        for t0, vals in segments:
            if t0 <= t + 1e-12:
                cur = vals
        return cur

    return sig, at


def _simulate(segments, t_end, n_act, names, **start):
    from fmpy import simulate_fmu

    sig, at = _piecewise_input(segments, names, t_end)
    res = simulate_fmu(str(start.pop("fmu")), stop_time=t_end, output_interval=DT, input=sig,
                       start_values={"n_actuators": n_act, **start})
    return res, at


def _in_names():
    return [f"{p}_{k}" for k in range(1, SLOTS + 1) for p in ("p_s_cmd", "Q_s")]


#: request swap (the highest request moves from actuator 1 to 2), flow reversal of
#: actuator 1 (the reverse check of its reducing valve), request above p_max and below standby
SEGMENTS_2 = [
    (0.0, dict(p_s_cmd_1=12e6, Q_s_1=0.2 * QM, p_s_cmd_2=5e6, Q_s_2=0.3 * QM)),
    (150 * DT, dict(p_s_cmd_1=4e6, Q_s_1=0.25 * QM, p_s_cmd_2=15e6, Q_s_2=0.1 * QM)),
    (300 * DT, dict(p_s_cmd_1=4e6, Q_s_1=-0.05 * QM, p_s_cmd_2=15e6, Q_s_2=0.4 * QM)),
    (400 * DT, dict(p_s_cmd_1=1.0, Q_s_1=0.3 * QM, p_s_cmd_2=40e6, Q_s_2=0.5 * QM)),
    (500 * DT, dict(p_s_cmd_1=9e6, Q_s_1=0.7 * QM, p_s_cmd_2=3e6, Q_s_2=0.6 * QM)),  # saturated
]


def _fill(segments, n_act):
    """Unused slots get NaN: the FMU must ignore them (no discard)."""
    out = []
    for t0, vals in segments:
        v = dict(vals)
        for k in range(n_act + 1, SLOTS + 1):
            v.setdefault(f"p_s_cmd_{k}", math.nan)
            v.setdefault(f"Q_s_{k}", math.nan)
        out.append((t0, v))
    return out


def _station_run(at, n_act, t_end, **kw):
    names = tuple(str(k) for k in range(1, n_act + 1))
    st = PumpStation.from_machine(M, names=names, **kw)
    rows = [st.outputs()]
    for k in range(int(round(t_end / DT))):
        u = at(k * DT)
        rows.append(st.step(DT, [u[f"p_s_cmd_{j}"] for j in names], [u[f"Q_s_{j}"] for j in names]))
    return rows


FMU_KEYS = {"p_sys": "p_sys", "p_set": "p_set", "Q_total": "Q_total", "Q_pump": "Q_pump",
            "Q_relief": "Q_relief", "P_pump": "P_pump", "P_prv_total": "P_prv_total",
            "E_pump": "E_pump", "E_prv": "E_prv_total", "E_relief": "E_relief",
            "E_compression": "E_compression"}


@pytest.mark.parametrize("n_act, V_system", [(2, 0.0), (3, 2.0e-3)])
def test_fmu_equals_pump_station(built_fmus, n_act, V_system):
    segs = SEGMENTS_2
    if n_act == 3:  # a third actuator with the middle request
        segs = [(t0, dict(v, p_s_cmd_3=8e6, Q_s_3=0.05 * QM)) for t0, v in SEGMENTS_2]
    t_end = 0.6
    res, at = _simulate(_fill(segs, n_act), t_end, n_act, _in_names(), fmu=built_fmus["Pump"],
                        V_system=V_system)
    ref = _station_run(at, n_act, t_end, **({"V_system": V_system} if V_system else {}))
    assert len(res) == len(ref) == 601
    keys = dict(FMU_KEYS)
    for k in range(1, n_act + 1):
        keys.update({f"p_s_{k}": f"p_s_{k}", f"P_prv_{k}": f"P_prv_{k}", f"E_prv_{k}": f"E_prv_{k}"})
    for fmu_key, ref_key in keys.items():
        want = np.array([r[ref_key] for r in ref])
        scale = max(np.max(np.abs(want)), 1e-300)
        np.testing.assert_allclose(res[fmu_key], want, rtol=1e-9, atol=1e-9 * scale, err_msg=fmu_key)
    for k in range(n_act + 1, SLOTS + 1):  # unused slots: outputs 0
        assert np.all(res[f"p_s_{k}"] == 0.0) and np.all(res[f"E_prv_{k}"] == 0.0)
    # the run really exercised the physics: highest request wins, the other is reduced, saturation
    i = int(round(0.29 / DT))
    assert res["p_set"][i] == 15e6 and res["p_s_1"][i] == 4e6 and res["p_s_2"][i] == res["p_sys"][i]
    assert res["E_prv"][-1] > 0.0 and res["Q_pump"][-1] == pytest.approx(QM, rel=1e-9)
    assert res["p_set"][int(round(0.45 / DT))] == M.pump.p_max


def test_one_actuator_is_the_single_pump(built_fmus):
    """n_actuators = 1: no reducing valve, and p_sys solves the single-pump supply equation
    (models/hydraulics/pump.py) integrated independently with Radau."""
    QM_ = QM
    segs = [(0.0, dict(p_s_cmd_1=12e6, Q_s_1=0.2 * QM_)),
            (200 * DT, dict(p_s_cmd_1=6e6, Q_s_1=0.1 * QM_)),     # request drop: pump at Q = 0
            (350 * DT, dict(p_s_cmd_1=20e6, Q_s_1=0.5 * QM_)),    # rise, flow-saturated at first
            (500 * DT, dict(p_s_cmd_1=20e6, Q_s_1=1.05 * QM_))]   # draw above q_max: p falls
    t_end = 0.56
    res, at = _simulate(_fill(segs, 1), t_end, 1, _in_names(), fmu=built_fmus["Pump"])
    assert np.all(res["p_s_1"] == res["p_sys"])
    assert np.all(res["E_prv"] == 0.0) and np.all(res["P_prv_1"] == 0.0)
    np.testing.assert_allclose(res["P_pump"], res["p_sys"] * res["Q_pump"], rtol=1e-12)

    pump, fluid, V = M.pump, M.fluid, M.pump.V_supply

    def rhs(t, y, p_set, Q):
        p = y[0]
        B = bulk_modulus(fluid, p)
        q = pump_flow(pump, p_set, p, Q, V / B)
        return [B / V * (q - Q - relief_flow(pump, M.return_line.K_check, p, 0.0, M.valves.sa.p_laminar))]

    p, t_ref, p_ref = pump.p_min, [0.0], [pump.p_min]
    bounds = [s[0] for s in segs] + [t_end]
    for j, (t0, u) in enumerate(segs):
        t_eval = np.arange(int(round(t0 / DT)) + 1, int(round(bounds[j + 1] / DT)) + 1) * DT
        sol = solve_ivp(rhs, (t0, bounds[j + 1]), [p], method="Radau", t_eval=t_eval, rtol=1e-10,
                        atol=1.0, args=(pressure_setpoint(pump, u["p_s_cmd_1"]), u["Q_s_1"]))
        t_ref += list(sol.t)
        p_ref += list(sol.y[0])
        p = sol.y[0, -1]
    np.testing.assert_allclose(res["time"], t_ref, atol=1e-12)
    err = np.max(np.abs(res["p_sys"] - np.array(p_ref))) / pump.p_max
    print(f"n_actuators=1 vs single-pump Radau: max |dp_sys| = {100 * err:.4f} % of p_max")
    assert err < 2e-5
    # the segments did what they claim: lag at 12 MPa, pump off after the drop, saturation
    assert res["p_sys"][200] == pytest.approx(12e6 + (pump.p_min - 12e6) * math.exp(-0.2 / pump.tau), rel=1e-3)
    assert np.min(res["Q_pump"][205:260]) == 0.0
    assert res["Q_pump"][-1] == pump.q_max and res["p_sys"][-1] < res["p_sys"][500]


def _instantiate_with_logger(path, initialize=False):
    """(FMU2Slave, value references by name, logged messages) of the Pump FMU at ``path``
    (tests/fmu_logging.py), also set up and initialized if ``initialize``."""
    md, s, messages = (initialized_with_logger if initialize else instantiate_with_logger)(path, "pump")
    return s, value_references(md), messages


@pytest.mark.parametrize("name, value, setter", [
    ("n_actuators", 0, "setInteger"), ("n_actuators", 5, "setInteger"),
    ("V_system", -1e-3, "setReal"), ("machine", "no_such_machine", "setString")])
def test_bad_parameter_is_fmi2error_naming_it(built_fmus, name, value, setter):
    from fmpy.fmi1 import FMICallException

    s, vr, messages = _instantiate_with_logger(built_fmus["Pump"])
    getattr(s, setter)([vr[name]], [value])
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    with pytest.raises(FMICallException) as exc:
        s.exitInitializationMode()
    assert exc.value.status == 3  # fmi2Error
    assert any(st == 3 and name in m and str(value) in m for st, m in messages), messages
    s.freeInstance()


def test_nan_in_a_used_slot_discards_the_step(built_fmus):
    from fmpy.fmi1 import FMICallException

    s, vr, messages = _instantiate_with_logger(built_fmus["Pump"], initialize=True)
    s.setReal([vr["Q_s_4"]], [math.nan])  # unused slot (n_actuators = 2): ignored
    s.setReal([vr["p_s_cmd_1"], vr["Q_s_1"]], [10e6, 1e-4])
    s.doStep(0.0, DT)
    p1 = s.getReal([vr["p_sys"]])[0]
    s.setReal([vr["Q_s_2"]], [math.nan])
    with pytest.raises(FMICallException) as exc:
        s.doStep(DT, DT)
    assert exc.value.status == 2  # fmi2Discard
    assert any(st == 2 and "Q_s_2" in m for st, m in messages), messages
    assert s.getReal([vr["p_sys"]])[0] == p1
    s.terminate()
    s.freeInstance()


def test_fmu_state_round_trip_mid_transient(built_fmus):
    """Saved in the middle of a pressure transient (TR-BDF2 memory, held inputs, energies):
    restore and serialize/deserialize continue bit for bit."""
    s, vr, _ = _instantiate_with_logger(built_fmus["Pump"], initialize=True)
    outs = [vr[n] for n in ("p_sys", "p_s_1", "p_s_2", "Q_pump", "E_pump", "E_prv", "E_compression")]

    def run(t0, n, swap_at):
        rows = []
        for k in range(n):
            t = t0 + k * DT
            hi = k >= swap_at
            s.setReal([vr["p_s_cmd_1"], vr["p_s_cmd_2"], vr["Q_s_1"], vr["Q_s_2"]],
                      [4e6 if hi else 14e6, 16e6 if hi else 6e6, 0.2 * QM, 0.3 * QM])
            s.doStep(t, DT)
            rows.append(s.getReal(outs))
        return np.array(rows)

    run(0.0, 60, 1000)
    state = s.getFMUstate()
    first = run(0.06, 40, 10)
    s.setFMUstate(state)
    second = run(0.06, 40, 10)
    blob = s.serializeFMUstate(state)
    s.freeFMUstate(state)
    s.setFMUstate(s.deSerializeFMUstate(blob))
    third = run(0.06, 40, 10)
    np.testing.assert_array_equal(first, second)
    np.testing.assert_array_equal(first, third)
    assert first[-1, 5] > first[0, 5] > 0.0  # reducing valve losses accumulate across the swap
    s.terminate()
    s.freeInstance()
