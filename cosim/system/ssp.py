"""SSP 1.0: the way in and the way out of a :class:`cosim.system.System`.

Writing (:func:`write_ssp`, :func:`write_ssd`, :func:`to_xml`) gives files that
other SSP engines read unchanged (checked with ``ecos`` and ``libcosim``):

* every connector has its type element (``ssc:Real unit=... / ssc:Integer /
  ssc:Boolean / ssc:String / ssc:Enumeration``) and its ``kind`` taken from the
  FMU's modelDescription (causality).  When the FMU file is not available
  (e.g. ``write_ssd`` of a system whose FMUs are not built) a connector is
  written as ``ssc:Real`` without a unit and its kind follows its role in the
  system (output / input / parameter) - such a file is valid SSP, but a Boolean
  or Integer connection would then be mistyped for other engines;
* ``ssd:Units`` defines every unit used (``ssc:Unit`` with ``ssc:BaseUnit``:
  kg, m, s, A, K, mol, cd, rad exponents, factor/offset where not 1/0), from
  the FMU's UnitDefinitions or :data:`cosim.system.units.KNOWN`;
* every component's parameter values are one parameter set named
  :data:`PARAMETER_SET` ("initialValues"): in an ``.ssp`` one file
  ``resources/<component>.ssv`` per component referenced by
  ``ssd:ParameterBinding source=...``; in a bare ``.ssd`` inline
  (``ssd:ParameterValues``).  ecos applies them with ``--parameterSet
  initialValues``; libcosim applies each component's first set by default;
* ``ssd:DefaultExperiment startTime/stopTime``; the master's step size in our
  annotation ``org.imhydraulics.master`` and as the OSP annotation
  ``com.opensimulationplatform`` (``osp:FixedStepAlgorithm baseStepSize``)
  that libcosim reads (ecos takes ``--stepSize`` on its command line);
* a connection's factor/offset as ``ssc:LinearTransformation`` (both attributes
  written: ecos reads a missing one as 0), with ``suppressUnitConversion="true"``
  where the two connectors' units differ (the transformation is the whole
  conversion);
* a component's own communication step (``Component.step``, multirate) as our
  annotation ``org.imhydraulics.rate`` on the ``ssd:Component``
  (``imhyd:Rate step="0.01"`` or ``imhyd:Rate parameter="sample_time"``); SSP 1.0 has no
  field for it.  Other engines ignore it and step every component at the system step
  (for our sampled controllers the results are the same); a foreign SSD without it
  runs single-rate here too;
* elements in the order of the SSP 1.0 XSD; the files validate against it.

Initial value bindings (``System.init_bindings``: an FMU *output* computed
during initialization, e.g. the FlexibleBeam's ``F_hold``, into another FMU's
*parameter*) are not an allowed SSP 1.0 connection (its table of allowed
connections: into a parameter only from a calculatedParameter), and neither
ecos (all FMUs leave initialization mode together, the value arrives too late)
nor libcosim (it refuses a connection into a non-input) could run one.  So they
are written as our annotation ``org.imhydraulics.initialization`` on the
``ssd:System`` (one
``imhyd:Binding source="load.F_hold" target="actuator.F_hold"``), and
:func:`write_ssp` (``resolve_bindings=True``, the default; FMUs needed) runs
the system's initialization once with :class:`cosim.execution.Execution` and
writes the source's value into the destination's parameter set, marked by an
annotation on that ``ssv:Parameter``.  Other engines apply that value as an
ordinary parameter; this reader restores the binding and drops the value (it
is recomputed at every initialization, e.g. after a changed ``x0``).

Reading (:func:`read_ssp`, :func:`read_ssd`, :func:`from_xml`) takes any flat
SSP 1.0 system of FMI 2.0 co-simulation FMUs:

* the SSD (and every .ssv/.ssm file) is validated against the SSP 1.0 XSD
  (``cosim/system/schema/``); one SystemDescriptionError lists every problem
  with its line; XML with a DOCTYPE/ENTITY declaration is refused;
* parameter values from inline ``ssv:ParameterSet`` and from ``.ssv`` files
  (relative to the SSD, i.e. the archive root), through ``ssd:ParameterMapping``
  (inline ``ssm:ParameterMapping`` or a ``.ssm`` file: only mapped values
  apply, by their target names; ``ssc:LinearTransformation``,
  ``ssc:BooleanMappingTransformation``, ``ssc:IntegerMappingTransformation``,
  ``ssc:EnumerationMappingTransformation``), with the binding's ``prefix``;
  Real (with unit conversion into the FMU variable's unit), Integer, Boolean,
  String and Enumeration (item name -> value) values; component bindings in
  document order, later ones win, system-level bindings (``component.variable``
  names) win over component ones (SSP 1.0 5.2.3).  A value whose name matches
  no variable of a readable FMU is ignored, as SSP prescribes, with a
  :class:`SSPWarning`;
* connections: data flow from the output/calculatedParameter connector to the
  input (start/end may be either way round); a connection into a ``parameter``
  connector becomes an init binding; connector types must agree with each other
  and with the FMU; units: each end's unit is the connector's ``unit`` or the
  FMU variable's; when they differ and have the same base-unit exponents the
  connection gets ``factor``/``offset`` converting source to destination
  (definitions from ``ssd:Units``, then the FMU's, then the table of common
  units), followed by the connection's own ``ssc:LinearTransformation``
  (SSP 1.0 4.5.2.1); different dimensions are refused (naming the connection
  and both units), unless ``suppressUnitConversion="true"``.  A connector unit
  that differs from its FMU variable's is taken as the unit of the values at
  that connector (the SSD's word wins; nothing converts between a connector
  and its own FMU);
* flat systems only: a nested ``ssd:System``, a component that references an
  SSD/SSP, signal dictionaries and connections to the system's own connectors
  are refused with a clear message; so are a non-zero startTime and
  Binary values.

Choosing the parameter set (``read_ssd(path, parameter_set=...)``, ``python -m
cosim run X.ssp --parameter-set ...``):

* ``None`` (default): every binding applies, as SSP 1.0 defines;
* a NAME: only the bindings whose ``ssv:ParameterSet`` has that name apply, per
  component and on the system - what ``ecos --parameterSet NAME`` does (and
  libcosim's named parameter sets); a name no binding has is an error listing
  the names there are;
* a ``.ssv`` FILE: every binding of the SSD applies, then the file's values on
  top, as a system-level binding would: names ``component.variable``; here a
  name that matches no component or variable is an error (it is the user's
  input, not the file of another tool).

Running the exported files in ecos and libcosim: :mod:`cosim.system.engines`.
"""
from __future__ import annotations

import functools
import math
import os
import urllib.parse
import urllib.request
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from cosim.fileio import atomic_write
from cosim.system import units as U
from cosim.system import ssv, xmlsafe
from cosim.system.model import Component, Connection, System, SystemDescriptionError
from cosim.system.ssv import IMHYD_NS, INIT_BINDING_ANNOTATION
from cosim.system.xmlsafe import NS

__all__ = ["NS", "PARAMETER_SET", "INIT_BINDING_ANNOTATION", "MASTER_ANNOTATION", "RATE_ANNOTATION", "SSPWarning",
           "to_xml",
           "from_xml", "write_ssd", "write_ssp", "read_ssd", "read_ssp", "validate_file"]

#: every component's parameter values belong to one named set, so that a native engine applies
#: them all at once (ecos: ``--parameterSet initialValues``)
PARAMETER_SET = "initialValues"
#: annotation type of the master's settings (step size) on ssd:DefaultExperiment
MASTER_ANNOTATION = "org.imhydraulics.master"
#: annotation type of a component's own communication step (multirate) on ssd:Component
RATE_ANNOTATION = "org.imhydraulics.rate"
#: the annotation libcosim reads its fixed step from (OSP: Open Simulation Platform)
OSP_ANNOTATION = "com.opensimulationplatform"
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
FMU_TYPE = "application/x-fmu-sharedlibrary"
_NSMAP = {"ssd": NS["ssd"], "ssc": NS["ssc"], "ssv": NS["ssv"], "imhyd": IMHYD_NS, "osp": OSP_NS}
_KINDS = ("input", "output", "parameter", "calculatedParameter")
_SOURCES = ("output", "calculatedParameter")


class SSPWarning(UserWarning):
    """Something of an SSP file that SSP says to ignore was ignored (e.g. a parameter of no variable)."""


def _q(prefix: str, tag: str) -> str:
    return ssv.q(prefix, tag)


# ----------------------------------------------------------------------------- FMU information
@dataclass(frozen=True)
class VarInfo:
    type: str
    causality: str
    variability: str
    unit: str | None
    enumeration: str | None = None  #: declared type name of an Enumeration
    items: tuple[tuple[str, int], ...] = ()  #: Enumeration items


@dataclass(frozen=True)
class FmuInfo:
    path: str
    vars: dict
    units: dict  #: unit name -> Unit (those with a BaseUnit)


def fmu_info(path: Path | str) -> FmuInfo | None:
    """Variables and units of an FMU file's modelDescription; None when the file is not a readable FMU."""
    p = Path(path)
    try:
        st = p.stat()
    except OSError:
        return None
    return _fmu_info(str(p.resolve()), st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=64)
def _fmu_info(path: str, _mtime: int, _size: int) -> FmuInfo | None:
    from fmpy import read_model_description

    try:
        md = read_model_description(path, validate=False)
    except Exception:  # noqa: BLE001 - not an FMU: the master reports it when it loads
        return None
    units = {}
    for ud in md.unitDefinitions:
        u = U.from_fmpy(ud)
        if u is not None:
            units[ud.name] = u
    vars_ = {}
    for v in md.modelVariables:
        dt = getattr(v, "declaredType", None)
        unit = getattr(v, "unit", None) or (getattr(dt, "unit", None) if dt is not None else None)
        items = ()
        if v.type == "Enumeration" and dt is not None:
            items = tuple((it.name, int(it.value)) for it in getattr(dt, "items", []))
        vars_[v.name] = VarInfo(v.type, v.causality, v.variability, unit if v.type == "Real" else None,
                                dt.name if v.type == "Enumeration" and dt is not None else None, items)
    return FmuInfo(path, vars_, units)


def _unit_def(name: str, *tables) -> U.Unit | None:
    for t in tables:
        if t and name in t:
            return t[name]
    return U.KNOWN.get(name)


def _conversion(src: str, src_tables, dst: str, dst_tables, where: str, hint: str = "") -> tuple[float, float]:
    """``(factor, offset)`` from unit ``src`` to ``dst`` (each looked up in its tables, then the known
    units); SystemDescriptionError naming ``where`` for an undefined unit or different dimensions."""
    a, b = _unit_def(src, *src_tables), _unit_def(dst, *dst_tables)
    if a is None or b is None:
        miss = src if a is None else dst
        raise SystemDescriptionError(f"{where}: unit {miss!r} is not defined (ssd:Units, the FMU, known units); "
                                     f"cannot convert {src} to {dst}")
    try:
        return a.conversion_to(b)
    except ValueError:
        raise SystemDescriptionError(f"{where}: units {src} [{a.dimension}] and {dst} [{b.dimension}] have "
                                     f"different dimensions{hint}") from None


# ----------------------------------------------------------------------------- writing
def _as_type(typ: str, value, info: VarInfo | None, where: str):
    """``value`` as an SSV value of FMI type ``typ`` (Enumeration: the item name)."""
    try:
        if typ == "Real":
            if isinstance(value, bool):
                raise ValueError("a Boolean")
            return float(value)
        if typ == "Integer":
            if isinstance(value, float) and not value.is_integer():
                raise ValueError("not an integer")
            return int(value)
        if typ == "Boolean":
            if isinstance(value, str):
                low = value.strip().lower()
                if low not in ("true", "false", "1", "0"):
                    raise ValueError("not a Boolean")
                return low in ("true", "1")
            return bool(value)
        if typ == "Enumeration":
            items = dict(info.items) if info is not None else {}
            if isinstance(value, str) and value in items:
                return value
            n = int(value)
            for name, v in items.items():
                if v == n:
                    return name
            raise ValueError(f"no item of value {n} in {sorted(items)}")
        return str(value)
    except (TypeError, ValueError) as exc:
        raise SystemDescriptionError(f"{where}: {value!r} is not a valid {typ} value ({exc})") from None


def _roles(system: System) -> dict[str, dict[str, str]]:
    roles: dict[str, dict[str, str]] = {}
    for c in system.connections:
        roles.setdefault(c.src_component, {})[c.src_variable] = "output"
        roles.setdefault(c.dst_component, {})[c.dst_variable] = "input"
    for b in system.init_bindings:
        roles.setdefault(b.src_component, {}).setdefault(b.src_variable, "output")
        roles.setdefault(b.dst_component, {})[b.dst_variable] = "parameter"
    return roles


def _parameter_rows(comp: Component, info: FmuInfo | None, bound: dict[str, tuple[object, str]]):
    """``(rows, units)`` of a component's parameter set: rows for :func:`ssv.parameter_set_element`;
    ``bound``: variable -> (value, source) of the init bindings into it, computed at export."""
    rows, used = [], {}
    items = [(k, v, None) for k, v in comp.parameters.items()]
    items += [(k, v, src) for k, (v, src) in bound.items() if k not in comp.parameters]
    for k, v, src in items:
        where = f"component {comp.name!r} parameter {k!r}"
        var = info.vars.get(k) if info is not None else None
        typ = var.type if var is not None else ssv.python_type(v)
        try:
            val = _as_type(typ, v, var, where)
        except SystemDescriptionError:
            # a value the FMU's variable cannot take: written as it is (the master reports it when it runs;
            # a result folder of that failed run still gets its SystemStructure.ssd)
            var, typ, val = None, ssv.python_type(v), v
        unit = var.unit if var is not None and typ == "Real" else None
        if unit is not None:
            d = _unit_def(unit, info.units if info else None)
            if d is None:
                unit = None
            else:
                used[unit] = d
        rows.append((k, typ, val, unit, var.enumeration if var is not None else None, src))
    return rows, used


def _bound(system: System, binding_values: dict[str, object] | None) -> dict[str, dict[str, tuple[object, str]]]:
    out: dict[str, dict[str, tuple[object, str]]] = {}
    for b in system.init_bindings:
        if binding_values and b.dst in binding_values:
            out.setdefault(b.dst_component, {})[b.dst_variable] = (binding_values[b.dst], b.src)
    return out


def _connector_type(info: FmuInfo | None, var: str, role: str, comp: str):
    """``(kind, type, unit, Unit|None, enumeration, items)`` of a connector."""
    v = info.vars.get(var) if info is not None else None
    if v is None:  # no FMU, or a variable it does not have (the master reports that when it runs)
        return role, "Real", None, None, None, ()
    kind = v.causality if v.causality in _KINDS else role
    unit, d = v.unit, None
    if unit is not None:
        d = _unit_def(unit, info.units)
        if d is None:
            unit = None
    return kind, v.type, unit, d, v.enumeration, v.items


def to_xml(system: System, fmu_sources: dict[str, str] | None = None, *,
           parameter_sources: dict[str, str] | None = None,
           binding_values: dict[str, object] | None = None) -> bytes:
    """SSD document for ``system``.

    ``fmu_sources``: component -> source URI (default: the FMU path);
    ``parameter_sources``: component -> URI of its .ssv file (default: inline values);
    ``binding_values``: "component.variable" -> value of each init binding's destination
    computed at export (written into the destination's set with our annotation).
    """
    infos = {c.name: fmu_info(c.fmu) for c in system.components}
    roles = _roles(system)
    bound = _bound(system, binding_values)

    root = etree.Element(_q("ssd", "SystemStructureDescription"), nsmap=_NSMAP)
    root.set("version", "1.0")
    root.set("name", system.name)
    root.set("generationTool", "imhydraulics cosim.system.ssp")
    sys_el = etree.SubElement(root, _q("ssd", "System"), name=system.name)
    elements = etree.SubElement(sys_el, _q("ssd", "Elements"))
    units_used: dict[str, U.Unit] = {}
    enums_used: dict[str, dict[str, int]] = {}
    conn_units: dict[tuple[str, str], str | None] = {}
    for comp in system.components:
        info = infos[comp.name]
        src = (fmu_sources or {}).get(comp.name, comp.fmu.as_posix())
        el = etree.SubElement(elements, _q("ssd", "Component"), name=comp.name, source=src, type=FMU_TYPE)
        conns = roles.get(comp.name, {})
        if conns:
            cs = etree.SubElement(el, _q("ssd", "Connectors"))
            for var, role in sorted(conns.items()):
                kind, typ, unit, d, enum, items = _connector_type(info, var, role, comp.name)
                cn = etree.SubElement(cs, _q("ssd", "Connector"), name=var, kind=kind)
                t = etree.SubElement(cn, _q("ssc", typ if typ in ssv.TYPES else "Real"))
                if typ == "Real" and unit:
                    t.set("unit", unit)
                    units_used[unit] = d
                if typ == "Enumeration" and enum:
                    t.set("name", enum)
                    enums_used[enum] = dict(items)
                conn_units[(comp.name, var)] = unit
        rows, used = _parameter_rows(comp, info, bound.get(comp.name, {}))
        if rows:
            pb = etree.SubElement(etree.SubElement(el, _q("ssd", "ParameterBindings")), _q("ssd", "ParameterBinding"))
            psrc = (parameter_sources or {}).get(comp.name)
            if psrc:
                pb.set("source", psrc)
            else:
                pv = etree.SubElement(pb, _q("ssd", "ParameterValues"))
                ssv.parameter_set_element(PARAMETER_SET, rows, parent=pv)
                units_used.update(used)  # an inline set's units are the SSD's (file scope)
                for r in rows:
                    if r[1] == "Enumeration" and r[4]:
                        enums_used[r[4]] = dict(infos[comp.name].vars[r[0]].items)
        if comp.step is not None:
            a = etree.SubElement(etree.SubElement(el, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                                 type=RATE_ANNOTATION)
            if isinstance(comp.step, str):
                etree.SubElement(a, _q("imhyd", "Rate"), parameter=comp.step)
            else:
                etree.SubElement(a, _q("imhyd", "Rate"), step=repr(float(comp.step)))
    conns_el = etree.SubElement(sys_el, _q("ssd", "Connections")) if system.connections else None
    for c in system.connections:
        el = etree.SubElement(conns_el, _q("ssd", "Connection"), startElement=c.src_component,
                              startConnector=c.src_variable, endElement=c.dst_component,
                              endConnector=c.dst_variable)
        us, ud = conn_units.get((c.src_component, c.src_variable)), conn_units.get((c.dst_component, c.dst_variable))
        if us != ud and us is not None and ud is not None:
            el.set("suppressUnitConversion", "true")  # our factor/offset is the whole conversion
        if not c.identity:
            etree.SubElement(el, _q("ssc", "LinearTransformation"), factor=repr(float(c.factor)),
                             offset=repr(float(c.offset)))
    if system.init_bindings:
        a = etree.SubElement(etree.SubElement(sys_el, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                             type=INIT_BINDING_ANNOTATION)
        lst = etree.SubElement(a, _q("imhyd", "InitialValueBindings"))
        for b in system.init_bindings:
            etree.SubElement(lst, _q("imhyd", "Binding"), source=b.src, target=b.dst)
    ssv.enumerations_element(root, "ssd:Enumerations", enums_used)
    ssv.units_element(root, "ssd:Units", units_used)
    de = etree.SubElement(root, _q("ssd", "DefaultExperiment"), startTime="0.0",
                          stopTime=ssv.format_double(system.stop_time))
    anns = etree.SubElement(de, _q("ssd", "Annotations"))
    m = etree.SubElement(anns, _q("ssc", "Annotation"), type=MASTER_ANNOTATION)
    etree.SubElement(m, _q("imhyd", "Master"), stepSize=repr(float(system.step_size)))
    o = etree.SubElement(anns, _q("ssc", "Annotation"), type=OSP_ANNOTATION)
    etree.SubElement(etree.SubElement(o, f"{{{OSP_NS}}}Algorithm"), f"{{{OSP_NS}}}FixedStepAlgorithm",
                     baseStepSize=repr(float(system.step_size)))
    return ssv.to_bytes(root)


def parameter_file(comp: Component, bound: dict[str, tuple[object, str]] | None = None) -> bytes | None:
    """The .ssv file of one component's parameter values (None when it has none); ``bound``:
    variable -> (value, source) of init bindings into it (see :func:`binding_values`)."""
    info = fmu_info(comp.fmu)
    rows, used = _parameter_rows(comp, info, bound or {})
    if not rows:
        return None
    enums = {r[4]: dict(info.vars[r[0]].items) for r in rows if r[1] == "Enumeration" and r[4] and info}
    return ssv.to_bytes(ssv.parameter_set_element(PARAMETER_SET, rows, used, enums))


def binding_values(system: System) -> dict[str, object]:
    """The value each init binding gives its destination: the system is loaded and initialized once
    (its FMUs are needed); ``{"actuator.F_hold": 12345.6, ...}``."""
    if not system.init_bindings:
        return {}
    from cosim.execution import Execution

    with Execution(system, stop_time=system.stop_time) as ex:
        ex.initialize()
        out = {b.dst: ex.slaves[b.src_component].get_value(b.src_variable) for b in system.init_bindings}
        ex.terminate()
    return out


def write_ssd(system: System, path: Path | str, *, resolve_bindings: bool = False) -> Path:
    """Write ``SystemStructure.ssd`` (parameter values inline) atomically.  ``resolve_bindings``:
    also write each init binding's value computed now (see the module doc; runs the FMUs)."""
    values = binding_values(system) if resolve_bindings else None
    return atomic_write(Path(path), to_xml(system, binding_values=values))


def write_ssp(system: System, path: Path | str, *, resolve_bindings: bool = True) -> Path:
    """Write a self-contained ``.ssp`` archive atomically: ``SystemStructure.ssd``, the FMUs and one
    ``resources/<component>.ssv`` per component with parameters.  ``resolve_bindings``: write each
    init binding's value for other engines (see the module doc; initializes the FMUs once)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    values = binding_values(system) if resolve_bindings else None
    sources, fmus, psources, pfiles = {}, {}, {}, {}
    bound = _bound(system, values)
    for comp in system.components:
        arc = f"resources/{comp.fmu.name}"
        if arc in fmus and Path(fmus[arc]).resolve() != Path(comp.fmu).resolve():
            arc = f"resources/{comp.name}_{comp.fmu.name}"  # two different FMUs of one file name
        sources[comp.name] = arc
        fmus[arc] = comp.fmu
        data = parameter_file(comp, bound.get(comp.name))
        if data is not None:
            parc = f"resources/{comp.name}.ssv"
            psources[comp.name] = parc
            pfiles[parc] = data
    ssd = to_xml(system, sources, parameter_sources=psources, binding_values=values)

    def archive(tmp: str) -> None:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("SystemStructure.ssd", ssd)
            for arc, data in sorted(pfiles.items()):
                zf.writestr(arc, data)
            for arc, src in sorted(fmus.items()):
                zf.write(src, arc)
    return atomic_write(path, writer=archive)


# ----------------------------------------------------------------------------- reading
@dataclass
class _Connector:
    comp: str
    name: str
    kind: str
    type: str | None  #: declared type element (None: not declared)
    unit: str | None
    line: int
    var: VarInfo | None = None

    @property
    def eff_type(self) -> str | None:
        return self.type or (self.var.type if self.var else None)

    @property
    def eff_unit(self) -> str | None:
        if self.unit:
            return self.unit
        return self.var.unit if self.var is not None else None


@dataclass
class _Ctx:
    file: str  #: the SSD's name in messages
    base: Path | None  #: where relative sources are resolved
    units: dict = field(default_factory=dict)
    enumerations: dict = field(default_factory=dict)
    infos: dict = field(default_factory=dict)  #: component -> FmuInfo | None
    fmus: dict = field(default_factory=dict)  #: component -> Path


def _family(t: str | None) -> str | None:
    return "Integer" if t in ("Integer", "Enumeration") else t


def _resolve(uri: str, ctx: _Ctx, what: str, line) -> Path:
    parts = urllib.parse.urlsplit(uri)
    if parts.scheme == "file":
        return Path(urllib.request.url2pathname(parts.path))
    if len(parts.scheme) > 1:  # (one letter: a Windows drive)
        raise SystemDescriptionError(f"{ctx.file} (line {line}): {what} {uri!r}: only relative paths and file: "
                                     f"URIs are supported, not {parts.scheme}:")
    p = Path(urllib.parse.unquote(parts.path if not parts.scheme else uri))
    if not p.is_absolute() and ctx.base is not None:
        p = ctx.base / p
    return p


def _binding_sets(pb, ctx: _Ctx, owner: str):
    """``(ParameterSet, ParameterMapping | None, prefix)`` of one ssd:ParameterBinding."""
    line = pb.sourceline
    where = f"{ctx.file} (line {line}): parameter binding of {owner}"
    typ = pb.get("type", "application/x-ssp-parameter-set")
    if typ != "application/x-ssp-parameter-set":
        raise SystemDescriptionError(f"{where}: parameter source type {typ!r} is not supported "
                                     f"(only application/x-ssp-parameter-set)")
    src = pb.get("source")
    inline = pb.find("ssd:ParameterValues", NS)
    if src:
        if pb.get("sourceBase", "SSD") != "SSD":
            raise SystemDescriptionError(f"{where}: sourceBase={pb.get('sourceBase')!r} (a parameter file inside "
                                         f"the FMU) is not supported")
        if inline is not None:
            raise SystemDescriptionError(f"{where}: both a source and inline ssd:ParameterValues")
        path = _resolve(src, ctx, "parameter source", line)
        if not path.is_file():
            raise SystemDescriptionError(f"{where}: parameter file {src!r} not found ({path})")
        root = xmlsafe.read(path, "ssv")
        pset = ssv.read_parameter_set(root, _shown(path, ctx))
    elif inline is not None:
        sets = inline.findall("ssv:ParameterSet", NS)
        if len(sets) != 1:
            raise SystemDescriptionError(f"{where}: ssd:ParameterValues must hold one ssv:ParameterSet")
        pset = ssv.read_parameter_set(sets[0], ctx.file)
    else:
        raise SystemDescriptionError(f"{where}: neither a source nor inline ssd:ParameterValues")
    mapping = None
    pm = pb.find("ssd:ParameterMapping", NS)
    if pm is not None:
        mtyp = pm.get("type", "application/x-ssp-parameter-mapping")
        if mtyp != "application/x-ssp-parameter-mapping":
            raise SystemDescriptionError(f"{ctx.file} (line {pm.sourceline}): parameter mapping type {mtyp!r} is "
                                         f"not supported")
        msrc = pm.get("source")
        if msrc:
            if pm.get("sourceBase", "SSD") != "SSD":
                raise SystemDescriptionError(f"{ctx.file} (line {pm.sourceline}): sourceBase="
                                             f"{pm.get('sourceBase')!r} is not supported")
            mpath = _resolve(msrc, ctx, "parameter mapping", pm.sourceline)
            if not mpath.is_file():
                raise SystemDescriptionError(f"{ctx.file} (line {pm.sourceline}): parameter mapping file {msrc!r} "
                                             f"not found ({mpath})")
            mapping = ssv.read_parameter_mapping(xmlsafe.read(mpath, "ssm"), _shown(mpath, ctx))
        else:
            inner = pm.findall("ssm:ParameterMapping", NS)
            if len(inner) != 1:
                raise SystemDescriptionError(f"{ctx.file} (line {pm.sourceline}): ssd:ParameterMapping must hold "
                                             f"one ssm:ParameterMapping or have a source")
            mapping = ssv.read_parameter_mapping(inner[0], ctx.file)
    return pset, mapping, pb.get("prefix", "")


def _shown(path: Path, ctx: _Ctx) -> str:
    if ctx.base is not None:
        try:
            return str(Path(ctx.file).parent / path.relative_to(ctx.base))
        except ValueError:
            pass
    return str(path)


def _enum_value(v: ssv.Value, pset: ssv.ParameterSet, ctx: _Ctx, var: VarInfo | None, where: str) -> int:
    raw = str(v.value)
    tables = []
    if v.enumeration:
        for t in (pset.enumerations, ctx.enumerations):
            if v.enumeration in t:
                tables.append(t[v.enumeration])
    if var is not None and var.items:
        tables.append(dict(var.items))
    for t in tables:
        if raw in t:
            return int(t[raw])
    try:
        return int(raw)
    except ValueError:
        raise SystemDescriptionError(f"{where}: enumeration item {raw!r} is not defined"
                                     f"{' in ' + repr(v.enumeration) if v.enumeration else ''}") from None


def _convert(v: ssv.Value, entry, pset: ssv.ParameterSet, ctx: _Ctx, comp: str, var: VarInfo | None,
             where: str):
    """The value a parameter gives its FMU variable (unit conversion, mapping transformation, type)."""
    value, typ = v.value, v.type
    if typ == "Binary":
        raise SystemDescriptionError(f"{where}: Binary parameter values are not supported")
    if typ == "Enumeration":
        value = _enum_value(v, pset, ctx, var, where)
    suppress = entry is not None and entry.suppress_unit_conversion
    if typ == "Real" and v.unit and var is not None and var.type == "Real" and var.unit and v.unit != var.unit \
            and not suppress:
        info = ctx.infos.get(comp)
        f, o = _conversion(v.unit, (pset.units, ctx.units, info.units if info else None),
                           var.unit, (info.units if info else None, ctx.units), where)
        value = f * value + o
    if entry is not None and entry.transformation is not None:
        value = entry.transformation.apply(value, where)
    target = var.type if var is not None else typ
    try:
        if target == "Real":
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError
            return float(value)
        if target in ("Integer", "Enumeration"):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    (isinstance(value, float) and not value.is_integer()):
                raise TypeError
            return int(value)
        if target == "Boolean":
            if not isinstance(value, bool):
                raise TypeError
            return value
        if target == "String":
            if not isinstance(value, str):
                raise TypeError
            return value
    except TypeError:
        raise SystemDescriptionError(f"{where}: a {typ} value ({value!r}) cannot set the FMU's {target} "
                                     f"variable") from None
    raise SystemDescriptionError(f"{where}: unsupported variable type {target}")


def _apply(pset, mapping, prefix: str, ctx: _Ctx, params: dict, annotated: dict, owner: str | None,
           comps: dict, strict: bool = False) -> None:
    """Apply one binding's values: to component ``owner``'s parameters, or (``owner`` None: a
    system-level binding) by ``component.variable`` names."""
    for target, v, entry in ssv.apply_mapping(pset, mapping):
        name = prefix + target
        if owner is None:
            comp, _, var_name = name.partition(".")
            if comp not in comps or not var_name:
                msg = (f"{pset.file} (line {v.line}): parameter {v.name!r} of set {pset.name!r}: {name!r} names no "
                       f"component of the system (system-level names are component.variable)")
                if strict:
                    raise SystemDescriptionError(msg)
                warnings.warn(msg + "; ignored", SSPWarning, stacklevel=4)
                continue
        else:
            comp, var_name = owner, name
        info = ctx.infos.get(comp)
        var = info.vars.get(var_name) if info is not None else None
        where = (f"{pset.file} (line {v.line}): parameter {v.name!r} of set {pset.name!r}"
                 + (f" (mapped to {target!r})" if target != v.name else "") + f" for {comp}.{var_name}")
        if info is not None and var is None:
            msg = f"{where}: the FMU {ctx.fmus[comp].name} has no variable {var_name!r}"
            if strict:
                raise SystemDescriptionError(msg)
            warnings.warn(msg + " (SSP: ignored)", SSPWarning, stacklevel=4)
            continue
        if var is not None and var.causality not in ("parameter", "input") and var.variability != "tunable":
            raise SystemDescriptionError(f"{where}: the FMU variable is a {var.causality}, not a parameter or input")
        params.setdefault(comp, {})[var_name] = _convert(v, entry, pset, ctx, comp, var, where)
        if v.bound_from:
            annotated.setdefault(comp, {})[var_name] = v.bound_from
        else:
            annotated.get(comp, {}).pop(var_name, None)


def _connector(cn, comp: str, info: FmuInfo | None, ctx: _Ctx) -> _Connector:
    name = cn.get("name")
    t = next((c for c in cn if isinstance(c.tag, str) and c.tag.startswith(f"{{{NS['ssc']}}}")), None)
    typ = etree.QName(t).localname if t is not None else None
    c = _Connector(comp, name, cn.get("kind"), typ, t.get("unit") if t is not None and typ == "Real" else None,
                   cn.sourceline)
    where = f"{ctx.file} (line {cn.sourceline}): connector {comp}.{name}"
    if typ == "Binary":
        raise SystemDescriptionError(f"{where}: Binary connectors are not supported")
    if info is not None:
        var = info.vars.get(name)
        if var is None:
            raise SystemDescriptionError(f"{where}: the FMU {ctx.fmus[comp].name} has no variable {name!r}")
        c.var = var
        if typ is not None and _family(typ) != _family(var.type):
            raise SystemDescriptionError(f"{where}: connector type {typ} does not match the FMU variable's type "
                                         f"{var.type}")
        if var.causality in _KINDS and c.kind in _KINDS and c.kind != var.causality:
            raise SystemDescriptionError(f"{where}: connector kind {c.kind!r} does not match the FMU variable's "
                                         f"causality {var.causality!r}")
    if c.unit and c.unit not in ctx.units:
        raise SystemDescriptionError(f"{where}: unit {c.unit!r} is not defined in ssd:Units (SSP 1.0 4.4.2: "
                                     f"every unit referenced must be)")
    return c


def _connection_transform(src: _Connector, dst: _Connector, el, ctx: _Ctx, label: str) -> tuple[float, float]:
    """``(factor, offset)`` of a connection: unit conversion, then its own linear transformation."""
    factor, offset = 1.0, 0.0
    suppress = el.get("suppressUnitConversion", "false").strip() in ("true", "1")
    us, ud = src.eff_unit, dst.eff_unit
    real = _family(src.eff_type) in ("Real", None) and _family(dst.eff_type) in ("Real", None)
    if real and not suppress and us and ud and us != ud:
        si, di = ctx.infos.get(src.comp), ctx.infos.get(dst.comp)
        factor, offset = _conversion(us, (ctx.units, si.units if si else None), ud,
                                     (ctx.units, di.units if di else None),
                                     f"{ctx.file} (line {el.sourceline}): connection {label}",
                                     ' (set suppressUnitConversion="true" to connect them anyway)')
    tr = ssv.read_transformation(el, ctx.file)
    if tr is not None:
        if tr.kind != "linear":
            raise SystemDescriptionError(f"{ctx.file} (line {tr.line}): connection {label}: a {tr.kind} mapping "
                                         f"transformation on a connection is not supported (LinearTransformation "
                                         f"only)")
        if not real:
            raise SystemDescriptionError(f"{ctx.file} (line {tr.line}): connection {label}: a LinearTransformation "
                                         f"applies to Real connectors only ({src.eff_type})")
        factor, offset = tr.factor * factor, tr.factor * offset + tr.offset
    return factor, offset


def _flat_only(sys_el, ctx: _Ctx) -> None:
    for el in sys_el.iterfind("ssd:Elements/*", NS):
        tag = xmlsafe.tag_name(el)
        if tag == "ssd:System":
            raise SystemDescriptionError(f"{ctx.file} (line {el.sourceline}): nested ssd:System "
                                         f"{el.get('name')!r}: flat systems only (components of FMUs in one "
                                         f"ssd:System)")
        if tag == "ssd:SignalDictionaryReference":
            raise SystemDescriptionError(f"{ctx.file} (line {el.sourceline}): signal dictionaries are not supported "
                                         f"(flat systems of FMU components only)")
        if tag == "ssd:Component" and el.get("type", FMU_TYPE) != FMU_TYPE:
            raise SystemDescriptionError(f"{ctx.file} (line {el.sourceline}): component {el.get('name')!r} of type "
                                         f"{el.get('type')!r}: flat systems only (FMU components, "
                                         f"type {FMU_TYPE})")
    for el in sys_el.iterfind("ssd:Connectors/ssd:Connector", NS):
        raise SystemDescriptionError(f"{ctx.file} (line {el.sourceline}): the system has its own connector "
                                     f"{el.get('name')!r}: flat systems only (no system inputs/outputs)")
    if sys_el.find("ssd:SignalDictionaries", NS) is not None:
        raise SystemDescriptionError(f"{ctx.file}: signal dictionaries are not supported")


def _legacy(root) -> float | None:
    """Files of earlier versions of this module put the step size as an attribute on the
    ssc:Annotation (not schema-valid): take it and drop it before validation."""
    step = None
    for a in root.iterfind("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation", NS):
        if a.get("type") == MASTER_ANNOTATION and a.get("stepSize") is not None:
            step = float(a.get("stepSize"))
            del a.attrib["stepSize"]
    return step


def _step_size(root, legacy: float | None, ctx: _Ctx) -> float:
    osp = None
    for a in root.iterfind("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation", NS):
        if a.get("type") == MASTER_ANNOTATION:
            m = a.find("imhyd:Master", {"imhyd": IMHYD_NS})
            if m is not None and m.get("stepSize"):
                return _positive(m.get("stepSize"), ctx, "stepSize", m)
        if a.get("type") == OSP_ANNOTATION:
            f = a.find("osp:Algorithm/osp:FixedStepAlgorithm", {"osp": OSP_NS})
            if f is not None and f.get("baseStepSize"):
                osp = _positive(f.get("baseStepSize"), ctx, "baseStepSize", f)
    if legacy is not None:
        return legacy
    return osp if osp is not None else 1e-3


def _rate(comp_el, ctx: _Ctx) -> float | str | None:
    """A component's own step from our annotation (None: none, the system step)."""
    for a in comp_el.iterfind("ssd:Annotations/ssc:Annotation", NS):
        if a.get("type") != RATE_ANNOTATION:
            continue
        r = a.find("imhyd:Rate", {"imhyd": IMHYD_NS})
        if r is None or (r.get("step") is None) == (r.get("parameter") is None):
            raise SystemDescriptionError(f"{ctx.file} (line {a.sourceline}): component {comp_el.get('name')!r}: the "
                                         f"{RATE_ANNOTATION} annotation needs one imhyd:Rate with either step or "
                                         f"parameter")
        if r.get("parameter") is not None:
            return r.get("parameter")
        return _positive(r.get("step"), ctx, f"component {comp_el.get('name')!r}: step", r)
    return None


def _positive(text: str, ctx: _Ctx, what: str, el) -> float:
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (v > 0 and math.isfinite(v)):
        raise SystemDescriptionError(f"{ctx.file} (line {el.sourceline}): {what} must be a positive number, "
                                     f"got {text!r}")
    return v


def _is_ssv_file(parameter_set) -> bool:
    s = str(parameter_set)
    return s.lower().endswith(".ssv") or os.sep in s or "/" in s


def from_xml(data: bytes | str, base: Path | None = None, *, parameter_set: str | Path | None = None,
             file: str | None = None) -> System:
    """A :class:`System` from the bytes of an SSD.  ``base``: where relative sources are resolved
    (the SSD's folder); ``parameter_set``: see the module doc; ``file``: the name in messages."""
    file = file or (str(base / "SystemStructure.ssd") if base is not None else "<SSD>")
    return _from_xml(data, base, parameter_set, file)


def _model(file: str, make, *args):
    """Build a model object; its validation errors name the file."""
    try:
        return make(*args)
    except SystemDescriptionError as exc:
        raise SystemDescriptionError(f"{file}: {exc}") from None


def _named(file: str, fn, *args):
    """``fn(*args)``; an error about another file (a .ssv, .ssm) also names the SSD."""
    try:
        return fn(*args)
    except SystemDescriptionError as exc:
        if str(exc).startswith(file):
            raise
        raise SystemDescriptionError(f"{file}: {exc}") from None


def _from_xml(data, base, parameter_set, file) -> System:
    root = xmlsafe.parse(data, file)
    legacy = _legacy(root) if root.tag == xmlsafe.ROOTS["ssd"] else None
    xmlsafe.validate(root, file, "ssd")
    ctx = _Ctx(file, base)
    if not root.get("version", "").startswith("1."):
        raise SystemDescriptionError(f"{file}: SSP version {root.get('version')!r}; this reader reads SSP 1.x")
    sys_el = root.find("ssd:System", NS)
    _flat_only(sys_el, ctx)
    ctx.units = ssv.read_units(root.find("ssd:Units", NS), file)
    ctx.enumerations = ssv.read_enumerations(root.find("ssd:Enumerations", NS), file)

    # components, their FMUs and connectors
    comp_els = sys_el.findall("ssd:Elements/ssd:Component", NS)
    order, connectors, steps = [], {}, {}
    for el in comp_els:
        name = el.get("name")
        if name in ctx.fmus:
            raise SystemDescriptionError(f"{file} (line {el.sourceline}): two components named {name!r}")
        fmu = _resolve(el.get("source"), ctx, f"component {name!r} source", el.sourceline)
        ctx.fmus[name] = fmu
        ctx.infos[name] = fmu_info(fmu)
        order.append(name)
        steps[name] = _rate(el, ctx)
        for cn in el.iterfind("ssd:Connectors/ssd:Connector", NS):
            c = _connector(cn, name, ctx.infos[name], ctx)
            if (name, c.name) in connectors:
                raise SystemDescriptionError(f"{file} (line {cn.sourceline}): component {name!r} has two connectors "
                                             f"named {c.name!r}")
            connectors[(name, c.name)] = c

    # parameter values
    named = None if parameter_set is None or _is_ssv_file(parameter_set) else str(parameter_set)
    seen_names: list[str] = []
    params: dict[str, dict] = {}
    annotated: dict[str, dict] = {}
    comps = {n: None for n in order}

    def bindings(owner_el, owner: str | None):
        for pb in owner_el.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            pset, mapping, prefix = _named(file, _binding_sets, pb, ctx,
                                           f"component {owner!r}" if owner else "the system")
            seen_names.append(pset.name)
            if named is not None and pset.name != named:
                continue
            _named(file, _apply, pset, mapping, prefix, ctx, params, annotated, owner, comps)

    for el in comp_els:
        bindings(el, el.get("name"))
    bindings(sys_el, None)  # system level: takes precedence (SSP 1.0 5.2.3)
    if named is not None and named not in seen_names:
        have = sorted(set(seen_names))
        raise SystemDescriptionError(f"{file}: no parameter binding has a parameter set named {named!r} "
                                     f"(sets: {', '.join(map(repr, have)) if have else 'none'})")
    if parameter_set is not None and named is None:
        path = Path(parameter_set)
        if not path.is_file():
            raise SystemDescriptionError(f"parameter set file {str(path)!r} not found")
        pset = ssv.read_parameter_set(xmlsafe.read(path, "ssv"), str(path))
        _apply(pset, None, "", ctx, params, annotated, None, comps, strict=True)

    # connections and init bindings
    conns, binds = [], []
    for el in sys_el.iterfind("ssd:Connections/ssd:Connection", NS):
        se, sc, ee, ec = (el.get(a) for a in ("startElement", "startConnector", "endElement", "endConnector"))
        label = f"{se}.{sc} -> {ee}.{ec}"
        if se is None or ee is None:
            raise SystemDescriptionError(f"{file} (line {el.sourceline}): connection {label}: a connection to the "
                                         f"system's own connector: flat systems only")
        ends = []
        for comp, con in ((se, sc), (ee, ec)):
            if comp not in comps:
                raise SystemDescriptionError(f"{file} (line {el.sourceline}): connection {label}: no component "
                                             f"{comp!r}")
            c = connectors.get((comp, con))
            if c is None:
                raise SystemDescriptionError(f"{file} (line {el.sourceline}): connection {label}: component {comp!r} "
                                             f"has no connector {con!r} (SSP: connected connectors must be declared)")
            ends.append(c)
        a, b = ends
        if a.kind in _SOURCES and b.kind not in _SOURCES:
            src, dst = a, b
        elif b.kind in _SOURCES and a.kind not in _SOURCES:
            src, dst = b, a
        else:
            raise SystemDescriptionError(f"{file} (line {el.sourceline}): connection {label}: connectors of kinds "
                                         f"{a.kind!r} and {b.kind!r}: one must be an output (or "
                                         f"calculatedParameter), the other an input or parameter")
        label = f"{src.comp}.{src.name} -> {dst.comp}.{dst.name}"
        ts, td = src.eff_type, dst.eff_type
        if ts is not None and td is not None and _family(ts) != _family(td):
            raise SystemDescriptionError(f"{file} (line {el.sourceline}): connection {label}: connector types differ "
                                         f"({ts} -> {td})")
        factor, offset = _connection_transform(src, dst, el, ctx, label)
        marked = any(x.get("type") == INIT_BINDING_ANNOTATION for x in el.iterfind("ssd:Annotations/ssc:Annotation",
                                                                                      NS))
        con = _model(f"{file} (line {el.sourceline})", Connection, f"{src.comp}.{src.name}",
                     f"{dst.comp}.{dst.name}", factor, offset)
        if dst.kind == "parameter" or marked:
            if not con.identity:
                raise SystemDescriptionError(f"{file} (line {el.sourceline}): connection {label} into a parameter "
                                             f"(an initial value binding) with a unit conversion or transformation "
                                             f"is not supported")
            binds.append(con)
        else:
            conns.append(con)
    for a in sys_el.iterfind("ssd:Annotations/ssc:Annotation", NS):
        if a.get("type") == INIT_BINDING_ANNOTATION:
            for b in a.iterfind("imhyd:InitialValueBindings/imhyd:Binding", {"imhyd": IMHYD_NS}):
                if not b.get("source") or not b.get("target"):
                    raise SystemDescriptionError(f"{file} (line {b.sourceline}): imhyd:Binding needs source and "
                                                 f"target")
                binds.append(_model(f"{file} (line {b.sourceline})", Connection, b.get("source"), b.get("target")))
    # a parameter value that is an init binding's value at export gives way to the binding
    bound = {x.dst for x in binds}
    for comp, names in annotated.items():
        for var in names:
            if f"{comp}.{var}" in bound:
                params[comp].pop(var, None)

    # experiment
    start, stop = 0.0, 1.0
    de = root.find("ssd:DefaultExperiment", NS)
    if de is not None:
        if de.get("startTime") is not None and float(de.get("startTime")) != 0.0:
            raise SystemDescriptionError(f"{file} (line {de.sourceline}): DefaultExperiment startTime "
                                         f"{de.get('startTime')}: runs start at 0 here")
        if de.get("stopTime") is not None:
            stop = float(de.get("stopTime"))
    step = _step_size(root, legacy, ctx)
    components = tuple(_model(file, Component, n, ctx.fmus[n], params.get(n, {}), steps[n]) for n in order)
    return _model(file, System, root.get("name", "system"), components, tuple(conns), step, stop, tuple(binds))


def read_ssd(path: Path | str, *, parameter_set: str | Path | None = None) -> System:
    """Read a ``.ssd`` file (sources relative to its folder); see the module doc for ``parameter_set``."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SystemDescriptionError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    return from_xml(data, base=path.parent, parameter_set=parameter_set, file=str(path))


def read_ssp(path: Path | str, dest: Path | str, *, parameter_set: str | Path | None = None) -> System:
    """Unpack an ``.ssp`` archive into ``dest`` and read its ``SystemStructure.ssd`` (sources relative to
    the archive root).  Entries with absolute paths, ``..`` or links are refused."""
    from cosim.system.archive import safe_extract

    path, dest = Path(path), Path(dest)
    safe_extract(path, dest, f"{path} (SSP)", SystemDescriptionError)
    if not (dest / "SystemStructure.ssd").is_file():
        raise SystemDescriptionError(f"{path}: no SystemStructure.ssd in the archive")
    data = (dest / "SystemStructure.ssd").read_bytes()
    return from_xml(data, base=dest, parameter_set=parameter_set, file=f"{path}:SystemStructure.ssd")


def validate_file(path: Path | str) -> None:
    """Check an .ssd, .ssv or .ssm file, or every one of those in an .ssp archive, against the SSP 1.0
    schema (SystemDescriptionError listing the problems)."""
    path = Path(path)
    kinds = {".ssd": "ssd", ".ssv": "ssv", ".ssm": "ssm"}
    if path.suffix.lower() == ".ssp":
        try:
            with zipfile.ZipFile(path) as zf:
                for n in zf.namelist():
                    k = kinds.get(Path(n).suffix.lower())
                    if k:
                        xmlsafe.validate(xmlsafe.parse(zf.read(n), f"{path}:{n}"), f"{path}:{n}", k)
        except (zipfile.BadZipFile, OSError) as exc:
            raise SystemDescriptionError(f"{path}: not a readable SSP (zip archive): {exc}") from None
        return
    k = kinds.get(path.suffix.lower())
    if k is None:
        raise SystemDescriptionError(f"{path}: not an .ssp, .ssd, .ssv or .ssm file")
    xmlsafe.read(path, k)
