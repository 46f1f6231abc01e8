"""The one command line: ``python -m cosim <command>``.

    python -m cosim list
    python -m cosim run SCENARIO|SYSTEM.ssp|SYSTEM.ssd [--controller KIND|FMU] [--param k=v]
                        [--stop-time T] [--step S] [--scheme gauss-seidel|jacobi] [--out DIR]
    python -m cosim compare SCENARIO --controller A --controller B [--baseline A]
                        [--baseline-metrics FILE] [--max-energy-increase 0.02]
                        [--max-stroke-time-increase 0.05] --out DIR
    python -m cosim export-ssp SCENARIO OUT.ssp|OUT.ssd [--controller KIND|FMU]
    python -m cosim table61 --out DIR [--calibrate]      thesis Table 6.1 (extender, PE/HSRE switch)
    python -m cosim boom --out DIR                       boom PE -> HSRE at 400 mm: abrupt vs PHSRE
    python -m cosim multi --out DIR [--controller pe] [--boom-load rigid|beam] [--stop-time 3]

Exit codes (the same for every command; cosim/errors.py):
    0    success; every rule passed
    1    a rule failed (compare found a regression)
    2    bad input: command line, scenario, SSP, machine file, tolerance
    3    an FMU file is missing or unreadable
    4    a run is unusable: FMI error, contract violation, divergence
    130  interrupted
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from cosim.errors import EXIT_OK, EXIT_REGRESSION, InputError, guarded, parse_args
from cosim.execution import DEFAULT_FMU_DIR


def _parse_params(items: list[str] | None) -> dict:
    out = {}
    for it in items or []:
        if "=" not in it:
            raise InputError(f"--param must be name=value, got {it!r}")
        k, v = it.split("=", 1)
        try:
            out[k] = int(v)
        except ValueError:
            try:
                out[k] = float(v)
            except ValueError:
                out[k] = v
    return out


def _print_metrics(label: str, m: dict) -> None:
    keys = ("stroke_time", "x_end", "E_pump_stroke", "E_throttle_stroke", "E_pump", "v_peak", "v_tracking_rms",
            "mode_changes", "t_cav", "fault_samples")
    parts = []
    for k in keys:
        if k in m:
            v = m[k]
            parts.append(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}")
    print(f"{label}: " + ", ".join(parts))


def _progress(args) -> bool | None:
    return False if args.quiet else None


# ----------------------------------------------------------------------------- list / run
def cmd_list(args) -> int:
    from cosim.scenarios import CONTROLLER_FMUS, SCENARIOS

    print("scenarios:")
    for s in SCENARIOS.values():
        print(f"  {s.name:16s} {s.description}")
    print("controllers (kinds; or give a path to any FMU with the controller interface):")
    for k, v in CONTROLLER_FMUS.items():
        print(f"  {k:16s} {v}.fmu")
    return EXIT_OK


def cmd_run(args) -> int:
    from cosim.runs import run

    r = run(args.system, controller=args.controller, params=_parse_params(args.param), stop_time=args.stop_time,
            step_size=args.step, scheme=args.scheme, progress=_progress(args), fmu_dir=Path(args.fmu_dir))
    out = Path(args.out or f"results/{r.system.name}")
    r.save(out, plots=not args.no_plots)
    _print_metrics(r.system.name, r.metrics)
    if r.result.note:
        print(f"note: {r.result.note}")
    print(f"results in {out}  (wall {r.result.wall_time:.1f} s for {r.result.time[-1]:.2f} s simulated)")
    return EXIT_OK


# ----------------------------------------------------------------------------- compare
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
    from cosim.runs import run

    ctrls = args.controller
    if len(ctrls) < 2 and not args.baseline_metrics:
        raise InputError("compare needs at least two --controller (or --baseline-metrics FILE)")
    baseline = args.baseline or ctrls[0]
    runs, table = {}, {}
    for c in ctrls:
        r = run(args.scenario, controller=c, stop_time=args.stop_time, progress=_progress(args),
                fmu_dir=Path(args.fmu_dir))
        runs[c], table[c] = r.result, r.metrics
        _print_metrics(c, r.metrics)
    base_m = table.get(baseline)
    if args.baseline_metrics:
        base_m = json.loads(Path(args.baseline_metrics).read_text())
        base_m = base_m.get("metrics", base_m)
    if base_m is None:
        raise InputError(f"baseline {baseline!r} is not among the controllers {ctrls}")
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
    return EXIT_REGRESSION if any(verdict.values()) else EXIT_OK


# ----------------------------------------------------------------------------- export
def cmd_export(args) -> int:
    from cosim.execution import check_fmus
    from cosim.scenarios import build_system, scenario
    from cosim.system import ssp

    system = build_system(scenario(args.scenario), args.controller, Path(args.fmu_dir))
    if str(args.out).endswith(".ssp"):
        check_fmus(system, Path(args.fmu_dir))
        ssp.write_ssp(system, args.out)
    else:
        ssp.write_ssd(system, args.out)
    print(f"wrote {args.out}")
    return EXIT_OK


# ----------------------------------------------------------------------------- experiments
def cmd_table61(args) -> int:
    import numpy as np

    from cosim import experiments as ex

    fmu_dir = Path(args.fmu_dir)
    warn = ex.stale_machine(fmu_dir, ex.EXTENDER)
    if warn:
        print(warn, file=sys.stderr)
    if args.calibrate:
        cal = ex.calibrate_extender()
        print(f"calibration (plain models): C = {cal['C']:.0f} N s/m, F_ext = {cal['F_ext']:.0f} N, "
              f"mass = {cal['mass']:.0f} kg (fixed)")
        for r in cal["rows"]:
            print(f"  {r['label']:22s} t = {r['stroke_time']:.2f} s ({100 * r['dt_rel']:+.1f} %), "
                  f"E = {r['energy'] / 1e3:.2f} kJ ({100 * r['dE_rel']:+.1f} %)")
    rows = ex.table_6_1(fmu_dir)
    ex.write_table61(Path(args.out), rows)
    print(ex.table61_markdown(rows))
    rms_t = math.sqrt(np.mean([r["dt_rel"] ** 2 for r in rows]))
    rms_E = math.sqrt(np.mean([r["dE_rel"] ** 2 for r in rows]))
    print(f"RMS residual: time {100 * rms_t:.1f} %, energy {100 * rms_E:.1f} %")
    print(f"written {args.out}/table61.csv, table61.md, table61.png")
    return EXIT_OK


def cmd_boom(args) -> int:
    from cosim import experiments as ex

    rows = ex.boom_switch(Path(args.fmu_dir), keep_runs=True)
    ex.write_boom(Path(args.out), rows)
    print(ex.boom_markdown(rows))
    print(f"written {args.out}/boom.csv, boom.md, boom.png")
    return EXIT_OK


def cmd_multi(args) -> int:
    from cosim import multi
    from cosim.results import write_run

    system = multi.two_actuator_system(args.fmu_dir, controller=args.controller, boom_load=args.boom_load,
                                       stop_time=args.stop_time)
    res, m = multi.run(system, progress=_progress(args))
    write_run(Path(args.out), res, m, plots=None if args.no_plots else multi.plot, overwrite=True)
    for f, _, _ in multi.FUNCTIONS:
        print(f"{f}: x_end={m[f + '.x_end']:.4f} m, v_peak={m[f + '.v_peak']:.4f} m/s, "
              f"E_pump(own supply)={m.get(f + '.E_pump', math.nan) / 1e3:.3f} kJ, "
              f"E_prv={m[f + '.E_prv'] / 1e3:.3f} kJ")
    print(f"pump: E_pump={m['pump.E_pump'] / 1e3:.3f} kJ (int p_sys Q_total dt = "
          f"{m['pump.E_p_sys_Q_total'] / 1e3:.3f} kJ), E_prv={m['pump.E_prv'] / 1e3:.3f} kJ, "
          f"p_sys_max={m['pump.p_sys_max'] / 1e6:.2f} MPa")
    print(f"results in {args.out}  (wall {res.wall_time:.1f} s for {res.time[-1]:.2f} s simulated)")
    return EXIT_OK


# ----------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    def options(suppress: bool) -> argparse.ArgumentParser:
        # the same options before and after the command; after it, only a given value overrides
        o = argparse.ArgumentParser(add_help=False)
        d = (lambda v: argparse.SUPPRESS) if suppress else (lambda v: v)
        o.add_argument("--fmu-dir", default=d(str(DEFAULT_FMU_DIR)), help="folder of the built FMUs")
        o.add_argument("-q", "--quiet", action="store_true", default=d(False), help="no progress bar")
        o.add_argument("--debug", action="store_true", default=d(False), help="show the traceback of a failure")
        return o

    common = options(True)
    p = argparse.ArgumentParser(prog="python -m cosim", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="exit codes: 0 ok, 1 regression, 2 bad input, 3 FMU missing, "
                                       "4 run unusable, 130 interrupted", parents=[options(False)])
    sub = p.add_subparsers(dest="cmd", required=True)
    sub.add_parser("list", help="scenarios and controllers", parents=[common]).set_defaults(fn=cmd_list)

    r = sub.add_parser("run", help="run a scenario or an SSP/SSD system", parents=[common])
    r.add_argument("system", help="scenario name (see `list`) or a .ssp/.ssd file")
    r.add_argument("--controller", help="controller kind or path to a controller FMU")
    r.add_argument("--param", action="append", help="controller parameter name=value (repeatable)")
    r.add_argument("--stop-time", type=float, help="stop time [s] (default: the system's)")
    r.add_argument("--step", type=float, help="communication step [s] (default: the system's)")
    r.add_argument("--out", help="result folder (default results/<system>)")
    r.add_argument("--no-plots", action="store_true")
    r.add_argument("--scheme", choices=("gauss-seidel", "jacobi"), default="gauss-seidel",
                   help="coupling scheme (jacobi: as native engines such as ecos)")
    r.set_defaults(fn=cmd_run)

    c = sub.add_parser("compare", help="compare controller FMUs on one scenario (CI gate)", parents=[common])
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

    e = sub.add_parser("export-ssp", help="write a scenario's system as .ssd or .ssp", parents=[common])
    e.add_argument("scenario")
    e.add_argument("out")
    e.add_argument("--controller")
    e.set_defaults(fn=cmd_export)

    t = sub.add_parser("table61", help="thesis Table 6.1: extender stroke time and energy, five switch positions",
                       parents=[common])
    t.add_argument("--out", required=True)
    t.add_argument("--calibrate", action="store_true",
                   help="also fit C and F_ext with the plain models and print the fit (machine file unchanged)")
    t.set_defaults(fn=cmd_table61)

    b = sub.add_parser("boom", help="boom PE -> HSRE at 400 mm: abrupt switch vs PHSRE", parents=[common])
    b.add_argument("--out", required=True)
    b.set_defaults(fn=cmd_boom)

    m = sub.add_parser("multi", help="telehandler extender + boom on one Pump FMU", parents=[common])
    m.add_argument("--out", required=True, help="result folder (replaced)")
    m.add_argument("--controller", default="pe", help="controller kind or FMU path for both functions")
    m.add_argument("--boom-load", default="rigid", choices=("rigid", "beam"))
    m.add_argument("--stop-time", type=float, default=3.0)
    m.add_argument("--no-plots", action="store_true")
    m.set_defaults(fn=cmd_multi)
    return p


def main(argv: list[str] | None = None) -> int:
    args, rc = parse_args(build_parser(), argv)
    if args is None:
        return rc
    return guarded(lambda: args.fn(args), debug=args.debug or None)


if __name__ == "__main__":
    raise SystemExit(main())
