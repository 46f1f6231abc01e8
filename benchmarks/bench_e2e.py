"""End to end through the FMUs: crowd_air, boom_switch and the two-actuator system (cosim.multi),
each as its user runs it, against baselines measured in the same run.

Per system (warm: the process's pool holds the extracted FMUs and reset instances, the numba
cache is warm; one run first, then ``--rounds`` timed rounds, minimum and median):

  run          the whole call a user makes (cosim.runs.run(name); cosim.multi.run(system)):
               wall per simulated second, times real time, against the target of the speed issue;
  phases       where the wall goes: outside simulate() (scenario -> system, metrics), load (check,
               pool look-up, instantiate or reuse, setup, parameters, routes), initialize (the
               FMUs' build()), setup (compiled steps, observers' start), the first step, the
               stepping (us per communication step), the end (result, terminate);
  FMI calls    per communication step, by function (a separate counting run: every call the
               compiled code makes);
  per-route    the same run stepped the earlier way, every route reading its own source
               (GaussSeidel(buffered=False)): the same results, more calls (--no-compare skips);
  direct       the FMUs' own Python classes stepped in-process in the same order, at the same
               rates, with the same connections and the same conversions, but without FMI (no
               ctypes, no pythonfmu C++, no master, no recording): the physics of models/ plus
               fmu_src's thin step; its final outputs are compared with the FMU run (bit-identical);
  call floor   the fmpy low-level call floor of benchmarks/bench_master.py (a trivial FMU,
               fmi2SetReal + fmi2DoStep + fmi2GetReal on the FMU2Slave's ctypes functions), per
               call; times the calls per step it is the FMI floor of the system;
  alone        the Actuator and the Pump FMU each by itself (fmpy's ctypes functions): us per
               fmi2GetReal of its outputs, fmi2SetReal of its inputs, fmi2DoStep.

So: stepping = direct + FMI calls (about floor x calls) + the master's own cost.

Usage: python benchmarks/bench_e2e.py [--rounds 5] [--only crowd_air boom_switch two_actuators]
                                      [--no-compare] [--no-floor]
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import cosim.master  # noqa: E402,F401  (models and fmu_src from this tree, before any FMU is loaded)
from cosim import execution as _ex  # noqa: E402
from cosim.algorithms import GaussSeidel  # noqa: E402
from cosim.observers import Observer  # noqa: E402

#: times real time the speed issue asks for
TARGETS = {"crowd_air": 20.0, "boom_switch": 15.0, "two_actuators": 8.0}


# ----------------------------------------------------------------------------- the runs
def _run(name: str, **kw):
    """(RunResult, wall of the whole call) of the run a user makes."""
    t0 = time.perf_counter()
    if name == "two_actuators":
        from cosim import multi

        res = multi.run(multi.two_actuator_system(), **kw)[0] if not kw else _multi_sim(**kw)
    else:
        from cosim import runs

        res = runs.run(name, progress=False, **kw).result
    return res, time.perf_counter() - t0


def _multi_sim(**kw):
    from cosim import multi
    from cosim.master import simulate

    system = multi.two_actuator_system()
    res = simulate(system, multi.default_record(system), progress=False, **kw)
    multi.metrics(res)
    return res


def _system(name: str):
    """(System, recorded names) of a run."""
    if name == "two_actuators":
        from cosim import multi

        s = multi.two_actuator_system()
        return s, multi.default_record(s)
    from cosim.scenarios import build_system, default_record, scenario

    sc = scenario(name)
    return build_system(sc), default_record(sc)


class Phases(Observer):
    """Timestamps of the run's phases (with the Execution methods timed by :func:`timed`)."""

    def start(self, ex, t0: float) -> None:
        self.t_start = time.perf_counter()

    def step_done(self, t: float, k: int) -> None:
        if k == 1:
            self.t_first = time.perf_counter()
        self.k = k

    def finish(self, t: float) -> None:
        self.t_end = time.perf_counter()


_MARKS: dict[str, float] = {}


def timed():
    """Time Execution.load and Execution.initialize (for this benchmark process)."""
    for meth in ("load", "initialize"):
        orig = getattr(_ex.Execution, meth)
        if getattr(orig, "_timed", False):
            continue

        def wrapper(self, *a, _orig=orig, _m=meth, **kw):
            t0 = time.perf_counter()
            try:
                return _orig(self, *a, **kw)
            finally:
                _MARKS[_m] = time.perf_counter() - t0

        wrapper._timed = True
        setattr(_ex.Execution, meth, wrapper)


def one_round(name: str, **kw) -> dict:
    ph = Phases()
    res, wall = _run(name, observers=[ph], **kw)
    n = res.steps
    sim = res.time[-1]
    return {
        "wall": wall, "sim": sim, "steps": n,
        "outside": wall - res.wall_time,
        "load": _MARKS["load"], "initialize": _MARKS["initialize"],
        "setup": res.startup_time - _MARKS["load"] - _MARKS["initialize"],
        "first": ph.t_first - ph.t_start,
        "per_step": (ph.t_end - ph.t_first) / max(1, n - 1),
        "end": res.wall_time - (ph.t_end - ph.t_start) - res.startup_time,
    }


def count_calls(name: str, **kw) -> tuple[dict[str, float], int]:
    """FMI calls per communication step (after the first step), by function."""
    counts: dict[str, int] = {}
    plain, raw = _ex.FmuSlave.plain, _ex.FmuSlave.raw

    def count(fn, f):
        def counted(*args):
            counts[fn] = counts.get(fn, 0) + 1
            return f(*args)
        return counted

    class Snap(Observer):
        def step_done(self, t, k):
            if k == 1:
                self.at1 = dict(counts)

        def finish(self, t):
            self.at_end = dict(counts)

    snap = Snap()
    _ex.FmuSlave.plain = _ex.wrapping(plain, count)
    _ex.FmuSlave.raw = _ex.wrapping(raw, count)
    try:
        res, _ = _run(name, observers=[snap], **kw)
    finally:
        _ex.FmuSlave.plain, _ex.FmuSlave.raw = plain, raw
    n = res.steps - 1
    per = {fn: (snap.at_end.get(fn, 0) - snap.at1.get(fn, 0)) / n for fn in sorted(snap.at_end)}
    return per, res.steps


def per_route(name: str, rounds: int) -> list[float]:
    """Stepping us per step of the same run with every route reading its own source."""
    out = []
    for _ in range(rounds):
        r = one_round(name, scheme=GaussSeidel(buffered=False))
        out.append(r["per_step"])
    return out


# ----------------------------------------------------------------------------- direct (no FMI)
def direct(name: str) -> tuple[float, int, bool]:
    """(us per step, steps, final outputs equal to the FMU run's) of the system's FMU classes
    stepped in-process without FMI (module docstring)."""
    from cosim.execution import initialization_order
    from cosim.master import simulate
    from cosim.system.model import rate_of
    from fmu_src.registry import discover

    system, rec = _system(name)
    classes = {e.name: e.cls for e in discover()}
    conv = {"Real": float, "Integer": int, "Boolean": bool, "String": str}
    inst, types = {}, {}
    for c in system.components:
        cls = classes[Path(c.fmu).stem]
        fmu = cls(instance_name=c.name, resources=None)
        fmu.setup_experiment(0.0, system.stop_time)
        types[c.name] = {v.name: v.fmi_type() for v in cls.variables}
        for k, v in c.parameters.items():
            setattr(fmu, k, conv[types[c.name][k]](v))
        inst[c.name] = fmu
    into: dict[str, list] = {c.name: [] for c in system.components}
    for con in system.connections:
        into[con.dst_component].append((con.src_component, con.src_variable, con.dst_variable,
                                        conv[types[con.src_component][con.src_variable]], con))

    def move(name_):
        d = inst[name_]
        for s, sv, dv, f, con in into[name_]:
            val = f(getattr(inst[s], sv))
            setattr(d, dv, val if con.identity else float(con.factor) * val + float(con.offset))

    for fmu in inst.values():
        fmu.enter_initialization_mode()
    for _ in range(2):
        for c in system.components:
            move(c.name)
    exited = set()
    for n in initialization_order(system):
        for b in system.init_bindings:
            if b.dst_component == n:
                setattr(inst[n], b.dst_variable, getattr(inst[b.src_component], b.src_variable))
        d = inst[n]
        for s, sv, dv, f, con in into[n]:
            if s in exited:
                setattr(d, dv, f(getattr(inst[s], sv)))
        inst[n].exit_initialization_mode()
        exited.add(n)
    dt, t_end = system.step_size, system.stop_time
    rates = []
    for c in system.components:
        st = c.step
        if isinstance(st, str):
            st = float(c.parameters.get(st, getattr(inst[c.name], st)))
        rates.append(1 if st is None else (rate_of(float(st), dt) or 1))
    # the loop as straight-line code per component (what a hand-written Python loop would do), in
    # the master's Gauss-Seidel order (the sources, e.g. the duty cycle, last)
    from cosim.algorithms import stepping_order

    env, lines = {"min": min}, []
    for i in stepping_order([bool(into[c.name]) for c in system.components]):
        c = system.components[i]
        m = rates[i]
        body = []
        for s, sv, dv, f, con in into[c.name]:
            env[f"S_{s}"], env[f"f_{f.__name__}"] = inst[s], f
            val = f"f_{f.__name__}(S_{s}.{sv})"
            if not con.identity:
                val = f"{float(con.factor)!r} * {val} + {float(con.offset)!r}"
            body.append(f"D{i}.{dv} = {val}")
        env[f"D{i}"] = inst[c.name]
        h = "h" if m == 1 else f"min((k + {m}) * dt, t_end) - t"
        body.append(f"if not D{i}.do_step(t, {h}): raise RuntimeError({c.name!r})")
        if m == 1:
            lines += body
        else:
            lines.append(f"if k % {m} == 0:")
            lines += ["    " + b for b in body]
    # the master's times (cosim.master.simulate): t_k = k dt, the last step ends at t_end
    src = ("def loop(n, dt, t_end, h_last):\n    t = 0.0\n    for k in range(n):\n"
           "        h = dt if k < n - 1 else h_last\n")
    src += "".join(f"        {line}\n" for line in lines) + "        t = (k + 1) * dt if k < n - 1 else t_end\n"
    exec(compile(src, "<direct loop>", "exec"), env)  # noqa: S102
    n = max(1, math.ceil(t_end / dt - 1e-9))
    last = t_end - (n - 1) * dt
    t0 = time.perf_counter()
    env["loop"](n, dt, t_end, dt if abs(last - dt) <= 1e-9 * dt else last)
    wall = time.perf_counter() - t0
    last = {r: getattr(inst[r.split(".", 1)[0]], r.split(".", 1)[1]) for r in rec}
    ref = simulate(system, rec, progress=False)
    same = all(float(last[r]) == float(ref[r][-1]) or (math.isnan(float(last[r])) and math.isnan(float(ref[r][-1])))
               for r in rec)
    return 1e6 * wall / n, n, same


def call_floor(rounds: int) -> float:
    """us per FMI call of bench_master's fmpy floor (set + doStep + get on a trivial FMU) / 3."""
    import bench_master

    with tempfile.TemporaryDirectory(prefix="imhyd-bench-e2e-") as tmp:
        fmu = bench_master.build_trivial(Path(tmp))
        floor = bench_master.Floor(fmu, 4, Path(tmp))
        best = min(floor.run(2000) for _ in range(rounds))
        floor.close()
    return 1e6 * best / 3


#: per FMU timed alone: its inputs' values (the rest at their start values) and the step's change
#: of one input (a new value every doStep, as in a run: the Pump FMU's drawn flow), or None
FMU_ALONE = {
    "Actuator": ({"i_sa": 1.0, "i_bt": 1.2, "p_s_cmd": 12e6}, None),
    "Pump": ({"p_s_cmd_1": 6e6, "Q_s_1": 2e-4, "p_s_cmd_2": 15e6, "Q_s_2": 5e-4}, "Q_s_2"),
}


def fmu_calls(name: str, n: int = 20000, rounds: int = 5) -> dict[str, float]:
    """us per call of one FMU alone (fmpy FMU2Slave's ctypes functions, preallocated arrays):
    fmi2GetReal of all its Real outputs, fmi2SetReal of its inputs, an empty fmi2GetReal,
    fmi2DoStep (1 ms, after the inputs of :data:`FMU_ALONE`; with a changing input its
    fmi2SetReal is part of the figure)."""
    import ctypes
    import shutil

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    path = str(ROOT / "build" / "fmu" / f"{name}.fmu")
    md = read_model_description(path)
    d = extract(path)
    s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=f"bench_{name.lower()}")
    start, moving = FMU_ALONE[name]
    try:
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        vr = {v.name: v.valueReference for v in md.modelVariables}
        outs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        ins = [v.valueReference for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
        s.setReal([vr[k] for k in start], list(start.values()))
        f, c = s._functions, s.component
        go, bo = (ctypes.c_uint * len(outs))(*outs), (ctypes.c_double * len(outs))()
        gi, bi = (ctypes.c_uint * len(ins))(*ins), (ctypes.c_double * len(ins))()
        f["fmi2GetReal"](c, gi, len(ins), bi)
        get, set_, step = f["fmi2GetReal"], f["fmi2SetReal"], f["fmi2DoStep"]
        clock = [0.0]
        mv = (ctypes.c_uint * 1)(vr[moving]) if moving else None
        mb = (ctypes.c_double * 1)(start[moving]) if moving else None

        def do_step():
            if mv is not None:
                mb[0] = start[moving] * (1.0 + 1e-9 * (clock[0] % 1.0))
                set_(c, mv, 1, mb)
            step(c, clock[0], 1e-3, 1)
            clock[0] += 1e-3

        calls = {f"fmi2GetReal of {len(outs)} outputs": (lambda: get(c, go, len(outs), bo), n),
                 f"fmi2SetReal of {len(ins)} inputs": (lambda: set_(c, gi, len(ins), bi), n),
                 "fmi2GetReal of none": (lambda: get(c, go, 0, bo), n),
                 "fmi2DoStep" + (f" (after fmi2SetReal of {moving})" if moving else ""): (do_step, n // 10)}
        out = {}
        for what, (fn, m) in calls.items():
            best = math.inf
            for _ in range(rounds):
                t0 = time.perf_counter()
                for _ in range(m):
                    fn()
                best = min(best, (time.perf_counter() - t0) / m)
            out[what] = 1e6 * best
        s.terminate()
    finally:
        s.freeInstance()
        shutil.rmtree(d, ignore_errors=True)
    return out


# ----------------------------------------------------------------------------- report
def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--only", nargs="+", choices=sorted(TARGETS), default=list(TARGETS))
    ap.add_argument("--no-compare", action="store_true", help="skip the per-route (earlier) way")
    ap.add_argument("--no-floor", action="store_true", help="skip the fmpy call floor (builds a trivial FMU)")
    a = ap.parse_args()
    if not (ROOT / "build" / "fmu" / "Actuator.fmu").is_file():
        print("no FMUs in build/fmu: run `python build_fmu.py` first", file=sys.stderr)
        return 3
    timed()
    floor = None if a.no_floor else call_floor(a.rounds)
    from models.compiled import backend

    print(f"end to end through the FMUs, warm (pool, numba cache), {a.rounds} rounds: min (median); physics: {backend()}")
    if floor is not None:
        print(f"fmpy low-level call floor (trivial FMU, bench_master.py): {floor:.2f} us per FMI call")
    for fmu in FMU_ALONE:
        print(f"{fmu} FMU alone, us per call: " + ", ".join(f"{k} {v:.2f}" for k, v in fmu_calls(fmu).items()))
    summary = []
    for name in a.only:
        _run(name)  # warm-up
        rounds = [one_round(name) for _ in range(a.rounds)]
        best = min(rounds, key=lambda r: r["wall"])

        def fig(key, scale=1e3):
            v = [r[key] for r in rounds]
            return f"{scale * min(v):7.2f} ({scale * statistics.median(v):.2f})"

        sim = best["sim"]
        x = sim / best["wall"]
        print(f"\n{name}: {sim:g} s simulated, {best['steps']} steps of {1e3 * sim / best['steps']:g} ms")
        print(f"  run: wall {best['wall']:.3f} s, {best['wall'] / sim:.4f} s per simulated s, {x:.1f} x real time "
              f"(median {sim / statistics.median(r['wall'] for r in rounds):.1f} x; target >= {TARGETS[name]:g} x: "
              f"{'met' if x >= TARGETS[name] else 'NOT met'})")
        print(f"  start-up [ms]: load {fig('load')}, initialize {fig('initialize')}, setup {fig('setup')}, "
              f"first step {fig('first')}; outside simulate {fig('outside')}, end {fig('end')}")
        print(f"  stepping: {fig('per_step', 1e6)} us per communication step")
        calls, _ = count_calls(name)
        total = sum(calls.values())
        print(f"  FMI calls per step: {total:.2f} (" + ", ".join(f"{k[4:]} {v:.2f}" for k, v in calls.items()) + ")"
              + (f"; x floor = {total * floor:.1f} us" if floor is not None else ""))
        if not a.no_compare:
            pr = per_route(name, max(1, a.rounds // 2 + 1))
            pc, _ = count_calls(name, scheme=GaussSeidel(buffered=False))
            print(f"  per-route way (GaussSeidel(buffered=False)): {1e6 * min(pr):.2f} us per step "
                  f"({min(pr) / min(r['per_step'] for r in rounds):.2f} x the buffered), "
                  f"{sum(pc.values()):.2f} FMI calls per step (" + ", ".join(f"{k[4:]} {v:.2f}" for k, v in pc.items())
                  + ")")
        d_us, _, same = direct(name)
        print(f"  direct (FMU classes in-process, no FMI): {d_us:.2f} us per step; final outputs identical "
              f"to the FMU run: {'yes' if same else 'NO'}; FMI layer + master = "
              f"{1e6 * min(r['per_step'] for r in rounds) - d_us:.2f} us per step")
        summary.append(f"{name}: {x:.1f} x real time (target {TARGETS[name]:g})")
    print("\n" + "; ".join(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
