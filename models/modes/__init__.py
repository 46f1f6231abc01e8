"""Quasi-static metering-mode algebra (thesis chapters II-IV, VI, VIII).

Five discrete modes (PE, PR, HSRE, LSRE, LSRR), three continuously variable modes
(PHSRE, PLSRR, PLSRE), PCLS comparison, anti-cavitation loads, force-speed capability
and the PE/HSRE switching schedule.  All functions are pure, scalar (plain floats) and
SI; bad input raises :class:`models.machines.ParameterError` naming the parameter.
"""
from models.modes.core import (  # noqa: F401
    CVM_MODES, DISCRETE_MODES, EXTENSION_MODES, LIMIT_ORDER, RETRACTION_MODES, Mode,
    ValveOpening, alpha_etpl, alpha_opt, chamber_pressures, k_eq, k_eq_gradient_norm,
    open_valves, p_eq, p_eq_measured, p_eq_min, return_setpoint, supply_setpoint, switching, valve_openings,
    velocity,
)
from models.modes.steady import SteadyState, sg, steady_state  # noqa: F401,E402
from models.modes.cavitation import cavitation_load, critical_alpha  # noqa: F401,E402
from models.modes.power import (  # noqa: F401,E402
    im_supply_pressure, pcls_chamber_pressures, pcls_supply_pressure, saved_power,
    saved_pressure_backpressure, saved_pressure_setpoint, throttling_loss_ratio,
)
from models.modes.cvm import (  # noqa: F401,E402
    PLSREOpening, cvm_openings, cvm_supply_setpoint, cvm_velocity, k_cvm, k_cvm_inter, p_cvm,
    p_cvm_inter, plsre_valve_control,
)
from models.modes.capability import (  # noqa: F401,E402
    capability_curve, capability_point, max_force, max_speed, pe_hsre_switch_point,
    pe_hsre_switch_point_printed, r_mode, r_switch, schedule_pe_hsre,
)
