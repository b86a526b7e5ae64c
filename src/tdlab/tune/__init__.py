"""Tuning a study's parameters with Optuna, a batch of trials × seeds per compiled run.

>>> import tdlab
>>> tuned = tdlab.tune("my-study.yaml", trials=64, batch=16, out="runs/tuned")
>>> tuned.best_params              # {'learner.alpha': 0.083, 'exploration.epsilon': 0.04}
>>> tuned.trials                   # one row per trial (trials.csv)
>>> tdlab.run("runs/tuned/best.yaml")   # the best trial again, to the same numbers

The study names what to search in its ``search:`` section (:mod:`tdlab.tune.space`);
the objective is a column of the run's summary (:mod:`tdlab.tune.objective`);
:mod:`tdlab.tune.runner` asks, runs and tells the batches; :mod:`tdlab.tune.folder`
is the output folder; :mod:`tdlab.tune.results` the result and what is written.
Importing this package is light: Optuna, pandas and the engine load when a
tuning starts.
"""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable

__all__ = ["tune"]


def tune(study, *, trials: int, batch: int = 16, out: str | Path, storage: str | None = None,
         objective: str = "final_return_mean", direction: str | None = None, sampler: str = "tpe", seed: int = 0,
         resume: bool = False, engine: str = "auto", executor: str = "local", address: str | None = None,
         shards: int | None = None, set: dict[str, Any] | None = None,
         progress: Callable[[int, int], None] | bool | None = None, on_batch=None, plots: bool = True,
         pruner: str = "none", **overrides: Any):
    """Tune ``study``'s ``search`` parameters: ``trials`` trials, ``batch`` at a time, written to ``out``.

    Each batch is one population (its trials × the study's seeds) on the
    compiled engine (or on Ray with ``executor="ray"``).  ``objective`` is a
    summary column (default ``final_return_mean``; e.g. ``final_return_iqm``,
    ``final_return_ci_low``), ``direction`` defaults to the objective's natural
    one.  ``storage`` is any URL Optuna accepts (default: SQLite in ``out``);
    ``resume=True`` continues the tuning kept in ``out`` (and ``storage``).
    ``pruner`` (``"median"`` or ``"halving"``; the study needs ``evaluation``
    rows) stops a trial that falls behind in the same run (:mod:`tdlab.tune.pruning`).
    ``progress`` as for :func:`tdlab.run`: a callable is called as episodes
    finish; ``True`` shows one bar for the whole tuning (each batch's episodes
    added as it starts), ``None`` (the default) shows it in Jupyter only.
    ``overrides``/``set`` change the study as for :func:`tdlab.run`.
    Returns :class:`tdlab.tune.results.TuneResults`.
    """
    from tdlab.engine import ENGINES  # the package alone is light
    from tdlab.errors import UserError
    from tdlab.executors.options import ExecutorOptions
    from tdlab.experiment.precheck import refuse_before_the_engine
    from tdlab.results import rundir
    from tdlab.results.lock import describe_command
    from tdlab.tune import folder as files
    from tdlab.tune.runner import prepare_tuning

    # Everything given is checked before Optuna, pandas or the engine load: a refusal is instant.
    if engine not in ENGINES:
        raise UserError(f"--engine: must be one of {', '.join(ENGINES)} (got {engine!r})")
    settings = prepare_tuning(study, trials=trials, batch=batch, objective=objective, direction=direction,
                              sampler=sampler, seed=seed, set=set, **overrides)
    from tdlab.tune.pruning import check_pruner

    settings.pruner = check_pruner(pruner, evaluation=settings.evaluation, direction=settings.direction,
                                   executor=executor)
    options = ExecutorOptions(executor, address, shards)
    target = Path(out)
    with rundir.sole_writer(target, command=f"tdlab.tune(out={str(out)!r}) in {describe_command()}"):
        target = files.check_tune_target(target, resume)
        refuse_before_the_engine(settings.probes, engine)
        from tdlab.tune.runner import open_study, require_optuna, tune_loop

        require_optuna()  # a missing extra is said before anything is made
        from tdlab.tune.results import TuneRecorder

        if storage is None:  # the folder holds the SQLite file
            target.mkdir(parents=True, exist_ok=True)
        url = storage or f"sqlite:///{(target / files.STORAGE_FILE).resolve()}"
        optuna_study = open_study(settings, url, resume)  # a user's storage is checked before the folder is made
        target.mkdir(parents=True, exist_ok=True)
        recorder = TuneRecorder(settings, optuna_study, target, url, plots=plots)
        recorder.write(final=False)  # the folder says what it is from the start (and --resume finds it)
        with _tuning_bar(progress, on_batch) as (callback, batch_hook, clock):
            tune_loop(settings, optuna_study, engine=engine, executor=options, progress=callback, on_batch=batch_hook,
                      after_batch=lambda record: recorder.batch_done(record), clock=clock)
        return recorder.write(final=True)


@contextmanager
def _tuning_bar(progress, on_batch):
    """``(progress callback, on_batch hook, clock)`` for the tuning: a callable as given, or one bar for it all.

    ``progress`` is :func:`tune`'s: a callable (used as it is, no bar), ``True``
    (a bar), ``False`` (none), ``None`` (a bar in Jupyter only, as
    :func:`tdlab.run` shows one).
    """
    from tdlab.tune.runner import TuningClock

    clock = TuningClock()
    if callable(progress) or progress is False:
        yield (progress if callable(progress) else None), on_batch, clock
        return
    from tdlab.progress_bar import RunProgress, in_jupyter

    if progress is None and not in_jupyter():
        yield None, on_batch, clock
        return
    from rich.console import Console

    bar = RunProgress(0, clock, Console(stderr=True))

    def batch_started(index: int, n_trials: int, seeds: int, episodes: int) -> None:
        bar.extend(episodes)
        bar.describe(f"tuning (batch {index + 1}: {n_trials} trials × {seeds} seeds)")
        if on_batch is not None:
            on_batch(index, n_trials, seeds, episodes)

    with bar:
        yield bar.progress, batch_started, clock
        bar.describe("tuned")
