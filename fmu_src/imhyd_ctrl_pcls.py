"""ControllerPCLS FMU: controller kind "pcls" of models.control (contract docs/interfaces.md).

No equations here: the wrapper is fmu_src/ctrlfmu.py, the controller models.control.
"""
from fmu_src.ctrlfmu import ControllerFmu


class ControllerPCLS(ControllerFmu):
    description = 'PCLS spool baseline emulated on the four valves: coupled meter-in/meter-out, load-sensing pump p_s = p_load + P_m (thesis chapter 4)'
    kind = "pcls"
    tuning = (
        ('P_m', 'Pa', 'load-sensing margin'),
    )
