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
  rotating, linearised FE blade (``rotor.modal_basis``); ``H`` projected too, so
  the stiffening scales with the actual Omega^2 and keeps its quadratic coupling.
* ``rigid``: ``n = 0``; only the Gauss points carry mass.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .beam import BladeMesh, pitch_bending_matrices


@dataclass(frozen=True)
class BladeBasis:
    """Blade arrays at the Gauss points (g points, n elastic coordinates).

    x, weight: (g,) span [m] and quadrature weight [m]; S, R: (g, 3, n) translation
    and section-rotation shapes; H: (g, n, n) foreshortening; K, D: (n, n)
    stiffness and damping; tip: (3, n); tip_slopes: (2, n) (v', w') at the tip;
    labels: a name per coordinate.  The structural damping at rotor speed Omega is
    D_rest + (|Omega|/damping_speed) (D - D_rest) (:meth:`damping_at`).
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
    frequencies: np.ndarray | None = None   # modal: rad/s at the basis speed
    D_rest: np.ndarray | None = None        # damping of the blade at rest (None: D at every speed)
    damping_speed: float = 0.0              # rotor speed [rad/s] at which D holds
    K_pitch: np.ndarray | None = None       # (3, n, n) pitch-turned bending: see beam.pitch_bending_matrices

    @property
    def n(self) -> int:
        return self.S.shape[-1]

    def damping_at(self, omega):
        """Damping matrix at rotor speed ``omega``: modal damping of the blade at rest and at
        ``damping_speed``, interpolated linearly in |omega| (exact at both speeds; the
        rotating frequencies grow about linearly with the speed above the first ones)."""
        if self.D_rest is None or self.damping_speed <= 0:
            return self.D
        s = np.sqrt(omega * omega) / self.damping_speed       # |omega|, complex-step safe
        return self.D_rest + s * (self.D - self.D_rest)

    def project(self, phi: np.ndarray, labels, frequencies=None) -> "BladeBasis":
        """Galerkin projection eta = phi xi of every array."""
        return BladeBasis(
            x=self.x, weight=self.weight, S=self.S @ phi, R=self.R @ phi,
            H=np.einsum("im,gij,jn->gmn", phi, self.H, phi),
            K=phi.T @ self.K @ phi, D=phi.T @ self.D @ phi,
            tip=self.tip @ phi, tip_slopes=self.tip_slopes @ phi,
            labels=tuple(labels), frequencies=frequencies,
            D_rest=None if self.D_rest is None else phi.T @ self.D_rest @ phi,
            damping_speed=self.damping_speed,
            K_pitch=None if self.K_pitch is None else np.einsum("im,kij,jn->kmn", phi, self.K_pitch, phi))

    def stiffness_at(self, pitch):
        """Stiffness (nb, n, n) of blades pitched by ``pitch`` (nb,) [rad] (their principal
        bending axes turned; see rotor_fmu.beam.pitch_bending_matrices); K when no pitch data."""
        P0, Pc, Ps = self.K_pitch
        c2, s2 = np.cos(2 * pitch)[:, None, None], np.sin(2 * pitch)[:, None, None]
        return (self.K - P0)[None] + c2 * Pc[None] + s2 * Ps[None]

    def stiffness_rate(self, pitch):
        """d stiffness_at / d pitch (nb, n, n)."""
        _, Pc, Ps = self.K_pitch
        c2, s2 = np.cos(2 * pitch)[:, None, None], np.sin(2 * pitch)[:, None, None]
        return 2.0 * (c2 * Ps[None] - s2 * Pc[None])


def fe_basis(p) -> BladeBasis:
    """Full FE blade: ``p.n_elements`` 12-DOF elements, root clamped in the hinged frame.

    Undamped: the structural damping is set by :func:`modal_damping` once the
    rotating stiffness is known (``rotor.make_basis``).
    """
    mesh = BladeMesh(p.blade_length, p.n_elements, p.EA, p.EI_flap, p.EI_lag, p.GJ,
                     torsion=p.torsional_inertia > 0)
    H = mesh.H if p.stiffening else np.zeros_like(mesh.H)
    names = ("u", "v", "w", "tx", "ty", "tz")
    labels = tuple(f"{names[d % 6]}{d // 6}" for d in mesh.dofs)
    K_pitch = None
    if getattr(p, "aero_model", "prescribed") == "quasi-steady" and p.EI_flap != p.EI_lag:
        # pitch turns the principal bending axes (structural flap-lag coupling)
        hinge, R = p.hub_radius, p.radius
        K_pitch = pitch_bending_matrices(mesh, p.EI_flap, p.EI_lag,
                                         lambda x: p.pretwist * ((hinge + x) / R - 0.75))
    return BladeBasis(x=mesh.x, weight=mesh.w, S=mesh.S, R=mesh.R, H=H, K=mesh.K,
                      D=np.zeros_like(mesh.K), tip=mesh.tip, tip_slopes=mesh.tip_slopes,
                      labels=labels, K_pitch=K_pitch)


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


def modal_damping(M: np.ndarray, K: np.ndarray, zeta: float) -> np.ndarray:
    """Modal damping matrix D = M Phi diag(2 zeta omega_i) Phi^T M of the elastic coordinates.

    ``M``, ``K``: mass and (rotating, linearised) stiffness of the elastic
    coordinates with the hinges held; Phi their M-orthonormal modes, omega_i the
    frequencies.  Every mode of (K, M) then has the damping ratio ``zeta`` (the
    classical modal damping of a practitioner, instead of a stiffness-proportional
    damping referenced to one frequency, which damps mode i by zeta omega_i/omega_1).
    """
    if M.shape[0] == 0 or zeta == 0:
        return np.zeros_like(M)
    import scipy.linalg   # here, not at import: a model from a cached basis starts without scipy
    lam, phi = scipy.linalg.eigh(0.5 * (K + K.T), 0.5 * (M + M.T))
    omega = np.sqrt(np.clip(lam, 0.0, None))
    Mphi = M @ phi
    return (Mphi * (2.0 * zeta * omega)) @ Mphi.T


def uncoupled_groups(M: np.ndarray, K: np.ndarray) -> list:
    """The coordinates of (K, M) in groups that no entry of either matrix couples: the connected
    components of the pattern of M + K (exact zeros).  An untwisted beam without offsets has four,
    the axial, lag (v, theta_z), flap (w, theta_y) and torsion motions; their modes are pure."""
    from scipy.sparse.csgraph import connected_components
    _, label = connected_components((M != 0) | (K != 0), directed=False)
    return [np.flatnonzero(label == c) for c in range(label.max() + 1)] if label.size else []


#: a part of the span in one uncoupled group counts as a direction of the basis if its singular
#: value (of the span's orthonormal basis restricted to the group) exceeds this; the parts of the
#: basis shapes below it are the numerical residue of their construction (1e-13 to 1e-6 of the
#: shapes on the paper and Kane blades, against singular values of 1 for the real directions)
SPLIT_THRESHOLD = 1e-3


def _split_span(U: np.ndarray, groups: list):
    """Columns spanning the parts of span(U) (U orthonormal) in each group, each zero outside its
    group, with the group of each column; None if the span is not the direct sum of those parts
    (a shape that mixes the groups for real)."""
    parts, owner = [], []
    for k, rows in enumerate(groups):
        W, sv, _ = np.linalg.svd(U[rows], full_matrices=False)
        keep = sv > SPLIT_THRESHOLD
        block = np.zeros((U.shape[0], int(keep.sum())))
        block[rows] = W[:, keep]
        parts.append(block)
        owner += [k] * block.shape[1]
    if sum(b.shape[1] for b in parts) != U.shape[1]:
        return None
    return np.hstack(parts), np.array(owner)


def modal_directions(M: np.ndarray, K: np.ndarray, phi: np.ndarray, fe: BladeBasis):
    """Re-orient a basis ``phi`` (columns in the FE coordinates) inside its span.

    Orthonormal in the mass ``M``, ordered by the frequency of each direction in
    ``(K, M)`` (well-conditioned modal mass), each direction signed so that its
    largest tip component is positive.  Drops columns already inside the span of
    the others.

    Where (K, M) do not couple some coordinates (:func:`uncoupled_groups`: the axial, lag,
    flap and torsion motions of an untwisted blade) and the span is the direct sum of its
    parts in those groups, each direction is found inside one group, so it is exactly zero
    in the others: its modes are then pure in exact arithmetic, not only to the round-off of
    an eigensolver, and the kernel skips the structural zeros of S, R and H (a lag mode has
    no flap slope).  The span is the same up to the numerical residue of its construction
    (:data:`SPLIT_THRESHOLD`).
    """
    U, sv, _ = np.linalg.svd(phi / np.linalg.norm(phi, axis=0), full_matrices=False)
    phi = U[:, sv > 1e-8 * sv[0]]
    import scipy.linalg
    groups = uncoupled_groups(M, K)
    split = _split_span(phi, groups) if len(groups) > 1 else None
    if split is None:
        lam, rot = scipy.linalg.eigh(phi.T @ K @ phi, phi.T @ M @ phi)
        phi = phi @ rot
    else:
        B, owner = split
        cols, lams = [], []
        for k in np.unique(owner):
            Bk = B[:, owner == k]
            lam_k, rot_k = scipy.linalg.eigh(Bk.T @ K @ Bk, Bk.T @ M @ Bk)
            cols.append(Bk @ rot_k)
            lams.append(lam_k)
        lam = np.concatenate(lams)
        order = np.argsort(lam, kind="stable")
        phi, lam = np.hstack(cols)[:, order], lam[order]
    tipvec = np.vstack([fe.tip, fe.tip_slopes]) @ phi
    sign = np.sign(tipvec[np.argmax(np.abs(tipvec), axis=0), np.arange(phi.shape[1])])
    return phi * np.where(sign == 0, 1.0, sign), np.sqrt(np.abs(lam)) * np.sign(lam)
