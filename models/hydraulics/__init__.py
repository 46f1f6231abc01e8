"""Hydraulic physics of the four-valve independent-metering actuator (thesis chapter 5).

Modules: :mod:`.orifice` (eq. 5.12), :mod:`.valve` (EHPV, eq. 5.11, fig. 5.6),
:mod:`.chamber` (eq. 5.13-5.20, cavitation, end stops), :mod:`.pump`,
:mod:`.return_line`, :mod:`.actuator` (eq. 5.22, :class:`FourValveActuator`),
:mod:`.integrator` (TR-BDF2), :mod:`.reference` (scipy Radau reference),
:mod:`.multi` (several actuators on one pump: :class:`~.multi.PumpStation`, thesis 5.4.x).
Conventions (flow signs, valve directions, forces, state layout): see
:mod:`.actuator` and README.md in this folder.
"""
from models.hydraulics.actuator import (  # noqa: F401
    IDX,
    INPUT_NAMES,
    N_STATE,
    STATE_NAMES,
    FourValveActuator,
    IntegrationError,
)
from models.hydraulics.orifice import orifice_dflow, orifice_flow  # noqa: F401
from models.hydraulics.valve import current_for_conductance, steady_conductance  # noqa: F401
