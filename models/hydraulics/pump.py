"""Pressure-controlled variable-displacement pump feeding the supply node.

Model (documented choice; the thesis only says the pump is pressure
controlled, 3-25 MPa for the backhoe, 9.2): the request ``p_s_cmd`` is clamped
to ``[p_min, p_max]`` (standby minimum and maximum); the compensator adjusts
the displacement so that the supply node pressure follows the clamped request
as a first-order lag of time constant ``tau``, as long as the flow is within
``[0, q_max]``:

    Q_dem  = Q_out + (p_set - p_s) C_s / tau,      C_s = V_supply / B_eff(p_s),
    Q_pump = q_max * clip01(Q_dem / q_max)  (C1-rounded within 2 % of the limits, exactly 0 at Q_dem <= 0),
    dp_s/dt = B_eff(p_s) / V_supply * (Q_pump - Q_out - Q_relief).

Unsaturated this gives exactly dp_s/dt = (p_set - p_s)/tau; when the valves
draw more than q_max the pump saturates and p_s drops (flow-saturation), and
when the valves push flow back into the supply (possible in HSRE transients)
Q_pump is 0 and the relief valve (cracking at p_max, fully open 1 MPa above,
conductance ``RELIEF_K_FACTOR * K_check``, assumed) limits p_s.
``Q_out`` = Q_sa + Q_sb is the flow from the supply node into the valves.
"""
from __future__ import annotations

from models.hydraulics.orifice import orifice_flow_scalar, smooth_clip01, soft_clip01_exact
from models.machines import Pump

__all__ = ["RELIEF_DP_FULL", "RELIEF_K_FACTOR", "PUMP_CLIP_W", "pressure_setpoint", "pump_flow", "relief_flow"]

RELIEF_DP_FULL = 1.0e6  #: [Pa] assumed: relief fully open 1 MPa above p_max
RELIEF_K_FACTOR = 1.0  #: assumed: relief conductance = K_check of the return line
PUMP_CLIP_W = 0.01  #: flow clip is exact between 2 % and 98 % of q_max, C1-rounded outside
_RAMP_W = 0.1


def pressure_setpoint(pump: Pump, p_s_cmd: float) -> float:
    """Clamped pressure request [Pa]."""
    return min(max(p_s_cmd, pump.p_min), pump.p_max)


def pump_flow(pump: Pump, p_set: float, p_s: float, Q_out: float, C_s: float) -> float:
    """Pump delivery [m^3/s] (see module docstring)."""
    q_dem = Q_out + (p_set - p_s) * C_s / pump.tau
    return pump.q_max * soft_clip01_exact(q_dem / pump.q_max, PUMP_CLIP_W)


def ramp01(z: float, w: float = _RAMP_W) -> float:
    """C1 ramp: 0 for z <= 0, 1 for z >= 1, rounded inside [0, 1] (slope 1 + 2w in the middle)."""
    return smooth_clip01(-w + z * (1.0 + 2.0 * w), w)


def relief_flow(pump: Pump, K_check: float, p_s: float, p_tank: float, p_laminar: float) -> float:
    """Relief flow supply -> tank [m^3/s]; zero for p_s <= p_max."""
    frac = ramp01((p_s - pump.p_max) / RELIEF_DP_FULL)
    if frac <= 0.0:
        return 0.0
    return RELIEF_K_FACTOR * K_check * frac * orifice_flow_scalar(1.0, p_s - p_tank, p_laminar)
