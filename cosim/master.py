"""Fixed-step co-simulation master on fmpy.

Steps every FMU of a :class:`cosim.system.System` with the same communication
step, in the order of ``system.components`` (Gauss-Seidel), moving values along
the connections and recording requested variables into preallocated arrays.

Speed: the loop calls the FMI functions through fmpy's ctypes handles with
preallocated value-reference and value arrays (no per-step Python list
conversions), which is about half the cost of ``FMU2Slave.setReal/getReal``.

Initialization: parameters are set after fmi2SetupExperiment, every instance
enters initialization mode, initial values move along the connections, then
the instances leave initialization mode in :func:`initialization_order`
(component order unless ``system.init_bindings`` require otherwise).  Before an
instance leaves it, each init binding into it reads the (now computed) source
value and sets the destination parameter, and its connected inputs are
refreshed from the instances that have already left initialization mode.

Errors: a status of fmi2Discard, fmi2Error or fmi2Fatal from any FMU stops the
run with a :class:`CoSimError` naming the instance, the FMI function, the
simulation time and the last log messages of that instance; the recorded data
up to the failing step are attached to the exception (``partial``) but nothing
is written to disk by the master (see :mod:`cosim.results`).
"""
from __future__ import annotations

import ctypes
import math
import shutil
import sys
import tempfile
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2StepFinishedTYPE,
)
from fmpy.fmi1 import calloc, free, printLogMessage

from cosim.system import Connection, System

# Import the project's own packages before any FMU is loaded: an FMU puts its
# resources folder (with its copy of ``models``) on sys.path, and a package
# first imported from there would vanish with that folder when the FMU is freed.
import fmu_src.fmubase  # noqa: E402,F401  (imports every models/ and fmu_src/ module)

_STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}


class CoSimError(RuntimeError):
    """A co-simulation run failed; ``partial`` holds the data recorded so far."""

    def __init__(self, message: str, partial: "RunResult | None" = None):
        super().__init__(message)
        self.partial = partial


@dataclass
class RunResult:
    system: System
    time: np.ndarray
    data: dict[str, np.ndarray]  #: "instance.variable" -> samples
    wall_time: float = 0.0
    log: dict[str, list[str]] = field(default_factory=dict)

    def __getitem__(self, key: str) -> np.ndarray:
        return self.data[key]

    def final(self, key: str) -> float:
        return float(self.data[key][-1])


@dataclass
class _Var:
    vr: int
    type: str  # Real | Integer | Boolean | String
    causality: str
    variability: str


class _Instance:
    """One FMU instance with fast real/integer get/set."""

    def __init__(self, name: str, fmu_path: Path, unzip_dir: str, md, logger_store: list[str]):
        self.name = name
        self.md = md
        self.vars: dict[str, _Var] = {
            v.name: _Var(v.valueReference, v.type, v.causality, v.variability) for v in md.modelVariables
        }
        self.log = logger_store
        self.slave = FMU2Slave(
            guid=md.guid,
            unzipDirectory=unzip_dir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        if name in _LOG_STORES:
            raise CoSimError(f"an FMU instance named {name!r} is already running in this process")
        _LOG_STORES[name] = self.log
        try:
            self._cb = _callbacks()  # alive as long as this instance
            self.slave.instantiate(callbacks=self._cb)
        except Exception as exc:
            last = "; ".join(self.log[-5:]) or "no log message"
            _LOG_STORES.pop(name, None)
            raise CoSimError(f"{name}: fmi2Instantiate failed ({exc}; {last})") from None
        fns = self.slave._functions
        self.fns = fns
        self._c = self.slave.component
        self._doStep = fns["fmi2DoStep"]
        self._setReal = fns["fmi2SetReal"]
        self._getReal = fns["fmi2GetReal"]
        self._setInteger = fns["fmi2SetInteger"]
        self._getInteger = fns["fmi2GetInteger"]

    def var(self, name: str) -> _Var:
        try:
            return self.vars[name]
        except KeyError:
            raise CoSimError(f"{self.name}: FMU {self.md.modelName!r} has no variable {name!r}") from None

    def check(self, status: int, fn: str, t: float) -> None:
        if status > 1:
            last = "; ".join(self.log[-5:]) or "no log message"
            raise CoSimError(
                f"{self.name}: {fn} returned {_STATUS.get(status, status)} at t = {t:.6g} s ({last})"
            )

    def call(self, fn: str, *args, t: float = 0.0) -> None:
        """Call an FMI function through the raw ctypes handle; raise CoSimError on a bad status."""
        self.check(self.fns[fn](self._c, *args), fn, t)

    def get_value(self, name: str, t: float = 0.0):
        """One value by name (Real -> float, Integer/Enumeration -> int, Boolean -> bool)."""
        v = self.var(name)
        vr = (ctypes.c_uint * 1)(v.vr)
        if v.type == "Real":
            buf = (ctypes.c_double * 1)()
            self.call("fmi2GetReal", vr, 1, buf, t=t)
            return float(buf[0])
        if v.type in ("Integer", "Enumeration", "Boolean"):
            buf = (ctypes.c_int * 1)()
            self.call("fmi2GetInteger" if v.type != "Boolean" else "fmi2GetBoolean", vr, 1, buf, t=t)
            return bool(buf[0]) if v.type == "Boolean" else int(buf[0])
        raise CoSimError(f"{self.name}.{name}: type {v.type} cannot be bound")

    def set_start(self, name: str, value) -> None:
        v = self.var(name)
        vr = (ctypes.c_uint * 1)(v.vr)
        if v.type == "Real":
            self.call("fmi2SetReal", vr, 1, (ctypes.c_double * 1)(float(value)))
        elif v.type == "Integer" or v.type == "Enumeration":
            self.call("fmi2SetInteger", vr, 1, (ctypes.c_int * 1)(int(value)))
        elif v.type == "Boolean":
            self.call("fmi2SetBoolean", vr, 1, (ctypes.c_int * 1)(int(bool(value))))
        elif v.type == "String":
            self.call("fmi2SetString", vr, 1, (ctypes.c_char_p * 1)(str(value).encode("utf-8")))
        else:
            raise CoSimError(f"{self.name}.{name}: unsupported type {v.type}")


#: log stores by FMU instance name.  fmpy's native proxy that formats the
#: variadic log arguments keeps ONE target logger per process, the one of the
#: last ``addLoggerProxy`` call (fmpy.simulate_fmu re-targets it at a logger of
#: its own that is freed when it returns).  So the master re-targets the proxy
#: at its own permanent logger at every run and routes messages by instance name.
_LOG_STORES: dict[str, list[str]] = {}


def _logger(env, instance, status, category, message):
    try:
        name = instance.decode("utf-8", "replace") if instance else ""
        store = _LOG_STORES.get(name)
        if store is None:  # an FMU of someone else in this process: print, as fmpy does
            printLogMessage(env, instance, status, category, message)
            return
        text = message.decode("utf-8", "replace") if message else ""
        store.append(f"[{_STATUS.get(status, status)}] {text}")
        if len(store) > 200:
            del store[:100]
    except Exception:  # never raise into the FMU
        pass


#: the permanent ctypes function behind every callback structure of the master
_LOGGER_FN = fmi2CallbackLoggerTYPE(_logger)


def _callbacks() -> fmi2CallbackFunctions:
    """A callback structure whose logger goes through fmpy's formatting proxy to
    :func:`_logger`; the caller keeps it alive as long as its FMU instances."""
    cb = fmi2CallbackFunctions()
    cb.logger = _LOGGER_FN
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    cb.stepFinished = fmi2StepFinishedTYPE()
    cb.componentEnvironment = None
    try:  # fmpy's native proxy formats the variadic arguments of the message
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(ctypes.byref(cb))
    except Exception:  # pragma: no cover - proxy unavailable: raw format strings
        pass
    return cb


class _Route:
    """All values of one type moved from one source instance to one destination instance."""

    def __init__(self, src: _Instance, dst: _Instance, pairs: list[tuple[_Var, _Var]], typ: str):
        n = len(pairs)
        self.src, self.dst, self.n, self.typ = src, dst, n, typ
        self.src_vr = (ctypes.c_uint * n)(*[p[0].vr for p in pairs])
        self.dst_vr = (ctypes.c_uint * n)(*[p[1].vr for p in pairs])
        self.buf = (ctypes.c_double * n)() if typ == "Real" else (ctypes.c_int * n)()

    def move(self, t: float) -> None:
        if self.typ == "Real":
            s = self.src._getReal(self.src._c, self.src_vr, self.n, self.buf)
            self.src.check(s, "fmi2GetReal", t)
            s = self.dst._setReal(self.dst._c, self.dst_vr, self.n, self.buf)
            self.dst.check(s, "fmi2SetReal", t)
        else:
            s = self.src._getInteger(self.src._c, self.src_vr, self.n, self.buf)
            self.src.check(s, "fmi2GetInteger", t)
            s = self.dst._setInteger(self.dst._c, self.dst_vr, self.n, self.buf)
            self.dst.check(s, "fmi2SetInteger", t)


def initialization_order(system: System) -> list[str]:
    """Component names in the order they leave initialization mode.

    Every init binding's source comes before its destination; otherwise the
    order of ``system.components`` is kept (a stable topological sort, so a
    system without bindings initializes in component order).  A cycle of
    bindings (including a component bound to itself) raises CoSimError naming it.
    """
    names = [c.name for c in system.components]
    preds: dict[str, set[str]] = {n: set() for n in names}
    for b in system.init_bindings:
        if b.src_component == b.dst_component:
            raise CoSimError(f"init binding {b.src} -> {b.dst}: a component cannot bind its own parameter "
                             f"(the value exists only after it has left initialization mode)")
        preds[b.dst_component].add(b.src_component)
    order: list[str] = []
    done: set[str] = set()
    while len(order) < len(names):
        for n in names:
            if n not in done and preds[n] <= done:
                order.append(n)
                done.add(n)
                break
        else:
            rest = [n for n in names if n not in done]
            cyc = [f"{b.src} -> {b.dst}" for b in system.init_bindings
                   if b.src_component in rest and b.dst_component in rest]
            raise CoSimError(f"init bindings form a cycle among {rest}: {', '.join(cyc)}")
    return order


def _progress(frac: float, t0: float, width: int = 30) -> None:
    done = int(frac * width)
    el = _time.perf_counter() - t0
    eta = el / frac - el if frac > 0 else 0.0
    sys.stderr.write(f"\r[{'#' * done}{'.' * (width - done)}] {100 * frac:5.1f}%  {el:6.1f} s, eta {eta:5.1f} s")
    if frac >= 1.0:
        sys.stderr.write("\n")
    sys.stderr.flush()


def simulate(
    system: System,
    record: Iterable[str] | None = None,
    *,
    stop_time: float | None = None,
    step_size: float | None = None,
    record_every: int = 1,
    progress: bool | None = None,
    on_step: Callable[[float], None] | None = None,
    scheme: str = "gauss-seidel",
) -> RunResult:
    """Run ``system`` with a fixed communication step and return the recorded signals.

    ``scheme``: "gauss-seidel" (default: each component, in the order of
    ``system.components``, sees the outputs its predecessors produced in this
    step) or "jacobi" (every component sees the outputs of the previous
    communication point; what most native engines, e.g. ecos, do).

    ``record``: "instance.variable" names (Real or Integer); default: every
    output of every instance.  ``progress``: a progress bar on stderr (default:
    when stderr is a terminal).
    """
    dt = float(step_size if step_size is not None else system.step_size)
    t_end = float(stop_time if stop_time is not None else system.stop_time)
    if not (dt > 0 and math.isfinite(dt)):
        raise CoSimError(f"step_size must be > 0, got {dt!r}")
    if not (t_end > 0 and math.isfinite(t_end)):
        raise CoSimError(f"stop_time must be > 0, got {t_end!r}")
    if record_every < 1:
        raise CoSimError(f"record_every must be >= 1, got {record_every!r}")
    if scheme not in ("gauss-seidel", "jacobi"):
        raise CoSimError(f"scheme must be 'gauss-seidel' or 'jacobi', got {scheme!r}")
    jacobi = scheme == "jacobi"
    n_steps = int(round(t_end / dt))
    init_order = initialization_order(system)  # a cycle of init bindings fails before any FMU loads
    if progress is None:
        progress = sys.stderr.isatty()

    tmp = Path(tempfile.mkdtemp(prefix="imhyd-cosim-"))
    insts: dict[str, _Instance] = {}
    logs: dict[str, list[str]] = {}
    unzipped: dict[Path, tuple[str, object]] = {}
    wall0 = _time.perf_counter()
    try:
        for comp in system.components:
            fmu = comp.fmu.resolve()
            if not fmu.is_file():
                raise CoSimError(f"{comp.name}: FMU file {str(fmu)!r} not found")
            if fmu not in unzipped:
                md = read_model_description(str(fmu))
                if md.coSimulation is None:
                    raise CoSimError(f"{comp.name}: {fmu.name} is not a co-simulation FMU")
                unzipped[fmu] = (extract(str(fmu), unzipdir=str(tmp / f"u{len(unzipped)}")), md)
            d, md = unzipped[fmu]
            logs[comp.name] = []
            insts[comp.name] = _Instance(comp.name, fmu, d, md, logs[comp.name])

        for comp in system.components:
            inst = insts[comp.name]
            inst.call("fmi2SetupExperiment", 0, ctypes.c_double(0.0), ctypes.c_double(0.0), 1,
                      ctypes.c_double(t_end))
            for k, v in comp.parameters.items():
                var = inst.var(k)
                if var.causality not in ("parameter", "input") and var.variability != "tunable":
                    raise CoSimError(f"{comp.name}.{k} is a {var.causality}, not a parameter or input")
                inst.set_start(k, v)

        # routes: for each destination, grouped by source and type
        routes_by_dst: dict[str, list[_Route]] = {c.name: [] for c in system.components}
        groups: dict[tuple[str, str, str], list[tuple[_Var, _Var]]] = {}
        for c in system.connections:
            s_inst, d_inst = insts[c.src_component], insts[c.dst_component]
            sv, dv = s_inst.var(c.src_variable), d_inst.var(c.dst_variable)
            if dv.causality != "input":
                raise CoSimError(f"connection to {c.dst}: not an input ({dv.causality})")
            typ = "Real" if sv.type == "Real" else "Integer"
            if (dv.type == "Real") != (typ == "Real"):
                raise CoSimError(f"connection {c.src} -> {c.dst}: type {sv.type} to {dv.type}")
            groups.setdefault((c.dst_component, c.src_component, typ), []).append((sv, dv))
        for (dst, src, typ), pairs in groups.items():
            routes_by_dst[dst].append(_Route(insts[src], insts[dst], pairs, typ))

        # init bindings: source value -> destination parameter (checked before initialization)
        bindings_by_dst: dict[str, list[Connection]] = {c.name: [] for c in system.components}
        for b in system.init_bindings:
            sv = insts[b.src_component].var(b.src_variable)
            dv = insts[b.dst_component].var(b.dst_variable)
            if sv.causality not in ("output", "calculatedParameter"):
                raise CoSimError(f"init binding {b.src} -> {b.dst}: the source is a {sv.causality}, "
                                 f"not an output or calculatedParameter")
            if dv.causality != "parameter" or dv.variability not in ("fixed", "tunable"):
                raise CoSimError(f"init binding {b.src} -> {b.dst}: the destination is a {dv.variability} "
                                 f"{dv.causality}, not a fixed or tunable parameter")
            if (sv.type == "Real") != (dv.type == "Real") or (sv.type == "Boolean") != (dv.type == "Boolean"):
                raise CoSimError(f"init binding {b.src} -> {b.dst}: type {sv.type} to {dv.type}")
            bindings_by_dst[b.dst_component].append(b)

        for comp in system.components:
            inst = insts[comp.name]
            inst.call("fmi2EnterInitializationMode")
        # propagate initial outputs along the connections (two passes settle a chain)
        for _ in range(2):
            for comp in system.components:
                for r in routes_by_dst[comp.name]:
                    r.move(0.0)
        exited: set[str] = set()
        for name in init_order:
            inst = insts[name]
            for b in bindings_by_dst[name]:
                # the source has left initialization mode: its value is computed; the destination's
                # fixed parameter may still be set (FMI 2.0: initialization mode, initial = exact)
                inst.set_start(b.dst_variable, insts[b.src_component].get_value(b.src_variable))
            for r in routes_by_dst[name]:  # inputs from instances whose initial outputs are final
                if r.src.name in exited:
                    r.move(0.0)
            inst.call("fmi2ExitInitializationMode")
            exited.add(name)

        # recording
        if record is None:
            names = [f"{c.name}.{v}" for c in system.components for v, var in insts[c.name].vars.items()
                     if var.causality == "output" and var.type in ("Real", "Integer")]
        else:
            names = list(record)
        rec_real: list[tuple[_Instance, ctypes.Array, ctypes.Array, list[int]]] = []
        rec_int: list[tuple[_Instance, ctypes.Array, ctypes.Array, list[int]]] = []
        per_inst: dict[tuple[str, str], list[tuple[int, int]]] = {}
        for col, name in enumerate(names):
            if "." not in name:
                raise CoSimError(f"record name must be 'instance.variable', got {name!r}")
            iname, vname = name.split(".", 1)
            if iname not in insts:
                raise CoSimError(f"record {name!r}: unknown instance {iname!r}")
            var = insts[iname].var(vname)
            if var.type not in ("Real", "Integer"):
                raise CoSimError(f"record {name!r}: type {var.type} cannot be recorded")
            typ = "Real" if var.type == "Real" else "Integer"
            per_inst.setdefault((iname, typ), []).append((var.vr, col))
        for (iname, typ), lst in per_inst.items():
            n = len(lst)
            vrs = (ctypes.c_uint * n)(*[a for a, _ in lst])
            buf = (ctypes.c_double * n)() if typ == "Real" else (ctypes.c_int * n)()
            (rec_real if typ == "Real" else rec_int).append((insts[iname], vrs, buf, [c for _, c in lst]))
        n_rec = n_steps // record_every + 1
        out = np.full((n_rec, len(names)), np.nan)
        times = np.empty(n_rec)

        def sample(row: int, t: float) -> None:
            times[row] = t
            for inst, vrs, buf, cols in rec_real:
                inst.check(inst._getReal(inst._c, vrs, len(cols), buf), "fmi2GetReal", t)
                out[row, cols] = buf
            for inst, vrs, buf, cols in rec_int:
                inst.check(inst._getInteger(inst._c, vrs, len(cols), buf), "fmi2GetInteger", t)
                out[row, cols] = buf

        sample(0, 0.0)
        order = [(insts[c.name], routes_by_dst[c.name]) for c in system.components]
        ctime = ctypes.c_double
        h = ctime(dt)
        row = 1
        next_bar = 0.0
        t0 = _time.perf_counter()
        k = 0
        try:
            for k in range(n_steps):
                t = k * dt
                tc = ctime(t)
                if jacobi:  # all inputs from the outputs at t, then all steps
                    for inst, routes in order:
                        for r in routes:
                            r.move(t)
                for inst, routes in order:
                    if not jacobi:
                        for r in routes:
                            r.move(t)
                    s = inst._doStep(inst._c, tc, h, 1)
                    if s > 1:
                        inst.check(s, "fmi2DoStep", t)
                if (k + 1) % record_every == 0:
                    sample(row, (k + 1) * dt)
                    row += 1
                if on_step is not None:
                    on_step((k + 1) * dt)
                if progress and (k + 1) / n_steps >= next_bar:
                    _progress((k + 1) / n_steps, t0)
                    next_bar += 0.02
        except CoSimError as exc:
            partial = RunResult(system, times[:row].copy(), {n: out[:row, i].copy() for i, n in enumerate(names)},
                                _time.perf_counter() - wall0, {k_: list(v) for k_, v in logs.items()})
            raise CoSimError(str(exc), partial) from None
        result = RunResult(system, times[:row].copy(), {n: out[:row, i].copy() for i, n in enumerate(names)},
                           _time.perf_counter() - wall0, {k_: list(v) for k_, v in logs.items()})
        for inst in insts.values():
            inst.fns["fmi2Terminate"](inst._c)
        return result
    finally:
        for inst in insts.values():
            try:
                inst.slave.freeInstance()
            except Exception:
                pass
            _LOG_STORES.pop(inst.name, None)
        shutil.rmtree(tmp, ignore_errors=True)
