"""Named scenarios: a system of FMUs (duty cycle, controller, actuator, load) and what to record.

A scenario is data, one TOML file each (cosim/scenario_files/, or a file of
the user's: ``python -m cosim run my.toml``): which machine, which load model,
the operator/environment table and the run length.  :func:`build_system` turns it into a
:class:`cosim.system.System` pointing at the FMUs in ``fmu_dir``; the
controller can be any FMU with the controller interface of docs/interfaces.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

from cosim.execution import DEFAULT_FMU_DIR
from cosim.system import Component, Connection, System, SystemDescriptionError


def controller_fmus(root: Path) -> dict[str, str]:
    """The shipped controller FMUs by kind: ``{kind: FMU name}`` for every FMU class in
    ``root``/fmu_src that declares a ``kind`` (class attribute, the models.control kind it wraps),
    then each alias of models.control.ALIASES (``root``/models/control/__init__.py) with its kind's
    FMU.  Read from the sources (ast): the table without importing the FMU toolchain or the models,
    and without fmu_src's helper modules (a process that has loaded an FMU may import those from
    that FMU's resources, which hold only its own FMU module).  ``root``: the folder holding
    fmu_src/ and models/."""
    import ast

    root = Path(root)
    found: dict[str, str] = {}
    for path in sorted((root / "fmu_src").glob("imhyd_*.py")):
        for node in ast.parse(path.read_text()).body:
            if not isinstance(node, ast.ClassDef):
                continue
            for st in node.body:
                if (isinstance(st, ast.Assign) and [getattr(t, "id", None) for t in st.targets] == ["kind"]
                        and isinstance(st.value, ast.Constant) and isinstance(st.value.value, str)):
                    if st.value.value in found:
                        raise RuntimeError(f"controller kind {st.value.value!r} is shipped twice: "
                                           f"{found[st.value.value]} and {node.name}")
                    found[st.value.value] = node.name
    control = root / "models" / "control" / "__init__.py"
    aliases: dict[str, str] = {}
    for node in ast.parse(control.read_text()).body:
        if isinstance(node, ast.Assign) and [getattr(t, "id", None) for t in node.targets] == ["ALIASES"]:
            aliases = ast.literal_eval(node.value)
    if not found or not aliases:
        raise RuntimeError(f"no controller FMUs or no models.control.ALIASES under {root}")
    for alias, kind in aliases.items():
        if alias in found:
            raise RuntimeError(f"{found[alias]} declares kind {alias!r}, an alias of {kind!r} (models.control.ALIASES): "
                               f"an alias is served by its kind's FMU")
        if kind in found:
            found[alias] = found[kind]
    return found


#: controller kinds shipped as FMUs: kind -> FMU file stem, from the FMU sources (each controller
#: FMU's ``kind``, then the aliases of models.control.ALIASES: ch9_1 is the pe FMU, ch9_2 the
#: load_switch one, ch9_4 the plsre one)
CONTROLLER_FMUS = controller_fmus(Path(__file__).resolve().parents[1])  # the sources beside cosim/
#: FMU file stem -> the kind it is shipped as (its first kind; the aliases come after it)
PRIMARY_KIND = {fmu: next(k for k, f in CONTROLLER_FMUS.items() if f == fmu)
                for fmu in dict.fromkeys(CONTROLLER_FMUS.values())}
#: one kind per shipped controller FMU (the aliases left out): what the family test runs
SHIPPED_CONTROLLERS = tuple(PRIMARY_KIND.values())


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    machine: str
    load: str  #: "rigid" | "beam"
    table: str  #: DutyCycle table: rows "t v_cmd F_ext [M_ext]"
    stop_time: float
    controller: str = "pe"  #: default controller kind
    step_size: float = 1.0e-3
    controller_params: dict = field(default_factory=dict)
    actuator_params: dict = field(default_factory=dict)
    load_params: dict = field(default_factory=dict)
    #: supply pressure held by another function [Pa] (chapter 9 digging: the bucket cylinder is
    #: dead-headed, "the pump pressure is held almost constant at 25 MPa"); the controller's
    #: p_s_cmd then does not reach the pump.  None: the controller commands the pump.
    pump_hold: float | None = None


#: folder of the shipped scenario files (one TOML file each)
SCENARIO_DIR = Path(__file__).resolve().parent / "scenario_files"

_KEYS = {f.name for f in fields(Scenario)}
_TABLES = ("controller_params", "actuator_params", "load_params")


def load_scenario(path: Path | str) -> Scenario:
    """A scenario from its TOML file; every problem names the file and the key (InputError)."""
    import math

    from cosim.errors import read_toml

    path = Path(path)
    data = read_toml(path, "scenario file")
    where = f"scenario file {str(path)!r}"
    unknown = set(data) - _KEYS
    if unknown:
        raise SystemDescriptionError(f"{where}: unknown key(s) {sorted(unknown)}; known: {sorted(_KEYS)}")
    data.setdefault("name", path.stem)
    data.setdefault("description", "")
    for k in ("machine", "load", "table", "stop_time"):
        if k not in data:
            raise SystemDescriptionError(f"{where}: missing key {k!r}")
    for k in ("name", "description", "machine", "load", "table", "controller"):
        if k in data and not isinstance(data[k], str):
            raise SystemDescriptionError(f"{where}: {k} must be a string, got {data[k]!r}")
    if data["load"] not in ("rigid", "beam"):
        raise SystemDescriptionError(f"{where}: load must be 'rigid' or 'beam', got {data['load']!r}")
    for k in ("stop_time", "step_size", "pump_hold"):
        if k in data:
            v = data[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise SystemDescriptionError(f"{where}: {k} must be a number > 0, got {v!r}")
            data[k] = float(v)
    for k in _TABLES:
        if k in data and not isinstance(data[k], dict):
            raise SystemDescriptionError(f"{where}: [{k}] must be a table, got {data[k]!r}")
    machine = data["machine"]
    if machine.endswith(".toml") and not Path(machine).is_absolute():
        data["machine"] = str((path.parent / machine).resolve())  # relative to the scenario file
    return Scenario(**data)


SCENARIOS: dict[str, Scenario] = {s.name: s for s in map(load_scenario, sorted(SCENARIO_DIR.glob("*.toml")))}


def scenario(name: str) -> Scenario:
    """A shipped scenario by name, or a scenario file (``.toml``) by path."""
    if str(name).endswith(".toml"):
        return load_scenario(name)
    try:
        return SCENARIOS[name]
    except KeyError:
        raise SystemDescriptionError(f"unknown scenario {name!r}; known: {sorted(SCENARIOS)} "
                                     f"(or a scenario .toml file)") from None


def vary(sc: Scenario, *, machine: str | None = None, table: str | None = None) -> Scenario:
    """The scenario with another machine file (for every component) and/or duty-cycle table."""
    import dataclasses

    changes = {}
    if machine is not None:
        changes["machine"] = str(machine)
    if table is not None:
        changes["table"] = str(table)
    return dataclasses.replace(sc, **changes) if changes else sc


def controller_fmu(kind_or_path: str, fmu_dir: Path = DEFAULT_FMU_DIR) -> Path:
    """A controller FMU path from a kind ("pe", "ch9_4", ...) or a path to a vendor's FMU."""
    if kind_or_path in CONTROLLER_FMUS:
        return Path(fmu_dir) / f"{CONTROLLER_FMUS[kind_or_path]}.fmu"
    p = Path(kind_or_path)
    if p.suffix != ".fmu":
        raise SystemDescriptionError(
            f"controller must be a kind {sorted(CONTROLLER_FMUS)} or a path to an .fmu, got {kind_or_path!r}"
        )
    return p


CONTROLLER_INPUTS = ("p_a", "p_b", "p_s", "p_r")
CONTROLLER_OUTPUTS = ("i_sa", "i_sb", "i_at", "i_bt", "p_s_cmd", "p_r_cmd")


def actuator_loop(duty: str, controller: str, actuator: str, load: str, *, external: str = "F_ext",
                  supply: str | tuple[str, int] = "controller", jacobian: bool = False,
                  impedance: bool = False, force_rate: bool = True) -> list[Connection]:
    """The connections of one hydraulic function: duty -> controller -> actuator <-> load.

    ``external``: the load's external input fed by the duty cycle ("F_ext" for
    RigidMass, "M_ext" for FlexibleBeam).  ``supply``: who sets the actuator's
    supply pressure: "controller" (its p_s_cmd), "held" (a fixed actuator
    parameter, nothing connected) or ``(pump, slot)``: a shared Pump FMU takes the
    controller's request and the actuator's flow and feeds back the pressure
    after the function's reducing valve (cosim.multi).  ``jacobian``: also connect the
    actuator's interface sensitivities dF_dx, dF_dv to the load (interface-Jacobian
    coupling, stable at coarse communication steps; RigidMass loads; build_system then
    steps the load before the actuator, docs/architecture.md says why).  ``impedance``:
    impedance coupling instead: the load's M_eff, F_load reach the actuator (an Actuator with
    ``mechanics`` = true: it integrates the piston motion with that impedance, restarted from the
    load's x, v at every step), its F_mean (and, with ``force_rate``, dF_dt: RigidMass) reach the
    load, which steps after it (docs/architecture.md, change 7).
    """
    c = [Connection(f"{duty}.v_cmd", f"{controller}.v_cmd")]
    c += [Connection(f"{actuator}.{p}", f"{controller}.{p}") for p in CONTROLLER_INPUTS]
    c += [Connection(f"{load}.x", f"{controller}.x"), Connection(f"{load}.v", f"{controller}.v")]
    c += [Connection(f"{controller}.{o}", f"{actuator}.{o}") for o in CONTROLLER_OUTPUTS if o != "p_s_cmd"]
    if supply == "controller":
        c.append(Connection(f"{controller}.p_s_cmd", f"{actuator}.p_s_cmd"))
    elif isinstance(supply, tuple):
        pump, slot = supply
        c += [Connection(f"{controller}.p_s_cmd", f"{pump}.p_s_cmd_{slot}"),
              Connection(f"{actuator}.Q_pump", f"{pump}.Q_s_{slot}"),
              Connection(f"{pump}.p_s_{slot}", f"{actuator}.p_s_cmd")]
    elif supply != "held":
        raise SystemDescriptionError(f"supply must be 'controller', 'held' or (pump, slot), got {supply!r}")
    c += [Connection(f"{load}.x", f"{actuator}.x"), Connection(f"{load}.v", f"{actuator}.v")]
    if jacobian and impedance:
        raise SystemDescriptionError("choose one coupling: the interface-Jacobian or the impedance coupling")
    force = "F_mean" if impedance else "F_cyl"
    c += [Connection(f"{actuator}.{force}", f"{load}.F_cyl"), Connection(f"{duty}.{external}", f"{load}.{external}")]
    if impedance:  # the actuator moves the piston with the load's impedance; the load follows with its force
        c += [Connection(f"{load}.M_eff", f"{actuator}.M_eff"), Connection(f"{load}.F_load", f"{actuator}.F_load")]
        if force_rate:
            c.append(Connection(f"{actuator}.dF_dt", f"{load}.dF_dt"))
    if jacobian:  # interface-Jacobian coupling: the load feels the hydraulic spring within its step
        c += [Connection(f"{actuator}.dF_dx", f"{load}.dF_dx"), Connection(f"{actuator}.dF_dv", f"{load}.dF_dv")]
    return c


def build_system(sc: Scenario, controller: str | None = None, fmu_dir: Path = DEFAULT_FMU_DIR,
                 controller_params: dict | None = None, notes: list[str] | None = None,
                 jacobian: bool = False, multirate: bool = True, impedance: bool = False) -> System:
    """``controller``: a kind or a vendor's FMU path; a vendor's FMU is checked against the contract
    (ContractError) and gets only the parameters it declares (``notes`` receives a line for each
    contract parameter it lacks: cosim.gate.contract).

    ``multirate``: the controller steps at its own ``sample_time`` (``Component.step =
    "sample_time"``: the value the scenario or ``controller_params`` set, else the FMU's
    default; at the system step when that is not a multiple of it).  A sampled controller
    gives the same results either way (cosim.algorithms, tests/test_cosim_multirate.py), in
    a tenth of its FMU calls at 1 ms / 10 ms.  False: every component at the system step
    (``simulate(..., multirate=False)`` and ``--single-rate`` do the same for any system).

    Coupling of actuator and load (:func:`actuator_loop`): ``jacobian`` the interface-Jacobian
    coupling (rigid loads; the load steps first), ``impedance`` the impedance coupling (any
    load; the Actuator gets ``mechanics`` = true and steps first, as always)."""
    fmu_dir = Path(fmu_dir)
    ctrl_path = controller_fmu(controller or sc.controller, fmu_dir)
    cparams = {"machine": sc.machine, **sc.controller_params, **(controller_params or {})}
    if controller is not None and controller not in CONTROLLER_FMUS:
        # a vendor's FMU: the contract parameters it declares and the tuning parameters asked for
        from cosim.gate.contract import vendor_controller

        cparams, vnotes = vendor_controller(ctrl_path, {"machine": sc.machine, **(controller_params or {})})
        if notes is not None:
            notes.extend(vnotes)
    load_fmu = "RigidMass" if sc.load == "rigid" else "FlexibleBeam"
    if jacobian and sc.load != "rigid":
        raise SystemDescriptionError(f"scenario {sc.name!r}: the interface-Jacobian coupling needs a rigid load "
                                     f"(RigidMass); the FlexibleBeam takes no dF_dx/dF_dv inputs (for it the "
                                     f"impedance coupling: docs/architecture.md, change 7)")
    if jacobian and impedance:
        raise SystemDescriptionError("choose one coupling: the interface-Jacobian or the impedance coupling")
    comps = (
        Component("duty", fmu_dir / "DutyCycle.fmu", {"table": sc.table}),
        Component("controller", ctrl_path, cparams, "sample_time" if multirate else None),
        Component("actuator", fmu_dir / "Actuator.fmu",
                  {"machine": sc.machine, **sc.actuator_params,
                   **({} if sc.pump_hold is None else {"p_s_cmd": float(sc.pump_hold)}),
                   **({"mechanics": True} if impedance else {})}),
        Component("load", fmu_dir / f"{load_fmu}.fmu", {"machine": sc.machine, **sc.load_params}),
    )
    if jacobian:  # the load steps first (with the actuator's force and its sensitivities), then the actuator
        comps = (comps[0], comps[1], comps[3], comps[2])
    conns = actuator_loop("duty", "controller", "actuator", "load",
                          external="F_ext" if sc.load == "rigid" else "M_ext",
                          supply="controller" if sc.pump_hold is None else "held",
                          jacobian=jacobian, impedance=impedance, force_rate=sc.load == "rigid")
    # a load started in static hold needs the actuator's chambers to carry it: bind its holding force
    binds = ()
    if sc.load_params.get("hold"):
        xa, xl = sc.actuator_params.get("x0", 0.0), sc.load_params.get("x0", 0.0)
        if xa != xl:
            raise SystemDescriptionError(f"scenario {sc.name!r}: hold start needs the same x0 for the actuator ({xa!r}) "
                               f"and the load ({xl!r})")
        binds = (Connection("load.F_hold", "actuator.F_hold"),)
    return System(sc.name, comps, tuple(conns), sc.step_size, sc.stop_time, binds)


def default_record(sc: Scenario) -> list[str]:
    rec = ["duty.v_cmd", "controller.mode", "controller.fault", "controller.p_s_cmd", "controller.p_r_cmd",
           "controller.i_sa", "controller.i_sb", "controller.i_at", "controller.i_bt",
           "actuator.p_a", "actuator.p_b", "actuator.p_s", "actuator.p_r", "actuator.F_cyl",
           "actuator.K_sa", "actuator.K_sb", "actuator.K_at", "actuator.K_bt",
           "actuator.Q_s", "actuator.P_pump", "actuator.E_pump", "actuator.E_throttle",
           "actuator.cavitation", "actuator.t_cav", "actuator.over_rated", "load.x", "load.v"]
    if sc.load == "beam":
        rec += ["load.theta", "load.omega", "load.w_tip"]
    return rec
