"""``tdlab tune``: Optuna asks for a batch of trials, tdlab runs them as one population, Optuna is told back.

Other tools run one trial at a time, one seed or a few, in their own process.
Here each batch of ``batch`` trials is one study of ``batch`` cases (a case per
trial, every seed of the study for each), run on the compiled engine in one
call: the kernel compiles once for the whole tuning, and all of a batch's
trials × seeds share the cores.  Every trial runs the same seeds (the
study's ``seed``), so trials are compared on common random numbers, and the
best trial's study file reruns to the same numbers.

Samplers are Optuna's: TPE (with the constant liar, so the trials of one
batch spread out instead of piling on one guess), CMA-ES, random search and
the grid.  Storage is Optuna's too: SQLite in the output folder unless
``storage`` names any URL Optuna accepts, so several machines can share a
study.  A batch is drawn in memory and stored once it is told; a resumed
tuning continues from the stored trials and draws an interrupted batch again
(Optuna's samplers keep their random state in memory only, so its later draws
may differ from an uninterrupted tuning's).
"""

from __future__ import annotations

import json
import math
import numbers
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable

from tdlab.errors import UserError
from tdlab.tune.objective import DEFAULT_OBJECTIVE, check_objective
from tdlab.tune.space import Parameter, parse_search

SAMPLERS = ("tpe", "cmaes", "random", "grid")
#: The Optuna study's user attribute that holds what the tuning is (checked by --resume).
SETTINGS_ATTR = "tdlab"
#: A trial's user attribute: why it failed (a non-finite objective), and the batch it ran in.
WHY_ATTR, BATCH_ATTR, SUMMARY_ATTR, PRUNED_ATTR = "why", "batch", "summary", "pruned_at"


@dataclass
class TuneSettings:
    """What a tuning is: the study, its search space, the objective and how trials are drawn."""

    raw: dict                      # the study with the overrides applied, without its search section
    search: dict                   # the search section as given
    parameters: list[Parameter]
    objective: str
    direction: str
    sampler: str
    seed: int
    trials: int
    batch: int
    name: str                      # the Optuna study's name (the study's)
    seeds: int                     # seeds of every trial
    test_episodes: int
    probes: list = field(default_factory=list, repr=False)  # configurations at the ends of the ranges (checked)
    pruner: str = "none"                                     # none, median or halving (tdlab.tune.pruning)
    evaluation: tuple = (0, 0)                               # the study's (every, episodes) of evaluation rows

    def identity(self) -> dict:
        """What must be the same for ``--resume`` to continue a stored tuning (as JSON holds it in the storage)."""
        return json.loads(json.dumps({"study": self.raw, "search": self.search, "objective": self.objective,
                                      "direction": self.direction}, default=str))


@dataclass
class BatchRecord:
    """One batch as it ran: its trials, the seconds and agent-steps of its population."""

    index: int
    trials: list[int]
    seconds: float
    simulation_seconds: float
    agent_steps: int


def prepare_tuning(study, *, trials: int, batch: int, objective: str = DEFAULT_OBJECTIVE,
                   direction: str | None = None, sampler: str = "tpe", seed: int = 0,
                   set: dict[str, Any] | None = None, **overrides: Any) -> TuneSettings:
    """Read and check everything a tuning needs before anything runs (no engine, no Optuna import).

    The study's ``search`` section is parsed, and the study is validated with
    each parameter at both ends of its range (and at every choice), so a key
    the study does not have, or a range that leaves a key's bounds, is refused
    before the first trial.
    """
    from tdlab.experiment.study import apply_overrides, read_study, resolve_study

    for name, value in (("--trials", trials), ("--batch", batch)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise UserError(f"{name}: must be a whole number ≥ 1 (got {value!r})")
    if sampler not in SAMPLERS:
        raise UserError(f"--sampler: must be one of {', '.join(SAMPLERS)} (got {sampler!r})")
    raw = read_study(study)
    if not isinstance(raw, dict):
        raise UserError("the study must be a mapping of keys to values")
    search = raw.pop("search", None)
    if search is None:
        raise UserError("search: the study has no search section, so there is nothing to tune (docs/tuning.md: "
                        "e.g. search: {learner.alpha: {low: 0.001, high: 0.5, log: true}})")
    for key in ("grid", "cases"):
        if raw.get(key):
            raise UserError(f"{key}: a study to tune has no {key} (each trial is one configuration, run over the "
                            "study's seeds); move the keys it varies into search")
    parameters = parse_search(search)
    raw = apply_overrides(raw, {**overrides, **(set or {})})
    base = resolve_study(raw)  # the study itself, as the trials' cases will change it
    objective, direction = check_objective(objective, direction, base.study.test_episodes)
    probes = _probes(parameters)
    checked = resolve_study({**raw, "cases": [{"label": f"search probe {i}", **values}
                                              for i, values in enumerate(probes)]})
    if sampler == "grid":
        size = math.prod(len(p.grid()) for p in parameters)
        trials = min(trials, size)
    return TuneSettings(raw=raw, search=search, parameters=parameters, objective=objective, direction=direction,
                        sampler=sampler, seed=seed, trials=trials, batch=batch, name=base.study.name,
                        seeds=base.study.seeds, test_episodes=base.study.test_episodes,
                        probes=checked.configurations, evaluation=base.study.evaluation_schedule)


def _probes(parameters: list[Parameter]) -> list[dict]:
    """Values that touch every end of every range and every choice: what the study must accept."""
    def end(p: Parameter, high: bool):
        return (p.choices[-1] if high else p.choices[0]) if p.choices is not None else (p.high if high else p.low)

    probes = [{p.key: end(p, False) for p in parameters}, {p.key: end(p, True) for p in parameters}]
    for p in parameters:
        for choice in (p.choices or ())[1:-1]:
            probes.append({**probes[0], p.key: choice})
    unique = {json.dumps(v, sort_keys=True, default=str): v for v in probes}
    return list(unique.values())


def require_optuna():
    """Optuna, or a one-line :class:`UserError` naming the extra that installs it."""
    from tdlab.extras import TUNING, import_optional

    return import_optional("optuna", "optuna", "tune", TUNING)


def make_sampler(settings: TuneSettings):
    """Optuna's sampler for ``settings.sampler``, seeded with ``settings.seed``."""
    optuna = require_optuna()

    if settings.sampler == "tpe":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)  # constant_liar is "experimental"
            return optuna.samplers.TPESampler(seed=settings.seed, constant_liar=True)
    if settings.sampler == "random":
        return optuna.samplers.RandomSampler(seed=settings.seed)
    if settings.sampler == "grid":
        return optuna.samplers.GridSampler({p.key: p.grid() for p in settings.parameters}, seed=settings.seed)
    from tdlab.extras import import_optional

    import_optional("cmaes", "cmaes", "tune", "--sampler cmaes")  # Optuna's CMA-ES sampler needs it
    return optuna.samplers.CmaEsSampler(seed=settings.seed, warn_independent_sampling=False)


def open_study(settings: TuneSettings, storage: str, resume: bool):
    """The Optuna study: created (refused if the storage holds one of that name), or loaded to resume."""
    optuna = require_optuna()

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    # The stored study draws nothing itself (ask_batch draws in memory): its sampler is never used.
    sampler = optuna.samplers.RandomSampler(seed=settings.seed)
    names = optuna.get_all_study_names(storage)
    if resume:
        if settings.name not in names:
            raise UserError(f"--resume: the storage holds no tuning of {settings.name!r} to continue")
        study = optuna.load_study(study_name=settings.name, storage=storage, sampler=sampler)
        stored, identity = study.user_attrs.get(SETTINGS_ATTR) or {}, settings.identity()
        if stored != identity:
            changed = [k for k in identity if stored.get(k) != identity[k]]
            raise UserError(f"--resume: the tuning in the storage was made with another {', '.join(changed) or 'study'}"
                            "; resume it with the same study, search and objective, or tune into a new folder")
        return study
    if settings.name in names:
        raise UserError(f"--storage: holds a tuning named {settings.name!r} already; pass --resume to continue it "
                        "or give the study another name")
    study = optuna.create_study(study_name=settings.name, storage=storage, sampler=sampler,
                                direction=settings.direction)
    study.set_user_attr(SETTINGS_ATTR, settings.identity())
    return study


def finished_trials(study) -> list:
    """The stored trials (each is stored once its batch is told: complete, or failed saying why)."""
    return [t for t in study.get_trials(deepcopy=False) if t.state.is_finished()]


def batch_study(settings: TuneSettings, trials: list) -> dict:
    """The study that runs a batch: the tuned study with one case per trial (``trial N``)."""
    return {**settings.raw, "cases": [{"label": candidate_label(i), **t.params} for i, t in enumerate(trials)]}


def candidate_label(index: int) -> str:
    """The case label of a batch's ``index``-th trial (its number in the storage is known once it is told)."""
    return f"candidate {index}"


def trial_configurations(prepared, trials: list) -> list[int]:
    """The configuration each trial ran as.

    Trials whose values resolve to the same settings (two draws of one grid
    point, a value that changes nothing) run once, as the first of them: the
    others are found by the settings they resolve to.
    """
    from tdlab.experiment.study import expand, settings_fingerprint

    by_label = {c.case: c.index for c in prepared.configurations}
    by_settings = {settings_fingerprint(c.study): c.index for c in prepared.configurations}
    indices = []
    for trial in trials:
        index = by_label.get(candidate_label(len(indices)))
        if index is None:
            alone = {**{k: v for k, v in prepared.raw.items() if k != "cases"}, "cases": [dict(trial.params)]}
            index = by_settings[settings_fingerprint(expand(alone)[1][0].study)]
        indices.append(index)
    return indices


class TuningClock:
    """Seconds of simulation over a tuning's batches: the finished batches' and the running one's clock."""

    def __init__(self) -> None:
        self.done = 0.0
        self.current = None

    def batch(self):
        """A fresh clock for the batch about to run (:func:`tdlab.api.execute` starts it)."""
        from tdlab.executors.clock import SimulationClock

        if self.current is not None:
            self.done += self.current.seconds()
        self.current = SimulationClock()
        return self.current

    def seconds(self) -> float:
        return self.done + (self.current.seconds() if self.current is not None else 0.0)


def run_batch(settings: TuneSettings, trials: list, *, engine: str, executor, progress, status, prepared_hook=None,
              clock=None):
    """Run one batch's trials as one population; return its Results, each trial's configuration, the pruning.

    ``prepared_hook(prepared)`` is called once the population is built, before
    it runs.  With a pruner, the run's stopper is a
    :class:`~tdlab.tune.pruning.BatchPruning` (returned, with what it pruned);
    without one, ``None``.
    """
    from tdlab.api import execute, prepare
    from tdlab.tune.pruning import BatchPruning

    prepared = prepare(batch_study(settings, trials), engine=engine)
    configs = trial_configurations(prepared, trials)
    if prepared_hook is not None:
        prepared_hook(prepared)
    pruning = BatchPruning(prepared, trials, configs) if settings.pruner != "none" else None
    results = execute(prepared, progress, executor=executor, status=status, stopper=pruning,
                      clock=clock.batch() if clock is not None else None)
    return results, configs, pruning


def tell_batch(study, settings: TuneSettings, trials: list, results, configs: list[int], batch_index: int,
               distributions: dict, pruning=None) -> list[int]:
    """Store the batch's trials, told: each one's objective (a non-finite one fails it, saying why) and summary.

    The trials were drawn in memory (:func:`ask_batch`); they are written to
    the storage together, once the batch has run, each with the attributes
    the sampler set while drawing it (the grid sampler's point), so the next
    batch's draws know them, and with the evaluation returns reported for
    pruning (a pruned trial is stored as pruned, its value the last one
    reported).  Returns their numbers in the storage.
    """
    from optuna.trial import TrialState, create_trial

    summary = results.summary.set_index("config")
    if settings.objective not in summary.columns:
        raise UserError(f"--objective {settings.objective}: not a column of this study's summary (it has "
                        f"{', '.join(c for c in summary.columns if c.endswith(('mean', 'iqm', 'rate')))})")
    told = []
    for position, (trial, config) in enumerate(zip(trials, configs)):
        row = summary.loc[config]
        numbers_of_row = {}
        for column in summary.columns:
            value = row[column]
            if column not in ("label", "case") and isinstance(value, numbers.Real) and not isinstance(value, bool):
                value = float(value)  # numpy's numbers too; JSON for the storage
                numbers_of_row[column] = value if math.isfinite(value) else None
        attributes = {SUMMARY_ATTR: numbers_of_row, BATCH_ATTR: batch_index}
        value = float(row[settings.objective])
        drawn = trial.study._storage.get_trial(trial._trial_id)  # the draw's own attributes (the grid's point)
        reported = dict(pruning.values[position]) if pruning is not None else {}
        common = dict(params=dict(trial.params), distributions={k: distributions[k] for k in trial.params},
                      system_attrs=dict(drawn.system_attrs), intermediate_values=reported)
        if pruning is not None and position in pruning.pruned:
            step = pruning.pruned[position]
            told.append(create_trial(state=TrialState.PRUNED, value=reported[step],
                                     user_attrs={**attributes, PRUNED_ATTR: step}, **common))
            continue
        if math.isfinite(value):
            told.append(create_trial(state=TrialState.COMPLETE, value=value, user_attrs=attributes, **common))
            continue
        why = (f"every seed diverged ({int(row['diverged'])} of {int(row['seeds'])})"
               if int(row["diverged"]) == int(row["seeds"]) else f"{settings.objective} is not a finite number")
        told.append(create_trial(state=TrialState.FAIL, user_attrs={**attributes, WHY_ATTR: why}, **common))
    first = len(study.get_trials(deepcopy=False))
    study.add_trials(told)
    return list(range(first, first + len(told)))


def ask_batch(study, sampler, distributions: dict, count: int, direction: str, pruner=None) -> list:
    """``count`` trials drawn by ``sampler`` from every trial stored so far, in memory.

    The draws are made on an in-memory copy of the stored trials: a sampler
    reading a database for each of a batch's draws (TPE reads every trial for
    each, the batch's own running ones included) would cost more than the
    batch's simulation.  With TPE's constant liar, each draw sees the batch's
    earlier ones as running, so a batch spreads out.  The trials are stored
    when the batch is told (:func:`tell_batch`).
    """
    import optuna

    mirror = optuna.create_study(direction=direction, sampler=sampler, pruner=pruner or optuna.pruners.NopPruner())
    mirror.add_trials(finished_trials(study))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the grid sampler's "exhausted" note: trials are capped
        return [mirror.ask(distributions) for _ in range(count)]


def tune_loop(settings: TuneSettings, study, *, engine: str = "auto", executor=None,
              progress: Callable[[int, int], None] | None = None,
              on_batch: Callable[[int, int, int], None] | None = None,
              after_batch: Callable[[BatchRecord], None] | None = None,
              status=None, clock: TuningClock | None = None) -> list[BatchRecord]:
    """Ask, run and tell batches until ``settings.trials`` trials are finished; return what each batch did.

    ``on_batch(index, trials, seeds, episodes)`` is called before a batch runs (a
    progress display sizes its bar), ``progress`` during it (episodes done,
    agent-steps: as :func:`tdlab.api.execute`'s), ``after_batch`` once it is
    told (the folder is written there).
    """
    distributions = {p.key: p.distribution() for p in settings.parameters}
    from tdlab.tune.pruning import make_pruner

    sampler = make_sampler(settings)
    pruner = make_pruner(settings.pruner)
    records = []
    batch_index = len({t.user_attrs.get(BATCH_ATTR) for t in finished_trials(study)} - {None})
    while True:
        left = settings.trials - len(finished_trials(study))
        if left <= 0:
            break
        started = time.perf_counter()
        trials = ask_batch(study, sampler, distributions, min(settings.batch, left), settings.direction, pruner)
        hook = None if on_batch is None else (
            lambda prepared, i=batch_index, n=len(trials): on_batch(i, n, settings.seeds, prepared.total_episodes))
        # An interrupt or a failure here leaves the batch out of the storage: --resume draws it again.
        results, configs, pruning = run_batch(settings, trials, engine=engine, executor=executor, progress=progress,
                                              status=status, prepared_hook=hook, clock=clock)
        numbers_told = tell_batch(study, settings, trials, results, configs, batch_index, distributions, pruning)
        record = BatchRecord(batch_index, numbers_told, round(time.perf_counter() - started, 3),
                             results.run["simulation_seconds"], results.run["agent_steps"])
        records.append(record)
        if after_batch is not None:
            after_batch(record)
        batch_index += 1
    return records
