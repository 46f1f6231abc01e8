"""ControllerCh9Interp FMU: controller kind "ch9_3" of models.control (contract docs/interfaces.md).

No equations here: the wrapper is fmu_src/ctrlfmu.py, the controller models.control.
"""
from fmu_src.ctrlfmu import ControllerFmu


class ControllerCh9Interp(ControllerFmu):
    description = 'Chapter 9 controller 3: LSRE -> PE by linear interpolation of both mode calculations over a load range'
    kind = "ch9_3"
    tuning = (
        ('F_1', 'N', 'load where the interpolation leaves LSRE'),
        ('F_2', 'N', 'load where the interpolation reaches PE'),
    )
