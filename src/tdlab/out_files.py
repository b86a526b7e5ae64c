"""Files a command writes for the user (a policy, a report): checked before any work, written whole or not at all.

``check_out_file`` refuses an ``--out`` with the wrong extension, a folder, a
symbolic link, anything else that is not a regular file, a path under a file,
or an existing file without ``--force`` — before anything runs.  So ``--force``
only ever replaces a regular file: never a folder, a link, nor what a link
points to.  ``write_atomically`` writes a hidden temporary file beside the target,
syncs it, gives it the usual permissions and renames it into place, so an
interrupted write never leaves a half-written file under the user's name.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from tdlab.errors import UserError


def check_out_file(out_path: str | Path, suffixes: tuple[str, ...], what: str, force: bool = False) -> Path:
    """``out_path`` as a Path, or a :class:`UserError` naming what is wrong with it."""
    path = Path(out_path)
    if path.suffix.lower() not in suffixes:
        raise UserError(f"--out {path}: {what} needs a name ending in {suffixes[0]} (got {path.suffix or 'none'!r})")
    if path.is_symlink():
        raise UserError(f"--out {path}: is a symbolic link; tdlab replaces only a regular file, so give "
                        "another name (the link and what it points to are left as they are)")
    if path.is_dir():
        raise UserError(f"--out {path}: is a folder; give a file name ending in {suffixes[0]}")
    if path.exists() and not path.is_file():
        raise UserError(f"--out {path}: is not a regular file (a device, a pipe or a socket); give another name")
    if path.exists() and not force:
        raise UserError(f"--out {path}: the file exists; choose another name or pass --force to replace it")
    if path.parent.exists() and not path.parent.is_dir():
        raise UserError(f"--out {path}: {path.parent} is not a folder")
    return path


def write_atomically(path: Path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to a hidden temporary file beside ``path``, then rename it into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    try:
        with os.fdopen(handle, "w", encoding=encoding) as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)  # mkstemp makes it private; the user's file gets the usual permissions
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)
    return path
