"""The python path: any Gymnasium environment, stepped one agent at a time.

Slower than the compiled engine but general: any registered environment with a
Box or Discrete observation space and a Discrete action space.  The learners,
ε-greedy and random streams are the same compiled functions the engine uses
(:mod:`tdlab.learners.td`), so the arithmetic of an update is identical.  The
environment draws its own randomness from a seed derived from the agent's
stream (``env.reset(seed=…)`` on the first episode).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from tdlab.engine.agents import Agent, EpisodeLog
from tdlab.engine.assemble import step_module
from tdlab.engine.compiled_runner import Progress
from tdlab.engine.episodes import EVAL, TRAIN, episode_slot
from tdlab.engine.parts import parts_of
from tdlab.streams import STREAM_EVAL_ENV_SEED, env_seed
from tdlab.envs.compiled import COMPILED_ENVS
from tdlab.envs.user_modules import import_env_modules
from tdlab.exploration.schedules import VISITS, encode, epsilon_at
from tdlab.features import tiles
from tdlab.features.discrete import discrete_index
from tdlab.learners import td


#: MountainCar-v0 keyword arguments that only tdlab's kernel takes (Gymnasium's class does not).
TDLAB_MOUNTAIN_CAR_KEYS = {"reward", "potential_scale", "potential_gamma", "terminate_at_goal"}


def make_env(study, render_mode: str | None = None) -> gym.Env:
    """``gymnasium.make`` of a study's env, with its step cap and keyword arguments.

    ``MountainCar-v0`` with tdlab's ``reward`` option (which Gymnasium's class
    does not take) is made as ``tdlab/MountainCarHills-v0`` on the standard
    terrain and bounds: the same dynamics to the last bit and the same seeded
    resets (tested), plus the reward variant.
    """
    import_env_modules(study.env)
    env_id, kwargs = study.env.id, study.env_kwargs()
    cap = study.env.max_episode_steps
    if env_id == "MountainCar-v0" and set(kwargs) & TDLAB_MOUNTAIN_CAR_KEYS:
        env_id = "tdlab/MountainCarHills-v0"
        kwargs = {"terrain": "mountaincar", "min_position": -1.2, "max_position": 0.6, "max_speed": 0.07,
                  "goal_position": 0.5, **kwargs}
        cap = cap or gym.spec("MountainCar-v0").max_episode_steps
    if cap is not None:
        kwargs["max_episode_steps"] = cap
    if render_mode is not None:  # only when asked: a user's env need not take the argument
        kwargs["render_mode"] = render_mode
    return gym.make(env_id, **kwargs)


class Featurizer:
    """Observation → the learner's input: dense features x or active tiles (linear learner), or a table index.

    It calls the compiled engine's own scaling and encoder parts with this
    agent's arrays (see :mod:`tdlab.engine.parts`), so both engines compute the
    same features; a Discrete, Tuple or MultiDiscrete observation is turned into
    its table index by :func:`tdlab.features.discrete.discrete_index`.

    With tile coding ``x`` is the int64 array of the ``tilings`` active tile
    indices, computed by :func:`tdlab.features.tiles.active_tiles` (the function
    the kernel's tiles part calls, with its scratch in this object);
    ``insert`` says whether new tiles enter the agent's index hash table (while
    learning) or are only looked up (evaluation, a trained agent).
    """

    def __init__(self, agent: Agent, observation_space: gym.Space | None = None):
        self.features = agent.study.features
        self.agent = agent
        self.discrete = None
        self.tile_coding = coding = agent.tile_coding
        if coding is not None:
            n = agent.iht_keys.shape[1]  # obs_dim + 1 coordinates per tile
            self._tiles_F = (coding.tiles, coding.widths, agent.iht_keys, agent.iht_slots, agent.iht_counts,
                             np.zeros(n - 1, dtype=np.int64), np.zeros(n, dtype=np.int64))
            return
        if self.features.kind == "discrete":
            if observation_space is None:
                env = make_env(agent.study)
                observation_space = env.observation_space
                env.close()
            self.discrete = discrete_index(observation_space)
            return
        parts = parts_of(agent)
        self.dense = agent.dense is not None
        self._scale, self._N = parts.scale.function("scale_obs"), parts.scale.views([agent])
        self._encode, self._F = parts.encoder.function("encode"), parts.encoder.views([agent])
        self._scratch = np.zeros(agent.obs_dim)

    def tiles_encoder(self) -> tuple:
        """The tiles encoder's argument tuple ``F`` of this agent (:func:`tdlab.features.tiles.encode`); tile coding only."""
        return self._tiles_F

    def __call__(self, obs, x: np.ndarray, insert: bool = False) -> int:
        """The table index of ``obs``, or 0 after writing its features (or active tiles) into ``x``."""
        if self.discrete is not None:
            return self.discrete(obs)
        obs = np.ascontiguousarray(obs, dtype=np.float64).reshape(-1)
        if self.tile_coding is not None:
            tiles.encode(obs, self._tiles_F, x, insert)
            return 0
        if self._scratch.shape[0] != obs.shape[0]:
            self._scratch = np.zeros(obs.shape[0])
        phi = self._encode(self._scale(obs, self._N, self._scratch), self._F, x, insert)
        return 0 if self.dense else int(phi)


def _state_of(env: gym.Env) -> np.ndarray:
    """The float64 state vector of a Gymnasium env whose dynamics tdlab also compiles."""
    return np.asarray(env.unwrapped.state, dtype=np.float64).reshape(-1)


def _params_of(env: gym.Env, compiled, study) -> np.ndarray:
    """The kernel parameters of a tdlab env (its own), or built from the study's keyword arguments."""
    params = getattr(env.unwrapped, "params", None)
    return params if params is not None else compiled.params(study.env.id, study.env_kwargs())


#: Episodes of one agent buffered before they are handed to the log as one block.
BLOCK_EPISODES = 256


class EpisodeBuffer:
    """One agent's finished episodes, handed to the log in blocks of ``size`` (``EpisodeLog.add_block``)."""

    def __init__(self, log: EpisodeLog, row: int, stat_names, size: int | None = None):
        size = BLOCK_EPISODES if size is None else size
        self.log, self.rows, self.names, self.size = log, np.array([row], dtype=np.int64), tuple(stat_names), size
        self.first = 0
        self.returns = np.full((1, size), np.nan)
        self.discounted = np.full((1, size), np.nan)
        self.lengths = np.zeros((1, size), dtype=np.int64)
        self.epsilons = np.full((1, size), np.nan)
        self.stats = {name: np.full((1, size), np.nan) for name in self.names}
        self.filled = 0

    def add(self, e: int, G: float, discounted: float, length: int, epsilon: float, stats: np.ndarray) -> None:
        """Episode ``e`` finished (episodes come in order, from ``first`` on)."""
        j = e - self.first
        if j >= self.size:
            self.flush(e)
            j = 0
        self.returns[0, j], self.discounted[0, j], self.lengths[0, j], self.epsilons[0, j] = G, discounted, length, epsilon
        for i, name in enumerate(self.names):
            self.stats[name][0, j] = stats[i]
        self.filled = j + 1

    def flush(self, next_first: int | None = None) -> None:
        """Hand the buffered episodes to the log; the next block starts at ``next_first``."""
        m = self.filled
        if m:
            self.log.add_block(self.rows, self.first, self.returns[:, :m], self.discounted[:, :m],
                               self.lengths[:, :m], self.epsilons[:, :m], {n: v[:, :m] for n, v in self.stats.items()})
        self.first = self.first + self.size if next_first is None else next_first
        for array in (self.returns, self.discounted, self.epsilons, *self.stats.values()):
            array.fill(np.nan)
        self.lengths.fill(0)
        self.filled = 0


def run_agent_python(agent: Agent, log: EpisodeLog, row: int, progress: Progress | None = None) -> None:
    """Train (with evaluation episodes, if any) then test one agent on its Gymnasium env; fill ``log`` row ``row``.

    Finished episodes are handed to the log in blocks of :data:`BLOCK_EPISODES`.

    Evaluation episodes run on a second instance of the environment with a seed
    of their own, so the training episodes are the same with or without them.
    """
    study = agent.study
    env = make_env(study)
    eval_env = make_env(study) if study.evaluation is not None else None
    featurize = Featurizer(agent, env.observation_space)
    linear = study.learner.kind == "linear"
    parts = parts_of(agent)
    # The kernel's own calls: the rule's values and update, made with the learner's functions.
    step = step_module(parts.learner, parts.rule)
    values, learn = step.behaviour_values, step.learn_step
    L = parts.learner.views([agent])
    R = parts.rule.views([agent])
    tiled = agent.tile_coding is not None  # phi: the active tiles' indices
    chooses_next_first = parts.rule.function("CHOOSES_NEXT_FIRST")
    uses_traces = parts.rule.function("USES_TRACES")
    gamma = study.learner.gamma
    truncation_ends = study.learner.truncation == "terminal"
    alpha_kind, alpha_params = encode(study.learner.alpha, study.episodes)
    by_visits = alpha_kind == VISITS
    eps_kind, eps_params = encode(study.exploration.epsilon, study.episodes)
    every, n_eval = study.evaluation_schedule
    w, rng = agent.w, agent.rng
    if tiled:
        x, x_next = (np.zeros(agent.tile_coding.tilings, dtype=np.int64) for _ in range(2))
    else:
        n_dense = w.shape[1] if linear else 1
        x, x_next = np.zeros(n_dense), np.zeros(n_dense)
    q, q_next = np.zeros(agent.n_actions), np.zeros(agent.n_actions)
    scratch = parts.rule.function("rule_scratch")(agent.n_actions)
    Z = parts.learner.function("trace_new")(w, uses_traces)
    seeds: dict[str, int | None] = {"main": env_seed(study.seed, agent.seed_index),
                                    "eval": env_seed(study.seed, agent.seed_index, STREAM_EVAL_ENV_SEED)}
    # tdlab's own kernels know their per-episode statistics; read them off the env's state.
    compiled = COMPILED_ENVS.get(study.env.id)
    stat_names = compiled.stats if compiled else ()
    stats = np.zeros(len(stat_names))
    stat_params = _params_of(env, compiled, study) if stat_names else None
    records = EpisodeBuffer(log, row, stat_names)
    try:
        for e in range(agent.n_episodes):
            phase, k = episode_slot(e, study.episodes, every, n_eval)
            if phase == TRAIN:
                agent.take_snapshots(k)
            training = phase == TRAIN
            epsilon = float(epsilon_at(eps_kind, eps_params, k)) if training else 0.0
            alpha = 0.0 if by_visits else float(epsilon_at(alpha_kind, alpha_params, k))
            stream = "eval" if phase == EVAL else "main"
            this_env = eval_env if phase == EVAL else env
            obs, _ = this_env.reset(seed=seeds[stream])
            seeds[stream] = None
            if stat_names:
                compiled.functions.kernel_stats_reset(stat_params, _state_of(this_env), stats)
            step.start_episode(scratch, Z)  # traces: z = 0 at the start of every episode
            s = featurize(obs, x, training)  # tiles enter the IHT only while learning
            phi = x if linear else s
            values(w, R, scratch, phi, L, q)
            a = td.choose(q, epsilon, training, rng)
            G, G_discounted, discount, t = 0.0, 0.0, 1.0, 0
            while True:
                obs, reward, terminated, truncated, _ = this_env.step(a)
                reward = float(reward)
                if stat_names:
                    compiled.functions.kernel_stats_update(stat_params, _state_of(this_env), terminated, stats)
                t += 1
                G += reward
                G_discounted += discount * reward
                discount *= gamma
                # A terminal S' is never bootstrapped on, so its tiles do not enter the IHT.
                s_next = featurize(obs, x_next, training and not terminated)
                phi_next = x_next if linear else s_next
                values(w, R, scratch, phi_next, L, q_next)
                a_next = 0
                if training:
                    if chooses_next_first and not terminated:
                        a_next = td.epsilon_greedy(q_next, epsilon, rng)
                    ends = terminated or (truncated and truncation_ends)  # learner.truncation: terminal
                    delta = learn(w, R, scratch, Z, L, a, phi, phi_next, q, q_next, a_next, reward, gamma, ends,
                                  alpha, epsilon, rng)
                    if not np.isfinite(delta):  # nothing was updated
                        log.diverged_at[row] = e
                        return
                if terminated or truncated:
                    break
                x, x_next = x_next, x
                q, q_next = q_next, q
                phi = phi_next
                if not (training and chooses_next_first):
                    a_next = td.choose(q, epsilon, training, rng)
                a = a_next
            records.add(e, G, G_discounted, t, epsilon, stats)
            log.steps += t
            if progress is not None:
                progress(1, t)
        agent.take_snapshots(study.episodes)
    finally:
        records.flush()  # also the episodes before a divergence
        env.close()
        if eval_env is not None:
            eval_env.close()
