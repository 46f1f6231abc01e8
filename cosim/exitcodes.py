"""Exit codes of the project's commands (stable, for scripts and CI) and the one
place that maps failures to them.

    0  success
    1  a co-simulation failed (an FMU returned Discard/Error), or a comparison found a regression
    2  bad command line or system/scenario description
    3  an FMU file is missing (run `python build_fmu.py` first)
"""
from __future__ import annotations

import argparse
import sys
from typing import Callable, Sequence

EXIT_OK, EXIT_FAIL, EXIT_USAGE, EXIT_MISSING = 0, 1, 2, 3


def parse_args(parser: argparse.ArgumentParser, argv: Sequence[str] | None):
    """``parser.parse_args`` returning (args, None), or (None, exit code) for --help / bad usage."""
    try:
        return parser.parse_args(argv), None
    except SystemExit as exc:
        return None, EXIT_USAGE if exc.code else EXIT_OK


def guarded(fn: Callable[[], int | None]) -> int:
    """Run ``fn``; map the project's failures to exit codes, with a one-line message on stderr."""
    from cosim.master import CoSimError
    from cosim.system import SystemError_

    try:
        rc = fn()
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_MISSING
    except SystemError_ as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except CoSimError as exc:
        print(f"co-simulation failed: {exc}", file=sys.stderr)
        return EXIT_FAIL
    return EXIT_OK if rc is None else rc
