"""Files the way a user expects them: written atomically (a reader never sees half a file, an
interrupted write leaves the old file or none) and with the modes a plain ``open`` would give
them under the process umask (``tempfile.mkstemp`` makes 0600, ``mkdtemp`` 0700).

No third-party imports: the system-description layer (cosim/system) and the result writers use it.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["umask", "apply_umask", "atomic_write"]


def umask() -> int:
    """The process umask.  Read from /proc (Linux) where it can be: the os.umask read-and-restore
    trick sets the umask to 0 for a moment, and a file another thread creates then is
    world-writable."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    m = os.umask(0)
    os.umask(m)
    return m


def apply_umask(tmp: Path | str) -> None:
    """Give ``tmp`` (a file or a folder and everything in it) the modes a plain mkdir/open would
    have given them under the process umask: folders 0777, files 0666 (0777 when executable by
    the owner), less the umask.  Symlinks are left alone."""
    mask = umask()
    root = Path(tmp)
    if not root.is_dir():
        full = 0o777 if os.stat(root).st_mode & 0o100 else 0o666
        os.chmod(root, full & ~mask)
        return
    for dirpath, dirnames, filenames in os.walk(root):
        for name in filenames:
            p = os.path.join(dirpath, name)
            if os.path.islink(p):
                continue
            full = 0o777 if os.stat(p).st_mode & 0o100 else 0o666
            os.chmod(p, full & ~mask)
        for name in dirnames:
            p = os.path.join(dirpath, name)
            if not os.path.islink(p):
                os.chmod(p, 0o777 & ~mask)
    os.chmod(root, 0o777 & ~mask)


def atomic_write(path: Path | str, data: bytes | str | None = None, *, writer=None) -> Path:
    """Write ``path`` atomically with the umask's modes: ``data`` (bytes, or str as UTF-8), or
    ``writer(tmp_path)`` that fills a temporary file beside it (a zip archive, say).  The
    temporary file is removed if anything fails; the parent folder is created."""
    path = Path(path)
    if (data is None) == (writer is None):
        raise TypeError("atomic_write needs exactly one of data and writer")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        if writer is None:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data.encode("utf-8") if isinstance(data, str) else data)
        else:
            os.close(fd)
            writer(tmp)
        apply_umask(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
