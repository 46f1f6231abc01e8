"""Quasi-static metering-mode algebra (thesis chapters II-IV, VI, VIII).

Five discrete modes (PE, PR, HSRE, LSRE, LSRR), three continuously variable modes
(PHSRE, PLSRR, PLSRE), PCLS comparison, anti-cavitation loads, force-speed capability
and the PE/HSRE switching schedule.  All functions are pure, scalar (plain floats) and
SI; bad input raises :class:`models.machines.ParameterError` naming the parameter.
"""
from models.modes.core import (  # noqa: F401
    CVM_MODES, DISCRETE_MODES, EXTENSION_MODES, LIMIT_ORDER, RETRACTION_MODES, Mode,
    ValveOpening, alpha_etpl, alpha_opt, chamber_pressures, k_eq, k_eq_gradient_norm,
    open_valves, p_eq, p_eq_min, return_setpoint, supply_setpoint, switching, valve_openings,
    velocity,
)
