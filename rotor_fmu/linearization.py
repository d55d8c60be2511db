"""Linearised rotor at constant speed: state matrix, multi-blade coordinates, modal damping.

The rotor is held at its speed (``drive = 'speed'``, beta'' = 0) and linearised about a
state (q, q') by complex-step differentiation of the accelerations (exact to round-off),
over every coordinate except the hub angle: the blades' and, with ``hub_support =
'elastic'``, the hub's translations.  The blade coordinates live in the rotating frames,
the hub's in the fixed one, so the state matrix depends on the azimuth; for n >= 3 alike
blades on an isotropic support the multi-blade (Coleman) transform makes it constant
(:func:`multiblade_matrix`), and its eigenvalues are the exponents of the periodic system
(Johnson, Helicopter Theory, 1980: multi-blade coordinates; ground resonance).
"""
from __future__ import annotations

import numpy as np

_H = 1e-30


def free_indices(model):
    """Coordinates of the linearisation: every one but the hub angle."""
    return np.arange(1, model.n_q)


def state_matrix(model, q, v, t=0.0):
    """A (2m, 2m) of x = (q_f, q_f') with q_f = q[1:], at the hub speed v[0] held (beta'' = 0)."""
    idx = free_indices(model)
    m = idx.size
    A = np.zeros((2 * m, 2 * m))
    A[:m, m:] = np.eye(m)
    saved = model.beta_acceleration
    model.beta_acceleration = 0.0
    try:
        for j, c in enumerate(idx):  # linearisation, not the right-hand side
            for block, base in ((0, q), (1, v)):
                z = base.astype(complex)
                z[c] += 1j * _H
                qq, vv = (z, v.astype(complex)) if block == 0 else (q.astype(complex), z)
                a = model.solve(t, qq, vv)[0]
                A[m:, block * m + j] = a[idx].imag / _H
    finally:
        model.beta_acceleration = saved
    return A


def damping_ratios(eigenvalues):
    """Frequency |Im s| [rad/s] and damping ratio -Re s/|s| of each eigenvalue."""
    s = np.asarray(eigenvalues)
    return np.abs(s.imag), -s.real / np.maximum(np.abs(s), 1e-300)


def multiblade_transform(model, psi1):
    """T (m, m) with q_f = T z: blade coordinates from multi-blade coordinates at the azimuth
    ``psi1`` of blade 1, hub coordinates (fixed frame) unchanged.

    For blade coordinate j of blade k at psi_k = psi1 + 2 pi (k-1)/n: collective z_0, cyclic
    z_nc, z_ns (n = 1 .. (N-1)/2) and, for even N, the differential z_d:
    q_jk = z_0 + sum_n (z_nc cos n psi_k + z_ns sin n psi_k) + z_d (-1)^k.
    Returns T, dT/dpsi1 and d2T/dpsi1^2 (for a rotor turning at a constant speed).
    """
    nb, n = model.n_blades, model.n_blade
    m = model.n_q - 1
    psi = psi1 + model.azimuth_offset
    cols, dcols, ddcols = [np.ones(nb)], [np.zeros(nb)], [np.zeros(nb)]
    for h in range(1, (nb - 1) // 2 + 1):
        cols += [np.cos(h * psi), np.sin(h * psi)]
        dcols += [-h * np.sin(h * psi), h * np.cos(h * psi)]
        ddcols += [-h * h * np.cos(h * psi), -h * h * np.sin(h * psi)]
    if nb % 2 == 0 and nb > 1:
        cols.append((-1.0) ** np.arange(nb))
        dcols.append(np.zeros(nb))
        ddcols.append(np.zeros(nb))
    nbl = nb * n
    out = []
    for c, diag in ((cols, 1.0), (dcols, 0.0), (ddcols, 0.0)):
        T = diag * np.eye(m)
        T[:nbl, :nbl] = np.kron(np.array(c).T, np.eye(n))   # row k*n + j, column i*n + j
        out.append(T)
    return tuple(out)


def multiblade_matrix(model, q, v):
    """State matrix in multi-blade coordinates, z' = A_mbc z, at the state (q, q') with the
    rotor turning at v[0]: A_mbc = P^-1 (A P - P'), x = P z, P = [[T, 0], [T', T]]."""
    A = state_matrix(model, q, v)
    omega = float(np.real(v[0]))
    T, dT, ddT = multiblade_transform(model, float(np.real(q[0])))
    Td, Tdd = omega * dT, omega ** 2 * ddT
    m = T.shape[0]
    P = np.block([[T, np.zeros((m, m))], [Td, T]])
    Pd = np.block([[Td, np.zeros((m, m))], [Tdd, Td]])
    return np.linalg.solve(P, A @ P - Pd)


def multiblade_to_state(model, q, v, z):
    """The perturbation (dq, dv) of all coordinates (the hub angle's zero) of a real multi-blade
    state z = (z_q, z_q') at the state (q, q'): q_f = T z_q, q_f' = T' z_q + T z_q'."""
    omega = float(np.real(v[0]))
    T, dT, _ = multiblade_transform(model, float(np.real(q[0])))
    m = T.shape[0]
    dq, dv = np.zeros(model.n_q), np.zeros(model.n_q)
    dq[1:] = T @ z[:m]
    dv[1:] = omega * dT @ z[:m] + T @ z[m:]
    return dq, dv


def _harmonic_names(n_blades):
    names = ["collective"]
    for h in range(1, (n_blades - 1) // 2 + 1):
        names += [f"cyclic-{h}c", f"cyclic-{h}s"]
    if n_blades % 2 == 0 and n_blades > 1:
        names.append("differential")
    return names


def rotor_modes(p, omega, inputs=None, equilibrium=True, oscillatory_only=True):
    """Frequency, damping ratio and label of every mode of the whole rotor at the speed ``omega``.

    The rotor ``p`` (its own fidelity, hub support and aerodynamics; numpy model, speed held)
    is linearised about its static equilibrium spinning at ``omega`` under ``inputs``
    (default: none; ``equilibrium=False``: about the undeformed state), in multi-blade
    coordinates for n >= 3 blades (fixed-frame frequencies), else in the blades' frames.
    Returns a list of dicts, one per eigenvalue with Im > 0 (and the real ones unless
    ``oscillatory_only``), by frequency: ``frequency`` [rad/s] (fixed frame in multi-blade
    coordinates), ``decay_rate`` -Re s [1/s] (the same in every frame: negative = growing),
    ``damping_ratio`` -Re s/|s| (of the frame it is given in: a cyclic mode's fixed-frame
    frequency Omega -+ omega_r differs from its rotating one), ``eigenvalue``, ``label`` (the
    dominant harmonic and coordinate: 'collective flap', 'cyclic-1 lag regressing' (fixed-frame
    frequency |Omega - omega_r|), 'cyclic-1 lag progressive' (Omega + omega_r), 'cyclic-1 flap
    aperiodic' (a rotating-frame root without oscillation, seen at Omega), 'cyclic-1 lag' at rest
    (Omega = 0: no whirl direction), 'hub', ...) and
    ``content`` (the shares of the harmonics, the coordinates and the hub, by displacement).
    """
    from .rotor import Inputs, RotorModel
    model = RotorModel(p.replace(drive="speed", omega0=float(omega), backend="numpy"))
    model.inputs = inputs if inputs is not None else Inputs(shaft_speed=float(omega))
    model.beta_acceleration = 0.0
    if equilibrium:
        q, v, ok = model.static_equilibrium(float(omega))
        if not ok:
            q, v = model.initial_state()
            v[0] = omega
    else:
        q, v = model.initial_state()
        v[0] = omega
    nb, n = model.n_blades, model.n_blade
    mbc = nb >= 3
    A = multiblade_matrix(model, q, v) if mbc else state_matrix(model, q, v)
    ev, vec = np.linalg.eig(A)
    m = A.shape[0] // 2
    size = model.coordinate_size[1:]               # metres per unit of each coordinate
    kinds = (["flap"] if model.flap_free else []) + (["lag"] if model.lag_free else []) + ["elastic"] * model.n_elastic
    harmonics = _harmonic_names(nb) if mbc else [f"blade {k + 1}" for k in range(nb)]
    out = []
    for i in np.argsort(np.abs(ev.imag) + 1e-9 * np.abs(ev.real)):
        s = ev[i]
        if s.imag < 0 or (s.imag == 0 and oscillatory_only) \
                or (oscillatory_only and abs(s.imag) < 1e-9 * abs(s)):
            continue
        z = vec[:m, i] * size
        w = np.abs(z) ** 2
        total = w.sum() + 1e-300
        blade = w[:nb * n].reshape(nb, n)              # rows: harmonics (MBC) or blades
        content = {h: float(blade[j].sum() / total) for j, h in enumerate(harmonics)}
        for kind in dict.fromkeys(kinds):
            content[kind] = float(sum(blade[:, c].sum() for c, kk in enumerate(kinds) if kk == kind) / total)
        content["hub"] = float(w[nb * n:].sum() / total)
        if content["hub"] > 0.5:
            label = "hub"
        else:
            if mbc:
                # a cyclic pair counts as one harmonic
                pairs = {}
                for j, h in enumerate(harmonics):
                    key = h[:-1] if h.startswith("cyclic") else h
                    pairs[key] = pairs.get(key, 0.0) + content[h]
                harmonic = max(pairs, key=pairs.get)
            else:
                harmonic = max(harmonics, key=content.get)
            coordinate = max(dict.fromkeys(kinds), key=content.get)
            if coordinate == "elastic":
                # the elastic coordinates by their physical direction at the tip
                b = model.basis
                zb = z[:nb * n].reshape(nb, n)[:, model.n_hinge:] / size[model.n_hinge:n]
                tip = np.abs(zb @ b.tip.T) ** 2
                coordinate = ("axial", "flap", "lag")[int(np.argmax(tip.sum(axis=0)))] + " bending"
            label = f"{harmonic} {coordinate}"
            # a rotor at rest has no whirl direction to tell apart, and a mode that does not
            # oscillate in the rotating frame (a real rotating root) is seen at exactly the
            # rotor speed, its two whirls at one frequency: in both cases which eigenvector eig
            # returns is round-off, so neither is called progressive or regressing
            at_rest = abs(omega) <= 1e-9 * max(abs(s), 1.0)
            aperiodic = abs(s.imag - abs(omega)) <= 1e-7 * max(abs(omega), abs(s), 1.0)
            if mbc and harmonic.startswith("cyclic") and s.imag > 0 and not at_rest and aperiodic:
                label += " aperiodic"
            elif mbc and harmonic.startswith("cyclic") and s.imag > 0 and not at_rest:
                j = harmonics.index(harmonic + "c")
                zc, zs = vec[j * n:(j + 1) * n, i], vec[(j + 1) * n:(j + 2) * n, i]
                # (z_c, z_s) ~ (cos wt, sin wt) is a whirl with the rotation in the fixed frame; it
                # is the progressive mode (Omega + omega_r) only if also faster than the rotor
                forward = np.imag(np.vdot(zc, zs)) < 0
                label += " progressive" if forward and s.imag > abs(omega) else " regressing"
        freq, zeta = damping_ratios(np.array([s]))
        out.append(dict(frequency=float(freq[0]), decay_rate=float(-s.real), damping_ratio=float(zeta[0]),
                        eigenvalue=complex(s), label=label, content=content))
    return out
