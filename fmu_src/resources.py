"""Where an FMU instance finds its data: its own resources folder first.

Several FMUs in one process share one imported ``models`` package (Python
caches modules by name); its ``__file__`` may point into another FMU's
resources folder, which the importer may already have deleted.  Data files
(machine TOML files) are therefore looked up in this instance's own
resources copy first.
"""
from __future__ import annotations

from pathlib import Path

from models.machines import MACHINE_DIR, Machine, ParameterError, load_machine

#: machines by the file they were loaded from: (file name stem, file bytes) -> Machine.  Every
#: build() of an FMU (each instantiation, each fmi2Reset of a pooled instance) names its machine
#: again; parsing the TOML file costs ~1.5 ms, reading its bytes ~20 us.  Exact: load_machine
#: reads that one file and nothing else (a machine named by the same bytes and stem is the same
#: machine, whatever folder holds the file), and a Machine is immutable (frozen dataclasses)
_LOADED: dict[tuple[str, bytes], Machine] = {}
_MAX_LOADED = 64


def machine_for(fmu) -> Machine:
    """The machine named by ``fmu.machine`` (a name or a TOML path)."""
    search = []
    res = getattr(fmu, "resources", None)
    if res:
        search.append(Path(res) / "models" / "machines")
    path = _machine_file(fmu.machine, search)
    try:
        data = None if path is None else path.read_bytes()
    except OSError:
        data = None
    if data is None:  # not found or not readable: load_machine's own message
        return load_machine(fmu.machine, search=search)
    key = (path.stem, data)
    machine = _LOADED.get(key)
    if machine is None:
        machine = load_machine(path)
        if len(_LOADED) < _MAX_LOADED and path.read_bytes() == data:  # (not rewritten meanwhile)
            _LOADED[key] = machine
    return machine


def _machine_file(name, search) -> Path | None:
    """The file load_machine(name, search) reads (its rules), or None when it finds none."""
    s = str(name)
    if not s.strip():
        return None
    p = Path(s)
    if not p.suffix and p.name == s:
        for d in [*map(Path, search), MACHINE_DIR]:
            if (d / f"{s}.toml").is_file():
                return d / f"{s}.toml"
        return None
    return p if p.is_file() else None


def check_x0(machine: Machine, x0: float) -> float:
    """The FMUs' initial piston position parameter, within the machine's stroke."""
    if not 0.0 <= x0 <= machine.cylinder.stroke:
        raise ParameterError(f"x0 must be within [0, stroke = {machine.cylinder.stroke}], got {x0!r}")
    return float(x0)
