"""``env.import``: the modules that register a user's own environments with Gymnasium.

A study that runs the user's environment names the module that registers it
(``env: {id: my_envs/Maze-v0, import: my_package.my_envs}``).  Importing a
module runs its code, so tdlab imports only what the study file names, by its
dotted module name (never a path), before the id is looked up — on every
engine and in every process that makes the environment (so a Ray worker
imports it too).  The module is found on ``sys.path`` as any import would be:
installed, or in the current folder.
"""

from __future__ import annotations

import importlib
import sys

from tdlab.errors import UserError


def import_env_modules(env_spec) -> None:
    """Import every module of ``env.import`` (once per process); a failure is a :class:`UserError`."""
    for name in env_spec.modules:
        if name in sys.modules:
            continue
        try:
            importlib.import_module(name)
        except ModuleNotFoundError as exc:
            raise UserError(f"env.import: cannot import {name!r} ({exc}); it must be importable from the "
                            "current folder or an installed package") from None
        except Exception as exc:  # the user's module raised while it ran
            message = str(exc).splitlines()[0][:200] if str(exc) else ""
            raise UserError(f"env.import: importing {name!r} raised {type(exc).__name__}: {message}") from None
