"""C controller FMUs for the tests: the template of fmu_src/templates/controller_c in variants.

    from cfmu import build_c_controller
    fmu = build_c_controller(tmp_path, "bar")          # -> tmp_path/ControllerC_bar.fmu

One C source and one modelDescription.xml (the template folder's: vendors copy
them); a variant is C preprocessor definitions plus a change of the
modelDescription, built with the template's own build.py (gcc -shared -fPIC,
FMI 2.0 headers from fmpy's c-code folder):

================ ==================================================================
variant          what
================ ==================================================================
ok               the template as shipped: contract v2, no ``machine`` parameter
segfault         a NULL write inside fmi2DoStep at t >= ``at`` (kills the process)
hang             an endless loop inside fmi2DoStep at t >= ``at``
bar              p_s_cmd declared in bar (a UnitDefinitions entry with factor 1e5) and
                 computed in bar
fmi3             an FMI 3.0 modelDescription (binary under binaries/x86_64-linux)
v1               an old interface without p_r_cmd and without fault (variables gone from
                 the modelDescription, their value references refused by the binary)
no_sample_time   no sample_time parameter (fixed 10 ms period compiled in)
================ ==================================================================

Never run "segfault" or "hang" inside the pytest process: only in a child
process (process-isolation tests).
"""
from __future__ import annotations

import importlib.util
import xml.etree.ElementTree as ET
from pathlib import Path

TEMPLATE = Path(__file__).resolve().parents[2] / "fmu_src" / "templates" / "controller_c"

VARIANTS = ("ok", "segfault", "hang", "bar", "fmi3", "v1", "no_sample_time")

_spec = importlib.util.spec_from_file_location("_imhyd_controller_c_build", TEMPLATE / "build.py")
template_build = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(template_build)


def _variables(root: ET.Element) -> ET.Element:
    return root.find("ModelVariables")


def _remove(root: ET.Element, *names: str) -> None:
    mv = _variables(root)
    for sv in list(mv):
        if sv.get("name") in names:
            mv.remove(sv)


def _renumber_structure(root: ET.Element) -> None:
    """ModelStructure from the variables (FMI 2.0 refers to them by 1-based position)."""
    outputs = [str(i) for i, sv in enumerate(_variables(root), start=1) if sv.get("causality") == "output"]
    ms = root.find("ModelStructure")
    for child in list(ms):
        ms.remove(child)
    for tag in ("Outputs", "InitialUnknowns"):
        el = ET.SubElement(ms, tag)
        for i in outputs:
            ET.SubElement(el, "Unknown", {"index": i})


def _as_fmi3(root: ET.Element) -> ET.Element:
    """The same interface as an FMI 3.0 modelDescription (Float64/Int32, one independent variable)."""
    new = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": root.get("modelName"), "instantiationToken": root.get("guid"),
        "description": root.get("description", ""), "variableNamingConvention": "structured"})
    ident = root.find("CoSimulation").get("modelIdentifier")
    ET.SubElement(new, "CoSimulation", {"modelIdentifier": ident, "canHandleVariableCommunicationStepSize": "true"})
    new.append(root.find("UnitDefinitions"))
    mv = ET.SubElement(new, "ModelVariables")
    ET.SubElement(mv, "Float64", {"name": "time", "valueReference": "1000", "causality": "independent",
                                  "variability": "continuous"})
    outputs = []
    for sv in _variables(root):
        typ = sv[0]
        attrs = {k: sv.get(k) for k in ("name", "causality", "variability", "description") if sv.get(k)}
        vr = int(sv.get("valueReference"))
        if typ.tag == "Integer":
            tag, vr = "Int32", 100 + vr  # FMI 3.0: one value-reference space for every type
        else:
            tag = "Float64"
            attrs.update({k: typ.get(k) for k in ("unit", "start") if typ.get(k) is not None})
        attrs["valueReference"] = str(vr)
        ET.SubElement(mv, tag, attrs)
        if sv.get("causality") == "output":
            outputs.append(str(vr))
    ms = ET.SubElement(new, "ModelStructure")
    for vr in outputs:
        ET.SubElement(ms, "Output", {"valueReference": vr})
    for vr in outputs:
        ET.SubElement(ms, "InitialUnknown", {"valueReference": vr})
    return new


def model_description(variant: str = "ok") -> bytes:
    """The modelDescription.xml of a variant."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; known: {VARIANTS}")
    root = ET.fromstring((TEMPLATE / "modelDescription.xml").read_bytes())
    if variant == "bar":
        for sv in _variables(root):
            if sv.get("name") == "p_s_cmd":
                sv.find("Real").set("unit", "bar")
        unit = ET.SubElement(root.find("UnitDefinitions"), "Unit", {"name": "bar"})
        ET.SubElement(unit, "BaseUnit", {"kg": "1", "m": "-1", "s": "-2", "factor": "100000"})
    elif variant == "v1":
        _remove(root, "p_r_cmd", "fault")
    elif variant == "no_sample_time":
        _remove(root, "sample_time")
    _renumber_structure(root)
    if variant == "fmi3":
        root = _as_fmi3(root)
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def defines(variant: str, at: float) -> list[str]:
    return {
        "segfault": [f"CTRL_CRASH_AT={float(at)!r}"],
        "hang": [f"CTRL_HANG_AT={float(at)!r}"],
        "bar": ["CTRL_PS_BAR"],
        "v1": ["CTRL_NO_V2"],
        "no_sample_time": ["CTRL_NO_SAMPLE_TIME"],
    }.get(variant, [])


def build_c_controller(tmp_path, variant: str = "ok", *, at: float = 0.5) -> Path:
    """Build the C controller FMU ``variant`` into ``tmp_path``; returns ``tmp_path/ControllerC_<variant>.fmu``.

    ``at``: the time [s] from which the "segfault" / "hang" variants fail inside fmi2DoStep.
    """
    xml = model_description(variant)
    return template_build.build(Path(tmp_path), model_description=xml, defines=defines(variant, at),
                                platform="x86_64-linux" if variant == "fmi3" else "linux64",
                                name=f"ControllerC_{variant}")
