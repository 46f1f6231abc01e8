"""Pressure-controlled variable-displacement pump feeding the supply node.

Model (documented choice; the thesis only says the pump is pressure
controlled, 3-25 MPa for the backhoe, 9.2): the request ``p_s_cmd`` is clamped
to ``[p_min, p_max]`` (standby minimum and maximum); the compensator adjusts
the displacement so that the supply node pressure follows the clamped request
as a first-order lag of time constant ``tau``, as long as the flow is within
``[0, q_max]``:

    Q_dem  = Q_out + (p_set - p_s) C_s / tau,      C_s = V_supply / B_eff(p_s),
    Q_pump = q_max * clip01(Q_dem / q_max),
    dp_s/dt = B_eff(p_s) / V_supply * (Q_pump - Q_out - Q_relief).

``clip01`` is :func:`~models.hydraulics.orifice.soft_clip01_exact`: exactly 0
for Q_dem <= 0 and q_max for Q_dem >= q_max, the identity in between except
for two C1 cubic roundings (they keep the Jacobian continuous):

* the saturation corner, over the top ``2 PUMP_CLIP_W`` = 2 % of q_max
  (98-100 % of q_max);
* the zero-flow corner, only at leakage scale: over ``2 PUMP_CLIP_W_ZERO`` =
  2e-4 of q_max (assumed: the order of the internal leakage of a pump
  compensator and valve block, 1.7 L/h for the backhoe's 8316 L/h).

Hence, whenever q_max * 2e-4 <= Q_dem <= 0.98 q_max, *exactly*
dp_s/dt = (p_set - p_s)/tau: with closed valves (Q_out = 0) the approach to
the set point is exponential until |p_set - p_s| < 2e-4 q_max tau / C_s
(16 kPa for the backhoe crowd; before this fix the zero corner was rounded
over 2 % of q_max, so the last 1.6 MPa of the approach decayed like 1/t:
0.2 s after a 3 -> 15 MPa request p_s was 14.60 MPa instead of the
exponential's 14.78 MPa).  Inside that band the flow is z^2/w-small and the
remaining error decays like 1/t, over a time of order tau.
When the valves draw more than q_max the pump saturates and p_s drops
(flow-saturation); when the valves push flow back into the supply (possible in
HSRE transients) Q_pump is 0 and the relief valve (cracking at p_max, fully
open 1 MPa above, conductance ``RELIEF_K_FACTOR * K_check``, assumed) limits
p_s:

    Q_relief = RELIEF_K_FACTOR K_check ramp01((p_s - p_max)/RELIEF_DP_FULL) Q_orifice(p_s - p_tank),

with :func:`ramp01` the C1 ramp (0 below 0, 1 above 1, slope 1.2 in the
middle, exactly 0.5 at half opening).
``Q_out`` = Q_sa + Q_sb (+ the makeup reducer) is the flow from the supply
node into the valves.
"""
from __future__ import annotations

from models.hydraulics.orifice import orifice_flow_scalar, smooth_clip01, soft_clip01_exact
from models.machines import Pump
from models.compiled import jitable

__all__ = ["RELIEF_DP_FULL", "RELIEF_K_FACTOR", "PUMP_CLIP_W", "PUMP_CLIP_W_ZERO", "pressure_setpoint", "pump_flow",
           "relief_flow", "relief_law", "ramp01"]

RELIEF_DP_FULL = 1.0e6  #: [Pa] assumed: relief fully open 1 MPa above p_max
RELIEF_K_FACTOR = 1.0  #: assumed: relief conductance = K_check of the return line
RELIEF_DP_CAP = 3.0e7  #: [Pa] relief flow capacity: the flow at this drop (see relief_law)
PUMP_CLIP_W = 0.01  #: saturation corner C1-rounded over 98-100 % of q_max (assumed)
PUMP_CLIP_W_ZERO = 1.0e-4  #: zero-flow corner rounded over 0-0.02 % of q_max only (leakage scale, assumed)
_RAMP_W = 0.1


@jitable
def pressure_setpoint(pump: Pump, p_s_cmd: float) -> float:
    """Clamped pressure request [Pa]."""
    return min(max(p_s_cmd, pump.p_min), pump.p_max)


@jitable
def pump_flow(pump: Pump, p_set: float, p_s: float, Q_out: float, C_s: float) -> float:
    """Pump delivery [m^3/s] (see module docstring)."""
    q_dem = Q_out + (p_set - p_s) * C_s / pump.tau
    return pump.q_max * soft_clip01_exact(q_dem / pump.q_max, PUMP_CLIP_W, PUMP_CLIP_W_ZERO)


@jitable
def ramp01(z: float, w: float = _RAMP_W) -> float:
    """C1 ramp: 0 for z <= 0, 1 for z >= 1, rounded inside [0, 1] (slope 1 + 2w in the middle)."""
    return smooth_clip01(-w + z * (1.0 + 2.0 * w), w)


@jitable
def relief_law(p: float, p_crack: float, K: float, p_down: float, p_laminar: float) -> float:
    """Flow [m^3/s] of a relief valve cracking at ``p_crack``, fully open (conductance ``K``)
    :data:`RELIEF_DP_FULL` above it, discharging to ``p_down``; zero for p <= p_crack."""
    frac = ramp01((p - p_crack) / RELIEF_DP_FULL)
    if frac <= 0.0:
        return 0.0
    # a fully open cartridge passes at most its flow at RELIEF_DP_CAP (30 MPa, the highest drop
    # a relief of these circuits sees in operation, assumed): above it the flow saturates.  Below
    # it nothing changes; it also keeps an implicit solver's trial states (1e13 Pa in a Radau
    # Newton iteration) from flows that would stall the solver
    return K * frac * orifice_flow_scalar(1.0, min(p - p_down, RELIEF_DP_CAP), p_laminar)


@jitable
def relief_flow(pump: Pump, K_check: float, p_s: float, p_tank: float, p_laminar: float) -> float:
    """Relief flow supply -> tank [m^3/s]; zero for p_s <= p_max."""
    return relief_law(p_s, pump.p_max, RELIEF_K_FACTOR * K_check, p_tank, p_laminar)
