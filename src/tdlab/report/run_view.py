"""One run folder, read and arranged for the report: header facts, summary, figures, study, provenance."""

from __future__ import annotations

import base64
import datetime as dt
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from tdlab.plots.titles import changes, run_title
from tdlab.report import figures as figure_kinds
from tdlab.report import tables
from tdlab.results import rundir
from tdlab.results.results import Results

#: A figure larger than this is left out of the page (and the page says so): one file must stay shareable.
MAX_FIGURE_BYTES = 20 * 1024 * 1024
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: How the value heatmaps name the snapshot moments.
MOMENT_NAMES = {"0": "before training", "1": "after 1 episode", "half": "half-way", "end": "the end"}


@dataclass(frozen=True)
class Figure:
    file: str
    title: str
    caption: str
    alt: str
    src: str                          # a data: URI
    width: int
    height: int


@dataclass
class RunView:
    key: str                          # how the report names the run (its folder's name, made unique)
    anchor: str                       # the HTML id of its section
    folder: str                       # the folder as given
    results: Results
    name: str                         # the study's name (what --curve RUN:LABEL names a run by)
    title: str                        # the name, and what the run changed (--seeds, --episodes, --set), if anything
    description: str
    facts: list[tuple[str, str]]
    study_yaml: str
    summary: tables.Table
    figures: list[Figure]
    left_out: list[str] = field(default_factory=list)
    provenance: list[tuple[str, str]] = field(default_factory=list)
    highlights: list[str] = field(default_factory=list)

    @property
    def labels(self) -> dict[int, str]:
        return labels_of(self.results)


def labels_of(results: Results) -> dict[int, str]:
    summary = results.summary
    if len(summary) and {"config", "label"} <= set(summary.columns):
        return {int(c): str(label) for c, label in zip(summary["config"], summary["label"])}
    configs = results.agents.drop_duplicates("config")
    return {int(c): str(label) for c, label in zip(configs["config"], configs["label"])}


def png_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a PNG's header, or None if ``data`` is not a PNG."""
    if len(data) < 24 or not data.startswith(PNG_SIGNATURE) or data[12:16] != b"IHDR":
        return None
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def run_facts(results: Results) -> figure_kinds.RunFacts:
    """The numbers a caption states, read from the run's own tables."""
    from tdlab.plots.learning_curves import smoothing_window
    from tdlab.plots.windowed import DEFAULT_WINDOW

    agents, config = results.agents, results.config
    episodes = results.episode_rows(["agent", "phase", "episode"])  # three columns, not the whole table
    train = episodes[episodes["phase"] == "train"]
    n_train = int(train["episode"].max()) + 1 if len(train) else 0
    test = episodes[episodes["phase"] == "test"]
    test_per_agent = int(test.groupby("agent").size().max()) if len(test) else 0
    moments = tuple(f"{MOMENT_NAMES.get(str(m['label']), 'episode')} (episode {m['episode']})"
                    for m in results.run.get("snapshots") or [])
    hints = config.get("plots") or {}
    return figure_kinds.RunFacts(
        name=str(config.get("name", "")),
        seeds=int(agents.groupby("config").size().max()) if len(agents) else 0,
        train_episodes=n_train,
        smoothing=smoothing_window(n_train) if n_train else 1,
        window=int(hints.get("window", DEFAULT_WINDOW)),
        diverged=int(agents["diverged_episode"].notna().sum()) if "diverged_episode" in agents else 0,
        has_eval=bool((episodes["phase"] == "eval").any()),
        test_episodes=test_per_agent,
        snapshots=moments,
        labels=labels_of(results),
    )


def embed_png(path: Path) -> tuple[str, int, int] | str:
    """``(data URI, width, height)`` of a PNG file small enough to embed in a page, or why it is left out."""
    if path.stat().st_size > MAX_FIGURE_BYTES:
        return f"larger than {MAX_FIGURE_BYTES // (1024 * 1024)} MiB, left out"
    data = path.read_bytes()
    size = png_size(data)
    if size is None:
        return "not a PNG image, left out"
    return (data_uri(data), *size)


def read_figures(folder: Path, facts: figure_kinds.RunFacts) -> tuple[list[Figure], list[str]]:
    """Every PNG of ``folder/plots`` as an embedded figure; the notes say what was left out and why."""
    plots = folder / rundir.PLOTS_DIR
    if not plots.is_dir():
        return [], [f"{rundir.PLOTS_DIR}/ is missing: run `tdlab plot {folder}` to draw the figures"]
    found, left_out = [], []
    for path in sorted(plots.glob("*.png"), key=lambda p: figure_kinds.order(p.name)):
        if not path.is_file():
            continue
        embedded = embed_png(path)
        if isinstance(embedded, str):
            left_out.append(f"{path.name}: {embedded}")
            continue
        title, caption, alt = figure_kinds.describe(path.name, facts)
        found.append(Figure(path.name, title, caption, alt, *embedded))
    return found, left_out


def data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def summary_table(results: Results, caption: str) -> tables.Table:
    """The run's summary: one row per configuration, the varied keys, then the statistics.

    A study with cases leads with the configuration's label (the case says what
    it runs); a pure grid leads with its index, and its keys, one sortable
    column each, say the rest (its label only repeats them: it is the index
    cell's tooltip).
    """
    summary = results.summary
    stats = tables.stats_present([summary])
    keys = [c for c in summary.columns if "." in c]
    if "case" in summary.columns and summary["case"].astype(str).tolist() != summary["label"].astype(str).tolist():
        keys.insert(0, "case")  # a case column that only repeats the label says nothing new
    grid_only = bool(keys) and "case" not in summary.columns
    lead = [] if grid_only else [tables.Column("configuration", numeric=False, title="what the configuration runs")]
    lead.append(tables.Column("#", numeric=True, title="the configuration's index (config)"))
    shorts = [key.rsplit(".", 1)[-1] for key in keys]
    headers = [short if shorts.count(short) == 1 else key for key, short in zip(keys, shorts)]
    columns = lead + [tables.Column(header, "varied keys", numeric=_numeric(summary[key]), title=f"the value of {key}")
                      for key, header in zip(keys, headers)]
    columns += [stat.column for stat in stats]
    table = tables.Table(caption, columns)
    for _, row in summary.iterrows():
        index = tables.integer(row["config"])
        if grid_only:
            cells = [tables.Cell(index.text, index.sort, title=str(row["label"]))]
        else:
            cells = [tables.text(row["label"]), index]
        cells += [tables.number(row[k], 6) if _numeric(summary[k]) else tables.text(row[k]) for k in keys]
        table.rows.append(cells + tables.stat_cells(row, stats))
    for column_key in (("final training return", "mean"), ("greedy test return", "mean")):
        tables.mark_best(table, column_key)
    _tidy_numbers(table, keys, summary, first=len(lead))
    table.notes = summary_notes(summary)
    return table


def _best_line(summary, what: str, column: str, low: str | None, high: str | None, as_percent: bool,
               name_of) -> str | None:
    if column not in summary.columns:
        return None
    finite = summary[summary[column].notna()]
    if len(finite) < 1:
        return None
    top = finite[column].max()
    if len(finite) == 1:  # one configuration: nothing to be best among
        what = what.removeprefix("Best ").capitalize()
    if as_percent and top == 0:
        return f"{what}: 0% — no greedy test episode reached the goal."
    best = finite[finite[column] == top]
    row = best.iloc[0]
    show = (lambda v: f"{float(v):.1%}") if as_percent else (lambda v: f"{float(v):,.2f}")
    interval = (f" (95% CI [{show(row[low])}, {show(row[high])}])"
                if low and high and low in row.index and _notna(row[low]) and _notna(row[high]) else "")
    ties = f", tied with {len(best) - 1} other{'s' if len(best) > 2 else ''}" if len(best) > 1 else ""
    return f"{what}: {name_of(row)} — {show(top)}{interval}{ties}."


def _notna(value) -> bool:
    import pandas as pd

    return bool(pd.notna(value))


def highlights(summary, name_of=lambda row: str(row["label"])) -> list[str]:
    """One line each: the best mean final training return, greedy test return and test success rate, and divergences."""
    if not len(summary):
        return []
    lines = [
        _best_line(summary, "Best final training return", "final_return_mean", "final_return_ci_low",
                   "final_return_ci_high", False, name_of),
        _best_line(summary, "Best greedy test return", "test_return_mean", "test_return_ci_low",
                   "test_return_ci_high", False, name_of),
        _best_line(summary, "Best greedy test success rate", "test_success_rate_mean", "test_success_rate_ci_low",
                   "test_success_rate_ci_high", True, name_of),
    ]
    if "diverged" in summary.columns and "seeds" in summary.columns:
        diverged, seeds = int(summary["diverged"].sum()), int(summary["seeds"].sum())
        lines.append(f"Diverged: {diverged} of {seeds} agents (left out of the statistics)." if diverged
                     else f"No agent diverged ({seeds} agents).")
    return [line for line in lines if line]


def summary_notes(summary) -> list[str]:
    """What the summary's columns measure, in this run's numbers."""
    notes = []
    if "final_window" in summary.columns and len(summary):
        windows = sorted({int(w) for w in summary["final_window"].dropna()})
        notes.append("Final training return: each seed's mean return over its last "
                     f"{' or '.join(str(w) for w in windows)} training episodes (10%), under the ε-greedy behaviour "
                     "policy, then the mean over seeds.")
    if "test_return_mean" in summary.columns:
        notes.append("Greedy test return: the greedy policy (ε = 0, ties to the lowest action, no learning) after "
                     "training, each seed's mean over its test episodes, then the mean over seeds.")
    notes.append("95% CI: percentile bootstrap of the mean over seeds (2,000 resamples). IQM: the interquartile "
                 "mean, the mean of the middle 50% of the seeds. Diverged seeds are left out of every statistic and "
                 "counted in the last column.")
    return notes


def _numeric(series) -> bool:
    import pandas as pd

    return pd.api.types.is_numeric_dtype(series) and not pd.api.types.is_bool_dtype(series)


def _tidy_numbers(table: tables.Table, keys: list[str], summary, first: int) -> None:
    """Show a numeric key column's values as written (0.001, not 0.001000)."""
    for offset, key in enumerate(keys):
        if not _numeric(summary[key]):
            continue
        for row in table.rows:
            cell = row[first + offset]
            if cell.sort:
                row[first + offset] = tables.Cell(f"{float(cell.sort):g}", cell.sort)


def _setting(config: dict, key: str, varied: set[str]) -> str:
    """A setting as the summary's key columns show it, or "varied" when the grid or the cases change it."""
    from tdlab.experiment.study import readable

    if key in varied:
        return "varied (see the summary)"
    section, name = key.split(".", 1)
    value = (config.get(section) or {}).get(name)
    return "—" if value is None else str(readable(value))


def header_facts(results: Results) -> list[tuple[str, str]]:
    """The lines under the run's title: environment, learner and its step sizes, exploration, design, length."""
    config = results.config
    env = config.get("env") or {}
    learner = config.get("learner") or {}
    features = config.get("features") or {}
    varied = {c for c in results.summary.columns if "." in c}
    for case in config.get("cases") or []:
        varied |= {k for k in (case if isinstance(case, dict) else {}) if k != "label"}
    n_configs = len(labels_of(results))
    seeds = config.get("seeds")
    agents = results.run.get("agents", len(results.agents))
    changed = changes(results.run, limit=None)
    return ([("modified", "this run changed the study: " + ", ".join(changed))] if changed else []) + [
        ("environment", f"{env.get('id', '?')}" + (f", capped at {env['max_episode_steps']} steps"
                                                   if env.get("max_episode_steps") else "")),
        ("learner", f"{learner.get('kind', '?')} {learner.get('rule', '')}".strip()
         + (f" on {features.get('kind')} features" if features.get("kind") else "")),
        ("step size, discount", f"α = {_setting(config, 'learner.alpha', varied)}, "
                                f"γ = {_setting(config, 'learner.gamma', varied)}"),
        ("exploration", f"ε = {_setting(config, 'exploration.epsilon', varied)}"),
        ("design", f"{n_configs} configuration{'s' if n_configs != 1 else ''} × {seeds} seeds = {agents} agents"),
        ("episodes", f"{config.get('episodes')} training, {config.get('test_episodes', 0)} greedy test per agent"),
    ]


def _seconds(value) -> str:
    return "—" if value is None else f"{float(value):,.1f} s"


def executor_text(run: dict) -> str:
    """The executor that ran the population, from run.json (folders before executors ran in one process)."""
    executor = run.get("executor")
    if executor is None:
        return "local (one process)"
    if not isinstance(executor, dict):
        return str(executor)
    kind = str(executor.get("executor", "?"))
    parts = ["local (one process)" if kind == "local" else kind]
    if executor.get("ray"):
        parts.append(f"Ray {executor['ray']}")
    if executor.get("address"):
        parts.append(f"address {executor['address']}")
    if isinstance(executor.get("shards"), list):
        parts.append(f"{len(executor['shards'])} shards")
    if isinstance(executor.get("nodes"), list):
        parts.append(f"{len(executor['nodes'])} nodes")
    if executor.get("resumed"):
        parts.append("resumed")
    return ", ".join(parts)


def machine_text(machine) -> str:
    if machine is None:
        return "not recorded (run.json before tdlab recorded it)"
    if not isinstance(machine, dict):
        return str(machine)
    words = [str(machine.get("processor") or ""), f"{machine['cores']} cores" if machine.get("cores") else "",
             str(machine.get("system") or "")]
    return ", ".join(w for w in words if w) or "not recorded"


def _readable_date(value) -> str | None:
    """An ISO 8601 date as "2026-12-14 02:04 UTC" (anything else as it is)."""
    if value is None:
        return None
    try:
        stamp = dt.datetime.fromisoformat(str(value))
    except ValueError:
        return str(value)
    if stamp.tzinfo is not None:
        stamp = stamp.astimezone(dt.timezone.utc)
        return f"{stamp:%Y-%m-%d %H:%M} UTC"
    return f"{stamp:%Y-%m-%d %H:%M}"


def provenance(results: Results, folder: Path) -> list[tuple[str, str]]:
    """How, where and when the run ran, from its run.json (what it does not record is said so)."""
    run = results.run
    not_recorded = "not recorded"
    engines = run.get("engine")
    date = _readable_date(run.get("date"))
    if date is None:
        stamp = dt.datetime.fromtimestamp((folder / rundir.RUN_FILE).stat().st_mtime, dt.timezone.utc)
        date = f"{stamp:%Y-%m-%d %H:%M} UTC (run.json's file time; the run did not record its date)"
    rate = run.get("agent_steps_per_second")
    rows = [
        ("tdlab", str(run.get("tdlab", not_recorded))),
        ("numba", str(run.get("numba", not_recorded))),
        ("Python", str(run.get("python", not_recorded))),
        ("engine", ", ".join(engines) if isinstance(engines, list) else str(engines or not_recorded)),
        ("executor", executor_text(run)),
        ("threads", str(run.get("threads", not_recorded))),
        ("agents", f"{run['agents']:,}" if isinstance(run.get("agents"), int) else not_recorded),
        ("agent-steps", f"{run['agent_steps']:,}" if isinstance(run.get("agent_steps"), int) else not_recorded),
        ("seconds", f"{_seconds(run.get('seconds'))} in all"
         + (f" ({_seconds(run.get('simulation_seconds'))} simulation, {_seconds(run.get('compile_seconds'))} "
            "compiling)" if run.get("simulation_seconds") is not None else "")),
        ("agent-steps per second", f"{rate:,.0f} (of simulation)" if isinstance(rate, (int, float)) else "—"),
        ("machine", machine_text(run.get("machine"))),
        ("date", str(date)),
    ]
    notices = run.get("notices") or []
    if notices:
        rows.append(("notes", "; ".join(str(n) for n in notices)))
    return rows


def read_run(folder: str | Path, key: str, anchor: str) -> RunView:
    """Read a run folder (refusing anything that is not one) into a :class:`RunView`."""
    path = Path(folder)
    results = Results.load(path)
    facts = run_facts(results)
    figures, left_out = read_figures(path, facts)
    config = results.config
    name = str(config.get("name", path.name))
    return RunView(
        key=key, anchor=anchor, folder=str(folder), results=results, name=name,
        title=run_title({"name": name}, results.run),
        description=str(config.get("description") or ""),
        facts=header_facts(results),
        study_yaml=yaml.safe_dump(config, sort_keys=False, allow_unicode=True),
        summary=summary_table(results, f"Final performance of every configuration of {run_title({'name': name}, results.run)}, "
                                       "over seeds"),
        figures=figures, left_out=left_out, provenance=provenance(results, path),
        highlights=highlights(results.summary),
    )
