"""Flexible rotating beam driven by the cylinder (thesis chapter 7), linkage
geometry, the non-dimensional reduced model, and the rigid-mass load.

Public API:

* :func:`natural_frequencies` -- flexural frequencies of a uniform hinged-free
  beam with tip mass (finite elements, :mod:`models.beam.modal`);
* :func:`coupled_eigenvalues` -- eigenvalues of the linearised reduced
  actuator-beam model, eq. 7.42 (:mod:`models.beam.nondim`);
* :class:`FlexibleBeamLoad`, :class:`RigidMass` -- loads with the common
  ``step(dt, F_cyl, external)`` interface (:mod:`models.beam.loads`);
* :class:`PinLinkage`, :class:`ConstantArmLinkage` (:mod:`models.beam.linkage`).
"""
from .linkage import ConstantArmLinkage, PinLinkage
from .loads import FlexibleBeamLoad, FlexibleBeamParameters, PistonLoad, RigidMass, RigidMassParameters
from .modal import BeamParameters, ModalBeam, analytical_frequencies, modal_analysis, natural_frequencies
from .nondim import coupled_eigenvalues

__all__ = [
    "BeamParameters", "ModalBeam", "modal_analysis", "natural_frequencies", "analytical_frequencies",
    "PinLinkage", "ConstantArmLinkage",
    "PistonLoad", "FlexibleBeamLoad", "FlexibleBeamParameters", "RigidMass", "RigidMassParameters",
    "coupled_eigenvalues",
]
