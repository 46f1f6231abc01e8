"""Bit-exact save/restore of FourValveActuator (fmi2Get/SetFMUstate semantics).

Run to t1, save, run to t2, restore, run to t2 again: every output equal
(== on floats), in the same object and in a fresh one.  The stepper's memory
(next step size, the point where the reused Jacobian was evaluated) is part
of the state (models/hydraulics/integrator.py, "Memory and bit-exact restarts").
"""
import numpy as np
import pytest

from models.hydraulics import FourValveActuator, current_for_conductance
from models.hydraulics.actuator import FULL_STATE_NAMES, N_PHYS, N_STATE
from models.machines import ParameterError, load_machine


def _schedule(m, mode):
    V = m.valves
    c = lambda vp, f, fwd=True: current_for_conductance(vp, f * vp.K_max, forward=fwd)  # noqa: E731
    if mode == "PE":
        on = dict(i_sa=c(V.sa, 0.6), i_bt=c(V.bt, 0.6), i_sb=0.0, i_at=0.0, p_s_cmd=12e6, F_ext=5e3)
    else:  # HSRE, valves wide open at small dp
        on = dict(i_sa=c(V.sa, 1.0), i_sb=c(V.sb, 1.0, False), i_at=0.0, i_bt=0.0, p_s_cmd=12e6, F_ext=5e3)
    off = dict(on, i_sa=0.0, i_sb=0.0, i_at=0.0, i_bt=0.0)
    # a valve command change inside the continued interval exercises Jacobian refreshes
    return lambda t: on if t < 0.35 else off


def _run(act, sch, t0, n, dt=1e-3):
    return [act.step(dt, sch(t0 + k * dt)) for k in range(n)]


def _same(o1, o2):
    assert len(o1) == len(o2)
    for a, b in zip(o1, o2):
        assert a.keys() == b.keys()
        for k in a:
            assert a[k] == b[k], (k, a[k], b[k])


@pytest.mark.parametrize("machine", ["backhoe_crowd", "telehandler_extender"])
@pytest.mark.parametrize("mode", ["PE", "HSRE"])
def test_restore_continues_bit_for_bit(machine, mode):
    m = load_machine(machine)
    sch = _schedule(m, mode)
    a = FourValveActuator(m, x0=0.1 * m.cylinder.stroke)
    _run(a, sch, 0.0, 200)  # to t1 = 0.2 s
    s1 = a.get_state()
    assert s1.shape == (N_STATE,) and len(FULL_STATE_NAMES) == N_STATE
    o_first = _run(a, sch, 0.2, 300)  # to t2 = 0.5 s (valves close at 0.35 s)
    s2 = a.get_state()
    assert o_first[-1]["t"] == pytest.approx(0.5)
    assert s1[FULL_STATE_NAMES.index("jac_valid")] == 1.0
    a.set_state(s1)
    o_again = _run(a, sch, 0.2, 300)
    _same(o_first, o_again)
    np.testing.assert_array_equal(a.get_state(), s2)
    # a fresh instance given the state continues identically too
    b = FourValveActuator(m, x0=0.5 * m.cylinder.stroke)
    _run(b, sch, 0.0, 17)  # a different history, overwritten by set_state
    b.set_state(s1)
    o_fresh = _run(b, sch, 0.2, 300)
    _same(o_first, o_fresh)
    np.testing.assert_array_equal(b.get_state(), s2)
    # the stepper memory matters: restoring the physical state alone is close, not identical
    c = FourValveActuator(m, x0=0.1 * m.cylinder.stroke)
    c.set_inputs(**sch(0.2))
    c.set_state(s1[:N_PHYS])
    o_phys = _run(c, sch, 0.2, 300)
    v1 = np.array([o["v"] for o in o_first])
    v3 = np.array([o["v"] for o in o_phys])
    assert not np.array_equal(v1, v3)
    np.testing.assert_allclose(v3, v1, rtol=0, atol=2e-3 * np.abs(v1).max())


def test_restore_without_mechanics_bit_for_bit():
    """The Actuator-FMU configuration (x, v inputs) restores exactly as well."""
    m = load_machine("backhoe_crowd")
    sch = _schedule(m, "PE")
    a = FourValveActuator(m, x0=0.1 * m.cylinder.stroke, mechanics=False)
    x = 0.1 * m.cylinder.stroke

    def run(act, t0, n):
        out = []
        for k in range(n):
            t = t0 + k * 1e-3
            v = 0.2 * np.sin(8.0 * t)
            out.append(act.step(1e-3, dict(sch(t), x=x + 0.025 * (1 - np.cos(8.0 * t)), v=v)))
        return out

    run(a, 0.0, 150)
    s1 = a.get_state()
    o1 = run(a, 0.15, 250)
    b = FourValveActuator(m, x0=0.1 * m.cylinder.stroke, mechanics=False)
    b.set_state(s1)
    _same(o1, run(b, 0.15, 250))


def test_state_holds_inputs_and_memory_and_rejects_bad_memory():
    m = load_machine("backhoe_crowd")
    sch = _schedule(m, "PE")
    a = FourValveActuator(m, x0=0.1 * m.cylinder.stroke)
    _run(a, sch, 0.0, 50)
    s = a.get_state()
    names = list(FULL_STATE_NAMES)
    assert s[names.index("u_p_s_cmd")] == 12e6
    assert s[names.index("jac_valid")] == 1.0
    assert 0.0 < s[names.index("h_next")] < 1.0
    # a partial-input step after restore uses the restored held inputs
    b = FourValveActuator(m, x0=0.1 * m.cylinder.stroke)
    b.set_state(s)
    _same([a.step(1e-3)], [b.step(1e-3)])
    bad = s.copy()
    bad[names.index("h_next")] = 0.0
    with pytest.raises(ParameterError, match="step size"):
        b.set_state(bad)
    bad = s.copy()
    bad[names.index("zJ_w_a")] = np.nan
    with pytest.raises(ParameterError, match="zJ_w_a"):
        b.set_state(bad)
    bad = s.copy()
    bad[names.index("u_i_sa")] = 99.0
    with pytest.raises(ParameterError, match="u_i_sa"):
        b.set_state(bad)
    with pytest.raises(ParameterError, match="shape"):
        b.set_state(s[:-1])
    # the physical part alone is accepted: the stepper restarts without a Jacobian
    c = FourValveActuator(m, x0=0.1 * m.cylinder.stroke)
    c.set_state(s[:N_PHYS])
    assert c.get_state()[names.index("jac_valid")] == 0.0
    assert c.t == pytest.approx(0.05)


def test_reset_restarts_deterministically():
    m = load_machine("telehandler_extender")
    sch = _schedule(m, "HSRE")
    a = FourValveActuator(m, x0=0.1 * m.cylinder.stroke)
    o1 = _run(a, sch, 0.0, 120)
    a.reset(x0=0.1 * m.cylinder.stroke)
    a.set_inputs(p_s_cmd=m.pump.p_min, F_ext=m.load.F_ext)
    a.set_inputs(i_sa=0.0, i_sb=0.0, i_at=0.0, i_bt=0.0)
    _same(o1, _run(a, sch, 0.0, 120))
