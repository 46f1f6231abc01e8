"""ControllerCh9Abrupt FMU: controller kind "ch9_2" of models.control (contract docs/interfaces.md).

No equations here: the wrapper is fmu_src/ctrlfmu.py, the controller models.control.
"""
from fmu_src.ctrlfmu import ControllerFmu


class ControllerCh9Abrupt(ControllerFmu):
    description = 'Chapter 9 controller 2: LSRE (return pressure set point eq 2.44-2.46), abrupt switch to PE at 13.5 kN'
    kind = "ch9_2"
    tuning = (
        ('switch_load', 'N', 'LSRE -> PE when the load estimate p_a A_a - p_b A_b reaches this'),
        ('load_band', 'N', 'hysteresis: back to LSRE below switch_load - load_band'),
    )
