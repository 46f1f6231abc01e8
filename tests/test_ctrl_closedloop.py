"""Controllers in closed loop with the dynamic plants (issue 4 follow-up).

* the eq. 2.45 return request with the unfiltered load estimate is a loop of
  gain 1 (checked on the controller alone) and oscillates with a growing
  amplitude on models.hydraulics.FourValveActuator; the filtered one does not;
* a slow load ramp through chapter 9's switching range on the dynamic plant:
  bounded mode changes for controllers 2 and 3;
* the PE controller raising the telehandler boom on the flexible beam
  (models.plant.ActuatorLoadPlant, load="beam"): no stall / surge.

"Unfiltered" = the controller before the fix: load_tau = 0 (raw estimate for the
set points and mode decisions), open_omega = 1e3 rad/s (raw estimate for the
openings: the tracking filter passes it through, omega dt > 0.25), no slew limit
on p_r_cmd, makeup_margin = 0 (LSRE floor at p_crack).
"""
import math

import numpy as np
import pytest

from models.control import make_controller
from models.hydraulics.actuator import FourValveActuator
from models.machines import load_machine

CROWD = load_machine("backhoe_crowd")
A_a, A_b, R = CROWD.cylinder.A_a, CROWD.cylinder.A_b, CROWD.cylinder.R
P_MIN = CROWD.control.P_min
UNFILTERED = dict(load_tau=0.0, open_omega=1.0e3, p_r_rate=1.0e12, makeup_margin=0.0,
                  inertia_compensation=False)  # the conditioning of that time (issue 13 added the last)
V9 = 0.1389  # chapter 9's 0.5 km/h


def lsre_hold_actuator(F0):
    """Crowd at rest in LSRE's hold: (R - 1) p_r = (R + 1) P_min + F0/A_b (eq. 2.45 at v = 0
    with the P_min branch), rod chamber at p_r, head pressure carrying F0."""
    act = FourValveActuator(CROWD, mechanics=True, x0=0.05)
    p_r0 = ((R + 1) * P_MIN + F0 / A_b) / (R - 1)
    act.reset(x0=0.05, p_a=(F0 + p_r0 * A_b) / A_a, p_b=p_r0, p_r=p_r0, p_s=p_r0 + P_MIN)
    return act


def run_crowd(ctrl, v_cmd, F_of_t, n, act):
    """Controller every 10 ms (its own sampling), plant stepped at 1 ms; arrays of v, mode."""
    out = act.outputs()
    v, mode = np.empty(n), np.empty(n, dtype=int)
    for k in range(n):
        t = k * 1e-3
        meas = {name: out[name] for name in ("p_a", "p_b", "p_s", "p_r", "x", "v")}
        meas["v_cmd"] = v_cmd
        o = ctrl.step(t, meas)
        out = act.step(1e-3, dict(i_sa=o.i_sa, i_sb=o.i_sb, i_at=o.i_at, i_bt=o.i_bt,
                                  p_s_cmd=o.p_s_cmd, p_r_cmd=o.p_r_cmd, F_ext=F_of_t(t)))
        v[k], mode[k] = out["v"], o.mode
    return v, mode


# ---------------------------------------------------------------- item 1
def lsre_meas(p_r, F, v):
    """LSRE pressures for load F at return pressure p_r with drops dp_at = dp_bt = dp
    chosen so that the force balance holds: F = (R - 1) A_b p_r - A_b (R + 1) dp."""
    dp = ((R - 1) * A_b * p_r - F) / ((R + 1) * A_b)
    return dict(v_cmd=v, p_a=p_r - dp, p_b=p_r + dp, p_s=p_r + 0.5e6, p_r=p_r, x=0.3, v=v)


@pytest.mark.parametrize("load_tau", [0.0, 0.25])
def test_return_request_loop_gain(load_tau):
    """A return-pressure change dp_r with the valve drops unchanged (before the load
    moves) shifts the raw estimate by (A_a - A_b) dp_r (computed here from the
    pressures); unfiltered, the eq. 2.45 request moves by exactly dp_r (gain 1:
    (A_a - A_b) / ((R - 1) A_b) = 1); filtered, by (1 - exp(-dt/tau)) dp_r in the
    first sample (first-order hold of the filter)."""
    ctrl = make_controller("discrete", CROWD, mode_extend=4, load_tau=load_tau, p_r_rate=1e12)
    p_r0, dpr, F = 4.0e6, 0.2e6, 8e3
    m0 = lsre_meas(p_r0, F, V9)
    for k in range(30):  # settle v_ref (rate limit) and the filter at p_r0
        o0 = ctrl.step(k * 0.01, m0)
    assert o0.mode == 4 and o0.v_ref == pytest.approx(V9)
    m1 = dict(m0, p_a=m0["p_a"] + dpr, p_b=m0["p_b"] + dpr, p_r=p_r0 + dpr)
    dF = (m1["p_a"] * A_a - m1["p_b"] * A_b) - (m0["p_a"] * A_a - m0["p_b"] * A_b)
    assert dF == pytest.approx((A_a - A_b) * dpr, rel=1e-9)
    o1 = ctrl.step(0.30, m1)
    gain = 1.0 if load_tau == 0.0 else -math.expm1(-0.01 / load_tau)
    assert o1.p_r_cmd - o0.p_r_cmd == pytest.approx(gain * dF / ((R - 1) * A_b), rel=1e-6)
    assert o1.p_r_cmd - o0.p_r_cmd == pytest.approx(gain * dpr, rel=1e-6)


@pytest.mark.slow  # > 1 s: not in `make test-fast`
def test_unfiltered_plsre_return_loop_oscillates_with_growing_amplitude():
    """The defect the filter removes (the same run passes with the default parameters,
    tests/test_ctrl_steady.py::test_closed_loop_dynamic_reaches_command[ch9_4-...]):
    PLSRE at 8 kN, unfiltered: the velocity standard deviation of the third second is
    above 5 % of the command and larger than that of the second."""
    ctrl = make_controller("ch9_4", CROWD, **UNFILTERED)
    v, _ = run_crowd(ctrl, V9, lambda t: 8e3, 3000, lsre_hold_actuator(8e3))
    s2, s3 = np.std(v[1000:2000]), np.std(v[2000:3000])
    assert s3 > 0.05 * V9 and s3 > s2


# ---------------------------------------------------------------- item 2
def ramp(t):
    """8 kN held 0.5 s, then 3 kN/s to 20 kN at 4.5 s: through controller 2's 13.5 kN
    and controller 3's [10, 17] kN at the 0.5 km/h stroke."""
    return float(np.interp(t, [0.0, 0.5, 4.5], [8e3, 8e3, 20e3]))


@pytest.mark.parametrize("kind,max_changes", [("ch9_2", 2), ("ch9_3", 4)])
def test_slow_load_ramp_mode_changes_bounded(kind, max_changes):
    """Dynamic plant, LSRE hold at 8 kN, load ramp through the switching range.
    Before the fix: 9 mode changes (ch9_2) and 33 (ch9_3) in this run (see
    test_slow_load_ramp_unfiltered_chatters).  Now: ch9_2 switches once (LSRE -> PE),
    ch9_3 goes LSRE -> blend -> PE; the speed stays on the command (no stall)."""
    ctrl = make_controller(kind, CROWD)
    v, mode = run_crowd(ctrl, V9, ramp, 4500, lsre_hold_actuator(8e3))
    changes = int(np.sum(np.diff(mode) != 0))
    assert 1 <= changes <= max_changes, changes
    assert mode[0] == 4 and mode[-1] == 1  # LSRE at 8 kN, PE at 20 kN
    assert np.min(v[1000:]) > 0.8 * V9
    assert abs(np.mean(v[-300:]) - V9) < 0.02 * V9


@pytest.mark.slow  # > 1 s: not in `make test-fast`
def test_slow_load_ramp_unfiltered_chatters():
    ctrl = make_controller("ch9_2", CROWD, **UNFILTERED)
    _, mode = run_crowd(ctrl, V9, ramp, 4500, lsre_hold_actuator(8e3))
    assert int(np.sum(np.diff(mode) != 0)) > 4


# ---------------------------------------------------------------- item 3
BOOM = load_machine("telehandler_boom")


def run_boom(T=3.0, v_cmd=0.06, **params):
    """PE controller raising the boom (flexible beam, static hold at 10 % of the
    stroke) in a plain loop: controller sampled every 10 ms, plant at 1 ms."""
    from models.plant import ActuatorLoadPlant

    plant = ActuatorLoadPlant(BOOM, x0=0.1 * BOOM.cylinder.stroke, load="beam")
    ctrl = make_controller("pe", BOOM, **params)
    out = plant.outputs()
    n = int(round(T / 1e-3))
    x, v, ps_cmd = np.empty(n + 1), np.empty(n), np.empty(n)
    x[0] = out["x"]
    for k in range(n):
        meas = dict(v_cmd=v_cmd, p_a=out["p_a"], p_b=out["p_b"], p_s=out["p_s"], p_r=out["p_r"],
                    x=out["x"], v=out["v"])
        o = ctrl.step(k * 1e-3, meas)
        out = plant.step(1e-3, dict(i_sa=o.i_sa, i_sb=o.i_sb, i_at=o.i_at, i_bt=o.i_bt,
                                    p_s_cmd=o.p_s_cmd, p_r_cmd=o.p_r_cmd))
        x[k + 1], v[k], ps_cmd[k] = out["x"], out["v"], o.p_s_cmd
    return x, v, ps_cmd, ctrl


@pytest.mark.slow  # > 1 s: not in `make test-fast`
def test_boom_pe_on_flexible_beam_no_stall_no_surge():
    """Before the fix (test_boom_pe_unfiltered_stalls) the boom stalled and surged:
    v between -0.006 and 0.09 m/s, 54 % standard deviation in the last second,
    pump request 6.6 - 12.8 MPa, 0.145 m in 3 s.  Not a physical limit: PE holds
    A_a p_max - A_b p_r = 240 kN against the ~85 kN the boom puts on the cylinder,
    and A_a v = 0.57 L/s of the 1.53 L/s pump.  Now: no stall after the pump has
    risen from standby, the oscillation decays, the pump request stays steady."""
    x, v, ps_cmd, ctrl = run_boom()
    assert not ctrl.fault
    t = np.arange(len(v)) * 1e-3
    late = t > 0.5
    assert np.min(v[late]) > 0.5 * 0.06
    assert np.std(v[t > 2.0]) < 0.15 * 0.06
    assert abs(np.mean(v[t > 2.0]) - 0.06) < 0.05 * 0.06
    assert np.ptp(ps_cmd[late]) < 1.5e6
    assert x[-1] - x[0] > 0.15  # commanded: 0.06 m/s x (3 s - ~0.25 s pump rise)


@pytest.mark.slow  # > 1 s: not in `make test-fast`
def test_boom_pe_unfiltered_stalls():
    """The mechanism the filters fix, shown with the sizing of that time (lag_sizing=False: the
    openings at the measured pressures; sizing them at the request also keeps this boom moving)."""
    x, v, ps_cmd, _ = run_boom(lag_sizing=False, **{k: UNFILTERED[k] for k in ("load_tau", "open_omega",
                                                                           "inertia_compensation")})
    t = np.arange(len(v)) * 1e-3
    assert np.min(v[t > 0.5]) < 0.1 * 0.06  # stalls (and sinks)
    assert np.ptp(ps_cmd[t > 0.5]) > 4e6  # the pump request chases the bounce


# ------------------------------------------------------------ the filters
def test_filters_against_the_continuous_equations():
    """lowpass: exact zero-order-hold step of y' = (u - y)/tau (closed form);
    track: the type-2 filter follows a ramp without steady lag and matches the
    continuous ODE (scipy solve_ivp) within its Euler error."""
    from scipy.integrate import solve_ivp

    from models.control.estimation import lowpass, rate_limit, track

    y = 0.0
    for _ in range(37):
        y = lowpass(y, 1.0, 0.01, 0.25)
    assert y == pytest.approx(1.0 - math.exp(-0.37 / 0.25), rel=1e-12)
    w, dt, r = 2.0, 0.01, 3e3  # 3 kN/s ramp, the chapter 9 load rate
    lvl, tr, hist = 0.0, 0.0, []
    for k in range(1, 801):
        lvl, tr = track(lvl, tr, r * k * dt, dt, w)
        hist.append(lvl)
    sol = solve_ivp(lambda t, z: [z[1] + 2 * w * (r * t - z[0]), w * w * (r * t - z[0])],
                    (0.0, 8.0), [0.0, 0.0], t_eval=np.arange(1, 801) * dt, rtol=1e-10, atol=1e-6)
    assert np.max(np.abs(np.array(hist) - sol.y[0])) < 0.02 * r  # Euler error, < 60 N
    # no lag on the ramp after 16/omega, to within the one-sample Euler offset r dt (30 N);
    # a 0.25 s low-pass lags by tau r = 750 N
    assert abs(hist[-1] - r * 8.0) <= 1.01 * r * dt
    y = 0.0
    for k in range(1, 801):
        y = lowpass(y, r * k * dt, dt, 0.25)
    assert r * 8.0 - y == pytest.approx(0.25 * r, rel=0.03)
    assert rate_limit(1.0e6, 5.0e6, 0.01, 5.0e6) == pytest.approx(1.05e6)
    assert rate_limit(1.0e6, 0.9e6, 0.01, 5.0e6) == pytest.approx(0.95e6)
    assert rate_limit(1.0e6, 0.98e6, 0.01, 5.0e6) == 0.98e6


# ------------------------------------------- the boom at the pump's flow limit
def boom_fast(kind, T, v_cmd=0.3, **params):
    """The boom_switch scenario in plain Python: static hold at x0 = 0.1 m, command
    ramped 0 -> v_cmd in 0.1 s (cosim.scenarios boom_switch without its rest);
    controller every 10 ms, plant at 1 ms.  Arrays t, v, mode."""
    from models.plant import ActuatorLoadPlant

    plant = ActuatorLoadPlant(BOOM, load="beam", x0=0.1, hold=True)
    ctrl = make_controller(kind, BOOM, **params)
    out = plant.outputs()
    n = int(round(T / 1e-3))
    t = np.arange(n) * 1e-3
    v, mode = np.empty(n), np.empty(n, dtype=int)
    for k in range(n):
        meas = dict(v_cmd=v_cmd * min(t[k] / 0.1, 1.0), p_a=out["p_a"], p_b=out["p_b"],
                    p_s=out["p_s"], p_r=out["p_r"], x=out["x"], v=out["v"])
        o = ctrl.step(t[k], meas)
        out = plant.step(1e-3, dict(i_sa=o.i_sa, i_sb=o.i_sb, i_at=o.i_at, i_bt=o.i_bt,
                                    p_s_cmd=o.p_s_cmd, p_r_cmd=o.p_r_cmd))
        v[k], mode[k] = out["v"], o.mode
    assert not ctrl.fault
    return t, v, mode


def hf_rms(t, v, t0, t1, f_c=5.0):
    """RMS of v's content above f_c (4th-order Butterworth high-pass, zero phase)
    over [t0, t1]: the valves' bang-bang at 10 ms sampling is 10-15 Hz, the boom's
    oil-column mode ~1 Hz."""
    from scipy.signal import butter, sosfiltfilt

    hp = sosfiltfilt(butter(4, f_c, "highpass", fs=1.0 / (t[1] - t[0]), output="sos"), v)
    sel = (t >= t0) & (t <= t1)
    return float(np.sqrt(np.mean(hp[sel] ** 2)))


@pytest.mark.slow  # > 1 s: not in `make test-fast`
def test_boom_pe_at_flow_limit_no_valve_chatter():
    """PE raising the boom at the pump's flow limit (v_ref = q_max / A_a = 0.162 m/s):
    p_s rides on p_a, which swings with the boom; with the lagging F_open the
    openings saw P_eq <= 0 at the measured p_s while the measured drop was 1-4 MPa
    and closed the valves ("no_drive") every 2-4 samples.  Before the fix: > 5 Hz
    content 16.6 mm/s RMS over 0.6-2.3 s, v down to 68 mm/s after 1 s;
    now 1.4 mm/s and >= 105 mm/s."""
    t, v, mode = boom_fast("position_switch", 2.3, switch_fraction=0.400 / 0.845)
    assert np.all(mode[t > 0.05] == 1)  # still PE (switch at 400 mm ~ 2.6 s)
    assert hf_rms(t, v, 0.6, 2.3) < 5e-3
    assert np.min(v[t > 1.0]) > 0.09
    assert np.max(v) < 1.1 * BOOM.pump.q_max / BOOM.cylinder.A_a


@pytest.mark.slow  # > 1 s: not in `make test-fast`
def test_boom_phsre_no_valve_chatter():
    """The same for PHSRE (common scale closed when the steady state with F_open did not
    move): before the fix > 5 Hz content 13 mm/s RMS over 0.5-1.0 s (valves shut at
    0.75-0.77, 0.82-0.83, 0.88-0.89 s), now ~4.5 mm/s."""
    t, v, _ = boom_fast("phsre", 1.5)
    assert hf_rms(t, v, 0.5, 1.0) < 8e-3
    assert hf_rms(t, v, 1.0, 1.5) < 4e-3


def test_openings_drive_limit_against_measured_pressures():
    """Controller alone, PE: an estimate F that the measured supply cannot drive
    (P_eq(F) < 0).  Measured drop positive (the flow goes supply -> head): largest
    openings (K_sa at K_max or K_bt at K_max), not closed; measured drop negative
    (the load would push oil back into the supply): closed."""
    from models import modes
    from models.control.base import MODE_PE, Measurement

    ctrl = make_controller("pe", BOOM)
    A_a_, A_b_ = BOOM.cylinder.A_a, BOOM.cylinder.A_b
    p_s, p_r = 9.0e6, 0.9e6
    F_est = A_b_ * (BOOM.cylinder.R * p_s - p_r) + 5e3  # P_eq(F_est) = -5 kN / A_b
    assert modes.p_eq(MODE_PE, F=F_est, A_a=A_a_, A_b=A_b_, p_s=p_s, p_r=p_r) < 0.0
    for p_a, driven in ((8.5e6, True), (9.2e6, False)):
        meas = Measurement(v_cmd=0.16, p_a=p_a, p_b=p_r + 0.1e6, p_s=p_s, p_r=p_r, x=0.2, v=0.15)
        peq_meas = modes.p_eq_measured(MODE_PE, p_a=meas.p_a, p_b=meas.p_b, p_s=p_s, p_r=p_r,
                                       R=BOOM.cylinder.R)
        assert (peq_meas > 0.0) == driven
        K4, _ = ctrl.openings(MODE_PE, 0.16, F_est, meas)
        if driven:
            K_sa, K_bt = K4[0], K4[3]
            assert max(K_sa / BOOM.valves.sa.K_max, K_bt / BOOM.valves.bt.K_max) == pytest.approx(1.0, rel=1e-6)
            assert K_sa > 0.0 and K_bt > 0.0
        else:
            assert K4 == [0.0, 0.0, 0.0, 0.0]
