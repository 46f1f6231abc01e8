"""Two actuators (telehandler extender and boom) on one Pump FMU, co-simulated (cosim/multi.py).

Checks against the physics of the shared pump (thesis 5.4.x, fig. 5.10): the
system pressure is the larger request (first-order pump lag), the
lower-request actuator gets its own request through its reducing valve, the
pump energy is int p_sys Q_total dt plus the compression of the system node,
and both functions move at their commanded velocities.
"""
import math

import numpy as np
import pytest

from cosim import multi
from cosim.system import SystemDescriptionError
from models.machines import load_machine

PUMP = load_machine(multi.PUMP_MACHINE).pump
T_END = 2.0


@pytest.fixture(scope="module")
def run(fmu_dir):
    system = multi.two_actuator_system(fmu_dir, controller="pe", stop_time=T_END)
    res, m = multi.run(system, progress=False)
    return res, m


def _clip(p):
    return np.clip(p, PUMP.p_min, PUMP.p_max)


def test_two_actuator_run_completes(run):
    res, m = run
    assert res.time[-1] == pytest.approx(T_END)
    assert len(res.time) == int(round(T_END / 1e-3)) + 1
    for k, y in res.data.items():
        assert np.all(np.isfinite(y)), k
    assert res["ctrl_ext.fault"].max() == 0 and res["ctrl_boom.fault"].max() == 0
    assert res["ctrl_ext.mode"][-1] == 1 and res["ctrl_boom.mode"][-1] == 1  # PE
    print(f"two actuators: wall {res.wall_time:.1f} s for {T_END} s; E_pump {m['pump.E_pump'] / 1e3:.3f} kJ, "
          f"E_prv {m['pump.E_prv'] / 1e3:.3f} kJ")


def test_system_pressure_is_the_larger_request(run):
    res, _ = run
    t = res.time
    req_e, req_b = _clip(res["ctrl_ext.p_s_cmd"]), _clip(res["ctrl_boom.p_s_cmd"])
    p_set, p_sys = res["pump.p_set"], res["pump.p_sys"]
    # the pump is stepped after the controllers: the request recorded at row k is what it held
    np.testing.assert_array_equal(p_set[1:], np.maximum(req_e, req_b)[1:])
    assert np.count_nonzero(req_b > req_e + 1e6) > 0.5 * len(t)  # the boom sets the pressure
    # p_sys follows p_set as the pump's first-order lag (exact solution over each held step)
    y = np.empty_like(p_sys)
    y[0] = p_sys[0]
    a = math.exp(-(t[1] - t[0]) / PUMP.tau)
    for k in range(len(t) - 1):
        y[k + 1] = p_set[k + 1] + (y[k] - p_set[k + 1]) * a
    lag_err = np.max(np.abs(p_sys - y)) / np.max(p_set)
    steady = t > 1.0
    st_err = np.max(np.abs(p_sys[steady] - p_set[steady]) / p_set[steady])
    print(f"p_sys vs lagged largest request: max {100 * lag_err:.3f} % of max p_set; "
          f"after 1 s vs p_set {100 * st_err:.3f} %")
    assert lag_err < 0.01
    assert st_err < 0.005


def test_lower_request_actuator_sees_its_own_request(run):
    res, _ = run
    t = res.time
    req_e, req_b = _clip(res["ctrl_ext.p_s_cmd"]), _clip(res["ctrl_boom.p_s_cmd"])
    p_sys = res["pump.p_sys"]
    # over step k the pump holds the request recorded at row k + 1 (controllers step first) and
    # the extender's flow of row k (actuators step after it); its valve outlet is at row k + 1
    lower = (req_e[1:] < req_b[1:]) & (res["act_ext.Q_pump"][:-1] > 0) & (p_sys[1:] >= req_e[1:])
    assert np.count_nonzero(lower) > 0.5 * len(t)
    np.testing.assert_array_equal(res["pump.p_s_1"][1:][lower], req_e[1:][lower])
    np.testing.assert_array_equal(res["pump.p_s_2"], p_sys)  # the boom is on the system node
    steady = t > 1.0
    # the extender's valve block runs at its own request, far below the system pressure
    rel = np.max(np.abs(res["act_ext.p_s"][steady] - req_e[steady]) / req_e[steady])
    gap = np.min(p_sys[steady] - res["act_ext.p_s"][steady])
    print(f"extender p_s vs its request after 1 s: {100 * rel:.3f} %; p_sys above it by >= {gap / 1e6:.2f} MPa")
    assert rel < 0.01
    assert gap > 2e6
    assert res.final("pump.E_prv_1") > 0.1 * res.final("pump.E_pump")  # the reducing valve throttles
    assert res.final("pump.E_prv_2") == pytest.approx(0.0, abs=1e-9 * res.final("pump.E_pump"))


def test_pump_energy_is_p_sys_times_total_flow(run):
    res, m = run
    E = res.final("pump.E_pump")
    integral = multi.pump_energy_integral(res)
    rel = (E - integral) / E
    # what remains is the compression work on the system node (and relief, here 0)
    balance = (E - integral - res.final("pump.E_compression") - res.final("pump.E_relief")) / E
    # across FMUs: the two Actuator FMUs' own supply energy plus the reducing valves
    delivered = res.final("act_ext.E_pump") + res.final("act_boom.E_pump")
    cross = (E - delivered - res.final("pump.E_prv") - res.final("pump.E_compression")) / E
    print(f"E_pump {E:.1f} J vs int p_sys Q_total dt {integral:.1f} J: {100 * rel:.3f} %; "
          f"with compression {balance:.2e}; actuators' supply + reducing valves: {100 * cross:.3f} %")
    assert abs(rel) < 0.01
    assert abs(balance) < 1e-5
    assert abs(cross) < 0.01
    assert m["pump.E_rel_diff"] == pytest.approx(rel)


def test_each_actuator_reaches_its_commanded_velocity(run):
    res, m = run
    t = res.time
    late = t > 1.2
    for f, v_cmd in (("ext", 0.12), ("boom", 0.06)):
        v = res[f"load_{f}.v"][late]
        assert np.all(res[f"duty_{f}.v_cmd"][late] == v_cmd)
        dev = np.max(np.abs(v - v_cmd)) / v_cmd
        print(f"{f}: mean v {np.mean(v):.5f} m/s (command {v_cmd}), max deviation {100 * dev:.2f} %")
        assert np.mean(v) == pytest.approx(v_cmd, rel=0.01)
        assert dev < 0.03
    assert m["pump.Q_total_max"] < PUMP.q_max


def test_command_line_writes_a_result_folder(fmu_dir, tmp_path):
    out = tmp_path / "run"
    from cosim import errors
    from cosim.cli import main

    rc = main(["multi", "--out", str(out), "--fmu-dir", str(fmu_dir), "--stop-time", "0.3",
               "--boom-load", "beam", "-q"])
    assert rc == errors.EXIT_OK
    names = {p.name for p in out.iterdir()}
    assert {"results.csv", "metrics.json", "SystemStructure.ssd", "overview_ext.png",
            "overview_boom.png", "beam.png", "pump.png"} <= names
    assert not any(n.startswith(".") for n in names - {".imhyd-result"})  # no temporary leftovers
    import json

    prov = json.loads((out / "metrics.json").read_text())["provenance"]
    assert prov["run"]["multirate"] is True and prov["run"]["step_size"] > 0.0  # how it was stepped (was null)
    assert main(["multi", "--out", str(tmp_path / "x"), "--fmu-dir", str(tmp_path / "none"), "-q"]) \
        == errors.EXIT_MISSING
    assert main(["multi", "--out", str(tmp_path / "y"), "--boom-load", "soft"]) == errors.EXIT_USAGE
    assert main(["multi", "--out", str(tmp_path / "z"), "--fmu-dir", str(fmu_dir), "--controller",
                 "no_such_kind"]) == errors.EXIT_USAGE


def test_system_description_errors_name_the_culprit(fmu_dir):
    with pytest.raises(SystemDescriptionError, match="lift"):
        multi.two_actuator_system(fmu_dir, tables={"lift": "0 0 0"})
    with pytest.raises(SystemDescriptionError, match="boom_load"):
        multi.two_actuator_system(fmu_dir, boom_load="soft")
    s = multi.two_actuator_system(fmu_dir, controllers={"boom": "ch9_1"})
    assert s.component("ctrl_boom").fmu.name == "ControllerPE.fmu"
    assert s.component("ctrl_ext").fmu.name == "ControllerPE.fmu"
