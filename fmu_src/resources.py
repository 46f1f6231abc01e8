"""Where an FMU instance finds its data: its own resources folder first.

Several FMUs in one process share one imported ``models`` package (Python
caches modules by name); its ``__file__`` may point into another FMU's
resources folder, which the importer may already have deleted.  Data files
(machine TOML files) are therefore looked up in this instance's own
resources copy first.
"""
from __future__ import annotations

from pathlib import Path

from models.machines import Machine, ParameterError, load_machine


def machine_for(fmu) -> Machine:
    """The machine named by ``fmu.machine`` (a name or a TOML path)."""
    search = []
    res = getattr(fmu, "resources", None)
    if res:
        search.append(Path(res) / "models" / "machines")
    return load_machine(fmu.machine, search=search)  # parsed once per (file name, bytes)


def check_x0(machine: Machine, x0: float) -> float:
    """The FMUs' initial piston position parameter, within the machine's stroke."""
    if not 0.0 <= x0 <= machine.cylinder.stroke:
        raise ParameterError(f"x0 must be within [0, stroke = {machine.cylinder.stroke}], got {x0!r}")
    return float(x0)
