"""ControllerLoadSwitch FMU: controller kind "load_switch" of models.control (contract docs/interfaces.md).

No equations here: the wrapper is fmu_src/ctrlfmu.py, the controller models.control.
"""
from fmu_src.ctrlfmu import ControllerFmu


class ControllerLoadSwitch(ControllerFmu):
    description = 'Discrete modes: LSRE with the return pressure set point of eq 2.44-2.46, abrupt switch to PE at a load threshold'
    kind = "load_switch"
    tuning = (
        ('switch_load', 'N', 'LSRE -> PE when the load estimate p_a A_a - p_b A_b reaches this'),
        ('load_band', 'N', 'hysteresis: back to LSRE below switch_load - load_band'),
    )
