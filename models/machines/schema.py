"""What each machine-file value is: its physical dimension and a plausible range (SI).

The loader (:func:`models.machines.machine_from_dict`) checks every entry against this
table: the unit must be one of the dimension's units (:data:`models.units.DIMENSION`;
dimensionless values write ``unit = "1"``), the value a number (not a string, not a
Boolean), and the SI value inside the range.  The ranges are wide on purpose: they catch
a wrong unit or a typo (an area of 1e300 mm^2, a bulk modulus in Pa written as MPa), not
an unusual machine.  Where a bound comes from physics it says so.

A key not in this table is refused (a misspelled entry would otherwise be ignored).

Datasheet forms (docs/machines.md): ``cylinder.bore``/``cylinder.rod`` instead of
``cylinder.A_a``/``cylinder.A_b``, ``pump.displacement`` x ``pump.speed`` (optionally
x ``pump.volumetric_efficiency``) instead of ``pump.q_max``, ``valve.Q_nom.<valve>`` at
``valve.dp_nom`` instead of ``valve.K_max.<valve>``.  The loader derives the second form
from the first and checks the derived value against this table too.
"""
from __future__ import annotations

import math

INF = math.inf

#: key -> (dimension, min, max), SI
SCHEMA: dict[str, tuple[str, float, float]] = {
    # cylinder: bores from 10 mm to 1.1 m; strokes from 1 mm to 20 m
    "cylinder.A_a": ("area", 1e-6, 1.0),
    "cylinder.A_b": ("area", 1e-6, 1.0),
    "cylinder.bore": ("length", 1.2e-3, 1.1),  # datasheet form: areas pi bore^2/4 ...
    "cylinder.rod": ("length", 1e-3, 1.1),  # ... and pi (bore^2 - rod^2)/4
    "cylinder.V0_a": ("volume", 0.0, 1.0),
    "cylinder.V0_b": ("volume", 0.0, 1.0),
    "cylinder.stroke": ("length", 1e-3, 20.0),
    "end_stop.damping": ("damping", 0.0, 1e10),
    "end_stop.stiffness": ("stiffness", 1e3, 1e13),
    # fluid: mineral oils and water glycols 0.1-3 GPa effective, up to 10 GPa allowed
    "fluid.air_fraction": ("dimensionless", 0.0, 0.5),
    "fluid.bulk_modulus": ("pressure", 1e7, 1e10),
    "fluid.density": ("density", 500.0, 2000.0),
    "fluid.p_atm": ("pressure", 5e4, 2e5),
    "fluid.p_vapour": ("pressure", -2e5, 1e5),  # gauge, as every pressure of the files: about -p_atm
    "fluid.polytropic_n": ("dimensionless", 1.0, 2.0),  # isothermal 1 .. adiabatic air 1.4
    "friction.C": ("damping", 0.0, 1e8),
    "friction.a1": ("area", 0.0, 1.0),
    "friction.a2": ("area", 0.0, 1.0),
    "friction.v_smooth": ("velocity", 1e-7, 1.0),
    "linkage.L_a": ("length", -100.0, 100.0),
    "linkage.base_x": ("length", -100.0, 100.0),
    "linkage.base_y": ("length", -100.0, 100.0),
    "linkage.h_a": ("length", -100.0, 100.0),
    "linkage.l_min": ("length", 0.0, 100.0),
    "load.F_ext": ("force", -1e9, 1e9),
    "load.mass": ("mass", 0.0, 1e7),
    "pump.V_supply": ("volume", 0.0, 1.0),
    "pump.p_max": ("pressure", 1e5, 1e8),  # 1 bar .. 100 MPa
    "pump.p_min": ("pressure", 0.0, 1e8),
    "pump.q_max": ("flow", 1e-7, 1.0),  # 0.36 L/h .. 60,000 L/min
    # datasheet form of q_max: displacement x speed (x volumetric efficiency)
    "pump.displacement": ("displacement", 1e-7 / (2 * math.pi), 1e-2 / (2 * math.pi)),  # 0.1 cm^3 .. 10 L per rev
    "pump.speed": ("angular_velocity", 1.0, 1500.0),  # about 10 .. 14,000 rpm
    "pump.volumetric_efficiency": ("dimensionless", 0.5, 1.0),
    "pump.tau": ("time", 0.0, 10.0),
    "return_line.K_check": ("conductance", 1e-12, 1e-2),
    "return_line.V_return": ("volume", 0.0, 1.0),
    "return_line.p_crack": ("pressure", 0.0, 1e7),
    "return_line.p_full_open": ("pressure", 0.0, 1e7),
    "return_line.p_tank": ("pressure", 0.0, 1e6),
    "valve.K_max.sa": ("conductance", 1e-12, 1e-2),
    "valve.K_max.sb": ("conductance", 1e-12, 1e-2),
    "valve.K_max.at": ("conductance", 1e-12, 1e-2),
    "valve.K_max.bt": ("conductance", 1e-12, 1e-2),
    # datasheet form of K_max: nominal flow Q_nom at the pressure drop dp_nom, K_max = Q_nom / sqrt(dp_nom)
    "valve.Q_nom.sa": ("flow", 1e-7, 1.0),
    "valve.Q_nom.sb": ("flow", 1e-7, 1.0),
    "valve.Q_nom.at": ("flow", 1e-7, 1.0),
    "valve.Q_nom.bt": ("flow", 1e-7, 1.0),
    "valve.dp_nom": ("pressure", 1e3, 1e8),
    "valve.map.current": ("current", 0.0, 100.0),
    "valve.map.forward": ("dimensionless", 0.0, 1.0),  # opening as a fraction of K_max
    "valve.map.reverse": ("dimensionless", 0.0, 1.0),
    "valve.omega_n": ("angular_velocity", 1.0, 1e5),
    "valve.p_laminar": ("pressure", 1.0, 1e7),
    "valve.zeta": ("dimensionless", 0.0, 10.0),
    "control.P_min": ("pressure", 0.0, 1e8),
    "control.load_bandwidth": ("angular_velocity", 1e-3, 1e5),
    "control.accel_limit": ("acceleration", 1e-3, 1e4),  # optional (models.control.tuning)
    "control.regen_load": ("force", -1e9, 1e9),  # optional (models.control.tuning)
    "control.p_cav": ("pressure", 0.0, 1e7),
    "control.p_chamber_max": ("pressure", 1e5, 1e9),
    "control.v_max": ("velocity", 1e-4, 100.0),
    "beam.EI": ("bending_stiffness", 1.0, 1e13),
    "beam.length": ("length", 0.05, 200.0),
    "beam.mass_per_length": ("mass_per_length", 1e-2, 1e6),
    "beam.n_modes": ("dimensionless", 0.0, 20.0),
    "beam.tip_inertia": ("inertia", 0.0, 1e8),
    "beam.tip_mass": ("mass", 0.0, 1e7),
    "beam.zeta": ("dimensionless", 0.0, 1.0),
}

#: sections that are not dataclasses of models.machines, read as plain SI dicts (Machine.extra)
EXTRA_SECTIONS = ("beam", "linkage")
