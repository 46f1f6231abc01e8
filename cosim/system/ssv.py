"""SSP 1.0 parameter sets (SSV, ``ssv:ParameterSet``) and parameter mappings (SSM,
``ssm:ParameterMapping``), as files or inline in an SSD; units and enumerations.

Reading gives plain data (:class:`ParameterSet`, :class:`ParameterMapping`);
which values reach which FMU variable, with which type and unit conversion, is
decided by :mod:`cosim.system.ssp`.  Writing gives an lxml element or the bytes
of a ``.ssv`` file.  Every error names the file, the line and the parameter.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from lxml import etree

from cosim.system import units as U
from cosim.system.model import SystemDescriptionError
from cosim.system.xmlsafe import NS

#: our annotations (``ssc:Annotation type=...``) carry elements of this namespace
IMHYD_NS = "urn:imhydraulics:ssp:1"
#: annotation type of an initial value binding (System.init_bindings): on the ssd:System
#: (the list of bindings), on an ssv:Parameter (its value is the binding's source value at export)
#: and, in files of earlier versions of this module, on an ssd:Connection into a parameter connector
INIT_BINDING_ANNOTATION = "org.imhydraulics.initialization"

TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")


def q(prefix: str, tag: str) -> str:
    return f"{{{IMHYD_NS if prefix == 'imhyd' else NS[prefix]}}}{tag}"


# ----------------------------------------------------------------------------- data
@dataclass
class Value:
    """One ``ssv:Parameter``."""

    name: str
    type: str  #: Real | Integer | Boolean | String | Enumeration | Binary
    value: object  #: float, int, bool, str (Enumeration: the item name as written), bytes (Binary)
    unit: str | None = None
    enumeration: str | None = None  #: ssv:Enumeration name attribute
    line: int | None = None
    bound_from: str | None = None  #: "component.variable" whose value this is (our init-binding annotation)


@dataclass
class ParameterSet:
    name: str
    values: list[Value]
    file: str  #: where it was read ("x.ssd" for an inline set, "resources/a.ssv")
    line: int | None = None
    units: dict[str, U.Unit] = field(default_factory=dict)
    enumerations: dict[str, dict[str, int]] = field(default_factory=dict)


@dataclass
class Transformation:
    """A transformation of the GTransformationChoice (SSP 1.0 4.5.2)."""

    kind: str  #: linear | boolean | integer | enumeration
    factor: float = 1.0
    offset: float = 0.0
    mapping: dict = field(default_factory=dict)  #: source value -> target value (mapping kinds)
    line: int | None = None

    def apply(self, value, what: str):
        """The transformed value; SystemDescriptionError naming ``what`` for a value of the wrong type."""
        if self.kind == "linear":
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise SystemDescriptionError(f"{what}: a LinearTransformation applies to Real values, "
                                             f"not {value!r}")
            return self.factor * float(value) + self.offset
        if self.kind == "boolean" and not isinstance(value, bool):
            raise SystemDescriptionError(f"{what}: a BooleanMappingTransformation applies to Boolean values, "
                                         f"not {value!r}")
        if self.kind == "integer" and (isinstance(value, bool) or not isinstance(value, int)):
            raise SystemDescriptionError(f"{what}: an IntegerMappingTransformation applies to Integer or "
                                         f"Enumeration values, not {value!r}")
        return self.mapping.get(value, value)


@dataclass
class MappingEntry:
    source: str
    target: str
    suppress_unit_conversion: bool = False
    transformation: Transformation | None = None
    line: int | None = None


@dataclass
class ParameterMapping:
    entries: list[MappingEntry]
    file: str


# ----------------------------------------------------------------------------- reading
def _bool(text: str) -> bool:
    return text.strip() in ("true", "1")


def _double(text: str) -> float:
    t = text.strip()
    special = {"INF": math.inf, "+INF": math.inf, "-INF": -math.inf, "NaN": math.nan}
    return special[t] if t in special else float(t)


def read_units(el, file: str) -> dict[str, U.Unit]:
    """``name -> Unit`` of an ssd:Units / ssv:Units element (None: no units)."""
    out: dict[str, U.Unit] = {}
    if el is None:
        return out
    for u in el.iterfind("ssc:Unit", NS):
        name = u.get("name")
        if name in out:
            raise SystemDescriptionError(f"{file} (line {u.sourceline}): unit {name!r} is defined twice")
        bu = u.find("ssc:BaseUnit", NS)
        try:
            out[name] = U.from_base_unit_attributes(name, bu.attrib if bu is not None else {})
        except ValueError as exc:
            raise SystemDescriptionError(f"{file} (line {u.sourceline}): unit {name!r}: {exc}") from None
    return out


def read_enumerations(el, file: str) -> dict[str, dict[str, int]]:
    """``enumeration name -> {item name: value}`` of an ssd:Enumerations / ssv:Enumerations element."""
    out: dict[str, dict[str, int]] = {}
    if el is None:
        return out
    for e in el.iterfind("ssc:Enumeration", NS):
        out[e.get("name")] = {i.get("name"): int(i.get("value")) for i in e.iterfind("ssc:Item", NS)}
    return out


def read_transformation(parent, file: str) -> Transformation | None:
    """The ssc:*Transformation child of a connection or mapping entry (None if it has none)."""
    for child in parent:
        if not isinstance(child.tag, str) or not child.tag.startswith(f"{{{NS['ssc']}}}"):
            continue
        local = etree.QName(child).localname
        line = child.sourceline
        if local == "LinearTransformation":
            return Transformation("linear", float(child.get("factor", "1")), float(child.get("offset", "0")),
                                  line=line)
        if local in ("BooleanMappingTransformation", "IntegerMappingTransformation",
                     "EnumerationMappingTransformation"):
            conv = {"BooleanMappingTransformation": _bool, "IntegerMappingTransformation": int,
                    "EnumerationMappingTransformation": str}[local]
            mapping = {}
            for m in child.iterfind("ssc:MapEntry", NS):
                src = conv(m.get("source"))
                if src in mapping:
                    raise SystemDescriptionError(f"{file} (line {m.sourceline}): {local} maps source "
                                                 f"{m.get('source')!r} twice")
                mapping[src] = conv(m.get("target"))
            kind = {"BooleanMappingTransformation": "boolean", "IntegerMappingTransformation": "integer",
                    "EnumerationMappingTransformation": "enumeration"}[local]
            return Transformation(kind, mapping=mapping, line=line)
    return None


def _annotation_source(p) -> str | None:
    for a in p.iterfind("ssv:Annotations/ssc:Annotation", NS):
        if a.get("type") == INIT_BINDING_ANNOTATION:
            for c in a:
                if isinstance(c.tag, str) and c.get("source"):
                    return c.get("source")
    return None


def read_parameter_set(el, file: str) -> ParameterSet:
    """A :class:`ParameterSet` from an (already validated) ssv:ParameterSet element."""
    values = []
    seen = set()
    for p in el.iterfind("ssv:Parameters/ssv:Parameter", NS):
        name = p.get("name")
        where = f"{file} (line {p.sourceline}): parameter {name!r} of parameter set {el.get('name')!r}"
        if name in seen:
            raise SystemDescriptionError(f"{where} is given twice")
        seen.add(name)
        t = next((c for c in p if isinstance(c.tag, str) and c.tag.startswith(f"{{{NS['ssv']}}}")
                  and etree.QName(c).localname in TYPES), None)
        if t is None:  # the schema requires one; a document not validated
            raise SystemDescriptionError(f"{where} has no value element (ssv:Real, ssv:Integer, ...)")
        typ = etree.QName(t).localname
        raw = t.get("value")
        try:
            if typ == "Real":
                v = _double(raw)
            elif typ == "Integer":
                v = int(raw)
            elif typ == "Boolean":
                v = _bool(raw)
            elif typ == "Binary":
                v = bytes.fromhex(raw)
            else:
                v = raw
        except (TypeError, ValueError):
            raise SystemDescriptionError(f"{where}: {raw!r} is not a valid {typ} value") from None
        values.append(Value(name, typ, v, t.get("unit") if typ == "Real" else None,
                            t.get("name") if typ == "Enumeration" else None, p.sourceline, _annotation_source(p)))
    return ParameterSet(el.get("name", ""), values, file, el.sourceline,
                        read_units(el.find("ssv:Units", NS), file),
                        read_enumerations(el.find("ssv:Enumerations", NS), file))


def read_parameter_mapping(el, file: str) -> ParameterMapping:
    """A :class:`ParameterMapping` from an (already validated) ssm:ParameterMapping element."""
    entries, targets = [], {}
    for m in el.iterfind("ssm:MappingEntry", NS):
        tgt = m.get("target")
        if tgt in targets:  # SSP 1.0 7.1: implementations MUST NOT map multiple parameters to the same name
            raise SystemDescriptionError(f"{file} (line {m.sourceline}): parameters {targets[tgt]!r} and "
                                         f"{m.get('source')!r} are both mapped to {tgt!r}")
        targets[tgt] = m.get("source")
        entries.append(MappingEntry(m.get("source"), tgt, _bool(m.get("suppressUnitConversion", "false")),
                                    read_transformation(m, file), m.sourceline))
    return ParameterMapping(entries, file)


def apply_mapping(pset: ParameterSet, mapping: ParameterMapping | None) -> list[tuple[str, Value, MappingEntry | None]]:
    """``(target name, value, entry)`` of every value a binding applies: all values by their own
    names without a mapping; with one, only the mapped values, by their mapped-to names
    (SSP 1.0 5.2.3: "Non-mapped parameter values are not applied")."""
    if mapping is None:
        return [(v.name, v, None) for v in pset.values]
    by_name = {v.name: v for v in pset.values}
    out = []
    for e in mapping.entries:
        v = by_name.get(e.source)
        if v is not None:
            out.append((e.target, v, e))
    return out


# ----------------------------------------------------------------------------- writing
def format_double(v: float) -> str:
    """xs:double text of a float (NaN, INF, -INF as XML Schema spells them)."""
    v = float(v)
    if math.isnan(v):
        return "NaN"
    if math.isinf(v):
        return "INF" if v > 0 else "-INF"
    return repr(v)


def python_type(value) -> str:
    if isinstance(value, bool):
        return "Boolean"
    if isinstance(value, int):
        return "Integer"
    if isinstance(value, float):
        return "Real"
    return "String"


def value_text(typ: str, value) -> str:
    if typ == "Real":
        return format_double(value)
    if typ == "Integer":
        return str(int(value))
    if typ == "Boolean":
        return "true" if value else "false"
    return str(value)


def parameter_element(parent, name: str, typ: str, value, unit: str | None = None,
                      enumeration: str | None = None, bound_from: str | None = None):
    """Append one ssv:Parameter to ``parent`` (an ssv:Parameters element)."""
    p = etree.SubElement(parent, q("ssv", "Parameter"), name=name)
    t = etree.SubElement(p, q("ssv", typ), value=value_text(typ, value))
    if unit and typ == "Real":
        t.set("unit", unit)
    if enumeration and typ == "Enumeration":
        t.set("name", enumeration)
    if bound_from:
        a = etree.SubElement(etree.SubElement(p, q("ssv", "Annotations")), q("ssc", "Annotation"),
                             type=INIT_BINDING_ANNOTATION)
        etree.SubElement(a, q("imhyd", "InitialValueOf"), source=bound_from)
    return p


def _definitions_element(parent, tag: str, child: str, definitions: dict, fill):
    """Append a ``tag`` element ("prefix:local") with one ssc:``child`` per name of
    ``definitions`` (sorted by name), each filled by ``fill(element, definition)``; None (and
    nothing appended) when there are none."""
    if not definitions:
        return None
    prefix, local = tag.split(":")
    el = etree.SubElement(parent, q(prefix, local))
    for name in sorted(definitions):
        fill(etree.SubElement(el, q("ssc", child), name=name), definitions[name])
    return el


def _unit_definition(el, unit: U.Unit) -> None:
    etree.SubElement(el, q("ssc", "BaseUnit"), **unit.base_unit_attributes())


def _enumeration_items(el, items: dict[str, int]) -> None:
    for item, value in items.items():
        etree.SubElement(el, q("ssc", "Item"), name=item, value=str(int(value)))


def units_element(parent, tag: str, units: dict[str, U.Unit]):
    """Append a Units element (``tag`` "ssd:Units" or "ssv:Units") with one ssc:Unit per unit."""
    return _definitions_element(parent, tag, "Unit", units, _unit_definition)


def enumerations_element(parent, tag: str, enumerations: dict[str, dict[str, int]]):
    return _definitions_element(parent, tag, "Enumeration", enumerations, _enumeration_items)


NSMAP_SSV = {"ssv": NS["ssv"], "ssc": NS["ssc"], "imhyd": IMHYD_NS}


def parameter_set_element(name: str, rows, units: dict[str, U.Unit] | None = None,
                          enumerations: dict[str, dict[str, int]] | None = None, parent=None):
    """An ssv:ParameterSet (appended to ``parent`` if given) of ``rows``:
    ``(name, type, value, unit, enumeration, bound_from)``; ``units``/``enumerations``
    referenced by the rows go into the set's own Units/Enumerations (file scope, for a .ssv file)."""
    if parent is None:
        ps = etree.Element(q("ssv", "ParameterSet"), nsmap=NSMAP_SSV)
    else:
        ps = etree.SubElement(parent, q("ssv", "ParameterSet"))
    ps.set("version", "1.0")
    ps.set("name", name)
    params = etree.SubElement(ps, q("ssv", "Parameters"))
    for row in rows:
        parameter_element(params, *row)
    enumerations_element(ps, "ssv:Enumerations", enumerations or {})
    units_element(ps, "ssv:Units", units or {})
    return ps


def to_bytes(root) -> bytes:
    etree.indent(root, space="  ")
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)
