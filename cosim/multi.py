"""Two actuators on one pump: the telehandler extender and boom sharing one Pump FMU.

Thesis 5.4.x "Model for a two-actuator system" (fig. 5.10): one
pressure-controlled pump feeds the extender and the boom; the system pressure
follows the larger request and a reducing valve in each actuator's supply path
drops it to that actuator's own request.

System (one :class:`cosim.system.System`, stepped Gauss-Seidel in this order)::

    duty_ext  duty_boom       DutyCycle: operator command and external load per function
    ctrl_ext  ctrl_boom       controller FMUs (kinds of cosim.scenarios.CONTROLLER_FMUS)
    pump                      Pump FMU (PumpStation, n_actuators = 2)
    act_ext   act_boom        Actuator FMUs (telehandler_extender, telehandler_boom)
    load_ext  load_boom       RigidMass (extender), FlexibleBeam or RigidMass (boom)

Per function k (slot 1 = extender, 2 = boom) the single-actuator wiring of
:func:`cosim.scenarios.build_system`, except for the supply pressure::

    ctrl_k.p_s_cmd -> pump.p_s_cmd_<slot>     the request goes to the shared pump
    act_k.Q_pump   -> pump.Q_s_<slot>         the flow actuator k draws
    pump.p_s_<slot> -> act_k.p_s_cmd          pressure after its reducing valve

The Actuator FMU's own pump model then stands for the supply downstream of
the reducing valve and follows p_s_<slot> with its lag ``tau`` (the pump lag
acts twice on the highest request, see models/hydraulics/multi.py).  The
pump sees the actuators' flows of the start of the step (it is stepped
before them), the actuators see the pump's pressures of the end of the step.

Command line::

    python -m cosim multi --out results/two_actuators [--controller pe] [--boom-load rigid|beam]
                          [--stop-time 3] [--fmu-dir build/fmu] [--no-plots] [-q]
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cosim.system import Component, System, SystemDescriptionError

#: the two functions of the telehandler: name, slot on the pump, machine file
FUNCTIONS = (("ext", 1, "telehandler_extender"), ("boom", 2, "telehandler_boom"))

#: default operator commands (DutyCycle rows "t v_cmd F_ext [M_ext]"), assumed: both strokes
#: at once, the total flow (0.12 m/s x 3848 mm^2 + 0.06 m/s x 9444 mm^2 = 3700 L/h) inside the
#: pump's q_max = 5520 L/h (thesis 6.3), so both commanded velocities are reachable.  The
#: extender pushes the inner sections up a boom raised by 30 deg (1200 kg x g x sin 30 deg =
#: 5.9 kN; thesis 5.4.3 has the boom horizontal, F about 0, where the request would be the
#: standby pressure); the boom lifts the machine file's load.F_ext = 40 kN (rigid load) or the
#: flexible boom under gravity (beam load, M_ext = 0): the boom asks for the higher pressure,
#: so the extender's reducing valve throttles.
EXT_FORCE = 1200.0 * 9.80665 * 0.5
DEFAULT_TABLES = {
    "ext": f"0 0 {EXT_FORCE}; 0.2 0 {EXT_FORCE}; 0.4 0.12 {EXT_FORCE}; 100 0.12 {EXT_FORCE}",
    "boom_rigid": "0 0 {F}; 0.1 0.06 {F}; 100 0.06 {F}",
    "boom_beam": "0 0 0 0; 0.1 0.06 0 0; 100 0.06 0 0",
}
DEFAULT_STOP_TIME = 3.0
PUMP_MACHINE = "telehandler_extender"  #: pump data (same pump in both telehandler files)



def two_actuator_system(
    fmu_dir: Path | str | None = None,
    *,
    controller: str = "pe",
    controllers: dict[str, str] | None = None,
    controller_params: dict[str, dict] | None = None,
    tables: dict[str, str] | None = None,
    boom_load: str = "rigid",
    stop_time: float = DEFAULT_STOP_TIME,
    step_size: float = 1.0e-3,
    pump_params: dict | None = None,
    name: str = "telehandler_two_actuators",
) -> System:
    """The extender and the boom of the telehandler on one Pump FMU.

    fmu_dir: folder of the built FMUs (default build/fmu).
    controller: controller kind (or path to a controller FMU) for both functions;
    controllers: per function override, e.g. ``{"boom": "ch9_1"}``;
    controller_params: per function extra controller parameters.
    tables: per function ("ext", "boom") DutyCycle table (default :data:`DEFAULT_TABLES`).
    boom_load: "rigid" (RigidMass of the boom file, external force load.F_ext) or "beam"
        (FlexibleBeam, chapter 7; note: with the PE controller the flexible boom runs into a
        stick-slip limit cycle at these speeds, in the single-actuator scenario as well).
    pump_params: extra Pump FMU parameters (e.g. ``{"V_system": 2e-3}``).
    """
    from cosim.scenarios import DEFAULT_FMU_DIR, actuator_loop, controller_fmu

    fmu_dir = Path(DEFAULT_FMU_DIR if fmu_dir is None else fmu_dir)
    if boom_load not in ("beam", "rigid"):
        raise SystemDescriptionError(f"boom_load must be 'beam' or 'rigid', got {boom_load!r}")
    names = [f for f, _, _ in FUNCTIONS]
    for what, d in (("controllers", controllers), ("controller_params", controller_params),
                    ("tables", tables)):
        unknown = set(d or {}) - set(names)
        if unknown:
            raise SystemDescriptionError(f"{what}: unknown function(s) {sorted(unknown)}; known: {names}")
    from models.machines import load_machine

    boom_default = DEFAULT_TABLES[f"boom_{boom_load}"].format(F=load_machine("telehandler_boom").load.F_ext)
    tables = {"ext": DEFAULT_TABLES["ext"], "boom": boom_default, **(tables or {})}
    kinds = {f: (controllers or {}).get(f, controller) for f in names}

    duties, ctrls, acts, loads, conns = [], [], [], [], []
    for f, slot, machine in FUNCTIONS:
        load = "rigid" if f == "ext" else boom_load
        ext_in = "F_ext" if load == "rigid" else "M_ext"
        kind = kinds[f]
        cparams = {"machine": machine, **(controller_params or {}).get(f, {})}
        duties.append(Component(f"duty_{f}", fmu_dir / "DutyCycle.fmu", {"table": tables[f]}))
        ctrls.append(Component(f"ctrl_{f}", controller_fmu(kind, fmu_dir), cparams, "sample_time"))  # multirate
        acts.append(Component(f"act_{f}", fmu_dir / "Actuator.fmu", {"machine": machine}))
        loads.append(Component(f"load_{f}", fmu_dir / ("RigidMass.fmu" if load == "rigid" else "FlexibleBeam.fmu"),
                               {"machine": machine}))
        conns += actuator_loop(f"duty_{f}", f"ctrl_{f}", f"act_{f}", f"load_{f}", external=ext_in,
                               supply=("pump", slot))
    pump = Component("pump", fmu_dir / "Pump.fmu",
                     {"machine": PUMP_MACHINE, "n_actuators": len(FUNCTIONS), **(pump_params or {})})
    comps = tuple(duties + ctrls + [pump] + acts + loads)
    return System(name, comps, tuple(conns), step_size, stop_time)


def default_record(system: System | None = None) -> list[str]:
    """What a two-actuator run records: per function motion, pressures, flows, energies; the pump."""
    from cosim.scenarios import CONTROLLER_OUTPUTS

    rec = []
    for f, slot, _ in FUNCTIONS:
        if "p_r_cmd" in CONTROLLER_OUTPUTS:  # contract v2 return-line request, when wired
            rec.append(f"ctrl_{f}.p_r_cmd")
        rec += [f"duty_{f}.v_cmd", f"ctrl_{f}.mode", f"ctrl_{f}.fault", f"ctrl_{f}.p_s_cmd",
                f"ctrl_{f}.i_sa", f"ctrl_{f}.i_sb", f"ctrl_{f}.i_at", f"ctrl_{f}.i_bt",
                f"act_{f}.p_a", f"act_{f}.p_b", f"act_{f}.p_s", f"act_{f}.p_r", f"act_{f}.F_cyl",
                f"act_{f}.K_sa", f"act_{f}.K_sb", f"act_{f}.K_at", f"act_{f}.K_bt",
                f"act_{f}.Q_s", f"act_{f}.Q_pump", f"act_{f}.P_pump", f"act_{f}.E_pump",
                f"act_{f}.E_throttle", f"act_{f}.cavitation", f"act_{f}.t_cav",
                f"load_{f}.x", f"load_{f}.v",
                f"pump.p_s_{slot}", f"pump.P_prv_{slot}", f"pump.E_prv_{slot}"]
    if system is not None and system.component("load_boom").fmu.stem == "FlexibleBeam":
        rec += ["load_boom.theta", "load_boom.omega", "load_boom.w_tip"]
    rec += ["pump.p_sys", "pump.p_set", "pump.Q_total", "pump.Q_pump", "pump.Q_relief", "pump.P_pump",
            "pump.E_pump", "pump.E_prv", "pump.E_relief", "pump.E_compression"]
    return rec


def pump_energy_integral(res) -> float:
    """int p_sys Q_total dt from the recorded signals [J].

    The pump is stepped before the actuators: over step k it holds the flows
    recorded at row k (the actuators' outputs at the start of the step), while
    p_sys moves from row k to row k+1 (trapezoid).
    """
    t, p, q = res.time, res["pump.p_sys"], res["pump.Q_total"]
    # Q_total is an output of the pump: at row k+1 it is the flow it held over step k
    return float(np.sum(0.5 * (p[1:] + p[:-1]) * q[1:] * np.diff(t)))


def metrics(res) -> dict:
    """Per function (prefix "ext." / "boom.") the standard actuator metrics and the coupling
    energy of its actuator-load bond; pump energies."""
    from cosim.metrics import actuator_metrics, bond_metrics
    from models.machines import load_machine

    m: dict = {}
    for f, slot, machine in FUNCTIONS:
        stroke = load_machine(machine).cylinder.stroke
        am = actuator_metrics(res, actuator=f"act_{f}", load=f"load_{f}", controller=f"ctrl_{f}",
                              duty=f"duty_{f}", stroke=stroke)
        m.update({f"{f}.{k}": v for k, v in am.items()})
        m[f"{f}.E_prv"] = res.final(f"pump.E_prv_{slot}")
        bonds = [b for b in getattr(res, "bonds", ()) if b["between"].split("/")[0] in (f"act_{f}", f"load_{f}")]
        m.update({f"{f}.{k}": v for k, v in bond_metrics(bonds[:1]).items()})
    for k in ("E_pump", "E_prv", "E_relief", "E_compression"):
        m[f"pump.{k}"] = res.final(f"pump.{k}")
    m["pump.p_sys_max"] = float(np.max(res["pump.p_sys"]))
    m["pump.Q_total_max"] = float(np.max(res["pump.Q_total"]))
    e_int = pump_energy_integral(res)
    m["pump.E_p_sys_Q_total"] = e_int
    m["pump.E_rel_diff"] = (m["pump.E_pump"] - e_int) / m["pump.E_pump"] if m["pump.E_pump"] else math.nan
    return m


def _view(res, f: str):
    """The run seen as a single-actuator run of function f (names of cosim.plots.plot_run)."""
    from cosim.master import RunResult

    ren = {f"duty_{f}": "duty", f"ctrl_{f}": "controller", f"act_{f}": "actuator", f"load_{f}": "load"}
    data = {}
    for key, y in res.data.items():
        inst, var = key.split(".", 1)
        if inst in ren:
            data[f"{ren[inst]}.{var}"] = y
    return RunResult(res.system, res.time, data, res.wall_time, res.log)


def plot(folder: Path, res) -> list[Path]:
    """overview_ext.png, overview_boom.png (as single-actuator runs), beam.png (flexible boom), pump.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cosim.plots import plot_run

    folder = Path(folder)
    out = []
    for f, _, machine in FUNCTIONS:
        sub = folder / f".plots_{f}"
        sub.mkdir()
        for p in plot_run(sub, _view(res, f), f"{f} ({machine}) on the shared pump"):
            dst = folder / (f"{p.stem}_{f}.png" if p.stem == "overview" else p.name)
            p.replace(dst)
            out.append(dst)
        sub.rmdir()
    t = res.time
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    ax = axes[0]
    ax.plot(t, res["pump.p_sys"] / 1e6, label="p_sys")
    ax.plot(t, res["pump.p_set"] / 1e6, "--", lw=0.8, label="p_set (largest request)")
    for f, slot, _ in FUNCTIONS:
        ax.plot(t, res[f"pump.p_s_{slot}"] / 1e6, label=f"p_s_{slot} ({f}, after its reducing valve)")
        ax.plot(t, res[f"act_{f}.p_s"] / 1e6, ":", label=f"{f} valve block p_s")
    ax.set_ylabel("pressure [MPa]")
    ax.legend(fontsize=8)
    ax = axes[1]
    ax.plot(t, res["pump.Q_total"] * 3.6e6, label="Q_total")
    for f, _, _ in FUNCTIONS:
        ax.plot(t, res[f"act_{f}.Q_pump"] * 3.6e6, label=f"{f}")
    ax.set_ylabel("flow [L/h]")
    ax.legend(fontsize=8)
    ax = axes[2]
    for key, lab in (("pump.E_pump", "pump energy"), ("pump.E_prv", "reducing valves loss")):
        ax.plot(t, res[key] / 1e3, label=lab)
    ax.set_ylabel("energy [kJ]")
    ax.set_xlabel("time [s]")
    ax.legend(fontsize=8)
    for a in axes:
        a.grid(True, alpha=0.3)
    fig.suptitle("two actuators on one pump")
    fig.tight_layout()
    out.append(folder / "pump.png")
    fig.savefig(out[-1], dpi=90)
    plt.close(fig)
    return out


def run(system: System, *, stop_time: float | None = None, progress: bool | None = None):
    """Simulate ``system`` with :func:`default_record` (multirate: each controller at its own
    sample time); returns (RunResult, metrics), the result's provenance saying how it was stepped."""
    from cosim.master import simulate
    from cosim.results import provenance

    res = simulate(system, default_record(system), stop_time=stop_time, progress=progress, multirate=True)
    res.provenance = provenance(system, scheme=res.scheme, step_size=system.step_size,
                                stop_time=float(res.time[-1]) if len(res.time) else stop_time, multirate=True)
    return res, metrics(res)
