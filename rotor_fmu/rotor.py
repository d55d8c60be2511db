"""Rotor of n hinged elastic blades in minimal coordinates (no FMI code here).

Coordinates ``q = [beta, blade 1 (phi, theta, eta), blade 2 (...), ...]``:
beta is the hub (shaft) angle about Y, phi the flap angle about the flap hinge,
theta the lead-lag angle about the lag hinge, eta the elastic coordinates of
the blade basis (``rigid``/``modal``/``fe``, see :mod:`rotor_fmu.basis`).  A
locked hinge drops its angle from ``q`` (held at ``phi0``/``theta0``).

Kinematics (paper eq. 4, model.md s.2), blade k, hub azimuth psi_k = beta + 2 pi (k-1)/n:

    r_p = A1(psi_k) [ r e_x + A2(phi) A3(theta) s ],   A1 = Ry, A2 = Rz, A3 = Ry,
    s   = x e_x + S eta - e_x 1/2 eta^T H eta.

Everything is written in the hinged (lag) frame B = A2 A3 of each blade, where
the hub axis, the hinge-offset direction and the flap axis are the unit vectors

    e^_y = B^T e_y = (c_th s_ph, c_ph, s_th s_ph),  e^_x = B^T e_x = (c_th c_ph, -s_ph, s_th c_ph),
    e^_z = A3^T e_z = (-s_th, 0, c_th).

With the angular velocity Omega = phi' e^_z + theta' e_y of B relative to the hub,
the velocity of a point is v = L q' with the partial velocities (columns of L)

    beta: e^_y x (r e^_x + s),  phi: e^_z x s,  theta: e_y x s,  eta: J = S - e_x (H eta)^T.

Mass matrix (paper eq. 8-9) M = sum_g m_g L^T L (+ rotary inertia, + hub);
quadratic-velocity vector in virtual-power form Q_v = -sum_g m_g L^T a_c, a_c the
acceleration at q'' = 0 (equal to the paper's Q_v = -M' q' + 1/2 q'^T dM/dq q',
eq. 2-3, 10-13; the test suite checks one against the other).  Sign conventions
of the internal frame: +theta and +z point against... see :meth:`RotorModel.outputs`
for the public signs (phi up, theta and lag deflection positive in the direction
of rotation).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .basis import BladeBasis, make_basis, section_inertia
from .parameters import RotorParameters

_EY = np.array([0.0, 1.0, 0.0])


def cross(a, b):
    """Cross product over the last axis (broadcasting; complex-safe, faster than np.cross)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def cross_ey(s):
    """e_y x s = (s_z, 0, -s_x)."""
    return np.stack([s[..., 2], np.zeros_like(s[..., 0]), -s[..., 0]], axis=-1)


@dataclass
class Inputs:
    """Inputs held constant over a step; the same for every blade.

    shaft_torque [N m] on the hub (drive 'torque'); shaft_speed [rad/s] (drive
    'speed', used by the Simulator); aero_lift [N] total lift per blade along +Y,
    aero_drag [N] total in-plane drag per blade against the rotation;
    aero_lift_cos, aero_lift_sin [N] 1/rev cyclic lift: L_k = L0 + Lc cos psi_k + Ls sin psi_k.
    """

    shaft_torque: float = 0.0
    shaft_speed: float = 0.0
    aero_lift: float = 0.0
    aero_drag: float = 0.0
    aero_lift_cos: float = 0.0
    aero_lift_sin: float = 0.0

    def as_array(self):
        return np.array([self.shaft_torque, self.shaft_speed, self.aero_lift, self.aero_drag,
                         self.aero_lift_cos, self.aero_lift_sin], dtype=float)


def aero_weights(basis: BladeBasis, hub_radius: float, shape: str) -> np.ndarray:
    """Quadrature weights that spread a unit total load over the span, proportional to radius^p."""
    power = {"uniform": 0, "linear": 1, "quadratic": 2}[shape]
    f = basis.weight * (hub_radius + basis.x) ** power
    return f / f.sum()


class RotorModel:
    """Equations of motion M(q) q'' = Q(t, q, q') of the hub and its blades.

    ``drive = 'torque'``: beta is free, driven by ``inputs.shaft_torque``.
    ``drive = 'speed'``: beta'' is prescribed by :attr:`beta_acceleration`
    (a float or a callable of t); the hub reaction torque is an output.
    """

    def __init__(self, params: RotorParameters, basis: BladeBasis | None = None):
        params.validate()
        self.p = p = params
        self.basis = basis if basis is not None else make_basis(p)
        b = self.basis
        self.n_blades = p.n_blades
        self.flap_free = p.flap_hinge == "free"
        self.lag_free = p.lag_hinge == "free"
        self.n_hinge = int(self.flap_free) + int(self.lag_free)
        self.n_elastic = b.n
        self.n_blade = self.n_hinge + b.n            # coordinates per blade
        self.n_q = 1 + self.n_blades * self.n_blade
        self.azimuth_offset = 2 * np.pi * np.arange(p.n_blades) / p.n_blades
        self.mass = p.mass_per_length * b.weight     # (g,) point masses [kg]
        self.J_section = section_inertia(p)          # (3,)
        self.aero_w = aero_weights(b, p.hub_radius, p.aero_shape)
        self.hub_inertia = p.hub_inertia
        self.inputs = Inputs(shaft_speed=p.omega0)
        self.beta_acceleration = 0.0
        # constant parts of the rotary inertia sums
        self._wR = np.einsum("g,gan->an", b.weight, b.R)          # int R dx (3, n)
        self._RJR = np.einsum("g,a,gai,gaj->ij", b.weight, self.J_section, b.R, b.R)
        self._wsum = b.weight.sum()

    # ------------------------------------------------------------------ layout
    def split(self, q):
        """beta, phi (nb,), theta (nb,), eta (nb, n) from a coordinate vector."""
        blade = q[1:].reshape(self.n_blades, self.n_blade)
        k = 0
        if self.flap_free:
            phi = blade[:, 0]
            k = 1
        else:
            phi = np.full(self.n_blades, self.p.phi0, dtype=q.dtype)
        if self.lag_free:
            theta = blade[:, k]
            k += 1
        else:
            theta = np.full(self.n_blades, self.p.theta0, dtype=q.dtype)
        return q[0], phi, theta, blade[:, k:]

    def split_rates(self, v):
        """Rates with locked hinges set to zero."""
        blade = v[1:].reshape(self.n_blades, self.n_blade)
        zero = np.zeros(self.n_blades, dtype=v.dtype)
        k = 0
        phid = blade[:, 0] if self.flap_free else zero
        k += int(self.flap_free)
        thetad = blade[:, k] if self.lag_free else zero
        k += int(self.lag_free)
        return v[0], phid, thetad, blade[:, k:]

    def initial_state(self):
        """Paper's start: omega0, zero deformation, hinge angles phi0/theta0."""
        q = np.zeros(self.n_q)
        v = np.zeros(self.n_q)
        blade = q[1:].reshape(self.n_blades, self.n_blade)
        k = 0
        if self.flap_free:
            blade[:, 0] = self.p.phi0
            k = 1
        if self.lag_free:
            blade[:, k] = self.p.theta0
        v[0] = self.p.omega0
        return q, v

    def _columns(self, hinge_cols, eta_cols):
        """Assemble per-blade columns [beta, free hinges..., eta] along the last axis."""
        cols = [hinge_cols[0][..., None]]
        if self.flap_free:
            cols.append(hinge_cols[1][..., None])
        if self.lag_free:
            cols.append(hinge_cols[2][..., None])
        cols.append(eta_cols)
        return np.concatenate(cols, axis=-1)

    # -------------------------------------------------------------- kinematics
    def kinematics(self, q, v):
        """Point kinematics of every blade at every Gauss point, in the hinged frames.

        Returns a dict with L (nb, g, 3, nc) partial velocities (nc = 1 + n_blade,
        column 0 = beta), a_c (nb, g, 3) acceleration at q'' = 0, vel (nb, g, 3),
        s, rho = r e^_x + s (nb, g, 3), the frame vectors, the rotary-inertia
        terms and the split coordinates.
        """
        b = self.basis
        beta, phi, theta, eta = self.split(q)
        betad, phid, thetad, etad = self.split_rates(v)
        cph, sph, cth, sth = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
        zero = np.zeros_like(cph)
        ey = np.stack([cth * sph, cph, sth * sph], axis=-1)          # (nb, 3)
        ex = np.stack([cth * cph, -sph, sth * cph], axis=-1)
        ez = np.stack([-sth, zero, cth], axis=-1)

        Heta = np.einsum("gnm,bm->bgn", b.H, eta)                   # (nb, g, n)
        Hetad = np.einsum("gnm,bm->bgn", b.H, etad)
        s = np.einsum("gan,bn->bga", b.S, eta)
        s[..., 0] += b.x - 0.5 * np.einsum("bgn,bn->bg", Heta, eta)
        J = np.broadcast_to(b.S, (self.n_blades,) + b.S.shape).astype(s.dtype)
        J[..., 0, :] -= Heta
        sd = np.einsum("bgan,bn->bga", J, etad)
        sdd_c = np.zeros_like(s)
        sdd_c[..., 0] = -np.einsum("bgn,bn->bg", Hetad, etad)

        r = self.p.hub_radius
        rho = r * ex[:, None, :] + s
        L_beta = cross(ey[:, None, :], rho)
        L_phi = cross(ez[:, None, :], s)
        L_theta = cross_ey(s)
        L = self._columns((L_beta, L_phi, L_theta), J)

        Omega = phid[:, None] * ez + thetad[:, None] * _EY          # B relative to hub
        omega = betad * ey + Omega                                   # B absolute
        ey_dot = -cross(Omega, ey)
        ex_dot = -cross(Omega, ex)
        ez_dot = -thetad[:, None] * cross_ey(ez)
        Omegad_c = phid[:, None] * ez_dot
        vel = betad * L_beta + cross(Omega[:, None, :], s) + sd
        a_c = (betad * (cross(ey_dot[:, None, :], rho) + cross(ey[:, None, :], r * ex_dot[:, None, :] + sd))
               + cross(Omegad_c[:, None, :], s) + cross(Omega[:, None, :], sd) + sdd_c
               + cross(omega[:, None, :], vel))
        return dict(beta=beta, phi=phi, theta=theta, eta=eta, betad=betad, phid=phid,
                    thetad=thetad, etad=etad, ey=ey, ex=ex, ez=ez, s=s, rho=rho, L=L,
                    vel=vel, a_c=a_c, omega=omega, ey_dot=ey_dot, ez_dot=ez_dot)

    def _rotary(self, k):
        """Section rotary inertia: mass block, convective vector, and omega_s.

        T_r = 1/2 int omega_s^T J omega_s dx, omega_s = G q' = beta' e^_y + phi' e^_z
        + theta' e_y + R eta'.  Lagrange gives M_r = int G^T J G and
        Q_r = -int G^T J G' q' - int G'^T J omega_s + int (d omega_s/dq)^T J omega_s.
        """
        b, Jd = self.basis, self.J_section
        nb = self.n_blades
        ey, ez, betad, phid = k["ey"], k["ez"], k["betad"], k["phid"]
        ey_b = np.broadcast_to(_EY, ey.shape)
        # hinge-like columns are constant along the span
        Ghat = self._columns((ey, ez, ey_b), np.zeros((nb, 3, 0), dtype=ey.dtype))  # (nb, 3, 1+nh)
        W = self._wsum
        JG = Jd[None, :, None] * Ghat
        M_hh = W * np.einsum("bai,baj->bij", Ghat, JG)
        M_he = np.einsum("bai,an->bin", JG, self._wR)                 # (nb, 1+nh, n)
        top = np.concatenate([M_hh, M_he], axis=-1)
        bottom = np.concatenate([np.swapaxes(M_he, 1, 2),
                                 np.broadcast_to(self._RJR, (nb,) + self._RJR.shape)], axis=-1)
        M_r = np.concatenate([top, bottom], axis=-2)
        # int J omega_s dx (nb, 3)
        Jw = Jd * (W * k["omega"] + np.einsum("an,bn->ba", self._wR, k["etad"]))
        Gdot_qd = betad * k["ey_dot"] + phid[:, None] * k["ez_dot"]        # (nb, 3)
        JGdq = Jd * Gdot_qd * W                                            # int J G' q' dx
        Q_r = -np.concatenate([np.einsum("bai,ba->bi", Ghat, JGdq),
                               np.einsum("an,ba->bn", self._wR, Jd * Gdot_qd)], axis=-1)
        zeros = np.zeros_like(k["phid"])
        # G'^T J omega_s: only the beta (e^_y') and phi (e^_z') columns move
        dcol = (np.einsum("ba,ba->b", k["ey_dot"], Jw), np.einsum("ba,ba->b", k["ez_dot"], Jw), zeros)
        # (d omega_s / dq)^T J omega_s: d e^_y/dphi = e^_x, d e^_y/dtheta = -e_y x e^_y, d e^_z/dtheta = -e_y x e^_z
        dw_dphi = betad * k["ex"]
        dw_dtheta = -betad * cross_ey(ey) - phid[:, None] * cross_ey(ez)
        pcol = (zeros, np.einsum("ba,ba->b", dw_dphi, Jw), np.einsum("ba,ba->b", dw_dtheta, Jw))
        n = self.n_elastic
        Q_r = Q_r + self._columns(tuple(pc - dc for pc, dc in zip(pcol, dcol)),
                                  np.zeros((nb, n), dtype=Jw.dtype))
        return M_r, Q_r

    # ---------------------------------------------------------------- dynamics
    def blade_terms(self, t, q, v, want_loads=False):
        """Per-blade mass blocks M_loc (nb, nc, nc) and forces Q_loc (nb, nc); column 0 = beta."""
        p, b = self.p, self.basis
        k = self.kinematics(q, v)
        L = k["L"]
        m = self.mass
        M_loc = np.einsum("g,bgai,bgaj->bij", m, L, L)
        M_r, Q_r = self._rotary(k)
        M_loc = M_loc + M_r
        # external point forces: gravity along -Y and aerodynamic lift (+Y) / drag (+z_hub,
        # against the rotation); hub +z expressed in B is e^_z.
        u = self.inputs
        psi = k["beta"] + self.azimuth_offset
        lift = u.aero_lift + u.aero_lift_cos * np.cos(psi) + u.aero_lift_sin * np.sin(psi)
        F_aero_dir = lift[:, None] * k["ey"] + u.aero_drag * k["ez"]          # (nb, 3)
        F_aero = self.aero_w[None, :, None] * F_aero_dir[:, None, :]
        F_point = F_aero - p.gravity * m[None, :, None] * k["ey"][:, None, :]
        Q_loc = np.einsum("bgai,bga->bi", L, F_point - m[None, :, None] * k["a_c"]) + Q_r
        # hinge springs/dampers and blade elasticity
        eta, etad = k["eta"], k["etad"]
        Q_el = -eta @ b.K.T - etad @ b.D.T
        hinge = (np.zeros_like(k["phi"]), -p.k_flap * k["phi"] - p.d_flap * k["phid"],
                 -p.k_lag * k["theta"] - p.d_lag * k["thetad"])
        Q_loc = Q_loc + self._columns(hinge, Q_el)
        aero_power = np.einsum("bga,bga->", F_aero, k["vel"])
        k.update(F_point=F_point, F_aero=F_aero)
        return M_loc, Q_loc, k, aero_power

    def solve(self, t, q, v, full=False):
        """Accelerations q'' and the powers [P_in, P_damped] (and the kinematics if ``full``).

        Arrow structure: per-blade blocks solved in one batched call, the hub by
        its Schur complement (torque drive) or prescribed (speed drive).
        """
        p = self.p
        M_loc, Q_loc, k, aero_power = self.blade_terms(t, q, v)
        betad = k["betad"]
        m_bb = self.hub_inertia + M_loc[:, 0, 0].sum()
        m_k = M_loc[:, 1:, 0]
        M_k = M_loc[:, 1:, 1:]
        Q_k = Q_loc[:, 1:]
        Q_beta = Q_loc[:, 0].sum() - p.d_shaft * betad
        if p.drive == "torque":
            torque = self.inputs.shaft_torque
            if self.n_blade:
                X = np.linalg.solve(M_k, np.stack([Q_k, m_k], axis=-1))
                schur = m_bb - np.einsum("bi,bi->", m_k, X[..., 1])
                betadd = (Q_beta + torque - np.einsum("bi,bi->", m_k, X[..., 0])) / schur
                a_k = X[..., 0] - X[..., 1] * betadd
            else:
                betadd = (Q_beta + torque) / m_bb
                a_k = Q_k
        else:
            ba = self.beta_acceleration
            betadd = ba(t) if callable(ba) else ba
            if self.n_blade:
                a_k = np.linalg.solve(M_k, (Q_k - m_k * betadd)[..., None])[..., 0]
            else:
                a_k = Q_k
            torque = m_bb * betadd + np.einsum("bi,bi->", m_k, a_k) - Q_beta
        a = np.concatenate([np.atleast_1d(betadd), a_k.ravel()])
        p_in = torque * betad + aero_power
        _, phid, thetad, etad = self.split_rates(v)
        p_damp = (p.d_shaft * betad ** 2 + p.d_flap * np.sum(phid ** 2) + p.d_lag * np.sum(thetad ** 2)
                  + np.einsum("bi,ij,bj->", etad, self.basis.D, etad))
        powers = np.array([p_in, p_damp])
        if full:
            k.update(M_loc=M_loc, Q_loc=Q_loc, a=a, hub_torque=torque)
            return a, powers, k
        return a, powers

    def rhs(self, t, y):
        """First-order form y = [q, q', W_in, W_damped]; y' = [q', q'', P_in, P_damped]."""
        n = self.n_q
        q, v = y[:n], y[n:2 * n]
        a, powers = self.solve(t, q, v)
        return np.concatenate([v, a, powers])

    # ------------------------------------------------------- matrices (tests, linearisation)
    def mass_matrix(self, q):
        """Full mass matrix M(q) (n_q, n_q), paper eq. (8)-(9)."""
        v = np.zeros_like(q)
        M_loc, _, _, _ = self.blade_terms(0.0, q, v)
        n, nb = self.n_blade, self.n_blades
        M = np.zeros((self.n_q, self.n_q), dtype=M_loc.dtype)
        M[0, 0] = self.hub_inertia + M_loc[:, 0, 0].sum()
        for i in range(nb):  # assembly for tests and linearisation only
            sl = slice(1 + i * n, 1 + (i + 1) * n)
            M[0, sl] = M[sl, 0] = M_loc[i, 1:, 0]
            M[sl, sl] = M_loc[i, 1:, 1:]
        return M

    def quadratic_velocity_vector(self, q, v):
        """Q_v (n_q,) in the virtual-power form -sum m L^T a_c (plus rotary inertia)."""
        k = self.kinematics(q, v)
        Qv = -np.einsum("g,bgai,bga->bi", self.mass, k["L"], k["a_c"]) + self._rotary(k)[1]
        return np.concatenate([[Qv[:, 0].sum()], Qv[:, 1:].ravel()])

    def blade_matrices(self, omega):
        """Mass and linearised stiffness of blade 1's coordinates (hinges, eta) at rest in the
        frame spinning at ``omega``: M(q0) and K_lin = -dQ/dq (complex step), symmetrised.

        K_lin holds the elastic stiffness, the hinge springs, the centrifugal stiffening
        and the in-plane softening; inputs and gravity are off.
        """
        q, v = self.initial_state()
        v[0] = omega
        n = self.n_blade
        M = self.mass_matrix(q)[1:1 + n, 1:1 + n].real
        h = 1e-30
        saved, saved_g = self.inputs, self.p.gravity
        self.inputs = Inputs()
        try:
            self.p.gravity = 0.0
            cols = []
            for j in range(n):  # linearisation at set-up, not the right-hand side
                z = q.astype(complex)
                z[1 + j] += 1j * h
                cols.append(self.blade_terms(0.0, z, v.astype(complex))[1][0, 1:])
        finally:
            self.inputs, self.p.gravity = saved, saved_g
        K = -np.array(cols).imag.T / h
        return 0.5 * (M + M.T), 0.5 * (K + K.T)

    # ----------------------------------------------------------------- outputs
    def energy(self, q, v):
        """Total energy T + V_elastic + V_hinge springs + V_gravity [J]."""
        p = self.p
        M = self.mass_matrix(q)
        T = 0.5 * v @ M @ v
        k = self.kinematics(q, v)
        V_el = 0.5 * np.einsum("bi,ij,bj->", k["eta"], self.basis.K, k["eta"])
        V_spring = 0.0
        if self.flap_free:
            V_spring += 0.5 * p.k_flap * np.sum(k["phi"] ** 2)
        if self.lag_free:
            V_spring += 0.5 * p.k_lag * np.sum(k["theta"] ** 2)
        height = np.einsum("bga,ba->bg", k["rho"], k["ey"])
        V_grav = p.gravity * np.einsum("g,bg->", self.mass, height)
        return float(T + V_el + V_spring + V_grav)

    def outputs(self, t, q, v):
        """Public outputs; signs: phi up, theta and z quantities positive in the direction of rotation.

        Internally +theta already leads (A3 = Ry turns e_x towards -z, the direction of
        rotation), while the elastic lag coordinate w points against the rotation, so
        the lag tip outputs are -w and -w'.  Root loads: the blade's force on the hub and
        the moment about the hinge point, in the hinged frame, by force summation
        (sum of external minus inertial forces, with section rotary inertia).
        """
        a, powers, k = self.solve(t, q, v, full=True)
        b = self.basis
        eta = k["eta"]
        tip = eta @ b.tip.T                 # (nb, 3): u, v, w
        slopes = eta @ b.tip_slopes.T       # (nb, 2): v', w'
        qdd_loc = np.concatenate([np.full((self.n_blades, 1), a[0]),
                                  a[1:].reshape(self.n_blades, self.n_blade)], axis=1)
        acc = np.einsum("bgai,bi->bga", k["L"], qdd_loc) + k["a_c"]
        F_net = k["F_point"] - self.mass[None, :, None] * acc
        force = F_net.sum(axis=1)
        moment = cross(k["s"], F_net).sum(axis=1)
        # rotary inertia moment -int (J omega_s' + omega x J omega_s), omega_s' = G q'' + G' q'
        nb = self.n_blades
        ey_b = np.broadcast_to(_EY, k["ey"].shape)
        Ghat = self._columns((k["ey"], k["ez"], ey_b), np.zeros((nb, 3, 0)))
        hinge_dd = qdd_loc[:, :Ghat.shape[-1]]
        eta_dd = qdd_loc[:, Ghat.shape[-1]:]
        wdot = (self._wsum * (np.einsum("bai,bi->ba", Ghat, hinge_dd)
                              + k["betad"] * k["ey_dot"] + k["phid"][:, None] * k["ez_dot"])
                + eta_dd @ self._wR.T)
        Jw = self.J_section * (self._wsum * k["omega"] + k["etad"] @ self._wR.T)
        moment = moment - self.J_section * wdot - cross(k["omega"], Jw)
        return dict(
            beta=float(k["beta"]), beta_dot=float(k["betad"]),
            phi=np.array(k["phi"], float), theta=np.array(k["theta"], float),
            tip_defl_y=tip[:, 1].copy(), tip_defl_z=-tip[:, 2],
            tip_slope_y=slopes[:, 0].copy(), tip_slope_z=-slopes[:, 1],
            root_force_y=force[:, 1].copy(), root_moment_flap=moment[:, 2].copy(),
            root_moment_lag=moment[:, 1].copy(),
            hub_torque=float(k["hub_torque"]), energy=self.energy(q, v))
