"""The paper's own formulation: redundant coordinates per blade, constraint equations
C(q, t) = 0, Lagrange multipliers (paper eq. 2-3, 14-15), solved by Baumgarte's
violation correction, with optional coordinate projection, or by an index-3
generalized-alpha method (Arnold & Bruls 2007).  numpy only; no FMI code here.

Coordinates.  The hub angle beta_h, then per blade k the paper's q (eq. 4, 11)

    z_k = [R0 (3), beta_k, phi_k, theta_k, q_f],

R0 the inertial position of the blade's reference point (the hinge), beta_k its own
azimuth coordinate, phi_k, theta_k the flap and lag angles and q_f the elastic
coordinates of its blade basis -- for fidelity ``fe`` every nodal DOF of every element,
the root node included (18 coordinates per blade with one element, as in the paper's
eq. 11).  A point of the blade is (eq. 4, with the foreshortening of model.md s.1)

    r_p = R0 + A(psi_k, phi_k, theta_k) s(x, q_f),   A = Ry(psi) Rz(phi) Ry(theta),
    psi_k = beta_k + 2 pi (k - 1)/n.

The blade alone is a free body: its mass matrix and forces are those of the minimal
model's blade (:class:`rotor_fmu.rotor.RotorModel` evaluated for one blade with the
hinge at its origin, every term of model.md s.2-3 reused) plus the translation R0,

    M_z = [[m I, A Lbar], [(A Lbar)^T, M_b]],   Q_z = [A sum_g F_g, Q_b],

Lbar = sum_g m_g L_g the first moment of the partial velocities and F_g the external
minus convective inertial force of Gauss point g (in the hinged frame).

Constraints per blade (rows, m_k of them):

* eq. (14): the blade root sits on the hub's hinge point,
  C_a = R0 + A u_root - Ry(beta_h + psi0_k) r e_x = 0 (3 rows; nonlinear in the angles;
  u_root the root node's translation, zero without root DOFs);
* the reference conditions of the floating frame: the root node's DOFs q_f,root = 0
  (fidelity ``fe`` only: 6 rows, 5 without torsion);
* the blade turns with the hub: beta_k - beta_h = 0;
* a locked hinge: phi_k - phi0 = 0, theta_k - theta0 = 0.

Their Jacobian C_q (eq. 15) is analytic (:meth:`ConstrainedRotor.constraint_jacobian`),
and C'' = C_q q'' + g(q, q') with g analytic too.  The equations of motion (eq. 2-3) with
the multipliers lambda,

    M q'' + C_q^T lambda = Q,   C_q q'' = -g - 2 alpha C' - beta^2 C   (Baumgarte),

are solved blade by blade (Schur complements of the hub).  ``alpha = beta = 0`` is the
plain index-1 form whose violation drifts.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from .basis import BladeBasis
from .beam import DOF_PER_NODE, BladeMesh
from .integrators import (Integrator, StepFailure, _intervals, generalized_alpha_coefficients,
                          make_integrator)
from .parameters import ParameterError, RotorParameters
from .rotor import Inputs, RotorModel

__all__ = ["ConstrainedRotor", "ProjectedIntegrator", "Index3GeneralizedAlpha", "make_constrained_integrator",
           "rot_y", "rot_z"]

_EX = np.array([1.0, 0.0, 0.0])


# ------------------------------------------------------------------ rotations
def rot_y(a, order=0):
    """Ry(a) (paper's A1) and its first and second derivatives, shape a.shape + (3, 3)."""
    a = np.asarray(a)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3), dtype=np.result_type(a, float))
    if order == 0:
        R[..., 0, 0], R[..., 0, 2], R[..., 2, 0], R[..., 2, 2] = c, s, -s, c
        R[..., 1, 1] = 1.0
    elif order == 1:
        R[..., 0, 0], R[..., 0, 2], R[..., 2, 0], R[..., 2, 2] = -s, c, -c, -s
    else:
        R[..., 0, 0], R[..., 0, 2], R[..., 2, 0], R[..., 2, 2] = -c, -s, s, -c
    return R


def rot_z(a, order=0):
    """Rz(a) (paper's A2) and its first and second derivatives."""
    a = np.asarray(a)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3), dtype=np.result_type(a, float))
    if order == 0:
        R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1] = c, -s, s, c
        R[..., 2, 2] = 1.0
    elif order == 1:
        R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1] = -s, -c, c, -s
    else:
        R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1] = -c, s, -s, -c
    return R


def _free_root_basis(p: RotorParameters, clamped: BladeBasis):
    """The FE blade with its root node's DOFs kept (not clamped), structural damping of the
    clamped blade embedded (the root DOFs are held by constraints, so it is the same
    damping).  Returns (basis, indices of the root DOFs in it)."""
    torsion = p.torsional_inertia > 0
    mesh = BladeMesh(p.blade_length, p.n_elements, p.EA, p.EI_flap, p.EI_lag, p.GJ,
                     torsion=torsion, clamp_root=False)
    ref = BladeMesh(p.blade_length, p.n_elements, p.EA, p.EI_flap, p.EI_lag, p.GJ, torsion=torsion)
    inner = np.searchsorted(mesh.dofs, ref.dofs)             # clamped DOFs inside the free set
    root = np.flatnonzero(mesh.dofs < DOF_PER_NODE)
    n = mesh.n_dof

    def embed(D):
        if D is None:
            return None
        out = np.zeros((n, n))
        out[np.ix_(inner, inner)] = D
        return out

    H = mesh.H if p.stiffening else np.zeros_like(mesh.H)
    names = ("u", "v", "w", "tx", "ty", "tz")
    labels = tuple(f"{names[d % 6]}{d // 6}" for d in mesh.dofs)
    basis = BladeBasis(x=mesh.x, weight=mesh.w, S=mesh.S, R=mesh.R, H=H, K=mesh.K, D=embed(clamped.D),
                       tip=mesh.tip, tip_slopes=mesh.tip_slopes, labels=labels,
                       D_rest=embed(clamped.D_rest), damping_speed=clamped.damping_speed)
    return basis, root, inner, mesh.dofs[root]


class ConstrainedRotor:
    """The rotor in the paper's redundant coordinates with constraints (module docstring).

    The same system interface as :class:`rotor_fmu.rotor.RotorModel` (``solve``, ``rhs``,
    scales, ``outputs``, ``body_energies``), so the integrators and the Simulator run it.
    ``method``: 'baumgarte' (index 1 with the correction C'' + 2 alpha C' + beta^2 C = 0),
    'projection' (the same, the integrator projecting onto C = 0, C' = 0 after every
    step: :class:`ProjectedIntegrator`) or 'index3' (:class:`Index3GeneralizedAlpha`; its
    ``solve`` is the plain index-1 form, alpha = beta = 0).
    """

    def __init__(self, params: RotorParameters, method: str | None = None, alpha: float | None = None,
                 beta: float | None = None):
        params.validate()
        self.p = p = params
        if p.initial_deformation != "none":
            raise ParameterError("initial_deformation", p.initial_deformation,
                                 "'none' with formulation 'constrained' (the equilibrium start is "
                                 "implemented for the minimal formulation only)")
        for name, plain in (("aero_model", "prescribed"), ("hub_support", "fixed")):
            if getattr(p, name, plain) != plain:
                raise ParameterError(name, getattr(p, name), f"'{plain}' with formulation 'constrained' (the "
                                     "quasi-steady aerodynamics and the elastic hub are implemented for the "
                                     "minimal formulation only)")
        self.method = method if method is not None else getattr(p, "constraint_method", "baumgarte")
        if self.method not in ("baumgarte", "projection", "index3"):
            raise ParameterError("constraint_method", self.method, "one of 'baumgarte', 'projection', 'index3'")
        self.alpha = float(alpha if alpha is not None else getattr(p, "baumgarte_alpha", 0.0))
        self.beta = float(beta if beta is not None else getattr(p, "baumgarte_beta", 0.0))
        #: the minimal model of the same rotor (basis, damping, output conventions)
        self.minimal = RotorModel(p)
        mb = self.minimal.basis
        if p.fidelity == "fe":
            basis, self.root_dofs, self.inner_dofs, root_full = _free_root_basis(p, mb)
        else:
            basis, self.root_dofs, self.inner_dofs, root_full = mb, np.zeros(0, int), np.arange(mb.n), []
        self.basis = basis
        flap, lag = p.flap_hinge == "free", p.lag_hinge == "free"
        self.flap_free, self.lag_free = flap, lag
        one = p.replace(n_blades=1, flap_hinge="free", lag_hinge="free", drive="speed",
                        k_flap=p.k_flap if flap else 0.0, d_flap=p.d_flap if flap else 0.0,
                        k_lag=p.k_lag if lag else 0.0, d_lag=p.d_lag if lag else 0.0)
        bm = RotorModel(one, basis=basis)
        # the blade body's origin is the hinge: R0 carries the hinge offset (aero weights
        # were set with the true hinge offset above)
        bm.p = one.replace(hub_radius=0.0)
        self.blade = bm
        self.n_blades = nb = p.n_blades
        self.n_elastic = ne = basis.n
        self.nz = 6 + ne
        self.n_q = 1 + nb * self.nz
        self.azimuth_offset = 2 * np.pi * np.arange(nb) / nb
        self.mass = bm.mass
        self.m_total = float(np.sum(bm.mass))
        self.hub_inertia = p.hub_inertia
        self.n_root = self.root_dofs.size
        self.u_root = self.root_dofs[:3] if self.n_root else np.zeros(0, int)
        self.locked = [i for i, free in ((4, flap), (5, lag)) if not free]
        self.locked_value = {4: p.phi0, 5: p.theta0}
        self.m_c = 3 + self.n_root + 1 + len(self.locked)
        # metres of blade motion per unit of each constraint row (violation outputs)
        L = p.blade_length
        root_scale = [1.0 if (d % DOF_PER_NODE) < 3 else L for d in root_full]
        self.row_scale = np.array([1.0, 1.0, 1.0] + root_scale + [p.radius] + [L] * len(self.locked))
        self._inputs = Inputs(shaft_speed=p.omega0)
        self.beta_acceleration = 0.0
        # integrator scales
        size_b = bm.coordinate_size   # [radius, L, L, elastic...]
        blade = np.concatenate([[1.0, 1.0, 1.0], size_b])
        self.coordinate_size = np.concatenate([[p.radius], np.tile(blade, nb)])
        self.cyclic = np.zeros(self.n_q, bool)
        self.cyclic[0] = True
        self.cyclic[1 + 3 + self.nz * np.arange(nb)] = True
        self.rate_scale = max(abs(p.omega0), 2 * math.pi)
        #: the Baumgarte terms follow the rates (RotorModel.forces_follow_rates)
        self.forces_follow_rates = True
        self.length_scale = p.blade_length
        self.n_solves = 0

    # ------------------------------------------------------------------ inputs
    @property
    def inputs(self):
        return self._inputs

    @inputs.setter
    def inputs(self, u):
        self._inputs = u
        self.blade.inputs = u
        self.minimal.inputs = u

    @property
    def n_work(self):
        return 2 + self.n_blades

    @property
    def force_groups(self):
        """Coloring of the forces' Jacobian (index-3 method): beta_h alone, then the j-th
        coordinate of every blade together (the blade bodies' forces do not couple; the
        accelerations do, through the multipliers, so the ODE integrators get no coloring)."""
        nb, n = self.n_blades, self.nz
        return [np.array([0])] + [1 + j + n * np.arange(nb) for j in range(n)]

    def force_owner(self, cols):
        n = self.nz
        return [1 + ((c - 1) // n) * n + np.arange(n) for c in cols]

    # ------------------------------------------------------------------ layout
    def blades(self, x):
        """(beta_h, z (nb, nz)) views of a coordinate or rate vector."""
        return x[0], x[1:].reshape(self.n_blades, self.nz)

    def from_minimal(self, q, v):
        """The redundant coordinates and rates of a minimal-model state (constraints exact)."""
        m, p = self.minimal, self.p
        beta, phi, theta, eta = m.split(q)
        betad, phid, thetad, etad = m.split_rates(v)
        nb = self.n_blades
        zq, zv = np.zeros((nb, self.nz)), np.zeros((nb, self.nz))
        psi = beta + self.azimuth_offset
        zq[:, 0:3] = p.hub_radius * rot_y(psi)[:, :, 0]
        zv[:, 0:3] = p.hub_radius * betad * rot_y(psi, 1)[:, :, 0]
        zq[:, 3], zv[:, 3] = beta, betad
        zq[:, 4], zq[:, 5], zv[:, 4], zv[:, 5] = phi, theta, phid, thetad
        zq[:, 6 + self.inner_dofs] = eta
        zv[:, 6 + self.inner_dofs] = etad
        return np.concatenate([[beta], zq.ravel()]), np.concatenate([[betad], zv.ravel()])

    def to_minimal(self, x):
        """Minimal coordinates (or rates, or accelerations) of a redundant vector: the hub angle,
        the free hinge angles and the elastic coordinates off the root (violations dropped)."""
        bh, z = self.blades(x)
        cols = ([4] if self.flap_free else []) + ([5] if self.lag_free else []) + list(6 + self.inner_dofs)
        return np.concatenate([[bh], z[:, cols].ravel()])

    def initial_state(self):
        return self.from_minimal(*self.minimal.initial_state())

    # ------------------------------------------------------------------ constraints
    def _angles(self, z):
        return z[:, 3] + self.azimuth_offset, z[:, 4], z[:, 5]

    def _A(self, z, orders=(0, 0, 0)):
        psi, phi, th = self._angles(z)
        return rot_y(psi, orders[0]) @ rot_z(phi, orders[1]) @ rot_y(th, orders[2])

    def constraints(self, q):
        """C(q) (nb, m_k): eq. (14), root DOFs, beta_k - beta_h, locked hinges."""
        bh, z = self.blades(q)
        r = self.p.hub_radius
        C = np.zeros((self.n_blades, self.m_c), dtype=q.dtype)
        u = z[:, 6 + self.u_root]
        Au = (self._A(z) @ u[..., None])[..., 0] if self.n_root else 0.0
        C[:, 0:3] = z[:, 0:3] + Au - r * rot_y(bh + self.azimuth_offset)[:, :, 0]
        j = 3
        if self.n_root:
            C[:, j:j + self.n_root] = z[:, 6 + self.root_dofs]
            j += self.n_root
        C[:, j] = z[:, 3] - bh
        j += 1
        for i in self.locked:
            C[:, j] = z[:, i] - self.locked_value[i]
            j += 1
        return C

    def constraint_jacobian(self, q):
        """C_q (eq. 15) in blade blocks: Cb (nb, m_k, nz) on the blade's own coordinates and
        ch (nb, m_k) on the hub angle."""
        bh, z = self.blades(q)
        nb, m = self.n_blades, self.m_c
        r = self.p.hub_radius
        Cb = np.zeros((nb, m, self.nz), dtype=q.dtype)
        ch = np.zeros((nb, m), dtype=q.dtype)
        Cb[:, 0:3, 0:3] = np.eye(3)
        if self.n_root:
            u = z[:, 6 + self.u_root][..., None]
            for col, orders in ((3, (1, 0, 0)), (4, (0, 1, 0)), (5, (0, 0, 1))):
                Cb[:, 0:3, col] = (self._A(z, orders) @ u)[..., 0]
            Cb[:, 0:3, 6 + self.u_root] = self._A(z)
        ch[:, 0:3] = -r * rot_y(bh + self.azimuth_offset, 1)[:, :, 0]
        j = 3
        for d in self.root_dofs:
            Cb[:, j, 6 + d] = 1.0
            j += 1
        Cb[:, j, 3], ch[:, j] = 1.0, -1.0
        j += 1
        for i in self.locked:
            Cb[:, j, i] = 1.0
            j += 1
        return Cb, ch

    def constraint_rates(self, q, v, jac=None):
        """(C' = C_q q', g) with C'' = C_q q'' + g (analytic second derivatives), (nb, m_k) each."""
        Cb, ch = jac if jac is not None else self.constraint_jacobian(q)
        bh, z = self.blades(q)
        bhd, zd = self.blades(v)
        Cd = np.einsum("bij,bj->bi", Cb, zd) + ch * bhd
        g = np.zeros_like(Cd)
        r = self.p.hub_radius
        g[:, 0:3] = -r * bhd ** 2 * rot_y(bh + self.azimuth_offset, 2)[:, :, 0]
        if self.n_root:
            u = z[:, 6 + self.u_root][..., None]
            ud = zd[:, 6 + self.u_root][..., None]
            rates = zd[:, 3:6]
            acc = np.zeros_like(u)
            Adot = np.zeros((self.n_blades, 3, 3), dtype=acc.dtype)
            for i in range(3):
                oi = [0, 0, 0]
                oi[i] = 1
                Adot = Adot + rates[:, i, None, None] * self._A(z, oi)
                for j in range(3):
                    oij = [0, 0, 0]
                    oij[i] += 1
                    oij[j] += 1
                    acc = acc + (rates[:, i] * rates[:, j])[:, None, None] * (self._A(z, oij) @ u)
            g[:, 0:3] += (acc + 2.0 * Adot @ ud)[..., 0]
        return Cd, g

    # ------------------------------------------------------------------ dynamics
    def blade_bodies(self, t, q, v):
        """Per blade: mass M_z (nb, nz, nz), forces Q_z (nb, nz), aerodynamic and damping
        powers, and the blade model's kinematics (a list)."""
        _, z = self.blades(q)
        _, zd = self.blades(v)
        nb, nz = self.n_blades, self.nz
        bm = self.blade
        M = np.zeros((nb, nz, nz))
        Q = np.zeros((nb, nz))
        aero = np.zeros(nb)
        damp = np.zeros(nb)
        A = self._A(z)
        kins = []
        for k in range(nb):  # one blade body at a time (each has its own azimuth and rate)
            qb = np.concatenate([[z[k, 3] + self.azimuth_offset[k]], z[k, 4:]])
            vb = zd[k, 3:]
            M_loc, Q_loc, kk, P_aero = bm.blade_terms(t, qb, vb)
            Lbar = np.einsum("g,gai->ai", self.mass, kk["L"][0])          # (3, nc)
            AL = A[k] @ Lbar
            M[k, 0:3, 0:3] = self.m_total * np.eye(3)
            M[k, 0:3, 3:] = AL
            M[k, 3:, 0:3] = AL.T
            M[k, 3:, 3:] = M_loc[0]
            Q[k, 0:3] = A[k] @ kk["F_tot"][0].sum(axis=0)
            Q[k, 3:] = Q_loc[0]
            aero[k] = P_aero[0] + self._aero_force(kk, qb[0]) @ (A[k].T @ zd[k, 0:3])   # + the hinge's motion
            damp[k] = bm._blade_damping_power(kk)[0]
            kins.append(kk)
        return M, Q, aero, damp, kins

    def _aero_force(self, kk, psi):
        """Total aerodynamic force on the blade in its hinged frame (lift along the hub's Y, drag
        along the hub's z, as RotorModel.blade_terms applies them)."""
        u = self.inputs
        lift = u.aero_lift + u.aero_lift_cos * math.cos(psi) + u.aero_lift_sin * math.sin(psi)
        return lift * kk["ey"][0] + u.aero_drag * kk["ez"][0]

    def _hub_acceleration(self, t):
        ba = self.beta_acceleration
        return ba(t) if callable(ba) else ba

    def multipliers(self, t, q, v, alpha=None, beta=None, full=False):
        """Accelerations q'' and multipliers lambda (nb, m_k) of eq. (2)-(3) with the Baumgarte
        correction C'' + 2 alpha C' + beta^2 C = 0 (defaults: the model's alpha, beta; the
        'index3' method uses 0, 0 here).  Blade by blade: q''_k = M_k^-1 (Q_k - C_k^T lambda_k),
        from the augmented system [[M_k, C_k^T], [C_k, 0]] [q''_k; lambda_k] = [Q_k; rhs_k - c_h beta_h'']
        (linear in beta_h''), then the hub's equation I beta_h'' + sum c_h . lambda_k = Q_h
        (torque drive) or its prescribed acceleration (speed drive)."""
        p = self.p
        self.n_solves += 1
        if alpha is None:
            alpha, beta = (0.0, 0.0) if self.method == "index3" else (self.alpha, self.beta)
        M, Q, aero, damp, kins = self.blade_bodies(t, q, v)
        jac = self.constraint_jacobian(q)
        Cb, ch = jac
        Cd, g = self.constraint_rates(q, v, jac)
        C = self.constraints(q)
        rhs = -g - 2.0 * alpha * Cd - beta * beta * C
        # per blade the augmented matrix [[M_k, C_k^T], [C_k, 0]]: M_k alone is singular when
        # the blade's nodal DOFs include the root node (the beam's rigid motions repeat R0
        # and the angles; the reference conditions remove them), the augmented one is not
        nb, nz, m = self.n_blades, self.nz, self.m_c
        KKT = np.zeros((nb, nz + m, nz + m))
        KKT[:, :nz, :nz] = M
        KKT[:, :nz, nz:] = np.swapaxes(Cb, 1, 2)
        KKT[:, nz:, :nz] = Cb
        R = np.zeros((nb, nz + m, 2))
        R[:, :nz, 0] = Q
        R[:, nz:, 0] = rhs
        R[:, nz:, 1] = -ch                    # the hub acceleration's share of C_k q''
        X = np.linalg.solve(KKT, R)
        x0, x1 = X[:, :nz, 0], X[:, :nz, 1]
        l0, l1 = X[:, nz:, 0], X[:, nz:, 1]
        bhd = v[0]
        Q_h = -p.d_shaft * bhd
        if p.drive == "torque":
            torque = self.inputs.shaft_torque
            bdd = (Q_h + torque - np.sum(ch * l0)) / (self.hub_inertia + np.sum(ch * l1))
        else:
            bdd = self._hub_acceleration(t)
        lam = l0 + l1 * bdd
        if p.drive != "torque":
            torque = self.hub_inertia * bdd + np.sum(ch * lam) - Q_h
        zdd = x0 + x1 * bdd
        a = np.concatenate([[bdd], zdd.ravel()])
        _, zd = self.blades(v)
        joint = -np.einsum("bi,bij,bj->b", lam, Cb, zd)       # power of the constraint forces on blade k
        powers = np.concatenate([[torque * bhd + aero.sum(), p.d_shaft * bhd ** 2 + damp.sum()],
                                 joint + aero - damp])
        if full:
            return a, powers, dict(lam=lam, M=M, Q=Q, C=C, Cd=Cd, jac=jac, hub_torque=torque, kins=kins)
        return a, powers

    def solve(self, t, q, v):
        """Accelerations and powers (the system interface of the integrators)."""
        return self.multipliers(t, q, v)

    def rhs(self, t, y):
        n = self.n_q
        a, powers = self.solve(t, y[:n], y[n:2 * n])
        return np.concatenate([y[n:2 * n], a, powers])

    # ------------------------------------------------------------------ projection
    def _assembled(self, q, M=None):
        """Global mass matrix and constraint Jacobian (dense; projection, index-3 Newton)."""
        nb, nz, m = self.n_blades, self.nz, self.m_c
        Cb, ch = self.constraint_jacobian(q)
        Cq = np.zeros((nb * m, self.n_q))
        for k in range(nb):
            Cq[k * m:(k + 1) * m, 0] = ch[k]
            Cq[k * m:(k + 1) * m, 1 + k * nz:1 + (k + 1) * nz] = Cb[k]
        if M is None:
            return Cq
        Mg = np.zeros((self.n_q, self.n_q))
        Mg[0, 0] = self.hub_inertia
        for k in range(nb):
            sl = slice(1 + k * nz, 1 + (k + 1) * nz)
            Mg[sl, sl] = M[k]
        return Cq, Mg

    def project(self, q, v, tol=1e-12, max_iter=8):
        """Coordinate projection onto C(q) = 0 and C_q q' = 0, least change in the mass metric:
        dq = -M^-1 C_q^T (C_q M^-1 C_q^T)^-1 C (Gauss-Newton, M held), then the rates.
        StepFailure if the positions do not converge."""
        M, _, _, _, _ = self.blade_bodies(0.0, q, v)
        _, Mg = self._assembled(q, M)
        n, mc = self.n_q, self.n_blades * self.m_c
        q = q.copy()
        scale = np.tile(self.row_scale, self.n_blades)
        tol_m = tol * self.p.blade_length

        def least_change(Cq, rhs):
            # min 1/2 dx^T M dx subject to C_q dx = rhs (M is singular off the constraints)
            K = np.zeros((n + mc, n + mc))
            K[:n, :n], K[:n, n:], K[n:, :n] = Mg, Cq.T, Cq
            return np.linalg.solve(K, np.concatenate([np.zeros(n), rhs]))[:n]

        for _ in range(max_iter):
            C = self.constraints(q).ravel()
            if np.max(np.abs(C) * scale) <= tol_m:
                break
            q = q + least_change(self._assembled(q), -C)
        else:
            C = self.constraints(q).ravel()
            if not np.max(np.abs(C) * scale) <= 1e3 * tol_m:
                raise StepFailure(f"coordinate projection did not converge (|C| = {np.max(np.abs(C) * scale):.3g} m)")
        Cq = self._assembled(q)
        v = v + least_change(Cq, -(Cq @ v))
        return q, v

    # ------------------------------------------------------------------ outputs
    def violation(self, q, v):
        """(|C|, |C'|): the largest constraint violation of any blade, each row in metres of blade
        motion (angles times the radius or the blade length), Euclidean norm over a blade's rows."""
        C = self.constraints(q) * self.row_scale
        Cd, _ = self.constraint_rates(q, v)
        Cd = Cd * self.row_scale
        return float(np.max(np.linalg.norm(C, axis=1))), float(np.max(np.linalg.norm(Cd, axis=1)))

    def body_energies(self, q, v, terms=None):
        """Energies of the hub and of each blade body, the keys of RotorModel.body_energies.

        Blade k: T = 1/2 z'^T M_z z', V = elastic + hinge springs + gravity (inertial height of
        every Gauss point); ``rotation`` the kinetic energy of the blade turning rigidly with
        the hub, ``relative`` the rest of T made non-negative."""
        p = self.p
        bhd = v[0]
        _, z = self.blades(q)
        _, zd = self.blades(v)
        M, _, _, _, kins = self.blade_bodies(0.0, q, v)
        zr = np.zeros_like(zd)
        zr[:, 0:3] = bhd * np.cross(np.array([0.0, 1.0, 0.0]), z[:, 0:3])
        zr[:, 3] = bhd
        rel = zd - zr
        rotation = 0.5 * np.einsum("bi,bij,bj->b", zr, M, zr)
        coupling = np.einsum("bi,bij,bj->b", zr, M, rel)
        own = 0.5 * np.einsum("bi,bij,bj->b", rel, M, rel)
        eta = z[:, 6:]
        V = 0.5 * np.einsum("bi,ij,bj->b", eta, self.basis.K, eta)
        if self.flap_free:
            V = V + 0.5 * p.k_flap * z[:, 4] ** 2
        if self.lag_free:
            V = V + 0.5 * p.k_lag * z[:, 5] ** 2
        height = np.array([z[k, 1] + kins[k]["s"][0] @ kins[k]["ey"][0] for k in range(self.n_blades)])
        V = V + p.gravity * height @ self.mass
        return dict(hub=float(0.5 * self.hub_inertia * bhd ** 2), blades=rotation + coupling + own + V,
                    potential=V, rotation=rotation, relative=np.abs(coupling) + own)

    def energy(self, q, v):
        e = self.body_energies(q, v)
        return float(e["hub"] + np.sum(e["blades"]))

    def outputs(self, t, q, v):
        """The outputs of RotorModel.outputs (same keys and signs) plus ``constraint_violation``
        [m] and ``constraint_violation_rate`` [m/s].

        Positions from the redundant state mapped onto the minimal coordinates; root loads by
        the minimal model's force summation at this model's accelerations (mapped the same
        way); hub torque and energy of this model."""
        a, _, info = self.multipliers(t, q, v, full=True)
        qm, vm, am = self.to_minimal(q), self.to_minimal(v), self.to_minimal(a)
        m = self.minimal
        m.inputs, m.beta_acceleration = self.inputs, self.beta_acceleration
        out = m.outputs(t, qm, vm, accelerations=am)
        out["hub_torque"] = float(info["hub_torque"])
        out["energy"] = self.energy(q, v)
        c, cd = self.violation(q, v)
        out["constraint_violation"], out["constraint_violation_rate"] = c, cd
        return out


# ====================================================================== integrators
class ProjectedIntegrator(Integrator):
    """Any integrator of the Baumgarte (index-1) equations, followed after every step by the
    coordinate projection onto C = 0 and C' = 0 (:meth:`ConstrainedRotor.project`).

    The step is the inner integrator's :meth:`advance` over one communication interval, cut
    into intervals of at most ``max_step`` so that the projection follows every step of
    at most that length; the inner integrator's memory is kept (its accelerations belong to
    a state within the violation of the projected one)."""

    name = "projection"

    def __init__(self, system, inner, max_step=np.inf, **options):
        super().__init__(system, max_step=max_step, **options)
        self.inner = inner

    def reset(self, t, y):
        self.inner.reset(t, y)

    def get_memory(self):
        return self.inner.get_memory()

    def set_memory(self, memory):
        self.inner.set_memory(memory)

    def advance(self, t, y, h):
        n = self.n_q
        start = self.inner.get_memory()
        try:
            k, hs = _intervals(h, self.max_step)
            for i in range(k):
                y = self.inner.advance(t + i * hs, y, hs)
                q, v = self.system.project(y[:n], y[n:2 * n])
                y = np.concatenate([q, v, y[2 * n:]])
                self.n_steps += 1
        except StepFailure:
            self.inner.set_memory(start)
            raise
        return y

    @property
    def n_eval(self):
        return getattr(self.inner, "n_eval", 0)

    @n_eval.setter
    def n_eval(self, value):
        pass


class Index3GeneralizedAlpha(Integrator):
    """Generalized-alpha for the index-3 equations M q'' + C_q^T lambda = Q, C(q) = 0
    (Arnold & Bruls 2007), fixed steps of at most ``max_step``.

    With the algorithmic acceleration ab,

        (1 - am) ab_{n+1} + am ab_n = (1 - af) q''_{n+1} + af q''_n,
        q_{n+1} = q_n + h q'_n + h^2 (1/2 - b) ab_n + h^2 b ab_{n+1},
        q'_{n+1} = q'_n + h (1 - g) ab_n + h g ab_{n+1},

    the unknowns (q''_{n+1}, lambda_{n+1}) solve the equations of motion and the position
    constraints C(q_{n+1}) = 0, the latter scaled by 1/(b' h^2) (b' = b (1 - af)/(1 - am);
    Bottasso, Bauchau & Cardona's preconditioning, which makes the iteration matrix
    [[M + g' h C_t + b' h^2 K_t, C_q^T], [C_q, 0]] well conditioned for small h).  K_t and C_t
    are colored finite differences of -Q (blade by blade), kept while Newton converges fast.
    Newton converges (scaled displacement increment below ``newton_tol`` of the tolerances
    and |C| below 1e-3 atol) or fails: retried with a fresh iteration matrix, then with half
    the step (``max_halvings`` times), then StepFailure.  The rates are not projected:
    C' = C_q q' is O(h^2), reported as ``constraint_violation_rate``.
    """

    name = "index3"

    def __init__(self, system, rho_inf=0.8, newton_tol=1e-3, max_iter=12, max_halvings=6, **options):
        super().__init__(system, **options)
        self.am, self.af, self.gamma, self.beta = generalized_alpha_coefficients(rho_inf)
        self.newton_tol, self.max_iter, self.max_halvings = newton_tol, max_iter, max_halvings
        self.memory = None
        self.jac = None
        self.lu = None
        self.lu_h = None
        self.n_jac = 0

    # ------------------------------------------------------------------ memory
    def reset(self, t, y):
        n = self.n_q
        a, powers, info = self.system.multipliers(t, y[:n], y[n:2 * n], alpha=0.0, beta=0.0, full=True)
        if not np.all(np.isfinite(a)):
            raise StepFailure("non-finite acceleration at the start of the interval")
        self.memory = dict(a=a, ab=a.copy(), lam=info["lam"].ravel(), powers=powers)

    def get_memory(self):
        return {k: v.copy() for k, v in self.memory.items()} if self.memory else {}

    def set_memory(self, memory):
        self.memory = {k: np.array(v) for k, v in memory.items()} if memory else None
        self.jac = self.lu = self.lu_h = None

    # ------------------------------------------------------------------ residual
    def _forces(self, t, q, v):
        """Global mass matrix, forces (hub: torque and shaft damping), C_q, C and the blade powers."""
        s, p = self.system, self.system.p
        self.n_eval += 1
        M, Q, aero, damp, _ = s.blade_bodies(t, q, v)
        Cq, Mg = s._assembled(q, M)
        Qg = np.concatenate([[-p.d_shaft * v[0] + (s.inputs.shaft_torque if p.drive == "torque" else 0.0)],
                             Q.ravel()])
        return Mg, Qg, Cq, aero, damp

    def _jacobian(self, t, q, v):
        """K_t = -dQ/dq, C_t = -dQ/dq' by forward differences, coordinate j of every blade at once."""
        s = self.system
        _, Q0, _, _, _ = self._forces(t, q, v)
        n = self.n_q
        Kt, Ct = np.zeros((n, n)), np.zeros((n, n))
        for cols in s.force_groups:
            rows = s.force_owner(cols) if cols.size > 1 else [np.arange(n)]
            for wrt_q, out in ((True, Kt), (False, Ct)):
                base = q if wrt_q else v
                ref = self.typical_q[cols] * (1.0 if wrt_q else self.rate_scale)
                d = 1e-7 * np.maximum(np.abs(base[cols]), ref)
                pert = base.copy()
                pert[cols] += d
                d = pert[cols] - base[cols]
                Q1 = self._forces(t, pert, v)[1] if wrt_q else self._forces(t, q, pert)[1]
                for c, r, dc in zip(cols, rows, d):
                    out[r, c] = -(Q1[r] - Q0[r]) / dc
        self.jac = (Kt, Ct)
        self.n_jac += 1

    def _factor(self, h, Mg, Cq):
        c = (1 - self.af) / (1 - self.am)
        Kt, Ct = self.jac
        n, mc = self.n_q, Cq.shape[0]
        S = np.zeros((n + mc, n + mc))
        S[:n, :n] = Mg + self.gamma * c * h * Ct + self.beta * c * h * h * Kt
        S[:n, n:], S[n:, :n] = Cq.T, Cq
        if self.system.p.drive != "torque":
            S[0, :] = 0.0
            S[0, 0] = 1.0
        self.lu = scipy.linalg.lu_factor(S, check_finite=False)
        self.lu_h = h

    # ------------------------------------------------------------------ stepping
    def advance(self, t, y, h):
        if self.memory is None:
            self.reset(t, y)
        start = self.get_memory()
        try:
            k, hs = _intervals(h, self.max_step)
            for i in range(k):
                y = self._step_halving(t + i * hs, y, hs)
        except StepFailure:
            self.set_memory(start)
            raise
        return y

    def _step_halving(self, t, y, h):
        reason = ""
        for halving in range(self.max_halvings + 1):
            n_sub = 2 ** halving
            hs = h / n_sub
            saved = self.get_memory()
            y_try = y
            try:
                for j in range(n_sub):
                    y_try = self._step(t + j * hs, y_try, hs)
                return y_try
            except _NewtonFailure as exc:
                reason = str(exc)
                self.memory = saved
                self.jac = None
        raise StepFailure(f"index-3 generalized-alpha: Newton failed at t = {t:.6g} s down to h = {hs:.3g} s "
                          f"({reason})")

    def _step(self, t, y, h):
        s = self.system
        n = self.n_q
        q, v, W = y[:n], y[n:2 * n], y[2 * n:]
        mem = self.memory
        a_n, ab_n, lam_n, P_n = mem["a"], mem["ab"], mem["lam"], mem["powers"]
        am, af, g, b = self.am, self.af, self.gamma, self.beta
        bp = b * (1 - af) / (1 - am)
        q_pred = q + h * v + h * h * (0.5 - b) * ab_n
        v_pred = v + h * (1 - g) * ab_n
        t1 = t + h
        speed = s.p.drive != "torque"
        ba = s._hub_acceleration(t1) if speed else 0.0
        scale = self.error_scale(q, q)
        c_scale = np.tile(s.row_scale, s.n_blades)
        c_tol = 1e-3 * self.atol * s.length_scale
        for attempt in range(2):
            if self.jac is None:
                self._jacobian(t, q, v)
                self.lu = None
            a1, lam1 = a_n.copy(), lam_n.copy()
            previous, ok = None, False
            for it in range(self.max_iter):
                ab1 = ((1 - af) * a1 + af * a_n - am * ab_n) / (1 - am)
                q1, v1 = q_pred + h * h * b * ab1, v_pred + h * g * ab1
                Mg, Qg, Cq, aero, damp = self._forces(t1, q1, v1)
                C = s.constraints(q1).ravel()
                r1 = Mg @ a1 + Cq.T @ lam1 - Qg
                if speed:
                    r1[0] = a1[0] - ba
                r = np.concatenate([r1, C / (bp * h * h)])
                if not np.all(np.isfinite(r)):
                    break
                if self.lu is None or self.lu_h != h:
                    self._factor(h, Mg, Cq)
                d = scipy.linalg.lu_solve(self.lu, r, check_finite=False)
                a1, lam1 = a1 - d[:n], lam1 - d[n:]
                size = float(np.max(np.abs(bp * h * h * d[:n]) / scale))
                viol = float(np.max(np.abs(C) * c_scale))
                if previous is not None and size >= previous and size > self.newton_tol:
                    break                                             # not contracting
                if size <= self.newton_tol and viol <= c_tol:
                    ok = True
                    break
                previous = size
            if ok:
                break
            self.jac = None                                            # retry with a fresh matrix
        if not ok:
            raise _NewtonFailure(f"no convergence in {self.max_iter} iterations" if attempt else "diverging")
        ab1 = ((1 - af) * a1 + af * a_n - am * ab_n) / (1 - am)
        q1, v1 = q_pred + h * h * b * ab1, v_pred + h * g * ab1
        Mg, Qg, Cq, aero, damp = self._forces(t1, q1, v1)
        P1 = self._powers(q1, v1, a1, lam1, Mg, Qg, Cq, aero, damp)
        W1 = W + 0.5 * h * (P_n + P1)
        y1 = np.concatenate([q1, v1, W1])
        if not np.all(np.isfinite(y1)):
            raise _NewtonFailure("non-finite state")
        self.memory = dict(a=a1, ab=ab1, lam=lam1, powers=P1)
        self.n_steps += 1
        return y1

    def _powers(self, q, v, a, lam, Mg, Qg, Cq, aero, damp):
        """[P_in, P_damped, P_1..P_nb] as ConstrainedRotor.multipliers defines them."""
        s, p = self.system, self.system.p
        nb, nz, m = s.n_blades, s.nz, s.m_c
        bhd = v[0]
        if p.drive == "torque":
            torque = s.inputs.shaft_torque
        else:
            torque = Mg[0, 0] * a[0] + Cq[:, 0] @ lam + p.d_shaft * bhd
        lam_b = lam.reshape(nb, m)
        joint = np.array([-(lam_b[k] @ (Cq[k * m:(k + 1) * m, 1 + k * nz:1 + (k + 1) * nz]
                                         @ v[1 + k * nz:1 + (k + 1) * nz])) for k in range(nb)])
        return np.concatenate([[torque * bhd + aero.sum(), p.d_shaft * bhd ** 2 + damp.sum()],
                               joint + aero - damp])


class _NewtonFailure(Exception):
    pass


def make_constrained_integrator(model: ConstrainedRotor, p: RotorParameters):
    """The integrator of a constraint method: 'index3' its own; 'projection' ``p.integrator``
    followed by the projection; 'baumgarte' ``p.integrator`` itself."""
    common = dict(rtol=p.rtol, atol=p.atol, max_step=p.max_step)
    if model.method == "index3":
        return Index3GeneralizedAlpha(model, rho_inf=p.rho_inf, **common)
    inner = make_integrator(p.integrator, model, rho_inf=p.rho_inf, **common)
    if model.method == "projection":
        return ProjectedIntegrator(model, inner, **common)
    return inner
