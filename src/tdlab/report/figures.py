"""What each figure of a run folder shows: the report's captions and alt texts.

One table, :data:`FIGURES`, maps a figure's file name pattern to its title,
when it is drawn and what it shows.  The report's captions come from it (filled
in with the run's own numbers: seeds, smoothing window, window size, snapshot
moments), ``docs/figures.md`` lists the same patterns (a test compares them),
and a figure that tdlab draws without an entry here fails the tests, so a
caption never silently goes missing.
"""

from __future__ import annotations

import fnmatch
import re
from dataclasses import dataclass
from typing import Callable

#: What every band of tdlab's figures is (the words of ``tdlab.plots.style.BAND``).
BAND = "the band is the 95% bootstrap confidence interval of the mean over seeds (not the spread of the seeds)"


@dataclass(frozen=True)
class RunFacts:
    """The numbers of one run that a caption states."""

    name: str
    seeds: int                       # largest number of seeds of a configuration
    train_episodes: int              # training episodes per agent (the largest)
    smoothing: int                   # rolling-mean window of the learning curves, episodes
    window: int                      # the windowed figure's window, episodes
    diverged: int                    # diverged seeds over all configurations
    has_eval: bool                   # greedy evaluation episodes during training
    test_episodes: int               # greedy test episodes per agent
    snapshots: tuple[str, ...]       # "label (episode N)" of each snapshot moment
    labels: dict[int, str]           # configuration index -> label


@dataclass(frozen=True)
class FigureKind:
    """One kind of figure: its file name pattern and the words that describe it."""

    pattern: str                     # fnmatch pattern of the file name in plots/
    title: str
    drawn_when: str                  # as in docs/figures.md's "drawn when" column
    describe: Callable[[RunFacts, str | None], str]   # (facts, configuration label) -> caption
    alt: Callable[[RunFacts, str | None], str]        # (facts, configuration label) -> alt text


def _seeds(facts: RunFacts) -> str:
    return f"{facts.seeds} seed{'s' if facts.seeds != 1 else ''}"


def _diverged(facts: RunFacts) -> str:
    if not facts.diverged:
        return " No seed diverged."
    are = "seeds are" if facts.diverged != 1 else "seed is"
    return f" {facts.diverged} diverged {are} left out and counted in the legend."


def _learning_curves(facts: RunFacts, _label: str | None) -> str:
    greedy = (" Dashed lines with dots: the greedy policy (ε = 0, no learning), the mean return of the evaluation "
              "episodes run after that many training episodes, with its band." if facts.has_eval else "")
    smoothing = (f"is smoothed by a rolling mean over {facts.smoothing} episodes" if facts.smoothing > 1
                 else "is not smoothed (too few episodes for a rolling mean)")
    return (f"Return per training episode of every configuration (ε-greedy behaviour policy while it learns). "
            f"Each of the {_seeds(facts)}' curves {smoothing}, then averaged over seeds (line); "
            f"{BAND}.{greedy}{_diverged(facts)}")


def _final_returns(facts: RunFacts, _label: str | None) -> str:
    test = (f" Squares: the greedy test phase (ε = 0, no learning), each seed's mean over its {facts.test_episodes} "
            "test episodes, then the mean over seeds." if facts.test_episodes else "")
    return ("Circles: each seed's mean return over its last 10% of training episodes (ε-greedy behaviour), then "
            f"the mean over the {_seeds(facts)}.{test} Bars: 95% bootstrap CI of the mean over seeds. "
            "Diverged seeds are left out and counted.")


def _windowed(facts: RunFacts, _label: str | None) -> str:
    return (f"Training episodes (ε-greedy behaviour policy) in consecutive windows of {facts.window}, all "
            f"{_seeds(facts)} pooled, each drawn as a step across the episodes it spans: the line is the average "
            "return of the window, the shaded band and dotted "
            "lines its minimum and maximum (the spread of single episodes, not a confidence interval).")


def _max_position(facts: RunFacts, _label: str | None) -> str:
    return ("The furthest position the car reached in each training episode (ε-greedy behaviour), smoothed per seed "
            f"by a rolling mean over ~2% of the episodes, then averaged over the {_seeds(facts)}; {BAND}. Dashed: "
            "the goal; the panel title gives the share of training episodes that reached it.")


def _cumulative(facts: RunFacts, _label: str | None) -> str:
    return (f"Arrivals at the target counted over the {facts.train_episodes} training episodes (ε-greedy behaviour) "
            f"of each seed, then averaged over the {_seeds(facts)}; {BAND}.")


def _test_success(facts: RunFacts, _label: str | None) -> str:
    return (f"Share of the {facts.test_episodes} greedy test episodes per seed (ε = 0, ties to the lowest action, no "
            f"learning) that reached the target, then the mean over the {_seeds(facts)}; bars: 95% bootstrap CI of "
            "that mean.")


def _moments(facts: RunFacts) -> str:
    return ", ".join(facts.snapshots) if facts.snapshots else "the snapshot moments"


def _value_heatmaps(facts: RunFacts, _label: str | None) -> str:
    return ("The state value V(s) = max_a Q(s, a) over two dimensions of the binned state, averaged over the "
            "other dimensions' bins and over the "
            f"{_seeds(facts)}, from the Q-tables stored at {_moments(facts)} (each before that training episode, "
            "the end's after the last). One colour scale for all panels.")


def _q_values(facts: RunFacts, _label: str | None) -> str:
    return ("Q(s, a) of each action over the 2-D binned state before and "
            f"after training, averaged over the {_seeds(facts)}; dotted cells are where that action is greedy, and "
            "the last panel maps the greedy action.")


def _steps_per_episode(facts: RunFacts, _label: str | None) -> str:
    return ("Steps of each training episode (unsmoothed) on a log axis, the mean over the "
            f"{_seeds(facts)} per configuration; {BAND}. Dotted: the step cap (S&B Figure 10.2's axes).")


def _cost_to_go(facts: RunFacts, _label: str | None) -> str:
    return ("The cost-to-go −max_a q(s, a) after training, one surface per configuration over a 40 × 40 grid of "
            f"(position, velocity), averaged over the {_seeds(facts)} (S&B Figure 10.1).")


def _sweep(facts: RunFacts, _label: str | None) -> str:
    return ("Mean return per training episode (ε-greedy behaviour) against the varied key of `plots.sweep`, one "
            "line per value of its hue key: each point is the mean over the "
            f"{_seeds(facts)} of each seed's mean over its first (solid) or last (dashed) training episodes; "
            f"{BAND}. Ringed: the best point of each line (S&B Figure 6.3).")


def _left_from_a(facts: RunFacts, _label: str | None) -> str:
    return ("The share of seeds that went left from A in each training episode (ε-greedy behaviour), in percent, "
            f"one line per configuration over the {_seeds(facts)}; the band is the 95% percentile bootstrap "
            "interval of the mean over seeds, computed exactly (binomial). Dashed: the ε-greedy optimum, ε times "
            "the share of A's actions that go left (S&B Figure 6.5).")


def _cost_to_go_runs(facts: RunFacts, label: str | None) -> str:
    return (f"The cost-to-go −max_a q(s, a) of one run of {label or 'the configuration'} (its first healthy seed) "
            f"at each of its snapshot moments, on a 40 × 40 grid of (position, velocity) (S&B Figure 10.1).")


def _alt(what: str) -> Callable[[RunFacts, str | None], str]:
    def alt(facts: RunFacts, label: str | None) -> str:
        about = f" for configuration {label}" if label else ""
        return f"{what}{about} of study {facts.name}, {_seeds(facts)}"
    return alt


FIGURES: tuple[FigureKind, ...] = (
    FigureKind("learning_curves.png", "Learning curves", "always", _learning_curves,
               _alt("Line chart of the return per training episode with 95% confidence bands")),
    FigureKind("final_returns.png", "Final performance per configuration", "always", _final_returns,
               _alt("Dot chart of the final training return and greedy test return per configuration with 95% "
                    "confidence intervals")),
    FigureKind("windowed_returns.png", "Average, minimum and maximum return per window", "always", _windowed,
               _alt("Line chart of the average, minimum and maximum return per window of training episodes")),
    FigureKind("max_position.png", "Furthest position per episode", "mountain-car studies", _max_position,
               _alt("Line chart of the furthest car position per training episode with the goal line")),
    FigureKind("cumulative_successes.png", "Cumulative successes", "studies whose env records `success`",
               _cumulative, _alt("Line chart of arrivals at the target counted over training episodes")),
    FigureKind("test_success_rate.png", "Greedy test success rate", "with `success` and test episodes",
               _test_success, _alt("Dot chart of the greedy test-phase success rate per configuration")),
    FigureKind("steps_per_episode.png", "Steps per episode", "linear learners on a mountain car",
               _steps_per_episode, _alt("Line chart of the steps per training episode on a log axis with 95% "
                                        "confidence bands")),
    FigureKind("cost_to_go.png", "Cost-to-go after training", "linear learners on a mountain car", _cost_to_go,
               _alt("3-D surfaces of the cost-to-go over position and velocity")),
    FigureKind("cost_to_go_runs_*.png", "Cost-to-go of one run during training",
               "linear learners on a mountain car with `snapshots`", _cost_to_go_runs,
               _alt("3-D surfaces of one run's cost-to-go at each snapshot moment")),
    FigureKind("sweep.png", "Mean return against a varied key", "studies with `plots.sweep`", _sweep,
               _alt("Line chart of the mean return over a range of training episodes against a varied key with "
                    "95% confidence bands")),
    FigureKind("left_from_a.png", "Left actions from A", "studies whose env records `left_from_a`", _left_from_a,
               _alt("Line chart of the percentage of left actions from A per training episode with the optimal "
                    "line")),
    FigureKind("value_heatmaps_*.png", "Value heatmaps", "binned tabular studies with `snapshots`",
               _value_heatmaps, _alt("Heatmaps of the state value V(s) at each snapshot moment")),
    FigureKind("q_values_*.png", "Q-values per action", "2-D binned tabular studies with `snapshots`", _q_values,
               _alt("Heatmaps of Q(s, a) per action before and after training, and the greedy-action map")),
)

#: A per-configuration figure's file name: ``<kind>_<config index, 2 digits>_<slug of its label>.png``.
_PER_CONFIGURATION = re.compile(r"^[a-z_]+?_(\d{2,})_[^/]*\.png$")


def kind_of(file_name: str) -> FigureKind | None:
    """The entry of :data:`FIGURES` whose pattern matches ``file_name`` (None: a figure tdlab does not know)."""
    for kind in FIGURES:
        if fnmatch.fnmatchcase(file_name, kind.pattern):
            return kind
    return None


def configuration_of(file_name: str, labels: dict[int, str]) -> str | None:
    """The label of the configuration a per-configuration figure shows (None for study-wide figures)."""
    match = _PER_CONFIGURATION.match(file_name)
    if match is None or "*" not in (kind_of(file_name) or FIGURES[0]).pattern:
        return None
    return labels.get(int(match.group(1)))


def order(file_name: str) -> tuple[int, str]:
    """Sort key: the order of :data:`FIGURES`, then by name; unknown figures last."""
    kind = kind_of(file_name)
    return (FIGURES.index(kind) if kind else len(FIGURES), file_name)


def describe(file_name: str, facts: RunFacts) -> tuple[str, str, str]:
    """(title, caption, alt text) of the figure ``file_name`` of a run with ``facts``."""
    kind = kind_of(file_name)
    if kind is None:
        return (file_name, f"A figure of the run folder ({file_name}) that this version of tdlab has no "
                           "description of; its own caption, drawn into the image, says what it shows.",
                f"Figure {file_name} of study {facts.name}")
    label = configuration_of(file_name, facts.labels)
    title = f"{kind.title}: {label}" if label else kind.title
    return title, kind.describe(facts, label), kind.alt(facts, label)
