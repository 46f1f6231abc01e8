"""Co-simulation master speed: our master against a plain FMU2Slave loop, same FMUs, same run.

Prints wall time per simulated second and per communication step for
  * baseline: fmpy FMU2Slave.setReal / doStep / getReal per connection (the usual fmpy script),
  * cosim.master.simulate (preallocated ctypes arrays, grouped routes),
  * the plain models/ objects without FMI (lower bound: the physics itself).
Usage: python benchmarks/bench_cosim.py [--stop-time 1.0] [--fmu-dir build/fmu]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cosim.master import simulate  # noqa: E402
from cosim.system import Component, Connection, System  # noqa: E402

DT = 1e-3


def system(fmu_dir: Path, t_end: float) -> System:
    comps = (
        Component("duty", fmu_dir / "DutyCycle.fmu", {"table": "0 0 5000 0; 10 0 5000 0"}),
        Component("actuator", fmu_dir / "Actuator.fmu", {"machine": "backhoe_crowd", "x0": 0.1, "i_sa": 1.0,
                                                         "i_bt": 1.2, "p_s_cmd": 12e6}),
        Component("load", fmu_dir / "RigidMass.fmu", {"machine": "backhoe_crowd", "x0": 0.1}),
    )
    conns = (Connection("load.x", "actuator.x"), Connection("load.v", "actuator.v"),
             Connection("actuator.F_cyl", "load.F_cyl"), Connection("duty.F_ext", "load.F_ext"))
    return System("bench", comps, conns, DT, t_end)


def baseline(sys_: System) -> float:
    """The straightforward fmpy loop: FMU2Slave per instance, list-based get/set per value."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    slaves, mds = {}, {}
    for c in sys_.components:
        md = read_model_description(str(c.fmu))
        d = extract(str(c.fmu))
        s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=c.name)
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        for k, val in c.parameters.items():
            (s.setString if isinstance(val, str) else s.setReal)([vr[k]], [val])
        s.enterInitializationMode()
        s.exitInitializationMode()
        slaves[c.name], mds[c.name] = s, vr
    n = int(round(sys_.stop_time / DT))
    t0 = time.perf_counter()
    for k in range(n):
        t = k * DT
        for c in sys_.components:
            for con in sys_.connections:
                if con.dst_component == c.name:
                    val = slaves[con.src_component].getReal([mds[con.src_component][con.src_variable]])
                    slaves[c.name].setReal([mds[c.name][con.dst_variable]], val)
            slaves[c.name].doStep(t, DT)
    wall = time.perf_counter() - t0
    for s in slaves.values():
        s.terminate()
        s.freeInstance()
    return wall


def plain_models(t_end: float) -> float:
    from models.beam import RigidMass
    from models.hydraulics.actuator import FourValveActuator
    from models.machines import load_machine

    m = load_machine("backhoe_crowd")
    act = FourValveActuator(m, mechanics=False, x0=0.1)
    load = RigidMass.from_machine(m, x0=0.1)
    n = int(round(t_end / DT))
    t0 = time.perf_counter()
    F = 0.0
    for _ in range(n):
        o = act.step(DT, dict(i_sa=1.0, i_bt=1.2, p_s_cmd=12e6, x=load.x, v=load.v))
        F = o["F_cyl"]
        load.step(DT, F, 5000.0)
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--stop-time", type=float, default=1.0)
    ap.add_argument("--fmu-dir", default=str(ROOT / "build" / "fmu"))
    a = ap.parse_args()
    fmu_dir = Path(a.fmu_dir)
    if not (fmu_dir / "Actuator.fmu").is_file():
        print(f"no FMUs in {fmu_dir}: run `python build_fmu.py` first", file=sys.stderr)
        return 3
    s = system(fmu_dir, a.stop_time)
    n = int(round(a.stop_time / DT))
    w_base = baseline(s)
    res = simulate(s, ["load.x", "load.v"], progress=False)
    w_ours = res.wall_time
    w_step = res.wall_time - res.startup_time
    w_plain = plain_models(a.stop_time)
    print(f"{'variant':44s} {'wall s / sim s':>15s} {'us / step':>10s} {'vs baseline':>12s}")
    for label, w in (("baseline: FMU2Slave get/set/doStep loop", w_base),
                     ("cosim.master.simulate (incl. setup, recording)", w_ours),
                     ("cosim.master.simulate, stepping only", w_step),
                     ("plain models/ objects, no FMI", w_plain)):
        print(f"{label:44s} {w / a.stop_time:15.3f} {1e6 * w / n:10.1f} {w / w_base:12.2f}")
    print(f"FMI overhead of the master: {1e6 * (w_ours - w_plain) / n:.1f} us per step for 3 FMUs "
          f"({1e6 * (w_ours - w_plain) / n / 3:.1f} us per FMU step; stepping only "
          f"{1e6 * (w_step - w_plain) / n / 3:.1f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
