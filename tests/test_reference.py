"""Reference values of docs/equations.md §5 (tolerances: the printed precision)."""

import numpy as np
import pytest
import scipy.linalg

from vtfic.analysis import stability as st
from vtfic.control import ContactModelParams, ImpedanceParams
from vtfic.control import fdfe
from vtfic.control.impedance import discrete_matrices, expm

IMP, CON = ImpedanceParams(), ContactModelParams()


def test_contact_poles():
    m, b, k = CON.m_e, CON.b_e, CON.k_e
    poles = np.sort(np.roots([m, b, k]).real)
    np.testing.assert_allclose(poles, [-58.693, -1.2772], rtol=1e-4)


@pytest.mark.parametrize("dt, ref", [(1e-3, 3771.9), (5e-3, 2982.2), (10e-3, 2223.3), (50e-3, 210.9)])
def test_impact_closed_form_reference(dt, ref):
    assert fdfe.impact_coefficient(CON, dt) == pytest.approx(ref, abs=0.06)


@pytest.mark.parametrize("m_e", [66.7, 200.0, 1000.0, 1.0])  # over-, under- and near-critical damping
@pytest.mark.parametrize("dt", [1e-4, 1e-3, 2e-2])
def test_impact_against_expm(m_e, dt):
    c = ContactModelParams(m_e=m_e)
    a = np.array([[0.0, 1.0], [-c.k_e / c.m_e, -c.b_e / c.m_e]])
    x = scipy.linalg.expm(a * dt) @ np.array([0.0, 1.0])   # d(0) = 0, ḋ(0) = v_hit0 = 1
    y = c.k_e * x[0] + c.b_e * x[1]
    assert fdfe.impact_coefficient(c, dt) == pytest.approx(y, rel=1e-9)


def test_impact_critically_damped_and_initial_value():
    c = ContactModelParams(m_e=4000.0**2 / (4 * 5000.0))
    a = np.array([[0.0, 1.0], [-c.k_e / c.m_e, -c.b_e / c.m_e]])
    x = scipy.linalg.expm(a * 1e-3) @ np.array([0.0, 1.0])
    assert fdfe.impact_coefficient(c, 1e-3) == pytest.approx(c.k_e * x[0] + c.b_e * x[1], rel=1e-6)
    assert fdfe.impact_coefficient(CON, 1e-9) == pytest.approx(CON.b_e, rel=1e-4)  # y(0+) = b·v


def test_closed_loop_ic_poles():
    np.testing.assert_allclose(st.continuous_poles(IMP, CON).real, [-276.1, -5.611, -1.614], rtol=1e-3)


@pytest.mark.parametrize("T, ref", [(1e-3, 0.9984), (5e-3, 0.992), (7e-3, 1.033), (10e-3, 1.97)])
def test_euler_spectral_radius(T, ref):
    assert st.spectral_radius(IMP, CON, T) == pytest.approx(ref, abs=0.006)


@pytest.mark.parametrize("T, ref", [(1e-3, 4.6e-5), (2e-3, 1.9e-5), (5e-3, 2.7e-6)])
def test_k_max(T, ref):
    assert st.k_max(IMP, CON, T, 600.0) == pytest.approx(ref, rel=0.03)


def test_k_max_without_mass_term_is_far_looser():
    assert st.k_max(IMP, CON, 1e-3, 600.0, model="P2") == pytest.approx(1.6e-3, rel=0.03)


def test_zoh_stable_where_euler_diverges():
    for T in (1e-3, 5e-3, 10e-3):
        assert st.spectral_radius(IMP, CON, T, discretisation="zoh") < 1.0
    assert st.spectral_radius(IMP, CON, 10e-3, discretisation="euler") > 1.0


def test_popov_holds_and_frozen_gains_hurwitz():
    assert st.popov(IMP, CON)["holds"]
    for g in (1.0, 10.0, 1e3, 1e6):
        assert np.all(st.continuous_poles(IMP, CON, g).real < 0)


def test_expm_matches_scipy(rng):
    for _ in range(5):
        a = rng.normal(size=(4, 4)) * 30
        np.testing.assert_allclose(expm(a), scipy.linalg.expm(a), rtol=1e-9, atol=1e-9)


def test_zoh_matrices_match_continuous_solution():
    T = 2e-3
    phi, gamma = discrete_matrices(IMP, T, "zoh")
    a = np.array([[0, 1, 0], [0, 0, 1], [0, -IMP.K_d / IMP.M_d, -IMP.B_d / IMP.M_d]])
    np.testing.assert_allclose(phi, scipy.linalg.expm(a * T), rtol=1e-10, atol=1e-14)
    # γ = A⁻¹(Φ − I)b is singular here (A has a zero eigenvalue): check by quadrature instead
    taus = np.linspace(0, T, 2001)
    b = np.array([0, 0, 1 / IMP.M_d])
    integrand = np.array([scipy.linalg.expm(a * s) @ b for s in taus])
    np.testing.assert_allclose(gamma, np.trapezoid(integrand, taus, axis=0), rtol=1e-6, atol=1e-15)
