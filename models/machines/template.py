"""The machine-file template that ``python -m cosim machine new`` writes (docs/machines.md).

It loads as is (tests/test_machine_files.py): the datasheet entries hold the figures of
a generic 80/45 x 600 mm cylinder on a 21 MPa, 25 cm^3/rev x 1800 rpm pump with four
60 L/min poppet valves, marked ``assumed`` with a note saying what to replace them by;
every other entry's note says what it is and why its value is a reasonable default.
Replace a value by the datasheet's figure and write ``source = "datasheet"`` with
``ref`` naming the document (or ``"measured"`` with ``ref`` naming the test).
"""
from __future__ import annotations

__all__ = ["TEMPLATE"]

_TODO = "Template value: replace it by the datasheet figure, then set source to datasheet and ref to the document and page."

TEMPLATE = f'''\
# Machine file template (python -m cosim machine new).  Format, datasheet forms and units:
# docs/machines.md.  Check it with: python -m cosim machine check THIS_FILE
# Every entry is {{ value, unit, source, ref or note }}; source is one of seed, datasheet,
# measured (with ref = where the value comes from), reconstructed, assumed (with note = how/why).
[machine]
name = "my_machine"
description = "one line: what the cylinder moves"

[cylinder]
bore = {{ value = 80, unit = "mm", source = "assumed", note = "piston (bore) diameter; the loader derives A_a = pi bore^2/4. {_TODO}" }}
rod = {{ value = 45, unit = "mm", source = "assumed", note = "rod diameter, smaller than the bore; A_b = pi (bore^2 - rod^2)/4. Or give A_a and A_b (areas) instead of bore and rod. {_TODO}" }}
stroke = {{ value = 600, unit = "mm", source = "assumed", note = "full stroke. {_TODO}" }}
V0_a = {{ value = 0.2, unit = "L", source = "assumed", note = "head-side dead volume at full retraction: end space plus the hose or passage to the valves" }}
V0_b = {{ value = 0.2, unit = "L", source = "assumed", note = "rod-side dead volume at full extension, as V0_a" }}

[fluid]
bulk_modulus = {{ value = 700, unit = "MPa", source = "assumed", note = "effective bulk modulus of oil plus hoses with some air; 1.0-1.8 GPa for stiff steel lines" }}
air_fraction = {{ value = 0.0, unit = "1", source = "assumed", note = "free air at atmospheric pressure as a volume fraction; 0 lumps air into bulk_modulus" }}
p_atm = {{ value = 0.101325, unit = "MPa", source = "assumed", note = "standard atmosphere; every other pressure is gauge" }}
p_vapour = {{ value = -0.098, unit = "MPa", source = "assumed", note = "vapour/air-release pressure of mineral oil (about 3 kPa absolute), as gauge" }}
density = {{ value = 870, unit = "kg/m^3", source = "assumed", note = "ISO VG 46 mineral oil at 40 C" }}
polytropic_n = {{ value = 1.4, unit = "1", source = "assumed", note = "polytropic index of entrained air (1 isothermal, 1.4 adiabatic)" }}

[friction]
a1 = {{ value = 40, unit = "mm^2", source = "assumed", note = "seal friction per unit pressure difference (eq 5.20), about 0.8 % of A_a" }}
a2 = {{ value = 20, unit = "mm^2", source = "assumed", note = "rod seal friction per unit rod-side pressure (eq 5.20)" }}
C = {{ value = 2000, unit = "N*s/m", source = "assumed", note = "viscous friction (eq 5.20), grows with the seal circumference" }}
v_smooth = {{ value = 0.005, unit = "m/s", source = "assumed", note = "width of the smooth sign(v) of the seal friction (numerics, not physics)" }}

[end_stop]
stiffness = {{ value = 1.0e8, unit = "N/m", source = "assumed", note = "end cap seen through the rod: a stiff one-sided spring" }}
damping = {{ value = 2.0e5, unit = "N*s/m", source = "assumed", note = "end-stop damping, enough for no bounce" }}

[valve]
omega_n = {{ value = 72.05, unit = "rad/s", source = "seed", ref = "5.3.3 eq 5.11 (the thesis's EHPVs; replace by your valve's bandwidth)" }}
zeta = {{ value = 1.25, unit = "1", source = "seed", ref = "5.3.3 eq 5.11 (the thesis's EHPVs)" }}
p_laminar = {{ value = 0.1, unit = "MPa", source = "assumed", note = "laminar/turbulent transition of the orifice regularisation (numerics)" }}
dp_nom = {{ value = 10, unit = "bar", source = "assumed", note = "pressure drop at which the valves' nominal flow Q_nom is rated (the datasheet's test condition); K_max = Q_nom / sqrt(dp_nom). {_TODO}" }}

[valve.Q_nom]
sa = {{ value = 60, unit = "L/min", source = "assumed", note = "nominal flow of valve K_sa (supply to head side) fully open at dp_nom; or give [valve.K_max] sa = ... instead. {_TODO}" }}
sb = {{ value = 60, unit = "L/min", source = "assumed", note = "nominal flow of valve K_sb (supply to rod side) at dp_nom. {_TODO}" }}
at = {{ value = 60, unit = "L/min", source = "assumed", note = "nominal flow of valve K_at (head side to tank) at dp_nom. {_TODO}" }}
bt = {{ value = 60, unit = "L/min", source = "assumed", note = "nominal flow of valve K_bt (rod side to tank) at dp_nom. {_TODO}" }}

[valve.map]
current = {{ value = [0.0, 0.25, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6], unit = "A", source = "assumed", note = "solenoid current breakpoints of the steady opening map (fig 5.6 shape); replace by the datasheet's flow-current curve" }}
forward = {{ value = [0.0, 0.0, 0.04, 0.14, 0.30, 0.50, 0.72, 0.90, 1.0], unit = "1", source = "assumed", note = "opening as a fraction of K_max in forward (side-to-nose) flow at each current" }}
reverse = {{ value = [0.0, 0.0, 0.03, 0.11, 0.26, 0.45, 0.66, 0.85, 0.97], unit = "1", source = "assumed", note = "opening as a fraction of K_max in reverse (nose-to-side) flow at each current" }}

[pump]
p_max = {{ value = 21, unit = "MPa", source = "assumed", note = "maximum (relief / compensator) pressure. {_TODO}" }}
p_min = {{ value = 2, unit = "MPa", source = "assumed", note = "standby (minimum) pressure of the pressure-controlled pump" }}
displacement = {{ value = 25, unit = "cm^3/rev", source = "assumed", note = "pump displacement; q_max = displacement x speed x volumetric_efficiency. Or give q_max (e.g. in L/min) instead of displacement, speed and volumetric_efficiency. {_TODO}" }}
speed = {{ value = 1800, unit = "rpm", source = "assumed", note = "drive (engine or motor) speed at which the pump must deliver its full flow. {_TODO}" }}
volumetric_efficiency = {{ value = 0.95, unit = "1", source = "assumed", note = "delivered over geometric flow at p_max (optional: without it q_max is the geometric flow)" }}
tau = {{ value = 0.05, unit = "s", source = "assumed", note = "time constant of the pressure compensator" }}
V_supply = {{ value = 0.5, unit = "L", source = "assumed", note = "volume of the line from the pump to the valves" }}

[return_line]
p_crack = {{ value = 0.7, unit = "MPa", source = "seed", ref = "3.2 (P_r = 0.7 MPa), fig 5.1: the back-pressure check that makes regeneration possible" }}
K_check = {{ value = 20000, unit = "LPH/sqrt(MPa)", source = "assumed", note = "return check conductance fully open: pass R x q_max at a few tenths of a MPa above cracking" }}
p_full_open = {{ value = 0.3, unit = "MPa", source = "assumed", note = "pressure rise above cracking at which the return check is fully open" }}
p_tank = {{ value = 0.0, unit = "MPa", source = "assumed", note = "tank pressure, gauge: 0 for a vented tank" }}
V_return = {{ value = 0.5, unit = "L", source = "assumed", note = "volume of the return line between the valves and the check" }}

[load]
mass = {{ value = 1500, unit = "kg", source = "assumed", note = "equivalent mass of what the cylinder moves, referred to the piston" }}
F_ext = {{ value = 10, unit = "kN", source = "assumed", note = "constant load opposing extension (negative: assisting); a duty cycle can override it" }}

[control]
P_min = {{ value = 0.4, unit = "MPa", source = "reconstructed", note = "5.3.3: above 0.4 MPa drop the EHPV conductance is independent of dp; use your valve's minimum control drop" }}
p_cav = {{ value = 0.2, unit = "MPa", source = "assumed", note = "lowest chamber pressure the controllers allow (eq 2.32), a margin above cavitation" }}
p_chamber_max = {{ value = 25, unit = "MPa", source = "assumed", note = "cylinder pressure rating (eq 2.33-2.35), at least pump p_max" }}
v_max = {{ value = 0.2, unit = "m/s", source = "assumed", note = "largest speed command; machine check prints each mode's maximum speed (PE: q_max / A_a)" }}
# load_bandwidth (optional for a rigid load: without it the controllers use 0.304 x the hydraulic natural
# frequency that machine check prints, docs/tuning.md; state it for a flexible load, below its lowest
# lightly damped mode):
# load_bandwidth = {{ value = 30.0, unit = "rad/s", source = "assumed", note = "bandwidth of the controllers' load estimate" }}
# accel_limit (optional: without it the speed reference may reach v_max in 0.15 s, v_max / 0.15 s, docs/tuning.md):
# accel_limit = {{ value = 2.0, unit = "m/s^2", source = "assumed", note = "the ECU's rate limit of the speed reference" }}
'''
