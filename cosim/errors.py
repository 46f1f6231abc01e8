"""The project's failures, and the one table that maps them to exit codes.

Every command (``python -m cosim ...``, ``build_fmu.py``) exits with one of:

====  ==========================================================================
code  meaning
====  ==========================================================================
0     success; every rule passed
1     a rule failed (a regression found by ``compare``)
2     bad input: command line, scenario, SSP, machine file, matrix, tolerance;
      a parameter value an FMU refuses at initialization (:class:`ParameterRefused`)
3     an FMU file is missing or unreadable
4     a run is unusable: FMI error, contract violation, crash, hang, divergence
130   interrupted (SIGINT / SIGTERM); nothing half-written is left behind
====  ==========================================================================

This module is imported by every part of :mod:`cosim` and imports none of
them (the dependency arrows of docs/architecture.md run towards it).
"""
from __future__ import annotations

import argparse
import os
import sys
import traceback
from typing import Callable, Sequence

EXIT_OK, EXIT_REGRESSION, EXIT_USAGE, EXIT_MISSING, EXIT_UNUSABLE, EXIT_INTERRUPTED = 0, 1, 2, 3, 4, 130
#: old name of EXIT_REGRESSION (before contract of exit codes v2, a failed run was 1 as well)
EXIT_FAIL = EXIT_REGRESSION

EXIT_CODES = {
    EXIT_OK: "success; every rule passed",
    EXIT_REGRESSION: "a rule failed (regression)",
    EXIT_USAGE: "bad input: command line, scenario, SSP, machine file, matrix, tolerance",
    EXIT_MISSING: "an FMU file is missing or unreadable",
    EXIT_UNUSABLE: "a run is unusable: FMI error, contract violation, crash, hang, divergence",
    EXIT_INTERRUPTED: "interrupted; nothing half-written left behind",
}


class ImhydError(Exception):
    """Base of the project's expected failures; ``exit_code`` is what a command returns."""

    exit_code = EXIT_UNUSABLE


class InputError(ImhydError, ValueError):
    """Bad input: a command-line value, a scenario, an SSP/SSD, a system description."""

    exit_code = EXIT_USAGE


class MissingFMUError(ImhydError, FileNotFoundError):
    """One or more FMU files are missing or cannot be read as an FMU."""

    exit_code = EXIT_MISSING


class CoSimError(ImhydError, RuntimeError):
    """A co-simulation run failed.

    ``partial``: the :class:`cosim.master.RunResult` recorded up to the last
    completed communication step (None when the run failed before its first
    step); ``time``: the simulation time of the failure [s] (None if unknown).
    """

    exit_code = EXIT_UNUSABLE

    def __init__(self, message: str, partial=None, time: float | None = None):
        super().__init__(message)
        self.partial = partial
        self.time = time


class FMIError(CoSimError):
    """An FMU returned fmi2Discard/fmi2Error/fmi2Fatal (or could not be instantiated)."""


class ParameterRefused(FMIError):
    """An FMU refused a parameter value at fmi2ExitInitializationMode and said so: it logged the
    message in the category ``logParameterError`` (``models.machines.ParameterError.LOG_CATEGORY``,
    docs/interfaces.md).  Bad input, as a bad machine file is: exit 2."""

    exit_code = EXIT_USAGE


class DivergenceError(CoSimError):
    """A value left its bounds (non-finite, or outside the FMU's declared min/max)."""

    def __init__(self, message: str, partial=None, time: float | None = None, variable: str = "",
                 value: float = float("nan")):
        super().__init__(message, partial, time)
        self.variable = variable
        self.value = value


class ContractError(CoSimError):
    """A controller FMU violates the controller contract (docs/interfaces.md, :mod:`cosim.gate.contract`).

    The message lists every problem; ``problems``: the :class:`cosim.gate.contract.Problem` list,
    ``fmu``: the FMU file.
    """

    def __init__(self, message: str, problems=(), fmu=None):
        super().__init__(message)
        self.problems = list(problems)
        self.fmu = fmu


class Interrupted(ImhydError):
    """The run was interrupted (SIGINT or SIGTERM)."""

    exit_code = EXIT_INTERRUPTED

    def __init__(self, message: str = "interrupted", partial=None, time: float | None = None):
        super().__init__(message)
        self.partial = partial
        self.time = time


def read_toml(path, what: str) -> dict:
    """The TOML file ``path`` as a dict; InputError naming ``what`` and the file when it cannot be
    read or parsed (matrix files, scenario files)."""
    import tomllib
    from pathlib import Path

    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{what} {str(path)!r}: cannot be read ({getattr(exc, 'strerror', None) or exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{what} {str(path)!r}: not valid TOML ({exc})") from None


def parse_args(parser: argparse.ArgumentParser, argv: Sequence[str] | None):
    """``parser.parse_args`` returning (args, None), or (None, exit code) for --help / bad usage."""
    try:
        return parser.parse_args(argv), None
    except SystemExit as exc:
        return None, EXIT_USAGE if exc.code else EXIT_OK


def exit_code_of(exc: BaseException) -> int:
    """The exit code for a failure (the table above)."""
    if isinstance(exc, ImhydError):
        return exc.exit_code
    if isinstance(exc, KeyboardInterrupt):
        return EXIT_INTERRUPTED
    try:  # a bad machine file: the models' own error type (imported lazily: no cycle)
        from models.machines import ParameterError
    except Exception:  # pragma: no cover - models unavailable
        ParameterError = ()  # type: ignore[assignment]
    if ParameterError and isinstance(exc, ParameterError):
        return EXIT_USAGE
    return EXIT_UNUSABLE


def message_of(exc: BaseException) -> str:
    """The one line a command prints for a failure."""
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted"
    if type(exc).__name__ == "ContractError":
        return f"controller contract violated: {exc}"
    if isinstance(exc, ParameterRefused):
        return f"bad parameter: {exc}"
    if isinstance(exc, CoSimError):
        return f"co-simulation failed: {exc}"
    if isinstance(exc, Interrupted):
        return str(exc)
    return f"error: {exc}"


def guarded(fn: Callable[[], int | None], *, debug: bool | None = None) -> int:
    """Run ``fn``; map the project's failures to exit codes with a one-line message on stderr.

    Unexpected exceptions are exit 4 with their type and message; the traceback
    only with ``debug`` (default: the environment variable ``IMHYD_DEBUG``).
    """
    if debug is None:
        debug = bool(os.environ.get("IMHYD_DEBUG"))
    try:
        rc = fn()
    except (ImhydError, KeyboardInterrupt) as exc:
        if debug:
            traceback.print_exc()
        print(message_of(exc), file=sys.stderr)
        return exit_code_of(exc)
    except Exception as exc:  # noqa: BLE001 - a command never ends in a traceback
        if debug:
            traceback.print_exc()
        code = exit_code_of(exc)
        if code == EXIT_USAGE:
            print(f"error: {exc}", file=sys.stderr)
        else:
            print(f"internal error: {type(exc).__name__}: {exc} (IMHYD_DEBUG=1 or --debug shows the traceback)",
                  file=sys.stderr)
        return code
    return EXIT_OK if rc is None else rc
