"""One sweep point: its system, its run, its row.  What a Dask worker executes.

:func:`execute` is the task: with ``isolation = "worker"`` it runs the point in the calling
process (a Dask worker: the FMUs stay extracted and the kernels loaded across its points,
:func:`cosim.execution.shared_pool`); with ``"process"`` in a child process of its own
(``python -m cosim.sweep.point TASK.json``, started by :func:`cosim.gate.isolate.run_child`,
the gate's machinery: a crash or a hang ends the child, never the worker).  It answers a
row and never raises for what happens inside the run:

========== ===========================================================================
status     meaning
========== ===========================================================================
ok         the run finished
failed     an FMU returned Discard/Error/Fatal (or the run failed otherwise)
diverged   a value left its bounds (non-finite, declared range, physical bounds)
timeout    the point took longer than the sweep's ``timeout`` (wall clock)
crashed    the process running the point died (a signal inside an FMU, a kill)
input      a parameter value is unusable (e.g. a machine value the machine file refuses)
contract   a controller FMU violates the controller contract
missing    an FMU file is missing
========== ===========================================================================

Timeouts: in a worker the run checks the wall clock after every step (a run that goes on
stepping ends as ``timeout`` at the next step); a point stuck inside one FMU call for
``timeout`` + :data:`HANG_GRACE` ends its worker process (a watchdog thread: the process is
the only thing that can be stopped) after leaving a ``.hung`` mark, and the driver records
it as ``timeout``.  With ``isolation = "process"`` the child's process group is killed.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import socket
import sys
import threading
import time as _time
from pathlib import Path

from cosim.errors import CoSimError, InputError
from cosim.observers import Observer

__all__ = ["execute", "run_point", "warm", "PointTimeout", "scale_table", "HANG_GRACE"]

#: seconds past the timeout after which a point stuck inside an FMU call ends its worker
HANG_GRACE = 30.0


class PointTimeout(CoSimError):
    """The point ran longer than the sweep's wall-clock limit."""


class _Deadline(Observer):
    def __init__(self, t_end: float, limit: float):
        self.t_end, self.limit = t_end, limit

    def step_done(self, t: float, k: int) -> None:
        if (k & 31) == 0 and _time.perf_counter() > self.t_end:
            raise PointTimeout(f"no result within the timeout of {self.limit:g} s (stopped at t = {t:.4g} s)", time=t)


def scale_table(table: str, factor: float) -> str:
    """A DutyCycle table ("t v_cmd F_ext [M_ext]; ...") with its load columns (3rd, 4th) x ``factor``."""
    rows = []
    for i, row in enumerate(r for r in table.split(";") if r.strip()):
        cols = row.split()
        try:
            vals = [float(c) for c in cols]
        except ValueError:
            raise InputError(f"load_scale: the duty table's row {i} {row.strip()!r} is not numbers") from None
        vals[2:] = [factor * v for v in vals[2:]]
        rows.append(" ".join(f"{v:.10g}" for v in vals))
    return "; ".join(rows)


def _split(task: dict) -> dict:
    """Parameter values by target (cosim.sweep.spec.classify)."""
    from cosim.sweep.spec import classify

    parts: dict = {"controller": task.get("controller"), "run": {}, "scenario": {}, "machine": {},
                   "component": {}, "load_scale": None}
    units = task.get("units", {})
    for name, v in {**task.get("fixed", {}), **task["params"]}.items():
        t = classify(name)
        if t == "controller":
            parts["controller"] = v
        elif t == "load_scale":
            parts["load_scale"] = float(v)
        elif t == "run":
            parts["run"][name] = float(v)
        elif t == "scenario":
            parts["scenario"][name.split(".", 1)[1]] = v
        elif t == "machine":
            u, s = units.get(name, (None, False))
            parts["machine"][name] = (float(v), u, bool(s))
        else:
            comp, par = name.split(".", 1)
            parts["component"].setdefault(comp, {})[par] = v
    return parts


def _source(task: dict):
    """The :class:`cosim.runs.Source` of a point (its system with every value applied)."""
    from cosim.runs import load_source
    from cosim.scenarios import scenario
    from cosim.sweep.machines import write_variant

    parts = _split(task)
    base, fmu_dir = task["base"], Path(task["fmu_dir"])
    base_machines: dict = {}
    if not base.endswith((".ssp", ".ssd")):
        sc = scenario(base)
        changes = dict(parts["scenario"])
        if "pump_hold" in changes:
            changes["pump_hold"] = float(changes["pump_hold"])
        sc = dataclasses.replace(sc, **changes) if changes else sc
        if parts["machine"]:
            path = str(write_variant(sc.machine, parts["machine"]))
            base_machines[path] = sc.machine
            sc = dataclasses.replace(sc, machine=path)
        if parts["load_scale"] is not None:
            sc = dataclasses.replace(sc, table=scale_table(sc.table, parts["load_scale"]))
        src = load_source(sc, controller=parts["controller"], fmu_dir=fmu_dir)
    else:
        src = load_source(base, controller=parts["controller"], fmu_dir=fmu_dir)
        system = src.system
        if parts["machine"]:
            machines = {c.parameters.get("machine") for c in system.components
                        if isinstance(c.parameters.get("machine"), str)}
            for m in machines:
                path = str(write_variant(m, parts["machine"]))
                base_machines[path] = m
                for c in system.components:
                    if c.parameters.get("machine") == m:
                        system = system.with_component(c.name, machine=path)
        if parts["load_scale"] is not None:
            table = system.component("duty").parameters["table"]
            system = system.with_component("duty", table=scale_table(table, parts["load_scale"]))
        src.system = system
    if parts["machine"] and task.get("machine_scope") == "plant":
        src.system = _controller_keeps(src.system, base_machines)
    for comp, values in parts["component"].items():
        src.system = src.system.with_component(comp, **values)
    return src, parts["run"]


def _controller_keeps(system, base_machines: dict):
    """``machine_scope = "plant"``: the controller gets its base machine file back."""
    try:
        c = system.component("controller")
    except InputError:
        return system
    m = c.parameters.get("machine")
    return system.with_component("controller", machine=base_machines[m]) if m in base_machines else system


def run_point(task: dict) -> dict:
    """Run one point in this process; the row fields ``status``, ``reason``, ``metrics``,
    ``sim_wall_time``, ``t_reached`` (never raises for what happens in the run)."""
    from cosim.gate.isolate import _kind_of
    from cosim.results import _jsonable

    row = {"status": "failed", "reason": "", "metrics": {}, "sim_wall_time": None}
    t0 = _time.perf_counter()
    try:
        from models.machines import ParameterError

        try:
            src, run_settings = _source(task)
        except ParameterError as exc:
            raise InputError(str(exc)) from None
        try:
            from cosim.runs import run

            limit = float(task.get("timeout") or math.inf)
            deadline = _Deadline(t0 + limit, limit) if math.isfinite(limit) else None
            r = run(src.system, record=src.record, progress=False, fmu_dir=Path(task["fmu_dir"]),
                    observers=[deadline] if deadline else [], **run_settings)
        finally:
            src.cleanup()
        metrics = r.metrics
        keep = task.get("metrics")
        if keep:
            metrics = {k: metrics.get(k, math.nan) for k in keep}
        row.update(status="ok", metrics=_jsonable(dict(metrics)), sim_wall_time=r.result.wall_time,
                   reason=r.result.note or "")
    except PointTimeout as exc:
        row.update(status="timeout", reason=str(exc))
    except Exception as exc:  # noqa: BLE001 - recorded, never raised
        row.update(status=_kind_of(exc), reason=f"{type(exc).__name__}: {exc}" if _kind_of(exc) == "failed"
                   and not isinstance(exc, CoSimError) else str(exc))
    row["run_time"] = _time.perf_counter() - t0
    return row


def _mark(task: dict, kind: str) -> None:
    d = task.get("attempts_dir")
    if d and os.path.isdir(d):
        try:
            Path(d, f"{task['id']}.{os.getpid()}.{kind}").touch()
        except OSError:
            pass


def _watchdog(task: dict, done: threading.Event) -> None:
    limit = float(task.get("timeout") or math.inf)
    if not math.isfinite(limit) or done.wait(limit + max(HANG_GRACE, 0.5 * limit)):
        return
    _mark(task, "hung")
    print(f"sweep point {task['id']}: stuck for {limit:g} s + grace inside an FMU call; ending this worker "
          f"process", file=sys.stderr, flush=True)
    os._exit(70)


def execute(task: dict) -> dict:
    """The Dask task of one point: its row (status, reason, metrics, wall time, worker)."""
    t0 = _time.perf_counter()
    _mark(task, "start")
    if task.get("isolation") == "process":
        row = _in_child(task)
    else:
        done = threading.Event()
        threading.Thread(target=_watchdog, args=(task, done), daemon=True).start()
        try:
            row = run_point(task)
        finally:
            done.set()
    row.update(wall_time=_time.perf_counter() - t0, host=socket.gethostname(), pid=os.getpid())
    return row


def _in_child(task: dict) -> dict:
    """The point in a child process of its own (the gate's run_child: new process group, timeout)."""
    import shutil
    import tempfile

    from cosim.gate.isolate import run_child, signal_name

    base = Path(tempfile.mkdtemp(prefix="imhyd-sweep-"))
    try:
        (base / "tmp").mkdir()
        spec = base / "task.json"
        spec.write_text(json.dumps(task))
        limit = float(task.get("timeout") or 600.0)
        rc, timed_out = run_child("cosim.sweep.point", spec, base / "tmp", base / "point.log", limit)
        if timed_out:
            return {"status": "timeout", "reason": f"no result within the timeout of {limit:g} s (process killed)",
                    "metrics": {}}
        if rc < 0:
            return {"status": "crashed", "reason": f"the point's process died with {signal_name(rc)}", "metrics": {}}
        out = base / "row.json"
        if not out.is_file():
            tail = (base / "point.log").read_bytes()[-400:].decode("utf-8", "replace").strip()
            return {"status": "crashed", "reason": f"the point's process ended with exit code {rc} without a result"
                    + (f": {tail.splitlines()[-1]}" if tail else ""), "metrics": {}}
        return json.loads(out.read_text())
    finally:
        shutil.rmtree(base, ignore_errors=True)


def warm(task: dict) -> float:
    """Load what every point needs (modules, kernels, extracted FMUs) with a 2-step run of the
    base system in this process; its wall time [s].  Run on each worker before the points."""
    t0 = _time.perf_counter()
    step = task.get("step_size")
    t = dict(task, params={}, fixed={k: v for k, v in task.get("fixed", {}).items()}, timeout=None)
    try:
        src, _ = _source(t)
        try:
            from cosim.runs import run

            dt = step or src.system.step_size
            run(src.system, record=src.record, progress=False, fmu_dir=Path(task["fmu_dir"]),
                stop_time=2 * dt, step_size=dt)
        finally:
            src.cleanup()
    except Exception:  # noqa: BLE001 - the points report their own failures
        pass
    return _time.perf_counter() - t0


def _child_main(path: str) -> int:
    from cosim.gate.isolate import _write_json

    task = json.loads(Path(path).read_text())
    _write_json(Path(path).with_name("row.json"), run_point(task))
    return 0


if __name__ == "__main__":
    raise SystemExit(_child_main(sys.argv[1]))
