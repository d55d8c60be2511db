#!/usr/bin/env python3
"""Build the RotorBlade FMI 2.0 co-simulation FMU.

    python build_fmu.py [--blades N] [--out dist/RotorBlade.fmu] [--no-check]
    python build_fmu.py --native [--set NAME=VALUE ...]   # RotorBladeNative.fmu, no Python at run time

1. ``resources/``: the ``rotor_fmu`` package (``.py`` files and any compiled
   ``.so`` in it; the slave is ``rotor_fmu/fmu/rotorblade_slave.py``) and
   ``rotorblade_config.json`` (blade count, build hash, run-time requirements);
2. ``binaries/linux64/RotorBlade.so``: the FMI entry points
   (``rotor_fmu/fmu/rotorblade_shim.c``, plain C, built with the system C compiler
   against glibc 2.28 symbol versions), with this build's GUID, log categories and
   the building interpreter (``sys.executable``, one of the candidates the FMU tries
   at run time) compiled in;
3. ``modelDescription.xml`` written from the slave's variable table: units with
   display units, min/max matching the parameter validation, exact start values,
   LogCategories, DefaultExperiment, ModelStructure with measured dependencies,
   capability flags;
4. ``documentation/index.html``: what the FMU needs at run time and how to point it
   at a Python;
5. unless ``--no-check``: ``fmpy validate`` and a short simulation in a fresh
   Python process (so the FMU's bundled code is what runs).

Prints the path of the FMU.  No pythonfmu: see docs/fmu.md ("Why not pythonfmu's
library").
"""
from __future__ import annotations

import argparse
import hashlib
import html
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

ROOT = Path(__file__).resolve().parent
PACKAGE = ROOT / "rotor_fmu"
SHIM = PACKAGE / "fmu" / "rotorblade_shim.c"
MODEL = "RotorBlade"
DEFAULT_OUT = ROOT / "dist" / f"{MODEL}.fmu"
#: what of the package goes into the FMU
PACKAGE_FILES = ("*.py", "*.so")

if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

#: SI base-unit exponents of the units used by the variables
BASE_UNITS = {
    "1": {}, "m": dict(m=1), "s": dict(s=1), "rad": dict(rad=1), "rad/s": dict(rad=1, s=-1),
    "N": dict(kg=1, m=1, s=-2), "N.m": dict(kg=1, m=2, s=-2), "J": dict(kg=1, m=2, s=-2),
    "N.m2": dict(kg=1, m=3, s=-2), "kg/m": dict(kg=1, m=-1), "kg.m": dict(kg=1, m=1),
    "kg.m2": dict(kg=1, m=2), "m/s2": dict(m=1, s=-2), "N.m/rad": dict(kg=1, m=2, s=-2, rad=-1),
    "N.m.s/rad": dict(kg=1, m=2, s=-1, rad=-1),
    "1/s": dict(s=-1), "m/s": dict(m=1, s=-1),
    "1/rad": dict(rad=-1), "N.s/m": dict(kg=1, s=-1), "N/m": dict(kg=1, s=-2), "kg": dict(kg=1),
    "kg/m3": dict(kg=1, m=-3),
}
#: display units: unit -> (name, factor); display value = factor * value
DISPLAY_UNITS = {"rad": ("deg", 180.0 / math.pi), "rad/s": ("rpm", 30.0 / math.pi)}
CAPABILITIES = dict(needsExecutionTool="false", canHandleVariableCommunicationStepSize="true",
                    canInterpolateInputs="true", maxOutputDerivativeOrder="0", canRunAsynchronuously="false",
                    canBeInstantiatedOnlyOncePerProcess="false", canNotUseMemoryManagementFunctions="true",
                    canGetAndSetFMUstate="true", canSerializeFMUstate="true",
                    providesDirectionalDerivative="false")


def c_string(s: str) -> str:
    """A C string literal (only printable ASCII passes through; the rest as octal escapes)."""
    out = []
    for b in s.encode("utf-8"):
        c = chr(b)
        out.append("\\" + c if c in '"\\' else c if 32 <= b < 127 and c != "?" else f"\\{b:03o}")
    return '"' + "".join(out) + '"'


def shim_config_header(guid: str, build_python: str, build_hash: str) -> str:
    """rotorblade_shim_config.h: what the native library needs to know about this build."""
    from rotor_fmu.fmu.rotorblade_slave import LOG_CATEGORIES
    cats = " ".join(f"X({c_string(name)}, {1 if kind == 'status' else 0})" for name, kind, _ in LOG_CATEGORIES)
    return (f"#define ROTOR_FMU_GUID {c_string(guid)}\n"
            f"#define ROTOR_FMU_BUILD_PYTHON {c_string(build_python)}\n"
            f"#define ROTOR_FMU_BUILD_HASH {c_string(build_hash)}\n"
            f"#define ROTOR_FMU_LOG_CATEGORIES(X) {cats}\n")


def compile_shim(out: Path, guid: str, build_python: str, build_hash: str, cc: str | None = None) -> None:
    """cc -shared the FMU's native library (plain C, libc only; see rotorblade_glibc_compat.h)."""
    cc = cc or os.environ.get("CC") or "cc"
    with tempfile.TemporaryDirectory(prefix="rotorblade_shim_") as d:
        cfg = Path(d) / "rotorblade_shim_config.h"
        cfg.write_text(shim_config_header(guid, build_python, build_hash), encoding="utf-8")
        cmd = [cc, "-shared", "-fPIC", "-O2", "-fvisibility=hidden", "-Wall", "-std=gnu11", "-I", d,
               "-I", str(SHIM.parent), '-DROTOR_FMU_SHIM_CONFIG="rotorblade_shim_config.h"', "-o", str(out),
               str(SHIM), "-static-libgcc", "-Wl,--no-as-needed"]
        # name libdl and libpthread (DT_NEEDED), where glibc < 2.34 has dlopen & co.; on
        # glibc >= 2.34 -ldl finds an empty libdl.a, so ask for the shared objects by name
        for libs in (["-l:libdl.so.2", "-l:libpthread.so.0"], ["-ldl", "-lpthread"]):
            r = subprocess.run(cmd + libs + ["-Wl,--as-needed"], capture_output=True, text=True)
            if r.returncode == 0:
                break
        if r.returncode != 0:
            raise RuntimeError(f"compiling the FMU library failed ({' '.join(cmd)}):\n{r.stderr}")


# ---------------------------------------------------------------------- modelDescription.xml
def _fmt(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, float):
        return repr(x)
    return str(x)


def model_description(n_blades: int, guid: str, dependencies: dict | None = None, table: list | None = None,
                      model: str = MODEL, description: str | None = None, capabilities: dict | None = None,
                      log_categories=None) -> bytes:
    """modelDescription.xml, written from the slave's variable table and log categories.

    ``dependencies``: {output: [input names]} at initialisation (initial_dependencies);
    at communication points no output depends directly on an input.  ``table``, ``model``,
    ``description``, ``capabilities``, ``log_categories``: another FMU of the same variables
    (the native FMU: build_native).
    """
    from rotor_fmu.fmu import rotorblade_slave as slave

    table = slave.variable_table(n_blades) if table is None else table
    if dependencies is None:
        dependencies = slave.initial_dependencies(n_blades)
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": model, "guid": guid,
        "description": slave.MODEL_DESCRIPTION if description is None else description,
        "author": "rotor-fmu team", "version": slave.MODEL_VERSION,
        "generationTool": "rotor-fmu build_fmu.py", "variableNamingConvention": "structured",
        "numberOfEventIndicators": "0"})
    ET.SubElement(root, "CoSimulation", dict(modelIdentifier=model, **(capabilities or CAPABILITIES)))
    units = sorted({v.unit for v in table if v.type == "Real"})
    unknown = [u for u in units if u not in BASE_UNITS]
    if unknown:
        raise RuntimeError(f"no SI definition for unit(s) {unknown}: add them to BASE_UNITS")
    ud = ET.SubElement(root, "UnitDefinitions")
    for u in units:
        unit = ET.SubElement(ud, "Unit", name=u)
        ET.SubElement(unit, "BaseUnit", {k: str(e) for k, e in BASE_UNITS[u].items()})
        if u in DISPLAY_UNITS:
            name, factor = DISPLAY_UNITS[u]
            ET.SubElement(unit, "DisplayUnit", name=name, factor=repr(factor))
    cats = ET.SubElement(root, "LogCategories")
    for name, _, desc in (slave.LOG_CATEGORIES if log_categories is None else log_categories):
        ET.SubElement(cats, "Category", name=name, description=desc)
    ET.SubElement(root, "DefaultExperiment", startTime=_fmt(slave.START_TIME), stopTime=_fmt(slave.STOP_TIME),
                  stepSize=_fmt(slave.STEP_SIZE))
    mv = ET.SubElement(root, "ModelVariables")
    index = {}
    for vr, v in enumerate(table):
        index[v.name] = vr + 1
        attrs = {"name": v.name, "valueReference": str(vr), "description": v.description}
        if v.causality == slave.CONSTANT:
            attrs.update(causality="local", variability="constant", initial="exact")
        elif v.causality == slave.PARAMETER:
            attrs.update(causality="parameter", variability="fixed", initial="exact")
        elif v.causality == slave.OUTPUT:
            attrs.update(causality="output", variability="continuous", initial="calculated")
        else:
            attrs.update(causality="input", variability="continuous")
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        typ = {}
        if v.type == "Real":
            typ["unit"] = v.unit
            if v.unit in DISPLAY_UNITS:
                typ["displayUnit"] = DISPLAY_UNITS[v.unit][0]
        if v.start is not None:
            typ["start"] = _fmt(v.start)
        if v.min is not None:
            typ["min"] = _fmt(v.min)
        if v.max is not None:
            typ["max"] = _fmt(v.max)
        ET.SubElement(sv, v.type, typ)
    ms = ET.SubElement(root, "ModelStructure")
    outputs = [v for v in table if v.causality == slave.OUTPUT]
    out_el = ET.SubElement(ms, "Outputs")
    for v in outputs:
        ET.SubElement(out_el, "Unknown", index=str(index[v.name]), dependencies="")
    params = [index[v.name] for v in table if v.causality == slave.PARAMETER]
    init_el = ET.SubElement(ms, "InitialUnknowns")
    for v in outputs:
        deps = sorted([index[n] for n in dependencies.get(v.name, ())] + params)
        ET.SubElement(init_el, "Unknown", index=str(index[v.name]), dependencies=" ".join(map(str, deps)))
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def variables_markdown(n_blades: int = 4) -> str:
    """The variable table of docs/fmu.md (per-blade variables folded into blade[k].*)."""
    from rotor_fmu.fmu.rotorblade_slave import variable_table
    from rotor_fmu.parameters import RotorParameters
    meta = {m["name"]: m for m in RotorParameters.describe()}

    def fmt(x):
        if x is None:
            return ""
        if isinstance(x, bool):
            return str(x).lower()
        if isinstance(x, float):
            return f"{x:.6g}"
        return str(x)

    rows = ["| name | causality | type | unit | start | range | description |",
            "| --- | --- | --- | --- | --- | --- | --- |"]
    for v in variable_table(n_blades):
        name, desc = v.name, v.description
        if name.startswith("blade["):
            if not name.startswith("blade[1]."):
                continue
            name = "blade[k]." + name.split(".", 1)[1]
            desc = desc.replace("blade 1", "blade k") + f" (k = 1..{n_blades})"
        rng = ""
        if v.min is not None or v.max is not None:
            m = meta.get(v.name, {})
            rng = (("(" if m.get("low_open") else "[") + f"{fmt(v.min)}, {fmt(v.max)}"
                   + (")" if m.get("high_open") else "]"))
        cells = [f"`{name}`", v.causality, v.type, v.unit or "", fmt(v.start), rng, desc.replace("|", "/")]
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows) + "\n"


# ---------------------------------------------------------------------- build
def package_files() -> list:
    """(path, name in the FMU) of the package files that go into resources/."""
    out = []
    for pattern in PACKAGE_FILES:
        for src in PACKAGE.rglob(pattern):
            if "__pycache__" in src.parts:
                continue
            out.append((src, "resources/rotor_fmu/" + src.relative_to(PACKAGE).as_posix()))
    return sorted(out, key=lambda x: x[1])


def stripped_library(src: Path, tmp_dir: str) -> Path:
    """A copy of the shared library ``src`` without its debug sections, or ``src`` itself if there is
    no ``strip`` or it fails.  The compiled kernel is built with Python's CFLAGS, which carry -g:
    0.84 MB of which 0.25 MB is the library proper; unzipping the FMU (fmpy extracts it at every
    ``simulate_fmu``) then takes 5 ms less of about 27 ms.  The code is the same bytes."""
    strip = shutil.which("strip")
    if strip is None:
        return src
    dst = Path(tmp_dir) / src.name
    try:
        r = subprocess.run([strip, "--strip-debug", "-o", str(dst), str(src)], capture_output=True, timeout=60)
    except (OSError, subprocess.SubprocessError):
        return src
    return dst if r.returncode == 0 and dst.is_file() else src


def build_hash(files) -> str:
    """Hash of the bundled code: its modules load under a name private to this build."""
    h = hashlib.sha256()
    for src, name in files:
        h.update(name.encode() + b"\0" + src.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def documentation_html(config: dict, guid: str) -> str:
    """documentation/index.html: run-time requirements and how the FMU finds a Python."""
    from rotor_fmu.fmu import rotorblade_slave as slave
    req = ", ".join(f"{name} &gt;= {v}" for name, v in config["requires"])
    py = ".".join(map(str, config["requires_python"]))
    cats = "".join(f"<li><code>{n}</code> ({k}): {html.escape(d)}</li>" for n, k, d in slave.LOG_CATEGORIES)
    built = html.escape(config["built_with"]["executable"])
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{MODEL} FMU</title></head>
<body>
<h1>{MODEL}: helicopter rotor with {config['n_blades']} flexible blades (FMI 2.0 co-simulation)</h1>
<p>{html.escape(slave.MODEL_DESCRIPTION)}</p>
<p>GUID <code>{guid}</code>, build <code>{config['build_hash']}</code>.
Platform: Linux x86-64 (<code>binaries/linux64</code>), glibc 2.28 or newer; the native library is plain C
and needs no C++ runtime.</p>

<h2>What it needs at run time</h2>
<p>The model is Python code (in <code>resources/rotor_fmu</code>), so the FMU runs in a CPython
interpreter: <b>CPython &gt;= {py} with {req}</b>. In a C/C++ importer that Python must have a shared
<code>libpython3.X.so</code> (distribution, pyenv and conda Pythons do).</p>

<h2>Which Python it uses</h2>
<ul>
<li>In an importer that is itself a Python process (fmpy, libcosimpy): that interpreter; numpy and scipy
must be importable there. The FMU's own copy of the model is loaded under a private name, whatever else
the process has imported.</li>
<li>In any other importer, at the first <code>fmi2Instantiate</code> the FMU tries, in this order, and
checks each candidate in a child process before loading it:
<ol>
<li><code>ROTOR_FMU_PYTHON</code> = the <code>python</code> executable of an installation or virtual
environment that has the packages (optional <code>ROTOR_FMU_LIBPYTHON</code> = its libpython, if it is
not found automatically; <code>ROTOR_FMU_LIBPYTHON</code> alone selects the <code>python3.X</code>
beside that library);</li>
<li>the Python that built the FMU, <code>{built}</code>, if it exists on this machine and is trusted (it and
every directory above it owned by root or you and not writable by others);</li>
<li><code>python3</code>, <code>python3.13</code> ... <code>python3.10</code> in each absolute directory of
<code>PATH</code>.</li>
</ol>
If none is usable, <code>fmi2Instantiate</code> returns NULL after logging (status fmi2Error, category
<code>logStatusError</code>) every candidate tried and what it lacked. Example:
<pre>export ROTOR_FMU_PYTHON=/opt/venvs/rotor/bin/python    # has numpy and scipy</pre></li>
</ul>
<p>The interpreter starts isolated: <code>PYTHONHOME</code>, <code>PYTHONPATH</code> and the user site
directory of the importer's environment are ignored. <code>ROTOR_FMU_PYTHON_ENV=inherit</code> starts it
with Python's standard configuration instead (all <code>PYTHON*</code> variables apply). Unless
<code>OPENBLAS_NUM_THREADS</code>, <code>OMP_NUM_THREADS</code> or <code>MKL_NUM_THREADS</code> is set, an
interpreter the FMU starts uses one BLAS thread (faster start-up and steps for this model's small
matrices).</p>
<p><b>Environment variables that choose code that runs in the importer</b>: <code>ROTOR_FMU_PYTHON</code>,
<code>ROTOR_FMU_LIBPYTHON</code>, <code>PATH</code> (candidates), with <code>ROTOR_FMU_PYTHON_ENV=inherit</code>
also <code>PYTHONPATH</code>/<code>PYTHONHOME</code>/<code>PYTHONSTARTUP</code>..., and as for any
program <code>LD_PRELOAD</code>/<code>LD_LIBRARY_PATH</code>.</p>

<h2>Behaviour</h2>
<ul>
<li>Parameters are fixed after initialisation; a bad value makes <code>fmi2ExitInitializationMode</code>
return fmi2Error with a message naming the parameter, the value and the allowed range.</li>
<li>A step the model cannot take returns fmi2Discard with the state unchanged; retry with a smaller step.
<code>fmi2GetBooleanStatus(fmi2Terminated)</code> is true only until the next successful step, reset or
state restore.</li>
<li>Outputs are computed in <code>fmi2DoStep</code> from the inputs held over the step: no output depends
directly on an input at a communication point (ModelStructure).</li>
<li>FMU states (get/set/serialize) are complete and validated when deserialized.</li>
</ul>
<h2>Log categories</h2><ul>{cats}</ul>
</body></html>
"""


def build(blades: int = 4, out: Path | str = DEFAULT_OUT, check: bool = True, cc: str | None = None,
          quiet: bool = False, build_python: str | None = None) -> Path:
    """Build the FMU; returns its path.  Raises on any failure (compile, XML, validation, check run).

    ``build_python``: the interpreter compiled in as a candidate (default ``sys.executable``;
    "" for none).
    """
    from rotor_fmu.fmu import rotorblade_slave as slave
    from rotor_fmu.parameters import ParameterError, RotorParameters
    try:  # the FMU's start values must be a valid parameter set
        RotorParameters(n_blades=blades)
    except ParameterError as e:
        raise RuntimeError(f"--blades {blades}: the default parameters are invalid with this blade count "
                           f"({e})") from None
    out = Path(out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    build_python = sys.executable if build_python is None else build_python
    files = package_files()
    bhash = build_hash(files)
    config = dict(n_blades=blades, build_hash=bhash, requires_python=list(slave.REQUIRES_PYTHON),
                  requires=[list(r) for r in slave.REQUIRES],
                  built_with=dict(executable=build_python, python="%d.%d.%d" % sys.version_info[:3]))
    deps = slave.initial_dependencies(blades)
    # the GUID identifies the interface and the code: the same sources give the same GUID
    probe_xml = model_description(blades, "{}", deps)
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"rotor-fmu:{bhash}:{hashlib.sha256(probe_xml).hexdigest()}")) + "}"
    with tempfile.TemporaryDirectory(prefix="rotorblade_build_") as d:
        shim = Path(d) / f"{MODEL}.so"
        compile_shim(shim, guid, build_python, bhash, cc)
        tmp_out = out.with_name(out.name + ".part")
        with zipfile.ZipFile(tmp_out, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", model_description(blades, guid, deps))
            z.write(shim, f"binaries/linux64/{MODEL}.so")
            for src, name in files:
                z.write(stripped_library(src, d) if src.suffix == ".so" else src, name)
            # the blade basis of the default parameters: the FMU starts without computing it
            from rotor_fmu.basis_cache import bundle_entry
            basis_name, basis_data = bundle_entry(RotorParameters(n_blades=blades))
            z.writestr(f"resources/rotor_fmu/bases/{basis_name}", basis_data)
            z.writestr(f"resources/{slave.CONFIG_FILE}", json.dumps(config, indent=2) + "\n")
            z.writestr("documentation/index.html", documentation_html(config, guid))
        os.replace(tmp_out, out)
    if check:
        check_fmu(out, quiet=quiet)
    return out


# ---------------------------------------------------------------------- the native FMU
NATIVE_MODEL = "RotorBladeNative"
NATIVE_DIR = PACKAGE / "fmu" / "native"
NATIVE_SOURCE = NATIVE_DIR / "rotorblade_native.c"
KERNEL_DIR = PACKAGE / "_kernel"
DEFAULT_NATIVE_OUT = ROOT / "dist" / f"{NATIVE_MODEL}.fmu"
#: the kernel's flags (setup.py), plus a shared library exporting only the fmi2* functions
NATIVE_CFLAGS = ("-O3", "-std=c99", "-fno-math-errno", "-fopenmp-simd", "-Wno-psabi", "-fPIC", "-shared",
                 "-fvisibility=hidden")
#: the native FMU's log categories, in the order of rotorblade_native.c's CAT_* constants
NATIVE_LOG_CATEGORIES = (
    ("logStatusWarning", "status", "messages with status fmi2Warning"),
    ("logStatusDiscard", "status", "fmi2Discard: a step the model could not take; the state is unchanged"),
    ("logStatusError", "status", "fmi2Error: a call the FMU rejected (argument, value reference, call sequence, "
                                 "FMU state, model.bin); nothing was changed"),
    ("logStatusFatal", "status", "fmi2Fatal (not used)"),
    ("logInitialization", "debug", "start-up summary: model size, integrator"),
    ("logStep", "debug", "every communication step: time, step size, the integrator's totals"),
)
NATIVE_CAPABILITIES = dict(CAPABILITIES, canInterpolateInputs="false")
NATIVE_DESCRIPTION = ("Helicopter rotor on a shaft with flexible blades, the compiled kernel without Python: "
                      "the model (structure, fidelity, basis, blade count, every other parameter) is baked at build "
                      "time into resources/model.bin; the integrator's rtol, atol, max_step and rho_inf are "
                      "parameters; inputs shaft torque/speed and blade loads")


def native_table(params) -> list:
    """The Python FMU's variables with the same names and value references.  The integrator's
    settings (bake.TUNABLE: rtol, atol, max_step, rho_inf) stay parameters (causality parameter,
    variability fixed) with the baked values as start; every other parameter becomes a constant
    (causality local, variability constant) holding the value baked into the FMU."""
    from rotor_fmu.fmu import rotorblade_slave as slave
    from rotor_fmu.fmu.native.bake import TUNABLE
    table = slave.variable_table(params.n_blades)
    for v in table:
        if v.causality == slave.PARAMETER:
            x = getattr(params, v.field)
            v.start = float(x) if v.type == "Real" else int(x) if v.type == "Integer" else x
            if v.field in TUNABLE:
                continue
            v.causality, v.variability = slave.CONSTANT, "constant"
            v.description += " (baked into the native FMU at build time)"
    return table


def native_output_sources(n_blades: int, table: list) -> list:
    """For each output variable (value-reference order), its index in the native library's output
    pool: rk_outputs' result (rotor_kernel.h), then work_in, work_damped, constraint_violation,
    constraint_violation_rate."""
    from rotor_fmu.fmu import rotorblade_slave as slave
    from rotor_fmu.kernel import _BLADE_OUTPUTS
    nb = n_blades
    s = 11 * nb
    after = s + 5 + 4 * nb
    scalar = dict(beta=s, beta_dot=s + 1, hub_torque=s + 2, energy=s + 3, thrust=after,
                  rotor_torque_aero=after + 1, hub_force_x=after + 2, hub_force_z=after + 3, inflow_ratio=after + 4,
                  thrust_coefficient=after + 5, hub_x=after + 6, hub_z=after + 7)
    k_out = after + 8
    scalar.update(work_in=k_out, work_damped=k_out + 1, constraint_violation=k_out + 2,
                  constraint_violation_rate=k_out + 3)
    out = []
    for v in table:
        if v.causality != slave.OUTPUT:
            continue
        if v.index is None:
            out.append(scalar[v.key])
        else:
            out.append(_BLADE_OUTPUTS.index(v.key) * nb + v.index)
    return out


def native_config_header(guid: str, n_blades: int, table: list) -> str:
    """rotorblade_native_config.h: GUID, variable table and output map of this build."""
    from rotor_fmu.fmu import rotorblade_slave as slave
    types = dict(Real="VAR_REAL", Integer="VAR_INTEGER", Boolean="VAR_BOOLEAN", String="VAR_STRING")
    from rotor_fmu.fmu.native.bake import TUNABLE
    from rotor_fmu.parameters import RotorParameters
    kinds = {slave.INPUT: "KIND_INPUT", slave.OUTPUT: "KIND_OUTPUT", slave.CONSTANT: "KIND_CONSTANT",
             slave.PARAMETER: "KIND_PARAMETER"}
    meta = {m["name"]: m for m in RotorParameters.describe()}
    rows, setting_vr = [], {}
    for vr, v in enumerate(table):
        real = repr(float(v.start)) if v.type == "Real" and v.start is not None else "0.0"
        integer = int(v.start) if v.type in ("Integer", "Boolean") else 0
        string = c_string(str(v.start)) if v.type == "String" else "NULL"
        tail = "-1, 0.0, 0.0, 0, 0, NULL"
        if v.causality == slave.PARAMETER:
            # the range of RotorParameters.validate (not the FMI min/max, whose open ends are moved
            # inside) and its text as ParameterError gives it
            if v.field not in TUNABLE or v.type != "Real":
                raise RuntimeError(f"the native FMU cannot set parameter {v.name!r} at run time")
            m = meta[v.field]
            setting_vr[v.field] = vr
            tail = (f"{TUNABLE.index(v.field)}, {float(m['low'])!r}, {float(m['high'])!r}, {int(bool(m['low_open']))}, "
                    f"{int(bool(m['high_open']))}, {c_string(RotorParameters._range_text(m))}")
        rows.append(f"    {{{types[v.type]}, {kinds[v.causality]}, {real}, {integer}, {string}, {c_string(v.name)}, "
                    f"{tail}}},")
    if sorted(setting_vr) != sorted(TUNABLE):
        raise RuntimeError(f"the variable table's parameters {sorted(setting_vr)} are not {sorted(TUNABLE)}")
    inputs = [i for i, v in enumerate(table) if v.causality == slave.INPUT]
    outputs = [i for i, v in enumerate(table) if v.causality == slave.OUTPUT]
    assert inputs == list(range(10)) and outputs == list(range(outputs[0], outputs[-1] + 1))
    sources = native_output_sources(n_blades, table)
    cats = " ".join(f"X({c_string(name)}, {1 if kind == 'status' else 0})" for name, kind, _ in NATIVE_LOG_CATEGORIES)
    return (f"#define RBN_GUID {c_string(guid)}\n"
            f"#define RBN_N_BLADES {n_blades}\n"
            f"#define RBN_N_VARS {len(table)}\n"
            f"#define RBN_N_INPUTS {len(inputs)}\n"
            f"#define RBN_OUTPUT_VR0 {outputs[0]}\n"
            f"#define RBN_N_OUTPUTS {len(outputs)}\n"
            f"#define RBN_OUTPUT_SOURCE_MAX {max(sources)}\n"
            f"#define RBN_LOG_CATEGORIES(X) {cats}\n"
            f"#define RBN_N_SETTINGS {len(TUNABLE)}\n"
            "static const rbn_var RBN_VARS[RBN_N_VARS] = {\n" + "\n".join(rows) + "\n};\n"
            "static const unsigned RBN_SETTING_VR[RBN_N_SETTINGS] = {"
            + ", ".join(str(setting_vr[k]) for k in TUNABLE) + "};\n"
            "static const int RBN_OUTPUT_SOURCE[RBN_N_OUTPUTS] = {" + ", ".join(map(str, sources)) + "};\n")


def compile_native(out: Path, config_header: str, cc: str | None = None) -> None:
    """cc the adapter and the unmodified kernel into one shared library (only fmi2* exported)."""
    cc = cc or os.environ.get("CC") or "cc"
    with tempfile.TemporaryDirectory(prefix="rotorblade_native_") as d:
        (Path(d) / "rotorblade_native_config.h").write_text(config_header, encoding="utf-8")
        cmd = [cc, *NATIVE_CFLAGS, "-Wall", "-I", d, "-I", str(KERNEL_DIR),
               '-DROTOR_NATIVE_CONFIG="rotorblade_native_config.h"', "-o", str(out), str(NATIVE_SOURCE),
               str(KERNEL_DIR / "rotor_kernel.c"), "-lm"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"compiling the native FMU library failed ({' '.join(cmd)}):\n{r.stderr}")


def native_documentation_html(guid: str, params) -> str:
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{NATIVE_MODEL} FMU</title></head>
<body>
<h1>{NATIVE_MODEL}: helicopter rotor with {params.n_blades} flexible blades (FMI 2.0 co-simulation, native)</h1>
<p>{html.escape(NATIVE_DESCRIPTION)}.</p>
<p>GUID <code>{guid}</code>. Platform: Linux x86-64 (<code>binaries/linux64</code>); the library is plain C
(the rotor_fmu kernel and its FMI adapter) and needs only libc and libm: no Python.</p>
<ul>
<li>The integrator's settings <code>rtol</code>, <code>atol</code>, <code>max_step</code> and <code>rho_inf</code>
are parameters: settable after fmi2Instantiate and in initialization mode (fmi2Error afterwards and outside
their range); fmi2Reset returns them to the built values.</li>
<li>Every other model parameter is a constant with the value it was built with (fidelity
{html.escape(params.fidelity)}, integrator generalized-alpha); rebuild with <code>python build_fmu.py --native</code>
to change them.</li>
<li>Inputs are held constant over a step (no input derivatives).</li>
<li>A step the model cannot take returns fmi2Discard with the state unchanged; a rejected call fmi2Error.</li>
<li>FMU states: get, set, serialize.</li>
</ul>
</body></html>
"""


def build_native(blades: int = 4, out: Path | str = DEFAULT_NATIVE_OUT, check: bool = True, cc: str | None = None,
                 quiet: bool = False, params=None) -> Path:
    """Build RotorBladeNative.fmu: the kernel + rotorblade_native.c, the model of ``params`` (default:
    the default parameters with ``blades`` blades) baked into resources/model.bin.  Returns its path."""
    from rotor_fmu.fmu import rotorblade_slave as slave
    from rotor_fmu.fmu.native.bake import model_bin
    from rotor_fmu.parameters import RotorParameters
    params = RotorParameters(n_blades=blades) if params is None else params
    params.validate()
    out = Path(out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    table = native_table(params)
    outputs = [v.name for v in table if v.causality == slave.OUTPUT]
    inputs = [v.name for v in table if v.causality == slave.INPUT]
    # at initialisation every output is computed with the inputs set so far (conservatively: all)
    deps = {name: inputs for name in outputs}

    def xml(guid):
        return model_description(params.n_blades, guid, deps, table=table, model=NATIVE_MODEL,
                                 description=NATIVE_DESCRIPTION, capabilities=NATIVE_CAPABILITIES,
                                 log_categories=NATIVE_LOG_CATEGORIES)

    # the GUID identifies the sources, the baked model and the interface
    h = hashlib.sha256()
    for src in (NATIVE_SOURCE, PACKAGE / "fmu" / "fmi2_types.h", KERNEL_DIR / "rotor_kernel.c",
                KERNEL_DIR / "rotor_kernel.h"):
        h.update(src.read_bytes() + b"\0")
    h.update(model_bin(params, "") + b"\0" + xml("{}"))
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"rotor-fmu-native:{h.hexdigest()}")) + "}"
    with tempfile.TemporaryDirectory(prefix="rotorblade_native_build_") as d:
        lib = Path(d) / f"{NATIVE_MODEL}.so"
        compile_native(lib, native_config_header(guid, params.n_blades, table), cc)
        tmp_out = out.with_name(out.name + ".part")
        with zipfile.ZipFile(tmp_out, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", xml(guid))
            z.write(lib, f"binaries/linux64/{NATIVE_MODEL}.so")
            z.writestr("resources/model.bin", model_bin(params, guid))
            z.writestr("documentation/index.html", native_documentation_html(guid, params))
        os.replace(tmp_out, out)
    if check:
        check_fmu(out, quiet=quiet)
    return out


def check_fmu(path: Path, quiet: bool = False) -> None:
    """fmpy validate, then a short simulation in a fresh interpreter outside the repo."""
    from fmpy.validation import validate_fmu
    problems = validate_fmu(str(path))
    if problems:
        raise RuntimeError("fmpy validate found problems:\n" + "\n".join(problems))
    code = ("import sys, fmpy, numpy as np\n"
            "r = fmpy.simulate_fmu(sys.argv[1], stop_time=0.02, output_interval=0.005)\n"
            "ok = all(np.all(np.isfinite(r[n])) for n in r.dtype.names)\n"
            "print('omega(0.02 s) = %.6g rad/s, %d rows' % (r['omega'][-1], len(r)))\n"
            "sys.exit(0 if ok else 3)\n")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONSTARTUP")}
    with tempfile.TemporaryDirectory(prefix="rotorblade_check_") as d:
        r = subprocess.run([sys.executable, "-c", code, str(path)], cwd=d, env=env, capture_output=True,
                           text=True, timeout=600)
    if r.returncode != 0:
        raise RuntimeError(f"short simulation of {path} failed (exit {r.returncode}):\n{r.stdout}{r.stderr}")
    if not quiet:
        print(f"checked: fmpy validate OK; {r.stdout.strip()}", file=sys.stderr)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--blades", type=int, default=None, help="number of blades (fixed in the FMU), default 4")
    ap.add_argument("--out", default=str(DEFAULT_OUT), help="output file, default dist/RotorBlade.fmu")
    ap.add_argument("--no-check", action="store_true", help="skip fmpy validate and the short simulation")
    ap.add_argument("--cc", default=None, help="C compiler (default $CC or cc)")
    ap.add_argument("--build-python", default=None,
                    help="interpreter compiled in as a run-time candidate (default: this Python; '' for none)")
    ap.add_argument("--print-variables", action="store_true",
                    help="print the variable table (markdown, as in docs/fmu.md) and exit")
    ap.add_argument("--native", action="store_true",
                    help="build RotorBladeNative.fmu instead: the compiled kernel without Python, the parameters "
                         "baked in (default --out dist/RotorBladeNative.fmu)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="with --native: a parameter value to bake in instead of its default (repeatable)")
    args = ap.parse_args(argv)
    if args.set and not args.native:
        ap.error("--set is for --native (the Python FMU's parameters are set at run time)")
    if args.native:
        out = DEFAULT_NATIVE_OUT if args.out == str(DEFAULT_OUT) else args.out
        try:
            from rotor_fmu.settings import make_parameters, parse_assignments
            values, inputs = parse_assignments(args.set)
            if inputs:
                raise ValueError(f"--set {', '.join(inputs)}: inputs are set at run time, not baked in")
            if args.blades is not None and values.setdefault("n_blades", args.blades) != args.blades:
                raise ValueError("--blades and --set n_blades disagree")
            values.setdefault("n_blades", 4)
            params = make_parameters(values)
            path = build_native(params.n_blades, out, check=not args.no_check, cc=args.cc, params=params)
        except Exception as e:  # noqa: BLE001
            print(f"build_fmu.py --native: {type(e).__name__}: {e}", file=sys.stderr)
            return 1
        print(path)
        return 0
    if args.blades is None:
        args.blades = 4
    if args.print_variables:
        print(variables_markdown(args.blades), end="")
        return 0
    try:
        path = build(args.blades, args.out, check=not args.no_check, cc=args.cc, build_python=args.build_python)
    except Exception as e:  # noqa: BLE001
        print(f"build_fmu.py: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
