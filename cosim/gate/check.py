"""``python -m cosim check-controller FMU [--scenario crowd_air]``: may this controller FMU be compared?

The checks, in order; each problem is one line naming the file and the variable:

1. **the file**: an FMI 2.0 co-simulation FMU with a binary for this platform.
   Anything else (not a zip, no modelDescription.xml, FMI 1.0 / 3.0,
   model-exchange only) is refused in one line and nothing else is checked.
2. **fmpy's validation** (:func:`fmpy.validation.validate_fmu`, as ``fmpy
   validate``: schema, variable names, model structure, start values, units).
3. **the contract** (:func:`cosim.gate.contract.check_contract`); when it is
   violated the smoke runs are skipped (a run would refuse the FMU anyway).
4. **quasi-static smoke run**: the controller alone (one-component
   :class:`~cosim.execution.Execution`, 1 ms steps), with the scenario's
   machine (if the FMU takes ``machine``), plausible pressures (at first supply
   halfway up the pump's range and return at the check valve's cracking
   pressure, then what the controller requests: the pump delivers p_s_cmd within
   its range, the return line holds max(p_r_cmd, p_crack); chamber pressures
   that carry the machine's nominal load, piston at mid-stroke) and the
   scenario's largest v_cmd for :data:`QUASI_STATIC_TIME`: it must open the valves of that
   direction (K_sa and K_bt, or a regeneration pair: K_sa + K_sb or K_at + K_bt,
   for an extension; K_sb and K_at, or a regeneration pair, for a retraction;
   "open" = a current beyond the dead band of the machine's valve map), keep every
   current finite and within [0, i_max] of its valve's map, request a supply
   pressure above a tenth of the pump's minimum while it moves (a request in bar
   would be a hundred-thousandth of it), and then answer a NaN measurement
   (p_a) with the safe output - all currents 0, ``fault`` = 1 - without an error
   status.
5. **closed loop**: :data:`CLOSED_LOOP_TIME` of the scenario on the dynamic
   plant (:func:`cosim.runs.run`, the same path as ``run`` and ``compare``):
   it must finish, never report ``fault`` with good measurements, and move the
   piston the way v_cmd asks, by at least :data:`MIN_TRAVEL` of the commanded
   travel.

Exit codes: 0 no problem; 4 the candidate is unusable (any problem); 2 bad
command line or scenario; 3 the FMU file (or one of the plant FMUs) is missing.
A crash or hang inside the candidate's binary is not caught here (it runs in
this process); the comparison gate runs candidates in their own processes.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

from cosim.errors import EXIT_OK, EXIT_UNUSABLE, ImhydError, MissingFMUError
from cosim.execution import DEFAULT_FMU_DIR
from cosim.gate.contract import (CONTRACT_VERSION, PARAMETERS, Problem, check_contract, controller_parameters,
                                  inspect_fmu)

__all__ = ["CheckReport", "check_controller", "cmd_check_controller", "QUASI_STATIC_TIME", "CLOSED_LOOP_TIME",
           "MIN_TRAVEL"]

#: length of each phase of the quasi-static run (moving, then NaN) [s]
QUASI_STATIC_TIME = 0.5
#: length of the closed-loop run [s]
CLOSED_LOOP_TIME = 1.0
#: the closed loop must move the piston by at least this fraction of the commanded travel
MIN_TRAVEL = 0.1
STEP = 1.0e-3
CURRENTS = ("i_sa", "i_sb", "i_at", "i_bt")
#: valve pairs that move the piston: PE/PR and the two regenerative pairs
PAIRS = {1: (("sa", "bt"), ("sa", "sb"), ("at", "bt")), -1: (("sb", "at"), ("sa", "sb"), ("at", "bt"))}


@dataclass
class CheckReport:
    """What check-controller found: ``problems`` (empty: usable), ``passed`` (one line per passed
    check), ``skipped`` (checks not done, with the reason), ``notes`` (absent contract parameters)."""

    fmu: Path
    scenario: str
    problems: list[Problem] = field(default_factory=list)
    passed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    @property
    def exit_code(self) -> int:
        return EXIT_OK if self.ok else EXIT_UNUSABLE

    def lines(self) -> list[str]:
        out = [f"ok    {p}" for p in self.passed]
        out += [f"FAIL  {self.fmu}: {p}" for p in self.problems]
        out += [f"skip  {s}" for s in self.skipped]
        if self.ok:
            out.append(f"{self.fmu}: usable as a controller (contract v{CONTRACT_VERSION}, scenario {self.scenario})")
        else:
            n = len(self.problems)
            out.append(f"{self.fmu}: unusable as a controller ({n} problem{'s' if n != 1 else ''})")
        return out


# ----------------------------------------------------------------------------- quasi-static
def _operating_point(machine, direction: int, p_s: float | None = None, p_r: float | None = None) -> dict:
    """Plausible measurements: supply ``p_s`` (default halfway up the pump's range), return ``p_r``
    (default the check valve's cracking pressure), chamber pressures that carry the machine's
    nominal load, piston at mid-stroke, at rest."""
    cyl, pump, ret = machine.cylinder, machine.pump, machine.return_line
    p_r = ret.p_crack if p_r is None else p_r
    p_s = 0.5 * (pump.p_min + pump.p_max) if p_s is None else p_s
    F = abs(machine.load.F_ext)
    if direction > 0:  # extension against F: the rod side drains at a small margin above return
        p_b = p_r + machine.control.P_min
        p_a = (F + p_b * cyl.A_b) / cyl.A_a
    else:  # retraction against F
        p_a = p_r + machine.control.P_min
        p_b = (F + p_a * cyl.A_a) / cyl.A_b
    return {"p_a": p_a, "p_b": p_b, "p_s": p_s, "p_r": p_r, "x": 0.5 * cyl.stroke, "v": 0.0}


def _follow_requests(sl, machine, direction: int) -> None:
    """The quasi-static plant: the pump delivers the requested supply pressure (within its range),
    the return line holds max(p_r_cmd, p_crack); the chambers carry the load at that return pressure."""
    p_s_cmd, p_r_cmd = sl.get_value("p_s_cmd"), sl.get_value("p_r_cmd")
    if not (math.isfinite(p_s_cmd) and math.isfinite(p_r_cmd)):
        return
    pump = machine.pump
    meas = _operating_point(machine, direction, min(max(p_s_cmd, pump.p_min), pump.p_max),
                            min(max(p_r_cmd, machine.return_line.p_crack), pump.p_max))
    for k in ("p_a", "p_b", "p_s", "p_r"):
        sl.set_value(k, meas[k])


def _open(valve, i: float) -> bool:
    """A current beyond the dead band of the valve's map (conductance > 0)."""
    from models.hydraulics.valve import steady_conductance

    return steady_conductance(valve, min(max(i, 0.0), valve.map.i_max), forward=True) > 0.0


def _quasi_static(report: CheckReport, fmu: Path, params: dict, machine, v_test: float) -> None:
    from cosim.errors import FMIError
    from cosim.execution import Execution
    from cosim.system import Component, System

    direction = 1 if v_test > 0 else -1
    meas = _operating_point(machine, direction)
    valves = {n: getattr(machine.valves, n) for n in ("sa", "sb", "at", "bt")}
    pairs = PAIRS[direction]
    name = "extension" if direction > 0 else "retraction"
    n = int(round(QUASI_STATIC_TIME / STEP))
    comp = Component("candidate", fmu, {**params, **meas, "v_cmd": 0.0})
    system = System("check_controller", (comp,), (), STEP, 2 * QUASI_STATIC_TIME + STEP)
    t = 0.0
    problems_before = len(report.problems)
    try:
        with Execution(system, stop_time=system.stop_time, fmu_dir=None) as ex:
            ex.initialize()
            sl = ex.slaves["candidate"]
            sl.set_value("v_cmd", v_test)
            opened_at, opened_pair, range_bad, ps_bad = None, None, {}, None
            for k in range(n):
                t = k * STEP
                sl.do_step(t, STEP)
                cur = {c: sl.get_value(c) for c in CURRENTS}
                for c, i in cur.items():
                    vmax = valves[c[2:]].map.i_max
                    if c not in range_bad and not (math.isfinite(i) and 0.0 <= i <= vmax):
                        range_bad[c] = (i, t + STEP, vmax)
                if opened_at is None:
                    for a, b in pairs:
                        if _open(valves[a], cur["i_" + a]) and _open(valves[b], cur["i_" + b]):
                            opened_at, opened_pair = t + STEP, (a, b)
                            p_s_cmd = sl.get_value("p_s_cmd")
                            if not (math.isfinite(p_s_cmd) and p_s_cmd >= 0.1 * machine.pump.p_min):
                                ps_bad = p_s_cmd
                            break
                _follow_requests(sl, machine, direction)
            for c, (i, tt, vmax) in range_bad.items():
                report.problems.append(Problem("current-range", c, f"quasi-static {name}: {c} = {i!r} A at "
                                                                    f"t = {tt:.3f} s, outside the valve map's "
                                                                    f"[0, {vmax:g}] A"))
            if opened_at is None:
                want = " or ".join(f"K_{a} + K_{b}" for a, b in pairs)
                last = ", ".join(f"{c} = {cur[c]:.4g} A" for c in CURRENTS)
                report.problems.append(Problem("no-motion", "i_sa" if direction > 0 else "i_sb",
                                               f"quasi-static {name} (v_cmd = {v_test:g} m/s): no valve pair "
                                               f"opened within {QUASI_STATIC_TIME:g} s (wanted {want} beyond "
                                               f"the valve map's dead band); at the end {last}"))
            if ps_bad is not None:
                report.problems.append(Problem("supply-request", "p_s_cmd",
                                               f"quasi-static {name}: p_s_cmd = {ps_bad!r} Pa while the valves "
                                               f"open, below a tenth of the pump's minimum "
                                               f"{machine.pump.p_min:g} Pa (a value in bar or MPa?)"))
            # a bad measurement: the safe output, no error status
            sl.set_value("p_a", math.nan)
            for k in range(n, 2 * n):
                t = k * STEP
                try:
                    sl.do_step(t, STEP)
                except FMIError as exc:
                    report.problems.append(Problem("nan-status", "p_a", f"p_a = NaN answered with an error status "
                                                                        f"instead of the safe output: {exc}"))
                    return
            cur = {c: sl.get_value(c) for c in CURRENTS}
            fault = sl.get_value("fault")
            bad = [f"{c} = {i!r}" for c, i in cur.items() if i != 0.0]
            if bad or fault != 1:
                report.problems.append(Problem("nan-safe-output", "fault" if not bad else bad[0].split(" ")[0],
                                               f"p_a = NaN: not the safe output {QUASI_STATIC_TIME:g} s later "
                                               f"(wanted all currents 0 and fault = 1; got "
                                               f"{', '.join(bad + [f'fault = {fault}'])})"))
    except MissingFMUError:
        raise
    except Exception as exc:  # noqa: BLE001 - an FMI error, or a binary that does not even load
        what = str(exc) if isinstance(exc, ImhydError) else f"{type(exc).__name__}: {exc}"
        report.problems.append(Problem("quasi-static", "", f"quasi-static run failed at t = {t:.3f} s: {what}"))
        return
    if len(report.problems) == problems_before:
        pair = f"K_{opened_pair[0]} + K_{opened_pair[1]}"
        report.passed.append(f"quasi-static {name} (v_cmd = {v_test:g} m/s): {pair} open after "
                             f"{opened_at:.3f} s, currents within the valve maps, p_a = NaN -> safe output "
                             f"(currents 0, fault = 1), no error status")


# ----------------------------------------------------------------------------- closed loop
def _closed_loop(report: CheckReport, fmu: Path, source: str, fmu_dir: Path, stop_time: float) -> None:
    """``source``: the scenario name or .toml file (as :func:`cosim.runs.run` takes it)."""
    import contextlib
    import io

    import numpy as np

    from cosim.runs import run

    scenario = report.scenario
    try:
        with contextlib.redirect_stderr(io.StringIO()):  # its notes are the report's already
            r = run(source, controller=str(fmu), stop_time=stop_time, progress=False, fmu_dir=fmu_dir)
    except MissingFMUError:
        raise
    except Exception as exc:  # noqa: BLE001 - an FMI error, divergence, or a binary that does not load
        t = getattr(exc, "time", None)
        at = f" at t = {t:.3f} s" if t is not None else ""
        what = str(exc) if isinstance(exc, ImhydError) else f"{type(exc).__name__}: {exc}"
        report.problems.append(Problem("closed-loop", "", f"closed loop {scenario}, {stop_time:g} s: failed{at}: "
                                                          f"{what}"))
        return
    res = r.result
    time = np.asarray(res.time)
    x = np.asarray(res["load.x"])
    v_cmd = np.asarray(res["duty.v_cmd"])
    wanted = float(np.sum(0.5 * (v_cmd[1:] + v_cmd[:-1]) * np.diff(time)))  # commanded travel
    moved = float(x[-1] - x[0])
    before = len(report.problems)
    if time[-1] < stop_time - 1e-9:
        report.problems.append(Problem("closed-loop", "", f"closed loop {scenario}: ended at t = {time[-1]:.3f} s, "
                                                          f"before {stop_time:g} s ({res.note or 'no reason'})"))
    faults = int(np.count_nonzero(np.asarray(res["controller.fault"]) != 0))
    if faults:
        report.problems.append(Problem("closed-loop-fault", "fault", f"closed loop {scenario}: fault = 1 in "
                                                                     f"{faults} recorded steps with good "
                                                                     f"measurements"))
    if wanted != 0.0 and not (moved * wanted > 0.0 and abs(moved) >= MIN_TRAVEL * abs(wanted)):
        report.problems.append(Problem("closed-loop-motion", "load.x",
                                       f"closed loop {scenario}: the piston moved {moved:+.4f} m in {stop_time:g} s, "
                                       f"v_cmd asked for {wanted:+.4f} m (at least {MIN_TRAVEL:.0%} of it, "
                                       f"the same way)"))
    if len(report.problems) == before:
        report.passed.append(f"closed loop {scenario}, {stop_time:g} s: finished, piston {x[0]:.3f} -> {x[-1]:.3f} m "
                             f"(v_cmd asked for {wanted:+.3f} m)")


# ----------------------------------------------------------------------------- the check
def check_controller(fmu, scenario: str = "crowd_air", fmu_dir: Path | str = DEFAULT_FMU_DIR, *,
                     closed_loop_time: float = CLOSED_LOOP_TIME, timeout: float = 300.0) -> CheckReport:
    """Run every check on ``fmu``; the report's problems are empty when it is usable.

    Raises MissingFMUError (the FMU or a plant FMU missing) and InputError (unknown scenario).
    """
    from cosim.scenarios import scenario as get_scenario

    fmu = Path(fmu)
    sc = get_scenario(scenario)
    report = CheckReport(fmu, sc.name)
    md, _, fatal = inspect_fmu(fmu)
    if fatal:
        report.problems += fatal
        return report
    report.passed.append(f"FMI 2.0 co-simulation FMU {md.coSimulation.modelIdentifier!r} with a binary for "
                         f"this platform")
    # fmpy's own validation
    from fmpy.validation import validate_fmu

    try:
        found = list(validate_fmu(str(fmu)))
    except Exception as exc:  # noqa: BLE001 - fmpy may fail on odd files
        found = [f"{type(exc).__name__}: {exc}"]
    if found:
        report.problems += [Problem("fmpy-validation", "", f"fmpy validation: {msg}") for msg in found]
    else:
        report.passed.append("fmpy validation (schema, variable names, model structure, start values, units)")
    # the contract
    contract = check_contract(fmu)
    report.problems += contract
    if contract:
        report.skipped.append("smoke runs: the FMU violates the controller contract")
        return report
    params, notes = controller_parameters(fmu, {"machine": sc.machine})
    report.notes += notes
    declared = {v.name for v in md.modelVariables if v.causality == "parameter"}
    absent = [p for p in PARAMETERS if p not in declared]
    report.passed.append(f"controller contract v{CONTRACT_VERSION}" +
                         (f" (optional parameters absent: {', '.join(absent)})" if absent else ""))
    # smoke runs, in a child process: a candidate that crashes or hangs there is a finding, not our end
    _smoke_isolated(report, fmu, params, scenario, Path(fmu_dir), min(closed_loop_time, sc.stop_time), timeout)
    return report


def _smoke(report: CheckReport, fmu: Path, params: dict, scenario: str, fmu_dir: Path, stop_time: float) -> None:
    from cosim.scenarios import scenario as get_scenario
    from models.dutycycle import DutyCycle
    from models.machines import load_machine

    sc = get_scenario(scenario)
    machine = load_machine(sc.machine)
    duty = DutyCycle.from_text(sc.table)
    v_test = max(duty.v_cmd, key=abs)
    if v_test == 0.0:
        report.skipped.append(f"quasi-static run: scenario {sc.name} never commands a velocity")
    else:
        _quasi_static(report, fmu, params, machine, float(v_test))
    _closed_loop(report, fmu, scenario, fmu_dir, stop_time)


def _smoke_isolated(report: CheckReport, fmu: Path, params: dict, scenario: str, fmu_dir: Path,
                    stop_time: float, timeout: float) -> None:
    import json
    import shutil
    import tempfile

    from cosim.gate.isolate import run_child, signal_name

    base = Path(tempfile.mkdtemp(prefix="imhyd-check-"))
    try:
        spec = base / "spec.json"
        spec.write_text(json.dumps({"fmu": str(fmu), "params": params, "scenario": scenario,
                                    "fmu_dir": str(fmu_dir), "stop_time": stop_time, "scenario_name": report.scenario}))
        (base / "tmp").mkdir()
        rc, timed_out = run_child("cosim.gate.check", spec, base / "tmp", base / "log", timeout)
        if timed_out:
            report.problems.append(Problem("smoke-hang", "", f"smoke runs: no answer for {timeout:g} s "
                                                             f"(the controller hangs)"))
            return
        out = base / "result.json"
        if rc < 0 or not out.is_file():
            why = f"crashed with {signal_name(rc)}" if rc < 0 else f"ended with exit code {rc}"
            report.problems.append(Problem("smoke-crash", "", f"smoke runs: the controller FMU {why}"))
            return
        res = json.loads(out.read_text())
        if res.get("missing"):
            raise MissingFMUError(res["missing"])
        report.passed += res["passed"]
        report.skipped += res["skipped"]
        report.problems += [Problem(**p) for p in res["problems"]]
    finally:
        shutil.rmtree(base, ignore_errors=True)


def _smoke_child(spec_path: str) -> int:
    import dataclasses
    import json

    spec = json.loads(Path(spec_path).read_text())
    rep = CheckReport(Path(spec["fmu"]), spec["scenario_name"])
    missing = None
    try:
        _smoke(rep, Path(spec["fmu"]), spec["params"], spec["scenario"], Path(spec["fmu_dir"]), spec["stop_time"])
    except MissingFMUError as exc:  # a plant FMU of ours is missing: exit 3 in the parent
        missing = str(exc)
    except Exception as exc:  # noqa: BLE001 - reported
        rep.problems.append(Problem("smoke", "", f"smoke runs: {type(exc).__name__}: {exc}"))
    Path(spec_path).with_name("result.json").write_text(json.dumps(
        {"passed": rep.passed, "skipped": rep.skipped, "missing": missing,
         "problems": [dataclasses.asdict(p) for p in rep.problems]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(_smoke_child(sys.argv[1]))


def cmd_check_controller(args) -> int:
    """The command: print the report (problems on stdout, notes on stderr); exit 0 or 4."""
    report = check_controller(args.fmu, args.scenario, Path(args.fmu_dir))
    for note in report.notes:
        print(f"note: {note}", file=sys.stderr)
    for line in report.lines():
        print(line)
    return report.exit_code
