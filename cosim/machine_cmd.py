"""``python -m cosim machine new [FILE]`` and ``python -m cosim machine check FILE`` (docs/machines.md).

``new`` writes the documented template (:data:`models.machines.template.TEMPLATE`; to stdout
without FILE).  ``check`` loads a machine file, lists every problem (exit 2) or prints the
quantities derived from it (exit 0): the values the loader derived from the datasheet forms,
the area ratio, the hydraulic natural frequency at mid stroke and the capability of the
discrete modes at the pump's pressure and flow.  Every number comes from
:mod:`models.machines.derived`; this module only formats.
"""
from __future__ import annotations

import math
import sys
from collections import Counter
from pathlib import Path

from cosim.errors import EXIT_OK, EXIT_USAGE, InputError
from cosim.fileio import atomic_write


def cmd_machine_new(args) -> int:
    from models.machines.template import TEMPLATE

    if not args.file:
        sys.stdout.write(TEMPLATE)
        return EXIT_OK
    out = Path(args.file)
    if out.is_dir():
        raise InputError(f"machine new: {str(out)!r} is a folder; give a file name ending in .toml")
    if out.suffix.lower() != ".toml":
        raise InputError(f"machine new: the file name must end in .toml, got {str(out)!r}")
    if out.exists() and not args.force:
        raise InputError(f"machine new: {str(out)!r} exists; --force replaces it")
    if not out.parent.is_dir():
        raise InputError(f"machine new: folder {str(out.parent)!r} does not exist")
    atomic_write(out, TEMPLATE)
    print(f"wrote {out}: replace the template values by your datasheet's, then "
          f"python -m cosim machine check {out}")
    return EXIT_OK


def _f(x: float, nd: int = 4) -> str:
    return "no pump flow" if math.isinf(x) else f"{x:.{nd}g}"


def cmd_machine_check(args) -> int:
    from models import units
    from models.machines import ParameterError, check_machine_file
    from models.machines.derived import summary

    machine, problems = check_machine_file(args.file)
    if problems:
        for p in problems:
            print(p, file=sys.stderr)
        print(f"{len(problems)} problem{'s' if len(problems) != 1 else ''} in {args.file}", file=sys.stderr)
        return EXIT_USAGE
    m = machine
    s = summary(m)
    cyl = m.cylinder
    kinds = Counter(src.kind for src in m.sources.values())
    print(f"machine {m.name}: {m.description}" if m.description else f"machine {m.name}")
    print("entries: " + ", ".join(f"{kinds[k]} {k}" for k in ("datasheet", "measured", "seed", "reconstructed",
                                                             "assumed") if kinds[k]))
    derived = [(k, src) for k, src in m.sources.items() if src.derived_from]
    if derived:
        print("derived from the datasheet forms:")
        for k, src in derived:
            print(f"  {k} = {src.raw:.6g} {src.unit}  ({src.note})")
    mm2 = lambda a: units.from_si(a, "mm^2")  # noqa: E731
    print(f"cylinder: A_a = {mm2(cyl.A_a):.6g} mm^2, A_b = {mm2(cyl.A_b):.6g} mm^2, "
          f"area ratio R = A_a/A_b = {s.R:.4f}, stroke {units.from_si(cyl.stroke, 'mm'):.6g} mm")
    ks = "/".join(f"{units.k_si_to_thesis(v.K_max):.6g}" for v in m.valves.as_tuple())
    print(f"pump: p_max {m.pump.p_max / 1e6:.4g} MPa, q_max {units.from_si(m.pump.q_max, 'L/min'):.4g} L/min; "
          f"valves K_max (sa/sb/at/bt) {ks} LPH/sqrt(MPa); load {m.load.mass:.6g} kg, "
          f"F_ext {m.load.F_ext / 1e3:.4g} kN")
    print(f"hydraulic natural frequency at mid stroke: omega_h = {s.omega_h:.4f} rad/s "
          f"({s.omega_h / (2 * math.pi):.3f} Hz)  [x = {s.x_mid * 1e3:.6g} mm, "
          f"V_a = {s.V_a * 1e3:.4g} L, V_b = {s.V_b * 1e3:.4g} L, "
          f"B = {m.fluid.bulk_modulus / 1e6:.4g} MPa, M = {m.load.mass:.6g} kg, k_h = {s.k_h / 1e6:.4g} MN/m]")
    print(f"mode capability at p_s = {s.p_s / 1e6:.4g} MPa, Q_max = {units.from_si(s.Q_max, 'L/min'):.4g} L/min, "
          f"p_r = {s.p_r / 1e6:.4g} MPa, K_max = {units.k_si_to_thesis(s.K_max):.6g} LPH/sqrt(MPa):")
    print(f"  {'mode':5s} {'F_max [kN]':>11s} {'v flow-limited':>15s} {'v at F = 0':>11s} "
          f"{'load [kN]':>10s} {'v at load':>10s}   (speeds in m/s)")
    for c in s.modes:
        print(f"  {c.mode.name:5s} {c.F_max / 1e3:11.4g} {_f(c.v_flow):>15s} {c.v_free:11.4g} "
              f"{c.F_load / 1e3:10.4g} {c.v_load:10.4g}" + ("  overrunning" if c.overrun else ""))
    print("  F_max: the largest load resisting the mode that it holds at zero speed (< 0: the mode needs an "
          "assisting load of at least |F_max|); load: load.F_ext resisting the mode's motion")
    if any(c.overrun for c in s.modes):
        print("  overrunning: the load drives the mode faster than the pump flow fills the fed chamber "
              "(it cavitates unless the outlet valve meters the motion)")
    if s.switch is not None:
        print(f"PE -> HSRE switching point (chapter VI): F = {s.switch[0] / 1e3:.4g} kN, v = {s.switch[1]:.4g} m/s")
    else:
        print(f"PE -> HSRE switching point: none ({s.switch_note})")
    from models.control import tuning

    F_1, F_2 = tuning.interp_band(m)
    stated = m.control.regen_load is not None
    try:
        lb = (f"load_bandwidth {tuning.load_bandwidth(m):.4g} rad/s "
              f"({'control.load_bandwidth of the file' if m.control.load_bandwidth is not None else 'rule'})")
    except ParameterError as e:  # a flexible load without its calibration: no controller can be built
        lb, missing = "load_bandwidth: none", str(e)
    else:
        missing = None
    print(f"controller tuning (docs/tuning.md): LSRE force capability {tuning.lsre_force_capability(m) / 1e3:.4g} kN; "
          f"regen_load {tuning.regen_load(m) / 1e3:.4g} kN ({'control.regen_load of the file' if stated else 'rule'}); "
          f"ch9_3 band {F_1 / 1e3:.4g} .. {F_2 / 1e3:.4g} kN; "
          f"start-up search {tuning.search_rate(m) / 1e6:.3g} MPa/s; {lb}; accel_limit {tuning.accel_limit(m):.4g} m/s^2 "
          f"({'control.accel_limit of the file' if m.control.accel_limit is not None else 'rule'})")
    for w in s.warnings:
        print(f"warning: {w}")
    if missing is not None:
        print(missing, file=sys.stderr)
        print(f"1 problem in {args.file}", file=sys.stderr)
        return EXIT_USAGE
    print(f"ok: {args.file} loads" + (f" ({len(s.warnings)} warning{'s' if len(s.warnings) != 1 else ''})"
                                      if s.warnings else ""))
    return EXIT_OK


def add_parser(sub, common) -> None:
    """The ``machine`` command and its two subcommands (cosim.cli.build_parser)."""
    mp = sub.add_parser("machine", parents=[common],
                        help="machine files: write the template (new), load one and print what follows (check)")
    msub = mp.add_subparsers(dest="machine_cmd", required=True, metavar="{new,check}")
    n = msub.add_parser("new", parents=[common],
                        help="write the documented machine-file template (stdout without FILE)")
    n.add_argument("file", nargs="?", help="the .toml file to write")
    n.add_argument("--force", action="store_true", help="replace FILE if it exists")
    n.set_defaults(fn=cmd_machine_new)
    c = msub.add_parser("check", parents=[common],
                        help="load a machine file: every problem (exit 2), or R, natural frequency, mode capability")
    c.add_argument("file", help="a machine .toml file (or the name of a shipped machine)")
    c.set_defaults(fn=cmd_machine_check)
