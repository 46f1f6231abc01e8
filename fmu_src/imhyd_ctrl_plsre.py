"""ControllerPLSRE FMU: controller kind "plsre" of models.control (contract docs/interfaces.md).

No equations here: the wrapper is fmu_src/ctrlfmu.py, the controller models.control.
"""
from fmu_src.ctrlfmu import ControllerFmu


class ControllerPLSRE(ControllerFmu):
    description = 'PLSRE continuously variable mode (thesis 8.6, chapter 9 controller 4): LSRE <-> PE without interrupting the flow path'
    kind = "plsre"
    tuning = (
        ('regen_load', 'N', 'highest load for which the return line is raised to keep full regeneration'),
    )
