"""FMI 2.0 rules at every FMU's boundary, in a plain fmpy host (issue 11 item 9):
the GUID is checked, only inputs and parameters can be set, outputs are readable in
initialization mode."""
from __future__ import annotations

import ctypes
import shutil

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave



def _open(path, guid=None, name="probe"):
    md = read_model_description(str(path))
    d = extract(str(path))
    s = FMU2Slave(guid=guid or md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    return md, d, s


def _vr(md, name):
    return next(v.valueReference for v in md.modelVariables if v.name == name)


@pytest.mark.parametrize("fmu", ["DutyCycle", "Actuator", "ControllerPE", "FlexibleBeam"])
def test_a_foreign_guid_is_refused(built_fmus, fmu):
    md, d, s = _open(built_fmus[fmu], guid="{00000000-0000-0000-0000-000000000000}")
    try:
        with pytest.raises(Exception, match="instantiate"):
            s.instantiate()
    finally:
        shutil.rmtree(d, ignore_errors=True)
    md, d, s = _open(built_fmus[fmu])  # its own GUID still works
    try:
        s.instantiate()
        s.freeInstance()
    finally:
        shutil.rmtree(d, ignore_errors=True)


def test_setting_an_output_or_a_fixed_parameter_after_init_is_an_error(built_fmus):
    md, d, s = _open(built_fmus["Actuator"])
    try:
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        fn = s._functions["fmi2SetReal"]
        before = s.getReal([_vr(md, "F_cyl")])[0]
        vr = (ctypes.c_uint * 1)(_vr(md, "F_cyl"))
        status = fn(s.component, vr, 1, (ctypes.c_double * 1)(12345.0))
        assert status == 3  # fmi2Error
        assert s.getReal([_vr(md, "F_cyl")])[0] == before  # and nothing changed
        vr = (ctypes.c_uint * 1)(_vr(md, "x0"))  # a fixed parameter, after initialization
        assert fn(s.component, vr, 1, (ctypes.c_double * 1)(0.3)) == 3
        vr = (ctypes.c_uint * 1)(_vr(md, "i_sa"))  # an input: fine
        assert fn(s.component, vr, 1, (ctypes.c_double * 1)(0.5)) == 0
        s.terminate()
        s.freeInstance()
    finally:
        shutil.rmtree(d, ignore_errors=True)


def test_outputs_are_readable_in_initialization_mode(built_fmus):
    # a host that propagates values during initialization (FMPy's container FMU does) must read
    # the real initial outputs: DutyCycle's F_ext -8000 (not 0), the controller's standby p_s_cmd
    md, d, s = _open(built_fmus["DutyCycle"])
    try:
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.setString([_vr(md, "table")], ["0 0 -8000; 0.2 0.1389 -8000"])
        s.enterInitializationMode()
        assert s.getReal([_vr(md, "F_ext")])[0] == -8000.0
        s.exitInitializationMode()
        s.terminate()
        s.freeInstance()
    finally:
        shutil.rmtree(d, ignore_errors=True)
    md, d, s = _open(built_fmus["ControllerPE"])
    try:
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        p_s_cmd = s.getReal([_vr(md, "p_s_cmd")])[0]
        s.exitInitializationMode()
        assert p_s_cmd == s.getReal([_vr(md, "p_s_cmd")])[0] and p_s_cmd > 1e6  # standby, 3 MPa
        s.terminate()
        s.freeInstance()
    finally:
        shutil.rmtree(d, ignore_errors=True)
