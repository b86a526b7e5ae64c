"""The compiled population loop: every agent of a study, stepped in numba.

One call runs episodes ``[ep_start, ep_stop)`` of all N agents in parallel
(``prange`` over agents).  Agents are independent: each has its own weights,
hyper-parameters and random stream, so the result does not depend on the
number of threads or on how agents are scheduled.  Episode indices count the
training episodes first (``0 … n_train−1``) and then the greedy test episodes.

Per agent and step (Q-learning, S&B §6.5)::

    R, S' ← env.step(A)
    δ ← R + γ max_a q(S', a) − q(S, A)        (no γ-term if S' is terminal)
    w_A ← w_A + α δ x(S)                      (tabular: Q(S, A) += α δ)
    A ← ε-greedy(q(S', ·))                    (with the updated weights)

SARSA picks ``A'`` ε-greedily before the update and bootstraps on ``q(S', A')``.
An agent whose TD error stops being finite has diverged: it is stopped and the
episode index is reported in ``diverged_at``.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from tdlab.envs.compiled import MAX_STATE_DIM, env_reset, env_stats_reset, env_stats_update, env_step
from tdlab.exploration.schedules import VISITS, epsilon_at
from tdlab.features import bins, fourier, normalize, polynomial, random_units, rbf
from tdlab.features.dense import FOURIER, POLYNOMIAL, RANDOM_UNITS, RBF
from tdlab.learners.td import (
    SARSA,
    bootstrap_value,
    choose,
    epsilon_greedy,
    linear_update,
    linear_value,
    scaled_linear_update,
    tabular_update,
    td_error,
    visit_step_size,
)

#: Feature kinds of the compiled engine.
FEATURES_RANDOM_UNITS = RANDOM_UNITS  # dense x(s) for the linear learner (features.random_units)
FEATURES_BINS = 1  # one table index for the tabular learner
FEATURES_DISCRETE = 2  # a Discrete observation is the table index
FEATURES_POLYNOMIAL = POLYNOMIAL  # dense: S&B §9.5.1 (features.polynomial)
FEATURES_FOURIER = FOURIER  # dense: S&B §9.5.2 (features.fourier)
FEATURES_RBF = RBF  # dense: S&B §9.5.5 (features.rbf)

#: Learner kinds of the compiled engine.
LINEAR = 0
TABULAR = 1


@njit(cache=True)
def _featurize(feat_kind, obs, norm_kind, norm_shift, norm_scale, s, W, b, widths, activation, unit_scale,
               low, high, count, x):
    """Dense features into ``x`` (returns 0) or the table index of ``obs``.

    A dense family first scales the observation into ``s`` (``features.normalize``,
    see :mod:`tdlab.features.normalize`) unless its scaling is ``none``; ``W`` is
    the family's matrix transposed (observation dimensions × features).
    """
    if feat_kind == FEATURES_DISCRETE:
        return int(obs[0])
    if feat_kind == FEATURES_BINS:
        return bins.bin_index(obs, low, high, count)
    if norm_kind != normalize.NONE:
        normalize.apply(norm_kind, obs, norm_shift, norm_scale, s)
    else:
        s[:] = obs
    if feat_kind == FEATURES_RANDOM_UNITS:
        random_units.compute(s, W, b, activation, x)
        if unit_scale != 1.0:
            random_units.scale_in_place(x, unit_scale)
    elif feat_kind == FEATURES_POLYNOMIAL:
        polynomial.compute(s, W, x)
    elif feat_kind == FEATURES_FOURIER:
        fourier.compute(s, W, x)
    else:
        rbf.compute(s, W, widths, x)
    return 0


@njit(cache=True)
def _value(learner_kind, w, a, x, s):
    """q(s, a) for the linear (``x``) or tabular (index ``s``) learner."""
    if learner_kind == TABULAR:
        return w[a, s]
    return linear_value(w, a, x)


@njit(cache=True)
def _values(learner_kind, w, x, s, q):
    for a in range(w.shape[0]):
        q[a] = _value(learner_kind, w, a, x, s)


TRAIN = 0  # an ε-greedy episode that learns
EVAL = 1  # a greedy episode between training blocks (``evaluation``), without learning
TEST = 2  # a greedy episode after training, without learning


@njit(cache=True)
def episode_slot(e, n_train, every, n_eval):
    """Phase and training index of engine episode ``e``.

    With evaluation (``every`` > 0) the episodes run as blocks of ``every``
    training episodes, each followed by ``n_eval`` greedy ones, then the rest
    of training, then the test phase.  Returns ``(phase, k)``: for a training
    episode ``k`` is its index among the training episodes (its schedules'
    ``k``); otherwise ``k`` is the number of training episodes before it.
    """
    block = every + n_eval
    n_blocks = n_train // every if every > 0 else 0
    if e < n_blocks * block:
        b, r = e // block, e % block
        if r < every:
            return TRAIN, b * every + r
        return EVAL, (b + 1) * every
    k = n_blocks * every + (e - n_blocks * block)
    if k < n_train:
        return TRAIN, k
    return TEST, n_train


def engine_index(k: int, n_train: int, every: int, n_eval: int) -> int:
    """The engine episode of training episode ``k`` (``k = n_train``: the first episode after training)."""
    return k + (n_eval * (min(k, n_train) // every) if every > 0 else 0)


@njit(cache=True)
def run_agent(
    ep_start, ep_stop, n_train, n_test, every, n_eval, max_steps,
    env_kind, env_params, obs_dim,
    feat_kind, norm_kind, norm_shift, norm_scale, W, b, widths, activation, unit_scale, low, high, count,
    learner_kind, rule, alpha_kind, alpha_params, gamma, eps_kind, eps_params, truncation_ends,
    w, alpha_scale, scaled_alpha, visits, rng, eval_rng, ret, disc_ret, length, eps_out, stats_out,
):  # fmt: skip
    """Run episodes ``[ep_start, ep_stop)`` of one agent; return the divergence episode or −1.

    ``stats_out[e]`` receives the environment's per-episode statistics
    (e.g. ``success``, ``max_position``; none for CartPole).  Evaluation
    episodes draw from ``eval_rng``, so training is the same with or without
    them; the test phase continues the agent's own stream.  ``visits`` counts
    N(s, a) for the visit-count step size (a 1 × 1 dummy otherwise).  With
    ``scaled_alpha`` feature i steps by ``α · alpha_scale[i]`` (Fourier's α_i = α/‖c_i‖).
    """
    n_actions = w.shape[0]
    n_dense = w.shape[1] if learner_kind == LINEAR else 1
    state = np.zeros(MAX_STATE_DIM)
    obs = np.zeros(obs_dim)
    x = np.zeros(n_dense)
    x_next = np.zeros(n_dense)
    q = np.zeros(n_actions)
    q_next = np.zeros(n_actions)
    s_scaled = np.zeros(obs_dim)
    n_stats = stats_out.shape[1]
    stats = np.zeros(n_stats)
    by_visits = alpha_kind == VISITS
    for e in range(ep_start, min(ep_stop, ret.shape[0])):
        phase, k = episode_slot(e, n_train, every, n_eval)
        training = phase == TRAIN
        stream = eval_rng if phase == EVAL else rng
        epsilon = epsilon_at(eps_kind, eps_params, k) if training else 0.0
        alpha = 0.0 if by_visits else epsilon_at(alpha_kind, alpha_params, k)  # α follows its schedule too
        env_reset(env_kind, env_params, state, obs, stream)
        if n_stats > 0:
            env_stats_reset(env_kind, state, stats)
        s = _featurize(feat_kind, obs, norm_kind, norm_shift, norm_scale, s_scaled, W, b, widths, activation, unit_scale,
                       low, high, count, x)
        _values(learner_kind, w, x, s, q)
        a = choose(q, epsilon, training, stream)
        G = 0.0
        G_discounted = 0.0
        discount = 1.0
        t = 0
        while True:
            reward, terminated = env_step(env_kind, env_params, state, a, obs)
            if n_stats > 0:  # CartPole records none: skip the call on its hot path
                env_stats_update(env_kind, env_params, state, terminated, stats)
            t += 1
            G += reward
            G_discounted += discount * reward
            discount *= gamma
            truncated = (not terminated) and t >= max_steps
            s_next = _featurize(feat_kind, obs, norm_kind, norm_shift, norm_scale, s_scaled, W, b, widths, activation, unit_scale,
                       low, high, count, x_next)
            _values(learner_kind, w, x_next, s_next, q_next)
            a_next = 0
            if training:
                if rule == SARSA and not terminated:
                    a_next = epsilon_greedy(q_next, epsilon, rng)
                ends = terminated or (truncated and truncation_ends)  # learner.truncation: terminal
                delta = td_error(reward, gamma, q[a], bootstrap_value(rule, q_next, a_next), ends)
                if not abs(delta) < np.inf:  # NaN or ±inf: the weights diverged
                    return e
                if by_visits:
                    alpha = visit_step_size(visits, a, s, alpha_params[0])
                if learner_kind == TABULAR:
                    tabular_update(w, a, s, alpha, delta)
                elif scaled_alpha:
                    scaled_linear_update(w, a, x, alpha, delta, alpha_scale)
                else:
                    linear_update(w, a, x, alpha, delta)
                # Only w_a moved: refresh q(S', a) with the updated weights.
                q_next[a] = _value(learner_kind, w, a, x_next, s_next)
            if terminated or truncated:
                break
            x, x_next = x_next, x
            q, q_next = q_next, q
            s = s_next
            if not (training and rule == SARSA):
                a_next = choose(q, epsilon, training, stream)
            a = a_next
        ret[e] = G
        disc_ret[e] = G_discounted
        length[e] = t
        eps_out[e] = epsilon
        stats_out[e, :] = stats
    return -1


@njit(parallel=True, cache=True)
def run_population(
    ep_start, ep_stop, n_train, n_test, every, n_eval, max_steps,
    env_kind, env_params, obs_dim,
    feat_kind, norm_kind, norm_shift, norm_scale, W, b, widths, activation, unit_scale, low, high, count,
    learner_kind, rule, alpha_kind, alpha_params, gamma, eps_kind, eps_params, truncation_ends,
    w, alpha_scale, scaled_alpha, visits, rng, eval_rng, ret, disc_ret, length, eps_out, stats_out, diverged_at, order, n_total,
):  # fmt: skip
    """Run episodes ``[ep_start, ep_stop)`` of every agent not yet diverged (arrays lead with the agent).

    ``prange`` hands each thread one contiguous block of iterations; ``order``
    (see :func:`interleaved_order`) maps iteration k to an agent so that every
    block holds a mix of configurations and the threads finish together.
    ``n_total[i]`` is agent i's number of engine episodes (see :func:`n_episodes`).
    """
    for k in prange(order.shape[0]):
        i = order[k]
        if diverged_at[i] >= 0:
            continue
        n = n_total[i]
        diverged_at[i] = run_agent(
            ep_start, ep_stop, n_train[i], n_test[i], every[i], n_eval[i], max_steps[i],
            env_kind, env_params[i], obs_dim,
            feat_kind, norm_kind[i], norm_shift[i], norm_scale[i], W[i], b[i], widths[i], activation[i], unit_scale[i],
            low[i], high[i], count[i],
            learner_kind, rule[i], alpha_kind[i], alpha_params[i], gamma[i], eps_kind[i], eps_params[i],
            truncation_ends[i] != 0, w[i], alpha_scale[i], scaled_alpha[i] != 0, visits[i], rng[i], eval_rng[i], ret[i, :n], disc_ret[i, :n], length[i, :n], eps_out[i, :n],
            stats_out[i, :n],
        )  # fmt: skip


def interleaved_order(n_agents: int, n_threads: int) -> np.ndarray:
    """Agents ``t, t+T, t+2T, …`` for thread block ``t``: a balanced static split.

    Agents are configuration-major, and configurations differ in cost (a
    learner that balances the pole runs 10× longer episodes); a contiguous split
    would give one thread the cheap configurations and another the dear ones.
    """
    return np.concatenate([np.arange(t, n_agents, n_threads) for t in range(n_threads)]).astype(np.int64)
