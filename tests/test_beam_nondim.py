"""Non-dimensional reduced actuator-beam model (thesis 7.5-7.7, 8.8)."""
import itertools

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from models.beam import ConstantArmLinkage, FlexibleBeamLoad, FlexibleBeamParameters, coupled_eigenvalues, metrics
from models.beam.nondim import (CHAPTER7_STUDY, ChamberActuator, NondimGroups, characteristic_polynomial,
                                dimensional_from_groups, pe_to_hsre_programme, phsre_programme,
                                simulate_reduced)
from models.machines import ParameterError


def _sorted(ev):
    ev = np.asarray(ev)
    return ev[np.lexsort((ev.real, ev.imag))]


def _pressure_form_matrix(g):
    """Linear 5-state model written directly from eq. 7.32, 7.33, 7.35, 7.39 (flows as
    inputs, set to 0): y = (Z, Z', Omega, p_a, p_b). Independent of reduced_matrices."""
    R, kc = g.R, g.K_C
    A = np.zeros((5, 5))
    A[0, 1] = 1.0
    A[1, :] = [-g.K_B1**2, -2 * g.zeta_1 * g.K_B1, 0.0, R / g.K_M1, -1.0 / g.K_M1]
    A[2, 3], A[2, 4] = R, -1.0
    A[3, :] = [0.0, -R / kc, -R / kc, 0.0, 0.0]
    A[4, :] = [0.0, 1.0 / kc, 1.0 / kc, 0.0, 0.0]
    return A


GRID = list(itertools.product([0.5, 2.0, 4.0, 10.0], [0.2, 0.5, 2.0], [0.05, 0.1, 0.4]))


@pytest.mark.parametrize("K_B1,K_M1,K_C", GRID)
def test_eigenvalues_equal_roots_of_rederived_7_43(K_B1, K_M1, K_C):
    for zeta, R in ((0.6, 1.69), (0.05, 2.0)):
        g = NondimGroups(K_B1, K_M1, K_C, zeta, R)
        ev = coupled_eigenvalues(K_B1, K_M1, K_C, zeta, R)
        roots = np.roots(characteristic_polynomial(g))
        np.testing.assert_allclose(_sorted(ev), _sorted(roots), rtol=1e-7, atol=1e-9)
        # the pressure form has the same four plus one zero (K_C (p_a + R p_b)' = flows only)
        ev5 = np.linalg.eigvals(_pressure_form_matrix(g))
        ev5 = ev5[np.argsort(np.abs(ev5))]
        assert abs(ev5[0]) < 1e-9
        np.testing.assert_allclose(_sorted(ev5[1:]), _sorted(roots), rtol=1e-7, atol=1e-9)


def test_printed_7_43_without_squares_is_wrong():
    g = CHAPTER7_STUDY
    r2 = 1 + g.R**2
    printed = [g.K_C, 2 * g.zeta_1 * g.K_B1 * g.K_C, g.K_B1 * g.K_C + r2 * (1 + 1 / g.K_M1),
               2 * g.zeta_1 * g.K_B1 * r2, g.K_B1 * r2]
    ev = coupled_eigenvalues(g.K_B1, g.K_M1, g.K_C, g.zeta_1, g.R)
    assert np.max(np.abs(_sorted(np.roots(printed)) - _sorted(ev))) > 0.1


def _dimensional_beam(d):
    link = ConstantArmLinkage(L_a=d.L_a, cos_gamma=d.cos_gamma, beam_length=d.beam.length)
    p = FlexibleBeamParameters(beam=d.beam, n_modes=1, zeta=(d.zeta_1,), gravity=0.0, external_at_tip=False)
    return FlexibleBeamLoad(p, link)


def test_group_mapping_round_trip_and_dimensional_eigenvalues():
    for g in (CHAPTER7_STUDY, NondimGroups(3.0, 0.3, 0.3, 0.1, 1.4)):
        d = dimensional_from_groups(g)
        back = d.groups()
        for k in ("K_B1", "K_M1", "K_C", "zeta_1", "R"):
            assert getattr(back, k) == pytest.approx(getattr(g, k), rel=1e-9)
        # FE beam really has the mapped first frequency and rod-eye amplitude
        beam = _dimensional_beam(d)
        assert beam.modal.omega[0] == pytest.approx(d.omega_1, rel=1e-7)
        assert beam.modal.J == pytest.approx(d.J, rel=1e-12)
        # linearised dimensional system (beam derivatives + chamber equations, K = 0)
        act = ChamberActuator(A_a=d.R * d.A_b, A_b=d.A_b, V=d.V, beta=d.beta, P_s=d.P_s)

        def rhs(y):
            yb, pa, pb = y[:4], y[4], y[5]
            x, v = beam.outputs(yb)
            dyb = beam.derivatives(0.0, yb, act.force(pa, pb), 0.0)
            dpa, dpb = act.pressure_rates(pa, pb, v, (0.0, 0.0, 0.0, 0.0))
            return np.concatenate([dyb, [dpa, dpb]])

        scale = np.array([1e-3, 1e-3, 1e-2, 1e-2, 1e5, 1e5])
        Jac = np.column_stack([(rhs(scale * e) - rhs(-scale * e)) / 2 for e in np.eye(6)]) / scale
        ev = np.linalg.eigvals(Jac) / d.omega_r
        ev = ev[np.argsort(np.abs(ev))]
        assert np.all(np.abs(ev[:2]) < 1e-6)  # theta itself and p_a + R p_b
        np.testing.assert_allclose(_sorted(ev[2:]), _sorted(coupled_eigenvalues(
            g.K_B1, g.K_M1, g.K_C, g.zeta_1, g.R)), rtol=1e-6, atol=1e-6)


def test_chapter7_study_both_ways():
    """Non-dimensional run vs the dimensional FE beam + chamber equations, mapped back."""
    g = CHAPTER7_STUDY
    prog = pe_to_hsre_programme()
    T_end = 30.0
    nd = simulate_reduced(g, prog, T_end, n_out=601)
    d = dimensional_from_groups(g)
    beam = _dimensional_beam(d)
    act = ChamberActuator(A_a=d.R * d.A_b, A_b=d.A_b, V=d.V, beta=d.beta, P_s=d.P_s)
    kscale = d.conductance_scale()

    def rhs(t, y):
        yb, pa, pb = y[:4], y[4], y[5]
        _, v = beam.outputs(yb)
        K = tuple(k * kscale for k in prog(t / d.t_r))
        dpa, dpb = act.pressure_rates(pa, pb, v, K)
        return np.concatenate([beam.derivatives(t, yb, act.force(pa, pb), 0.0), [dpa, dpb]])

    t = nd["T"] * d.t_r
    sol = solve_ivp(rhs, (0, t[-1]), np.zeros(6), t_eval=t, method="LSODA", rtol=1e-9, atol=1e-12,
                    max_step=0.05 * d.t_r)
    assert sol.success
    s = d.scale_rot
    Omega = s * d.L_a * sol.y[2] / d.omega_r        # dPhi/dT = scale L_a dtheta/dt / omega_r
    Z1 = s * d.phi_a * sol.y[1]
    np.testing.assert_allclose(Omega, nd["Omega"], atol=2e-4 * np.max(nd["Omega"]))
    np.testing.assert_allclose(Z1, nd["Z1"], atol=2e-3 * np.max(np.abs(nd["Z1"])))
    np.testing.assert_allclose(sol.y[4] / d.P_s, nd["p_a"], atol=2e-4)


def _event_metrics(prog):
    r = simulate_reduced(CHAPTER7_STUDY, prog, 60.0)
    T = r["T"]
    dip = metrics.velocity_dip(T, r["Omega"], prog.T_event, pre_window=4.0)
    zpk = metrics.peak(T, r["Z1"], prog.T_event)
    # oscillation: sign changes of dZ1/dT and RMS of dZ1/dT within 15 units after the event
    w = (T > prog.T_event) & (T < prog.T_event + 15)
    turns = int(np.sum(np.diff(np.sign(r["dZ1"][w])) != 0))
    return r, dip, zpk, (turns, metrics.rms(T, r["dZ1"], prog.T_event, prog.T_event + 15))


def test_fig_7_3_abrupt_switch_dips_and_phsre_does_not():
    r1, dip1, z1, turns1 = _event_metrics(pe_to_hsre_programme())
    r2, dip2, z2, turns2 = _event_metrics(phsre_programme())
    # both reach the same HSRE speed, about twice the PE speed
    assert r1["Omega"][-1] == pytest.approx(r2["Omega"][-1], rel=1e-4)
    assert r1["Omega"][-1] > 1.8 * dip1["v_pre"]
    # PE -> HSRE: marked dip (the beam slows to ~60 % of its PE speed) and Z1 swings
    assert dip1["relative"] > 0.3
    assert turns1[0] >= 3 and metrics.velocity_dip(r1["T"], r1["Z1"], 20.0)["v_min"] < -0.02
    # PHSRE: Omega never drops below its value before the change, Z1 small and slow
    assert dip2["relative"] < 0.005
    assert z1 > 5 * z2
    assert turns1[1] > 5 * turns2[1]


def test_no_gap_no_dip():
    """The dip comes from the interrupted rod-side flow path (thesis 8.8)."""
    _, dip, _, _ = _event_metrics(pe_to_hsre_programme(T_gap=0.0))
    assert dip["relative"] < 0.005


def test_bad_groups_raise():
    with pytest.raises(ParameterError, match="K_C"):
        coupled_eigenvalues(2.0, 0.5, 0.0, 0.6, 1.7)
    with pytest.raises(ParameterError, match="K_M1"):
        dimensional_from_groups(NondimGroups(2.0, 1e-3, 0.1, 0.6, 1.7))
