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
import sys
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from cosim.errors import InputError
from cosim.execution import DEFAULT_FMU_DIR
from cosim.results import RunResult, provenance, sha256_of, write_run
from cosim.system import Component, System

__all__ = ["Run", "run", "load_source", "system_metrics"]


@dataclass
class Run:
    """A finished run: the system, its recorded signals, its metrics."""

    system: System
    result: RunResult
    metrics: dict
    title: str = ""
    plotter: Callable[[Path, RunResult], object] | None = field(default=None, repr=False)
    #: one line each, e.g. a contract parameter a vendor's controller FMU lacks (also printed on stderr)
    notes: list[str] = field(default_factory=list)

    def save(self, folder: Path | str, *, plots: bool = True, overwrite: bool = True, force: bool = False) -> Path:
        """Write the result folder (SystemStructure.ssd, results.csv, metrics.json, plots).

        An existing folder is replaced only when it is one of this project's results
        (``overwrite``, the default) or with ``force`` (docs/results.md)."""
        plot = self.plotter if plots else None
        return write_run(Path(folder), self.result, self.metrics, plots=plot, overwrite=overwrite, force=force)


@dataclass
class Source:
    """What to run: a system, what to record, how to measure and plot it."""

    system: System
    record: list[str] | None
    title: str
    metrics: Callable[[RunResult], dict]
    plotter: Callable[[Path, RunResult], object] | None
    cleanup: Callable[[], None] = lambda: None
    notes: list[str] = field(default_factory=list)
    controller: str | None = None  #: the controller kind asked for (a scenario's own, if none was given)


def load_source(source, *, controller: str | None = None, params: dict | None = None,
                machine: str | None = None, table: str | None = None, fmu_dir: Path | str = DEFAULT_FMU_DIR,
                jacobian: bool = False,
                parameter_set: str | Path | None = None, impedance: bool = False) -> Source:
    """A scenario (name, ``.toml`` file or :class:`~cosim.scenarios.Scenario`), a :class:`System`,
    or a path to an ``.ssp``/``.ssd`` file, as a :class:`Source`.  ``controller``/``params``:
    the controller kind or FMU and its extra parameters; ``machine``/``table`` (scenarios
    only): another machine file for every component, another duty-cycle table; ``parameter_set``
    (.ssp/.ssd only): apply only the SSP parameter set of this name, or this .ssv file on top
    (:mod:`cosim.system.ssp`)."""
    from cosim import scenarios as sc_mod

    if parameter_set is not None and Path(str(source)).suffix.lower() not in (".ssp", ".ssd"):
        raise InputError("a parameter set (--parameter-set) applies to .ssp/.ssd systems only")

    notes: list[str] = []  # a vendor controller's absent contract parameters (cosim.gate.contract)
    if isinstance(source, System):
        if controller is not None or params:
            source = _swap_controller(source, controller, params, fmu_dir, notes)
        return Source(source, None, source.name, system_metrics, _plotter(source.name), notes=notes)
    if isinstance(source, sc_mod.Scenario) or (isinstance(source, str) and (source in sc_mod.SCENARIOS
                                                                              or source.endswith(".toml"))):
        sc = source if isinstance(source, sc_mod.Scenario) else sc_mod.scenario(source)
        if params and "machine" in params:  # plant and controller must not disagree on the machine
            params = dict(params)
            m = params.pop("machine")
            if machine is not None and str(m) != str(machine):
                raise InputError(f"machine given twice: --machine {machine!r} and --param machine={m!r}")
            machine = str(m)
            notes.append(f"machine={machine} applies to every component (controller, actuator, load)")
        sc = sc_mod.vary(sc, machine=machine, table=table)
        _check_machine(sc.machine)  # a bad machine file is bad input (exit 2), found before any FMU loads
        system = sc_mod.build_system(sc, controller, Path(fmu_dir), params, notes=notes, jacobian=jacobian,
                                     impedance=impedance)
        return Source(system, sc_mod.default_record(sc), sc.description, system_metrics, _plotter(sc.description),
                      notes=notes, controller=controller or sc.controller)
    path = Path(str(source))
    if path.suffix.lower() in (".ssp", ".ssd"):
        if not path.is_file():
            raise InputError(f"system file {str(path)!r} not found")
        from cosim.system import ssp

        cleanup = lambda: None  # noqa: E731
        if path.suffix.lower() == ".ssp":
            tmp = Path(tempfile.mkdtemp(prefix="imhyd-ssp-"))
            try:
                system = ssp.read_ssp(path, tmp, parameter_set=parameter_set)
            except BaseException:
                shutil.rmtree(tmp, ignore_errors=True)
                raise
            cleanup = lambda: shutil.rmtree(tmp, ignore_errors=True)  # noqa: E731
        else:
            system = ssp.read_ssd(path, parameter_set=parameter_set)
        if controller is not None or params:
            try:
                system = _swap_controller(system, controller, params, fmu_dir, notes)
            except BaseException:
                cleanup()
                raise
        return Source(system, None, system.name, system_metrics, _plotter(system.name), cleanup, notes)
    raise InputError(f"unknown scenario or system file {str(source)!r}; scenarios: {sorted(sc_mod.SCENARIOS)}, "
                     f"or give a .ssp/.ssd file")


def _swap_controller(system: System, controller, params, fmu_dir=DEFAULT_FMU_DIR,
                     notes: list[str] | None = None) -> System:
    from cosim.scenarios import CONTROLLER_FMUS, controller_fmu

    try:
        old = system.component("controller")
    except InputError:
        raise InputError(f"system {system.name!r} has no component named 'controller' to give "
                         f"--controller/--param to") from None
    fmu = None if controller is None else controller_fmu(controller, Path(fmu_dir))
    if controller is not None and controller not in CONTROLLER_FMUS:
        # a vendor's FMU: checked against the contract; the old controller's contract parameter values
        # (not its tuning parameters) and the ones asked for, as far as the FMU declares them
        from cosim.gate.contract import PARAMETERS, vendor_controller

        wanted = {k: v for k, v in old.parameters.items() if k in PARAMETERS} | dict(params or {})
        cparams, vnotes = vendor_controller(fmu, wanted)
        if notes is not None:
            notes.extend(vnotes)
        comps = tuple(Component(c.name, fmu, cparams, c.step) if c.name == "controller" else c
                      for c in system.components)
        return System(system.name, comps, system.connections, system.step_size, system.stop_time,
                      system.init_bindings)
    return system.with_component("controller", fmu, **(params or {}))


def _check_machine(machine: str) -> None:
    from models.machines import ParameterError, load_machine

    try:
        load_machine(machine)
    except ParameterError as exc:
        raise InputError(str(exc)) from None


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


#: plausibility limits of a run of the project's plant FMUs (DivergenceGuard): beyond them the
#: co-simulation has diverged, whatever the FMUs report.  The end stops stop the piston within a
#: few mm of the stroke ends, so 10 % of the stroke outside is not a motion; a chamber cannot hold
#: 4 x the pump's relief setting (the cylinder's burst margin is about that; rated pressure
#: flags are the business of the Actuator FMU, issue 11).
STROKE_MARGIN = 0.10
PRESSURE_FACTOR = 4.0


def physical_bounds(system: System) -> dict[str, tuple[float, float]]:
    """Bounds "instance.variable" -> (min, max) for the project's Actuator and load FMUs in
    ``system`` (by FMU file name), from their ``machine`` parameter."""
    from models.machines import ParameterError, load_machine

    out: dict[str, tuple[float, float]] = {}
    for c in system.components:
        kind, machine = Path(c.fmu).stem, c.parameters.get("machine")
        if kind not in ("Actuator", "RigidMass", "FlexibleBeam", "ActuatorBeam") or not isinstance(machine, str):
            continue
        try:
            m = load_machine(machine)
        except ParameterError:
            continue  # the FMU reports it at instantiation
        if kind in ("Actuator", "ActuatorBeam"):
            for p in ("p_a", "p_b"):
                out[f"{c.name}.{p}"] = (-1.2e5, PRESSURE_FACTOR * m.pump.p_max)
        if kind != "Actuator":
            s = m.cylinder.stroke
            out[f"{c.name}.x"] = (-STROKE_MARGIN * s, (1 + STROKE_MARGIN) * s)
    return out


def system_metrics(res: RunResult) -> dict:
    """Standard metrics of every hydraulic function found by name.

    A single-actuator system (components ``actuator``, ``load``, ``controller``,
    ``duty``) gets :func:`cosim.metrics.actuator_metrics` (stroke from the
    actuator's ``machine`` parameter); any other system the time span only.  Every
    system with a power bond the coupling energy of each (:func:`cosim.metrics.bond_metrics`).
    """
    from cosim.metrics import actuator_metrics, bond_metrics

    names = {c.name for c in res.system.components}
    if {"actuator", "load"} <= names:
        m = actuator_metrics(res, stroke=_stroke_of(res.system, "actuator"))
    else:
        m = {"t_end": float(res.time[-1]) if len(res.time) else math.nan}
    return {**m, **bond_metrics(res.bonds)}


def _source_of(source) -> dict | None:
    """What was asked to run, for the provenance: a scenario by name, a file by path and sha256."""
    from cosim.scenarios import SCENARIOS, Scenario

    if isinstance(source, Scenario):
        return {"scenario": source.name}
    if isinstance(source, (str, Path)) and not isinstance(source, System):
        if str(source) in SCENARIOS:
            return {"scenario": str(source)}
        p = Path(str(source))
        if p.is_file():
            return {"file": str(p.resolve()), "sha256": sha256_of(p)}
    return None


def run(source, *, controller: str | None = None, params: dict | None = None, stop_time: float | None = None,
        step_size: float | None = None, scheme: str = "gauss-seidel", progress: bool | None = None,
        record: list[str] | None = None, fmu_dir: Path | str = DEFAULT_FMU_DIR, machine: str | None = None,
        table: str | None = None, parameter_set: str | Path | None = None, jacobian: bool = False,
        impedance: bool = False, **simulate_kw) -> Run:
    """Run a scenario (name, .toml file or Scenario), a System, or an .ssp/.ssd file; return a :class:`Run`.

    ``machine``/``table`` vary a scenario: another machine file for every component, another
    duty-cycle table ("t v_cmd F_ext [M_ext]; ...").  ``jacobian``: interface-Jacobian coupling
    (scenarios with a rigid load: the actuator's dF_dx, dF_dv reach the load, stable at coarse steps).
    ``impedance``: impedance coupling (scenarios: the actuator integrates the piston motion with
    the load's effective mass and force, the load follows; accurate at coarse steps, docs/architecture.md).
    ``parameter_set`` (.ssp/.ssd): the SSP parameter
    set to apply, by name or as a .ssv file (:mod:`cosim.system.ssp`).

    Keyword arguments go to :func:`cosim.master.simulate` (``stream``,
    ``record_every``, ``observers``, ``divergence``...).  Failures raise the
    exceptions of :mod:`cosim.errors` (a failed run's data in ``exc.partial``).
    """
    from cosim.master import simulate

    src = load_source(source, controller=controller, params=params, machine=machine, table=table, fmu_dir=fmu_dir,
                      jacobian=jacobian, impedance=impedance,
                      parameter_set=parameter_set)
    for note in src.notes:
        print(f"note: {note}", file=sys.stderr)
    try:
        simulate_kw.setdefault("bounds", physical_bounds(src.system))
        res = simulate(src.system, record if record is not None else src.record, stop_time=stop_time,
                       step_size=step_size, scheme=scheme, progress=progress, **simulate_kw)
        # while the FMU files exist (an .ssp's are extracted for the run only)
        res.provenance = provenance(src.system, scheme=res.scheme, step_size=step_size, stop_time=stop_time,
                                    multirate=simulate_kw.get("multirate", True), controller=controller or src.controller,
                                    source=_source_of(source))
    finally:
        src.cleanup()
    return Run(src.system, res, src.metrics(res), src.title, src.plotter, list(src.notes))
