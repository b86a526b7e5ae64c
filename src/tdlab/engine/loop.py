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
called by :func:`input_arrays` and :func:`work_arrays` before the kernel runs):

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
- ``scale_views``/``encoder_views``/``learner_views``/``rule_views(arrays, i)``: agent i's
  tuple out of the population's stacked arrays (written by the assembler for each part's
  number of arrays, inlined at numba IR level);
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
N_ACTIONS = 2
OBS_DIM = 4


@njit(cache=True, inline="always")
def scale_views(arrays, i):
    return ()


@njit(cache=True, inline="always")
def encoder_views(arrays, i):
    return (arrays[0][i], arrays[1][i], arrays[2][i])


@njit(cache=True, inline="always")
def learner_views(arrays, i):
    return ()


@njit(cache=True, inline="always")
def rule_views(arrays, i):
    return ()
# END PARTS


# LOOP: everything below is the same in every assembled kernel.
import numpy as np  # noqa: E402
from numba import njit  # noqa: E402,F811

from tdlab.engine.atomics import claim  # noqa: E402
from tdlab.engine.episodes import EVAL, TRAIN, episode_slot  # noqa: E402
from tdlab.envs.compiled import MAX_STATE_DIM  # noqa: E402
from tdlab.exploration.schedules import VISITS, epsilon_at  # noqa: E402
from tdlab.learners.td import choose, epsilon_greedy  # noqa: E402


def input_arrays(w, encoder_arrays, obs_dim):
    """Every agent's learner inputs ``x`` and ``x_next``: rows of two arrays, made once per run (numpy).

    Each row is the encoder's ``make_input`` for that agent, padded to the
    longest (tilings may differ between agents, and ``encode`` reads only its
    own part).  Shared by the threads: a row is used by the thread running its
    agent only.
    """
    inputs = [make_input(w[i], tuple(a[i] for a in encoder_arrays), obs_dim) for i in range(w.shape[0])]
    longest = max(x.shape[0] for x in inputs)
    x_all = np.zeros((w.shape[0], longest), dtype=inputs[0].dtype)
    for i, x in enumerate(inputs):
        x_all[i, :x.shape[0]] = x
        x_all[i, x.shape[0]:] = x[0] if x.shape[0] else 0
    return x_all, x_all.copy()


def work_arrays(w, obs_dim, rng):
    """One thread's working arrays, made once per run (numpy) and lent to the agents it runs, in turn.

    The environment's state, the observation, s, q, the statistics, the
    rule's scratch, the traces, and the running agent's private copies of its
    random streams: every episode writes them before reading them
    (``env_reset``, ``scale_obs``, ``rule_values``, ``env_stats_reset``, and
    the rule's ``episode_start``, which resets its scratch and the traces).
    Plain numpy, as the parts' allocators: compiled, each cost a numba
    compilation per kernel.
    """
    first = w[0]
    n_actions = first.shape[0]
    return (np.zeros(MAX_STATE_DIM), np.zeros(obs_dim), np.zeros(obs_dim), np.zeros(n_actions),
            np.zeros(n_actions), np.zeros(N_STATS), rule_scratch(n_actions), trace_new(first, USES_TRACES),
            np.zeros(rng.shape[1], dtype=rng.dtype), np.zeros(rng.shape[1], dtype=rng.dtype))


@njit(cache=True, _nrt=False, nogil=True)
def run_population(
    ep_start, ep_stop, n_train_all, every_all, n_eval_all, max_steps_all, env_params_all, obs_dim,
    scale_arrays, encoder_arrays, learner_arrays, rule_arrays, w_all,
    gamma_all, alpha_kind_all, alpha_params_all, eps_kind_all, eps_params_all, truncation_ends_all,
    rng_all, eval_rng_all, ret_all, disc_ret_all, length_all, eps_out_all, stats_out_all, diverged_at, order,
    next_agent, n_total, x_all, x_next_all, state, obs, S, q, q_next, stats, scratch, Z, rng, eval_rng,
):  # fmt: skip
    """Run episodes ``[ep_start, ep_stop)`` of the agents not yet diverged (arrays lead with the agent).

    The record arrays are the chunk's window: column ``j`` is episode
    ``ep_start + j``.  The caller runs one call per thread at once (compiled
    with ``nogil``, so the calls run in parallel), each with its own
    :func:`work_arrays` (the arrays after ``x_next_all``: ``rng`` and
    ``eval_rng`` there are the private copies of the running agent's streams)
    and all with the same queue: ``order`` lists the agents, and each call
    claims the next unclaimed position of ``next_agent`` (an atomic counter,
    :func:`tdlab.engine.atomics.claim`) until none is left, so no thread waits
    while another still has several agents to run, and each agent's rows are
    written by one thread only.  ``n_total[i]`` is agent i's number of engine
    episodes; ``x_all``, ``x_next_all`` are :func:`input_arrays`.

    The kernel is this one function: the loop over the claimed agents around
    each agent's loop over its episodes.  Apart, the agent's loop was a second
    compiled function whose code numba links into this one's and optimises a
    second time (seconds of compile time per kernel); called per agent from
    Python, each call held the GIL the other threads waited for.  Compiled
    without reference counting (``_nrt=False``): the caller allocates every
    array it uses, so it allocates nothing, and passing an array to a part
    costs no atomic increment and decrement of its count in the loop (they
    were a third of a tabular step's time).
    """
    # The kernel is assembled for one number of actions and one observation size (see
    # :func:`tdlab.engine.assemble.source`).  Past this check LLVM knows the arrays' lengths are those
    # constants, so every part's loop over the actions or the observation has a known trip count (it
    # unrolls: a step of a two-action table reads two values, instead of a vectorised loop's checks).
    if w_all.shape[1] != N_ACTIONS or q.shape[0] != N_ACTIONS or q_next.shape[0] != N_ACTIONS:
        raise ValueError("run_population: the kernel was assembled for another number of actions")
    if obs.shape[0] != OBS_DIM or S.shape[0] != OBS_DIM or obs_dim != OBS_DIM:
        raise ValueError("run_population: the kernel was assembled for another observation size")
    while True:
        k_agent = claim(next_agent)
        if k_agent >= order.shape[0]:
            break
        agent = order[k_agent]
        if diverged_at[agent] >= 0:
            continue
        ep_stop_agent = min(ep_stop, n_total[agent])
        if ep_stop_agent <= ep_start:
            continue
        for j in range(rng_all.shape[1]):  # element by element: a slice assignment compiles numba's shape-error text
            rng[j] = rng_all[agent, j]
            eval_rng[j] = eval_rng_all[agent, j]
        # Agent ``agent``'s arguments, in the names its episode loop uses.
        n_train, every, n_eval, max_steps = n_train_all[agent], every_all[agent], n_eval_all[agent], max_steps_all[agent]
        env_params, w, gamma = env_params_all[agent], w_all[agent], gamma_all[agent]
        N, F = scale_views(scale_arrays, agent), encoder_views(encoder_arrays, agent)
        L, R = learner_views(learner_arrays, agent), rule_views(rule_arrays, agent)
        alpha_kind, alpha_params = alpha_kind_all[agent], alpha_params_all[agent]
        eps_kind, eps_params = eps_kind_all[agent], eps_params_all[agent]
        truncation_ends = truncation_ends_all[agent] != 0
        ret, disc_ret, length = ret_all[agent], disc_ret_all[agent], length_all[agent]
        eps_out, stats_out = eps_out_all[agent], stats_out_all[agent]
        x, x_next = x_all[agent], x_next_all[agent]
        by_visits = alpha_kind == VISITS
        diverged = -1
        for e in range(ep_start, ep_stop_agent):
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
                q, q_next = q_next, q  # q(S′, ·) becomes q(S, ·); rule_values rewrites q_next before it is read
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

        diverged_at[agent] = diverged
        for j in range(rng_all.shape[1]):
            rng_all[agent, j] = rng[j]
            eval_rng_all[agent, j] = eval_rng[j]
