"""The family test: seeded plausible machines x shipped controllers x two loads, through the FMUs.

    python -m cosim family [--n 50] [--seed 0] [--controller KIND ...] [--workers 2] --out DIR

The machines come from :mod:`models.machines.family`; every (machine, controller, load) runs the
standard duty cycle (:func:`duty_cycle`) through the plant FMUs (``cosim.runs.run``, a
scenario with the machine file, hold start, the impedance coupling at :data:`STEP`: :func:`run_cycle`) and is
judged by the checks of :func:`evaluate` (docs/family.md states each rule).  The runs go to
worker processes (:func:`cosim.gate.isolate.run_child`, the comparison gate's process
machinery: one process per chunk of machines, in its own temporary folder, killed after a
wall-clock limit), on a pool of ``workers`` threads as the gate's.

No physics here: capabilities, anti-cavitation limits and the energy bookkeeping are
:mod:`models.machines.family`'s; this module only builds the cycle, reads the signals and
applies the thresholds.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import sys
import tempfile
import time as _time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.errors import EXIT_OK, EXIT_REGRESSION, EXIT_UNUSABLE, InputError

__all__ = ["Cycle", "duty_cycle", "scenario_for", "evaluate", "steady_error", "overshoot", "ac_power_ratio",
           "cavitation_outside", "run_cycle", "run_family", "Family", "LOADS", "CHECKS", "STEP", "cmd_family"]

# ----------------------------------------------------------------------------- the duty cycle
#: timing of the standard cycle [s]: rest, ramp, hold, reversal (through zero), hold, ramp, rest
T_REST, T_RAMP, T_HOLD, T_REST_END = 0.05, 0.15, 0.7, 0.1
#: communication step [s] with the impedance coupling (docs/architecture.md: crowd_air 0.03 % off
#: the 0.1 ms reference over the stroke at 2 ms; the family's verdicts at 5 ms are the same but for
#: one or two runs per controller, docs/family.md)
STEP = 0.002
#: the command: this fraction of PE's capability against the load (eq. 6.19-6.31), capped at
#: PE's flow limit (the speed at which the pump still fills the head chamber)
V_FRACTION = 0.6
#: the loads, as a fraction of PE's force capability F_PE = p_max A_a - p_crack A_b (eq. 6.48);
#: + opposes extension.  0.2 stays below PR's force capability for every family machine
#: (F_PR / F_PE >= 0.27 at R = 3, p_max = 10 MPa), so both directions can move either load.
LOADS = {"opposing": 0.2, "assisting": -0.2}
#: piston position of the hold start, as a fraction of the stroke
X0_FRACTION = 0.3

# thresholds (docs/family.md)
STEADY_TOL = 0.05  #: |mean v - expected| <= 5 % of expected, last half of each hold
OVERSHOOT_MAX = 0.15  #: peak speed <= 1.15 x expected, from the ramp's start to the hold's end
AC_MAX = 0.05 ** 2  #: AC power / mean square of v in the last half of each hold (5 % RMS ripple)
CAV_ALLOWED = 0.01  #: [s] cavitation outside where the mode must cavitate
ENERGY_MAX = 0.005  #: |residual| / largest energy flow

CHECKS = ("run", "steady", "overshoot", "oscillation", "cavitation", "energy")


def record_extra() -> list[str]:
    """What a family run records beyond the scenario's default record: the flows of the
    reconstructed energy balance and the Actuator's energy accumulators
    (models.machines.family.ACCUMULATORS, so the energy check never falls back for want of one)."""
    from models.machines.family import ACCUMULATORS

    return ["actuator.Q_r", "actuator.Q_pump"] + [f"actuator.{k}" for k in ACCUMULATORS[2:]]


@dataclass(frozen=True)
class Cycle:
    """The standard duty cycle of one machine and load."""

    F: float  #: [N] constant external load (+ opposes extension)
    v: float  #: [m/s] commanded speed magnitude, both directions
    x0: float  #: [m] hold start position
    times: tuple[float, ...]  #: breakpoints of the table
    speeds: tuple[float, ...]

    @property
    def table(self) -> str:
        return "; ".join(f"{t:.6g} {v:.6g} {self.F:.6g}" for t, v in zip(self.times, self.speeds))

    @property
    def stop_time(self) -> float:
        return self.times[-1]

    def holds(self) -> list[tuple[int, float, float, float]]:
        """(direction, start of the command's move, hold start, hold end) of each phase."""
        t = self.times
        return [(1, t[1], t[2], t[3]), (-1, 0.5 * (t[3] + t[4]), t[4], t[5])]


def duty_cycle(machine, load: str) -> Cycle:
    """Ramp to V_FRACTION of PE's capability against the load, hold, reverse to the same speed,
    hold, stop; the load F = LOADS[load] x F_PE throughout (module constants)."""
    from models.machines.family import mode_capability
    from models.modes.capability import max_force, max_speed
    from models.modes.core import Mode

    if load not in LOADS:
        raise InputError(f"load must be one of {sorted(LOADS)}, got {load!r}")
    cyl, pump, p_r = machine.cylinder, machine.pump, machine.return_line.p_crack
    F = LOADS[load] * max_force(Mode.PE, A_a=cyl.A_a, A_b=cyl.A_b, p_s=pump.p_max, p_r=p_r)
    v_pe = min(mode_capability(machine, Mode.PE, 1, F), max_speed(Mode.PE, A_a=cyl.A_a, A_b=cyl.A_b,
                                                                     Q_max=pump.q_max))
    v = V_FRACTION * v_pe
    t = [0.0, T_REST]
    t += [t[-1] + T_RAMP, t[-1] + T_RAMP + T_HOLD]
    t += [t[-1] + 2 * T_RAMP, t[-1] + 2 * T_RAMP + T_HOLD]
    t += [t[-1] + T_RAMP, t[-1] + T_RAMP + T_REST_END]
    speeds = (0.0, 0.0, v, v, -v, -v, 0.0, 0.0)
    return Cycle(F, v, X0_FRACTION * cyl.stroke, tuple(t), speeds)


def scenario_for(machine_file: str, cycle: Cycle, name: str = "family"):
    """The :class:`cosim.scenarios.Scenario` of one cycle (rigid load, hold start at x0)."""
    from cosim.scenarios import Scenario

    return Scenario(name, f"family test: {name}", str(machine_file), "rigid", cycle.table, cycle.stop_time,
                    "pe", STEP, {}, {"x0": cycle.x0}, {"x0": cycle.x0, "hold": True})


def scenario_toml(sc) -> str:
    """The scenario file of ``sc`` (cosim/scenarios.py keys), for rerunning a failure."""
    q = json.dumps
    return (f"name = {q(sc.name)}\ndescription = {q(sc.description)}\nmachine = {q(sc.machine)}\n"
            f"load = \"rigid\"\ntable = {q(sc.table)}\nstop_time = {sc.stop_time!r}\nstep_size = {sc.step_size!r}\n"
            f"controller = {q(sc.controller)}\n\n[actuator_params]\nx0 = {sc.actuator_params['x0']!r}\n\n"
            f"[load_params]\nx0 = {sc.load_params['x0']!r}\nhold = true\n")


# ----------------------------------------------------------------------------- the checks (signals only)
def steady_error(v, v_expected: float) -> float:
    """Relative error of the mean of ``v`` against ``v_expected`` (> 0)."""
    return abs(float(np.mean(v)) - v_expected) / v_expected


def overshoot(v, v_expected: float) -> float:
    """(peak of ``v`` - ``v_expected``) / ``v_expected``, ``v`` in the direction of motion."""
    return (float(np.max(v)) - v_expected) / v_expected


def ac_power_ratio(v, v_ref: float = 0.0) -> tuple[float, float]:
    """(AC power / max(mean square, ``v_ref``^2), dominant frequency in samples^-1) of ``v``
    from its one-sided spectrum: the power of every bin but DC over the power of all
    (Parseval: the variance over the mean square).  ``v_ref`` (the expected speed) keeps a
    piston that hardly moves from dividing its noise by almost nothing."""
    v = np.asarray(v, float)
    n = len(v)
    if n < 4:
        return 0.0, 0.0
    spec = np.abs(np.fft.rfft(v)) ** 2
    w = np.full(len(spec), 2.0)
    w[0] = 1.0
    if n % 2 == 0:
        w[-1] = 1.0
    p = w * spec
    total = max(float(np.sum(p)), n * n * v_ref * v_ref)
    if total <= 0.0:
        return 0.0, 0.0
    k = int(np.argmax(p[1:])) + 1
    return float(np.sum(p[1:]) / total), k / n


def cavitation_outside(t, flag, permitted) -> float:
    """Time [s] the plant's cavitation flag is set where it is not ``permitted`` (the flag holds
    over the step that follows a sample).  A cavitation that reaches a permitted sample stays
    permitted until the flag clears: the void it formed is refilled, or collapsed by the next
    motion, only afterwards, and the chamber sits at the vapour floor until then (an overrun of
    the spool valve, which has no anti-cavitation function, leaves a void that the reversal
    collapses)."""
    t, flag, permitted = np.asarray(t, float), np.asarray(flag) != 0, np.asarray(permitted, bool)
    if len(t) < 2:
        return 0.0
    ok = permitted & flag
    for i in range(1, len(t)):  # carry the permission along each cavitating episode
        if flag[i] and ok[i - 1]:
            ok[i] = True
    bad = flag[:-1] & ~ok[:-1]
    return float(np.sum(np.diff(t)[bad]))


def _check(passed: bool, value: float, limit: float, detail: str) -> dict:
    return {"passed": bool(passed), "value": float(value), "limit": float(limit), "detail": detail}


def _majority(a) -> int:
    vals, counts = np.unique(np.asarray(a, int), return_counts=True)
    return int(vals[np.argmax(counts)])


def evaluate(machine, cycle: Cycle, t, d: dict) -> dict[str, dict]:
    """The checks of one run (``d``: recorded signals by name).  Each: passed, value, limit, detail."""
    from models.machines.family import (ACCUMULATORS, accumulated_energy_balance, cavitation_speed, expected_speed,
                                        published_energy_balance)
    from models.modes.core import Mode

    t = np.asarray(t, float)
    v = np.asarray(d["load.v"], float)
    mode = np.asarray(d["controller.mode"], int)
    v_cmd = np.asarray(d["duty.v_cmd"], float)
    out: dict[str, dict] = {"run": _check(True, t[-1], cycle.stop_time, "finished")}
    steady, over, osc = [], [], []
    for D, t_move, t1, t2 in cycle.holds():
        name = "extension" if D > 0 else "retraction"
        win = (t >= 0.5 * (t1 + t2)) & (t <= t2)
        m = _majority(mode[win])
        F_res = D * cycle.F
        v_exp, why = expected_speed(machine, m, D, F_res, cycle.v)
        ref = v_exp if v_exp > 0.0 else cycle.v
        label = f"{name} in {Mode(m).name}"
        if v_exp > 0.0:
            e = steady_error(D * v[win], v_exp)
        else:  # the mode cannot move the load: it must stand still
            e = abs(float(np.mean(v[win]))) / cycle.v
        steady.append((e, f"{label}: mean {D * float(np.mean(v[win])):.4g} m/s, expected {v_exp:.4g} m/s ({why})"))
        ow = (t >= t_move) & (t <= t2)
        o = overshoot(D * v[ow], ref)
        over.append((o, f"{label}: peak {float(np.max(D * v[ow])):.4g} m/s on {ref:.4g} m/s"))
        r, f = ac_power_ratio(v[win], ref)
        dt = float(np.median(np.diff(t)))
        osc.append((r, f"{label}: AC power {100 * r:.3g} % of the mean square, dominant {f / dt:.3g} Hz"))
    for key, items, lim in (("steady", steady, STEADY_TOL), ("overshoot", over, OVERSHOOT_MAX),
                            ("oscillation", osc, AC_MAX)):
        worst = max(items, key=lambda it: it[0])
        out[key] = _check(worst[0] <= lim, worst[0], lim, worst[1])
    # cavitation: permitted at the samples where the mode in use must cavitate at the commanded speed
    limits = {}
    permitted = np.zeros(len(t), bool)
    for i in range(len(t)):
        D = 1 if v_cmd[i] > 0 else -1 if v_cmd[i] < 0 else 0
        if D == 0:
            continue
        key = (int(mode[i]), D)
        if key not in limits:
            limits[key] = cavitation_speed(machine, key[0], D, D * cycle.F)
        permitted[i] = D * cycle.F < 0.0 and abs(v_cmd[i]) > limits[key]
    cav = np.asarray(d["actuator.cavitation"])
    tc = cavitation_outside(t, cav, permitted)
    t_perm = float(np.sum(np.diff(t)[permitted[:-1]])) if len(t) > 1 else 0.0
    out["cavitation"] = _check(tc <= CAV_ALLOWED, tc, CAV_ALLOWED,
                               f"{tc * 1e3:.4g} ms at the vapour floor outside the mode's must-cavitate "
                               f"time ({t_perm * 1e3:.4g} ms)")
    if all(f"actuator.{k}" in d for k in ACCUMULATORS):  # the Actuator FMU publishes its accumulators
        eb = accumulated_energy_balance(**{k: d[f"actuator.{k}"] for k in ACCUMULATORS})
    else:  # an actuator that does not: the balance reconstructed from its pressures and flows
        eb = published_energy_balance(machine, t, p_a=d["actuator.p_a"], p_b=d["actuator.p_b"],
                                      p_s=d["actuator.p_s"], p_r=d["actuator.p_r"], x=d["load.x"], v=v,
                                      Q_pump=d["actuator.Q_pump"], Q_s=d["actuator.Q_s"], Q_r=d["actuator.Q_r"],
                                      E_pump=d["actuator.E_pump"], E_throttle=d["actuator.E_throttle"])
    r = abs(eb["rel_residual"])
    out["energy"] = _check(r <= ENERGY_MAX, r, ENERGY_MAX,
                           f"residual {eb['residual']:.4g} J of {eb['scale']:.4g} J (E_pump {eb['E_pump']:.4g} J)")
    return out


# ----------------------------------------------------------------------------- one worker process
def run_cycle(sc, controller: str, fmu_dir):
    """One family run of scenario ``sc`` (:func:`scenario_for`): the impedance coupling (the
    actuator integrates the piston with the load's mass, so an end-cap impact or a runaway is
    resolved inside its implicit step, not by the coupling; with the interface-Jacobian coupling
    the family's pcls runaway into the cap ended as a diverged run), what :func:`evaluate` reads
    recorded.  The ``cosim.runs.Run``."""
    from cosim.runs import run
    from cosim.scenarios import default_record

    return run(sc, controller=controller, progress=False, impedance=True, fmu_dir=fmu_dir,
               record=default_record(sc) + record_extra())


def _run_case(fm, mfile: Path, controller: str, load: str, fmu_dir: str) -> dict:
    from models.machines.family import to_machine

    machine = to_machine(fm)
    cycle = duty_cycle(machine, load)
    sc = scenario_for(str(mfile), cycle, f"{fm.name}_{load}")
    rec = {"machine": fm.name, "index": fm.index, "controller": controller, "load": load,
           "F": cycle.F, "v_cmd": cycle.v}
    t0 = _time.perf_counter()
    try:
        r = run_cycle(sc, controller, fmu_dir)
        rec["checks"] = evaluate(machine, cycle, r.result.time, r.result.data)
        rec["status"] = "ok"
        rec["E_pump"] = float(r.metrics.get("E_pump", math.nan))
    except Exception as exc:  # noqa: BLE001 - a failed run is a failed check, reported
        from cosim.errors import ImhydError

        t = getattr(exc, "time", None)
        at = f" at t = {t:.4g} s" if t is not None else ""
        msg = str(exc) if isinstance(exc, ImhydError) else f"{type(exc).__name__}: {exc}"
        rec["status"] = "unusable"
        rec["checks"] = {"run": _check(False, t if t is not None else math.nan, cycle.stop_time, f"failed{at}: {msg}")}
    rec["wall"] = _time.perf_counter() - t0
    return rec


def worker(spec_path: str) -> int:
    """``python -m cosim.family SPEC.json``: run every case of the spec's machines, write result.json."""
    import contextlib
    import io

    from models.machines.family import generate_one, write_machine

    spec = json.loads(Path(spec_path).read_text())
    out = []
    for idx in spec["machines"]:
        fm = generate_one(spec["seed"], idx)
        mfile = write_machine(fm, Path(spec["machine_dir"]) / f"{fm.name}.toml")
        for c in spec["controllers"]:
            for load in LOADS:
                with contextlib.redirect_stderr(io.StringIO()):
                    out.append(_run_case(fm, mfile, c, load, spec["fmu_dir"]))
    res = Path(spec_path).with_name("result.json")
    tmp = res.with_name("result.json.tmp")
    tmp.write_text(json.dumps(out))
    os.replace(tmp, res)
    return 0


# ----------------------------------------------------------------------------- the parent
@dataclass
class Family:
    n: int
    seed: int
    controllers: list[str]
    cases: list[dict] = field(default_factory=list)
    wall_time: float = 0.0
    workers: int = 1

    @property
    def failed(self) -> list[dict]:
        return [c for c in self.cases if not all(ch["passed"] for ch in c["checks"].values())]

    @property
    def exit_code(self) -> int:
        if any(c["status"] != "ok" for c in self.cases):
            return EXIT_UNUSABLE
        return EXIT_REGRESSION if self.failed else EXIT_OK

    def rates(self) -> dict[str, dict]:
        """Per controller: cases, passed, pass rate, failures per check, the worst case."""
        out = {}
        for c in self.controllers:
            mine = [r for r in self.cases if r["controller"] == c]
            ok = [r for r in mine if all(ch["passed"] for ch in r["checks"].values())]
            per = {k: sum(1 for r in mine if k in r["checks"] and not r["checks"][k]["passed"]) for k in CHECKS}
            worst, score = None, -math.inf
            for r in mine:
                for k, ch in r["checks"].items():
                    s = math.inf if k == "run" and not ch["passed"] else (
                        ch["value"] / ch["limit"] if ch["limit"] else 0.0)
                    if not ch["passed"] and s > score:
                        worst, score = (r, k), s
            out[c] = {"cases": len(mine), "passed": len(ok), "rate": len(ok) / len(mine) if mine else math.nan,
                      "failures": per, "worst": None if worst is None else
                      {"machine": worst[0]["machine"], "load": worst[0]["load"], "check": worst[1],
                       **worst[0]["checks"][worst[1]]}}
        return out

    def table(self) -> str:
        rates = self.rates()
        lines = [f"family test: {self.n} machines (seed {self.seed}) x {len(self.controllers)} controllers x "
                 f"{len(LOADS)} loads = {len(self.cases)} runs, {self.wall_time:.0f} s on {self.workers} workers", "",
                 "| controller | pass rate | " + " | ".join(CHECKS) + " | worst case |",
                 "|---|---|" + "---|" * len(CHECKS) + "---|"]
        for c, r in rates.items():
            w = r["worst"]
            wc = "-" if w is None else (f"{w['machine']} {w['load']}: {w['check']} "
                                        f"({_fmt(w['value'])} vs {_fmt(w['limit'])}; {w['detail'][:90]})")
            lines.append(f"| {c} | {r['passed']}/{r['cases']} ({100 * r['rate']:.0f} %) | "
                         + " | ".join(str(r["failures"][k]) for k in CHECKS) + f" | {wc} |")
        lines.append("")
        lines.append("columns per check: runs failing it; worst case: the largest value/limit of a failed check")
        return "\n".join(lines)


def _fmt(x: float) -> str:
    return f"{x:.3g}" if isinstance(x, (int, float)) and math.isfinite(x) else str(x)


def _chunks(n: int, workers: int) -> list[list[int]]:
    size = max(1, math.ceil(n / (4 * workers)))
    return [list(range(i, min(n, i + size))) for i in range(0, n, size)]


def run_family(n: int = 50, seed: int = 0, controllers: list[str] | None = None, *, workers: int | None = None,
               out: Path | None = None, fmu_dir: Path | None = None, timeout_per_machine: float = 120.0,
               progress=None) -> Family:
    """Generate ``n`` machines of ``seed`` and run every case in worker processes.  ``out``: the
    folder that receives machines/ (one file per machine) and, for each failing case,
    failures/<case>/ (machine.toml, scenario.toml, rerun.sh); written by :func:`write_family`."""
    from cosim.execution import DEFAULT_FMU_DIR
    from cosim.gate.isolate import run_child, signal_name
    from cosim.scenarios import CONTROLLER_FMUS, SHIPPED_CONTROLLERS
    from models.machines.family import generate

    controllers = list(controllers or SHIPPED_CONTROLLERS)  # each shipped controller FMU once (no aliases)
    bad = [c for c in controllers if c not in CONTROLLER_FMUS]
    if bad:
        raise InputError(f"--controller must be shipped kinds {sorted(CONTROLLER_FMUS)}, got {bad}")
    workers = max(1, int(workers or os.cpu_count() or 1))
    fmu_dir = Path(fmu_dir or DEFAULT_FMU_DIR)
    from cosim.errors import MissingFMUError  # a missing FMU: exit 3 before any run

    need = ["Actuator", "RigidMass", "DutyCycle"] + [CONTROLLER_FMUS[c] for c in controllers]
    missing = [str(fmu_dir / f"{k}.fmu") for k in need if not (fmu_dir / f"{k}.fmu").is_file()]
    if missing:
        raise MissingFMUError(f"FMU file(s) missing: {missing} (build them: python build_fmu.py)")
    generate(n, seed)  # a bad n or seed fails here; the workers regenerate their machines
    fam = Family(n, seed, controllers, workers=workers)
    base = Path(tempfile.mkdtemp(prefix="imhyd-family-"))
    machine_dir = Path(out) / "machines" if out is not None else base / "machines"
    machine_dir.mkdir(parents=True, exist_ok=True)
    t0 = _time.perf_counter()
    try:
        chunks = _chunks(n, workers)

        def one(k: int, idx: list[int]) -> list[dict]:
            work = base / f"chunk{k}"
            (work / "tmp").mkdir(parents=True)
            spec = work / "spec.json"
            spec.write_text(json.dumps({"seed": seed, "machines": idx, "controllers": controllers,
                                        "fmu_dir": str(fmu_dir), "machine_dir": str(machine_dir)}))
            rc, timed_out = run_child("cosim.family", spec, work / "tmp", work / "log",
                                      timeout_per_machine * len(idx))
            res = work / "result.json"
            if rc == 0 and not timed_out and res.is_file():
                return json.loads(res.read_text())
            why = (f"no answer for {timeout_per_machine * len(idx):g} s" if timed_out else
                   f"crashed with {signal_name(rc)}" if rc < 0 else f"ended with exit code {rc}")
            tail = (work / "log").read_bytes()[-400:].decode("utf-8", "replace").strip().splitlines()
            return [{"machine": f"family_s{seed}_m{i:03d}", "index": i, "controller": c, "load": ld,
                     "status": "unusable", "checks": {"run": _check(False, math.nan, math.nan, f"worker {why}"
                                                                     + (f": {tail[-1]}" if tail else ""))}}
                    for i in idx for c in controllers for ld in LOADS]

        done = 0
        with ThreadPoolExecutor(max_workers=workers) as pool:
            futs = {pool.submit(one, k, idx): idx for k, idx in enumerate(chunks)}
            for f in as_completed(futs):
                fam.cases += f.result()
                done += len(futs[f])
                if progress is not None:
                    progress(done, n, fam)
    finally:
        shutil.rmtree(base, ignore_errors=True)
    fam.cases.sort(key=lambda r: (r["index"], controllers.index(r["controller"]), list(LOADS).index(r["load"])))
    fam.wall_time = _time.perf_counter() - t0
    return fam


def rerun_command(case_dir: Path, controller: str, out: str) -> str:
    return (f"python -m cosim run {case_dir / 'scenario.toml'} --controller {controller} "
            f"--interface-impedance --out {out}")


def write_family(fam: Family, folder: Path, final: Path | None = None) -> None:
    """results.json, summary.md and failures/<case>/ (machine.toml, scenario.toml, rerun.sh) into
    ``folder`` (machines/ is there already: the workers wrote it); the rerun commands name
    ``final`` (default ``folder``), where the folder will be when it is complete."""
    from models.machines.family import generate_one, to_machine, write_machine

    folder = Path(folder)
    (folder / "summary.md").write_text(fam.table() + "\n")
    for r in fam.failed:
        case = f"{r['machine']}_{r['controller']}_{r['load']}"
        cdir = folder / "failures" / case
        cdir.mkdir(parents=True, exist_ok=True)
        fm = generate_one(fam.seed, r["index"])
        mfile = write_machine(fm, cdir / "machine.toml")
        sc = scenario_for("machine.toml", duty_cycle(to_machine(fm), r["load"]), case)
        (cdir / "scenario.toml").write_text(scenario_toml(sc))
        cmd = rerun_command(Path(final or folder) / "failures" / case, r["controller"], f"results/{case}")
        (cdir / "rerun.sh").write_text(f"#!/bin/sh\n# {', '.join(k for k, c in r['checks'].items() if not c['passed'])}"
                                       f" failed; machine file {mfile.name} beside it\n{cmd}\n")
        r["rerun"] = cmd
    from cosim.results import _jsonable

    (folder / "results.json").write_text(json.dumps(_jsonable({
        "n": fam.n, "seed": fam.seed, "controllers": fam.controllers, "loads": LOADS, "step": STEP,
        "wall_time": fam.wall_time, "rates": fam.rates(), "cases": fam.cases}), indent=1, default=str))


def cmd_family(args) -> int:
    """``python -m cosim family``: the table on stdout, progress on stderr, the folder in --out."""
    from cosim.results import check_target, new_folder, replace_folder

    if args.n < 1:
        raise InputError(f"--n must be >= 1, got {args.n}")
    if args.seed < 0:
        raise InputError(f"--seed must be >= 0, got {args.seed}")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    out = Path(args.out)
    check_target(out, force=args.force)

    def progress(done, total, fam):
        if not args.quiet:
            bad = len(fam.failed)
            print(f"[{done}/{total} machines] {len(fam.cases)} runs, {bad} failing", file=sys.stderr, flush=True)

    tmp = new_folder(out)
    try:
        fam = run_family(args.n, args.seed, args.controller, workers=args.workers, out=tmp,
                         fmu_dir=Path(args.fmu_dir), progress=progress)
        write_family(fam, tmp, final=out)
        replaced = replace_folder(tmp, out, force=args.force)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    print(fam.table())
    for r in fam.failed[:10]:
        print(f"rerun: {r['rerun']}")
    if len(fam.failed) > 10:
        print(f"... {len(fam.failed) - 10} more failing runs: {out}/failures/*/rerun.sh")
    print(f"results in {out}/results.json, summary.md" + (", failures/" if fam.failed else "")
          + ("; the earlier result there was replaced" if replaced else ""))
    return fam.exit_code


if __name__ == "__main__":
    raise SystemExit(worker(sys.argv[1]))
