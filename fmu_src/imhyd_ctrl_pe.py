"""ControllerPE FMU: controller kind "pe" of models.control (contract docs/interfaces.md).

No equations here: the wrapper is fmu_src/ctrlfmu.py, the controller models.control.
"""
from fmu_src.ctrlfmu import ControllerFmu


class ControllerPE(ControllerFmu):
    description = 'Discrete-mode controller, powered extension / powered retraction (thesis 2.4-2.5)'
    kind = "pe"
    tuning = (
        ('keq_margin', '1', 'fraction of the largest K_eq used for the supply set point'),
    )
