"""Reusable base class for the project's pythonfmu co-simulation slaves.

An FMU of this project is one small module ``fmu_src/imhyd_<name>.py`` holding
one subclass of :class:`ModelFmu`.  The subclass declares its interface as a
list of :class:`Var` and implements two hooks; it holds no equations (those
live in :mod:`models`)::

    from fmu_src.fmubase import ModelFmu, Var
    from models.dutycycle import DutyCycle as _Table

    class DutyCycle(ModelFmu):
        description = "operator command and external load from a table"
        variables = (
            Var("table", "parameter", "fixed", "0 0 0", None, "t v_cmd F_ext [M_ext] rows"),
            Var("v_cmd", "output", "continuous", None, "m/s", "commanded piston velocity"),
        )

        def build(self):                # exit_initialization_mode: parameters -> model
            self.model = _Table.from_text(self.table)
            self.v_cmd = self.model.at(self.start_time)[0]

        def step(self, t, dt):          # advance from t to t + dt, set outputs
            self.v_cmd = self.model.at(t + dt)[0]

What the base class does for every FMU:

* registers the variables in declaration order (value references 0, 1, ...),
  each as an attribute of the instance holding its start value;
* ``exit_initialization_mode`` calls :meth:`ModelFmu.build`; a
  :class:`models.machines.ParameterError` (or any other exception) is logged
  with status *error* and the message names the parameter (a ParameterError in the
  category ``ParameterError.LOG_CATEGORY``: the master reports it as bad input).  The native shim
  (fmu_src/native/imhyd_shim.c) turns a logged error into the fmi2Error return
  value, because pythonfmu's own binary can only return fmi2OK or (for an
  escaping exception) fmi2Fatal and then corrupts its instance;
* ``do_step`` checks every Real input for NaN/inf first (policy
  ``bad_input_policy``: ``"discard"`` logs and returns fmi2Discard,
  ``"safe"`` calls :meth:`ModelFmu.safe_output`, logs a warning and
  continues), then calls :meth:`ModelFmu.step`; any exception is logged and
  the step returns fmi2Error.  No exception ever leaves the Python side;
* fmi2Get*/fmi2Set* (what pythonfmu's C++ calls per step): one accessor compiled
  per list of value references on first use, shared by the class's instances;
  anything it does not cover takes pythonfmu's per-variable path with the checks
  (docs/fmu.md, "What the base class guarantees");
* FMU state (fmi2Get/SetFMUstate, serialization): every registered variable,
  the communication time, the initialisation flag and the model's internal
  state array (``get_state()``/``set_state()`` of ``self.model``, or the
  overridable :meth:`ModelFmu.get_internal_state` /
  :meth:`ModelFmu.set_internal_state`) -- so integrator, valve and controller
  memory round-trip exactly (floats are serialized with ``repr`` precision);
* fmi2Reset: pythonfmu builds a fresh Python instance, so every attribute
  returns to its start value.
"""
from __future__ import annotations

import json
import math
import traceback
from dataclasses import dataclass
from typing import Any, ClassVar, Optional, Sequence

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

from models.machines import ParameterError


def _preload_shared_packages() -> None:
    """Import every module of ``models`` and ``fmu_src`` now, while this FMU's folder exists.

    All FMUs in one process share one imported ``models``/``fmu_src`` (Python
    caches packages by name), taken from the resources folder of the first FMU
    that loaded.  Importers such as ``fmpy.simulate_fmu`` delete that folder
    when the FMU is freed; a module imported lazily afterwards (by a second FMU
    of another kind) would then fail to import.  Importing everything at the
    first load removes the dependency on the folder (data files are looked up
    in each instance's own resources, see fmu_src/resources.py).  Plot and
    command-line modules (matplotlib) are skipped.
    """
    import importlib
    import pkgutil

    import fmu_src
    import models

    for pkg in (models, fmu_src):
        for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            leaf = info.name.rsplit(".", 1)[-1]
            if leaf in ("plots", "examples", "__main__") or leaf.startswith("imhyd_"):
                continue
            importlib.import_module(info.name)


__all__ = ["Var", "ModelFmu", "STATE_FORMAT"]

#: version tag of the serialized FMU state (bump when the layout changes)
STATE_FORMAT = "imhyd-fmustate-2"  # 2: the loads' port work (W_port) in their internal state

_CAUSALITIES = {c.name: c for c in Fmi2Causality}
_VARIABILITIES = {v.name: v for v in Fmi2Variability}
_INITIALS = {i.name: i for i in Fmi2Initial}
_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}


@dataclass(frozen=True)
class Var:
    """Declaration of one FMU variable.

    name:        identifier (also the instance attribute that holds the value)
    causality:   "parameter", "calculatedParameter", "input", "output", "local"
    variability: "constant", "fixed", "tunable", "discrete", "continuous"
    start:       start value (None for calculated outputs); its Python type
                 picks the FMI type unless ``type`` is given: float -> Real,
                 bool -> Boolean, int -> Integer, str -> String
    unit:        SI unit string of a Real (see build_fmu.UNITS), None if none
    description: one line for modelDescription.xml
    type:        "Real", "Integer", "Boolean" or "String" (None: from start)
    initial:     "exact", "approx", "calculated" or None (FMI default)
    """

    name: str
    causality: str
    variability: str
    start: Any = None
    unit: Optional[str] = None
    description: str = ""
    type: Optional[str] = None
    initial: Optional[str] = None

    def fmi_type(self) -> str:
        if self.type is not None:
            if self.type not in _TYPES:
                raise ValueError(f"Var {self.name}: type must be one of {sorted(_TYPES)}, got {self.type!r}")
            return self.type
        if isinstance(self.start, bool):
            return "Boolean"
        if isinstance(self.start, int):
            return "Integer"
        if isinstance(self.start, str):
            return "String"
        return "Real"

    def check(self) -> None:
        if not self.name.isidentifier():
            raise ValueError(f"Var name must be a Python identifier, got {self.name!r}")
        if self.causality not in _CAUSALITIES:
            raise ValueError(f"Var {self.name}: causality {self.causality!r} not in {sorted(_CAUSALITIES)}")
        if self.variability not in _VARIABILITIES:
            raise ValueError(f"Var {self.name}: variability {self.variability!r} not in {sorted(_VARIABILITIES)}")
        if self.initial is not None and self.initial not in _INITIALS:
            raise ValueError(f"Var {self.name}: initial {self.initial!r} not in {sorted(_INITIALS)}")
        if self.causality in ("parameter", "input") and self.start is None:
            raise ValueError(f"Var {self.name}: a {self.causality} needs a start value")
        if self.unit is not None and self.fmi_type() != "Real":
            raise ValueError(f"Var {self.name}: only Real variables carry a unit")

    def default(self) -> Any:
        """Value the attribute holds before anything is computed."""
        if self.start is not None:
            return self.start
        return {"Real": 0.0, "Integer": 0, "Boolean": False, "String": ""}[self.fmi_type()]


#: the fast call path's kinds: get/set of Real, Integer, Boolean -> FMI type, conversion
_KIND_TYPE = {"r": "Real", "i": "Integer", "b": "Boolean"}
_KIND_CONV = {"r": "float", "i": "int", "b": "bool"}
_CLASS_CALLS: dict = {}
#: compiled accessors kept per class and kind at most (a host asking for ever new lists of value
#: references gets the per-variable path for the rest, not an unbounded cache)
_MAX_CALLS = 256


def _class_calls(cls) -> dict:
    """The compiled accessors of a ModelFmu class: kind ("gr", "gi", "gb", "sr", "si", "sb") ->
    {tuple of value references: function}.  Value references and variables are per class."""
    calls = _CLASS_CALLS.get(cls)
    if calls is None:
        calls = _CLASS_CALLS[cls] = {k: {} for k in ("gr", "gi", "gb", "sr", "si", "sb")}
    return calls


def _compiled(src: str, name: str):
    env: dict = {}
    exec(compile(src, f"<imhyd fmi {name}>", "exec"), env)  # noqa: S102 - generated from variable names
    return env[name]


def _tuple_getter(names):
    """A function s -> tuple of the attributes ``names`` of s (also for one name)."""
    from operator import attrgetter

    if len(names) == 1:
        n = names[0]
        return lambda s: (getattr(s, n),)
    return attrgetter(*names)


def _jsonable(value: Any) -> Any:
    """Plain Python value (numpy scalars -> float/int/bool) for JSON."""
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    if hasattr(value, "item"):
        return value.item()
    return value


class ModelFmu(Fmi2Slave):
    """Base of every project FMU: declarative variables, safe FMI boundary, full FMU state."""

    #: FMU interface, in value-reference order
    variables: ClassVar[Sequence[Var]] = ()
    #: what do_step does with a NaN/inf Real input: "discard" or "safe"
    bad_input_policy: ClassVar[str] = "discard"
    #: the inputs build() reads (e.g. a load's external force for its hold start): True (all),
    #: False (none) or a tuple of names; exit_initialization_mode reuses the enter's build when
    #: none of them and no parameter was changed in between
    build_reads_inputs: ClassVar[Any] = True
    #: pythonfmu's categories and the one of a refused parameter value (models.machines.ParameterError)
    log_categories = {**Fmi2Slave.log_categories,
                      ParameterError.LOG_CATEGORY: "A parameter value the FMU refuses at fmi2ExitInitializationMode; "
                                           "the message names the parameter and its value (bad input, not a "
                                           "broken FMU)"}
    #: model author / license strings for modelDescription.xml
    author = "imhydraulics project"
    license = "MIT"
    version = "0.1.0"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.model: Any = None
        self.start_time: float = 0.0
        self.stop_time: Optional[float] = None
        self.time: float = 0.0
        self.initialized: bool = False
        self._var_by_name = {}
        for var in self.variables:
            var.check()
            if var.name in self._var_by_name:
                raise ValueError(f"duplicate variable {var.name!r} in {type(self).__name__}")
            self._var_by_name[var.name] = var
            setattr(self, var.name, var.default())
            cls = _TYPES[var.fmi_type()]
            kw = dict(causality=_CAUSALITIES[var.causality],
                      variability=_VARIABILITIES[var.variability],
                      description=var.description or None)
            if var.initial is not None:
                kw["initial"] = _INITIALS[var.initial]
            if var.start is not None and var.causality not in ("parameter", "input"):
                kw.setdefault("initial", Fmi2Initial.exact)
            sv = cls(var.name, **kw)
            # pythonfmu's Real.to_xml writes start with "%.16g": 16 digits lose
            # the last bit of some doubles; build_fmu rewrites start with repr.
            self.register_variable(sv, nested=False)
        self._real_inputs = [v.name for v in self.variables
                             if v.causality == "input" and v.fmi_type() == "Real"]
        # the fast FMI call path (_fast_get, _fast_set, do_step's screen): compiled accessors per
        # value-reference list, shared by every instance of the class
        self._calls = _class_calls(type(self))
        self._screened = None  # the _real_inputs list the screen was made for
        self._screen = None
        self._built_from = None  # what the build at enter_initialization_mode was made from
        self._build_reads = None

    # ------------------------------------------------------------------ hooks
    def build(self) -> None:
        """Create ``self.model`` from the parameters and set the initial outputs.

        Called in exit_initialization_mode.  Raise models.machines.ParameterError
        for a non-physical parameter value (the message names it).
        """

    def step(self, t: float, dt: float) -> None:  # pragma: no cover - abstract
        """Advance from t to t + dt and set the outputs."""
        raise NotImplementedError

    def safe_output(self) -> None:
        """Set the outputs to their safe values (policy "safe")."""

    def get_internal_state(self) -> list:
        """Internal memory beyond the registered variables, as a flat list of floats."""
        getter = getattr(self.model, "get_state", None)
        if getter is None:
            return []
        return [float(x) for x in getter()]

    def set_internal_state(self, state: list) -> None:
        setter = getattr(self.model, "set_state", None)
        if setter is not None:
            import numpy as np
            setter(np.array(state, dtype=float))
        elif state:
            raise ValueError(f"{type(self).__name__}: model has no set_state() but the FMU state holds "
                             f"{len(state)} internal values")

    # ---------------------------------------------------------------- logging
    def _log_exc(self, where: str, exc: BaseException, status: Fmi2Status = Fmi2Status.error,
                 category: Optional[str] = None) -> None:
        tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
        self.log(f"{type(self).__name__} {self.instance_name}: {where}: {tb}", status, category)

    # ------------------------------------------------------------ FMI calls
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        try:
            self.start_time = float(start_time)
            self.time = self.start_time
            self.stop_time = None if stop_time is None else float(stop_time)
        except Exception as exc:  # never let an exception reach pythonfmu's C++
            self._log_exc("setup_experiment", exc)

    def enter_initialization_mode(self):
        # FMI 2.0: outputs declared calculated in InitialUnknowns are readable in initialization
        # mode; build from the parameters set so far, so that a host propagating values during
        # initialization (FMPy's container FMU does) reads the real initial outputs, not 0.  A
        # parameter error here is reported by exit_initialization_mode, which builds again with
        # whatever was set in between (e.g. an init binding).
        # exit_initialization_mode reuses this build when nothing build() reads has changed since
        # (the parameters and the inputs of build_reads_inputs): the same values give the same
        # model, and a build costs milliseconds (machine file, kernels)
        try:
            self.build()
            self._built_from = self._build_key()
        except Exception:  # noqa: BLE001 - reported at exit_initialization_mode
            self.model = None
            self._built_from = None

    def _build_key(self) -> tuple:
        """What build() reads, exactly (floats by their bits: -0.0, NaN payloads)."""
        names = self._build_reads
        if names is None:
            reads = self.build_reads_inputs
            names = self._build_reads = tuple(
                v.name for v in self.variables
                if v.causality == "parameter" or (v.causality == "input" and (
                    reads is True or (not isinstance(reads, bool) and v.name in reads))))
        return (self.start_time,) + tuple(
            (type(x), x.hex()) if type(x) is float else (type(x), x) for x in map(self.__getattribute__, names))

    def exit_initialization_mode(self):
        try:
            built, self._built_from = self._built_from, None
            if built is None or self.model is None or built != self._build_key():
                self.build()
            self.initialized = True
        except Exception as exc:
            self.initialized = False
            # a refused parameter, unless an input the build read is not finite (an upstream FMU's
            # initial output, e.g. a held load's NaN F_ext: not the user's parameters)
            refused = isinstance(exc, ParameterError) and self._inputs_finite()
            self._log_exc("exit_initialization_mode (parameter check)", exc,
                          category=ParameterError.LOG_CATEGORY if refused else None)

    def _inputs_finite(self) -> bool:
        try:
            return all(math.isfinite(getattr(self, n)) for n in self._real_inputs)
        except Exception:  # noqa: BLE001 - a non-number input: not finite
            return False

    def do_step(self, current_time, step_size):
        try:
            if not self.initialized:
                self.log(f"{type(self).__name__} {self.instance_name}: do_step before a successful "
                         f"initialization (see the earlier error)", Fmi2Status.error)
                return False
            t, dt = float(current_time), float(step_size)
            if not (math.isfinite(t) and math.isfinite(dt) and dt >= 0.0):
                self.log(f"do_step: bad communication point t={t!r}, step size={dt!r}", Fmi2Status.error)
                return False
            ri = self._real_inputs
            if ri:
                if ri is not self._screened:  # a subclass may change the list (e.g. in build)
                    self._screen, self._screened = _tuple_getter(ri), ri
                try:  # one sum: finite when every input is (an overflow to inf takes the loop below)
                    ok = math.isfinite(sum(self._screen(self)))
                except Exception:  # noqa: BLE001 - a non-number: the loop below names it
                    ok = False
                if not ok:
                    bad = self._screen_inputs(t, dt)
                    if bad is not None:
                        return bad
            self.step(t, dt)
            self.time = t + dt
            return True
        except Exception as exc:
            self._log_exc(f"do_step at t = {current_time!r}", exc)
            return False

    def _screen_inputs(self, t, dt):
        """The NaN screen, input by input in declaration order: None when every Real input is
        finite, else what do_step returns (after the policy's log message and safe output)."""
        for name in self._real_inputs:
            value = getattr(self, name)
            try:
                ok = math.isfinite(value)
            except TypeError:
                ok = False
            if not ok:
                msg = (f"{type(self).__name__} {self.instance_name}: input {name} = {value!r} "
                       f"at t = {t!r}")
                if self.bad_input_policy == "safe":
                    self.safe_output()
                    self.log(msg + ": safe output", Fmi2Status.warning)
                    self.time = t + dt
                    return True
                self.log(msg + ": step discarded", Fmi2Status.discard)
                return False
        return None

    def terminate(self):
        pass

    # pythonfmu's getters/setters raise on a wrong value reference; make them log instead
    def _guard(self, name, fn, *args):
        try:
            return fn(*args)
        except Exception as exc:
            self._log_exc(name, exc)
            return None

    # The getters and setters below are what pythonfmu's C++ calls for fmi2Get*/fmi2Set* (a list
    # of value references, and of values; a getter must return a list of as many values).  Fast
    # path: one accessor compiled per list of value references (straight-line attribute reads with
    # the conversion pythonfmu applies: float/int/bool), made when every reference is one of this
    # class's own variables of the right type (setters: an input or a tunable parameter, settable
    # at any time); anything else takes pythonfmu's per-variable path with the checks and messages
    # as before.  Whatever goes wrong in the fast path is redone on that path (so it is logged the
    # same way and never reaches the C++).
    def get_real(self, vrs):
        try:
            key = tuple(vrs)
            fn = self._calls["gr"].get(key) or self._fast_get("gr", key)
            if fn is not None:
                return fn(self)
        except Exception:  # noqa: BLE001 - a value that does not convert: the checked path
            pass
        r = self._guard("get_real", super().get_real, vrs)
        return [math.nan] * len(vrs) if r is None else r

    def get_integer(self, vrs):
        try:
            key = tuple(vrs)
            fn = self._calls["gi"].get(key) or self._fast_get("gi", key)
            if fn is not None:
                return fn(self)
        except Exception:  # noqa: BLE001
            pass
        r = self._guard("get_integer", super().get_integer, vrs)
        return [0] * len(vrs) if r is None else r

    def get_boolean(self, vrs):
        try:
            key = tuple(vrs)
            fn = self._calls["gb"].get(key) or self._fast_get("gb", key)
            if fn is not None:
                return fn(self)
        except Exception:  # noqa: BLE001
            pass
        r = self._guard("get_boolean", super().get_boolean, vrs)
        return [False] * len(vrs) if r is None else r

    def get_string(self, vrs):
        r = self._guard("get_string", super().get_string, vrs)
        return [""] * len(vrs) if r is None else r

    def _settable(self, what: str, vrs) -> bool:
        """FMI 2.0: only inputs, parameters (fixed ones before initialization ends, tunable ones
        any time) may be set; anything else is fmi2Error (logged as an error: the loader
        returns that status), not a silent change of an output until the next step."""
        bad = []
        for vr in vrs:
            sv = self.vars.get(vr)
            var = None if sv is None else self._var_by_name.get(sv.name)
            if var is None:
                continue  # an unknown value reference: pythonfmu's own error
            if var.causality not in ("input", "parameter"):
                bad.append(f"{var.name} (an {var.causality})")
            elif var.causality == "parameter" and var.variability == "fixed" and self.initialized:
                bad.append(f"{var.name} (a fixed parameter, after initialization)")
        if bad:
            self.log(f"{type(self).__name__} {self.instance_name}: {what}: cannot set {', '.join(bad)}",
                     Fmi2Status.error)
            return False
        return True

    def set_real(self, vrs, values):
        try:
            key = tuple(vrs)
            fn = self._calls["sr"].get(key) or self._fast_set("sr", key)
            if fn is not None and len(values) == len(key):
                return fn(self, values)  # converts every value before it assigns any
        except Exception:  # noqa: BLE001 - a value that does not convert: the checked path below
            pass
        if self._settable("fmi2SetReal", vrs):
            try:
                values = [float(v) for v in values]
            except Exception as exc:  # noqa: BLE001
                self._log_exc("set_real", exc)
                return None
            self._guard("set_real", super().set_real, vrs, values)

    def set_integer(self, vrs, values):
        try:
            key = tuple(vrs)
            fn = self._calls["si"].get(key) or self._fast_set("si", key)
            if fn is not None and len(values) == len(key):
                return fn(self, values)
        except Exception:  # noqa: BLE001
            pass
        if self._settable("fmi2SetInteger", vrs):
            self._guard("set_integer", super().set_integer, vrs, values)

    def set_boolean(self, vrs, values):
        try:
            key = tuple(vrs)
            fn = self._calls["sb"].get(key) or self._fast_set("sb", key)
            if fn is not None and len(values) == len(key):
                return fn(self, values)
        except Exception:  # noqa: BLE001
            pass
        if self._settable("fmi2SetBoolean", vrs):
            self._guard("set_boolean", super().set_boolean, vrs, values)

    def _names_of(self, kind: str, vrs, settable: bool):
        """The attribute names of ``vrs`` when each is this class's own variable of the type of
        ``kind`` (and, ``settable``, an input or a tunable parameter); else None."""
        want = _KIND_TYPE[kind[1]]
        names = []
        for vr in vrs:
            if not isinstance(vr, int):
                return None
            sv = self.vars.get(vr)
            var = None if sv is None else self._var_by_name.get(sv.name)
            if var is None or var.fmi_type() != want or sv.local_name != var.name:
                return None
            if settable and not (var.variability != "constant" and (
                    var.causality == "input" or (var.causality == "parameter" and var.variability == "tunable"))):
                return None
            names.append(var.name)
        return names

    def _fast_get(self, kind: str, vrs):
        """The compiled getter of ``vrs`` (made and kept on first use), or None."""
        try:
            key = tuple(vrs)
            names = self._names_of(kind, key, False)
            if names is None or len(self._calls[kind]) >= _MAX_CALLS:
                return None
            conv = _KIND_CONV[kind[1]]
            body = ", ".join(f"{conv}(s.{n})" for n in names)
            fn = _compiled(f"def get(s, {conv}={conv}):\n    return [{body}]\n", "get")
            self._calls[kind][key] = fn
            return fn
        except Exception:  # noqa: BLE001 - never let the fast path fail a call
            return None

    def _fast_set(self, kind: str, vrs):
        """The compiled setter of ``vrs``: every value converted, then assigned (so a value that
        does not convert changes nothing); None when ``vrs`` needs the checked path."""
        try:
            key = tuple(vrs)
            names = self._names_of(kind, key, True)
            if not names or len(self._calls[kind]) >= _MAX_CALLS:
                return None
            targets = ", ".join(f"s.{n}" for n in names)
            if kind == "sr":  # as set_real's checked path: float() of every value
                src = f"def set(s, v, float=float, map=map):\n    {targets}, = map(float, v)\n"
            else:  # pythonfmu assigns Integer and Boolean values as it gets them (the C++ gives int/bool)
                src = f"def set(s, v):\n    {targets}, = v\n"
            fn = _compiled(src, "set")
            self._calls[kind][key] = fn
            return fn
        except Exception:  # noqa: BLE001
            return None

    def set_string(self, vrs, values):
        if self._settable("fmi2SetString", vrs):
            self._guard("set_string", super().set_string, vrs, values)

    # ------------------------------------------------------------- FMU state
    def _get_fmu_state(self):
        try:
            return {
                "format": STATE_FORMAT,
                "vars": {v.name: _jsonable(getattr(self, v.name)) for v in self.variables},
                "time": self.time,
                "start_time": self.start_time,
                "stop_time": self.stop_time,
                "initialized": self.initialized,
                "internal": self.get_internal_state() if self.initialized else [],
            }
        except Exception as exc:
            self._log_exc("get_fmu_state", exc)
            return {"format": "invalid"}

    def _set_fmu_state(self, state):
        self._built_from = None  # a restored state: exit_initialization_mode builds again
        try:
            if not isinstance(state, dict) or state.get("format") != STATE_FORMAT:
                raise ValueError(f"not an FMU state of this FMU (format {state.get('format')!r})")
            unknown = set(state["vars"]) - set(self._var_by_name)
            if unknown:
                raise ValueError(f"FMU state has unknown variables {sorted(unknown)}")

            def restore_vars():
                for name, value in state["vars"].items():
                    setattr(self, name, value)

            restore_vars()
            self.time = state["time"]
            self.start_time = state["start_time"]
            self.stop_time = state["stop_time"]
            if state["initialized"]:
                if self.model is None or not self.initialized:
                    self.build()   # from the parameters restored above
                    restore_vars()  # build() sets initial outputs: restore them again
                self.initialized = True
                self.set_internal_state(list(state["internal"]))
            else:
                self.model = None
                self.initialized = False
        except Exception as exc:
            self._log_exc("set_fmu_state", exc)

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        # allow_nan: a NaN output is a legal value to restore
        return json.dumps(state, allow_nan=True, sort_keys=True).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(state: bytes):
        return json.loads(state.decode("utf-8"))


# at the end: the preloaded fmu_src modules import ModelFmu from this module
_preload_shared_packages()
