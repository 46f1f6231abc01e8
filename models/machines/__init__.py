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

Datasheet forms (docs/machines.md): ``[cylinder]`` may give ``bore`` and ``rod``
instead of ``A_a`` and ``A_b``; ``[pump]`` ``displacement`` and ``speed`` (and
optionally ``volumetric_efficiency``) instead of ``q_max``; ``[valve.Q_nom]``
(a valve's nominal flow at the pressure drop ``valve.dp_nom``) instead of
``[valve.K_max]``, valve by valve.  The loader derives the model's value
(``A_a = pi bore^2/4``, ``A_b = pi (bore^2 - rod^2)/4``, ``q_max = displacement x speed``,
``K_max = Q_nom / sqrt(dp_nom)``, eq. 5.12) and records it in ``Machine.sources``
as ``reconstructed`` with a note naming the entries it came from; the datasheet
entries keep their own provenance there too.  Giving both forms of one value is an
error naming both.  :func:`machine_problems` lists every problem of a file at once
(``python -m cosim machine check``).

Sections that belong to one sub-model only (``[beam]``, ``[linkage]``) are kept
as plain SI dicts in ``Machine.extra``; the sub-model builds its own parameter
dataclass from them (see :mod:`models.beam`).
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

from models import units

MACHINE_DIR = Path(__file__).resolve().parent
SOURCES = ("seed", "datasheet", "measured", "reconstructed", "assumed")


class ParameterError(ValueError):
    """A parameter has a value that makes no physical sense.

    The message always names the parameter and its value.  An FMU that refuses a parameter
    this way at fmi2ExitInitializationMode logs the message in the category
    :attr:`LOG_CATEGORY` (declared in its modelDescription.xml), so that a host can tell bad input
    from a broken FMU (the master: exit 2, not 4; docs/interfaces.md).
    """

    #: the FMI log category of a refused parameter value
    LOG_CATEGORY = "logParameterError"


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
    always dissipates (models.hydraulics.chamber.friction_force).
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
#: sub-tables of [valve]: the steady map, the size as K_max or as nominal flow (datasheet form)
VALVE_TABLES = ("map", "K_max", "Q_nom")
#: the sections every machine file has (plus [beam], [linkage]: schema.EXTRA_SECTIONS)
SECTIONS = ("machine", "cylinder", "fluid", "friction", "end_stop", "valve", "pump", "return_line", "load",
            "control")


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
    #: optional ECU calibration: bandwidth of the load estimate behind the valve openings
    #: [rad/s] (below the load's lowest lightly damped mode on a flexible load, high on a rigid
    #: one; see models.control.estimation); None = derived for a rigid load
    #: (models.control.tuning.load_bandwidth), required with a [beam] section
    load_bandwidth: float | None = None
    #: optional ECU calibration: the load up to which low-side regeneration (LSRE, PLSRE) is used
    #: [N]; None = derived from the machine (models.control.tuning.regen_load)
    regen_load: float | None = None
    #: optional ECU calibration: the rate limit of the speed reference [m/s^2]; None = derived
    #: from v_max (models.control.tuning.accel_limit)
    accel_limit: float | None = None

    def __post_init__(self) -> None:
        if self.regen_load is not None:
            require_finite("control.regen_load", self.regen_load)
        require_positive("control.P_min", self.P_min)
        if self.load_bandwidth is not None:
            require_positive("control.load_bandwidth", self.load_bandwidth)
        if self.accel_limit is not None:
            require_positive("control.accel_limit", self.accel_limit)
        require_nonnegative("control.p_cav", self.p_cav)
        require_positive("control.p_chamber_max", self.p_chamber_max)
        require_positive("control.v_max", self.v_max)


@dataclass(frozen=True)
class Source:
    kind: str  #: one of SOURCES: seed | datasheet | measured | reconstructed | assumed
    ref: str  #: section/table/figure in the seed, or ""
    note: str  #: how reconstructed / why assumed
    unit: str  #: unit as written in the file
    raw: Any  #: value as written in the file (a derived value: the value in ``unit``)
    #: the entries a value was derived from (datasheet forms: cylinder.bore, ...); () if written
    derived_from: tuple[str, ...] = ()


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
        what = "is not a unit of" if unit in units.DIMENSION else "is an unknown unit; expected a unit of"
        raise ParameterError(f"{key}: unit {unit!r} {what} {dim} (one of {units.units_of(dim)}), "
                             f"in {key} = {raw!r} {unit}")
    sources[key] = Source(kind, ref, note, unit, raw)
    vals = [_number(key, v, unit) for v in raw] if isinstance(raw, list) else [_number(key, raw, unit)]
    for v, r in zip(vals, raw if isinstance(raw, list) else [raw]):
        if not lo <= v <= hi:
            raise ParameterError(f"{key}: {r!r} {unit} is outside the plausible range "
                                 f"[{units.from_si(lo, unit):.6g}, {units.from_si(hi, unit):.6g}] {unit} "
                                 f"(a wrong unit or a typo?)")
    return tuple(vals) if isinstance(raw, list) else vals[0]


class _Raise:
    """How :func:`machine_from_dict` treats a problem: raise it (the default)."""

    failed: frozenset = frozenset()

    def entry(self, key: str, exc: ParameterError) -> None:
        raise exc

    def attempt(self, fn, *args):
        return fn(*args)


class _Collect:
    """... or collect it and go on (:func:`machine_problems`): every message once, and the
    keys of the entries that failed (or could not be derived), so that no later check
    reports them again as missing."""

    def __init__(self) -> None:
        self.messages: list[str] = []
        self.failed: set[str] = set()

    def _add(self, exc: ParameterError) -> None:
        if str(exc) not in self.messages:
            self.messages.append(str(exc))

    def entry(self, key: str, exc: ParameterError) -> None:
        self.failed.add(key)
        self._add(exc)

    def attempt(self, fn, *args):
        try:
            return fn(*args)
        except ParameterError as exc:
            self._add(exc)
            return None


_RAISE = _Raise()


def _section(data: dict, name: str, prefix: str, sources: dict[str, Source], col=_RAISE) -> dict[str, Any]:
    try:
        sec = data[name]
    except KeyError:
        raise ParameterError(f"machine file lacks section [{prefix}]") from None
    if not isinstance(sec, dict):
        raise ParameterError(f"[{prefix}] must be a section (a table of entries), got {sec!r}")
    out: dict[str, Any] = {}
    for k, v in sec.items():
        key = f"{prefix}.{k}"
        if isinstance(v, dict) and "value" not in v:
            continue  # a sub-table, handled by the caller
        try:
            out[k] = _parse_entry(key, v, sources)
        except ParameterError as exc:
            col.entry(key, exc)
    return out


def _build(cls, values: dict[str, Any], prefix: str, sources: dict[str, Source] | None = None, col=_RAISE):
    names = {f.name for f in fields(cls)}
    required = {f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING}
    failed = {k for k in names if f"{prefix}.{k}" in col.failed}
    missing = required - set(values) - failed
    unknown = set(values) - names
    if missing:
        raise ParameterError(f"[{prefix}] lacks {sorted(missing)}")
    if unknown:
        raise ParameterError(f"[{prefix}] has unknown entries {sorted(unknown)}")
    if failed:
        return None  # collecting: the entry's own problem is reported already
    try:
        return cls(**values)
    except ParameterError as exc:
        # name the value as written in the file too (the dataclass saw SI)
        for k in values:
            src = (sources or {}).get(f"{prefix}.{k}")
            if src is not None and f"{prefix}.{k} " in str(exc) + " ":
                raise ParameterError(f"{exc} (file value {src.raw!r} {src.unit})") from None
        raise


# ------------------------------------------------------------ datasheet forms


def _written(sources: dict[str, Source], key: str) -> str:
    """``key = value unit`` as written in the file (for messages and notes)."""
    src = sources[key]
    return f"{key} = {src.raw!r}" + ("" if src.unit in ("", "1", "-") else f" {src.unit}")


def _derived(key: str, si: float, unit: str, note: str, sources: dict[str, Source],
             inputs: tuple[str, ...]) -> float:
    """Record a value the loader derived from datasheet entries (``reconstructed``, the note
    says from what; ``raw`` is the value in ``unit``) after checking it against the schema."""
    from models.machines.schema import SCHEMA

    _, lo, hi = SCHEMA[key]
    shown = units.from_si(si, unit)
    if not (math.isfinite(si) and lo <= si <= hi):
        raise ParameterError(f"{key} = {shown:.6g} {unit}, derived {note}, is outside the plausible range "
                             f"[{units.from_si(lo, unit):.6g}, {units.from_si(hi, unit):.6g}] {unit} "
                             f"(a wrong unit or a typo?)")
    sources[key] = Source("reconstructed", "", f"derived {note}", unit, shown, inputs)
    return si


def _one_form(section: str, given: dict, model: tuple[str, ...], sheet: tuple[str, ...],
              sources: dict[str, Source], optional: tuple[str, ...] = ()) -> bool:
    """True if ``section`` gives the datasheet form ``sheet`` (complete, and not together with
    the model's form ``model``); False if it gives neither datasheet entry."""
    have_sheet = [k for k in sheet + optional if k in given]
    if not have_sheet:
        return False
    have_model = [k for k in model if k in given]
    if have_model:
        raise ParameterError(
            f"[{section}] gives both forms: {', '.join(_written(sources, f'{section}.{k}') for k in have_model)} "
            f"and {', '.join(_written(sources, f'{section}.{k}') for k in have_sheet)}; give "
            f"{' and '.join(model)} or {' and '.join(sheet)}, not both")
    missing = [k for k in sheet if k not in given]
    if missing:
        raise ParameterError(
            f"{', '.join(_written(sources, f'{section}.{k}') for k in have_sheet)} needs "
            f"{' and '.join(f'{section}.{k}' for k in missing)} as well (or give {' and '.join(model)})")
    return True


def _skip_failed(col, section: str, vals: dict, keys: tuple[str, ...], sheet: tuple[str, ...],
                 model: tuple[str, ...]) -> bool:
    """Collecting: an entry of either form failed, so the model's value cannot be derived:
    drop the datasheet entries, mark the model's entries failed (not "missing")."""
    if not any(f"{section}.{k}" in col.failed for k in keys):
        return False
    for k in sheet:
        vals.pop(k, None)
    col.failed.update(f"{section}.{k}" for k in model)
    return True


def _cylinder_form(vals: dict, sources: dict[str, Source], col=_RAISE) -> dict:
    """bore and rod diameters -> A_a = pi bore^2/4, A_b = pi (bore^2 - rod^2)/4."""
    if _skip_failed(col, "cylinder", vals, ("A_a", "A_b", "bore", "rod"), ("bore", "rod"), ("A_a", "A_b")):
        return vals
    if not _one_form("cylinder", vals, ("A_a", "A_b"), ("bore", "rod"), sources):
        return vals
    bore, rod = vals.pop("bore"), vals.pop("rod")
    wb, wr = _written(sources, "cylinder.bore"), _written(sources, "cylinder.rod")
    if not rod < bore:
        raise ParameterError(f"cylinder.rod must be smaller than cylinder.bore (a single-rod cylinder), "
                             f"got {wr} >= {wb}")
    vals["A_a"] = _derived("cylinder.A_a", math.pi * bore ** 2 / 4.0, "mm^2",
                           f"from {wb}: A_a = pi bore^2/4", sources, ("cylinder.bore",))
    vals["A_b"] = _derived("cylinder.A_b", math.pi * (bore ** 2 - rod ** 2) / 4.0, "mm^2",
                           f"from {wb}, {wr}: A_b = pi (bore^2 - rod^2)/4", sources,
                           ("cylinder.bore", "cylinder.rod"))
    return vals


def _pump_form(vals: dict, sources: dict[str, Source], col=_RAISE) -> dict:
    """displacement x speed (x volumetric efficiency) -> q_max."""
    sheet = ("displacement", "speed", "volumetric_efficiency")
    if _skip_failed(col, "pump", vals, ("q_max",) + sheet, sheet, ("q_max",)):
        return vals
    if not _one_form("pump", vals, ("q_max",), ("displacement", "speed"), sources,
                     optional=("volumetric_efficiency",)):
        return vals
    D, n = vals.pop("displacement"), vals.pop("speed")
    eta = vals.pop("volumetric_efficiency", None)
    inputs = ("pump.displacement", "pump.speed") + (() if eta is None else ("pump.volumetric_efficiency",))
    what = f"from {_written(sources, 'pump.displacement')}, {_written(sources, 'pump.speed')}"
    if eta is None:
        note = f"{what}: q_max = displacement x speed (no pump.volumetric_efficiency given: the geometric flow)"
        q = D * n
    else:
        note = f"{what}, {_written(sources, 'pump.volumetric_efficiency')}: q_max = displacement x speed x efficiency"
        q = D * n * eta
    vals["q_max"] = _derived("pump.q_max", q, "L/min", note, sources, inputs)
    return vals


def _valve_sizes(vsec: dict, common: dict, sources: dict[str, Source], col=_RAISE) -> dict[str, float]:
    """K_max of each valve: from [valve.K_max] or from [valve.Q_nom] at valve.dp_nom,
    K_max = Q_nom / sqrt(dp_nom) (eq. 5.12 at the nominal point)."""
    kmax = _section(vsec, "K_max", "valve.K_max", sources, col) if "K_max" in vsec else {}
    qnom = _section(vsec, "Q_nom", "valve.Q_nom", sources, col) if "Q_nom" in vsec else {}
    dp = common.pop("dp_nom", None)
    if "K_max" not in vsec and "Q_nom" not in vsec:
        raise ParameterError("machine file lacks section [valve.K_max] (or [valve.Q_nom] with valve.dp_nom)")
    bad = [vn for vn in VALVE_NAMES if {f"valve.K_max.{vn}", f"valve.Q_nom.{vn}"} & col.failed
           or (vn in qnom and "valve.dp_nom" in col.failed)]
    if bad:  # collecting: these valves' sizes cannot be known
        col.failed.update(f"valve.K_max.{vn}" for vn in bad)
        kmax = {k: v for k, v in kmax.items() if k not in bad}
        qnom = {k: v for k, v in qnom.items() if k not in bad}
    if qnom and dp is None:
        raise ParameterError(f"{_written(sources, 'valve.Q_nom.' + next(iter(qnom)))} needs valve.dp_nom in "
                             f"[valve], the pressure drop at which the nominal flow is rated")
    if dp is not None and not qnom and not bad:
        raise ParameterError(f"{_written(sources, 'valve.dp_nom')} is given but no [valve.Q_nom] uses it")
    out = {}
    for vn in VALVE_NAMES:
        kk, qk = f"valve.K_max.{vn}", f"valve.Q_nom.{vn}"
        if vn in bad:
            continue
        if vn in kmax and vn in qnom:
            raise ParameterError(f"valve {vn} gives both forms: {_written(sources, kk)} and "
                                 f"{_written(sources, qk)}; give {kk} or {qk}, not both")
        if vn in qnom:
            out[vn] = _derived(kk, qnom[vn] / math.sqrt(dp), "LPH/sqrt(MPa)",
                               f"from {_written(sources, qk)} at {_written(sources, 'valve.dp_nom')}: "
                               f"K_max = Q_nom / sqrt(dp_nom)", sources, (qk, "valve.dp_nom"))
        elif vn in kmax:
            out[vn] = kmax[vn]
        else:
            raise ParameterError(f"[valve.K_max] lacks {vn} (give {kk}, or {qk} with valve.dp_nom)")
    return out


def machine_from_dict(data: dict, name: str = "machine", _col=_RAISE) -> Machine | None:
    """Build a :class:`Machine` from parsed TOML data (see the module docstring).

    Raises :class:`ParameterError` at the first problem; :func:`machine_problems` lists them all.
    """
    col = _col
    sources: dict[str, Source] = {}
    meta = data.get("machine", {})

    def part(cls, sec: str, form=None):
        def build():
            vals = _section(data, sec, sec, sources, col)
            if form is not None:
                vals = form(vals, sources, col)
            return _build(cls, vals, sec, sources, col)

        return col.attempt(build)

    cyl = part(Cylinder, "cylinder", _cylinder_form)
    fluid = part(Fluid, "fluid")
    fric = part(Friction, "friction")
    stop = part(EndStop, "end_stop")
    valveset = col.attempt(_valves, data, sources, col)
    pump = part(Pump, "pump", _pump_form)
    ret = part(ReturnLine, "return_line")
    load = part(Load, "load")
    ctrl = part(ControlLimits, "control")

    from models.machines.schema import EXTRA_SECTIONS

    extra = {}
    for sec_name in data:
        if sec_name not in SECTIONS:
            if sec_name not in EXTRA_SECTIONS:
                known = sorted(set(SECTIONS) | set(EXTRA_SECTIONS))
                col.attempt(_raise, f"unknown section [{sec_name}]; known: {known}")
                continue
            vals = col.attempt(_section, data, sec_name, sec_name, sources, col)
            extra[sec_name] = MappingProxyType(vals or {})
    parts = (cyl, fluid, fric, stop, valveset, pump, ret, load, ctrl)
    if any(p is None for p in parts) or col.failed:
        return None  # collecting, and there were problems (raising: never reached)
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


def _raise(message: str):
    raise ParameterError(message)


def _valves(data: dict, sources: dict[str, Source], col=_RAISE) -> Valves | None:
    vsec = data.get("valve")
    if vsec is None:
        raise ParameterError("machine file lacks section [valve]")
    if not isinstance(vsec, dict):
        raise ParameterError(f"[valve] must be a section (a table of entries), got {vsec!r}")
    subs = sorted(k for k, v in vsec.items() if isinstance(v, dict) and "value" not in v)
    for k in subs:
        if k not in VALVE_TABLES:
            col.attempt(_raise, f"unknown section [valve.{k}]; [valve] has "
                                f"{', '.join(f'[valve.{t}]' for t in VALVE_TABLES)}")
    common = _section(data, "valve", "valve", sources, col)
    vmap = col.attempt(lambda: _build(ValveMap, _section(vsec, "map", "valve.map", sources, col), "valve.map",
                                      sources, col))
    kmax = _valve_sizes(vsec, common, sources, col)
    valves = {}
    for vn in VALVE_NAMES:
        if vn not in kmax or vmap is None:
            return None  # collecting: reported already
        valves[vn] = _build(Valve, dict(common, K_max=kmax[vn], map=vmap), "valve", sources, col)
    if any(v is None for v in valves.values()):
        return None
    return Valves(**valves)


def available() -> list[str]:
    """Names of the machine files shipped with the package."""
    return sorted(p.stem for p in MACHINE_DIR.glob("*.toml"))


def machine_path(name_or_path: str | Path, search: "list[Path] | tuple[Path, ...]" = ()) -> Path | None:
    """The file :func:`load_machine` reads for ``name_or_path``: a bare name (no suffix, no folder)
    in ``search`` and then the package's machine folder (None when none has it), else the path as
    given (whether or not it exists)."""
    p = Path(str(name_or_path))
    if not p.suffix and p.name == str(name_or_path):
        for d in [*map(Path, search), MACHINE_DIR]:
            if (Path(d) / f"{name_or_path}.toml").is_file():
                return Path(d) / f"{name_or_path}.toml"
        return None
    return p


def load_machine(name_or_path: str | Path, search: "list[Path] | tuple[Path, ...]" = ()) -> Machine:
    """Load a machine by name (``"backhoe_crowd"``) or from a TOML file path.

    A bare name is looked up in ``search`` (e.g. an FMU's own resources copy of
    this folder) and then in the package's machine folder.  An unknown name
    raises :class:`ParameterError` naming it (an FMU reports it as a parameter
    error), so does a file that cannot be parsed.
    """
    if not str(name_or_path).strip():
        raise ParameterError(f"machine must name a machine file, got {name_or_path!r}")
    p = machine_path(name_or_path, search)
    if p is None:
        raise ParameterError(f"machine {str(name_or_path)!r} not found; available: {available()} "
                             f"(or a path to a machine .toml file)")
    if not p.exists():
        raise ParameterError(f"machine file {str(p)!r} not found; available: {available()}")
    if not p.is_file():
        raise ParameterError(f"machine file {str(p)!r} is not a file")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ParameterError(f"machine file {str(p)!r} cannot be read: {exc.strerror or exc}") from None
    key = (p.stem, raw)
    machine = _LOADED.get(key)
    if machine is None:
        data = _parse(p, raw)
        try:
            machine = machine_from_dict(data, name=p.stem)
        except ParameterError as exc:
            raise ParameterError(f"machine file {str(p)!r}: {exc}") from None
        if len(_LOADED) >= _MAX_LOADED:
            _LOADED.pop(next(iter(_LOADED)))
        _LOADED[key] = machine
    return machine


#: machines by (file name stem, file bytes): a scenario run names the same machine file from the
#: repository and from every FMU's resources copy, and every FMU build() (each instantiation, each
#: fmi2Reset of a pooled instance) names it again; parsing costs ~1.5 ms, reading the bytes ~20 us.
#: Exact: the machine is a function of the name and the bytes alone, and a Machine is immutable
#: (frozen dataclasses, read-only mappings)
_LOADED: dict[tuple[str, bytes], Machine] = {}
_MAX_LOADED = 64


def _parse(p: Path, raw: bytes) -> dict:
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ParameterError(f"machine file {str(p)!r} is not a machine file (not valid TOML: {exc})") from None


def _read(p: Path) -> dict:
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ParameterError(f"machine file {str(p)!r} cannot be read: {exc.strerror or exc}") from None
    return _parse(p, raw)


def machine_problems(data: dict, name: str = "machine") -> tuple[Machine | None, list[str]]:
    """Every problem of parsed machine data at once: ``(machine, [])`` if it loads, else
    ``(None, messages)``.

    :func:`machine_from_dict` stops at the first problem; here every entry is checked
    (provenance, unit, number, range: one message per bad entry) and every section is built
    as far as its good entries allow, which adds the problems between entries (a missing
    entry, both forms of one value, rod >= bore, A_b >= A_a, an unknown section).
    """
    col = _Collect()
    try:
        machine = machine_from_dict(data, name=name, _col=col)
    except ParameterError as exc:  # pragma: no cover - every problem is collected
        col._add(exc)
        machine = None
    if col.messages:
        return None, list(col.messages)
    return machine, []


def check_machine_file(path: str | Path) -> tuple[Machine | None, list[str]]:
    """:func:`machine_problems` of a machine file (name or path as :func:`load_machine`); every
    message starts with the file.  A file that cannot be read or parsed is one problem."""
    p = Path(str(path))
    if not p.suffix and p.name == str(path) and not p.is_file() and (MACHINE_DIR / f"{path}.toml").is_file():
        p = MACHINE_DIR / f"{path}.toml"  # a shipped machine by name
    try:
        if not p.is_file():
            raise ParameterError(f"machine file {str(p)!r} not found" if not p.exists()
                                 else f"machine file {str(p)!r} is not a file")
        data = _read(p)
    except ParameterError as exc:
        return None, [str(exc)]
    machine, problems = machine_problems(data, name=p.stem)
    return machine, [f"machine file {str(p)!r}: {m}" for m in problems]
