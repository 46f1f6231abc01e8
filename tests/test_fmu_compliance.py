"""FMU compliance tests, generic over every FMU of the registry (fmu_src/imhyd_*.py).

A new FMU is covered as soon as its module exists.  The FMUs are built once
per test session (the ``built_fmus`` / ``fmu_build`` fixtures of tests/conftest.py), with the test fixture FMU
tests/imhyd_test_accumulator.py (a slave with hidden model memory and an input)
built beside them.
"""
from __future__ import annotations

import math
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import build_fmu
from fmu_logging import initialized_with_logger, instantiate_with_logger
from fmu_src.registry import discover

HERE = Path(__file__).resolve().parent
FIXTURE = HERE / "imhyd_test_accumulator.py"
NAMES = [e.name for e in discover()]
ALL = NAMES + ["Accumulator"]


def _md(path):
    from fmpy import read_model_description
    return read_model_description(str(path))


def _slave(path, name="inst", unzipdir=None):
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave
    md = _md(path)
    unzipdir = unzipdir or extract(str(path))
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    return md, s, unzipdir


def _outputs(md):
    return [v for v in md.modelVariables if v.causality == "output"]


def _read(s, outs):
    vals = []
    reals = [v.valueReference for v in outs if v.type == "Real"]
    ints = [v.valueReference for v in outs if v.type in ("Integer", "Enumeration")]
    bools = [v.valueReference for v in outs if v.type == "Boolean"]
    if reals:
        vals += list(s.getReal(reals))
    if ints:
        vals += [float(x) for x in s.getInteger(ints)]
    if bools:
        vals += [float(x) for x in s.getBoolean(bools)]
    return vals


#: inputs that make every FMU's outputs move within the tests' windows (an FMU left at its default
#: inputs mostly sits still, and "identical" would then be nearly automatic)
DRIVE = {
    "i_sa": 1.0, "i_bt": 1.2, "p_s_cmd": 12e6, "x": 0.3, "v": 0.05,  # Actuator: PE extension
    "v_cmd": 0.1, "p_a": 6e6, "p_b": 2e6, "p_s": 8e6, "p_r": 0.7e6,  # controllers (and x, v)
    "F_cyl": 5e3, "F_ext": 1e3, "M_ext": 2e3,  # loads
    "p_s_cmd_1": 10e6, "Q_s_1": 1e-4, "p_s_cmd_2": 6e6, "Q_s_2": 5e-5,  # Pump
    "u": 1.0,  # the test Accumulator
}
#: per FMU: the retraction-only controller is driven the other way
DRIVE_FMU = {"ControllerPLSRR": {"v_cmd": -0.1}}
DUTY_TABLE = "0 0 0; 0.2 0.1 1000; 0.5 0.05 2000; 1 0.12 3000; 2 0.1 1000"


def _drive(md, s, t=None):
    """Set the DRIVE inputs the FMU has (and the DutyCycle's table) before initialization; with
    ``t``, their value at time t (each varies by +-30 % at 3 Hz, so that outputs keep moving)."""
    names = {v.name: v for v in md.modelVariables}
    values = {**DRIVE, **DRIVE_FMU.get(md.modelName, {})}
    f = 1.0 if t is None else 1.0 + 0.3 * np.sin(2 * np.pi * 3.0 * t)
    for n, val in values.items():
        v = names.get(n)
        if v is not None and v.causality == "input" and v.type == "Real":
            s.setReal([v.valueReference], [val * f])
    if t is None and "table" in names and names["table"].causality == "parameter":
        s.setString([names["table"].valueReference], [DUTY_TABLE])


def _init(s, t0=0.0, md=None):
    s.instantiate()
    s.setupExperiment(startTime=t0)
    if md is not None:
        _drive(md, s)
    s.enterInitializationMode()
    s.exitInitializationMode()


def _moving(rows) -> int:
    """Number of output columns that change over the recorded window."""
    rows = np.asarray(rows)
    return int(np.count_nonzero(np.ptp(rows, axis=0) > 0)) if rows.size else 0


def _run(s, outs, t0, n, dt, md=None):
    """n steps of dt from t0; with ``md`` the DRIVE inputs are varied before each step."""
    rows = []
    t = t0
    for _ in range(n):
        if md is not None:
            _drive(md, s, t)
        s.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
        t += dt
        rows.append(_read(s, outs))
    return np.array(rows)


# ---------------------------------------------------------------- the build
@pytest.mark.parametrize("name", ALL)
def test_fmpy_validate_reports_no_problem(built_fmus, fmu_build, name):
    from fmpy.validation import validate_fmu
    assert fmu_build[name][1] == []  # build_fmu's own validation
    assert validate_fmu(str(built_fmus[name])) == []


def test_fmpy_validate_command_line(built_fmus):
    """`fmpy validate` (the CLI an importer runs) exits 0 on every FMU."""
    for name in NAMES:
        res = subprocess.run([sys.executable, "-m", "fmpy.cli", "validate", str(built_fmus[name])],
                             capture_output=True, text=True)
        assert res.returncode == 0, res.stdout + res.stderr
        assert "problem" not in (res.stdout + res.stderr).lower() or "no problems" in res.stdout.lower()


def test_build_twice_gives_identical_bytes(built_fmus, tmp_path):
    again = build_fmu.build(out=tmp_path, quiet=True, do_validate=False, extra=[FIXTURE])
    for name in ALL:
        assert again[name][0].read_bytes() == built_fmus[name].read_bytes(), name


@pytest.mark.parametrize("name", ALL)
def test_model_description_is_complete(built_fmus, name):
    """Units defined, outputs and initial unknowns listed, GUID/date fixed, self-contained."""
    md = _md(built_fmus[name])
    assert md.generationDateAndTime == build_fmu.GENERATION_DATE
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    defined = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        assert v.description, f"{v.name} has no description"
        if v.type == "Real" and v.causality != "local":
            assert v.unit in defined, f"{v.name}: unit {v.unit!r} not defined"
    assert {u.variable.name for u in md.outputs} == {v.name for v in _outputs(md)}
    with zipfile.ZipFile(built_fmus[name]) as zf:
        names = zf.namelist()
        assert names[0] == "modelDescription.xml" and names[1:] == sorted(names[1:])
        assert all(i.date_time == build_fmu.ZIP_DATE for i in zf.infolist())
        assert "resources/models/__init__.py" in names
        assert "resources/fmu_src/fmubase.py" in names
        assert "documentation/requirements.txt" in names
        assert f"binaries/linux64/{name}.so" in names and "binaries/linux64/pythonfmu-export.so" in names
        assert "numpy" in zf.read("documentation/requirements.txt").decode()


def test_guid_depends_on_the_sources(built_fmus, tmp_path):
    """Changing one byte of a shipped source changes the GUID (it is a content hash)."""
    src = HERE / "imhyd_test_accumulator.py"
    changed = tmp_path / "src" / "imhyd_test_accumulator.py"
    changed.parent.mkdir()
    changed.write_text(src.read_text() + "\n# changed\n")
    res = build_fmu.build(names=[], out=tmp_path / "out", quiet=True, do_validate=False, extra=[changed])
    assert _md(res["Accumulator"][0]).guid != _md(built_fmus["Accumulator"]).guid


# ------------------------------------------------------------- simulation
@pytest.mark.parametrize("name", ALL)
def test_simulates_alone_with_fmpy(built_fmus, name):
    from fmpy import simulate_fmu
    res = simulate_fmu(str(built_fmus[name]), stop_time=1.0, output_interval=0.01)
    assert len(res) == 101
    for col in res.dtype.names:
        assert np.all(np.isfinite(res[col].astype(float))), col


def test_dutycycle_fmu_equals_models_code(built_fmus):
    from fmpy import simulate_fmu
    from models.dutycycle import DutyCycle
    table = "0 0 0 0; 0.3 0.05 100 -2; 0.5 -0.08 250 3; 0.9 0 -40 0"
    res = simulate_fmu(str(built_fmus["DutyCycle"]), stop_time=1.2, output_interval=0.01,
                       start_values={"table": table})
    ref = DutyCycle.from_text(table)
    for row in res:
        v, F, M = ref.at(row["time"])
        np.testing.assert_allclose([row["v_cmd"], row["F_ext"], row["M_ext"]], [v, F, M],
                                   rtol=1e-9, atol=1e-12)


def test_accumulator_fmu_with_input(built_fmus):
    """simulate_fmu with an input signal; the fixture's exact discrete answer."""
    from fmpy import simulate_fmu
    dt = 0.01
    sig = np.array([(0.0, 0.5), (2.0, 0.5)], dtype=[("time", float), ("u", float)])
    res = simulate_fmu(str(built_fmus["Accumulator"]), stop_time=1.0, output_interval=dt, input=sig,
                       start_values={"gain": 3.0})
    k = np.arange(len(res))
    np.testing.assert_allclose(res["y"], 3.0 * 0.5 * dt * k + 1e-3 * k, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("name", ALL)
def test_two_instances_are_independent(built_fmus, name):
    """Instance B, stepped in between with another step size, does not disturb instance A."""
    md, a, d = _slave(built_fmus[name], "A")
    outs = _outputs(md)
    _init(a, md=md)
    alone = _run(a, outs, 0.0, 40, 0.025, md)
    a.terminate(); a.freeInstance()
    assert _moving(alone) >= 2, f"{name}: outputs must move in this window"

    _, a, _ = _slave(built_fmus[name], "A", d)
    _, b, _ = _slave(built_fmus[name], "B", d)
    _init(a, md=md); _init(b)  # B at its default inputs: a different trajectory
    t, rows = 0.0, []
    for _ in range(40):
        b.doStep(currentCommunicationPoint=2 * t, communicationStepSize=0.05)
        _drive(md, a, t)
        a.doStep(currentCommunicationPoint=t, communicationStepSize=0.025)
        t += 0.025
        rows.append(_read(a, outs))
    for s in (a, b):
        s.terminate(); s.freeInstance()
    np.testing.assert_array_equal(np.array(rows), alone)


def test_all_fmus_together_in_one_process(built_fmus):
    """Every FMU instantiated in one process gives the same results as alone."""
    alone, slaves = {}, {}
    for name in ALL:
        md, s, d = _slave(built_fmus[name], name)
        _init(s, md=md)
        alone[name] = _run(s, _outputs(md), 0.0, 20, 0.05, md)
        s.terminate(); s.freeInstance()
        assert _moving(alone[name]) >= 2, name
        _, s2, _ = _slave(built_fmus[name], name + "_2", d)
        slaves[name] = (md, s2)
    for md, s in slaves.values():
        _init(s, md=md)
    together = {n: [] for n in ALL}
    t = 0.0
    for _ in range(20):
        for name, (md, s) in slaves.items():
            _drive(md, s, t)
            s.doStep(currentCommunicationPoint=t, communicationStepSize=0.05)
            together[name].append(_read(s, _outputs(md)))
        t += 0.05
    for name, (md, s) in slaves.items():
        s.terminate(); s.freeInstance()
        np.testing.assert_array_equal(np.array(together[name]), alone[name], err_msg=name)


@pytest.mark.parametrize("name", ALL)
def test_fmu_state_round_trip(built_fmus, name):
    """run to t1, save, run to t2, restore, run to t2 again: identical; also serialized."""
    md, s, _ = _slave(built_fmus[name])
    outs = _outputs(md)
    _init(s, md=md)
    _run(s, outs, 0.0, 10, 0.03, md)
    t1 = 10 * 0.03
    state = s.getFMUstate()
    first = _run(s, outs, t1, 15, 0.03, md)
    assert _moving(first) >= 2, f"{name}: outputs must move after the saved state"
    s.setFMUstate(state)
    second = _run(s, outs, t1, 15, 0.03, md)
    np.testing.assert_array_equal(first, second)
    blob = s.serializeFMUstate(state)
    s.freeFMUstate(state)
    state2 = s.deSerializeFMUstate(blob)
    s.setFMUstate(state2)
    third = _run(s, outs, t1, 15, 0.03, md)
    np.testing.assert_array_equal(first, third)
    s.freeFMUstate(state2)
    s.terminate(); s.freeInstance()


def test_fmu_state_includes_hidden_model_memory(built_fmus):
    """The Accumulator's integral lives only in its model's state array: restoring it matters."""
    md, s, _ = _slave(built_fmus["Accumulator"])
    outs = _outputs(md)
    _init(s)
    _run(s, outs, 0.0, 5, 0.1)
    state = s.getFMUstate()
    a = _run(s, outs, 0.5, 5, 0.1)
    s.setFMUstate(state)
    b = _run(s, outs, 0.5, 5, 0.1)
    np.testing.assert_array_equal(a, b)
    # without the hidden memory the continuation would restart the integral at 0
    assert b[0][0] == pytest.approx(2.0 * 1.0 * 0.6 + 6e-3, rel=1e-12)
    s.freeFMUstate(state)
    s.terminate(); s.freeInstance()


@pytest.mark.parametrize("name", ALL)
def test_reset_restores_everything(built_fmus, name):
    md, s, _ = _slave(built_fmus[name])
    outs = _outputs(md)
    _init(s, md=md)
    first = _run(s, outs, 0.0, 12, 0.05, md)
    assert _moving(first) >= 2, name
    s.reset()
    s.setupExperiment(startTime=0.0)
    _drive(md, s)  # reset restores the defaults: drive again, the same way
    s.enterInitializationMode()
    s.exitInitializationMode()
    again = _run(s, outs, 0.0, 12, 0.05, md)
    np.testing.assert_array_equal(first, again)
    s.terminate(); s.freeInstance()


# ---------------------------------------------------------------- bad input
def _instantiate_with_logger(path):
    """Instantiate through fmpy's ctypes logger so that the messages can be inspected."""
    return instantiate_with_logger(path, "x")


def _vr(md, name):
    return next(v.valueReference for v in md.modelVariables if v.name == name)


def test_parameter_error_gives_fmi2error_naming_the_parameter(built_fmus):
    from fmpy.fmi1 import FMICallException
    md, s, messages = _instantiate_with_logger(built_fmus["DutyCycle"])
    s.setString([_vr(md, "table")], ["0 0 0; 0 1 2"])
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    with pytest.raises(FMICallException) as exc:
        s.exitInitializationMode()
    assert exc.value.status == 3  # fmi2Error, not fmi2Fatal
    assert any(st == 3 and "table" in m for st, m in messages), messages
    s.freeInstance()

    md, s, messages = _instantiate_with_logger(built_fmus["Accumulator"])
    s.setReal([_vr(md, "gain")], [-1.0])
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    with pytest.raises(FMICallException) as exc:
        s.exitInitializationMode()
    assert exc.value.status == 3
    assert any(st == 3 and "gain" in m and "-1" in m for st, m in messages), messages
    s.freeInstance()


def test_nan_input_discards_the_step_with_a_message(built_fmus):
    from fmpy.fmi1 import FMICallException
    md, s, messages = initialized_with_logger(built_fmus["Accumulator"], "x")
    s.doStep(0.0, 0.1)
    y1 = s.getReal([_vr(md, "y")])[0]
    s.setReal([_vr(md, "u")], [math.nan])
    with pytest.raises(FMICallException) as exc:
        s.doStep(0.1, 0.1)
    assert exc.value.status == 2  # fmi2Discard
    assert any(st == 2 and "u" in m and "nan" in m for st, m in messages), messages
    # the instance survives: outputs unchanged, a good input steps again
    assert s.getReal([_vr(md, "y")])[0] == y1
    s.setReal([_vr(md, "u")], [1.0])
    s.doStep(0.1, 0.1)
    s.terminate()
    s.freeInstance()


def test_bad_value_reference_is_an_error_not_a_crash(built_fmus):
    from fmpy.fmi1 import FMICallException
    md, s, messages = _instantiate_with_logger(built_fmus["Accumulator"])
    with pytest.raises(FMICallException) as exc:
        s.getReal([999])
    assert exc.value.status == 3
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.doStep(0.0, 0.1)   # still usable
    s.terminate()
    s.freeInstance()


# ------------------------------------------------------------- 1000 cycles
CYCLES = r"""
import resource, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

def rss_mb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20

path = sys.argv[1]
md = read_model_description(path)
d = extract(path)
rss = {}
for i in range(1000):
    s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="c%d" % i)
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.doStep(0.0, 0.01)
    s.terminate()
    s.freeInstance()
    if i + 1 in (100, 1000):
        rss[i + 1] = rss_mb()
print("RSS_MB", rss[100], rss[1000])
"""


@pytest.mark.slow
def test_1000_instantiate_free_cycles(built_fmus, tmp_path):
    script = tmp_path / "cycles.py"
    script.write_text(CYCLES)
    res = subprocess.run([sys.executable, str(script), str(built_fmus["Accumulator"])],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    line = next(ln for ln in res.stdout.splitlines() if ln.startswith("RSS_MB"))
    r100, r1000 = map(float, line.split()[1:])
    assert r1000 - r100 < 5.0, f"memory grew {r1000 - r100:.1f} MB from cycle 100 to 1000"
