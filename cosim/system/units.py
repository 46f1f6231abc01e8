"""Units of SSP 1.0 / FMI 2.0: a name, the exponents of the SI base units, factor and offset.

A value ``v`` in a unit is ``factor * v + offset`` in the coherent SI unit of the
same base-unit exponents (SSP 1.0 4.4.2, aligned with FMI 2.0 2.2.2).  Two units
convert into each other when their exponents are equal::

    bar = KNOWN["bar"]; pa = KNOWN["Pa"]
    bar.conversion_to(pa)            # (100000.0, 0.0): value_Pa = 1e5 * value_bar + 0

Where a unit's definition comes from, in order: the file's own ``Units``
element (ssd:Units, ssv:Units), the FMU's ``UnitDefinitions``, then
:data:`KNOWN`, a table of common units (SI and the usual non-SI ones of
hydraulics and mechanics: bar, MPa, mm, l/min, degC, rpm...).  Pure I/O data,
no physics.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

#: the SI base units of SSP/FMI, in the order of :attr:`Unit.exponents`
BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class Unit:
    name: str
    exponents: tuple[int, ...] = (0,) * len(BASE)
    factor: float = 1.0
    offset: float = 0.0

    def __post_init__(self) -> None:
        if len(self.exponents) != len(BASE):
            raise ValueError(f"unit {self.name!r}: {len(BASE)} exponents needed, got {self.exponents!r}")
        if not (math.isfinite(self.factor) and self.factor != 0 and math.isfinite(self.offset)):
            raise ValueError(f"unit {self.name!r}: factor must be finite and non-zero, offset finite")

    @property
    def dimension(self) -> str:
        """The base-unit exponents as text, e.g. ``kg m-1 s-2`` (``1`` for dimensionless)."""
        parts = [b if e == 1 else f"{b}{e}" for b, e in zip(BASE, self.exponents) if e]
        return " ".join(parts) or "1"

    def same_dimension(self, other: "Unit") -> bool:
        return self.exponents == other.exponents

    def conversion_to(self, other: "Unit") -> tuple[float, float]:
        """``(factor, offset)`` with ``value_other = factor * value_self + offset``.
        ValueError when the base-unit exponents differ."""
        if not self.same_dimension(other):
            raise ValueError(f"{self.name} [{self.dimension}] and {other.name} [{other.dimension}] have different "
                             f"dimensions")
        if self.factor == other.factor and self.offset == other.offset:
            return 1.0, 0.0
        return self.factor / other.factor, (self.offset - other.offset) / other.factor

    def base_unit_attributes(self) -> dict[str, str]:
        """The attributes of an ssc:BaseUnit element (defaults left out)."""
        att = {b: str(e) for b, e in zip(BASE, self.exponents) if e}
        if self.factor != 1.0:
            att["factor"] = repr(float(self.factor))
        if self.offset != 0.0:
            att["offset"] = repr(float(self.offset))
        return att


def unit(name: str, factor: float = 1.0, offset: float = 0.0, **exponents: int) -> Unit:
    bad = set(exponents) - set(BASE)
    if bad:
        raise ValueError(f"unit {name!r}: unknown base units {sorted(bad)}")
    return Unit(name, tuple(int(exponents.get(b, 0)) for b in BASE), float(factor), float(offset))


def from_base_unit_attributes(name: str, attrs) -> Unit:
    """A unit from the attributes of an ssc:BaseUnit element (a mapping of strings)."""
    exps = tuple(int(attrs.get(b, "0")) for b in BASE)
    return Unit(name, exps, float(attrs.get("factor", "1")), float(attrs.get("offset", "0")))


def from_fmpy(unit_definition) -> Unit | None:
    """A unit from an fmpy ``Unit`` of a modelDescription (None when it has no BaseUnit)."""
    bu = getattr(unit_definition, "baseUnit", None)
    if bu is None:
        return None
    return Unit(unit_definition.name, tuple(int(getattr(bu, b, 0) or 0) for b in BASE),
                float(getattr(bu, "factor", 1.0) or 1.0), float(getattr(bu, "offset", 0.0) or 0.0))


def _table() -> dict[str, Unit]:
    u = {}

    def add(names, factor=1.0, offset=0.0, **exps):
        for n in names.split():
            u[n] = unit(n, factor, offset, **exps)

    add("1 -")  # dimensionless
    add("%", 0.01)
    add("kg")
    add("g", 1e-3, kg=1)
    add("t", 1e3, kg=1)
    add("m", m=1)
    add("mm", 1e-3, m=1)
    add("cm", 1e-2, m=1)
    add("km", 1e3, m=1)
    add("s", s=1)
    add("ms", 1e-3, s=1)
    add("min", 60.0, s=1)
    add("h", 3600.0, s=1)
    add("Hz 1/s", s=-1)
    add("A", A=1)
    add("mA", 1e-3, A=1)
    add("K", K=1)
    add("degC", 1.0, 273.15, K=1)
    add("mol", mol=1)
    add("cd", cd=1)
    add("rad", rad=1)
    add("deg", math.pi / 180.0, rad=1)
    add("rad/s", rad=1, s=-1)
    add("rpm", 2.0 * math.pi / 60.0, rad=1, s=-1)
    add("rad/s2", rad=1, s=-2)
    add("m/s", m=1, s=-1)
    add("mm/s", 1e-3, m=1, s=-1)
    add("km/h", 1.0 / 3.6, m=1, s=-1)
    add("m/s2", m=1, s=-2)
    add("m2", m=2)
    add("mm2", 1e-6, m=2)
    add("m3", m=3)
    add("l L", 1e-3, m=3)
    add("cm3", 1e-6, m=3)
    add("m3/s", m=3, s=-1)
    add("l/min L/min", 1e-3 / 60.0, m=3, s=-1)
    add("l/s L/s", 1e-3, m=3, s=-1)
    add("m3/h", 1.0 / 3600.0, m=3, s=-1)
    add("cm3/rev", 1e-6 / (2.0 * math.pi), m=3, rad=-1)  # displacement per revolution (rev = 2 pi rad)
    add("m3/rad", m=3, rad=-1)
    add("N", kg=1, m=1, s=-2)
    add("kN", 1e3, kg=1, m=1, s=-2)
    add("N.m Nm N*m", kg=1, m=2, s=-2)
    add("N/m", kg=1, s=-2)
    add("N.s/m", kg=1, s=-1)
    add("Pa N/m2", kg=1, m=-1, s=-2)
    add("kPa", 1e3, kg=1, m=-1, s=-2)
    add("MPa", 1e6, kg=1, m=-1, s=-2)
    add("bar", 1e5, kg=1, m=-1, s=-2)
    add("mbar", 1e2, kg=1, m=-1, s=-2)
    add("psi", 6894.757293168361, kg=1, m=-1, s=-2)
    add("Pa.s", kg=1, m=-1, s=-1)
    add("J", kg=1, m=2, s=-2)
    add("kJ", 1e3, kg=1, m=2, s=-2)
    add("Wh", 3600.0, kg=1, m=2, s=-2)
    add("kWh", 3.6e6, kg=1, m=2, s=-2)
    add("W", kg=1, m=2, s=-3)
    add("kW", 1e3, kg=1, m=2, s=-3)
    add("V", kg=1, m=2, s=-3, A=-1)
    add("Ohm", kg=1, m=2, s=-3, A=-2)
    add("kg/m3", kg=1, m=-3)
    add("kg.m2", kg=1, m=2)
    return u


#: common units by name (coherent SI and usual non-SI units)
KNOWN: dict[str, Unit] = _table()
