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
eq. 2-3, 10-13; the test suite checks one against the other).  Internal signs:
A1 = Ry turns +x towards -z, so the rotation runs towards -z; +theta leads and the
elastic lag coordinate w points against the rotation.  :meth:`RotorModel.outputs`
gives the public signs (phi up, theta and lag deflection positive in the direction
of rotation).
"""
from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, replace

import numpy as np

from .basis import (BladeBasis, fe_basis, modal_damping, modal_directions, rigid_basis,
                    section_inertia)
from .aero import QuasiSteadyAero
from .parameters import RotorParameters

_EY = np.array([0.0, 1.0, 0.0])


def cross(a, b):
    """Cross product over the last axis (broadcasting; complex-safe, faster than np.cross)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), dtype=np.result_type(a, b))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


_LEVI_CIVITA = np.zeros((3, 3, 3))
_LEVI_CIVITA[0, 1, 2] = _LEVI_CIVITA[1, 2, 0] = _LEVI_CIVITA[2, 0, 1] = 1.0
_LEVI_CIVITA[0, 2, 1] = _LEVI_CIVITA[2, 1, 0] = _LEVI_CIVITA[1, 0, 2] = -1.0


# vecs @ _SKEW_MAP, reshaped to (..., 3, 3), gives the skew matrices of the rows of vecs
_SKEW_MAP = np.einsum("ijk->jik", _LEVI_CIVITA).reshape(3, 9)


def skew(c):
    """Skew matrices (..., 3, 3) with skew(c) @ s = c x s."""
    return np.einsum("...j,ijk->...ik", c, _LEVI_CIVITA)


def cross_ey(s):
    """e_y x s = (s_z, 0, -s_x)."""
    out = np.zeros_like(s)
    out[..., 0] = s[..., 2]
    out[..., 2] = -s[..., 0]
    return out


@dataclass
class Inputs:
    """Inputs held constant over a step; the same for every blade.

    shaft_torque [N m] on the hub (drive 'torque'); shaft_speed [rad/s] (drive
    'speed', used by the Simulator); aero_lift [N] total lift per blade along +Y,
    aero_drag [N] total in-plane drag per blade against the rotation;
    aero_lift_cos, aero_lift_sin [N] 1/rev cyclic lift: L_k = L0 + Lc cos psi_k + Ls sin psi_k.
    Quasi-steady aerodynamics (docs/aerodynamics.md): climb_speed [m/s] along +Y; pitch
    [rad] theta_k = collective + cyclic_cos cos psi_k + cyclic_sin sin psi_k.
    """

    shaft_torque: float = 0.0
    shaft_speed: float = 0.0
    aero_lift: float = 0.0
    aero_drag: float = 0.0
    aero_lift_cos: float = 0.0
    aero_lift_sin: float = 0.0
    climb_speed: float = 0.0
    collective: float = 0.0
    cyclic_cos: float = 0.0
    cyclic_sin: float = 0.0

    def as_array(self):
        return np.array([self.shaft_torque, self.shaft_speed, self.aero_lift, self.aero_drag,
                         self.aero_lift_cos, self.aero_lift_sin, self.climb_speed, self.collective,
                         self.cyclic_cos, self.cyclic_sin], dtype=float)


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
        #: elastic hub: two in-plane translations (inertial x, z) after the blades' coordinates
        self.hub_elastic = p.hub_support == "elastic"
        self.n_hub_translation = 2 if self.hub_elastic else 0
        self.n_q = 1 + self.n_blades * self.n_blade + self.n_hub_translation
        self.azimuth_offset = 2 * np.pi * np.arange(p.n_blades) / p.n_blades
        self.mass = p.mass_per_length * b.weight     # (g,) point masses [kg]
        self.J_section = section_inertia(p)          # (3,)
        self.aero_w = aero_weights(b, p.hub_radius, p.aero_shape)
        self.aero = QuasiSteadyAero(p, b) if p.aero_model == "quasi-steady" else None
        self._aero_on = True             # off inside unloaded()
        # pitch turns the principal bending axes (quasi-steady model, elastic blades)
        self._pitch_stiffness = self.aero is not None and b.K_pitch is not None and b.n > 0
        self.hub_inertia = p.hub_inertia
        self.inputs = Inputs(shaft_speed=p.omega0)
        self.beta_acceleration = 0.0
        self._blade_matrix_cache = {}   # blade_matrices(omega), set-up only
        # constant parts of the rotary inertia sums
        self._wR = np.einsum("g,gan->an", b.weight, b.R)          # int R dx (3, n)
        self._RJR = np.einsum("g,a,gai,gaj->ij", b.weight, self.J_section, b.R, b.R)
        self._wsum = b.weight.sum()
        self._has_rotary = bool(np.any(self.J_section > 0))
        # the elastic section rotations turn the section inertia (propeller moment)
        self._turning = self._has_rotary and b.n > 0 and bool(np.any(b.R != 0))
        # (X^T J X)_ij = T4_ijmn theta_m theta_n for X = [theta x]
        self._T4 = np.einsum("k,kmi,knj->ijmn", self.J_section, _LEVI_CIVITA, _LEVI_CIVITA)
        self._has_damping = bool(np.any(b.D != 0)) or (b.D_rest is not None and bool(np.any(b.D_rest != 0)))
        # read-only constants handed out by split()/split_rates() for locked hinges
        self._locked_phi = np.full(p.n_blades, p.phi0)
        self._locked_theta = np.full(p.n_blades, p.theta0)
        self._zero_rates = np.zeros(p.n_blades)
        self._zero_vectors = np.zeros((p.n_blades, 3))
        for arr in (self._locked_phi, self._locked_theta, self._zero_rates, self._zero_vectors):
            arr.flags.writeable = False
        self._sqrt_mass = np.sqrt(self.mass)
        #: integrator scales (rotor_fmu.integrators): metres per unit of each coordinate,
        #: the unbounded hub angle, a rate [1/s] and a length [m]
        self.coordinate_size = self._coordinate_sizes()
        self.cyclic = np.zeros(self.n_q, bool)
        self.cyclic[0] = True
        self.rate_scale = max(abs(p.omega0), 2 * math.pi)
        #: applied forces that follow the rates beyond the inertial and damping ones (the quasi-steady
        #: strip loads); generalized-alpha's first-iterate rule is off for them
        self.forces_follow_rates = self.aero is not None
        self.length_scale = p.blade_length
        g = b.x.size
        self._S2T = np.ascontiguousarray(b.S.reshape(g * 3, b.n).T)      # s = eta @ S2T
        self._H2T = np.ascontiguousarray(b.H.reshape(g * b.n, b.n).T)    # H eta = eta @ H2T
        self._hrows = [0] + ([1] if self.flap_free else []) + ([2] if self.lag_free else [])
        # rows of the kinematics' vecs holding the hinge-like columns e^_y, e^_z, e_y
        self._lrows = [r + 1 for r in self._hrows]
        if self.n_hinge == 0:  # locked hinges: constant frame rows (see kinematics)
            rows = np.zeros((p.n_blades, 6, 3))
            cph, sph = math.cos(p.phi0), math.sin(p.phi0)
            cth, sth = math.cos(p.theta0), math.sin(p.theta0)
            rows[:, 0] = (cth * cph, -sph, sth * cph)
            rows[:, 1] = (cth * sph, cph, sth * sph)
            rows[:, 2] = (-sth, 0.0, cth)
            rows[:, 3] = (0.0, 1.0, 0.0)
            self._frame_rows = rows
            self._skew_ey = skew(rows[:, 1])
            self._skew_ey_T = np.ascontiguousarray(np.swapaxes(self._skew_ey, 1, 2))
            self._skew_ey2_T = np.ascontiguousarray(np.swapaxes(self._skew_ey @ self._skew_ey, 1, 2))

    # ------------------------------------------------------------------ scales
    def _coordinate_sizes(self):
        """Largest physical displacement [m] a unit change of each coordinate produces.

        Hub angle: the tip radius; hinge angles: the blade length; elastic
        coordinates: the largest translation over the Gauss points and the tip, or the
        section rotation times half the chord (the edge of a twisted section).
        Integrator tolerances and finite-difference steps are stated in these units.
        """
        p, b = self.p, self.basis
        if b.n:
            trans = np.max(np.abs(np.concatenate([b.S.reshape(-1, b.n), b.tip])), axis=0)
            rot = 0.5 * p.chord * np.max(np.abs(b.R.reshape(-1, b.n)), axis=0)
            elastic = np.maximum(np.maximum(trans, rot), 1e-12)
        else:
            elastic = np.zeros(0)
        blade = np.concatenate([np.full(self.n_hinge, p.blade_length), elastic])
        return np.concatenate([[p.radius], np.tile(blade, self.n_blades),
                               np.ones(self.n_hub_translation)])

    # ------------------------------------------------------------------ layout
    @property
    def jacobian_groups(self):
        """Coordinate groups for a finite-difference Jacobian: beta alone, then the
        j-th coordinate of every blade together (blades couple only through beta)."""
        nb, n = self.n_blades, self.n_blade
        hub = [np.array([1 + nb * n + i]) for i in range(self.n_hub_translation)]
        return [np.array([0])] + [1 + j + n * np.arange(nb) for j in range(n)] + hub

    def jacobian_owner(self, cols):
        """Rows credited to each column of a grouped perturbation: its own blade's coordinates
        (the hub row would see the sum over all blades, so it is left out)."""
        n = self.n_blade
        out = []
        for c in cols:
            k = (c - 1) // n
            out.append(1 + k * n + np.arange(n))
        return out


    def split(self, q):
        """beta, phi (nb,), theta (nb,), eta (nb, n) from a coordinate vector."""
        blade = q[1:1 + self.n_blades * self.n_blade].reshape(self.n_blades, self.n_blade)
        k = 0
        if self.flap_free:
            phi = blade[:, 0]
            k = 1
        else:
            phi = self._locked_phi if q.dtype == float else np.full(self.n_blades, self.p.phi0, q.dtype)
        if self.lag_free:
            theta = blade[:, k]
            k += 1
        else:
            theta = (self._locked_theta if q.dtype == float
                     else np.full(self.n_blades, self.p.theta0, q.dtype))
        return q[0], phi, theta, blade[:, k:]

    def split_rates(self, v):
        """Rates with locked hinges set to zero."""
        blade = v[1:1 + self.n_blades * self.n_blade].reshape(self.n_blades, self.n_blade)
        zero = self._zero_rates if v.dtype == float else np.zeros(self.n_blades, v.dtype)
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
        blade = q[1:1 + self.n_blades * self.n_blade].reshape(self.n_blades, self.n_blade)
        k = 0
        if self.flap_free:
            blade[:, 0] = self.p.phi0
            k = 1
        if self.lag_free:
            blade[:, k] = self.p.theta0
        v[0] = self.p.omega0
        return q, v

    def static_equilibrium(self, omega: float, iterations: int = 30, tol: float = 1e-10):
        """(q, q') with every blade at rest in the frame spinning at ``omega`` under the
        current inputs and gravity: Newton on Q(q) = 0 with blade 1's complex-step
        stiffness (the blades are alike when the loads do not depend on the azimuth).

        Returns (q, v, converged): ``converged`` is False when there is no equilibrium with
        the hinge angles within +-1.5 rad (a free hinge without spring at rest under a
        load) or Newton did not reach it.
        """
        q, v = self.initial_state()
        v[0] = omega
        n = self.n_blade
        if n == 0:
            return q, v, True
        size = self.coordinate_size[1:1 + n]
        for _ in range(iterations):  # set-up, not the right-hand side
            Q = self.blade_terms(0.0, q, v)[1][0, 1:1 + n].real
            K = self.blade_stiffness(q, v)
            dq = np.linalg.lstsq(K, Q, rcond=None)[0]
            q = q.copy()
            q[1:1 + n * self.n_blades] += np.tile(dq, self.n_blades)
            if np.any(np.abs(q[1:1 + self.n_hinge]) > 1.5):
                return q, v, False             # beyond the hinge range (a blade hanging down)
            if np.max(np.abs(dq) * size) <= tol * self.p.blade_length:
                Q = self.blade_terms(0.0, q, v)[1][0, 1:1 + n].real
                K_diag = np.maximum(np.abs(np.diag(K)), 1e-300)
                # a residual force that moves no coordinate by more than tol blade lengths
                return q, v, bool(np.max(np.abs(Q) / K_diag * size) <= 1e3 * tol * self.p.blade_length)
        return q, v, False

    # -------------------------------------------------------------- kinematics
    def kinematics(self, q, v):
        """Point kinematics of every blade at every Gauss point, in the hinged frames.

        With omega = beta' e^_y + Omega the angular velocity of B and
        omega'_c = beta' e^_y' + phi' e^_z' its convective rate (e^_y' = -Omega x e^_y,
        e^_z' = -theta' e_y x e^_z), the point velocity and acceleration at q'' = 0 are

            v   = omega x s + s' - beta' r e^_z
            a_c = omega'_c x s + omega x (omega x s) + 2 omega x s' + s''_c - beta'^2 r e^_x

        with s''_c = -e_x eta'^T H eta' (model.md s.3).  Cross products with per-blade
        vectors are 3x3 skew matrices applied to all Gauss points in one matmul.

        Returns a dict with L (nb, g, 3, nc) partial velocities (nc = 1 + n_blade,
        column 0 = beta), a_c, vel, s (nb, g, 3), the frame vectors and rates.
        """
        b = self.basis
        nb, g, n = self.n_blades, b.x.size, b.n
        beta, phi, theta, eta = self.split(q)
        betad, phid, thetad, etad = self.split_rates(v)
        dtype = np.result_type(q, v)
        if self.n_hinge == 0:
            # hingeless: the hinged frames do not move relative to the hub
            rows = self._frame_rows
            ex, ey, ez = rows[:, 0], rows[:, 1], rows[:, 2]
            omega = betad * ey
            ey_dot = ez_dot = self._zero_vectors
            vecs = None
            if self._has_rotary or dtype != float:
                vecs = rows.astype(dtype)
                vecs[:, 4] = omega
        else:
            cph, sph, cth, sth = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
            # rows of vecs: e^_x, e^_y, e^_z, e_y, omega, omega'_c  (nb, 6, 3)
            vecs = np.zeros((nb, 6, 3), dtype=dtype)
            vecs[:, 0, 0], vecs[:, 0, 1], vecs[:, 0, 2] = cth * cph, -sph, sth * cph
            vecs[:, 1, 0], vecs[:, 1, 1], vecs[:, 1, 2] = cth * sph, cph, sth * sph
            vecs[:, 2, 0], vecs[:, 2, 2] = -sth, cth
            vecs[:, 3, 1] = 1.0
            ex, ey, ez = vecs[:, 0], vecs[:, 1], vecs[:, 2]
            Omega = phid[:, None] * ez
            Omega[:, 1] += thetad
            vecs[:, 4] = betad * ey + Omega
            omega = vecs[:, 4]
            ey_dot = -cross(Omega, ey)
            ez_dot = np.zeros_like(ez)                       # -theta' e_y x e^_z
            ez_dot[:, 0], ez_dot[:, 2] = -thetad * ez[:, 2], thetad * ez[:, 0]
            vecs[:, 5] = betad * ey_dot + phid[:, None] * ez_dot
        Heta = (eta @ self._H2T).reshape(nb, g, n)
        Hetad = (etad @ self._H2T).reshape(nb, g, n)
        s = (eta @ self._S2T).reshape(nb, g, 3)
        s[..., 0] += b.x - 0.5 * (Heta @ eta[:, :, None])[..., 0]
        sd = (etad @ self._S2T).reshape(nb, g, 3)
        sd[..., 0] -= (Heta @ etad[:, :, None])[..., 0]

        r = self.p.hub_radius
        nh1 = 1 + self.n_hinge
        L = np.empty((nb, g, 3, nh1 + n), dtype=s.dtype)
        L[..., nh1:] = b.S
        L[..., 0, nh1:] -= Heta                       # J = S - e_x (H eta)^T
        if self.n_hinge == 0:
            # omega = beta' e^_y with a constant e^_y: constant skew matrices, scaled
            W = betad * self._skew_ey
            L[..., 0] = s @ self._skew_ey_T
            a_c = (betad * betad) * (s @ self._skew_ey2_T) + (2.0 * betad) * (sd @ self._skew_ey_T)
            if r:
                L[..., 0] -= r * ez[:, None, :]
        else:
            X = (vecs @ _SKEW_MAP).reshape(nb, 6, 3, 3)      # skew matrices of every row
            W = X[:, 4]
            Y = np.swapaxes(X[:, self._lrows], 1, 3).reshape(nb, 3, 3 * nh1)   # Y[b, j, (i, k)]
            L[..., :nh1] = (s @ Y).reshape(nb, g, 3, nh1)
            L[..., 0] -= r * ez[:, None, :]               # e^_y x r e^_x = -r e^_z
            A1 = X[:, 5] + W @ W
            a_c = s @ np.swapaxes(A1, 1, 2) + 2.0 * (sd @ np.swapaxes(W, 1, 2))
        a_c[..., 0] -= (Hetad @ etad[:, :, None])[..., 0]
        if r:
            a_c -= (betad * betad * r) * ex[:, None, :]
        return dict(beta=beta, phi=phi, theta=theta, eta=eta, betad=betad, phid=phid,
                    thetad=thetad, etad=etad, ey=ey, ex=ex, ez=ez, s=s, sd=sd, W=W, L=L, a_c=a_c,
                    omega=omega, omegad_c=self._zero_vectors if vecs is None else vecs[:, 5],
                    ey_dot=ey_dot, ez_dot=ez_dot, vecs=vecs)

    def blade_pitch(self, psi):
        """Pitch theta_k = collective + cyclic_cos cos psi_k + cyclic_sin sin psi_k [rad] (nb,)."""
        u = self.inputs
        return u.collective + u.cyclic_cos * np.cos(psi) + u.cyclic_sin * np.sin(psi)

    def _rotary(self, k):
        """Section rotary inertia: mass blocks and convective vector (hinge rows, eta rows).

        T_r = 1/2 int omega_s^T J omega_s dx + 1/2 omega^T A(eta) omega with
        omega_s = G q' = beta' e^_y + phi' e^_z + theta' e_y + R eta' (omega = the hinge
        part) and A the change of the section inertia J (principal axes of the
        undeformed section) when the section is turned by its elastic rotation
        theta = R eta (see :meth:`_turned_inertia`).  Lagrange gives
        M_r = int G^T J G + G_h^T A G_h and

            Q_r = -int G^T J G' q' - int G'^T J omega_s + int (d omega_s/dq)^T J omega_s
                  + Z^T A omega - G_h^T (A omega'_c + A' omega) + dT_A/d eta,

        where G' q' = omega'_c, Z_j = d omega/dq_j - d G_j/dt, d e^_y/dphi = e^_x,
        d e^_y/dtheta = -e_y x e^_y and d e^_z/dtheta = -e_y x e^_z.  The hinge
        columns of G do not vary along the span, so only the span integrals
        W = int dx and int R dx enter the first line.
        """
        Jd, W = self.J_section, self._wsum
        betad, phid = k["betad"], k["phid"]
        Gh = k["vecs"][:, self._lrows]                       # (nb, nh1, 3)
        JG = Gh * Jd
        M_hh = W * (JG @ np.swapaxes(Gh, 1, 2))
        M_he = JG @ self._wR
        Jw = Jd * (W * k["omega"] + k["etad"] @ self._wR.T)   # int J omega_s dx
        Z = np.empty((Gh.shape[0], 3, 3), dtype=Gh.dtype)
        Z[:, 0] = -k["ey_dot"]
        Z[:, 1] = betad * k["ex"] - k["ez_dot"]
        Z[:, 2] = -cross_ey(betad * k["ey"] + phid[:, None] * k["ez"])
        Jwd = Jd * k["omegad_c"]
        Q_h = (Z[:, self._hrows] @ Jw[..., None])[..., 0] - W * (Gh @ Jwd[..., None])[..., 0]
        Q_e = -(Jwd @ self._wR)
        if self._turning:
            omega = k["omega"]
            A, A_dot, dT_deta = self._turned_inertia(k["eta"], k["etad"], omega)
            k["A_turn"], k["A_turn_dot"] = A, A_dot
            M_hh = M_hh + Gh @ A @ np.swapaxes(Gh, 1, 2)
            A_omega = (A @ omega[..., None])[..., 0]
            rate_terms = (A @ k["omegad_c"][..., None] + A_dot @ omega[..., None])[..., 0]
            Q_h = Q_h + (Z[:, self._hrows] @ A_omega[..., None])[..., 0] \
                - (Gh @ rate_terms[..., None])[..., 0]
            Q_e = Q_e + dT_deta
        return M_hh, M_he, Q_h, Q_e

    def _turned_inertia(self, eta, etad, omega):
        """Inertia change of the sections turned by their elastic rotation (propeller moment).

        A section with principal inertias J (per length) turned by the small rotation
        theta = R eta has the inertia C J C^T in the hinged frame, C = I + X + X^2/2,
        X = [theta x].  To second order in theta its kinetic energy in the frame's
        rotation omega exceeds 1/2 omega^T J omega by

            1/2 omega^T A omega = -theta . (omega x J omega)
                                  + 1/2 (theta x omega) . J (theta x omega)
                                  - 1/2 (theta x omega) . (theta x J omega),

        summed over the span: A = X1 J - J X1 + sum_g w_g (X^T J X - sym(X^T X J)),
        X1 = [int theta x].  For a twist tau about the span in the shaft rotation
        Omega e_y this is -1/2 Omega^2 (J_y - J_z) tau^2: the propeller moment, the
        restoring stiffness Omega^2 (J_y - J_z) that raises the torsion frequency to
        omega_tau^2 = omega_tau0^2 + Omega^2 (J_y - J_z)/J_x.  The gyroscopic
        terms of order J omega theta theta' are not modelled.

        Returns A (nb, 3, 3), its rate dA/dt, and dT_A/d eta (nb, n).
        """
        J = self.J_section
        b = self.basis
        theta = np.einsum("gan,bn->bga", b.R, eta)          # (nb, g, 3) section rotations
        thetad = np.einsum("gan,bn->bga", b.R, etad)
        m1, m1d = eta @ self._wR.T, etad @ self._wR.T        # int theta dx, its rate
        M2 = np.einsum("g,bga,bgc->bac", b.weight, theta, theta)
        M2d = np.einsum("g,bga,bgc->bac", b.weight, thetad, theta)
        M2d = M2d + np.swapaxes(M2d, 1, 2)
        A = self._turn_linear(m1) + self._turn_quadratic(M2)
        A_dot = self._turn_linear(m1d) + self._turn_quadratic(M2d)
        # T_A = sum_g w_g (-theta_g . c + 1/2 theta_g^T P theta_g) with c = omega x J omega,
        # P = [omega x]^T J [omega x] - sym([omega x]^T [J omega x])
        Jomega = J * omega
        c = cross(omega, Jomega)
        So, SJo = skew(omega), skew(Jomega)
        SoT = np.swapaxes(So, 1, 2)
        P = SoT @ (J[:, None] * So)
        cross_term = SoT @ SJo
        P = P - 0.5 * (cross_term + np.swapaxes(cross_term, 1, 2))
        P_theta = theta @ P                                  # P symmetric
        dT_deta = -(c @ self._wR) + np.einsum("g,gan,bga->bn", b.weight, b.R, P_theta)
        return A, A_dot, dT_deta

    def _turn_linear(self, m1):
        """X1 J - J X1 with X1 = [m1 x] (first-order inertia change)."""
        X1 = skew(m1)
        return X1 * self.J_section[None, None, :] - self.J_section[None, :, None] * X1

    def _turn_quadratic(self, M2):
        """sum_g w_g (X^T J X - sym(X^T X J)) from the second moments M2 = sum_g w_g theta theta^T."""
        XJX = np.einsum("ijmn,bmn->bij", self._T4, M2)
        trace = M2[:, 0, 0] + M2[:, 1, 1] + M2[:, 2, 2]
        XX = trace[:, None, None] * np.eye(3) - M2              # sum w X^T X
        XXJ = XX * self.J_section[None, None, :]
        return XJX - 0.5 * (XXJ + np.swapaxes(XXJ, 1, 2))

    # ---------------------------------------------------------------- dynamics
    def blade_terms(self, t, q, v):
        """Per-blade mass blocks M_loc (nb, nc, nc) and forces Q_loc (nb, nc); column 0 = beta.

        M = sum_g m_g L^T L (eq. 8-9); Q = sum_g L^T (F_ext - m_g a_c) + elastic, hinge and
        rotary terms.  Also returns the kinematics and the aerodynamic power of each blade.
        """
        p, b = self.p, self.basis
        k = self.kinematics(q, v)
        L = k["L"]
        nb, g, nc = L.shape[0], L.shape[1], L.shape[3]
        nh1 = 1 + self.n_hinge
        hub_velocity = None
        if self.hub_elastic:
            # hub translation columns: the inertial x and z axes in each blade's frame,
            # e_x^B = cos psi e^_x + sin psi e^_z, e_z^B = -sin psi e^_x + cos psi e^_z
            psi = k["beta"] + self.azimuth_offset
            cps, sps = np.cos(psi)[:, None], np.sin(psi)[:, None]
            E = np.stack([cps * k["ex"] + sps * k["ez"], -sps * k["ex"] + cps * k["ez"]], axis=-1)
            k["E_hub"] = E                                             # (nb, 3, 2)
            hub_rates = v[self.n_q - 2:]
            hub_velocity = E @ hub_rates                              # (nb, 3)
            L = np.concatenate([L, np.broadcast_to(E[:, None], (nb, g, 3, 2))], axis=-1)
            k["L"] = L
            nc = nc + 2
        ncb = nc - self.n_hub_translation                         # beta + the blade's own
        Lm = (L * self._sqrt_mass[None, :, None, None]).reshape(nb, 3 * g, nc)
        M_loc = np.swapaxes(Lm, 1, 2) @ Lm
        # external point forces: gravity along -Y and aerodynamic lift (+Y) / drag (hub +z,
        # against the rotation); the hub's Y and z in B are e^_y and e^_z.
        u = self.inputs
        if u.aero_lift_cos or u.aero_lift_sin:
            psi = k["beta"] + self.azimuth_offset
            lift = (u.aero_lift + u.aero_lift_cos * np.cos(psi) + u.aero_lift_sin * np.sin(psi))[:, None]
        else:
            lift = u.aero_lift
        loaded = bool(u.aero_lift or u.aero_drag or u.aero_lift_cos or u.aero_lift_sin)
        F_tot = -self.mass[None, :, None] * k["a_c"]          # external minus inertial point forces
        if loaded:
            F_dir = lift * k["ey"] + u.aero_drag * k["ez"]                 # (nb, 3)
            F_tot += self.aero_w[None, :, None] * F_dir[:, None, :]
            k["F_dir"], k["lift"] = F_dir, lift
        if p.gravity:
            F_tot -= (p.gravity * self.mass)[None, :, None] * k["ey"][:, None, :]
        qs = self.aero is not None and self._aero_on
        if qs:   # quasi-steady strip theory (rotor_fmu.aero)
            F_qs, k["aero"] = self.aero.loads(k, u, k["beta"] + self.azimuth_offset, hub_velocity)
            F_tot = F_tot + F_qs
        Q_loc = (np.swapaxes(L.reshape(nb, 3 * g, nc), 1, 2) @ F_tot.reshape(nb, 3 * g, 1))[..., 0]
        if self._has_rotary:
            M_hh, M_he, Q_h, Q_e = self._rotary(k)
            M_loc[:, :nh1, :nh1] += M_hh
            M_loc[:, :nh1, nh1:ncb] += M_he
            M_loc[:, nh1:ncb, :nh1] += np.swapaxes(M_he, 1, 2)
            M_loc[:, nh1:ncb, nh1:ncb] += self._RJR
            Q_loc[:, :nh1] += Q_h
            Q_loc[:, nh1:ncb] += Q_e
        if self._pitch_stiffness:
            # pitched sections: K(theta_k), and -dV/dbeta = -1/2 eta^T dK/dtheta eta dtheta/dpsi
            psi = k["beta"] + self.azimuth_offset
            K_b = k["K_blades"] = b.stiffness_at(self.blade_pitch(psi))
            eta = k["eta"]
            Q_loc[:, nh1:ncb] -= np.einsum("bij,bj->bi", K_b, eta)
            if u.cyclic_cos or u.cyclic_sin:
                dth = -u.cyclic_cos * np.sin(psi) + u.cyclic_sin * np.cos(psi)
                dK = b.stiffness_rate(self.blade_pitch(psi))
                Q_loc[:, 0] -= 0.5 * dth * np.einsum("bi,bij,bj->b", eta, dK, eta)
        else:
            Q_loc[:, nh1:ncb] -= k["eta"] @ b.K.T
        if self._has_damping:
            k["D"] = D = b.damping_at(k["betad"])
            Q_loc[:, nh1:ncb] -= k["etad"] @ D.T
        j = 1
        if self.flap_free:
            Q_loc[:, j] -= p.k_flap * k["phi"] + p.d_flap * k["phid"]
            j += 1
        if self.lag_free:
            Q_loc[:, j] -= p.k_lag * k["theta"] + p.d_lag * k["thetad"]
        if loaded:
            # point velocity v = omega x s + s' - beta' r e^_z
            vel = (k["s"] @ np.swapaxes(k["W"], 1, 2) + k["sd"]
                   - (k["betad"] * p.hub_radius) * k["ez"][:, None, :])
            if hub_velocity is not None:
                vel = vel + hub_velocity[:, None, :]
            aero_power = np.sum(F_dir * (self.aero_w @ vel), axis=-1)      # (nb,)
        else:
            aero_power = self._zero_rates
        if qs:
            aero_power = aero_power + k["aero"]["power"]
        k.update(F_tot=F_tot, M_loc=M_loc)
        return M_loc, Q_loc, k, aero_power

    def solve(self, t, q, v, full=False):
        """Accelerations q'' and the powers (and the kinematics if ``full``).

        Arrow structure: per-blade blocks solved in one batched call, the hub by
        its Schur complement (torque drive) or prescribed (speed drive).

        Powers ``[P_in, P_damped, P_1 ... P_nb]``: the input power (shaft torque or
        speed drive, and aerodynamics), the power of every damper, and the net power
        into each blade, P_k = P_joint,k + P_aero,k - P_damped,k, where
        P_joint,k = beta' tau_k is the power the hub delivers to blade k and tau_k
        the torque blade k needs from the hub (its row of the hub equation:
        M_bb,k beta'' + m_k . q''_k - Q_beta,k).  Their integrals close the energy
        balance of every body separately (:meth:`body_energies`).
        """
        p = self.p
        M_loc, Q_loc, k, aero_power = self.blade_terms(t, q, v)
        if self.hub_elastic:
            return self._solve_elastic_hub(t, q, v, M_loc, Q_loc, k, aero_power, full)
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
        blade_damp = self._blade_damping_power(k)
        joint = betad * (M_loc[:, 0, 0] * betadd + np.einsum("bi,bi->b", m_k, a_k) - Q_loc[:, 0])
        powers = np.concatenate([[torque * betad + np.sum(aero_power),
                                  p.d_shaft * betad ** 2 + np.sum(blade_damp)],
                                 joint + aero_power - blade_damp]
                                + ([aero_power] if self.aero is not None else []))
        if full:
            k.update(M_loc=M_loc, Q_loc=Q_loc, a=a, hub_torque=torque)
            return a, powers, k
        return a, powers

    def _solve_elastic_hub(self, t, q, v, M_loc, Q_loc, k, aero_power, full):
        """:meth:`solve` with the hub on its elastic support: the hub coordinates h = (beta, x, z)
        couple to every blade (columns 0 and the last two of each blade's block); the blades'
        blocks are solved in one batched call and h by the Schur complement of the 3x3 (torque
        drive) or 2x2 (speed drive: beta'' prescribed) hub block.  The joint power of blade k is
        h' . f_k, f_k its rows of the hub equations (the torque and the force it needs from the
        hub); the support's springs and dampers act on x, z in the inertial frame."""
        p = self.p
        nb, n = self.n_blades, self.n_blade
        nc = 1 + n
        hub = np.array([0, nc, nc + 1])                      # hub columns of a blade's block
        hq, hd = np.concatenate([[q[0]], q[-2:]]), np.concatenate([[v[0]], v[-2:]])
        G = M_loc[:, 1:nc][:, :, hub]                        # (nb, n, 3) blade-hub coupling
        M_k = M_loc[:, 1:nc, 1:nc]
        Q_k = Q_loc[:, 1:nc]
        H = M_loc[:, hub][:, :, hub].sum(axis=0)
        H = H + np.diag([self.hub_inertia, p.support_mass, p.support_mass])
        kx, kz, cx, cz = p.support_stiffness_x, p.support_stiffness_z, p.support_damping_x, p.support_damping_z
        Q_h = Q_loc[:, hub].sum(axis=0) - np.array([p.d_shaft * hd[0], kx * hq[1] + cx * hd[1],
                                                     kz * hq[2] + cz * hd[2]])
        if p.drive == "torque":
            torque = self.inputs.shaft_torque
            Q_h = Q_h + np.array([torque, 0.0, 0.0])
            free = np.array([0, 1, 2])
            fixed_acc = None
        else:
            ba = self.beta_acceleration
            betadd = ba(t) if callable(ba) else ba
            free = np.array([1, 2])
            fixed_acc = betadd
        Gf = G[:, :, free]
        rhs_k = Q_k if fixed_acc is None else Q_k - G[:, :, 0] * fixed_acc
        rhs_h = Q_h[free] if fixed_acc is None else Q_h[free] - H[free, 0] * fixed_acc
        if n:
            X = np.linalg.solve(M_k, np.concatenate([rhs_k[..., None], Gf], axis=-1))
            schur = H[np.ix_(free, free)] - np.einsum("bif,big->fg", Gf, X[..., 1:])
            hdd_free = np.linalg.solve(schur, rhs_h - np.einsum("bif,bi->f", Gf, X[..., 0]))
            a_k = X[..., 0] - X[..., 1:] @ hdd_free
        else:
            hdd_free = np.linalg.solve(H[np.ix_(free, free)], rhs_h)
            a_k = np.zeros((nb, 0), dtype=hdd_free.dtype)
        hdd = np.zeros(3, dtype=np.result_type(hdd_free, float))
        hdd[free] = hdd_free
        if fixed_acc is not None:
            hdd[0] = fixed_acc
            # the drive's torque: the hub rotation row with the accelerations known
            torque = H[0] @ hdd + np.einsum("bi,bi->", G[:, :, 0], a_k) - Q_h[0]
        a = np.concatenate([[hdd[0]], a_k.ravel(), hdd[1:]])
        blade_damp = self._blade_damping_power(k)
        # force/torque each blade needs from the hub: its rows of the hub equations
        f_k = np.einsum("bhj,bj->bh", M_loc[:, hub][:, :, hub], np.broadcast_to(hdd, (nb, 3))) \
            + np.einsum("bih,bi->bh", G, a_k) - Q_loc[:, hub]
        joint = f_k @ hd
        support_damp = cx * hd[1] ** 2 + cz * hd[2] ** 2
        powers = np.concatenate([[torque * hd[0] + np.sum(aero_power),
                                  p.d_shaft * hd[0] ** 2 + support_damp + np.sum(blade_damp)],
                                 joint + aero_power - blade_damp]
                                + ([aero_power] if self.aero is not None else []))
        if full:
            k.update(M_loc=M_loc, Q_loc=Q_loc, a=a, hub_torque=torque, hub_accelerations=hdd)
            return a, powers, k
        return a, powers

    def _blade_damping_power(self, k):
        """Power of the hinge dampers and the structural damping of each blade (nb,)."""
        p = self.p
        out = self._zero_rates
        if self.flap_free:
            out = out + p.d_flap * k["phid"] ** 2
        if self.lag_free:
            out = out + p.d_lag * k["thetad"] ** 2
        if self._has_damping:
            out = out + np.sum((k["etad"] @ k["D"]) * k["etad"], axis=-1)
        return out

    @property
    def n_work(self):
        """Length of the work vector: W_in, W_damped and one net work per blade (and, with the
        quasi-steady aerodynamics, the air's work on each blade: a scale for the energy guard)."""
        return 2 + self.n_blades * (2 if self.aero is not None else 1)

    def rhs(self, t, y):
        """First-order form y = [q, q', W]; y' = [q', q'', powers] (W: see :meth:`solve`)."""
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
        hub = [0] + list(range(self.n_q - self.n_hub_translation, self.n_q))
        loc_hub = [0] + list(range(1 + n, 1 + n + self.n_hub_translation))
        for i in range(nb):  # assembly for tests and linearisation only
            sl = slice(1 + i * n, 1 + (i + 1) * n)
            M[np.ix_(hub, list(range(sl.start, sl.stop)))] = M_loc[i][np.ix_(loc_hub, range(1, 1 + n))]
            M[sl, hub] = M_loc[i][1:1 + n][:, loc_hub]
            M[sl, sl] = M_loc[i, 1:1 + n, 1:1 + n]
            if self.hub_elastic:
                M[np.ix_(hub, hub)] += M_loc[i][np.ix_(loc_hub, loc_hub)]
        if self.hub_elastic:
            M[0, 0] -= M_loc[:, 0, 0].sum()          # counted twice: before the loop and in it
            M[hub[1], hub[1]] += self.p.support_mass
            M[hub[2], hub[2]] += self.p.support_mass
        return M

    def quadratic_velocity_vector(self, q, v):
        """Q_v (n_q,) in the virtual-power form -sum m L^T a_c (plus rotary inertia)."""
        k = self.kinematics(q, v)
        Qv = -np.einsum("g,bgai,bga->bi", self.mass, k["L"], k["a_c"])
        if self._has_rotary:
            _, _, Q_h, Q_e = self._rotary(k)
            Qv = Qv + np.concatenate([Q_h, Q_e], axis=1)
        return np.concatenate([[Qv[:, 0].sum()], Qv[:, 1:].ravel()])

    @contextlib.contextmanager
    def unloaded(self):
        """No inputs and no gravity inside the block (linearisation about the spinning blade)."""
        saved, saved_g, saved_a = self.inputs, self.p.gravity, self._aero_on
        self.inputs, self.p.gravity, self._aero_on = Inputs(), 0.0, False
        try:
            yield self
        finally:
            self.inputs, self.p.gravity, self._aero_on = saved, saved_g, saved_a

    def blade_stiffness(self, q, v):
        """K = -dQ/dq of blade 1's coordinates (hinges, eta) at (q, q'), by complex step
        (exact to round-off; the assembly is complex-safe)."""
        h = 1e-30
        cols = []
        for j in range(self.n_blade):  # linearisation at set-up, not the right-hand side
            z = q.astype(complex)
            z[1 + j] += 1j * h
            cols.append(self.blade_terms(0.0, z, v.astype(complex))[1][0, 1:1 + self.n_blade].imag / h)
        return -np.array(cols).T

    def blade_matrices(self, omega):
        """Mass and linearised stiffness of blade 1's coordinates (hinges, eta) at rest in the
        frame spinning at ``omega``: M(q0) and K_lin = -dQ/dq, symmetrised.

        K_lin holds the elastic stiffness, the hinge springs, the centrifugal stiffening
        and the in-plane softening; inputs and gravity are off.
        """
        key = float(omega)
        cache = self._blade_matrix_cache
        if key in cache:
            return cache[key]
        q, v = self.initial_state()
        v[0] = omega
        n = self.n_blade
        M = self.mass_matrix(q)[1:1 + n, 1:1 + n].real
        with self.unloaded():
            K = self.blade_stiffness(q, v)
        cache[key] = (0.5 * (M + M.T), 0.5 * (K + K.T))
        return cache[key]

    # ----------------------------------------------------------------- outputs
    def body_energies(self, q, v, terms=None):
        """Energies of the hub and of each blade [J], as a dict.

        ``hub`` = 1/2 I_hub beta'^2; blade k: ``blades`` E_k = T_k + V_k with
        T_k = 1/2 v_k^T M_k v_k, v_k = (beta', q'_k) (kinetic energy in the inertial
        frame) and V_k = V_elastic + V_spring + V_gravity (``potential``);
        ``rotation`` = 1/2 M_bb,k beta'^2 (the plain rotation of the blade) and
        ``relative`` = |beta' m_k . q'_k| + 1/2 q'_k^T M_kk q'_k (the rest of T_k, made
        non-negative): the scales of the blade's own motion for the energy guard.
        ``terms`` = the output of :meth:`blade_terms` at (q, q') when already at hand.
        """
        p = self.p
        M_loc, _, k, _ = terms if terms is not None else self.blade_terms(0.0, q, v)
        betad = k["betad"]
        vb = v[1:1 + self.n_blades * self.n_blade].reshape(self.n_blades, self.n_blade)
        hub_extra = 0.0
        if self.hub_elastic:
            # the blades' block columns: beta, own coordinates, hub translations
            vb = np.concatenate([vb, np.broadcast_to(v[-2:], (self.n_blades, 2))], axis=1)
            x, z, xd, zd = q[-2], q[-1], v[-2], v[-1]
            hub_extra = 0.5 * (p.support_mass * (xd * xd + zd * zd) + p.support_stiffness_x * x * x
                               + p.support_stiffness_z * z * z)
        coupling = betad * np.einsum("bi,bi->b", M_loc[:, 1:, 0], vb)
        own = 0.5 * np.einsum("bi,bij,bj->b", vb, M_loc[:, 1:, 1:], vb)
        rotation = 0.5 * M_loc[:, 0, 0] * betad ** 2
        if self._pitch_stiffness:
            K_b = self.basis.stiffness_at(self.blade_pitch(k["beta"] + self.azimuth_offset))
            V = 0.5 * np.einsum("bi,bij,bj->b", k["eta"], K_b, k["eta"])
        else:
            V = 0.5 * np.einsum("bi,ij,bj->b", k["eta"], self.basis.K, k["eta"])
        if self.flap_free:
            V = V + 0.5 * p.k_flap * k["phi"] ** 2
        if self.lag_free:
            V = V + 0.5 * p.k_lag * k["theta"] ** 2
        height = np.einsum("bga,ba->bg", k["s"], k["ey"]) + p.hub_radius * np.sum(k["ex"] * k["ey"], -1)[:, None]
        V = V + p.gravity * height @ self.mass
        real = np.real
        return dict(hub=float(real(0.5 * self.hub_inertia * betad ** 2 + hub_extra)),
                    blades=real(rotation + coupling + own + V), potential=real(V),
                    rotation=real(rotation), relative=real(np.abs(coupling) + own))

    def energy(self, q, v, terms=None):
        """Total energy T + V_elastic + V_hinge springs + V_gravity [J] (sum of :meth:`body_energies`)."""
        e = self.body_energies(q, v, terms)
        return float(e["hub"] + np.sum(e["blades"]))

    def outputs(self, t, q, v, accelerations=None):
        """Public outputs (root loads at ``accelerations`` if given, else at this model's own); signs: phi up, theta and z quantities positive in the direction of rotation.

        Internally +theta already leads (A3 = Ry turns e_x towards -z, the direction of
        rotation), while the elastic lag coordinate w points against the rotation, so
        the lag tip outputs are -w and -w'.  Root loads: the blade's force on the hub and
        the moment about the hinge point, in the hinged frame, by force summation
        (external minus inertial forces, with the section rotary inertia).
        """
        a, powers, k = self.solve(t, q, v, full=True)
        if accelerations is not None:
            a = accelerations
        b = self.basis
        nb = self.n_blades
        eta = k["eta"]
        tip = eta @ b.tip.T                 # (nb, 3): u, v, w
        slopes = eta @ b.tip_slopes.T       # (nb, 2): v', w'
        nbl = nb * self.n_blade
        qdd_loc = np.concatenate([np.full((nb, 1), a[0]), a[1:1 + nbl].reshape(nb, self.n_blade)]
                                 + ([np.broadcast_to(a[-2:], (nb, 2))] if self.hub_elastic else []), axis=1)
        F_net = k["F_tot"] - self.mass[None, :, None] * np.einsum("bgai,bi->bga", k["L"], qdd_loc)
        force = F_net.sum(axis=1)
        moment = cross(k["s"], F_net).sum(axis=1)
        if self._has_rotary:
            # -int (J omega_s' + omega x J omega_s), omega_s' = G q'' + omega'_c + R eta''
            nh1 = 1 + self.n_hinge
            Gh = k["vecs"][:, self._lrows]
            wdot = (self._wsum * (np.einsum("bia,bi->ba", Gh, qdd_loc[:, :nh1]) + k["omegad_c"])
                    + qdd_loc[:, nh1:1 + self.n_blade] @ self._wR.T)
            Jw = self.J_section * (self._wsum * k["omega"] + k["etad"] @ self._wR.T)
            moment = moment - self.J_section * wdot - cross(k["omega"], Jw)
            if self._turning:
                # turned sections: h = A omega more, dh/dt = A omega' + A' omega + omega x h
                omega = k["omega"]
                A = k["A_turn"]
                omega_dot = np.einsum("bia,bi->ba", Gh, qdd_loc[:, :nh1]) + k["omegad_c"]
                A_omega = (A @ omega[..., None])[..., 0]
                moment = moment - ((A @ omega_dot[..., None]) + (k["A_turn_dot"] @ omega[..., None]))[..., 0] \
                    - cross(omega, A_omega)
        # physical tip position in the hub frame: height above the hub plane (+Y) and
        # in-plane displacement in the direction of rotation (-z of the hub frame)
        s_tip = eta @ b.tip.T
        s_tip[:, 0] += self.p.blade_length   # foreshortening of the tip: second order here
        rho_tip = self.p.hub_radius * k["ex"] + s_tip
        tip_height = np.sum(rho_tip * k["ey"], axis=-1)
        tip_lead = -np.sum(rho_tip * k["ez"], axis=-1)
        return dict(
            tip_height=tip_height, tip_lead=tip_lead,
            beta=float(k["beta"]), beta_dot=float(k["betad"]),
            phi=np.array(k["phi"], float), theta=np.array(k["theta"], float),
            tip_defl_y=tip[:, 1].copy(), tip_defl_z=-tip[:, 2],
            tip_slope_y=slopes[:, 0].copy(), tip_slope_z=-slopes[:, 1],
            root_force_y=force[:, 1].copy(), root_moment_flap=moment[:, 2].copy(),
            root_moment_lag=moment[:, 1].copy(),
            hub_torque=float(k["hub_torque"]),
            energy=self.energy(q, v, (k["M_loc"], None, k, None)),
            **self._aero_outputs(k), **self._hub_outputs(q, k, F_net))

    def load_outputs(self, q, v, a):
        """The outputs of :meth:`_aero_outputs` and :meth:`_hub_outputs` of the prescribed-load,
        fixed-hub model from the kinematics and given accelerations ``a`` (the compiled
        backend's outputs: cheaper than a second right-hand side)."""
        k = self.kinematics(q, v)
        u = self.inputs
        nb = self.n_blades
        qdd_loc = np.concatenate([np.full((nb, 1), a[0]), a[1:].reshape(nb, self.n_blade)], axis=1)
        F_net = -self.mass[None, :, None] * (k["a_c"] + np.einsum("bgai,bi->bga", k["L"], qdd_loc))
        if u.aero_lift or u.aero_drag or u.aero_lift_cos or u.aero_lift_sin:
            psi = k["beta"] + self.azimuth_offset
            lift = (u.aero_lift + u.aero_lift_cos * np.cos(psi) + u.aero_lift_sin * np.sin(psi))[:, None]
            k["F_dir"], k["lift"] = lift * k["ey"] + u.aero_drag * k["ez"], lift
            F_net = F_net + self.aero_w[None, :, None] * k["F_dir"][:, None, :]
        # gravity acts along the shaft: no in-plane part
        return {**self._aero_outputs(k), **self._hub_outputs(q, k, F_net)}

    def _hub_outputs(self, q, k, F_net):
        """hub_x, hub_z [m]: the hub's in-plane translation (0 when fixed); hub_force_x,
        hub_force_z [N]: the in-plane force of the blades on the hub, inertial axes (the
        vibratory hub load; what the support carries)."""
        if "E_hub" in k:
            E = k["E_hub"]
        else:
            psi = k["beta"] + self.azimuth_offset
            cps, sps = np.cos(psi)[:, None], np.sin(psi)[:, None]
            E = np.stack([cps * k["ex"] + sps * k["ez"], -sps * k["ex"] + cps * k["ez"]], axis=-1)
        f = np.einsum("ba,bah->h", F_net.sum(axis=1), E).real
        x, z = (float(q[-2]), float(q[-1])) if self.hub_elastic else (0.0, 0.0)
        return dict(hub_x=x, hub_z=z, hub_force_x=float(f[0]), hub_force_z=float(f[1]))

    def _aero_outputs(self, k):
        """thrust [N] (aerodynamic force along the shaft, +Y), rotor_torque_aero [N m] (the
        aerodynamic torque the shaft must supply), inflow_ratio (V_c + v_i)/(Omega R) and
        thrust_coefficient T/(rho pi R^2 (Omega R)^2) of the quasi-steady model (0 when
        prescribed); the prescribed aero_* loads count in thrust and torque."""
        thrust = torque = 0.0
        lam = ct = 0.0
        if "aero" in k:
            a = k["aero"]
            thrust, torque = float(np.real(a["thrust"])), float(np.real(a["torque"]))
            lam, ct = float(np.real(a["inflow_ratio"])), float(np.real(a["thrust_coefficient"]))
        if "F_dir" in k:
            # the prescribed lift is along the shaft (no torque), the drag in the plane (no thrust)
            u = self.inputs
            thrust += float(np.real(np.sum(np.broadcast_to(k["lift"], (self.n_blades, 1)))))
            if u.aero_drag:
                rho_p = k["s"] + self.p.hub_radius * k["ex"][:, None, :]
                drag = (u.aero_drag * self.aero_w)[None, :, None] * k["ez"][:, None, :]
                torque -= float(np.real(np.sum(cross(rho_p, drag) * k["ey"][:, None, :])))
        return dict(thrust=thrust, rotor_torque_aero=torque, inflow_ratio=lam, thrust_coefficient=ct)


# ------------------------------------------------------------------ blade bases
def fe_blade_model(p: RotorParameters, fe: BladeBasis) -> RotorModel:
    """One FE blade of the rotor ``p``, speed-driven, at rest in its hinged frame: the model
    whose linearisation gives the rotating modes, static corrections and damping."""
    single = p.replace(n_blades=1, drive="speed", fidelity="fe", phi0=0.0, theta0=0.0, hub_support="fixed",
                       rotor_inertia=max(p.rotor_inertia, 1.0 + p.mass_per_length * p.radius ** 3))
    return RotorModel(single, basis=fe)


def static_load_shapes(model: RotorModel, omega: float, loads) -> np.ndarray:
    """Elastic part of the static response of the blade spinning at ``omega`` to each load in
    ``loads`` (Inputs, or None for the centrifugal load of the undeformed blade itself),
    linearised: K(omega) dq = Q (columns)."""
    M, K = model.blade_matrices(omega)
    q, v = model.initial_state()
    v[0] = omega
    nh = model.n_hinge
    out = []
    with model.unloaded():
        for load in loads:
            model.inputs = load if load is not None else Inputs()
            vv = v if load is None else np.zeros_like(v)
            Q = model.blade_terms(0.0, q, vv)[1][0, 1:].real
            # least squares: a free hinge without spring at rest has no static stiffness
            out.append(np.linalg.lstsq(K, Q, rcond=None)[0][nh:])
    return np.array(out).T


def coupling_shapes(model: RotorModel, omega: float, primaries: np.ndarray) -> np.ndarray:
    """Second-order ("modal derivative") shapes of the blade spinning at ``omega``.

    For every pair (a, b) of primary directions (columns of ``primaries``, blade
    coordinates) the elastic part of K^-1 d2Q/dq_a dq_b and K^-1 d2Q/dq_a dq'_b: the
    static response to the forces that a deflection along a produces together with a
    deflection or a motion along b (Idelsohn & Cardona, Comput. Methods Appl. Mech.
    Engrg. 49, 1985).  With a flapped blade these are the in-plane Coriolis loads of
    the flapping (radial velocity of the foreshortening) and the stretch that the
    flap-lag coupling of a bent rotating blade needs.  Second derivatives: a central
    difference of complex-step first derivatives (exact in the second direction).
    """
    M, K = model.blade_matrices(omega)
    q0, v0 = model.initial_state()
    v0[0] = omega
    nh = model.n_hinge
    step, h = 1e-4, 1e-30

    def d2(a, b, rate):
        out = []
        for s in (1.0, -1.0):
            q, v = q0.astype(complex), v0.astype(complex)
            q[1:] += s * step * a
            if rate:
                v[1:] += 1j * h * b
            else:
                q[1:] += 1j * h * b
            with model.unloaded():
                out.append(model.blade_terms(0.0, q, v)[1][0, 1:].imag / h)
        return (out[0] - out[1]) / (2 * step)

    shapes = []
    n_p = primaries.shape[1]
    for i in range(n_p):  # set-up of the basis, not the right-hand side
        for j in range(n_p):
            for rate in (False, True):
                if not rate and j < i:
                    continue                      # d2Q/dq_a dq_b is symmetric
                s = np.linalg.lstsq(K, d2(primaries[:, i], primaries[:, j], rate), rcond=None)[0][nh:]
                if np.linalg.norm(s) > 0:
                    shapes.append(s)
    return np.array(shapes).T if shapes else np.zeros((model.n_elastic, 0))


def rotating_modes(model: RotorModel, omega: float, n_modes: int) -> np.ndarray:
    """Elastic parts (columns) of the ``n_modes`` lowest modes of the blade spinning at ``omega``
    that are not dominated by a hinge angle.

    With free hinges the modes dominated by the hinge angles are the rigid flap/lag
    motions, already carried by phi and theta: they are dropped, and the bending part
    (eta) of the remaining modes is kept.  (Clamped-root modes would be almost
    collinear with the rigid hinge rotation once centrifugal stiffening straightens
    them, which makes the mass matrix ill-conditioned and the equations stiff.)
    """
    M, K = model.blade_matrices(omega)
    nh = model.n_hinge
    import scipy.linalg   # set-up only: a model from a cached basis starts without scipy
    lam, modes = scipy.linalg.eigh(K, M, subset_by_index=[0, min(n_modes + nh, M.shape[0]) - 1])
    if nh:
        hinge_share = np.einsum("ij,ik,kj->j", modes[:nh], M[:nh, :], modes)
        keep = np.sort(np.argsort(hinge_share)[:n_modes])
        modes = modes[:, keep]
    return modes[nh:]


#: a second-order shape joins the modal basis when more than this fraction of it lies
#: outside the span of the modes and static corrections (mass norm)
COUPLING_NEW_CONTENT = 0.1
#: likewise a mode of the blade at rest against the modes at the basis speed: only
#: near-duplicates are dropped (the modes at both speeds together make the basis valid in
#: between: on Kane's spin-up they halve... see docs/model.md)
SPEED_NEW_CONTENT = 1e-3


def modal_basis(p: RotorParameters, fe: BladeBasis, model: RotorModel) -> tuple:
    """Elastic coordinates of the modal blade: a reduction of the FE blade valid from rest to
    the basis speed Omega_b = ``p.basis_speed``.

    Spanned by

    * the ``p.n_modes`` lowest rotating modes (not dominated by a hinge angle) at rest and
      at Omega_b, from the FE model's own mass and linearised stiffness (elastic + hinge
      springs + centrifugal stiffening and in-plane softening, by complex-step
      differentiation of the FE forces), so that the modal and the FE model share one
      set of equations and the basis follows the stiffening over a run-up;
    * ``p.static_correction``: the static responses to unit lift and drag with the
      aerodynamic span distribution, at rest and at Omega_b (modal truncation
      augmentation: the root bending that a few modes miss next to a soft hinge), and to
      the centrifugal load at Omega_b (the stretch: a blade starting undeformed
      stretches, and the Coriolis force of the stretching drives the lag motion);
    * ``p.coupling_correction``: the second-order shapes of :func:`coupling_shapes` for
      the free hinge angles and the lift/drag shapes, where they add new content
      (more than ``COUPLING_NEW_CONTENT`` outside the span above), compressed.

    Re-oriented by :func:`rotor_fmu.basis.modal_directions` at Omega_b.  Returns
    (basis, phi), phi (n_fe, n) the projection eta_fe = phi eta.
    """
    from .parameters import ParameterError
    if p.n_modes > fe.n:
        raise ParameterError("n_modes", p.n_modes, f"[1, {fe.n}] (elastic DOFs of the FE blade)")
    top = p.basis_speed
    nh = model.n_hinge
    M, K = model.blade_matrices(top)
    M_e, K_e = M[nh:, nh:], K[nh:, nh:]

    def with_new_content(base, shapes, threshold):
        """``base`` plus the directions of ``shapes`` that lie outside its span by more than
        ``threshold`` (mass-weighted, each shape normalised), compressed by an SVD."""
        shapes = shapes[:, np.linalg.norm(shapes, axis=0) > 0]
        if shapes.shape[1] == 0:
            return base
        inside = base @ np.linalg.lstsq(base.T @ M_e @ base, base.T @ M_e @ shapes, rcond=None)[0]
        new = (shapes - inside) / np.sqrt(np.einsum("ij,ik,kj->j", shapes, M_e, shapes))
        U, sv, _ = np.linalg.svd(new, full_matrices=False)
        return np.hstack([base, U[:, sv > threshold]])

    base = rotating_modes(model, top, p.n_modes)
    if top > 0:
        base = with_new_content(base, rotating_modes(model, 0.0, p.n_modes), SPEED_NEW_CONTENT)
    unit_loads = (Inputs(aero_lift=1.0), Inputs(aero_drag=1.0))
    loads_top = static_load_shapes(model, top, unit_loads)
    if p.static_correction:
        extra = [loads_top] + ([static_load_shapes(model, 0.0, unit_loads),
                                static_load_shapes(model, top, (None,))] if top > 0 else [])
        base = np.hstack([base] + extra)
        base = base[:, np.linalg.norm(base, axis=0) > 0]
    if p.coupling_correction:
        primaries = [np.eye(model.n_blade)[:, :nh]]
        load_dirs = np.vstack([np.zeros((nh, 2)), loads_top])
        primaries.append(load_dirs / np.linalg.norm(load_dirs, axis=0))
        base = with_new_content(base, coupling_shapes(model, top, np.hstack(primaries)),
                                COUPLING_NEW_CONTENT)
    phi, freq = modal_directions(M_e, K_e, base, fe)
    labels = tuple(f"mode{i + 1}" for i in range(phi.shape[1]))
    return fe.project(phi, labels, frequencies=freq), phi


def make_basis(p: RotorParameters) -> BladeBasis:
    """The blade basis of the fidelity ``p.fidelity``, with its structural damping.

    Damping: modal damping of ratio ``p.structural_damping`` on every mode of the
    elastic coordinates (hinges held) of the blade at rest and spinning at
    ``p.nominal_speed``, interpolated linearly in the rotor speed in between
    (:meth:`BladeBasis.damping_at`); the same definition for the FE and the modal blade,
    so both model one blade.
    """
    if p.fidelity == "rigid":
        return rigid_basis(p)
    fe = fe_basis(p)
    model = fe_blade_model(p, fe)
    if p.fidelity == "fe":
        basis, phi = fe, np.eye(fe.n)
    else:
        basis, phi = modal_basis(p, fe, model)
    if p.structural_damping > 0:
        nh = model.n_hinge

        def damping(omega):
            M, K = model.blade_matrices(omega)
            return modal_damping(phi.T @ M[nh:, nh:] @ phi, phi.T @ K[nh:, nh:] @ phi, p.structural_damping)
        if p.nominal_speed > 0:
            basis = replace(basis, D=damping(p.nominal_speed), D_rest=damping(0.0),
                            damping_speed=p.nominal_speed)
        else:
            basis = replace(basis, D=damping(0.0))
    return basis
