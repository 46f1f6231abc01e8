"""The spool valve's own steady state (models.control.pcls.spool_steady), which the family test
holds the PCLS baseline to: an open-loop spool meters the command while its meter-out notch holds
the load, and under a load that overruns the notch the inlet cavitates and the notch sets the speed.

Checked here against the equations it solves, written out independently (force balance with the
friction of eq. 5.20, the orifice law through the meter-out notch, the return check's flow), the
spool relations of eq. 4.3-4.4 on a frictionless machine, properties over loads and speeds
(hypothesis), and the controller itself (the notch it opens is the notch assumed).  The dynamic
comparison is the family test (tests/test_family.py): the FMUs' steady speed against this one
within 5 %.
"""
import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models.control import make_controller
from models.control.pcls import (PCLSParams, return_pressure, spool_alphas, spool_speed_limits,
                                 spool_steady)
from models.hydraulics.chamber import friction_force
from models.hydraulics.return_line import check_flow
from models.machines import ParameterError, load_machine

MACHINES = {name: load_machine(name) for name in ("backhoe_crowd", "datasheet_63mm")}
P = PCLSParams()


def frictionless(m):
    return dataclasses.replace(m, friction=dataclasses.replace(m.friction, a1=0.0, a2=0.0, C=0.0))


def notch(m, direction, speed):
    """(K_out, A_in, A_out) of the spool opened for ``speed``: K_in = A_in v / sqrt(P_m) (eq. 4.13)."""
    a_ext, a_ret = spool_alphas(m, P)
    cyl = m.cylinder
    A_in, A_out = (cyl.A_a, cyl.A_b) if direction > 0 else (cyl.A_b, cyl.A_a)
    K_in = A_in * speed / math.sqrt(P.P_m)
    return (K_in / a_ext if direction > 0 else a_ret * K_in), A_in, A_out


def residuals(m, direction, F, speed, s):
    """The equations of the steady state, relative: force balance, meter-out orifice law at the
    return pressure that the check passes the outlet flow at."""
    cyl = m.cylinder
    v_cap = spool_speed_limits(m, P)[1 if direction > 0 else 0]
    K_out, A_in, A_out = notch(m, direction, min(speed, abs(v_cap)))
    f = friction_force(m.friction, s.p_a, s.p_b, direction * s.v)
    force = (s.p_a * cyl.A_a - s.p_b * cyl.A_b - F - f) / max(abs(F), s.p_a * cyl.A_a, 1.0)
    p_out = s.p_b if direction > 0 else s.p_a
    Q = A_out * s.v
    p_r = return_pressure(m, Q)
    check = (check_flow(m.return_line, p_r) - Q) / Q
    orifice = (K_out * math.sqrt(p_out - p_r) - Q) / Q
    return force, check, orifice


@pytest.mark.parametrize("name", sorted(MACHINES))
@pytest.mark.parametrize("direction", [1, -1])
def test_hold_case_gives_the_drop_of_eq_4_3_4_4(name, direction):
    """Frictionless, a resisting load: speed = command, outlet drop (alpha_ext/R)^2 P_m in
    extension and (R/alpha_ret)^2 P_m in retraction, independent of the speed."""
    m = frictionless(MACHINES[name])
    R = m.cylinder.R
    a_ext, a_ret = spool_alphas(m, P)
    drop = (a_ext / R) ** 2 * P.P_m if direction > 0 else (R / a_ret) ** 2 * P.P_m
    for speed in (0.02, 0.05):
        s = spool_steady(m, P, direction, 5e3 * direction, speed)
        assert not s.cavitating and s.v == speed
        A_out = m.cylinder.A_b if direction > 0 else m.cylinder.A_a
        p_out = s.p_b if direction > 0 else s.p_a
        assert p_out - return_pressure(m, A_out * speed) == pytest.approx(drop, rel=1e-12)
        assert max(abs(r) for r in residuals(m, direction, 5e3 * direction, speed, s)) < 1e-9


@pytest.mark.parametrize("name", sorted(MACHINES))
@pytest.mark.parametrize("direction", [1, -1])
def test_overrunning_load_cavitates_and_the_notch_sets_the_speed(name, direction):
    """A large assisting load: the inlet sits at the vapour pressure, the speed is above the
    command, and the state solves the force balance and the orifice law (checked independently)."""
    m = MACHINES[name]
    F = -direction * 0.5 * m.pump.p_max * m.cylinder.A_b
    s = spool_steady(m, P, direction, F, 0.05)
    assert s.cavitating
    assert (s.p_a if direction > 0 else s.p_b) == m.fluid.p_vapour
    assert s.v > 0.05
    assert max(abs(r) for r in residuals(m, direction, F, 0.05, s)) < 1e-9


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(sorted(MACHINES)), direction=st.sampled_from([1, -1]),
       load=st.floats(-1.0, 1.0), speed=st.floats(0.005, 0.3))
def test_steady_state_properties(name, direction, load, speed):
    """Over loads (a fraction of the pump's force on the rod side) and speeds: the equations hold;
    the command is met exactly where the notch holds the load, exceeded where it cannot; the
    speed never falls as the assisting load grows."""
    m = MACHINES[name]
    F = direction * load * m.pump.p_max * m.cylinder.A_b
    s = spool_steady(m, P, direction, F, speed)
    v_cap = abs(spool_speed_limits(m, P)[1 if direction > 0 else 0])
    assert max(abs(r) for r in residuals(m, direction, F, speed, s)) < 1e-8
    if s.cavitating:
        assert s.v >= min(speed, v_cap) * (1 - 1e-12)
        s2 = spool_steady(m, P, direction, F - direction * 1e3, speed)  # 1 kN more assisting
        assert s2.cavitating and s2.v >= s.v
    else:
        assert s.v == min(speed, v_cap)
        assert (s.p_a if direction > 0 else s.p_b) >= m.fluid.p_vapour


def test_the_controller_opens_the_notch_assumed():
    """The PCLS controller's conductances are the notch of spool_steady (meter-in for the
    command at P_m, meter-out coupled by alpha), so the family's expectation is about this spool."""
    m = MACHINES["backhoe_crowd"]
    c = make_controller("pcls", m)
    for k in range(400):  # ramp up to 0.1 m/s and hold (accel_limit)
        out = c.step(k * c.params.sample_time, dict(v_cmd=0.1, p_a=5e6, p_b=2e6, p_s=6.7e6, p_r=0.7e6,
                                                     x=0.3, v=0.1))
    K_out, _, _ = notch(m, 1, 0.1)
    assert out.K_bt == pytest.approx(K_out, rel=1e-12)
    assert out.K_sa == pytest.approx(K_out * spool_alphas(m, P)[0], rel=1e-12)


def test_bad_input_is_named():
    m = MACHINES["backhoe_crowd"]
    with pytest.raises(ParameterError, match="direction"):
        spool_steady(m, P, 0, 1e3, 0.1)
    with pytest.raises(ParameterError, match="speed"):
        spool_steady(m, P, 1, 1e3, -0.1)
    with pytest.raises(ParameterError, match="F must be finite"):
        spool_steady(m, P, 1, math.nan, 0.1)
