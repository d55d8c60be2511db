"""The native FMU's model data: everything the compiled kernel needs, baked at build time.

``model_bin(params)`` builds the rotor exactly as :class:`rotor_fmu.simulation.Simulator` does
(compiled backend, generalized-alpha) and serialises what the native FMU's C adapter
(``rotorblade_native.c``) hands to the kernel: the ``rk_spec`` of the model (from
:func:`rotor_fmu.kernel.spec_fields`, the fields ``CompiledRotorModel`` gives ``rk_new``), the
``rk_ga_config`` of the Simulator's ``CompiledGeneralizedAlpha``, the initial state ``y0``, the
body energies at t = 0 and the energy guard's floor and limit.  Nothing is re-derived here.

The integrator's settings ``rtol``, ``atol``, ``max_step`` and ``rho_inf`` (``TUNABLE``) can be set
at run time in the native FMU; for that the file also holds their baked values ("settings") and
what the C side recomputes the configuration from ("coord_size": the integrator's per-coordinate
displacement sizes, "tolerance": length scale, the blades' summed mass samples, blade length and
rate scale of the energy floor).  :func:`settings_config` is that computation in Python, the
same operations in the same order as ``apply_settings`` in rotorblade_native.c;
:func:`sections` checks that it gives the baked configuration bit for bit.

Layout of ``resources/model.bin`` (little-endian):

* header: 8 bytes magic ``b"RBNMODEL"``, uint32 format version (``FORMAT_VERSION``), uint32
  kernel version (``rk_version()`` of the kernel it was baked for), 40 bytes ASCII build id
  (the FMU's GUID, NUL padded), uint32 number of sections;
* sections, in the fixed order of :func:`sections` (format 2 added "settings", "coord_size" and
  "tolerance" at the end): 16 bytes ASCII name (NUL padded), uint32
  element type (0 float64, 1 int32, 2 uint8), uint32 padding (0), uint64 element count, then
  the elements (no padding between sections).

The C side reads the sections in that order and checks every name, type and count against
the sizes of the first section, the magic, both versions, the build id and that the file
ends where the last section does; any mismatch fails fmi2Instantiate with a log message.
"""
from __future__ import annotations

import struct

import numpy as np

MAGIC = b"RBNMODEL"
FORMAT_VERSION = 3
F64, I32, U8 = 0, 1, 2
_HEADER = struct.Struct("<8sII40sI")
_SECTION = struct.Struct("<16sIIQ")
#: the ten FMU inputs (Inputs field order = value references 0..9)
INPUT_NAMES = ("shaft_torque", "shaft_speed", "aero_lift", "aero_drag", "aero_lift_cos", "aero_lift_sin",
               "climb_speed", "collective", "cyclic_cos", "cyclic_sin")
GA_REAL_FIELDS = ("am", "af", "gamma", "beta", "error_constant", "newton_kappa", "rtol", "max_step", "rate_scale",
                  "first_share", "theta_floor")
GA_INT_FIELDS = ("max_iter", "max_halvings", "max_rejections")
#: "guard" section: [energy floor J, guard fraction, max_step s, gravity m/s2, prescribed hub
#: acceleration at t = 0 rad/s2]
GUARD_FIELDS = ("energy_floor", "guard_fraction", "max_step", "gravity", "beta_acceleration0")
#: the parameters the native FMU lets an importer set before fmi2ExitInitializationMode, in the order
#: of the "settings" section (and of rotorblade_native.c's settings array)
TUNABLE = ("rtol", "atol", "max_step", "rho_inf")
#: "tolerance" section: [integrator length_scale, sum of the model's mass samples, blade length,
#: rate scale] (Integrator.__init__'s atol_q, Simulator.__init__'s energy floor)
TOLERANCE_FIELDS = ("length_scale", "mass_sum", "blade_length", "rate_scale")


def settings_config(settings, coord_size, tolerance) -> dict:
    """What the C side recomputes from the settings [rtol, atol, max_step, rho_inf]: the
    generalized-alpha coefficients (integrators.generalized_alpha_coefficients and
    GeneralizedAlpha.__init__), atol_q (Integrator.__init__: atol * length / size), max_step and
    the energy floor (Simulator.__init__), in the operations and order of apply_settings in
    rotorblade_native.c.  Python's ``x ** 2`` is libm's pow(x, 2.0), which is not always x * x (1 in
    about 1200 rho_inf values differ in the last bit): the C side calls libm's pow at run time too
    (through a volatile exponent, so that the compiler does not fold it into x * x)."""
    rtol, atol, max_step, rho = (float(x) for x in settings)
    length, mass_sum, blade_length, rate_scale = (float(x) for x in tolerance)
    am = (2.0 * rho - 1.0) / (rho + 1.0)
    af = rho / (rho + 1.0)
    gamma = 0.5 + af - am
    beta = 0.25 * (gamma + 0.5) ** 2
    x = atol * blade_length * rate_scale
    return dict(am=am, af=af, gamma=gamma, beta=beta, error_constant=beta + 0.5 * (am - af) - 1.0 / 6.0,
                rtol=rtol, max_step=max_step,
                atol_q=(atol * length) / np.asarray(coord_size, float),
                energy_floor=mass_sum * x ** 2 + 1e-300)


def simulator_for(params):
    """The Simulator whose data is baked (compiled backend, generalized-alpha); ValueError if not."""
    from ...kernel import CompiledGeneralizedAlpha, CompiledRotorModel
    from ...simulation import Simulator
    sim = Simulator(params)
    if not isinstance(sim.model, CompiledRotorModel) or not isinstance(sim.integrator, CompiledGeneralizedAlpha):
        raise ValueError("the native FMU needs the compiled kernel and the generalized-alpha integrator "
                         f"(got {type(sim.model).__name__}, {type(sim.integrator).__name__}: is the kernel built, "
                         "backend 'compiled', integrator 'generalized-alpha', formulation 'minimal'?)")
    return sim


def sections(sim) -> list:
    """[(name, type, array)] in the order of model.bin."""
    from ...kernel import SPEC_ARRAY_FIELDS, SPEC_INT_FIELDS, SPEC_REAL_FIELDS, spec_fields
    from ...simulation import ENERGY_GUARD_FRACTION
    model, ga = sim.model, sim.integrator
    ints, reals, arrays = spec_fields(model)
    nb, g, n, nq, npow = ints["nb"], ints["g"], ints["n"], model.n_q, model.n_work
    out = [("sizes", I32, [nb, g, n, nq, npow, sim.y.size]),
           ("spec_int", I32, [ints[k] for k in SPEC_INT_FIELDS if k not in ("nb", "g", "n")]),
           ("spec_real", F64, [reals[k] for k in SPEC_REAL_FIELDS])]
    out += [(k, F64, arrays[k]) for k in SPEC_ARRAY_FIELDS]
    cfg = ga._cfg          # the ctypes rk_ga_config the Python integrator passes to rk_ga_advance
    out += [("ga_real", F64, [getattr(cfg, k) for k in GA_REAL_FIELDS]),
            ("ga_int", I32, [getattr(cfg, k) for k in GA_INT_FIELDS]),
            ("atol_q", F64, ga._atol_q), ("typical_q", F64, ga._typical), ("cyclic", U8, ga._cyc),
            ("y0", F64, sim.y), ("energy0", F64, sim.energy0),
            ("guard", F64, [sim._energy_floor, ENERGY_GUARD_FRACTION, sim.p.max_step, sim.p.gravity,
                            float(sim.model.beta_acceleration)]),
            ("start_inputs", F64, [getattr(sim.inputs, k) for k in INPUT_NAMES])]
    settings = [float(getattr(sim.p, k)) for k in TUNABLE]
    size = np.asarray(getattr(model, "coordinate_size", np.ones(nq)), float)
    tolerance = [float(getattr(model, "length_scale", 1.0)), float(np.sum(model.mass)), float(sim.p.blade_length),
                 float(model.rate_scale)]
    # the C side recomputes the configuration from these: it must give the baked one bit for bit
    again = settings_config(settings, size, tolerance)
    for k in ("am", "af", "gamma", "beta", "error_constant", "rtol", "max_step"):
        if again[k] != getattr(cfg, k):
            raise ValueError(f"recomputed generalized-alpha {k} {again[k]!r} is not the integrator's {getattr(cfg, k)!r}")
    if not np.array_equal(again["atol_q"], ga._atol_q) or again["energy_floor"] != sim._energy_floor \
            or again["max_step"] != sim.p.max_step:
        raise ValueError("recomputed atol_q, energy floor or max_step differ from the Simulator's")
    out += [("settings", F64, settings), ("coord_size", F64, size), ("tolerance", F64, tolerance)]
    return out


def model_bin(params, build_id: str) -> bytes:
    """resources/model.bin for ``params`` (see the module docstring)."""
    from ...kernel import load
    sim = simulator_for(params)
    secs = sections(sim)
    bid = build_id.encode("ascii")
    if len(bid) > 40:
        raise ValueError(f"build id {build_id!r} longer than 40 bytes")
    parts = [_HEADER.pack(MAGIC, FORMAT_VERSION, int(load().rk_version()), bid, len(secs))]
    dtypes = {F64: "<f8", I32: "<i4", U8: "u1"}
    for name, typ, values in secs:
        a = np.ascontiguousarray(np.asarray(values).ravel(), dtype=dtypes[typ])
        if typ == F64 and not np.all(np.isfinite(a)):
            raise ValueError(f"model.bin section {name!r} is not finite")
        parts.append(_SECTION.pack(name.encode("ascii"), typ, 0, a.size))
        parts.append(a.tobytes())
    return b"".join(parts)


def read_model_bin(data: bytes) -> dict:
    """{name: array} of a model.bin plus 'build_id', 'kernel_version' (for tests and inspection)."""
    magic, version, kernel_version, bid, count = _HEADER.unpack_from(data, 0)
    if magic != MAGIC or version != FORMAT_VERSION:
        raise ValueError("not a model.bin of this format")
    off, out = _HEADER.size, {"build_id": bid.rstrip(b"\0").decode(), "kernel_version": kernel_version}
    dtypes = {F64: "<f8", I32: "<i4", U8: "u1"}
    for _ in range(count):
        name, typ, _, size = _SECTION.unpack_from(data, off)
        off += _SECTION.size
        a = np.frombuffer(data, dtypes[typ], size, off)
        off += a.nbytes
        out[name.rstrip(b"\0").decode()] = a
    if off != len(data):
        raise ValueError("trailing bytes")
    return out
