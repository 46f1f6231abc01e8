"""The controllers' compiled samples (issue 12: "a controller sample <= 10 us").

Every controller's sample after the measurement checks runs as one kernel (models.compiled):
the discrete modes' capability, section 2.4 openings (drive limit, pressure lag, follow-up),
set points and the base's end of sample (start-up search, clipping, currents); the CVMs' load
estimate, searches and valve control.  The same source runs as plain Python with
``compiled=False``.  Checked here, in one process:

* compiled and plain path give the same outputs and states over trajectories that pass through
  overrunning loads, stops, faults, skipped samples, both directions and a state round trip
  (bit for bit for the discrete controllers and PCLS; the CVMs within the 1e-12 of issue 12:
  libm's hypot against CPython's own, as before, tests/test_kernels.py);
* the PHSRE/PLSRR searches' certified decisions (bounds on the steady solve instead of the
  solve) give, bit for bit, what the search as written gives with a solve at every step;
* the helpers the kernels use agree with the public functions they stand for.
"""
import math

import numpy as np
import pytest

from models import compiled, modes
from models.compiled import pure
from models.control import cvm, make_controller
from models.control.base import (FLOW_FORWARD, MEAS_NAMES, MODE_NAMES, BaseConstants, Measurement, finish_sample,
                                 flow_forward, inverse_tables)
from models.control.discrete import EXTEND_MODES, RETRACT_MODES, open_valve_indices
from models.hydraulics.valve import current_for_conductance
from models.machines import ParameterError, load_machine
from models.modes.core import LIMIT_BIT, LIMIT_ORDER, limit_names, pow2
from models.modes.steady import ROOT_TOL, root_bounds, steady_bracket, steady_flows, steady_guard, steady_root

MACHINES = ("backhoe_crowd", "telehandler_boom")
DISCRETE_KINDS = ("pe", "ch9_1", "ch9_2", "ch9_3", "load_switch", "position_switch", "discrete_rt", "pcls",
                  "pcls_im")
CVM_KINDS = ("ch9_4", "phsre", "plsrr", "plsre")


def measurements(m, seed: int, n: int = 260):
    """(t, meas) of an open-loop sequence: commands both ways with stops, resisting and
    overrunning loads, a lagging pump, standing still, the piston faster than the command, end
    positions, non-finite / negative / out-of-stroke values, held and skipped samples."""
    rng = np.random.default_rng(seed)
    cyl = m.cylinder
    A_a, A_b, L = cyl.A_a, cyl.A_b, cyl.stroke
    k_t, out = 0, []
    for k in range(n):
        ph, seg = k / n, (k // 20) % 12
        v_cmd = 0.25 * math.sin(2 * math.pi * 2.5 * ph) + 0.03 * rng.standard_normal()
        if seg == 3:
            v_cmd = 0.0 if rng.random() < 0.5 else 5e-4 * rng.standard_normal()
        if seg == 7:
            v_cmd = 0.4 * (1 if rng.random() < 0.7 else -1)
        F = 3e4 * math.sin(2 * math.pi * 1.7 * ph) + 5e3 * rng.standard_normal()
        if seg in (5, 9):
            F = -abs(F) - 5e3 if v_cmd > 0 else abs(F) + 5e3  # overrunning the motion
        if seg == 10:
            F = 1.2e5 * rng.random()
        p_b = 0.5e6 + 6e6 * rng.random()
        p_a = (F + p_b * A_b) / A_a
        if p_a < 0:
            p_a = 0.02e6 * rng.random() - 0.05e6
            p_b = (p_a * A_a - F) / A_b
        p_r = 0.6e6 + 1.5e6 * rng.random()
        p_s = max(p_a, p_b) + 3e6 * rng.standard_normal()
        if seg == 2:
            p_s = max(0.0, p_r - 0.3e6 * rng.random())
        if seg == 6:
            p_s = 1.5e6 + 1e6 * rng.random()
        x = L * (0.5 + 0.52 * math.sin(2 * math.pi * 1.1 * ph))
        v = v_cmd * (0.9 + 0.4 * rng.standard_normal())
        r = rng.random()
        if r < 0.12:
            v = 0.0
        elif r < 0.2:
            v = 2.5 * v_cmd
        if seg == 8 and r < 0.5:
            x = L * (0.005 if v_cmd < 0 else 0.995)
        meas = [v_cmd, p_a, p_b, p_s, p_r, x, v]
        r2 = rng.random()
        if r2 < 0.02:
            meas[int(rng.integers(0, 7))] = math.nan
        elif r2 < 0.035:
            meas[int(rng.integers(1, 5))] = -m.fluid.p_atm - 1e3
        elif r2 < 0.045:
            meas[5] = L + 0.03
        r3 = rng.random()
        k_t += 0 if r3 < 0.05 else (int(rng.integers(2, 4)) if r3 < 0.1 else 1)
        out.append((k_t * 0.01, tuple(meas)))
    return out


def trajectory(kind: str, machine: str, compiled_: bool, seed: int = 3):
    m = load_machine(machine)
    c = make_controller(kind, m, compiled=compiled_)
    rows = []
    for j, (t, meas) in enumerate(measurements(m, seed)):
        if j == 130:  # a restored controller continues
            s = c.get_state()
            c = make_controller(kind, m, compiled=compiled_)
            c.set_state(s)
        o = c.step(t, meas)
        rows.append((tuple(o), c.get_state(), c.fault_reason))
    return rows


@pytest.mark.skipif(not compiled.COMPILED, reason="numba not in force")
@pytest.mark.parametrize("machine", MACHINES)
@pytest.mark.parametrize("kind", DISCRETE_KINDS + CVM_KINDS)
def test_compiled_sample_equals_plain_python(kind, machine):
    """Outputs, states and fault reasons of the compiled and the plain path in one process: equal
    bit for bit (discrete, PCLS), within 1e-12 relative (CVMs: hypot)."""
    fast, slow = trajectory(kind, machine, True), trajectory(kind, machine, False)
    exact = kind not in CVM_KINDS
    moving = 0
    for i, ((o1, s1, r1), (o2, s2, r2)) in enumerate(zip(fast, slow)):
        assert r1 == r2, (i, r1, r2)
        assert (o1[6], o1[7]) == (o2[6], o2[7]), i  # mode, fault
        if exact:
            assert o1 == o2, i
            assert s1.tobytes() == s2.tobytes(), i
        else:
            np.testing.assert_allclose(np.array(o1, float), np.array(o2, float), rtol=1e-12, atol=0.0, err_msg=str(i))
            np.testing.assert_allclose(s1, s2, rtol=1e-12, atol=0.0, err_msg=str(i))
        moving += o1[6] != 0
    assert moving > 50  # the sequence mostly moves


def test_plain_path_switch():
    c = make_controller("pe", "backhoe_crowd", compiled=False)
    assert c.compiled is False
    c.compiled = True
    assert c.compiled is compiled.COMPILED
    with pytest.raises(ParameterError, match="compiled must be a bool, got 1"):
        make_controller("pe", "backhoe_crowd", compiled=1)
    with pytest.raises(ParameterError, match="compiled must be a bool"):
        c.compiled = "yes"


@pytest.mark.parametrize("kind", ("pe", "discrete_rt", "phsre", "plsre"))
def test_state_crosses_paths(kind):
    """A state saved on one path continues on the other bit for bit where the paths agree."""
    m = load_machine("backhoe_crowd")
    seq = measurements(m, 5, 120)
    a = make_controller(kind, m)
    for t, meas in seq[:60]:
        a.step(t, meas)
    b = make_controller(kind, m, compiled=False)
    b.set_state(a.get_state())
    for t, meas in seq[60:]:
        oa, ob = a.step(t, meas), b.step(t, meas)
        np.testing.assert_allclose(np.array(oa, float), np.array(ob, float), rtol=1e-12, atol=0.0)


# ------------------------------------------------------------------ the certified searches
def _constants(kind: str, machine: str):
    return make_controller(kind, machine)._c


def _reference_setpoint(c, K4u, v, F, p_r):
    """scaled_setpoint as written before the certified decisions: a steady solve per step."""
    lo, hi = max(c.p_standby, p_r), c.p_max
    ok = pure(cvm._setpoint_ok)
    if not ok(c, K4u, v, F, hi, p_r):
        ps = hi
    elif ok(c, K4u, v, F, lo, p_r):
        ps = lo
    else:
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            if ok(c, K4u, v, F, mid, p_r):
                hi = mid
            else:
                lo = mid
        ps = hi
    found, _, p_a, p_b, _, _ = cvm._steady_scaled(c, K4u, cvm._scale_max(c, K4u), F, ps, p_r)
    if found:
        peq2 = (c.R + 1.0) * c.P_min
        if c.phsre:
            w, floor3 = K4u[3], cvm.phsre_supply_setpoint(p_a, p_b, p_r, c.R, c.P_min)
            floor2 = (peq2 + p_r + F / c.A_b) / c.R
        else:
            w, floor3 = K4u[1], cvm.plsrr_supply_setpoint(p_a, p_b, p_r, c.R, c.P_min)
            floor2 = peq2 + c.R * p_r - F / c.A_b
        ps = min(max(ps, (1.0 - w) * floor3 + w * floor2), c.p_max)
    return ps


def _reference_capability(c, F, p_s, p_r, v_target):
    """_scaled_capability as written before the certified decisions."""
    if c.phsre:
        w = min(max((F - c.F_lo) / (c.F_hi - c.F_lo), 0.0), 1.0)
        if w < 1.0:
            K4u = cvm.scaled_unit_openings(c, w)
            ps = max(c.p_max, p_r)
            found, _, _, p_b, _, _ = cvm._steady_scaled(c, K4u, cvm._scale_max(c, K4u), F, ps, p_r)
            if not found or not cvm._regen_ok(c, K4u, p_b, ps):
                w = 1.0
    else:
        w = min(max((c.F_hi - F) / (c.F_hi - c.F_lo), 0.0), 1.0)
        if w < 1.0:
            found, _, _, p_b, _, _ = cvm._steady_scaled(c, cvm.scaled_unit_openings(c, w), 1.0, F, max(p_s, p_r),
                                                        p_r)
            if not found or p_b > p_r - c.P_min:
                w = 1.0
    bad = c.a_opt
    if cvm._inlet_ok(c, w, bad, F, p_s, p_r):
        a = bad
    else:
        safe = 100.0 * bad if c.phsre else 0.01 * bad
        if cvm._inlet_ok(c, w, safe, F, p_s, p_r):
            for _ in range(30):
                mid = math.sqrt(bad * safe)
                if cvm._inlet_ok(c, w, mid, F, p_s, p_r):
                    safe = mid
                else:
                    bad = mid
        a = safe
    K4u = cvm.scaled_unit_openings_a(c, w, a)
    v = cvm._v_at(c, K4u, F, max(c.p_max, p_r), p_r)[0]
    v_sp = min(v, abs(v_target))
    ps_sp = _reference_setpoint(c, K4u, v_sp, F, p_r)
    qs_per_v = cvm._v_at(c, K4u, F, ps_sp, p_r)[1]
    if qs_per_v > 0.0 and math.isfinite(qs_per_v):
        v = min(v, c.q_max / qs_per_v)
    return v, w, a, v_sp, ps_sp


@pytest.mark.parametrize("machine", MACHINES)
@pytest.mark.parametrize("kind", ("phsre", "plsrr"))
def test_certified_search_equals_the_search_as_written(kind, machine):
    """scaled_capability (compiled and plain) against the search with a steady solve at every
    step, bit for bit, over loads through the whole split range, overrunning loads (the
    cavitation-safe factor's bisection), supplies and return pressures, speeds below and above
    the capability."""
    c = _constants(kind, machine)
    rng = np.random.default_rng(11)
    fast = compiled.specialize(cvm.scaled_capability, c, 0.0, 0.0, 0.0, 0.0)
    clipped = compiled.specialize(compiled.entry(cvm._capability_search), c, 0.0, 0.0, 0.0, 0.0, True)
    for _ in range(120):
        F = float(rng.uniform(-4.0, 1.5) * c.F_hi) * (1.0 if c.phsre else -1.0)
        p_r = float(rng.uniform(0.5e6, 3e6))
        p_s = float(p_r + rng.uniform(-0.5e6, 15e6))
        v_t = float(rng.choice([0.0, 0.02, 0.1, 0.3, 1.0]) * c.direction)
        ref = _reference_capability(c, F, p_s, p_r, v_t)
        assert pure(cvm.scaled_capability)(c, F, p_s, p_r, v_t) == ref, (F, p_s, p_r, v_t)
        assert fast(c, F, p_s, p_r, v_t) == ref, (F, p_s, p_r, v_t)
        # the sample's variant: the speed clipped at |v_target|, the rest the same
        clip = (min(ref[0], abs(v_t)),) + ref[1:]
        assert pure(cvm._capability_search)(c, F, p_s, p_r, v_t, True) == clip, (F, p_s, p_r, v_t)
        assert clipped(c, F, p_s, p_r, v_t, True) == clip, (F, p_s, p_r, v_t)


@pytest.mark.parametrize("kind", ("phsre", "plsrr"))
def test_certified_decisions_equal_the_solve(kind):
    """_setpoint_decision and _inlet_decision against the solve they replace, with speeds and
    pressures placed at and around each decision's threshold (down to the solver's tolerance)."""
    c = _constants(kind, "backhoe_crowd")
    rng = np.random.default_rng(5)
    R, at_threshold = c.A_a / c.A_b, 0
    for _ in range(150):
        w = float(rng.choice([0.0, 1.0, rng.random()]))
        F = float(rng.uniform(-3.0, 1.2) * c.F_hi) * (1.0 if c.phsre else -1.0)
        p_r = float(rng.uniform(0.5e6, 3e6))
        p_s = float(max(c.p_standby, p_r) + rng.uniform(0.0, c.p_max - max(c.p_standby, p_r)))
        K4u = cvm.scaled_unit_openings(c, w)
        s = cvm._scale_max(c, K4u)
        K = tuple(s * k for k in K4u)
        found, v_f, *_ = steady_root(*K, F, c.A_a, c.A_b, p_s, p_r)
        v0 = abs(v_f) if found else 0.1
        L, U, _ = steady_bracket(R, F / c.A_b, p_s, p_r)
        for rel in (0.0, 1e-15, -1e-15, 1e-12, -1e-12, 1e-6, -1e-3, 0.5):
            v = v0 * (1.0 + rel)
            for pred, delta in ((0.5 * (L + U), 0.25 * (U - L)), (p_s, 1.0), (L, 1e-9)):
                ok, L2, U2, _ = cvm._setpoint_decision(c, K4u, *K, v, F, p_s, p_r, L, U, pred, delta)
                assert ok == cvm._setpoint_ok(c, K4u, v, F, p_s, p_r), (w, F, p_s, p_r, v, pred)
                if steady_guard(*K, F, p_s, p_r):  # the certificates found are certificates
                    a, b = steady_flows(*K, R, F / c.A_b, c.A_a, c.A_b, p_s, p_r, L2)
                    assert a - b > 0.0
                    a, b = steady_flows(*K, R, F / c.A_b, c.A_a, c.A_b, p_s, p_r, U2)
                    assert a - b < 0.0
        for a_f in (c.a_opt, 0.01 * c.a_opt, 100.0 * c.a_opt, float(c.a_opt * np.exp(rng.uniform(-4.6, 4.6)))):
            assert cvm._inlet_decision(c, w, a_f, F, p_s, p_r) == cvm._inlet_ok(c, w, a_f, F, p_s, p_r)
        # a cavitation threshold exactly at the solve's inlet pressure: the decision must solve
        found, _, p_a, p_b, _, _ = cvm._steady_scaled(c, cvm.scaled_unit_openings_a(c, w, c.a_opt), 1.0, F,
                                                      max(p_s, p_r), p_r)
        if found:
            at = c._replace(p_cav=p_a if c.phsre else p_b)
            for cc in (at, c._replace(p_cav=math.nextafter(at.p_cav, math.inf))):
                assert cvm._inlet_decision(cc, w, c.a_opt, F, p_s, p_r) == cvm._inlet_ok(cc, w, c.a_opt, F, p_s, p_r)
                at_threshold += 1
    assert at_threshold > 50


def test_root_bounds_contain_the_solve():
    """steady_root's head pressure lies within root_bounds of any two certificates, also of
    certificates a hair from the root."""
    c = _constants("phsre", "backhoe_crowd")
    rng = np.random.default_rng(2)
    R = c.A_a / c.A_b
    for _ in range(300):
        K = tuple(float(k) for k in rng.uniform(0.0, 1.0, 4) * np.array(c.Kmax) * (rng.random(4) < 0.8))
        F = float(rng.uniform(-8e4, 8e4))
        p_s, p_r = float(rng.uniform(0.0, 25e6)), float(rng.uniform(0.0, 3e6))
        if not steady_guard(*K, F, p_s, p_r):
            continue
        found, _, pa, *_ = steady_root(*K, F, c.A_a, c.A_b, p_s, p_r)
        assert found
        f = F / c.A_b
        for eps in (1e-6, 1e-10, 2e-13, 0.0):
            L, U = pa - eps * max(1.0, abs(pa)), pa + eps * max(1.0, abs(pa))
            if not L < U:
                continue
            hL = np.subtract(*steady_flows(*K, R, f, c.A_a, c.A_b, p_s, p_r, L))
            hU = np.subtract(*steady_flows(*K, R, f, c.A_a, c.A_b, p_s, p_r, U))
            if hL > 0.0 and hU < 0.0:
                P1, P2 = root_bounds(L, U)
                assert P1 < pa < P2
                assert P2 - P1 <= 3.0 * ROOT_TOL * max(1.0, abs(pa)) + (U - L) * (1 + 1e-9)


# ------------------------------------------------------------------ helpers of the kernels
def test_helpers_agree_with_the_public_functions():
    assert limit_names(0) == ()
    for i, name in enumerate(LIMIT_ORDER):
        assert LIMIT_BIT[name] == 1 << i and limit_names(1 << i) == (name,)
    assert limit_names(LIMIT_BIT["sensitivity"] | LIMIT_BIT["no_drive"]) == ("no_drive", "sensitivity")
    names = ("sa", "sb", "at", "bt")
    for mode in EXTEND_MODES + RETRACT_MODES:
        assert tuple(names[i] for i in open_valve_indices(mode)) == modes.open_valves(mode)
    assert FLOW_FORWARD == {m: flow_forward(m) for m in MODE_NAMES}
    assert FLOW_FORWARD[3] == (True, False, True, True) and FLOW_FORWARD[5] == (True, True, True, False)
    assert len(MEAS_NAMES) == len(Measurement._fields)


def test_pow2_is_cpythons_square():
    """pow2 gives the bits of CPython's x ** 2 (libm pow) in the compiled code too, where numba
    would otherwise turn the constant exponent into x * x (a different last bit for ~0.1 %)."""
    rng = np.random.default_rng(0)
    xs = rng.random(4000) * 10.0 ** rng.uniform(-12, 8, 4000)
    sq = compiled.entry(pow2)
    for x in map(float, xs):
        assert pow2(x) == x ** 2 and sq(x) == x ** 2


def test_inverse_tables_pad_shorter_maps():
    """Maps whose forward and reverse dead bands differ give inverse tables of different lengths;
    the padded rows give the currents of current_for_conductance."""
    import dataclasses

    m = load_machine("backhoe_crowd")
    v = m.valves.sb
    vmap = dataclasses.replace(v.map, reverse=(0.0, 0.0, 0.0, 0.0, 0.1, 0.3, 0.6, 0.85, 0.97))
    sb = dataclasses.replace(v, map=vmap)
    m2 = dataclasses.replace(m, valves=dataclasses.replace(m.valves, sb=sb))
    inv = inverse_tables(m2)
    assert inv.shape[0] == 8 and inv.flags.c_contiguous
    b = make_controller("phsre", m2)._bc
    assert isinstance(b, BaseConstants)
    rng = np.random.default_rng(1)
    for K in rng.uniform(1e-12, 1.2 * sb.K_max, 200):
        for mode in (3, 6):  # HSRE, PHSRE: K_sb reverse
            for tab in (inv, inverse_tables(m2, compiled=False)):
                r = pure(finish_sample)(b, tab, 0.0, float(K), 0.0, 0.0, 5e6, 0.7e6, mode, 0.1, 0.1, 0.3, 5e6, 0.7e6,
                                        mode, 0.01)
                assert r[2] == current_for_conductance(sb, min(float(K), sb.K_max), forward=False)
