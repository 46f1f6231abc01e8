"""SSP 1.0 system structure files (``SystemStructure.ssd``) for :class:`cosim.system.System`.

Only the subset the project needs is written and read: components with an FMU
source and inline parameter values (``ssd:ParameterBindings`` with an inline
``ssv:ParameterSet``), connectors, connections and the default experiment.
That subset is what native SSP engines such as ``ecos`` import.

Initial value bindings (``System.init_bindings``, output -> parameter) are
written as ordinary ``ssd:Connection`` elements into a connector of kind
``parameter``, each with an ``ssc:Annotation`` of type
:data:`INIT_BINDING_ANNOTATION`.  A connection into a parameter connector is
SSP's own way of giving a parameter its value during initialization, so a tool
that ignores the annotation still reads the intent; on reading, a connection
with the annotation or into a ``parameter`` connector becomes an init binding.
"""
from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from cosim.system.model import Component, Connection, System, SystemDescriptionError

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
#: annotation type marking a connection as an initial value binding (System.init_bindings)
INIT_BINDING_ANNOTATION = "org.imhydraulics.initialization"

for _p, _u in NS.items():
    ET.register_namespace(_p, _u)


#: every component's inline parameter values belong to one named set, so that a
#: native engine applies them all at once (ecos: ``--parameterSet initialValues``)
PARAMETER_SET = "initialValues"


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _typed(parent: ET.Element, value) -> None:
    if isinstance(value, bool):
        ET.SubElement(parent, _q("ssv", "Boolean"), value="true" if value else "false")
    elif isinstance(value, int):
        ET.SubElement(parent, _q("ssv", "Integer"), value=str(value))
    elif isinstance(value, float):
        ET.SubElement(parent, _q("ssv", "Real"), value=repr(float(value)))
    else:
        ET.SubElement(parent, _q("ssv", "String"), value=str(value))


def to_xml(system: System, fmu_sources: dict[str, str] | None = None) -> bytes:
    """SSD document for ``system``; ``fmu_sources`` maps component -> source URI."""
    root = ET.Element(_q("ssd", "SystemStructureDescription"), version="1.0", name=system.name)
    sys_el = ET.SubElement(root, _q("ssd", "System"), name=system.name)
    elements = ET.SubElement(sys_el, _q("ssd", "Elements"))
    by_comp_conn: dict[str, dict[str, str]] = {}
    for c in system.connections:
        by_comp_conn.setdefault(c.src_component, {})[c.src_variable] = "output"
        by_comp_conn.setdefault(c.dst_component, {})[c.dst_variable] = "input"
    for b in system.init_bindings:
        by_comp_conn.setdefault(b.src_component, {}).setdefault(b.src_variable, "output")
        by_comp_conn.setdefault(b.dst_component, {})[b.dst_variable] = "parameter"
    for comp in system.components:
        src = (fmu_sources or {}).get(comp.name, comp.fmu.as_posix())
        el = ET.SubElement(elements, _q("ssd", "Component"), name=comp.name, source=src,
                           type="application/x-fmu-sharedlibrary")
        conns = by_comp_conn.get(comp.name, {})
        if conns:
            cs = ET.SubElement(el, _q("ssd", "Connectors"))
            for var, kind in sorted(conns.items()):
                ET.SubElement(cs, _q("ssd", "Connector"), name=var, kind=kind)
        if comp.parameters:
            pb = ET.SubElement(ET.SubElement(el, _q("ssd", "ParameterBindings")), _q("ssd", "ParameterBinding"))
            pv = ET.SubElement(pb, _q("ssd", "ParameterValues"))
            ps = ET.SubElement(pv, _q("ssv", "ParameterSet"), version="1.0", name=PARAMETER_SET)
            params = ET.SubElement(ps, _q("ssv", "Parameters"))
            for k, v in comp.parameters.items():
                _typed(ET.SubElement(params, _q("ssv", "Parameter"), name=k), v)
    conns_el = ET.SubElement(sys_el, _q("ssd", "Connections"))
    for c in system.connections:
        ET.SubElement(conns_el, _q("ssd", "Connection"), startElement=c.src_component,
                      startConnector=c.src_variable, endElement=c.dst_component,
                      endConnector=c.dst_variable)
    for b in system.init_bindings:
        el = ET.SubElement(conns_el, _q("ssd", "Connection"), startElement=b.src_component,
                           startConnector=b.src_variable, endElement=b.dst_component,
                           endConnector=b.dst_variable)
        ET.SubElement(ET.SubElement(el, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                      type=INIT_BINDING_ANNOTATION)
    ann = ET.SubElement(root, _q("ssd", "DefaultExperiment"), startTime="0.0", stopTime=repr(system.stop_time))
    ET.SubElement(ET.SubElement(ann, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                  type="org.imhydraulics.master").set("stepSize", repr(system.step_size))
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _parse_value(el: ET.Element):
    for tag, conv in (("Real", float), ("Integer", int), ("String", str)):
        t = el.find(f"ssv:{tag}", NS)
        if t is not None:
            return conv(t.get("value"))
    t = el.find("ssv:Boolean", NS)
    if t is not None:
        return t.get("value") in ("true", "1")
    raise SystemDescriptionError(f"parameter {el.get('name')!r} has no supported value type")


def from_xml(data: bytes, base: Path | None = None) -> System:
    root = ET.fromstring(data)
    sys_el = root.find("ssd:System", NS)
    if sys_el is None:
        raise SystemDescriptionError("SSD has no ssd:System")
    comps = []
    kinds: dict[tuple[str, str], str] = {}
    for el in sys_el.iterfind("ssd:Elements/ssd:Component", NS):
        for cn in el.iterfind("ssd:Connectors/ssd:Connector", NS):
            kinds[(el.get("name"), cn.get("name"))] = cn.get("kind", "")
        params = {}
        for p in el.iterfind(".//ssv:Parameter", NS):
            params[p.get("name")] = _parse_value(p)
        src = Path(el.get("source"))
        if base is not None and not src.is_absolute():
            src = base / src
        comps.append(Component(el.get("name"), src, params))
    conns, bindings = [], []
    for c in sys_el.iterfind("ssd:Connections/ssd:Connection", NS):
        con = Connection(f"{c.get('startElement')}.{c.get('startConnector')}",
                         f"{c.get('endElement')}.{c.get('endConnector')}")
        marked = any(a.get("type") == INIT_BINDING_ANNOTATION for a in c.iterfind(".//ssc:Annotation", NS))
        if marked or kinds.get((c.get("endElement"), c.get("endConnector"))) == "parameter":
            bindings.append(con)
        else:
            conns.append(con)
    stop, step = 1.0, 1e-3
    de = root.find("ssd:DefaultExperiment", NS)
    if de is not None:
        stop = float(de.get("stopTime", stop))
        for a in de.iterfind(".//ssc:Annotation", NS):
            if a.get("stepSize"):
                step = float(a.get("stepSize"))
    return System(root.get("name", "system"), tuple(comps), tuple(conns), step, stop, tuple(bindings))


def write_ssd(system: System, path: Path | str) -> Path:
    """Write ``SystemStructure.ssd`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".ssd-")
    with os.fdopen(fd, "wb") as fh:
        fh.write(to_xml(system))
    os.replace(tmp, path)
    return path


def read_ssd(path: Path | str) -> System:
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SystemDescriptionError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    try:
        return from_xml(data, base=path.parent)
    except ET.ParseError as exc:
        raise SystemDescriptionError(f"{path}: not well-formed XML ({exc})") from None


def read_ssp(path: Path | str, dest: Path | str) -> System:
    """Unpack an ``.ssp`` archive into ``dest`` and read its ``SystemStructure.ssd``
    (component sources relative to the archive root).  Entries with absolute paths,
    ``..`` or links are refused."""
    path, dest = Path(path), Path(dest)
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise SystemDescriptionError(f"{path}: not a readable SSP (zip archive): {exc}") from None
    with zf:
        for info in zf.infolist():
            name = info.filename
            parts = Path(name).parts
            if name.startswith(("/", "\\")) or ".." in parts or (info.external_attr >> 16) & 0o170000 == 0o120000:
                raise SystemDescriptionError(f"{path}: refusing archive entry {name!r} (absolute path, '..' or link)")
        if "SystemStructure.ssd" not in zf.namelist():
            raise SystemDescriptionError(f"{path}: no SystemStructure.ssd in the archive")
        zf.extractall(dest)
    return read_ssd(dest / "SystemStructure.ssd")


def write_ssp(system: System, path: Path | str) -> Path:
    """Write a self-contained ``.ssp`` archive (SSD + FMUs in resources/), atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sources = {}
    fmus = {}
    for comp in system.components:
        arc = f"resources/{comp.fmu.name}"
        sources[comp.name] = arc
        fmus[arc] = comp.fmu
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".ssp-")
    os.close(fd)
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("SystemStructure.ssd", to_xml(system, sources))
            for arc, src in sorted(fmus.items()):
                zf.write(src, arc)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
    return path
