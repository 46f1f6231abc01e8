"""Rules of the controller-comparison gate, and the matrix file that lists them.

A rule compares one candidate run with its baseline run and answers pass or
fail with the numbers (candidate, baseline, limit, margin).  Two kinds:

* **metric rules** on the scalar metrics of :mod:`cosim.metrics`:
  ``{metric = "E_pump_stroke", max_increase = 0.02}`` (relative to the
  baseline), ``{metric = "mode_changes", max_increase_abs = 2}`` (absolute),
  both may be given (the limit is the larger), ``{metric = "fault_samples",
  max = 0}`` (an absolute ceiling, no baseline needed), ``min`` likewise.  A
  metric the baseline has but the candidate does not reach (NaN: e.g. it never
  finished the stroke) fails.
* **trajectory rules** (a controller release against its previous release):
  ``{signal = "load.v", abs_tol = 0.005, rel_tol = 0.02, time_tol = 0.05,
  max_outside = 0.0}``: a funnel around the baseline's signal, as csv-compare
  and pyfunnel build it: at every time the band is the baseline's min/max over
  [t - time_tol, t + time_tol], widened by max(abs_tol, rel_tol * |baseline|);
  the rule reports the share of the candidate's samples outside the band and
  where the first and the worst are, and fails when the share exceeds
  ``max_outside``.

"Did not finish" and "diverged" are not rules: a run that failed is reported
as unusable (exit 4) with its reason.

Matrix file (TOML)::

    [defaults]                      # optional
    rules = "default"               # the shipped rule set, or a list of rule tables
    stop_time = 7.0                 # optional override
    timeout = 600                   # wall-clock limit per run [s]

    [[scenario]]
    name = "crowd_air"              # a shipped scenario, or file = "path/system.ssp"
    baseline = "ch9_1"              # controller kind or FMU path (relative to the file);
                                    # default: the controller the scenario / system ships with
    rules = [ { metric = "E_pump_stroke", max_increase = 0.02 } ]   # replaces the defaults
    extra_rules = [ { signal = "load.v", abs_tol = 0.01 } ]         # added to them

Every number is validated (finite, >= 0) and every unknown key refused
(InputError, exit 2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.errors import InputError, read_toml

#: the rule set of the shipped matrix (and of `compare` without --matrix): what a
#: controller release must not make worse on any scenario
DEFAULT_RULES: tuple[dict, ...] = (
    {"metric": "E_pump_stroke", "max_increase": 0.02},
    {"metric": "stroke_time", "max_increase": 0.05},
    {"metric": "v_tracking_rms", "max_increase": 0.25, "max_increase_abs": 0.002},
    {"metric": "v_dip", "max_increase": 0.25, "max_increase_abs": 0.01},
    {"metric": "w_tip_peak", "max_increase": 0.10, "max_increase_abs": 0.001},
    {"metric": "t_cav", "max_increase": 0.25, "max_increase_abs": 0.05},
    {"metric": "mode_changes", "max_increase_abs": 2},
    {"metric": "fault_samples", "max_increase_abs": 0},
)

#: the shipped matrix: every single-actuator scenario against its own default controller
DEFAULT_MATRIX = Path(__file__).resolve().parent / "default_matrix.toml"

_METRIC_KEYS = {"metric", "max_increase", "max_increase_abs", "max", "min"}
_SIGNAL_KEYS = {"signal", "abs_tol", "rel_tol", "time_tol", "max_outside"}


def _number(where: str, key: str, value, *, integer: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{where}: {key} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v < 0:
        raise InputError(f"{where}: {key} must be finite and >= 0, got {value!r}")
    return v


@dataclass(frozen=True)
class Outcome:
    rule: str  #: short name, e.g. "E_pump_stroke <= +2 %"
    passed: bool
    candidate: float
    baseline: float
    limit: float
    margin: float  #: limit - candidate (>= 0 passes), in the metric's unit or share of samples
    detail: str = ""
    unit: str = ""


@dataclass(frozen=True)
class MetricRule:
    metric: str
    max_increase: float | None = None  #: relative to the baseline
    max_increase_abs: float | None = None  #: absolute, in the metric's unit
    max: float | None = None
    min: float | None = None

    @property
    def name(self) -> str:
        parts = []
        if self.max_increase is not None:
            parts.append(f"+{100 * self.max_increase:g} %")
        if self.max_increase_abs is not None:
            parts.append(f"+{self.max_increase_abs:g}")
        if self.max is not None:
            parts.append(f"<= {self.max:g}")
        if self.min is not None:
            parts.append(f">= {self.min:g}")
        return f"{self.metric} " + (" or ".join(parts) if parts else "")

    @property
    def needs_baseline(self) -> bool:
        return self.max_increase is not None or self.max_increase_abs is not None

    def check(self, cand: dict, base: dict | None) -> Outcome:
        c = _as_float(cand.get(self.metric))
        b = _as_float((base or {}).get(self.metric))
        unit = METRIC_UNITS.get(self.metric, "")
        upper, lower = math.inf, -math.inf
        if self.needs_baseline and math.isfinite(b):
            upper = max(b + abs(b) * self.max_increase if self.max_increase is not None else -math.inf,
                        b + self.max_increase_abs if self.max_increase_abs is not None else -math.inf)
        if self.max is not None:
            upper = min(upper, self.max)
        if self.min is not None:
            lower = self.min
        if upper == math.inf and lower == -math.inf:
            return Outcome(self.name, True, c, b, math.nan, math.nan, "baseline has no value: not checked", unit)
        limit = upper if upper < math.inf else lower
        if not math.isfinite(c):
            return Outcome(self.name, False, c, b, limit, math.nan,
                           "candidate has no value (e.g. did not complete the stroke)", unit)
        margin = min(upper - c, c - lower)
        return Outcome(self.name, margin >= 0, c, b, upper if c > upper or lower == -math.inf else lower,
                       margin, "", unit)


@dataclass(frozen=True)
class SignalRule:
    signal: str
    abs_tol: float = 0.0
    rel_tol: float = 0.0
    time_tol: float = 0.0
    max_outside: float = 0.0  #: allowed share of samples outside the funnel (0..1)

    @property
    def name(self) -> str:
        return (f"{self.signal} in funnel (abs {self.abs_tol:g}, rel {self.rel_tol:g}, "
                f"time {self.time_tol:g} s)")

    needs_baseline = True

    def check_signals(self, t_c, y_c, t_b, y_b) -> Outcome:
        share, first, worst_t, worst = funnel(t_b, y_b, t_c, y_c, self.abs_tol, self.rel_tol, self.time_tol)
        ok = share <= self.max_outside
        detail = "" if share == 0 else (f"{100 * share:.2f} % of samples outside; first at t = {first:.4g} s, "
                                        f"largest excess {worst:.4g} at t = {worst_t:.4g} s")
        return Outcome(self.name, ok, share, 0.0, self.max_outside, self.max_outside - share, detail, "share")


#: units of the metrics (for the reports)
METRIC_UNITS = {
    "E_pump_stroke": "J", "E_pump": "J", "E_throttle_stroke": "J", "E_throttle": "J", "stroke_time": "s",
    "v_tracking_rms": "m/s", "v_dip": "m/s", "v_peak": "m/s", "w_tip_peak": "m", "t_cav": "s",
    "mode_changes": "", "fault_samples": "", "x_end": "m", "P_pump_peak": "W",
}


def _as_float(v) -> float:
    if v is None:
        return math.nan
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def funnel(t_ref, y_ref, t, y, abs_tol: float, rel_tol: float, time_tol: float):
    """Share of (t, y) samples outside the funnel around (t_ref, y_ref), the time of the first
    one, and the time and size of the largest excess.  The candidate's samples beyond the
    reference's time span are outside."""
    t_ref, y_ref, t, y = (np.asarray(a, float) for a in (t_ref, y_ref, t, y))
    if len(t) == 0 or len(t_ref) == 0:
        return 1.0, math.nan, math.nan, math.inf
    # band around the reference: running min/max over +-time_tol (on the reference's samples)
    lo_ref, hi_ref = y_ref.copy(), y_ref.copy()
    if time_tol > 0:
        i0 = np.searchsorted(t_ref, t_ref - time_tol, side="left")
        i1 = np.searchsorted(t_ref, t_ref + time_tol, side="right")
        for k in range(len(t_ref)):  # O(n * window); windows are short
            seg = y_ref[i0[k]:i1[k]]
            lo_ref[k], hi_ref[k] = seg.min(), seg.max()
    lo = np.interp(t, t_ref, lo_ref)
    hi = np.interp(t, t_ref, hi_ref)
    mag = np.maximum(np.abs(lo), np.abs(hi))
    tol = np.maximum(abs_tol, rel_tol * mag)
    excess = np.maximum(lo - tol - y, y - hi - tol)
    excess[(t < t_ref[0] - 1e-12) | (t > t_ref[-1] + 1e-12)] = np.inf
    excess[~np.isfinite(y)] = np.inf
    out = excess > 0
    if not out.any():
        return 0.0, math.nan, math.nan, 0.0
    k = int(np.argmax(excess))
    return float(out.mean()), float(t[np.nonzero(out)[0][0]]), float(t[k]), float(excess[k])


def make_rule(spec: dict, where: str = "rule"):
    if not isinstance(spec, dict):
        raise InputError(f"{where}: a rule is a table, got {spec!r}")
    if "metric" in spec:
        unknown = set(spec) - _METRIC_KEYS
        if unknown:
            raise InputError(f"{where}: unknown key(s) {sorted(unknown)} of a metric rule; known: {sorted(_METRIC_KEYS)}")
        if not isinstance(spec["metric"], str) or not spec["metric"]:
            raise InputError(f"{where}: metric must be a name, got {spec['metric']!r}")
        kw = {k: _number(where, k, spec[k]) for k in ("max_increase", "max_increase_abs", "max", "min") if k in spec}
        if not kw:
            raise InputError(f"{where}: rule on {spec['metric']!r} needs max_increase, max_increase_abs, max or min")
        return MetricRule(spec["metric"], **kw)
    if "signal" in spec:
        unknown = set(spec) - _SIGNAL_KEYS
        if unknown:
            raise InputError(f"{where}: unknown key(s) {sorted(unknown)} of a signal rule; known: {sorted(_SIGNAL_KEYS)}")
        if not isinstance(spec["signal"], str) or "." not in spec["signal"]:
            raise InputError(f"{where}: signal must be 'instance.variable', got {spec['signal']!r}")
        kw = {k: _number(where, k, spec[k]) for k in ("abs_tol", "rel_tol", "time_tol", "max_outside") if k in spec}
        if kw.get("max_outside", 0.0) > 1.0:
            raise InputError(f"{where}: max_outside is a share of samples in [0, 1], got {kw['max_outside']!r}")
        return SignalRule(spec["signal"], **kw)
    raise InputError(f"{where}: a rule needs 'metric' or 'signal', got keys {sorted(spec)}")


def make_rules(specs, where: str) -> tuple:
    if specs == "default":
        specs = DEFAULT_RULES
    if not isinstance(specs, (list, tuple)):
        raise InputError(f"{where}: rules must be \"default\" or a list of rule tables, got {specs!r}")
    return tuple(make_rule(s, f"{where} rule {i + 1}") for i, s in enumerate(specs))


# ----------------------------------------------------------------------------- matrix
@dataclass(frozen=True)
class Entry:
    """One scenario of a matrix: what runs, against which baseline, by which rules."""

    name: str  #: label in the reports
    source: str  #: scenario name or path to an .ssp/.ssd
    baseline: str | None  #: controller kind or FMU path; None: the one the scenario / system ships with
    rules: tuple
    stop_time: float | None = None
    params: dict = field(default_factory=dict)  #: candidate controller parameters


@dataclass(frozen=True)
class Matrix:
    entries: tuple[Entry, ...]
    timeout: float = 600.0
    path: str = ""


_ENTRY_KEYS = {"name", "file", "baseline", "rules", "extra_rules", "stop_time", "label", "params"}
_DEFAULT_KEYS = {"rules", "stop_time", "timeout"}


def load_matrix(path: Path | str) -> Matrix:
    """Read and validate a matrix file (``default``: the shipped one)."""
    path = DEFAULT_MATRIX if str(path) == "default" else Path(path)
    return matrix_from_dict(read_toml(path, "matrix file"), path)


def matrix_from_dict(data: dict, path: Path | None = None) -> Matrix:
    where = f"matrix {str(path)!r}" if path else "matrix"
    unknown = set(data) - {"defaults", "scenario"}
    if unknown:
        raise InputError(f"{where}: unknown section(s) {sorted(unknown)}; known: defaults, scenario")
    d = data.get("defaults", {})
    if set(d) - _DEFAULT_KEYS:
        raise InputError(f"{where}: unknown key(s) {sorted(set(d) - _DEFAULT_KEYS)} in [defaults]")
    rules = make_rules(d.get("rules", "default"), f"{where} [defaults]")
    timeout = _number(where, "timeout", d.get("timeout", 600.0))
    if timeout == 0:
        raise InputError(f"{where}: timeout must be > 0")
    stop = d.get("stop_time")
    entries = []
    scen = data.get("scenario", [])
    if not isinstance(scen, list) or not scen:
        raise InputError(f"{where}: needs at least one [[scenario]]")
    base_dir = path.parent if path else Path(".")
    for i, e in enumerate(scen):
        w = f"{where} scenario {i + 1}"
        if not isinstance(e, dict):
            raise InputError(f"{w}: must be a table")
        if set(e) - _ENTRY_KEYS:
            raise InputError(f"{w}: unknown key(s) {sorted(set(e) - _ENTRY_KEYS)}; known: {sorted(_ENTRY_KEYS)}")
        if ("name" in e) == ("file" in e):
            raise InputError(f"{w}: give either name (a shipped scenario) or file (an .ssp/.ssd)")
        source = e["name"] if "name" in e else str((base_dir / e["file"]).resolve())
        if "name" in e:
            from cosim.scenarios import SCENARIOS

            if e["name"] not in SCENARIOS:
                raise InputError(f"{w}: unknown scenario {e['name']!r}; known: {sorted(SCENARIOS)}")
        r = make_rules(e["rules"], w) if "rules" in e else rules
        r = r + make_rules(e.get("extra_rules", []), w)
        st = e.get("stop_time", stop)
        if st is not None:
            st = _number(w, "stop_time", st)
            if st == 0:
                raise InputError(f"{w}: stop_time must be > 0")
        baseline = e.get("baseline")
        if baseline is not None and str(baseline).endswith(".fmu"):
            baseline = str((base_dir / baseline).resolve())
        params = e.get("params", {})
        if not isinstance(params, dict):
            raise InputError(f"{w}: params must be a table")
        entries.append(Entry(e.get("label", e.get("name") or Path(e["file"]).stem), source, baseline, r, st,
                             dict(params)))
    labels = [x.name for x in entries]
    if len(set(labels)) != len(labels):
        raise InputError(f"{where}: scenario labels must be unique, got {labels} (use label = ...)")
    return Matrix(tuple(entries), timeout, str(path or ""))
