"""From configurations to agents: each configuration's spaces and engine, every agent built, and ``simulate``.

``simulate`` decides, per configuration, whether it runs on the compiled
engine (an environment with a kernel, features it supports) or on the python
path (any other Gymnasium environment), builds every agent, runs them, and
returns the agents (with their learned state) and an :class:`EpisodeLog`.
"""


from __future__ import annotations

import gymnasium as gym
import numpy as np

from tdlab.engine import ENGINES, Engine
from tdlab.engine.agents import Agent, EpisodeLog, make_agent
from tdlab.engine.compiled_runner import Progress
from tdlab.engine.population import run_agents
from tdlab.engine.python_runner import make_env
from tdlab.engine.spaces import Spaces, check_features, kernel_spaces, uses_compiled  # noqa: F401  (light)
from tdlab.envs import require_registered
from tdlab.envs.compiled import COMPILED_ENVS
from tdlab.envs.user_modules import import_env_modules
from tdlab.errors import UserError
from tdlab.features.discrete import discrete_index



def _spaces(study) -> tuple[int, int, int | None]:
    """(observation dimension, number of actions, number of discrete observations or None)."""
    env_id = study.env.id
    import_env_modules(study.env)
    require_registered(env_id)
    try:
        env = make_env(study)
    except Exception as exc:  # gymnasium raises many types for bad ids and arguments
        raise UserError(f"env: cannot make {env_id!r}: {exc}") from None
    try:
        obs_space, act_space = env.observation_space, env.action_space
    finally:
        env.close()
    if not isinstance(act_space, gym.spaces.Discrete):
        raise UserError(f"env.id: {env_id} has a {type(act_space).__name__} action space; tdlab needs Discrete actions")
    index = discrete_index(obs_space)
    if index is not None:
        return 1, int(act_space.n), index.n_states
    if isinstance(obs_space, gym.spaces.Box) and len(obs_space.shape) == 1:
        return int(obs_space.shape[0]), int(act_space.n), None
    raise UserError(f"env.id: {env_id} has a {obs_space} observation space; the python path takes a 1-D Box "
                    "(features bins; random_units, polynomial, fourier, rbf or tiles), or a Discrete, a Tuple of "
                    "Discrete or a MultiDiscrete (features discrete: one table index)")


def configuration_spaces(study, engine: Engine = "auto") -> Spaces:
    """The spaces and step cap of a configuration's environment, refusing what cannot run.

    An environment with no step cap of its own and no ``env.max_episode_steps``
    is refused: an agent that never reaches a terminal state would never end
    its episode, and the run would never finish.
    """
    if engine not in ENGINES:
        raise UserError(f"--engine: must be one of {', '.join(ENGINES)} (got {engine!r})")
    import_env_modules(study.env)  # for every id, also one with a kernel: the study says to run them
    on_kernel = uses_compiled(study, engine)
    spec = COMPILED_ENVS.get(study.env.id)
    if on_kernel:
        spec.params(study.env.id, study.env_kwargs())  # refuse unknown keyword arguments now
        _, obs_dim, n_actions, n_discrete, cap, _ = kernel_spaces(study, spec)
    else:
        obs_dim, n_actions, n_discrete = _spaces(study)
        cap = study.env.max_episode_steps or gym.spec(study.env.id).max_episode_steps
    if cap is None:
        raise UserError(f"env.max_episode_steps: {study.env.id} has no step cap of its own; set one, so that "
                        "every episode ends even if the agent never reaches a terminal state")
    check_features(study, obs_dim, n_discrete)
    return Spaces(on_kernel, obs_dim, n_actions, n_discrete, int(cap), len(spec.stats) if spec else 0)


def build_agents(configurations: list, engine: Engine = "auto",
                 spaces: list[Spaces] | None = None) -> tuple[list[Agent], list[bool]]:
    """Every agent of the study (configuration-major), and whether each runs compiled.

    ``spaces`` (one per configuration, from :func:`configuration_spaces`) saves
    making each environment again when the caller already has them.  Agents
    that will share a compiled kernel call and sit next to each other get
    their tables (or weights, and visit counts) as rows of one block, the
    array the kernel updates: a population's tables then exist once, from the
    start (see :func:`tdlab.engine.parts.gather`).
    """
    if spaces is None:
        spaces = [configuration_spaces(c.study, engine) for c in configurations]
    # The first agent of each configuration tells its kernel and the shapes of its arrays.
    firsts, offsets, total = [], [], 0
    for configuration, space in zip(configurations, spaces):
        offsets.append(total)
        firsts.append(make_agent(total, 0, configuration, space.obs_dim, space.n_actions, space.n_discrete))
        total += configuration.study.seeds
    blocks = _blocks(configurations, spaces, firsts)
    agents: list[Agent] = []
    compiled: list[bool] = []
    for c, (configuration, space) in enumerate(zip(configurations, spaces)):
        rows = blocks.get(c)
        for seed_index in range(configuration.study.seeds):
            index = offsets[c] + seed_index
            outs = {} if rows is None else {f"{name}_out": block[row + seed_index] for name, (block, row) in rows.items()}
            if seed_index == 0:
                agent = firsts[c]
                for name, out in outs.items():
                    out[...] = getattr(agent, name[:-len("_out")])
                    setattr(agent, name[:-len("_out")], out)
            else:
                agent = make_agent(index, seed_index, configuration, space.obs_dim, space.n_actions, space.n_discrete,
                                   **outs)
            agents.append(agent)
            compiled.append(space.on_kernel)
    return agents, compiled


def _blocks(configurations, spaces, firsts) -> dict[int, dict[str, tuple[np.ndarray, int]]]:
    """Per compiled configuration: for ``w`` (and ``visits``, double Q-learning's ``w2``) the block and the row its seed 0 takes.

    Consecutive configurations with the same kernel signature share a block.
    """
    from tdlab.engine.population import kernel_signature

    runs: list[list[int]] = []
    previous = None
    for c, (space, first) in enumerate(zip(spaces, firsts)):
        signature = kernel_signature(first) if space.on_kernel else None
        if signature is None:
            previous = None
            continue
        if signature != previous:
            runs.append([])
        runs[-1].append(c)
        previous = signature
    blocks: dict[int, dict[str, tuple[np.ndarray, int]]] = {}
    for run in runs:
        n = sum(configurations[c].study.seeds for c in run)
        names = (["w"] + (["visits"] if firsts[run[0]].visits.size else [])
                 + (["w2"] if firsts[run[0]].w2.size else []))
        arrays = {name: np.empty((n,) + getattr(firsts[run[0]], name).shape) for name in names}
        row = 0
        for c in run:
            blocks[c] = {name: (arrays[name], row) for name in names}
            row += configurations[c].study.seeds
    return blocks


def simulate(agents: list[Agent], compiled: list[bool], progress: Progress | None = None) -> EpisodeLog:
    """Run every agent (training, then the greedy test phase) and log their episodes.

    Row ``k`` of the log is ``agents[k]`` (see :func:`tdlab.engine.population.run_agents`,
    which also starts agents from kept episodes and keeps checkpoints).
    """
    log = EpisodeLog.for_agents(agents, compiled)
    run_agents(agents, compiled, log, progress=progress)
    return log
