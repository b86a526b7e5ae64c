"""Several runs side by side: their studies key by key, their summaries in one table, chosen curves.

A study is compared as its flattened keys (``learner.alpha``, ``env.id``, …):
a row per key, a column per run, and a row whose values differ is marked, so
what changed between two runs is found at a glance.  Lists stay whole (a grid's
values, a case list) and are shown as one-line YAML.
"""

from __future__ import annotations

from dataclasses import dataclass

import yaml

from tdlab.errors import UserError
from tdlab.report import tables
from tdlab.report.run_view import RunView

#: The most curves one overlaid figure shows and stays readable.
MAX_CURVES = 12

ABSENT = "(not set)"


@dataclass(frozen=True)
class SideBySideRow:
    key: str
    values: list[str]

    @property
    def differs(self) -> bool:
        return len(set(self.values)) > 1

    @property
    def cells(self) -> list[tuple[str, bool]]:
        """Each value, and whether it differs from the first run's (those are emphasised)."""
        return [(value, i > 0 and value != self.values[0]) for i, value in enumerate(self.values)]


def flatten(mapping: dict, prefix: str = "") -> dict[str, object]:
    """Nested mappings as dotted keys; lists and scalars are leaves."""
    flat: dict[str, object] = {}
    for key, value in mapping.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict) and value:
            flat.update(flatten(value, dotted + "."))
        else:
            flat[dotted] = value
    return flat


def shown(value) -> str:
    """A value as a reader writes it in a study file: one line of YAML."""
    if isinstance(value, str):
        return value
    text = yaml.safe_dump(value, default_flow_style=True, width=10_000, allow_unicode=True, sort_keys=False)
    return text.strip().removesuffix("...").strip()  # a bare scalar ends with YAML's "..." document end


def side_by_side(mappings: list[dict]) -> list[SideBySideRow]:
    """One row per key of any of ``mappings`` (first-seen order), one value per mapping."""
    flats = [flatten(m) for m in mappings]
    keys: list[str] = []
    for flat in flats:
        keys += [k for k in flat if k not in keys]
    return [SideBySideRow(k, [shown(f[k]) if k in f else ABSENT for f in flats]) for k in keys]


def provenance_side_by_side(runs: list[RunView]) -> list[SideBySideRow]:
    keys: list[str] = []
    for run in runs:
        keys += [k for k, _ in run.provenance if k not in keys]
    values = [dict(run.provenance) for run in runs]
    return [SideBySideRow(k, [v.get(k, ABSENT) for v in values]) for k in keys]


def combined_summary(runs: list[RunView]) -> tables.Table:
    """Every run's summary rows in one table: run, configuration, then the statistics any run has."""
    stats = tables.stats_present([run.results.summary for run in runs])
    columns = [tables.Column("run", numeric=False, title="the run folder"),
               tables.Column("configuration", numeric=False, title="what the configuration runs")]
    table = tables.Table("Final performance of every configuration of every run, over seeds",
                         columns + [stat.column for stat in stats], row_header=1)
    groups = []
    for run in runs:
        for _, row in run.results.summary.iterrows():
            table.rows.append([tables.text(run.key), tables.text(row["label"]), *tables.stat_cells(row, stats)])
            groups.append(env_id(run))
    for column_key in (("final training return", "mean"), ("greedy test return", "mean")):
        tables.mark_best(table, column_key, groups)
    import pandas as pd

    from tdlab.report.run_view import summary_notes

    table.notes = summary_notes(pd.concat([run.results.summary for run in runs], ignore_index=True))
    return table


def env_id(run: RunView) -> str:
    return str((run.results.config.get("env") or {}).get("id", ""))


def combined_highlights(runs: list[RunView]) -> list[str]:
    """The best configurations over the runs, each named with its run; returns are compared within one environment."""
    import pandas as pd

    from tdlab.report.run_view import highlights

    envs = list(dict.fromkeys(env_id(run) for run in runs))
    lines = []
    for env in envs:
        frames = [run.results.summary.assign(_run=run.key) for run in runs
                  if env_id(run) == env and len(run.results.summary)]
        if not frames:
            continue
        found = highlights(pd.concat(frames, ignore_index=True), lambda row: f"{row['_run']}: {row['label']}")
        lines += [f"{env} — {line}" if len(envs) > 1 else line for line in found]
    return lines


@dataclass(frozen=True)
class Choice:
    """One learning curve to overlay: a configuration of a run."""

    run: RunView
    config: int
    label: str


def best_configuration(run: RunView) -> int | None:
    """The configuration with the highest mean final return (ties: the lowest index); None if none has one."""
    summary = run.results.summary
    if not len(summary) or "final_return_mean" not in summary.columns:
        return None
    finite = summary[summary["final_return_mean"].notna()]
    if not len(finite):
        return None
    best = finite.sort_values(["final_return_mean", "config"], ascending=[False, True]).iloc[0]
    return int(best["config"])


def default_choices(runs: list[RunView]) -> list[Choice]:
    """The best configuration of each run (by mean final training return)."""
    choices = []
    for run in runs:
        best = best_configuration(run)
        if best is not None:
            choices.append(Choice(run, best, run.labels[best]))
    return choices


def _find_run(runs: list[RunView], name: str) -> RunView | None:
    for i, run in enumerate(runs, start=1):
        if name in (run.key, run.folder, str(i)):
            return run
    matches = [run for run in runs if run.name == name]
    return matches[0] if len(matches) == 1 else None


def _configs_matching(run: RunView, wanted: str) -> list[int]:
    labels = run.labels
    exact = [c for c, label in labels.items() if label == wanted]
    if exact:
        return exact
    if wanted.startswith("#") and wanted[1:].isdigit() and int(wanted[1:]) in labels:
        return [int(wanted[1:])]
    return []


def choose_curves(runs: list[RunView], specs: list[str]) -> list[Choice]:
    """The configurations ``--curve`` names, or the best of each run if it names none.

    A spec is ``LABEL`` (that configuration in every run that has it), ``RUN:LABEL``
    (RUN: the run's name in the report, its folder, its study name or its position
    from 1), and LABEL may be ``#N`` for configuration N.  A spec that names nothing
    is refused with the run's labels.
    """
    if not specs:
        return default_choices(runs)
    choices: list[Choice] = []
    for spec in specs:
        found = [Choice(run, c, run.labels[c]) for run in runs for c in _configs_matching(run, spec)]
        if not found and ":" in spec:
            run_name, wanted = spec.split(":", 1)
            run = _find_run(runs, run_name)
            if run is None:
                raise UserError(f"--curve {spec!r}: no run named {run_name!r} (runs: "
                                f"{', '.join(repr(r.key) for r in runs)}, or their position from 1)")
            found = [Choice(run, c, run.labels[c]) for c in _configs_matching(run, wanted)]
            if not found:
                raise UserError(f"--curve {spec!r}: run {run.key!r} has no configuration {wanted!r} "
                                f"(its labels: {_some_labels(run)}, or #N for configuration N)")
        if not found:
            raise UserError(f"--curve {spec!r}: no run has a configuration with this label "
                            f"(labels: {'; '.join(f'{r.key}: {_some_labels(r)}' for r in runs)}; "
                            "or RUN:LABEL, or #N for configuration N)")
        choices += [c for c in found if (c.run.key, c.config) not in {(d.run.key, d.config) for d in choices}]
    if len(choices) > MAX_CURVES:
        raise UserError(f"--curve: {len(choices)} curves chosen; one figure stays readable with at most "
                        f"{MAX_CURVES}")
    return choices


def _some_labels(run: RunView, most: int = 8) -> str:
    labels = list(run.labels.values())
    listed = ", ".join(repr(label) for label in labels[:most])
    return listed + (f", … ({len(labels)} in all)" if len(labels) > most else "")
