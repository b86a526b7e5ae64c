"""The population engine: configurations × seeds → agents → episode records.

The package's names load their modules when first used (PEP 562), so
``import tdlab.engine`` alone costs nothing.  The random streams the agents,
environments and learners draw from are below the engine, in
:mod:`tdlab.streams` (parts never import the engine: ``docs/design.md``).  See :mod:`tdlab.engine.build` for ``simulate``,
``build_agents`` and ``configuration_spaces``.
"""

from __future__ import annotations

from typing import Literal

Engine = Literal["auto", "compiled", "python"]
#: The engines a study may run on (``--engine``).
ENGINES = ("auto", "compiled", "python")

#: Names defined in :mod:`tdlab.engine.build`, loaded on first use.
_BUILD = ("build_agents", "configuration_spaces", "simulate")
#: Names defined in :mod:`tdlab.engine.spaces` (light: no numpy, numba or Gymnasium), loaded on first use.
_SPACES = ("Spaces", "uses_compiled")


def __getattr__(name: str):
    if name in _SPACES:
        from tdlab.engine import spaces

        return getattr(spaces, name)
    if name in _BUILD:
        from tdlab.engine import build

        return getattr(build, name)
    raise AttributeError(f"module 'tdlab.engine' has no attribute {name!r}")
