"""The engine's parts on mock slaves (tests/mock_slaves.py): algorithms, recorder, divergence,
stop requests, interruption.  Fast and exact: the reference is the closed-form discrete map."""
from __future__ import annotations

import math
import os
import signal

import numpy as np
import pytest

from cosim.algorithms import GaussSeidel, Jacobi, make_algorithm
from cosim.errors import DivergenceError, FMIError, InputError, Interrupted
from cosim.master import simulate
from cosim.observers import read_stream
from mock_slaves import MockSlave, failing, feedback_loop, mock_execution, mock_system


def _run(slaves, conns, *, dt=0.01, t_end=1.0, **kw):
    system = mock_system(list(slaves), conns, dt, t_end)
    return simulate(system, kw.pop("record", ["plant.x", "sensor.y"]), progress=False,
                    execution=mock_execution(slaves), **kw)


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
def test_feedback_loop_follows_the_discrete_map(scheme):
    lam, dt = 5.0, 0.01
    slaves, conns = feedback_loop(lam)
    res = _run(slaves, conns, dt=dt, scheme=scheme)
    k = np.arange(len(res.time))
    assert res.time == pytest.approx(k * dt)
    if scheme == "gauss-seidel":  # plant reads the sensor's y of the previous step: x_k = (1 - lam h)^k
        expect = (1 - lam * dt) ** k
    else:  # Jacobi: the sensor lags one step more: x_{k+1} = x_k - lam h x_{k-1}
        expect = [1.0, 1.0 - lam * dt]
        for _ in range(len(k) - 2):
            expect.append(expect[-1] - lam * dt * expect[-2])
        expect = np.array(expect)
    assert np.max(np.abs(res["plant.x"] - expect)) < 1e-12
    # and both converge to the continuous solution as the step shrinks (first order)
    err = np.max(np.abs(res["plant.x"] - np.exp(-lam * res.time)))
    res2 = _run(*feedback_loop(lam), dt=dt / 2, scheme=scheme)
    err2 = np.max(np.abs(res2["plant.x"] - np.exp(-lam * res2.time)))
    assert 1.6 < err / err2 < 2.4
    assert res.steps == 100 and res.scheme == scheme


def test_algorithms_step_every_stage_once_per_step_in_order():
    slaves, conns = feedback_loop(1.0)
    _run(slaves, conns, dt=0.1, t_end=0.3)
    for s in slaves.values():
        assert [c[1] for c in s.calls] == pytest.approx([0.0, 0.1, 0.2])
        assert all(c[2] == pytest.approx(0.1) for c in s.calls)
    assert isinstance(make_algorithm("jacobi"), Jacobi) and isinstance(make_algorithm("gauss-seidel"), GaussSeidel)
    with pytest.raises(InputError, match="scheme"):
        make_algorithm("runge-kutta")


def test_last_step_ends_exactly_at_the_stop_time():
    slaves, conns = feedback_loop(1.0)
    res = _run(slaves, conns, dt=0.3, t_end=1.0)
    assert res.time[-1] == 1.0 and res.time[-2] == pytest.approx(0.9)
    assert slaves["plant"].calls[-1][2] == pytest.approx(0.1)


def test_coupling_that_diverges_at_a_large_step_is_a_divergence_error():
    # lam h = 4: |1 - lam h| = 3, the coupled loop grows 3x per step; the continuous system decays
    slaves, conns = feedback_loop(100.0)
    with pytest.raises(DivergenceError) as exc:
        _run(slaves, conns, dt=0.04, t_end=1000.0)
    e = exc.value
    assert e.variable in ("plant.x", "sensor.y") and not math.isfinite(e.value)
    assert "diverged at t = " in str(e) and e.variable in str(e)
    assert e.partial is not None and len(e.partial.time) > 10
    assert np.all(np.isfinite(e.partial["plant.x"][:-1]))  # the data up to the failure are kept
    # at a small step the same system is fine
    res = _run(*feedback_loop(100.0), dt=0.001, t_end=0.1)
    assert abs(res["plant.x"][-1]) < 1e-3


def test_declared_bounds_are_divergence():
    slaves, conns = feedback_loop(100.0, bound=10.0)
    with pytest.raises(DivergenceError, match=r"plant\.x = .* outside its physical or declared range \[-10, 10\]") as exc:
        _run(slaves, conns, dt=0.04, t_end=10.0)
    assert abs(exc.value.value) > 10 and exc.value.time < 0.2  # 3^3 > 10: found within a few steps
    # without the guard the run "succeeds" with nonsense, as before this check existed
    res = _run(*feedback_loop(100.0, bound=10.0), dt=0.04, t_end=0.4, divergence=False)
    assert abs(res["plant.x"][-1]) > 1e3


def test_fmi_error_keeps_the_partial_result():
    box = failing("fmi", at=0.5)
    with pytest.raises(FMIError) as exc:
        _run({"box": box}, [], dt=0.1, t_end=1.0, record=["box.z"])
    p = exc.value.partial
    assert p.time[-1] == pytest.approx(0.5) and p["box.z"][-1] == pytest.approx(0.5)
    assert box.freed


def test_an_fmu_asking_to_stop_ends_the_run_cleanly():
    box = failing("stop", at=0.5)
    res = _run({"box": box}, [], dt=0.1, t_end=1.0, record=["box.z"])
    assert res.time[-1] == pytest.approx(0.5) and "asked to end the simulation" in res.note


def test_sigint_during_a_step_interrupts_after_it_and_keeps_the_data():
    def step(s, t, h):
        s["z"] = s["z"] + h
        if abs(t - 0.3) < 1e-9:
            os.kill(os.getpid(), signal.SIGINT)  # arrives inside the step, as Ctrl-C would

    box = MockSlave("box", {"z": ("output", 0.0)}, step)
    with pytest.raises(Interrupted, match="SIGINT") as exc:
        _run({"box": box}, [], dt=0.1, t_end=1.0, record=["box.z"])
    assert exc.value.partial.time[-1] == pytest.approx(0.4) and box.freed
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored


def test_recorder_streams_to_a_file_and_records_every_nth_step(tmp_path):
    slaves, conns = feedback_loop(5.0)
    path = tmp_path / "stream.bin"
    res = _run(slaves, conns, dt=0.01, t_end=1.0, stream=path, record_every=30)
    assert res.time == pytest.approx([0.0, 0.3, 0.6, 0.9, 1.0])  # every 30th and the last
    t, data = read_stream(path)
    assert np.array_equal(t, res.time) and np.array_equal(data["plant.x"], res["plant.x"])
    with pytest.raises(InputError, match="record_every"):
        _run(*feedback_loop(5.0), record_every=0)


def test_a_crash_leaves_the_completed_rows_in_the_stream(tmp_path):
    # what an isolated run (separate process) relies on: rows written as the run goes
    box = failing("fmi", at=0.5)
    path = tmp_path / "s.bin"
    with pytest.raises(FMIError):
        _run({"box": box}, [], dt=0.1, t_end=1.0, record=["box.z"], stream=path)
    t, d = read_stream(path)
    assert t[-1] == pytest.approx(0.5) and len(t) == 6


def test_bad_record_names_and_times_are_input_errors():
    slaves, conns = feedback_loop(1.0)
    with pytest.raises(InputError, match="unknown instance 'nope'"):
        _run(slaves, conns, record=["nope.x"])
    for bad in (0.0, -1.0, math.nan, math.inf, "abc"):
        with pytest.raises(InputError, match="stop_time"):
            _run(*feedback_loop(1.0), t_end=1.0, stop_time=bad)


def test_connection_factor_and_offset_convert_the_value():
    # sensor.y = 100 * plant.x + 5 (e.g. a unit conversion); the plant is fed by the sensor, so
    # its input sees the converted value: x_{k+1} = x_k - lam h (100 x_k + 5)
    from cosim.system import Connection
    from cosim.system.model import SystemDescriptionError

    slaves, _ = feedback_loop(0.01)
    system = mock_system(list(slaves), [], 0.01, 0.05)
    system = type(system)(system.name, system.components,
                          (Connection("sensor.y", "plant.u"), Connection("plant.x", "sensor.u", 100.0, 5.0)),
                          0.01, 0.05)
    res = simulate(system, ["plant.x", "sensor.y"], progress=False, execution=mock_execution(slaves))
    x = [1.0]
    y = [1.0]
    for _ in range(5):  # Gauss-Seidel: plant reads y (previous), sensor reads the new x converted
        x.append(x[-1] - 0.01 * 0.01 * y[-1])
        y.append(100.0 * x[-1] + 5.0)
    assert res["plant.x"] == pytest.approx(x, rel=1e-14) and res["sensor.y"][1:] == pytest.approx(y[1:], rel=1e-14)
    with pytest.raises(SystemDescriptionError, match="factor"):
        Connection("a.x", "b.u", float("nan"))


def test_a_rejected_and_redone_step_equals_the_small_fixed_step():
    # rtol so tight that every step longer than h_min is rejected: each one is rolled back
    # (get/set state) and redone at h_min, so the run must equal the fixed h_min run exactly
    from cosim.algorithms import Adaptive

    h = 0.001
    fixed = _run(*feedback_loop(100.0), dt=h, t_end=0.05)
    alg = Adaptive(rtol=1e-14, atol_floor=1e-300, h0=h, h_min=h, h_max=0.01)
    res = _run(*feedback_loop(100.0), dt=h, t_end=0.05, scheme=alg)
    assert res.rejected >= 1 and res.rejected == alg.rejected and res.steps == 50
    # equal up to the rounding of the accumulated time (t + h instead of k h)
    assert np.max(np.abs(res.time - fixed.time)) < 1e-15
    assert np.max(np.abs(res["plant.x"] - fixed["plant.x"])) < 1e-12


def test_adaptive_step_grows_on_a_smooth_loop_and_keeps_the_error():
    from cosim.algorithms import Adaptive

    alg = Adaptive(rtol=1e-3, h0=1e-3, h_max=0.05)
    res = _run(*feedback_loop(1.0), dt=1e-3, t_end=3.0, scheme=alg)
    assert res.steps < 300 and np.max(np.diff(res.time)) > 0.02  # far fewer than the 3000 fixed steps
    assert np.max(np.abs(res["plant.x"] - np.exp(-res.time))) < 0.02
    # a stiff loop (lam h_max = 5 would diverge at a fixed h_max) stays stable: steps shrink
    res = _run(*feedback_loop(100.0), dt=1e-3, t_end=0.5, scheme=Adaptive(rtol=1e-3, h0=1e-3, h_max=0.05))
    # bounded at the tolerance level: once x is below rtol * max|x| the controller may grow the step
    # into the unstable range until the (growing) oscillation reaches the tolerance again
    assert np.all(np.abs(res["plant.x"]) <= 1.0 + 1e-12) and np.max(np.abs(res["plant.x"][res.time > 0.2])) < 2e-3
    with pytest.raises(InputError, match="h_min"):
        Adaptive(h_min=0.1, h_max=0.01)


def test_adaptive_without_rollback_is_fixed_step_with_a_note():
    from cosim.algorithms import Adaptive

    slaves, conns = feedback_loop(1.0)
    slaves["sensor"].can_rollback = False
    res = _run(slaves, conns, dt=0.01, t_end=0.1, scheme=Adaptive())
    assert res.steps == 10 and "sensor cannot roll back" in res.note


def test_adaptive_steps_do_not_cross_the_sync_period():
    from cosim.algorithms import Adaptive

    res = _run(*feedback_loop(1.0), dt=1e-3, t_end=0.2, scheme=Adaptive(rtol=1e-2, h_max=0.05, sync=0.03))
    k = np.round(res.time / 0.03)
    # every multiple of 0.03 is a communication point
    for m in range(1, 7):
        assert np.min(np.abs(res.time - 0.03 * m)) < 1e-12
    assert k is not None


def test_input_extrapolation_removes_the_extra_lag_of_jacobi():
    # Jacobi lags the feedback one step more than Gauss-Seidel; extrapolating the inputs over the
    # step (first order: their value at the step's midpoint) takes that lag away
    lam = 5.0

    def err(scheme, dt):
        slaves, conns = feedback_loop(lam)
        r = _run(slaves, conns, dt=dt, scheme=scheme, record=["plant.x"])
        return np.max(np.abs(r["plant.x"] - np.exp(-lam * r.time)))

    e_j, e_jx, e_gs = err("jacobi", 0.01), err("jacobi+x1", 0.01), err("gauss-seidel", 0.01)
    assert e_jx < 0.5 * e_j and e_jx < 1.2 * e_gs
    assert err("jacobi+x2", 0.01) < 0.5 * e_j
    with pytest.raises(InputError, match="extrapolation"):
        make_algorithm("gauss-seidel+x3")
    with pytest.raises(InputError):
        make_algorithm("adaptive+x1")


@pytest.mark.parametrize("step, why", [
    # the hold turns the end-cap impact into a bounce (-8 m/s) that stays within every bound: only
    # the energy the coupling creates at the actuator-load bond shows it
    ("0.01", "the coupling actuator <-> load created"),
    # at 15 ms the start-up already (0.15 s: 31 J of 82 J), long before the impact diverges outright
    # (the piston leaving its stroke at 6.9 s, what the bounds catch)
    ("0.015", "the coupling actuator <-> load created"),
])
def test_a_diverging_coupling_of_the_real_plant_is_exit_4(fmu_dir, tmp_path, capsys, step, why):
    # crowd_air at a 10 ms communication step used to end with x = 2e67 m, believable headline
    # metrics and exit 0; before the sources stepped last (cosim.algorithms), with x leaving the
    # stroke: both are caught long before anything overflows
    from cosim.cli import main

    rc = main(["run", "crowd_air", "--step", step, "--fmu-dir", str(fmu_dir), "-q", "--no-plots",
               "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert rc == 4 and "diverged at t = " in err and why in err, err
    assert not (tmp_path / "r").exists()


def test_the_plain_coupling_at_1ms_creates_almost_no_energy(fmu_dir):
    """crowd_air at 1 ms: the actuator-load bond's residual, measured -0.31 J of 6.1 kJ (5.1e-5:
    docs/architecture.md, 'Coupling energy'); bound about twice that."""
    from cosim import run

    r = run("crowd_air", progress=False, fmu_dir=fmu_dir)
    (b,) = r.result.bonds
    assert b["between"] == "actuator/load" and b["work"] > 5e3
    assert 0.0 < r.metrics["coupling_energy_rel"] < 1.1e-4 and abs(r.metrics["coupling_energy"]) < 0.7


def test_leftovers_of_killed_runs_are_swept(tmp_path, monkeypatch):
    import subprocess
    import sys
    import tempfile

    from cosim.execution import sweep_stale

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    (tmp_path / f"imhyd-cosim-{dead}-abc").mkdir()  # what a SIGKILL during a run leaves
    (tmp_path / f"imhyd-stream-{dead}-x.bin").write_bytes(b"")
    mine = tmp_path / f"imhyd-cosim-{os.getpid()}-def"  # a live process's: kept
    mine.mkdir()
    other = tmp_path / "imhyd-cosim-notapid"
    other.mkdir()
    removed = sweep_stale()
    assert sorted(p.name for p in removed) == sorted([f"imhyd-cosim-{dead}-abc", f"imhyd-stream-{dead}-x.bin"])
    assert mine.exists() and other.exists()


# ----------------------------------------------------------------------------- power bonds
def _spring_mass(k=100.0, m=1.0, x0=0.1):
    """spring: x_s' = v (its input, held), F = -k x_s, W_port += F v h (its own v);
    mass: v' = F / m (its input, held), W_port += m (v1^2 - v0^2) / 2 (exact with F held).
    A power bond: both publish W_port and feed each other."""
    def spring_step(s, t, h):
        s["W_port"] = s["W_port"] + s["F"] * s["v"] * h
        s["x"] = s["x"] + s["v"] * h
        s["F"] = -k * s["x"]

    def mass_step(s, t, h):
        v0 = s["v"]
        s["v"] = v0 + s["F"] / m * h
        s["W_port"] = s["W_port"] + 0.5 * m * (s["v"] ** 2 - v0 ** 2)

    spring = MockSlave("spring", {"x": ("output", x0), "F": ("output", -k * x0), "v": ("input", 0.0),
                                  "W_port": ("output", 0.0)}, spring_step)
    mass = MockSlave("mass", {"v": ("output", 0.0), "F": ("input", -k * x0), "W_port": ("output", 0.0)}, mass_step)
    return {"spring": spring, "mass": mass}, [("spring.F", "mass.F"), ("mass.v", "spring.v")]


def _spring_mass_map(scheme, h, n, k=100.0, m=1.0, x0=0.1):
    """The same system's discrete map, replayed here: the energy the coupling created after n
    steps, W_mass - W_spring (the mass receives what the spring delivers; the mock's variables
    carry no units, so the bond keeps the system's order: spring first, the delivering end)."""
    x, F, v, Ws, Wm = x0, -k * x0, 0.0, 0.0, 0.0
    for _ in range(n):
        if scheme == "gauss-seidel":  # spring (reads v_k), then mass (reads the new F)
            Ws += F * v * h
            x += v * h
            F = -k * x
            v1 = v + F / m * h
        else:  # jacobi: both read the values at t_k
            Ws += F * v * h
            v1 = v + F / m * h
            x += v * h
            F = -k * x
        Wm += 0.5 * m * (v1 ** 2 - v ** 2)
        v = v1
    return Wm - Ws, Ws


def test_power_bond_residual_is_the_couplings_energy():
    """A spring and a mass coupled through F and v, both publishing W_port: the guard's residual
    is the discrete map's W_spring - W_mass (replayed independently), the run metrics carry it."""
    from cosim.metrics import bond_metrics

    slaves, conns = _spring_mass()
    res = _run(slaves, conns, dt=0.002, t_end=1.0, record=["mass.v"], scheme="gauss-seidel")
    (b,) = res.bonds
    r_ref, _ = _spring_mass_map("gauss-seidel", 0.002, 500)
    assert b["between"] == "spring/mass" and b["residual"] == pytest.approx(r_ref, rel=1e-9, abs=1e-12)
    assert b["work"] > 0.3  # the spring's 0.5 J swing back and forth
    m = bond_metrics(res.bonds)
    assert m["coupling_energy"] == b["residual"] and m["coupling_energy_rel"] == pytest.approx(abs(r_ref) / b["work"])


def test_a_coupling_that_creates_energy_fails_as_diverged():
    """Jacobi on the spring and mass is explicit Euler: the energy grows by (1 + (omega h)^2) a
    step.  At omega h = 0.2 the coupling's residual passes 20 % of the work through the bond
    (plus the 10 J floor: scaled up) within the run; the message names both ends and the step."""
    from cosim.observers import PowerBondGuard

    slaves, conns = _spring_mass(k=100.0, m=1.0, x0=10.0)  # 5 kJ in the spring: above the floor
    with pytest.raises(DivergenceError) as exc:
        _run(slaves, conns, dt=0.02, t_end=20.0, record=["mass.v"], scheme="jacobi")
    msg = str(exc.value)
    assert "the coupling spring <-> mass created" in msg and "limit 20 %" in msg and "too coarse" in msg
    assert exc.value.variable == "spring.W_port" and exc.value.partial is not None
    n = int(round(exc.value.time / 0.02))
    r, _ = _spring_mass_map("jacobi", 0.02, n, x0=10.0)
    assert exc.value.value == pytest.approx(r, rel=1e-9)
    (b,) = exc.value.partial.bonds
    assert abs(r) > PowerBondGuard.REL_MAX * b["work"] + PowerBondGuard.ABS_FLOOR
    r_before, _ = _spring_mass_map("jacobi", 0.02, n - 10, x0=10.0)  # the check before (every 10 steps)
    assert abs(r_before) < abs(r)
    # Gauss-Seidel on the same system is symplectic Euler: the energy error stays of order omega h
    # (0.2 here: the guard's limit, the run fails at 0.2 s); at omega h = 0.02 it runs to the end
    slaves, conns = _spring_mass(k=100.0, m=1.0, x0=10.0)
    with pytest.raises(DivergenceError, match="the coupling spring <-> mass created"):
        _run(slaves, conns, dt=0.02, t_end=20.0, record=["mass.v"], scheme="gauss-seidel")
    slaves, conns = _spring_mass(k=100.0, m=1.0, x0=10.0)
    res = _run(slaves, conns, dt=0.002, t_end=20.0, record=["mass.v"], scheme="gauss-seidel")
    assert res.time[-1] == pytest.approx(20.0) and abs(res.bonds[0]["residual"]) < 0.05 * res.bonds[0]["work"]
    # without the divergence checks (divergence=False) the guard is off too
    slaves, conns = _spring_mass(k=100.0, m=1.0, x0=10.0)
    res = _run(slaves, conns, dt=0.02, t_end=20.0, record=["mass.v"], scheme="jacobi", divergence=False)
    assert res.bonds == []


def test_a_bond_failing_at_the_end_keeps_the_partial_result():
    """A run shorter than the guard's check interval is checked at its end: the failure carries
    the recorded data and the bond summary, as a failure during the run does."""
    slaves, conns = _spring_mass(k=100.0, m=1.0, x0=10.0)
    with pytest.raises(DivergenceError, match="the coupling spring <-> mass created") as exc:
        _run(slaves, conns, dt=0.05, t_end=0.45, record=["mass.v"], scheme="jacobi")  # 9 steps < 10
    p = exc.value.partial
    assert p is not None and len(p.time) == 10 and p.bonds and p.bonds[0]["residual"] == exc.value.value


def test_only_connected_pairs_that_both_publish_port_work_are_bonds():
    slaves, conns = _spring_mass()
    slaves["other"] = MockSlave("other", {"W_port": ("output", 0.0), "u": ("input", 0.0)}, lambda s, t, h: None)
    res = _run(slaves, conns + [("spring.x", "other.u")], dt=0.01, t_end=0.1, record=["mass.v"])
    assert [b["between"] for b in res.bonds] == ["spring/mass", "spring/other"]
    slaves, conns = _spring_mass()  # a mass that does not publish its port work: no bond
    slaves["mass"] = MockSlave("mass", {"v": ("output", 0.0), "F": ("input", -10.0)},
                               lambda s, t, h: s.__setitem__("v", s["v"] + s["F"] * h))
    res = _run(slaves, conns, dt=0.01, t_end=0.1, record=["mass.v"])
    assert res.bonds == []
    slaves, conns = _spring_mass()  # W_port as an input is not a published port work
    slaves["other"] = MockSlave("other", {"W_port": ("input", 0.0)}, lambda s, t, h: None)
    res = _run(slaves, conns + [("spring.x", "other.W_port")], dt=0.01, t_end=0.1, record=["mass.v"])
    assert [b["between"] for b in res.bonds] == ["spring/mass"]
