"""Where numba keeps tdlab's compiled kernels.

numba's on-disk cache notices when a function's own file changes, but not when
a function it calls (in another module) changes; a stale kernel would then run
old code.  tdlab therefore keys the cache folder by a fingerprint of all of its
source files: any change to tdlab compiles afresh into a new folder, and an
unchanged install starts in seconds.  A ``NUMBA_CACHE_DIR`` set by the user
is where that folder goes (in place of ``~/.cache/tdlab``): keyed there too,
since a kernel cached by another tdlab source would otherwise load stale.

This module runs on ``import tdlab``, before any tdlab module defines a kernel,
but it does not import numba (half a second that ``tdlab --help`` must not
pay): the folder is set right after numba's first import, by whichever module
imports it (:func:`tdlab._on_import.when_imported`), or at once if numba is
loaded already.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from tdlab._on_import import when_imported


def source_fingerprint(package_dir: Path) -> str:
    """A short hash of every ``.py`` file of the package (paths and contents)."""
    digest = hashlib.sha256()
    for path in sorted(package_dir.rglob("*.py")):
        digest.update(str(path.relative_to(package_dir)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


#: The fingerprint of the source files as this process imported them (resume and Ray workers compare it).
SOURCE_FINGERPRINT = source_fingerprint(Path(__file__).resolve().parent)


def configure(numba) -> None:
    """Point ``numba``'s cache at tdlab's folder for this numba and this source (under ``NUMBA_CACHE_DIR`` if set)."""
    chosen = os.environ.get("NUMBA_CACHE_DIR")
    base = Path(chosen) if chosen else Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "tdlab"
    numba.config.CACHE_DIR = str(base / f"numba-{numba.__version__}-{SOURCE_FINGERPRINT}")


when_imported("numba", configure)
