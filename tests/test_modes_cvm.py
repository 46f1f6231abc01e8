"""Continuously variable modes (chapter VIII): reductions, special cases, PLSRE valve
control and set points, against the raw-equation reference."""
import math

import pytest
from hypothesis import assume, given, strategies as st

from models.machines import ParameterError
from models.modes import (
    Mode, cvm_supply_setpoint, cvm_velocity, k_cvm, k_cvm_inter, k_eq, p_cvm, p_cvm_inter, p_eq,
    plsre_valve_control, velocity,
)
from test_modes_reference import K_UNIT, MPA, raw_solve

CVMS = [Mode.PHSRE, Mode.PLSRR, Mode.PLSRE]
K_ = st.floats(200.0, 10000.0).map(lambda k: k * K_UNIT)
D_OF = {Mode.PHSRE: 1, Mode.PLSRR: -1, Mode.PLSRE: 1}


def _valves(m, K1, K2, K3):
    """The three valves of a CVM: (powered valve, parallel pair)."""
    if m is Mode.PHSRE:
        return dict(K_sa=K1, K_sb=K2, K_bt=K3)
    if m is Mode.PLSRR:
        return dict(K_at=K1, K_sb=K2, K_bt=K3)
    return dict(K_bt=K1, K_sa=K2, K_at=K3)


@given(m=st.sampled_from(CVMS), R=st.floats(1.2, 2.5), A_b=st.floats(5e-4, 8e-3), K1=K_, K2=K_, K3=K_,
       p_s=st.floats(2.0, 30.0), p_r=st.floats(0.0, 2.0), Fx=st.floats(-0.6, 0.9))
def test_cvm_reduction_identity_at_raw_operating_point(m, R, A_b, K1, K2, K3, p_s, p_r, Fx):
    """At the scipy solution of the raw equations, A_b |v| = K_CVM sqrt(P_CVM) with
    P_CVM,Inter and K_CVM of eq. 8.1-8.12 (signed-root form), and cvm_velocity agrees."""
    A_a, p_s, p_r = R * A_b, p_s * MPA, p_r * MPA
    F = Fx * p_s * A_a if D_OF[m] > 0 else -Fx * p_s * A_b
    ks = _valves(m, K1, K2, K3)
    v, pa, pb, _ = raw_solve(**ks, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
    assert cvm_velocity(m, **ks, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r) == pytest.approx(v, rel=1e-6, abs=1e-9)
    p_ch = pa if m is Mode.PLSRE else pb
    P_I = p_cvm_inter(m, **ks, p_chamber=p_ch, p_s=p_s, p_r=p_r)
    P = p_cvm(m, P_inter=P_I, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
    K = k_cvm(m, **ks, R=R)
    D = D_OF[m]
    lhs = D * A_b * v
    rhs = K * math.copysign(math.sqrt(abs(P)), P)
    assert lhs == pytest.approx(rhs, rel=1e-6, abs=1e-9 * K * math.sqrt(p_s))
    # where the thesis's printed closed form is real-valued, P_I equals it
    if m is Mode.PHSRE and pb >= p_s:
        Ksb, Kbt = ks["K_sb"], ks["K_bt"]
        printed = (Kbt ** 2 * p_r + Ksb ** 2 * p_s - 2 * Kbt * Ksb * math.sqrt((pb - p_r) * (pb - p_s))) / (Kbt ** 2 + Ksb ** 2)
        assert P_I == pytest.approx(printed, rel=1e-6, abs=1e-6 * p_s)
    if m is Mode.PLSRR and pb <= p_r:
        Ksb, Kbt = ks["K_sb"], ks["K_bt"]
        printed = (Kbt ** 2 * p_r + Ksb ** 2 * p_s + 2 * Kbt * Ksb * math.sqrt((p_r - pb) * (p_s - pb))) / (Kbt ** 2 + Ksb ** 2)
        assert P_I == pytest.approx(printed, rel=1e-6, abs=1e-6 * p_s)
    if m is Mode.PLSRE and pa <= p_r:
        Ksa, Kat = ks["K_sa"], ks["K_at"]
        printed = (Kat ** 2 * p_r + Ksa ** 2 * p_s + 2 * Kat * Ksa * math.sqrt((p_s - pa) * (p_r - pa))) / (Ksa ** 2 + Kat ** 2)
        assert P_I == pytest.approx(printed, rel=1e-6, abs=1e-6 * p_s)
    assert k_cvm_inter(3.0, 4.0) == 5.0


SPECIAL = [  # (CVM, valve closed, distinct mode, (K_a name, K_b name))
    (Mode.PHSRE, "K_sb", Mode.PE, ("K_sa", "K_bt")),
    (Mode.PHSRE, "K_bt", Mode.HSRE, ("K_sa", "K_sb")),
    (Mode.PLSRR, "K_bt", Mode.PR, ("K_at", "K_sb")),
    (Mode.PLSRR, "K_sb", Mode.LSRR, ("K_at", "K_bt")),
    (Mode.PLSRE, "K_at", Mode.PE, ("K_sa", "K_bt")),
    (Mode.PLSRE, "K_sa", Mode.LSRE, ("K_at", "K_bt")),
]


@pytest.mark.parametrize("cvm, closed, mode, ab", SPECIAL)
@given(K1=K_, K2=K_, K3=K_, P_eq=st.floats(0.2, 20.0))
def test_distinct_modes_are_special_cases_of_cvms(cvm, closed, mode, ab, K1, K2, K3, P_eq):
    A_a, A_b, p_s, p_r = 3848e-6, 1924.4e-6, 25 * MPA, 0.7 * MPA
    R = A_a / A_b
    ks = _valves(cvm, K1, K2, K3)
    ks[closed] = 0.0
    D = mode.D
    S_a, S_b, _ = mode.S_a, mode.S_b, D
    p_na = p_s if S_a > 0 else p_r
    p_nb = p_s if S_b > 0 else p_r
    F = A_b * (R * p_na - p_nb - D * P_eq * MPA)
    K_a, K_b = ks[ab[0]], ks[ab[1]]
    v_cvm = cvm_velocity(cvm, **ks, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
    v_mode = velocity(mode, K_a, K_b, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
    assert v_cvm == pytest.approx(v_mode, rel=1e-6)
    assert k_cvm(cvm, **ks, R=R) == pytest.approx(k_eq(mode, K_a, K_b, R), rel=1e-12)
    v, pa, pb, _ = raw_solve(**ks, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
    P_I = p_cvm_inter(cvm, **ks, p_chamber=pa if cvm is Mode.PLSRE else pb, p_s=p_s, p_r=p_r)
    assert p_cvm(cvm, P_inter=P_I, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r) == pytest.approx(
        p_eq(mode, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r), rel=1e-6)


@given(v=st.floats(0.02, 0.8), gamma=st.floats(0.0, 5.0), K_bt=st.floats(2000.0, 10000.0),
       Fx=st.floats(-0.5, 0.6), p_s=st.floats(5.0, 30.0), p_r=st.floats(0.3, 2.0),
       R=st.floats(1.2, 2.5))
def test_plsre_valve_control_gives_commanded_speed(v, gamma, K_bt, Fx, p_s, p_r, R):
    """eq. 8.24-8.34: the three openings, put into the raw equations, give the commanded
    speed and the desired workport pressures P_a,Des, P_b,Des."""
    A_b = 1924.4e-6
    A_a = R * A_b
    p_s, p_r, K_bt = p_s * MPA, p_r * MPA, K_bt * K_UNIT
    F = Fx * p_s * A_a
    try:
        res = plsre_valve_control(v, gamma, K_bt, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
    except ParameterError:
        # infeasible: then no head pressure gives a positive P_CVM or K_bt is too small
        assume(False)
    assert res.K_sa == pytest.approx(gamma * res.K_at, rel=1e-12)
    vr, pa, pb, _ = raw_solve(K_sa=res.K_sa, K_at=res.K_at, K_bt=res.K_bt, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
    assert vr == pytest.approx(v, rel=1e-6)
    assert pa == pytest.approx(res.p_a, rel=1e-6, abs=1e-6 * p_s)
    assert pb == pytest.approx(res.p_b, rel=1e-6, abs=1e-6 * p_s)


def test_plsre_gamma_zero_is_lsre():
    A_a, A_b, p_s, p_r = 7854e-6, 4737e-6, 20 * MPA, 0.7 * MPA
    K_bt = 6000 * K_UNIT
    res = plsre_valve_control(0.1, 0.0, K_bt, F=-10e3, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
    assert res.K_sa == 0.0
    assert velocity(Mode.LSRE, res.K_at, K_bt, F=-10e3, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r) == pytest.approx(0.1, rel=1e-9)
    with pytest.raises(ParameterError, match="P_CVM"):
        # a resisting load LSRE cannot push at any K_at (gamma = 0)
        plsre_valve_control(0.1, 0.0, K_bt, F=10e3, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)


@given(R=st.floats(1.2, 2.5), pa=st.floats(0.0, 25.0), pb=st.floats(0.0, 25.0), p_r=st.floats(0.0, 1.5),
       P_min=st.floats(0.1, 1.5))
def test_cvm_setpoints_put_weighted_pmin_across_valves(R, pa, pb, p_r, P_min):
    """eq. 8.35-8.39: at the set point the drops weighted as in the reductions (head-side
    drops by R, eq. 8.36) add up to (R + 2) P_min (PHSRE, PLSRR) or (2R + 1) P_min (PLSRE)."""
    pa, pb, p_r, P_min = pa * MPA, pb * MPA, p_r * MPA, P_min * MPA
    s = cvm_supply_setpoint(Mode.PHSRE, p_a=pa, p_b=pb, p_r=p_r, R=R, P_min=P_min)
    assert R * (s - pa) + (pb - p_r) + (pb - s) == pytest.approx((R + 2) * P_min, rel=1e-9, abs=1e-3)
    s = cvm_supply_setpoint(Mode.PLSRR, p_a=pa, p_b=pb, p_r=p_r, R=R, P_min=P_min)
    assert R * (pa - p_r) + (s - pb) + (p_r - pb) == pytest.approx((R + 2) * P_min, rel=1e-9, abs=1e-3)
    s = cvm_supply_setpoint(Mode.PLSRE, p_a=pa, p_b=pb, p_r=p_r, R=R, P_min=P_min)
    assert R * (s - pa) + R * (p_r - pa) + (pb - p_r) == pytest.approx((2 * R + 1) * P_min, rel=1e-9, abs=1e-3)


@pytest.mark.parametrize("call, name", [
    (lambda: k_cvm(Mode.PE, K_sa=1.0, R=2.0), "CVM"),
    (lambda: k_cvm(Mode.PHSRE, K_sa=-1.0, R=2.0), "K_sa"),
    (lambda: p_cvm_inter(Mode.PLSRE, K_sa=0.0, K_at=0.0, p_chamber=1e6, p_s=2e7, p_r=0.0), "closed"),
    (lambda: cvm_velocity(Mode.PHSRE, K_sa=1e-7, K_at=1e-7, K_bt=1e-7, F=0.0, A_a=2e-3, A_b=1e-3,
                          p_s=1e7, p_r=0.0), "K_at"),
    (lambda: plsre_valve_control(0.1, -1.0, 1e-6, F=0.0, A_a=2e-3, A_b=1e-3, p_s=1e7, p_r=0.0), "gamma"),
    (lambda: plsre_valve_control(0.1, 1.0, 1e-6, F=0.0, A_a=2e-3, A_b=1e-3, p_s=1e5, p_r=1e6), "p_s"),
    (lambda: cvm_supply_setpoint(Mode.PLSRE, p_a=0.0, p_b=0.0, p_r=0.0, R=0.5, P_min=1e5), "R"),
])
def test_bad_input_raises(call, name):
    with pytest.raises(ParameterError, match=name):
        call()
