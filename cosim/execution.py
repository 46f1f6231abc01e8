"""Execution: owns the FMU instances of one :class:`~cosim.system.System`.

An :class:`Execution` loads (checks, extracts once per FMU file) and
instantiates every component, sets up the experiment, applies the parameter
values, builds the routes that move values along the connections, runs the
initialization (with the init bindings) and at the end terminates and frees
the instances and removes the extracted files.  It knows nothing of how the
system is stepped (:mod:`cosim.algorithms`) or what is recorded
(:mod:`cosim.observers`): it hands them a list of :class:`Stage` objects, one
per component in ``system.components`` order.

The slave interface that algorithms and routes use (:class:`Slave`) is small,
so that tests can drive the algorithms with plain-Python mock slaves
(tests/test_cosim_algorithms.py)::

    name, var(name) -> Var
    setup(t0, t1), enter_initialization(), exit_initialization(), terminate(), free()
    set_value(name, v), get_value(name)
    do_step(t, h)                    raises FMIError; StopRequested if the FMU asks to end the run
    get_real(vrs, n, buf, t) / set_real(vrs, n, buf, t)       ctypes arrays
    get_integer(...) / set_integer(...) / get_boolean(...) / set_boolean(...)
    get_state() -> token / set_state(token) / free_state(token)   (rollback; can_rollback)

Speed: the FMU slave calls the FMI functions through fmpy's ctypes handles
with preallocated value-reference and value arrays (no per-step Python list
conversions), about half the cost of ``FMU2Slave.setReal/getReal``; the
algorithms and the recorder compile their per-step calls into straight-line
code (:class:`CallCode`, ``FmuSlave.raw``).

Reuse across runs (:class:`Pool`, :func:`shared_pool`: what ``simulate`` uses by
default): each FMU file extracted once per process, instances of a run that
ended normally reset (fmi2Reset) and handed to the next run of the same FMU
and instance name; bit-identical results, flat memory over a sweep.

Initialization: parameters are set after fmi2SetupExperiment, every instance
enters initialization mode, initial values move along the connections, then
the instances leave initialization mode in :func:`initialization_order`
(component order unless ``system.init_bindings`` require otherwise).  Before an
instance leaves it, each init binding into it reads the (now computed) source
value and sets the destination parameter, and its connected inputs are
refreshed from the instances that have already left initialization mode.
"""
from __future__ import annotations

import ctypes
import math
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, Sequence

from cosim.errors import CoSimError, FMIError, InputError, MissingFMUError, ParameterRefused
from cosim.system import Connection, System
from models.machines import ParameterError

_STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}

#: default folder of the project's built FMUs (build_fmu.py --out)
DEFAULT_FMU_DIR = Path(__file__).resolve().parent.parent / "build" / "fmu"


class LogLine(str):
    """One logged message as the master shows it ("[Error] text"), with its FMI log category."""

    category = ""


class LogStore(list):
    """An instance's logged lines (the last 100 to 200 of them) and how many were ever appended
    (what a call logged is the last ``appended`` difference of them, however the list was cut)."""

    appended = 0


#: the log category in which an FMU refuses a parameter value
PARAMETER_CATEGORY = ParameterError.LOG_CATEGORY


class StopRequested(Exception):
    """An FMU answered fmi2DoStep with Discard and fmi2Terminated = true: the run ends cleanly."""

    def __init__(self, instance: str, time: float):
        super().__init__(f"{instance} asked to end the simulation at t = {time:.6g} s (fmi2Terminated)")
        self.instance = instance
        self.time = time


class Slave(Protocol):  # pragma: no cover - interface
    name: str
    can_rollback: bool

    def do_step(self, t: float, h: float) -> None: ...
    def get_real(self, vrs, n: int, buf) -> None: ...
    def set_real(self, vrs, n: int, buf) -> None: ...
    def get_integer(self, vrs, n: int, buf) -> None: ...
    def set_integer(self, vrs, n: int, buf) -> None: ...
    def get_state(self): ...
    def set_state(self, state) -> None: ...
    def free_state(self, state) -> None: ...


class Route:
    """All values of one type moved from one source slave to one destination slave."""

    __slots__ = ("src", "dst", "n", "typ", "src_vr", "dst_vr", "buf", "names", "_get", "_set", "fns", "predictor",
                 "at")

    def __init__(self, src: Slave, dst: Slave, src_vrs: Sequence[int], dst_vrs: Sequence[int], typ: str,
                 buf=None, names: Sequence[str] = ()):
        n = len(src_vrs)
        self.src, self.dst, self.n, self.typ = src, dst, n, typ
        self.src_vr = (ctypes.c_uint * n)(*src_vrs)
        self.dst_vr = (ctypes.c_uint * n)(*dst_vrs)
        if buf is None:
            buf = (ctypes.c_double * n)() if typ == "Real" else (ctypes.c_int * n)()
        self.buf = buf
        self.names = tuple(names)  #: "instance.variable" of each source value
        self._get = src.get_real if typ == "Real" else src.get_integer
        self._set = dst.set_real if typ == "Real" else dst.set_integer
        self.fns = ("fmi2GetReal", "fmi2SetReal") if typ == "Real" else ("fmi2GetInteger", "fmi2SetInteger")
        self.predictor = None  #: an input extrapolation of the algorithm (cosim.algorithms), or None
        self.at = None  #: a Real route: the index of its first value in Execution.real_buffer

    def move(self, t: float = 0.0) -> None:
        self._get(self.src_vr, self.n, self.buf, t)
        self._set(self.dst_vr, self.n, self.buf, t)


@dataclass
class Stage:
    """One component as the stepping algorithms see it: its slave and the routes into it."""

    slave: Slave
    inputs: list[Route]

    @property
    def name(self) -> str:
        return self.slave.name


# ----------------------------------------------------------------------------- FMU files
#: FMUs the project shipped before and no longer builds: file stem -> what replaces it
RETIRED_FMUS = {
    "ControllerCh9PE": "ControllerPE.fmu (the kind ch9_1 is an alias of pe)",
    "ControllerCh9Abrupt": "ControllerLoadSwitch.fmu (the kind ch9_2 is an alias of load_switch)",
}


def retired_hint(paths) -> str:
    """'' or a sentence naming what replaces each retired project FMU among ``paths``."""
    said = [f"{Path(p).name} is no longer built: use {RETIRED_FMUS[Path(p).stem]}"
            for p in dict.fromkeys(str(p) for p in paths) if Path(p).stem in RETIRED_FMUS]
    return f" ({'; '.join(said)})" if said else ""


def check_fmus(system: System, fmu_dir: Path | None = DEFAULT_FMU_DIR) -> None:
    """Raise :class:`MissingFMUError` listing every component whose FMU file is missing.

    The hint to run build_fmu.py is given only for FMUs that live in the
    project's build folder (a mistyped path to a vendor's FMU is just missing).
    """
    missing = [c for c in system.components if not Path(c.fmu).is_file()]
    if not missing:
        return
    ours = fmu_dir is not None and all(Path(c.fmu).resolve().parent == Path(fmu_dir).resolve() for c in missing)
    files = sorted({str(c.fmu) for c in missing})
    hint = retired_hint(files) or (" (run `python build_fmu.py` to build the project's FMUs)" if ours else "")
    raise MissingFMUError(f"missing FMU file(s): {', '.join(files)}{hint}")


def read_fmu(path: Path):
    """modelDescription of an FMU file; MissingFMUError naming the file when it is not a readable FMU,
    InputError when it is an FMU this master cannot run (FMI version, no co-simulation)."""
    from fmpy import read_model_description

    from cosim.system.archive import check_archive, refuse_doctype

    path = Path(path)
    try:
        with zipfile.ZipFile(path) as zf:
            check_archive(zf, f"{path} (FMU)", MissingFMUError)
            names = set(zf.namelist())
            if "modelDescription.xml" not in names:
                raise MissingFMUError(f"{path}: not an FMU (no modelDescription.xml in the archive)")
            refuse_doctype(zf.read("modelDescription.xml"), f"{path}: modelDescription.xml", MissingFMUError)
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise MissingFMUError(f"{path}: not a readable FMU (zip archive): {exc}") from None
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:  # noqa: BLE001 - fmpy raises many kinds
        raise MissingFMUError(f"{path}: modelDescription.xml cannot be read: {exc}") from None
    if md.fmiVersion != "2.0":
        raise InputError(f"{path}: FMI {md.fmiVersion} FMU; this master runs FMI 2.0 co-simulation FMUs only")
    if md.coSimulation is None:
        raise InputError(f"{path}: a model-exchange-only FMU; this master runs FMI 2.0 co-simulation FMUs only")
    return md


def sweep_stale() -> list[Path]:
    """Remove what killed runs (SIGKILL, a crash) left in the temp dir: ``imhyd-cosim-PID-*``
    folders of extracted FMUs and ``imhyd-stream-PID-*`` files whose process is gone."""
    from cosim.results import _alive

    removed = []
    for p in Path(tempfile.gettempdir()).glob("imhyd-*-*"):
        kind, _, rest = p.name[len("imhyd-"):].partition("-")
        pid = rest.split("-", 1)[0]
        if kind not in ("cosim", "stream") or not pid.isdigit() or int(pid) == os.getpid() or _alive(int(pid)):
            continue
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)
        removed.append(p)
    return removed


# ----------------------------------------------------------------------------- logging
#: log stores by FMU instance name.  fmpy's native proxy that formats the
#: variadic log arguments keeps ONE target logger per process, the one of the
#: last ``addLoggerProxy`` call (fmpy.simulate_fmu re-targets it at a logger of
#: its own that is freed when it returns).  So the execution re-targets the proxy
#: at its own permanent logger for every instance and routes messages by name.
_LOG_STORES: dict[str, list[str]] = {}


def _logger(env, instance, status, category, message):
    try:
        name = instance.decode("utf-8", "replace") if instance else ""
        store = _LOG_STORES.get(name)
        if store is None:  # an FMU of someone else in this process: print, as fmpy does
            from fmpy.fmi1 import printLogMessage

            printLogMessage(env, instance, status, category, message)
            return
        text = message.decode("utf-8", "replace") if message else ""
        line = LogLine(f"[{_STATUS.get(status, status)}] {text}")
        line.category = category.decode("utf-8", "replace") if category else ""
        store.append(line)
        store.appended += 1
        if len(store) > 200:
            del store[:100]
    except Exception:  # never raise into the FMU
        pass


_LOGGER_FN = None  #: the permanent ctypes function behind every callback structure


def _callbacks():
    """A callback structure whose logger goes through fmpy's formatting proxy to
    :func:`_logger`; the caller keeps it alive as long as its FMU instances."""
    global _LOGGER_FN
    from fmpy.fmi1 import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
        fmi2StepFinishedTYPE,
    )

    if _LOGGER_FN is None:
        _LOGGER_FN = fmi2CallbackLoggerTYPE(_logger)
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


# ----------------------------------------------------------------------------- FMU slave
@dataclass
class Var:
    name: str
    vr: int
    type: str  # Real | Integer | Boolean | String | Enumeration
    causality: str
    variability: str
    unit: str | None = None
    min: float | None = None
    max: float | None = None


_INTLIKE = ("Integer", "Enumeration")


def _accessor(fn: str):
    """A FmuSlave method ``(vrs, n, buf, t)`` calling ``fn`` through its ctypes handle, FMIError on a bad status."""
    attr = "_" + fn

    def call(self, vrs, n, buf, t: float = 0.0) -> None:
        s = getattr(self, attr)(self._c, vrs, n, buf)
        if s > 1:
            self.check(s, fn, t)

    call.__name__ = fn
    return call


class FmuSlave:
    """One FMU instance with fast get/set through the raw ctypes handles."""

    def __init__(self, name: str, fmu_path: Path, unzip_dir: str, md):
        from fmpy.fmi2 import FMU2Slave

        self.name = name
        self.fmu_path = Path(fmu_path)
        self.md = md
        units = {}
        for v in md.modelVariables:
            u = getattr(v, "unit", None)
            if u is None and getattr(v, "declaredType", None) is not None:
                u = getattr(v.declaredType, "unit", None)
            units[v.name] = u
        self.vars: dict[str, Var] = {
            v.name: Var(v.name, v.valueReference, v.type, v.causality, v.variability, units[v.name],
                        _float_or_none(getattr(v, "min", None)), _float_or_none(getattr(v, "max", None)))
            for v in md.modelVariables
        }
        self.can_rollback = bool(getattr(md.coSimulation, "canGetAndSetFMUstate", False))
        self.log: LogStore = LogStore()
        if name in _LOG_STORES:
            raise InputError(f"an FMU instance named {name!r} is already running in this process")
        cwd = os.getcwd()
        try:
            self.slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip_dir,
                                   modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        except Exception as exc:  # noqa: BLE001 - the binary does not load, or lacks an FMI function
            os.chdir(cwd)  # fmpy leaves the process in the binaries folder when the library fails to load
            raise FMIError(f"{name}: {self.fmu_path}: the FMU's binary cannot be loaded ({exc})") from None
        _LOG_STORES[name] = self.log
        self._instantiated = False
        try:
            self._cb = _callbacks()  # alive as long as this instance
            self.slave.instantiate(callbacks=self._cb)
        except Exception as exc:
            _LOG_STORES.pop(name, None)
            raise FMIError(f"{name}: fmi2Instantiate failed ({exc}; {self.last_log()})") from None
        self._instantiated = True
        fns = self.slave._functions
        self.fns = fns
        self._c = self.slave.component
        self._doStep = fns["fmi2DoStep"]
        for fn in ("fmi2SetReal", "fmi2GetReal", "fmi2SetInteger", "fmi2GetInteger", "fmi2GetBoolean",
                   "fmi2SetBoolean"):
            setattr(self, "_" + fn, fns[fn])
        self._h = ctypes.c_double()

    # -- status
    def last_log(self, n: int = 5) -> str:
        return "; ".join(self.log[-n:]) or "no log message"

    def var(self, name: str) -> Var:
        try:
            return self.vars[name]
        except KeyError:
            params = sorted(v.name for v in self.vars.values() if v.causality == "parameter")
            raise InputError(f"{self.name}: FMU {self.md.modelName!r} has no variable {name!r}; its parameters: "
                             f"{', '.join(params) or 'none'}") from None

    def check(self, status: int, fn: str, t: float) -> None:
        if status > 1:
            raise FMIError(f"{self.name}: {fn} returned {_STATUS.get(status, status)} at t = {t:.6g} s "
                           f"({self.last_log()})", time=t)

    def call(self, fn: str, *args, t: float = 0.0) -> None:
        """Call an FMI function through the raw ctypes handle; raise FMIError on a bad status."""
        self.check(self.fns[fn](self._c, *args), fn, t)

    # -- the Slave interface
    def do_step(self, t: float, h: float) -> None:
        s = self._doStep(self._c, t, h, 1)
        if s > 1:
            self.step_status(s, t, h)

    def step_status(self, s: int, t: float, h: float) -> None:
        """Raise for a bad fmi2DoStep status: StopRequested (Discard + fmi2Terminated) or FMIError."""
        if s == 2 and self._terminated():
            raise StopRequested(self.name, t + h)
        self.check(s, "fmi2DoStep", t)

    def raw(self, fn: str):
        """(ctypes function, instance handle) of FMI function ``fn``: what compiled steps call
        (cosim.algorithms); the caller checks the returned status (:meth:`check`)."""
        return self.fns[fn], self._c

    def plain(self, fn: str):
        """(function, instance handle as an int) of ``fn`` (fmi2Get/Set Real/Integer/Boolean,
        fmi2DoStep) taking plain integer addresses for the arrays: the same C function without
        fmpy's typed pointer arguments, whose conversion costs about a fifth of a call; None for
        other functions.  The caller keeps the arrays alive (:class:`CallCode` binds them)."""
        proto = _PLAIN.get(fn)
        if proto is None:
            return None
        return proto(ctypes.cast(self.fns[fn], ctypes.c_void_p).value), self._c

    def start_value(self, name: str):
        """The start value the modelDescription declares for ``name`` (None when it has none)."""
        for v in self.md.modelVariables:
            if v.name == name:
                return getattr(v, "start", None)
        return None

    def _terminated(self) -> bool:
        val = ctypes.c_int(0)
        try:
            st = self.fns["fmi2GetBooleanStatus"](self._c, 2, ctypes.byref(val))  # fmi2Terminated
        except Exception:  # noqa: BLE001
            return False
        return st == 0 and bool(val.value)

    get_real = _accessor("fmi2GetReal")
    set_real = _accessor("fmi2SetReal")
    get_integer = _accessor("fmi2GetInteger")
    set_integer = _accessor("fmi2SetInteger")
    get_boolean = _accessor("fmi2GetBoolean")
    set_boolean = _accessor("fmi2SetBoolean")

    def get_state(self):
        state = ctypes.c_void_p()
        self.call("fmi2GetFMUstate", ctypes.byref(state))
        return state

    def set_state(self, state) -> None:
        self.call("fmi2SetFMUstate", state)

    def free_state(self, state) -> None:
        self.call("fmi2FreeFMUstate", ctypes.byref(state))

    # -- single values by name
    def get_value(self, name: str, t: float = 0.0):
        """One value by name (Real -> float, Integer/Enumeration -> int, Boolean -> bool, String -> str)."""
        v = self.var(name)
        vr = (ctypes.c_uint * 1)(v.vr)
        if v.type == "Real":
            buf = (ctypes.c_double * 1)()
            self.get_real(vr, 1, buf, t)
            return float(buf[0])
        if v.type in _INTLIKE or v.type == "Boolean":
            buf = (ctypes.c_int * 1)()
            (self.get_boolean if v.type == "Boolean" else self.get_integer)(vr, 1, buf, t)
            return bool(buf[0]) if v.type == "Boolean" else int(buf[0])
        if v.type == "String":
            buf = (ctypes.c_char_p * 1)()
            self.call("fmi2GetString", vr, 1, buf, t=t)
            return (buf[0] or b"").decode("utf-8", "replace")
        raise InputError(f"{self.name}.{name}: type {v.type} cannot be read")

    def set_value(self, name: str, value) -> None:
        v = self.var(name)
        vr = (ctypes.c_uint * 1)(v.vr)
        try:
            if v.type == "Real":
                self.call("fmi2SetReal", vr, 1, (ctypes.c_double * 1)(float(value)))
            elif v.type in _INTLIKE:
                if isinstance(value, float) and not value.is_integer():
                    raise ValueError(f"not an integer: {value!r}")
                self.call("fmi2SetInteger", vr, 1, (ctypes.c_int * 1)(int(value)))
            elif v.type == "Boolean":
                self.call("fmi2SetBoolean", vr, 1, (ctypes.c_int * 1)(int(_as_bool(value))))
            elif v.type == "String":
                self.call("fmi2SetString", vr, 1, (ctypes.c_char_p * 1)(str(value).encode("utf-8")))
            else:
                raise InputError(f"{self.name}.{name}: unsupported type {v.type}")
        except (TypeError, ValueError) as exc:
            raise InputError(f"{self.name}.{name}: {value!r} is not a valid {v.type} value ({exc})") from None

    def enter_initialization(self) -> None:
        self.call("fmi2EnterInitializationMode")

    def exit_initialization(self) -> None:
        """fmi2ExitInitializationMode; ParameterRefused (exit 2) when the FMU refused a parameter
        value and said so in the log category :data:`PARAMETER_CATEGORY`, FMIError otherwise."""
        n = self.log.appended
        s = self.fns["fmi2ExitInitializationMode"](self._c)
        if s > 1:
            new = self.log.appended - n  # what this call logged (the store may have been cut meanwhile)
            refused = [m for m in (self.log[-new:] if new else ()) if m.category == PARAMETER_CATEGORY]
            if refused:
                raise ParameterRefused(f"{self.name}: refused its parameters at fmi2ExitInitializationMode "
                                       f"({'; '.join(refused)})", time=0.0)
        self.check(s, "fmi2ExitInitializationMode", 0.0)

    def setup(self, start_time: float, stop_time: float) -> None:
        self.call("fmi2SetupExperiment", 0, ctypes.c_double(0.0), ctypes.c_double(start_time), 1,
                  ctypes.c_double(stop_time))

    def terminate(self) -> None:
        try:
            self.fns["fmi2Terminate"](self._c)
        except Exception:  # noqa: BLE001 - the results are taken already
            pass

    def free(self) -> None:
        try:
            if self._instantiated:
                self.slave.freeInstance()
        except Exception:  # noqa: BLE001
            pass
        finally:
            self._instantiated = False
            if _LOG_STORES.get(self.name) is self.log:
                del _LOG_STORES[self.name]


#: prototypes of the per-step FMI functions with plain address arguments (FmuSlave.plain)
_ACCESS = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p)
_PLAIN = {fn: _ACCESS for fn in ("fmi2GetReal", "fmi2SetReal", "fmi2GetInteger", "fmi2SetInteger",
                                 "fmi2GetBoolean", "fmi2SetBoolean")}
_PLAIN["fmi2DoStep"] = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int)


def _float_or_none(v):
    try:
        return None if v is None else float(v)
    except (TypeError, ValueError):
        return None


def _as_bool(value) -> bool:
    if isinstance(value, str):
        low = value.strip().lower()
        if low in ("true", "1", "yes", "on"):
            return True
        if low in ("false", "0", "no", "off"):
            return False
        raise ValueError(f"not a Boolean: {value!r}")
    return bool(value)


def _type_class(t: str) -> str:
    """The FMI get/set family of a variable type."""
    return "Integer" if t in _INTLIKE else t


# ----------------------------------------------------------------------------- compiled call sequences
def wrapping(getter, wrap):
    """``getter`` (``FmuSlave.plain`` or ``FmuSlave.raw``) with every function it hands out passed
    through ``wrap(fn_name, function) -> function``: to count, trace or alter the FMI calls of the
    call code built afterwards (benchmarks, tests), e.g.
    ``monkeypatch.setattr(FmuSlave, "plain", wrapping(FmuSlave.plain, count))``."""
    def patched(self, fn):
        pair = getter(self, fn)
        if pair is None:
            return None
        f, c = pair
        return wrap(fn, f), c
    return patched


def raw(slave, fn: str):
    """``(function, handle)`` calling FMI function ``fn`` of ``slave``: the ctypes function and the
    instance handle of an FMU slave (``slave.raw``), else an adapter of the slave's Python method
    with the same arguments.  Every call returns the FMI status (adapters: 0; they raise)."""
    get = getattr(slave, "raw", None)
    if get is not None:
        return get(fn)
    if fn == "fmi2DoStep":
        do_step = slave.do_step
        return (lambda c, t, h, _new: do_step(t, h) or 0), None
    method = getattr(slave, {"fmi2GetReal": "get_real", "fmi2SetReal": "set_real", "fmi2GetInteger": "get_integer",
                             "fmi2SetInteger": "set_integer", "fmi2GetBoolean": "get_boolean",
                             "fmi2SetBoolean": "set_boolean"}[fn])
    return (lambda c, vrs, n, buf: method(vrs, n, buf) or 0), None


class CallCode:
    """Straight-line code ``f(t, h, k)`` of a sequence of FMI calls (one communication step of an
    algorithm, one sample of the recorder): each call with its preallocated arguments bound as
    globals of the generated function, its status checked (``slave.check`` / ``step_status``
    raise): no attribute lookups, loops or argument objects per call."""

    def __init__(self):
        self.lines: list[str] = []
        self.env: dict = {"min": min}

    def bind(self, obj) -> str:
        name = f"_{len(self.env)}"
        self.env[name] = obj
        return name

    def call(self, slave, fn: str, args: str, t: str = "t", h: str | None = None, fc=None) -> None:
        f, c = fc or raw(slave, fn)
        F, C, S = self.bind(f), self.bind(c), self.bind(slave)
        on_bad = f"{S}.step_status(s, {t}, {h})" if fn == "fmi2DoStep" else f"{S}.check(s, {fn!r}, {t})"
        self.lines.append(f"if (s := {F}({C}, {args})) > 1: {on_bad}")

    def access(self, slave, fn: str, vrs, n: int, buf) -> None:
        """A get or set of ``n`` values (ctypes arrays ``vrs``, ``buf``): through the slave's
        :meth:`FmuSlave.plain` function with the arrays' addresses when it has one."""
        plain = getattr(slave, "plain", None)
        fc = plain(fn) if plain is not None else None
        if fc is not None:
            self.bind(vrs), self.bind(buf)  # kept alive with the code
            self.call(slave, fn, f"{ctypes.addressof(vrs)}, {n}, {ctypes.addressof(buf)}", fc=fc)
        else:
            self.call(slave, fn, f"{self.bind(vrs)}, {n}, {self.bind(buf)}")

    def move(self, route) -> None:
        """A route's get and set (a scaled route: its own move)."""
        if type(route) in (Route, _BoolRoute):
            self.access(route.src, route.fns[0], route.src_vr, route.n, route.buf)
            self.access(route.dst, route.fns[1], route.dst_vr, route.n, route.buf)
        else:
            self.lines.append(f"{self.bind(route.move)}(t)")

    def step(self, slave, h: str = "h") -> None:
        plain = getattr(slave, "plain", None)
        self.call(slave, "fmi2DoStep", f"t, {h}, 1", h=h, fc=plain("fmi2DoStep") if plain is not None else None)

    def compile(self, name: str):
        body = "".join(f"    {line}\n" for line in self.lines) or "    pass\n"
        code = compile(f"def {name}(t, h, k):\n{body}", f"<cosim {name}>", "exec")
        exec(code, self.env)  # noqa: S102 - our own generated source, no input text in it
        return self.env[name]


# ----------------------------------------------------------------------------- initialization order
def initialization_order(system: System) -> list[str]:
    """Component names in the order they leave initialization mode.

    Every init binding's source comes before its destination; otherwise the
    order of ``system.components`` is kept (a stable topological sort, so a
    system without bindings initializes in component order).  A cycle of
    bindings (including a component bound to itself) raises InputError naming it.
    """
    names = [c.name for c in system.components]
    preds: dict[str, set[str]] = {n: set() for n in names}
    for b in system.init_bindings:
        if b.src_component == b.dst_component:
            raise InputError(f"init binding {b.src} -> {b.dst}: a component cannot bind its own parameter "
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
            raise InputError(f"init bindings form a cycle among {rest}: {', '.join(cyc)}")
    return order


# ----------------------------------------------------------------------------- the execution
class Execution:
    """The instances of one system, from loading to freeing.  Use as a context manager::

        with Execution(system, stop_time=7.0) as ex:
            ex.initialize()
            for stage in ex.stages: ...
    """

    def __init__(self, system: System, *, stop_time: float, start_time: float = 0.0,
                 fmu_dir: Path | None = DEFAULT_FMU_DIR, pool: "Pool | None" = None):
        self.system = system
        self.start_time = float(start_time)
        self.stop_time = float(stop_time)
        self.fmu_dir = fmu_dir
        self.pool = pool  #: extracted FMUs and idle instances to reuse (None: own, freed at close)
        self.order = initialization_order(system)  # a cycle of init bindings fails before any FMU loads
        self.slaves: dict[str, FmuSlave] = {}
        self.stages: list[Stage] = []
        self.routes: list[Route] = []
        self._tmp: Path | None = None
        self._terminated = False
        self._bindings_by_dst: dict[str, list[Connection]] = {}

    # -- context
    def __enter__(self) -> "Execution":
        try:
            self.load()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def logs(self) -> dict[str, list[str]]:
        return {n: list(s.log) for n, s in self.slaves.items()}

    # -- loading
    def load(self) -> None:
        """Check and extract the FMUs, instantiate, set up, set parameters, build the routes."""
        from cosim.system.archive import safe_extract

        check_fmus(self.system, self.fmu_dir)
        sweep_stale()
        if self.pool is not None:
            for comp in self.system.components:
                self.slaves[comp.name] = self.pool.slave(comp.name, Path(comp.fmu).resolve())
            self.configure()
            return
        self._tmp = Path(tempfile.mkdtemp(prefix=f"imhyd-cosim-{os.getpid()}-"))
        unzipped: dict[Path, tuple[str, object]] = {}
        for comp in self.system.components:
            fmu = Path(comp.fmu).resolve()
            if fmu not in unzipped:
                md = read_fmu(fmu)  # checked: entries, size, modelDescription
                d = str(safe_extract(fmu, self._tmp / f"u{len(unzipped)}", f"{fmu} (FMU)", MissingFMUError))
                unzipped[fmu] = (d, md)
            d, md = unzipped[fmu]
            self.slaves[comp.name] = FmuSlave(comp.name, fmu, d, md)
        self.configure()

    def configure(self) -> None:
        """Set up the experiment, set the parameter values, build routes, check init bindings."""
        for comp in self.system.components:
            sl = self.slaves[comp.name]
            sl.setup(self.start_time, self.stop_time)
            for k, v in comp.parameters.items():
                var = sl.var(k)
                if var.causality not in ("parameter", "input") and var.variability != "tunable":
                    raise InputError(f"{comp.name}.{k} is a {var.causality}, not a parameter or input")
                sl.set_value(k, v)
        self._build_routes()
        self._check_bindings()

    def _build_routes(self) -> None:
        groups: dict[tuple[str, str, str], list[tuple[Var, Var, str]]] = {}
        for c in self.system.connections:
            s, d = self.slaves[c.src_component], self.slaves[c.dst_component]
            sv, dv = s.var(c.src_variable), d.var(c.dst_variable)
            if dv.causality != "input":
                raise InputError(f"connection {c.src} -> {c.dst}: {c.dst} is not an input ({dv.causality})")
            if sv.causality not in ("output", "calculatedParameter", "parameter"):
                raise InputError(f"connection {c.src} -> {c.dst}: {c.src} is a {sv.causality}, not an output")
            ts, td = _type_class(sv.type), _type_class(dv.type)
            if ts != td or ts == "String":
                raise InputError(f"connection {c.src} -> {c.dst}: type {sv.type} to {dv.type}")
            if not c.identity and ts != "Real":
                raise InputError(f"connection {c.src} -> {c.dst}: a factor/offset applies to Real values only "
                                 f"({sv.type})")
            key = (c.dst_component, c.src_component, ts if c.identity else "RealScaled")
            groups.setdefault(key, []).append((sv, dv, c.src, c))
        by_dst: dict[str, list[Route]] = {c.name: [] for c in self.system.components}
        # every Real route's buffer is a slice of one array, so that an observer can check all
        # connected values at once (cosim.observers.DivergenceGuard)
        n_real = sum(len(p) for (_, _, typ), p in groups.items() if typ.startswith("Real"))
        self.real_buffer = (ctypes.c_double * max(n_real, 1))()
        self.real_names: list[str] = []
        for (dst, src, typ), pairs in groups.items():
            if typ.startswith("Real"):
                n = len(pairs)
                buf = (ctypes.c_double * n).from_buffer(self.real_buffer, 8 * len(self.real_names))
                self.real_names += [p[2] for p in pairs]
                args = (self.slaves[src], self.slaves[dst], [p[0].vr for p in pairs], [p[1].vr for p in pairs])
                if typ == "Real":
                    r = Route(*args, "Real", buf=buf, names=[p[2] for p in pairs])
                else:
                    r = _ScaledRoute(*args, [p[3] for p in pairs], buf=buf, names=[p[2] for p in pairs])
            elif typ == "Boolean":  # moved as C int through the Boolean functions
                r = _BoolRoute(self.slaves[src], self.slaves[dst], [p[0].vr for p in pairs],
                               [p[1].vr for p in pairs], names=[p[2] for p in pairs])
            else:
                r = Route(self.slaves[src], self.slaves[dst], [p[0].vr for p in pairs], [p[1].vr for p in pairs],
                          typ, names=[p[2] for p in pairs])
            if typ.startswith("Real"):
                r.at = len(self.real_names) - len(pairs)
            by_dst[dst].append(r)
            self.routes.append(r)
        self.stages = [Stage(self.slaves[c.name], by_dst[c.name]) for c in self.system.components]

    def _check_bindings(self) -> None:
        self._bindings_by_dst = {c.name: [] for c in self.system.components}
        for b in self.system.init_bindings:
            sv = self.slaves[b.src_component].var(b.src_variable)
            dv = self.slaves[b.dst_component].var(b.dst_variable)
            if sv.causality not in ("output", "calculatedParameter"):
                raise InputError(f"init binding {b.src} -> {b.dst}: the source is a {sv.causality}, "
                                 f"not an output or calculatedParameter")
            if dv.causality != "parameter" or dv.variability not in ("fixed", "tunable"):
                raise InputError(f"init binding {b.src} -> {b.dst}: the destination is a {dv.variability} "
                                 f"{dv.causality}, not a fixed or tunable parameter")
            if _type_class(sv.type) != _type_class(dv.type):
                raise InputError(f"init binding {b.src} -> {b.dst}: type {sv.type} to {dv.type}")
            self._bindings_by_dst[b.dst_component].append(b)

    # -- initialization
    def initialize(self) -> None:
        """Enter initialization mode everywhere, propagate, apply init bindings, leave it in order."""
        for st in self.stages:
            st.slave.enter_initialization()
        for _ in range(2):  # propagate initial outputs along the connections (two passes settle a chain)
            for st in self.stages:
                for r in st.inputs:
                    r.move(self.start_time)
        exited: set[str] = set()
        by_name = {st.name: st for st in self.stages}
        for name in self.order:
            sl = self.slaves[name]
            for b in self._bindings_by_dst[name]:
                # the source has left initialization mode: its value is computed; the destination's
                # fixed parameter may still be set (FMI 2.0: initialization mode, initial = exact)
                sl.set_value(b.dst_variable, self.slaves[b.src_component].get_value(b.src_variable))
            for r in by_name[name].inputs:  # inputs from instances whose initial outputs are final
                if r.src.name in exited:
                    r.move(self.start_time)
            sl.exit_initialization()
            exited.add(name)

    def terminate(self) -> None:
        for sl in self.slaves.values():
            sl.terminate()
        self._terminated = True

    def close(self) -> None:
        """Free every instance and remove the extracted files (idempotent).  With a pool, the
        instances of a run that ended with :meth:`terminate` go back to it (reset) instead."""
        for sl in self.slaves.values():
            if self.pool is not None and self._terminated:
                self.pool.release(sl)
            elif self.pool is not None:
                self.pool.discard(sl)
            else:
                sl.free()
        self.slaves = {}
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    # -- multirate
    def rates(self, dt: float, multirate: bool = True) -> tuple[list[int], list[str]]:
        """Each component's rate for a run with system step ``dt`` (m: it steps every m-th step,
        from ``Component.step``; 1 everywhere when not ``multirate``) and notes.

        A step given as a number must be a multiple of ``dt`` (InputError naming the component);
        a step given as a parameter name (``"sample_time"``) takes that parameter's value in this
        run (set, else declared); when it is none or not a multiple of ``dt`` the component runs at
        ``dt`` and a note says so."""
        from cosim.system.model import rate_of

        out, notes = [], []
        for comp in self.system.components:
            st = comp.step if multirate else None
            if st is None:
                out.append(1)
                continue
            if not isinstance(st, str):
                m = rate_of(st, dt)
                if m is None:
                    raise InputError(f"component {comp.name!r}: step {st!r} s is not a positive multiple of the "
                                     f"run's step {dt!r} s (give another step, or run single-rate)")
                out.append(m)
                continue
            sl = self.slaves[comp.name]
            value = comp.parameters.get(st)
            if value is None:
                try:
                    sl.var(st)
                except InputError:
                    notes.append(f"{comp.name}: no parameter {st!r} for its step: stepped at the system step")
                    out.append(1)
                    continue
                getter = getattr(sl, "start_value", None)
                value = getter(st) if getter is not None else sl.get_value(st)
            try:
                value = float(value)
            except (TypeError, ValueError):
                value = math.nan
            m = rate_of(value, dt) if math.isfinite(value) and value > 0 else None
            if m is None:
                notes.append(f"{comp.name}: {st} = {value:g} s is not a multiple of the step {dt:g} s: stepped at "
                             f"the system step")
                m = 1
            out.append(m)
        return out, notes

    # -- helpers for algorithms and observers
    def bounds(self, names: Sequence[str]) -> tuple[list[float], list[float]]:
        """Declared (min, max) of each "instance.variable" (-inf/inf where undeclared)."""
        lo, hi = [], []
        for name in names:
            inst, var = name.split(".", 1)
            v = self.slaves[inst].var(var)
            lo.append(-math.inf if v.min is None else v.min)
            hi.append(math.inf if v.max is None else v.max)
        return lo, hi


class _BoolRoute(Route):
    """A route of Boolean values (fmi2GetBoolean / fmi2SetBoolean)."""

    __slots__ = ()

    def __init__(self, src, dst, src_vrs, dst_vrs, names=()):
        super().__init__(src, dst, src_vrs, dst_vrs, "Integer", names=names)
        self.typ = "Boolean"
        self._get = src.get_boolean
        self._set = dst.set_boolean
        self.fns = ("fmi2GetBoolean", "fmi2SetBoolean")


class _ScaledRoute(Route):
    """Real values moved as ``dst = factor * src + offset`` (SSP unit conversion / linear transformation).
    The source values stay in ``buf`` (checked by the divergence guard against the source's bounds)."""

    __slots__ = ("out", "factor", "offset")

    def __init__(self, src, dst, src_vrs, dst_vrs, conns, buf=None, names=()):
        super().__init__(src, dst, src_vrs, dst_vrs, "Real", buf=buf, names=names)
        self.out = (ctypes.c_double * self.n)()
        self.factor = [float(c.factor) for c in conns]
        self.offset = [float(c.offset) for c in conns]

    def move(self, t: float = 0.0) -> None:
        self._get(self.src_vr, self.n, self.buf, t)
        buf, out, a, b = self.buf, self.out, self.factor, self.offset
        for i in range(self.n):
            out[i] = a[i] * buf[i] + b[i]
        self._set(self.dst_vr, self.n, self.out, t)


# ----------------------------------------------------------------------------- reuse across runs
class Pool:
    """Extracted FMUs and idle FMU instances, reused across runs in one process (sweeps).

    Each FMU file is extracted once, keyed by its contents (SHA-256; looked up by path, mtime
    and size, so an unchanged file is not hashed again): every run then loads the same
    library files, and the process maps pythonfmu's library (which the FMUs' loader never
    unmaps, docs/fmu.md) once instead of once per run.  With ``instances`` an instance of a
    run that ended normally is kept, reset (fmi2Reset), and handed to the next run of the
    same FMU contents and instance name, which sets up the experiment and the parameters again
    (:meth:`Execution.configure`): after fmi2Reset an instance is as freshly instantiated
    (FMI 2.0), and the runs are bit-identical to fresh ones (tests/test_cosim_pool.py).  An
    instance of a failed or interrupted run is freed, never reused.

    ``instances``: True (every FMU), ``"ours"`` (FMUs built by build_fmu.py, which carry
    ``resources/imhyd_native.cfg``; the default: their reset is tested) or False.  ``limit``:
    idle instances kept at most (the oldest are freed).  Use it as the ``execution`` of
    :func:`cosim.master.simulate`::

        pool = Pool()
        for value in sweep:
            simulate(system_for(value), execution=pool)
        pool.close()          # or `with Pool() as pool:`; at the latest at interpreter exit

    :func:`shared_pool` is the one ``simulate`` uses by default.
    """

    def __init__(self, *, instances: bool | str = "ours", limit: int = 64):
        if instances not in (True, False, "ours"):
            raise InputError(f"Pool(instances=...) must be True, False or 'ours', got {instances!r}")
        self.instances = instances
        self.limit = int(limit)
        self._dir: Path | None = None
        self._keys: dict[tuple, str] = {}  # (path, mtime_ns, size) -> sha256
        self._fmus: dict[str, tuple[str, object, bool]] = {}  # sha256 -> (folder, modelDescription, reusable)
        self._idle: dict[tuple[str, str], FmuSlave] = {}  # (sha256, instance name) -> reset instance
        self._sha_of: dict[int, str] = {}  # id(slave) -> sha256 of its FMU
        self.created = 0  #: instances created
        self.reused = 0  #: instances handed out again
        import atexit

        atexit.register(self.close)

    # -- as simulate's `execution`
    def __call__(self, system: System, **kw) -> Execution:
        return Execution(system, pool=self, **kw)

    def __enter__(self) -> "Pool":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- FMU files
    def _sha(self, fmu: Path) -> str:
        import hashlib

        try:
            st = fmu.stat()
        except OSError as exc:
            raise MissingFMUError(f"{fmu}: {exc}") from None
        key = (str(fmu), st.st_mtime_ns, st.st_size)
        sha = self._keys.get(key)
        if sha is None:
            h = hashlib.sha256()
            with open(fmu, "rb") as fh:
                for block in iter(lambda: fh.read(1 << 20), b""):
                    h.update(block)
            sha = self._keys[key] = h.hexdigest()
        return sha

    def extracted(self, fmu: Path) -> tuple[str, str, object]:
        """(sha256, folder, modelDescription) of an FMU file, extracted on first use."""
        from cosim.system.archive import safe_extract

        sha = self._sha(fmu)
        if sha not in self._fmus:
            md = read_fmu(fmu)  # checked: entries, size, modelDescription
            if self._dir is None:
                self._dir = Path(tempfile.mkdtemp(prefix=f"imhyd-cosim-{os.getpid()}-pool-"))
            d = safe_extract(fmu, self._dir / f"u{len(self._fmus)}", f"{fmu} (FMU)", MissingFMUError)
            ours = (d / "resources" / "imhyd_native.cfg").is_file()
            reusable = self.instances is True or (self.instances == "ours" and ours)
            self._fmus[sha] = (str(d), md, reusable)
        d, md, _ = self._fmus[sha]
        return sha, d, md

    # -- instances
    def slave(self, name: str, fmu: Path) -> FmuSlave:
        """An instance of ``fmu`` named ``name``: an idle one (reset) or a new one."""
        sha, d, md = self.extracted(fmu)
        sl = self._idle.pop((sha, name), None)
        if sl is not None and name not in _LOG_STORES:
            sl.fmu_path = Path(fmu)
            sl.log.clear()
            _LOG_STORES[name] = sl.log
            _callbacks()  # re-target fmpy's one logger proxy at ours (another host may have moved it)
            self.reused += 1
        else:
            if sl is not None:  # the name is in use by an instance outside the pool
                sl.free()
            sl = FmuSlave(name, fmu, d, md)
            self.created += 1
        self._sha_of[id(sl)] = sha
        return sl

    def release(self, sl: FmuSlave) -> None:
        """Take back the instance of a run that ended normally: reset and keep it, or free it."""
        sha = self._sha_of.pop(id(sl), None)
        if sha is None or not self._fmus.get(sha, (None, None, False))[2] or not getattr(sl, "_instantiated", False):
            sl.free()
            return
        try:
            status = sl.fns["fmi2Reset"](sl._c)
        except Exception:  # noqa: BLE001
            status = 3
        if status > 1:
            sl.free()
            return
        _LOG_STORES.pop(sl.name, None)  # idle: the name is free for other instances
        old = self._idle.pop((sha, sl.name), None)
        if old is not None:
            old.free()
        self._idle[(sha, sl.name)] = sl
        while len(self._idle) > self.limit:
            self._idle.pop(next(iter(self._idle))).free()

    def discard(self, sl: FmuSlave) -> None:
        """Free the instance of a failed or interrupted run (never reused)."""
        self._sha_of.pop(id(sl), None)
        sl.free()

    def close(self) -> None:
        """Free the idle instances and remove the extracted files (idempotent)."""
        idle, self._idle = self._idle, {}
        if idle:
            _callbacks()  # fmpy's logger proxy at ours: a message at free must not reach a freed logger
        for sl in idle.values():
            sl.free()
        self._fmus.clear()
        self._keys.clear()
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None


_SHARED: Pool | None = None


def shared_pool() -> Pool:
    """The process's pool (:class:`Pool` with its defaults), created on first use."""
    global _SHARED
    if _SHARED is None:
        _SHARED = Pool()
    return _SHARED
