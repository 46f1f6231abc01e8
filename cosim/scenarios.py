"""Named scenarios: a system of FMUs (duty cycle, controller, actuator, load) and what to record.

A scenario is data: which machine, which load model, the operator/environment
table and the run length.  :func:`build_system` turns it into a
:class:`cosim.system.System` pointing at the FMUs in ``fmu_dir``; the
controller can be any FMU with the controller interface of docs/interfaces.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from cosim.execution import DEFAULT_FMU_DIR
from cosim.system import Component, Connection, System, SystemDescriptionError

#: controller kinds shipped as FMUs: kind -> FMU file stem
CONTROLLER_FMUS = {
    "pe": "ControllerPE",
    "discrete_rt": "ControllerDiscreteRT",
    "position_switch": "ControllerPositionSwitch",
    "load_switch": "ControllerLoadSwitch",
    "ch9_1": "ControllerCh9PE",
    "ch9_2": "ControllerCh9Abrupt",
    "ch9_3": "ControllerCh9Interp",
    "ch9_4": "ControllerPLSRE",
    "phsre": "ControllerPHSRE",
    "plsrr": "ControllerPLSRR",
    "pcls": "ControllerPCLS",
}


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


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            "crowd_air",
            "Backhoe crowd full extension in the air at 0.5 km/h (thesis 9.3.1): gravity assists "
            "at first, then opposes",
            "backhoe_crowd", "rigid",
            "0 0 -8000; 0.2 0.1389 -8000; 3.0 0.1389 6000; 6.5 0.1389 18000",
            7.0, controller="ch9_1",
        ),
        Scenario(
            "crowd_dig",
            "Backhoe crowd extension while digging: high opposing load, pump held near 25 MPa by the "
            "dead-headed bucket (thesis 9.2, 9.3.2)",
            "backhoe_crowd", "rigid",
            # assumed profile (the thesis gives none): gravity assists at first, then the soil resists
            "0 0 -8000; 0.2 0.1389 -8000; 2.0 0.1389 13500; 7.0 0.1389 90000",
            8.0, controller="ch9_1", pump_hold=24.5e6,
        ),
        Scenario(
            "extender_full",
            "Telehandler extender full stroke, boom horizontal, maximum command (thesis 6.4.2)",
            "telehandler_extender", "rigid",
            "0 0 0; 0.1 0.8 0; 10 0.8 0",
            8.0, controller="pe",
        ),
        Scenario(
            "boom_switch",
            "Telehandler boom raised on the flexible beam, PE switched to HSRE at 400 mm (thesis 7.7.2); "
            "starts at rest in static hold at x0 = 0.1 m (beam deflected under gravity, chamber "
            "pressure carrying it: FlexibleBeam hold, F_hold bound to the Actuator)",
            "telehandler_boom", "beam",
            "0 0 0 0; 0.1 0.3 0 0; 10 0.3 0 0",
            4.0, controller="position_switch",
            controller_params={"switch_fraction": 0.400 / 0.845},  # 400 mm of the 845 mm stroke
            actuator_params={"x0": 0.1},
            load_params={"x0": 0.1, "hold": True},
        ),
    )
}


def scenario(name: str) -> Scenario:
    try:
        return SCENARIOS[name]
    except KeyError:
        raise SystemDescriptionError(f"unknown scenario {name!r}; known: {sorted(SCENARIOS)}") from None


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
                  supply: str | tuple[str, int] = "controller") -> list[Connection]:
    """The connections of one hydraulic function: duty -> controller -> actuator <-> load.

    ``external``: the load's external input fed by the duty cycle ("F_ext" for
    RigidMass, "M_ext" for FlexibleBeam).  ``supply``: who sets the actuator's
    supply pressure: "controller" (its p_s_cmd), "held" (a fixed actuator
    parameter, nothing connected) or ``(pump, slot)``: a shared Pump FMU takes the
    controller's request and the actuator's flow and feeds back the pressure
    after the function's reducing valve (cosim.multi).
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
    c += [Connection(f"{actuator}.F_cyl", f"{load}.F_cyl"), Connection(f"{duty}.{external}", f"{load}.{external}")]
    return c


def build_system(sc: Scenario, controller: str | None = None, fmu_dir: Path = DEFAULT_FMU_DIR,
                 controller_params: dict | None = None) -> System:
    fmu_dir = Path(fmu_dir)
    ctrl_path = controller_fmu(controller or sc.controller, fmu_dir)
    cparams = {"machine": sc.machine, **sc.controller_params, **(controller_params or {})}
    if controller is not None and controller not in CONTROLLER_FMUS:
        # a vendor's FMU: only the contract parameters are set
        cparams = {"machine": sc.machine, **(controller_params or {})}
    load_fmu = "RigidMass" if sc.load == "rigid" else "FlexibleBeam"
    comps = (
        Component("duty", fmu_dir / "DutyCycle.fmu", {"table": sc.table}),
        Component("controller", ctrl_path, cparams),
        Component("actuator", fmu_dir / "Actuator.fmu",
                  {"machine": sc.machine, **sc.actuator_params,
                   **({} if sc.pump_hold is None else {"p_s_cmd": float(sc.pump_hold)})}),
        Component("load", fmu_dir / f"{load_fmu}.fmu", {"machine": sc.machine, **sc.load_params}),
    )
    conns = actuator_loop("duty", "controller", "actuator", "load",
                          external="F_ext" if sc.load == "rigid" else "M_ext",
                          supply="controller" if sc.pump_hold is None else "held")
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
           "actuator.cavitation", "actuator.t_cav", "load.x", "load.v"]
    if sc.load == "beam":
        rec += ["load.theta", "load.omega", "load.w_tip"]
    return rec
