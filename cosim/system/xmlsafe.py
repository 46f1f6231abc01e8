"""Parsing untrusted SSP files safely and validating them against the SSP 1.0 XML schemas.

* :func:`parse` refuses a document with a DOCTYPE (and so any entity declaration:
  no entity expansion, no external entities, no network), and reports a
  broken document as one :class:`SystemDescriptionError` naming the file and
  the line.
* :func:`validate` checks a parsed document against the normative SSP 1.0
  schemas shipped in ``cosim/system/schema/`` (Modelica Association, BSD
  2-clause, see the LICENSE.txt there) and raises one SystemDescriptionError
  that lists every problem, one per line, with its line number and element.

The SSD schema leaves the contents of ``ssd:ParameterValues``,
``ssd:ParameterMapping`` and annotations open (``xs:any``, lax): the schema
used here imports the SSV, SSM and SSB schemas next to the SSD one, so that an
inline ``ssv:ParameterSet`` or ``ssm:ParameterMapping`` is checked as well
(lax processing validates an element whose declaration it knows); annotations
of other tools stay unchecked.
"""
from __future__ import annotations

import functools
import re
from pathlib import Path

from lxml import etree

from cosim.system.model import SystemDescriptionError

SCHEMA_DIR = Path(__file__).resolve().parent / "schema"

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
    "ssb": "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary",
}
_SCHEMA_FILES = {
    "ssd": "SystemStructureDescription.xsd",
    "ssv": "SystemStructureParameterValues.xsd",
    "ssm": "SystemStructureParameterMapping.xsd",
    "ssb": "SystemStructureSignalDictionary.xsd",
}
#: the root element each kind of file must have
ROOTS = {
    "ssd": f"{{{NS['ssd']}}}SystemStructureDescription",
    "ssv": f"{{{NS['ssv']}}}ParameterSet",
    "ssm": f"{{{NS['ssm']}}}ParameterMapping",
}
_WHAT = {"ssd": "SSP 1.0 system structure description (.ssd)", "ssv": "SSP 1.0 parameter set (.ssv)",
         "ssm": "SSP 1.0 parameter mapping (.ssm)"}

_PARSER = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, dtd_validation=False,
                          huge_tree=False, remove_comments=False)


def short(text: str) -> str:
    """``{namespace-uri}Tag`` -> ``prefix:Tag`` for the SSP namespaces (readable messages)."""
    for p, uri in NS.items():
        text = text.replace(f"{{{uri}}}", f"{p}:")
    return text


def tag_name(el) -> str:
    return short(el.tag) if isinstance(el.tag, str) else str(el.tag)


def parse(data: bytes | str, file: str):
    """The root element of an XML document; SystemDescriptionError (naming ``file``) when it is not
    well-formed or declares a DOCTYPE / entities."""
    if isinstance(data, str):
        data = data.encode("utf-8")
    head = data[:65536].upper()
    if b"<!DOCTYPE" in head or b"<!ENTITY" in head:
        raise SystemDescriptionError(f"{file}: refusing an XML document with a DOCTYPE or ENTITY declaration "
                                     f"(untrusted input: entities are not expanded)")
    try:
        root = etree.fromstring(data, _PARSER)
    except etree.XMLSyntaxError as exc:
        line = f" (line {exc.lineno})" if getattr(exc, "lineno", None) else ""
        raise SystemDescriptionError(f"{file}: not well-formed XML{line}: {exc.msg}") from None
    info = root.getroottree().docinfo
    if info.doctype or info.internalDTD is not None or info.externalDTD is not None:
        raise SystemDescriptionError(f"{file}: refusing an XML document with a DOCTYPE or ENTITY declaration "
                                     f"(untrusted input: entities are not expanded)")
    return root


@functools.lru_cache(maxsize=1)
def schema() -> "etree.XMLSchema":
    """The SSP 1.0 schemas (SSD, SSV, SSM, SSB and, through them, SSC) as one lxml schema."""
    imports = "\n".join(f'  <xs:import namespace="{NS[k]}" schemaLocation="{(SCHEMA_DIR / f).as_uri()}"/>'
                        for k, f in _SCHEMA_FILES.items())
    doc = f'<xs:schema xmlns:xs="http://www.w3.org/2001/XMLSchema" elementFormDefault="qualified">\n' \
          f'{imports}\n</xs:schema>\n'
    return etree.XMLSchema(etree.fromstring(doc.encode()))


_QUOTED = re.compile(r"\{[^}]*\}")


def problems(root) -> list[str]:
    """Every schema violation of the document of ``root``: ``line N: message``."""
    sch = schema()
    if sch.validate(root.getroottree()):
        return []
    out = []
    for e in sch.error_log:
        msg = short(e.message)
        out.append(f"line {e.line}: {msg}")
    return out


def validate(root, file: str, kind: str = "ssd") -> None:
    """Raise one SystemDescriptionError listing every schema problem (one per line) of a
    document whose root must be the root element of ``kind`` ("ssd", "ssv" or "ssm")."""
    want = ROOTS[kind]
    if root.tag != want:
        raise SystemDescriptionError(f"{file} (line {root.sourceline}): the root element is {tag_name(root)}, "
                                     f"not {short(want)}: not an {_WHAT[kind]}")
    errs = problems(root)
    if errs:
        raise SystemDescriptionError(f"{file}: not a valid {_WHAT[kind]} ({len(errs)} problem"
                                     f"{'s' if len(errs) > 1 else ''}, SSP 1.0 XML schema):\n  "
                                     + "\n  ".join(errs))


def read(path: Path, kind: str):
    """Read, parse and validate one file; SystemDescriptionError naming it on any problem."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise SystemDescriptionError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    root = parse(data, str(path))
    validate(root, str(path), kind)
    return root
