"""A seeded family of plausible machines for the family test (issue 13 item 3, docs/family.md).

Pure: no FMUs, no files unless asked (:func:`write_machine`).  Machine ``i`` of seed ``S``
is drawn from its own generator ``numpy.random.default_rng([S, i])``, so it is the same
whatever ``n`` is, and a failing machine can be regenerated alone.

Draw (the issue's ranges; log-uniform where the range spans more than a decade of scale):

=================  =======================  ============================================
quantity           range                    distribution
=================  =======================  ============================================
bore               40-160 mm                log-uniform
area ratio R       1.2-3                    uniform; rod = bore sqrt(1 - 1/R)
stroke             0.3-2.5 m                uniform
equivalent mass    100 kg-20 t              log-uniform
pump p_max         10-35 MPa                uniform
pump q_max         20-300 L/min             log-uniform
=================  =======================  ============================================

Valves sized to the pump (the datasheet route of docs/machines.md: a rated flow ``Q_nom``
at ``dp_nom`` = 10 bar, the loader derives K_max = Q_nom / sqrt(dp_nom), eq. 5.12): the
supply valves K_sa, K_sb and the rod-side tank valve K_bt are rated for the pump flow
times a margin ``f`` (uniform 1.0-1.5, one per machine); the head-side tank valve K_at
passes the head flow of a retraction, R times the pump flow, so it is rated R f q_max.

Everything else is the thesis machines' (backhoe_crowd.toml), scaled where it scales:
fluid (700 MPa, no free air), valve dynamics (5.3.3) and map (fig. 5.6 shape), return
check cracking at 0.7 MPa (3.2), seal friction a1 = 0.76 % and a2 = 0.38 % of A_a and
viscous C = 3000 N s/m x bore / 100 mm (the crowd's values per area and per seal
circumference), dead volumes V0 = 0.1 L of hose + 30 mm of cylinder, pump lines
0.5 L x sqrt(q_max / 40 L/min).

Plausibility (a draw failing any rule is rejected and drawn again from the same generator;
:func:`problems` names the rule):

1. rod < bore: by construction (R > 1); checked anyway.
2. PE lifts its own mass: F_PE = p_max A_a - p_crack A_b >= 2 M g (the machine can at
   least lift its equivalent mass as a weight, with a factor 2 for acceleration and load).
3. hydraulic natural frequency at mid stroke (:func:`models.machines.derived.hydraulic_natural_frequency`)
   within 2-40 Hz: below 2 Hz a mobile machine is unusable (the thesis's boom is about
   3 Hz); above 40 Hz the mass is implausibly small for the bore.
4. PE full-stroke time stroke / (q_max / A_a) within 1.5-30 s: a cylinder that strokes
   faster than 1.5 s at full pump flow, or slower than 30 s, is not a working machine
   (and the standard duty cycle must fit in the stroke: docs/family.md).

Every written value's provenance is ``assumed`` (a drawn value; its note gives the draw)
or ``reconstructed`` (derived by a rule; its note gives the rule), except the thesis's
seed values that are copied (``seed`` with their ref).
"""
from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from models.hydraulics.actuator import ENERGY_OUTPUTS
from models.hydraulics.chamber import chamber_volumes
from models.machines import Machine, ParameterError, machine_from_dict
from models.modes.capability import capability_point, max_force, max_speed
from models.modes.core import Mode

__all__ = ["RANGES", "FamilyMachine", "draw", "problems", "generate", "machine_data", "machine_toml",
           "write_machine", "to_machine", "mode_capability", "cavitation_speed", "must_cavitate",
           "published_energy_balance", "generate_one", "G", "DP_NOM", "MAX_DRAWS"]

G = 9.81  #: [m/s^2] for rule 2
DP_NOM = 1.0e6  #: [Pa] rated pressure drop of the valves (10 bar, a common datasheet condition)
MAX_DRAWS = 1000  #: draws per machine before giving up (ParameterError)

#: name -> (low, high, "log" | "lin", resolution), SI; a draw is rounded to its resolution
#: (inside the range: the range's ends are multiples of it), so the file and the draw agree
RANGES: dict[str, tuple[float, float, str, float]] = {
    "bore": (0.040, 0.160, "log", 1e-4),  # 0.1 mm
    "R": (1.2, 3.0, "lin", 1e-3),
    "stroke": (0.3, 2.5, "lin", 1e-3),  # 1 mm
    "mass": (100.0, 20000.0, "log", 1.0),  # 1 kg
    "p_max": (10e6, 35e6, "lin", 1e5),  # 0.1 MPa
    "q_max": (20.0 / 60000.0, 300.0 / 60000.0, "log", 0.1 / 60000.0),  # 0.1 L/min
    "valve_margin": (1.0, 1.5, "lin", 1e-2),
}
#: plausibility limits of the rules above
F_LIFT_FACTOR = 2.0
F_H_RANGE = (2.0, 40.0)  #: [Hz] rule 3
T_STROKE_RANGE = (1.5, 30.0)  #: [s] rule 4

#: the thesis's seed values and the crowd's assumed ones, copied (backhoe_crowd.toml)
_MAP_CURRENT = [0.0, 0.25, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6]
_MAP_FORWARD = [0.0, 0.0, 0.04, 0.14, 0.30, 0.50, 0.72, 0.90, 1.0]
_MAP_REVERSE = [0.0, 0.0, 0.03, 0.11, 0.26, 0.45, 0.66, 0.85, 0.97]


@dataclass(frozen=True)
class FamilyMachine:
    """One drawn machine: the drawn quantities (SI) and where it comes from."""

    seed: int
    index: int
    bore: float  #: [m]
    R: float  #: area ratio A_a / A_b
    stroke: float  #: [m]
    mass: float  #: [kg]
    p_max: float  #: [Pa]
    q_max: float  #: [m^3/s]
    valve_margin: float  #: valve rated flow / the flow it must pass
    draws: int = 1  #: draws it took (rejections + 1)

    @property
    def name(self) -> str:
        return f"family_s{self.seed}_m{self.index:03d}"

    @property
    def rod(self) -> float:
        """[m]: A_b = A_a / R, i.e. rod = bore sqrt(1 - 1/R)."""
        return self.bore * math.sqrt(1.0 - 1.0 / self.R)

    @property
    def A_a(self) -> float:
        return math.pi * self.bore ** 2 / 4.0


def _uniform(rng, lo, hi, kind, res):
    x = math.exp(rng.uniform(math.log(lo), math.log(hi))) if kind == "log" else rng.uniform(lo, hi)
    return float(min(max(round(x / res) * res, lo), hi))


def draw(rng) -> dict[str, float]:
    """One unchecked draw of the quantities of :data:`RANGES` from the numpy Generator ``rng``."""
    return {k: _uniform(rng, *spec) for k, spec in RANGES.items()}


def _check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"seed must be an integer >= 0, got {seed!r}")
    return int(seed)


def problems(fm: FamilyMachine) -> list[str]:
    """The plausibility rules (module docstring) ``fm`` breaks; empty: plausible."""
    from models.machines.derived import hydraulic_natural_frequency

    out = []
    if not fm.rod < fm.bore:
        out.append(f"rule 1: rod {fm.rod * 1e3:.4g} mm >= bore {fm.bore * 1e3:.4g} mm")
    m = to_machine(fm)
    cyl = m.cylinder
    F_pe = max_force(Mode.PE, A_a=cyl.A_a, A_b=cyl.A_b, p_s=m.pump.p_max, p_r=m.return_line.p_crack)
    if F_pe < F_LIFT_FACTOR * fm.mass * G:
        out.append(f"rule 2: PE force {F_pe / 1e3:.4g} kN < {F_LIFT_FACTOR:g} M g = "
                   f"{F_LIFT_FACTOR * fm.mass * G / 1e3:.4g} kN")
    f_h = hydraulic_natural_frequency(m) / (2.0 * math.pi)
    if not F_H_RANGE[0] <= f_h <= F_H_RANGE[1]:
        out.append(f"rule 3: natural frequency {f_h:.4g} Hz outside {F_H_RANGE[0]:g}-{F_H_RANGE[1]:g} Hz")
    t_s = cyl.stroke / max_speed(Mode.PE, A_a=cyl.A_a, A_b=cyl.A_b, Q_max=m.pump.q_max)
    if not T_STROKE_RANGE[0] <= t_s <= T_STROKE_RANGE[1]:
        out.append(f"rule 4: PE full-stroke time {t_s:.4g} s outside {T_STROKE_RANGE[0]:g}-{T_STROKE_RANGE[1]:g} s")
    return out


def generate_one(seed: int, index: int) -> FamilyMachine:
    """Machine ``index`` of ``seed``: drawn from ``default_rng([seed, index])`` until plausible."""
    seed = _check_seed(seed)
    index = _check_seed(index)
    rng = np.random.default_rng([seed, index])
    for k in range(1, MAX_DRAWS + 1):
        fm = FamilyMachine(seed, index, draws=k, **draw(rng))
        if not problems(fm):
            return fm
    raise ParameterError(f"no plausible machine in {MAX_DRAWS} draws for seed {seed}, index {index}")


def generate(n: int, seed: int = 0) -> list[FamilyMachine]:
    """``n`` plausible machines of ``seed`` (machine i is :func:`generate_one` (seed, i))."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ParameterError(f"n must be an integer >= 1, got {n!r}")
    return [generate_one(seed, i) for i in range(int(n))]


# ----------------------------------------------------------------------------- the machine file
def _e(value, unit, note=None, *, source="assumed", ref=None) -> dict:
    d = {"value": value, "unit": unit, "source": source}
    if ref is not None:
        d["ref"] = ref
    if note is not None:
        d["note"] = note
    return d


def _r(value, unit, note):
    return _e(value, unit, note, source="reconstructed")


def _seed(value, unit, ref):
    return _e(value, unit, source="seed", ref=ref)


def _drawn(fm: FamilyMachine, key: str) -> str:
    lo, hi, kind, _ = RANGES[key]
    return (f"family draw (seed {fm.seed}, machine {fm.index}): {'log-' if kind == 'log' else ''}uniform "
            f"in [{lo:g}, {hi:g}] SI, rounded (models/machines/family.py)")


def machine_data(fm: FamilyMachine) -> dict:
    """The machine-file data (the TOML structure of docs/machines.md) of ``fm``, in the
    datasheet forms (bore/rod, q_max in L/min, Q_nom at dp_nom)."""
    A_a = fm.A_a
    A_b = A_a / fm.R
    q_lpm = fm.q_max * 60000.0
    f = fm.valve_margin
    V0 = 0.1e-3 + 0.03 * A_a
    V_line = 0.5e-3 * math.sqrt(q_lpm / 40.0)
    p_r = 0.7e6
    # the return check passes the largest return flow (R q_max, a retraction) fully open
    K_check = 1.5 * fm.R * fm.q_max / math.sqrt(0.3e6)
    F_pe = fm.p_max * A_a - p_r * A_b
    mm2 = lambda a: a * 1e6  # noqa: E731
    return {
        "machine": {"name": fm.name, "description": (
            f"family machine {fm.index} of seed {fm.seed}: {fm.bore * 1e3:.1f}/{fm.rod * 1e3:.1f} x "
            f"{fm.stroke * 1e3:.0f} mm, {fm.mass:.0f} kg, {fm.p_max / 1e6:.1f} MPa / {q_lpm:.1f} L/min")},
        "cylinder": {
            "bore": _e(fm.bore * 1e3, "mm", _drawn(fm, "bore")),
            "rod": _r(fm.rod * 1e3, "mm", f"rod = bore sqrt(1 - 1/R) for the drawn area ratio R = {fm.R!r} "
                                         f"({_drawn(fm, 'R')})"),
            "stroke": _e(fm.stroke * 1e3, "mm", _drawn(fm, "stroke")),
            "V0_a": _r(V0 * 1e3, "L", "dead volume 0.1 L of hose plus 30 mm of head area (family rule)"),
            "V0_b": _r(V0 * 1e3, "L", "as V0_a"),
        },
        "fluid": {
            "bulk_modulus": _e(700.0, "MPa", "as backhoe_crowd: effective bulk modulus of oil plus hoses"),
            "air_fraction": _e(0.0, "1", "as backhoe_crowd: air lumped into the bulk modulus"),
            "p_atm": _e(0.101325, "MPa", "standard atmosphere"),
            "p_vapour": _e(-0.098, "MPa", "as backhoe_crowd: about 3 kPa absolute, as gauge"),
            "density": _e(870.0, "kg/m^3", "ISO VG 46 mineral oil at 40 C, as backhoe_crowd"),
            "polytropic_n": _e(1.4, "1", "as backhoe_crowd"),
        },
        "friction": {
            "a1": _r(mm2(0.0076 * A_a), "mm^2", "0.76 % of A_a: the crowd's 60 mm^2 per its 7854 mm^2"),
            "a2": _r(mm2(0.0038 * A_a), "mm^2", "0.38 % of A_a: the crowd's 30 mm^2 per its 7854 mm^2"),
            "C": _r(3000.0 * fm.bore / 0.1, "N*s/m", "the crowd's 3000 N s/m for 100 mm, by seal circumference"),
            "v_smooth": _e(0.005, "m/s", "as backhoe_crowd (numerics)"),
        },
        "end_stop": {
            "stiffness": _e(1.0e8, "N/m", "as backhoe_crowd: a stiff end cap"),
            "damping": _e(2.0e5, "N*s/m", "as backhoe_crowd"),
        },
        "valve": {
            "omega_n": _seed(72.05, "rad/s", "5.3.3 eq 5.11 (the thesis's EHPVs)"),
            "zeta": _seed(1.25, "1", "5.3.3 eq 5.11 (the thesis's EHPVs)"),
            "p_laminar": _e(0.1, "MPa", "as backhoe_crowd (numerics)"),
            "dp_nom": _e(DP_NOM / 1e5, "bar", "rated pressure drop of the valves, a common datasheet condition"),
            "Q_nom": {
                "sa": _r(f * q_lpm, "L/min", f"pump flow x margin f = {f!r} ({_drawn(fm, 'valve_margin')})"),
                "sb": _r(f * q_lpm, "L/min", "as sa: the supply valve of the rod side passes the pump flow"),
                "at": _r(fm.R * f * q_lpm, "L/min", "R x pump flow x f: the head flow of a retraction"),
                "bt": _r(f * q_lpm, "L/min", "as sa"),
            },
            "map": {
                "current": _e(_MAP_CURRENT, "A", "the crowd's EHPV map (fig 5.6 shape)"),
                "forward": _e(_MAP_FORWARD, "1", "the crowd's EHPV map (fig 5.6 shape)"),
                "reverse": _e(_MAP_REVERSE, "1", "the crowd's EHPV map (fig 5.6 shape)"),
            },
        },
        "pump": {
            "p_max": _e(fm.p_max / 1e6, "MPa", _drawn(fm, "p_max")),
            "p_min": _r(min(3.0, 0.3 * fm.p_max / 1e6), "MPa", "standby: the crowd's 3 MPa, at most 30 % of p_max"),
            "q_max": _e(q_lpm, "L/min", _drawn(fm, "q_max")),
            "tau": _e(0.05, "s", "as backhoe_crowd"),
            "V_supply": _r(V_line * 1e3, "L", "0.5 L x sqrt(q_max / 40 L/min): hose sized to the flow"),
        },
        "return_line": {
            "p_crack": _seed(0.7, "MPa", "3.2 (P_r = 0.7 MPa), fig 5.1"),
            "K_check": _r(K_check * 3.6e6 * 1e3, "LPH/sqrt(MPa)",
                          "1.5 R q_max / sqrt(0.3 MPa): the largest return flow at the full-open rise"),
            "p_full_open": _e(0.3, "MPa", "as backhoe_crowd"),
            "p_tank": _e(0.0, "MPa", "vented tank"),
            "V_return": _r(V_line * 1e3, "L", "as pump.V_supply"),
        },
        "load": {
            "mass": _e(fm.mass, "kg", _drawn(fm, "mass")),
            "F_ext": _r(0.3 * F_pe / 1e3, "kN", "the family's opposing test load, 0.3 x PE force capability"),
        },
        "control": {
            "P_min": _r(0.4, "MPa", "5.3.3: above 0.4 MPa drop the EHPV conductance is independent of dp"),
            "p_cav": _e(0.2, "MPa", "as backhoe_crowd"),
            "p_chamber_max": _r(1.25 * fm.p_max / 1e6, "MPa", "cylinder rating 1.25 x pump p_max"),
            "v_max": _r(fm.q_max / A_a, "m/s", "PE flow limit q_max / A_a"),
        },
    }


def _toml_value(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return f"{float(v):.10g}"  # 10 significant digits: the draws' resolution, without float noise


def machine_toml(fm: FamilyMachine) -> str:
    """The machine file of ``fm`` as TOML text (loads with :func:`models.machines.load_machine`)."""
    lines = [f"# {fm.name}: generated by models/machines/family.py (docs/family.md); "
             f"regenerate with generate_one({fm.seed}, {fm.index})"]

    def table(prefix: str, t: dict) -> None:
        lines.append(f"\n[{prefix}]")
        subs = []
        for k, v in t.items():
            if isinstance(v, dict) and "value" in v:
                lines.append(f"{k} = {{ " + ", ".join(f"{a} = {_toml_value(b)}" for a, b in v.items()) + " }")
            elif isinstance(v, dict):
                subs.append((k, v))
            else:
                lines.append(f"{k} = {_toml_value(v)}")
        for k, v in subs:
            table(f"{prefix}.{k}", v)

    for k, v in machine_data(fm).items():
        table(k, v)
    return "\n".join(lines) + "\n"


def write_machine(fm: FamilyMachine, path: str | Path) -> Path:
    """Write the machine file of ``fm`` to ``path`` (a temporary file, then renamed)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(machine_toml(fm))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def to_machine(fm: FamilyMachine) -> Machine:
    """The :class:`Machine` of ``fm`` (the machine file's data through the loader)."""
    return machine_from_dict(machine_data(fm), fm.name)


# ----------------------------------------------------------------------------- what a mode can do
#: a continuously variable mode spans two discrete ones (chapter 8): its capability and its
#: anti-cavitation limit are the better of the two; the spool valve (PCLS) meters as PE / PR
_SPANS = {Mode.PHSRE: (Mode.PE, Mode.HSRE), Mode.PLSRE: (Mode.PE, Mode.LSRE),
          Mode.PLSRR: (Mode.PR, Mode.LSRR)}
_DISCRETE = (Mode.PE, Mode.PR, Mode.HSRE, Mode.LSRE, Mode.LSRR)


def _constituents(mode: Mode, direction: int) -> tuple[Mode, ...]:
    if mode in _SPANS:
        return _SPANS[mode]
    if mode is Mode.SPOOL:
        return (Mode.PE,) if direction > 0 else (Mode.PR,)
    if mode in _DISCRETE:
        return (mode,)
    return ()


def _ops(machine: Machine) -> dict:
    cyl = machine.cylinder
    return dict(A_a=cyl.A_a, A_b=cyl.A_b, p_s=machine.pump.p_max, p_r=machine.return_line.p_crack,
                Q_max=machine.pump.q_max, K_max=min(v.K_max for v in machine.valves.as_tuple()))


def mode_capability(machine: Machine, mode, direction: int, F_resist: float) -> float:
    """Largest steady speed magnitude [m/s] of ``mode`` moving in ``direction`` (+1 extension,
    -1 retraction) against ``F_resist`` [N] (> 0 resists the motion), valves fully open at the
    pump's limits (:func:`models.modes.capability.capability_point`, eq. 6.19-6.31).  A mode
    that moves the other way, or OFF, gives 0; a CVM the better of the two modes it spans."""
    mode = Mode(int(mode))
    ops = _ops(machine)
    best = 0.0
    for m in _constituents(mode, direction):
        if m.D != direction:
            continue
        best = max(best, capability_point(m, F_resist, **ops))
    return best


def _inlet_limit(machine: Machine, m: Mode) -> float:
    """Speed [m/s] above which the inlet chamber of discrete mode ``m`` cannot stay filled:
    the pump flow (eq. 4.66-4.67: PE Q/A_a, HSRE Q/(A_a - A_b), PR Q/A_b; LSRE/LSRR take none)
    or the inlet valve fully open with the chamber at zero pressure, K_max sqrt(p_n)/A_in
    (the p_a = 0 / p_b = 0 boundary of eq. 3.16-3.56, p_n the inlet's node pressure)."""
    ops = _ops(machine)
    A_in = ops["A_a"] if m.D > 0 else ops["A_b"]
    fed_by_pump = {Mode.PE: True, Mode.HSRE: True, Mode.PR: True, Mode.LSRE: False, Mode.LSRR: False}[m]
    p_n = ops["p_s"] if fed_by_pump else ops["p_r"]
    v_valve = ops["K_max"] * math.sqrt(p_n) / A_in
    return min(v_valve, max_speed(m, A_a=ops["A_a"], A_b=ops["A_b"], Q_max=ops["Q_max"]))


def cavitation_speed(machine: Machine, mode, direction: int, F_resist: float = -math.inf) -> float:
    """Speed [m/s] above which ``mode`` moving in ``direction`` must cavitate under an
    overrunning load: the highest :func:`_inlet_limit` of the discrete modes it is or spans
    (inf: OFF, or a mode moving the other way, never must).  The spool valve (PCLS) has no
    anti-cavitation function: it must cavitate at any speed where its meter-out notch cannot
    hold the load ``F_resist`` [N] (:func:`models.control.pcls.spool_steady`; the drop that
    notch needs does not depend on the speed), so its speed is 0 there and inf elsewhere."""
    mode = Mode(int(mode))
    if mode is Mode.SPOOL:
        if F_resist == -math.inf:  # no load given: an unbounded overrunning load
            return 0.0
        return 0.0 if _spool(machine, direction, F_resist, 1e-3).cavitating else math.inf
    lims = [_inlet_limit(machine, m) for m in _constituents(mode, direction) if m.D == direction]
    return max(lims) if lims else math.inf


def must_cavitate(machine: Machine, mode, direction: int, speed: float, F_resist: float) -> bool:
    """The mode's own anti-cavitation limit says it must cavitate: the load overruns
    (``F_resist`` < 0: it drives the motion) and the commanded ``speed`` [m/s] is above
    :func:`cavitation_speed`.  A resisting load keeps the inlet above the outlet's pressure,
    so it never must."""
    return F_resist < 0.0 and speed > cavitation_speed(machine, mode, direction, F_resist)


def _spool(machine: Machine, direction: int, F_resist: float, speed: float):
    from models.control.pcls import PCLSParams, spool_steady  # the spool's default notches (the FMU's)
    return spool_steady(machine, PCLSParams(), direction, direction * F_resist, speed)


def expected_speed(machine: Machine, mode, direction: int, F_resist: float, speed: float) -> tuple[float, str]:
    """Steady speed magnitude [m/s] that ``mode`` gives at the commanded ``speed`` moving in
    ``direction`` against ``F_resist`` [N] (> 0 resists the motion), and why: "command", or
    the mode's capability (:func:`mode_capability`) where it is below the command.  The spool
    valve meters open loop: under a load that overruns its meter-out notch the notch sets the
    speed (:func:`models.control.pcls.spool_steady`), above or below the command."""
    mode = Mode(int(mode))
    cap = mode_capability(machine, mode, direction, F_resist)
    if mode is Mode.SPOOL:
        st = _spool(machine, direction, F_resist, speed)
        if st.cavitating:
            return st.v, "the spool's meter-out notch under the overrunning load"
        if st.v < speed and st.v <= cap:
            return st.v, "the spool's full opening"
    if cap >= speed:
        return speed, "command"
    return cap, f"{mode.name}'s capability"


# ----------------------------------------------------------------------------- energy balance
#: the Actuator FMU's energy accumulators that close its balance: E_pump, E_throttle and
#: models.hydraulics.actuator.ENERGY_OUTPUTS
ACCUMULATORS = ("E_pump", "E_throttle") + ENERGY_OUTPUTS


def accumulated_energy_balance(**acc) -> dict[str, float]:
    """The actuator's energy balance over a run from its published accumulators (arrays over the
    recorded times, names :data:`ACCUMULATORS`; models/energy.py, eq. 5.16-5.22):

        E_pump = E_throttle + E_check + E_makeup + E_reducer + E_relief + E_tank + W_hyd + E_compression + residual

    Every term is the model's own integral, so the residual is rounding (it tests the bookkeeping
    end to end through the FMU, not a reconstruction).  ``scale`` = max(E_pump, E_throttle,
    |W_hyd|), ``rel_residual`` = residual / scale."""
    missing = [k for k in ACCUMULATORS if k not in acc]
    if missing:
        raise ParameterError(f"accumulated_energy_balance needs {list(ACCUMULATORS)}, missing {missing}")
    out = {k: float(np.asarray(acc[k], float)[-1] - np.asarray(acc[k], float)[0]) for k in ACCUMULATORS}
    out["residual"] = out["E_pump"] - sum(out[k] for k in ACCUMULATORS[1:])
    out["scale"] = max(out["E_pump"], out["E_throttle"], abs(out["W_hyd"]))
    out["rel_residual"] = out["residual"] / out["scale"] if out["scale"] > 0.0 else 0.0
    return out


def published_energy_balance(machine: Machine, t, *, p_a, p_b, p_s, p_r, x, v, Q_pump, Q_s, Q_r,
                             E_pump, E_throttle) -> dict[str, float]:
    """The power balance of :mod:`models.energy` closed from the Actuator FMU's published
    signals (arrays over the recorded times ``t``; trapezoidal integrals), constant bulk
    modulus (``fluid.air_fraction`` = 0, as the family's machines):

        E_pump = E_throttle + W_hyd + E_check + E_supply + E_compression + residual

    W_hyd = int (p_a A_a - p_b A_b) v dt (eq. 5.18: the work on the piston, friction and
    stops included); E_check = int (p_r - p_tank) Q_r dt (the back-pressure check);
    E_supply = int (p_s - p_r) (Q_pump - Q_s - V_s/B dp_s/dt) dt: the supply flow that
    leaves neither through the valves nor into the line's compression (the makeup reducing
    valve to the return node, the relief); E_compression = d/dt sum V p^2/2B minus
    int (p_a^2 A_a - p_b^2 A_b) v / 2B dt (the path integral of models.energy, eq. 5.16-5.17
    with V_a = V0_a + A_a x, V_b = V0_b + A_b (stroke - x)).  Not published, so in the
    residual: the makeup check's loss (p_tank - p_r) Q_makeup (kPa times its flow) and the
    chamber port reliefs'.  ``scale`` = max(E_pump, E_throttle, |W_hyd|), the largest flow of
    energy; ``rel_residual`` = residual / scale."""
    if machine.fluid.air_fraction != 0.0:
        raise ParameterError(f"published_energy_balance needs fluid.air_fraction = 0, got "
                             f"{machine.fluid.air_fraction!r}")
    t, p_a, p_b, p_s, p_r, x, v, Q_pump, Q_s, Q_r = (np.asarray(a, float) for a in
                                                     (t, p_a, p_b, p_s, p_r, x, v, Q_pump, Q_s, Q_r))
    E_pump, E_throttle = np.asarray(E_pump, float), np.asarray(E_throttle, float)
    cyl, B = machine.cylinder, machine.fluid.bulk_modulus
    V_s, V_r = machine.pump.V_supply, machine.return_line.V_return

    def integral(y):
        return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t))) if len(t) > 1 else 0.0

    def stored(i):
        V_a, V_b, _, _ = chamber_volumes(cyl, float(x[i]), 0.0)
        return (V_a * p_a[i] ** 2 + V_b * p_b[i] ** 2 + V_s * p_s[i] ** 2 + V_r * p_r[i] ** 2) / (2.0 * B)

    out = {"E_pump": float(E_pump[-1] - E_pump[0]), "E_throttle": float(E_throttle[-1] - E_throttle[0])}
    out["W_hyd"] = integral((p_a * cyl.A_a - p_b * cyl.A_b) * v)
    out["E_check"] = integral((p_r - machine.return_line.p_tank) * Q_r)
    dps = np.gradient(p_s, t) if len(t) > 1 else np.zeros_like(p_s)
    out["E_supply"] = integral((p_s - p_r) * (Q_pump - Q_s - V_s * dps / B))
    out["E_compression"] = stored(-1) - stored(0) - integral((p_a ** 2 * cyl.A_a - p_b ** 2 * cyl.A_b) * v / (2 * B))
    out["residual"] = out["E_pump"] - (out["E_throttle"] + out["W_hyd"] + out["E_check"] + out["E_supply"]
                                       + out["E_compression"])
    out["scale"] = max(out["E_pump"], out["E_throttle"], abs(out["W_hyd"]))
    out["rel_residual"] = out["residual"] / out["scale"] if out["scale"] > 0.0 else 0.0
    return out
