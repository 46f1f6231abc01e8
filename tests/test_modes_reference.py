"""Independent numerical reference for the quasi-static mode algebra, and tests of the
general steady solver against it.

``raw_solve`` solves the raw steady equations of the four-valve actuator with scipy:
signed turbulent orifice flow through every open valve, continuity q_A = A_a v (into the
head) and q_B = A_b v (out of the rod side), and the force balance
p_a A_a - p_b A_b = F.  It eliminates v and p_b and finds p_a with scipy.optimize.brentq;
nothing in it uses the closed forms of models.modes.
"""
import math

import pytest
from hypothesis import given, strategies as st
from scipy.optimize import brentq

from models import units
from models.machines import ParameterError
from models.modes import steady_state

MPA = 1e6
K_UNIT = units.LPH_PER_SQRT_MPA


def _sq(x):
    return math.copysign(math.sqrt(abs(x)), x)


def valves_of(mode, K_a, K_b):
    """Map (K_a, K_b) of a discrete mode onto the four valves (eq. 5.3-5.4)."""
    from models.modes import open_valves

    names = open_valves(mode)
    ks = {"K_sa": 0.0, "K_sb": 0.0, "K_at": 0.0, "K_bt": 0.0}
    ks["K_" + names[0]] = K_a
    ks["K_" + names[1]] = K_b
    return ks


def raw_solve(K_sa=0.0, K_sb=0.0, K_at=0.0, K_bt=0.0, *, F, A_a, A_b, p_s, p_r):
    """(v, p_a, p_b, Q_s) from the raw steady equations (scipy brentq)."""
    def q_head(pa):  # flow into A through K_sa (from p_s) and K_at (from p_r)
        return K_sa * _sq(p_s - pa) + K_at * _sq(p_r - pa)

    def q_rod(pb):  # flow out of B through K_sb (to p_s) and K_bt (to p_r)
        return K_sb * _sq(pb - p_s) + K_bt * _sq(pb - p_r)

    def resid(pa):
        pb = (pa * A_a - F) / A_b
        return q_head(pa) / A_a - q_rod(pb) / A_b

    lo, hi = -1e9, 1e9
    while resid(lo) < 0.0 or resid(hi) > 0.0:
        lo, hi = 10.0 * lo, 10.0 * hi
    pa = brentq(resid, lo, hi, xtol=1e-10, rtol=1e-15, maxiter=500)
    pb = (pa * A_a - F) / A_b
    v = q_head(pa) / A_a
    Q_s = K_sa * _sq(p_s - pa) + K_sb * _sq(p_s - pb)
    return v, pa, pb, Q_s


def raw_residuals(K_sa, K_sb, K_at, K_bt, v, pa, pb, *, F, A_a, A_b, p_s, p_r):
    """Residuals of the three raw equations, made dimensionless."""
    qa = K_sa * _sq(p_s - pa) + K_at * _sq(p_r - pa)
    qb = K_sb * _sq(pb - p_s) + K_bt * _sq(pb - p_r)
    fs = max(abs(F), abs(pa * A_a), 1.0)
    return (qa - A_a * v) / max(abs(qa), 1e-12), (qb - A_b * v) / max(abs(qb), 1e-12), \
        (pa * A_a - pb * A_b - F) / fs


# ------------------------------------------------------------------ strategies
R_ = st.floats(1.2, 2.5)
A_b_ = st.floats(2e-4, 8e-3)  # 200 .. 8000 mm^2
K_ = st.floats(200.0, 10000.0).map(lambda k: k * K_UNIT)
P_ = st.floats(0.5, 30.0).map(lambda p: p * MPA)
PR_ = st.floats(0.0, 2.0).map(lambda p: p * MPA)


@given(R=R_, A_b=A_b_, K1=K_, K2=K_, K3=K_, K4=K_, p_s=P_, p_r=PR_,
       Fx=st.floats(-1.0, 1.0))
def test_steady_state_matches_raw_reference(R, A_b, K1, K2, K3, K4, p_s, p_r, Fx):
    A_a = R * A_b
    F = Fx * p_s * A_a
    ss = steady_state(K1, K2, K3, K4, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
    v, pa, pb, Q_s = raw_solve(K1, K2, K3, K4, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
    assert ss.v == pytest.approx(v, rel=1e-6, abs=1e-9)
    assert ss.p_a == pytest.approx(pa, rel=1e-6, abs=1.0)
    assert ss.Q_s == pytest.approx(Q_s, rel=1e-6, abs=1e-10)
    for r in raw_residuals(K1, K2, K3, K4, ss.v, ss.p_a, ss.p_b, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r):
        assert abs(r) < 1e-6


def test_steady_state_friction_dead_band_and_direction():
    A_a, A_b, K = 3848e-6, 1924.4e-6, 8000 * K_UNIT
    # PE at F just below the stall force: tiny forward motion without friction, none with
    F_stall = 20e6 * A_a - 0.7e6 * A_b
    ss0 = steady_state(K, 0, 0, K, F=F_stall - 100.0, A_a=A_a, A_b=A_b, p_s=20e6, p_r=0.7e6)
    ss1 = steady_state(K, 0, 0, K, F=F_stall - 100.0, A_a=A_a, A_b=A_b, p_s=20e6, p_r=0.7e6, friction=500.0)
    assert ss0.v > 0.0 and ss1.v == 0.0
    # friction lowers the speed by the same amount as a larger load
    ss2 = steady_state(K, 0, 0, K, F=10e3, A_a=A_a, A_b=A_b, p_s=20e6, p_r=0.7e6, friction=2e3)
    ss3 = steady_state(K, 0, 0, K, F=12e3, A_a=A_a, A_b=A_b, p_s=20e6, p_r=0.7e6)
    assert ss2.v == pytest.approx(ss3.v, rel=1e-9)


@pytest.mark.parametrize("kw", [dict(K_sa=-1.0), dict(friction=-1.0), dict(A_a=-1.0), dict(F=math.nan)])
def test_steady_state_rejects_bad_input(kw):
    args = dict(K_sa=1e-7, K_sb=0.0, K_at=0.0, K_bt=1e-7, F=0.0, A_a=3e-3, A_b=1.5e-3, p_s=1e7, p_r=0.0)
    args.update(kw)
    name = next(iter(kw))
    with pytest.raises(ParameterError, match=name):
        steady_state(args.pop("K_sa"), args.pop("K_sb"), args.pop("K_at"), args.pop("K_bt"), **args)


def test_steady_state_needs_a_valve_on_each_side():
    with pytest.raises(ParameterError, match="open valve"):
        steady_state(1e-7, 0.0, 0.0, 0.0, F=0.0, A_a=3e-3, A_b=1.5e-3, p_s=1e7, p_r=0.0)
