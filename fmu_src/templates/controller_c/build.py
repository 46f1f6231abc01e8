#!/usr/bin/env python3
"""Build the C controller FMU of this folder: compile controller.c, zip it with modelDescription.xml.

    python build.py [--out DIR] [-D NAME[=VALUE] ...]

writes DIR/<modelIdentifier>.fmu (default DIR: this folder) with
modelDescription.xml and binaries/linux64/<modelIdentifier>.so.  Needs gcc and
fmpy (the FMI 2.0 headers come from fmpy's c-code folder); the same build by
hand is in README.md.  ``build()`` is what tests/cfmu uses for its variants.
"""
from __future__ import annotations

import argparse
import io
import os
import shutil
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "controller.c"
MODEL_DESCRIPTION = HERE / "modelDescription.xml"
ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def fmi_headers() -> Path:
    """fmpy's copy of the FMI headers (fmi2Functions.h, ...)."""
    import fmpy

    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise RuntimeError(f"no fmi2Functions.h in {d} (an fmpy without its c-code folder)")
    return d


def model_identifier(xml: bytes) -> str:
    cs = ET.fromstring(xml).find("CoSimulation")
    if cs is None or not cs.get("modelIdentifier"):
        raise RuntimeError("modelDescription.xml has no <CoSimulation modelIdentifier=...>")
    return cs.get("modelIdentifier")


def compile_library(out: Path, defines=(), source: Path = SOURCE) -> Path:
    """gcc -shared -fPIC: the FMU's binary."""
    cc = os.environ.get("CC", "gcc")
    if shutil.which(cc) is None:
        raise RuntimeError(f"C compiler {cc!r} not found (apt-get install gcc)")
    cmd = [cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-shared", "-fPIC", f"-I{fmi_headers()}"]
    cmd += [f"-D{d}" for d in defines]
    cmd += ["-o", str(out), str(source), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"gcc failed ({' '.join(cmd)}):\n{res.stderr}")
    return out


def build(out_dir, *, model_description: bytes | None = None, defines=(), platform: str = "linux64",
          name: str | None = None, source: Path = SOURCE) -> Path:
    """Compile and zip the FMU; returns its path ``out_dir/<name or modelIdentifier>.fmu``.

    ``model_description``: the XML (default this folder's modelDescription.xml);
    ``defines``: C preprocessor definitions ("CTRL_PS_BAR", "CTRL_CRASH_AT=0.5");
    ``platform``: the binaries/ folder ("linux64"; "x86_64-linux" for an FMI 3.0 layout).
    """
    xml = MODEL_DESCRIPTION.read_bytes() if model_description is None else model_description
    ident = model_identifier(xml)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="imhyd-cfmu-") as tmp:
        lib = compile_library(Path(tmp) / f"{ident}.so", defines, source)
        files = {"modelDescription.xml": xml, f"binaries/{platform}/{ident}.so": lib.read_bytes()}
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for fname, data in files.items():
            zi = zipfile.ZipInfo(fname, date_time=ZIP_DATE)
            zi.compress_type = zipfile.ZIP_DEFLATED
            zi.external_attr = (0o100755 if fname.endswith(".so") else 0o100644) << 16
            zf.writestr(zi, data)
    dest = out_dir / f"{name or ident}.fmu"
    dest.write_bytes(buf.getvalue())
    return dest


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(HERE), help="output folder (default: this folder)")
    ap.add_argument("-D", dest="defines", action="append", default=[], metavar="NAME[=VALUE]",
                    help="C preprocessor definition (repeatable)")
    args = ap.parse_args(argv)
    try:
        path = build(args.out, defines=args.defines)
    except RuntimeError as exc:
        print(f"build failed: {exc}", file=sys.stderr)
        return 3
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
