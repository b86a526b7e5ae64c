"""Pruning: a trial whose evaluation rows fall behind is stopped in the same run, its agents freed at once.

A study with ``evaluation: {every: K, episodes: M}`` runs M greedy episodes
after every K training episodes.  As a batch runs, after each block of
episodes, :class:`BatchPruning` (the engine's ``stopper``) takes each trial's
evaluation round as soon as all its seeds have played it: the mean greedy
return over the trial's seeds and the round's episodes is reported to Optuna
at step K, 2K, … (training episodes done), and Optuna's pruner (median or
successive halving) decides.  A pruned trial's agents run no further episode
(their cores go to the other trials of the batch); the trial is stored as
``PRUNED`` with its reported values.  The pruners compare a trial with the
trials of earlier batches (within a batch, the trials run side by side and
none is complete yet), so the first batch is never pruned.
"""

from __future__ import annotations

import numpy as np

from tdlab.errors import UserError

PRUNERS = ("none", "median", "halving")


def check_pruner(pruner: str, *, evaluation: tuple[int, int], direction: str, executor: str) -> str:
    """The pruner's name, checked against what pruning needs: evaluation rows, a return to maximise, this process."""
    if pruner not in PRUNERS:
        raise UserError(f"--pruner: must be one of {', '.join(PRUNERS)} (got {pruner!r})")
    if pruner == "none":
        return pruner
    if evaluation[0] == 0:
        raise UserError(f"--pruner {pruner}: prunes on evaluation rows, and the study has none; add "
                        "evaluation: {every: K, episodes: M} (greedy episodes after every K training episodes)")
    if direction != "maximize":
        raise UserError(f"--pruner {pruner}: compares evaluation returns (higher is better), so the objective "
                        "must be maximised")
    if executor != "local":
        raise UserError(f"--pruner {pruner}: stops agents as they run, in this process: it needs --executor local")
    return pruner


def make_pruner(pruner: str):
    """Optuna's pruner of that name (``None`` for none)."""
    import optuna

    if pruner == "median":
        return optuna.pruners.MedianPruner(n_startup_trials=5, n_warmup_steps=0)
    if pruner == "halving":
        return optuna.pruners.SuccessiveHalvingPruner()
    return None


class BatchPruning:
    """The stopper of one batch: reports each trial's evaluation rounds and ends the agents of a pruned one.

    ``trials[i]`` (Optuna trials of an in-memory study that has the pruner)
    ran as configuration ``configs[i]`` of ``prepared``; its agents are the
    population's rows whose configuration that is.
    """

    def __init__(self, prepared, trials: list, configs: list[int]):
        from tdlab.engine.episodes import episode_layout

        self.trials = trials
        self.pruned: dict[int, int] = {}                 # trial position -> the step it was pruned at
        self.values: dict[int, dict[int, float]] = {i: {} for i in range(len(trials))}
        self.rows = []
        self.rounds = []
        self.seen: list[dict[int, np.ndarray]] = []      # per trial: evaluation episode -> returns of its seeds
        self.evaluation: list[np.ndarray] = []           # per trial: its evaluation episodes (engine indices)
        for config in configs:
            rows = np.array([k for k, a in enumerate(prepared.agents) if a.configuration.index == config],
                            dtype=np.int64)
            study = prepared.agents[int(rows[0])].study
            every, n_eval = study.evaluation_schedule
            phase, _, trained = episode_layout(study.episodes, every, n_eval, prepared.agents[int(rows[0])].n_episodes)
            evaluation = np.flatnonzero(phase == 1)
            rounds = []
            for step in np.unique(trained[evaluation]):
                episodes = evaluation[trained[evaluation] == step]
                rounds.append((int(step), episodes))
            self.rows.append(rows)
            self.rounds.append(rounds)
            self.seen.append({})
            self.evaluation.append(evaluation)

    def __call__(self, rows: np.ndarray, start: int, stop: int, returns: np.ndarray) -> np.ndarray:
        position = {int(row): j for j, row in enumerate(rows)}
        ending = np.zeros(len(rows), dtype=bool)
        for i, trial in enumerate(self.trials):
            mine = [position[int(r)] for r in self.rows[i] if int(r) in position]
            if not mine:
                continue
            if i in self.pruned:
                ending[mine] = True
                continue
            evaluation = self.evaluation[i]
            for episode in evaluation[np.searchsorted(evaluation, start):np.searchsorted(evaluation, stop)]:
                self.seen[i][int(episode)] = returns[mine, int(episode) - start]
            for step, episodes in self.rounds[i]:
                if step in self.values[i] or episodes[-1] >= stop or episodes[0] < 0:
                    continue
                if any(int(e) not in self.seen[i] for e in episodes):
                    continue  # a round that began before this batch's first block (a resumed run): not judged
                value = float(np.nanmean(np.stack([self.seen[i].pop(int(e)) for e in episodes])))
                if not np.isfinite(value):
                    continue  # every seed diverged before the round: the objective will say so
                self.values[i][step] = value
                trial.report(value, step)
                if trial.should_prune():
                    self.pruned[i] = step
                    ending[mine] = True
                    break
        return ending
