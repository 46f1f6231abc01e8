"""Conversions between SI and the units the thesis uses.

Everything inside the models, at every FMU boundary and in every result file is
SI (Pa, m, m^2, m^3/s, kg, N, s).  The thesis (and the machine files, which
follow it so that values can be checked against the text) uses:

* MPa for pressure,
* mm, mm^2 for lengths and areas,
* L/h ("LPH") for flow,
* LPH/sqrt(MPa) for the valve flow conductance K of eq. 5.12 (Q = K sqrt(dp)).

Datasheets add L/min, bar, rpm and cm^3/rev (pump displacement; docs/machines.md).  A
displacement is stored in SI as m^3/rad so that displacement x shaft speed (rad/s) is a
flow in m^3/s: ``1 cm^3/rev = 1e-6 / (2 pi) m^3/rad``, ``1 rpm = 2 pi / 60 rad/s``.
US units: ``in`` = 0.0254 m and ``psi`` = 0.45359237 kg x 9.80665 m/s^2 / (0.0254 m)^2
(both exact by definition, NIST SP 811).

The conductance conversion follows from Q = K sqrt(dp):
``1 LPH/sqrt(MPa) = (1e-3/3600 m^3/s) / sqrt(1e6 Pa) = 2.7778e-10 m^3/(s sqrt(Pa))``.
"""
from __future__ import annotations

import math

MPA = 1.0e6  #: Pa per MPa
BAR = 1.0e5  #: Pa per bar
MM = 1.0e-3  #: m per mm
MM2 = 1.0e-6  #: m^2 per mm^2
MM3 = 1.0e-9  #: m^3 per mm^3
LITRE = 1.0e-3  #: m^3 per litre
LPH = LITRE / 3600.0  #: m^3/s per L/h
LPM = LITRE / 60.0  #: m^3/s per L/min
GPM = 3.785411784e-3 / 60.0  #: m^3/s per US gallon per minute
KPH = 1000.0 / 3600.0  #: m/s per km/h
INCH = 0.0254  #: m per inch (exact)
#: pound-force and pound (mass), exact by definition: 0.45359237 kg x 9.80665 m/s^2 (NIST SP 811)
LB = 0.45359237
LBF = LB * 9.80665
PSI = LBF / INCH**2  #: Pa per psi (pound-force per square inch, exact)
RPM = 2.0 * math.pi / 60.0  #: rad/s per revolution per minute
CM3_PER_REV = 1.0e-6 / (2.0 * math.pi)  #: m^3/rad per cm^3/rev (pump displacement)
#: m^3/(s sqrt(Pa)) per LPH/sqrt(MPa)
LPH_PER_SQRT_MPA = LPH / math.sqrt(MPA)


def mpa_to_pa(p_mpa: float) -> float:
    return p_mpa * MPA


def pa_to_mpa(p_pa: float) -> float:
    return p_pa / MPA


def mm2_to_m2(a_mm2: float) -> float:
    return a_mm2 * MM2


def m2_to_mm2(a_m2: float) -> float:
    return a_m2 / MM2


def lph_to_m3s(q_lph: float) -> float:
    return q_lph * LPH


def m3s_to_lph(q_m3s: float) -> float:
    return q_m3s / LPH


def k_thesis_to_si(k_lph_sqrt_mpa: float) -> float:
    """Valve conductance LPH/sqrt(MPa) -> m^3/(s sqrt(Pa))."""
    return k_lph_sqrt_mpa * LPH_PER_SQRT_MPA


def k_si_to_thesis(k_si: float) -> float:
    """Valve conductance m^3/(s sqrt(Pa)) -> LPH/sqrt(MPa)."""
    return k_si / LPH_PER_SQRT_MPA


#: unit name (as written in machine files) -> factor to SI
_TO_SI: dict[str, float] = {
    "": 1.0,
    "1": 1.0,
    "-": 1.0,
    "Pa": 1.0,
    "kPa": 1.0e3,
    "bar": BAR,
    "MPa": MPA,
    "GPa": 1.0e9,
    "psi": PSI,
    "m": 1.0,
    "mm": MM,
    "in": INCH,
    "m^2": 1.0,
    "mm^2": MM2,
    "m^3": 1.0,
    "mm^3": MM3,
    "L": LITRE,
    "cm^3": 1.0e-6,
    "m^3/s": 1.0,
    "L/h": LPH,
    "L/min": LPM,
    "GPM": GPM,
    "gpm": GPM,  # US datasheets write it both ways
    "cm^3/rev": CM3_PER_REV,
    "in^3/rev": INCH**3 / (2.0 * math.pi),
    "m^3/rad": 1.0,
    "LPH/sqrt(MPa)": LPH_PER_SQRT_MPA,
    "m^3/(s*sqrt(Pa))": 1.0,
    "kg": 1.0,
    "lb": LB,
    "N": 1.0,
    "kN": 1.0e3,
    "lbf": LBF,
    "N*s/m": 1.0,
    "N/m": 1.0,
    "N*m": 1.0,
    "kN*m": 1.0e3,
    "s": 1.0,
    "ms": 1.0e-3,
    "m/s": 1.0,
    "m/s^2": 1.0,
    "mm/s^2": MM,
    "mm/s": MM,
    "km/h": KPH,
    "rad/s": 1.0,
    "rpm": RPM,
    "rad": 1.0,
    "deg": math.pi / 180.0,
    "A": 1.0,
    "mA": 1.0e-3,
    "kg/m^3": 1.0,
    "kg/m": 1.0,
    "Pa*s": 1.0,
    "N*m^2": 1.0,
    "kg*m^2": 1.0,
}


def to_si(value: float, unit: str) -> float:
    """Convert ``value`` given in ``unit`` (a name from the machine files) to SI."""
    try:
        factor = _TO_SI[unit]
    except KeyError:
        raise ValueError(f"unknown unit {unit!r}; known: {sorted(_TO_SI)}") from None
    return value * factor


def from_si(value: float, unit: str) -> float:
    """Convert an SI ``value`` to ``unit``."""
    try:
        factor = _TO_SI[unit]
    except KeyError:
        raise ValueError(f"unknown unit {unit!r}; known: {sorted(_TO_SI)}") from None
    return value / factor


def known_units() -> list[str]:
    return sorted(_TO_SI)


#: unit name -> physical dimension (what a machine-file entry of that unit measures)
DIMENSION: dict[str, str] = {
    "1": "dimensionless", "-": "dimensionless",
    "Pa": "pressure", "kPa": "pressure", "bar": "pressure", "MPa": "pressure", "GPa": "pressure",
    "psi": "pressure",
    "m": "length", "mm": "length", "in": "length",
    "m^2": "area", "mm^2": "area",
    "m^3": "volume", "mm^3": "volume", "L": "volume", "cm^3": "volume",
    "m^3/s": "flow", "L/h": "flow", "L/min": "flow", "GPM": "flow", "gpm": "flow",
    "cm^3/rev": "displacement", "in^3/rev": "displacement", "m^3/rad": "displacement",
    "LPH/sqrt(MPa)": "conductance", "m^3/(s*sqrt(Pa))": "conductance",
    "kg": "mass", "lb": "mass", "N": "force", "kN": "force", "lbf": "force", "N*s/m": "damping", "N/m": "stiffness",
    "N*m": "moment", "kN*m": "moment", "s": "time", "ms": "time",
    "m/s": "velocity", "mm/s": "velocity", "km/h": "velocity", "m/s^2": "acceleration", "mm/s^2": "acceleration",
    "rad/s": "angular_velocity", "rpm": "angular_velocity", "rad": "angle", "deg": "angle",
    "A": "current", "mA": "current",
    "kg/m^3": "density", "kg/m": "mass_per_length", "Pa*s": "viscosity", "N*m^2": "bending_stiffness",
    "kg*m^2": "inertia",
}


def units_of(dimension: str) -> list[str]:
    """The unit names of a dimension (for error messages)."""
    return sorted(u for u, d in DIMENSION.items() if d == dimension)
