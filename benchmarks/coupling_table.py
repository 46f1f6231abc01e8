"""What the coupling costs against the step size: error against a reference and wall time, per scheme.

crowd_air (duty, controller, Actuator, RigidMass): reference = the same system at a 0.1 ms
communication step (no monolithic FMU of a rigid load exists; the coupling error vanishes as
the step does).  boom_switch (duty, controller, Actuator, FlexibleBeam): reference = the
monolithic ActuatorBeam FMU (actuator and beam in one integrator) with the same duty cycle
and controller, at 1 ms.

Errors: piston velocity RMS difference / peak velocity of the reference (load.v, on the
reference's time grid), over the whole run and over the stroke (until 0.98 of the reference's
stroke time: the end-cap impact is a sharp event each scheme resolves at its own time), and
the relative difference of the pump energy at the end and at that time ("over the stroke";
the whole run where the stroke does not end).  The event column: the time of the event that
decides the rest of the run (crowd: the stroke time, x at 0.98 of the stroke; boom: the sample
at which the controller switches from PE to HSRE).  "interface-jacobian": Gauss-Seidel with the
Actuator's dF_dx, dF_dv connected to the load, the load stepped first (rigid loads).
"impedance": the impedance coupling (build_system(impedance=True)): the Actuator integrates the
piston motion with the load's M_eff, F_load and restarts every step from the load's x, v; the
load follows with the Actuator's F_mean (and dF_dt, rigid loads).
Prints a markdown table; a run that diverges or fails is listed with its reason.

Usage: python benchmarks/coupling_table.py [--scenario crowd_air|boom_switch|both]
                                           [--steps 1e-3,2e-3,5e-3,1e-2] [--schemes impedance,...]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cosim.errors import CoSimError  # noqa: E402
from cosim.runs import run  # noqa: E402
from cosim.scenarios import SCENARIOS, build_system  # noqa: E402
from cosim.system import Component, Connection, System  # noqa: E402

SCHEMES = ("gauss-seidel", "gauss-seidel+x1", "jacobi", "jacobi+x1", "adaptive", "interface-jacobian", "impedance")
#: the coupling each scheme name asks build_system for (the others: none, plain Gauss-Seidel/Jacobi/adaptive)
COUPLING = {"interface-jacobian": {"jacobian": True}, "impedance": {"impedance": True}}


def monolithic_boom(fmu_dir: Path) -> System:
    """boom_switch with the ActuatorBeam FMU in place of Actuator + FlexibleBeam."""
    sc = SCENARIOS["boom_switch"]
    split = build_system(sc, None, fmu_dir)
    comps = [c for c in split.components if c.name in ("duty", "controller")]
    comps.append(Component("load", fmu_dir / "ActuatorBeam.fmu",
                           {"machine": sc.machine, "x0": sc.load_params["x0"], "hold": True}))
    conns = []
    for c in split.connections:
        src = c.src.replace("actuator.", "load.")
        dst = c.dst.replace("actuator.", "load.")
        if src.split(".")[0] == dst.split(".")[0] == "load":
            continue  # actuator <-> load inside the monolithic FMU
        if dst in ("load.F_cyl", "load.x", "load.v"):
            continue
        conns.append(Connection(src, dst))
    return System("boom_switch_monolithic", tuple(comps), tuple(conns), sc.step_size, sc.stop_time)


def errors(ref, res, t_stroke: float = np.inf) -> tuple[float, float, float, float]:
    """(velocity RMS / peak over the run, the same over the stroke, pump energy at the end, the same
    at 0.98 of the reference's stroke time): relative to the reference."""
    t, v_ref = ref.time, ref["load.v"]
    v = np.interp(t, res.time, res["load.v"])
    e_v = float(np.sqrt(np.mean((v - v_ref) ** 2)) / np.max(np.abs(v_ref)))
    sel = t < 0.98 * t_stroke
    e_s = float(np.sqrt(np.mean((v - v_ref)[sel] ** 2)) / np.max(np.abs(v_ref)))
    key = "actuator.E_pump" if "actuator.E_pump" in res.data else "load.E_pump"
    rkey = "actuator.E_pump" if "actuator.E_pump" in ref.data else "load.E_pump"
    t_s = min(0.98 * t_stroke, float(t[-1]))
    E_s = float(np.interp(t_s, res.time, res[key]) / np.interp(t_s, t, ref[rkey]) - 1.0)
    return e_v, e_s, float(res.final(key) / ref.final(rkey) - 1.0), E_s


def event_time(scenario: str, res, stroke: float) -> float:
    """crowd_air: the stroke time (x at STROKE_END of the stroke); boom_switch: the first recorded time
    in HSRE (the position switch's sample, one step after it at most)."""
    from cosim.metrics import STROKE_END, first_crossing

    if scenario == "boom_switch":
        mode = np.asarray(res["controller.mode"])
        hit = np.nonzero(mode == 3)[0]  # Mode.HSRE
        return float(res.time[hit[0]]) if hit.size else np.nan
    return float(first_crossing(res.time, res["load.x"], STROKE_END * stroke))


def scheme_of(name: str, h: float):
    if name == "adaptive":
        from cosim.algorithms import Adaptive

        return Adaptive(rtol=1e-2, h0=min(h, 1e-3), h_max=h, sync=0.01)
    return name


def table(scenario: str, steps, fmu_dir: Path, schemes=SCHEMES) -> list[str]:
    if scenario == "boom_switch":
        mono = monolithic_boom(fmu_dir)
        rec = ["load.v", "load.E_pump", "load.x", "controller.mode"]
        ref = run(mono, progress=False, record=rec, fmu_dir=fmu_dir).result
        ref_label = "monolithic ActuatorBeam FMU, 1 ms"
    else:
        ref = run(scenario, progress=False, step_size=1e-4, fmu_dir=fmu_dir).result
        ref_label = "the same system at 0.1 ms"
    t_end = SCENARIOS[scenario].stop_time
    from cosim.metrics import STROKE_END, first_crossing
    from models.machines import load_machine

    stroke = load_machine(SCENARIOS[scenario].machine).cylinder.stroke
    t_stroke = first_crossing(ref.time, ref["load.x"], STROKE_END * stroke)
    t_stroke = t_stroke if np.isfinite(t_stroke) else np.inf
    event = "stroke time" if scenario != "boom_switch" else "switch to HSRE"
    rows = [f"### {scenario} (reference: {ref_label}, wall {ref.wall_time:.1f} s, "
            f"{event} {event_time(scenario, ref, stroke):.3f} s)", "",
            "| scheme | step [ms] | velocity RMS / peak | same, over the stroke | pump energy | same, over the stroke | "
            f"{event} [s] | wall [s] | real-time factor | steps (rejected) |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for name in schemes:
        for h in steps:
            if name == "interface-jacobian" and SCENARIOS[scenario].load != "rigid":
                continue  # the FlexibleBeam takes no dF_dx/dF_dv inputs (docs/architecture.md: the impedance coupling)
            try:
                kw = COUPLING.get(name, {})
                r = run(scenario, progress=False, step_size=h, scheme="gauss-seidel" if kw else scheme_of(name, h),
                        fmu_dir=fmu_dir, **kw).result
                ev, es, de, des = errors(ref, r, t_stroke)
                rows.append(f"| {name} | {1e3 * h:g}{' (max)' if name == 'adaptive' else ''} | {100 * ev:.3f} % | "
                            f"{100 * es:.3f} % | {100 * de:+.3f} % | {100 * des:+.3f} % | "
                            f"{event_time(scenario, r, stroke):.3f} | {r.wall_time:.2f} | {t_end / r.wall_time:.1f} | "
                            f"{r.steps} ({r.rejected}) |")
            except CoSimError as exc:
                msg = str(exc).split(" (")[0][:110]
                rows.append(f"| {name} | {1e3 * h:g} | failed: {msg} | | | | | | | |")
            print(rows[-1], file=sys.stderr)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="both", choices=("crowd_air", "boom_switch", "both"))
    ap.add_argument("--steps", default="1e-3,2e-3,5e-3,1e-2")
    ap.add_argument("--schemes", default=",".join(SCHEMES), help="comma-separated subset of " + ", ".join(SCHEMES))
    ap.add_argument("--fmu-dir", default=str(ROOT / "build" / "fmu"))
    args = ap.parse_args(argv)
    steps = [float(s) for s in args.steps.split(",")]
    schemes = [s for s in args.schemes.split(",") if s]
    bad = sorted(set(schemes) - set(SCHEMES))
    if bad:
        ap.error(f"unknown scheme(s) {bad}; known: {', '.join(SCHEMES)}")
    names = ("crowd_air", "boom_switch") if args.scenario == "both" else (args.scenario,)
    for n in names:
        print("\n".join(table(n, steps, Path(args.fmu_dir), schemes)) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
