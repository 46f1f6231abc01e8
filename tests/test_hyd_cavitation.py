"""A cavitating stroke: dt = 1 ms TR-BDF2 stepper against the scipy Radau (rtol 1e-9) reference.

Scenario (backhoe crowd, rigid load 2000 kg): 0-0.2 s metered PE against
5 kN; 0.2-0.5 s the load turns overrunning (pulls the rod out with 12 kN)
while the inlet valve K_sa is nearly closed (5 % of K_max) and the outlet
K_bt half open: the head chamber cannot be filled, p_a falls to the vapour
floor and a void opens (cavitation).  At 0.5 s K_bt closes (the piston is
caught by the rod-side pressure and oscillates on the rod-side oil column,
the void stays) and K_sa opens to 30 %: the void is refilled from the supply,
collapses at about 1 s and p_a rises again.

Tolerances: velocity RMS error < 0.5 % of the peak velocity (the project's
accuracy target for dt = 1 ms, issue 2); cavitation time within one
communication step (1 ms): the floor is entered and left inside a step, so a
sampled co-simulation cannot resolve the cavitation time better than that; the
measured difference is ~0.1 ms.  The void volume must be conserved (int net
inflow to chamber a within 0.1 % of the reference).
"""
import numpy as np
import pytest

from models.hydraulics import IDX, FourValveActuator, current_for_conductance
from models.hydraulics.chamber import pressure_from_state
from models.hydraulics.reference import simulate_reference, simulate_stepper
from models.machines import load_machine

T, DT = 1.5, 1e-3


def cavitation_schedule(m):
    V = m.valves
    c = lambda vp, f: current_for_conductance(vp, f * vp.K_max)  # noqa: E731
    base = dict(i_sa=c(V.sa, 0.05), i_bt=c(V.bt, 0.5), i_sb=0.0, i_at=0.0, p_s_cmd=5e6)

    def sch(t):
        if t < 0.2:
            return dict(base, F_ext=5e3)
        if t < 0.5:
            return dict(base, F_ext=-12e3)
        return dict(base, F_ext=-12e3, i_bt=0.0, i_sa=c(V.sa, 0.3))

    return sch


@pytest.fixture(scope="module")
def runs():
    m = load_machine("backhoe_crowd")
    sch = cavitation_schedule(m)
    a = FourValveActuator(m, x0=0.2 * m.cylinder.stroke)
    _, Ys, rec = simulate_stepper(a, sch, T, DT, record=("cavitation", "p_a"))
    b = FourValveActuator(m, x0=0.2 * m.cylinder.stroke)
    _, Yr = simulate_reference(b, sch, T, DT)
    return m, Ys, rec, Yr


def test_scenario_really_cavitates_and_recovers(runs):
    m, Ys, rec, Yr = runs
    pv = m.fluid.p_vapour
    flag = rec["cavitation"].astype(bool)
    k_on, k_off = np.nonzero(flag & (np.arange(flag.size) > 100))[0][[0, -1]]
    assert 0.2 < k_on * DT < 0.3  # enters when the load turns overrunning
    assert 0.9 < k_off * DT < 1.2  # the refilled void collapses
    assert not flag[-1] and rec["p_a"][-1] > 1e6
    assert rec["p_a"].min() == pytest.approx(pv, abs=1.0)  # never below the vapour floor
    assert Ys[-1, IDX["t_cav_a"]] > 0.5


def test_cavitating_run_matches_radau(runs):
    m, Ys, rec, Yr = runs
    v_s, v_r = Ys[:, 1], Yr[:, 1]
    vpk = np.abs(v_r).max()
    rms = np.sqrt(np.mean((v_s - v_r) ** 2))
    assert rms < 0.005 * vpk, (rms, vpk)
    # cavitation time of the head chamber (and the short start-up dip of the rod chamber)
    for n in ("t_cav_a", "t_cav_b"):
        assert abs(Ys[-1, IDX[n]] - Yr[-1, IDX[n]]) < DT, n
    # the sampled cavitation flag of the reference (state below the floor) agrees except
    # within one sample of the entry and exit
    flag_r = (Yr[:, 2] < m.fluid.p_vapour) | (Yr[:, 3] < m.fluid.p_vapour)  # as the "cavitation" output
    assert np.count_nonzero(flag_r != rec["cavitation"].astype(bool)) <= 4
    # void volume / mass conservation and pump energy
    assert Ys[-1, IDX["Vin_a"]] == pytest.approx(Yr[-1, IDX["Vin_a"]], rel=1e-3)
    assert Ys[-1, IDX["E_pump"]] == pytest.approx(Yr[-1, IDX["E_pump"]], rel=5e-3)
    pa_r = np.array([pressure_from_state(m.fluid, w)[0] for w in Yr[:, 2]])
    assert np.sqrt(np.mean((rec["p_a"] - pa_r) ** 2)) < 0.005 * np.abs(pa_r).max()
