"""Command line: run scenarios, compare controller FMUs, export SSP.

    python -m cosim list
    python -m cosim run crowd_air [--controller ch9_4 | --controller vendor.fmu] [--out results/x]
    python -m cosim compare crowd_air --controller ch9_1 --controller ch9_4 [--baseline ch9_1]
                          [--max-energy-increase 0.02] [--max-stroke-time-increase 0.05] --out results/cmp
    python -m cosim export-ssp crowd_air out.ssp

Exit codes (stable, for scripts and CI):
    0  success (compare: no candidate regressed against the baseline)
    1  a co-simulation failed (an FMU returned Discard/Error) or, for compare, a regression
    2  bad command line or scenario/system description
    3  an FMU file is missing (run `python build_fmu.py` first)
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from cosim import ssp
from cosim.master import simulate
from cosim.metrics import actuator_metrics
from cosim.results import write_run
from cosim.scenarios import (
    CONTROLLER_FMUS,
    DEFAULT_FMU_DIR,
    SCENARIOS,
    build_system,
    default_record,
    scenario,
)
from cosim.system import SystemError_

from cosim.exitcodes import EXIT_FAIL, EXIT_OK, guarded, parse_args


def _parse_params(items: list[str]) -> dict:
    out = {}
    for it in items or []:
        if "=" not in it:
            raise SystemError_(f"--param must be name=value, got {it!r}")
        k, v = it.split("=", 1)
        try:
            out[k] = int(v)
        except ValueError:
            try:
                out[k] = float(v)
            except ValueError:
                out[k] = v
    return out


def _missing(system) -> list[str]:
    return [str(c.fmu) for c in system.components if not Path(c.fmu).is_file()]


def run_one(name: str, controller: str | None, fmu_dir: Path, *, stop_time=None, params=None,
            progress=None, scheme="gauss-seidel"):
    sc = scenario(name)
    system = build_system(sc, controller, fmu_dir, params)
    miss = _missing(system)
    if miss:
        raise FileNotFoundError("missing FMU(s): " + ", ".join(miss) + " (run `python build_fmu.py`)")
    res = simulate(system, default_record(sc), stop_time=stop_time, progress=progress, scheme=scheme)
    from models.machines import load_machine

    stroke = load_machine(sc.machine).cylinder.stroke
    return sc, res, actuator_metrics(res, stroke=stroke)


def cmd_list(args) -> int:
    print("scenarios:")
    for s in SCENARIOS.values():
        print(f"  {s.name:16s} {s.description}")
    print("controllers (kinds; or give a path to any FMU with the controller interface):")
    for k, v in CONTROLLER_FMUS.items():
        print(f"  {k:16s} {v}.fmu")
    return EXIT_OK


def _print_metrics(label: str, m: dict) -> None:
    keys = ("stroke_time", "x_end", "E_pump_stroke", "E_throttle_stroke", "E_pump", "v_peak", "v_tracking_rms", "mode_changes",
            "t_cav", "fault_samples")
    parts = []
    for k in keys:
        if k in m:
            v = m[k]
            parts.append(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}")
    print(f"{label}: " + ", ".join(parts))


def cmd_run(args) -> int:
    from cosim.plots import plot_run

    sc, res, m = run_one(args.scenario, args.controller, Path(args.fmu_dir), stop_time=args.stop_time,
                         params=_parse_params(args.param), progress=not args.quiet and None,
                         scheme=args.scheme)
    out = Path(args.out or f"results/{sc.name}")
    write_run(out, res, m, plots=None if args.no_plots else (lambda f, r: plot_run(f, r, sc.description)),
              overwrite=True)
    _print_metrics(sc.name, m)
    print(f"results in {out}  (wall {res.wall_time:.1f} s for {res.time[-1]:.2f} s simulated)")
    return EXIT_OK


def _regressions(base: dict, cand: dict, args) -> list[str]:
    bad = []
    checks = (("E_pump_stroke", args.max_energy_increase), ("stroke_time", args.max_stroke_time_increase))
    for key, tol in checks:
        b, c = base.get(key), cand.get(key)
        if b is None or c is None:
            continue
        if not math.isfinite(c) and math.isfinite(b):
            bad.append(f"{key}: baseline {b:.4g}, candidate did not reach it")
        elif math.isfinite(b) and c > b * (1 + tol):
            bad.append(f"{key}: {c:.4g} > baseline {b:.4g} (+{100 * tol:.1f} % allowed)")
    if cand.get("fault_samples", 0) > base.get("fault_samples", 0):
        bad.append(f"fault_samples: {cand['fault_samples']} > baseline {base.get('fault_samples', 0)}")
    return bad


def cmd_compare(args) -> int:
    from cosim.plots import plot_compare

    ctrls = args.controller
    if len(ctrls) < 2 and not args.baseline_metrics:
        raise SystemError_("compare needs at least two --controller (or --baseline-metrics FILE)")
    baseline = args.baseline or ctrls[0]
    runs, table = {}, {}
    for c in ctrls:
        _, res, m = run_one(args.scenario, c, Path(args.fmu_dir), stop_time=args.stop_time,
                            progress=not args.quiet and None)
        runs[c], table[c] = res, m
        _print_metrics(c, m)
    base_m = table.get(baseline)
    if args.baseline_metrics:
        base_m = json.loads(Path(args.baseline_metrics).read_text())
        base_m = base_m.get("metrics", base_m)
    if base_m is None:
        raise SystemError_(f"baseline {baseline!r} is not among the controllers {ctrls}")
    verdict = {c: _regressions(base_m, m, args) for c, m in table.items() if c != baseline}
    out = Path(args.out or f"results/compare_{args.scenario}")
    out.mkdir(parents=True, exist_ok=True)
    report = {"scenario": args.scenario, "baseline": baseline, "metrics": table, "regressions": verdict}
    tmp = out / ".comparison.json.tmp"
    tmp.write_text(json.dumps(report, indent=2, sort_keys=True, default=lambda o: None) + "\n")
    tmp.replace(out / "comparison.json")
    lines = ["| controller | stroke time [s] | pump energy to stroke end [kJ] | throttling [kJ] | "
             "mode changes | verdict |",
             "|---|---|---|---|---|---|"]
    for c, m in table.items():
        v = "baseline" if c == baseline else ("REGRESSION: " + "; ".join(verdict[c]) if verdict.get(c) else "ok")
        lines.append(f"| {c} | {m.get('stroke_time', math.nan):.3f} | {m.get('E_pump_stroke', math.nan) / 1e3:.2f} | "
                     f"{m.get('E_throttle_stroke', math.nan) / 1e3:.2f} | {m.get('mode_changes', 0)} | {v} |")
    (out / "comparison.md").write_text("\n".join(lines) + "\n")
    if not args.no_plots:
        plot_compare(out / "comparison.png", runs)
    print("\n".join(lines))
    print(f"report in {out}")
    return EXIT_FAIL if any(verdict.values()) else EXIT_OK


def cmd_export(args) -> int:
    sc = scenario(args.scenario)
    system = build_system(sc, args.controller, Path(args.fmu_dir))
    if str(args.out).endswith(".ssp"):
        miss = _missing(system)
        if miss:
            raise FileNotFoundError("missing FMU(s): " + ", ".join(miss))
        ssp.write_ssp(system, args.out)
    else:
        ssp.write_ssd(system, args.out)
    print(f"wrote {args.out}")
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m cosim", description=__doc__.split("\n\n")[0])
    p.add_argument("--fmu-dir", default=str(DEFAULT_FMU_DIR), help="folder of the built FMUs")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    sub = p.add_subparsers(dest="cmd", required=True)
    sub.add_parser("list", help="scenarios and controllers").set_defaults(fn=cmd_list)
    r = sub.add_parser("run", help="run one scenario")
    r.add_argument("scenario")
    r.add_argument("--controller", help="controller kind or path to a controller FMU")
    r.add_argument("--param", action="append", help="controller parameter name=value")
    r.add_argument("--stop-time", type=float)
    r.add_argument("--out")
    r.add_argument("--no-plots", action="store_true")
    r.add_argument("--scheme", choices=("gauss-seidel", "jacobi"), default="gauss-seidel",
                   help="coupling scheme of the fixed-step master (jacobi: as native engines such as ecos)")
    r.set_defaults(fn=cmd_run)
    c = sub.add_parser("compare", help="compare controller FMUs on one scenario (CI gate)")
    c.add_argument("scenario")
    c.add_argument("--controller", action="append", required=True)
    c.add_argument("--baseline", help="which --controller is the baseline (default: the first)")
    c.add_argument("--baseline-metrics", help="metrics.json of a stored baseline run")
    c.add_argument("--max-energy-increase", type=float, default=0.02)
    c.add_argument("--max-stroke-time-increase", type=float, default=0.05)
    c.add_argument("--stop-time", type=float)
    c.add_argument("--out")
    c.add_argument("--no-plots", action="store_true")
    c.set_defaults(fn=cmd_compare)
    e = sub.add_parser("export-ssp", help="write the scenario's system as .ssd or .ssp")
    e.add_argument("scenario")
    e.add_argument("out")
    e.add_argument("--controller")
    e.set_defaults(fn=cmd_export)
    args, rc = parse_args(p, argv)
    if args is None:
        return rc
    return guarded(lambda: args.fn(args))

if __name__ == "__main__":
    raise SystemExit(main())
