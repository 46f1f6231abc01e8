"""Wall time per simulated second: TR-BDF2 step(dt = 1 ms) vs the scipy Radau reference (same run).

Also: the monolithic ActuatorLoadPlant (rigid load and 2-mode beam) against
its combined-ODE Radau reference, and the cost of get_state/set_state (the
restore re-evaluates one Jacobian) relative to one step.

Run: .venv/bin/python benchmarks/bench_actuator.py
"""
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from models.hydraulics import FourValveActuator, current_for_conductance  # noqa: E402
from models.hydraulics.reference import simulate_reference, simulate_stepper  # noqa: E402
from models.machines import load_machine  # noqa: E402
from models.plant import ActuatorLoadPlant, simulate_plant_reference  # noqa: E402


def main():
    T, dt = 2.0, 1e-3
    state_rows = []
    print(f"{'machine':22s} {'mode':5s} {'step s/sim-s':>13s} {'Radau s/sim-s':>14s} {'ratio':>7s}")
    for name in ("backhoe_crowd", "telehandler_extender"):
        m = load_machine(name)
        V = m.valves
        c = lambda vp, f, fwd=True: current_for_conductance(vp, f * vp.K_max, forward=fwd)  # noqa: E731
        modes = {
            "PE": dict(i_sa=c(V.sa, 0.6), i_bt=c(V.bt, 0.6), i_sb=0.0, i_at=0.0, p_s_cmd=12e6, F_ext=5e3),
            "HSRE": dict(i_sa=c(V.sa, 1.0), i_sb=c(V.sb, 1.0, False), i_at=0.0, i_bt=0.0, p_s_cmd=12e6,
                         F_ext=5e3),
        }
        for mode, on in modes.items():
            off = dict(on, i_sa=0.0, i_sb=0.0, i_at=0.0, i_bt=0.0)
            sch = lambda t, on=on, off=off: on if t < 0.5 * T else off  # noqa: E731
            a = FourValveActuator(m, x0=0.1 * m.cylinder.stroke)
            t0 = time.perf_counter()
            simulate_stepper(a, sch, T, dt)
            ts = (time.perf_counter() - t0) / T
            b = FourValveActuator(m, x0=0.1 * m.cylinder.stroke)
            t0 = time.perf_counter()
            simulate_reference(b, sch, T, dt)
            tr = (time.perf_counter() - t0) / T
            print(f"{name:22s} {mode:5s} {ts:13.3f} {tr:14.3f} {tr / ts:7.2f}")
            if mode == "PE":
                t0 = time.perf_counter()
                for _ in range(200):
                    a.step(dt, on)
                t_step = (time.perf_counter() - t0) / 200
                s = a.get_state()
                t0 = time.perf_counter()
                for _ in range(200):
                    a.set_state(s)
                    a.get_state()
                t_rs = (time.perf_counter() - t0) / 200
                state_rows.append((name, t_step, t_rs))
    # monolithic plant
    m = load_machine("telehandler_boom")
    V = m.valves
    on = dict(i_sa=current_for_conductance(V.sa, 0.5 * V.sa.K_max),
              i_bt=current_for_conductance(V.bt, 0.5 * V.bt.K_max), i_sb=0.0, i_at=0.0, p_s_cmd=14e6)
    off = dict(on, i_sa=0.0, i_bt=0.0)
    sch = lambda t: on if t < 0.5 * T else off  # noqa: E731
    for load in ("rigid", "beam"):
        p = ActuatorLoadPlant(m, load, x0=0.3)
        t0 = time.perf_counter()
        for k in range(int(round(T / dt))):
            p.step(dt, sch(k * dt))
        ts = (time.perf_counter() - t0) / T
        q = ActuatorLoadPlant(m, load, x0=0.3)
        t0 = time.perf_counter()
        simulate_plant_reference(q, sch, T, dt)
        tr = (time.perf_counter() - t0) / T
        print(f"{'plant telehandler_boom':22s} {load:5s} {ts:13.3f} {tr:14.3f} {tr / ts:7.2f}")
    print()
    print(f"{'machine':22s} {'step [ms]':>10s} {'get+set_state [ms]':>19s} {'ratio':>7s}")
    for name, t_step, t_rs in state_rows:
        print(f"{name:22s} {1e3 * t_step:10.3f} {1e3 * t_rs:19.3f} {t_rs / t_step:7.2f}")


if __name__ == "__main__":
    main()
