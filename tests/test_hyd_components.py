"""Orifice, valve map, friction, end stops: property tests and bad input."""
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, strategies as st

from models.hydraulics import FourValveActuator, current_for_conductance, orifice_dflow, orifice_flow
from models.hydraulics.chamber import bulk_modulus, end_stop_force, friction_force, pressure_from_state
from models.hydraulics.orifice import orifice_flow_scalar, soft_clip01_exact
from models.hydraulics.valve import steady_conductance
from models.machines import Cylinder, Fluid, ParameterError, load_machine

M = load_machine("backhoe_crowd")
PL = 1e5
dps = st.floats(-3e7, 3e7, allow_nan=False)


@given(dps)
def test_orifice_odd_and_matches_eq_5_12_outside_band(dp):
    K = 2e-6
    q = float(orifice_flow(K, dp, PL))
    assert q == pytest.approx(-float(orifice_flow(K, -dp, PL)), abs=1e-18)
    assert q == pytest.approx(orifice_flow_scalar(K, dp, PL), rel=1e-12, abs=1e-18)
    if abs(dp) >= PL:
        assert q == pytest.approx(K * math.copysign(math.sqrt(abs(dp)), dp), rel=1e-12)


@given(dps, st.floats(1.0, 1e6))
def test_orifice_monotone_and_derivative(dp, d):
    K = 2e-6
    assert orifice_flow(K, dp + d, PL) > orifice_flow(K, dp, PL)
    h = 1e-3 * max(abs(dp), PL) * 1e-3
    fd = (orifice_flow(K, dp + h, PL) - orifice_flow(K, dp - h, PL)) / (2 * h)
    assert float(orifice_dflow(K, dp, PL)) == pytest.approx(float(fd), rel=1e-4)


def test_orifice_c1_at_blend_points_and_finite_slope_at_zero():
    K = 2e-6
    for s in (1.0, -1.0):
        a, b = s * PL * (1 - 1e-9), s * PL * (1 + 1e-9)
        assert float(orifice_flow(K, a, PL)) == pytest.approx(float(orifice_flow(K, b, PL)), rel=1e-8)
        assert float(orifice_dflow(K, a, PL)) == pytest.approx(float(orifice_dflow(K, b, PL)), rel=1e-6)
    assert float(orifice_dflow(K, 0.0, PL)) == pytest.approx(1.25 * K / math.sqrt(PL))


@given(st.floats(0.0, 1.2))
def test_valve_inverse_map_round_trip(frac):
    for vp in M.valves.as_tuple():
        for fwd in (True, False):
            top = (vp.map.forward if fwd else vp.map.reverse)[-1]
            i = current_for_conductance(vp, frac * vp.K_max, forward=fwd)
            assert 0.0 <= i <= vp.map.i_max
            if 0.0 < frac <= top:
                assert steady_conductance(vp, i, forward=fwd) == pytest.approx(frac * vp.K_max, rel=1e-9)
            elif frac == 0.0:
                assert i == pytest.approx(0.25)  # dead-band edge of the machine table
                assert steady_conductance(vp, i, forward=fwd) == 0.0
            else:
                assert i == vp.map.i_max


@given(st.floats(0.0, 2.0), st.floats(0.0, 2.0))
def test_valve_inverse_map_monotone(f1, f2):
    vp = M.valves.sa
    lo, hi = sorted((f1, f2))
    assert current_for_conductance(vp, lo * vp.K_max) <= current_for_conductance(vp, hi * vp.K_max)


@given(st.floats(-3e7, 3e7), st.floats(-3e7, 3e7), st.floats(-2.0, 2.0))
def test_friction_always_dissipates(pa, pb, v):
    assert friction_force(M.friction, pa, pb, v) * v >= 0.0


@given(st.floats(-0.01, 0.82), st.floats(-1.0, 1.0))
def test_end_stop_never_pulls(x, v):
    F = end_stop_force(M.end_stop, M.cylinder.stroke, x, v)
    if x < 0:
        assert F >= 0.0
    elif x > M.cylinder.stroke:
        assert F <= 0.0
    else:
        assert F == 0.0


@given(st.floats(-1e6, 3e7))
def test_pressure_never_below_vapour(w):
    p, g = pressure_from_state(M.fluid, w)
    assert p >= M.fluid.p_vapour and 0.0 <= g <= 1.0


def test_entrained_air_lowers_bulk_modulus_at_low_pressure():
    fl = replace(M.fluid, air_fraction=0.01)
    # independent: series compliance of oil and polytropic air, volumes at P
    P = 1e6 + fl.p_atm
    Va = 0.01 * (fl.p_atm / P) ** (1 / fl.polytropic_n)
    Vo = 0.99
    B_ref = (Va + Vo) / (Vo / fl.bulk_modulus + Va / (fl.polytropic_n * P))
    assert bulk_modulus(fl, 1e6) == pytest.approx(B_ref, rel=1e-12)
    assert bulk_modulus(fl, 0.0) < 0.1 * fl.bulk_modulus
    assert bulk_modulus(fl, 2e7) > 0.9 * fl.bulk_modulus


def test_soft_clip_exact_in_the_middle():
    assert soft_clip01_exact(0.5) == 0.5 and soft_clip01_exact(-0.1) == 0.0 and soft_clip01_exact(1.1) == 1.0
    z = np.linspace(-0.1, 1.1, 2001)
    y = np.array([soft_clip01_exact(t) for t in z])
    assert np.all(np.diff(y) >= 0)


@pytest.mark.parametrize("w, wl", [(0.01, 0.01), (0.01, 1e-4), (0.1, 0.02)])
def test_soft_clip_asymmetric_corners(w, wl):
    """Identity on [2 wl, 1 - 2w]; C1 at both joins (value and slope by hand: 2 wl and 1, 1 - 2w and 1)."""
    for z in np.linspace(2 * wl, 1 - 2 * w, 17):
        assert soft_clip01_exact(z, w, wl) == pytest.approx(z, rel=1e-14)
    h = 1e-9
    for z0 in (2 * wl, 1 - 2 * w):
        assert soft_clip01_exact(z0 - h, w, wl) == pytest.approx(z0 - h, abs=1e-12)
        d = (soft_clip01_exact(z0, w, wl) - soft_clip01_exact(z0 - h, w, wl)) / h
        assert d == pytest.approx(1.0, abs=1e-5)
    # slope 0 at the corners: y ~ z^2/wl near 0 and 1 - (1-z)^2/w near 1
    assert soft_clip01_exact(1e-3 * wl, w, wl) == pytest.approx(1e-6 * wl, rel=1e-3)
    assert 1 - soft_clip01_exact(1 - 1e-3 * w, w, wl) == pytest.approx(1e-6 * w, rel=1e-3)
    z = np.linspace(-0.1, 1.1, 4001)
    y = np.array([soft_clip01_exact(t, w, wl) for t in z])
    assert np.all(np.diff(y) >= 0) and y[0] == 0.0 and y[-1] == 1.0


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize("field", ["A_a", "A_b", "stroke", "V0_a", "V0_b"])
@pytest.mark.parametrize("bad", [0.0, -1e-3, float("nan")])
def test_bad_cylinder_parameters(field, bad):
    with pytest.raises(ParameterError, match=f"cylinder.{field}"):
        replace(M.cylinder, **{field: bad})


@pytest.mark.parametrize("bad", [0.0, -7e8, float("nan")])
def test_bad_bulk_modulus(bad):
    with pytest.raises(ParameterError, match="bulk_modulus"):
        replace(M.fluid, bulk_modulus=bad)


@pytest.mark.parametrize("name", ["i_sa", "i_sb", "i_at", "i_bt"])
@pytest.mark.parametrize("bad", [-0.1, 1.7, float("nan")])
def test_current_out_of_range_names_valve_and_value(name, bad):
    a = FourValveActuator(M, x0=0.1 * M.cylinder.stroke)
    with pytest.raises(ParameterError, match=name) as ei:
        a.step(1e-3, {name: bad})
    assert repr(bad) in str(ei.value) or "nan" in str(ei.value)


def test_current_clip_option():
    """Out-of-range currents are clipped to [0, i_max]: the valve targets are the map at i_max and at 0.

    Backhoe table (toml): i_max = 1.6 A with forward fraction 1.0, i.e. K_max =
    8000 (L/h)/sqrt(MPa); 0 A is in the dead band (fraction 0).  Checked three
    ways: the held inputs, a bit-identical run of an actuator driven at exactly
    (1.6 A, 0 A), and the K_sa trajectory of eq. 5.11 toward K_max from rest
    (K(t) = K_f (1 - (r2 e^{r1 t} - r1 e^{r2 t})/(r2 - r1)), dp = p_s - p_a ~ 3 MPa
    so the forward curve applies) while K_bt stays exactly closed.
    """
    K_max = 8000 * 1e-3 / 3600.0 / 1e3  # (L/h)/sqrt(MPa) -> m^3/(s sqrt(Pa))
    assert M.valves.sa.map.i_max == 1.6 and M.valves.sa.K_max == pytest.approx(K_max, rel=1e-12)
    a = FourValveActuator(M, x0=0.1 * M.cylinder.stroke, clip_currents=True)
    b = FourValveActuator(M, x0=0.1 * M.cylinder.stroke)
    w, z = 72.05, 1.25
    r1, r2 = -w * (z - math.sqrt(z * z - 1)), -w * (z + math.sqrt(z * z - 1))
    dt = 2e-3
    for k in range(1, 6):
        o = a.step(dt, {"i_sa": 5.0, "i_bt": -1.0})
        ob = b.step(dt, {"i_sa": 1.6, "i_bt": 0.0})
        assert a.u[0] == 1.6 and a.u[3] == 0.0
        np.testing.assert_array_equal(a.get_state(), b.get_state())
        t = k * dt
        K_ref = K_max * (1 - (r2 * math.exp(r1 * t) - r1 * math.exp(r2 * t)) / (r2 - r1))
        assert o["K_sa"] == pytest.approx(K_ref, rel=2e-3, abs=2e-4 * K_max)
        assert o["K_bt"] == 0.0 and ob["K_bt"] == 0.0
        assert o["p_s"] - o["p_a"] > 1e6
    with pytest.raises(ParameterError, match="i_sa"):
        b.step(dt, {"i_sa": 5.0})


@pytest.mark.parametrize("name", ["p_s_cmd", "F_ext"])
def test_nan_inputs(name):
    a = FourValveActuator(M, x0=0.1 * M.cylinder.stroke)
    with pytest.raises(ParameterError, match=name):
        a.step(1e-3, {name: float("nan")})


def test_bad_dt_and_unknown_input():
    a = FourValveActuator(M, x0=0.1 * M.cylinder.stroke)
    with pytest.raises(ParameterError, match="dt"):
        a.step(0.0)
    with pytest.raises(ParameterError, match="dt"):
        a.step(float("nan"))
    with pytest.raises(ParameterError, match="i_xx"):
        a.step(1e-3, {"i_xx": 1.0})


def test_bad_volume_fields_in_pump_and_return():
    with pytest.raises(ParameterError, match="V_supply"):
        replace(M.pump, V_supply=0.0)
    with pytest.raises(ParameterError, match="V_return"):
        replace(M.return_line, V_return=-1.0)
