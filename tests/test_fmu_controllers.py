"""Controller FMUs (fmu_src/imhyd_ctrl_*.py) against the contract and the plain controllers.

* every controller FMU has exactly the inputs and outputs of the contract table in
  docs/interfaces.md (parsed from the document, so document and FMUs cannot drift);
* driven with fmpy.simulate_fmu and an input signal, each FMU gives the outputs of
  the plain models.control controller driven with the same inputs at the same
  communication points (1e-9 relative; in fact bit for bit);
* a bad measurement gives the controller's safe output, fault = 1 and a logged
  warning, never an error status;
* get/set FMU state (in place and serialized into a fresh instance) round-trips.

The FMUs are built once per session (conftest.built_fmus, shared with the
compliance tests).
"""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from fmu_logging import initialized_with_logger, value_references

from fmu_src.registry import discover
from models.control import make_controller
from models.machines import load_machine

ROOT = Path(__file__).resolve().parents[1]
M = load_machine("backhoe_crowd")
A_a, A_b = M.cylinder.A_a, M.cylinder.A_b

#: FMU name -> controller kind (the names the vendors compare; cosim/scenarios.py maps kinds to them)
EXPECTED = {
    "ControllerPE": "pe", "ControllerDiscreteRT": "discrete_rt",
    "ControllerPositionSwitch": "position_switch", "ControllerLoadSwitch": "load_switch",
    "ControllerCh9Interp": "ch9_3",
    "ControllerPLSRE": "plsre", "ControllerPHSRE": "phsre", "ControllerPLSRR": "plsrr",
    "ControllerPCLS": "pcls",
}
INPUTS = ("v_cmd", "p_a", "p_b", "p_s", "p_r", "x", "v")
OUTPUTS = ("i_sa", "i_sb", "i_at", "i_bt", "p_s_cmd", "p_r_cmd", "mode", "fault")
DT = 1e-3  # master step


def contract_from_doc():
    """{(name, causality, type, unit)} of the inputs and outputs in the doc's table."""
    text = (ROOT / "docs" / "interfaces.md").read_text()
    m = re.search(r"^## Controller FMUs.*?$(.*?)(?=^## )", text, re.S | re.M)
    assert m, "no '## Controller FMUs' section in docs/interfaces.md"
    rows = set()
    for line in m.group(1).splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if not line.startswith("|") or len(cells) != 5 or cells[1] not in ("input", "output"):
            continue
        name, caus, typ, unit, _ = cells
        rows.add((name, caus, typ, None if unit == "-" else unit))
    return rows


def fmu_interface(path):
    from fmpy import read_model_description
    md = read_model_description(str(path))
    return md, {(v.name, v.causality, v.type, v.unit) for v in md.modelVariables
                if v.causality in ("input", "output")}


def test_registry_has_exactly_the_controller_fmus():
    found = {e.name: e.cls.kind for e in discover() if e.module.startswith("imhyd_ctrl_")}
    assert found == EXPECTED
    from cosim.scenarios import CONTROLLER_FMUS
    from models.control import ALIASES
    for kind, name in CONTROLLER_FMUS.items():
        assert name in EXPECTED, (kind, name)
        assert EXPECTED[name] == ALIASES.get(kind, kind), (kind, name)  # an alias runs its kind's FMU
    assert {k: CONTROLLER_FMUS[k] for k in ALIASES} == {"ch9_1": "ControllerPE", "ch9_2": "ControllerLoadSwitch",
                                                        "ch9_4": "ControllerPLSRE"}


def test_contract_table_is_version_2_with_p_r_cmd():
    rows = contract_from_doc()
    assert {r[0] for r in rows} == set(INPUTS) | set(OUTPUTS)
    assert ("p_r_cmd", "output", "Real", "Pa") in rows
    assert ("mode", "output", "Integer", None) in rows


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_model_description_interface_equals_the_contract(built_fmus, name):
    md, iface = fmu_interface(built_fmus[name])
    assert iface == contract_from_doc()
    params = {v.name: v for v in md.modelVariables if v.causality == "parameter"}
    assert params["sample_time"].type == "Real" and float(params["sample_time"].start) == 0.01
    assert params["machine"].type == "String" and params["machine"].start == "backhoe_crowd"
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate


# ------------------------------------------------------------ equivalence with models.control
def signal(kind, n=400):
    """Input signal on the 1 ms grid: a load sweep through the switching loads, a
    position ramp through the Table 6.1 switch point, a retraction and a stop."""
    t = np.arange(n + 1) * DT
    F = np.interp(t, [0, 0.3 * n * DT, n * DT], [-5e3, 30e3, 10e3])
    if kind == "plsrr":
        v_cmd = np.where(t < 0.3, -0.1, np.where(t < 0.37, 0.1, 0.0))
    else:
        v_cmd = np.where(t < 0.3, 0.139, np.where(t < 0.37, -0.1, 0.0))
    p_r = 1.0e6 + 4.0e6 * np.clip((t - 0.05) / 0.1, 0.0, 1.0)  # a return line that rises
    p_b = p_r + 0.3e6 + np.maximum(0.0, -F) / A_b
    p_a = (F + p_b * A_b) / A_a
    p_s = 10e6 + 2e6 * np.sin(20.0 * t)
    x = np.interp(t, [0, n * DT], [0.05, 0.75])
    v = 0.12 + 0.01 * np.cos(30.0 * t)
    cols = dict(v_cmd=v_cmd, p_a=p_a, p_b=p_b, p_s=p_s, p_r=p_r, x=x, v=v)
    sig = np.zeros(n + 1, dtype=[("time", float)] + [(k, float) for k in INPUTS])
    sig["time"] = t
    for k in INPUTS:
        sig[k] = cols[k]
    return sig


def simulate(path, sig, start_values=None):
    from fmpy import simulate_fmu
    n = len(sig) - 1
    return simulate_fmu(str(path), start_time=0.0, stop_time=n * DT, output_interval=DT,
                        input=sig, output=list(INPUTS) + list(OUTPUTS),
                        start_values=start_values or {})


def reference(ctrl, res):
    """The plain controller stepped like the FMU: row i+1 holds the inputs applied
    at t_i (before doStep(t_i)) and the outputs after it; row 0 the initial outputs."""
    out = [ctrl.output]
    for i in range(len(res) - 1):
        meas = {k: float(res[k][i + 1]) for k in INPUTS}
        out.append(ctrl.step(float(res["time"][i]), meas))
    return np.array([[o.i_sa, o.i_sb, o.i_at, o.i_bt, o.p_s_cmd, o.p_r_cmd, o.mode, int(o.fault)]
                     for o in out], dtype=float)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_fmu_equals_plain_controller(built_fmus, name):
    kind = EXPECTED[name]
    sig = signal(kind)
    res = simulate(built_fmus[name], sig)
    assert np.array_equal(res["time"], sig["time"])
    for k in INPUTS:  # the recorded inputs are the signal's (fmpy applies it at the grid)
        assert np.allclose(res[k][1:], sig[k][:-1], rtol=1e-12, atol=0.0)
    got = np.array([res[k] for k in OUTPUTS], dtype=float).T
    ref = reference(make_controller(kind, M), res)
    assert np.allclose(got, ref, rtol=1e-9, atol=1e-300), name
    # it did something: valves moved, and outputs change only every 10th master step
    assert np.any(got[:, :4] > 0.0)
    changes = np.nonzero(np.any(np.diff(got, axis=0) != 0.0, axis=1))[0]  # row i -> i+1
    assert changes.size and all(round(res["time"][i] / DT) % 10 == 0 for i in changes)
    if kind in ("ch9_2", "load_switch", "position_switch", "discrete_rt", "ch9_3"):
        assert len(set(got[:, 6])) >= 3  # off + two modes


def test_tuning_parameter_reaches_the_controller(built_fmus):
    sig = signal("ch9_2")
    res = simulate(built_fmus["ControllerLoadSwitch"], sig, {"switch_load": 5e3})
    got = np.array([res[k] for k in OUTPUTS], dtype=float).T
    assert np.allclose(got, reference(make_controller("ch9_2", M, switch_load=5e3), res),
                       rtol=1e-9, atol=1e-300)
    default = np.array([simulate(built_fmus["ControllerLoadSwitch"], sig)[k] for k in OUTPUTS]).T
    assert not np.array_equal(got, default)


def test_lsre_return_request_reaches_the_fmu_output(built_fmus):
    """ch9_2 in LSRE at 8 kN requests the eq. 2.45 return pressure and p_r_cmd + P_min
    from the pump (P_min branch at 0.139 m/s: (R - 1) p_r = (R + 1) P_min + F/A_b)."""
    n, F = 60, 8e3
    sig = signal("ch9_2", n)
    p_r = ((A_a / A_b + 1.0) * M.control.P_min + F / A_b) / (A_a / A_b - 1.0)
    sig["p_r"] = p_r
    sig["p_b"] = p_r + 0.3e6
    sig["p_a"] = (F + sig["p_b"] * A_b) / A_a
    sig["v"] = 0.12  # steady motion: the pressures carry the 8 kN and no inertia force (inertia compensation)
    res = simulate(built_fmus["ControllerLoadSwitch"], sig)
    assert res["mode"][-1] == 4
    assert res["p_r_cmd"][-1] == pytest.approx(p_r, rel=1e-9)
    assert res["p_s_cmd"][-1] == pytest.approx(max(M.pump.p_min, p_r + M.control.P_min), rel=1e-9)


# ----------------------------------------------------------------- faults and FMU state
def _slave_with_logger(path, name="c"):
    md, s, messages = initialized_with_logger(path, name, logging_on=True)
    return s, value_references(md), messages


def _meas(F=20e3, **kw):
    p_b = 1.0e6
    m = dict(v_cmd=0.139, p_a=(F + p_b * A_b) / A_a, p_b=p_b, p_s=10e6, p_r=0.7e6, x=0.4, v=0.12)
    m.update(kw)
    return m


def _set(s, vr, m):
    s.setReal([vr[k] for k in INPUTS], [m[k] for k in INPUTS])


def _get(s, vr):
    return (list(s.getReal([vr[k] for k in OUTPUTS[:6]]))
            + [float(x) for x in s.getInteger([vr["mode"], vr["fault"]])])


def _steps(s, vr, k0, k1, meas):
    rows = []
    for k in range(k0, k1):
        _set(s, vr, meas(k))
        s.doStep(k * DT, DT)  # raises FMICallException on any status other than OK/warning
        rows.append(_get(s, vr))
    return rows


SAFE = [0.0, 0.0, 0.0, 0.0, M.pump.p_min, M.return_line.p_crack, 0.0, 1.0]


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_nan_measurement_gives_safe_output_and_a_warning(built_fmus, name):
    s, vr, messages = _slave_with_logger(built_fmus[name])
    v_cmd = -0.1 if EXPECTED[name] == "plsrr" else 0.139
    good = _steps(s, vr, 0, 50, lambda k: _meas(v_cmd=v_cmd))
    assert any(r[0] + r[1] + r[2] + r[3] > 0.0 for r in good) and good[-1][7] == 0.0
    bad = _steps(s, vr, 50, 51, lambda k: _meas(v_cmd=v_cmd, p_a=math.nan))  # t = 50 ms: a sample
    assert bad[-1] == SAFE
    warnings = [m for st, m in messages if st == 1]  # fmi2Warning
    assert any("p_a" in m and "nan" in m for m in warnings), messages
    assert not any(st >= 3 for st, _ in messages), messages  # no error, no fatal
    # the next good sample (t = 60 ms) leaves the safe output
    after = _steps(s, vr, 51, 61, lambda k: _meas(v_cmd=v_cmd))
    assert after[-2] == SAFE and after[-1][7] == 0.0
    s.terminate()
    s.freeInstance()


@pytest.mark.parametrize("field,value,reason", [("p_b", -0.2e6, "absolute pressure"),
                                                ("x", 5.0, "position")])
def test_other_bad_measurements_reach_the_controller_fault_logic(built_fmus, field, value, reason):
    s, vr, messages = _slave_with_logger(built_fmus["ControllerLoadSwitch"])
    _steps(s, vr, 0, 20, lambda k: _meas())
    rows = _steps(s, vr, 20, 21, lambda k: _meas(**{field: value}))
    assert rows[-1] == SAFE
    assert any(st == 1 and reason in m and field in m for st, m in messages), messages
    s.terminate()
    s.freeInstance()


def _history(k):
    F = 20e3 * math.sin(0.01 * k)
    return _meas(F=F, v_cmd=0.139 if (k // 150) % 3 else 0.0, p_r=0.7e6 + 5e6 * (k % 200) / 200.0)


@pytest.mark.parametrize("name", ["ControllerLoadSwitch", "ControllerPLSRE", "ControllerDiscreteRT",
                                  "ControllerCh9Interp"])
def test_fmu_state_round_trip(built_fmus, name):
    """Run to t1 = 137 ms (between samples), save, run to t2, restore, run to t2 again:
    identical outputs; the serialized state restored into a fresh instance with another
    history gives them too (the controller's own memory is part of the state)."""
    s, vr, _ = _slave_with_logger(built_fmus[name])
    _steps(s, vr, 0, 137, _history)
    st = s.getFMUstate()
    blob = s.serializeFMUstate(st)
    first = _steps(s, vr, 137, 420, _history)
    s.setFMUstate(st)
    again = _steps(s, vr, 137, 420, _history)
    assert first == again
    assert len({tuple(r) for r in first}) > 5
    s2, vr2, _ = _slave_with_logger(built_fmus[name], "other")
    _steps(s2, vr2, 0, 77, lambda k: _meas(F=-3e3))
    s2.setFMUstate(s2.deSerializeFMUstate(blob))
    assert _steps(s2, vr2, 137, 420, _history) == first
    s.freeFMUstate(st)
    for x in (s, s2):
        x.terminate()
        x.freeInstance()


def test_a_retired_controller_fmu_names_its_replacement(tmp_path):
    """A user's system or command that still names ControllerCh9PE / ControllerCh9Abrupt (shipped
    before ch9_1 and ch9_2 became aliases) is told which FMU to use instead, not to rebuild."""
    from cosim.errors import MissingFMUError
    from cosim.execution import check_fmus
    from cosim.gate.contract import inspect_fmu
    from cosim.system import Component, System

    for stem, new in (("ControllerCh9PE", "ControllerPE.fmu"), ("ControllerCh9Abrupt", "ControllerLoadSwitch.fmu")):
        with pytest.raises(MissingFMUError, match=f"{stem}.fmu is no longer built: use {new}"):
            inspect_fmu(tmp_path / f"{stem}.fmu")
        system = System("s", (Component("controller", tmp_path / f"{stem}.fmu", {}),), (), 0.01, 1.0)
        with pytest.raises(MissingFMUError, match=f"use {new}") as exc:
            check_fmus(system, fmu_dir=tmp_path)
        assert "build_fmu.py" not in str(exc.value)
