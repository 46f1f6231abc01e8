"""The pump station's compiled kernels (models/hydraulics/multi.py) against the same functions run
as plain Python (``compiled=False``).

Issue 12 asks for results equal within 1e-12 relative; both paths execute the same source, so the
measured difference is 0 (bit-identical).  Also: the total flow is math.fsum's correctly rounded
sum in both paths, inputs reach the kernels as C-contiguous float arrays whatever the caller passes
(strided views, tuples, numpy scalars), and a saved state crosses paths.
"""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models import compiled
from models.hydraulics.multi import PumpStation, exact_sum
from models.machines import ParameterError, load_machine

M = load_machine("telehandler_extender")
QM = M.pump.q_max
needs_numba = pytest.mark.skipif(not compiled.COMPILED, reason="numba not in force")


def _schedule(n, seed):
    """Inputs per step: requests over the whole range (below standby, above p_max), flows from a
    reverse draw to saturation (a sum above q_max), changing every 40 steps; dt 1 ms and 2.5 ms."""
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(600):
        if k % 40 == 0:
            req = rng.uniform(0.0, 30e6, n)
            Q = rng.uniform(-0.2, 1.5, n) * QM / n
        rows.append((1e-3 if k % 7 else 2.5e-3, req.copy(), Q.copy()))
    return rows


def _run(n, compiled_, rows, **kw):
    s = PumpStation.from_machine(M, names=tuple(f"a{k}" for k in range(n)), compiled=compiled_, **kw)
    out = [s.output_array().copy()]
    for dt, req, Q in rows:
        s.advance(dt, req, Q)
        out.append(s.output_array().copy())
    return np.array(out), s


def _rel(a, b):
    scale = np.maximum(np.abs(b).max(axis=0), 1e-300)
    return float((np.abs(a - b) / scale).max())


@needs_numba
@pytest.mark.parametrize("n, kw", [(1, {}), (2, {}), (3, {"V_system": 2e-3}), (4, {})])
def test_compiled_equals_pure_python(n, kw):
    rows = _schedule(n, n)
    a, sa = _run(n, True, rows, **kw)
    b, sb = _run(n, False, rows, **kw)
    assert sa.compiled and not sb.compiled
    rel = _rel(a, b)
    print(f"n = {n}: max relative difference compiled vs pure {rel:.3g}")
    assert rel <= 1e-12
    np.testing.assert_array_equal(a, b)  # measured: bit-identical
    np.testing.assert_array_equal(sa.get_state(), sb.get_state())
    # the run exercised the physics: a request clipped to p_max, the pump saturated, a reducing
    # valve throttling (more than one actuator)
    col = {k: a[:, sa.output_names.index(k)] for k in ("p_set", "Q_pump", "P_prv_total")}
    assert (col["p_set"] == M.pump.p_max).any()
    assert (col["Q_pump"] == QM).any()
    assert (col["P_prv_total"] > 0.0).any() == (n > 1)


@needs_numba
def test_saved_state_crosses_paths():
    rows = _schedule(2, 7)
    _, s = _run(2, True, rows[:300])
    st0 = s.get_state()
    cont_c = PumpStation.from_machine(M, names=("a0", "a1"), compiled=True)
    cont_p = PumpStation.from_machine(M, names=("a0", "a1"), compiled=False)
    cont_c.set_state(st0)
    cont_p.set_state(st0)
    for dt, req, Q in rows[300:400]:
        oc, op = cont_c.step(dt, req, Q), cont_p.step(dt, req, Q)
        assert oc == op


def test_strided_and_odd_inputs_at_the_boundary():
    """Views, tuples, numpy scalars, Python ints: the same values give the same results."""
    rows = _schedule(3, 11)[:120]
    ref, _ = _run(3, None, rows)
    s = PumpStation.from_machine(M, names=("a0", "a1", "a2"))
    out = [s.output_array().copy()]
    for k, (dt, req, Q) in enumerate(rows):
        wide = np.zeros((3, 4))
        wide[:, 1] = req
        if k % 3 == 0:  # strided column views
            p, q = wide[:, 1], np.repeat(Q, 3)[::3]
            assert not p.flags.c_contiguous and not q.flags.c_contiguous
        elif k % 3 == 1:  # a tuple of numpy scalars and a list of Python floats
            p, q = tuple(np.float64(v) for v in req), [float(v) for v in Q]
        else:  # a negative-stride view, a tuple of Python floats
            p, q = req[::-1].copy()[::-1], tuple(Q.tolist())
        s.advance(np.float64(dt), p, q)
        out.append(s.output_array().copy())
    np.testing.assert_array_equal(np.array(out), ref)
    # the held inputs and the state are C-contiguous float snapshots, and an assignment of a
    # strided array is copied into a contiguous buffer
    assert s.u.flags.c_contiguous and not s.u.flags.writeable
    s.u = np.repeat(s.u, 2)[::2]
    s.y = np.repeat(s.y, 2)[::2]
    assert s._u.flags.c_contiguous and s._y.flags.c_contiguous
    # integers are accepted (as floats), a bad value names its actuator and changes nothing
    s2 = PumpStation.from_machine(M, names=("a", "b"))
    s2.step(1e-3, [12_000_000, 5_000_000], [0, 0])
    u0 = s2.u
    with pytest.raises(ParameterError, match="Q_s_b"):
        s2.step(1e-3, [8e6, 8e6], [1e-4, math.inf])
    with pytest.raises(ParameterError, match="p_s_cmd_a"):
        s2.step(1e-3, ["x", 8e6], [1e-4, 1e-4])
    with pytest.raises(ParameterError, match="2 values"):
        s2.step(1e-3, [8e6, 8e6, 8e6], [1e-4, 1e-4])
    np.testing.assert_array_equal(s2.u, u0)


def test_outputs_dict_matches_output_array():
    s = PumpStation.from_machine(M, names=("ext", "boom"))
    o = s.step(1e-3, [6e6, 15e6], [2e-4, 5e-4])
    arr = s.output_array()
    assert [o[k] for k in s.output_names] == arr.tolist()
    assert o["p_s"] == (o["p_s_ext"], o["p_s_boom"])
    assert o["E_prv_total"] == o["E_prv_ext"] + o["E_prv_boom"]


@settings(max_examples=200)
@given(st.lists(st.floats(-1e12, 1e12, allow_nan=False) | st.sampled_from([0.1, -0.1, 1e-16, 1.0, -1.0]),
                min_size=0, max_size=6))
def test_exact_sum_is_math_fsum(values):
    a = np.array(values, dtype=float)
    scratch = np.empty(max(1, a.size))
    got = exact_sum(a, 0, a.size, scratch)
    assert got == math.fsum(values) and math.copysign(1.0, got) == math.copysign(1.0, math.fsum(values))


def test_exact_sum_compiled_is_math_fsum():
    """The compiled total flow is fsum's: cancelling flows whose naive sum differs."""
    vals = [1e-3, 1e-19, -1e-3, 3e-20]
    assert math.fsum(vals) != sum(vals)
    s = PumpStation.from_machine(M, names=("a", "b", "c", "d"))
    s.set_inputs(Q_s=vals)
    assert s.outputs()["Q_total"] == math.fsum(vals)
