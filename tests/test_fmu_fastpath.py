"""The FMU side of the per-step FMI calls (fmu_src/fmubase.py): compiled getters and setters per
list of value references, the NaN screen's one sum, the plants' compiled output publishing.

Each FMU class runs here in-process, without pythonfmu's C++ (its methods are what the C++
calls): the fast path must give what pythonfmu's own per-variable path gives, and every
guarantee of docs/fmu.md must hold on it (an error is logged, never raised; fmi2Set* of an
output or of a fixed parameter after initialization changes nothing)."""
from __future__ import annotations

import math

import pytest
from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

from fmu_src.registry import discover

ENTRIES = {e.name: e for e in discover()}


def _instance(name: str, initialized: bool = True):
    fmu = ENTRIES[name].cls(instance_name="probe", resources=None)
    fmu.setup_experiment(0.0, 1.0)
    if initialized:
        fmu.enter_initialization_mode()
        fmu.exit_initialization_mode()
        assert fmu.initialized, fmu.log_queue
    return fmu


def _vrs(fmu, causality=None, typ="Real"):
    return [vr for vr, sv in fmu.vars.items()
            if fmu._var_by_name[sv.name].fmi_type() == typ
            and (causality is None or fmu._var_by_name[sv.name].causality == causality)]


def _errors(fmu):
    return [m.msg for m in fmu.log_queue if m.status >= Fmi2Status.error]


@pytest.mark.parametrize("name", sorted(ENTRIES))
def test_getters_give_what_pythonfmu_gives(name):
    fmu = _instance(name)
    fmu.do_step(0.0, 1e-3)
    for typ, fast, slow in (("Real", fmu.get_real, Fmi2Slave.get_real),
                            ("Integer", fmu.get_integer, Fmi2Slave.get_integer),
                            ("Boolean", fmu.get_boolean, Fmi2Slave.get_boolean)):
        vrs = _vrs(fmu, typ=typ)
        for sel in (vrs, vrs[::-1], vrs[:1], vrs + vrs[:2]):  # any order, repeats, one
            got = fast(sel)
            assert type(got) is list and len(got) == len(sel)
            assert got == slow(fmu, sel) and [type(v) for v in got] == [type(v) for v in slow(fmu, sel)]
            assert fast(sel) == got  # the second call: the compiled accessor
    assert fmu.get_real([]) == [] and not _errors(fmu)


@pytest.mark.parametrize("name", sorted(ENTRIES))
def test_setters_set_inputs_and_refuse_everything_else(name):
    fmu = _instance(name)
    ins = _vrs(fmu, "input")
    if ins:
        vals = [0.25 * (i + 1) for i in range(len(ins))]
        for _ in range(2):  # compiled on the first call, used on the second
            fmu.set_real(ins, vals)
            assert fmu.get_real(ins) == vals and not _errors(fmu)
        fmu.set_real(ins[:1], [3])  # converted as pythonfmu's path converts
        assert type(getattr(fmu, fmu.vars[ins[0]].name)) is float
    outs = _vrs(fmu, "output")
    fixed = [vr for vr in _vrs(fmu, "parameter") if fmu._var_by_name[fmu.vars[vr].name].variability == "fixed"]
    cases = ([[outs[0]]] if outs else []) + [[vr] for vr in fixed[:1]] + ([[ins[0], outs[0]]] if ins and outs else [])
    assert cases
    for sel in cases:
        before = fmu.get_real(sel)
        fmu.log_queue.clear()
        fmu.set_real(sel, [12345.0] * len(sel))
        assert fmu.get_real(sel) == before, sel  # nothing changed, not even the input of a mixed list
        assert any("cannot set" in m for m in _errors(fmu)), fmu.log_queue


def test_a_fixed_parameter_is_settable_before_initialization_only():
    fmu = _instance("Actuator", initialized=False)
    vr = next(vr for vr, sv in fmu.vars.items() if sv.name == "x0")
    fmu.set_real([vr], [0.2])
    fmu.set_real([vr], [0.3])
    assert fmu.x0 == 0.3 and not _errors(fmu)
    fmu.enter_initialization_mode()
    fmu.exit_initialization_mode()
    fmu.set_real([vr], [0.1])
    assert fmu.x0 == 0.3 and any("fixed parameter" in m for m in _errors(fmu))


def test_bad_calls_are_logged_errors_not_exceptions():
    fmu = _instance("Actuator")
    real = _vrs(fmu)
    ints = _vrs(fmu, typ="Integer")
    assert all(math.isnan(v) for v in fmu.get_real([999]))  # unknown value reference
    assert all(math.isnan(v) for v in fmu.get_real(real[:1] + ints[:1]))  # an Integer through get_real
    assert fmu.get_integer(real[:1]) == [0]
    n = len(_errors(fmu))
    assert n == 3, fmu.log_queue
    # a value that does not convert: the compiled getter of these references fails, the checked
    # path logs the error and the caller gets NaN (pythonfmu's C++ would otherwise see the exception)
    fmu.get_real(real[:3])
    name = fmu.vars[real[1]].name
    setattr(fmu, name, "not a number")
    assert all(math.isnan(v) for v in fmu.get_real(real[:3])) and len(_errors(fmu)) == n + 1
    ins = _vrs(fmu, "input")
    before = fmu.get_real(ins)
    fmu.set_real(ins, ["x"] * len(ins))  # converts every value before it assigns any
    assert fmu.get_real(ins) == before and len(_errors(fmu)) == n + 2
    fmu.set_real(ins, [1.0])  # fewer values than references: pythonfmu's path (zip)
    assert fmu.get_real(ins[:1]) == [1.0]


def test_the_nan_screen_finds_each_bad_input_and_lets_finite_ones_through():
    fmu = _instance("Actuator")
    ins = _vrs(fmu, "input")
    assert fmu.do_step(0.0, 1e-3) is True
    for bad in (math.nan, math.inf, -math.inf, "x"):
        fmu.log_queue.clear()
        old = fmu.get_real(ins)
        setattr(fmu, fmu.vars[ins[3]].name, bad)
        assert fmu.do_step(1e-3, 1e-3) is False  # policy "discard"
        msgs = [m for m in fmu.log_queue if m.status == Fmi2Status.discard]
        assert msgs and fmu.vars[ins[3]].name in msgs[0].msg and "step discarded" in msgs[0].msg
        fmu.set_real(ins, old)
    # finite values whose sum overflows take the input-by-input check, and step
    fmu2 = _instance("RigidMass")
    fmu2.F_cyl, fmu2.F_ext = 1.7e308, 1.7e308  # sum inf (no net force): the loop finds nothing wrong
    assert fmu2.do_step(0.0, 1e-3) is True and not _errors(fmu2) and fmu2.a == 0.0


def test_a_controller_answers_a_nan_measurement_with_its_safe_output():
    fmu = _instance("ControllerPE")  # no screen in the base: the controller's own fault logic
    fmu.p_a = math.nan
    assert fmu.do_step(0.0, 0.01) is True and fmu.fault == 1
    assert any(m.status == Fmi2Status.warning for m in fmu.log_queue)


def test_the_actuator_publishes_the_outputs_of_its_model():
    # the compiled publisher from output_array() against the outputs dict of FourValveActuator.step
    from fmu_src.plantvars import ACTUATOR_OUTPUTS, publish_actuator_outputs

    a, b = _instance("Actuator"), _instance("Actuator")
    for fmu in (a, b):
        fmu.i_sa, fmu.i_bt, fmu.p_s_cmd = 1.0, 1.2, 12e6
    for k in range(30):
        a.do_step(k * 1e-3, 1e-3)
        o = b.model.step(1e-3, dict(i_sa=b.i_sa, i_sb=b.i_sb, i_at=b.i_at, i_bt=b.i_bt, p_s_cmd=b.p_s_cmd,
                                     p_r_cmd=b.p_r_cmd, x=b.x, v=b.v))
        publish_actuator_outputs(b, o)
        b.dF_dx, b.dF_dv = float(o["dF_dx"]), float(o["dF_dv"])
        names = [n for n, _, _ in ACTUATOR_OUTPUTS] + ["cavitation", "over_rated", "dF_dx", "dF_dv"]
        for n in names:
            assert getattr(a, n) == getattr(b, n) and type(getattr(a, n)) is type(getattr(b, n)), n


def _counting(name):
    cls = ENTRIES[name].cls
    sub = type(cls.__name__, (cls,), {"builds": 0, "build": lambda self: (setattr(self, "builds", self.builds + 1),
                                                                              cls.build(self))[1]})
    fmu = sub(instance_name="probe", resources=None)
    fmu.setup_experiment(0.0, 1.0)
    return fmu


def test_exit_reuses_the_enter_build_only_when_nothing_it_reads_changed():
    # the Actuator's build reads parameters only: inputs set during initialization keep the build
    a = _counting("Actuator")
    a.enter_initialization_mode()
    a.set_real(_vrs(a, "input"), [0.5] * len(_vrs(a, "input")))
    a.exit_initialization_mode()
    assert a.builds == 1 and a.initialized
    ref = _instance("Actuator")
    assert a.get_real(_vrs(a, "output")) == ref.get_real(_vrs(ref, "output"))
    # a parameter set in between (an init binding): built again, with it
    b = _counting("Actuator")
    b.enter_initialization_mode()
    b.x0 = 0.2
    b.exit_initialization_mode()
    assert b.builds == 2 and b.model.y is not None
    # the RigidMass's build reads its external force (hold): an input change builds again ...
    m = _counting("RigidMass")
    m.enter_initialization_mode()
    m.F_ext = 5000.0
    m.exit_initialization_mode()
    assert m.builds == 2 and m.F_hold == 5000.0
    # ... and -0.0 is not 0.0 (the key compares bits)
    z = _counting("RigidMass")
    z.enter_initialization_mode()
    z.F_ext = -0.0
    z.exit_initialization_mode()
    assert z.builds == 2
    # a failed build at enter is built (and reported) at exit
    d = _counting("DutyCycle")
    d.table = "0 0 0; 0 1 2"
    d.enter_initialization_mode()
    d.exit_initialization_mode()
    assert d.builds == 2 and not d.initialized and any("table" in e for e in _errors(d))
