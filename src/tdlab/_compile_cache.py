"""Where numba keeps tdlab's compiled kernels.

numba's on-disk cache notices when a function's own file changes, but not when
a function it calls (in another module) changes; a stale kernel would then run
old code.  tdlab therefore keys the cache folder by a fingerprint of all of its
source files: any change to tdlab compiles afresh into a new folder, and an
unchanged install starts in seconds.  A ``NUMBA_CACHE_DIR`` set by the user is
respected.  This module must run before any tdlab module defines a kernel.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba


def source_fingerprint(package_dir: Path) -> str:
    """A short hash of every ``.py`` file of the package (paths and contents)."""
    digest = hashlib.sha256()
    for path in sorted(package_dir.rglob("*.py")):
        digest.update(str(path.relative_to(package_dir)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


#: The fingerprint of the source files as this process imported them (resume and Ray workers compare it).
SOURCE_FINGERPRINT = source_fingerprint(Path(__file__).resolve().parent)


def configure() -> None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    numba.config.CACHE_DIR = str(base / "tdlab" / f"numba-{numba.__version__}-{SOURCE_FINGERPRINT}")


configure()
