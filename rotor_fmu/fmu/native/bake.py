"""The native FMU's model data: everything the compiled kernel needs, baked at build time.

``model_bin(params)`` builds the rotor exactly as :class:`rotor_fmu.simulation.Simulator` does
(compiled backend, generalized-alpha) and serialises what the native FMU's C adapter
(``rotorblade_native.c``) hands to the kernel: the ``rk_spec`` of the model (from
:func:`rotor_fmu.kernel.spec_fields`, the fields ``CompiledRotorModel`` gives ``rk_new``), the
``rk_ga_config`` of the Simulator's ``CompiledGeneralizedAlpha``, the initial state ``y0``, the
body energies at t = 0 and the energy guard's floor and limit.  Nothing is re-derived here.

Layout of ``resources/model.bin`` (little-endian):

* header: 8 bytes magic ``b"RBNMODEL"``, uint32 format version (``FORMAT_VERSION``), uint32
  kernel version (``rk_version()`` of the kernel it was baked for), 40 bytes ASCII build id
  (the FMU's GUID, NUL padded), uint32 number of sections;
* sections, in the fixed order of :func:`sections`: 16 bytes ASCII name (NUL padded), uint32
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
FORMAT_VERSION = 1
F64, I32, U8 = 0, 1, 2
_HEADER = struct.Struct("<8sII40sI")
_SECTION = struct.Struct("<16sIIQ")
#: the ten FMU inputs (Inputs field order = value references 0..9)
INPUT_NAMES = ("shaft_torque", "shaft_speed", "aero_lift", "aero_drag", "aero_lift_cos", "aero_lift_sin",
               "climb_speed", "collective", "cyclic_cos", "cyclic_sin")
GA_REAL_FIELDS = ("am", "af", "gamma", "beta", "error_constant", "newton_kappa", "rtol", "max_step", "rate_scale")
GA_INT_FIELDS = ("max_iter", "max_halvings", "max_rejections")
#: "guard" section: [energy floor J, guard fraction, max_step s, gravity m/s2, prescribed hub
#: acceleration at t = 0 rad/s2]
GUARD_FIELDS = ("energy_floor", "guard_fraction", "max_step", "gravity", "beta_acceleration0")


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
