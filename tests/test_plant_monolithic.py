"""Monolithic actuator + load plant (models/plant.py): one TR-BDF2 on the combined state.

* rigid load: the same physics as FourValveActuator(mechanics=True): identical
  trajectories (same operations), and the plant's own combined-ODE Radau
  reference equals the actuator's Radau reference;
* flexible beam (telehandler boom, 2 modes): the energy balance closes
  (pump = losses + compression + friction + d(kinetic + elastic + gravity)
  + modal damping + external work) within 0.5 %, and the dt = 1 ms run agrees
  with scipy Radau (rtol 1e-9) on the combined ODE: velocity RMS < 0.5 % of
  the peak;
* static hold, bit-exact save/restore (same and fresh instance), bad input.
"""
import numpy as np
import pytest

from models.hydraulics import IDX, FourValveActuator, current_for_conductance
from models.hydraulics.reference import simulate_reference
from models.machines import ParameterError, load_machine
from models.plant import ActuatorLoadPlant, simulate_plant_reference

DT = 1e-3


def crowd_schedule(m, mode):
    V = m.valves
    c = lambda vp, f, fwd=True: current_for_conductance(vp, f * vp.K_max, forward=fwd)  # noqa: E731
    if mode == "PE":
        on = dict(i_sa=c(V.sa, 0.6), i_bt=c(V.bt, 0.6), i_sb=0.0, i_at=0.0, p_s_cmd=12e6, F_ext=5e3)
    else:  # HSRE, wide open at small dp
        on = dict(i_sa=c(V.sa, 1.0), i_sb=c(V.sb, 1.0, False), i_at=0.0, i_bt=0.0, p_s_cmd=12e6, F_ext=5e3)
    off = dict(on, i_sa=0.0, i_sb=0.0, i_at=0.0, i_bt=0.0, p_s_cmd=3e6)
    return lambda t: on if t < 0.6 else off


def boom_schedule(m, mode):
    V = m.valves
    c = lambda vp, f, fwd=True: current_for_conductance(vp, f * vp.K_max, forward=fwd)  # noqa: E731
    if mode == "PE":  # raise the boom, then close the valves: the boom bounces on the oil
        on = dict(i_sa=c(V.sa, 0.5), i_bt=c(V.bt, 0.5), i_sb=0.0, i_at=0.0, p_s_cmd=14e6, M_ext=0.0)
    else:  # PR: lower the boom (overrunning gravity load)
        on = dict(i_sb=c(V.sb, 0.3), i_at=c(V.at, 0.3), i_sa=0.0, i_bt=0.0, p_s_cmd=8e6, M_ext=2e3)
    off = dict(on, i_sa=0.0, i_sb=0.0, i_at=0.0, i_bt=0.0)
    return lambda t: on if t < 0.8 else off


def _hold_pressures(p):
    """The plant's initial chamber pressure states (static hold), for FourValveActuator.reset."""
    return dict(p_a=p.y[p.nL], p_b=p.y[p.nL + 1])


@pytest.mark.parametrize("mode", ["PE", "HSRE"])
def test_rigid_plant_equals_actuator_with_mechanics(mode):
    m = load_machine("backhoe_crowd")
    sch = crowd_schedule(m, mode)
    x0 = 0.1 * m.cylinder.stroke
    F0 = sch(0.0)["F_ext"]
    p = ActuatorLoadPlant(m, "rigid", x0=x0, ext0=F0)
    a = FourValveActuator(m, x0=x0)
    a.reset(x0=x0, **_hold_pressures(p))
    a.set_inputs(F_ext=F0)
    keys = ("x", "v", "p_a", "p_b", "p_s", "p_r", "F_cyl", "Q_s", "E_pump", "E_throttle")
    for k in range(900):
        op, oa = p.step(DT, sch(k * DT)), a.step(DT, sch(k * DT))
        for n in keys:  # same floating-point operations: identical, not merely close
            assert op[n] == oa[n], (k, n, op[n], oa[n])
    # the work delivered to the rigid load = kinetic energy + work against F_ext
    p2 = ActuatorLoadPlant(m, "rigid", x0=x0, ext0=F0)
    s0 = p2.get_state()
    for k in range(900):
        p2.step(DT, sch(k * DT))
    eb = p2.energy_balance(s0, p2.get_state())
    assert abs(eb["residual"]) < 0.005 * eb["E_pump"]
    assert abs(eb["load_residual"]) < 0.005 * abs(eb["W_useful"])


def test_rigid_plant_radau_equals_actuator_radau():
    """The combined-ODE right-hand side is the actuator's physics (two independent Radau runs)."""
    m = load_machine("backhoe_crowd")
    sch = crowd_schedule(m, "PE")
    x0 = 0.1 * m.cylinder.stroke
    p = ActuatorLoadPlant(m, "rigid", x0=x0, ext0=5e3)
    a = FourValveActuator(m, x0=x0)
    a.reset(x0=x0, **_hold_pressures(p))
    a.set_inputs(F_ext=5e3)
    _, Yp = simulate_plant_reference(p, sch, 0.9, DT)
    _, Ya = simulate_reference(a, sch, 0.9, DT)
    vpk = np.abs(Ya[:, 1]).max()
    assert vpk > 0.1
    assert np.sqrt(np.mean((Yp[:, 1] - Ya[:, 1]) ** 2)) < 1e-5 * vpk
    iE = p.state_names.index("E_pump")
    assert Yp[-1, iE] == pytest.approx(Ya[-1, IDX["E_pump"]], rel=1e-5)
    # and the dt = 1 ms plant run against its own reference
    vs = np.array([p.step(DT, sch(k * DT))["v"] for k in range(900)])
    assert np.sqrt(np.mean((vs - Yp[1:, 1]) ** 2)) < 0.005 * vpk


@pytest.fixture(scope="module", params=["PE", "PR"])
def boom_run(request):
    m = load_machine("telehandler_boom")
    sch = boom_schedule(m, request.param)
    p = ActuatorLoadPlant(m, "beam", x0=0.3)
    s0 = p.get_state()
    out = [p.step(DT, sch(k * DT)) for k in range(1500)]
    ref = ActuatorLoadPlant(m, "beam", x0=0.3)
    _, Y = simulate_plant_reference(ref, sch, 1.5, DT)
    return request.param, p, s0, out, ref, Y


@pytest.mark.slow  # > 1 s: not in `make test-fast`
def test_beam_plant_energy_balance_closes(boom_run):
    mode, p, s0, out, _, _ = boom_run
    eb = p.energy_balance(s0, p.get_state())
    assert eb["E_pump"] > 1e3
    assert abs(eb["dE_mech"]) > 100.0 or abs(eb["W_ext"]) > 100.0  # the beam takes part
    assert eb["E_damp"] > 0.0
    assert abs(eb["residual"]) < 0.005 * eb["E_pump"]
    # power transfer through the linkage: int F_cyl v = d(E_mech) + damping + external work
    assert abs(eb["load_residual"]) < 0.005 * max(abs(eb["W_useful"]), 1.0)


@pytest.mark.slow  # > 1 s: not in `make test-fast`
def test_beam_plant_matches_radau_on_the_combined_ode(boom_run):
    mode, p, _, out, ref, Y = boom_run
    v = np.array([o["v"] for o in out])
    vr = np.array([ref.actuator_state(np.r_[y, 0.0])[1] for y in Y[1:]])
    vpk = np.abs(vr).max()
    assert vpk > 0.05
    assert np.sqrt(np.mean((v - vr) ** 2)) < 0.005 * vpk, mode
    # modal coordinate and pump energy
    i_q1 = ref.state_names.index("q_1")
    q1 = np.array([o["q_1"] for o in out])
    assert np.sqrt(np.mean((q1 - Y[1:, i_q1]) ** 2)) < 0.005 * np.abs(Y[:, i_q1]).max()
    iE = ref.state_names.index("E_pump")
    assert out[-1]["E_pump"] == pytest.approx(Y[-1, iE], rel=5e-3)


def test_beam_outputs_and_static_hold():
    m = load_machine("telehandler_boom")
    p = ActuatorLoadPlant(m, "beam", x0=0.3, n_modes=2)
    o0 = p.outputs()
    for n in ("theta", "omega", "w_tip", "tip_deflection", "q_1", "q_2", "x", "v", "F_cyl", "p_a"):
        assert n in o0
    # initial state is a rest state: all accelerations vanish (independent of the solver used)
    d = p.derivatives(0.0, p.y[:-1], p._tag())
    assert np.abs(d[:p.nL]).max() < 1e-7
    assert np.abs(d[p.nL:p.nL + 2]).max() < 1e-3  # chamber pressures at rest [Pa/s]
    assert o0["w_tip"] < 0.0  # the boom sags under gravity
    assert o0["x"] == pytest.approx(0.3, abs=1e-9)  # ... and the piston is where it was asked
    # gravity moment about the hinge carried by the cylinder: F arm = g S1 cos(theta) (+ sag terms)
    ld = p.load
    arm = ld.linkage.moment_arm(o0["theta"])
    assert o0["F_cyl"] * arm == pytest.approx(ld.params.gravity * ld.modal.S1 * np.cos(o0["theta"]), rel=0.05)
    for _ in range(300):
        o = p.step(DT, {"i_sa": 0.0, "p_s_cmd": m.pump.p_min})
    assert abs(o["x"] - o0["x"]) < 1e-5 and abs(o["v"]) < 1e-4


@pytest.mark.slow  # > 1 s: not in `make test-fast`
def test_beam_plant_state_restore_bit_for_bit():
    m = load_machine("telehandler_boom")
    sch = boom_schedule(m, "PE")
    p = ActuatorLoadPlant(m, "beam", x0=0.3)
    for k in range(300):
        p.step(DT, sch(k * DT))
    s1 = p.get_state()
    o1 = [p.step(DT, sch(0.3 + k * DT)) for k in range(600)]  # across the valve closing at 0.8 s
    s2 = p.get_state()
    p.set_state(s1)
    o2 = [p.step(DT, sch(0.3 + k * DT)) for k in range(600)]
    q = ActuatorLoadPlant(m, "beam", x0=0.1)
    q.set_state(s1)
    o3 = [q.step(DT, sch(0.3 + k * DT)) for k in range(600)]
    for a, b, c in zip(o1, o2, o3):
        for n in a:
            assert a[n] == b[n] == c[n], n
    np.testing.assert_array_equal(q.get_state(), s2)


def test_plant_bad_input():
    m = load_machine("backhoe_crowd")
    with pytest.raises(ParameterError, match="load"):
        ActuatorLoadPlant(m, "spring", x0=0.1 * m.cylinder.stroke)
    with pytest.raises(ParameterError, match="n_modes"):
        ActuatorLoadPlant(m, "rigid", n_modes=2, x0=0.1 * m.cylinder.stroke)
    with pytest.raises(ParameterError, match="x0"):
        ActuatorLoadPlant(m, "rigid", x0=-0.1)
    with pytest.raises(ParameterError, match="beam"):
        ActuatorLoadPlant(m, "beam", x0=0.1 * m.cylinder.stroke)  # the crowd machine has no [beam] section
    p = ActuatorLoadPlant(m, "rigid", x0=0.1 * m.cylinder.stroke)
    with pytest.raises(ParameterError, match="F_ext"):
        p.step(DT, {"F_ext": float("nan")})
    with pytest.raises(ParameterError, match="i_sa"):
        p.step(DT, {"i_sa": 5.0})
    with pytest.raises(ParameterError, match="unknown"):
        p.step(DT, {"x": 0.1})
    s = p.get_state()
    s[3] = np.inf
    with pytest.raises(ParameterError, match=p.full_state_names[3]):
        p.set_state(s)
