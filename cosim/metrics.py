"""Scalar metrics of a run: signal statistics only (no physics lives here).

Energies come from the Actuator FMU's own cumulative outputs (E_pump,
E_throttle), so the master never re-integrates hydraulic power.
"""
from __future__ import annotations

import math

import numpy as np

#: fraction of the stroke at which a stroke counts as done: the one definition of "stroke time"
#: (metrics, the compare gate, the experiments).  98 %: the piston is still in the free stroke,
#: before the end cushion that brakes the last percent (thesis 6.4.2 measures to the end cap).
STROKE_END = 0.98


#: the unit of every metric (SI; "1" for counts and ratios): the one place that says it.  A name
#: "function.metric" (cosim.multi: "ext.E_pump", "pump.E_relief") takes the unit of its last part.
#: tests/test_results_provenance.py fails for a metric that any of the project's metric
#: functions computes and this table does not know.
UNITS: dict[str, str] = {
    # actuator_metrics (below)
    "t_end": "s", "x_end": "m", "stroke_time": "s",
    "E_pump": "J", "E_throttle": "J", "E_pump_stroke": "J", "E_throttle_stroke": "J", "E_pump_per_m": "J/m",
    "t_cav": "s", "P_pump_peak": "W",
    "p_a_max": "Pa", "p_a_min": "Pa", "p_b_max": "Pa", "p_b_min": "Pa", "p_s_max": "Pa", "p_s_min": "Pa",
    "v_peak": "m/s", "v_tracking_rms": "m/s", "v_dip": "m/s", "w_tip_peak": "m", "t_over_rated": "s",
    "mode_changes": "1", "mode_end": "1", "fault_samples": "1",
    # bond_metrics (below): the energy the actuator-load coupling created
    "coupling_energy": "J", "coupling_energy_rel": "1",
    # cosim.multi.metrics (the pump station of two functions)
    "E_prv": "J", "E_relief": "J", "E_compression": "J", "E_p_sys_Q_total": "J", "E_rel_diff": "1",
    "p_sys_max": "Pa", "Q_total_max": "m^3/s",
}


def unit_of(name: str) -> str | None:
    """The unit of metric ``name`` (:data:`UNITS`, "function.metric" by its last part); None if unknown."""
    return UNITS.get(name, UNITS.get(name.rsplit(".", 1)[-1]))


def first_crossing(t: np.ndarray, y: np.ndarray, level: float, rising: bool = True) -> float:
    """Time at which ``y`` first reaches ``level`` (linear interpolation); NaN if never."""
    y = np.asarray(y, float)
    hit = np.nonzero(y >= level if rising else y <= level)[0]
    if len(hit) == 0:
        return math.nan
    i = int(hit[0])
    if i == 0:
        return float(t[0])
    y0, y1 = y[i - 1], y[i]
    f = 0.0 if y1 == y0 else (level - y0) / (y1 - y0)
    return float(t[i - 1] + f * (t[i] - t[i - 1]))


def count_changes(signal: np.ndarray) -> int:
    s = np.asarray(signal)
    return int(np.count_nonzero(s[1:] != s[:-1])) if len(s) > 1 else 0


def rms(x: np.ndarray) -> float:
    x = np.asarray(x, float)
    return float(np.sqrt(np.mean(x * x))) if len(x) else math.nan


def tracking_error(v: np.ndarray, v_cmd: np.ndarray, threshold: float = 1e-4) -> float:
    """RMS of v - v_cmd where the command is non-zero."""
    v, v_cmd = np.asarray(v, float), np.asarray(v_cmd, float)
    m = np.abs(v_cmd) > threshold
    return rms(v[m] - v_cmd[m]) if np.any(m) else math.nan


def velocity_dip(t: np.ndarray, v: np.ndarray, v_cmd: np.ndarray, t_stop: float = math.nan,
                 reached: float = 0.9) -> float:
    """Largest shortfall of the velocity below the command [m/s], in the command's direction.

    Counted from the first time |v| reaches ``reached`` x |v_cmd| (the start-up is not a dip)
    until ``t_stop`` (the stroke end; the whole record when NaN), where the command is non-zero.
    0 when the velocity never falls short; NaN when it never reaches the command.
    """
    t, v, vc = np.asarray(t, float), np.asarray(v, float), np.asarray(v_cmd, float)
    on = np.abs(vc) > 1e-4
    if math.isfinite(t_stop):
        on &= t <= t_stop
    hit = np.nonzero(on & (np.abs(v) >= reached * np.abs(vc)))[0]
    if len(hit) == 0:
        return math.nan
    sel = on.copy()
    sel[:hit[0]] = False
    short = np.sign(vc[sel]) * (vc[sel] - v[sel])
    return float(max(0.0, np.max(short))) if short.size else 0.0


def actuator_metrics(res, *, actuator: str = "actuator", load: str = "load",
                     controller: str = "controller", duty: str = "duty",
                     stroke: float | None = None) -> dict[str, float]:
    """Standard metrics of a stroke: time to 98 % of the stroke, energies, tracking, switches."""
    t = res.time
    d = res.data
    m: dict[str, float] = {"t_end": float(t[-1])}
    x = d.get(f"{load}.x")
    if x is not None:
        m["x_end"] = float(x[-1])
        if stroke is not None:
            # the stroke the duty cycle commands: extension (to STROKE_END of the stroke) or,
            # when the command is mostly negative, retraction (to 1 - STROKE_END)
            vc = d.get(f"{duty}.v_cmd")
            retract = vc is not None and len(t) > 1 and float(np.sum(np.asarray(vc)[1:] * np.diff(t))) < 0
            m["stroke_time"] = (first_crossing(t, x, (1.0 - STROKE_END) * stroke, rising=False) if retract
                                else first_crossing(t, x, STROKE_END * stroke))
    for name in ("E_pump", "E_throttle", "t_cav"):
        key = f"{actuator}.{name}"
        if key in d:
            m[name] = float(d[key][-1])
    if f"{actuator}.P_pump" in d:
        m["P_pump_peak"] = float(np.max(d[f"{actuator}.P_pump"]))
    for p in ("p_a", "p_b", "p_s"):
        key = f"{actuator}.{p}"
        if key in d:
            m[f"{p}_max"] = float(np.max(d[key]))
            m[f"{p}_min"] = float(np.min(d[key]))
    v = d.get(f"{load}.v")
    vc = d.get(f"{duty}.v_cmd")
    if v is not None:
        m["v_peak"] = float(np.max(np.abs(v)))
        if vc is not None:
            # while the stroke lasts (the piston standing at the end stop is not a tracking error)
            st = m.get("stroke_time", math.nan)
            upto = t <= st if math.isfinite(st) else np.ones_like(t, dtype=bool)
            m["v_tracking_rms"] = tracking_error(v[upto], vc[upto])
    if v is not None and vc is not None:
        m["v_dip"] = velocity_dip(t, v, vc, m.get("stroke_time", math.nan))
    w = d.get(f"{load}.w_tip")
    if w is not None and len(w):
        # largest change of the tip deflection from its start (a hold start is statically deflected)
        m["w_tip_peak"] = float(np.max(np.abs(np.asarray(w, float) - float(w[0]))))
    over = d.get(f"{actuator}.over_rated")
    if over is not None and len(t) > 1:
        # time above the cylinder's rated pressure (the flag holds over the step that follows a sample)
        on = np.asarray(over)[:-1] != 0
        m["t_over_rated"] = float(np.sum(np.diff(t)[on]))
    mode = d.get(f"{controller}.mode")
    if mode is not None:
        m["mode_changes"] = count_changes(mode)
        m["mode_end"] = float(mode[-1])
    fault = d.get(f"{controller}.fault")
    if fault is not None:
        m["fault_samples"] = int(np.count_nonzero(fault))
    st = m.get("stroke_time", math.nan)
    if math.isfinite(st):
        # energy spent until the stroke is done (what follows, e.g. holding at the stop, is excluded)
        for name in ("E_pump", "E_throttle"):
            key = f"{actuator}.{name}"
            if key in d:
                m[f"{name}_stroke"] = float(np.interp(st, t, d[key]))
    if "E_pump" in m and "stroke_time" in m and math.isfinite(m["stroke_time"]) and x is not None:
        # energy per metre of stroke: compares controllers that reach different positions
        m["E_pump_per_m"] = m["E_pump"] / max(abs(float(x[-1]) - float(x[0])), 1e-9)
    return m


def bond_metrics(bonds) -> dict:
    """The run's coupling-energy metrics from :attr:`cosim.results.RunResult.bonds`
    (cosim.observers.PowerBondGuard): ``coupling_energy`` [J], the energy the coupling created
    by the end of the run (> 0: the receiving end, the load, got more than the delivering end gave),
    and ``coupling_energy_rel``, its magnitude over the work through the bond.
    One bond: these names; several: "a.coupling_energy" per bond, a its first instance."""
    bonds = list(bonds or ())
    out: dict = {}
    for b in bonds:
        pre = "" if len(bonds) == 1 else b["between"].split("/", 1)[0] + "."
        out[pre + "coupling_energy"] = float(b["residual"])
        out[pre + "coupling_energy_rel"] = abs(float(b["residual"])) / b["work"] if b["work"] > 0.0 else 0.0
    return out
