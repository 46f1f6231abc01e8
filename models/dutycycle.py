"""Duty cycle: the operator command and the external load as functions of time.

A duty cycle is a table of breakpoints ::

    t [s]   v_cmd [m/s]   F_ext [N]   M_ext [N.m]

linearly interpolated between breakpoints and held constant before the first
and after the last one (no extrapolation: a joystick does not keep moving past
the end of a recorded cycle).  This is data handling, not physics: there is no
thesis equation behind it.  The thesis drives its experiments with piecewise
constant or ramped velocity commands (chapter 9); such commands are tables
with two breakpoints per edge.

The text form (used as the FMU parameter ``table``, because FMI 2.0 has no
array parameters) is one row per breakpoint, rows separated by ``;`` or new
lines, values separated by ``,`` or white space.  ``M_ext`` may be omitted in
every row (then it is 0).  Example: ``"0 0 0; 1 0 0; 1.2 0.1 500; 4 0.1 500"``.
"""
from __future__ import annotations

import bisect
import math
import re
from dataclasses import dataclass

import numpy as np

from models.machines import ParameterError

__all__ = ["DutyCycle", "parse_table"]

_ROW_SEP = re.compile(r"[;\n]")
_COL_SEP = re.compile(r"[,\s]+")


def parse_table(text: str, name: str = "table") -> np.ndarray:
    """Parse the text form into an (n, 4) float array [t, v_cmd, F_ext, M_ext].

    Raises ParameterError (naming ``name``) on an empty table, rows with a
    wrong number of columns, non-numeric or non-finite entries, or times
    that do not strictly increase.
    """
    if not isinstance(text, str):
        raise ParameterError(f"{name} must be a string, got {text!r}")
    rows = []
    for k, raw in enumerate(_ROW_SEP.split(text)):
        raw = raw.strip()
        if not raw:
            continue
        cells = [c for c in _COL_SEP.split(raw) if c]
        if len(cells) not in (3, 4):
            raise ParameterError(
                f"{name}: row {len(rows) + 1} ({raw!r}) must have 3 or 4 values "
                f"(t, v_cmd, F_ext[, M_ext]), got {len(cells)}")
        try:
            vals = [float(c) for c in cells]
        except ValueError:
            raise ParameterError(f"{name}: row {len(rows) + 1} ({raw!r}) is not numeric") from None
        if not all(math.isfinite(v) for v in vals):
            raise ParameterError(f"{name}: row {len(rows) + 1} ({raw!r}) has a non-finite value")
        if len(vals) == 3:
            vals.append(0.0)
        rows.append(vals)
    if not rows:
        raise ParameterError(f"{name} must have at least one row, got {text!r}")
    arr = np.array(rows, dtype=float)
    dt = np.diff(arr[:, 0])
    if np.any(dt <= 0.0):
        k = int(np.argmax(dt <= 0.0))
        raise ParameterError(
            f"{name}: times must strictly increase, got t={float(arr[k, 0])!r} then t={float(arr[k + 1, 0])!r}")
    return arr


@dataclass(frozen=True)
class DutyCycle:
    """Breakpoint table; :meth:`at` gives (v_cmd, F_ext, M_ext) at time t."""

    t: tuple[float, ...]
    v_cmd: tuple[float, ...]
    F_ext: tuple[float, ...]
    M_ext: tuple[float, ...]

    def __post_init__(self) -> None:
        n = len(self.t)
        if n == 0 or not (len(self.v_cmd) == len(self.F_ext) == len(self.M_ext) == n):
            raise ParameterError(
                f"table columns must be non-empty and of equal length, got "
                f"{n}, {len(self.v_cmd)}, {len(self.F_ext)}, {len(self.M_ext)}")
        arr = np.column_stack([self.t, self.v_cmd, self.F_ext, self.M_ext])
        if not np.all(np.isfinite(arr)):
            raise ParameterError("table has a non-finite value")
        if np.any(np.diff(arr[:, 0]) <= 0.0):
            raise ParameterError(f"table times must strictly increase, got {self.t!r}")

    @classmethod
    def from_text(cls, text: str, name: str = "table") -> "DutyCycle":
        arr = parse_table(text, name)
        return cls(*(tuple(float(x) for x in arr[:, j]) for j in range(4)))

    def at(self, t: float) -> tuple[float, float, float]:
        """(v_cmd, F_ext, M_ext) at time t: linear between breakpoints, held outside."""
        t = float(t)
        if not math.isfinite(t):
            raise ParameterError(f"t must be finite, got {t!r}")
        ts = self.t
        if t <= ts[0]:
            return self.v_cmd[0], self.F_ext[0], self.M_ext[0]
        if t >= ts[-1]:
            return self.v_cmd[-1], self.F_ext[-1], self.M_ext[-1]
        j = bisect.bisect_right(ts, t) - 1
        # np.interp's formula (slope (t - t_j) + f_j): the same numbers, one search for three columns
        d = t - ts[j]
        w = ts[j + 1] - ts[j]
        return tuple((c[j + 1] - c[j]) / w * d + c[j] for c in (self.v_cmd, self.F_ext, self.M_ext))
