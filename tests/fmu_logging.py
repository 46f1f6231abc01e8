"""Test helper: an fmpy FMU2Slave instantiated with a logger whose messages the test can read.

fmpy's native log proxy (which formats the variadic message arguments) keeps one
target per process, the logger of the last ``addLoggerProxy`` call.  The ctypes
loggers made here are therefore kept alive for the whole session: a later log
message must never reach a freed function (that segfaulted once).
"""
from ctypes import byref

_KEEP: list = []


def instantiate_with_logger(path, name="x", logging_on=False):
    """(model description, instantiated FMU2Slave, list of (status, message))."""
    from fmpy import calloc, extract, free, read_model_description
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
    from fmpy.logging import addLoggerProxy

    md = read_model_description(str(path))
    messages = []

    def logger(env, inst, status, category, message):
        messages.append((status, message.decode()))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    fn = cb.logger
    addLoggerProxy(byref(cb))  # formats the variadic message (the shim sends "%s", text)
    _KEEP.append((cb, fn, logger))
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    s.instantiate(callbacks=cb, loggingOn=logging_on)
    return md, s, messages


def initialized_with_logger(path, name="x", logging_on=False):
    """:func:`instantiate_with_logger`, then set up at t = 0 and through initialization mode
    (ready to step)."""
    md, s, messages = instantiate_with_logger(path, name, logging_on)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    return md, s, messages


def value_references(md) -> dict:
    """Value reference of each variable of model description ``md``, by name."""
    return {v.name: v.valueReference for v in md.modelVariables}
