"""``env.import``: the modules that register a user's own environments with Gymnasium.

A study that runs the user's environment names the module that registers it
(``env: {id: my_envs/Maze-v0, import: my_package.my_envs}``).  Importing a
module runs its code, so tdlab imports only what the study file names, by its
dotted module name (never a path), before the id is looked up — for every id,
also one that has a compiled kernel, on every engine and in every process that
makes the environment (a Ray worker imports it too).

The module is found on ``sys.path`` as any import would be (an installed
package, ``PYTHONPATH``), and in the folder the command runs in: that folder
is put first on ``sys.path`` for the time of the import, since the ``tdlab``
console script (unlike ``python -m``) does not put it there itself.

A module that cannot be found, raises, has a syntax error, or calls
``sys.exit()`` while it is imported is refused with one line naming it
(:class:`~tdlab.errors.UserError`, exit status 2); nothing has run yet then.
Ctrl-C (``KeyboardInterrupt``) is not caught: it stops the command as anywhere.
"""

from __future__ import annotations

import importlib
import os
import sys
from contextlib import contextmanager
from typing import Iterator

from tdlab.errors import UserError


@contextmanager
def current_folder_importable() -> Iterator[None]:
    """``os.getcwd()`` first on ``sys.path`` while the block runs (left as it was if it is there already)."""
    try:
        here = os.getcwd()
    except OSError:  # the folder was removed under the process: nothing to add
        yield
        return
    present = any(_same_folder(entry, here) for entry in sys.path)
    if not present:
        sys.path.insert(0, here)
    try:
        yield
    finally:
        if not present and here in sys.path:
            sys.path.remove(here)


def _same_folder(entry: str, folder: str) -> bool:
    """Whether a ``sys.path`` entry names ``folder`` ('' means the current folder)."""
    try:
        return os.path.abspath(entry or os.curdir) == folder
    except (OSError, ValueError):
        return False


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0][:200] if text else ""


def import_env_modules(env_spec) -> None:
    """Import every module of ``env.import`` (once per process); a failure is a :class:`UserError`."""
    for name in env_spec.modules:
        if name in sys.modules:
            continue
        with current_folder_importable():
            _import_one(name)


def _import_one(name: str) -> None:
    try:
        importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name and (name == exc.name or name.startswith(exc.name + ".")):
            raise UserError(f"env.import: cannot import {name!r} ({exc}); it must be importable from the folder "
                            "the command runs in, PYTHONPATH or an installed package") from None
        raise UserError(f"env.import: importing {name!r} raised ModuleNotFoundError: {_first_line(exc)}") from None
    except SyntaxError as exc:
        where = f"{os.path.basename(exc.filename or '?')}, line {exc.lineno}" if exc.lineno else "its source"
        raise UserError(f"env.import: {name!r} has a syntax error ({where}: {exc.msg})") from None
    except SystemExit as exc:  # the module called sys.exit() (or exit()) while it was imported
        raise UserError(f"env.import: importing {name!r} called sys.exit({_first_line(exc) or ''}); "
                        "a module named in env.import must only register environments") from None
    except Exception as exc:  # the user's module raised while it ran
        message = _first_line(exc)
        raise UserError(f"env.import: importing {name!r} raised {type(exc).__name__}"
                        + (f": {message}" if message else "")) from None
