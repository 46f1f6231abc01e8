"""Machine parameter sets, one TOML file per machine, loaded into frozen dataclasses.

Every entry in a machine file is a table ::

    A_a = { value = 7854, unit = "mm^2", source = "seed", ref = "9.2" }
    mass = { value = 900, unit = "kg", source = "assumed", note = "why" }

``source`` is one of ``seed`` (a value read from the thesis; ``ref`` names the
section, table or figure), ``datasheet`` or ``measured`` (``ref`` names the
document or the test), ``reconstructed`` (derived from other values; ``note``
says how) or ``assumed`` (no value known; ``note`` says why this one).
The loader refuses entries without a source, without a unit or with a unit of
another dimension (:mod:`models.machines.schema`; dimensionless: ``unit = "1"``),
values that are not numbers (a string, a Boolean), values outside the plausible
range of their quantity, unknown entries and unknown sections; every message
names the entry and the value as written (and, through :func:`load_machine`, the file).

Values are converted to SI through :mod:`models.units`; the dataclasses hold SI
only.  ``Machine.sources`` keeps the provenance of every value so that reports
can show it.

Sections that belong to one sub-model only (``[beam]``, ``[linkage]``) are kept
as plain SI dicts in ``Machine.extra``; the sub-model builds its own parameter
dataclass from them (see :mod:`models.beam`).
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

from models import units

MACHINE_DIR = Path(__file__).resolve().parent
SOURCES = ("seed", "datasheet", "measured", "reconstructed", "assumed")


class ParameterError(ValueError):
    """A parameter has a value that makes no physical sense.

    The message always names the parameter and its value.
    """


def _as_float(name: str, value) -> float:
    if value.__class__ is float:  # the common case, kept fast (controllers call this every sample)
        return value
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number, got {value!r}") from None


def require_positive(name: str, value: float) -> float:
    """Return ``value`` as float if finite and > 0, else raise ParameterError."""
    v = _as_float(name, value)
    if not (0.0 < v < math.inf):
        raise ParameterError(f"{name} must be finite and > 0, got {value!r}")
    return v


def require_nonnegative(name: str, value: float) -> float:
    v = _as_float(name, value)
    if not (0.0 <= v < math.inf):
        raise ParameterError(f"{name} must be finite and >= 0, got {value!r}")
    return v


def require_finite(name: str, value: float) -> float:
    v = _as_float(name, value)
    if not (-math.inf < v < math.inf):
        raise ParameterError(f"{name} must be finite, got {value!r}")
    return v


def require_range(name: str, value: float, lo: float, hi: float) -> float:
    v = require_finite(name, value)
    if not lo <= v <= hi:
        raise ParameterError(f"{name} must be in [{lo}, {hi}], got {value!r}")
    return v


# ---------------------------------------------------------------- dataclasses


@dataclass(frozen=True)
class Cylinder:
    """Double-acting single-rod cylinder (eq. 5.13-5.14, 5.18).

    ``V0_a`` is the head-side dead volume at x = 0 (fully retracted), ``V0_b``
    the rod-side dead volume at x = stroke (fully extended), so that
    V_a = V0_a + A_a x and V_b = V0_b + A_b (stroke - x).
    """

    A_a: float  #: head-side piston area [m^2]
    A_b: float  #: rod-side annulus area [m^2]
    stroke: float  #: [m]
    V0_a: float  #: head dead volume incl. hose [m^3]
    V0_b: float  #: rod dead volume incl. hose [m^3]

    def __post_init__(self) -> None:
        require_positive("cylinder.A_a", self.A_a)
        require_positive("cylinder.A_b", self.A_b)
        require_positive("cylinder.stroke", self.stroke)
        require_positive("cylinder.V0_a", self.V0_a)
        require_positive("cylinder.V0_b", self.V0_b)
        if self.A_b >= self.A_a:
            raise ParameterError(
                f"cylinder.A_b must be smaller than cylinder.A_a for a single-rod "
                f"cylinder, got A_b={self.A_b!r} >= A_a={self.A_a!r}"
            )

    @property
    def R(self) -> float:
        """Area ratio R = A_a / A_b (thesis notation)."""
        return self.A_a / self.A_b


@dataclass(frozen=True)
class Fluid:
    bulk_modulus: float  #: effective bulk modulus of oil (+hose) without free air [Pa]
    air_fraction: float  #: free air volume fraction at p_atm (0 = none)
    p_atm: float  #: atmospheric (reference) pressure, absolute [Pa]
    p_vapour: float  #: vapour pressure, gauge [Pa] (floor of chamber pressure)
    density: float  #: [kg/m^3]
    polytropic_n: float  #: polytropic index of entrained air

    def __post_init__(self) -> None:
        require_positive("fluid.bulk_modulus", self.bulk_modulus)
        require_range("fluid.air_fraction", self.air_fraction, 0.0, 0.5)
        require_positive("fluid.p_atm", self.p_atm)
        if not -self.p_atm <= self.p_vapour <= 0.0:
            raise ParameterError(
                f"fluid.p_vapour must be gauge and between -p_atm and 0, got {self.p_vapour!r}"
            )
        require_positive("fluid.density", self.density)
        require_positive("fluid.polytropic_n", self.polytropic_n)


@dataclass(frozen=True)
class Friction:
    """Cylinder friction of eq. 5.20: F_f = a1 (p_a - p_b) + a2 p_b + C v.

    The pressure terms are seal friction and act against the motion; the model
    multiplies them by a smooth sign of v (width ``v_smooth``) so that friction
    always dissipates (see models.hydraulics.cylinder).
    """

    a1: float  #: [m^2]
    a2: float  #: [m^2]
    C: float  #: viscous coefficient [N s/m]
    v_smooth: float  #: velocity of the smooth sign transition [m/s]

    def __post_init__(self) -> None:
        require_nonnegative("friction.a1", self.a1)
        require_nonnegative("friction.a2", self.a2)
        require_nonnegative("friction.C", self.C)
        require_positive("friction.v_smooth", self.v_smooth)


@dataclass(frozen=True)
class EndStop:
    stiffness: float  #: [N/m]
    damping: float  #: [N s/m]

    def __post_init__(self) -> None:
        require_positive("end_stop.stiffness", self.stiffness)
        require_nonnegative("end_stop.damping", self.damping)


@dataclass(frozen=True)
class ValveMap:
    """Steady current -> conductance map of an EHPV (fig. 5.6), as fractions of K_max."""

    current: tuple[float, ...]  #: solenoid current breakpoints [A], increasing
    forward: tuple[float, ...]  #: K/K_max in forward (side) flow, non-decreasing
    reverse: tuple[float, ...]  #: K/K_max in reverse (nose) flow, non-decreasing

    def __post_init__(self) -> None:
        n = len(self.current)
        if n < 2 or len(self.forward) != n or len(self.reverse) != n:
            raise ParameterError(
                f"valve.map needs >= 2 points and equal lengths, got current={n}, "
                f"forward={len(self.forward)}, reverse={len(self.reverse)}"
            )
        for i in range(n):
            require_nonnegative(f"valve.map.current[{i}]", self.current[i])
            require_range(f"valve.map.forward[{i}]", self.forward[i], 0.0, 1.0)
            require_range(f"valve.map.reverse[{i}]", self.reverse[i], 0.0, 1.0)
        for i in range(1, n):
            if self.current[i] <= self.current[i - 1]:
                raise ParameterError(
                    f"valve.map.current must increase, got {self.current[i - 1]!r} then {self.current[i]!r}"
                )
            if self.forward[i] < self.forward[i - 1] or self.reverse[i] < self.reverse[i - 1]:
                raise ParameterError(f"valve.map forward/reverse must be non-decreasing (index {i})")

    @property
    def i_max(self) -> float:
        return self.current[-1]


@dataclass(frozen=True)
class Valve:
    """One EHPV: second-order conductance dynamics (eq. 5.11) and steady map (fig. 5.6)."""

    K_max: float  #: maximum conductance [m^3/(s sqrt(Pa))]
    omega_n: float  #: [rad/s]
    zeta: float  #: [-]
    p_laminar: float  #: laminar transition pressure of the orifice regularisation [Pa]
    map: ValveMap

    def __post_init__(self) -> None:
        require_positive("valve.K_max", self.K_max)
        require_positive("valve.omega_n", self.omega_n)
        require_positive("valve.zeta", self.zeta)
        require_positive("valve.p_laminar", self.p_laminar)


@dataclass(frozen=True)
class Valves:
    sa: Valve
    sb: Valve
    at: Valve
    bt: Valve

    def as_tuple(self) -> tuple[Valve, Valve, Valve, Valve]:
        return (self.sa, self.sb, self.at, self.bt)


VALVE_NAMES = ("sa", "sb", "at", "bt")


@dataclass(frozen=True)
class Pump:
    """Pressure-controlled variable-displacement pump (supply node)."""

    p_max: float  #: relief / maximum pressure [Pa]
    p_min: float  #: standby (minimum) pressure [Pa]
    q_max: float  #: maximum flow [m^3/s]
    tau: float  #: time constant of the pressure-request lag [s]
    V_supply: float  #: supply line volume [m^3]

    def __post_init__(self) -> None:
        require_positive("pump.p_max", self.p_max)
        require_nonnegative("pump.p_min", self.p_min)
        require_positive("pump.q_max", self.q_max)
        require_positive("pump.tau", self.tau)
        require_positive("pump.V_supply", self.V_supply)
        if self.p_min >= self.p_max:
            raise ParameterError(f"pump.p_min must be < pump.p_max, got {self.p_min!r} >= {self.p_max!r}")


@dataclass(frozen=True)
class ReturnLine:
    """Return line node with a check valve to tank (back pressure for regeneration)."""

    p_crack: float  #: check valve cracking pressure [Pa]
    K_check: float  #: check valve conductance when fully open [m^3/(s sqrt(Pa))]
    p_full_open: float  #: pressure above cracking at which the check is fully open [Pa]
    p_tank: float  #: tank pressure, gauge [Pa]
    V_return: float  #: return line volume [m^3]

    def __post_init__(self) -> None:
        require_nonnegative("return_line.p_crack", self.p_crack)
        require_positive("return_line.K_check", self.K_check)
        require_positive("return_line.p_full_open", self.p_full_open)
        require_finite("return_line.p_tank", self.p_tank)
        require_positive("return_line.V_return", self.V_return)


@dataclass(frozen=True)
class Load:
    """Rigid translational load seen by the piston (thesis M, F of eq. 5.18)."""

    mass: float  #: [kg]
    F_ext: float  #: constant external force opposing extension [N]

    def __post_init__(self) -> None:
        require_positive("load.mass", self.mass)
        require_finite("load.F_ext", self.F_ext)


@dataclass(frozen=True)
class ControlLimits:
    """Limits the quasi-static controllers respect (section 2.4, 2.5)."""

    P_min: float  #: minimum pressure drop across an EHPV for good control [Pa] (eq. 2.37)
    p_cav: float  #: minimum chamber pressure threshold (cavitation guard) [Pa] (eq. 2.32)
    p_chamber_max: float  #: maximum chamber pressure design limit [Pa] (eq. 2.33-2.35)
    v_max: float  #: maximum commanded speed [m/s]
    #: bandwidth of the load estimate behind the valve openings [rad/s]: an ECU
    #: calibration per machine (below the load's lowest lightly damped mode on a
    #: flexible load, high on a rigid one); see models.control.estimation
    load_bandwidth: float

    def __post_init__(self) -> None:
        require_positive("control.P_min", self.P_min)
        require_positive("control.load_bandwidth", self.load_bandwidth)
        require_nonnegative("control.p_cav", self.p_cav)
        require_positive("control.p_chamber_max", self.p_chamber_max)
        require_positive("control.v_max", self.v_max)


@dataclass(frozen=True)
class Source:
    kind: str  #: seed | reconstructed | assumed
    ref: str  #: section/table/figure in the seed, or ""
    note: str  #: how reconstructed / why assumed
    unit: str  #: unit as written in the file
    raw: Any  #: value as written in the file


@dataclass(frozen=True)
class Machine:
    name: str
    description: str
    cylinder: Cylinder
    fluid: Fluid
    friction: Friction
    end_stop: EndStop
    valves: Valves
    pump: Pump
    return_line: ReturnLine
    load: Load
    control: ControlLimits
    sources: Mapping[str, Source] = field(repr=False, compare=False)
    extra: Mapping[str, Mapping[str, Any]] = field(repr=False, compare=False)

    @property
    def R(self) -> float:
        return self.cylinder.R

    def source(self, key: str) -> Source:
        """Provenance of a value, ``key`` like ``"cylinder.A_a"``."""
        return self.sources[key]


# -------------------------------------------------------------------- loading


_ENTRY_KEYS = {"value", "unit", "source", "ref", "note"}


def _number(key: str, v: Any, unit: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        what = "a string" if isinstance(v, str) else type(v).__name__
        raise ParameterError(f"{key}: value must be a number, got {v!r} ({what})")
    si = units.to_si(float(v), unit)
    if not math.isfinite(si):
        raise ParameterError(f"{key}: value must be finite, got {v!r} {unit}")
    return si


def _parse_entry(key: str, entry: Any, sources: dict[str, Source]) -> Any:
    """One machine-file entry: provenance checked, unit and dimension checked (schema.py),
    value converted to SI and checked against the plausible range."""
    from models.machines.schema import SCHEMA

    if not isinstance(entry, dict) or "value" not in entry:
        raise ParameterError(f"{key}: every entry needs a table with value/unit/source, got {entry!r}")
    extra = set(entry) - _ENTRY_KEYS
    if extra:
        raise ParameterError(f"{key}: unknown field(s) {sorted(extra)}; an entry has {sorted(_ENTRY_KEYS)}")
    kind = entry.get("source")
    if kind not in SOURCES:
        raise ParameterError(f"{key}: source must be one of {SOURCES}, got {kind!r}")
    ref = str(entry.get("ref", ""))
    note = str(entry.get("note", ""))
    if kind in ("seed", "datasheet", "measured") and not ref:
        raise ParameterError(f"{key}: a {kind} value must name where it comes from in 'ref' "
                             f"({'the section of the seed' if kind == 'seed' else 'the document or test'})")
    if kind in ("reconstructed", "assumed") and not note:
        raise ParameterError(f"{key}: a {kind} value must say how/why in 'note'")
    raw = entry["value"]
    if isinstance(raw, str) and key not in SCHEMA:
        sources[key] = Source(kind, ref, note, str(entry.get("unit", "")), raw)
        return raw
    if key not in SCHEMA:
        raise ParameterError(f"{key}: unknown entry (not a value the models read: a misspelled name?)")
    dim, lo, hi = SCHEMA[key]
    if "unit" not in entry:
        raise ParameterError(f"{key}: needs a unit ({dim}: one of {units.units_of(dim)})"
                             + ("; dimensionless values write unit = \"1\"" if dim == "dimensionless" else ""))
    unit = str(entry["unit"])
    if units.DIMENSION.get(unit) != dim:
        raise ParameterError(f"{key}: unit {unit!r} is not a unit of {dim} (one of {units.units_of(dim)})")
    sources[key] = Source(kind, ref, note, unit, raw)
    vals = [_number(key, v, unit) for v in raw] if isinstance(raw, list) else [_number(key, raw, unit)]
    for v, r in zip(vals, raw if isinstance(raw, list) else [raw]):
        if not lo <= v <= hi:
            raise ParameterError(f"{key}: {r!r} {unit} is outside the plausible range "
                                 f"[{units.from_si(lo, unit):.6g}, {units.from_si(hi, unit):.6g}] {unit} "
                                 f"(a wrong unit or a typo?)")
    return tuple(vals) if isinstance(raw, list) else vals[0]


def _section(data: dict, name: str, prefix: str, sources: dict[str, Source]) -> dict[str, Any]:
    try:
        sec = data[name]
    except KeyError:
        raise ParameterError(f"machine file lacks section [{prefix}]") from None
    out: dict[str, Any] = {}
    for k, v in sec.items():
        key = f"{prefix}.{k}"
        if isinstance(v, dict) and "value" not in v:
            continue  # a sub-table, handled by the caller
        out[k] = _parse_entry(key, v, sources)
    return out


def _build(cls, values: dict[str, Any], prefix: str, sources: dict[str, Source] | None = None):
    names = {f.name for f in fields(cls)}
    missing = names - set(values)
    unknown = set(values) - names
    if missing:
        raise ParameterError(f"[{prefix}] lacks {sorted(missing)}")
    if unknown:
        raise ParameterError(f"[{prefix}] has unknown entries {sorted(unknown)}")
    try:
        return cls(**values)
    except ParameterError as exc:
        # name the value as written in the file too (the dataclass saw SI)
        for k in values:
            src = (sources or {}).get(f"{prefix}.{k}")
            if src is not None and f"{prefix}.{k} " in str(exc) + " ":
                raise ParameterError(f"{exc} (file value {src.raw!r} {src.unit})") from None
        raise


def machine_from_dict(data: dict, name: str = "machine") -> Machine:
    """Build a :class:`Machine` from parsed TOML data (see the module docstring)."""
    sources: dict[str, Source] = {}
    meta = data.get("machine", {})
    cyl = _build(Cylinder, _section(data, "cylinder", "cylinder", sources), "cylinder", sources)
    fluid = _build(Fluid, _section(data, "fluid", "fluid", sources), "fluid", sources)
    fric = _build(Friction, _section(data, "friction", "friction", sources), "friction", sources)
    stop = _build(EndStop, _section(data, "end_stop", "end_stop", sources), "end_stop", sources)

    vsec = data.get("valve")
    if vsec is None:
        raise ParameterError("machine file lacks section [valve]")
    common = _section(data, "valve", "valve", sources)
    vmap = _build(ValveMap, _section(vsec, "map", "valve.map", sources), "valve.map", sources)
    kmax = _section(vsec, "K_max", "valve.K_max", sources)
    valves = {}
    for vn in VALVE_NAMES:
        if vn not in kmax:
            raise ParameterError(f"[valve.K_max] lacks {vn}")
        valves[vn] = Valve(K_max=kmax[vn], map=vmap, **common)
    valveset = Valves(**valves)

    pump = _build(Pump, _section(data, "pump", "pump", sources), "pump", sources)
    ret = _build(ReturnLine, _section(data, "return_line", "return_line", sources), "return_line", sources)
    load = _build(Load, _section(data, "load", "load", sources), "load", sources)
    ctrl = _build(ControlLimits, _section(data, "control", "control", sources), "control", sources)

    known = {"machine", "cylinder", "fluid", "friction", "end_stop", "valve", "pump",
             "return_line", "load", "control"}
    from models.machines.schema import EXTRA_SECTIONS

    extra = {}
    for sec_name in data:
        if sec_name not in known:
            if sec_name not in EXTRA_SECTIONS:
                raise ParameterError(f"unknown section [{sec_name}]; known: {sorted(known | set(EXTRA_SECTIONS))}")
            extra[sec_name] = MappingProxyType(_section(data, sec_name, sec_name, sources))
    return Machine(
        name=str(meta.get("name", name)),
        description=str(meta.get("description", "")),
        cylinder=cyl,
        fluid=fluid,
        friction=fric,
        end_stop=stop,
        valves=valveset,
        pump=pump,
        return_line=ret,
        load=load,
        control=ctrl,
        sources=MappingProxyType(sources),
        extra=MappingProxyType(extra),
    )


def available() -> list[str]:
    """Names of the machine files shipped with the package."""
    return sorted(p.stem for p in MACHINE_DIR.glob("*.toml"))


def load_machine(name_or_path: str | Path, search: "list[Path] | tuple[Path, ...]" = ()) -> Machine:
    """Load a machine by name (``"backhoe_crowd"``) or from a TOML file path.

    A bare name is looked up in ``search`` (e.g. an FMU's own resources copy of
    this folder) and then in the package's machine folder.  An unknown name
    raises :class:`ParameterError` naming it (an FMU reports it as a parameter
    error), so does a file that cannot be parsed.
    """
    p = Path(str(name_or_path))
    if not str(name_or_path).strip():
        raise ParameterError(f"machine must name a machine file, got {name_or_path!r}")
    if not p.suffix and p.name == str(name_or_path):
        for d in [*map(Path, search), MACHINE_DIR]:
            if (Path(d) / f"{name_or_path}.toml").is_file():
                p = Path(d) / f"{name_or_path}.toml"
                break
        else:
            raise ParameterError(f"machine {str(name_or_path)!r} not found; available: {available()} "
                                 f"(or a path to a machine .toml file)")
    if not p.exists():
        raise ParameterError(f"machine file {str(p)!r} not found; available: {available()}")
    if not p.is_file():
        raise ParameterError(f"machine file {str(p)!r} is not a file")
    try:
        with p.open("rb") as fh:
            data = tomllib.load(fh)
    except OSError as exc:
        raise ParameterError(f"machine file {str(p)!r} cannot be read: {exc.strerror or exc}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ParameterError(f"machine file {str(p)!r} is not a machine file (not valid TOML: {exc})") from None
    try:
        return machine_from_dict(data, name=p.stem)
    except ParameterError as exc:
        raise ParameterError(f"machine file {str(p)!r}: {exc}") from None
