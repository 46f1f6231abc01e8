"""ControllerCh9PE FMU: controller kind "ch9_1" of models.control (contract docs/interfaces.md).

No equations here: the wrapper is fmu_src/ctrlfmu.py, the controller models.control.
"""
from fmu_src.ctrlfmu import ControllerFmu


class ControllerCh9PE(ControllerFmu):
    description = 'Chapter 9 controller 1: all powered extension'
    kind = "ch9_1"
