"""Machine-file variants of a sweep point: the base machine file with some values replaced.

No physics: the values are written into a copy of the base file (TOML, the format
:func:`models.machines.load_machine` reads, docs/machines.md), which the FMUs then load by
path like any user's machine file; a varied value keeps the key and states where it comes
from (``source = "assumed"``, ``note = "sweep ..."``).
"""
from __future__ import annotations

import copy
import hashlib
import json
import os
import tempfile
import tomllib
from pathlib import Path

from cosim.errors import InputError

__all__ = ["machine_file", "machine_path", "variant", "write_variant", "to_toml"]


def machine_path(name_or_path: str) -> Path:
    """The machine file of a name (models/machines/NAME.toml) or a path."""
    from models.machines import MACHINE_DIR, ParameterError, available

    p = Path(str(name_or_path))
    if not p.suffix and p.name == str(name_or_path):
        p = MACHINE_DIR / f"{name_or_path}.toml"
        if not p.is_file():
            raise ParameterError(f"machine {str(name_or_path)!r} not found; available: {available()}")
    if not p.is_file():
        raise ParameterError(f"machine file {str(p)!r} not found")
    return p


def machine_file(name_or_path: str) -> dict:
    """The parsed TOML of a machine (by name or path)."""
    from models.machines import ParameterError

    p = machine_path(name_or_path)
    try:
        return tomllib.loads(p.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ParameterError(f"machine file {str(p)!r} cannot be read as TOML: {exc}") from None


def variant(data: dict, values: dict[str, tuple[float, str | None, bool]]) -> dict:
    """A copy of machine ``data`` with ``values``: "machine.SECTION.KEY" -> (number, unit or None
    for the file's unit, number is a factor on the base value)."""
    out = copy.deepcopy(data)
    for name, (v, unit, scale) in values.items():
        node = out
        parts = name.split(".")[1:]
        for part in parts[:-1]:
            node = node.get(part) if isinstance(node, dict) else None
        entry = node.get(parts[-1]) if isinstance(node, dict) else None
        if not (isinstance(entry, dict) and "value" in entry):
            raise InputError(f"{name}: the machine file has no value {'.'.join(parts)!r}")
        old = entry["value"]
        if scale:
            if isinstance(old, list):
                new = [float(v) * x for x in old]
            else:
                new = float(v) * old
            how = f"sweep: {v!r} x the base value {old!r} {entry.get('unit', '')}".rstrip()
        else:
            new = float(v)
            how = f"sweep: varied value (base {old!r} {entry.get('unit', '')})".rstrip()
        entry.update(value=new, source="assumed", note=how)
        entry.pop("ref", None)
        if unit is not None:
            entry["unit"] = unit
    return out


def to_toml(data: dict) -> str:
    """TOML text of machine data (nested tables; leaves are inline tables of JSON-compatible values)."""
    def leaf(v) -> str:
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {leaf(x)}" for k, x in v.items()) + " }"
        if isinstance(v, bool):
            return "true" if v else "false"
        return json.dumps(v)  # strings, numbers, lists of numbers: the same text in TOML

    lines: list[str] = []

    def emit(path: tuple[str, ...], node: dict) -> None:
        plain = {k: v for k, v in node.items() if not (isinstance(v, dict) and "value" not in v)}
        if path:
            lines.append("[" + ".".join(path) + "]")
        lines.extend(f"{k} = {leaf(v)}" for k, v in plain.items())
        for k, v in node.items():
            if k not in plain:
                emit(path + (k,), v)

    emit((), data)
    return "\n".join(lines) + "\n"


def write_variant(base: str, values: dict, folder: Path | None = None) -> Path:
    """The machine file of ``base`` with ``values`` (:func:`variant`), written once per distinct
    variant into ``folder`` (default: a folder under the temporary directory) as
    ``<hash>/<machine name>.toml``; written to a temporary name and renamed (concurrent points
    of the same variant see a complete file).  Raises InputError for an unusable value."""
    from models.machines import ParameterError, machine_from_dict

    data = variant(machine_file(base), values)
    text = to_toml(data)
    name = machine_path(base).stem
    try:
        machine_from_dict(tomllib.loads(text), name=name)
    except ParameterError as exc:
        raise InputError(f"machine {name!r} with {_show(values)}: {exc}") from None
    folder = Path(folder) if folder is not None else Path(tempfile.gettempdir()) / "imhyd-sweep-machines"
    digest = hashlib.sha1(text.encode()).hexdigest()[:16]
    target = folder / digest / f"{name}.toml"
    if not target.is_file():
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, target)
    return target


def _show(values: dict) -> str:
    return ", ".join(f"{k} = {v[0]!r}" + (f" {v[1]}" if v[1] else "") + (" (factor)" if v[2] else "")
                     for k, v in values.items())
