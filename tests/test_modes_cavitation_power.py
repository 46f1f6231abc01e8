"""Anti-cavitation loads (chapter III) and PCLS / independent-metering power (chapter IV):
the printed examples and a numerical check of every closed form."""
import math

import pytest
from hypothesis import given, strategies as st

from models.machines import ParameterError
from models.modes import (
    DISCRETE_MODES, Mode, alpha_etpl, alpha_opt, cavitation_load, critical_alpha,
    im_supply_pressure, pcls_chamber_pressures, pcls_supply_pressure, saved_power,
    saved_pressure_backpressure, saved_pressure_setpoint, throttling_loss_ratio,
)
from test_modes_reference import K_UNIT, MPA, raw_solve, valves_of as _ks

# seed 3.2-3.6: backhoe bucket/crowd example
A_A, A_B = 7854e-6, 4737e-6
R_TLB = 1.658
P_S, P_R = 20 * MPA, 0.7 * MPA


#: (mode, value printed in the text at alpha_opt [N], relative tolerance of "about")
TEXT_CAV = [
    (Mode.PE, 77e3, 0.01),  # 3.2: "F_L ~ 77 kN"
    (Mode.HSRE, 168e3, 0.01),  # 3.3: "F_L ~ 168 kN"
    (Mode.LSRE, 5900.0, 0.01),  # 3.4: "F_L ~ 5900 N"
    (Mode.PR, 210e3, 0.015),  # 3.5: "F_L ~ 210 kN" (read off fig 3.8)
    (Mode.LSRR, 12.5e3, 0.01),  # 3.6: "F_L ~ 12.5 kN"
]


@pytest.mark.parametrize("mode, printed, rel", TEXT_CAV)
def test_cavitation_loads_reproduce_chapter3_examples(mode, printed, rel):
    # the text quotes R = 1.6580 with both areas; A_a/A_b = 1.65801
    a = alpha_opt(A_A / A_B)
    F = cavitation_load(mode, a, A_a=A_A, A_b=A_B, p_s=P_S, p_r=P_R)
    assert F == pytest.approx(printed, rel=rel)


def test_printed_retraction_forms_are_inconsistent_with_the_text():
    """Eq. 3.47/3.56 as printed use (alpha/R)^2; their values at alpha_opt (127 kN and
    9.8 kN) miss the text's 210 kN and 12.5 kN, which (R/alpha)^2 reproduces."""
    R = A_A / A_B
    a = alpha_opt(R)
    printed_pr = (a / R) ** 2 * A_A * P_S + A_A * P_R
    printed_lsrr = (1 + (a / R) ** 2) * A_A * P_R
    assert abs(printed_pr / 210e3 - 1) > 0.3 and abs(printed_lsrr / 12.5e3 - 1) > 0.2
    assert cavitation_load(Mode.PR, a, A_a=A_A, A_b=A_B, p_s=P_S, p_r=P_R) != pytest.approx(printed_pr, rel=0.1)


@given(m=st.sampled_from(DISCRETE_MODES), log_a=st.floats(-1.5, 1.5), R=st.floats(1.2, 2.5),
       A_b=st.floats(5e-4, 8e-3), p_s=st.floats(2.0, 30.0), p_r=st.floats(0.2, 2.0),
       fric=st.floats(0.0, 3000.0), K_b=st.floats(500.0, 8000.0))
def test_cavitation_load_zeroes_inlet_pressure_in_raw_solution(m, log_a, R, A_b, p_s, p_r, fric, K_b):
    """At the overrunning load of cavitation_load the raw equations give inlet chamber
    pressure 0 (to 1e-6 of p_s), and critical_alpha inverts it."""
    A_a, p_s, p_r = R * A_b, p_s * MPA, p_r * MPA
    alpha = math.exp(log_a)
    K_b = K_b * K_UNIT
    D = m.D
    Fc = cavitation_load(m, alpha, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r, friction=fric)
    # overrunning load acts in the direction of motion: F = -D Fc; friction opposes motion
    v, pa, pb, _ = raw_solve(**_ks(m, alpha * K_b, K_b), F=-D * Fc + D * fric, A_a=A_a, A_b=A_b,
                             p_s=p_s, p_r=p_r)
    assert v * D > 0
    p_in = pa if D > 0 else pb
    assert abs(p_in) <= 1e-6 * p_s
    assert critical_alpha(m, Fc, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r, friction=fric) == pytest.approx(alpha, rel=1e-6)
    # cavitation happens on the documented side of alpha_crit
    F_more = 1.1 * Fc
    a_c = critical_alpha(m, F_more, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r, friction=fric)
    assert (a_c > alpha) == (D > 0)


def test_critical_alpha_small_load_is_always_safe():
    assert critical_alpha(Mode.LSRE, 100.0, A_a=A_A, A_b=A_B, p_s=P_S, p_r=P_R) == 0.0
    assert critical_alpha(Mode.LSRR, 100.0, A_a=A_A, A_b=A_B, p_s=P_S, p_r=P_R) == math.inf


# ------------------------------------------------------------------ chapter IV
def test_pcls_example_of_section_4_2_3():
    """P_r = 0, R = 1.4, alpha = 1.3, P_m = 1.7 MPa, P_0 = 0.7 MPa: dP_s ~ 0.55 MPa
    (eq. 4.31).  The printed ratio ~37 % (eq. 4.32) is dP_s over the conventional rod
    chamber pressure p_b = (alpha/R)^2 P_m (eq. 4.19) -- our reading; it is not a ratio
    of supply powers, which depends on the load."""
    dP = saved_pressure_backpressure(Mode.PE, 1.3, R=1.4, P_m=1.7 * MPA, p_r=0.0, P_0=0.7 * MPA)
    assert dP == pytest.approx(0.55 * MPA, rel=0.01)
    p_b_conv = pcls_chamber_pressures(Mode.PE, 1.3, F=0.0, A_a=1.4e-3, A_b=1e-3, p_r=0.0, P_m=1.7 * MPA)[2]
    assert dP / p_b_conv == pytest.approx(0.37, abs=0.005)


@given(m=st.sampled_from([Mode.PE, Mode.PR]), R=st.floats(1.1, 2.5), A_b=st.floats(5e-4, 8e-3),
       alpha=st.floats(0.3, 4.0), P_m=st.floats(0.3, 3.0), p_r=st.floats(0.0, 1.5),
       Fx=st.floats(0.0, 10.0), K_b=st.floats(500.0, 8000.0))
def test_pcls_supply_pressure_matches_raw_solution(m, R, A_b, alpha, P_m, p_r, Fx, K_b):
    """At p_s from eq. 4.16/4.48 the raw equations give p_s - p_inlet = P_m."""
    A_a, P_m, p_r = R * A_b, P_m * MPA, p_r * MPA
    F_hyd = Fx * MPA * A_b
    K_b *= K_UNIT
    p_s = pcls_supply_pressure(m, alpha, F=F_hyd, A_a=A_a, A_b=A_b, p_r=p_r, P_m=P_m)
    F = F_hyd if m is Mode.PE else -F_hyd  # F of the raw solver = p_a A_a - p_b A_b
    v, pa, pb, _ = raw_solve(**_ks(m, alpha * K_b, K_b), F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
    p_in = pa if m is Mode.PE else pb
    assert p_s - p_in == pytest.approx(P_m, rel=1e-6)
    _, pa2, pb2 = pcls_chamber_pressures(m, alpha, F=F_hyd, A_a=A_a, A_b=A_b, p_r=p_r, P_m=P_m)
    assert pa2 == pytest.approx(pa, rel=1e-6, abs=1e-6 * p_s) and pb2 == pytest.approx(pb, rel=1e-6, abs=1e-6 * p_s)
    # back pressure regulation: with the outlet held at P_0 (by choosing the outlet valve)
    # the inlet margin P_m needs im_supply_pressure; the difference is eq. 4.29/4.59
    P_0 = p_r + 0.3 * MPA
    p_im = im_supply_pressure(m, F=F_hyd, A_a=A_a, A_b=A_b, P_0=P_0, P_m=P_m)
    # find the outlet opening that holds P_0 at p_im: p_out - p_r = (q_out/K_out)^2
    v_im = v  # same flow requirement: same inlet opening and margin give the same speed
    if m is Mode.PE:
        K_in = alpha * K_b
        K_out = A_b * v_im / math.sqrt(P_0 - p_r)
        ks = dict(K_sa=K_in, K_bt=K_out)
    else:
        K_in = K_b
        K_out = A_a * abs(v_im) / math.sqrt(P_0 - p_r)
        ks = dict(K_sb=K_in, K_at=K_out)
    v2, pa3, pb3, _ = raw_solve(**ks, F=F, A_a=A_a, A_b=A_b, p_s=p_im, p_r=p_r)
    p_out = pb3 if m is Mode.PE else pa3
    p_in = pa3 if m is Mode.PE else pb3
    assert v2 == pytest.approx(v, rel=1e-6)
    assert p_out == pytest.approx(P_0, rel=1e-6) and p_im - p_in == pytest.approx(P_m, rel=1e-6)
    dP = saved_pressure_backpressure(m, alpha, R=R, P_m=P_m, p_r=p_r, P_0=P_0)
    assert p_s - p_im == pytest.approx(dP, rel=1e-6, abs=1e-6 * p_s)


def test_saved_pressure_setpoint_eq_4_63_and_text_remarks():
    """eq. 4.63 with R = 1.658, P_min = 1 MPa: negative for P_m = 1 MPa at small alpha
    ('the spool valve system is more efficient'), positive for P_m = 3 MPa."""
    R = 1.658
    assert saved_pressure_setpoint(1.0, R=R, P_m=1 * MPA, P_min=1 * MPA) < 0
    assert saved_pressure_setpoint(1.0, R=R, P_m=3 * MPA, P_min=1 * MPA) > 0
    # cross-check against the two supply pressures it compares (eq. 4.61)
    A_b = 1e-3
    A_a = R * A_b
    F = 30e3
    p_pcls = pcls_supply_pressure(Mode.PE, 1.0, F=F, A_a=A_a, A_b=A_b, p_r=0.5 * MPA, P_m=2 * MPA)
    p_set = ((R + 1) * 1 * MPA + F / A_b + 0.5 * MPA) / R
    assert p_pcls - p_set == pytest.approx(saved_pressure_setpoint(1.0, R=R, P_m=2 * MPA, P_min=1 * MPA), rel=1e-9)
    assert saved_power(0.5 * MPA, 1e-3) == pytest.approx(500.0)


@given(R=st.floats(1.1, 3.0), alpha=st.floats(0.2, 6.0), K_b=st.floats(500.0, 8000.0),
       P_eq=st.floats(0.5, 20.0))
def test_throttling_loss_ratio_matches_raw_solution(R, alpha, K_b, P_eq):
    """Head/rod valve throttling power q dp from the raw solution = R^3/alpha^2 (eq. 4.85)."""
    A_b = 2e-3
    A_a = R * A_b
    K_b *= K_UNIT
    p_s, p_r = 25 * MPA, 0.5 * MPA
    F = A_b * (R * p_s - p_r - P_eq * MPA)
    v, pa, pb, _ = raw_solve(K_sa=alpha * K_b, K_bt=K_b, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
    ratio = (A_a * v * (p_s - pa)) / (A_b * v * (pb - p_r))
    assert ratio == pytest.approx(throttling_loss_ratio(alpha, R), rel=1e-6)
    assert throttling_loss_ratio(alpha_etpl(R), R) == pytest.approx(1.0, rel=1e-12)


def test_throttling_loss_ratio_at_alpha_opt_is_2_1():
    """4.5: 'if alpha_opt is used, the power loss ratio is 2.1' (R = 1.658: R^1.5 = 2.135)."""
    assert throttling_loss_ratio(alpha_opt(R_TLB), R_TLB) == pytest.approx(2.1, abs=0.05)


@pytest.mark.parametrize("call, name", [
    (lambda: cavitation_load(Mode.PE, 0.0, A_a=A_A, A_b=A_B, p_s=P_S, p_r=P_R), "alpha"),
    (lambda: cavitation_load(Mode.PE, -1.0, A_a=A_A, A_b=A_B, p_s=P_S, p_r=P_R), "alpha"),
    (lambda: cavitation_load(Mode.PE, 1.0, A_a=-A_A, A_b=A_B, p_s=P_S, p_r=P_R), "A_a"),
    (lambda: cavitation_load(Mode.PR, 1.0, A_a=A_A, A_b=A_B, p_s=0.1 * MPA, p_r=P_R), "p_s"),
    (lambda: cavitation_load(Mode.PE, 1.0, A_a=A_A, A_b=A_B, p_s=P_S, p_r=P_R, friction=-1.0), "friction"),
    (lambda: critical_alpha(Mode.PE, math.nan, A_a=A_A, A_b=A_B, p_s=P_S, p_r=P_R), "F_load"),
    (lambda: pcls_supply_pressure(Mode.HSRE, 1.0, F=0.0, A_a=A_A, A_b=A_B, p_r=0.0, P_m=1e6), "PE and PR"),
    (lambda: pcls_supply_pressure(Mode.PE, 1.0, F=0.0, A_a=A_A, A_b=A_B, p_r=0.0, P_m=0.0), "P_m"),
    (lambda: throttling_loss_ratio(0.0, 1.5), "alpha"),
])
def test_bad_input_raises(call, name):
    with pytest.raises(ParameterError, match=name):
        call()
