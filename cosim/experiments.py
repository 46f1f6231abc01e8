"""Thesis experiments run through the co-simulation: Table 6.1 and the boom switch (7.7.2).

    python -m cosim table61 --out results/table61 [--fmu-dir build/fmu] [--calibrate]
    python -m cosim boom --out results/boom [--fmu-dir build/fmu]

No physics here: the experiments set up systems of the project's FMUs (duty
cycle, controller, Actuator, RigidMass / FlexibleBeam), run them with
:func:`cosim.master.simulate` and compute signal statistics of the recorded
outputs.  Energies are the Actuator FMU's cumulative ``E_pump`` output.

Table 6.1 (thesis 6.4.2, "Experimental Results"): telehandler extender, boom
horizontal, fully retracted, then the maximum speed command for the full
2350 mm stroke; "transition into High Side Regeneration Extension mode
happening after three quarters of the stroke is performed in PE, then ... at
half stroke, then at quarter the stroke, and finally the whole stroke is
performed in HSRE".  So "switching at 3/4 stroke" is PE for x < 0.75 stroke,
HSRE after: controller kind ``position_switch`` with ``switch_fraction`` 0.75
(models.control.policies.PositionPolicy: HSRE once x >= fraction * stroke);
"all HSRE" is ``switch_fraction = 0`` (HSRE from the first sample), "all PE"
the kind ``pe``.

Stroke time: from the start of the command (t = 0) until the piston first
reaches :data:`STROKE_END` of the stroke (the record of the thesis ends at the
end cap; the last 1 % is where the piston meets the cushion).  Energy: pump
energy ``E_pump`` at that instant.

The unknown extender parameters (Table 5.1 lost them) can be calibrated to the
five measured rows with :func:`calibrate_extender`, which runs the plain
models (``models.hydraulics.FourValveActuator`` with mechanics plus
``models.control.make_controller``, the same code the FMUs wrap) for speed;
the reported table always comes from the co-simulation.
"""
from __future__ import annotations

import csv
import dataclasses
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.master import RunResult, simulate
from cosim.metrics import STROKE_END as _STROKE_END, first_crossing
from cosim.scenarios import DEFAULT_FMU_DIR, SCENARIOS, build_system, default_record
from cosim.system import System

__all__ = ["TABLE_6_1", "Table61Row", "STROKE_END", "table_6_1", "extender_system", "stroke_stats",
           "plain_stroke", "calibrate_extender", "boom_switch", "boom_systems", "write_table61", "write_boom",
           "table61_markdown", "boom_markdown", "stale_machine"]

#: fraction of the stroke at which a stroke counts as done (the one definition, cosim.metrics)
STROKE_END = _STROKE_END
EXTENDER = "telehandler_extender"
BOOM = "telehandler_boom"


@dataclass(frozen=True)
class Table61Row:
    label: str
    kind: str  #: controller kind
    params: dict
    t_thesis: float  #: measured stroke time [s]
    E_thesis: float  #: measured energy [J]
    note: str = ""


#: Table 6.1 of the thesis (6.4.2), measured on the telehandler.
TABLE_6_1: tuple[Table61Row, ...] = (
    Table61Row("all PE", "pe", {}, 6.6, 46.2e3,
               "energy lost in the extraction; 66.7 kJ x (1 - 0.307) from the text's 30.7 % saving"),
    Table61Row("HSRE from 3/4 stroke", "position_switch", {"switch_fraction": 0.75}, 5.9, 49.8e3),
    Table61Row("HSRE from 1/2 stroke", "position_switch", {"switch_fraction": 0.5}, 5.6, 57.77e3),
    Table61Row("HSRE from 1/4 stroke", "position_switch", {"switch_fraction": 0.25}, 4.7, 65.1e3),
    Table61Row("all HSRE", "position_switch", {"switch_fraction": 0.0}, 4.1, 66.7e3),
)


def _machine(machine):
    from models.machines import Machine, load_machine

    return machine if isinstance(machine, Machine) else load_machine(machine)


def _duty_table(v_cmd: float, F_ext: float, t_ramp: float = 0.1, t_start: float = 0.0) -> str:
    rows = [(0.0, 0.0)]
    if t_start > 0.0:
        rows.append((t_start, 0.0))
    rows += [(t_start + t_ramp, v_cmd), (t_start + 1000.0, v_cmd)]
    return "; ".join(f"{t:.6g} {v:.6g} {F_ext:.10g}" for t, v in rows)


def extender_system(row: Table61Row, fmu_dir: Path | str = DEFAULT_FMU_DIR, *, machine: str = EXTENDER,
                    stop_time: float = 8.0, v_cmd: float | None = None) -> System:
    """The co-simulation system of one Table 6.1 row.

    The duty cycle commands the machine's maximum speed (control.v_max, the
    HSRE limit) after a 0.1 s ramp; its F_ext column carries the machine
    file's [load] F_ext (force opposing extension).
    """
    m = _machine(machine)
    v = m.control.v_max if v_cmd is None else float(v_cmd)
    base = SCENARIOS["extender_full"]
    sc = dataclasses.replace(base, machine=str(machine), table=_duty_table(v, m.load.F_ext),
                             stop_time=float(stop_time), controller=row.kind, controller_params={})
    return build_system(sc, row.kind, Path(fmu_dir), dict(row.params))


def stroke_stats(t, x, E, stroke: float, end: float = STROKE_END) -> dict:
    """Stroke time (first crossing of ``end * stroke``) and energy at that time (signal statistics)."""
    ts = first_crossing(np.asarray(t), np.asarray(x), end * stroke)
    Es = float(np.interp(ts, t, E)) if math.isfinite(ts) else math.nan
    return {"stroke_time": ts, "energy": Es}


def stale_machine(fmu_dir: Path, machine: str) -> str | None:
    """A warning if the Actuator FMU carries a machine file other than the repository's."""
    repo = Path(__file__).resolve().parent.parent / "models" / "machines" / f"{machine}.toml"
    fmu = Path(fmu_dir) / "Actuator.fmu"
    if not repo.is_file() or not fmu.is_file():
        return None
    try:
        with zipfile.ZipFile(fmu) as z:
            inside = z.read(f"resources/models/machines/{machine}.toml")
    except (KeyError, zipfile.BadZipFile):
        return None
    if inside != repo.read_bytes():
        return (f"warning: {fmu} carries a {machine}.toml that differs from {repo}; rebuild the FMUs "
                f"(python build_fmu.py --out {fmu_dir}) to run with the repository's values")
    return None


def table_6_1(fmu_dir: Path | str = DEFAULT_FMU_DIR, rows: tuple[Table61Row, ...] = TABLE_6_1, *,
              machine: str = EXTENDER, stop_time: float = 8.0, keep_runs: bool = False) -> list[dict]:
    """Run the Table 6.1 rows through the co-simulation; one dict per row.

    Keys: label, kind, params, t_thesis, E_thesis, stroke_time [s], energy [J],
    dt_rel, dE_rel (relative residuals sim/thesis - 1), mode_changes, wall_time;
    with ``keep_runs`` also ``run`` (the RunResult).  Raises MissingFMUError
    when an FMU is missing and CoSimError when a run fails.
    """
    m = _machine(machine)
    out = []
    for row in rows:
        system = extender_system(row, fmu_dir, machine=machine, stop_time=stop_time)
        rec = ["duty.v_cmd", "controller.mode", "controller.fault", "actuator.p_a", "actuator.p_b",
               "actuator.p_s", "actuator.E_pump", "actuator.Q_s", "load.x", "load.v"]
        res = simulate(system, rec, progress=False)
        st = stroke_stats(res.time, res["load.x"], res["actuator.E_pump"], m.cylinder.stroke)
        mode = res["controller.mode"]
        d = {"label": row.label, "kind": row.kind, "params": dict(row.params), "t_thesis": row.t_thesis,
             "E_thesis": row.E_thesis, **st,
             "dt_rel": st["stroke_time"] / row.t_thesis - 1.0, "dE_rel": st["energy"] / row.E_thesis - 1.0,
             "mode_changes": int(np.count_nonzero(mode[1:] != mode[:-1])),
             "fault_samples": int(np.count_nonzero(res["controller.fault"])), "wall_time": res.wall_time}
        if keep_runs:
            d["run"] = res
        out.append(d)
    return out


# ---------------------------------------------------------------- calibration (plain models)
def plain_stroke(machine, row: Table61Row, *, t_end: float = 8.0, v_cmd: float | None = None,
                 dt: float = 0.01) -> dict:
    """Stroke time and pump energy of one row with the plain models (no FMUs).

    The controller (``make_controller``, 10 ms samples) and the actuator with
    rigid-load mechanics (``FourValveActuator(mechanics=True)``) are stepped
    sample by sample, as the co-simulation's controller FMU holds its output
    between samples; used by :func:`calibrate_extender` for speed.
    """
    from models.control import make_controller
    from models.control.loop import closed_loop
    from models.hydraulics.actuator import FourValveActuator

    m = _machine(machine)
    v = m.control.v_max if v_cmd is None else float(v_cmd)
    act = FourValveActuator(m, mechanics=True, x0=0.0)
    ctrl = make_controller(row.kind, m, sample_time=dt, **row.params)
    stroke = m.cylinder.stroke
    ts, xs, Es = [0.0], [act.outputs()["x"]], [0.0]
    for k, _, o in closed_loop(ctrl, act, v, dt, int(round(t_end / dt))):
        ts.append((k + 1) * dt)
        xs.append(o["x"])
        Es.append(o["E_pump"])
        if o["x"] >= STROKE_END * stroke:
            break
    return stroke_stats(np.array(ts), np.array(xs), np.array(Es), stroke)


def _with(machine, C: float | None = None, F_ext: float | None = None, mass: float | None = None):
    m = _machine(machine)
    fr, ld = m.friction, m.load
    if C is not None:
        fr = dataclasses.replace(fr, C=float(C))
    if F_ext is not None or mass is not None:
        ld = dataclasses.replace(ld, F_ext=float(ld.F_ext if F_ext is None else F_ext),
                                 mass=float(ld.mass if mass is None else mass))
    return dataclasses.replace(m, friction=fr, load=ld)


def calibrate_extender(machine=EXTENDER, rows: tuple[Table61Row, ...] = TABLE_6_1,
                       x0: tuple[float, float] = (20.0e3, 5.0e3), time_weight: float = 1.0) -> dict:
    """Least-squares fit of the extender's viscous friction C [N s/m] and the
    structural friction force F_s [N] (machine [load] F_ext: a constant force
    opposing the extension stroke) to the stroke times and energies of Table 6.1.

    Residuals: relative (sim/thesis - 1) for the five energies and, weighted by
    ``time_weight``, the five stroke times.  Mass stays at the machine file's
    value (the stroke times are pump-flow limited; the acceleration takes
    < 0.1 s with any plausible mass).  Returns the fitted values, per-row
    plain-model results and the residuals.
    """
    from scipy.optimize import least_squares

    m0 = _machine(machine)

    def sims(p):
        mm = _with(m0, C=p[0] * 1e4, F_ext=p[1] * 1e4)
        return [plain_stroke(mm, r) for r in rows]

    def resid(p):
        s = sims(p)
        rE = [si["energy"] / r.E_thesis - 1.0 for si, r in zip(s, rows)]
        rt = [time_weight * (si["stroke_time"] / r.t_thesis - 1.0) for si, r in zip(s, rows)]
        return np.array(rE + rt)

    sol = least_squares(resid, np.array(x0) / 1e4, bounds=([0.0, 0.0], [20.0, 10.0]), diff_step=0.02,
                        xtol=1e-6, ftol=1e-6)
    s = sims(sol.x)
    return {"C": float(sol.x[0] * 1e4), "F_ext": float(sol.x[1] * 1e4), "mass": m0.load.mass,
            "cost": float(sol.cost), "nfev": int(sol.nfev),
            "rows": [{"label": r.label, "stroke_time": si["stroke_time"], "energy": si["energy"],
                      "dt_rel": si["stroke_time"] / r.t_thesis - 1.0, "dE_rel": si["energy"] / r.E_thesis - 1.0}
                     for r, si in zip(rows, s)]}


# ---------------------------------------------------------------- boom (7.7.2)
def _band_rms(t, y, t0: float, t1: float, f_lo: float) -> float:
    """RMS of the content of y above ``f_lo`` [Hz] over [t0, t1] (signal statistic).

    Hann-windowed FFT of the linearly detrended window, Parseval with the
    window's mean square 3/8; the Hann window keeps the leakage of a slow
    component below f_lo small.
    """
    m = (t >= t0) & (t <= t1)
    tw, yw = t[m], y[m]
    if tw.size < 16:
        return math.nan
    yw = yw - np.polyval(np.polyfit(tw - tw[0], yw, 1), tw - tw[0])
    hw = np.hanning(yw.size)
    X = np.fft.rfft(yw * hw)
    f = np.fft.rfftfreq(yw.size, float(np.mean(np.diff(tw))))
    k = f > f_lo
    mean_square = 2.0 * np.sum(np.abs(X[k]) ** 2) / yw.size**2 / 0.375
    return float(math.sqrt(mean_square))


def _p2p_settling(t, y, t_event: float, period: float, ref: float, factor: float = 1.5) -> float:
    """Time after t_event until the peak-to-peak of y over a sliding window of
    ``period`` stays at or below ``factor`` x ``ref`` (inf: not within the record)."""
    dt = float(np.mean(np.diff(t)))
    n = max(2, int(round(period / dt)))
    i0 = int(np.searchsorted(t, t_event))
    starts = np.arange(i0, len(t) - n, max(1, n // 100))
    if starts.size == 0:
        return math.inf
    p2p = np.array([np.ptp(y[i:i + n]) for i in starts])
    above = np.nonzero(p2p > factor * ref)[0]
    if above.size == 0:
        return 0.0
    if above[-1] == starts.size - 1:
        return math.inf
    return float(t[starts[above[-1] + 1]] - t_event)


def boom_systems(fmu_dir: Path | str = DEFAULT_FMU_DIR, *, machine: str = BOOM, switch_x: float = 0.4,
                 x0: float = 0.1, t_rest: float = 0.5, t_move: float = 4.5, v_cmd: float = 0.3) -> dict[str, System]:
    """The boom_switch scenario with the abrupt position switch and with PHSRE.

    The boom starts at rest in static hold at ``x0`` (scenario boom_switch:
    FlexibleBeam ``hold`` = true, its ``F_hold`` bound to the Actuator's
    ``F_hold``: beam statically deflected, chamber pressure carrying it,
    valves closed), stays there for ``t_rest`` (a check that nothing rings
    before the command), then the duty cycle ramps to ``v_cmd`` in 0.1 s.
    Abrupt: PE, HSRE once x >= ``switch_x`` (kind position_switch with
    switch_fraction = switch_x / stroke).  PHSRE: the CVM controller (kind phsre).
    """
    m = _machine(machine)
    base = SCENARIOS["boom_switch"]
    table = "; ".join(f"{t:.6g} {v:.6g} 0 0" for t, v in
                      ((0.0, 0.0), (t_rest, 0.0), (t_rest + 0.1, v_cmd), (t_rest + 1000.0, v_cmd)))
    sc = dataclasses.replace(base, machine=machine, table=table, stop_time=t_rest + t_move,
                             controller_params={}, actuator_params={**base.actuator_params, "x0": float(x0)},
                             load_params={**base.load_params, "x0": float(x0), "hold": True})
    frac = switch_x / m.cylinder.stroke
    return {"abrupt": build_system(sc, "position_switch", Path(fmu_dir), {"switch_fraction": frac}),
            "phsre": build_system(sc, "phsre", Path(fmu_dir), {})}


def boom_switch(fmu_dir: Path | str = DEFAULT_FMU_DIR, *, machine: str = BOOM, switch_x: float = 0.4,
                x0: float = 0.1, t_rest: float = 0.5, t_move: float = 4.5, window: float = 1.0,
                flex_band: float = 3.5, keep_runs: bool = False) -> list[dict]:
    """Run the boom with both controllers; metrics after the piston passes ``switch_x``.

    Event time t_sw: the first time x >= switch_x (the abrupt run's switch;
    for PHSRE the same position).  Metrics (signal statistics of
    models.beam.metrics):

    * ``v_dip`` / ``omega_dip``: velocity dip of the piston velocity and of the
      boom's angular velocity over [t_sw, t_sw + window] against the mean over
      the 0.2 s before the event;
    * tip oscillation over [t_sw, t_sw + window]: ``w_tip_osc_p2p`` (peak to
      peak), ``w_tip_osc_peak`` (largest deviation from the mean over the 0.2 s
      before the event), ``w_tip_osc_rms`` (RMS about that mean); the same
      over the ``window`` before the event (``..._before``, from the start of
      the command at the earliest) and ``w_tip_osc_growth`` = peak after / before;
    * ``w_tip_flex_rms`` (and ``_before``): RMS of the tip deflection's content
      above ``flex_band`` Hz (the flexural band, 3.5 Hz: with a 1 s Hann window the
      1 Hz component leaks up to 2 Hz only; the first flexural mode of the
      telehandler boom is at 4.5 Hz, the boom bouncing on the oil column at
      about 1 Hz), Hann-windowed FFT over the same windows;
    * ``w_tip_settling``: time after the event until the peak-to-peak of the tip
      deflection over a sliding ``window`` (about one period of the 1 Hz
      mode) stays within 1.5 x its value before the event (inf: not within the run);
    * ``w_tip_rest_change``: largest tip deflection change while at rest
      before the command (the hold start: ~0);
    * ``w_tip_peak_motion``: largest |tip deflection| from the command on.
    """
    from models.beam import metrics as bm

    systems = boom_systems(fmu_dir, machine=machine, switch_x=switch_x, x0=x0, t_rest=t_rest, t_move=t_move)
    out = []
    for name, system in systems.items():
        rec = default_record(SCENARIOS["boom_switch"]) + ["load.F_hold"]
        res = simulate(system, rec, progress=False)
        t, x, v = res.time, res["load.x"], res["load.v"]
        w, om = res["load.w_tip"], res["load.omega"]
        t_sw = first_crossing(t, x, switch_x)
        rest = t <= t_rest
        d = {"controller": name, "t_switch": t_sw, "wall_time": res.wall_time,
             "mode_changes": int(np.count_nonzero(res["controller.mode"][1:] != res["controller.mode"][:-1])),
             "modes": sorted({int(k) for k in res["controller.mode"]}),
             "fault_samples": int(np.count_nonzero(res["controller.fault"])),
             "F_hold": float(res["load.F_hold"][0]), "w_tip_0": float(w[0]),
             "w_tip_rest_change": float(np.abs(w[rest] - w[0]).max()),
             "x_rest_drift": float(np.abs(x[rest] - x[0]).max()),
             "w_tip_peak_motion": bm.peak(t, w, t_rest)}
        if math.isfinite(t_sw):
            t1 = min(t_sw + window, float(t[-1]))
            vd = bm.velocity_dip(t, v, t_sw, t1, pre_window=0.2)
            od = bm.velocity_dip(t, om, t_sw, t1, pre_window=0.2)
            pre = (t >= t_sw - 0.2) & (t <= t_sw)
            w0 = float(np.mean(w[pre]))
            after = (t >= t_sw) & (t <= t1)
            before = (t >= max(t_sw - window, t_rest)) & (t <= t_sw)
            p2p_before = float(np.ptp(w[before]))
            d.update({"v_pre": vd["v_pre"], "v_dip": vd["dip"], "v_dip_rel": vd["relative"],
                      "omega_pre": od["v_pre"], "omega_dip": od["dip"], "omega_dip_rel": od["relative"],
                      "w_tip_osc_peak": bm.peak(t, w, t_sw, t1, baseline=w0),
                      "w_tip_osc_p2p": float(np.ptp(w[after])),
                      "w_tip_osc_p2p_before": p2p_before,
                      "w_tip_osc_rms": bm.rms(t, w, t_sw, t1, baseline=w0),
                      "w_tip_osc_peak_before": bm.peak(t, w, max(t_sw - window, t_rest), t_sw, baseline=w0),
                      "w_tip_flex_rms": _band_rms(t, w, t_sw, t1, flex_band),
                      "w_tip_flex_rms_before": _band_rms(t, w, max(t_sw - window, t_rest), t_sw, flex_band),
                      "w_tip_settling": _p2p_settling(t, w, t_sw, window, p2p_before)})
            d["w_tip_osc_growth"] = d["w_tip_osc_peak"] / max(d["w_tip_osc_peak_before"], 1e-12)
        if keep_runs:
            d["run"] = res
        out.append(d)
    return out


# ---------------------------------------------------------------- output
def _fmt(v, spec=".3f"):
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def table61_markdown(rows: list[dict]) -> str:
    lines = ["| row | thesis time [s] | sim time [s] | residual | thesis energy [kJ] | sim energy [kJ] | "
             "residual |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['label']} | {r['t_thesis']:.1f} | {_fmt(r['stroke_time'], '.2f')} | "
                     f"{_fmt(100 * r['dt_rel'], '+.1f')} % | {r['E_thesis'] / 1e3:.2f} | "
                     f"{_fmt(r['energy'] / 1e3, '.2f')} | {_fmt(100 * r['dE_rel'], '+.1f')} % |")
    return "\n".join(lines)


def write_table61(out: Path, rows: list[dict]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    keys = ("label", "kind", "params", "t_thesis", "stroke_time", "dt_rel", "E_thesis", "energy", "dE_rel",
            "mode_changes", "fault_samples")
    with (out / "table61.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(keys)
        for r in rows:
            w.writerow([r[k] if k != "params" else ";".join(f"{a}={b}" for a, b in r[k].items()) for k in keys])
    (out / "table61.md").write_text(table61_markdown(rows) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    ax.plot([r["stroke_time"] for r in rows], [r["energy"] / 1e3 for r in rows], "o-", label="co-simulation")
    ax.plot([r["t_thesis"] for r in rows], [r["E_thesis"] / 1e3 for r in rows], "s--",
            label="thesis Table 6.1 (measured)")
    for r in rows:
        ax.annotate(r["label"], (r["stroke_time"], r["energy"] / 1e3), fontsize=7, xytext=(4, 4),
                    textcoords="offset points")
    ax.set_xlabel("stroke time [s]")
    ax.set_ylabel("pump energy over the stroke [kJ]")
    ax.set_title("Telehandler extender: productivity vs energy (Table 6.1)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "table61.png", dpi=100)
    plt.close(fig)


def boom_markdown(rows: list[dict]) -> str:
    cols = (("modes", None, None), ("F_hold [kN]", "F_hold", 1e-3), ("tip at rest change [mm]", "w_tip_rest_change", 1e3),
            ("t switch [s]", "t_switch", 1.0), ("v before [mm/s]", "v_pre", 1e3), ("v dip [mm/s]", "v_dip", 1e3),
            ("dip rel.", "v_dip_rel", 1.0), ("omega dip [rad/s]", "omega_dip", 1.0),
            ("tip p-p after [mm]", "w_tip_osc_p2p", 1e3), ("tip p-p before [mm]", "w_tip_osc_p2p_before", 1e3),
            ("tip peak after [mm]", "w_tip_osc_peak", 1e3), ("growth", "w_tip_osc_growth", 1.0),
            ("tip RMS after [mm]", "w_tip_osc_rms", 1e3), ("flex. RMS after [mm]", "w_tip_flex_rms", 1e3),
            ("flex. RMS before [mm]", "w_tip_flex_rms_before", 1e3), ("settling [s]", "w_tip_settling", 1.0))
    lines = ["| controller | " + " | ".join(c[0] for c in cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for r in rows:
        cells = [",".join(map(str, r["modes"]))]
        for _, key, scale in cols[1:]:
            v = r.get(key, math.nan)
            cells.append(_fmt(scale * v if isinstance(v, float) else v, ".3f" if key == "w_tip_flex_rms"
                              or key == "w_tip_flex_rms_before" or key == "omega_dip" else ".2f"))
        lines.append(f"| {r['controller']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_boom(out: Path, rows: list[dict]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    keys = [k for k in rows[0] if k != "run"]
    with (out / "boom.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(keys)
        for r in rows:
            w.writerow([r.get(k) for k in keys])
    (out / "boom.md").write_text(boom_markdown(rows) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cosim.plots import label_stacked_axes

    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    for r in rows:
        res = r["run"]
        t = res.time
        axes[0].plot(t, res["load.v"] * 1e3, label=r["controller"])
        axes[1].plot(t, res["load.w_tip"] * 1e3, label=r["controller"])
        axes[2].step(t, res["controller.mode"], where="post", label=r["controller"])
        if math.isfinite(r["t_switch"]):
            for a in axes:
                a.axvline(r["t_switch"], ls=":", lw=0.8, color=axes[0].lines[-1].get_color())
    label_stacked_axes(axes, ("piston velocity [mm/s]", "tip deflection [mm]", "mode (1 PE, 3 HSRE, 6 PHSRE)"))
    fig.suptitle("Telehandler boom: PE -> HSRE at 400 mm, abrupt vs PHSRE (thesis 7.7.2, 8.8)")
    fig.tight_layout()
    fig.savefig(out / "boom.png", dpi=100)
    plt.close(fig)
