"""What a trial is scored by: a column of the run's summary (docs/reference.md), and which way is better.

The default is the final-window mean return (``final_return_mean``: each
seed's mean return over its last 10% of training episodes, averaged over
seeds).  A robust statistic is one column away: the interquartile mean over
seeds (``final_return_iqm``) or the lower end of the 95% bootstrap CI
(``final_return_ci_low``, a score that rewards consistency across seeds).
"""

from __future__ import annotations

from tdlab.errors import UserError

#: Summary columns a trial can be scored by, with the direction that is better for each.
OBJECTIVES = {
    "final_return_mean": "maximize",
    "final_return_iqm": "maximize",
    "final_return_ci_low": "maximize",
    "final_return_ci_high": "maximize",
    "test_return_mean": "maximize",
    "test_return_ci_low": "maximize",
    "test_return_ci_high": "maximize",
    "train_success_rate": "maximize",
    "adjusted_success_rate": "maximize",
    "test_success_rate_mean": "maximize",
    "test_success_rate_ci_low": "maximize",
    "episodes_before_first_arrival": "minimize",
}
DEFAULT_OBJECTIVE = "final_return_mean"
DIRECTIONS = ("maximize", "minimize")


def check_objective(objective: str, direction: str | None, test_episodes: int) -> tuple[str, str]:
    """``(objective, direction)`` checked; the direction defaults to the objective's natural one."""
    if objective not in OBJECTIVES:
        raise UserError(f"--objective: {objective!r} is not a summary column a trial can be scored by; choose "
                        f"one of {', '.join(OBJECTIVES)}")
    if objective.startswith("test_") and test_episodes == 0:
        raise UserError(f"--objective {objective}: the study has no test episodes (test_episodes: 0); set "
                        "test_episodes or score the training return (final_return_mean)")
    if direction is None:
        return objective, OBJECTIVES[objective]
    if direction not in DIRECTIONS:
        raise UserError(f"--direction: must be maximize or minimize (got {direction!r})")
    return objective, direction
