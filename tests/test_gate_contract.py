"""The controller contract, checked for vendor FMUs as they come (cosim/gate/contract.py, cosim/gate/check.py).

Vendor FMUs are the C controller of fmu_src/templates/controller_c in its test
variants (tests/cfmu) and the Python template; each variant gets its own
outcome from check_contract, ``python -m cosim check-controller`` and
``cosim.runs.run``.  The "segfault" and "hang" variants are only built here
(running them would kill or hang pytest: the process-isolation tests run them).
"""
from __future__ import annotations

import re
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest
from cfmu import TEMPLATE, VARIANTS, build_c_controller, model_description, template_build

from cosim.cli import main as cli
from cosim.errors import EXIT_UNUSABLE, ContractError, InputError, MissingFMUError, exit_code_of
from cosim.gate import contract as gc
from cosim.gate.check import check_controller
from cosim.runs import run

ROOT = Path(__file__).resolve().parents[1]
PY_TEMPLATE = ROOT / "fmu_src" / "templates" / "controller_py" / "vendor_pe_controller.py"
#: our controller FMUs and the scenario each one is checked on (PLSRR only retracts)
OURS = {"ControllerPE": "crowd_air", "ControllerDiscreteRT": "crowd_air", "ControllerPositionSwitch": "crowd_air",
        "ControllerLoadSwitch": "crowd_air",
        "ControllerCh9Interp": "crowd_air", "ControllerPLSRE": "crowd_air", "ControllerPHSRE": "crowd_air",
        "ControllerPLSRR": "crowd_retract", "ControllerPCLS": "crowd_air"}


@pytest.fixture(scope="module")
def cfmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("cfmu")
    return {v: build_c_controller(d, v) for v in VARIANTS}


def _with_description(tmp_path, fmu: Path, xml: bytes, name: str) -> Path:
    """A copy of ``fmu`` with another modelDescription.xml (the binary unchanged)."""
    out = tmp_path / f"{name}.fmu"
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w") as dst:
        for info in src.infolist():
            dst.writestr(info, xml if info.filename == "modelDescription.xml" else src.read(info))
    return out


def _edited(edit) -> bytes:
    root = ET.fromstring(model_description("ok"))
    edit({sv.get("name"): sv for sv in root.find("ModelVariables")}, root)
    return ET.tostring(root, encoding="utf-8")


def _codes(problems):
    return {(p.code, p.variable) for p in problems}


# ----------------------------------------------------------------------------- the contract as data
def test_contract_table_is_the_docs_table():
    from test_fmu_controllers import contract_from_doc

    mine = {(v.name, v.causality, v.type, v.unit) for v in gc.VARIABLES if v.causality in ("input", "output")}
    assert mine == contract_from_doc()
    assert gc.CONTRACT_VERSION == 2 and sorted(gc.CHANGELOG) == [0, 1, 2]
    assert all(v.since in gc.CHANGELOG for v in gc.VARIABLES)
    assert gc.PARAMETERS == ("sample_time", "machine")
    assert all(v.optional for v in gc.VARIABLES if v.causality == "parameter")
    assert {v.name: v.since for v in gc.VARIABLES if v.since} == {"p_r_cmd": 2, "fault": 1, "machine": 1}
    doc = (ROOT / "docs" / "interfaces.md").read_text()
    changes = doc[doc.index("### Changes"):]
    for k in gc.CHANGELOG:
        assert f"**Version {k}**" in changes, k
    assert "**refused**" in changes
    section = doc[doc.index("## Controller FMUs"):doc.index("### Changes")]
    assert section.count("optional for a vendor FMU") == 2 and "Optional parameters" in section
    # the contract keeps its own text of the mode numbers (the gate loads without the models'
    # compiled packages, 0.26 s of imports); it must say what models.modes.core.Mode says
    from models.modes.core import mode_legend

    assert {v.name: v.meaning for v in gc.VARIABLES}["mode"] == mode_legend()


def test_every_variant_builds_and_ok_passes_fmpy_validation(cfmus):
    from fmpy.validation import validate_fmu

    for v, path in cfmus.items():
        assert path.is_file() and path.name == f"ControllerC_{v}.fmu"
        with zipfile.ZipFile(path) as zf:
            libs = [n for n in zf.namelist() if n.endswith(".so")]
        assert libs == [f"binaries/{'x86_64-linux' if v == 'fmi3' else 'linux64'}/ControllerCTemplate.so"], v
    assert validate_fmu(str(cfmus["ok"])) == []
    # the crash / hang variants: a valid contract (they only fail when run, in another process)
    assert gc.check_contract(cfmus["segfault"]) == [] and gc.check_contract(cfmus["hang"]) == []


def test_c_template_guid_and_start_values_agree_with_the_binary(cfmus):
    from cosim.execution import Execution
    from cosim.system import Component, System

    src = (TEMPLATE / "controller.c").read_text()
    root = ET.fromstring((TEMPLATE / "modelDescription.xml").read_bytes())
    assert re.search(r'#define CTRL_GUID "([^"]+)"', src).group(1) == root.get("guid")
    starts = {sv.get("name"): float(sv[0].get("start")) for sv in root.find("ModelVariables")
              if sv[0].get("start") is not None}
    system = System("t", (Component("c", cfmus["ok"], {}),), ())
    with Execution(system, stop_time=1.0, fmu_dir=None) as ex:
        assert {k: ex.slaves["c"].get_value(k) for k in starts} == starts


# ----------------------------------------------------------------------------- check_contract per variant
def test_ok_satisfies_the_contract_and_has_no_machine(cfmus):
    assert gc.check_contract(cfmus["ok"]) == []
    params, notes = gc.controller_parameters(cfmus["ok"], {"machine": "backhoe_crowd", "sample_time": 0.01})
    assert params == {"sample_time": 0.01}
    assert len(notes) == 1 and "'machine'" in notes[0] and str(cfmus["ok"]) in notes[0]


def test_bar_is_refused_naming_p_s_cmd_bar_and_pa(cfmus):
    problems = gc.check_contract(cfmus["bar"])
    assert _codes(problems) == {("unit", "p_s_cmd")}
    msg = str(problems[0])
    assert msg.startswith("p_s_cmd:") and "'bar'" in msg and "'Pa'" in msg and "100000" in msg


def test_fmi3_is_refused_in_one_line(cfmus):
    problems = gc.check_contract(cfmus["fmi3"])
    assert len(problems) == 1 and problems[0].code == "fmi-version"
    assert "FMI 3.0" in problems[0].message and "FMI 2.0 co-simulation" in problems[0].message
    assert "\n" not in problems[0].message


def test_v1_lists_everything_it_lacks_and_points_at_the_change_log(cfmus):
    problems = gc.check_contract(cfmus["v1"])
    assert _codes(problems) == {("missing", "p_r_cmd"), ("missing", "fault"), ("old-contract", "")}
    old = next(p for p in problems if p.code == "old-contract")
    assert "p_r_cmd" in old.message and "fault" in old.message and "docs/interfaces.md" in old.message
    assert "added in contract v2" in str(next(p for p in problems if p.variable == "p_r_cmd"))


def test_no_sample_time_is_accepted_with_notes(cfmus):
    assert gc.check_contract(cfmus["no_sample_time"]) == []
    params, notes = gc.controller_parameters(cfmus["no_sample_time"], {"machine": "m", "sample_time": 0.02})
    assert params == {} and len(notes) == 2
    assert any("'sample_time'" in n for n in notes) and any("'machine'" in n for n in notes)


def test_a_tuning_parameter_the_fmu_lacks_is_an_input_error_listing_its_parameters(cfmus):
    with pytest.raises(InputError) as e:
        gc.controller_parameters(cfmus["ok"], {"machine": "m", "switch_load": 1.0})
    assert "'switch_load'" in str(e.value) and "v_full" in str(e.value) and str(cfmus["ok"]) in str(e.value)
    params, _ = gc.controller_parameters(cfmus["ok"], {"v_full": 0.4})
    assert params == {"v_full": 0.4}


def test_every_offending_variable_is_named_with_both_sides(cfmus, tmp_path):
    def edit(v, root):
        v["mode"].remove(v["mode"][0])
        ET.SubElement(v["mode"], "Real")  # Integer -> Real
        v["p_a"].set("causality", "parameter")
        v["p_a"].set("variability", "fixed")
        v["i_sa"].set("variability", "constant")
        v["x"][0].attrib.pop("unit")  # no unit
        v["p_b"][0].set("unit", "N/m2")  # another name for Pa (BaseUnit below): accepted
        ET.SubElement(ET.SubElement(root.find("UnitDefinitions"), "Unit", {"name": "N/m2"}), "BaseUnit",
                      {"kg": "1", "m": "-1", "s": "-2"})
        v["v"][0].set("unit", "mm/s")  # no BaseUnit: only the name can be compared
        ET.SubElement(root.find("UnitDefinitions"), "Unit", {"name": "mm/s"})

    fmu = _with_description(tmp_path, cfmus["ok"], _edited(edit), "many")
    problems = gc.check_contract(fmu)
    assert _codes(problems) == {("type", "mode"), ("causality", "p_a"), ("variability", "p_a"),
                                ("variability", "i_sa"), ("unit", "x"), ("unit", "v")}
    text = {p.variable + "." + p.code: p.message for p in problems}
    assert "declared Real, contract Integer" in text["mode.type"]
    assert "declared 'parameter', contract 'input'" in text["p_a.causality"]
    assert "declared 'constant'" in text["i_sa.variability"]
    assert "declared none, contract 'm'" in text["x.unit"]
    assert "declared 'mm/s'" in text["v.unit"] and "'m/s'" in text["v.unit"]
    with pytest.raises(ContractError) as e:
        gc.vendor_controller(fmu, {})
    assert exit_code_of(e.value) == EXIT_UNUSABLE and len(e.value.problems) == 6
    assert str(fmu) in str(e.value) and all(p.variable in str(e.value) for p in problems)


def test_an_extra_input_is_refused_an_extra_output_is_not(cfmus, tmp_path):
    def edit(v, root):
        mv = root.find("ModelVariables")
        sv = ET.SubElement(mv, "ScalarVariable", {"name": "T_oil", "valueReference": "90", "causality": "input",
                                                  "variability": "continuous"})
        ET.SubElement(sv, "Real", {"start": "40"})

    problems = gc.check_contract(_with_description(tmp_path, cfmus["ok"], _edited(edit), "extra"))
    assert _codes(problems) == {("unexpected-input", "T_oil")}


FMI1 = b"""<?xml version="1.0"?>
<fmiModelDescription fmiVersion="1.0" modelName="Old" modelIdentifier="Old" guid="{x}" numberOfContinuousStates="0"
  numberOfEventIndicators="0"><ModelVariables/><Implementation><CoSimulation_StandAlone>
  <Capabilities/></CoSimulation_StandAlone></Implementation></fmiModelDescription>"""


@pytest.mark.parametrize("what", ["fmi1", "model-exchange", "no-description", "not-a-zip", "bad-xml", "directory",
                                  "no-binary"])
def test_files_that_are_not_usable_fmus_get_one_clear_problem(cfmus, tmp_path, what):
    path = tmp_path / f"{what}.fmu"
    if what == "fmi1":
        path = _with_description(tmp_path, cfmus["ok"], FMI1, what)
        expect = ("fmi-version", "FMI 1.0")
    elif what == "model-exchange":
        xml = model_description("ok").replace(b"<CoSimulation ", b"<ModelExchange ")
        path = _with_description(tmp_path, cfmus["ok"], xml, what)
        expect = ("fmu-kind", "model-exchange-only")
    elif what == "no-description":
        with zipfile.ZipFile(path, "w") as zf:
            zf.writestr("ControllerC/modelDescription.xml", model_description("ok"))
        expect = ("not-fmu", "no modelDescription.xml")
    elif what == "not-a-zip":
        path.write_text("hello")
        expect = ("not-fmu", "not a zip archive")
    elif what == "bad-xml":
        path = _with_description(tmp_path, cfmus["ok"], b"<fmiModelDescription", what)
        expect = ("not-fmu", "not well-formed")
    elif what == "directory":
        path.mkdir()
        expect = ("not-fmu", "directory")
    else:
        with zipfile.ZipFile(path, "w") as zf:
            zf.writestr("modelDescription.xml", model_description("ok"))
        expect = ("binary", "binaries/linux64/ControllerCTemplate.so")
    problems = gc.check_contract(path)
    assert len(problems) == 1 and problems[0].code == expect[0] and expect[1] in problems[0].message, problems
    assert "\n" not in problems[0].message
    rep = check_controller(path)
    assert rep.exit_code == EXIT_UNUSABLE and rep.problems == problems and not rep.passed


def test_a_missing_file_is_a_missing_fmu(tmp_path):
    with pytest.raises(MissingFMUError):
        gc.check_contract(tmp_path / "nope.fmu")


# ----------------------------------------------------------------------------- runs of vendor controllers
def test_ok_runs_crowd_air_without_a_machine_parameter(cfmus, fmu_dir, capsys):
    r = run("crowd_air", controller=str(cfmus["ok"]), stop_time=0.5, progress=False, fmu_dir=fmu_dir)
    assert "machine" not in r.system.component("controller").parameters
    assert r.result.time[-1] == pytest.approx(0.5)
    assert r.result["load.x"][-1] > 0.02 and r.result["controller.fault"].max() == 0
    assert len(r.notes) == 1 and "'machine'" in r.notes[0]
    err = capsys.readouterr().err
    assert f"note: {r.notes[0]}" in err.splitlines()


@pytest.mark.parametrize("variant", ["bar", "v1", "fmi3"])
def test_run_refuses_a_contract_violation_before_loading_anything(cfmus, fmu_dir, variant):
    with pytest.raises(ContractError) as e:
        run("crowd_air", controller=str(cfmus[variant]), stop_time=0.1, progress=False, fmu_dir=fmu_dir)
    assert exit_code_of(e.value) == 4 and str(cfmus[variant]) in str(e.value)
    assert e.value.problems == gc.check_contract(cfmus[variant])


def test_run_cli_exit_codes(cfmus, fmu_dir, tmp_path, capsys):
    base = ["--fmu-dir", str(fmu_dir), "-q"]
    assert cli(["run", "crowd_air", "--controller", str(cfmus["bar"]), "--stop-time", "0.1", "--no-plots",
                "--out", str(tmp_path / "r"), *base]) == 4
    err = capsys.readouterr().err
    assert "p_s_cmd" in err and "'bar'" in err and len(err.strip().splitlines()) == 1
    assert cli(["run", "crowd_air", "--controller", str(cfmus["ok"]), "--param", "nope=1", "--stop-time", "0.1",
                "--no-plots", "--out", str(tmp_path / "r2"), *base]) == 2
    assert "'nope'" in capsys.readouterr().err
    # the C template refuses sample_time at fmi2ExitInitializationMode in the category
    # logParameterError (docs/interfaces.md): bad input, the FMU's own message quoted
    assert cli(["run", "crowd_air", "--controller", str(cfmus["ok"]), "--param", "sample_time=-1",
                "--stop-time", "0.1", "--no-plots", "--out", str(tmp_path / "r3"), *base]) == 2
    err = capsys.readouterr().err
    assert "bad parameter" in err and "parameter sample_time = -1 must be > 0" in err, err
    assert not (tmp_path / "r3").exists()


def test_a_vendor_controller_swapped_into_an_ssd_is_checked_too(cfmus, fmu_dir, tmp_path):
    from cosim.scenarios import build_system, scenario
    from cosim.system import ssp

    ssd = ssp.write_ssd(build_system(scenario("crowd_air"), fmu_dir=fmu_dir), tmp_path / "crowd.ssd")
    with pytest.raises(ContractError):
        run(ssd, controller=str(cfmus["bar"]), stop_time=0.1, progress=False, fmu_dir=fmu_dir)
    r = run(ssd, controller=str(cfmus["ok"]), stop_time=0.2, progress=False, fmu_dir=fmu_dir)
    assert r.system.component("controller").parameters == {} and len(r.notes) == 1


# ----------------------------------------------------------------------------- check-controller
def _check(capsys, fmu, *extra) -> tuple[int, list[str]]:
    rc = cli(["check-controller", str(fmu), *extra])
    return rc, capsys.readouterr().out.strip().splitlines()


def test_check_controller_on_the_variants(cfmus, fmu_dir, capsys):
    d = ["--fmu-dir", str(fmu_dir)]
    rc, out = _check(capsys, cfmus["ok"], *d)
    assert rc == 0 and out[-1].endswith("usable as a controller (contract v2, scenario crowd_air)")
    assert any(line.startswith("ok    quasi-static extension") for line in out)
    assert any(line.startswith("ok    closed loop crowd_air, 1 s") for line in out)
    rc, out = _check(capsys, cfmus["bar"], *d)
    fails = [line for line in out if line.startswith("FAIL")]
    assert rc == 4 and len(fails) == 1 and f"{cfmus['bar']}: p_s_cmd: unit" in fails[0]
    rc, out = _check(capsys, cfmus["v1"], *d)
    fails = [line for line in out if line.startswith("FAIL")]
    assert rc == 4 and len(fails) == 3 and any("p_r_cmd" in f for f in fails) and any("fault:" in f for f in fails)
    rc, out = _check(capsys, cfmus["fmi3"], *d)
    assert rc == 4 and len([line for line in out if line.startswith("FAIL")]) == 1 and "FMI 3.0" in out[0]
    rc, out = _check(capsys, cfmus["no_sample_time"], *d)
    assert rc == 0


def test_check_controller_exit_codes_for_bad_usage(tmp_path, capsys):
    assert cli(["check-controller", str(tmp_path / "missing.fmu")]) == 3
    assert "missing.fmu" in capsys.readouterr().err
    assert cli(["check-controller", str(tmp_path / "x.fmu"), "--scenario", "nope"]) == 2
    assert cli(["check-controller"]) == 2


def test_check_controller_finds_a_controller_that_does_not_answer_nan_safely(tmp_path, fmu_dir):
    """A controller that ignores bad measurements (the ok C source with its NaN screen removed)."""
    src = (TEMPLATE / "controller.c").read_text()
    cut = src.replace("if (!isfinite(c->r[k])) {", "if (0) {")
    assert cut != src
    (tmp_path / "noscreen.c").write_text(cut)
    fmu = template_build.build(tmp_path, source=tmp_path / "noscreen.c", name="noscreen")
    rep = check_controller(fmu, fmu_dir=fmu_dir)
    assert [p.code for p in rep.problems] == ["nan-safe-output"]
    assert "fault = 0" in rep.problems[0].message


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(OURS))
def test_our_controller_fmus_pass_check_controller(built_fmus, fmu_dir, capsys, name):
    rc, out = _check(capsys, built_fmus[name], "--scenario", OURS[name], "--fmu-dir", str(fmu_dir))
    assert rc == 0, out
    assert out[-1].endswith(f"usable as a controller (contract v2, scenario {OURS[name]})")
    assert len(out) == 6  # file, fmpy validation, contract, quasi-static, closed loop, verdict


# ----------------------------------------------------------------------------- the templates as shipped
def test_c_template_built_as_the_readme_says_passes_check_controller(tmp_path, fmu_dir, capsys):
    res = subprocess.run([sys.executable, str(TEMPLATE / "build.py"), "--out", str(tmp_path)],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    rc, out = _check(capsys, tmp_path / "ControllerCTemplate.fmu", "--fmu-dir", str(fmu_dir))
    assert rc == 0, out


def test_python_template_built_with_build_fmu_source_passes_check_controller(tmp_path, fmu_dir, capsys):
    import build_fmu

    assert build_fmu.main(["--source", str(PY_TEMPLATE), "--out", str(tmp_path)]) == 0
    fmu = tmp_path / "VendorPEController.fmu"
    with zipfile.ZipFile(fmu) as zf:
        names = set(zf.namelist())
    # the project's build path: the shim as the binary, pythonfmu's library beside it, the module in resources/
    assert {"binaries/linux64/VendorPEController.so", "binaries/linux64/pythonfmu-export.so",
            "resources/vendor_pe_controller.py", "resources/vendor_pe_controller_impl.py"} <= names
    capsys.readouterr()
    rc, out = _check(capsys, fmu, "--fmu-dir", str(fmu_dir))
    assert rc == 0, out


def test_build_fmu_source_refuses_bad_module_files(tmp_path, capsys):
    import build_fmu

    assert build_fmu.main(["--source", str(tmp_path / "nope.py"), "--out", str(tmp_path)]) == 2
    shadow = tmp_path / "models.py"
    shadow.write_text(PY_TEMPLATE.read_text())
    assert build_fmu.main(["--source", str(shadow), "--out", str(tmp_path)]) == 2
    assert "rename the file" in capsys.readouterr().err


def test_a_binary_that_does_not_load_is_a_problem_not_a_traceback(cfmus, tmp_path, fmu_dir):
    import os

    bad = tmp_path / "garbage.fmu"
    with zipfile.ZipFile(cfmus["ok"]) as src, zipfile.ZipFile(bad, "w") as dst:
        for info in src.infolist():
            dst.writestr(info, b"not an ELF file" if info.filename.endswith(".so") else src.read(info))
    cwd = os.getcwd()
    rep = check_controller(bad, fmu_dir=fmu_dir)
    assert os.getcwd() == cwd  # fmpy leaves a failed load in the binaries folder; the master returns
    assert [p.code for p in rep.problems] == ["quasi-static", "closed-loop"]
    assert all("cannot be loaded" in p.message and str(bad) in p.message for p in rep.problems)


@pytest.mark.parametrize("unit, ok", [("Pa", True), ("bar", False)])
def test_a_unit_given_by_the_declared_type_counts(cfmus, tmp_path, unit, ok):
    xml = model_description("ok").replace(b'<Real unit="Pa" start="0.0"', b'<Real declaredType="Pressure" start="0.0"',
                                          1)  # p_a
    xml = xml.replace(b"</UnitDefinitions>", b'</UnitDefinitions><TypeDefinitions><SimpleType name="Pressure">'
                                              b'<Real unit="' + unit.encode() + b'"/></SimpleType></TypeDefinitions>')
    problems = gc.check_contract(_with_description(tmp_path, cfmus["ok"], xml, unit))
    assert (problems == []) if ok else (_codes(problems) == {("unit", "p_a")} and "'bar'" in problems[0].message)
