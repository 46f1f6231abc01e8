"""Controller tuning derived from the machine (models/control/tuning.py, docs/tuning.md).

The rules are checked against the force balance written independently (chamber pressures at
p_r -+ P_min, not the closed form), reproduce the thesis's own value on the machine it was given
for, hold over generated machines, and give way to explicit values in the documented order.  The
start-up search and the inertia-compensated load estimate are checked on the controller itself.
"""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models.control import make_controller, tuning
from models.machines import ParameterError, load_machine
from models.machines.family import generate_one, to_machine

CROWD = load_machine("backhoe_crowd")


def _lsre_force_by_pressures(m):
    """LSRE at the highest return request: head at p_r - P_min (fed through K_at), rod at
    p_r + P_min (draining through K_bt), force = p_a A_a - p_b A_b (eq. 3.2)."""
    P_min = m.control.P_min
    p_r = m.pump.p_max - P_min
    return (p_r - P_min) * m.cylinder.A_a - (p_r + P_min) * m.cylinder.A_b


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000))
def test_lsre_capability_is_the_force_balance_at_the_highest_return_request(i):
    m = to_machine(generate_one(3, i % 400))
    assert tuning.lsre_force_capability(m) == pytest.approx(_lsre_force_by_pressures(m), rel=1e-12)
    F_1, F_2 = tuning.interp_band(m)
    assert F_2 > F_1
    assert tuning.regen_load(m) == pytest.approx(tuning.REGEN_FRACTION * tuning.lsre_force_capability(m))


def test_rule_reproduces_chapter_9_on_the_crowd():
    """9.3: 13.5 kN on the backhoe crowd; its machine file states it (seed), the rule gives it
    within 1 % (the rule's fraction is reconstructed from it)."""
    assert CROWD.control.regen_load == 13.5e3 and CROWD.source("control.regen_load").kind == "seed"
    assert tuning.REGEN_FRACTION * tuning.lsre_force_capability(CROWD) == pytest.approx(13.5e3, rel=0.01)
    assert tuning.interp_band(CROWD) == pytest.approx((10e3, 17e3))
    assert tuning.lsre_force_capability(CROWD) == pytest.approx(71.6e3, rel=2e-3)  # docs/tuning.md


def test_explicit_values_win_in_the_documented_order():
    m63 = load_machine("datasheet_63mm")
    assert m63.control.regen_load is None
    derived = tuning.regen_load(m63)
    assert derived == pytest.approx(3.394e3, rel=1e-3)
    assert make_controller("ch9_2", m63).params.switch_load == pytest.approx(derived)
    assert make_controller("ch9_4", m63).params.regen_load == pytest.approx(derived)
    assert make_controller("ch9_2", m63, switch_load=9e3).params.switch_load == 9e3  # parameter wins
    assert make_controller("ch9_2", CROWD).params.switch_load == 13.5e3  # machine file over rule
    c3 = make_controller("ch9_3", m63, F_2=5e3)
    assert c3.params.F_2 == 5e3 and c3.params.F_1 == pytest.approx(tuning.interp_band(m63)[0])


def _without_load_bandwidth(m):
    import dataclasses

    return dataclasses.replace(m, control=dataclasses.replace(m.control, load_bandwidth=None))


def test_load_bandwidth_rule_on_a_rigid_load():
    """Without control.load_bandwidth a rigid-load machine gets LOAD_BANDWIDTH_FRACTION x omega_h at
    mid stroke: the crowd's own 30 rad/s (the fraction is reconstructed from it; omega_h of the
    crowd computed here from eq. 5.13-5.14 by hand, not by the function the rule calls), a
    heavier load a proportionally slower estimate (omega_h ~ 1/sqrt(M)); the file's value and
    an explicit open_omega win."""
    import dataclasses

    m = _without_load_bandwidth(CROWD)
    cyl, B = m.cylinder, m.fluid.bulk_modulus
    x = 0.5 * cyl.stroke
    V_a, V_b = cyl.V0_a + cyl.A_a * x, cyl.V0_b + cyl.A_b * (cyl.stroke - x)
    omega_h = math.sqrt(B * (cyl.A_a ** 2 / V_a + cyl.A_b ** 2 / V_b) / m.load.mass)
    assert omega_h == pytest.approx(98.7044, rel=1e-5)  # `python -m cosim machine check backhoe_crowd`
    assert tuning.load_bandwidth(m) == pytest.approx(30.0, rel=1e-5)
    heavy = dataclasses.replace(m, load=dataclasses.replace(m.load, mass=4.0 * m.load.mass))
    assert tuning.load_bandwidth(heavy) == pytest.approx(15.0, rel=1e-5)
    assert make_controller("pe", heavy).params.open_omega == pytest.approx(15.0, rel=1e-5)
    assert make_controller("pe", CROWD).params.open_omega == 30.0  # the file's calibration
    assert make_controller("pe", heavy, open_omega=7.0).params.open_omega == 7.0  # parameter wins


def test_accel_limit_rule_and_its_order():
    """accel_limit: control.v_max / COMMAND_RAMP_TIME where the file states none (the crowd's
    0.3 m/s gives exactly the 2 m/s^2 every controller had: its results are unchanged), the file's
    value (the extender's 2.0, with which Table 6.1 was calibrated) and an explicit parameter win;
    a bad value in the file is refused naming the entry."""
    import dataclasses

    assert CROWD.control.accel_limit is None and tuning.accel_limit(CROWD) == 2.0
    assert make_controller("pe", CROWD).params.accel_limit == 2.0
    m63 = load_machine("datasheet_63mm")
    assert tuning.accel_limit(m63) == pytest.approx(m63.control.v_max / 0.15, rel=1e-12)
    fast = dataclasses.replace(CROWD, control=dataclasses.replace(CROWD.control, v_max=1.2))
    assert tuning.accel_limit(fast) == pytest.approx(8.0, rel=1e-12)  # reaches 1.2 m/s in 0.15 s
    ext = load_machine("telehandler_extender")
    assert ext.control.accel_limit == 2.0 and tuning.accel_limit(ext) == 2.0  # stated: not 0.8 / 0.15
    assert make_controller("phsre", fast, accel_limit=3.0).params.accel_limit == 3.0
    with pytest.raises(ParameterError, match="control.accel_limit"):
        dataclasses.replace(CROWD.control, accel_limit=-1.0)


def test_a_flexible_load_must_state_its_load_bandwidth():
    boom = load_machine("telehandler_boom")
    assert tuning.load_bandwidth(boom) == 2.0
    with pytest.raises(ParameterError, match="control.load_bandwidth must be stated for a flexible load"):
        tuning.load_bandwidth(_without_load_bandwidth(boom))
    with pytest.raises(ParameterError, match="telehandler_boom"):
        make_controller("pe", _without_load_bandwidth(boom))


def test_a_band_that_cannot_hold_names_both_ends():
    with pytest.raises(ParameterError) as exc:
        make_controller("ch9_3", CROWD, F_2=5e3)  # below the derived F_1 = 10 kN
    assert "F_1=10000" in str(exc.value) and "F_2=5000" in str(exc.value)


def test_controller_fmu_parameter_zero_means_derived():
    """The FMU's tuning start value 0 stands for "derived" (docs/tuning.md)."""
    import fmu_src.imhyd_ctrl_load_switch as mod  # also the chapter 9 controller 2 (alias ch9_2)

    cls = next(v for v in vars(mod).values() if isinstance(v, type) and getattr(v, "kind", "") == "load_switch")
    assert "switch_load" in cls.derived_when_zero
    var = next(v for v in cls.variables if v.name == "switch_load")
    assert var.start == 0.0 and "derived from the machine" in var.description


def _meas(v_cmd, p_a, p_b, p_s, v, x=0.2):
    return dict(v_cmd=v_cmd, p_a=p_a, p_b=p_b, p_s=p_s, p_r=0.7e6, x=x, v=v)


def test_start_up_search_raises_the_supply_request_until_the_piston_moves():
    """Standing still under a command (an end stop carries the load): the supply request rises by
    search_rate x sample time per sample; once the piston moves it follows the estimate again."""
    c = make_controller("pe", CROWD)
    Ts = c.params.sample_time
    rate = tuning.search_rate(CROWD)
    assert rate == pytest.approx((25e6 - 3e6) / 0.5)
    ps = []
    for k in range(12):  # the piston does not move, pressures stay at a light hold
        ps.append(c.step(k * Ts, _meas(0.1, 1.0e6, 0.0, 3.0e6, 0.0)).p_s_cmd)
    steps = np.diff(ps[3:])
    assert np.all(steps >= rate * Ts * (1 - 1e-9)), steps
    moving = c.step(12 * Ts, _meas(0.1, 1.0e6, 0.0, ps[-1], 0.05)).p_s_cmd
    assert moving < ps[-1]  # the estimate's set point again (the search has stopped)


def test_load_estimate_subtracts_the_inertia_of_the_measured_speed_change():
    """p_a A_a - p_b A_b = F_ext + M a: with the speed rising 0.01 m/s per 10 ms sample (a = 1
    m/s^2) the raw estimate is the hydraulic force less M a = 2000 N; without the compensation it
    is the hydraulic force."""
    A_a, A_b, M = CROWD.cylinder.A_a, CROWD.cylinder.A_b, CROWD.load.mass
    p_a, p_b = 8e6, 1e6
    F_hyd = p_a * A_a - p_b * A_b
    raw = {}
    for comp in (True, False):
        c = make_controller("pe", CROWD, inertia_compensation=comp)
        for k in range(6):
            c.step(k * 0.01, _meas(0.3, p_a, p_b, 12e6, 0.05 + 0.01 * k))
        raw[comp] = c._est.F_raw
    assert raw[False] == pytest.approx(F_hyd, rel=1e-12)
    assert raw[True] == pytest.approx(F_hyd - M * 1.0, rel=1e-9)
    assert M == 2000.0 and math.isclose(raw[False] - raw[True], 2000.0, rel_tol=1e-9)


def test_anti_cavitation_follow_up_feeds_the_inlet_at_the_measured_speed():
    """PE with an overrunning load (the cavitation limit of section 2.4 active) and the piston
    faster than the reference: the inlet K_sa grows by |v| / |v_ref|, the outlet K_bt does not."""
    from models.control.discrete import DiscreteController

    c = make_controller("pe", CROWD)
    assert isinstance(c, DiscreteController)
    F = -40e3  # assists extension: the head chamber needs the anti-cavitation ratio
    p_b = (-F + 0.5e6 * CROWD.cylinder.A_a) / CROWD.cylinder.A_b
    from models.control.base import Measurement

    from models.control.base import follow_up_gain

    slow = Measurement(0.1, 0.3e6, p_b, 10e6, 0.7e6, 0.3, 0.1)  # head chamber near p_cav + P_min
    fast = slow._replace(v=0.15)
    K_slow, vo = c.openings(1, 0.1, F, slow)
    K_fast, _ = c.openings(1, 0.1, F, fast)
    assert "cavitation" in vo.limits
    gain = follow_up_gain(0.15, 0.1)
    assert gain == pytest.approx(1.5)
    assert K_fast[0] == pytest.approx(min(gain * K_slow[0], CROWD.valves.sa.K_max), rel=1e-12)
    assert K_fast[3] == K_slow[3]
    K_high, _ = c.openings(1, 0.1, F, fast._replace(p_a=2e6))  # the head chamber well filled: none
    assert K_high[0] == c.openings(1, 0.1, F, slow._replace(p_a=2e6))[0][0]
    # an opposing load (the inlet drives the motion): no follow-up
    opp = Measurement(0.1, 8e6, 1e6, 12e6, 0.7e6, 0.3, 0.15)
    K_o, vo_o = c.openings(1, 0.1, 30e3, opp)
    K_o2, _ = c.openings(1, 0.1, 30e3, opp._replace(v=0.1))
    assert "cavitation" not in vo_o.limits and K_o == K_o2


def test_follow_up_where_another_limit_sets_the_openings():
    """PR retraction with an overrunning load (F > 0 opposes extension: it assists retraction) where
    section 2.4's cavitation limit does not set the ratio (the family's m033 at the final stop): the
    fed rod chamber at the vapour floor and the piston faster than the reference, the inlet K_sb
    grows by |v| / |v_ref| all the same (until 2026-12-24 only under the cavitation limit: the rod
    chamber sat at the floor for 170 ms); the outlet K_at keeps the reference's sizing."""
    from models.control.base import Measurement, follow_up_gain

    c = make_controller("pe", CROWD)
    F, v_ref = 20e3, -0.1
    A_a = CROWD.cylinder.A_a
    slow = Measurement(v_ref, F / A_a, -0.05e6, 3e6, 0.7e6, 0.4, v_ref)  # rod chamber at the floor
    fast = slow._replace(v=1.3 * v_ref)
    K_slow, vo = c.openings(2, v_ref, F, slow)
    K_fast, _ = c.openings(2, v_ref, F, fast)
    assert "cavitation" not in vo.limits  # another limit set the openings
    gain = follow_up_gain(fast.v, v_ref)
    assert gain == pytest.approx(1.3)
    assert K_slow[1] > 0.0 and K_fast[1] == pytest.approx(min(gain * K_slow[1], CROWD.valves.sb.K_max), rel=1e-12)
    assert K_fast[2] == K_slow[2]
    # the same speeds under a load that opposes the retraction (F < 0): the inlet drives, no follow-up
    K_o, _ = c.openings(2, v_ref, -F, fast._replace(p_a=0.5e6, p_b=8e6))
    assert K_o == c.openings(2, v_ref, -F, slow._replace(p_a=0.5e6, p_b=8e6))[0]
