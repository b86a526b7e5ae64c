"""The report of a tuning folder: one self-contained HTML page, as ``tdlab report`` writes for a run.

The page holds the tuning's facts (study, objective, sampler, trials, the
best trial), every trial in one sortable table (its parameters, objective and
the summary's CI over seeds), the three figures with their captions, the best
trial as a study file and the search space, and how it ran.  It is built with
the run report's pieces (:mod:`tdlab.report.page`: templates, the strict
Content-Security-Policy, the atomic write; :mod:`tdlab.report.tables`: the
sortable cells), so it reads, prints and stays offline as a run's report does.
"""

from __future__ import annotations

import datetime as dt
import json
import math
from pathlib import Path

import pandas as pd
import yaml

from tdlab.errors import UserError
from tdlab.report import tables
from tdlab.report.run_view import Figure, data_uri, png_size
from tdlab.tune import folder as files
from tdlab.tune.figures import CAPTIONS, HISTORY_FILE, IMPORTANCES_FILE, PARAMS_FILE

TITLES = {HISTORY_FILE: "Optimisation history", IMPORTANCES_FILE: "Parameter importances",
          PARAMS_FILE: "The objective against each parameter"}


def trials_table(trials: pd.DataFrame, objective: str, direction: str) -> tables.Table:
    """Every trial: number, state, objective, parameters, the objective's CI over seeds, diverged seeds."""
    params = [c for c in trials.columns if c.startswith("params.")]
    stem = objective.removesuffix("_mean")
    ci = (f"summary.{stem}_ci_low", f"summary.{stem}_ci_high") if stem != objective else None
    ci = ci if ci and all(c in trials for c in ci) else None
    columns = [tables.Column("trial"), tables.Column("state", numeric=False), tables.Column(objective),
               *[tables.Column(c.removeprefix("params."), group="parameters",
                               numeric=pd.api.types.is_numeric_dtype(trials[c])) for c in params]]
    if ci:
        columns.append(tables.Column("95% CI over seeds", title="95% bootstrap CI of the mean over seeds"))
    columns += [tables.Column("batch"), tables.Column("diverged seeds"), tables.Column("why", numeric=False)]
    table = tables.Table(caption=f"Every trial of the tuning ({objective}, {direction}), in the order asked",
                         columns=columns, row_header=0)
    best = _best_number(trials, direction)
    for _, row in trials.iterrows():
        value = tables.number(row["value"], 4)
        if best is not None and row["number"] == best:
            value = tables.Cell(value.text, value.sort, note="best")
        cells = [tables.integer(row["number"]), tables.text(row["state"]), value]
        for column in params:
            cell = row[column]
            cells.append(tables.number(cell, 6) if pd.api.types.is_numeric_dtype(trials[column])
                         else tables.text(cell))
        if ci:
            cells.append(tables.interval(row[ci[0]], row[ci[1]]))
        cells += [tables.integer(row.get("batch")), tables.integer(row.get("summary.diverged")),
                  tables.text(row.get("why"))]
        table.rows.append(cells)
    return table


def _best_number(trials: pd.DataFrame, direction: str):
    done = trials[trials["state"] == "COMPLETE"]
    if done.empty:
        return None
    index = done["value"].idxmax() if direction == "maximize" else done["value"].idxmin()
    return done.loc[index, "number"]


def figures_of(folder: Path, run: dict) -> tuple[list[Figure], list[str]]:
    """The folder's figures with their captions, and a note per figure that is not there (and why)."""
    plots = folder / files.PLOTS_DIR
    skipped = run.get("figures_skipped") or {}
    shown, notes = [], []
    values = {"objective": run.get("objective"), "seeds": run.get("seeds"), "direction": run.get("direction"),
              "trials": run.get("finished_trials"), "bars": ", with its 95% bootstrap CI over seeds"}
    for name in (HISTORY_FILE, IMPORTANCES_FILE, PARAMS_FILE):
        path = plots / name
        if not path.is_file() or path.is_symlink():
            notes.append(f"{TITLES[name]}: not drawn ({skipped.get(name, 'no such file in plots/')}).")
            continue
        png = path.read_bytes()
        size = png_size(png)
        if size is None:
            notes.append(f"{TITLES[name]}: plots/{name} is not a PNG file; left out.")
            continue
        shown.append(Figure(name, TITLES[name], CAPTIONS[name].format(**values), TITLES[name], data_uri(png), *size))
    return shown, notes


def tune_context(directory: str | Path, title: str | None = None) -> dict:
    """Everything the tuning's page shows, read from its folder (nothing is written)."""
    from tdlab._version import __version__

    folder = Path(directory)
    if not files.is_tune_folder(folder):
        raise UserError(f"RUN {folder}: not a tdlab tune folder (no {files.TUNE_FILE} signed by tdlab)")
    try:
        run = json.loads((folder / files.TUNE_FILE).read_text(encoding="utf-8"))
        trials = pd.read_csv(folder / files.TRIALS_FILE)
    except (OSError, ValueError) as exc:
        raise UserError(f"RUN {folder}: the tuning folder cannot be read ({exc})") from None
    best = run.get("best")
    facts = [("objective", f"{run.get('objective')} ({run.get('direction')})"),
             ("trials", f"{run.get('finished_trials')} of {run.get('trials')}, {run.get('batch')} per batch, "
                        f"{run.get('seeds')} seeds each (the same seeds for every trial)"),
             ("sampler", f"{run.get('sampler')}, seed {run.get('seed')}"),
             ("state", str(run.get("state")))]
    highlights = []
    if best:
        values = ", ".join(f"{k} = {v!r}" for k, v in best["params"].items())
        highlights.append(f"Best: trial {best['number']}, {run.get('objective')} = {best['value']:.6g}, with {values}.")
    failed = int((trials["state"] == "FAIL").sum()) if len(trials) else 0
    if failed:
        highlights.append(f"{failed} trial{'s' if failed != 1 else ''} failed (see the why column).")
    figures, left_out = figures_of(folder, run)
    best_file = folder / files.BEST_FILE
    provenance = [("tdlab", str(run.get("tdlab"))), ("Optuna", str(run.get("optuna"))),
                  ("storage", str(run.get("storage"))),
                  ("simulation", f"{int(run.get('agent_steps') or 0):,} agent-steps in "
                                 f"{float(run.get('simulation_seconds') or 0):.1f} s of simulation, "
                                 f"{float(run.get('seconds') or 0):.1f} s in all"),
                  ("batches", str(len(run.get("batches") or [])))]
    provenance += [(key, str(run[key])) for key in ("python", "machine", "date") if key in run]
    seconds = [b.get("seconds") for b in run.get("batches") or [] if b.get("seconds") is not None]
    if seconds and all(isinstance(s, (int, float)) and math.isfinite(s) for s in seconds):
        provenance.append(("seconds per batch", ", ".join(f"{s:.1f}" for s in seconds)))
    return {
        "title": title or f"{run.get('study')} — tuned",
        "tdlab_version": __version__,
        "made": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "tuning": {
            "folder": str(folder), "facts": facts, "highlights": highlights,
            "trials": trials_table(trials, str(run.get("objective")), str(run.get("direction"))),
            "figures": figures, "left_out": left_out,
            "best_yaml": best_file.read_text(encoding="utf-8") if best_file.is_file() else "",
            "search_yaml": yaml.safe_dump(run.get("search") or {}, sort_keys=False, allow_unicode=True),
            "provenance": provenance,
        },
    }


def write_tune_report(directory: str | Path, out: str | Path, *, force: bool = False,
                      title: str | None = None) -> Path:
    """Write the HTML report of the tuning folder ``directory`` to ``out`` (whole or not at all)."""
    import jinja2
    from markupsafe import Markup

    from tdlab.report import page

    target = page.check_out_file(Path(out), force)
    context = tune_context(directory, title)
    environment = page.environment()
    environment.loader = jinja2.ChoiceLoader([jinja2.PackageLoader("tdlab.tune", "templates"),
                                              environment.loader])
    style, script = page.asset("report.css"), page.asset("report.js")
    html = environment.get_template("tune.html.j2").render(**context, style=Markup(style), script=Markup(script),
                                                          csp=page.content_security_policy(style, script))
    return page.write_atomically(target, html)
