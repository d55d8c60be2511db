"""Rotating-beam frequencies (model.md s.4) and the rigid articulated blade formulas."""
import numpy as np
import pytest

from rotor_fmu.campbell import frequencies
from rotor_fmu.parameters import RotorParameters

# Wright et al. 1982 / Hodges & Rutkowski 1981: non-dimensional flap frequencies
TABLE = {0: (3.5160, 22.0345, 61.6972), 2: (4.1373, 22.6149, 62.2732), 4: (5.5850, 24.2733, 63.9668),
         6: (7.3604, 26.8091, 66.6839), 8: (9.2568, 29.9954, 70.2930), 10: (11.2023, 33.6404, 74.6493),
         12: (13.1701, 37.6031, 79.6145)}


def unit_beam(fidelity):
    # m = L = EI = 1, so omega_bar = omega and mu = Omega; Euler-Bernoulli (no rotary inertia)
    return RotorParameters(n_blades=1, radius=1.0, hub_radius=0.0, mass_per_length=1.0, EI_flap=1.0,
                           EI_lag=1e4, EA=1e9, GJ=1e3, rotary_inertia_flap=0, rotary_inertia_lag=0,
                           torsional_inertia=0, structural_damping=0, rotor_inertia=10,
                           flap_hinge="locked", lag_hinge="locked", fidelity=fidelity, n_modes=6,
                           n_elements=10, nominal_speed=6.0)


@pytest.mark.parametrize("fidelity", ["fe", "modal"])
@pytest.mark.parametrize("mu", sorted(TABLE))
def test_rotating_beam_flap_frequencies(fidelity, mu):
    f, labels = frequencies(unit_beam(fidelity), mu)
    flap = np.array([x for x, lab in zip(f, labels) if lab == "flap"][:3])
    assert np.allclose(flap, TABLE[mu], rtol=2e-3), (flap, TABLE[mu])


def test_lag_frequency_of_inextensible_beam_follows_flap_minus_omega():
    # omega_lag^2 = omega_flap^2 - Omega^2 for an inextensible beam with EI_lag = EI_flap
    p = unit_beam("fe").replace(EI_lag=1.0, EA=1e12)
    mu = 6.0
    f, labels = frequencies(p, mu)
    flap1 = [x for x, lab in zip(f, labels) if lab == "flap"][0]
    lag1 = [x for x, lab in zip(f, labels) if lab == "lag"][0]
    # Coriolis coupling with the axial motion lowers lag slightly: within 0.5 %
    assert lag1 == pytest.approx(np.sqrt(flap1 ** 2 - mu ** 2), rel=5e-3)


@pytest.mark.parametrize("k_flap,k_lag", [(0.0, 0.0), (18000.0, 5000.0)])
def test_rigid_articulated_blade_frequencies(k_flap, k_lag):
    R, e, m, Om = 5.5, 0.5, 7.3, 36.63
    p = RotorParameters(fidelity="rigid", rotary_inertia_flap=0, rotary_inertia_lag=0,
                        torsional_inertia=0, k_flap=k_flap, k_lag=k_lag, d_flap=0, d_lag=0)
    f, labels = frequencies(p, Om)
    eb, I_b = e / R, m * (R - e) ** 3 / 3
    nu_beta = np.sqrt(1 + 1.5 * eb / (1 - eb) + k_flap / (I_b * Om ** 2))
    nu_zeta = np.sqrt(1.5 * eb / (1 - eb) + k_lag / (I_b * Om ** 2))
    got = dict(zip(labels, f / Om))
    assert got["flap"] == pytest.approx(nu_beta, rel=1e-3)
    assert got["lag"] == pytest.approx(nu_zeta, rel=1e-3)


@pytest.mark.parametrize("omega", [0.0, 36.63, 50.0])
def test_torsion_frequency_with_the_propeller_moment(omega):
    """Uniform clamped-free torsion, blade spinning about the shaft: the turned section's
    inertia adds the restoring propeller moment Omega^2 (J_y - J_z) per length, so
    omega_tau^2 = omega_tau0^2 + Omega^2 (J_y - J_z)/J_x (classical; e.g. Bramwell, Done &
    Balmford, Helicopter Dynamics, 2nd ed. 2001, s. 8.4), omega_tau0 = (pi/2L) sqrt(GJ/J_x)."""
    p = RotorParameters(fidelity="fe", n_blades=1, flap_hinge="locked", lag_hinge="locked", n_elements=20,
                        structural_damping=0.0)
    L, Jx, Jy, Jz = p.blade_length, p.torsional_inertia, p.rotary_inertia_lag, p.rotary_inertia_flap
    f0 = [x for x, lab in zip(*frequencies(p, 0.0)) if lab == "torsion"][0]
    # the element's own discretisation error (linear torsion, 20 elements): 0.03 %
    assert f0 == pytest.approx(np.pi / (2 * L) * np.sqrt(p.GJ / Jx), rel=5e-4)
    f = [x for x, lab in zip(*frequencies(p, omega)) if lab == "torsion"][0]
    assert f ** 2 - f0 ** 2 == pytest.approx(omega ** 2 * (Jy - Jz) / Jx, rel=1e-3, abs=1e-6)


@pytest.mark.parametrize("fidelity", ["fe", "modal"])
def test_structural_damping_ratio_of_every_mode_at_rest_and_at_the_nominal_speed(fidelity):
    """Modal damping: with the hinges held, every mode of the blade at rest and spinning at
    nominal_speed has the damping ratio structural_damping (the gyroscopic coupling moves it by
    < 1 %); in between (damping interpolated in |Omega|) within a factor 1.6."""
    from rotor_fmu.campbell import frequencies as freqs
    p = RotorParameters(fidelity=fidelity, flap_hinge="locked", lag_hinge="locked", structural_damping=0.03)
    for omega in (0.0, p.nominal_speed):
        f, labels, zeta = freqs(p, omega, 8, damped=True, with_damping=True)
        assert len(f) == 8
        assert np.allclose(zeta, 0.03, rtol=1e-2), (omega, dict(zip(labels, zeta)))
    _, _, zeta = freqs(p, 0.5 * p.nominal_speed, 8, damped=True, with_damping=True)
    assert np.all((zeta > 0.03 / 1.6) & (zeta < 0.03 * 1.6)), zeta


def _modal_blade(p, split=True):
    """(basis, phi, M_e, K_e) of the modal blade of ``p``; split=False: the span not split into
    the uncoupled groups (the eigenvectors of the whole pencil, as before the split)."""
    from unittest import mock

    from rotor_fmu import basis as basis_module
    from rotor_fmu.rotor import fe_blade_model, modal_basis
    fe = basis_module.fe_basis(p)
    model = fe_blade_model(p, fe)
    with mock.patch.object(basis_module, "_split_span", (lambda U, groups: None) if not split
                           else basis_module._split_span):
        b, phi = modal_basis(p, fe, model)
    nh = model.n_hinge
    M, K = model.blade_matrices(p.basis_speed)
    return b, phi, M[nh:, nh:], K[nh:, nh:]


@pytest.mark.parametrize("scene", ["paper", "5 modes", "equal bending stiffness", "kane"])
def test_modal_directions_pure_in_the_uncoupled_groups(scene):
    """The untwisted blade's (K, M) do not couple its axial, lag, flap and torsion motions: each
    direction of the modal basis lies in one of them with exact zeros elsewhere (so S, R and H have
    structural zeros the kernel skips), spans what the whole pencil's eigenvectors span (to their
    numerical residue: 1e-10 on the paper blade, 3e-9 with equal bending stiffnesses, 1e-6 on Kane's
    blade with its flap 1e4 times stiffer), has the same frequencies and stays orthonormal in the mass."""
    from rotor_fmu.basis import uncoupled_groups
    from rotor_fmu.scenarios import kane_parameters
    p = {"paper": RotorParameters, "5 modes": lambda: RotorParameters(n_modes=5),
         "equal bending stiffness": lambda: RotorParameters(EI_lag=1.0e6, EI_flap=1.0e6),
         "kane": kane_parameters}[scene]()
    b, phi, M, K = _modal_blade(p)
    groups = uncoupled_groups(M, K)
    assert len(groups) == (3 if scene == "kane" else 4)   # Kane's blade has no torsion coordinates
    owner = np.array([[np.any(phi[rows, j] != 0) for rows in groups] for j in range(phi.shape[1])])
    assert np.all(owner.sum(axis=1) == 1), owner
    b0, phi0, _, _ = _modal_blade(p, split=False)
    assert phi.shape == phi0.shape
    # span(phi0) inside span(phi): the mass-weighted residue of the projection
    resid = phi0 - phi @ np.linalg.solve(phi.T @ M @ phi, phi.T @ M @ phi0)
    assert np.sqrt(np.max(np.einsum("ij,ik,kj->j", resid, M, resid))) < 1e-5
    assert np.allclose(b.frequencies, b0.frequencies, rtol=1e-8)
    assert np.allclose(phi.T @ M @ phi, np.eye(phi.shape[1]), atol=1e-12)
    # the foreshortening couples only the slopes of one bending plane: H is zero between groups
    g_of = owner.argmax(axis=1)
    cross = g_of[:, None] != g_of[None, :]
    assert np.all(b.H[:, cross] == 0.0)
    assert not np.all(b0.H[:, cross] == 0.0)    # the eigenvectors of the whole pencil mix at round-off


def test_split_span_refuses_a_span_that_mixes_the_groups():
    """A span whose shapes mix two uncoupled groups for real is not split (its eigenvectors then
    mix them too)."""
    from rotor_fmu.basis import _split_span
    groups = [np.array([0, 1]), np.array([2, 3])]
    U = np.linalg.qr(np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.0], [0.0, 0.0]]))[0]
    assert _split_span(U, groups) is None
    pure = np.linalg.qr(np.array([[1.0, 0.0], [0.3, 0.0], [0.0, 1.0], [0.0, 0.2]]))[0]
    B, owner = _split_span(pure, groups)
    assert list(owner) == [0, 1] and np.all(B[2:, 0] == 0) and np.all(B[:2, 1] == 0)
