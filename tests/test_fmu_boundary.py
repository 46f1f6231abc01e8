"""FMI 2.0 rules at every FMU's boundary, in a plain fmpy host (issue 11 item 9):
the GUID is checked, only inputs and parameters can be set, outputs are readable in
initialization mode."""
from __future__ import annotations

import contextlib
import ctypes
import shutil

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave



@contextlib.contextmanager
def _opened(path, guid=None, name="probe"):
    """(model description, FMU2Slave) of the FMU at ``path``, extracted for the ``with`` block only."""
    md = read_model_description(str(path))
    d = extract(str(path))
    s = FMU2Slave(guid=guid or md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    try:
        yield md, s
    finally:
        shutil.rmtree(d, ignore_errors=True)


@contextlib.contextmanager
def _set_up(path):
    """(model description, FMU2Slave) of the FMU at ``path``, instantiated and set up at t = 0 for
    the ``with`` block, then terminated and freed (left as is if the block fails)."""
    with _opened(path) as (md, s):
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        yield md, s
        s.terminate()
        s.freeInstance()


def _vr(md, name):
    return next(v.valueReference for v in md.modelVariables if v.name == name)


@pytest.mark.parametrize("fmu", ["DutyCycle", "Actuator", "ControllerPE", "FlexibleBeam"])
def test_a_foreign_guid_is_refused(built_fmus, fmu):
    with _opened(built_fmus[fmu], guid="{00000000-0000-0000-0000-000000000000}") as (md, s):
        with pytest.raises(Exception, match="instantiate"):
            s.instantiate()
    with _opened(built_fmus[fmu]) as (md, s):  # its own GUID still works
        s.instantiate()
        s.freeInstance()


def test_setting_an_output_or_a_fixed_parameter_after_init_is_an_error(built_fmus):
    with _set_up(built_fmus["Actuator"]) as (md, s):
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


def test_outputs_are_readable_in_initialization_mode(built_fmus):
    # a host that propagates values during initialization (FMPy's container FMU does) must read
    # the real initial outputs: DutyCycle's F_ext -8000 (not 0), the controller's standby p_s_cmd
    with _set_up(built_fmus["DutyCycle"]) as (md, s):
        s.setString([_vr(md, "table")], ["0 0 -8000; 0.2 0.1389 -8000"])
        s.enterInitializationMode()
        assert s.getReal([_vr(md, "F_ext")])[0] == -8000.0
        s.exitInitializationMode()
    with _set_up(built_fmus["ControllerPE"]) as (md, s):
        s.enterInitializationMode()
        p_s_cmd = s.getReal([_vr(md, "p_s_cmd")])[0]
        s.exitInitializationMode()
        assert p_s_cmd == s.getReal([_vr(md, "p_s_cmd")])[0] and p_s_cmd > 1e6  # standby, 3 MPa
