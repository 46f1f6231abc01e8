"""Finite-element modal model of the hinged-free beam with tip mass (thesis 7.3)."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from models.beam import BeamParameters, analytical_frequencies, modal_analysis, natural_frequencies
from models.beam.modal import assemble, hinged_free_tip_mass_equation
from models.machines import ParameterError

EI, M, L = 2.0e7, 100.0, 7.0


def test_free_beam_roots_are_the_classical_hinged_free_values():
    # tan(bL) = tanh(bL): bL = 3.9266, 7.0686, 10.2102 (Blevins, Formulas for natural
    # frequency and mode shape, table 8-1, pinned-free) -- a golden value independent of our code
    w = analytical_frequencies(EI, M, L, 0.0, 3)
    bL = np.sqrt(w * math.sqrt(M / EI)) * L
    np.testing.assert_allclose(bL, [3.9266, 7.0686, 10.2102], atol=2e-4)
    for x in bL:
        assert abs(math.tan(x) - math.tanh(x)) < 1e-8


def test_fe_matches_tan_equals_tanh_within_half_percent():
    fe = natural_frequencies(EI, M, L, 0.0, n_modes=3)
    an = analytical_frequencies(EI, M, L, 0.0, 3)
    assert np.all(np.abs(fe / an - 1.0) < 5e-3)
    assert np.all(np.abs(fe / an - 1.0) < 1e-5)  # what 40 elements actually give


@settings(max_examples=15)
@given(mu=st.floats(0.01, 20.0))
def test_fe_matches_tip_mass_transcendental_equation(mu):
    fe = natural_frequencies(EI, M, L, mu * M * L, n_modes=3)
    an = analytical_frequencies(EI, M, L, mu * M * L, 3)
    np.testing.assert_allclose(fe, an, rtol=1e-4)


def test_heavy_tip_mass_tends_to_pinned_pinned_beam():
    # mu -> inf: the tip becomes a pin, sin(bL) = 0
    fe = natural_frequencies(EI, M, L, 1e6 * M * L, n_modes=2)
    pinned = (np.array([1.0, 2.0]) * math.pi / L) ** 2 * math.sqrt(EI / M)
    np.testing.assert_allclose(fe, pinned, rtol=1e-3)


def test_convergence_with_mesh_refinement():
    mt = 0.5 * M * L
    an = analytical_frequencies(EI, M, L, mt, 3)
    errs = np.array([np.abs(natural_frequencies(EI, M, L, mt, 3, n_elements=n) / an - 1.0)
                     for n in (2, 4, 8, 16)])
    assert np.all(np.diff(errs, axis=0) < 0)  # monotone in every mode
    # Hermite cubics: frequency error O(h^4) -> about x16 per halving (>= 8 asserted)
    assert np.all(errs[2:-1] / errs[3:] > 8.0)
    assert np.all(errs[-1] < 1e-3)


def test_mass_normalisation_and_rigid_mode_orthogonality():
    p = BeamParameters(L, EI, M, tip_mass=300.0, tip_inertia=40.0, n_elements=30)
    mb = modal_analysis(p, 4)
    K, Mm, nodes = assemble(p)
    Phi = mb.shapes
    np.testing.assert_allclose(Phi.T @ Mm @ Phi, np.eye(4), atol=1e-9)          # eq 7.3
    np.testing.assert_allclose(Phi.T @ K @ Phi, np.diag(mb.omega**2), rtol=1e-9, atol=1e-9 * mb.omega[-1]**2)  # 7.4
    r = np.zeros(K.shape[0]); r[0::2] = nodes; r[1::2] = 1.0
    assert np.all(np.abs(r @ Mm @ Phi) < 1e-9 * math.sqrt(mb.J))             # rigid mode 7.6
    J = M * L**3 / 3 + 300.0 * L**2 + 40.0
    assert mb.J == pytest.approx(J, rel=1e-12)
    assert mb.S1 == pytest.approx(M * L**2 / 2 + 300.0 * L, rel=1e-12)
    assert np.all(Phi[0, :] == 0.0)                                           # hinge


@pytest.mark.slow  # > 1 s: not in `make test-fast`
def test_nonuniform_beam_constant_callables_equal_uniform_and_tapered_converges():
    u = natural_frequencies(EI, M, L, 200.0, 3)
    p = BeamParameters(L, lambda s: EI + 0 * s, lambda s: M + 0 * s, 200.0)
    np.testing.assert_allclose(modal_analysis(p, 3).omega, u, rtol=1e-12)
    # linearly tapered beam: root twice as stiff/heavy as the tip; compare with a fine mesh
    prof = dict(EI=lambda s: EI * (2 - s / L), mass_per_length=lambda s: M * (2 - s / L))
    ref = modal_analysis(BeamParameters(L, n_elements=160, tip_mass=200.0, **prof), 3).omega
    errs = [np.abs(modal_analysis(BeamParameters(L, n_elements=n, tip_mass=200.0, **prof), 3).omega / ref - 1).max()
            for n in (4, 8, 16)]
    assert errs[0] > errs[1] > errs[2] and errs[2] < 1e-4
    # taper lowers the mass near the tip relative to the root: J from quadrature is exact
    J = M * (2 * L**3 / 3 - L**3 / 4) + 200.0 * L**2
    assert modal_analysis(BeamParameters(L, tip_mass=200.0, **prof), 1).J == pytest.approx(J, rel=1e-12)


def test_transcendental_equation_signs():
    assert hinged_free_tip_mass_equation(0.0, 1.0) == 0.0
    with pytest.raises(ParameterError, match="EI"):
        natural_frequencies(-1.0, M, L, 0.0)
    with pytest.raises(ParameterError, match="tip_mass"):
        natural_frequencies(EI, M, L, -5.0)
    with pytest.raises(ParameterError, match="mass_per_length"):
        BeamParameters(L, EI, lambda s: M - 20 * s)
