"""A study's ``search:`` section: which keys ``tdlab tune`` varies, over what ranges.

Each entry maps a dotted study key (any key a case may set) to one of::

    learner.alpha:       {low: 0.001, high: 0.5, log: true}   # a float, on a log scale
    exploration.epsilon: {low: 0.0, high: 0.3, step: 0.05}    # a float on a grid of steps
    env.max_episode_steps: {low: 100, high: 500, int: true}   # an integer (optionally step, or log)
    learner.rule:        {choices: [q_learning, sarsa]}       # one of a list

These become Optuna's ``FloatDistribution``, ``IntDistribution`` and
``CategoricalDistribution``: a user who knows Optuna's ``suggest_*`` finds the
same words.  Whether each value is a valid study is checked as the study's own
configurations are (every trial is a case of one population); here only the
section's shape and ranges are checked, with messages naming ``search.KEY``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from tdlab.errors import UserError
from tdlab.excerpt import excerpt

#: The keys a search entry may hold.
RANGE_KEYS = {"low", "high", "log", "step", "int"}
#: Keys a case cannot set, so a search cannot vary them either (the population's shape).
FIXED_KEYS = ("seeds", "seed", "name", "grid", "cases", "search")


@dataclass(frozen=True)
class Parameter:
    """One searched key: its name (a dotted study key) and its range or choices."""

    key: str
    low: float | int | None = None
    high: float | int | None = None
    log: bool = False
    step: float | int | None = None
    integer: bool = False
    choices: tuple | None = None

    def distribution(self):
        """The Optuna distribution of this parameter."""
        from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution

        if self.choices is not None:
            return CategoricalDistribution(list(self.choices))
        if self.integer:
            return IntDistribution(int(self.low), int(self.high), log=self.log, step=int(self.step or 1))
        return FloatDistribution(float(self.low), float(self.high), log=self.log, step=self.step)

    def grid(self) -> list:
        """Every value of the parameter, for the grid sampler (choices, integers, or floats with a step)."""
        if self.choices is not None:
            return list(self.choices)
        step = self.step if self.step is not None else (1 if self.integer else None)
        if step is None:
            raise UserError(f"search.{self.key}: the grid sampler needs choices or a step for a float range "
                            f"(e.g. {{low: {self.low}, high: {self.high}, step: ...}})")
        count = int(math.floor((self.high - self.low) / step + 1e-9)) + 1
        values = [self.low + i * step for i in range(count)]
        return [int(v) for v in values] if self.integer else [round(v, 12) for v in values]


def _number(key: str, field: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise UserError(f"search.{key}.{field}: expected a finite number, got {excerpt(value)}")
    return value


def parse_search(section: Any) -> list[Parameter]:
    """The parameters of a ``search:`` section, checked (each message names ``search.KEY[.field]``)."""
    if not isinstance(section, dict) or not section:
        raise UserError(f"search: expected a mapping of dotted study keys to ranges or choices, got {excerpt(section)}")
    parameters = []
    for key, spec in section.items():
        if not isinstance(key, str) or not key.strip():
            raise UserError(f"search: {excerpt(key)} is not a dotted study key")
        if key.split(".")[0] in FIXED_KEYS:
            raise UserError(f"search.{key}: cannot be searched (a trial is one configuration; {key.split('.')[0]} "
                            "is the population's)")
        if not isinstance(spec, dict):
            raise UserError(f"search.{key}: expected {{low, high}} (with log, step or int) or {{choices: [...]}}, "
                            f"got {excerpt(spec)}")
        if "choices" in spec:
            extra = sorted(set(spec) - {"choices"}, key=str)
            if extra:
                raise UserError(f"search.{key}.{extra[0]}: not allowed beside choices")
            choices = spec["choices"]
            if not isinstance(choices, list) or not choices:
                raise UserError(f"search.{key}.choices: expected a non-empty list, got {excerpt(choices)}")
            if any(not isinstance(c, (str, int, float, bool)) and c is not None for c in choices):
                raise UserError(f"search.{key}.choices: each choice must be a number, a string, true/false or null "
                                "(Optuna stores them)")
            if len({repr(c) for c in choices}) != len(choices):
                raise UserError(f"search.{key}.choices: lists a value twice")
            parameters.append(Parameter(key, choices=tuple(choices)))
            continue
        unknown = sorted(set(spec) - RANGE_KEYS, key=str)
        if unknown:
            raise UserError(f"search.{key}.{unknown[0]}: unknown key (a range has low, high, log, step, int; "
                            "or give choices)")
        for field in ("low", "high"):
            if field not in spec:
                raise UserError(f"search.{key}.{field}: missing (a range needs low and high)")
        low, high = _number(key, "low", spec["low"]), _number(key, "high", spec["high"])
        log, integer = spec.get("log", False), spec.get("int", False)
        for field, flag in (("log", log), ("int", integer)):
            if not isinstance(flag, bool):
                raise UserError(f"search.{key}.{field}: expected true or false, got {excerpt(flag)}")
        if not low < high:
            raise UserError(f"search.{key}: low ({low}) must be below high ({high})")
        step = spec.get("step")
        if step is not None:
            step = _number(key, "step", step)
            if step <= 0:
                raise UserError(f"search.{key}.step: must be positive, got {step}")
            if log:
                raise UserError(f"search.{key}: step and log cannot be combined (Optuna's rule)")
        if integer:
            for field, value in (("low", low), ("high", high)) + ((("step", step),) if step is not None else ()):
                if float(value) != int(value):
                    raise UserError(f"search.{key}.{field}: an integer range needs whole numbers, got {value}")
            low, high, step = int(low), int(high), None if step is None else int(step)
        if log and low <= 0:
            raise UserError(f"search.{key}.low: a log range must start above 0, got {low}")
        parameters.append(Parameter(key, low=low, high=high, log=log, step=step, integer=integer))
    return parameters
