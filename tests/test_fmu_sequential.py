"""Different FMUs simulated one after another in one plain fmpy process.

fmpy.simulate_fmu extracts each FMU into a temporary folder and deletes it
afterwards.  All our FMUs share one imported ``models`` package, taken from the
first FMU's folder: later FMUs must neither import from nor read data from
that deleted folder.  Runs in a subprocess without the project on the import
path (as a user's host has it).
"""
import subprocess
import sys
import textwrap
from pathlib import Path


def test_sequential_simulate_fmu_without_project_on_path(built_fmus, tmp_path):
    # every FMU of the build, one after another (alphabetical, so ActuatorBeam comes first)
    order = sorted(built_fmus)
    paths = {n: str(built_fmus[n]) for n in order}
    import fmpy
    site = str(Path(fmpy.__file__).resolve().parent.parent)  # numpy, scipy, fmpy, pythonfmu
    script = textwrap.dedent(f"""
        import sys
        sys.path.append({site!r})  # started with -S: no .pth files, so no editable install of this project
        import fmpy
        paths = {paths!r}
        for name in {order!r}:
            r = fmpy.simulate_fmu(paths[name], stop_time=0.05, step_size=1e-3, output_interval=1e-3)
            assert len(r) > 10, name
            print(name, "ok")
        import models
        print("models from", models.__path__[0])
    """)
    p = subprocess.run([sys.executable, "-S", "-c", script], capture_output=True, text=True, cwd=tmp_path,
                       timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    for name in order:
        assert f"{name} ok" in p.stdout
    # the shared package really came from the first FMU's (since deleted) folder
    assert "resources" in p.stdout.split("models from", 1)[1]
