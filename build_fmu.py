#!/usr/bin/env python3
"""Build the RotorBlade FMI 2.0 co-simulation FMU.

    python build_fmu.py [--blades N] [--out dist/RotorBlade.fmu] [--no-check]

1. pythonfmu packs the slave (``rotor_fmu/fmu/rotorblade_slave.py``), the
   ``rotor_fmu`` package and ``rotorblade_config.json`` (blade count; for
   information the building Python, its libpython and site-packages) into
   ``resources/``;
2. the system C compiler builds the FMU's native library
   ``binaries/linux64/RotorBlade.so`` from ``rotor_fmu/fmu/rotorblade_shim.c``;
   it loads libpython (``$ROTOR_FMU_LIBPYTHON``, else the one of the Python
   running this script, compiled in), starts it as that Python
   (``$ROTOR_FMU_PYTHON``, else this ``sys.executable``) and loads pythonfmu's
   stock library, shipped as
   ``binaries/linux64/pythonfmu-export.so``, and forwards the FMI calls to it;
3. modelDescription.xml is completed: UnitDefinitions and a unit on every
   Real, min/max from the parameter ranges, exact start values,
   ModelStructure/InitialUnknowns and the CoSimulation capability flags;
4. unless ``--no-check``: ``fmpy validate`` and a short simulation in a fresh
   Python process (so the FMU's bundled code is what runs).

Prints the path of the FMU.  See docs/fmu.md.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import site
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

ROOT = Path(__file__).resolve().parent
PACKAGE = ROOT / "rotor_fmu"
SLAVE = PACKAGE / "fmu" / "rotorblade_slave.py"
SHIM = PACKAGE / "fmu" / "rotorblade_shim.c"
MODEL = "RotorBlade"
INNER = "pythonfmu-export.so"
DEFAULT_OUT = ROOT / "dist" / f"{MODEL}.fmu"

if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

#: SI base-unit exponents of the units used by the variables
BASE_UNITS = {
    "1": {}, "m": dict(m=1), "s": dict(s=1), "rad": dict(rad=1), "rad/s": dict(rad=1, s=-1),
    "N": dict(kg=1, m=1, s=-2), "N.m": dict(kg=1, m=2, s=-2), "J": dict(kg=1, m=2, s=-2),
    "N.m2": dict(kg=1, m=3, s=-2), "kg/m": dict(kg=1, m=-1), "kg.m": dict(kg=1, m=1),
    "kg.m2": dict(kg=1, m=2), "m/s2": dict(m=1, s=-2), "N.m/rad": dict(kg=1, m=2, s=-2, rad=-1),
    "N.m.s/rad": dict(kg=1, m=2, s=-1, rad=-1),
}
CAPABILITIES = dict(needsExecutionTool="false", canHandleVariableCommunicationStepSize="true",
                    canInterpolateInputs="false", canBeInstantiatedOnlyOncePerProcess="false",
                    canGetAndSetFMUstate="true", canSerializeFMUstate="true",
                    canNotUseMemoryManagementFunctions="true", providesDirectionalDerivative="false")


# ---------------------------------------------------------------------- environment
def find_libpython() -> str:
    """Path of the libpython this interpreter runs on ('' if it has none, i.e. a static build)."""
    try:  # the library actually mapped into this process
        with open("/proc/self/maps", encoding="utf-8") as f:
            for line in f:
                path = line.split()[-1] if "/" in line else ""
                if re.search(r"/libpython3[^/]*\.so", path) and os.path.isfile(path):
                    return os.path.realpath(path)
    except OSError:
        pass
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        if name and (name.endswith(".so") or ".so." in name):
            p = os.path.join(libdir, name)
            if os.path.isfile(p):
                return os.path.realpath(p)
    return ""


def site_packages() -> list:
    """Directories holding this interpreter's packages (numpy, scipy...) for the FMU's sys.path."""
    dirs = []
    try:
        dirs += site.getsitepackages()
    except AttributeError:  # pragma: no cover - old virtualenv
        pass
    if site.ENABLE_USER_SITE:
        dirs.append(site.getusersitepackages())
    for mod in ("numpy", "scipy"):
        try:
            m = __import__(mod)
            dirs.append(str(Path(m.__file__).resolve().parent.parent))
        except ImportError:
            pass
    out = []
    for d in dirs:
        if d and os.path.isdir(d) and d not in out:
            out.append(d)
    return out


def c_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def compile_shim(out: Path, libpython: str, python: str, cc: str | None = None) -> None:
    """cc -shared the FMU's native library with the default libpython path compiled in."""
    cc = cc or os.environ.get("CC") or "cc"
    soname = os.path.basename(libpython) if libpython else ""
    with tempfile.TemporaryDirectory(prefix="rotorblade_shim_") as d:
        cfg = Path(d) / "rotorblade_shim_config.h"
        cfg.write_text(f"#define ROTOR_FMU_DEFAULT_LIBPYTHON {c_string(libpython)}\n"
                       f"#define ROTOR_FMU_DEFAULT_PYTHON {c_string(python)}\n"
                       f"#define ROTOR_FMU_LIBPYTHON_SONAME {c_string(soname)}\n"
                       f"#define ROTOR_FMU_INNER_LIBRARY {c_string(INNER)}\n", encoding="utf-8")
        cmd = [cc, "-shared", "-fPIC", "-O2", "-fvisibility=hidden", "-Wall", "-I", d,
               '-DROTOR_FMU_SHIM_CONFIG="rotorblade_shim_config.h"', "-o", str(out), str(SHIM),
               "-ldl", "-lpthread"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"compiling the FMU library failed ({' '.join(cmd)}):\n{r.stderr}")


# ---------------------------------------------------------------------- modelDescription.xml
def complete_model_description(xml: bytes, n_blades: int) -> bytes:
    """Units, ranges, exact starts, InitialUnknowns, capability flags (pythonfmu writes none of them)."""
    from rotor_fmu.fmu.rotorblade_slave import OUTPUT, variable_table

    table = {v.name: v for v in variable_table(n_blades)}
    root = ET.fromstring(xml)
    root.set("generationTool", f"rotor-fmu build_fmu.py ({root.get('generationTool', 'PythonFMU')})")
    root.set("variableNamingConvention", "structured")
    cs = root.find("CoSimulation")
    for k, v in CAPABILITIES.items():
        cs.set(k, v)
    # UnitDefinitions right after CoSimulation (schema order)
    for old in root.findall("UnitDefinitions"):
        root.remove(old)
    units = sorted({v.unit for v in table.values() if v.type == "Real"})
    unknown = [u for u in units if u not in BASE_UNITS]
    if unknown:
        raise RuntimeError(f"no SI definition for unit(s) {unknown}: add them to BASE_UNITS")
    ud = ET.Element("UnitDefinitions")
    for u in units:
        unit = ET.SubElement(ud, "Unit", name=u)
        ET.SubElement(unit, "BaseUnit", {k: str(e) for k, e in BASE_UNITS[u].items()})
    root.insert(list(root).index(cs) + 1, ud)

    mv = root.find("ModelVariables")
    outputs = []
    names = []
    for i, sv in enumerate(mv.findall("ScalarVariable"), start=1):
        name = sv.get("name")
        names.append(name)
        v = table.get(name)
        if v is None:
            raise RuntimeError(f"variable {name!r} is not in variable_table()")
        if v.description:
            sv.set("description", v.description)
        typ = sv[0]
        if typ.tag != v.type:
            raise RuntimeError(f"{name}: pythonfmu wrote {typ.tag}, the table says {v.type}")
        if v.type == "Real":
            typ.set("unit", v.unit)
        if v.type in ("Real", "Integer"):
            if v.min is not None:
                typ.set("min", repr(float(v.min)) if v.type == "Real" else str(int(v.min)))
            if v.max is not None:
                typ.set("max", repr(float(v.max)) if v.type == "Real" else str(int(v.max)))
        if v.start is not None and "start" in typ.attrib:
            typ.set("start", repr(float(v.start)) if v.type == "Real" else typ.get("start"))
        if v.causality == OUTPUT:
            outputs.append(i)
    if sorted(names) != sorted(table) or len(set(names)) != len(names):
        raise RuntimeError("modelDescription variables differ from variable_table()")

    ms = root.find("ModelStructure")
    for tag in ("Outputs", "Derivatives", "InitialUnknowns"):
        for old in ms.findall(tag):
            ms.remove(old)
    out_el = ET.SubElement(ms, "Outputs")
    init_el = ET.SubElement(ms, "InitialUnknowns")
    for i in outputs:
        ET.SubElement(out_el, "Unknown", index=str(i))
        ET.SubElement(init_el, "Unknown", index=str(i))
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
def stage_package(dest: Path) -> Path:
    """A clean copy of the rotor_fmu package: .py files only."""
    target = dest / "rotor_fmu"
    for src in PACKAGE.rglob("*.py"):
        if "__pycache__" in src.parts:
            continue
        rel = src.relative_to(PACKAGE)
        (target / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, target / rel)
    return target


def build(blades: int = 4, out: Path | str = DEFAULT_OUT, check: bool = True, cc: str | None = None,
          libpython: str | None = None, quiet: bool = False) -> Path:
    """Build the FMU; returns its path.  Raises on any failure (compile, XML, validation, check run)."""
    import pythonfmu
    from pythonfmu import FmuBuilder

    from rotor_fmu.parameters import ParameterError, RotorParameters
    try:  # the FMU's start values must be a valid parameter set
        RotorParameters(n_blades=blades)
    except ParameterError as e:
        raise RuntimeError(f"--blades {blades}: the default parameters are invalid with this blade count "
                           f"({e})") from None
    out = Path(out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    libpython = find_libpython() if libpython is None else libpython
    stock = Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64" / "libpythonfmu-export.so"
    if not stock.is_file():
        raise RuntimeError(f"pythonfmu's linux64 library is missing: {stock}")
    python = sys.executable if libpython == find_libpython() else ""
    config = dict(n_blades=blades, python_version="%d.%d.%d" % sys.version_info[:3], libpython=libpython,
                  python_executable=python, site_packages=site_packages(),
                  pythonfmu_version=pythonfmu.__version__)
    with tempfile.TemporaryDirectory(prefix="rotorblade_build_") as d:
        d = Path(d)
        stage = d / "stage"
        stage.mkdir()
        pkg = stage_package(stage)
        cfg = stage / "rotorblade_config.json"
        cfg.write_text(json.dumps(config, indent=2), encoding="utf-8")
        raw = FmuBuilder.build_FMU(SLAVE, dest=d / f"{MODEL}_raw.fmu", project_files=[pkg, cfg],
                                   needsExecutionTool=False, canHandleVariableCommunicationStepSize=True,
                                   canGetAndSetFMUstate=True, canSerializeFMUstate=True)
        shim = d / f"{MODEL}.so"
        compile_shim(shim, libpython, python, cc)
        tmp_out = out.with_name(out.name + ".part")
        with zipfile.ZipFile(raw) as zin, zipfile.ZipFile(tmp_out, "w", zipfile.ZIP_DEFLATED) as zout:
            for item in zin.infolist():
                name = item.filename
                if name.startswith("binaries/"):
                    # linux64: replaced by the shim below; other platforms: pythonfmu's stock
                    # library would run without the shim's libpython loading and status mapping
                    continue
                data = zin.read(name)
                if name == "modelDescription.xml":
                    data = complete_model_description(data, blades)
                zout.writestr(name, data)
            zout.write(shim, f"binaries/linux64/{MODEL}.so")
            zout.write(stock, f"binaries/linux64/{INNER}")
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
    ap.add_argument("--blades", type=int, default=4, help="number of blades (fixed in the FMU), default 4")
    ap.add_argument("--out", default=str(DEFAULT_OUT), help="output file, default dist/RotorBlade.fmu")
    ap.add_argument("--no-check", action="store_true", help="skip fmpy validate and the short simulation")
    ap.add_argument("--cc", default=None, help="C compiler (default $CC or cc)")
    ap.add_argument("--libpython", default=None,
                    help="libpython the FMU loads by default in a C host (default: this Python's)")
    ap.add_argument("--print-variables", action="store_true",
                    help="print the variable table (markdown, as in docs/fmu.md) and exit")
    args = ap.parse_args(argv)
    if args.print_variables:
        print(variables_markdown(args.blades), end="")
        return 0
    try:
        path = build(args.blades, args.out, check=not args.no_check, cc=args.cc, libpython=args.libpython)
    except Exception as e:  # noqa: BLE001
        print(f"build_fmu.py: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
