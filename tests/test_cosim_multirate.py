"""Multirate: a component stepped at its own step (Component.step) gives the same results as the
single-rate run when it is a sampled component (holds its outputs between samples).

Why (cosim.algorithms, docs/architecture.md "Multirate"): a controller samples at t_k = k Ts at the
beginning of the doStep that contains t_k and its outputs are visible after that doStep.  Stepped
every 1 ms, it samples in the Gauss-Seidel step from t_k (inputs: its predecessors' values at
t_k + h, its successors' at t_k), the stages after it see the new outputs in the same step, and the
nine steps after only hold them.  Stepped once from t_k to t_k + Ts in the same place of the same
Gauss-Seidel step, it reads the same inputs at the same moment, publishes the same outputs at the
same moment, and they do not change until t_k + Ts: the same values at every communication point.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.algorithms import Adaptive, Schedule
from cosim.errors import InputError
from cosim.master import simulate
from cosim.system import Component, Connection, System, SystemDescriptionError
from mock_slaves import MockSlave, mock_execution

TS = 0.01  # the sampled component's period
DT = 1e-3


def sampled_loop():
    """cmd (a ramp) -> ctrl (samples cmd - x every TS, holds gain * error) -> plant (x' = u) -> ctrl.

    ``ctrl`` samples like models.control: index floor(t / TS + 1e-6), a call whose index is not
    newer holds the output; its memory (last index) travels with get/set_state (rollback)."""
    def cmd_step(s, t, h):
        s["y"] = 0.5 * (t + h)

    def ctrl_step(s, t, h):
        s.calls_t = getattr(s, "calls_t", []) + [(t, h)]
        k = math.floor(t / s["sample_time"] + 1e-6)
        if k > s.memory:
            s.memory = k
            s["u"] = 40.0 * (s["r"] - s["x"])

    def plant_step(s, t, h):
        s["x"] = s["x"] + h * s["u"] - 0.3 * h * s["x"]

    cmd = MockSlave("cmd", {"y": ("output", 0.0)}, cmd_step)
    ctrl = MockSlave("ctrl", {"r": ("input", 0.0), "x": ("input", 0.0), "u": ("output", 0.0),
                              "sample_time": ("parameter", TS)}, ctrl_step)
    ctrl.memory = -1
    plant = MockSlave("plant", {"u": ("input", 0.0), "x": ("output", 0.0), "v": ("output", 0.0)}, plant_step)
    slaves = {"cmd": cmd, "ctrl": ctrl, "plant": plant}
    conns = (Connection("cmd.y", "ctrl.r"), Connection("plant.x", "ctrl.x"), Connection("ctrl.u", "plant.u"))
    return slaves, conns


def _system(step=None, t_end=0.2):
    comps = tuple(Component(n, f"/mock/{n}.fmu", step=step if n == "ctrl" else None) for n in ("cmd", "ctrl", "plant"))
    return System("mr", comps, sampled_loop()[1], DT, t_end)


def _run(step, scheme="gauss-seidel", t_end=0.2, **kw):
    slaves, _ = sampled_loop()
    res = simulate(_system(step, t_end), ["cmd.y", "ctrl.u", "plant.x"], progress=False,
                   execution=mock_execution(slaves), scheme=scheme() if callable(scheme) else scheme, **kw)
    return res, slaves


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi", "gauss-seidel+x1", "jacobi+x2",
                                    lambda: Adaptive(rtol=1e-3, h0=DT, h_max=TS, sync=TS)])
def test_a_sampled_component_at_its_own_step_gives_identical_results(scheme):
    single, s1 = _run(None, scheme)
    for step in (TS, "sample_time"):
        multi, s2 = _run(step, scheme)
        np.testing.assert_array_equal(multi.time, single.time)
        for k in single.data:
            np.testing.assert_array_equal(multi[k], single[k], err_msg=k)
        # the controller stepped once per sample, from each t_k to t_k + TS (fixed steps)
        calls = s2["ctrl"].calls_t
        assert len(calls) < len(s1["ctrl"].calls_t) / 2
    if not callable(scheme):
        assert len(calls) == 20
        assert [t for t, _ in calls] == pytest.approx([k * TS for k in range(20)])
        assert all(h == pytest.approx(TS) for _, h in calls)
    assert np.ptp(single["ctrl.u"]) > 0.1  # the loop does something


def test_the_last_step_of_a_slow_component_ends_at_the_stop_time():
    res, slaves = _run(TS, t_end=0.025)
    calls = slaves["ctrl"].calls_t
    assert [t for t, _ in calls] == pytest.approx([0.0, 0.01, 0.02])
    assert calls[-1][1] == pytest.approx(0.005) and res.time[-1] == 0.025
    assert calls[0][0] + calls[0][1] == pytest.approx(0.01)


def test_multirate_off_steps_everything_every_step():
    res, slaves = _run(TS, multirate=False)
    assert len(slaves["ctrl"].calls_t) == 200


def test_schedule_patterns():
    s = Schedule((1, 10, 1, 4), DT, 1.0)
    assert s.period == 20 and s.multirate
    assert s.masks[s.pattern[0]] == (True, True, True, True)
    assert s.masks[s.pattern[1]] == (True, False, True, False)
    assert s.masks[s.pattern[4]] == (True, False, True, True)
    assert s.masks[s.pattern[10]] == (True, True, True, False)
    assert len(s.masks) == 4
    assert not Schedule((1, 1)).multirate
    with pytest.raises(InputError, match="repeat only every"):
        Schedule((1, 997, 991, 983), DT)


# ----------------------------------------------------------------------------- the description
def test_a_component_step_is_validated_and_named():
    with pytest.raises(SystemDescriptionError, match=r"component 'ctrl': step must be a finite number.*-0\.01"):
        Component("ctrl", "/x.fmu", step=-0.01)
    with pytest.raises(SystemDescriptionError, match=r"component 'ctrl': step must be .*'1 ms'"):
        Component("ctrl", "/x.fmu", step="1 ms")
    with pytest.raises(SystemDescriptionError,
                       match=r"component 'ctrl': step 0\.0015 s is not a positive multiple of the system step 0\.001 s"):
        _system(0.0015)
    with pytest.raises(SystemDescriptionError, match=r"component 'ctrl': step 0\.0005 s is not a positive multiple"):
        _system(0.0005)
    assert _system(0.01).component("ctrl").step == 0.01
    assert _system(TS).single_rate().component("ctrl").step is None
    assert _system(None).with_steps(ctrl=0.002).component("ctrl").step == 0.002
    # a run step that does not divide a component's step given in seconds: an input error
    with pytest.raises(InputError, match=r"component 'ctrl': step 0\.01 s is not a positive multiple of the run's "
                                         r"step 0\.003 s"):
        _run(TS, step_size=0.003)


def test_a_step_from_a_parameter_falls_back_to_the_system_step_with_a_note():
    res, slaves = _run("sample_time", step_size=0.003, t_end=0.03)
    assert len(slaves["ctrl"].calls_t) == 10 and "ctrl: sample_time = 0.01 s is not a multiple" in res.note
    slaves, _ = sampled_loop()
    system = _system("sample_time").with_component("ctrl", sample_time=0.005)  # the parameter as set wins
    simulate(system, ["plant.x"], progress=False, execution=mock_execution(slaves))
    assert len(slaves["ctrl"].calls_t) == 40


def test_component_steps_travel_through_the_ssd(tmp_path):
    from cosim.system import ssp, xmlsafe

    s = _system(None).with_steps(ctrl=0.01, plant="sample_time")
    xml = ssp.to_xml(s)
    root = xmlsafe.parse(xml, "t")
    assert xmlsafe.problems(root) == []  # schema-valid
    ann = root.findall(".//ssd:Component/ssd:Annotations/ssc:Annotation", ssp.NS)
    assert [a.get("type") for a in ann] == [ssp.RATE_ANNOTATION] * 2
    back = ssp.from_xml(xml)
    assert [c.step for c in back.components] == [None, 0.01, "sample_time"]
    # a foreign SSD (no annotation) is single-rate
    assert [c.step for c in ssp.from_xml(ssp.to_xml(_system(None))).components] == [None, None, None]
    bad = xml.replace(b'step="0.01"', b'step="-1"')
    with pytest.raises(SystemDescriptionError, match="step must be a positive number"):
        ssp.from_xml(bad)


# ----------------------------------------------------------------------------- the real system
def test_crowd_multirate_is_bit_identical_to_single_rate(fmu_dir):
    """The shipped crowd scenario: the controller at its 10 ms sample time (the default) against
    every component at 1 ms: every output of every FMU, at every communication point, identical."""
    from cosim.execution import Execution
    from cosim.scenarios import build_system, scenario

    system = build_system(scenario("crowd_air"), fmu_dir=fmu_dir)
    assert system.component("controller").step == "sample_time"
    with Execution(system, stop_time=1.0) as ex:
        assert ex.rates(1e-3) == ([1, 10, 1, 1], [])
        assert ex.rates(2e-3)[0] == [1, 5, 1, 1] and ex.rates(1e-3, multirate=False)[0] == [1, 1, 1, 1]
        rates, notes = ex.rates(3e-3)
        assert rates == [1, 1, 1, 1] and "not a multiple" in notes[0]
    multi = simulate(system, None, progress=False)  # None: every output of every instance
    single = simulate(system, None, progress=False, multirate=False)
    assert multi.time[-1] == 7.0 and len(multi.data) > 30
    np.testing.assert_array_equal(multi.time, single.time)
    diff = {k: float(np.max(np.abs(multi[k] - single[k]))) for k in single.data}
    assert max(diff.values()) == 0.0, {k: v for k, v in diff.items() if v}
    assert np.max(single["load.x"]) > 0.5 and len(np.unique(single["controller.mode"])) >= 1
    # and so is Jacobi (what native engines do), over the first second
    a = simulate(system, ["load.v", "controller.i_sa", "actuator.p_a"], stop_time=1.0, scheme="jacobi",
                 progress=False)
    b = simulate(system, ["load.v", "controller.i_sa", "actuator.p_a"], stop_time=1.0, scheme="jacobi",
                 progress=False, multirate=False)
    for k in b.data:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
