"""System description (SSP) and result-folder writing, without FMUs."""
import json
import os

import numpy as np
import pytest

from cosim.system import ssp
from cosim.master import RunResult
from cosim.results import read_csv, write_run
from cosim.system import Component, Connection, System, SystemDescriptionError


def _system(tmp_path):
    return System(
        "demo",
        (
            Component("duty", tmp_path / "DutyCycle.fmu", {"table": "0 0.1 0; 1 0.1 0"}),
            Component("ctrl", tmp_path / "Ctrl.fmu", {"sample_time": 0.01, "mode_fixed": 1, "enabled": True}),
            Component("act", tmp_path / "Actuator.fmu", {"machine": "backhoe_crowd"}),
        ),
        (Connection("duty.v_cmd", "ctrl.v_cmd"), Connection("ctrl.i_sa", "act.i_sa")),
        step_size=1e-3,
        stop_time=2.5,
    )


def test_ssd_round_trip(tmp_path):
    s = _system(tmp_path)
    p = ssp.write_ssd(s, tmp_path / "SystemStructure.ssd")
    back = ssp.read_ssd(p)
    assert back.name == s.name
    assert [c.name for c in back.components] == ["duty", "ctrl", "act"]
    assert back.components[1].parameters == {"sample_time": 0.01, "mode_fixed": 1, "enabled": True}
    assert back.components[0].parameters["table"] == "0 0.1 0; 1 0.1 0"
    assert back.connections == s.connections
    assert back.step_size == 1e-3 and back.stop_time == 2.5
    assert [c.fmu.name for c in back.components] == [c.fmu.name for c in s.components]


def test_system_validation(tmp_path):
    with pytest.raises(SystemDescriptionError, match="unknown component"):
        System("x", (Component("a", tmp_path / "a.fmu"),), (Connection("a.y", "b.u"),))
    with pytest.raises(SystemDescriptionError, match="connected twice"):
        System("x", (Component("a", tmp_path / "a.fmu"),),
               (Connection("a.y", "a.u"), Connection("a.z", "a.u")))
    with pytest.raises(SystemDescriptionError, match="step_size"):
        System("x", (Component("a", tmp_path / "a.fmu"),), (), step_size=0.0)


def test_vendor_swap(tmp_path):
    s = _system(tmp_path).with_component("ctrl", tmp_path / "Vendor.fmu", sample_time=0.005)
    assert s.component("ctrl").fmu.name == "Vendor.fmu"
    assert s.component("ctrl").parameters["sample_time"] == 0.005
    assert s.component("ctrl").parameters["mode_fixed"] == 1


def _result(tmp_path):
    t = np.linspace(0, 1, 11)
    return RunResult(_system(tmp_path), t, {"act.p_a": 1e6 * t, "ctrl.mode": np.ones_like(t)})


def test_run_folder_atomic_and_complete(tmp_path):
    res = _result(tmp_path)
    out = write_run(tmp_path / "run1", res, {"E_pump": 1.5, "nan": float("nan")})
    assert sorted(os.listdir(out)) == [".imhyd-result", "SystemStructure.ssd", "metrics.json", "results.csv"]
    assert (os.stat(out).st_mode & 0o777) == 0o777 & ~_umask()  # the user's umask, not mkdtemp's 0700
    t, data = read_csv(out / "results.csv")
    np.testing.assert_array_equal(t, res.time)
    np.testing.assert_array_equal(data["act.p_a"], res.data["act.p_a"])
    meta = json.loads((out / "metrics.json").read_text())
    assert meta["metrics"] == {"E_pump": 1.5, "nan": None}
    with pytest.raises(FileExistsError):
        write_run(tmp_path / "run1", res, {})


def _umask():
    m = os.umask(0)
    os.umask(m)
    return m


def test_only_our_result_folders_are_replaced(tmp_path):
    from cosim.errors import InputError

    res = _result(tmp_path)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "keep").write_text("x")
    with pytest.raises(InputError, match="not a result folder of this project"):
        write_run(mine, res, {}, overwrite=True)
    assert (mine / "keep").read_text() == "x"
    f = tmp_path / "afile"
    f.write_text("data")
    with pytest.raises(InputError, match="is a file"):
        write_run(f, res, {}, overwrite=True)
    assert f.read_text() == "data" and not any(p.name.startswith(".afile") for p in tmp_path.iterdir())
    write_run(mine, res, {}, force=True)  # --force: replaced
    assert not (mine / "keep").exists() and (mine / "results.csv").is_file()
    write_run(mine, res, {"E": 2.0}, overwrite=True)  # now it is ours
    assert json.loads((mine / "metrics.json").read_text())["metrics"] == {"E": 2.0}
    empty = tmp_path / "empty"
    empty.mkdir()
    write_run(empty, res, {}, overwrite=True)  # an empty folder is fine


def test_a_kill_between_the_renames_is_recovered(tmp_path):
    import subprocess
    import sys

    res = _result(tmp_path)
    out = write_run(tmp_path / "run", res, {"E": 1.0})
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    # what a writer killed between "OUT -> .OUT.old-PID" and ".OUT.tmp -> OUT" leaves behind
    os.replace(out, tmp_path / f".run.old-{dead}")
    (tmp_path / f".run.tmp-{dead}-abc").mkdir()
    from cosim.results import recover

    recover(tmp_path / "run")
    assert json.loads((out / "metrics.json").read_text())["metrics"] == {"E": 1.0}
    assert not any(p.name.startswith(".run") for p in tmp_path.iterdir())


def test_an_unwritable_out_is_refused_before_the_run(tmp_path):
    from cosim.errors import InputError
    from cosim.results import check_target

    with pytest.raises(InputError, match="cannot write there"):
        check_target("/proc/imhyd_results")
    with pytest.raises(InputError, match="cannot write there"):
        check_target("/sys/x")


def test_failed_write_leaves_nothing(tmp_path):
    res = _result(tmp_path)

    def bad_plots(folder, result):
        raise RuntimeError("plotting failed")

    with pytest.raises(RuntimeError):
        write_run(tmp_path / "run2", res, {}, plots=bad_plots)
    assert not (tmp_path / "run2").exists()
    assert [p for p in os.listdir(tmp_path) if p.startswith(".run2")] == []


def _bound_system(tmp_path, bindings):
    return System(
        "hold",
        (Component("duty", tmp_path / "DutyCycle.fmu", {"table": "0 0 0 0"}),
         Component("actuator", tmp_path / "Actuator.fmu", {"machine": "telehandler_boom", "x0": 0.1}),
         Component("load", tmp_path / "FlexibleBeam.fmu", {"machine": "telehandler_boom", "x0": 0.1, "hold": True})),
        (Connection("load.x", "actuator.x"), Connection("actuator.F_cyl", "load.F_cyl"),
         Connection("duty.M_ext", "load.M_ext")),
        init_bindings=tuple(bindings),
    )


def test_ssd_round_trip_of_init_bindings(tmp_path):
    s = _bound_system(tmp_path, [Connection("load.F_hold", "actuator.F_hold")])
    xml = ssp.to_xml(s)
    back = ssp.from_xml(xml)
    assert back.init_bindings == s.init_bindings
    assert back.connections == s.connections  # the binding is not an ordinary connection
    assert back.component("load").parameters == {"machine": "telehandler_boom", "x0": 0.1, "hold": True}
    # written as our annotation on the ssd:System (an output -> parameter connection is not an
    # allowed SSP 1.0 connection, and libcosim refuses it), with the connectors and their kinds
    import xml.etree.ElementTree as ET
    root = ET.fromstring(xml)
    assert len(root.findall(".//ssd:Connection", ssp.NS)) == 3
    assert root.find("ssd:System/ssd:Annotations/ssc:Annotation", ssp.NS).get("type") == ssp.INIT_BINDING_ANNOTATION
    kinds = {(e.get("name"), c.get("name")): c.get("kind") for e in root.iterfind(".//ssd:Component", ssp.NS)
             for c in e.iterfind(".//ssd:Connector", ssp.NS)}
    assert kinds[("actuator", "F_hold")] == "parameter" and kinds[("load", "F_hold")] == "output"
    # an SSD from another tool: a plain connection into a parameter connector is a binding too
    from lxml import etree
    doc = etree.fromstring(xml)
    sys_el = doc.find("ssd:System", ssp.NS)
    sys_el.remove(sys_el.find("ssd:Annotations", ssp.NS))
    etree.SubElement(sys_el.find("ssd:Connections", ssp.NS), f"{{{ssp.NS['ssd']}}}Connection", startElement="load",
                     startConnector="F_hold", endElement="actuator", endConnector="F_hold")
    assert ssp.from_xml(etree.tostring(doc)).init_bindings == s.init_bindings
    # and through a file, and with_component keeps the bindings
    assert ssp.read_ssd(ssp.write_ssd(s, tmp_path / "s.ssd")).init_bindings == s.init_bindings
    assert s.with_component("actuator", x0=0.2).init_bindings == s.init_bindings


def test_init_binding_validation_and_cycles(tmp_path):
    from cosim.errors import InputError
    from cosim.execution import initialization_order

    ok = _bound_system(tmp_path, [Connection("load.F_hold", "actuator.F_hold")])
    # the source leaves initialization first; otherwise the component order is kept
    assert initialization_order(ok) == ["duty", "load", "actuator"]
    assert initialization_order(_bound_system(tmp_path, [])) == ["duty", "actuator", "load"]
    cyc = _bound_system(tmp_path, [Connection("load.F_hold", "actuator.F_hold"),
                                   Connection("actuator.p_a", "duty.p0"),
                                   Connection("duty.v_cmd", "load.x0_shift")])
    with pytest.raises(InputError, match="cycle") as exc:
        initialization_order(cyc)
    assert "load.F_hold -> actuator.F_hold" in str(exc.value)
    with pytest.raises(InputError, match="own parameter"):
        initialization_order(_bound_system(tmp_path, [Connection("load.F_hold", "load.F_hold0")]))
    with pytest.raises(SystemDescriptionError, match="bound twice"):
        _bound_system(tmp_path, [Connection("load.F_hold", "actuator.F_hold"),
                                 Connection("duty.v_cmd", "actuator.F_hold")])
    with pytest.raises(SystemDescriptionError, match="unknown component"):
        _bound_system(tmp_path, [Connection("beam.F_hold", "actuator.F_hold")])
    with pytest.raises(SystemDescriptionError, match="connection input"):
        _bound_system(tmp_path, [Connection("duty.M_ext", "load.M_ext")])
    with pytest.raises(SystemDescriptionError, match="one or the other"):
        _bound_system(tmp_path, [Connection("actuator.F_cyl", "load.x0")])


def test_master_rejects_a_binding_cycle_before_loading_fmus(tmp_path):
    from cosim.errors import InputError
    from cosim.master import simulate

    cyc = _bound_system(tmp_path, [Connection("load.F_hold", "actuator.F_hold"),
                                   Connection("actuator.p_a", "load.x0_shift")])
    with pytest.raises(InputError, match="cycle"):  # the FMU files do not even exist
        simulate(cyc, ["load.x"])
