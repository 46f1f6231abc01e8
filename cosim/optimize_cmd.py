"""``python -m cosim optimize-switching``: optimal PE -> HSRE switching (thesis chapter 6), checked
against a brute-force sweep and Table 6.1.

    python -m cosim optimize-switching --machine telehandler_extender [--weights 0,2000,...]
                                       [--sweep-step 0.05] [--no-cosim] --out DIR

For each time weight w [W] the SLSQP optimum of J = E_pump + w t_stroke over the switching time
(models.optimal.optimize: the costate gradient, the HSRE capability constraint), its costate
gradient against a central finite difference, and whether it lies on the swept front: a sweep of
the switch fraction 0..1 of the same model (models.optimal) and, unless --no-cosim, the same sweep
through the co-simulation (cosim.experiments.table_6_1 with the FMUs, the project's controller).
Writes DIR/optimal.json and DIR/optimal_switching.png (energy against stroke time: both sweeps,
the optima, Table 6.1's five measured rows).  No physics here: formatting and orchestration only.

Exit codes (cosim/errors.py): 0 every optimum lies on its model's swept front, 1 one does not,
2 bad machine / weights, 3 FMUs missing (co-simulation sweep), 4 a run failed, 130 interrupted.
"""
from __future__ import annotations

import json
import math
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from cosim.errors import EXIT_OK, EXIT_REGRESSION, InputError

__all__ = ["DEFAULT_WEIGHTS", "parse_weights", "run_optimize_switching", "add_parser"]

#: time weights [W]: around the extender's break-even weight (all-PE vs all-HSRE, ~5.5 kW)
DEFAULT_WEIGHTS = (0.0, 2000.0, 4000.0, 5000.0, 5500.0, 6000.0, 8000.0, 12000.0)


def parse_weights(text: str | None) -> tuple[float, ...]:
    """``"w1,w2,..."`` [W] -> floats, each finite and >= 0 (InputError naming the bad entry)."""
    if text is None:
        return DEFAULT_WEIGHTS
    out = []
    for item in str(text).split(","):
        item = item.strip()
        try:
            w = float(item)
        except ValueError:
            raise InputError(f"--weights: {item!r} is not a number (give time weights in W, e.g. 0,2000,8000)") \
                from None
        if not (math.isfinite(w) and w >= 0.0):
            raise InputError(f"--weights: each weight must be finite and >= 0 W, got {item!r}")
        out.append(w)
    if not out:
        raise InputError("--weights: give at least one weight")
    return tuple(out)


def _machine(name: str):
    from models.machines import ParameterError, load_machine

    try:
        return load_machine(name)
    except ParameterError as exc:
        raise InputError(f"--machine {name!r}: {exc}") from None


def _fractions(step: float) -> list[float]:
    if not (math.isfinite(step) and 0.0 < step <= 0.5):
        raise InputError(f"--sweep-step must be in (0, 0.5], got {step!r}")
    n = int(round(1.0 / step))
    if abs(n * step - 1.0) > 1e-9:
        raise InputError(f"--sweep-step must divide 1 (e.g. 0.05, 0.1, 0.25), got {step!r}")
    return [round(k * step, 10) for k in range(n + 1)]


def _cosim_sweep(machine: str, fractions, fmu_dir: Path, say) -> list[dict]:
    """The switch-fraction sweep through the co-simulation: kind position_switch, fraction f
    (f = 1: the piston reaches the stroke end before the switch, all PE)."""
    from cosim.experiments import Table61Row, stale_machine, table_6_1

    warn = stale_machine(fmu_dir, machine)
    if warn:
        print(warn, file=sys.stderr)
    out = []
    for k, f in enumerate(fractions):
        t0 = time.monotonic()
        row = Table61Row(f"fraction {f:.2f}", "position_switch", {"switch_fraction": float(f)}, math.nan, math.nan)
        r = table_6_1(fmu_dir, rows=(row,), machine=machine, stop_time=8.0)[0]
        out.append({"fraction_set": float(f), "fraction": float(f), "stroke_time": r["stroke_time"],
                    "energy": r["energy"], "mode_changes": r["mode_changes"]})
        say(f"[co-sim {k + 1}/{len(fractions)}] fraction {f:.2f}: t = {r['stroke_time']:.3f} s, "
            f"E = {r['energy'] / 1e3:.2f} kJ ({time.monotonic() - t0:.1f} s)")
    return out


def run_optimize_switching(machine: str, weights, out: Path, *, fmu_dir: Path, sweep_step: float = 0.05,
                           cosim: bool = True, quiet: bool = False, force: bool = False) -> int:
    from cosim.experiments import TABLE_6_1
    from cosim.results import check_target, new_folder, replace_folder
    from models.optimal.optimize import gradient_check, on_front, optimize_switch, sweep_fractions
    from models.optimal.stroke import StrokeProblem

    def say(msg: str) -> None:
        if not quiet:
            print(msg, file=sys.stderr, flush=True)

    weights = tuple(weights)
    fractions = _fractions(sweep_step)
    m = _machine(machine)
    out = Path(out)
    check_target(out, force=force)
    if cosim:  # the FMUs before the long model phase (MissingFMUError, exit 3)
        from cosim.execution import check_fmus
        from cosim.experiments import Table61Row, extender_system

        check_fmus(extender_system(Table61Row("check", "position_switch", {"switch_fraction": 0.5}, 0.0, 0.0),
                                   Path(fmu_dir), machine=machine), Path(fmu_dir))

    t_start = time.monotonic()
    say(f"{m.name}: mode inputs from the discrete controller's settled PE and HSRE ...")
    base = StrokeProblem.for_machine(m)
    say(f"  all-PE stroke {base.tau_max:.3f} s; sweep of the model over {len(fractions)} switch fractions ...")
    model_sweep = sweep_fractions(base, fractions)
    cosim_sweep = _cosim_sweep(machine, fractions, Path(fmu_dir), say) if cosim else []
    results = []
    for k, w in enumerate(weights):
        say(f"[{k + 1}/{len(weights)}] time weight {w:.0f} W: SLSQP ...")
        p = base.with_weight(w)
        r = optimize_switch(p)
        chk = gradient_check(p, [0.5 * p.tau_max], h=0.01)[0]
        front = on_front(r, model_sweep, w)
        entry = {"time_weight_W": w, "switch_fraction": r["fraction"], "tau_s": r["tau"], "energy_J": r["energy"],
                 "stroke_time_s": r["stroke_time"], "J": r["J"], "dJ_dtau_W": r["grad"],
                 "gradient_fd_rel_error": chk["rel_error"], "gradient_check_tau_s": chk["tau"],
                 "gradient_costate_W": chk["grad"], "gradient_fd_W": chk["fd"],
                 "iterations": r["iterations"], "evaluations": r["evaluations"], "slsqp_success": r["success"],
                 "capability_margin_m_s": r["capability_margin"], "on_model_front": front["ok"],
                 "model_sweep_best_fraction": front["fraction_sweep"], "model_sweep_best_J": front["J_sweep_min"]}
        if cosim_sweep:
            cf = on_front(r, cosim_sweep, w)
            entry.update(on_cosim_front=cf["ok"], cosim_sweep_best_fraction=cf["fraction_sweep"],
                         cosim_sweep_best_J=cf["J_sweep_min"])
        results.append(entry)
        say(f"    fraction {r['fraction']:.3f}, E = {r['energy'] / 1e3:.2f} kJ, t = {r['stroke_time']:.3f} s, "
            f"{r['iterations']} SLSQP iterations; gradient check {chk['rel_error']:.1e}; "
            f"on the model's front: {front['ok']}" + (f", co-sim best fraction {entry['cosim_sweep_best_fraction']:.2f}"
                                                      if cosim_sweep else ""))
    doc = {"machine": m.name, "cost": "J = E_pump + w * stroke_time (eq. 6.32 with a time weight)",
           "stroke_end_fraction": base.end_fraction, "mode_inputs": {"PE": _inputs(base.pe), "HSRE": _inputs(base.hsre)},
           "weights": results, "model_sweep": [_row(s) for s in model_sweep],
           "cosim_sweep": [_row(s) for s in cosim_sweep],
           "table_6_1": [{"label": r.label, "stroke_time_s": r.t_thesis, "energy_J": r.E_thesis, "note": r.note}
                         for r in TABLE_6_1],
           "wall_time_s": time.monotonic() - t_start}
    tmp = new_folder(out)
    try:
        (tmp / "optimal.json").write_text(json.dumps(doc, indent=2) + "\n")
        _plot(tmp / "optimal_switching.png", m.name, results, model_sweep, cosim_sweep)
        replaced = replace_folder(tmp, out, force=force)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    print(_summary(results, bool(cosim_sweep)))
    print(f"written {out}/optimal.json, optimal_switching.png"
          + ("; the earlier result there was replaced" if replaced else ""))
    return EXIT_OK if all(r["on_model_front"] for r in results) else EXIT_REGRESSION


def _inputs(mi) -> dict:
    return {"currents_A": list(mi.currents), "p_s_cmd_Pa": mi.p_s_cmd, "p_r_cmd_Pa": mi.p_r_cmd}


def _row(s: dict) -> dict:
    return {"switch_fraction": s["fraction_set"], "stroke_time_s": s["stroke_time"], "energy_J": s["energy"]}


def _summary(results: list[dict], cosim: bool) -> str:
    head = "| w [W] | fraction | E [kJ] | t [s] | iterations | grad rel. error | model front |"
    lines = [head + (" co-sim best fraction |" if cosim else ""), "|---" * (7 + cosim) + "|"]
    for r in results:
        line = (f"| {r['time_weight_W']:.0f} | {r['switch_fraction']:.3f} | {r['energy_J'] / 1e3:.2f} | "
                f"{r['stroke_time_s']:.3f} | {r['iterations']} | {r['gradient_fd_rel_error']:.1e} | "
                f"{'yes' if r['on_model_front'] else 'NO'} |")
        if cosim:
            line += f" {r['cosim_sweep_best_fraction']:.2f} |"
        lines.append(line)
    return "\n".join(lines)


def _plot(path: Path, name: str, results, model_sweep, cosim_sweep) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cosim.experiments import TABLE_6_1

    fig, ax = plt.subplots(figsize=(8, 5.5))
    ax.plot([s["stroke_time"] for s in model_sweep], [s["energy"] / 1e3 for s in model_sweep], ".-", color="C0",
            label="sweep, optimal-control model (fraction 0..1)")
    if cosim_sweep:
        ax.plot([s["stroke_time"] for s in cosim_sweep], [s["energy"] / 1e3 for s in cosim_sweep], ".--",
                color="C1", label="sweep, co-simulation (FMUs, controller)")
    ax.plot([r.t_thesis for r in TABLE_6_1], [r.E_thesis / 1e3 for r in TABLE_6_1], "s", color="k", mfc="none",
            label="thesis Table 6.1 (measured)")
    for r in TABLE_6_1:
        ax.annotate(r.label, (r.t_thesis, r.E_thesis / 1e3), fontsize=7, xytext=(4, -9), textcoords="offset points")
    seen = {}
    for r in results:
        seen.setdefault((round(r["stroke_time_s"], 4), round(r["energy_J"], 1)), []).append(r["time_weight_W"])
    first = True
    for (t, E), ws in seen.items():
        ax.plot([t], [E / 1e3], "*", ms=14, color="C3", label="SLSQP optimum (time weight w)" if first else None)
        first = False
        ax.annotate("w = " + ", ".join(f"{w / 1e3:g}" for w in ws) + " kW", (t, E / 1e3), fontsize=7,
                    xytext=(6, 6), textcoords="offset points", color="C3")
    ax.set_xlabel("stroke time [s] (to 98 % of the stroke)")
    ax.set_ylabel("pump energy over the stroke [kJ]")
    ax.set_title(f"{name}: PE -> HSRE switching, energy vs stroke time (thesis 6.4, Table 6.1)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def add_parser(sub, common) -> None:
    o = sub.add_parser("optimize-switching", parents=[common],
                       help="optimal PE -> HSRE switching (thesis ch. 6): SLSQP on the costate gradient, vs sweeps "
                            "and Table 6.1")
    o.add_argument("--machine", default="telehandler_extender", help="machine file name or path")
    o.add_argument("--weights", help="time weights w [W], comma-separated (cost E + w t); default "
                                     + ",".join(f"{w:g}" for w in DEFAULT_WEIGHTS))
    o.add_argument("--sweep-step", type=float, default=0.05, help="switch-fraction step of the sweeps (0.05)")
    o.add_argument("--no-cosim", action="store_true", help="skip the co-simulation sweep (no FMUs needed)")
    o.add_argument("--out", required=True, help="result folder (replaced when it is one of ours)")
    o.add_argument("--force", action="store_true", help="replace --out even if it is not one of our results")
    o.set_defaults(fn=lambda args: run_optimize_switching(
        args.machine, parse_weights(args.weights), Path(args.out), fmu_dir=Path(args.fmu_dir),
        sweep_step=args.sweep_step, cosim=not args.no_cosim, quiet=args.quiet, force=args.force))
