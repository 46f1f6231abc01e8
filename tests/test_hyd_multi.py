"""Several actuators on one pump (models/hydraulics/multi.py, thesis 5.4.x, fig. 5.10)."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from models.hydraulics import FourValveActuator, current_for_conductance
from models.hydraulics.multi import PumpStation, reducing_valve_outlet
from models.machines import ParameterError, load_machine

M = load_machine("telehandler_extender")
DT = 1e-3


def test_one_actuator_reduces_to_the_single_pump():
    """Fed with one actuator's valve flow Q_s, the station's p_sys is that actuator's p_s."""
    m = load_machine("backhoe_crowd")
    V = m.valves
    c = lambda vp, f: current_for_conductance(vp, f * vp.K_max)  # noqa: E731
    a = FourValveActuator(m, x0=0.1 * m.cylinder.stroke)
    st_ = PumpStation.from_machine(m, names=("crowd",))

    def sch(t):  # request steps up, PE stroke (pump saturates at start), request steps down
        on = t < 0.6
        return dict(i_sa=c(V.sa, 0.8) if on else 0.0, i_bt=c(V.bt, 0.8) if on else 0.0, i_sb=0.0,
                    i_at=0.0, p_s_cmd=(14e6 if t < 0.4 else 9e6) if on else 3e6, F_ext=5e3)

    o = a.outputs()
    ps, psys, Pa, Ps = [], [], [], []
    for k in range(1000):
        u = sch(k * DT)
        Q0 = o["Q_s"]
        o = a.step(DT, u)
        # the flow the valves drew over the step (trapezoid of the sampled Q_s)
        so = st_.step(DT, [u["p_s_cmd"]], [0.5 * (Q0 + o["Q_s"])])
        ps.append(o["p_s"]), psys.append(so["p_sys"]), Pa.append(o["E_pump"]), Ps.append(so["E_pump"])
        assert so["p_s_crowd"] == so["p_sys"]  # one actuator: no reduction
    ps, psys = np.array(ps), np.array(psys)
    assert np.sqrt(np.mean((ps - psys) ** 2)) < 0.005 * ps.max()
    assert Ps[-1] == pytest.approx(Pa[-1], rel=0.005)
    assert so["E_prv_total"] == pytest.approx(0.0, abs=1e-6 * so["E_pump"])


def test_first_order_lag_and_flow_saturation_closed_forms():
    """Unsaturated: p_sys = p_set + (p0 - p_set) exp(-t/tau); saturated: dp/dt = B/V (q_max - Q)."""
    pump = M.pump
    s = PumpStation.from_machine(M, names=("ext", "boom"))
    p0, Q = pump.p_min, 0.2 * pump.q_max
    for k in range(100):
        o = s.step(DT, [12e6, 5e6], [0.1 * pump.q_max, 0.1 * pump.q_max])
    t = 100 * DT
    want = 12e6 + (p0 - 12e6) * math.exp(-t / pump.tau)
    assert o["p_sys"] == pytest.approx(want, rel=2e-4)
    assert o["Q_total"] == pytest.approx(Q)
    # draw more than q_max: the pump saturates, p_sys falls linearly (constant B)
    s2 = PumpStation.from_machine(M, names=("ext", "boom"), p_sys0=10e6)
    Qd = 0.7 * pump.q_max
    o = s2.step(0.02, [10e6, 10e6], [Qd, Qd])
    B = M.fluid.bulk_modulus
    assert M.fluid.air_fraction == 0.0
    assert o["p_sys"] == pytest.approx(10e6 - B / s2.V * (2 * Qd - pump.q_max) * 0.02, rel=1e-3)
    assert o["Q_pump"] == pytest.approx(pump.q_max, rel=1e-9)


def test_lower_request_sees_its_own_request_not_the_system_pressure():
    s = PumpStation.from_machine(M, names=("ext", "boom"))
    Qe, Qb = 2e-4, 5e-4
    for _ in range(600):
        o = s.step(DT, [6e6, 15e6], [Qe, Qb])
    assert o["p_sys"] == pytest.approx(15e6, rel=1e-5)  # largest request (12 tau: e^-12 left)
    assert o["p_s_boom"] == o["p_sys"]
    assert o["p_s_ext"] == 6e6  # exactly its own request
    assert o["P_prv_ext"] == pytest.approx((o["p_sys"] - 6e6) * Qe)
    assert o["P_prv_boom"] == pytest.approx(0.0, abs=1e-6 * o["P_pump"])
    # steady: P_pump = p_sys x total flow
    assert o["P_pump"] == pytest.approx(o["p_sys"] * (Qe + Qb), rel=1e-5)
    # requests below standby are raised to p_min; above p_max clipped
    o = s.step(DT, [1.0, 40e6], [Qe, Qb])
    assert o["p_set"] == M.pump.p_max
    assert o["p_s_ext"] == M.pump.p_min


def test_power_balance_closes_and_compression_energy_is_the_state_function():
    s = PumpStation.from_machine(M, names=("ext", "boom"))
    s0 = s.get_state()
    rng = np.random.default_rng(1)
    for k in range(400):  # changing requests and draws, incl. a reverse (regenerating) flow
        if k % 50 == 0:
            req = rng.uniform(2e6, 20e6, 2)
            Q = rng.uniform(-0.05, 0.6, 2) * M.pump.q_max
        s.step(DT, req, Q)
    pb = s.power_balance(s0, s.get_state())
    assert pb["E_pump"] > 100.0
    assert abs(pb["residual"]) < 1e-6 * pb["E_pump"]
    assert all(pb[f"E_prv_{k}"] >= 0.0 for k in s.names)
    # compression work of a constant-B node = V (p1^2 - p0^2) / (2 B), an independent state function
    B = M.fluid.bulk_modulus
    p0, p1 = s0[0], s.get_state()[0]
    assert pb["E_compression"] == pytest.approx(s.V * (p1**2 - p0**2) / (2 * B), rel=1e-3, abs=1e-3)


@settings(max_examples=30)
@given(st.floats(-1e6, 30e6), st.floats(0.0, 30e6), st.floats(-1e-3, 1e-3))
def test_reducing_valve_never_raises_the_pressure(p_sys, p_set, Q):
    p = reducing_valve_outlet(p_sys, p_set, Q)
    assert p <= p_sys
    assert (p_sys - p) * Q >= 0.0  # never a negative loss
    if Q >= 0.0:
        assert p == min(p_sys, p_set)
    assert reducing_valve_outlet(p_sys, p_set, Q, p_set_system=p_set) == p_sys


def test_two_actuators_cosimulated_through_the_station():
    """Extender at a low request, boom-like second actuator at a high one: the low-request
    actuator runs as with its own pump at its own request (thesis 5.4.x)."""
    m = M
    V = m.valves
    c = lambda vp, f: current_for_conductance(vp, f * vp.K_max)  # noqa: E731
    u_lo = dict(i_sa=c(V.sa, 0.1), i_bt=c(V.bt, 0.1), i_sb=0.0, i_at=0.0, F_ext=2e3)
    u_hi = dict(i_sa=c(V.sa, 0.1), i_bt=c(V.bt, 0.1), i_sb=0.0, i_at=0.0, F_ext=40e3)
    p_lo, p_hi = 6e6, 18e6
    a_lo, a_hi = FourValveActuator(m, x0=0.1 * m.cylinder.stroke), FourValveActuator(m, x0=0.1 * m.cylinder.stroke)
    alone = FourValveActuator(m, x0=0.1 * m.cylinder.stroke)
    s = PumpStation.from_machine(m, names=("lo", "hi"))
    o = s.outputs()
    v1, v2 = [], []
    for k in range(500):
        ol = a_lo.step(DT, dict(u_lo, p_s_cmd=o["p_s_lo"]))
        oh = a_hi.step(DT, dict(u_hi, p_s_cmd=o["p_s_hi"]))
        o = s.step(DT, [p_lo, p_hi], [ol["Q_pump"], oh["Q_pump"]])
        v1.append(ol["v"]), v2.append(alone.step(DT, dict(u_lo, p_s_cmd=p_lo))["v"])
    assert o["p_sys"] > 15e6 and o["p_s_lo"] == p_lo
    assert o["E_prv_lo"] > 0.0
    v1, v2 = np.array(v1), np.array(v2)
    assert np.abs(v1[-100:] - v2[-100:]).max() < 0.01 * np.abs(v2).max()  # same steady motion
    assert o["P_pump"] == pytest.approx(o["p_sys"] * o["Q_total"], rel=0.05)


def test_state_restore_bit_for_bit_and_bad_input():
    s = PumpStation.from_machine(M, names=("ext", "boom"))
    for k in range(50):
        s.step(DT, [8e6, 12e6], [1e-4, 3e-4])
    st0 = s.get_state()
    o1 = [s.step(DT, [8e6, 14e6 + k * 1e4], [1e-4, 4e-4]) for k in range(100)]
    s2 = PumpStation.from_machine(M, names=("ext", "boom"))
    s2.set_state(st0)
    o2 = [s2.step(DT, [8e6, 14e6 + k * 1e4], [1e-4, 4e-4]) for k in range(100)]
    for a, b in zip(o1, o2):
        for n in a:
            assert a[n] == b[n], n
    with pytest.raises(ParameterError, match="Q_s_boom"):
        s.step(DT, [8e6, 12e6], [1e-4, float("nan")])
    with pytest.raises(ParameterError, match="2 values"):
        s.step(DT, [8e6], [1e-4, 1e-4])
    with pytest.raises(ParameterError, match="names"):
        PumpStation.from_machine(M, names=())
    with pytest.raises(ParameterError, match="unique"):
        PumpStation.from_machine(M, names=("a", "a"))
    with pytest.raises(ParameterError, match="V_system"):
        PumpStation.from_machine(M, names=("a",), V_system=-1.0)
