"""Run a function right after a module is imported, without importing it now (a post-import hook).

``import tdlab`` must stay cheap (``tdlab --help`` answers at once), yet two
things must happen before tdlab's own code uses two heavy libraries: numba's
cache folder is set before any kernel is defined (:mod:`tdlab._compile_cache`),
and tdlab's environments are registered with Gymnasium so that
``gymnasium.make("tdlab/…")`` works after ``import tdlab``.  :func:`when_imported`
runs such a function at once if the module is loaded already, or else right
after its first import, from whichever code imports it (PEP 369's idea).
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import sys
import threading
from typing import Callable

_HOOKS: dict[str, list[Callable[[object], None]]] = {}
_LOCK = threading.Lock()


def when_imported(name: str, hook: Callable[[object], None]) -> None:
    """Call ``hook(module)`` once module ``name`` is imported: now if it is, else right after its import."""
    with _LOCK:
        module = sys.modules.get(name)
        if module is None:
            _HOOKS.setdefault(name, []).append(hook)
            if not any(isinstance(finder, _Finder) for finder in sys.meta_path):
                sys.meta_path.insert(0, _Finder())
            return
    hook(module)


class _Loader(importlib.abc.Loader):
    """The module's own loader, then the hooks; the module keeps its own loader as ``__loader__``."""

    def __init__(self, loader, name: str):
        self.loader, self.name = loader, name

    def create_module(self, spec):
        return self.loader.create_module(spec) if hasattr(self.loader, "create_module") else None

    def exec_module(self, module) -> None:
        module.__loader__ = self.loader
        if module.__spec__ is not None:
            module.__spec__.loader = self.loader
        self.loader.exec_module(module)
        with _LOCK:
            hooks = _HOOKS.pop(self.name, [])
        for hook in hooks:
            hook(module)


class _Finder(importlib.abc.MetaPathFinder):
    """Finds nothing itself: wraps the loader the other finders give a watched module."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname not in _HOOKS:
            return None
        # The spec the import would get without this finder (a guard against finding ourselves again).
        for finder in sys.meta_path:
            if finder is self or isinstance(finder, _Finder) or not hasattr(finder, "find_spec"):
                continue
            spec = finder.find_spec(fullname, path, target)
            if spec is not None:
                if spec.loader is not None and hasattr(spec.loader, "exec_module"):
                    spec.loader = _Loader(spec.loader, fullname)
                return spec
        return None
