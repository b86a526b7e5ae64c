"""Refusals that need an environment's size, made before the engine (numba, the kernels) is imported.

:func:`tdlab.api.prepare` refuses an unknown ``env.id`` and a run that cannot
fit (the estimate of :mod:`tdlab.experiment.budget`) after it has imported the
engine: about a second and a half of CPU before the answer.  The command line
calls :func:`refuse_before_the_engine` first, which reaches the same refusals,
with the same messages, from what is known without the engine:

- a configuration on a compiled environment is sized from the table of
  compiled environments (:func:`tdlab.engine.spaces.known_spaces`);
- an id that is not one of them is looked up in Gymnasium's registry (this
  imports Gymnasium and numpy, nothing of the engine);
- when every configuration is sized so, the run is estimated and refused
  if its memory or its steps are beyond the limits, as ``prepare`` would.

Anything that needs more (a user's ``env.import``, a Gymnasium environment
made to read its spaces, a keyword the table does not know) is left to
``prepare``, which checks everything again: this module only answers sooner,
never differently.  A configuration with ``env:`` keywords is left to
``prepare`` too: only the kernel validates their values, and ``prepare`` says
what is wrong with a bad value before whether the run fits.
"""

from __future__ import annotations

from tdlab.engine import Engine
from tdlab.engine.spaces import known_spaces, uses_compiled
from tdlab.envs import require_registered
from tdlab.experiment.budget import estimate


def refuse_before_the_engine(configurations, engine: Engine) -> None:
    """Raise the :class:`UserError` that ``prepare`` would raise first, where it is known without the engine."""
    spaces = []
    for configuration in configurations:
        study = configuration.study
        if study.env_kwargs():
            return  # keywords only the kernel validates: its message about a bad value comes first, as in prepare
        known = known_spaces(study, engine)
        if known is not None:
            spaces.append(known)
            continue
        if study.env.modules or uses_compiled(study, engine):
            return  # the user's modules, or a kernel's keywords: the engine's check says what is wrong
        require_registered(study.env.id)
        return  # a Gymnasium environment: its spaces are known once it is made (by the engine)
    budget = estimate(configurations, spaces)
    budget.check_memory()
    budget.check_steps()
