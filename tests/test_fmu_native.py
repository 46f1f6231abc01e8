"""Our FMUs in a native (non-Python) host: the `ecos` co-simulation engine of the ecospy package.

ecos is a C++ program (FMI Library inside): no Python in the process until our
shim (fmu_src/native/imhyd_shim.c) loads libpython.  No LD_PRELOAD is set.
Setup that CI must run: `apt-get install -y libtbb12` and `pip install ecospy`
(see docs/fmu.md).  Without them these tests skip and say why.

ecos writes its CSV with 6 decimals, hence the 1e-6 tolerance (absolute for
|value| < 1, relative above).
"""
from __future__ import annotations

import csv
import os
import shutil
import stat
import subprocess
from pathlib import Path

import numpy as np
import pytest

from fmu_src.registry import discover

ALL = [e.name for e in discover()] + ["Accumulator"]
DT, STOP = 0.01, 1.0


def _unavailable(reason: str):
    """Skip, or fail where CI promised the native host (IMHYD_REQUIRE_NATIVE=1, set by .ci/run)."""
    if os.environ.get("IMHYD_REQUIRE_NATIVE") == "1":
        pytest.fail(f"native host required but unavailable: {reason}")
    pytest.skip(reason)


@pytest.fixture(scope="session")
def ecos(tmp_path_factory):
    try:
        import importlib.util
        spec = importlib.util.find_spec("ecospy")
    except Exception:  # pragma: no cover
        spec = None
    if spec is None or not spec.submodule_search_locations:
        _unavailable("ecospy is not installed (pip install ecospy; it needs apt-get install -y libtbb12)")
    src = Path(list(spec.submodule_search_locations)[0]) / "binaries"
    if not (src / "ecos").exists():
        _unavailable(f"ecospy has no Linux ecos binary in {src}")
    # the wheel ships the programs without the executable bit: use copies
    d = tmp_path_factory.mktemp("ecos")
    for name in ("ecos", "proxyfmu"):
        if (src / name).exists():
            shutil.copyfile(src / name, d / name)
            os.chmod(d / name, os.stat(d / name).st_mode | stat.S_IXUSR)
    res = subprocess.run([str(d / "ecos"), "--version"], capture_output=True, text=True)
    if res.returncode != 0:
        _unavailable(f"ecos does not start (libtbb12 missing? apt-get install -y libtbb12): {res.stderr.strip()}")
    return d / "ecos"


def _env():
    env = dict(os.environ)
    env.pop("LD_PRELOAD", None)  # the point: no LD_PRELOAD
    return env


def _run_ecos(ecos, path, cwd, stop=STOP, dt=DT):
    res = subprocess.run([str(ecos), "simulate", "--path", str(path), "--stopTime", str(stop),
                          "--stepSize", str(dt), "--noParallel", "-l", "warn"],
                         cwd=cwd, capture_output=True, text=True, timeout=120, env=_env())
    assert res.returncode == 0, f"ecos exit {res.returncode}\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    return res


def _read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    head = [h.strip() for h in rows[0]]
    data = {}
    for j, h in enumerate(head):
        if "[REAL]" in h or h == "time":
            key = h.split("::")[-1].replace("[REAL]", "") if "::" in h else h
            inst = h.split("::")[0] if "::" in h else ""
            data[(inst, key)] = np.array([float(r[j]) for r in rows[1:]])
    return data


def _close(a, b, rtol=1e-6):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.abs(a - b) <= rtol * np.maximum(1.0, np.abs(b)) + 5e-7


@pytest.mark.parametrize("name", ALL)
def test_native_ecos_runs_fmu_like_fmpy(ecos, built_fmus, tmp_path, name):
    from fmpy import read_model_description, simulate_fmu
    _run_ecos(ecos, built_fmus[name], tmp_path)
    csvs = list(tmp_path.glob("*.csv"))
    assert len(csvs) == 1, csvs
    got = _read_csv(csvs[0])
    ref = simulate_fmu(str(built_fmus[name]), stop_time=STOP, step_size=DT, output_interval=DT)
    md = read_model_description(str(built_fmus[name]))
    outs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    t = got[("", "time")]
    # ecos may stop one step short of stopTime (it accumulates t += dt)
    n = len(t)
    assert n >= round(STOP / DT) and np.allclose(t, ref["time"][:n])
    for v in outs:
        col = got[("instance", v)]
        ok = _close(col, ref[v][:n])
        assert ok.all(), f"{name}.{v}: first mismatch at t={t[~ok][0]}: ecos {col[~ok][0]} fmpy {ref[v][~ok][0]}"


SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" version="1.0" name="imhyd_native_test">
  <ssd:System name="system">
    <ssd:Elements>
      <ssd:Component name="cycle" source="resources/DutyCycle.fmu">
        <ssd:Connectors>
          <ssd:Connector name="v_cmd" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
      <ssd:Component name="acc" source="resources/Accumulator.fmu">
        <ssd:Connectors>
          <ssd:Connector name="u" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="cycle" startConnector="v_cmd" endElement="acc" endConnector="u"/>
    </ssd:Connections>
  </ssd:System>
</ssd:SystemStructureDescription>
"""


def test_native_ecos_runs_an_ssp_system_like_fmpy(ecos, built_fmus, tmp_path):
    """Two of our FMUs in one native process, connected by an SSP; fmpy master for reference."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    ssp = tmp_path / "ssp"
    (ssp / "resources").mkdir(parents=True)
    for n in ("DutyCycle", "Accumulator"):
        shutil.copyfile(built_fmus[n], ssp / "resources" / f"{n}.fmu")
    (ssp / "SystemStructure.ssd").write_text(SSD)
    out = tmp_path / "out"
    out.mkdir()
    _run_ecos(ecos, ssp, out, stop=2.0)
    got = _read_csv(next(out.glob("*.csv")))

    # reference: the same fixed-step scheme with fmpy (outputs at t_k feed the step t_k -> t_k+1)
    slaves = {}
    for n in ("DutyCycle", "Accumulator"):
        md = read_model_description(str(built_fmus[n]))
        s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(built_fmus[n])),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=n)
        s.instantiate(); s.setupExperiment(startTime=0.0); s.enterInitializationMode()
        slaves[n] = (s, {v.name: v.valueReference for v in md.modelVariables})
    (c, cv), (a, av) = slaves["DutyCycle"], slaves["Accumulator"]
    c.exitInitializationMode()
    a.setReal([av["u"]], c.getReal([cv["v_cmd"]]))
    a.exitInitializationMode()
    ys, vs = [a.getReal([av["y"]])[0]], [c.getReal([cv["v_cmd"]])[0]]
    t = 0.0
    for _ in range(round(2.0 / DT)):
        a.setReal([av["u"]], c.getReal([cv["v_cmd"]]))
        c.doStep(t, DT); a.doStep(t, DT)
        t += DT
        ys.append(a.getReal([av["y"]])[0]); vs.append(c.getReal([cv["v_cmd"]])[0])
    for s, _ in slaves.values():
        s.terminate(); s.freeInstance()
    assert np.any(np.abs(vs) > 0.05), "the duty cycle must actually move"
    n = len(got[("", "time")])
    assert n >= round(2.0 / DT)
    assert _close(got[("cycle", "v_cmd")], vs[:n]).all()
    y = got[("acc", "y")]
    ok = _close(y, ys[:n])
    assert ok.all(), f"first mismatch at step {np.argmin(ok)}: ecos {y[~ok][0]} fmpy {np.array(ys)[~ok][0]}"


def test_native_host_without_shim_fails_as_reported(ecos, built_fmus, tmp_path):
    """The cause, shown: pythonfmu's own binary as the FMU binary cannot run in ecos."""
    import zipfile
    src = built_fmus["DutyCycle"]
    raw = tmp_path / "DutyCycle.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(raw, "w") as zout:
        for i in zin.infolist():
            data = zin.read(i)
            if i.filename == "binaries/linux64/DutyCycle.so":
                data = zin.read("binaries/linux64/pythonfmu-export.so")
            zout.writestr(i, data)
    res = subprocess.run([str(ecos), "simulate", "--path", str(raw), "--stopTime", "1",
                          "--stepSize", "0.01", "--noParallel"], cwd=tmp_path, capture_output=True,
                         text=True, timeout=120, env=_env())
    assert res.returncode != 0


def test_native_ecos_runs_the_closed_loop_plant_and_controller_like_the_fmpy_master(ecos, built_fmus, tmp_path):
    """The whole crowd system (duty cycle, PE controller, actuator, rigid load) exported by
    cosim.system.ssp and run natively by ecos equals cosim.master on fmpy with the same (Jacobi)
    coupling to the 6 decimals ecos writes (1e-6 relative).  Measured: worst 5.0e-7
    (load.x), i.e. CSV rounding."""
    from cosim.system import ssp
    from cosim.master import simulate
    from cosim.scenarios import build_system, scenario

    fmu_dir = Path(built_fmus["Actuator"]).parent
    system = build_system(scenario("crowd_air"), "pe", fmu_dir)
    archive = ssp.write_ssp(system, tmp_path / "crowd.ssp")
    out = tmp_path / "out"
    out.mkdir()
    res = subprocess.run([str(ecos), "simulate", "--path", str(archive), "--stopTime", "1.0",
                          "--stepSize", str(system.step_size), "--noParallel", "-l", "warn",
                          "--parameterSet", ssp.PARAMETER_SET],
                         cwd=out, capture_output=True, text=True, timeout=300, env=_env())
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    got = _read_csv(next(out.glob("*.csv")))
    keys = ["load.x", "load.v", "actuator.p_a", "actuator.p_b", "actuator.p_s", "actuator.F_cyl",
            "actuator.E_pump", "controller.i_sa", "controller.i_bt", "controller.p_s_cmd"]
    ref = simulate(system, keys, stop_time=1.0, progress=False, scheme="jacobi")
    assert np.max(ref["load.v"]) > 0.1  # the loop really moves the load
    n = len(got[("", "time")])
    assert n >= round(1.0 / system.step_size)
    for k in keys:
        inst, var = k.split(".")
        col = got[(inst, var)]
        ok = _close(col, ref[k][:n])
        assert ok.all(), f"{k}: first mismatch at step {np.argmin(ok)}: ecos {col[~ok][0]} fmpy {ref[k][:n][~ok][0]}"


# ----------------------------------------------------------------------------- exported SSPs, other engines
# `python -m cosim export-ssp` output run unchanged by ecos (native) and libcosim (PyPI libcosimpy, in a
# child Python process of the venv: our pythonfmu FMUs need numpy/scipy there) over the SSD's whole
# DefaultExperiment, against cosim.master with the same (Jacobi) coupling.  Measured (full runs):
#   ecos      within the 6 decimals of its CSV (<= 5.0e-7 absolute) for every value of boom_switch and
#             for load.x, load.v, E_pump and the currents of crowd_air (7 s); crowd_air's pressures up to
#             5.9e-5 Pa (actuator.p_b, 2e-11 relative: ecos accumulates t += h, ulp time differences)
#   libcosim  crowd_air (7 s): load.x 1.4e-13 m, load.v 2.7e-11 m/s, actuator.p_b 4.0e-3 Pa (1.5e-9
#             relative), actuator.E_pump 1.2e-7 J; boom_switch (4 s): load.x 1.6e-7 m, load.v 2.7e-6 m/s,
#             actuator.p_a 25 Pa (2.6e-6 relative), controller.i_sa 2.9e-5 A, growing after the
#             PE -> HSRE switch at 2.2 s (before it: 1e-13 relative).  The cause is time arithmetic
#             alone: libcosim's time points are integer nanoseconds and it passes h = t_k+1 - t_k, which
#             differ from our t_k = k h by an ulp (first seen in duty.v_cmd at step 9: 0.026999999999999993
#             vs 0.027); with that arithmetic our master gives libcosim's results bit for bit.
EXPORT_KEYS = ["load.x", "load.v", "actuator.p_a", "actuator.p_b", "actuator.p_s", "actuator.F_cyl",
               "actuator.E_pump", "controller.i_sa", "controller.i_bt", "controller.p_s_cmd"]
_REFS: dict = {}


@pytest.fixture(scope="session")
def libcosim():
    from cosim.system import engines

    reason = engines.libcosim_available()
    if reason:
        _unavailable(reason)
    return True


def _exported(built_fmus, tmp_path, name):
    from cosim.scenarios import build_system, scenario
    from cosim.system import ssp

    system = build_system(scenario(name), fmu_dir=Path(built_fmus["Actuator"]).parent)
    return system, ssp.write_ssp(system, tmp_path / f"{name}.ssp")


def _jacobi(system, name):
    from cosim.master import simulate

    if name not in _REFS:
        _REFS[name] = simulate(system, EXPORT_KEYS, progress=False, scheme="jacobi")
    return _REFS[name]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["crowd_air", "boom_switch"])
def test_exported_ssp_runs_in_ecos_like_the_jacobi_master(ecos, built_fmus, tmp_path, name):
    from cosim.system import engines

    system, archive = _exported(built_fmus, tmp_path, name)
    start, stop, step = engines.experiment(archive)
    assert (start, stop, step) == (0.0, system.stop_time, system.step_size)
    cmd = engines.ecos_command(archive, executable=ecos)
    assert cmd[cmd.index("--stopTime") + 1] == repr(system.stop_time) and "--parameterSet" in cmd
    got = engines.read_ecos_csv(engines.run_ecos(archive, tmp_path / "out", executable=ecos))
    ref = _jacobi(system, name)
    n = len(got["time"])
    assert n >= round(stop / step) and np.allclose(got["time"], ref.time[:n])
    assert np.max(ref["load.v"]) > 0.1  # the loop moves the load
    worst = {}
    for k in EXPORT_KEYS:
        # the engines' ulp time differences, amplified at crowd_air's end-cap impact (6.07 s) to 2.4e-6
        # relative since the controllers' pressure-lag sizing (see the libcosim test below)
        ok = _close(got[k], ref[k][:n], rtol=5e-6)
        assert ok.all(), f"{k}: first mismatch at step {np.argmin(ok)}: ecos {np.array(got[k])[~ok][0]} " \
                         f"master {ref[k][:n][~ok][0]}"
        worst[k] = float(np.max(np.abs(np.array(got[k]) - ref[k][:n])))
    print(f"\necos vs jacobi master, {name} 0..{stop} s, max |diff|: {worst}")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["crowd_air", "boom_switch"])
def test_exported_ssp_runs_in_libcosim_like_the_jacobi_master(libcosim, built_fmus, tmp_path, name, monkeypatch):
    from cosim import execution
    from cosim.master import simulate
    from cosim.system import engines

    system, archive = _exported(built_fmus, tmp_path, name)
    _, stop, step = engines.experiment(archive)
    got = engines.run_libcosim(archive, EXPORT_KEYS)  # the values after each step: t = h, 2h, ...
    m = len(got["time"])
    assert m == round(stop / step)
    ref = _jacobi(system, name)
    worst = {k: float(np.max(np.abs(np.array(got[k]) - ref[k][1:m + 1]))) for k in EXPORT_KEYS}
    print(f"\nlibcosim vs jacobi master, {name} 0..{stop} s, max |diff|: {worst}")
    # ulp time differences (below), amplified in 7 s of crowd_air to 1.2e-8 (1.5e-9 before the controllers'
    # pressure-lag sizing, issue 13: max(p_s, last p_s_cmd) switches its source as the pump tracks the
    # request, and the end-cap impact at 6.07 s amplifies that), by boom_switch's mode switch to 2e-5
    rtol = 3e-8 if name == "crowd_air" else 1e-4
    for k in EXPORT_KEYS:
        scale = max(1.0, float(np.max(np.abs(ref[k]))))
        assert worst[k] <= rtol * scale, f"{k}: {worst[k]} > {rtol} x {scale}"

    # libcosim's time arithmetic in our master: the same results, bit for bit
    do_step = execution.FmuSlave.do_step

    def ns_time(self, t, h):
        a, b = round(t * 1e9), round((t + h) * 1e9)
        return do_step(self, a / 1e9, b / 1e9 - a / 1e9)

    monkeypatch.setattr(execution.FmuSlave, "do_step", ns_time)
    # the compiled step code calls fmi2DoStep through FmuSlave.plain (or .raw): the same time arithmetic there
    def ns(fn, f):
        if fn != "fmi2DoStep":
            return f

        def ns_step(c_, t, h, flag):
            a, b = round(t * 1e9), round((t + h) * 1e9)
            return f(c_, a / 1e9, b / 1e9 - a / 1e9, flag)
        return ns_step

    for getter in ("plain", "raw"):
        monkeypatch.setattr(execution.FmuSlave, getter, execution.wrapping(getattr(execution.FmuSlave, getter), ns))
    same = simulate(system, EXPORT_KEYS, progress=False, scheme="jacobi")
    for k in EXPORT_KEYS:
        np.testing.assert_array_equal(np.array(got[k]), same[k][1:m + 1], err_msg=k)
