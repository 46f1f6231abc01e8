"""The main job of `make demo`: build the FMUs if needed, then compare two controller FMUs.

Runs the chapter 9 backhoe crowd stroke in the air twice through the fmpy
master -- controller 1 (all PE) and controller 4 (PLSRE CVM) -- prints their
stroke time and energy and writes both runs and the comparison under
results/demo/.  Exit code 0 on success, 1 if a run failed.
"""
from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main(argv: list[str] | None = None) -> int:
    from cosim.cli import main as cli_main
    from cosim.scenarios import CONTROLLER_FMUS, DEFAULT_FMU_DIR

    needed = ["DutyCycle", "Actuator", "RigidMass", CONTROLLER_FMUS["ch9_1"], CONTROLLER_FMUS["ch9_4"]]
    missing = [n for n in needed if not (DEFAULT_FMU_DIR / f"{n}.fmu").is_file()]
    if missing:
        import build_fmu

        print(f"building FMUs into {DEFAULT_FMU_DIR} ...")
        rc = build_fmu.main(["--out", str(DEFAULT_FMU_DIR)])
        if rc:
            return rc
    out = ROOT / "results" / "demo"
    for kind in ("ch9_1", "ch9_4"):
        rc = cli_main(["run", "crowd_air", "--controller", kind, "--out", str(out / kind)])
        if rc:
            return rc
    # the comparison a CI job would run: controller 4 must not cost more energy than controller 1
    rc = cli_main(["compare", "crowd_air", "--controller", "ch9_1", "--controller", "ch9_4",
                   "--max-stroke-time-increase", "0.10", "--out", str(out / "compare")])
    print("demo finished: see results/demo/ (overview.png per run; compare/report.html, summary.md, junit.xml)")
    return rc


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    raise SystemExit(main(sys.argv[1:]))
