"""ControllerPHSRE FMU: controller kind "phsre" of models.control (contract docs/interfaces.md).

No equations here: the wrapper is fmu_src/ctrlfmu.py, the controller models.control.
"""
from fmu_src.ctrlfmu import ControllerFmu


class ControllerPHSRE(ControllerFmu):
    description = 'PHSRE continuously variable mode (thesis chapter 8): HSRE <-> PE'
    kind = "phsre"
    tuning = (
        ('margin', '1', 'fraction of full valve opening used by openings and set point'),
    )
