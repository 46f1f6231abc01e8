"""ControllerPLSRR FMU: controller kind "plsrr" of models.control (contract docs/interfaces.md).

No equations here: the wrapper is fmu_src/ctrlfmu.py, the controller models.control.
"""
from fmu_src.ctrlfmu import ControllerFmu


class ControllerPLSRR(ControllerFmu):
    description = 'PLSRR continuously variable mode (thesis chapter 8): LSRR <-> PR, retraction'
    kind = "plsrr"
    tuning = (
        ('margin', '1', 'fraction of full valve opening used by openings and set point'),
    )
