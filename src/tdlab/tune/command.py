"""``tdlab tune`` on the command line: the checks, a progress display per batch, the best trial at the end.

Kept apart from :mod:`tdlab.cli` (which only declares the options) so the
command line stays one screen per command.  Bad input ends in one message and
exit status 2 before Optuna or the engine load; Ctrl-C (or SIGTERM) ends the
batch under way unfinished, with the folder holding every finished trial and
the hint to ``--resume``.
"""

from __future__ import annotations

from pathlib import Path

from rich.markup import escape

from tdlab.errors import RunFailed, UserError
from tdlab.excerpt import printable


def tune_command(console, out, fail, *, study: str, trials: int, batch: int, out_dir: Path, storage, objective: str,
                 direction, sampler: str, pruner: str, seed: int, resume: bool, seeds, episodes, assignments, engine: str,
                 executor: str, address, plots: bool) -> None:
    """Run ``tdlab tune`` (``console``: messages and progress, ``out``: results, ``fail``: the CLI's refusal)."""
    import typer
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    from tdlab.experiment.study import parse_assignment
    from tdlab.stopping import Terminated, sigterm_interrupts
    from tdlab.tune import tune

    try:
        overrides = dict(parse_assignment(a) for a in assignments)
        if seeds is not None:
            overrides["seeds"] = seeds
        if episodes is not None:
            overrides["episodes"] = episodes
        columns = [TextColumn("[progress.description]{task.description}"), BarColumn(), MofNCompleteColumn(),
                   TextColumn("{task.fields[unit]}")]
        with sigterm_interrupts(), Progress(*columns, console=console, transient=False) as bar:
            tasks: dict[str, int] = {}

            def on_batch(index: int, n_trials: int, n_seeds: int, n_episodes: int) -> None:
                if "batch" in tasks:
                    bar.remove_task(tasks["batch"])
                tasks["batch"] = bar.add_task(f"batch {index + 1}: {n_trials} trials × {n_seeds} seeds",
                                              total=n_episodes, unit="episodes")

            def progress(done: int, _steps: int) -> None:
                bar.update(tasks["batch"], advance=done)

            results = tune(study, trials=trials, batch=batch, out=out_dir, storage=storage, objective=objective,
                           direction=direction, sampler=sampler, seed=seed, resume=resume, engine=engine,
                           executor=executor, address=address, set=overrides, progress=progress,
                           on_batch=on_batch, plots=plots, pruner=pruner)
    except KeyboardInterrupt as exc:
        stopped = "stopped by SIGTERM" if isinstance(exc, Terminated) else "interrupted"
        console.print(f"[yellow]{stopped}:[/] the batch under way did not finish; {escape(str(out_dir))} holds every "
                      "finished trial; continue with the same command and --resume", highlight=False)
        raise typer.Exit(143 if isinstance(exc, Terminated) else 130)
    except UserError as exc:
        fail(str(exc))
        return
    except RunFailed as exc:
        console.print(f"[bold red]tuning failed:[/] {escape(str(exc))}", highlight=False)
        raise typer.Exit(1)
    run = results.run
    best = run.get("best")
    out.print(f"{run['finished_trials']} trials of {printable(run['study'])} ({run['objective']}, {run['direction']}), "
              f"{run['agent_steps']:,} agent-steps in {run['simulation_seconds']:.1f} s of simulation",
              markup=False, highlight=False)
    if best is None:
        out.print("no trial finished with a finite objective (trials.csv says why each failed)", highlight=False)
    else:
        values = ", ".join(f"{k}={v!r}" for k, v in best["params"].items())
        out.print(f"best: trial {best['number']}, {run['objective']} = {best['value']:.6g} with {values}",
                  markup=False, highlight=False)
        out.print(f"rerun it: tdlab run {out_dir / 'best.yaml'}", markup=False, highlight=False, soft_wrap=True)
    out.print(f"tuning folder: {out_dir}", markup=False, highlight=False, soft_wrap=True)
