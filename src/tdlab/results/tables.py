"""Turn an :class:`EpisodeLog` into the tables of a run folder.

- ``episodes``: one row per agent and episode (``agent``, ``seed``, ``phase``,
  ``episode``, ``return``, ``length``, ``epsilon``, ``case`` when the study has
  cases, and one column per grid or case key, named by its dotted key).
- ``agents``: one row per agent: its configuration, seed and, if it diverged,
  the episode where its TD error stopped being finite.
- ``summary``: one row per configuration (see :func:`summary_table`), from
  the log's running statistics over every episode.

The episodes table is written slice by slice from the log's spill
(:mod:`tdlab.results.episodes_file`); :func:`agent_frame` makes one agent's rows.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from tdlab.engine.records import EpisodeLog, final_window
from tdlab.experiment.study import Configuration, readable
from tdlab.results.stats import summarize

if TYPE_CHECKING:  # the agents' module loads numba: reading a run folder never needs it
    from tdlab.engine.agents import Agent

def key_columns(configurations: list[Configuration]) -> list[str]:
    """The dotted keys that the grid or the cases vary, in first-seen order."""
    keys: list[str] = []
    for c in configurations:
        keys += [k for k in c.values if k not in keys]
    return keys


def column_values(configurations: list[Configuration]) -> dict[str, dict[int, object]]:
    """Per key column, the readable value of each configuration.

    A column whose values mix numbers and text (``epsilon: [0.1, {kind: glie, …}]``)
    holds text throughout, so that it stores as one type.
    """
    columns: dict[str, dict[int, object]] = {}
    for key in key_columns(configurations):
        values = {c.index: readable(c.values.get(key)) for c in configurations}
        kinds = {type(v) for v in values.values() if v is not None}
        if len(kinds) > 1 and not kinds <= {int, float}:
            values = {i: None if v is None else str(v) for i, v in values.items()}
        columns[key] = values
    return columns


def _key_columns(configurations: list[Configuration]) -> tuple[dict[str, dict[int, object]], bool]:
    """The key columns' readable values, and whether the study has a ``case`` column."""
    return column_values(configurations), any(c.case is not None for c in configurations)


def _config_columns(configuration: Configuration, columns: dict[str, dict[int, object]], with_case: bool) -> dict:
    row = {"config": configuration.index, "label": configuration.label}
    if with_case:
        row["case"] = configuration.case
    for key, values in columns.items():
        row[key] = values[configuration.index]
    return row


def agents_table(agents: list[Agent], configurations: list[Configuration], log: EpisodeLog) -> pd.DataFrame:
    columns, with_case = _key_columns(configurations)
    rows = []
    for agent in agents:
        d = int(log.diverged_at[agent.index])
        rows.append({"agent": agent.index, "seed": agent.seed_index,
                     **_config_columns(agent.configuration, columns, with_case),
                     "diverged_episode": d if d >= 0 else pd.NA})
    table = pd.DataFrame(rows)
    table["diverged_episode"] = table["diverged_episode"].astype("Int64")
    return table


PHASES = ["train", "eval", "test"]


def agent_frame(agent: Agent, layout: tuple, columns: dict, with_case: bool, with_eval: bool,
                records: dict[str, np.ndarray], stat_names: list[str]) -> pd.DataFrame:
    """The episodes-table rows of one agent from its recorded rows (``records``: spill columns, by episode)."""
    phase, number, trained = layout
    index = records["e"]
    frame = pd.DataFrame({
        "agent": np.full(index.size, agent.index, dtype=np.int64),
        "seed": np.full(index.size, agent.seed_index, dtype=np.int64),
        "phase": pd.Categorical.from_codes(phase[index], categories=PHASES) if with_eval
        else pd.Categorical(np.where(phase[index] == 0, "train", "test"), categories=["train", "test"]),
        "episode": number[index],
        "return": records["return"],
        "discounted_return": records["discounted_return"],
        "length": records["length"],
        "epsilon": records["epsilon"],
    })  # fmt: skip
    if with_eval:
        frame["trained_episodes"] = trained[index]
    for name in stat_names:
        column = records[name]
        frame[name] = column > 0.5 if name == "success" else column
    extra = _config_columns(agent.configuration, columns, with_case)
    for column, value in extra.items():
        if column not in ("label",):
            frame[column] = value
    return frame


#: The first columns of the episodes table, in order; the others follow as they first appear.
EPISODE_ORDER = ["agent", "config", "seed", "phase", "episode", "return", "discounted_return", "length", "epsilon"]


def ordered(table: pd.DataFrame) -> pd.DataFrame:
    order = EPISODE_ORDER + [c for c in table.columns if c not in EPISODE_ORDER]
    return table[order]


def episodes_table(agents: list[Agent], configurations: list[Configuration], log: EpisodeLog) -> pd.DataFrame:
    """The whole episodes table in memory (see :class:`tdlab.results.episodes_file.EpisodeRows` to stream it)."""
    from tdlab.results.episodes_file import EpisodeRows

    return EpisodeRows(agents, configurations, log).to_frame()


def summary_table(log: EpisodeLog, agents: pd.DataFrame, study_episodes: dict[int, int]) -> pd.DataFrame:
    """Per configuration: final training return (mean, 95% CI, IQM over seeds) and the test return.

    The final return of a seed is its mean return over the last 10% of its
    training episodes.  A seed that diverged has none and is left out of the
    statistics; the ``diverged`` column counts such seeds.  The per-seed
    numbers are the log's running statistics over every episode (whatever
    ``record.every`` keeps), the same to the bit as computed from every row.
    """
    final_of = log.final_means()
    test_of = log.test_means()
    key_cols = [c for c in agents.columns if c not in ("agent", "seed", "diverged_episode")]
    with_success = "success" in log.stat_names
    rows = []
    for config, members in agents.groupby("config", sort=True):
        window = final_window(study_episodes[int(config)])
        ids = members["agent"].to_numpy()
        final_values = final_of[ids]
        test_values = test_of[ids]
        row = members.iloc[0][key_cols].to_dict()
        row["seeds"] = len(members)
        row["diverged"] = int(members["diverged_episode"].notna().sum())
        row["final_window"] = window
        row.update({f"final_return_{k}": v for k, v in summarize(final_values).items()})
        if np.isfinite(test_values).any():
            test_stats = summarize(test_values)
            row.update({f"test_return_{k}": v for k, v in test_stats.items() if k in ("mean", "ci_low", "ci_high")})
        if with_success:
            row.update(success_summary(log, ids, study_episodes[int(config)]))
        rows.append(row)
    return pd.DataFrame(rows)


def arrival_metrics(successes: np.ndarray, n_train: int) -> tuple[float, int, float]:
    """(success rate, episodes before the first arrival, adjusted success rate) of one agent's training.

    The adjusted rate ignores the episodes before the first arrival:
    successes / (episodes − episodes before the first arrival).  An agent that
    never arrived has ``n_train`` episodes before its first arrival and rates 0.
    """
    successes = np.asarray(successes, dtype=bool)
    hits = np.flatnonzero(successes)
    before = int(hits[0]) if hits.size else n_train
    rate = float(successes.mean()) if successes.size else float("nan")
    adjusted = float(successes.sum() / (n_train - before)) if n_train > before else 0.0
    return rate, before, adjusted


def success_summary(log: EpisodeLog, ids: np.ndarray, n_train: int) -> dict[str, float]:
    """Success columns of one configuration's summary row (means over seeds, CI of the test rate).

    The seeds with at least one finished training episode count for the
    training rates, those with a finished test episode for the test rate.
    """
    rates, befores, adjusted = [], [], []
    for k in ids:
        n = int(log.train_count[k])
        if n == 0:
            continue
        hits = int(log.train_successes[k])
        before = int(log.first_arrival[k]) if log.first_arrival[k] >= 0 else n_train
        rates.append(float(hits / n))
        befores.append(before)
        adjusted.append(float(hits / (n_train - before)) if n_train > before else 0.0)
    row = {
        "train_success_rate": float(np.mean(rates)) if rates else float("nan"),
        "episodes_before_first_arrival": float(np.mean(befores)) if befores else float("nan"),
        "adjusted_success_rate": float(np.mean(adjusted)) if adjusted else float("nan"),
    }
    tested = ids[log.test_count[ids] > 0]
    if tested.size:
        per_seed = log.test_successes[tested] / log.test_count[tested]
        stats = summarize(per_seed.astype(float))
        row.update({"test_success_rate_mean": stats["mean"], "test_success_rate_ci_low": stats["ci_low"],
                    "test_success_rate_ci_high": stats["ci_high"]})
    return row
