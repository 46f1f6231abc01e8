"""SSP 1.0 in and out (cosim.system.ssp): systems written by hand as another tool would, parameter
sets and mappings, unit conversions, schema validation of our exports, bad files.

The runs in ecos and libcosim are in tests/test_fmu_native.py.
"""
from __future__ import annotations

import shutil
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.errors import InputError
from cosim.system import Component, Connection, System, SystemDescriptionError, ssp, units, xmlsafe

HEAD = ('<?xml version="1.0" encoding="UTF-8"?>\n'
        '<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"\n'
        '    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"\n'
        '    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"\n'
        '    xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping"\n'
        '    xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"\n'
        '    version="1.0" name="{name}" generationTool="a text editor">\n')
SSV = ('<?xml version="1.0" encoding="UTF-8"?>\n'
       '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"\n'
       '    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" version="1.0" name="{name}">\n'
       '  <ssv:Parameters>\n{params}  </ssv:Parameters>\n{units}</ssv:ParameterSet>\n')
CROWD_TABLE = "0 0 -8000; 0.2 0.1389 -8000; 3.0 0.1389 6000; 6.5 0.1389 18000"


def _connector(name, kind, unit=None):
    t = f'<ssc:Real unit="{unit}"/>' if unit else "<ssc:Real/>"
    return f'          <ssd:Connector name="{name}" kind="{kind}">{t}</ssd:Connector>\n'


def _component(name, fmu, inputs=(), outputs=()):
    """A component's start tag and its connectors, ``inputs`` then ``outputs`` as (name, unit),
    up to ``</ssd:Connectors>`` (not included)."""
    return (f'      <ssd:Component name="{name}" source="resources/{fmu}.fmu">\n        <ssd:Connectors>\n'
            + "".join(_connector(n, "input", u) for n, u in inputs)
            + "".join(_connector(n, "output", u) for n, u in outputs))


def _connection(src, dst, inner="", reverse=False):
    (se, sc), (ee, ec) = src.split("."), dst.split(".")
    if reverse:  # SSP: start/end need not follow the data flow
        (se, sc), (ee, ec) = (ee, ec), (se, sc)
    body = f">{inner}</ssd:Connection>" if inner else "/>"
    return (f'      <ssd:Connection startElement="{se}" startConnector="{sc}" endElement="{ee}" '
            f'endConnector="{ec}"{body}\n')


def crowd_by_hand(folder: Path, fmu_dir: Path, *, p_s_transform: str | None = None, p_s_unit: str = "bar") -> Path:
    """The crowd_air system (cosim.scenarios.build_system) as another SSP tool would write it:
    sources relative to the SSD, parameter values in .ssv files and inline, a .ssm file and an
    inline parameter mapping with transformations, a system-level binding, connector types with
    units and ssd:Units, one connection in bar on one side and Pa on the other (with a
    LinearTransformation x 1e5 on it by default: our controller FMU really takes Pa, so the
    transformation undoes the unit conversion and the numbers must equal the scenario's), one
    connection written end -> start, the step size in the OSP annotation only."""
    if p_s_transform is None:
        p_s_transform = '<ssc:LinearTransformation factor="100000" offset="0"/>'
    (folder / "resources").mkdir(parents=True, exist_ok=True)
    (folder / "parameters").mkdir(exist_ok=True)
    for f in ("DutyCycle", "ControllerPE", "Actuator", "RigidMass"):
        shutil.copyfile(fmu_dir / f"{f}.fmu", folder / "resources" / f"{f}.fmu")
    (folder / "parameters" / "duty.ssv").write_text(SSV.format(
        name="initialValues", units="",
        params=f'    <ssv:Parameter name="Table"><ssv:String value="{CROWD_TABLE}"/></ssv:Parameter>\n'
               '    <ssv:Parameter name="Unused"><ssv:Real value="1.5"/></ssv:Parameter>\n'))
    (folder / "parameters" / "duty.ssm").write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<ssm:ParameterMapping xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping" '
        'version="1.0">\n  <ssm:MappingEntry source="Table" target="table"/>\n</ssm:ParameterMapping>\n')
    (folder / "parameters" / "actuator.ssv").write_text(SSV.format(
        name="initialValues", units="",
        params='    <ssv:Parameter name="Machine"><ssv:String value="backhoe_crowd"/></ssv:Parameter>\n'
               '    <ssv:Parameter name="RodStart"><ssv:Real value="0"/></ssv:Parameter>\n'))
    ctrl_in = [("v_cmd", "m/s"), ("p_a", "Pa"), ("p_b", "Pa"), ("p_s", p_s_unit), ("p_r", "Pa"), ("x", "m"),
               ("v", "m/s")]
    ctrl_out = [("i_sa", "A"), ("i_sb", "A"), ("i_at", "A"), ("i_bt", "A"), ("p_s_cmd", "Pa"), ("p_r_cmd", "Pa")]
    act_out = [("p_a", "Pa"), ("p_b", "Pa"), ("p_s", "Pa"), ("p_r", "Pa"), ("F_cyl", "N")]
    act_in = ctrl_out + [("x", "m"), ("v", "m/s")]
    x = HEAD.format(name="crowd_by_hand")
    x += '  <ssd:System name="crowd">\n'
    x += ('    <ssd:ParameterBindings>\n      <ssd:ParameterBinding>\n        <ssd:ParameterValues>\n'
          '          <ssv:ParameterSet version="1.0" name="initialValues"><ssv:Parameters>\n'
          '            <ssv:Parameter name="load.machine"><ssv:String value="backhoe_crowd"/></ssv:Parameter>\n'
          '            <ssv:Parameter name="load.HoldStart"><ssv:Boolean value="true"/></ssv:Parameter>\n'
          '          </ssv:Parameters></ssv:ParameterSet>\n        </ssd:ParameterValues>\n'
          '        <ssd:ParameterMapping><ssm:ParameterMapping version="1.0">\n'
          '          <ssm:MappingEntry source="load.machine" target="load.machine"/>\n'
          '          <ssm:MappingEntry source="load.HoldStart" target="load.hold"><ssc:BooleanMappingTransformation>'
          '<ssc:MapEntry source="true" target="false"/><ssc:MapEntry source="false" target="true"/>'
          '</ssc:BooleanMappingTransformation></ssm:MappingEntry>\n'
          '        </ssm:ParameterMapping></ssd:ParameterMapping>\n'
          '      </ssd:ParameterBinding>\n    </ssd:ParameterBindings>\n')
    x += "    <ssd:Elements>\n"
    x += _component("duty", "DutyCycle", outputs=[("v_cmd", "m/s"), ("F_ext", "N")])
    x += ('        </ssd:Connectors>\n        <ssd:ParameterBindings>\n'
          # an earlier binding of another set: lower priority; applies alone with parameter_set="variant"
          '          <ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="1.0" name="variant">'
          '<ssv:Parameters><ssv:Parameter name="table"><ssv:String value="0 0 0; 1 0.05 0"/></ssv:Parameter>'
          '</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>\n'
          '          <ssd:ParameterBinding source="parameters/duty.ssv">\n'
          '            <ssd:ParameterMapping source="parameters/duty.ssm"/>\n'
          '          </ssd:ParameterBinding>\n        </ssd:ParameterBindings>\n      </ssd:Component>\n')
    x += _component("controller", "ControllerPE", ctrl_in, ctrl_out)
    x += ('        </ssd:Connectors>\n        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>\n'
          '          <ssv:ParameterSet version="1.0" name="initialValues"><ssv:Parameters>\n'
          '            <ssv:Parameter name="machine"><ssv:String value="backhoe_crowd"/></ssv:Parameter>\n'
          '            <ssv:Parameter name="sample_time"><ssv:Real value="10" unit="ms"/></ssv:Parameter>\n'
          '          </ssv:Parameters></ssv:ParameterSet>\n'
          '        </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>\n      </ssd:Component>\n')
    x += _component("actuator", "Actuator", act_in, act_out)
    x += ('        </ssd:Connectors>\n        <ssd:ParameterBindings>\n'
          '          <ssd:ParameterBinding source="parameters/actuator.ssv">\n'
          '            <ssd:ParameterMapping><ssm:ParameterMapping version="1.0">\n'
          '              <ssm:MappingEntry source="Machine" target="machine"/>\n'
          '              <ssm:MappingEntry source="RodStart" target="x0">'
          '<ssc:LinearTransformation factor="0.001" offset="0"/></ssm:MappingEntry>\n'
          '            </ssm:ParameterMapping></ssd:ParameterMapping>\n'
          '          </ssd:ParameterBinding>\n        </ssd:ParameterBindings>\n      </ssd:Component>\n')
    x += _component("load", "RigidMass", [("F_cyl", "N"), ("F_ext", "N")], [("x", "m"), ("v", "m/s")])
    x += "        </ssd:Connectors>\n      </ssd:Component>\n    </ssd:Elements>\n    <ssd:Connections>\n"
    x += _connection("duty.v_cmd", "controller.v_cmd", reverse=True)
    for p in ("p_a", "p_b", "p_s", "p_r"):
        x += _connection(f"actuator.{p}", f"controller.{p}", p_s_transform if p == "p_s" else "")
    x += _connection("load.x", "controller.x") + _connection("load.v", "controller.v")
    for o in ("i_sa", "i_sb", "i_at", "i_bt", "p_r_cmd", "p_s_cmd"):
        x += _connection(f"controller.{o}", f"actuator.{o}")
    x += _connection("load.x", "actuator.x") + _connection("load.v", "actuator.v")
    x += _connection("actuator.F_cyl", "load.F_cyl") + _connection("duty.F_ext", "load.F_ext")
    x += "    </ssd:Connections>\n  </ssd:System>\n  <ssd:Units>\n"
    for name, (kg, m, s, a, factor) in {"m/s": (0, 1, -1, 0, 1), "N": (1, 1, -2, 0, 1), "Pa": (1, -1, -2, 0, 1),
                                        "bar": (1, -1, -2, 0, 1e5), "A": (0, 0, 0, 1, 1), "m": (0, 1, 0, 0, 1),
                                        "ms": (0, 0, 1, 0, 1e-3)}.items():
        f = f' factor="{factor!r}"' if factor != 1 else ""
        x += (f'    <ssc:Unit name="{name}"><ssc:BaseUnit kg="{kg}" m="{m}" s="{s}" A="{a}"{f}/>'
              f'</ssc:Unit>\n')
    x += ('  </ssd:Units>\n  <ssd:DefaultExperiment startTime="0" stopTime="7">\n    <ssd:Annotations>\n'
          '      <ssc:Annotation type="com.opensimulationplatform"><osp:Algorithm>'
          '<osp:FixedStepAlgorithm baseStepSize="1e-3"/></osp:Algorithm></ssc:Annotation>\n'
          '    </ssd:Annotations>\n  </ssd:DefaultExperiment>\n</ssd:SystemStructureDescription>\n')
    (folder / "SystemStructure.ssd").write_text(x)
    return folder / "SystemStructure.ssd"


# ----------------------------------------------------------------------------- (a) another tool's SSD
def test_hand_written_ssd_reads_as_the_scenario(fmu_dir, tmp_path):
    from cosim.scenarios import build_system, scenario

    path = crowd_by_hand(tmp_path / "hand", fmu_dir)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing ignored: every value maps to a variable
        s = ssp.read_ssd(path)
    ref = build_system(scenario("crowd_air"), fmu_dir=fmu_dir)
    assert [c.name for c in s.components] == [c.name for c in ref.components]
    assert s.component("duty").parameters == {"table": CROWD_TABLE}  # mapped; "Unused" not applied
    assert s.component("controller").parameters == {"machine": "backhoe_crowd", "sample_time": 0.01}  # 10 ms
    assert s.component("actuator").parameters == {"machine": "backhoe_crowd", "x0": 0.0}
    assert s.component("load").parameters == {"machine": "backhoe_crowd", "hold": False}  # system level, mapped
    assert sorted((c.src, c.dst) for c in s.connections) == sorted((c.src, c.dst) for c in ref.connections)
    p_s = next(c for c in s.connections if c.dst == "controller.p_s")
    assert (p_s.factor, p_s.offset) == (1.0, 0.0)  # Pa -> bar (1e-5), then x 1e5
    assert all(c.identity for c in s.connections)
    assert s.step_size == 1e-3 and s.stop_time == 7.0 and s.init_bindings == ()


@pytest.mark.slow
def test_hand_written_ssd_runs_like_the_scenario(fmu_dir, tmp_path):
    from cosim.runs import run

    path = crowd_by_hand(tmp_path / "hand", fmu_dir)
    got = run(path, stop_time=0.5, progress=False)
    ref = run("crowd_air", stop_time=0.5, progress=False, fmu_dir=fmu_dir)
    common = sorted(set(got.result.data) & set(ref.result.data))
    assert {"load.x", "load.v", "actuator.E_pump"} <= set(common) and len(common) > 15
    np.testing.assert_array_equal(got.result.time, ref.result.time)
    diff = {k: float(np.max(np.abs(got.result[k] - ref.result[k]))) for k in common}
    assert max(diff.values()) == 0.0, {k: v for k, v in diff.items() if v}
    assert np.max(ref.result["load.v"]) > 0.05  # the loop moves


def test_unit_conversion_between_connectors_is_applied(fmu_dir, tmp_path):
    from cosim.runs import run

    path = crowd_by_hand(tmp_path / "hand", fmu_dir, p_s_transform="")
    s = ssp.read_ssd(path)
    p_s = next(c for c in s.connections if c.dst == "controller.p_s")
    assert p_s.factor == pytest.approx(1e-5, rel=1e-15) and p_s.offset == 0.0  # Pa -> bar
    r = run(path, stop_time=0.005, progress=False, record=["actuator.p_s", "controller.p_s"])
    act, ctrl = r.result["actuator.p_s"], r.result["controller.p_s"]
    assert act[0] > 1e5  # the controller (stepped first) sees the actuator's pressure of the step start
    np.testing.assert_allclose(ctrl[1:], 1e-5 * act[:-1], rtol=1e-14)
    # an explicit transformation after the conversion; suppressUnitConversion: the transformation only
    s = ssp.read_ssd(crowd_by_hand(tmp_path / "t2", fmu_dir,
                                   p_s_transform='<ssc:LinearTransformation factor="2" offset="3"/>'))
    p_s = next(c for c in s.connections if c.dst == "controller.p_s")
    assert p_s.factor == pytest.approx(2e-5, rel=1e-15) and p_s.offset == 3.0
    text = path.read_text().replace('endElement="controller" endConnector="p_s"',
                                    'endElement="controller" endConnector="p_s" suppressUnitConversion="true"')
    path.write_text(text)
    assert next(c for c in ssp.read_ssd(path).connections if c.dst == "controller.p_s").identity


def test_units_table_and_conversions():
    bar, pa, degc, k = units.KNOWN["bar"], units.KNOWN["Pa"], units.KNOWN["degC"], units.KNOWN["K"]
    assert bar.conversion_to(pa) == (1e5, 0.0)
    assert pa.conversion_to(bar) == (1e-5, 0.0)
    assert degc.conversion_to(k) == (1.0, 273.15)
    f, o = k.conversion_to(degc)
    assert f * 300.0 + o == pytest.approx(26.85)
    with pytest.raises(ValueError, match="different dimensions"):
        bar.conversion_to(units.KNOWN["N"])
    assert units.KNOWN["l/min"].conversion_to(units.KNOWN["m3/s"])[0] == pytest.approx(1e-3 / 60)


def test_parameter_set_by_name_and_by_file(fmu_dir, tmp_path):
    path = crowd_by_hand(tmp_path / "hand", fmu_dir)
    # by name: only the bindings whose set has that name (ecos --parameterSet)
    v = ssp.read_ssd(path, parameter_set="variant")
    assert v.component("duty").parameters == {"table": "0 0 0; 1 0.05 0"}
    assert all(not c.parameters for c in v.components if c.name != "duty")
    assert ssp.read_ssd(path, parameter_set="initialValues").component("duty").parameters["table"] == CROWD_TABLE
    with pytest.raises(SystemDescriptionError, match="no parameter binding has a parameter set named 'heavy'") as e:
        ssp.read_ssd(path, parameter_set="heavy")
    assert "'initialValues', 'variant'" in str(e.value)
    # by file: every binding, then the file's component.variable values on top, units converted
    extra = tmp_path / "heavy.ssv"
    extra.write_text(SSV.format(
        name="heavy",
        params='    <ssv:Parameter name="load.F_const"><ssv:Real value="2.5" unit="kN"/></ssv:Parameter>\n'
               '    <ssv:Parameter name="controller.sample_time"><ssv:Real value="0.02"/></ssv:Parameter>\n',
        units='  <ssv:Units><ssc:Unit name="kN"><ssc:BaseUnit kg="1" m="1" s="-2" factor="1000"/></ssc:Unit>'
              '</ssv:Units>\n'))
    s = ssp.read_ssd(path, parameter_set=extra)
    assert s.component("load").parameters == {"machine": "backhoe_crowd", "hold": False, "F_const": 2500.0}
    assert s.component("controller").parameters["sample_time"] == 0.02
    assert s.component("duty").parameters == {"table": CROWD_TABLE}
    bad = tmp_path / "typo.ssv"
    bad.write_text(SSV.format(name="typo", units="",
                              params='    <ssv:Parameter name="lod.mass"><ssv:Real value="1"/></ssv:Parameter>\n'))
    with pytest.raises(SystemDescriptionError, match="'lod.mass' names no component"):
        ssp.read_ssd(path, parameter_set=bad)
    with pytest.raises(SystemDescriptionError, match="not found"):
        ssp.read_ssd(path, parameter_set=tmp_path / "missing.ssv")


def test_parameter_set_from_the_command_line(fmu_dir, tmp_path, capsys):
    from cosim.cli import main
    from cosim.runs import load_source

    path = crowd_by_hand(tmp_path / "hand", fmu_dir)
    src = load_source(str(path), parameter_set="variant")
    assert src.system.component("duty").parameters == {"table": "0 0 0; 1 0.05 0"}
    with pytest.raises(InputError, match=".ssp/.ssd systems only"):
        load_source("crowd_air", parameter_set="variant")
    rc = main(["run", str(path), "--parameter-set", "heavy", "--out", str(tmp_path / "out"), "-q", "--no-plots"])
    err = capsys.readouterr().err
    assert rc == 2 and "no parameter binding has a parameter set named 'heavy'" in err and "Traceback" not in err


def test_parameter_value_conversions(tmp_path):
    """Types, enumerations, transformations of parameter values (no FMU needed)."""
    x = HEAD.format(name="p") + (
        '  <ssd:System name="p"><ssd:Elements>\n'
        '    <ssd:Component name="a" source="a.fmu"><ssd:ParameterBindings><ssd:ParameterBinding>\n'
        '      <ssd:ParameterValues><ssv:ParameterSet version="1.0" name="s"><ssv:Parameters>\n'
        '        <ssv:Parameter name="r"><ssv:Real value="1.5e3"/></ssv:Parameter>\n'
        '        <ssv:Parameter name="i"><ssv:Integer value="-3"/></ssv:Parameter>\n'
        '        <ssv:Parameter name="b"><ssv:Boolean value="1"/></ssv:Parameter>\n'
        '        <ssv:Parameter name="s"><ssv:String value="x y"/></ssv:Parameter>\n'
        '        <ssv:Parameter name="e"><ssv:Enumeration value="medium" name="Size"/></ssv:Parameter>\n'
        '        <ssv:Parameter name="n"><ssv:Real value="NaN"/></ssv:Parameter>\n'
        '        <ssv:Parameter name="k"><ssv:Integer value="2"/></ssv:Parameter>\n'
        '      </ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>\n'
        '      <ssd:ParameterMapping><ssm:ParameterMapping version="1.0">\n'
        '        <ssm:MappingEntry source="r" target="r"><ssc:LinearTransformation factor="2" offset="1"/>'
        '</ssm:MappingEntry>\n'
        '        <ssm:MappingEntry source="i" target="i"/><ssm:MappingEntry source="b" target="b"/>\n'
        '        <ssm:MappingEntry source="s" target="s"/><ssm:MappingEntry source="e" target="e"/>\n'
        '        <ssm:MappingEntry source="n" target="n"/>\n'
        '        <ssm:MappingEntry source="k" target="k"><ssc:IntegerMappingTransformation>'
        '<ssc:MapEntry source="2" target="7"/></ssc:IntegerMappingTransformation></ssm:MappingEntry>\n'
        '        <ssm:MappingEntry source="k" target="k2"/>\n'
        '      </ssm:ParameterMapping></ssd:ParameterMapping>\n'
        '    </ssd:ParameterBinding></ssd:ParameterBindings></ssd:Component>\n'
        '  </ssd:Elements></ssd:System>\n'
        '  <ssd:Enumerations><ssc:Enumeration name="Size"><ssc:Item name="small" value="1"/>'
        '<ssc:Item name="medium" value="2"/></ssc:Enumeration></ssd:Enumerations>\n'
        '</ssd:SystemStructureDescription>\n')
    p = tmp_path / "p.ssd"
    p.write_text(x)
    params = ssp.read_ssd(p).component("a").parameters
    n = params.pop("n")
    assert n != n
    assert params == {"r": 3001.0, "i": -3, "b": True, "s": "x y", "e": 2, "k": 7, "k2": 2}
    assert type(params["i"]) is int and type(params["b"]) is bool


# ----------------------------------------------------------------------------- (b) our exports validate
@pytest.mark.parametrize("name", ["crowd_air", "boom_switch"])
def test_exported_ssp_validates_and_reads_back(fmu_dir, tmp_path, name):
    from cosim.scenarios import build_system, scenario

    system = build_system(scenario(name), fmu_dir=fmu_dir)
    archive = ssp.write_ssp(system, tmp_path / f"{name}.ssp")
    ssp.validate_file(archive)  # the SSD and every .ssv in it
    with zipfile.ZipFile(archive) as zf:
        names = set(zf.namelist())
        ssd = xmlsafe.parse(zf.read("SystemStructure.ssd"), "ssd")
    assert {f"resources/{c}.ssv" for c in ("duty", "controller", "actuator", "load")} <= names
    # every connector is typed (libcosim refuses one without), with its FMU's kind and unit
    conns = ssd.findall(".//ssd:Connector", ssp.NS)
    assert conns and all(len(c) == 1 for c in conns)
    kinds = {(c.getparent().getparent().get("name"), c.get("name")): (c.get("kind"), c[0].get("unit"))
             for c in conns}
    assert kinds[("actuator", "p_a")] == ("output", "Pa") and kinds[("controller", "p_a")] == ("input", "Pa")
    assert {u.get("name") for u in ssd.iterfind("ssd:Units/ssc:Unit", ssp.NS)} >= {"Pa", "m", "m/s", "A", "N"}
    de = ssd.find("ssd:DefaultExperiment", ssp.NS)
    assert float(de.get("stopTime")) == system.stop_time and float(de.get("startTime")) == 0.0
    back = ssp.read_ssp(archive, tmp_path / "x")
    assert [c.parameters for c in back.components] == [c.parameters for c in system.components]
    assert back.connections == system.connections and back.init_bindings == system.init_bindings
    assert back.step_size == system.step_size and back.stop_time == system.stop_time
    # the bare SSD (inline values) validates too, with and without the FMUs
    ssp.validate_file(ssp.write_ssd(system, tmp_path / "SystemStructure.ssd"))
    gone = System(system.name, tuple(Component(c.name, tmp_path / "none" / c.fmu.name, c.parameters)
                                     for c in system.components), system.connections, system.step_size,
                  system.stop_time, system.init_bindings)
    ssp.validate_file(ssp.write_ssd(gone, tmp_path / "nofmu.ssd"))


def test_exported_boom_switch_carries_the_init_binding_value(fmu_dir, tmp_path):
    """Other engines get F_hold as a parameter value computed at export; we get the binding back."""
    from cosim.scenarios import build_system, scenario
    from cosim.system import ssv

    system = build_system(scenario("boom_switch"), fmu_dir=fmu_dir)
    archive = ssp.write_ssp(system, tmp_path / "boom.ssp")
    with zipfile.ZipFile(archive) as zf:
        pset = ssv.read_parameter_set(xmlsafe.parse(zf.read("resources/actuator.ssv"), "a"), "a")
        conns = xmlsafe.parse(zf.read("SystemStructure.ssd"), "s").findall(".//ssd:Connection", ssp.NS)
    f_hold = next(v for v in pset.values if v.name == "F_hold")
    assert f_hold.bound_from == "load.F_hold" and f_hold.value > 1e4
    assert all(c.get("endConnector") != "F_hold" for c in conns)  # no connection into a parameter
    back = ssp.read_ssp(archive, tmp_path / "x")
    assert "F_hold" not in back.component("actuator").parameters
    assert back.init_bindings == (Connection("load.F_hold", "actuator.F_hold"),)


def test_connection_transformation_round_trip(tmp_path):
    s = System("t", (Component("a", tmp_path / "a.fmu"), Component("b", tmp_path / "b.fmu", {"k": 1.0})),
               (Connection("a.y", "b.u", 2.5, -1.0), Connection("a.z", "b.w")), step_size=2e-3, stop_time=3.0)
    xml = ssp.to_xml(s)
    root = xmlsafe.parse(xml, "t")
    assert xmlsafe.problems(root) == []
    lt = root.find(".//ssd:Connection/ssc:LinearTransformation", ssp.NS)
    assert (lt.get("factor"), lt.get("offset")) == ("2.5", "-1.0")  # both written: ecos reads a missing one as 0
    back = ssp.from_xml(xml)
    assert back.connections == s.connections and back.step_size == 2e-3 and back.stop_time == 3.0


def test_legacy_ssd_with_step_size_attribute_still_reads(tmp_path):
    old = (HEAD.format(name="old") + '  <ssd:System name="old"><ssd:Elements>'
           '<ssd:Component name="a" source="a.fmu"/></ssd:Elements></ssd:System>\n'
           '  <ssd:DefaultExperiment startTime="0.0" stopTime="2.5"><ssd:Annotations>'
           '<ssc:Annotation type="org.imhydraulics.master" stepSize="0.002"/></ssd:Annotations>'
           '</ssd:DefaultExperiment>\n</ssd:SystemStructureDescription>\n')
    s = ssp.from_xml(old)
    assert s.step_size == 0.002 and s.stop_time == 2.5


# ----------------------------------------------------------------------------- (d) bad files
MINI = (HEAD.format(name="bad") + '  <ssd:System name="bad"><ssd:Elements>\n'
        '    <ssd:Component name="a" source="a.fmu"><ssd:Connectors>\n'
        '      <ssd:Connector name="y" kind="output">{ya}</ssd:Connector></ssd:Connectors></ssd:Component>\n'
        '    <ssd:Component name="b" source="b.fmu"><ssd:Connectors>\n'
        '      <ssd:Connector name="u" kind="input">{ub}</ssd:Connector></ssd:Connectors></ssd:Component>\n'
        '{extra}  </ssd:Elements>\n'
        '  <ssd:Connections><ssd:Connection startElement="a" startConnector="y" endElement="b" endConnector="u"/>'
        '</ssd:Connections></ssd:System>\n{units}</ssd:SystemStructureDescription>\n')


def _bad(tmp_path, text, name="bad.ssd"):
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(SystemDescriptionError) as exc:
        ssp.read_ssd(p)
    msg = str(exc.value)
    assert str(p) in msg
    return msg


def _mini(ya="<ssc:Real/>", ub="<ssc:Real/>", extra="", units=""):
    return MINI.format(ya=ya, ub=ub, extra=extra, units=units)


def test_a_mini_file_is_fine(tmp_path):
    p = tmp_path / "ok.ssd"
    p.write_text(_mini())
    s = ssp.read_ssd(p)
    assert s.connections == (Connection("a.y", "b.u"),)


def test_broken_xml(tmp_path):
    msg = _bad(tmp_path, _mini().replace("</ssd:Connections>", ""))
    assert "not well-formed XML (line" in msg


def test_unknown_element_and_every_problem_listed(tmp_path):
    text = _mini(ya='<ssc:Real/><ssd:Gadget size="2"/>', ub='<ssc:Real unit="Pa" colour="red"/>')
    msg = _bad(tmp_path, text)
    lines = msg.splitlines()
    assert "not a valid SSP 1.0 system structure description (.ssd) (2 problems" in lines[0]
    assert any("line 10" in ln and "ssd:Gadget" in ln and "not expected" in ln for ln in lines[1:])
    assert any("line 12" in ln and "colour" in ln for ln in lines[1:])


def test_wrong_root_and_not_an_ssd(tmp_path):
    msg = _bad(tmp_path, SSV.format(name="x", params="", units=""))
    assert "root element is ssv:ParameterSet" in msg


def test_connector_type_mismatch(tmp_path):
    msg = _bad(tmp_path, _mini(ub="<ssc:Integer/>"))
    assert "connection a.y -> b.u" in msg and "connector types differ (Real -> Integer)" in msg


def test_connector_type_against_the_fmu(fmu_dir, tmp_path):
    path = crowd_by_hand(tmp_path / "hand", fmu_dir)
    text = path.read_text().replace('<ssd:Connector name="F_ext" kind="output"><ssc:Real unit="N"/>',
                                    '<ssd:Connector name="F_ext" kind="output"><ssc:Boolean/>')
    msg = _bad(tmp_path / "hand", text, "SystemStructure.ssd")
    assert "connector duty.F_ext" in msg and "type Boolean does not match the FMU variable's type Real" in msg
    text = path.read_text().replace('<ssd:Connector name="v_cmd" kind="output">',
                                    '<ssd:Connector name="v_cmd" kind="input">')
    msg = _bad(tmp_path / "hand", text, "SystemStructure.ssd")
    assert "connector duty.v_cmd" in msg and "kind 'input'" in msg


def test_dimension_mismatch_of_units(tmp_path):
    u = ('  <ssd:Units><ssc:Unit name="bar"><ssc:BaseUnit kg="1" m="-1" s="-2" factor="1e5"/></ssc:Unit>'
         '<ssc:Unit name="m3/s"><ssc:BaseUnit m="3" s="-1"/></ssc:Unit></ssd:Units>\n')
    msg = _bad(tmp_path, _mini(ya='<ssc:Real unit="bar"/>', ub='<ssc:Real unit="m3/s"/>', units=u))
    assert "connection a.y -> b.u" in msg and "units bar [kg m-1 s-2] and m3/s [m3 s-1] have different" in msg
    # the same with suppressUnitConversion is connected as it is
    p = tmp_path / "ok.ssd"
    p.write_text(_mini(ya='<ssc:Real unit="bar"/>', ub='<ssc:Real unit="m3/s"/>', units=u).replace(
        'endConnector="u"/>', 'endConnector="u" suppressUnitConversion="true"/>'))
    assert ssp.read_ssd(p).connections[0].identity
    msg = _bad(tmp_path, _mini(ya='<ssc:Real unit="bar"/>'))
    assert "unit 'bar' is not defined in ssd:Units" in msg


def test_nested_system(tmp_path):
    msg = _bad(tmp_path, _mini(extra='    <ssd:System name="inner"><ssd:Elements><ssd:Component name="c" '
                                     'source="c.fmu"/></ssd:Elements></ssd:System>\n'))
    assert "nested ssd:System 'inner'" in msg and "flat systems only" in msg
    msg = _bad(tmp_path, _mini(extra='    <ssd:Component name="c" source="sub.ssp" '
                                     'type="application/x-ssp-package"/>\n'))
    assert "flat systems only" in msg


def test_entity_declaration_refused(tmp_path):
    text = _mini().replace('<?xml version="1.0" encoding="UTF-8"?>\n',
                           '<?xml version="1.0" encoding="UTF-8"?>\n<!DOCTYPE x [<!ENTITY e SYSTEM "file:///etc/passwd">]>\n')
    text = text.replace('name="bad"', 'name="&e;"', 1)
    assert "refusing an XML document with a DOCTYPE or ENTITY" in _bad(tmp_path, text)


def test_bad_parameter_files(tmp_path):
    base = _mini().replace('<ssd:Component name="a" source="a.fmu"><ssd:Connectors>\n'
                           '      <ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector></ssd:Connectors>',
                           '<ssd:Component name="a" source="a.fmu"><ssd:Connectors>\n'
                           '      <ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector></ssd:Connectors>'
                           '<ssd:ParameterBindings><ssd:ParameterBinding source="p.ssv"/></ssd:ParameterBindings>')
    msg = _bad(tmp_path, base)
    assert "parameter file 'p.ssv' not found" in msg
    (tmp_path / "p.ssv").write_text(SSV.format(name="s", units="",
                                               params='    <ssv:Parameter name="k"><ssv:Real value="x"/>'
                                                      '</ssv:Parameter>\n'))
    msg = _bad(tmp_path, base)
    assert "p.ssv" in msg and "line 5" in msg and "'x' is not a valid value" in msg


def test_bad_file_from_the_command_line_is_one_clear_error(tmp_path, capsys):
    from cosim.cli import main

    p = tmp_path / "bad.ssd"
    p.write_text(_mini(ub="<ssc:Integer/>"))
    rc = main(["run", str(p), "--out", str(tmp_path / "out"), "-q", "--no-plots"])
    err = capsys.readouterr().err
    assert rc == 2 and str(p) in err and "connector types differ" in err and "Traceback" not in err
