#!/usr/bin/env python3
"""Build, complete and validate every FMU declared in fmu_src/.

    python build_fmu.py [--only NAME ...] [--out build/fmu] [--list] [--no-validate]
    python build_fmu.py --source path/to/my_controller.py [...] --out DIR

For each FMU of the registry (fmu_src/registry.py) -- or, with ``--source``,
for each given module file outside fmu_src/ (a vendor's FMU, e.g. a copy of
fmu_src/templates/controller_py/vendor_pe_controller.py: one ModelFmu subclass,
whose name becomes the FMU's; any module name that is a valid identifier and
shadows neither the standard library nor what travels in resources/) -- it

1. lets pythonfmu (FmuBuilder.build_FMU) write the FMU from the thin slave
   module, with the project's ``models`` package and the FMU base helpers
   (fmu_src/fmubase.py, fmu_src/registry.py) as project files in resources/,
   and a documentation/ folder stating the run-time requirements;
2. builds the native shim (fmu_src/native/imhyd_shim.c, gcc) and makes it the
   FMU's Linux binary; pythonfmu's library moves beside it
   (binaries/linux64/pythonfmu-export.so) -- see docs/fmu.md;
3. post-processes modelDescription.xml: units on every Real, UnitDefinitions
   for every unit used, full-precision start values, ModelStructure with
   Outputs and InitialUnknowns, fixed generationDateAndTime, a GUID derived
   from the FMU's contents;
4. rewrites the zip with sorted entries, fixed timestamps and permissions:
   building twice gives identical bytes;
5. validates it with fmpy.validation.validate_fmu.

Exit codes: 0 all FMUs built and valid; 1 at least one FMU failed
validation; 2 usage error (bad option, unknown --only name); 3 a build step
failed (pythonfmu, gcc, post-processing).
"""
from __future__ import annotations

import argparse
import hashlib
import io
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

EXIT_OK, EXIT_INVALID, EXIT_USAGE, EXIT_BUILD = 0, 1, 2, 3

#: fixed generationDateAndTime (and zip timestamps): reproducible builds
GENERATION_DATE = "2024-01-01T00:00:00Z"
ZIP_DATE = (1980, 1, 1, 0, 0, 0)
#: namespace for the content-derived GUID
GUID_NAMESPACE = uuid.UUID("6f1c3e0e-5a4b-4d36-9a53-1f7d0b2c9e11")
SHIM_SOURCE = ROOT / "fmu_src" / "native" / "imhyd_shim.c"
INNER_LIB = "pythonfmu-export.so"

# SI base-unit exponents (kg, m, s, A, K, mol, cd, rad) of the units the FMUs may use.
# A unit missing here still gets a <Unit> (without BaseUnit) and a warning.
UNITS: dict[str, dict[str, int] | None] = {
    "1": {},
    "s": {"s": 1},
    "m": {"m": 1},
    "m2": {"m": 2},
    "m3": {"m": 3},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "N/s": {"kg": 1, "m": 1, "s": -3},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "Pa/s": {"kg": 1, "m": -1, "s": -3},
    "m3/s": {"m": 3, "s": -1},
    "W": {"kg": 1, "m": 2, "s": -3},
    "J": {"kg": 1, "m": 2, "s": -2},
    "A": {"A": 1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "Hz": {"s": -1},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "K": {"K": 1},
    "kg/m3": {"kg": 1, "m": -3},
    "m3/(s.Pa)": {"kg": -1, "m": 4, "s": 1},
    # valve conductance K: half-integer exponents, which FMI 2.0 BaseUnit cannot express
    "m3/(s.Pa0.5)": None,
}
_BASE_ORDER = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


class BuildError(RuntimeError):
    pass


class UsageError(KeyError):
    """A bad --only name or --source file (exit 2)."""


#: module names a --source file must not have: they would shadow what travels in the FMU's resources/
RESERVED_MODULES = frozenset({"models", "fmu_src", "pythonfmu", "numpy", "scipy", "numba", "llvmlite"})


def source_entry(path):
    """The registry entry of a module file outside fmu_src/ (``--source``), by the same build path."""
    from fmu_src.registry import entry_from_file

    p = Path(path)
    if p.suffix != ".py" or not p.is_file():
        raise UsageError(f"--source {path}: no such Python file")
    stem = p.stem
    if (not stem.isidentifier() or stem in RESERVED_MODULES or stem in sys.stdlib_module_names
            or (ROOT / "fmu_src" / p.name).exists()):
        raise UsageError(f"--source {path}: module name {stem!r} is not an identifier or would shadow a module "
                         f"the FMU needs (the standard library, {', '.join(sorted(RESERVED_MODULES))}, "
                         f"fmu_src/{p.name}); rename the file")
    try:
        return entry_from_file(p, require_prefix=False)
    except Exception as exc:  # noqa: BLE001 - an import error, no ModelFmu subclass, ...
        raise BuildError(f"{path}: cannot be imported as an FMU module: {type(exc).__name__}: {exc}") from None


# --------------------------------------------------------------------- helpers
def _copy_py_tree(src: Path, dst: Path, include=lambda p: True) -> None:
    """Copy a package: sources and data files, no caches."""
    for f in sorted(src.rglob("*")):
        rel = f.relative_to(src)
        if any(part == "__pycache__" or part.startswith(".") for part in rel.parts):
            continue
        if f.is_dir() or f.suffix in (".pyc", ".pyo") or not include(rel):
            continue
        (dst / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(f, dst / rel)


def build_shim(out: Path) -> Path:
    """Compile the native shim with gcc (deterministic: no debug info, no paths)."""
    cc = os.environ.get("CC", "gcc")
    if shutil.which(cc) is None:
        raise BuildError(f"C compiler {cc!r} not found: the native shim needs gcc (apt-get install gcc)")
    lib = out / "imhyd_shim.so"
    cmd = [cc, "-std=c11", "-O2", "-Wall", "-shared", "-fPIC", "-fvisibility=hidden",
           f"-ffile-prefix-map={SHIM_SOURCE.parent}=.", "-Wl,--build-id=sha1",
           "-o", str(lib), str(SHIM_SOURCE), "-ldl", "-lpthread"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise BuildError(f"gcc failed ({' '.join(cmd)}):\n{res.stderr}")
    return lib


def native_cfg() -> str:
    """resources/imhyd_native.cfg: which Python a native host must load."""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    soname = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY") or ""
    libpython = str(Path(libdir) / soname) if libdir and soname else ""
    if not libpython or not Path(libpython).exists() or not soname.endswith((".so", ".so.1.0")) and ".so" not in soname:
        print(f"warning: no shared libpython found ({libpython!r}): native hosts will need IMHYD_LIBPYTHON",
              file=sys.stderr)
    return (f"# written by build_fmu.py: the Python a native (non-Python) host loads\n"
            f"python_executable={sys.executable}\n"
            f"libpython={libpython}\n")


def _numba_version() -> str:
    try:
        import numba
    except ImportError:
        return "none: not installed where this FMU was built"
    return numba.__version__


def documentation(entry, cfg: str) -> dict[str, str]:
    import numpy
    import scipy
    import pythonfmu

    lines = []
    for v in entry.cls.variables:
        lines.append(f"<tr><td>{v.name}</td><td>{v.causality}</td><td>{v.variability}</td>"
                     f"<td>{'' if v.start is None else v.start}</td><td>{v.unit or ''}</td>"
                     f"<td>{v.description}</td></tr>")
    desc = getattr(entry.cls, "description", "") or ""
    req = (f"Run-time requirements of {entry.name}.fmu\n"
           f"=====================================\n\n"
           f"This FMU is a Python co-simulation slave (pythonfmu {pythonfmu.__version__}).\n"
           f"Everything of the project travels inside it: resources/ holds the slave module\n"
           f"({entry.module}.py), the 'models' package, the FMU base helpers (fmu_src/) and\n"
           f"pythonfmu's Python part.  Only these come from the host's Python:\n\n"
           f"  * CPython {sys.version_info.major}.{sys.version_info.minor} as a shared library (libpython)\n"
           f"  * numpy (built with {numpy.__version__})\n"
           f"  * scipy (built with {scipy.__version__})\n"
           f"  * numba (built with {_numba_version()}; optional: without it the physics runs as plain\n"
           f"    Python, about 40x slower; compiled code is cached in IMHYD_CACHE_DIR, default\n"
           f"    ~/.cache/imhyd, so that only the first process after a change compiles)\n\n"
           f"Python hosts (fmpy, ...) use their own interpreter: it must have numpy and scipy.\n"
           f"Native hosts (ecos, OMSimulator, Simulink, Dymola): binaries/linux64/{entry.name}.so is\n"
           f"the project's shim; it loads libpython and starts the Python named in\n"
           f"resources/imhyd_native.cfg (the Python that built the FMU):\n\n"
           + "".join("    " + ln + "\n" for ln in cfg.strip().splitlines()) +
           f"\nOverride with the environment variables IMHYD_PYTHON (python executable; a venv's\n"
           f"bin/python selects that venv's site-packages) and IMHYD_LIBPYTHON (libpython path).\n"
           f"No LD_PRELOAD is needed.  Windows: the pythonfmu DLL is shipped unchanged (no shim).\n")
    html = (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{entry.name}</title></head><body>\n"
            f"<h1>{entry.name}</h1>\n<p>{desc}</p>\n"
            f"<h2>Variables</h2>\n<table border=\"1\"><tr><th>name</th><th>causality</th><th>variability</th>"
            f"<th>start</th><th>unit</th><th>description</th></tr>\n" + "\n".join(lines) + "\n</table>\n"
            f"<h2>Requirements</h2>\n<pre>{req}</pre>\n</body></html>\n")
    return {"index.html": html, "requirements.txt": req}


def slave_stub(entry) -> str:
    """The module pythonfmu's binary loads (resources/<module>.py, named in slavemodule.txt).

    pythonfmu 0.7's fmi2Instantiate (findClass in PySlaveInstance.cpp) imports this
    module and then executes its source *again* at every instantiation, with the
    module's dict as globals and a fresh dict as locals.  Each time it leaks the
    MRO list of every class the execution binds (so every re-created class object,
    with its methods, stays alive: ~14 kB per instantiation for a real FMU module)
    and it drops one reference to the module dict that it never owned (a borrowed
    reference from PyModule_GetDict): after enough instantiations the dict is freed
    while still in use (a heap corruption; the abort seen at exit after 1000 cycles may also
    have been pythonfmu's exit-time double release, fixed in the shim: docs/fmu.md).
    This stub makes the re-execution cheap and balanced: the first execution (the
    import) imports the real slave class from <module>_impl.py; every later one only
    re-binds that same class (nothing new is created) and stores one extra reference
    to the module dict, which pays back the reference pythonfmu will drop.
    """
    cls = entry.cls.__name__
    return (
        f'"""{entry.name} FMU entry module (generated by build_fmu.py; see slave_stub there)."""\n'
        f'if "{cls}" not in globals():\n'
        f'    from {entry.module}_impl import {cls}\n'
        f'    _IMHYD_DICT_REFS = []\n'
        f'else:\n'
        f'    # re-executed by pythonfmu\'s fmi2Instantiate: locals() is a fresh dict\n'
        f'    {cls} = globals()["{cls}"]\n'
        f'    globals()["_IMHYD_DICT_REFS"].append(globals())\n'
    )


def _fmt_real(value) -> str:
    v = float(value)
    if v != v or v in (float("inf"), float("-inf")):  # xs:double spells them NaN, INF, -INF
        return "NaN" if v != v else ("INF" if v > 0 else "-INF")
    return repr(v)


def postprocess_model_description(xml: bytes, entry) -> tuple[ET.Element, list[str]]:
    """Complete pythonfmu's modelDescription.xml; returns the root and the units used."""
    root = ET.fromstring(xml)
    decl = {v.name: v for v in entry.cls.variables}
    root.set("generationDateAndTime", GENERATION_DATE)
    root.set("generationTool", f"{root.get('generationTool', 'PythonFMU')} + imhydraulics build_fmu.py")
    root.set("guid", "{00000000-0000-0000-0000-000000000000}")
    mv = root.find("ModelVariables")
    units: list[str] = []
    outputs, initial_unknowns = [], []
    for index, sv in enumerate(mv.findall("ScalarVariable"), start=1):
        name = sv.get("name")
        var = decl.get(name)
        if var is None:
            raise BuildError(f"{entry.name}: variable {name!r} in modelDescription.xml is not declared")
        real = sv.find("Real")
        if real is not None:
            if var.unit:
                # attribute order: unit before start, as in the standard's examples
                start = real.attrib.pop("start", None)
                real.set("unit", var.unit)
                if start is not None:
                    real.set("start", start)
                if var.unit not in units:
                    units.append(var.unit)
            if real.get("start") is not None:
                real.set("start", _fmt_real(var.start if var.start is not None else real.get("start")))
        causality = sv.get("causality", "local")
        if causality == "output":
            outputs.append(index)
            initial = sv.get("initial")
            if initial is None:
                # FMI 2.0 default for output continuous/discrete is "calculated"
                initial = "exact" if sv.find("./*[@start]") is not None else "calculated"
                if initial == "exact":
                    sv.set("initial", "exact")
            if initial in ("approx", "calculated"):
                initial_unknowns.append(index)
        elif causality == "calculatedParameter":
            initial_unknowns.append(index)

    # UnitDefinitions go right after the CoSimulation element (schema order)
    for old in root.findall("UnitDefinitions"):
        root.remove(old)
    if units:
        ud = ET.Element("UnitDefinitions")
        for u in sorted(units):
            ue = ET.SubElement(ud, "Unit", {"name": u})
            exps = UNITS.get(u, KeyError)
            if exps is KeyError:
                print(f"warning: {entry.name}: unit {u!r} has no SI base-unit table entry; "
                      f"declared without BaseUnit", file=sys.stderr)
            elif exps:
                ET.SubElement(ue, "BaseUnit", {k: str(exps[k]) for k in _BASE_ORDER if k in exps})
        pos = list(root).index(root.find("CoSimulation")) + 1
        root.insert(pos, ud)

    ms = root.find("ModelStructure")
    if ms is not None:
        root.remove(ms)
    ms = ET.SubElement(root, "ModelStructure")
    if outputs:
        out_el = ET.SubElement(ms, "Outputs")
        for i in outputs:
            ET.SubElement(out_el, "Unknown", {"index": str(i)})
    if initial_unknowns:
        iu = ET.SubElement(ms, "InitialUnknowns")
        for i in initial_unknowns:
            ET.SubElement(iu, "Unknown", {"index": str(i)})
    return root, units


def _xml_bytes(root: ET.Element) -> bytes:
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def write_reproducible_zip(path: Path, files: dict[str, bytes]) -> None:
    """modelDescription.xml first, then sorted paths; fixed dates and modes."""
    names = sorted(files, key=lambda n: (n != "modelDescription.xml", n))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name in names:
            zi = zipfile.ZipInfo(name, date_time=ZIP_DATE)
            zi.compress_type = zipfile.ZIP_DEFLATED
            zi.create_system = 3
            mode = 0o755 if name.endswith((".so", ".dll", ".dylib")) else 0o644
            zi.external_attr = (0o100000 | mode) << 16
            zf.writestr(zi, files[name], compresslevel=9)
    tmp = path.with_suffix(".fmu.tmp")
    tmp.write_bytes(buf.getvalue())
    os.replace(tmp, path)


def build_one(entry, out_dir: Path, shim: Path, cfg: str, work: Path) -> Path:
    from pythonfmu.builder import FmuBuilder

    stage = work / entry.name
    src = stage / "src"
    src.mkdir(parents=True)
    script = src / f"{entry.module}.py"
    impl = src / f"{entry.module}_impl.py"
    shutil.copyfile(entry.path, impl)
    script.write_text(slave_stub(entry))
    _copy_py_tree(ROOT / "models", src / "models")
    # the FMU base helpers only -- not the other FMUs' modules, not native sources
    _copy_py_tree(ROOT / "fmu_src", src / "fmu_src",
                  include=lambda rel: len(rel.parts) == 1 and rel.suffix == ".py"
                  and not rel.name.startswith("imhyd_"))
    (src / "imhyd_native.cfg").write_text(cfg)
    doc = stage / "documentation"
    doc.mkdir()
    for name, text in documentation(entry, cfg).items():
        (doc / name).write_text(text)

    # pythonfmu puts the staging folder on sys.path and imports the slave module from
    # it: undo both, so that this process keeps using the project's own packages.
    saved_path = list(sys.path)
    try:
        raw = FmuBuilder.build_FMU(script, dest=stage / "raw",
                                   project_files=[impl, src / "models", src / "fmu_src",
                                                  src / "imhyd_native.cfg"],
                                   documentation_folder=doc,
                                   canGetAndSetFMUstate=True, canSerializeFMUstate=True)
    finally:
        sys.path[:] = saved_path
        sys.modules.pop(entry.module, None)
        sys.modules.pop(f"{entry.module}_impl", None)
    with zipfile.ZipFile(raw) as zf:
        files = {i.filename: zf.read(i) for i in zf.infolist() if not i.is_dir()}

    ident = entry.name
    so = f"binaries/linux64/{ident}.so"
    if so not in files:
        raise BuildError(f"{entry.name}: pythonfmu wrote no {so}")
    files[f"binaries/linux64/{INNER_LIB}"] = files.pop(so)
    files[so] = shim.read_bytes()

    root, _ = postprocess_model_description(files.pop("modelDescription.xml"), entry)
    # GUID: hash of every file of the FMU and of the modelDescription with a zero GUID
    h = hashlib.sha256()
    h.update(_xml_bytes(root))
    for name in sorted(files):
        h.update(name.encode() + b"\0" + hashlib.sha256(files[name]).digest())
    root.set("guid", "{" + str(uuid.uuid5(GUID_NAMESPACE, h.hexdigest())) + "}")
    files["modelDescription.xml"] = _xml_bytes(root)

    out_dir.mkdir(parents=True, exist_ok=True)
    dest = out_dir / f"{ident}.fmu"
    write_reproducible_zip(dest, files)
    return dest


def validate(path: Path) -> list[str]:
    from fmpy.validation import validate_fmu
    return list(validate_fmu(str(path)))


def build(names=None, out: Path = ROOT / "build" / "fmu", do_validate: bool = True, quiet: bool = False,
          extra=(), sources=()):
    """Build (and validate) the FMUs; returns {name: (path, problems)}.

    names: FMU names of the registry to build (None: all, unless ``sources`` are
    given); extra: module files outside fmu_src/ to build as well (test fixture
    FMUs, ``imhyd_`` names); sources: module files of any name (``--source``,
    :func:`source_entry`).  Raises BuildError (a build step failed) or KeyError
    (unknown name, bad source file).
    """
    from fmu_src.registry import discover, entry_from_file

    entries = discover() if names or not sources else []
    if names:
        known = {e.name: e for e in entries}
        unknown = [n for n in names if n not in known]
        if unknown:
            raise KeyError(f"unknown FMU(s) {unknown}; known: {sorted(known)}")
        entries = [known[n] for n in names]
    entries = list(entries) + [entry_from_file(p) for p in extra] + [source_entry(p) for p in sources]
    out = Path(out)
    results = {}
    with tempfile.TemporaryDirectory(prefix="imhyd_fmu_") as tmp:
        work = Path(tmp)
        shim = build_shim(work)
        cfg = native_cfg()
        for e in entries:
            try:
                path = build_one(e, out, shim, cfg, work)
            except BuildError:
                raise
            except Exception as exc:
                raise BuildError(f"{e.name}: {type(exc).__name__}: {exc}") from exc
            problems = validate(path) if do_validate else []
            results[e.name] = (path, problems)
            if not quiet:
                status = "ok" if not problems else f"{len(problems)} problem(s)"
                print(f"{e.name:24s} {path}  {status}")
                for p in problems:
                    print(f"    {p}")
    # the FMUs' physics kernels into the on-disk cache: the first simulation does not compile
    from models import compiled

    secs = compiled.warm()
    if not quiet:
        print(f"physics kernels: {compiled.backend()}, ready in {secs:.1f} s (cache {compiled.cache_dir()})")
    return results


_CACHE: dict = {}


def build_cached(names=None, extra=()) -> dict:
    """build() once per process into a temporary folder (for test sessions)."""
    key = (tuple(names or ()), tuple(str(p) for p in extra))
    if key not in _CACHE:
        out = Path(tempfile.mkdtemp(prefix="imhyd_fmus_"))
        import atexit

        atexit.register(shutil.rmtree, out, True)  # no FMU folders left in /tmp per session
        _CACHE[key] = build(names, out, quiet=True, extra=extra)
    return _CACHE[key]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="exit codes: 0 ok, 1 validation failed, 2 usage error, 3 build failed")
    ap.add_argument("--only", nargs="+", metavar="NAME", help="build only these FMUs")
    ap.add_argument("--out", default=str(ROOT / "build" / "fmu"), help="output folder (default build/fmu)")
    ap.add_argument("--list", action="store_true", help="list the registered FMUs and exit")
    ap.add_argument("--no-validate", action="store_true", help="skip the fmpy validation")
    ap.add_argument("--source", nargs="+", metavar="FILE.py",
                    help="build the FMUs of these module files (anywhere, e.g. a vendor's controller) "
                         "instead of the registry's; give --out")
    args = ap.parse_args(argv)
    if args.list:
        from fmu_src.registry import discover
        for e in discover():
            print(f"{e.name:24s} {e.path.relative_to(ROOT)}")
        return EXIT_OK
    try:
        results = build(args.only, Path(args.out), not args.no_validate, sources=args.source or ())
    except KeyError as exc:
        print(f"error: {exc.args[0]}", file=sys.stderr)
        return EXIT_USAGE
    except BuildError as exc:
        print(f"build failed: {exc}", file=sys.stderr)
        return EXIT_BUILD
    bad = [n for n, (_, problems) in results.items() if problems]
    if bad:
        print(f"validation failed: {', '.join(bad)}", file=sys.stderr)
        return EXIT_INVALID
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
