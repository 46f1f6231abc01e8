"""Buffered Gauss-Seidel (cosim.algorithms.GaussSeidel.want, the default): each stage's outputs read
once, right after its doStep, into buffers that the moves into later stages, the recorder and the
divergence guard share; one fmi2Set* per destination and type.  Against the earlier way (every route
reads its own source: ``GaussSeidel(buffered=False)``): the same trajectories bit for bit, fewer
FMI calls."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.algorithms import GaussSeidel
from cosim.errors import DivergenceError
from cosim.master import simulate
from cosim.system import Component, Connection, System
from mock_slaves import MockSlave, feedback_loop, mock_execution, mock_system


class CountingSlave(MockSlave):
    """A mock slave that counts its get and set calls."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.n_get = self.n_set = 0

    def get_real(self, vrs, n, buf, t=0.0):
        self.n_get += 1
        super().get_real(vrs, n, buf, t)

    def set_real(self, vrs, n, buf, t=0.0):
        self.n_set += 1
        super().set_real(vrs, n, buf, t)


def chain3():
    """src (a ramp) feeds mid and end; mid feeds end, end feeds mid back (a loop), with a unit
    conversion (factor, offset) on one connection; mid steps at 5 dt (multirate)."""
    def src_step(s, t, h):
        s["y"] = math.sin(3.0 * (t + h))
        s["z"] = 2.0 * (t + h)

    def mid_step(s, t, h):
        s["y"] = 0.5 * s["a"] - 0.2 * s["b"] + 0.1 * s["c"]

    def end_step(s, t, h):
        s["x"] = s["x"] + h * (s["u"] - s["x"]) + 1e-3 * s["w"]

    src = CountingSlave("src", {"y": ("output", 0.0), "z": ("output", 0.0)}, src_step)
    mid = CountingSlave("mid", {"a": ("input", 0.0), "b": ("input", 0.0), "c": ("input", 0.0),
                                "y": ("output", 0.0)}, mid_step)
    end = CountingSlave("end", {"u": ("input", 0.0), "w": ("input", 0.0), "x": ("output", 0.0)}, end_step)
    conns = (Connection("src.y", "mid.a"), Connection("end.x", "mid.b"), Connection("src.z", "mid.c"),
             Connection("mid.y", "end.u", factor=2.0, offset=0.5), Connection("src.y", "end.w"))
    return {"src": src, "mid": mid, "end": end}, conns


def _chain_run(buffered: bool, mid_step=None, record=("src.y", "mid.y", "end.x")):
    slaves, conns = chain3()
    comps = tuple(Component(n, f"/mock/{n}.fmu", step=mid_step if n == "mid" else None) for n in slaves)
    system = System("chain3", comps, conns, 1e-3, 0.3)
    res = simulate(system, list(record), progress=False, execution=mock_execution(slaves),
                   scheme=GaussSeidel(buffered=buffered))
    return res, slaves


@pytest.mark.parametrize("mid_step", [None, 5e-3])
def test_buffered_moves_give_the_same_values_with_fewer_calls(mid_step):
    old, s_old = _chain_run(False, mid_step)
    new, s_new = _chain_run(True, mid_step)
    np.testing.assert_array_equal(new.time, old.time)
    for k in old.data:
        np.testing.assert_array_equal(new[k], old[k], err_msg=k)
    assert np.ptp(new["end.x"]) > 0.1 and np.ptp(new["mid.y"]) > 0.1
    n = old.steps
    # src: read once per step (after its step; the rest are initialization's moves and the first
    # sample) instead of once per route into a stage that steps and once more for the recorder;
    # end: one set of its two inputs from two sources; mid: one set of three per step it takes
    init = 10
    assert s_new["src"].n_get <= n + init and s_old["src"].n_get >= (2 * n if mid_step is None else 1.2 * n)
    assert s_new["end"].n_set <= n + init and s_old["end"].n_set >= 2 * n
    assert s_new["mid"].n_set <= len(s_new["mid"].calls) + init


def test_the_recorder_takes_the_buffered_values_and_reads_what_no_route_reads():
    new, slaves = _chain_run(True, record=("src.y", "src.z", "mid.y", "end.x"))
    old, _ = _chain_run(False, record=("src.y", "src.z", "mid.y", "end.x"))
    for k in old.data:
        np.testing.assert_array_equal(new[k], old[k], err_msg=k)
    # every recorded value is read with the step's reads: no extra call for the recorder
    n = new.steps
    assert slaves["src"].n_get <= n + 10 and slaves["end"].n_get <= n + 10


def test_every_nth_row_and_the_schemes_that_read_per_route_agree():
    for scheme in ("jacobi", "gauss-seidel+x1", "adaptive"):
        assert not __import__("cosim.algorithms", fromlist=["make_algorithm"]).make_algorithm(scheme).buffered
    slaves, conns = feedback_loop(5.0)
    a = simulate(mock_system(list(slaves), conns, 0.01, 1.0), ["plant.x", "sensor.y"], record_every=7,
                 progress=False, execution=mock_execution(slaves))
    slaves, conns = feedback_loop(5.0)
    b = simulate(mock_system(list(slaves), conns, 0.01, 1.0), ["plant.x", "sensor.y"], record_every=7,
                 progress=False, execution=mock_execution(slaves), scheme=GaussSeidel(buffered=False))
    for k in b.data:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_the_guard_checks_a_connected_value_that_is_not_recorded():
    # sensor.y feeds the plant and is bounded; only plant.x is recorded: the guard reads it where the
    # buffered algorithm holds it (not in the routes' own buffers, which it no longer fills)
    def plant_step(s, t, h):
        s["x"] = s["x"] + h * (1.0 - 0.0 * s["u"])

    def sensor_step(s, t, h):
        s["y"] = 100.0 * s["u"]

    for buffered in (True, False):
        plant = MockSlave("plant", {"x": ("output", 0.0), "u": ("input", 0.0)}, plant_step)
        sensor = MockSlave("sensor", {"y": ("output", 0.0), "u": ("input", 0.0)}, sensor_step,
                           bounds={"y": (-10.0, 10.0)})
        system = mock_system(["plant", "sensor"], [("sensor.y", "plant.u"), ("plant.x", "sensor.u")], 0.01, 1.0)
        with pytest.raises(DivergenceError, match=r"sensor\.y = 11 is outside") as exc:
            simulate(system, ["plant.x"], progress=False, execution=mock_execution({"plant": plant, "sensor": sensor}),
                     scheme=GaussSeidel(buffered=buffered))
        # y = 100 x > 10 once x > 0.1: after the sensor's step to 0.11, which the buffered read sees
        # at once; the per-route way saw it when the plant's move read it, in the next step
        assert exc.value.time == pytest.approx(0.11 if buffered else 0.12)


# ----------------------------------------------------------------------------- the shipped systems
def _count_calls(monkeypatch):
    """Count every FMI call the compiled code makes (FmuSlave.plain / raw wrapped)."""
    from cosim.execution import FmuSlave

    from cosim.execution import wrapping

    counts: dict[str, int] = {}

    def count(fn, f):
        def counted(*args):
            counts[fn] = counts.get(fn, 0) + 1
            return f(*args)
        return counted

    monkeypatch.setattr(FmuSlave, "plain", wrapping(FmuSlave.plain, count))
    monkeypatch.setattr(FmuSlave, "raw", wrapping(FmuSlave.raw, count))
    return counts


@pytest.mark.parametrize("name", ["crowd_air", "boom_switch"])
def test_shipped_scenarios_are_bit_identical_to_the_per_route_master(fmu_dir, name, monkeypatch):
    """Every output of every FMU at every communication point, the whole scenario."""
    from cosim.scenarios import build_system, scenario

    system = build_system(scenario(name), fmu_dir=fmu_dir)
    old = simulate(system, None, progress=False, scheme=GaussSeidel(buffered=False))
    new = simulate(system, None, progress=False)
    assert len(new.data) > 30 and new.time[-1] == system.stop_time
    np.testing.assert_array_equal(new.time, old.time)
    diff = [k for k in old.data if not np.array_equal(new[k], old[k], equal_nan=True)]
    assert not diff, diff
    # and the calls per communication step (the controller steps every 10th)
    counts = _count_calls(monkeypatch)
    short = simulate(system, None, progress=False, stop_time=0.2)
    per = {k: v / short.steps for k, v in counts.items()}
    assert per["fmi2DoStep"] == pytest.approx(3.1, abs=0.02)
    assert per["fmi2GetReal"] <= 3.2 + 0.02 and per["fmi2SetReal"] <= 2.1 + 0.02, per
