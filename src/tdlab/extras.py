"""tdlab's optional parts (its pip extras), and the one-line message when one is missing.

The core install (``pip install tdlab``) carries what a study needs: running,
saving, figures, reports, GIF encoding (Pillow).  Drawing an environment's
frames (pygame: ``tdlab render``, ``render_mode=...``) and MP4 encoding
(imageio-ffmpeg, a 160 MB ffmpeg binary) are the ``render`` extra.  Code that
needs an optional package imports it with :func:`import_optional`, at the
moment it is needed, so that a missing package costs nothing until then and
is then named with the command that installs it.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from tdlab.errors import UserError

#: The extras and the packages each adds to the core (pyproject.toml's optional-dependencies).
EXTRAS = {
    "render": ("pygame", "imageio-ffmpeg"),
    "tune": ("optuna", "cmaes"),
}
#: What the tune extra's packages are for.
TUNING = "tdlab tune"
#: What the render extra's packages are for, as the message of a missing one says it.
DRAWING = "drawing an environment's frames (tdlab render, render_mode=...)"
MP4 = "writing an .mp4"


class MissingExtra(UserError, ImportError):
    """An optional package is not installed: one line naming it and the extra that installs it.

    A :class:`UserError` (the command line prints it and exits 2, without a
    traceback) and an :class:`ImportError` (what Python code expects from a
    missing package).
    """

    def __init__(self, package: str, extra: str, purpose: str):
        super().__init__(missing_message(package, extra, purpose))
        self.name, self.package, self.extra = package, package, extra


def missing_message(package: str, extra: str, purpose: str) -> str:
    """``"<purpose> needs <package>, which ... leaves out: pip install 'tdlab[<extra>]'"``."""
    return (f"{purpose} needs {package}, which tdlab's core install leaves out: "
            f"pip install 'tdlab[{extra}]'")


def import_optional(module: str, package: str, extra: str, purpose: str) -> ModuleType:
    """Import ``module`` (from the pip package ``package``), or raise :class:`MissingExtra` naming ``extra``.

    Only the module itself being absent is reported so; an installed package
    that fails to import (a broken install, a missing system library) raises
    its own error, which says more than "not installed" would.
    """
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name is not None and exc.name.split(".")[0] != module.split(".")[0]:
            raise  # the module is there, but something it imports is not: its own message says what
        raise MissingExtra(package, extra, purpose) from None
