"""Parameter sweeps (cosim.sweep, docs/sweeps.md): the file format and its errors, the expansion
(grid / list / Latin hypercube), and real sweeps through the FMUs on a 2-worker Dask
LocalCluster: a failing point recorded with its reason, a timeout, resume after an interrupt
(only the missing points run), a worker process killed mid-point (its point re-run, every point
exactly once in the table)."""
from __future__ import annotations

import json
import math
import os
import signal
import threading
import time
from pathlib import Path

import pytest
from hypothesis import given, strategies as st

from cosim.errors import InputError, Interrupted
from cosim.sweep.spec import expand, grid_values, lhs_unit, load_sweep, parse_sweep, point_id
from cosim.sweep.table import read_rows

BASE = {"sweep": {"base": "extender_full", "controller": "position_switch", "stop_time": 2.0}}


def _sweep(extra: dict, head: dict | None = None, **kw):
    data = {"sweep": {**BASE["sweep"], **(head or {})}, **extra}
    return parse_sweep(data, None, **kw)


# ----------------------------------------------------------------------------- file validation
@pytest.mark.parametrize("data, words", [
    ({"sweep": {"base": "extender_full"}, "grid": {"x": [1]}, "grids": {}}, ["grids", "unknown section"]),
    ({"grid": {"controller": ["pe"]}}, ["[sweep]"]),
    ({"sweep": {"controller": "pe"}, "grid": {"controller": ["pe"]}}, ["base"]),
    ({"sweep": {"base": "no_such_scenario"}, "grid": {"controller": ["pe"]}}, ["no_such_scenario"]),
    ({"sweep": {"base": "extender_full", "timeout": -1}, "grid": {"controller": ["pe"]}}, ["timeout", "-1"]),
    ({"sweep": {"base": "extender_full", "isolation": "thread"}, "grid": {"controller": ["pe"]}},
     ["isolation", "thread"]),
    ({"sweep": {"base": "extender_full", "colour": 1}, "grid": {"controller": ["pe"]}}, ["colour"]),
    ({"sweep": {"base": "extender_full"}}, ["nothing is varied"]),
    ({"sweep": {"base": "extender_full"}, "grid": {"stop_time": {"start": 2, "stop": 1, "step": 0.1}}},
     ["stop_time", "stop (1", "start (2"]),
    ({"sweep": {"base": "extender_full"}, "grid": {"stop_time": {"start": 1, "stop": 2, "step": 0.1, "num": 3}}},
     ["stop_time", "step or num"]),
    ({"sweep": {"base": "extender_full"}, "grid": {"stop_time": [1.0, -2.0]}}, ["stop_time", "[1]", "-2.0"]),
    ({"sweep": {"base": "extender_full"}, "grid": {"stop_time": []}}, ["stop_time", "empty"]),
    ({"sweep": {"base": "extender_full"}, "list": {"stop_time": [1.0, 2.0], "load_scale": [1.0]}},
     ["same length", "stop_time", "load_scale"]),
    ({"sweep": {"base": "extender_full"}, "grid": {"stop_time": [1.0]}, "list": {"stop_time": [2.0]}},
     ["stop_time", "twice"]),
    ({"sweep": {"base": "extender_full"}, "lhs": {"load_scale": [0.5, 1.5]}}, ["samples"]),
    ({"sweep": {"base": "extender_full"}, "lhs": {"samples": 4, "load_scale": [1.5, 0.5]}},
     ["load_scale", "1.5", "0.5"]),
    ({"sweep": {"base": "extender_full"}, "lhs": {"samples": 0, "load_scale": [0.5, 1.5]}}, ["samples", "0"]),
    ({"sweep": {"base": "extender_full"}, "grid": {"machine.fluid.bulk_modulu": [700]}},
     ["machine.fluid.bulk_modulu", "telehandler_extender"]),
    ({"sweep": {"base": "extender_full"}, "grid": {"load_scale": {"values": [1.0], "unit": "MPa"}}},
     ["load_scale", "machine values"]),
    ({"sweep": {"base": "extender_full"}, "grid": {"controller": ["pe", "no_such_kind"]}},
     ["controller", "[1]", "no_such_kind"]),
    ({"sweep": {"base": "extender_full"}, "grid": {"pump.q_max": [1.0]}}, ["pump.q_max", "no component 'pump'"]),
    ({"sweep": {"base": "extender_full"}, "grid": {"scenario.colour": ["red"]}}, ["scenario.colour"]),
    ({"sweep": {"base": "extender_full"}, "grid": {"stop_time": [1.0, 1.0]}}, ["repeats point 0"]),
    ({"sweep": {"base": "extender_full"}, "grid": {"stop_time": [1.0]}, "plot": [{"kind": "pie", "x": "a",
                                                                                   "y": "b"}]}, ["kind", "pie"]),
    ({"sweep": {"base": "extender_full"}, "grid": {"stop_time": [1.0]}, "plot": [{"x": "a", "y": "b",
                                                                                   "group": "zz"}]}, ["group", "zz"]),
])
def test_bad_sweep_files_name_the_key_and_the_value(data, words):
    with pytest.raises(InputError) as e:
        parse_sweep(data, None, check_fmus=False)
    for w in words:
        assert w in str(e.value), (w, str(e.value))


def test_component_parameters_are_checked_against_the_fmu(fmu_dir):
    with pytest.raises(InputError, match=r"'controller.switch_fractoin'.*ControllerPositionSwitch.fmu.*"
                                         r"switch_fractoin"):
        _sweep({"grid": {"controller.switch_fractoin": [0.5]}}, fmu_dir=fmu_dir)
    sw = _sweep({"grid": {"controller.switch_fraction": [0.5]}}, fmu_dir=fmu_dir)
    assert sw.varied == ["controller.switch_fraction"]


def test_shipped_sweeps_load_and_table61_uses_the_experiments_duty_cycle():
    """The Table 6.1 sweep's duty-cycle row is the one cosim.experiments builds from the machine
    file (control.v_max, [load] F_ext): a recalibrated machine file that the sweep file does not
    follow fails here."""
    from cosim.experiments import EXTENDER, _duty_table
    from models.machines import load_machine

    t61 = load_sweep("table61", check_fmus=False)
    m = load_machine(EXTENDER)
    assert t61.fixed["scenario.table"] == _duty_table(m.control.v_max, m.load.F_ext)
    assert [p.params["controller.switch_fraction"] for p in t61.points()] == [round(0.05 * i, 2) for i in range(21)]
    rob = load_sweep("robust_ch9", check_fmus=False)
    assert len(rob.points()) == 4 * 8 and rob.machine_scope == "plant"


def test_no_dask_is_exit_2_naming_the_package(monkeypatch, capsys, tmp_path):
    import sys

    from cosim.cli import main

    monkeypatch.setitem(sys.modules, "distributed", None)
    assert main(["sweep", "table61", "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert "distributed" in err and "pip install" in err
    assert not (tmp_path / "s").exists()


# ----------------------------------------------------------------------------- expansion
@given(st.floats(-10, 10), st.floats(0.001, 5), st.integers(0, 200))
def test_grid_step_range_includes_start_and_stop_on_the_grid(a, h, n):
    b = a + n * h
    v = grid_values("x", {"start": a, "stop": b, "step": h})
    assert len(v) == n + 1
    assert v[0] == pytest.approx(a, abs=1e-9) and v[-1] == pytest.approx(b, rel=1e-9, abs=1e-9)
    assert all(y > x for x, y in zip(v, v[1:]))


@given(st.integers(1, 60), st.integers(1, 5), st.integers(0, 2**32 - 1))
def test_lhs_puts_one_sample_in_each_stratum_of_every_column(n, d, seed):
    u = lhs_unit(n, d, seed)
    assert u.shape == (n, d) and ((u >= 0) & (u < 1)).all()
    for j in range(d):
        assert sorted((u[:, j] * n).astype(int)) == list(range(n))
    assert (lhs_unit(n, d, seed) == u).all()  # seeded: the same points again


def test_points_grid_x_list_x_lhs_in_order_and_ids_stable():
    sw = _sweep({"grid": {"controller": ["pe", "position_switch"], "stop_time": {"start": 1, "stop": 2, "num": 3}},
                 "list": {"load_scale": [0.5, 1.0]},
                 "lhs": {"samples": 4, "seed": 7, "machine.fluid.bulk_modulus": {"range": [400, 1400],
                                                                                 "unit": "MPa"}}},
                check_fmus=False)
    pts = expand(sw)
    assert len(pts) == 2 * 3 * 2 * 4
    assert [p.params["controller"] for p in pts[:24]] == ["pe"] * 24
    assert [p.params["stop_time"] for p in pts[:8]] == [1.0] * 8
    assert [p.params["load_scale"] for p in pts[:8]] == [0.5] * 4 + [1.0] * 4
    bm = sorted(p.params["machine.fluid.bulk_modulus"] for p in pts[:4])
    assert [int((b - 400) / 250) for b in bm] == [0, 1, 2, 3]  # one per quarter of the range
    assert [p.index for p in pts] == list(range(48)) and len({p.id for p in pts}) == 48
    assert pts[5].id == point_id(pts[5].params) == expand(sw)[5].id
    other = _sweep({"grid": {"controller": ["pe"]}, "lhs": {"samples": 4, "seed": 8,
                                                            "machine.fluid.bulk_modulus": [400, 1400]}},
                   check_fmus=False)
    assert {p.params["machine.fluid.bulk_modulus"] for p in other.points()} != set(bm)


def test_torn_last_line_is_dropped_and_first_row_of_an_id_wins(tmp_path):
    f = tmp_path / "results.jsonl"
    f.write_text(json.dumps({"id": "a", "v": 1}) + "\n" + json.dumps({"id": "a", "v": 2}) + "\n" + '{"id": "b", "v"')
    rows, good = read_rows(f)
    assert rows == {"a": {"id": "a", "v": 1}} and good == len(f.read_bytes()) - len('{"id": "b", "v"')


# ----------------------------------------------------------------------------- real sweeps
@pytest.fixture(scope="module")
def client(fmu_dir):
    distributed = pytest.importorskip("distributed")
    from cosim.sweep.runner import _cluster

    c, cluster = _cluster(distributed, 2, None)
    yield c
    c.close()
    cluster.close()


def _extender(fmu_dir, extra, **head):
    return _sweep(extra, {"stop_time": 1.0, **head}, fmu_dir=fmu_dir)


def _jsonl(folder: Path) -> list[dict]:
    return [json.loads(line) for line in (folder / "results.jsonl").read_text().splitlines()]


def test_sweep_on_two_workers_matches_direct_runs_and_records_a_failing_point(client, fmu_dir, tmp_path):
    """Three points through the FMUs on two Dask workers, one with a bulk modulus the machine file
    refuses: that point is recorded (status input, its reason naming the value), the others carry
    the metrics of the same systems run directly here (cosim.experiments.extender_system, another
    path to the same system)."""
    from cosim.experiments import Table61Row, extender_system
    from cosim.master import simulate
    from cosim.sweep import run_sweep

    sw = _extender(fmu_dir, {"list": {"controller.switch_fraction": [0.0, 0.5, 0.5],
                                      "machine.fluid.bulk_modulus": [700.0, 700.0, -100.0]},
                             "fixed": {"scenario.table": "0 0 16900; 0.1 0.8 16900; 1000 0.8 16900"}})
    res = run_sweep(sw, tmp_path / "s", client=client, progress=False, log=lambda s: None)
    assert res.exit_code == 4 and res.counts == {"ok": 2, "input": 1} and res.ran == 3
    rows = {r["point"]: r for r in _jsonl(tmp_path / "s")}
    assert sorted(rows) == [0, 1, 2]
    assert "bulk_modulus" in rows[2]["reason"] and "-100" in rows[2]["reason"]
    assert {rows[0]["pid"], rows[1]["pid"]} <= set(client.run(os.getpid).values())
    for i, frac in ((0, 0.0), (1, 0.5)):
        system = extender_system(Table61Row("", "position_switch", {"switch_fraction": frac}, 1, 1), fmu_dir,
                                 stop_time=1.0)
        direct = simulate(system, ["actuator.E_pump", "load.x"], progress=False)
        assert rows[i]["status"] == "ok"
        assert rows[i]["metrics"]["E_pump"] == pytest.approx(float(direct["actuator.E_pump"][-1]), rel=1e-12)
        assert rows[i]["metrics"]["x_end"] == pytest.approx(float(direct["load.x"][-1]), rel=1e-12)
    csv_lines = (tmp_path / "s" / "results.csv").read_text().splitlines()
    assert len(csv_lines) == 4 and "controller.switch_fraction" in csv_lines[0] and "E_pump" in csv_lines[0]


def test_a_point_past_its_timeout_ends_as_timeout(client, fmu_dir, tmp_path):
    from cosim.sweep import run_sweep

    sw = _extender(fmu_dir, {"grid": {"controller.switch_fraction": [0.5]}}, stop_time=8.0, timeout=0.2)
    res = run_sweep(sw, tmp_path / "t", client=client, progress=False, log=lambda s: None, warm=False)
    (row,) = _jsonl(tmp_path / "t")
    assert row["status"] == "timeout" and "0.2 s" in row["reason"] and res.exit_code == 4


def test_resume_after_an_interrupt_runs_only_the_missing_points(client, fmu_dir, tmp_path):
    from cosim.sweep import run_sweep

    sw = _extender(fmu_dir, {"grid": {"controller.switch_fraction": [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]}}, stop_time=0.5)
    out = tmp_path / "r"

    def stop_after_two(row, res):
        if res.ran == 2:
            raise KeyboardInterrupt

    with pytest.raises(Interrupted, match="--resume"):
        run_sweep(sw, out, client=client, progress=False, log=lambda s: None, on_row=stop_after_two)
    first = _jsonl(out)
    assert len(first) == 2
    with (out / "results.jsonl").open("a") as fh:
        fh.write('{"id": "torn')  # a kill in the middle of a write
    with pytest.raises(InputError, match="--resume"):  # without --resume the folder is not reused
        run_sweep(sw, out, client=client, progress=False, log=lambda s: None)
    changed = _extender(fmu_dir, {"grid": {"controller.switch_fraction": [0.0, 0.3]}}, stop_time=0.5)
    with pytest.raises(InputError, match="not this sweep"):
        run_sweep(changed, out, client=client, progress=False, log=lambda s: None, resume=True)
    ran = []
    res = run_sweep(sw, out, client=client, progress=False, log=lambda s: None, resume=True,
                    on_row=lambda row, r: ran.append(row["id"]))
    assert res.skipped == 2 and res.ran == 4 and res.counts == {"ok": 6}
    assert set(ran).isdisjoint(r["id"] for r in first)
    rows = _jsonl(out)
    assert rows[:2] == first  # the earlier rows untouched, the torn line gone
    assert sorted(r["point"] for r in rows) == list(range(6))


def test_killed_worker_its_point_runs_again_and_every_point_is_in_the_table_once(client, fmu_dir, tmp_path):
    """SIGKILL the worker process while it runs a point: the scheduler runs the point again on a
    worker (the restarted one or the other), its row says 2 attempts and names another process,
    and the table has every point exactly once."""
    from cosim.sweep import run_sweep

    sw = _extender(fmu_dir, {"grid": {"controller.switch_fraction": [0.1, 0.3, 0.5, 0.7, 0.9]}}, stop_time=4.0)
    out = tmp_path / "k"
    box = {}
    th = threading.Thread(target=lambda: box.setdefault("res", run_sweep(
        sw, out, client=client, progress=False, log=lambda s: None, warm=False)))
    th.start()
    marks = out / ".attempts"
    t0 = time.monotonic()
    while time.monotonic() - t0 < 120:
        found = list(marks.glob("*.start")) if marks.is_dir() else []
        if found:
            break
        time.sleep(0.01)
    assert found, "no point started"
    pid_id, pid = found[0].name.split(".")[0], int(found[0].name.split(".")[1])
    os.kill(pid, signal.SIGKILL)
    th.join(300)
    assert not th.is_alive()
    res = box["res"]
    rows = _jsonl(out)
    assert sorted(r["point"] for r in rows) == list(range(5)) and len({r["id"] for r in rows}) == 5
    killed = next(r for r in rows if r["id"] == pid_id)
    assert killed["status"] == "ok" and killed["attempts"] == 2 and killed["pid"] != pid
    assert res.counts == {"ok": 5} and res.exit_code == 0
    assert math.isfinite(killed["metrics"]["E_pump"])


def test_process_isolation_a_crash_ends_the_point_only(client, fmu_dir, tmp_path):
    """isolation = "process": each point in a child of the worker (the gate's run_child). A
    SIGSEGV in the child (what a crashing FMU does) is that point's row, 'crashed' with the
    signal's name; the worker survives and runs the next point."""
    import psutil

    from cosim.sweep import run_sweep

    sw = _extender(fmu_dir, {"grid": {"controller.switch_fraction": [0.2, 0.8]}}, stop_time=8.0,
                   isolation="process")
    out = tmp_path / "p"
    box = {}
    th = threading.Thread(target=lambda: box.setdefault("res", run_sweep(
        sw, out, client=client, progress=False, log=lambda s: None, warm=False)))
    th.start()
    workers = [psutil.Process(p) for p in client.run(os.getpid).values()]
    t0, victim = time.monotonic(), None
    while victim is None and time.monotonic() - t0 < 120:
        kids = [c for w in workers for c in w.children() if "cosim.sweep.point" in " ".join(c.cmdline())]
        victim = kids[0] if kids else None
        time.sleep(0.02)
    assert victim is not None, "no point child process seen"
    victim.send_signal(signal.SIGSEGV)
    th.join(300)
    rows = _jsonl(out)
    assert sorted(r["point"] for r in rows) == [0, 1]
    statuses = sorted(r["status"] for r in rows)
    assert statuses == ["crashed", "ok"], rows
    crashed = next(r for r in rows if r["status"] == "crashed")
    assert "SIGSEGV" in crashed["reason"] and crashed["attempts"] == 1
    assert {r["pid"] for r in rows} <= set(client.run(os.getpid).values())  # no worker died
