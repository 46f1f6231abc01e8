"""Registry of the project's FMUs.

Every module ``fmu_src/imhyd_<name>.py`` is one FMU: it holds exactly one
concrete subclass of :class:`fmu_src.fmubase.ModelFmu`; the class name is the
FMU's model name and modelIdentifier.  The ``imhyd_`` prefix keeps the module
names unique in a process that loads several FMUs (pythonfmu imports each
FMU's module by its bare name from that FMU's resources folder: two FMUs whose
modules share a name would get the first one's class).
"""
from __future__ import annotations

import importlib
import inspect
from dataclasses import dataclass
from pathlib import Path

FMU_SRC = Path(__file__).resolve().parent
MODULE_PREFIX = "imhyd_"

__all__ = ["FmuEntry", "discover", "entry_from_file", "FMU_SRC", "MODULE_PREFIX"]


@dataclass(frozen=True)
class FmuEntry:
    name: str          # model name = modelIdentifier = FMU file stem
    module: str        # unique module name (imhyd_...)
    path: Path         # source file
    cls: type          # the ModelFmu subclass


def _only_class(mod, path):
    from fmu_src.fmubase import ModelFmu

    classes = [obj for _, obj in inspect.getmembers(mod, inspect.isclass)
               if issubclass(obj, ModelFmu) and obj is not ModelFmu and obj.__module__ == mod.__name__]
    if len(classes) != 1:
        raise RuntimeError(f"{path}: expected exactly one ModelFmu subclass, found "
                           f"{[c.__name__ for c in classes]}")
    return classes[0]


def entry_from_file(path, require_prefix: bool = True) -> FmuEntry:
    """An FMU module outside fmu_src/ (e.g. a test fixture FMU), imported by its file path.

    ``require_prefix=False``: any module name (a vendor's source, ``build_fmu.py --source``)."""
    import importlib.util
    import sys

    path = Path(path).resolve()
    if require_prefix and not path.stem.startswith(MODULE_PREFIX):
        raise ValueError(f"FMU module names must start with {MODULE_PREFIX!r}, got {path.name}")
    name = f"_imhyd_extra_{path.stem}"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    cls = _only_class(mod, path)
    return FmuEntry(cls.__name__, path.stem, path, cls)


def _check_self_contained(path: Path) -> None:
    """An FMU module must not import another FMU's module: only fmu_src's helpers (modules
    without the prefix) travel inside each FMU's resources."""
    import re

    text = path.read_text()
    if re.search(rf"^\s*(from|import)\s+fmu_src\.{MODULE_PREFIX}", text, re.M):
        raise RuntimeError(f"{path.name} imports another FMU's module (fmu_src.{MODULE_PREFIX}...): "
                           f"move the shared part into a fmu_src helper module without the prefix")


def discover() -> list[FmuEntry]:
    """All FMUs declared in fmu_src/, sorted by name."""
    entries = []
    for path in sorted(FMU_SRC.glob(f"{MODULE_PREFIX}*.py")):
        _check_self_contained(path)
        mod = importlib.import_module(f"fmu_src.{path.stem}")
        cls = _only_class(mod, path)
        entries.append(FmuEntry(cls.__name__, path.stem, path, cls))
    names = [e.name for e in entries]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise RuntimeError(f"duplicate FMU names in fmu_src: {sorted(dup)}")
    return sorted(entries, key=lambda e: e.name)

