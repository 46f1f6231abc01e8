"""One call from a scenario, a system or an SSP file to results and metrics.

    from cosim import run
    r = run("crowd_air", controller="ch9_4")          # a scenario name
    r = run("my_system.ssp", stop_time=2.0)            # any SSP 1.0 / SSD file
    r.metrics["E_pump_stroke"], r.result["load.v"]
    r.save("results/ch9_4")                            # the result folder (docs/results.md)

This is what ``python -m cosim run`` does; scripts use it instead of copying
the command line's steps.
"""
from __future__ import annotations

import math
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from cosim.errors import InputError
from cosim.execution import DEFAULT_FMU_DIR
from cosim.results import RunResult, write_run
from cosim.system import System

__all__ = ["Run", "run", "load_source", "system_metrics"]


@dataclass
class Run:
    """A finished run: the system, its recorded signals, its metrics."""

    system: System
    result: RunResult
    metrics: dict
    title: str = ""
    plotter: Callable[[Path, RunResult], object] | None = field(default=None, repr=False)

    def save(self, folder: Path | str, *, plots: bool = True, overwrite: bool = True) -> Path:
        """Write the result folder (SystemStructure.ssd, results.csv, metrics.json, plots)."""
        plot = None
        if plots and self.plotter is not None:
            plot = self.plotter
        return write_run(Path(folder), self.result, self.metrics, plots=plot, overwrite=overwrite)


@dataclass
class Source:
    """What to run: a system, what to record, how to measure and plot it."""

    system: System
    record: list[str] | None
    title: str
    metrics: Callable[[RunResult], dict]
    plotter: Callable[[Path, RunResult], object] | None
    cleanup: Callable[[], None] = lambda: None


def load_source(source, *, controller: str | None = None, params: dict | None = None,
                fmu_dir: Path | str = DEFAULT_FMU_DIR) -> Source:
    """A scenario name or :class:`~cosim.scenarios.Scenario`, a :class:`System`, or a path to an
    ``.ssp``/``.ssd`` file, as a :class:`Source`.  ``controller``/``params`` apply to
    scenarios (the controller kind or FMU, its extra parameters)."""
    from cosim import scenarios as sc_mod

    if isinstance(source, System):
        if controller is not None or params:
            source = _swap_controller(source, controller, params)
        return Source(source, None, source.name, system_metrics, _plotter(source.name))
    if isinstance(source, sc_mod.Scenario) or (isinstance(source, str) and source in sc_mod.SCENARIOS):
        sc = source if isinstance(source, sc_mod.Scenario) else sc_mod.scenario(source)
        system = sc_mod.build_system(sc, controller, Path(fmu_dir), params)
        return Source(system, sc_mod.default_record(sc), sc.description, system_metrics, _plotter(sc.description))
    path = Path(str(source))
    if path.suffix.lower() in (".ssp", ".ssd"):
        if not path.is_file():
            raise InputError(f"system file {str(path)!r} not found")
        from cosim.system import ssp

        cleanup = lambda: None  # noqa: E731
        if path.suffix.lower() == ".ssp":
            tmp = Path(tempfile.mkdtemp(prefix="imhyd-ssp-"))
            try:
                system = ssp.read_ssp(path, tmp)
            except BaseException:
                shutil.rmtree(tmp, ignore_errors=True)
                raise
            cleanup = lambda: shutil.rmtree(tmp, ignore_errors=True)  # noqa: E731
        else:
            system = ssp.read_ssd(path)
        if controller is not None or params:
            system = _swap_controller(system, controller, params, fmu_dir)
        return Source(system, None, system.name, system_metrics, _plotter(system.name), cleanup)
    raise InputError(f"unknown scenario or system file {str(source)!r}; scenarios: {sorted(sc_mod.SCENARIOS)}, "
                     f"or give a .ssp/.ssd file")


def _swap_controller(system: System, controller, params, fmu_dir=DEFAULT_FMU_DIR) -> System:
    from cosim.scenarios import controller_fmu

    try:
        system.component("controller")
    except InputError:
        raise InputError(f"system {system.name!r} has no component named 'controller' to give "
                         f"--controller/--param to") from None
    fmu = None if controller is None else controller_fmu(controller, Path(fmu_dir))
    return system.with_component("controller", fmu, **(params or {}))


def _plotter(title: str):
    def plot(folder: Path, res: RunResult):
        from cosim.plots import plot_run

        return plot_run(folder, res, title)

    return plot


def _stroke_of(system: System, actuator: str) -> float | None:
    try:
        machine = system.component(actuator).parameters.get("machine")
    except InputError:
        return None
    if not machine:
        return None
    from models.machines import load_machine

    return load_machine(machine).cylinder.stroke


def system_metrics(res: RunResult) -> dict:
    """Standard metrics of every hydraulic function found by name.

    A single-actuator system (components ``actuator``, ``load``, ``controller``,
    ``duty``) gets :func:`cosim.metrics.actuator_metrics` (stroke from the
    actuator's ``machine`` parameter); any other system the time span only.
    """
    from cosim.metrics import actuator_metrics

    names = {c.name for c in res.system.components}
    if {"actuator", "load"} <= names:
        return actuator_metrics(res, stroke=_stroke_of(res.system, "actuator"))
    m = {"t_end": float(res.time[-1]) if len(res.time) else math.nan}
    return m


def run(source, *, controller: str | None = None, params: dict | None = None, stop_time: float | None = None,
        step_size: float | None = None, scheme: str = "gauss-seidel", progress: bool | None = None,
        record: list[str] | None = None, fmu_dir: Path | str = DEFAULT_FMU_DIR, **simulate_kw) -> Run:
    """Run a scenario (name or Scenario), a System, or an .ssp/.ssd file; return a :class:`Run`.

    Keyword arguments go to :func:`cosim.master.simulate` (``stream``,
    ``record_every``, ``observers``, ``divergence``...).  Failures raise the
    exceptions of :mod:`cosim.errors` (a failed run's data in ``exc.partial``).
    """
    from cosim.master import simulate

    src = load_source(source, controller=controller, params=params, fmu_dir=fmu_dir)
    try:
        res = simulate(src.system, record if record is not None else src.record, stop_time=stop_time,
                       step_size=step_size, scheme=scheme, progress=progress, **simulate_kw)
    finally:
        src.cleanup()
    return Run(src.system, res, src.metrics(res), src.title, src.plotter)
