"""ControllerDiscreteRT FMU: controller kind "discrete_rt" of models.control (contract docs/interfaces.md).

No equations here: the wrapper is fmu_src/ctrlfmu.py, the controller models.control.
"""
from fmu_src.ctrlfmu import ControllerFmu


class ControllerDiscreteRT(ControllerFmu):
    description = 'Discrete modes with real-time PE/HSRE switching: r_switch = v_cmd/v against r_mode(F) with hysteresis (thesis 6.5.1)'
    kind = "discrete_rt"
    tuning = (
        ('hysteresis', '1', 'relative width of the hysteresis zone around r_mode'),
    )
