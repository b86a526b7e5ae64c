"""A configuration's spaces and step cap: what its agents' arrays and the run's estimate are sized by.

Light on purpose (the standard library and the table of compiled
environments, no numpy, numba or Gymnasium; the study is read by attribute,
the engine imports nothing of its schema): :func:`known_spaces`
gives the spaces of a configuration on a compiled environment from the
table alone, so that the command line can estimate a run and refuse one that
cannot fit before it imports the engine.  The engine's
:func:`tdlab.engine.build.configuration_spaces` is the full check (every
``env:`` value, Gymnasium's environments); it uses the same pieces.
"""

from __future__ import annotations

from typing import NamedTuple

from tdlab.engine import Engine
from tdlab.envs.compiled import COMPILED_ENVS
from tdlab.errors import UserError


class Spaces(NamedTuple):
    """What a configuration's environment is, known before any agent is built."""

    on_kernel: bool  # runs on the compiled engine
    obs_dim: int
    n_actions: int
    n_discrete: int | None  # size of a Discrete observation space, else None
    max_steps: int  # the step cap of an episode (the study's, else the environment's own)
    n_stats: int  # per-episode statistics the environment records


def uses_compiled(study, engine: Engine) -> bool:
    """Whether a configuration runs on the compiled engine (refusing an impossible request)."""
    available = study.env.id in COMPILED_ENVS
    if engine == "compiled" and not available:
        raise UserError(f"--engine compiled: {study.env.id} has no compiled kernel; use --engine python or auto")
    return available and engine != "python"


def check_features(study, obs_dim: int, n_discrete: int | None) -> None:
    """Refuse features that do not fit the environment's observations (or a heat map's axes)."""
    features = study.features
    if n_discrete is not None and features.kind != "discrete":
        raise UserError(f"features.kind: {study.env.id} has Discrete observations; use features.kind: discrete "
                        f"with learner.kind: tabular (got {features.kind!r})")
    if n_discrete is None and features.kind == "discrete":
        raise UserError(f"features.kind: {study.env.id} has Box observations, which are no table index; "
                        "give features (kind: bins with bins, low and high; or random_units with learner.kind: "
                        "linear); 'discrete', also the default of a tabular learner without features, is for "
                        "Discrete observations")
    if features.kind == "bins" and len(features.bins) != obs_dim:
        raise UserError(f"features.bins: {study.env.id} observations have {obs_dim} dimensions, "
                        f"got bins for {len(features.bins)}")
    heatmap = study.plots.value_heatmap
    for name, dim in (("x", heatmap.x), ("y", heatmap.y)):
        if dim is not None and dim >= obs_dim:
            raise UserError(f"plots.value_heatmap.{name}: {study.env.id} observations have dimensions "
                            f"0 … {obs_dim - 1} (got {dim})")
    if heatmap.y is not None and heatmap.x == heatmap.y:
        raise UserError(f"plots.value_heatmap: x and y must be two different dimensions (both are {heatmap.x})")


def kernel_spaces(study, spec) -> Spaces:
    """The spaces of a configuration on the compiled environment ``spec`` (its keywords already checked)."""
    kwargs = study.env.kwargs
    n_discrete = spec.n_discrete(kwargs) if spec.n_discrete else None
    obs_dim, n_actions = spec.observation_dim(kwargs), spec.action_count(kwargs)
    cap = study.env.max_episode_steps or spec.default_max_episode_steps
    return Spaces(True, obs_dim, n_actions, n_discrete, cap, len(spec.stats))


def known_spaces(study, engine: Engine) -> Spaces | None:
    """The spaces of a configuration that runs on a compiled kernel, from the table alone; else None.

    None, too, wherever the engine's check may say something first: a study
    with ``env.import`` (the user's modules run first), an unknown keyword or
    a value the shapes cannot read, no step cap, features that do not fit.
    So a refusal based on these spaces (the estimate's) is the one the
    engine's full check would reach, unless a keyword's value is refused by
    the kernel's own parameters, which only the engine checks.
    """
    if study.env.modules or engine == "python" or study.env.id not in COMPILED_ENVS:
        return None
    spec = COMPILED_ENVS[study.env.id]
    if any(key not in spec.kwargs for key in study.env_kwargs()):
        return None
    try:
        spaces = kernel_spaces(study, spec)
        if spaces.max_steps is None:
            return None
        check_features(study, spaces.obs_dim, spaces.n_discrete)
    except (UserError, TypeError, ValueError, OverflowError):
        return None
    return spaces
