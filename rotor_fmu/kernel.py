"""The compiled kernel (``rotor_fmu/_kernel/rotor_kernel.c``) behind the numpy model's interface.

The kernel is a plain C library built at install time (``pip install -e .`` compiles it
as ``rotor_fmu/_rotor_kernel*.so``; see ``setup.py``) and loaded here with ctypes.  It
computes the same quantities as :class:`rotor_fmu.rotor.RotorModel` under the same
names: the per-blade mass blocks and forces, the accelerations with the hub's Schur
complement, the powers, the body energies and the outputs, and it runs whole
communication intervals of generalized-alpha (with its error control and Newton
converge-or-fail logic: the decisions of :class:`rotor_fmu.integrators.GeneralizedAlpha`)
and RK4, so Python calls it once per communication step.

``backend = "compiled"`` (the default) selects it; ``"numpy"`` keeps the numpy
reference.  When the library is missing (no C compiler at install time) the numpy
backend runs and the log says so once.
"""
from __future__ import annotations

import contextlib
import ctypes
import logging
import math
from pathlib import Path

import numpy as np

from . import integrators as _integ
from .integrators import StepFailure
from .threads import single_threaded_blas
from .rotor import RotorModel

log = logging.getLogger("rotor_fmu")

_HERE = Path(__file__).resolve().parent
_lib = None
_load_error = None
_warned = False
_physics_warned = False

_d = ctypes.POINTER(ctypes.c_double)
_i32 = ctypes.POINTER(ctypes.c_int32)
_i64 = ctypes.POINTER(ctypes.c_int64)
_u8 = ctypes.POINTER(ctypes.c_uint8)


class _Spec(ctypes.Structure):
    _fields_ = ([(k, ctypes.c_int32) for k in ("nb", "g", "n", "flap_free", "lag_free", "drive", "has_rotary",
                                               "turning", "has_damping", "has_d_rest")]
                + [(k, ctypes.c_double) for k in ("hub_radius", "hub_inertia", "k_flap", "d_flap", "k_lag",
                                                  "d_lag", "d_shaft", "phi0", "theta0", "blade_length",
                                                  "damping_speed", "wsum")]
                + [(k, _d) for k in ("x", "weight", "mass", "aero_w", "S", "R", "H", "K", "D", "D_rest", "tip",
                                     "tip_slopes", "J", "wR", "RJR", "azimuth_offset")]
                # quasi-steady aerodynamics, pitch-turned bending axes, elastic hub
                + [(k, ctypes.c_int32) for k in ("quasi_steady", "aero_rotation", "pitch_stiffness", "hub_elastic")]
                + [(k, ctypes.c_double) for k in ("air_density", "lift_slope", "drag_coefficient", "chord", "radius",
                                                  "disk_area", "tip_loss", "sigma_a", "support_mass",
                                                  "support_stiffness_x", "support_stiffness_z", "support_damping_x",
                                                  "support_damping_z")]
                + [(k, _d) for k in ("w_lift", "w_drag", "twist", "K_pitch")])


class _GAConfig(ctypes.Structure):
    _fields_ = ([(k, ctypes.c_double) for k in ("am", "af", "gamma", "beta", "error_constant", "newton_kappa",
                                                "rtol", "max_step", "rate_scale", "first_share", "theta_floor")]
                + [(k, ctypes.c_int32) for k in ("max_iter", "max_halvings", "max_rejections")]
                + [("atol_q", _d), ("typical_q", _d), ("cyclic", _u8)])


class _GAMemory(ctypes.Structure):
    _fields_ = [(k, _d) for k in ("a", "ab", "powers", "a_prev", "scal", "f_q", "f_v", "lu")] + \
        [("piv", _i32), ("counters", _i64)]


class _RadauConfig(ctypes.Structure):
    _fields_ = ([(k, ctypes.c_double) for k in ("max_step", "rtol", "newton_tol", "rate_scale")]
                + [(k, ctypes.c_int32) for k in ("max_iter", "max_halvings")]
                + [("atol_q", _d), ("typical_q", _d), ("cyclic", _u8)])


class _RadauMemory(ctypes.Structure):
    _fields_ = [(k, _d) for k in ("scal", "f_q", "f_v", "lu", "zlu", "Z")] + [("piv", _i32), ("counters", _i64)]


def _library_path():
    found = sorted(_HERE.glob("_rotor_kernel*.so")) + sorted(_HERE.glob("_rotor_kernel*.pyd"))
    return found[0] if found else None


def load():
    """The ctypes library, or None (and the reason in :func:`unavailable_reason`)."""
    global _lib, _load_error
    if _lib is not None or _load_error is not None:
        return _lib
    path = _library_path()
    if path is None:
        _load_error = (f"no compiled kernel (_rotor_kernel*.so) in {_HERE}: install with a C compiler "
                       "(pip install -e .) to build it")
        return None
    try:
        lib = open_library(path)
    except (OSError, AttributeError) as exc:
        _load_error = f"compiled kernel {path} does not load: {exc}"
        return None
    _lib = lib
    return lib


def open_library(path):
    """The kernel library at ``path`` with its functions' ctypes signatures (OSError,
    AttributeError if it is not one).  The functions of later versions (rk_npow, rk_message) are
    optional, so a benchmark can load an earlier build next to this one."""
    lib = ctypes.CDLL(str(path))
    lib.rk_new.restype = ctypes.c_void_p
    lib.rk_new.argtypes = [ctypes.POINTER(_Spec)]
    lib.rk_free.argtypes = [ctypes.c_void_p]
    lib.rk_free.restype = None
    lib.rk_version.restype = ctypes.c_int
    lib.rk_nq.argtypes = [ctypes.c_void_p]
    lib.rk_nq.restype = ctypes.c_int
    if hasattr(lib, "rk_npow"):
        lib.rk_npow.argtypes = [ctypes.c_void_p]
        lib.rk_npow.restype = ctypes.c_int
        lib.rk_message.argtypes = [ctypes.c_void_p]
        lib.rk_message.restype = ctypes.c_char_p
    vp = ctypes.c_void_p
    # array arguments are passed as addresses (ndarray.ctypes.data): the cheapest ctypes call
    lib.rk_blade_terms.argtypes = [vp, vp, vp, vp, vp, vp, vp, ctypes.c_int]
    lib.rk_solve.argtypes = [vp, ctypes.c_double, vp, vp, vp, vp, vp]
    lib.rk_body_energies.argtypes = [vp, vp, vp, vp, vp]
    lib.rk_outputs.argtypes = [vp, ctypes.c_double, vp, vp, vp, vp]
    lib.rk_ga_advance.argtypes = [vp, vp, vp, ctypes.c_double, vp, ctypes.c_double, vp, ctypes.c_char_p,
                                  ctypes.c_int]
    lib.rk_rk4_advance.argtypes = [vp, vp, ctypes.c_double, vp, ctypes.c_double, ctypes.c_double, vp,
                                   ctypes.c_char_p, ctypes.c_int]
    lib.rk_colored_jacobian.argtypes = [vp, vp, ctypes.c_double, vp, vp, vp, vp, ctypes.c_double, vp, vp, vp]
    lib.rk_radau_advance.argtypes = [vp, vp, vp, ctypes.c_double, vp, ctypes.c_double, vp, ctypes.c_char_p,
                                     ctypes.c_int]
    lib.rk_energy_residuals.argtypes = [vp, vp, vp, vp, ctypes.c_double, vp]
    if hasattr(lib, "rk_set_blade_symmetry"):
        lib.rk_set_blade_symmetry.argtypes = [ctypes.c_void_p, ctypes.c_int]
        lib.rk_set_blade_symmetry.restype = ctypes.c_int
        lib.rk_symmetry_counts.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        lib.rk_symmetry_counts.restype = None
    optional = [f for f in ("rk_ga_lu_solve",) if hasattr(lib, f)]   # absent from older builds (benchmarks)
    for f in optional:
        getattr(lib, f).argtypes = [vp, vp, vp]
    for f in ("rk_energy_residuals", "rk_radau_advance", "rk_blade_terms", "rk_solve", "rk_body_energies", "rk_outputs", "rk_ga_advance",
              "rk_rk4_advance", "rk_colored_jacobian", *optional):
        getattr(lib, f).restype = ctypes.c_int
    return lib


def available() -> bool:
    return load() is not None


def unavailable_reason() -> str | None:
    load()
    return _load_error


def _ptr(a, typ=_d):
    """A typed pointer (for struct fields)."""
    return a.ctypes.data_as(typ)


def _addr(a):
    """The address of an array's data (for function arguments)."""
    return a.ctypes.data


def _c(a, dtype=float):
    return np.ascontiguousarray(a, dtype=dtype)


#: the rk_spec fields in struct order, by type (the native FMU's model.bin writes them in this order)
SPEC_INT_FIELDS = tuple(k for k, t in _Spec._fields_ if t is ctypes.c_int32)
SPEC_REAL_FIELDS = tuple(k for k, t in _Spec._fields_ if t is ctypes.c_double)
SPEC_ARRAY_FIELDS = tuple(k for k, t in _Spec._fields_ if t is _d)


def spec_fields(model):
    """The rk_spec of a numpy model: ({int field: int}, {real field: float}, {array field: C-contiguous
    float64 array}), from the same attributes CompiledRotorModel hands to rk_new (also used by the
    native FMU's build to bake the model: rotor_fmu/fmu/native/bake.py)."""
    p, b = model.p, model.basis
    ints, reals, arrays = {}, {}, {}
    n, g = b.n, b.x.size
    ints.update(nb=p.n_blades, g=g, n=n, flap_free=int(model.flap_free), lag_free=int(model.lag_free),
                drive=0 if p.drive == "torque" else 1, has_rotary=int(model._has_rotary),
                turning=int(model._turning), has_damping=int(model._has_damping),
                has_d_rest=int(b.D_rest is not None))
    for k in ("hub_radius", "k_flap", "d_flap", "k_lag", "d_lag", "d_shaft", "phi0", "theta0"):
        reals[k] = float(getattr(p, k))
    reals["hub_inertia"] = float(model.hub_inertia)
    reals["blade_length"] = float(p.blade_length)
    reals["damping_speed"] = float(b.damping_speed)
    reals["wsum"] = float(model._wsum)
    arrays.update(x=b.x, weight=b.weight, mass=model.mass, aero_w=model.aero_w, S=b.S, R=b.R, H=b.H, K=b.K,
                  D=b.D, D_rest=b.D_rest if b.D_rest is not None else np.zeros((n, n)), tip=b.tip,
                  tip_slopes=b.tip_slopes, J=model.J_section, wR=model._wR, RJR=model._RJR,
                  azimuth_offset=model.azimuth_offset)
    a = model.aero
    ints.update(quasi_steady=int(a is not None), aero_rotation=int(a is not None and a.has_rotation),
                pitch_stiffness=int(model._pitch_stiffness), hub_elastic=int(model.hub_elastic))
    for k in ("air_density", "lift_slope", "drag_coefficient", "chord", "radius", "tip_loss", "support_mass",
              "support_stiffness_x", "support_stiffness_z", "support_damping_x", "support_damping_z"):
        reals[k] = float(getattr(p, k))
    if a is not None:
        reals["disk_area"], reals["sigma_a"] = float(a.area), float(a.sigma_a)
        arrays.update(w_lift=a.w_lift, w_drag=a.w_drag, twist=a.twist)
    else:
        reals["disk_area"] = reals["sigma_a"] = 0.0
        arrays.update(w_lift=np.zeros(g), w_drag=np.zeros(g), twist=np.zeros(g))
    arrays["K_pitch"] = b.K_pitch if model._pitch_stiffness else np.zeros((3, n, n))
    arrays = {k: _c(v) for k, v in arrays.items()}
    assert set(ints) == set(SPEC_INT_FIELDS) and set(reals) == set(SPEC_REAL_FIELDS) \
        and set(arrays) == set(SPEC_ARRAY_FIELDS)
    return ints, reals, arrays


def make_spec(model):
    """(the ctypes rk_spec of ``model``, the arrays its pointers point into: keep them alive)."""
    ints, reals, arrays = spec_fields(model)
    spec = _Spec()
    for k, v in ints.items():
        setattr(spec, k, v)
    for k, v in reals.items():
        setattr(spec, k, v)
    for k, v in arrays.items():
        setattr(spec, k, _ptr(v))
    return spec, arrays


#: names of the per-blade outputs in the order of rk_outputs
_BLADE_OUTPUTS = ("tip_height", "tip_lead", "phi", "theta", "tip_defl_y", "tip_defl_z", "tip_slope_y",
                  "tip_slope_z", "root_force_y", "root_moment_flap", "root_moment_lag")


class CompiledRotorModel(RotorModel):
    """:class:`RotorModel` whose float evaluations run in the compiled kernel.

    Everything the set-up needs (complex-step linearisation, the modal basis, the
    static equilibrium) stays numpy; ``solve``, ``rhs``, ``body_energies`` and
    ``outputs`` of real states call the kernel.  ``numpy_solve`` etc. keep the reference.
    """

    backend = "compiled"

    def __init__(self, params, basis=None):
        super().__init__(params, basis)
        lib = load()
        if lib is None:
            raise RuntimeError(unavailable_reason())
        self._lib = lib
        spec, self._spec_arrays = make_spec(self)     # the arrays stay alive while rk_new copies them
        handle = lib.rk_new(ctypes.byref(spec))
        if not handle:
            raise RuntimeError("rk_new failed (out of memory or bad sizes)")
        self._handle = ctypes.c_void_p(handle)
        # rk_new turns the axisymmetric shortcut on (an older build has none); only the setter changes it
        self._blade_symmetry = hasattr(lib, "rk_set_blade_symmetry")
        npow = lib.rk_npow(self._handle) if hasattr(lib, "rk_npow") else 2 + self.n_blades
        if npow != self.n_work or lib.rk_nq(self._handle) != self.n_q:
            raise RuntimeError("compiled kernel and numpy model disagree on the state's layout (rebuild the kernel)")
        self._u = np.zeros(12)
        self._u_ptr = _addr(self._u)
        self._handle_v = self._handle.value
        # Persistent argument buffers with their addresses taken once: ndarray.ctypes.data
        # costs about 1.5 us a call, several times the copy into a buffer, and a
        # communication step makes a handful of kernel calls.
        nq, nb = self.n_q, self.n_blades
        self._qv = np.zeros(2 * nq)                 # (q, v) of a call
        self._q_addr = _addr(self._qv)
        self._v_addr = self._q_addr + 8 * nq
        self._a_buf, self._P_buf = np.empty(nq), np.empty(self.n_work)
        self._a_addr, self._P_addr = _addr(self._a_buf), _addr(self._P_buf)
        self._out = np.empty(11 * nb + 4 + 1 + 4 * nb + 8)
        self._out_addr = _addr(self._out)
        self._E_addr = self._out_addr + 8 * (11 * nb + 4)     # the body energies inside rk_outputs' result
        self._W = np.empty(self.n_work)
        self._W_addr = _addr(self._W)
        self._e0 = np.empty(1 + 4 * nb)
        self._e0_addr = _addr(self._e0)
        self._res = np.empty(1 + nb)
        self._res_addr = _addr(self._res)
        #: (key, outputs dict, energy vector) of the latest rk_outputs call; ``_out`` holds
        #: that call's result as long as this entry stands (every call replaces it)
        self._post = None

    @property
    def blade_symmetry(self) -> bool:
        """Whether the kernel evaluates one blade for all when the blades are alike (rk_set_blade_symmetry:
        every blade's coordinates and rates equal bit for bit, no cyclic input, no elastic hub, no
        strip loads).  On by default; the results are the same either way, only the time differs."""
        return self._blade_symmetry

    @blade_symmetry.setter
    def blade_symmetry(self, on: bool) -> None:
        if not hasattr(self._lib, "rk_set_blade_symmetry"):
            if on:
                raise RuntimeError("this kernel build has no rk_set_blade_symmetry (rebuild the kernel)")
            return
        self._lib.rk_set_blade_symmetry(self._handle, 1 if on else 0)
        self._blade_symmetry = bool(on)

    def symmetry_counts(self) -> tuple[int, int]:
        """(evaluations of the blades' terms, of which with the blades alike) since this model was made."""
        c = np.zeros(2, dtype=np.int64)
        if hasattr(self._lib, "rk_symmetry_counts"):
            self._lib.rk_symmetry_counts(self._handle, c.ctypes.data)
        return int(c[0]), int(c[1])

    def __del__(self):
        h = getattr(self, "_handle", None)
        if h is not None and h.value:
            self._lib.rk_free(h)
            self._handle = None

    # ------------------------------------------------------------------ inputs of a call
    def kernel_inputs(self):
        """[shaft_torque, shaft_speed, lift, drag, lift_cos, lift_sin, beta'', gravity, climb_speed,
        collective, cyclic_cos, cyclic_sin] (None if the prescribed hub acceleration is a callable: then
        the numpy model runs)."""
        ba = self.beta_acceleration
        if callable(ba):
            return None
        u, i = self._u, self.inputs
        u[0], u[1], u[2], u[3], u[4], u[5] = (i.shaft_torque, i.shaft_speed, i.aero_lift, i.aero_drag,
                                              i.aero_lift_cos, i.aero_lift_sin)
        u[6], u[7] = float(ba), self.p.gravity
        u[8], u[9], u[10], u[11] = i.climb_speed, i.collective, i.cyclic_cos, i.cyclic_sin
        return u

    @staticmethod
    def _real(q, v):
        return q.dtype == np.float64 and v.dtype == np.float64

    # ------------------------------------------------------------------ evaluations
    def kernel_blade_terms(self, q, v, inertial_only=False):
        """M_loc (nb, nc, nc), Q_loc (nb, nc), aerodynamic power (nb,) from the kernel (nc: beta, the
        blade's own coordinates and, elastic hub, the hub translations)."""
        nb, nc = self.n_blades, 1 + self.n_blade + self.n_hub_translation
        M, Q, P = np.empty((nb, nc, nc)), np.empty((nb, nc)), np.empty(nb)
        u = self.kernel_inputs()
        q, v = _c(q), _c(v)
        st = self._lib.rk_blade_terms(self._handle, _addr(u), _addr(q), _addr(v), _addr(M), _addr(Q), _addr(P),
                                      int(inertial_only))
        self._raise_on(st)
        return M, Q, P

    def _raise_on(self, status):
        """The numpy model's exception for a failed evaluation: the momentum inflow did not converge."""
        if status:
            raise FloatingPointError(self._lib.rk_message(self._handle).decode("utf-8", "replace"))

    def solve(self, t, q, v, full=False):
        u = None if full else self.kernel_inputs()
        if u is None or not self._real(q, v):
            return super().solve(t, q, v, full=full)
        a, P = self._solve_in_buffers(t, q, v)
        return a.copy(), P.copy()

    def _solve_in_buffers(self, t, q, v):
        """rk_solve of (q, v) into the model's own buffers: (a, powers) are views of them, valid
        until the next call (kernel_inputs() must have been called for the inputs)."""
        n, qv = self.n_q, self._qv
        qv[:n] = q
        qv[n:] = v
        self._raise_on(self._lib.rk_solve(self._handle_v, float(t), self._u_ptr, self._q_addr, self._v_addr,
                                          self._a_addr, self._P_addr))
        return self._a_buf, self._P_buf

    def _post_step(self, q, v):
        """Outputs and body energies of (q, v) in one kernel pass (rk_outputs), cached: the
        Simulator's energy guard and its outputs at the same state share it."""
        n, qv = self.n_q, self._qv
        qv[:n] = q
        qv[n:] = v
        key = qv.tobytes() + self._u.tobytes()
        post = self._post
        if post is not None and post[0] == key:
            return post[1], post[2]
        nb = self.n_blades
        self._post = None
        self._raise_on(self._lib.rk_outputs(self._handle_v, 0.0, self._u_ptr, self._q_addr, self._v_addr,
                                            self._out_addr))
        out = self._out.copy()
        d = {k: out[i * nb:(i + 1) * nb] for i, k in enumerate(_BLADE_OUTPUTS)}
        s = 11 * nb
        beta, beta_dot, hub_torque, energy = out[s:s + 4].tolist()
        E = out[s + 4:s + 5 + 4 * nb]
        thrust, torque_aero, hub_fx, hub_fz, lam, ct, hub_x, hub_z = out[s + 5 + 4 * nb:].tolist()
        d.update(beta=beta, beta_dot=beta_dot, hub_torque=hub_torque, energy=energy, thrust=thrust,
                 rotor_torque_aero=torque_aero, inflow_ratio=lam, thrust_coefficient=ct, hub_x=hub_x, hub_z=hub_z,
                 hub_force_x=hub_fx, hub_force_z=hub_fz)
        self._post = (key, d, E)
        return d, E

    def body_energies(self, q, v, terms=None):
        u = self.kernel_inputs() if terms is None else None
        if u is None or not self._real(q, v):
            return super().body_energies(q, v, terms)
        _, E = self._post_step(q, v)
        nb = self.n_blades
        return dict(hub=float(E[0]), blades=E[1:1 + nb].copy(), potential=E[1 + nb:1 + 2 * nb].copy(),
                    relative=E[1 + 2 * nb:1 + 3 * nb].copy(), rotation=E[1 + 3 * nb:].copy())

    def outputs(self, t, q, v):
        u = self.kernel_inputs()
        if u is None or not self._real(q, v):
            return super().outputs(t, q, v)
        d, _ = self._post_step(q, v)
        out = dict(d)
        for k in _BLADE_OUTPUTS:      # the cache's arrays stay the cache's
            out[k] = out[k].copy()
        return out

    def energy_residuals(self, y, energy0, floor):
        """Simulator.energy_residuals in one kernel call: the body energies from the outputs
        pass (shared with the outputs at the same state), the balance in C."""
        if self.kernel_inputs() is None:
            return None
        n = self.n_q
        self._post_step(y[:n], y[n:2 * n])        # leaves this state's energies in self._out
        self._W[:] = y[2 * n:]
        self._e0[:] = energy0
        self._lib.rk_energy_residuals(self._handle_v, self._E_addr, self._e0_addr, self._W_addr, float(floor),
                                      self._res_addr)
        return self._res.copy()

    def numpy_solve(self, t, q, v):
        return RotorModel.solve(self, t, q, v)

    def numpy_outputs(self, t, q, v):
        return RotorModel.outputs(self, t, q, v)

    def numpy_body_energies(self, q, v):
        return RotorModel.body_energies(self, q, v)


def _check(status, msg, what):
    if status == 0:
        return
    text = msg.value.decode("utf-8", "replace") if msg.value else what
    raise StepFailure(text)


class CompiledGeneralizedAlpha(_integ.GeneralizedAlpha):
    """:class:`rotor_fmu.integrators.GeneralizedAlpha` with whole intervals in the kernel.

    Same memory (``get_memory``/``set_memory`` hold the same entries), the same decisions
    (step sizes, rejections, Newton restarts, failures) as the numpy integrator.
    """

    def __init__(self, system: CompiledRotorModel, **options):
        super().__init__(system, **options)
        n, npw = self.n_q, system.n_work
        # the whole memory in one block, so that saving it for the undo of a failed step is
        # one copy (save_memory); the LU factors are scratch, rebuilt from f_q, f_v, lu_h
        sizes = (n, n, npw, n, 9, n * n, n * n)
        self._block = np.zeros(sum(sizes))
        parts, start = [], 0
        for size in sizes:
            parts.append(self._block[start:start + size])
            start += size
        self._mem_a, self._mem_ab, self._mem_P, self._mem_ap, self._scal = parts[:5]
        # scal: h_prev, h_next, lu_h, jac_valid, jac_fresh, lu_valid, jac_speed, theta, err (rotor_kernel.h)
        self._f_q, self._f_v = parts[5].reshape(n, n), parts[6].reshape(n, n)
        self._lu = np.zeros((n, n))
        self._y_work = np.empty(2 * n + npw)
        self._y_addr = _addr(self._y_work)
        self._piv = np.zeros(n, np.int32)
        self._counters = np.zeros(4, np.int64)
        self._have_memory = False
        self._cfg = cfg = _GAConfig()
        for k, val in (("am", self.am), ("af", self.af), ("gamma", self.gamma), ("beta", self.beta),
                       ("error_constant", self.error_constant), ("newton_kappa", self.newton_kappa),
                       ("rtol", self.rtol), ("max_step", self.max_step), ("rate_scale", self.rate_scale),
                       ("first_share", self.first_share), ("theta_floor", self.THETA_FLOOR)):
            setattr(cfg, k, float(val))
        cfg.max_iter, cfg.max_halvings, cfg.max_rejections = self.max_iter, self.max_halvings, self.max_rejections
        self._atol_q, self._typical = _c(self.atol_q), _c(self.typical_q)
        self._cyc = _c(self.cyclic, np.uint8)
        cfg.atol_q, cfg.typical_q, cfg.cyclic = _ptr(self._atol_q), _ptr(self._typical), _ptr(self._cyc, _u8)
        self._cmem = m = _GAMemory()
        m.a, m.ab, m.powers, m.a_prev = (_ptr(self._mem_a), _ptr(self._mem_ab), _ptr(self._mem_P),
                                         _ptr(self._mem_ap))
        m.scal, m.f_q, m.f_v, m.lu = _ptr(self._scal), _ptr(self._f_q), _ptr(self._f_v), _ptr(self._lu)
        m.piv, m.counters = _ptr(self._piv, _i32), _ptr(self._counters, _i64)
        self._msg = ctypes.create_string_buffer(512)
        self._cfg_addr, self._cmem_addr = ctypes.addressof(self._cfg), ctypes.addressof(self._cmem)

    def solve_iteration_matrix(self, r):
        """S^-1 r with the iteration matrix the kernel factorised last (dense, or by the blocks
        of its block lower-triangular pattern: ``rk_ga_lu_solve``)."""
        x = _c(r).copy()
        if self.system._lib.rk_ga_lu_solve(self.system._handle_v, self._cmem_addr, x.ctypes.data) != 0:
            raise RuntimeError("no factorised iteration matrix is held")
        return x

    # counters live in the kernel's array
    def _counts(self):
        c = self._counters
        return c

    @property
    def n_eval(self):
        return int(self._counters[0]) if hasattr(self, "_counters") else 0

    @n_eval.setter
    def n_eval(self, value):
        if hasattr(self, "_counters"):
            self._counters[0] = value

    @property
    def n_steps(self):
        return int(self._counters[1]) if hasattr(self, "_counters") else 0

    @n_steps.setter
    def n_steps(self, value):
        if hasattr(self, "_counters"):
            self._counters[1] = value

    @property
    def n_rejected(self):
        return int(self._counters[2]) if hasattr(self, "_counters") else 0

    @n_rejected.setter
    def n_rejected(self, value):
        if hasattr(self, "_counters"):
            self._counters[2] = value

    @property
    def _jac_speed(self):
        """The rotor speed the kernel's Jacobian was formed at (scal[6]; nan: not known)."""
        return float(self._scal[6]) if hasattr(self, "_scal") else math.nan

    @_jac_speed.setter
    def _jac_speed(self, value):
        if hasattr(self, "_scal"):
            self._scal[6] = value

    @property
    def n_jac(self):
        return int(self._counters[3]) if hasattr(self, "_counters") else 0

    @n_jac.setter
    def n_jac(self, value):
        if hasattr(self, "_counters"):
            self._counters[3] = value

    # ------------------------------------------------------------------ memory
    def reset(self, t, y):
        n, m = self.n_q, self.system
        self._counters[0] += 1
        if m.kernel_inputs() is not None and m._real(y, y):
            a, powers = m._solve_in_buffers(t, y[:n], y[n:2 * n])     # no copies: used at once
        else:
            a, powers = m.solve(t, y[:n], y[n:2 * n])
        _integ._check_finite(a, "acceleration at the start of the interval")
        scal = self._scal
        h_next = scal[1] if self._have_memory else self.max_step
        self._mem_a[:] = a
        self._mem_ab[:] = a
        self._mem_P[:] = powers
        self._mem_ap[:] = a
        scal[0] = 0.0
        scal[1] = h_next
        scal[7] = scal[8] = math.nan     # the first-iterate rule's contraction and error: not known
        self._have_memory = True

    def save_memory(self):
        return self._block.copy(), self._have_memory

    def restore_memory(self, saved):
        block, have = saved
        self._block[:] = block
        self._have_memory = have
        self._scal[5] = 0.0           # the LU factors are not saved: factorised again at the next advance

    @property
    def memory(self):
        if not self._have_memory:
            return None
        return dict(a=self._mem_a, ab=self._mem_ab, powers=self._mem_P, a_prev=self._mem_ap,
                    h_prev=np.array(self._scal[0]), h_next=np.array(self._scal[1]),
                    theta=np.array(self._scal[7]), err=np.array(self._scal[8]))

    @memory.setter
    def memory(self, value):
        if value is None:
            self._have_memory = False

    def get_memory(self):
        if not self._have_memory:
            mem = {}
        else:
            mem = dict(a=self._mem_a.copy(), ab=self._mem_ab.copy(), powers=self._mem_P.copy(),
                       a_prev=self._mem_ap.copy(), h_prev=np.array(self._scal[0]),
                       h_next=np.array(self._scal[1]), theta=np.array(self._scal[7]),
                       err=np.array(self._scal[8]))
        if self._scal[3]:
            mem["f_q"], mem["f_v"] = self._f_q.copy(), self._f_v.copy()
            mem["lu_h"] = np.array(self._scal[2])
            mem["jac_speed"] = np.array(self._scal[6])
        return mem

    def set_memory(self, memory):
        memory = dict(memory)
        f_q, f_v = memory.pop("f_q", None), memory.pop("f_v", None)
        lu_h = memory.pop("lu_h", None)
        jac_speed = memory.pop("jac_speed", None)
        if memory:
            self._mem_a[:] = memory["a"]
            self._mem_ab[:] = memory["ab"]
            self._mem_P[:] = memory["powers"]
            self._mem_ap[:] = memory["a_prev"]
            self._scal[0] = float(memory["h_prev"])
            self._scal[1] = float(memory["h_next"])
            # a memory from before the first-iterate rule: its contraction and error not known
            self._scal[7] = float(memory.get("theta", math.nan))
            self._scal[8] = float(memory.get("err", math.nan))
            self._have_memory = True
        else:
            self._have_memory = False
        if f_q is not None:
            self._f_q[:] = f_q
            self._f_v[:] = f_v
            self._scal[2] = float(lu_h)
            self._scal[3] = 1.0
            self._scal[5] = 0.0        # factorised at the next advance
            self._scal[6] = float(jac_speed) if jac_speed is not None else math.nan
        else:
            self._scal[3] = 0.0
            self._scal[5] = 0.0
        self._scal[4] = 0.0

    @property
    def jac(self):
        return (self._f_q, self._f_v) if self._scal[3] else None

    @jac.setter
    def jac(self, value):
        pass

    # ------------------------------------------------------------------ stepping
    def advance(self, t, y, h):
        if not self._have_memory:
            self.reset(t, y)
        u = self.system.kernel_inputs()
        if u is None:
            raise StepFailure("the compiled generalized-alpha needs a constant prescribed hub acceleration")
        y_work = self._y_work
        y_work[:] = y
        st = self.system._lib.rk_ga_advance(self.system._handle_v, self._cfg_addr, self.system._u_ptr, float(t),
                                            self._y_addr, float(h), self._cmem_addr, self._msg, 512)
        _check(st, self._msg, "generalized-alpha failed")
        return y_work.copy()


class CompiledRK4(_integ.RK4):
    """:class:`rotor_fmu.integrators.RK4`, one interval per kernel call."""

    def __init__(self, system: CompiledRotorModel, **options):
        super().__init__(system, **options)
        self._counters = np.zeros(4, np.int64)
        self._msg = ctypes.create_string_buffer(512)

    def advance(self, t, y, h):
        u = self.system.kernel_inputs()
        if u is None:
            return super().advance(t, y, h)
        y_new = np.array(y, dtype=float)
        self._counters[:2] = (self.n_eval, self.n_steps)
        st = self.system._lib.rk_rk4_advance(self.system._handle_v, self.system._u_ptr, float(t), y_new.ctypes.data,
                                             float(h), float(self.max_step), self._counters.ctypes.data, self._msg,
                                             512)
        self.n_eval, self.n_steps = int(self._counters[0]), int(self._counters[1])
        _check(st, self._msg, "RK4 failed")
        return y_new


class CompiledRadauIIA(_integ.Integrator):
    """3-stage Radau IIA (order 5, L-stable), fixed steps of at most ``max_step``, in the kernel.

    The collocation equations are solved by simplified Newton (Hairer & Wanner, Solving
    Ordinary Differential Equations II, sec. IV.8: the transformed real and complex
    systems, here reduced to the coordinates' size through the structure x' = (v, a)),
    with the colored Jacobian of the model; the factorisations are kept across steps
    while the step size is the same and Newton converges fast, and the stages start from
    the previous step's collocation polynomial.  No error control: like RK4 its accuracy
    is the choice of ``max_step``; unlike RK4 it is stable for the stiff corrected modal
    blade.  A Newton failure is retried with a fresh Jacobian, then with half the step
    (at most 12 times), then StepFailure.  Work integrals: the method's own quadrature
    (weights b) of the stage powers.
    """

    name = "radau-iia"

    def __init__(self, system: CompiledRotorModel, max_iter=10, max_halvings=12, newton_tol=1e-3, **options):
        super().__init__(system, **options)
        n, N = self.n_q, 2 * self.n_q
        self._scal = np.zeros(5)      # lu_h, jac_valid, jac_fresh, z_valid, z_h
        self._f_q, self._f_v = np.zeros((n, n)), np.zeros((n, n))
        self._lu, self._zlu = np.zeros((n, n)), np.zeros((n, n), complex)
        self._Z = np.zeros((3, N))
        self._piv = np.zeros(2 * n, np.int32)
        self._counters = np.zeros(4, np.int64)
        cfg = self._cfg = _RadauConfig()
        cfg.max_step = self.max_step if np.isfinite(self.max_step) else 1e300
        cfg.rtol, cfg.rate_scale = self.rtol, self.rate_scale
        # Newton's estimated error below newton_tol of the absolute tolerance (atol blade
        # lengths of motion): fixed steps have no error control to absorb it
        cfg.newton_tol = float(newton_tol)
        cfg.max_iter, cfg.max_halvings = max_iter, max_halvings
        self._atol_q, self._typical = _c(self.atol_q), _c(self.typical_q)
        self._cyc = _c(self.cyclic, np.uint8)
        cfg.atol_q, cfg.typical_q, cfg.cyclic = _ptr(self._atol_q), _ptr(self._typical), _ptr(self._cyc, _u8)
        mem = self._cmem = _RadauMemory()
        mem.scal, mem.f_q, mem.f_v, mem.lu = _ptr(self._scal), _ptr(self._f_q), _ptr(self._f_v), _ptr(self._lu)
        mem.zlu, mem.Z = self._zlu.ctypes.data_as(_d), _ptr(self._Z)
        mem.piv, mem.counters = _ptr(self._piv, _i32), _ptr(self._counters, _i64)
        self._msg = ctypes.create_string_buffer(512)

    n_eval = property(lambda self: int(self._counters[0]) if hasattr(self, "_counters") else 0,
                      lambda self, v: None)
    n_steps = property(lambda self: int(self._counters[1]) if hasattr(self, "_counters") else 0,
                       lambda self, v: None)
    n_jac = property(lambda self: int(self._counters[3]) if hasattr(self, "_counters") else 0)

    def reset(self, t, y):
        self._scal[3] = 0.0        # the inputs jumped: no extrapolation across

    def get_memory(self):
        mem = {}
        if self._scal[3]:
            mem["Z"], mem["z_h"] = self._Z.copy(), np.array(self._scal[4])
        if self._scal[1]:
            mem["f_q"], mem["f_v"], mem["lu_h"] = self._f_q.copy(), self._f_v.copy(), np.array(self._scal[0])
        return mem

    def set_memory(self, memory):
        if "Z" in memory:
            self._Z[:] = memory["Z"]
            self._scal[3], self._scal[4] = 1.0, float(memory["z_h"])
        else:
            self._scal[3] = 0.0
        if "f_q" in memory:
            self._f_q[:], self._f_v[:] = memory["f_q"], memory["f_v"]
            self._scal[1] = 1.0
            self._scal[0] = -1.0    # factorised again at the next step
        else:
            self._scal[1] = 0.0
        self._scal[2] = 0.0

    def advance(self, t, y, h):
        u = self.system.kernel_inputs()
        if u is None:
            raise StepFailure("radau-iia needs a constant prescribed hub acceleration over a step")
        y_new = np.array(y, dtype=float)
        st = self.system._lib.rk_radau_advance(self.system._handle_v, ctypes.addressof(self._cfg),
                                               self.system._u_ptr, float(t), y_new.ctypes.data, float(h),
                                               ctypes.addressof(self._cmem), self._msg, 512)
        _check(st, self._msg, "radau-iia failed")
        return y_new


def make_model(params, basis=None) -> RotorModel:
    """The model of ``params.backend``: :class:`CompiledRotorModel` or the numpy
    :class:`RotorModel` (also when the kernel is not built, or the parameters select physics
    the kernel does not have, ``RotorParameters.needs_numpy_backend()``: each logged once)."""
    global _warned, _physics_warned
    if basis is None:
        from .basis_cache import cached_basis
        basis = cached_basis(params)
    if getattr(params, "backend", "numpy") == "compiled":
        if params.needs_numpy_backend():
            # physics the kernel does not implement (none at present: see needs_numpy_backend)
            if not _physics_warned:
                log.warning("rotor_fmu: backend 'compiled' does not implement aero_model=%r / "
                            "hub_support=%r; running the numpy backend", params.aero_model, params.hub_support)
                _physics_warned = True
            return RotorModel(params, basis)
        if available():
            return CompiledRotorModel(params, basis)
        if not _warned:
            log.warning("rotor_fmu: backend 'compiled' requested but %s; running the numpy backend",
                        unavailable_reason())
            _warned = True
    return RotorModel(params, basis)


def make_integrator(name, system, rho_inf=0.8, rtol=1e-6, atol=1e-6, max_step=np.inf):
    """As :func:`rotor_fmu.integrators.make_integrator`, with the kernel's methods for a compiled model."""
    if isinstance(system, CompiledRotorModel):
        common = dict(rtol=rtol, atol=atol, max_step=max_step)
        if name == "generalized-alpha":
            return CompiledGeneralizedAlpha(system, rho_inf=rho_inf, **common)
        if name == "rk4":
            return CompiledRK4(system, **common)
        if name == "radau-iia":
            return CompiledRadauIIA(system, **common)
    if name == "radau-iia":
        from .parameters import ParameterError
        raise ParameterError("integrator", name, "one of 'generalized-alpha', 'rk4', 'radau', 'dop853' with the "
                             "numpy backend ('radau-iia' runs in the compiled kernel: backend 'compiled', "
                             f"kernel built; {unavailable_reason() or 'numpy backend selected'})")
    return _integ.make_integrator(name, system, rho_inf=rho_inf, rtol=rtol, atol=atol, max_step=max_step)


# ---------------------------------------------------------------------- BLAS threads
def blas_context(model, integrator):
    """The context for a communication step: none when the kernel runs the whole step (no
    BLAS in the loop), else :func:`single_threaded_blas`."""
    if isinstance(model, CompiledRotorModel) and isinstance(integrator, (CompiledGeneralizedAlpha, CompiledRK4)):
        return contextlib.nullcontext()
    return single_threaded_blas()
