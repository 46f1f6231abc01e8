"""Loads far beyond the machine (issue 11 item 11): the chamber port reliefs limit what they can,
the end stops hold, every joule is accounted, and operation beyond the rated pressure is flagged.

Before: a +-1e7 N load on the backhoe crowd (45 x its force capacity) ran with chamber pressures
of 920-4226 MPa, the piston 0.15 m through the end cap, and an energy-balance residual of
16-24 % of the load work."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from models.energy import energy_balance
from models.hydraulics import FourValveActuator
from models.hydraulics.chamber import END_STOP_D0, end_stop_force
from models.hydraulics.pump import RELIEF_DP_FULL
from models.machines import load_machine

M = load_machine("backhoe_crowd")


def _run(F_ext, T=2.0, machine=M):
    act = FourValveActuator(machine, mechanics=True, x0=0.4)
    y0 = act.get_state()
    rec = {k: [] for k in ("p_a", "p_b", "x", "v", "over_rated", "Q_port_relief_a", "Q_port_relief_b")}
    for _ in range(int(T / 1e-3)):
        o = act.step(1e-3, dict(i_sa=1.0, i_bt=1.2, p_s_cmd=20e6, F_ext=F_ext))
        for k in rec:
            rec[k].append(float(o[k]))
    return act, y0, {k: np.array(v) for k, v in rec.items()}


@pytest.mark.parametrize("F_ext", [1e7, -1e7])
def test_an_absurd_load_is_held_flagged_and_accounted(F_ext):
    act, y0, r = _run(F_ext)
    stroke = M.cylinder.stroke
    # the end stops hold: the piston ends at the cap it is pushed to, within the progressive contact
    end = 0.0 if F_ext > 0 else stroke
    assert abs(r["x"][-1] - end) < 6e-3 and abs(r["v"][-1]) < 1e-3
    assert -0.02 < r["x"].min() and r["x"].max() < stroke + 0.02  # the crash overshoot included (was 0.15 m)
    # the port relief of the loaded chamber opened; the flag says the rating was exceeded
    loaded = "a" if F_ext > 0 else "b"
    assert r[f"Q_port_relief_{loaded}"].max() > 1e-3
    assert r["over_rated"].any()
    # every joule: the balance closes to a small fraction of the work the load did
    eb = energy_balance(act, y0, act.get_state())
    assert abs(eb["residual"]) < 1e-3 * abs(eb["W_useful"]), eb
    assert eb["E_relief"] > 0.0


def test_normal_operation_never_opens_the_port_reliefs():
    # the crowd at its own loads: chamber pressures stay below the 29 MPa cracking pressure
    act, y0, r = _run(5e3, T=1.0)
    assert r["Q_port_relief_a"].max() == 0.0 and r["Q_port_relief_b"].max() == 0.0
    assert not r["over_rated"].any()
    eb = energy_balance(act, y0, act.get_state())
    assert abs(eb["residual"]) < 1e-5 * eb["E_pump"]


def test_port_relief_setting_follows_the_rated_pressure():
    # a lower rating (20 MPa) holds a blocked chamber below it: cracking at 19 MPa, fully open at 20
    m = dataclasses.replace(M, control=dataclasses.replace(M.control, p_chamber_max=20e6))
    act = FourValveActuator(m, mechanics=True, x0=0.4)
    peak = 0.0
    for _ in range(1500):
        o = act.step(1e-3, dict(p_s_cmd=3e6, F_ext=1.5e5))  # valves closed, 150 kN on the piston
        peak = max(peak, o["p_a"])
    assert m.control.p_chamber_max - RELIEF_DP_FULL < o["p_a"] < m.control.p_chamber_max * 1.05
    assert o["Q_port_relief_a"] > 0 and peak < 1.2 * m.control.p_chamber_max


def test_progressive_end_stop_golden():
    # F = k d (1 + (d/d0)^2): at d = d0 twice the linear force; below d0/10 within 1 % of it
    stop = M.end_stop
    s = M.cylinder.stroke
    assert end_stop_force(stop, s, -END_STOP_D0, 0.0) == pytest.approx(2 * stop.stiffness * END_STOP_D0)
    assert end_stop_force(stop, s, s + END_STOP_D0 / 10, 0.0) == pytest.approx(
        -stop.stiffness * END_STOP_D0 / 10, rel=0.011)
    assert end_stop_force(stop, s, 0.3, 5.0) == 0.0


def test_the_co_simulation_of_an_absurd_load(fmu_dir, tmp_path):
    # through the FMUs: the adaptive step (rollback) resolves the crash into the end cap; the
    # port relief holds the head chamber at its rating; metrics say how long it was exceeded
    import json

    from cosim.cli import main

    args = ["run", "crowd_air", "--fmu-dir", str(fmu_dir), "-q", "--no-plots", "--stop-time", "1.2",
            "--table", "0 0 0; 0.2 0.1389 0; 0.5 0.1389 1e7; 3 0.1389 1e7"]
    assert main(args + ["--scheme", "adaptive", "--max-step", "1e-3", "--sync", "0.01",
                        "--out", str(tmp_path / "a")]) == 0
    m = json.loads((tmp_path / "a" / "metrics.json").read_text())["metrics"]
    assert m["p_a_max"] < M.control.p_chamber_max and "t_over_rated" in m
    assert -6e-3 < m["x_end"] < 0.0  # held at the head-end cap
