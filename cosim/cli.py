"""The one command line: ``python -m cosim <command>``.

    python -m cosim list
    python -m cosim run SCENARIO|SYSTEM.ssp|SYSTEM.ssd [--controller KIND|FMU] [--param k=v]
                        [--stop-time T] [--step S] [--scheme gauss-seidel|jacobi] [--single-rate] [--out DIR]
                        [--parameter-set NAME|FILE.ssv]
    python -m cosim compare SCENARIO --controller A --controller B [--baseline A]
                        [--baseline-metrics FILE] [--max-energy-increase 0.02]
                        [--max-stroke-time-increase 0.05] --out DIR
    python -m cosim compare --matrix default|FILE --controller CANDIDATE [...] [--baseline-dir DIR]
                        [--save-baseline DIR] [--workers N] [--timeout S] --out DIR
    python -m cosim export-ssp SCENARIO OUT.ssp|OUT.ssd [--controller KIND|FMU]
    python -m cosim check-controller FMU [--scenario crowd_air]   may a vendor's controller FMU be compared?
    python -m cosim table61 --out DIR [--calibrate]      thesis Table 6.1 (extender, PE/HSRE switch)
    python -m cosim optimize-switching [--machine telehandler_extender] [--weights w1,w2] [--no-cosim] --out DIR
                                                         optimal PE -> HSRE switching, thesis ch. 6 (docs/optimal_switching.md)
    python -m cosim boom --out DIR                       boom PE -> HSRE at 400 mm: abrupt vs PHSRE
    python -m cosim multi --out DIR [--controller pe] [--boom-load rigid|beam] [--stop-time 3]
    python -m cosim machine new [FILE]                   the documented machine-file template
    python -m cosim machine check FILE                   problems, or R, omega_h, mode capability (docs/machines.md)
    python -m cosim family [--n 50] [--seed S] [--controller KIND ...] [--workers 2] --out DIR
                                                         generated machines x controllers x loads (docs/family.md)
    python -m cosim sweep SWEEP.toml|NAME --out DIR [--workers N | --scheduler ADDRESS] [--resume]
                                                         parameter sweep on Dask (docs/sweeps.md)

Exit codes (the same for every command; cosim/errors.py):
    0    success; every rule passed
    1    a rule failed (compare found a regression); 4 wins when a run is also unusable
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
    from cosim.scenarios import CONTROLLER_FMUS, PRIMARY_KIND, SCENARIOS

    from cosim.scenarios import SCENARIO_DIR

    print(f"scenarios ({SCENARIO_DIR}; or give your own scenario .toml, .ssp or .ssd file):")
    for s in SCENARIOS.values():
        print(f"  {s.name:16s} {s.description}")
    print("controllers (kinds; or give a path to any FMU with the controller interface):")
    for k, v in CONTROLLER_FMUS.items():
        print(f"  {k:16s} {v}.fmu" + ("" if PRIMARY_KIND[v] == k else f"  (alias of {PRIMARY_KIND[v]})"))
    return EXIT_OK


def _out_folder(args, default: str) -> tuple[Path, bool]:
    """The result folder, checked before the run: (path, an earlier result will be replaced)."""
    from cosim.results import check_target

    out = Path(args.out or default)
    return out, check_target(out, force=args.force)


def _replaced(flag: bool) -> str:
    return "; the earlier result there was replaced" if flag else ""


def cmd_run(args) -> int:
    from cosim.runs import run

    name = Path(args.system).stem if args.system.endswith((".ssp", ".ssd")) else args.system
    out, replacing = _out_folder(args, f"results/{name}")
    params = _parse_params(args.param)
    scheme = args.scheme
    if scheme == "adaptive":
        from cosim.algorithms import Adaptive

        scheme = Adaptive(rtol=args.rtol, h0=args.step or 1e-3, h_max=args.max_step, sync=args.sync)
    r = run(args.system, controller=args.controller, params=params, stop_time=args.stop_time,
            step_size=args.step, scheme=scheme, progress=_progress(args), fmu_dir=Path(args.fmu_dir),
            machine=args.machine, table=args.table, jacobian=args.interface_jacobian, parameter_set=args.parameter_set,
            multirate=not args.single_rate, impedance=args.interface_impedance)
    r.save(out, plots=not args.no_plots, force=args.force)
    _print_metrics(r.system.name, r.metrics)
    if r.result.note:
        print(f"note: {r.result.note}")
    if r.result.scheme == "adaptive":
        print(f"steps: {r.result.steps} accepted, {r.result.rejected} rejected and redone")
    print(f"results in {out}  (wall {r.result.wall_time:.1f} s for {r.result.time[-1]:.2f} s simulated)"
          + _replaced(replacing))
    return EXIT_OK


# ----------------------------------------------------------------------------- compare
def _tolerance(name: str, value) -> float:
    if value is None:
        return None
    if not (math.isfinite(value) and value >= 0):
        raise InputError(f"{name} must be finite and >= 0, got {value!r}")
    return value


def cmd_compare(args) -> int:
    """The gate: a matrix (or one scenario) x candidates, isolated runs, rules, reports."""
    from cosim.gate.compare import baseline_from_metrics, compare, load_baseline
    from cosim.gate.report import write_report
    from cosim.gate.rules import DEFAULT_RULES, Entry, Matrix, load_matrix, make_rules
    from cosim.results import check_target, new_folder, replace_folder

    e_tol = _tolerance("--max-energy-increase", args.max_energy_increase)
    t_tol = _tolerance("--max-stroke-time-increase", args.max_stroke_time_increase)
    timeout = _tolerance("--timeout", args.timeout)
    if timeout == 0:
        raise InputError("--timeout must be > 0")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    if args.baseline_dir and args.baseline_metrics:
        raise InputError("give --baseline-dir or --baseline-metrics, not both")
    ctrls = list(args.controller or [])
    stored_given = bool(args.baseline_dir or args.baseline_metrics)
    if args.matrix:
        if args.scenario:
            raise InputError("give a scenario or --matrix, not both")
        matrix = load_matrix(args.matrix)
        candidates = ctrls
    else:
        if not args.scenario:
            raise InputError("compare needs a scenario or --matrix FILE|default")
        rules = [dict(r) for r in DEFAULT_RULES]
        for r in rules:  # the two classic tolerances of the command line
            if r["metric"] == "E_pump_stroke" and e_tol is not None:
                r["max_increase"] = e_tol
            if r["metric"] == "stroke_time" and t_tol is not None:
                r["max_increase"] = t_tol
        if stored_given:
            baseline, candidates = None, ctrls
        else:
            if len(ctrls) < 2 and not args.baseline:
                raise InputError("compare needs at least two --controller (or --baseline KIND, --baseline-dir DIR, "
                                 "--baseline-metrics FILE)")
            baseline = args.baseline or ctrls[0]
            candidates = [c for c in ctrls if c != baseline]
        from cosim.runs import load_source

        load_source(args.scenario, fmu_dir=Path(args.fmu_dir))  # a bad scenario fails here, before any run
        matrix = Matrix((Entry(Path(args.scenario).stem if args.scenario.endswith((".ssp", ".ssd")) else args.scenario,
                               args.scenario, baseline, make_rules(rules, "command line"), args.stop_time),),
                        600.0, "")
    if args.stop_time is not None and args.matrix:
        matrix = Matrix(tuple(type(e)(e.name, e.source, e.baseline, e.rules, args.stop_time, e.params)
                              for e in matrix.entries), matrix.timeout, matrix.path)
    stored = None
    if args.baseline_dir:
        stored = load_baseline(Path(args.baseline_dir))
        missing = [e.name for e in matrix.entries if e.name not in stored]
        if missing:
            raise InputError(f"stored baseline {args.baseline_dir!r} has no run of {missing}")
    elif args.baseline_metrics:
        stored = baseline_from_metrics(Path(args.baseline_metrics), matrix.entries)
    if not candidates and not args.save_baseline:
        raise InputError("no candidate controller to compare (every --controller is the baseline)")
    out = Path(args.out or "results/compare")
    check_target(out, force=args.force)
    save = Path(args.save_baseline) if args.save_baseline else None
    if save is not None:
        check_target(save, force=args.force, what="--save-baseline")

    def progress(done, total, r):
        if not args.quiet:
            print(f"[{done}/{total}] {r.spec.label}: {r.status}" + (f" ({r.message})" if r.message else "")
                  + f", {r.wall_time:.1f} s", file=sys.stderr)

    tmp = new_folder(out)
    try:
        gate = compare(matrix, candidates, out=tmp, baseline=args.baseline if args.matrix else None,
                       stored=stored, save_baseline=save, workers=args.workers, timeout=timeout,
                       params=_parse_params(args.param), fmu_dir=Path(args.fmu_dir), progress=progress)
        write_report(gate, tmp, plots=not args.no_plots)
        gate.out = out
        replaced = replace_folder(tmp, out, force=args.force)
    except BaseException:
        import shutil

        shutil.rmtree(tmp, ignore_errors=True)
        raise
    print((tmp / "summary.md").read_text() if (tmp / "summary.md").exists() else (out / "summary.md").read_text())
    if save is not None:
        print(f"baseline stored in {save}")
    print(f"report in {out}/report.html (junit.xml, summary.md, comparison.json, runs/)"
          + ("; the earlier result there was replaced" if replaced else ""))
    return gate.exit_code


# ----------------------------------------------------------------------------- export
def cmd_export(args) -> int:
    from cosim.execution import check_fmus
    from cosim.scenarios import build_system, scenario
    from cosim.system import ssp

    out = Path(args.out)
    if out.is_dir():
        raise InputError(f"export-ssp: {str(out)!r} is a folder; give a file name ending in .ssp or .ssd")
    if out.suffix.lower() not in (".ssp", ".ssd"):
        raise InputError(f"export-ssp: the file name must end in .ssp or .ssd, got {str(out)!r}")
    system = build_system(scenario(args.scenario), args.controller, Path(args.fmu_dir))
    if str(args.out).endswith(".ssp"):
        check_fmus(system, Path(args.fmu_dir))
        ssp.write_ssp(system, args.out)
    else:  # init-binding values for other engines need the FMUs (cosim.system.ssp)
        ssp.write_ssd(system, args.out, resolve_bindings=all(Path(c.fmu).is_file() for c in system.components))
    print(f"wrote {args.out}")
    return EXIT_OK


# ----------------------------------------------------------------------------- check-controller
def cmd_check_controller(args) -> int:
    from cosim.gate.check import cmd_check_controller as check

    return check(args)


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

    out, replacing = _out_folder(args, "results/two_actuators")
    system = multi.two_actuator_system(args.fmu_dir, controller=args.controller, boom_load=args.boom_load,
                                       stop_time=args.stop_time)
    res, m = multi.run(system, progress=_progress(args))
    write_run(out, res, m, plots=None if args.no_plots else multi.plot, overwrite=True, force=args.force)
    for f, _, _ in multi.FUNCTIONS:
        print(f"{f}: x_end={m[f + '.x_end']:.4f} m, v_peak={m[f + '.v_peak']:.4f} m/s, "
              f"E_pump(own supply)={m.get(f + '.E_pump', math.nan) / 1e3:.3f} kJ, "
              f"E_prv={m[f + '.E_prv'] / 1e3:.3f} kJ")
    print(f"pump: E_pump={m['pump.E_pump'] / 1e3:.3f} kJ (int p_sys Q_total dt = "
          f"{m['pump.E_p_sys_Q_total'] / 1e3:.3f} kJ), E_prv={m['pump.E_prv'] / 1e3:.3f} kJ, "
          f"p_sys_max={m['pump.p_sys_max'] / 1e6:.2f} MPa")
    print(f"results in {out}  (wall {res.wall_time:.1f} s for {res.time[-1]:.2f} s simulated)" + _replaced(replacing))
    return EXIT_OK


def cmd_family(args) -> int:
    from cosim.family import cmd_family as family

    return family(args)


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
    r.add_argument("system", help="scenario name (see `list`), a scenario .toml file, or a .ssp/.ssd file")
    r.add_argument("--controller", help="controller kind or path to a controller FMU")
    r.add_argument("--param", action="append", help="controller parameter name=value (repeatable)")
    r.add_argument("--machine", help="scenarios: another machine file (name or path) for every component")
    r.add_argument("--table", help='scenarios: another duty-cycle table, rows "t v_cmd F_ext [M_ext]; ..."')
    r.add_argument("--stop-time", type=float, help="stop time [s] (default: the system's)")
    r.add_argument("--step", type=float, help="communication step [s] (default: the system's)")
    r.add_argument("--parameter-set", metavar="NAME|FILE.ssv",
                   help=".ssp/.ssd: apply only the bindings of the SSP parameter set NAME (as ecos's "
                        "--parameterSet), or apply FILE.ssv (component.variable names) on top")
    r.add_argument("--out", help="result folder (default results/<system>)")
    r.add_argument("--no-plots", action="store_true")
    r.add_argument("--force", action="store_true", help="replace --out even if it is not one of our results")
    r.add_argument("--scheme", choices=("gauss-seidel", "jacobi", "adaptive"), default="gauss-seidel",
                   help="coupling scheme (jacobi: as native engines such as ecos; adaptive: Gauss-Seidel with "
                        "step control and rollback)")
    r.add_argument("--interface-jacobian", action="store_true",
                   help="scenarios with a rigid load: the actuator's dF_dx, dF_dv reach the load, which steps "
                        "first (stable at coarse steps: crowd_air at 5 ms)")
    r.add_argument("--interface-impedance", action="store_true",
                   help="scenarios: the actuator integrates the piston motion with the load's effective mass and "
                        "force, the load follows with the actuator's mean force (accurate at coarse steps: "
                        "docs/architecture.md 'Coupling against the step size')")
    r.add_argument("--single-rate", action="store_true",
                   help="step every component at the system step (default: each at its own step, e.g. the "
                        "controller at its sample_time; same results, docs/architecture.md 'Multirate')")
    r.add_argument("--rtol", type=float, default=1e-3, help="adaptive: relative tolerance of the coupling error")
    r.add_argument("--max-step", type=float, default=0.05, help="adaptive: largest communication step [s]")
    r.add_argument("--sync", type=float, help="adaptive: never step across multiples of this period [s] "
                                              "(e.g. the controllers' sample time 0.01)")
    r.set_defaults(fn=cmd_run)

    c = sub.add_parser("compare", help="the controller-comparison gate: a scenario or a matrix x candidates",
                       parents=[common])
    c.add_argument("scenario", nargs="?", help="one scenario or .ssp/.ssd (or use --matrix)")
    c.add_argument("--matrix", help="matrix file (TOML: scenarios, baselines, rules) or 'default'")
    c.add_argument("--controller", action="append", help="candidate controller kind or FMU (repeatable)")
    c.add_argument("--baseline", help="baseline controller (default: the first --controller, with --matrix the "
                                      "matrix's baseline per scenario)")
    c.add_argument("--baseline-dir", help="a stored baseline folder (--save-baseline): every --controller is a "
                                          "candidate")
    c.add_argument("--baseline-metrics", help="metrics.json of a stored baseline run (one scenario)")
    c.add_argument("--save-baseline", metavar="DIR", help="store the baseline runs in DIR for later gates")
    c.add_argument("--max-energy-increase", type=float, help="pump energy to the stroke end, relative (0.02)")
    c.add_argument("--max-stroke-time-increase", type=float, help="stroke time, relative (0.05)")
    c.add_argument("--param", action="append", help="candidate controller parameter name=value (repeatable)")
    c.add_argument("--stop-time", type=float)
    c.add_argument("--timeout", type=float, help="wall-clock limit per run [s] (default 600)")
    c.add_argument("--workers", type=int, help="parallel runs (default: the machine's cores)")
    c.add_argument("--out", help="report folder (default results/compare)")
    c.add_argument("--force", action="store_true", help="replace --out even if it is not one of our results")
    c.add_argument("--no-plots", action="store_true")
    c.set_defaults(fn=cmd_compare)

    k = sub.add_parser("check-controller", parents=[common],
                       help="check a controller FMU: fmpy validation, the contract, smoke runs (cosim/gate/check.py)")
    k.add_argument("fmu", help="the controller FMU")
    k.add_argument("--scenario", default="crowd_air", help="scenario of the smoke runs (default crowd_air)")
    k.set_defaults(fn=cmd_check_controller)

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
    m.add_argument("--force", action="store_true", help="replace --out even if it is not one of our results")
    m.set_defaults(fn=cmd_multi)

    from cosim.machine_cmd import add_parser as add_machine_parser

    add_machine_parser(sub, common)  # machine new [FILE], machine check FILE

    from cosim.optimize_cmd import add_parser as add_optimize_parser

    add_optimize_parser(sub, common)  # optimize-switching (cosim/optimize_cmd.py)

    fa = sub.add_parser("family", help="family test: generated machines x shipped controllers (docs/family.md)",
                        parents=[common])
    fa.add_argument("--n", type=int, default=50, help="number of machines (default 50)")
    fa.add_argument("--seed", type=int, default=0, help="generator seed (default 0)")
    fa.add_argument("--controller", action="append", help="shipped controller kind (repeatable; default: all)")
    fa.add_argument("--workers", type=int, help="worker processes (default: the machine's cores)")
    fa.add_argument("--out", required=True, help="result folder (replaced)")
    fa.add_argument("--force", action="store_true", help="replace --out even if it is not one of our results")
    fa.set_defaults(fn=cmd_family)
    from cosim.sweep.command import add_parser as add_sweep_parser

    add_sweep_parser(sub, common)  # sweep SWEEP.toml --out DIR (docs/sweeps.md)
    return p


def main(argv: list[str] | None = None) -> int:
    args, rc = parse_args(build_parser(), argv)
    if args is None:
        return rc
    return guarded(lambda: args.fn(args), debug=args.debug or None)


if __name__ == "__main__":
    raise SystemExit(main())
