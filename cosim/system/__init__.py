"""System description: components (FMU instances), parameters, connections; SSP 1.0 in and out.

:mod:`cosim.system.model` holds the data classes, :mod:`cosim.system.ssp` reads
and writes ``SystemStructure.ssd`` and ``.ssp`` archives.
"""
from cosim.system.model import Component, Connection, ParamValue, System, SystemDescriptionError

__all__ = ["Component", "Connection", "ParamValue", "System", "SystemDescriptionError"]
