"""From what the user names (preset, file, dict) to validated configurations.

``load_study`` reads a study (never with an unsafe YAML loader), applies the
overrides, and ``expand`` crosses ``cases`` with ``grid`` into the list of
:class:`Configuration` objects the engine turns into a population.
"""

from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Iterable

from pydantic import ValidationError

from tdlab.errors import UserError
from tdlab.excerpt import excerpt, shorten
from tdlab.experiment.config import Study
from tdlab.reading import STUDY_LIMITS, load_yaml, read_text

PRESET_PACKAGE = "tdlab.experiment"
PRESET_FOLDER = "presets"


@dataclass(frozen=True)
class Configuration:
    """One point of a study's design: the resolved settings and the keys that made it."""

    index: int
    label: str
    case: str | None
    values: dict[str, Any]  # dotted key → the value the grid or the case gave
    study: Study


# --------------------------------------------------------------------- presets
def _preset_files() -> dict[str, Any]:
    folder = resources.files(PRESET_PACKAGE).joinpath(PRESET_FOLDER)
    return {p.name.rsplit(".", 1)[0]: p for p in folder.iterdir() if p.name.endswith(".yaml")}


def preset_descriptions() -> dict[str, str]:
    """Preset name → its one-line description."""
    return {name: str(_parse_yaml(p.read_text(), name).get("description", "")) for name, p in sorted(_preset_files().items())}


# --------------------------------------------------------------------- reading
def _parse_yaml(text: str, origin: str) -> dict:
    data = load_yaml(text, origin, STUDY_LIMITS)  # bounded: size, nesting, alias expansion
    if not isinstance(data, dict):
        raise UserError(f"{origin}: a study must be a YAML mapping of keys, got {type(data).__name__}")
    return data


def read_study(source: str | Path | dict | Study) -> dict:
    """The raw study mapping of a preset name, a YAML path, a dict or a Study."""
    if isinstance(source, Study):
        return source.model_dump(mode="python", exclude_unset=False)
    if isinstance(source, dict):
        return copy.deepcopy(source)
    text = str(source)
    path = Path(text)
    presets = _preset_files()
    if text in presets and not path.exists():
        return _parse_yaml(presets[text].read_text(), f"preset {text}")
    if path.suffix in (".yaml", ".yml") or path.exists():
        return _parse_yaml(read_text(path, STUDY_LIMITS, "study file"), text)
    raise UserError(f"unknown preset or file '{text}' (presets: {', '.join(sorted(presets))})")


# ------------------------------------------------------------------- overrides
def parse_assignment(text: str) -> tuple[str, Any]:
    """``'learner.alpha=0.01'`` → ``('learner.alpha', 0.01)``, the value parsed as YAML."""
    if "=" not in text:
        raise UserError(f"--set {excerpt(text)}: expected KEY=VALUE, e.g. learner.alpha=0.01")
    key, value = text.split("=", 1)
    key = key.strip()
    if not key:
        raise UserError(f"--set {excerpt(text)}: the key before '=' is empty")
    try:
        key.encode("utf-8")
    except UnicodeEncodeError:  # a shell argument whose bytes are not UTF-8 (surrogate escapes)
        raise UserError(f"--set {excerpt(key)}: the key is not valid UTF-8 text") from None
    return key, load_yaml(value, f"--set {excerpt(key)[1:-1]}", STUDY_LIMITS)


def set_dotted(data: dict, key: str, value: Any) -> None:
    """Set ``data[a][b][c] = value`` for ``key = 'a.b.c'``; ``grid.K`` sets the grid entry ``K``."""
    head, _, rest = key.partition(".")
    if head == "grid" and rest:
        grid = data.setdefault("grid", {})
        if not isinstance(grid, dict):
            raise UserError(f"grid: expected a mapping of dotted keys to lists, got {excerpt(grid)}")
        grid[rest] = value
        return
    node = data
    parts = key.split(".")
    for depth, part in enumerate(parts[:-1]):
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        if not isinstance(child, dict):
            raise UserError(f"{'.'.join(parts[:depth + 1])}: is {excerpt(child)}, not a mapping, so {key} cannot be set")
        node = child
    node[parts[-1]] = value


def apply_overrides(data: dict, overrides: dict[str, Any]) -> dict:
    """A copy of ``data`` with dotted-key overrides applied.

    An override of a key that the grid or the cases vary fixes it: the key is
    taken out of the grid and the cases, so the override is what runs.
    """
    data = copy.deepcopy(data)
    for key, value in overrides.items():
        if not key.startswith("grid.") and key not in ("grid", "cases"):
            if isinstance(data.get("grid"), dict):
                data["grid"].pop(key, None)
            if isinstance(data.get("cases"), list):
                for case in data["cases"]:
                    if isinstance(case, dict):
                        case.pop(key, None)
        set_dotted(data, key, value)
    return data


# ------------------------------------------------------------------ validation
def _location(loc: Iterable, raw: Any) -> tuple[str, int]:
    """The dotted key of a pydantic error location, and how many of its parts the user wrote.

    Union branches (``constrained-float``, ``tagged-union[…]``) and the tag of a
    discriminated union (``random_units`` in ``features.random_units.activation``)
    are pydantic's bookkeeping, not keys of the study, and are dropped.
    """
    parts: list[str] = []
    written = 0
    node = raw
    tag_skipped = None
    for part in loc:
        if isinstance(node, dict) and node.get("kind") == part and tag_skipped is not node:
            tag_skipped = node  # the discriminator's tag, once per mapping (``bins`` is a tag and a key)
            continue
        if isinstance(node, dict) and part in node:
            parts.append(str(part))
            written += 1
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and part < len(node):
            parts.append(str(part))
            written += 1
            node = node[part]
        elif isinstance(part, str) and ("-" in part or "[" in part or part in ("float", "int", "str", "bool")):
            continue  # a union branch
        else:
            parts.append(str(part))  # a key that is missing or unknown
            node = None
    return ".".join(parts), written


_TYPE_ERRORS = {"float_type", "float_parsing", "int_type", "int_parsing", "model_attributes_type", "dict_type"}


def _describe(error: dict, raw: dict) -> str:
    where, _ = _location(error["loc"], raw)
    where = shorten(where, 80)  # a key is user text too
    kind = error["type"]
    if kind == "extra_forbidden":
        return f"{where}: unknown key"
    if kind == "missing":
        return f"{where}: required key is missing"
    message = error["msg"]
    if message.startswith("Value error, "):
        message = message[len("Value error, "):]
    if not where:  # a check across keys: its message names them
        return message
    if kind == "value_error" and isinstance(error.get("input"), dict):
        return f"{where}: {message}"
    return f"{where}: {message} (got {excerpt(error.get('input'))})"


def validate(raw: dict, context: str = "") -> Study:
    """A validated :class:`Study`, or a :class:`UserError` naming the first bad key."""
    try:
        return Study.model_validate(raw)
    except ValidationError as exc:
        errors = exc.errors()
        # A mapping given where a number *or* a schedule is allowed: the number branch's
        # complaint ("should be a valid number") is noise; keep the schedule's.
        relevant = [e for e in errors if not (e["type"] in _TYPE_ERRORS and isinstance(e.get("input"), dict))]
        errors = relevant or errors
        # Prefer the error whose location goes deepest into what the user wrote.
        best = max(errors, key=lambda e: _location(e["loc"], raw)[1])
        raise UserError(context + _describe(best, raw)) from None


# ------------------------------------------------------------------- expanding
def readable(value: Any) -> Any:
    """A value as it should appear in a table column or a legend."""
    if isinstance(value, dict):
        kind = value.get("kind")
        if kind == "exponential" and {"init", "factor"} <= set(value):
            return f"exp {value['init']}×{value['factor']}^k, min {value.get('min', 0.0)}"
        if kind == "glie" and "b" in value:
            return f"glie b={value['b']}"
        if kind == "decreasing" and "value" in value:
            return f"decreasing {value['value']}×(1−1/N)^k" + (f", N={value['n']}" if value.get("n") else "")
        args = ", ".join(f"{k}={v}" for k, v in value.items() if k != "kind")
        return f"{kind}({args})" if kind else args
    if isinstance(value, (list, tuple)):
        return str(list(value))
    return value


def expand(raw: dict) -> tuple[Study, list[Configuration]]:
    """Validate a study and cross its cases with its grid into configurations."""
    study = validate(raw)
    cases = raw.get("cases") or [{}]
    grid = raw.get("grid") or {}
    keys = list(grid)
    configurations: list[Configuration] = []
    for case_index, case in enumerate(cases):
        if not isinstance(case, dict):
            raise UserError(f"cases.{case_index}: expected a mapping of dotted keys to values, got {excerpt(case)}")
        case = dict(case)
        case_label = case.pop("label", None)
        if raw.get("cases") and case_label is None:
            case_label = ", ".join(f"{k.rsplit('.', 1)[-1]}={readable(v)}" for k, v in case.items()) or f"case {case_index}"
        for combo in itertools.product(*(grid[k] for k in keys)):
            values = {**case, **dict(zip(keys, combo))}
            resolved = copy.deepcopy({k: v for k, v in raw.items() if k not in ("grid", "cases")})
            for key, value in values.items():
                if key.startswith("grid.") or key in ("grid", "cases", "seeds", "seed", "name"):
                    raise UserError(f"{key}: cannot be varied by a grid or a case")
                set_dotted(resolved, key, copy.deepcopy(value))
            where = ", ".join(f"{k}={excerpt(readable(v))}" for k, v in values.items())
            config = validate(resolved, context=f"in configuration ({where}): " if where else "")
            parts = [str(case_label)] if case_label is not None else []
            parts += [f"{k.rsplit('.', 1)[-1]}={readable(v)}" for k, v in zip(keys, combo)]
            configurations.append(
                Configuration(
                    index=len(configurations),
                    label=", ".join(parts) or study.name,
                    case=None if case_label is None else str(case_label),
                    values=values,
                    study=config,
                )
            )
    return study, configurations
