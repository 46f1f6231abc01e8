"""Controller behaviour: sampling, command handling, determinism, state round trip,
faults (hypothesis), mode-switching hysteresis, CVM transitions, parameters."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models.control import KINDS, make_controller
from models.control.base import MEAS_NAMES
from models.machines import ParameterError, load_machine

M = load_machine("backhoe_crowd")
A_a, A_b = M.cylinder.A_a, M.cylinder.A_b
P_R = 0.7e6


def meas_for(F, v_cmd=0.1, v=0.1, p_s=10e6, x=0.4, p_r=P_R):
    """Consistent measurements for a load F: p_b just above p_r, p_a from F."""
    p_b = p_r + 0.3e6 + max(0.0, -F) / A_b
    return dict(v_cmd=v_cmd, p_a=(F + p_b * A_b) / A_a, p_b=p_b, p_s=p_s, p_r=p_r, x=x, v=v)


def run(ctrl, n, seed=1, t0=0.0, dt=0.004):
    """Random but valid measurement sequence, outputs as an (n, 12) array."""
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(n):
        F = 20e3 * math.sin(0.05 * k) + 2e3 * rng.standard_normal()
        vc = 0.15 if (k // 60) % 3 else (-0.1 if ctrl.__class__.__name__ != "PLSREController" else 0.0)
        m = meas_for(F, v_cmd=vc, v=0.1 + 0.02 * rng.standard_normal(),
                     p_s=8e6 + 1e6 * rng.standard_normal(), x=0.4)
        rows.append(ctrl.step(t0 + k * dt, m).as_array())
    return np.array(rows)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_determinism_and_state_round_trip(kind):
    a = run(make_controller(kind, M), 300)
    b = run(make_controller(kind, M), 300)
    assert np.array_equal(a, b)
    # save after 150 steps, continue on a fresh instance from the saved state
    c1 = make_controller(kind, M)
    run(c1, 150)
    s = c1.get_state()
    assert s.dtype == np.float64 and s.ndim == 1
    cont1 = run(c1, 150, seed=7, t0=150 * 0.004)
    c2 = make_controller(kind, M)
    run(c2, 37, seed=3)  # different history, overwritten by set_state
    c2.set_state(s)
    cont2 = run(c2, 150, seed=7, t0=150 * 0.004)
    assert np.array_equal(cont1, cont2)
    assert not np.array_equal(cont1[:, :5], np.zeros_like(cont1[:, :5]))  # it did something


def test_outputs_change_only_at_sample_instants_despite_float_drift():
    ctrl = make_controller("pe", M)
    t, changes, last = 0.0, [], None
    for k in range(1000):
        t += 0.001  # accumulates float error (0.1 + 0.2 style)
        m = meas_for(5e3, v_cmd=0.3 * (k / 1000.0) + 0.01)
        o = ctrl.step(t, m).as_array()
        if last is not None and not np.array_equal(o, last):
            changes.append(k + 1)
        last = o
    # the command ramps every ms, the outputs change exactly every 10th call
    assert changes and all(c % 10 == 0 for c in changes)
    assert len(changes) >= 95
    assert ctrl.sample_index(0.3) == 30 and ctrl.sample_index(0.1 + 0.2) == 30


def test_rate_limit_and_stop_command():
    ctrl = make_controller("pe", M, accel_limit=1.0)
    vref = [ctrl.step(k * 0.01, meas_for(5e3, v_cmd=0.2)).v_ref for k in range(30)]
    assert np.allclose(np.diff(vref)[:15], 0.01)  # 1 m/s^2 * 10 ms
    assert vref[-1] == pytest.approx(0.2)
    # below v_stop: a stop command; the reference ramps down at accel_limit first (0.2 m/s at
    # 1 m/s^2: 20 samples), the valves stay open while it does, then everything closes
    stop = [ctrl.step(0.30 + k * 0.01, meas_for(5e3, v_cmd=0.0005)) for k in range(21)]
    assert [o.v_ref for o in stop[:19]] == pytest.approx([0.19 - 0.01 * k for k in range(19)])
    assert all(o.mode == 1 and max(o.currents) > 0.0 for o in stop[:19])
    o = stop[-1]
    assert o.currents == (0.0, 0.0, 0.0, 0.0)
    assert o.p_s_cmd == M.pump.p_min and o.mode == 0 and not o.fault
    assert o.p_r_cmd == M.return_line.p_crack
    o = ctrl.step(0.51, meas_for(5e3, v_cmd=0.2))  # restart from standstill
    assert o.v_ref == pytest.approx(0.01)
    # a stop command at rest closes at once; a command sweeping through the dead band between two
    # samples (+0.0005, then -0.05) keeps ramping: the valves never close on a moving reference
    ctrl.reset()
    assert ctrl.step(0.0, meas_for(5e3, v_cmd=0.0005)).mode == 0
    ctrl = make_controller("pe", M, accel_limit=1.0)
    for k in range(10):
        ctrl.step(k * 0.01, meas_for(5e3, v_cmd=0.2))
    o = ctrl.step(0.10, meas_for(5e3, v_cmd=0.0005))
    assert o.mode == 1 and o.v_ref == pytest.approx(0.09) and max(o.currents) > 0.0


finite = st.floats(-1e9, 1e9, allow_nan=False)
bad_value = st.one_of(st.just(math.nan), st.just(math.inf), st.just(-math.inf))


@settings(max_examples=40)
@given(kind=st.sampled_from(sorted(KINDS)), field=st.sampled_from(MEAS_NAMES),
       bad=bad_value, base=st.floats(-30e3, 60e3))
def test_nonfinite_measurement_gives_safe_output(kind, field, bad, base):
    logs = []
    ctrl = make_controller(kind, M, log=lambda t, msg: logs.append(msg))
    ctrl.step(0.0, meas_for(base))
    m = meas_for(base)
    m[field] = bad
    o = ctrl.step(0.01, m)
    assert o.fault and o.mode == 0 and o.currents == (0.0, 0.0, 0.0, 0.0)
    assert o.p_s_cmd == M.pump.p_min and o.p_r_cmd == M.return_line.p_crack
    assert field in ctrl.fault_reason and logs and field in logs[0]
    # recovers at the next good sample (not latched)
    o2 = ctrl.step(0.02, meas_for(base))
    assert not o2.fault and ctrl.fault_reason == ""


@settings(max_examples=40)
@given(kind=st.sampled_from(sorted(KINDS)), field=st.sampled_from(("p_a", "p_b", "p_s", "p_r")),
       p=st.floats(-1e9, -M.fluid.p_atm * 1.0001))
def test_negative_absolute_pressure_gives_safe_output(kind, field, p):
    ctrl = make_controller(kind, M)
    m = meas_for(5e3)
    m[field] = p
    o = ctrl.step(0.0, m)
    assert o.fault and o.mode == 0 and o.currents == (0.0,) * 4 and o.p_s_cmd == M.pump.p_min
    assert "absolute pressure" in ctrl.fault_reason and field in ctrl.fault_reason


@settings(max_examples=40)
@given(kind=st.sampled_from(sorted(KINDS)),
       x=st.one_of(st.floats(-1e3, -0.0201), st.floats(M.cylinder.stroke + 0.0201, 1e3)))
def test_position_outside_stroke_gives_safe_output(kind, x):
    ctrl = make_controller(kind, M, fault_latch=True)
    o = ctrl.step(0.0, meas_for(5e3, x=x))
    assert o.fault and "position" in ctrl.fault_reason
    o = ctrl.step(0.01, meas_for(5e3))  # latched until reset()
    assert o.fault and o.currents == (0.0,) * 4
    ctrl.reset()
    assert not ctrl.step(0.02, meas_for(5e3)).fault


@settings(max_examples=60)
@given(kind=st.sampled_from(sorted(KINDS)), vals=st.lists(finite, min_size=7, max_size=7),
       t=st.floats(0, 100))
def test_any_finite_measurement_never_raises_and_stays_in_range(kind, vals, t):
    ctrl = make_controller(kind, M)
    o = ctrl.step(t, dict(zip(MEAS_NAMES, vals)))
    for i, valve in zip(o.currents, M.valves.as_tuple()):
        assert 0.0 <= i <= valve.map.i_max
    assert M.pump.p_min <= o.p_s_cmd <= M.pump.p_max
    # return request within [p_crack, p_max - P_min], and the pump can feed the makeup
    assert M.return_line.p_crack <= o.p_r_cmd <= M.pump.p_max - M.control.P_min
    assert o.p_s_cmd >= o.p_r_cmd + M.control.P_min * (1 - 1e-12)
    assert o.mode in range(10)


def count_changes(modes):
    return int(np.sum(np.diff(np.asarray(modes)) != 0))


@pytest.mark.parametrize("h,dwell,bound", [(0.1, 0.0, 1), (0.0, 0.0, None), (0.0, 0.3, 13)])
def test_realtime_schedule_hysteresis_no_chattering(h, dwell, bound):
    """Steady speed (r_switch = 1) with the load noisy around the transition line
    r_mode(F) = 1, i.e. F = p_max (A_a - A_b): with 10 % hysteresis and +-4 % noise the
    mode changes at most once; without hysteresis it chatters; the dwell (0.3 s without a new
    decision after a switch) bounds that to one change per dwell (4 s / 0.3 s: 13)."""
    F_line = M.pump.p_max * (A_a - A_b)
    rng = np.random.default_rng(5)
    ctrl = make_controller("discrete_rt", M, hysteresis=h, dwell=dwell)
    modes = []
    for k in range(400):
        F = F_line * (1.0 + 0.04 * rng.uniform(-1, 1))
        modes.append(ctrl.step(k * 0.01, meas_for(F, v_cmd=0.1, v=0.1, p_s=24e6)).mode)
    assert set(modes) <= {1, 3}
    if bound is None:
        assert count_changes(modes) > 20
    else:
        assert count_changes(modes) <= bound


def test_realtime_schedule_starts_in_pe_and_upshifts_when_fast_enough():
    # the schedule's rule on the load estimate itself (load_tau = 0: no filter)
    for dwell in (0.0, 0.3):
        ctrl = make_controller("discrete_rt", M, load_tau=0.0, dwell=dwell)
        assert ctrl.step(0.0, meas_for(10e3, v_cmd=0.4, v=0.0)).mode == 1  # from rest: PE
        # r_switch = 0.4/0.3 = 1.33 < r_mode(10 kN) = 7.8 * 0.9: HSRE
        assert ctrl.step(0.01, meas_for(10e3, v_cmd=0.4, v=0.3)).mode == 3
        # heavy load: r_mode(70 kN) = 1.11, r_switch 1.33 > 1.11 * 1.1: back to PE, at once without
        # the dwell, after 0.3 s in HSRE with it
        assert ctrl.step(0.02, meas_for(70e3, v_cmd=0.4, v=0.3)).mode == (1 if dwell == 0.0 else 3)
        if dwell:
            assert ctrl.step(0.30, meas_for(70e3, v_cmd=0.4, v=0.3)).mode == 3
            assert ctrl.step(0.32, meas_for(70e3, v_cmd=0.4, v=0.3)).mode == 1


def test_load_switch_chapter9_abrupt_at_13_5_kN_with_band():
    # the switching rule on the load estimate itself (load_tau = 0: no filter)
    ctrl = make_controller("ch9_2", M, load_tau=0.0)
    modes = [ctrl.step(k * 0.01, meas_for(F)).mode
             for k, F in enumerate([-5e3, 10e3, 13.4e3, 13.5e3, 13.0e3, 12.6e3, 12.4e3, 14e3])]
    assert modes == [4, 4, 4, 1, 1, 1, 4, 1]


def test_position_switch_table_6_1():
    ctrl = make_controller("position_switch", M, switch_fraction=0.75)
    s = M.cylinder.stroke
    modes = [ctrl.step(k * 0.01, meas_for(5e3, x=x * s)).mode
             for k, x in enumerate([0.1, 0.5, 0.74, 0.75, 0.8, 0.7])]
    assert modes == [1, 1, 1, 3, 3, 3]  # latched for the stroke


def sweep(kind, F_values, v_cmd=0.139, follow_p_r=False, **params):
    """Slow load sweep; ``follow_p_r``: the measured return pressure is the last
    request p_r_cmd (contract v2), else the check's cracking pressure."""
    ctrl = make_controller(kind, M, **params)
    out, p_r = [], P_R
    for k, F in enumerate(F_values):
        o = ctrl.step(k * 0.01, meas_for(F, v_cmd=v_cmd, v=v_cmd, p_s=12e6, p_r=p_r))
        if follow_p_r:
            p_r = o.p_r_cmd
        out.append(o.conductances)
    return np.array(out)


@pytest.mark.parametrize("kind,F0,F1,pair", [("plsre", -15e3, 40e3, (0, 2)),
                                              ("phsre", 5e3, 60e3, (1, 3)),
                                              ("plsrr", 0.0, 12e3, (1, 3))])
def test_cvm_transition_never_interrupts_the_flow_path(kind, F0, F1, pair):
    """Load swept slowly through the whole transition: the two valves of the
    modulated side are never both closed, and the mode really changes from one
    special case to the other (first valve alone at one end, second at the other)."""
    v_cmd = -0.1 if kind == "plsrr" else 0.139
    K = sweep(kind, np.linspace(F0, F1, 600), v_cmd, follow_p_r=True)
    i, j = pair
    assert np.all(K[:, i] + K[:, j] > 0.0)
    ends = [K[0], K[-1]]
    assert {tuple(e[[i, j]] > 0) for e in ends} == {(True, False), (False, True)}


def test_discrete_switch_interrupts_where_cvm_does_not():
    """Chapter 9 controller 2 swaps K_at for K_sa within one sample at 13.5 kN
    (the interruption CVMs avoid, 8.1).  The return line follows the request
    p_r_cmd (eq. 2.44-2.46), so LSRE drives up to the switch load."""
    F = np.linspace(-5e3, 20e3, 200)
    K = sweep("ch9_2", F, follow_p_r=True, load_tau=0.0)  # the rule itself, no filter lag
    k = int(np.argmax(F >= 13.5e3))
    assert K[k - 1, 2] > 0.0 and K[k - 1, 0] == 0.0  # LSRE: K_at open, K_sa closed
    assert K[k, 2] == 0.0 and K[k, 0] > 0.0  # PE: K_at closed, K_sa open


@pytest.mark.parametrize("kind,name,value", [
    ("pe", "sample_time", 0.0), ("pe", "sample_time", math.nan), ("pe", "accel_limit", -1.0),
    ("discrete", "mode_extend", 2), ("discrete", "policy", "magic"),
    ("discrete_rt", "hysteresis", 1.5), ("position_switch", "switch_fraction", 1.2),
    ("ch9_3", "F_2", -1.0), ("plsre", "margin", 0.0), ("pcls", "P_m", -1e6),
    ("pcls", "alpha_ext", 0.0), ("pe", "not_a_parameter", 1.0),
])
def test_bad_parameters_name_parameter_and_value(kind, name, value):
    with pytest.raises(ParameterError) as exc:
        make_controller(kind, M, **{name: value})
    assert name in str(exc.value)
    if name != "not_a_parameter" and not (isinstance(value, float) and math.isnan(value)):
        assert repr(value) in str(exc.value) or str(value) in str(exc.value)


def test_unknown_kind_and_set_state_shape():
    with pytest.raises(ParameterError, match="kind"):
        make_controller("nope", M)
    ctrl = make_controller("pe", M)
    with pytest.raises(ParameterError, match="state"):
        ctrl.set_state(np.zeros(3))


def test_interpolating_controller_keeps_its_mode_on_the_end_cap():
    """ch9_3 on the crowd (band 10-17 kN): a load estimate swinging across F_2 moves the mode
    between the blend (8) and PE (1) in the free stroke, but not within SEARCH_END_FRACTION of
    the end the extension heads for, where the cap carries the force (crowd_air's end-cap bounce
    made it 8 -> 1 -> 8 -> 1 within 40 ms)."""
    from models.control.base import SEARCH_END_FRACTION

    stroke = M.cylinder.stroke

    def modes(x):
        ctrl = make_controller("ch9_3", M, load_tau=1e-3, open_omega=1e3, inertia_compensation=False)
        out = []
        for k in range(80):
            F = 13e3 if k < 40 else (25e3 if (k // 4) % 2 else 5e3)  # in the band, then swinging
            o = ctrl.step(k * 0.01, meas_for(F, v_cmd=0.1, v=0.1, x=x))
            out.append(o)
        return out

    free = modes(0.4)
    assert free[39].mode == 8 and {o.mode for o in free[45:]} == {1, 4}  # follows the swinging load
    cap = modes(stroke * (1 - 0.5 * SEARCH_END_FRACTION))
    assert cap[39].mode == 8 and {o.mode for o in cap} <= {0, 8}  # kept: no switching on the cap
    assert all(max(o.currents) > 0.0 for o in cap[40:])  # and still moving the piston


@pytest.mark.parametrize("kind", ["pe", "discrete_rt", "ch9_3"])
def test_a_stop_ramp_keeps_the_mode_and_raises_no_pressure_request(kind):
    """A stop command while moving: the reference ramps down (test_rate_limit_and_stop_command) in
    the mode it had, and neither pressure request rises (the real-time policy used to read v_cmd = 0
    as a switch to HSRE with p_s_cmd at p_max; the start-up search raised p_s_cmd 7 -> 11 MPa over
    the ramp of a piston standing still)."""
    ctrl = make_controller(kind, M, accel_limit=1.0)
    F = 90e3 if kind == "discrete_rt" else 20e3  # above HSRE's capability: the policy's case
    for k in range(20):
        o = ctrl.step(k * 0.01, meas_for(F, v_cmd=0.1, v=0.1))
    mode = o.mode
    assert mode != 0
    for v in (0.1, 0.0):  # moving, and standing still (the start-up search's condition)
        c = make_controller(kind, M, accel_limit=1.0)
        for k in range(20):
            last = c.step(k * 0.01, meas_for(F, v_cmd=0.1, v=0.1))
        ramp = [c.step(0.2 + k * 0.01, meas_for(F, v_cmd=0.0, v=v)) for k in range(12)]
        moving = [o for o in ramp if o.mode != 0]
        assert moving and all(o.mode == mode for o in moving)  # kept while the reference ramps
        ps = [last.p_s_cmd] + [o.p_s_cmd for o in moving]
        pr = [last.p_r_cmd] + [o.p_r_cmd for o in moving]
        assert all(b <= a for a, b in zip(ps, ps[1:])) and all(b <= a for a, b in zip(pr, pr[1:]))
        assert ramp[-1].mode == 0  # then closed
