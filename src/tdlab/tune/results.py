"""What a tuning leaves: the trials table, the best trial as a study file, tune.json, figures; and its result object.

:class:`TuneRecorder` writes the folder (:mod:`tdlab.tune.folder`) after every
batch, each file whole; :class:`TuneResults` is what :func:`tdlab.tune`
returns and what :meth:`TuneResults.load` reads back from a folder.
"""

from __future__ import annotations

import copy
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from tdlab.out_files import write_atomically
from tdlab.tune import folder as files
from tdlab.tune.runner import BATCH_ATTR, PRUNED_ATTR, SUMMARY_ATTR, WHY_ATTR, BatchRecord, TuneSettings, finished_trials


def trials_table(study) -> pd.DataFrame:
    """One row per trial: ``number``, ``state``, ``value``, ``batch``, ``params.KEY`` …, ``summary.COLUMN`` …, ``why``."""
    rows = []
    for trial in study.get_trials(deepcopy=False):
        row = {"number": trial.number, "state": trial.state.name,
               "value": trial.value if trial.value is not None else math.nan,
               "batch": trial.user_attrs.get(BATCH_ATTR)}
        row.update({f"params.{k}": v for k, v in trial.params.items()})
        row.update({f"summary.{k}": (math.nan if v is None else v)
                    for k, v in (trial.user_attrs.get(SUMMARY_ATTR) or {}).items() if k not in trial.params})
        row["why"] = trial.user_attrs.get(WHY_ATTR)  # None (empty in trials.csv) unless tdlab failed the trial
        row["pruned_at"] = trial.user_attrs.get(PRUNED_ATTR)  # the training episodes a pruned trial had done
        rows.append(row)
    columns = ["number", "state", "value", "batch"]
    table = pd.DataFrame(rows, columns=None if rows else columns)
    return table.astype({"batch": "Int64"}) if rows else table


def _safe_storage(url: str) -> str:
    """The storage URL without a password (tune.json may be shared)."""
    from urllib.parse import urlsplit, urlunsplit

    parts = urlsplit(url)
    if parts.password:
        netloc = parts.netloc.replace(f":{parts.password}@", ":***@")
        return urlunsplit(parts._replace(netloc=netloc))
    return url


def best_study(settings: TuneSettings, params: dict) -> dict:
    """The tuned study with the best trial's values set: what ``best.yaml`` holds."""
    from tdlab.experiment.study import set_dotted

    study = copy.deepcopy(settings.raw)
    for key, value in params.items():
        set_dotted(study, key, value)
    return study


@dataclass
class TuneRecorder:
    """Writes a tuning's folder as the tuning goes."""

    settings: TuneSettings
    study: object
    out: Path
    storage: str
    plots: bool = True
    batches: list[BatchRecord] = field(default_factory=list)

    def batch_done(self, record: BatchRecord) -> None:
        self.batches.append(record)
        self.write(final=False)

    def _best(self) -> dict | None:
        from optuna.trial import TrialState

        done = [t for t in self.study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))]
        if not done:
            return None
        best = self.study.best_trial
        return {"number": best.number, "value": best.value, "params": dict(best.params)}

    def write(self, final: bool) -> "TuneResults":
        """Write trials.csv, best.yaml (once a trial finished) and tune.json; with ``final``, the figures too."""
        import yaml

        from tdlab import provenance
        from tdlab._version import __version__
        import optuna

        table = trials_table(self.study)
        write_atomically(self.out / files.TRIALS_FILE, table.to_csv(index=False))
        best = self._best()
        if best is not None:
            header = (f"# The best trial of a tdlab tuning: trial {best['number']}, {self.settings.objective} = "
                      f"{best['value']:.6g} ({self.settings.direction}).\n# `tdlab run` of this file reruns it "
                      "exactly (the same seeds).\n")
            text = yaml.safe_dump(best_study(self.settings, best["params"]), sort_keys=False, allow_unicode=True)
            write_atomically(self.out / files.BEST_FILE, header + text)
        skipped: dict[str, str] = {}
        if final and self.plots:
            skipped = self._draw(table)
        info = {
            "signature": files.SIGNATURE,
            "state": "finished" if final else "running",
            "study": self.settings.name,
            "objective": self.settings.objective,
            "direction": self.settings.direction,
            "sampler": self.settings.sampler,
            "pruner": self.settings.pruner,
            "seed": self.settings.seed,
            "trials": self.settings.trials,
            "batch": self.settings.batch,
            "seeds": self.settings.seeds,
            "search": self.settings.search,
            "storage": _safe_storage(self.storage),
            "best": best,
            "finished_trials": len(finished_trials(self.study)),  # interrupted trials, asked again, do not count
            "batches": [vars(b) for b in self.batches],
            "agent_steps": sum(b.agent_steps for b in self.batches),
            "simulation_seconds": round(sum(b.simulation_seconds for b in self.batches), 6),
            "seconds": round(sum(b.seconds for b in self.batches), 3),
            "figures_skipped": skipped,
            "tdlab": __version__,
            "optuna": optuna.__version__,
            **provenance.environment(),
        }
        write_atomically(self.out / files.TUNE_FILE, json.dumps(info, indent=2, default=str) + "\n")
        return TuneResults(trials=table, run=info, folder=self.out, best_config=best_study(
            self.settings, best["params"]) if best else None)

    def _draw(self, table: pd.DataFrame) -> dict[str, str]:
        """The figures, drawn into a staging folder that then replaces ``plots/`` whole; returns what was skipped."""
        import shutil
        import tempfile

        import optuna

        from tdlab.tune.figures import draw_all

        importances: dict[str, float] = {}
        complete = table[table["state"] == "COMPLETE"]
        if len(complete) >= 2 and complete["value"].nunique() > 1:
            importances = optuna.importance.get_param_importances(self.study)
        title = f"{self.settings.name} (tuned)"
        stage = Path(tempfile.mkdtemp(prefix=".plots.", suffix=".partial", dir=self.out))
        try:
            _, skipped = draw_all(table, self.settings.parameters, importances, stage, title=title,
                                  objective=self.settings.objective, direction=self.settings.direction,
                                  seeds=self.settings.seeds)
            if skipped:
                (stage / "skipped.txt").write_text("".join(f"{k}: {v}\n" for k, v in skipped.items()))
            plots = self.out / files.PLOTS_DIR
            aside = None
            if plots.exists():
                aside = Path(tempfile.mkdtemp(prefix=".plots.", suffix=".partial", dir=self.out))
                plots.replace(aside / "old")
            umask = os.umask(0)
            os.umask(umask)
            stage.chmod(0o777 & ~umask)  # mkdtemp makes it private; plots/ gets the usual permissions
            stage.replace(plots)
            if aside is not None:
                shutil.rmtree(aside, ignore_errors=True)
        finally:
            if stage.exists():
                shutil.rmtree(stage, ignore_errors=True)
        return skipped


@dataclass
class TuneResults:
    """A tuning's outcome: its trials table, ``tune.json`` (``run``), the folder, the best configuration."""

    trials: pd.DataFrame
    run: dict
    folder: Path
    best_config: dict | None = None

    @property
    def best_params(self) -> dict | None:
        return (self.run.get("best") or {}).get("params")

    @property
    def best_value(self) -> float | None:
        return (self.run.get("best") or {}).get("value")

    @classmethod
    def load(cls, directory: str | Path) -> "TuneResults":
        """Read a tuning folder back (refused, with a message, if it is not one)."""
        import yaml

        from tdlab.errors import UserError

        folder = Path(directory)
        if not files.is_tune_folder(folder):
            raise UserError(f"{folder}: not a tdlab tune folder (no {files.TUNE_FILE} signed by tdlab)")
        run = json.loads((folder / files.TUNE_FILE).read_text(encoding="utf-8"))
        trials = pd.read_csv(folder / files.TRIALS_FILE)
        best_file = folder / files.BEST_FILE
        best = yaml.safe_load(best_file.read_text(encoding="utf-8")) if best_file.is_file() else None
        return cls(trials=trials, run=run, folder=folder, best_config=best)

    def _repr_html_(self) -> str:
        """What Jupyter shows: the tuning in a few facts, its ten best trials and the optimisation history."""
        from tdlab.notebook.html import html_summary, png_of
        from tdlab.tune.figures import plot_history

        run = self.run
        best = run.get("best")
        facts = [("objective", f"{run.get('objective')} ({run.get('direction')})"),
                 ("trials", f"{run.get('finished_trials')} finished, {run.get('batch')} per batch, "
                            f"{run.get('seeds')} seeds each, sampler {run.get('sampler')} (seed {run.get('seed')})"),
                 ("simulation", f"{int(run.get('agent_steps', 0)):,} agent-steps in "
                                f"{float(run.get('simulation_seconds', 0.0)):.1f} s")]
        if best:
            values = ", ".join(f"{k} = {v!r}" for k, v in best["params"].items())
            facts.insert(0, ("best", f"trial {best['number']}: {best['value']:.6g} with {values}"))
        order = self.trials.sort_values("value", ascending=run.get("direction") == "minimize", na_position="last")
        shown = [c for c in order.columns if c in ("number", "state", "value") or c.startswith("params.")]
        if getattr(self, "_history", None) is None:
            self._history = png_of(lambda path: plot_history(
                self.trials, path, title=f"{run.get('study')} (tuned)", objective=str(run.get("objective")),
                direction=str(run.get("direction")), seeds=int(run.get("seeds") or 0)))
        png, why = self._history
        return html_summary(f"{run.get('study')} — tuned", facts, order[shown].head(10), png, no_figure=why,
                            figure_alt="optimisation history", table_caption="the ten best trials (trials.csv has "
                                                                               "every trial and column)")
