"""Blade discretisations behind the three fidelities: ``rigid``, ``modal``, ``fe``.

Every fidelity is the same :class:`BladeBasis`: arrays evaluated at the Gauss
points of the blade (span ``x`` from the hinge), with ``n`` elastic coordinates
eta.  A point of the blade sits, in the hinged (lag) frame, at

    s(x) = x e_x + S(x) eta - e_x h(x),     h = 1/2 eta^T H(x) eta        (model.md s.3)

``h`` is the foreshortening 1/2 int_0^x (v'^2 + w'^2); it is what turns the
centrifugal force into bending stiffness (the nonlinear strain
eps = u' + 1/2 (v'^2 + w'^2) in stretch coordinates).  Setting ``H = 0`` gives
the paper's linear model.

* ``fe``: the clamped finite-element mesh itself (:class:`rotor_fmu.beam.BladeMesh`).
* ``modal``: the same arrays projected on the ``n_modes`` lowest modes of the
  rotating, linearised FE blade at ``reference_speed``; ``H`` projected too, so
  the stiffening scales with the actual Omega^2 and keeps its quadratic coupling.
* ``rigid``: ``n = 0``; only the Gauss points carry mass.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg

from .beam import BladeMesh


@dataclass(frozen=True)
class BladeBasis:
    """Blade arrays at the Gauss points (g points, n elastic coordinates).

    x, weight: (g,) span [m] and quadrature weight [m]; S, R: (g, 3, n) translation
    and section-rotation shapes; H: (g, n, n) foreshortening; K, D: (n, n)
    stiffness and damping; tip: (3, n); tip_slopes: (2, n) (v', w') at the tip;
    labels: a name per coordinate.
    """

    x: np.ndarray
    weight: np.ndarray
    S: np.ndarray
    R: np.ndarray
    H: np.ndarray
    K: np.ndarray
    D: np.ndarray
    tip: np.ndarray
    tip_slopes: np.ndarray
    labels: tuple
    frequencies: np.ndarray | None = None   # modal: rad/s at the reference speed

    @property
    def n(self) -> int:
        return self.S.shape[-1]

    def project(self, phi: np.ndarray, labels, frequencies=None) -> "BladeBasis":
        """Galerkin projection eta = phi xi of every array."""
        return BladeBasis(
            x=self.x, weight=self.weight, S=self.S @ phi, R=self.R @ phi,
            H=np.einsum("im,gij,jn->gmn", phi, self.H, phi),
            K=phi.T @ self.K @ phi, D=phi.T @ self.D @ phi,
            tip=self.tip @ phi, tip_slopes=self.tip_slopes @ phi,
            labels=tuple(labels), frequencies=frequencies)


def fe_basis(p) -> BladeBasis:
    """Full FE blade: ``p.n_elements`` 12-DOF elements, root clamped in the hinged frame."""
    mesh = BladeMesh(p.blade_length, p.n_elements, p.EA, p.EI_flap, p.EI_lag, p.GJ,
                     torsion=p.torsional_inertia > 0)
    H = mesh.H if p.stiffening else np.zeros_like(mesh.H)
    names = ("u", "v", "w", "tx", "ty", "tz")
    labels = tuple(f"{names[d % 6]}{d // 6}" for d in mesh.dofs)
    basis = BladeBasis(x=mesh.x, weight=mesh.w, S=mesh.S, R=mesh.R, H=H, K=mesh.K,
                       D=np.zeros_like(mesh.K), tip=mesh.tip, tip_slopes=mesh.tip_slopes,
                       labels=labels)
    if p.structural_damping > 0:
        omega1 = first_bending_frequency(basis, p)
        basis = replace(basis, D=(2.0 * p.structural_damping / omega1) * mesh.K)
    return basis


def rigid_basis(p) -> BladeBasis:
    """No elastic coordinates; the FE Gauss points carry the mass and the loads."""
    mesh = BladeMesh(p.blade_length, p.n_elements, p.EA, p.EI_flap, p.EI_lag, p.GJ, torsion=False)
    g = mesh.x.size
    z = np.zeros((g, 3, 0))
    return BladeBasis(x=mesh.x, weight=mesh.w, S=z, R=z.copy(), H=np.zeros((g, 0, 0)),
                      K=np.zeros((0, 0)), D=np.zeros((0, 0)), tip=np.zeros((3, 0)),
                      tip_slopes=np.zeros((2, 0)), labels=())


def section_inertia(p) -> np.ndarray:
    """Section mass inertia per length about (x, y, z) of the hinged frame [kg m].

    Rotation components are (torsion, -w', v'): x polar, y lag slope, z flap slope.
    """
    return np.array([p.torsional_inertia, p.rotary_inertia_lag, p.rotary_inertia_flap])


def elastic_mass(basis: BladeBasis, p) -> np.ndarray:
    """Undeformed mass matrix of the elastic coordinates, int m S^T S + R^T J R dx."""
    m = p.mass_per_length * basis.weight
    J = section_inertia(p)
    return (np.einsum("g,gai,gaj->ij", m, basis.S, basis.S)
            + np.einsum("g,a,gai,gaj->ij", basis.weight, J, basis.R, basis.R))


def first_bending_frequency(basis: BladeBasis, p) -> float:
    """Lowest non-rotating frequency of the clamped blade [rad/s] (damping reference)."""
    lam = scipy.linalg.eigh(basis.K, elastic_mass(basis, p), eigvals_only=True,
                            subset_by_index=[0, 0])
    return float(np.sqrt(max(lam[0], 1e-300)))


def modal_basis(p) -> BladeBasis:
    """Elastic coordinates from the ``p.n_modes`` lowest rotating modes of the FE blade.

    The modes are those of blade 1 spinning at ``p.reference_speed`` with its hinges
    as configured (free hinges keep their springs), from the FE model's own mass and
    linearised stiffness (elastic + hinge springs + centrifugal stiffening and in-plane
    softening, by complex-step differentiation of the FE forces), so the modal and the
    FE model share one set of equations.  With free hinges, the modes dominated by
    the hinge angles are the rigid flap/lag motions, already carried by phi and theta:
    they are dropped, and the bending part (eta) of the remaining modes spans the
    basis.  (Clamped-root modes would be almost collinear with the rigid hinge
    rotation once centrifugal stiffening straightens them, which makes the mass
    matrix ill-conditioned and the equations needlessly stiff.)
    """
    from .parameters import ParameterError
    from .rotor import RotorModel  # the FE blade model builds the rotating stiffness

    fe = fe_basis(p)
    if p.n_modes > fe.n:
        raise ParameterError("n_modes", p.n_modes, f"[1, {fe.n}] (elastic DOFs of the FE blade)")
    single = p.replace(n_blades=1, drive="speed", fidelity="fe", phi0=0.0, theta0=0.0,
                       rotor_inertia=max(p.rotor_inertia,
                                         1.0 + p.mass_per_length * p.radius ** 3))
    model = RotorModel(single, basis=fe)
    M, K = model.blade_matrices(p.reference_speed)
    nh = model.n_hinge
    lam, modes = scipy.linalg.eigh(K, M, subset_by_index=[0, p.n_modes + nh - 1])
    if nh:
        hinge_share = np.einsum("ij,ik,kj->j", modes[:nh], M[:nh, :], modes)
        keep = np.sort(np.argsort(hinge_share)[:p.n_modes])
        modes, lam = modes[:, keep], lam[keep]
    phi = modes[nh:]
    if p.static_correction:
        corr = _static_corrections(model, K, nh)
        # bending content only: an axial or torsional residue would enter the basis as a
        # stiff direction of its own (the first axial mode, ~1e3 rad/s) after orthonormalisation
        bending = np.array([lab[0] in "vw" or lab[:2] in ("ty", "tz") for lab in fe.labels])
        corr[~bending] = 0.0
        phi = np.hstack([phi, corr])
        # orthonormal basis of the span (drops a correction already inside it)
        U, sv, _ = np.linalg.svd(phi / np.linalg.norm(phi, axis=0), full_matrices=False)
        phi = U[:, sv > 1e-8 * sv[0]]
    # re-orient inside the span: orthonormal in the elastic mass, ordered by the
    # clamped-frequency of each direction (well-conditioned modal mass)
    M_ee, K_ee = M[nh:, nh:], K[nh:, nh:]
    _, rot = scipy.linalg.eigh(phi.T @ K_ee @ phi, phi.T @ M_ee @ phi)
    phi = phi @ rot
    tipvec = np.vstack([fe.tip, fe.tip_slopes]) @ phi
    sign = np.sign(tipvec[np.argmax(np.abs(tipvec), axis=0), np.arange(phi.shape[1])])
    phi = phi * np.where(sign == 0, 1.0, sign)
    labels = tuple(f"mode{i + 1}" for i in range(phi.shape[1]))
    return fe.project(phi, labels, frequencies=np.sqrt(np.abs(lam)) * np.sign(lam))


def _static_corrections(model, K, nh):
    """Elastic part of the static response of the spinning blade to a unit flapwise and a
    unit lagwise load with the aerodynamic span distribution (modal truncation
    augmentation: the root bending that a few modes miss next to a soft hinge)."""
    from .rotor import Inputs
    q, v = model.initial_state()
    out = []
    with model.unloaded():
        for load in (Inputs(aero_lift=1.0), Inputs(aero_drag=1.0)):
            model.inputs = load
            Q = model.blade_terms(0.0, q, v)[1][0, 1:]
            # least squares: a free hinge without spring at rest has no static stiffness
            out.append(np.linalg.lstsq(K, Q, rcond=None)[0][nh:])
    return np.array(out).T


def make_basis(p) -> BladeBasis:
    """The blade basis of the fidelity ``p.fidelity``."""
    return {"rigid": rigid_basis, "modal": modal_basis, "fe": fe_basis}[p.fidelity](p)
