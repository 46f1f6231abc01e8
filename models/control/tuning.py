"""Controller tuning derived from the machine (issue 13): the rules behind the defaults.

A tuning value that the thesis gives for one machine (chapter 9's 13.5 kN switching load of the
backhoe crowd) is turned into a rule that gives that value on that machine and a value of the
same meaning on any other one.  A machine file may still state the value itself
(``control.regen_load``, with its provenance: the two backhoe functions state the thesis's
13.5 kN, seed 9.3), and an explicit controller parameter overrides both.  docs/tuning.md lists
every rule with its numbers on the shipped machines.

LSRE's force capability with a raised return line
--------------------------------------------------
In LSRE the head chamber is fed from the return line through K_at and the rod chamber drains to
it through K_bt; with the drops P_2 = p_r - p_a and P_3 = p_b - p_r the force balance
p_a A_a - p_b A_b = F (eq. 3.2) gives

    F = (R - 1) A_b p_r - R A_b P_2 - A_b P_3 .

With both drops at the controllable minimum P_min (eq. 2.37) and the return line at the highest
request the makeup can hold, p_r,max = p_max - P_min (the reducing valve needs P_min below the
pump, contract v2), the largest load LSRE moves is

    F_LSRE,max = A_b [(R - 1) p_r,max - (R + 1) P_min]                       (eq. 2.44-2.46)

(independent of the speed: the pump supplies only the makeup (A_a - A_b) v; the valves'
capacity limits the speed, not the force).  Backhoe crowd: A_b = 4737 mm^2, R = 1.658,
p_max = 25 MPa, P_min = 0.4 MPa: 71.7 kN.

Regeneration load (switch LSRE -> PE, PLSRE's regeneration range)
---------------------------------------------------------------
Chapter 9 (9.3) switches the crowd from LSRE to PE at 13.5 kN, "since the remaining part of the
motion needs higher force capability": a switch well before LSRE's capability, keeping reserve
for the load that keeps rising while the filtered estimate and the switch catch up.  As a share
of the capability that is 13.5 / 71.7 = 0.19 (:data:`REGEN_FRACTION`, reconstructed from 9.3),
and the rule is ``regen_load = REGEN_FRACTION x F_LSRE,max``.  Chapter 9's controller 3
interpolates over [10, 17] kN around it: the band is kept in proportion
(:data:`INTERP_BAND`, reconstructed from 9.3).
"""
from __future__ import annotations

from models.machines import Machine, ParameterError

__all__ = ["REGEN_FRACTION", "INTERP_BAND", "LOAD_BANDWIDTH_FRACTION", "COMMAND_RAMP_TIME", "lsre_force_capability",
           "regen_load", "interp_band", "search_rate", "load_bandwidth", "accel_limit", "resolve"]

#: regeneration load as a share of LSRE's force capability: 13.5 kN / 71.7 kN of the backhoe
#: crowd (9.3), *reconstructed*
REGEN_FRACTION = 0.19
#: chapter 9 controller 3's interpolation band [F_1, F_2] relative to the regeneration load:
#: [10, 17] kN / 13.5 kN (9.3), *reconstructed*
INTERP_BAND = (10.0 / 13.5, 17.0 / 13.5)
#: the openings' load-estimate bandwidth as a share of the hydraulic natural frequency at mid
#: stroke on a rigid load: the backhoe crowd's calibration, 30 rad/s of omega_h = 98.7 rad/s,
#: *reconstructed* (docs/tuning.md, "Load-estimate bandwidth")
LOAD_BANDWIDTH_FRACTION = 30.0 / 98.7044
#: the time in which the speed reference may go from rest to the machine's largest command
#: control.v_max: the crowd's 2 m/s^2 reaching its 0.3 m/s in 0.15 s (the value every controller had
#: for every machine until 2026-12-24), *reconstructed*
COMMAND_RAMP_TIME = 0.3 / 2.0


def accel_limit(machine: Machine) -> float:
    """Rate limit of the speed reference [m/s^2] (``accel_limit``, models.control.base): the
    machine file's ``control.accel_limit`` where it states one, else ``control.v_max`` /
    COMMAND_RAMP_TIME: the reference reaches the machine's largest command as fast as the crowd's
    calibration reaches its own.  One 2 m/s^2 for every machine made a fast one lag its command:
    the family's m025 (v_max 1.2 m/s, 102 kg) took 0.72 s to reverse at 0.72 m/s, longer than
    the family's hold, and failed the steady and oscillation checks for it."""
    stated = machine.control.accel_limit
    return stated if stated is not None else machine.control.v_max / COMMAND_RAMP_TIME


def lsre_force_capability(machine: Machine) -> float:
    """Largest load resisting extension that LSRE moves, F_LSRE,max [N] (module docstring)."""
    cyl, P_min = machine.cylinder, machine.control.P_min
    p_r_max = max(machine.return_line.p_crack, machine.pump.p_max - P_min)
    return cyl.A_b * ((cyl.R - 1.0) * p_r_max - (cyl.R + 1.0) * P_min)


def regen_load(machine: Machine) -> float:
    """The load up to which low-side regeneration is used [N]: the machine file's
    ``control.regen_load`` where it states one, else REGEN_FRACTION x F_LSRE,max."""
    stated = machine.control.regen_load
    if stated is not None:
        return float(stated)
    return REGEN_FRACTION * lsre_force_capability(machine)


def interp_band(machine: Machine) -> tuple[float, float]:
    """Chapter 9 controller 3's interpolation range (F_1, F_2) [N] around :func:`regen_load`.

    A regeneration load <= 0 (a machine whose LSRE cannot hold a resisting load) gives a band
    1 kN wide above it, so that F_2 > F_1 always."""
    F = regen_load(machine)
    if F <= 0.0:
        return F, F + 1.0e3
    return INTERP_BAND[0] * F, INTERP_BAND[1] * F


def load_bandwidth(machine: Machine) -> float:
    """Bandwidth [rad/s] of the load estimate behind the valve openings (``open_omega``,
    models.control.estimation): the machine file's ``control.load_bandwidth`` where it states
    one, else, for a rigid load, LOAD_BANDWIDTH_FRACTION x the hydraulic natural frequency at mid
    stroke (:func:`models.machines.derived.hydraulic_natural_frequency`): the estimate follows the
    load as fast as the crowd's calibration does relative to the resonance it must not feed back.
    A machine with a flexible load (a ``[beam]`` section) must state it: the estimate has to stay
    below the load's lowest lightly damped mode (the boom bouncing on its oil column, its first
    flexural mode), which the cylinder's data cannot give."""
    stated = machine.control.load_bandwidth
    if stated is not None:
        return stated
    if "beam" in machine.extra:
        raise ParameterError(f"machine {machine.name!r}: control.load_bandwidth must be stated for a flexible "
                             f"load ([beam] section): below the load's lowest lightly damped mode (docs/tuning.md)")
    from models.machines.derived import hydraulic_natural_frequency

    return LOAD_BANDWIDTH_FRACTION * hydraulic_natural_frequency(machine)


def search_rate(machine: Machine) -> float:
    """Start-up search rate of the driving node's request [Pa/s] (models.control.base, "Start-up
    search"): standby to p_max in ten pump time constants (0.5 s for tau = 0.05 s), *assumed*."""
    pump = machine.pump
    return (pump.p_max - pump.p_min) / (10.0 * max(pump.tau, 0.01))


def resolve(params, machine: Machine):
    """``params`` (a controller parameter dataclass) with every machine-derived tuning value left
    at None filled in: ``switch_load`` and ``regen_load`` by :func:`regen_load`, ``F_1``/``F_2`` by
    :func:`interp_band` (fields the dataclass does not have are skipped)."""
    import dataclasses

    names = {f.name for f in dataclasses.fields(params)}
    new = {}
    for name in ("switch_load", "regen_load"):
        if name in names and getattr(params, name) is None:
            new[name] = regen_load(machine)
    if "F_1" in names and (params.F_1 is None or params.F_2 is None):
        F_1, F_2 = interp_band(machine)
        F_1 = F_1 if params.F_1 is None else params.F_1
        F_2 = F_2 if params.F_2 is None else params.F_2
        if not F_2 > F_1:
            raise ParameterError(f"F_2 must be > F_1, got F_1={F_1!r}, F_2={F_2!r} (the unset one derived from "
                                 f"machine {machine.name!r}: models.control.tuning.interp_band)")
        new.update(F_1=F_1, F_2=F_2)
    return dataclasses.replace(params, **new) if new else params
