"""Compiled physics: one Python source, run compiled (numba) or as plain Python.

The physics is written once, as plain Python functions over floats, numpy
arrays and parameter *records* (named tuples made from the frozen parameter
dataclasses, :func:`record`).  Two decorators mark what the compiler sees:

* :func:`jitable` - a physics function (``friction_force``, the actuator's
  right-hand side, the TR-BDF2 stage solver, ...).  It stays an ordinary
  Python function (callable with dataclasses or records); numba compiles it
  where a compiled entry calls it (``numba.extending.register_jitable``).
* :func:`entry` - a kernel entry point called from Python (one actuator step,
  one beam step).  With numba it is an ``njit`` dispatcher; its ``py_func``
  is the same function run by the interpreter (every callee then plain
  Python too): :func:`pure` returns it, so a test or a benchmark compares
  both paths in one process.

Switch: ``IMHYD_KERNELS=python`` in the environment makes every entry plain
Python (no numba import); the default ``compiled`` uses numba when it
imports and falls back to plain Python with one warning when it does not
(an FMU never fails because a host lacks numba; it is slower).
:func:`backend` says which is in force.

On-disk cache.  numba's own cache locators key a compiled function by the
*path* of its source file and that file's mtime.  An FMU is unzipped into a
new temporary folder every time (every fmpy run, every gate process), so
they would miss in every process, and a change in a callee in another file
would not invalidate a cached caller.  :class:`ContentCacheLocator` keys
every function of the ``models`` package by the SHA-256 of the sources its
module can reach instead (:func:`source_closure`: the module and every
``models`` module it imports, transitively; plus the numba and numpy
versions and the CPU): a
compiled callee is always imported by its caller's module, so its change
invalidates the caller, while an edit elsewhere in ``models/`` (a
controller, a docs-only module) leaves the actuator's cache valid.  One
cache per source state, shared by the repository, every extracted FMU and every process,
in ``IMHYD_CACHE_DIR`` (default ``$XDG_CACHE_HOME/imhyd`` or
``~/.cache/imhyd``; a temporary folder if that is not writable).  A new
source state compiles once (``benchmarks/bench_kernels.py`` prints the cold
and warm start-up).
"""
from __future__ import annotations

import collections
import collections.abc
import dataclasses
import functools
import hashlib
import math
import os
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

__all__ = ["jitable", "entry", "specialize", "pure", "record", "backend", "COMPILED", "cache_dir"]

_REQUESTED = os.environ.get("IMHYD_KERNELS", "compiled").strip().lower() or "compiled"
if _REQUESTED not in ("compiled", "python"):
    raise ImportError(f"IMHYD_KERNELS must be 'compiled' or 'python', got {_REQUESTED!r}")

_PKG = Path(__file__).resolve().parent
_numba = None
_why_python = "IMHYD_KERNELS=python"
if _REQUESTED == "compiled":
    try:
        import numba as _numba
        from numba.extending import register_jitable as _register_jitable
    except Exception as exc:  # noqa: BLE001 - any import failure means: run the pure path
        _numba = None
        _why_python = f"numba does not import ({type(exc).__name__}: {exc})"
        warnings.warn(f"models.compiled: {_why_python}; the physics runs as plain Python (slower)",
                      RuntimeWarning, stacklevel=2)

COMPILED = _numba is not None  #: True when entries are numba-compiled


def backend() -> str:
    """Which path the kernel entries take: ``numba X.Y`` or ``python (reason)``."""
    return f"numba {_numba.__version__}" if COMPILED else f"python ({_why_python})"


def jitable(fn):
    """Mark a physics function that compiled entries may call (returns ``fn`` itself)."""
    return _register_jitable(fn) if COMPILED else fn


def entry(fn):
    """A kernel entry point: numba ``njit`` (cached on disk) or ``fn`` itself."""
    if not COMPILED:
        return fn
    _install_locator()
    return _numba.njit(cache=True, nogil=True)(fn)


def specialize(fn, *args):
    """``fn`` (an :func:`entry`) ready to be called again and again with arguments of the types of
    ``args``: the compiled machine code's own entry point, without numba's per-call type dispatch
    (which, for a parameter record of ~70 fields, costs ~12 us a call; the entry point ~1 us).
    The caller must pass arguments of exactly those types every time (same record type, same array
    dtypes and dimensions) and **C-contiguous arrays**: the machine code indexes them as such, a
    strided view (a column, ``a[::2]``, what scipy's Jacobian passes) would be read wrongly
    (``np.ascontiguousarray`` at the boundary).  ``fn`` itself when not compiled."""
    if not hasattr(fn, "py_func"):
        return fn
    sig = tuple(_numba.typeof(a) for a in args)
    return fn.compile(sig)


def pure(fn):
    """The plain-Python function behind an :func:`entry` (``fn`` itself when not compiled)."""
    return getattr(fn, "py_func", fn)


def warm() -> float:
    """Compile every kernel entry (or load it from the on-disk cache); returns the seconds taken.

    ``build_fmu.py`` calls it after a build, so that the first process that runs an FMU does not
    pay the compilation (~11 s here; loading from the cache ~0.5 s)."""
    import time

    t0 = time.perf_counter()
    if COMPILED:
        from models.hydraulics.actuator import FourValveActuator
        from models.machines import load_machine

        from models.beam.loads import FlexibleBeamLoad

        FourValveActuator(load_machine("backhoe_crowd"))  # binds (compiles) every actuator entry
        FlexibleBeamLoad.from_machine(load_machine("telehandler_boom"))  # ... and the beam's (pin linkage)
        from models.control import make_controller

        # the controllers' sample kernels (discrete modes, the CVM searches, the end of every sample)
        for kind, v_cmd in (("pe", 0.1), ("pcls", 0.1), ("phsre", 0.1), ("plsrr", -0.1), ("plsre", 0.1)):
            c = make_controller(kind, "backhoe_crowd")
            c.step(c.params.sample_time, (v_cmd, 5e6, 3e6, 12e6, 0.7e6, 0.3, 0.0))
        from models.hydraulics.multi import PumpStation

        PumpStation.from_machine(load_machine("telehandler_extender")).advance(1e-3)  # the pump station's entries
    return time.perf_counter() - t0


# ------------------------------------------------------------------ records
_RECORD_TYPES: dict[type, type] = {}


def _record_type(obj) -> type:
    cls = type(obj)
    t = _RECORD_TYPES.get(cls)
    if t is None:
        names = [f.name for f in dataclasses.fields(cls)
                 if not isinstance(getattr(obj, f.name), (str, collections.abc.Mapping))]
        t = collections.namedtuple(f"{cls.__name__}Record", names)
        # importable by name (numba's on-disk cache pickles the record types of a signature)
        t.__module__ = __name__
        setattr(sys.modules[__name__], t.__name__, t)
        _RECORD_TYPES[cls] = t
    return t


def record(obj):
    """A named-tuple mirror of a frozen parameter dataclass (recursively).

    Numbers become floats (``bool`` stays ``bool``, an unset optional number ``None`` NaN),
    tuples of numbers tuples of floats, nested dataclasses records; strings and mappings
    (names, provenance) are left out.  Physics functions read records and dataclasses
    alike (attribute access); numba compiles them for records.
    """
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        t = _record_type(obj)
        vals = []
        for name in t._fields:
            vals.append(_value(getattr(obj, name)))
        return t(*vals)
    raise TypeError(f"record() needs a dataclass instance, got {type(obj).__name__}")


def _value(v):
    if v is None:  # an optional number left unset (e.g. control.regen_load): NaN keeps the type
        return math.nan
    if isinstance(v, bool):
        return v
    if isinstance(v, (int, float)):
        return float(v)
    if isinstance(v, tuple) and all(isinstance(e, (int, float)) for e in v):
        # a tuple of floats, not an array: a record holding arrays pays numba's reference
        # counting on every access and call (~0.1 us each); one compilation per tuple length
        return tuple(float(e) for e in v)
    if dataclasses.is_dataclass(v):
        return record(v)
    raise TypeError(f"record(): cannot mirror a value of type {type(v).__name__}")


# --------------------------------------------------------------- the cache
def cache_dir() -> Path:
    """Root of the compiled-kernel cache (see module docstring)."""
    env = os.environ.get("IMHYD_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "imhyd"


def _module_file(name: str) -> Path | None:
    """The source file of module ``name`` of the models package (None if there is none)."""
    parts = name.split(".")
    if parts[0] != "models":
        return None
    base = _PKG.joinpath(*parts[1:])
    for p in (base.with_suffix(".py") if len(parts) > 1 else None, base / "__init__.py"):
        if p is not None and p.is_file():
            return p
    return None


def _module_level(tree):
    """The statements a module runs at import: its body and the bodies of module-level
    if/try/with blocks, not the bodies of functions and classes (an import inside a function is
    not a global a compiled function can call: numba compiles no import statement)."""
    import ast

    todo = list(tree.body)
    while todo:
        node = todo.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            continue
        yield node
        for field in ("body", "orelse", "finalbody", "handlers"):
            todo.extend(getattr(node, field, ()) or ())


def _imported_modules(name: str, path: Path) -> set[str]:
    """``models`` modules that module ``name`` imports at module level."""
    import ast

    is_pkg = path.name == "__init__.py"
    pkg = name if is_pkg else name.rpartition(".")[0]
    out: set[str] = set()
    for node in _module_level(ast.parse(path.read_bytes(), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[:len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names)  # `from pkg import submodule`
    return {m for m in out if m == "models" or m.startswith("models.")}


@functools.lru_cache(maxsize=None)
def source_closure(name: str) -> tuple[Path, ...]:
    """The source files a compiled function of module ``name`` can depend on: the module and every
    ``models`` module it imports, transitively (sorted).  A compiled function can only call what
    its module's globals hold, i.e. what the module imports; the ``__init__`` of a package is in
    the closure only where a module imports from the package itself."""
    seen: dict[str, Path] = {}
    todo = [name]
    while todo:
        mod = todo.pop()
        if mod in seen:
            continue
        path = _module_file(mod)
        if path is None:
            continue
        seen[mod] = path
        todo.extend(_imported_modules(mod, path))
    return tuple(sorted(set(seen.values())))


@functools.lru_cache(maxsize=None)
def source_hash(name: str = "models") -> str:
    """SHA-256 over the sources of :func:`source_closure` of module ``name`` (by default the
    package's ``__init__`` closure), the numba and numpy versions and the CPU (compiled code is
    specific to all of them)."""
    import platform

    h = hashlib.sha256()
    for p in source_closure(name):
        h.update(p.relative_to(_PKG).as_posix().encode())
        h.update(b"\0")
        h.update(p.read_bytes())
    h.update(getattr(_numba, "__version__", "").encode())
    h.update(np.__version__.encode())
    h.update(platform.machine().encode())
    return h.hexdigest()


_LOCATOR_INSTALLED = False


def _install_locator() -> None:
    global _LOCATOR_INSTALLED
    if _LOCATOR_INSTALLED:
        return
    from numba.core import caching

    class ContentCacheLocator(caching._CacheLocator):
        """Cache location and freshness of a models/ function by the content hash of the sources
        its module can reach (:func:`source_closure`)."""

        def __init__(self, py_func, py_file):
            self._qual = f"{py_func.__module__}.{py_func.__qualname__}"
            self._hash = source_hash(py_func.__module__)
            self._path = str(_writable_cache_root() / f"numba-{self._hash[:24]}")

        def get_cache_path(self):
            return self._path

        def get_source_stamp(self):
            return self._hash

        def get_disambiguator(self):
            return self._qual

        @classmethod
        def from_function(cls, py_func, py_file):
            mod = getattr(py_func, "__module__", "") or ""
            if not (mod == "models" or mod.startswith("models.")):
                return None
            self = cls(py_func, py_file)
            try:
                self.ensure_cache_path()
            except OSError:
                return None
            return self

    caching.CacheImpl._locator_classes.insert(0, ContentCacheLocator)
    _LOCATOR_INSTALLED = True


@functools.lru_cache(maxsize=1)
def _writable_cache_root() -> Path:
    root = cache_dir()
    try:
        root.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=root).close()
        return root
    except OSError:
        # a private folder of this process (a predictable shared name could belong to another user)
        return Path(tempfile.mkdtemp(prefix="imhyd-cache-"))
