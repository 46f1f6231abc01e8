"""How the cost of a run grows with the size of the system: wall time per simulated second
against the number of FMUs, the beam's modes and the actuators on one pump, each with a
straight-line fit and the largest deviation from it.

  FMUs       a chain of 1..16 trivial FMUs (y = u; benchmarks/bench_master.py builds it):
             the master's own cost per FMU;
  modes      boom_switch (Actuator + FlexibleBeam) with the beam's n_modes = 0..4;
  actuators  1..4 telehandler extender functions (duty, controller, actuator, load) on one
             Pump FMU (the wiring of cosim.multi, slots 1..n).

Every point is short (0.2-0.5 s simulated, 1 ms step, the master's defaults) and is the
minimum over ``--repeats`` runs (a shared machine: the least disturbed one).  Wall time is
stepping only (RunResult.wall_time - startup_time).  Deviation: |wall - fit| / fit.

Usage: python benchmarks/bench_growth.py [--fmu-dir build/fmu] [--repeats 3] [--quick]
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from cosim.master import simulate  # noqa: E402
from cosim.system import Component, System  # noqa: E402


def per_sim_second(system: System, stop_time: float, repeats: int, record=None) -> float:
    best = float("inf")
    for _ in range(repeats):
        r = simulate(system, record, stop_time=stop_time, progress=False)
        best = min(best, (r.wall_time - r.startup_time) / stop_time)
    return best


def table(title: str, unit: str, xs, ws, skip=(), why: str = "") -> None:
    """The points, the least-squares line through those not in ``skip`` and each one's deviation."""
    xs, ws = np.asarray(xs, float), np.asarray(ws, float)
    used = np.array([x not in skip for x in xs])
    b, a = np.polyfit(xs[used], ws[used], 1)
    fit = a + b * xs
    dev = np.abs(ws - fit) / fit
    print(f"\n{title}: wall s per simulated s = {a:.4f} + {b:.4f} x {unit}; largest deviation from the line "
          f"{100 * dev[used].max():.1f} %")
    print(f"  {unit:>10s} {'wall/sim s':>11s} {'fit':>8s} {'deviation':>10s}")
    for x, w, f, d, u in zip(xs, ws, fit, dev, used):
        print(f"  {x:10g} {w:11.4f} {f:8.4f} {100 * d:9.1f} %" + ("" if u else f"  (not in the fit: {why})"))


def fmu_chain(repeats: int, quick: bool) -> None:
    from bench_master import build_trivial, chain

    ns = (1, 4, 16) if quick else (1, 2, 4, 8, 12, 16)
    with tempfile.TemporaryDirectory(prefix="imhyd-bench-") as tmp:
        fmu = build_trivial(Path(tmp))
        t = 0.5
        per_sim_second(chain(fmu, 2, t), t, 1)  # warm-up
        ws = [per_sim_second(chain(fmu, n, t), t, repeats) for n in ns]
    table("chain of trivial FMUs (0.5 s)", "FMUs", ns, ws)


def beam_modes(fmu_dir: Path, repeats: int, quick: bool) -> None:
    from cosim.scenarios import build_system, default_record, scenario

    sc = scenario("boom_switch")
    modes = (0, 2, 4) if quick else (0, 1, 2, 3, 4)
    t = 0.3
    ws = []
    for m in modes:
        s = dataclasses.replace(sc, load_params={**sc.load_params, "n_modes": m})
        ws.append(per_sim_second(build_system(s, fmu_dir=fmu_dir), t, repeats, default_record(s)))
    # n_modes = 0 is the rigid beam: other dynamics (measured slower than 1 mode), not a smaller
    # instance of the same computation
    table("boom_switch, FlexibleBeam n_modes (0.3 s)", "modes", modes, ws, skip=(0,),
          why="rigid beam, other dynamics")


def pump_system(fmu_dir: Path, n: int) -> System:
    """n telehandler extender functions on one Pump FMU (slots 1..n)."""
    from cosim.multi import DEFAULT_TABLES, PUMP_MACHINE
    from cosim.scenarios import actuator_loop, controller_fmu

    machine = "telehandler_extender"
    comps, conns = [], []
    for k in range(1, n + 1):
        comps += [Component(f"duty{k}", fmu_dir / "DutyCycle.fmu", {"table": DEFAULT_TABLES["ext"]}),
                  Component(f"ctrl{k}", controller_fmu("pe", fmu_dir), {"machine": machine}, "sample_time")]
        conns += actuator_loop(f"duty{k}", f"ctrl{k}", f"act{k}", f"load{k}", supply=("pump", k))
    comps.append(Component("pump", fmu_dir / "Pump.fmu", {"machine": PUMP_MACHINE, "n_actuators": n}))
    for k in range(1, n + 1):
        comps += [Component(f"act{k}", fmu_dir / "Actuator.fmu", {"machine": machine}),
                  Component(f"load{k}", fmu_dir / "RigidMass.fmu", {"machine": machine})]
    return System(f"pump{n}", tuple(comps), tuple(conns), 1e-3, 1.0)


def actuators(fmu_dir: Path, repeats: int, quick: bool) -> None:
    ns = (1, 2, 4) if quick else (1, 2, 3, 4)
    t = 0.2
    rec = lambda n: ["pump.p_sys"] + [f"load{k}.x" for k in range(1, n + 1)]  # noqa: E731
    ws = [per_sim_second(pump_system(fmu_dir, n), t, repeats, rec(n)) for n in ns]
    table("telehandler extender functions on one pump (0.2 s)", "actuators", ns, ws)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fmu-dir", default=str(ROOT / "build" / "fmu"))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="three points per table")
    a = ap.parse_args()
    fmu_dir = Path(a.fmu_dir)
    if not (fmu_dir / "Actuator.fmu").is_file():
        print(f"no FMUs in {fmu_dir}: run `python build_fmu.py` first", file=sys.stderr)
        return 3
    fmu_chain(a.repeats, a.quick)
    beam_modes(fmu_dir, a.repeats, a.quick)
    actuators(fmu_dir, a.repeats, a.quick)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
