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

__all__ = ["FmuEntry", "discover", "FMU_SRC", "MODULE_PREFIX"]


@dataclass(frozen=True)
class FmuEntry:
    name: str          # model name = modelIdentifier = FMU file stem
    module: str        # unique module name (imhyd_...)
    path: Path         # source file
    cls: type          # the ModelFmu subclass


def discover() -> list[FmuEntry]:
    """All FMUs declared in fmu_src/, sorted by name."""
    from fmu_src.fmubase import ModelFmu

    entries = []
    for path in sorted(FMU_SRC.glob(f"{MODULE_PREFIX}*.py")):
        mod = importlib.import_module(f"fmu_src.{path.stem}")
        classes = [obj for _, obj in inspect.getmembers(mod, inspect.isclass)
                   if issubclass(obj, ModelFmu) and obj is not ModelFmu and obj.__module__ == mod.__name__]
        if len(classes) != 1:
            raise RuntimeError(f"{path}: expected exactly one ModelFmu subclass, found "
                               f"{[c.__name__ for c in classes]}")
        entries.append(FmuEntry(classes[0].__name__, path.stem, path, classes[0]))
    names = [e.name for e in entries]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise RuntimeError(f"duplicate FMU names in fmu_src: {sorted(dup)}")
    return sorted(entries, key=lambda e: e.name)
