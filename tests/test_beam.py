"""Beam element against closed forms and Euler-Bernoulli cantilever frequencies."""
import numpy as np
import pytest
import scipy.linalg

from rotor_fmu.beam import (BladeMesh, element_mass, element_stiffness, shape_derivatives,
                            shape_functions)


def test_shape_functions_interpolate_nodal_values_and_slopes():
    l = 0.7
    N0, N1 = shape_functions(np.array([0.0, 1.0]), l)
    d0, d1 = shape_derivatives(np.array([0.0, 1.0]), l, 1)
    I = np.eye(12)
    # node i: u, v, w = dofs 0, 1, 2; node j: 6, 7, 8
    assert np.allclose(N0, I[[0, 1, 2]])
    assert np.allclose(N1, I[[6, 7, 8]])
    # slopes: v' = theta_z (dofs 5, 11), w' = -theta_y (dofs 4, 10)
    assert np.allclose(d0[1], I[5]) and np.allclose(d1[1], I[11])
    assert np.allclose(d0[2], -I[4]) and np.allclose(d1[2], -I[10])


def test_shape_functions_reproduce_a_cubic_exactly():
    l = 1.3
    f = lambda x: 0.3 - 0.2 * x + 0.7 * x ** 2 - 0.4 * x ** 3
    fp = lambda x: -0.2 + 1.4 * x - 1.2 * x ** 2
    qe = np.zeros(12)
    qe[[1, 5, 7, 11]] = f(0), fp(0), f(l), fp(l)
    xi = np.linspace(0, 1, 7)
    assert np.allclose(shape_functions(xi, l)[:, 1] @ qe, f(xi * l))


def test_element_matrices_match_closed_forms():
    l, EI, EA, GJ, m = 0.8, 2.0, 5.0, 3.0, 1.7
    K = element_stiffness(l, EA, EI, 7.0, GJ)
    # flap bending block (v_i, theta_zi, v_j, theta_zj)
    idx = [1, 5, 7, 11]
    Kb = EI / l ** 3 * np.array([[12, 6 * l, -12, 6 * l], [6 * l, 4 * l * l, -6 * l, 2 * l * l],
                                 [-12, -6 * l, 12, -6 * l], [6 * l, 2 * l * l, -6 * l, 4 * l * l]])
    assert np.allclose(K[np.ix_(idx, idx)], Kb)
    assert np.allclose(K[np.ix_([0, 6], [0, 6])], EA / l * np.array([[1, -1], [-1, 1]]))
    assert np.allclose(K[np.ix_([3, 9], [3, 9])], GJ / l * np.array([[1, -1], [-1, 1]]))
    M = element_mass(l, m)
    Mb = m * l / 420 * np.array([[156, 22 * l, 54, -13 * l], [22 * l, 4 * l * l, 13 * l, -3 * l * l],
                                 [54, 13 * l, 156, -22 * l], [-13 * l, -3 * l * l, -22 * l, 4 * l * l]])
    assert np.allclose(M[np.ix_(idx, idx)], Mb)
    assert np.allclose(M[np.ix_([0, 6], [0, 6])], m * l / 6 * np.array([[2, 1], [1, 2]]))


def test_cantilever_frequencies_match_euler_bernoulli():
    L, m, EI = 10.0, 1.2, 1.4e4
    mesh = BladeMesh(L, 10, EA=1e12, EI_flap=EI, EI_lag=1e3 * EI, GJ=1e9, torsion=False)
    M = np.einsum("g,gai,gaj->ij", m * mesh.w, mesh.S, mesh.S)
    lam = scipy.linalg.eigh(mesh.K, M, eigvals_only=True, subset_by_index=[0, 2])
    betaL = np.array([1.8751, 4.6941, 7.8548])
    analytic = betaL ** 2 * np.sqrt(EI / (m * L ** 4))
    assert np.allclose(np.sqrt(lam), analytic, rtol=1e-3)


def test_foreshortening_matrix_integrates_slope_squared():
    mesh = BladeMesh(2.0, 4, 1.0, 1.0, 1.0, 1.0, torsion=False)
    # v = c x^2 / 2 (clamped root, exact in Hermite cubics) gives h(x) = c^2 x^3 / 6
    c = 0.1
    q = np.zeros(mesh.n_dof)
    for node in range(1, 5):
        X = node * 0.5
        q[mesh.node_dof(node, 1)] = c * X ** 2 / 2
        q[mesh.node_dof(node, 5)] = c * X
    h = 0.5 * np.einsum("gij,i,j->g", mesh.H, q, q)
    assert np.allclose(h, c ** 2 * mesh.x ** 3 / 6)
