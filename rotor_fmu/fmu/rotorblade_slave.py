"""RotorBlade: the FMI 2.0 co-simulation slave (a thin pythonfmu adapter over the model).

Everything physical lives in :mod:`rotor_fmu.simulation`; this module only maps
FMI variables to :class:`~rotor_fmu.parameters.RotorParameters` fields,
:class:`~rotor_fmu.simulation.Inputs` and ``Simulator.outputs()``, and FMI calls
to ``Simulator`` calls.  The variable names are a contract (issue #3,
``docs/fmu.md``); :func:`variable_table` is the one list of them, used both to
register the variables here and by ``build_fmu.py`` to complete
modelDescription.xml (units, ranges, InitialUnknowns).

Status conventions (pythonfmu 0.7.0 turns ``do_step`` returning False into
fmi2Discard and any Python exception into fmi2Fatal, so no exception leaves
this class):

* ``do_step`` failure of the model (``StepFailure``: non-finite input, solver
  failure, blow-up) -> False -> fmi2Discard, logged with the cause; the
  Simulator guarantees its state is as at the start of the step.
* errors (bad parameters at initialisation, wrong value reference or type,
  setting a fixed parameter after initialisation, an unexpected exception) are
  logged with status fmi2Error; the FMU's native shim (``rotorblade_shim.c``)
  returns fmi2Error from the FMI call that logged it.

pythonfmu imports every FMU's slave script into one interpreter, hence the
unique module name; the number of blades is read from the instance's own
``resources/rotorblade_config.json`` so two RotorBlade FMUs with different
blade counts can share this module.
"""
from __future__ import annotations

import json
import math
import os
import struct

import numpy as np
from pythonfmu import Boolean, DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu import Integer, Real, String
from pythonfmu.enums import Fmi2Status

from rotor_fmu.parameters import ParameterError, RotorParameters
from rotor_fmu.simulation import Inputs, Simulator, StepFailure

CONFIG_FILE = "rotorblade_config.json"

DEFAULT_BLADES = 4
#: DefaultExperiment: the paper's run, communication step = default max_step
START_TIME, STOP_TIME = 0.0, 2.0
STEP_SIZE = RotorParameters.__dataclass_fields__["max_step"].default

INPUT, OUTPUT, PARAMETER, CONSTANT = "input", "output", "parameter", "constant"

#: (name, Inputs field, unit, description); order = Inputs field order
INPUTS = (
    ("shaft_torque", "N.m", "engine torque on the hub about the shaft (drive = 'torque')"),
    ("shaft_speed", "rad/s", "commanded rotor speed (drive = 'speed')"),
    ("aero_lift", "N", "aerodynamic lift per blade, total over the span, along +Y"),
    ("aero_drag", "N", "aerodynamic in-plane drag per blade, total over the span, against the rotation"),
    ("aero_lift_cos", "N", "1/rev cyclic lift per blade: L_k = aero_lift + aero_lift_cos cos(psi_k) + "
                           "aero_lift_sin sin(psi_k)"),
    ("aero_lift_sin", "N", "1/rev cyclic lift per blade, sine part (see aero_lift_cos)"),
)

#: scalar outputs: (name, Simulator.outputs() key, index into a per-blade array or None, unit, description)
SCALAR_OUTPUTS = (
    ("beta", "beta", None, "rad", "rotor azimuth (shaft angle)"),
    ("omega", "beta_dot", None, "rad/s", "rotor speed d(beta)/dt"),
    ("phi", "phi", 0, "rad", "flap hinge angle of blade 1, positive up"),
    ("theta", "theta", 0, "rad", "lag hinge angle of blade 1, positive in the direction of rotation"),
    ("tip_defl_y", "tip_defl_y", 0, "m", "elastic flapwise (y) tip deflection of blade 1"),
    ("tip_defl_z", "tip_defl_z", 0, "m",
     "elastic lagwise (z) tip deflection of blade 1, positive in the direction of rotation"),
    ("tip_slope_y", "tip_slope_y", 0, "rad", "elastic flapwise tip slope of blade 1"),
    ("tip_slope_z", "tip_slope_z", 0, "rad", "elastic lagwise tip slope of blade 1"),
    ("tip_height", "tip_height", 0, "m",
     "height of blade 1's tip above the hub plane (hinge flap + elastic deflection), along +Y"),
    ("tip_lead", "tip_lead", 0, "m",
     "in-plane position of blade 1's tip in the direction of rotation (hinge lag + elastic)"),
    ("hub_torque", "hub_torque", None, "N.m", "reaction torque of the rotor on the shaft"),
    ("root_force_y", "root_force_y", 0, "N", "force of blade 1 on the hub along y (hinged frame)"),
    ("root_moment_flap", "root_moment_flap", 0, "N.m", "flapwise moment of blade 1 about its hinge point"),
    ("root_moment_lag", "root_moment_lag", 0, "N.m", "lagwise moment of blade 1 about its hinge point"),
    ("energy", "energy", None, "J", "total mechanical energy: kinetic + elastic + hinge springs + gravity"),
    ("work_in", "work_in", None, "J", "work done on the rotor by the inputs since t = 0"),
    ("work_damped", "work_damped", None, "J", "energy dissipated by the dampers since t = 0"),
)

#: per-blade outputs blade[k].<name>: (name, unit, description with {k})
BLADE_OUTPUTS = (
    ("phi", "rad", "flap hinge angle of blade {k}, positive up"),
    ("theta", "rad", "lag hinge angle of blade {k}, positive in the direction of rotation"),
    ("tip_defl_y", "m", "elastic flapwise (y) tip deflection of blade {k}"),
    ("tip_defl_z", "m", "elastic lagwise (z) tip deflection of blade {k}, positive in the direction of rotation"),
    ("tip_slope_y", "rad", "elastic flapwise tip slope of blade {k}"),
    ("tip_slope_z", "rad", "elastic lagwise tip slope of blade {k}"),
    ("tip_height", "m", "height of blade {k}'s tip above the hub plane (hinge flap + elastic), along +Y"),
    ("tip_lead", "m", "in-plane position of blade {k}'s tip in the direction of rotation (hinge lag + elastic)"),
    ("root_force_y", "N", "force of blade {k} on the hub along y (hinged frame)"),
    ("root_moment_flap", "N.m", "flapwise moment of blade {k} about its hinge point"),
    ("root_moment_lag", "N.m", "lagwise moment of blade {k} about its hinge point"),
)

#: RotorParameters fields that are not FMU parameters: the blade count is fixed
#: when the FMU is built; a field whose default is not a finite number (e.g.
#: modal_reference_speed = NaN meaning "omega0") cannot be an FMI start value.
NOT_PARAMETERS = ("n_blades",)


class Var:
    """One FMI variable of the table."""

    __slots__ = ("name", "type", "causality", "variability", "unit", "description", "start", "min",
                 "max", "key", "index", "field")

    def __init__(self, name, type, causality, variability, unit=None, description="", start=None,
                 min=None, max=None, key=None, index=None, field=None):
        self.name, self.type, self.causality, self.variability = name, type, causality, variability
        self.unit, self.description, self.start = unit, description, start
        self.min, self.max, self.key, self.index, self.field = min, max, key, index, field

    def __repr__(self):
        return f"Var({self.name!r}, {self.type}, {self.causality}, unit={self.unit!r}, start={self.start!r})"


def _initial_inputs(n_blades: int) -> Inputs:
    """The Simulator's own initial inputs (the paper's scene) as the FMU input start values."""
    try:
        from rotor_fmu.simulation import paper_inputs
        return paper_inputs(RotorParameters(n_blades=n_blades))
    except ImportError:  # pragma: no cover - older simulation module
        p = RotorParameters(n_blades=n_blades)
        return Inputs(shaft_torque=p.d_shaft * p.omega0, shaft_speed=p.omega0, aero_lift=35000.0 / n_blades)


def parameter_fields() -> list:
    """describe() entries of the RotorParameters fields exposed as FMU parameters."""
    out = []
    for md in RotorParameters.describe():
        if md["name"] in NOT_PARAMETERS:
            continue
        if md["kind"] in (float, int) and not isinstance(md["default"], bool) \
                and not math.isfinite(float(md["default"])):
            continue
        out.append(md)
    return out


def variable_table(n_blades: int = DEFAULT_BLADES) -> list:
    """All FMU variables in value-reference order (value reference = list index)."""
    table = []
    u0 = _initial_inputs(n_blades)
    for name, unit, desc in INPUTS:
        table.append(Var(name, "Real", INPUT, "continuous", unit, desc, float(getattr(u0, name)), field=name))
    for name, key, index, unit, desc in SCALAR_OUTPUTS:
        table.append(Var(name, "Real", OUTPUT, "continuous", unit, desc, key=key, index=index))
    for name, unit, desc in BLADE_OUTPUTS:
        for k in range(1, n_blades + 1):   # blade[1..N].<name> contiguous
            table.append(Var(f"blade[{k}].{name}", "Real", OUTPUT, "continuous", unit, desc.format(k=k),
                             key=name, index=k - 1))
    for md in parameter_fields():
        kind = md["kind"]
        typ = {float: "Real", int: "Integer", bool: "Boolean", str: "String"}[kind]
        lo = md["low"] if kind in (float, int) else None
        hi = md["high"] if kind in (float, int) else None
        start = md["default"]
        start = float(start) if typ == "Real" else int(start) if typ == "Integer" else start
        desc = md["description"]
        if kind is str and md["choices"]:
            desc += " [one of " + ", ".join(repr(c) for c in md["choices"]) + "]"
        table.append(Var(md["name"], typ, PARAMETER, "fixed", md["unit"] if typ == "Real" else None,
                         desc, start, lo, hi, field=md["name"]))
    table.append(Var("n_blades", "Integer", CONSTANT, "constant", None,
                     "number of blades (fixed when the FMU is built: build_fmu.py --blades N)", int(n_blades)))
    return table


def _read_blades(resources) -> int:
    if resources:
        try:
            with open(os.path.join(resources, CONFIG_FILE), encoding="utf-8") as f:
                return int(json.load(f)["n_blades"])
        except (OSError, ValueError, KeyError, TypeError):
            pass
    return DEFAULT_BLADES


_PY_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
_CAUSALITY = {INPUT: Fmi2Causality.input, OUTPUT: Fmi2Causality.output, PARAMETER: Fmi2Causality.parameter,
              CONSTANT: Fmi2Causality.local}
_VARIABILITY = {"continuous": Fmi2Variability.continuous, "fixed": Fmi2Variability.fixed,
                "constant": Fmi2Variability.constant}
_STATE_MAGIC = b"RotorBlade FMU state v1\n"
_STATE_HEAD = struct.Struct("<QB")


class _BadState:
    """What _fmu_state_from_bytes returns for bytes it cannot read (it must not raise)."""

    def __init__(self, reason):
        self.reason = reason


class RotorBlade(Fmi2Slave):
    """Helicopter rotor with N flexible blades (rigid / modal / finite-element), FMI 2.0 co-simulation."""

    author = "rotor-fmu team"
    description = ("Helicopter rotor on a shaft with flexible blades (flap and lag hinges, rigid, modal or "
                   "finite-element blades); inputs shaft torque/speed and blade loads")
    version = "0.1"
    default_experiment = DefaultExperiment(start_time=START_TIME, stop_time=STOP_TIME, step_size=STEP_SIZE)

    def __init__(self, **kwargs):
        n_blades = kwargs.pop("n_blades", None)
        super().__init__(**kwargs)
        self.n_blades = int(n_blades) if n_blades is not None else _read_blades(self.resources)
        self._table = variable_table(self.n_blades)
        self._values = [v.start if v.causality != OUTPUT else float("nan") for v in self._table]
        self._kind = [v.causality for v in self._table]
        self._type = [v.type for v in self._table]
        self._input_vrs = [vr for vr, v in enumerate(self._table) if v.causality == INPUT]
        self._input_names = [self._table[vr].field for vr in self._input_vrs]
        self._params = {v.name: vr for vr, v in enumerate(self._table) if v.causality == PARAMETER}
        # output refresh plan: scalars, blade-1 aliases, contiguous per-blade blocks
        self._out_scalar, self._out_blade1, self._out_blocks = [], [], []
        for vr, v in enumerate(self._table):
            if v.causality != OUTPUT:
                continue
            if v.name.startswith("blade["):
                if v.index == 0:
                    self._out_blocks.append((vr, v.key))
            elif v.index is None:
                self._out_scalar.append((vr, v.key))
            else:
                self._out_blade1.append((vr, v.key))
        for vr, v in enumerate(self._table):
            cls = _PY_TYPES[v.type]
            kw = dict(causality=_CAUSALITY[v.causality], variability=_VARIABILITY[v.variability],
                      description=v.description,
                      getter=(lambda vr=vr: self._values[vr]),
                      setter=None if v.causality in (OUTPUT, CONSTANT) else (lambda x, vr=vr: self._store(vr, x)))
            self.register_variable(cls(v.name, **kw), nested=False)
        self._sim = None           # Simulator, built from the parameters
        self._sim_key = None       # parameter values it was built with
        self._initialized = False  # exit_initialization_mode succeeded
        self._t0 = 0.0             # FMU time = t0 + Simulator time
        self._dirty = True         # output values need a refresh from the Simulator
        outs = [vr for vr, k in enumerate(self._kind) if k == OUTPUT]
        self._out_lo, self._out_hi = outs[0], outs[-1] + 1   # outputs: one contiguous VR range

    # ------------------------------------------------------------------ helpers
    def _error(self, msg: str) -> None:
        self.log(msg, Fmi2Status.error)

    def _param_key(self):
        return tuple(self._values[vr] for vr in self._params.values())

    def parameters(self) -> RotorParameters:
        """RotorParameters from the current parameter values (raises ParameterError)."""
        kw = {name: self._values[vr] for name, vr in self._params.items()}
        return RotorParameters(n_blades=self.n_blades, **kw)

    def _ensure_sim(self):
        """Build the Simulator if there is none or the parameters changed since (may raise)."""
        key = self._param_key()
        if self._sim is None or key != self._sim_key:
            self._sim = None
            self._sim = Simulator(self.parameters())
            self._sim_key = key
            self._dirty = True
        return self._sim

    def _refresh_outputs(self):
        sim = self._sim
        if sim is None:
            if self._initialized:
                return
            try:  # outputs asked for during initialisation: a provisional model
                sim = self._ensure_sim()
            except Exception:
                return
        out = sim.outputs()
        v = self._values
        for vr, key in self._out_scalar:
            v[vr] = float(out[key])
        for vr, key in self._out_blade1:
            v[vr] = float(out[key][0])
        n = self.n_blades
        for vr, key in self._out_blocks:
            v[vr:vr + n] = np.asarray(out[key], dtype=float).tolist()
        self._dirty = False

    def _store(self, vr, x):
        """Set one variable (input any time; parameter until initialisation ends)."""
        kind = self._kind[vr]
        if kind == INPUT:
            self._values[vr] = x
        elif kind == PARAMETER:
            if self._initialized:
                raise _FmuError(f"parameter '{self._table[vr].name}' is fixed: it cannot be set after "
                                "initialisation (value ignored)")
            self._values[vr] = x
        else:
            raise _FmuError(f"variable '{self._table[vr].name}' ({kind}) cannot be set")

    def _set(self, vrs, values, typ, convert):
        try:
            types = self._type
            for vr, x in zip(vrs, values):
                if types[vr] != typ:
                    raise _FmuError(f"value reference {vr} ('{self._table[vr].name}') is a {types[vr]}, "
                                    f"not a {typ}")
                self._store(vr, convert(x))
        except _FmuError as e:
            self._error(str(e))
        except IndexError:
            self._error(f"set{typ}: unknown value reference in {list(vrs)}")
        except Exception as e:  # noqa: BLE001 - never let an exception reach pythonfmu
            self._error(f"set{typ} failed: {type(e).__name__}: {e}")

    def _get(self, vrs, typ, fallback):
        try:
            if self._dirty:
                lo, hi = self._out_lo, self._out_hi
                for vr in vrs:
                    if lo <= vr < hi:
                        self._refresh_outputs()
                        break
            v, types = self._values, self._type
            out = [v[vr] for vr in vrs]
            for vr in vrs:
                if types[vr] != typ:
                    raise _FmuError(f"value reference {vr} ('{self._table[vr].name}') is a {types[vr]}, "
                                    f"not a {typ}")
            return out
        except _FmuError as e:
            self._error(str(e))
        except IndexError:
            self._error(f"get{typ}: unknown value reference in {list(vrs)}")
        except Exception as e:  # noqa: BLE001
            self._error(f"get{typ} failed: {type(e).__name__}: {e}")
        return [fallback] * len(vrs)

    # ------------------------------------------------------------------ FMI getters/setters
    def get_real(self, vrs):
        return self._get(vrs, "Real", float("nan"))

    def get_integer(self, vrs):
        return self._get(vrs, "Integer", 0)

    def get_boolean(self, vrs):
        return self._get(vrs, "Boolean", False)

    def get_string(self, vrs):
        return self._get(vrs, "String", "")

    def set_real(self, vrs, values):
        self._set(vrs, values, "Real", float)

    def set_integer(self, vrs, values):
        self._set(vrs, values, "Integer", int)

    def set_boolean(self, vrs, values):
        self._set(vrs, values, "Boolean", bool)

    def set_string(self, vrs, values):
        self._set(vrs, values, "String", str)

    # ------------------------------------------------------------------ FMI life cycle
    def setup_experiment(self, start_time=0.0, stop_time=None, tolerance=None):
        try:
            self._t0 = float(start_time) if start_time is not None else 0.0
        except Exception as e:  # noqa: BLE001
            self._error(f"setupExperiment: bad start time {start_time!r}: {e}")

    def enter_initialization_mode(self):
        pass

    def exit_initialization_mode(self):
        try:
            self._ensure_sim()
            self._initialized = True
            self._dirty = True
        except ParameterError as e:
            self._sim = None
            self._error(f"invalid parameter: {e}")
        except Exception as e:  # noqa: BLE001
            self._sim = None
            self._error(f"building the rotor model failed: {type(e).__name__}: {e}")

    def do_step(self, current_time, step_size):
        sim = self._sim
        if sim is None or not self._initialized:
            self._error("doStep called before a successful initialisation")
            return False
        try:
            t = self._t0 + sim.t
            if abs(current_time - t) > 1e-9 * max(1.0, abs(t)):
                self._error(f"doStep at communication point {current_time!r} but the FMU is at t = {t!r}")
                return False
            v = self._values
            previous = sim.inputs
            sim.inputs = Inputs(**dict(zip(self._input_names, [v[vr] for vr in self._input_vrs])))
            try:
                sim.do_step(step_size)
            except StepFailure as e:
                sim.inputs = previous
                self.log(f"doStep from t = {current_time!r} s with h = {step_size!r} s failed: {e}; the state "
                         "is unchanged (retry with a smaller step or other inputs)", Fmi2Status.discard)
                return False
            self._dirty = True
            return True
        except Exception as e:  # noqa: BLE001 - not a StepFailure: a bug; state not guaranteed
            self._error(f"doStep from t = {current_time!r} s with h = {step_size!r} s raised "
                        f"{type(e).__name__}: {e}; the model state may be inconsistent: restore a saved "
                        "FMU state or reset")
            return False

    def terminate(self):
        pass

    # ------------------------------------------------------------------ FMU state
    def _get_fmu_state(self):
        try:
            sim = self._sim if self._initialized else None
            head = dict(n_blades=self.n_blades, initialized=self._initialized, t0=self._t0,
                        values=[[vr, self._values[vr]] for vr, k in enumerate(self._kind)
                                if k in (INPUT, PARAMETER)])
            return head, (sim.get_state() if sim is not None else None)
        except Exception as e:  # noqa: BLE001
            self._error(f"getFMUstate failed: {type(e).__name__}: {e}")
            return _BadState(f"getFMUstate had failed: {e}")

    def _set_fmu_state(self, state):
        try:
            if isinstance(state, _BadState):
                raise _FmuError(state.reason)
            head, blob = state
            if head.get("n_blades") != self.n_blades:
                raise _FmuError(f"FMU state of a {head.get('n_blades')}-blade rotor cannot be set on a "
                                f"{self.n_blades}-blade one")
            for vr, x in head["values"]:
                if self._kind[vr] not in (INPUT, PARAMETER):
                    raise _FmuError(f"FMU state names value reference {vr}, not an input or parameter")
            for vr, x in head["values"]:
                self._values[vr] = x
            self._t0 = float(head["t0"])
            if head["initialized"] and blob is not None:
                sim = self._ensure_sim()
                sim.set_state(blob)
                self._initialized = True
            else:
                self._sim, self._sim_key, self._initialized = None, None, False
            self._dirty = True
        except _FmuError as e:
            self._error(f"setFMUstate: {e}")
        except Exception as e:  # noqa: BLE001
            self._error(f"setFMUstate failed: {type(e).__name__}: {e}")

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        try:
            head, blob = state
            h = json.dumps(head, allow_nan=True, separators=(",", ":")).encode("utf-8")
            return _STATE_MAGIC + _STATE_HEAD.pack(len(h), blob is not None) + h + (blob or b"")
        except Exception:  # noqa: BLE001 - must not raise inside pythonfmu
            return b""

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        try:
            data = bytes(data)
            if not data.startswith(_STATE_MAGIC):
                return _BadState("not a serialized RotorBlade FMU state")
            off = len(_STATE_MAGIC)
            n, has_blob = _STATE_HEAD.unpack_from(data, off)
            off += _STATE_HEAD.size
            head = json.loads(data[off:off + n].decode("utf-8"))
            blob = data[off + n:] if has_blob else None
            return head, blob
        except Exception as e:  # noqa: BLE001
            return _BadState(f"corrupt serialized FMU state: {type(e).__name__}: {e}")


class _FmuError(Exception):
    """An error reported to the importer as fmi2Error."""
