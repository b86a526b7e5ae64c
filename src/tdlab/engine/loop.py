"""The population loop that every study's kernel is assembled from (a template: never imported by itself).

:mod:`tdlab.engine.assemble` writes, per combination of parts, a module that
binds the names the loop calls (below, between the two ``PARTS`` markers, the
binding of one combination stands in as an example) followed by the source of
this file from the ``LOOP`` marker on, and compiles that module with numba.
Because each name is bound to one part's function, numba compiles a direct
call, which LLVM inlines (numba links each part's compiled module into the
kernel's; the parts are compiled once and cached, so kernels that share parts
share them): the per-step code holds no branch on the kind of environment,
features, learner or rule.

The names the loop calls, by role (the contracts are in :mod:`tdlab.engine.parts`; the
allocators ``make_input``, ``trace_new`` and ``rule_scratch`` are plain numpy functions,
called by the Python loop over agents, ``run_population``):

- environment: ``env_reset``, ``env_step``, ``env_stats_reset``,
  ``env_stats_update`` and the constant ``N_STATS``;
- scaling: ``scale_obs(obs, N, S)`` → the scaled observation s;
- encoder: ``make_input(w, F, obs_dim)`` → the buffer ``x``; ``encode(s, F, x, learning)``
  → phi, the learner's input (a table index, x(s), or the active tiles in ``x``);
  the constant ``WRITES_X`` (phi lives in ``x``, so the buffers of S and S′ swap);
- learner: ``values(w, phi, L, q)``, ``value(w, a, phi, L)``,
  ``update(w, a, phi, alpha, delta, L)``, and its eligibility traces
  ``trace_new(w, used)`` → Z, ``trace_clear(Z)``, ``trace_visit(Z, w, a, phi, replacing)``,
  ``trace_update(w, Z, alpha, delta, decay, L)``, ``trace_dutch(Z, w, a, phi, alpha, decay)``;
- rule: ``rule_scratch(n_actions)`` → its scratch S, ``episode_start(trace_clear, S, Z)``
  (traces and scratch at the start of an episode), ``rule_values(values, w, R, S, phi, L, q)``
  (the behaviour's q(s, ·)), ``learn(value, values, update, trace_visit, trace_update,
  trace_dutch, w, R, S, Z, L, a, phi, phi_next, q, q_next, a_next, reward, γ, ends, α, ε, rng)``
  → δ (the whole update of a transition, made with the learner's functions, which the loop
  passes in), and the constants ``CHOOSES_NEXT_FIRST`` and ``USES_TRACES`` (numba folds them:
  a rule without traces allocates zero-size ones);

Per agent and step (Q-learning, S&B §6.5)::

    R, S' ← env.step(A)
    δ ← R + γ max_a q(S', a) − q(S, A)        (no γ-term if S' is terminal)
    w_A ← w_A + α δ ∇q(S, A)                  (tabular: Q(S, A) += α δ)
    A ← ε-greedy(q(S', ·))                    (with the updated weights)

A rule with ``CHOOSES_NEXT_FIRST`` (SARSA, SARSA(λ), Watkins's Q(λ), true online SARSA(λ)) picks ``A'``
ε-greedily before the update.  The rule's ``learn`` does the δ and the step
(``w_A += α δ ∇q`` for the one-step rules, ``w += α δ z`` with traces, one of
two estimates for double Q-learning) and refreshes ``q(S', ·)``.  An agent whose TD error stops being finite has
diverged: it is stopped and the episode index is reported in ``diverged_at``.
"""

# PARTS: the assembler replaces this block with the chosen parts' bindings.
from numba import njit  # noqa: E402

from tdlab.envs.cartpole import (  # noqa: F401
    kernel_reset as env_reset,
    kernel_stats_reset as env_stats_reset,
    kernel_stats_update as env_stats_update,
    kernel_step as env_step,
)
from tdlab.features.bins import WRITES_X, encode, make_input  # noqa: F401
from tdlab.features.normalize import raw as scale_obs  # noqa: F401
from tdlab.learners.q_learning import (  # noqa: F401
    CHOOSES_NEXT_FIRST, USES_TRACES, episode_start, learn, rule_scratch, rule_values,
)
from tdlab.learners.tabular import (  # noqa: F401
    trace_clear, trace_dutch, trace_new, trace_update, trace_visit, update, value, values,
)

N_STATS = 0

# END PARTS


# LOOP: everything below is the same in every assembled kernel.
import numpy as np  # noqa: E402
from numba import njit  # noqa: E402,F811

from tdlab.engine.episodes import EVAL, TRAIN, episode_slot  # noqa: E402
from tdlab.envs.compiled import MAX_STATE_DIM  # noqa: E402
from tdlab.exploration.schedules import VISITS, epsilon_at  # noqa: E402
from tdlab.learners.td import choose, epsilon_greedy  # noqa: E402


@njit(cache=True, _nrt=False, nogil=True)
def run_agent(
    ep_start, ep_stop, n_train, every, n_eval, max_steps, env_params, obs_dim, N, F, L, R, w,
    gamma, alpha_kind, alpha_params, eps_kind, eps_params, truncation_ends,
    rng, eval_rng, ret, disc_ret, length, eps_out, stats_out,
    state, obs, S, x, x_next, q, q_next, stats, scratch, Z,
):  # fmt: skip
    """Run episodes ``[ep_start, ep_stop)`` of one agent; return the divergence episode or −1.

    Episode ``e``'s records go to index ``e − ep_start`` of ``ret``, ``disc_ret``,
    ``length``, ``eps_out`` and ``stats_out`` (the chunk's window).  Evaluation
    episodes draw from ``eval_rng``, so training is the same with or without
    them; the test phase continues the agent's own stream ``rng``.

    Compiled without numba's reference counting (``_nrt=False``): the caller
    allocates every array this loop uses (the environment's ``state``, the
    observation, the scaled observation ``S``, the learner's inputs ``x`` and
    ``x_next``, the action values ``q`` and ``q_next``, the statistics, the
    rule's scratch and the eligibility traces ``Z``), so the
    loop allocates nothing, and passing an array to a part costs no atomic
    increment and decrement of its count in the loop (they were a third of a
    tabular step's time).
    """
    n_actions = w.shape[0]
    by_visits = alpha_kind == VISITS
    diverged = -1
    for e in range(ep_start, ep_stop):
        phase, k = episode_slot(e, n_train, every, n_eval)
        training = phase == TRAIN
        stream = eval_rng if phase == EVAL else rng
        epsilon = epsilon_at(eps_kind, eps_params, k) if training else 0.0
        alpha = 0.0 if by_visits else epsilon_at(alpha_kind, alpha_params, k)  # α follows its schedule too
        env_reset(env_params, state, obs, stream)
        if N_STATS > 0:
            env_stats_reset(env_params, state, stats)
        episode_start(trace_clear, scratch, Z)  # traces: z = 0 at the start of every episode
        phi = encode(scale_obs(obs, N, S), F, x, training)  # learning: new tiles may enter the table
        rule_values(values, w, R, scratch, phi, L, q)
        a = choose(q, epsilon, training, stream)
        G = 0.0
        G_discounted = 0.0
        discount = 1.0
        t = 0
        while True:
            reward, terminated = env_step(env_params, state, a, obs)
            if N_STATS > 0:
                env_stats_update(env_params, state, terminated, stats)
            t += 1
            G += reward
            G_discounted += discount * reward
            discount *= gamma
            truncated = (not terminated) and t >= max_steps
            phi_next = encode(scale_obs(obs, N, S), F, x_next, training and not terminated)
            rule_values(values, w, R, scratch, phi_next, L, q_next)
            a_next = 0
            if training:
                if CHOOSES_NEXT_FIRST and not terminated:
                    a_next = epsilon_greedy(q_next, epsilon, rng)
                ends = terminated or (truncated and truncation_ends)  # learner.truncation: terminal
                # The rule's update, with q(S', ·) refreshed for the weights it moved.
                delta = learn(value, values, update, trace_visit, trace_update, trace_dutch, w, R, scratch, Z, L,
                              a, phi, phi_next, q, q_next, a_next, reward, gamma, ends, alpha, epsilon, rng)
                if not abs(delta) < np.inf:  # NaN or ±inf: the weights diverged (nothing was updated)
                    diverged = e
                    break
            if terminated or truncated:
                break
            if WRITES_X:
                x, x_next = x_next, x
            for b in range(n_actions):
                q[b] = q_next[b]
            phi = phi_next
            if not (training and CHOOSES_NEXT_FIRST):
                a_next = choose(q, epsilon, training, stream)
            a = a_next
        if diverged >= 0:
            break
        j = e - ep_start
        ret[j] = G
        disc_ret[j] = G_discounted
        length[j] = t
        eps_out[j] = epsilon
        for m in range(N_STATS):
            stats_out[j, m] = stats[m]
    return diverged


def run_population(
    ep_start, ep_stop, n_train, every, n_eval, max_steps, env_params, obs_dim,
    scale_arrays, encoder_arrays, learner_arrays, rule_arrays, w,
    gamma, alpha_kind, alpha_params, eps_kind, eps_params, truncation_ends,
    rng, eval_rng, ret, disc_ret, length, eps_out, stats_out, diverged_at, block, n_total,
):  # fmt: skip
    """Run episodes ``[ep_start, ep_stop)`` of the agents in ``block`` not yet diverged (arrays lead with the agent).

    The record arrays are the chunk's window: column ``j`` is episode
    ``ep_start + j``.  ``block`` is one thread's share of the agents (see
    :func:`tdlab.engine.kernel.thread_blocks`): the caller runs one call per
    thread at once, and no two blocks share an agent, so each agent's rows are
    written by one thread only.  ``n_total[i]`` is agent i's number of engine
    episodes.  An empty range (``ep_start == ep_stop``) calls ``run_agent``
    once, for the block's first agent, to run no episode: it compiles the
    kernel (or loads it from numba's cache) and changes nothing.

    This loop is Python's, not numba's: ``run_agent`` is compiled ``nogil``, so
    the threads' calls run in parallel, and the loop over agents costs
    microseconds per agent and chunk.  Compiled, it cost seconds of compile
    time per kernel: its module would link and optimise ``run_agent``'s whole
    body a second time.  Every array ``run_agent`` works in is allocated here
    (numpy), by the parts' allocators, which are plain Python for the same reason.
    """
    compile_only = ep_stop == ep_start
    for i in block:
        if diverged_at[i] >= 0:
            continue
        stop = max(ep_start, min(ep_stop, n_total[i]))
        if stop == ep_start and not compile_only:
            continue
        F = tuple(a[i] for a in encoder_arrays)
        agent_w = w[i]
        n_actions = agent_w.shape[0]
        agent_rng = rng[i].copy()  # private copies: agents on other threads never write their cache lines
        agent_eval_rng = eval_rng[i].copy()
        diverged_at[i] = run_agent(
            ep_start, stop, n_train[i], every[i], n_eval[i], max_steps[i], env_params[i], obs_dim,
            tuple(a[i] for a in scale_arrays), F, tuple(a[i] for a in learner_arrays),
            tuple(a[i] for a in rule_arrays), agent_w,
            gamma[i], alpha_kind[i], alpha_params[i], eps_kind[i], eps_params[i], truncation_ends[i] != 0,
            agent_rng, agent_eval_rng, ret[i], disc_ret[i], length[i], eps_out[i], stats_out[i],
            np.zeros(MAX_STATE_DIM), np.zeros(obs_dim), np.zeros(obs_dim), make_input(agent_w, F, obs_dim),
            make_input(agent_w, F, obs_dim), np.zeros(n_actions), np.zeros(n_actions), np.zeros(N_STATS),
            rule_scratch(n_actions), trace_new(agent_w, USES_TRACES),  # Z: zero-size without traces
        )  # fmt: skip
        rng[i] = agent_rng
        eval_rng[i] = agent_eval_rng
        if compile_only:
            return
