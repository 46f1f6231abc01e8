"""Unpacking archives that may come from anyone (FMUs, SSPs) without trusting them.

:func:`check_archive` refuses, before anything is written, an entry with an absolute
path, a drive letter, a ``..`` component or a symbolic link (it could write outside the
target folder), more than :data:`MAX_FILES` entries, or more than :data:`MAX_BYTES`
unpacked (a zip bomb); :func:`safe_extract` then extracts.  :func:`refuse_doctype`
refuses XML with a DOCTYPE (entity declarations: expansion bombs, external entities).
"""
from __future__ import annotations

import stat
import zipfile
from pathlib import Path, PurePosixPath, PureWindowsPath

#: largest number of entries and unpacked size accepted (our biggest FMU: ~60 files, 5 MB)
MAX_FILES = 20_000
MAX_BYTES = 2 * 1024**3


def check_archive(zf: zipfile.ZipFile, what: str, error=ValueError) -> None:
    """Raise ``error`` naming ``what`` and the entry when the archive is not safe to unpack."""
    infos = zf.infolist()
    if len(infos) > MAX_FILES:
        raise error(f"{what}: {len(infos)} entries in the archive (more than {MAX_FILES}): refused")
    total = 0
    for info in infos:
        name = info.filename
        p, w = PurePosixPath(name), PureWindowsPath(name)
        if p.is_absolute() or w.is_absolute() or w.drive or name.startswith(("/", "\\")):
            raise error(f"{what}: archive entry {name!r} has an absolute path: refused")
        if ".." in p.parts or ".." in w.parts:
            raise error(f"{what}: archive entry {name!r} climbs out of the archive ('..'): refused")
        if stat.S_ISLNK(info.external_attr >> 16):
            raise error(f"{what}: archive entry {name!r} is a symbolic link: refused")
        total += info.file_size
        if total > MAX_BYTES:
            raise error(f"{what}: unpacks to more than {MAX_BYTES // 1024**2} MiB: refused")


def safe_extract(path: Path | str, dest: Path | str, what: str, error=ValueError) -> Path:
    """Check (:func:`check_archive`) and extract ``path`` into ``dest``."""
    path, dest = Path(path), Path(dest)
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise error(f"{what}: not a readable zip archive ({exc})") from None
    with zf:
        check_archive(zf, what, error)
        dest.mkdir(parents=True, exist_ok=True)
        try:
            zf.extractall(dest)
        except (zipfile.BadZipFile, OSError, EOFError) as exc:  # truncated, CRC error
            raise error(f"{what}: cannot be unpacked ({exc})") from None
    return dest


def refuse_doctype(data: bytes, what: str, error=ValueError) -> None:
    """XML of an untrusted file must not declare a DOCTYPE (no entities, no external references)."""
    head = data[:65536].lower()
    if b"<!doctype" in head or b"<!entity" in head:
        raise error(f"{what}: XML with a DOCTYPE or entity declarations is refused (untrusted file)")
