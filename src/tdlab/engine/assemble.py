"""Assemble the kernel of a combination of parts: write its module once, import it, let numba cache it.

The module is the chosen parts' bindings (``from <part module> import <fn> as
<contract name>``, the constants, and a view function per role: agent i's
tuple of the part's arrays) followed by the loop of :mod:`tdlab.engine.loop`.  It is written into
numba's cache folder (which is keyed by tdlab's source fingerprint, see
:mod:`tdlab._compile_cache`), under a name made from the combination and a hash
of its text, so numba's on-disk cache of it stays valid from one run to the
next: a second run of a study loads its compiled kernel instead of compiling it.

A file is never rewritten once it exists (numba keys its cache on the file's
modification time); processes that assemble the same kernel at once each write
a temporary file and link it into place, and the loser drops its own.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import warnings
from pathlib import Path
from types import ModuleType

import numba

from tdlab.engine.parts import CONTRACT, Part, PartSet

LOOP_SOURCE = Path(__file__).with_name("loop.py")
LOOP_MARKER = "# LOOP:"

_ASSEMBLED: dict[str, ModuleType] = {}


def _views(role: str, n_arrays: int) -> str:
    """Agent i's tuple of a part's arrays; inlined at numba IR level (it returns arrays: see the parts' note)."""
    items = "".join(f"arrays[{j}][i], " for j in range(n_arrays))
    return f"\n\n@njit(cache=True, inline=\"always\")\ndef {role}_views(arrays, i):\n    return ({items})\n"


def _bindings(part: Part) -> list[str]:
    names = CONTRACT[part.role]
    return [f"from {part.module} import {part.binding(name)} as {name}" for name in names]


def source(parts: PartSet, n_stats: int, n_actions: int, obs_dim: int) -> str:
    """The text of the assembled module for ``parts`` (an environment with ``n_stats`` statistics).

    ``n_actions`` and ``obs_dim`` are constants of the module: the kernel runs agents with that
    many actions and that observation size only (it refuses others), and its loops over actions
    and observation dimensions compile with a known trip count.
    """
    loop = LOOP_SOURCE.read_text()
    body = loop[loop.index(LOOP_MARKER):]
    lines = [f'"""tdlab kernel {parts.key}: assembled by tdlab.engine.assemble from tdlab/engine/loop.py; '
             'do not edit."""', "", "from numba import njit", ""]
    for part in parts.roles:
        lines += _bindings(part)
    lines += ["", f"N_STATS = {int(n_stats)}", f"N_ACTIONS = {int(n_actions)}", f"OBS_DIM = {int(obs_dim)}"]
    text = "\n".join(lines) + "\n"
    for part in (parts.scale, parts.encoder, parts.learner, parts.rule):
        text += _views(part.role, part.n_arrays)
    return text + "\n\n" + body


STEP_FUNCTIONS = '''

@njit(cache=True)
def behaviour_values(w, R, S, phi, L, q):
    """The rule's q(s, ·) with the learner's ``values`` (the loop's ``rule_values`` call)."""
    rule_values(values, w, R, S, phi, L, q)


@njit(cache=True)
def learn_step(w, R, S, Z, L, a, phi, phi_next, q, q_next, a_next, reward, gamma, ends, alpha, epsilon, rng):
    """The rule's update of one transition with the learner's functions (the loop's ``learn`` call)."""
    return learn(value, values, update, trace_visit, trace_update, trace_dutch, w, R, S, Z, L, a, phi, phi_next,
                 q, q_next, a_next, reward, gamma, ends, alpha, epsilon, rng)


@njit(cache=True)
def start_episode(S, Z):
    """The rule's ``episode_start`` with the learner's ``trace_clear`` (the loop's call at each episode)."""
    episode_start(trace_clear, S, Z)
'''


def step_source(learner: Part, rule: Part) -> str:
    """The text of the python path's step module for a learner and a rule (the loop's two calls that pass parts)."""
    lines = [f'"""tdlab step {learner.name}-{rule.name}: assembled by tdlab.engine.assemble; do not edit."""', "",
             "from numba import njit", ""]
    lines += _bindings(learner) + _bindings(rule)
    return "\n".join(lines) + "\n" + STEP_FUNCTIONS


def step_module(learner: Part, rule: Part) -> ModuleType:
    """The python path's step module of ``learner`` and ``rule``: ``behaviour_values``, ``learn_step``, ``start_episode``.

    The rule's ``rule_values`` and ``learn`` take the learner's functions as
    arguments; the kernel passes its own bindings, and this module does the
    same for the python path, so both call the same functions the same way
    (and numba caches the module like a kernel).
    """
    return _load(f"tdlab_step_{learner.name}_{rule.name}", step_source(learner, rule))


def _folder() -> Path:
    folder = Path(numba.config.CACHE_DIR or Path.home() / ".cache" / "tdlab") / "kernels"
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _write_once(path: Path, text: str) -> None:
    if path.exists():
        return
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    temporary.write_text(text)
    try:
        os.link(temporary, path)
    except FileExistsError:
        pass
    finally:
        temporary.unlink()


def kernel_module(parts: PartSet, n_stats: int, n_actions: int, obs_dim: int) -> ModuleType:
    """The assembled kernel module of ``parts`` for agents of ``n_actions`` actions and observations of ``obs_dim``.

    Written and imported once per process (its ``run_population``).
    """
    key = f"{parts.key.replace('-', '_')}_a{int(n_actions)}_o{int(obs_dim)}"
    return _load(f"tdlab_kernel_{key}", source(parts, n_stats, n_actions, obs_dim))


def _load(stem: str, text: str) -> ModuleType:
    """Write ``text`` once as ``<stem>_<hash>.py`` in the kernels folder and import it (once per process)."""
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    name = f"{stem}_{digest}"
    if name in _ASSEMBLED:
        return _ASSEMBLED[name]
    path = _folder() / f"{name}.py"
    _write_once(path, text)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", numba.NumbaWarning)
        spec.loader.exec_module(module)
    _ASSEMBLED[name] = module
    return module
