"""ControllerPositionSwitch FMU: controller kind "position_switch" of models.control (contract docs/interfaces.md).

No equations here: the wrapper is fmu_src/ctrlfmu.py, the controller models.control.
"""
from fmu_src.ctrlfmu import ControllerFmu


class ControllerPositionSwitch(ControllerFmu):
    description = 'Discrete modes: PE, then HSRE from a fraction of the stroke on (thesis Table 6.1 experiment)'
    kind = "position_switch"
    tuning = (
        ('switch_fraction', '1', 'PE -> HSRE at this fraction of the stroke (0..1)'),
    )
