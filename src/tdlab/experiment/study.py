"""From what the user names (preset, file, dict) to validated configurations.

``load_study`` reads a study (never with an unsafe YAML loader), applies the
overrides, and ``expand`` crosses ``cases`` with ``grid`` into the list of
:class:`Configuration` objects the engine turns into a population.
"""

from __future__ import annotations

import copy
import difflib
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
    try:
        exists = path.exists()
    except (OSError, ValueError):  # a name too long for the file system, a NUL byte: not a file, then
        exists = False
    if text in presets and not exists:
        return _parse_yaml(presets[text].read_text(), f"preset {text}")
    if path.suffix in (".yaml", ".yml") or exists:
        return _parse_yaml(read_text(path, STUDY_LIMITS, "study file"), text)
    raise UserError(_unknown_source(text, sorted(presets)))


def _unknown_source(text: str, presets: list[str]) -> str:
    """The refusal of a name that is neither a preset nor a file: the close names, or as many presets as fit.

    Every preset's name would be longer than a message may be, so the list ends
    with how many more there are and the command that lists them all.
    """
    head = f"unknown preset or file {excerpt(text, 80)}"
    close = difflib.get_close_matches(text, presets, n=3)
    if close:
        return f"{head}: did you mean {', '.join(close)}? (`tdlab presets` lists all {len(presets)})"
    shown: list[str] = []
    for name in presets:
        if len(head) + len(", ".join([*shown, name])) > 200:
            break
        shown.append(name)
    more = f" and {len(presets) - len(shown)} more" if len(shown) < len(presets) else ""
    return f"{head}; presets: {', '.join(shown)}{more} (`tdlab presets` lists them)"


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


def _related(key: str, other: str) -> str | None:
    """How a grid or case key ``other`` relates to an override of ``key``.

    ``"same"`` (the same key), ``"child"`` (``other`` sets a part of what the
    override replaces, e.g. ``exploration.epsilon.init`` under
    ``exploration.epsilon``), ``"parent"`` (``other`` sets a mapping that holds
    the override, e.g. ``exploration.epsilon`` for ``exploration.epsilon.init``),
    or ``None``.
    """
    if other == key:
        return "same"
    if other.startswith(key + "."):
        return "child"
    if key.startswith(other + "."):
        return "parent"
    return None


def _override_inside(value: Any, key: str, parent: str, override: Any) -> Any:
    """``value`` (what a grid or case gives to ``parent``) with the override's part replaced."""
    if not isinstance(value, dict):
        return value  # not a mapping: validation will name the key
    value = copy.deepcopy(value)
    set_dotted(value, key[len(parent) + 1:], copy.deepcopy(override))
    return value


def case_label(case: dict, case_index: int) -> str:
    """The label of a case without one: its keys and values (``epsilon=0.2, q_init=50``)."""
    return ", ".join(f"{k.rsplit('.', 1)[-1]}={readable(v)}" for k, v in case.items()
                     if k not in ("label", OVERRIDDEN)) or f"case {case_index}"


def apply_overrides(data: dict, overrides: dict[str, Any], notices: list[str] | None = None) -> dict:
    """A copy of ``data`` with dotted-key overrides applied.

    An override of a key fixes it for every configuration: the key leaves the
    grid and the cases (a key below it too), and where a grid or case sets a
    mapping that holds the key, the override replaces that part of it.  A case
    the override changed no longer is what its label says, so it is relabelled
    from what it now sets, and ``notices`` (if given) receives one sentence per
    override that relabelled cases.
    """
    data = copy.deepcopy(data)
    varied_before = _varied_keys(data)
    for key, value in overrides.items():
        if not key.startswith("grid.") and key not in ("grid", "cases"):
            grid = data.get("grid")
            if isinstance(grid, dict):
                for other in list(grid):
                    relation = _related(key, other)
                    if relation in ("same", "child"):
                        grid.pop(other)
                    elif relation == "parent" and isinstance(grid[other], list):
                        grid[other] = [_override_inside(v, key, other, value) for v in grid[other]]
            cases = data.get("cases")
            if isinstance(cases, list):
                relabelled = []
                for index, case in enumerate(cases):
                    if not isinstance(case, dict):
                        continue
                    touched = False
                    old = case.get("label", case_label(case, index))
                    for other in [k for k in case if k != "label"]:
                        relation = _related(key, other)
                        if relation in ("same", "child"):
                            case.pop(other)
                            touched = True
                        elif relation == "parent":
                            case[other] = _override_inside(case[other], key, other, value)
                            touched = True
                    if touched:
                        case[OVERRIDDEN] = {**case.get(OVERRIDDEN, {}), key: value}
                        case["label"] = _relabel(case, index)
                        relabelled.append(f"{old!r} → {case['label']!r}")
                if relabelled and notices is not None:
                    notices.append(f"--set {key}={readable(value)}: replaces what cases set, so they are "
                                   f"relabelled: {'; '.join(relabelled)}")
            _drop_plot_hints(data, key)
        set_dotted(data, key, value)
    for case in data.get("cases") or []:
        if isinstance(case, dict):
            case.pop(OVERRIDDEN, None)
    for gone in varied_before - _varied_keys(data):  # e.g. `grid={}`: hints naming its keys are moot
        _drop_plot_hints(data, gone)
    return data


def _varied_keys(data: dict) -> set[str]:
    """The keys a study's grid and cases vary (``case`` too when it has cases)."""
    grid = data.get("grid") if isinstance(data.get("grid"), dict) else {}
    cases = data.get("cases") if isinstance(data.get("cases"), list) else []
    keys = set(grid) | {k for c in cases if isinstance(c, dict) for k in c if k not in ("label", OVERRIDDEN)}
    return keys | ({"case"} if cases else set())


def _drop_plot_hints(data: dict, key: str) -> None:
    """Forget figure hints that name a key an override fixed (it no longer varies).

    A learning-curve facet or the sweep's ``hue`` is dropped alone; the sweep
    figure without its ``x`` has no axis, so its whole hint goes.
    """
    plots = data.get("plots") if isinstance(data.get("plots"), dict) else {}
    fixed = lambda v: isinstance(v, str) and _related(key, v) in ("same", "child")  # noqa: E731
    hints = plots.get("learning_curves")
    if isinstance(hints, dict):
        for name in [n for n, v in hints.items() if fixed(v)]:
            hints.pop(name)
    sweep = plots.get("sweep")
    if isinstance(sweep, dict):
        if fixed(sweep.get("x")):
            plots.pop("sweep")
        elif fixed(sweep.get("hue")):
            sweep.pop("hue")


#: Bookkeeping key inside a case while overrides are applied: which overrides replaced its values.
OVERRIDDEN = "\0overridden"


def _relabel(case: dict, index: int) -> str:
    """A case's label after overrides: what it still sets, then the overrides that replaced its values."""
    own = {k: v for k, v in case.items() if k not in ("label", OVERRIDDEN)}
    parts = [f"{k.rsplit('.', 1)[-1]}={readable(v)}" for k, v in own.items()]
    parts += [f"{k.rsplit('.', 1)[-1]}={readable(v)}" for k, v in case.get(OVERRIDDEN, {}).items()
              if not any(_related(k, o) == "parent" for o in own)]
    return ", ".join(parts) or f"case {index}"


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


def _not_a_number(kind: str, value: Any) -> str | None:
    """What a strict int or float field says of a value that is not one, in the study's words.

    The schema is strict (:class:`tdlab.experiment.config.Strict`): YAML's ``true``
    and ``'100'`` are a boolean and a string, never the numbers 1 and 100.
    """
    if kind not in ("int_type", "float_type"):
        return None
    wanted = "a number (an integer)" if kind == "int_type" else "a number"
    if isinstance(value, bool):
        got = f"the boolean {str(value).lower()}"
    elif isinstance(value, str):
        got = f"the string {excerpt(value)}" + ("; write it without quotes" if _numeric_text(value) else "")
    elif kind == "int_type" and isinstance(value, float):
        return f"expected an integer, got {excerpt(value)}"
    elif value is None:
        got = "nothing (null)"
    else:
        name = type(value).__name__  # a list, a mapping, or a NumPy scalar (np.int64: pass int(…))
        got = f"{'an' if name[0] in 'aeiou' else 'a'} {name} ({excerpt(value)})"
    return f"expected {wanted}, got {got}"


def _numeric_text(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _describe(error: dict, raw: dict) -> str:
    where, _ = _location(error["loc"], raw)
    where = shorten(where, 80)  # a key is user text too
    kind = error["type"]
    if kind == "extra_forbidden":
        if where == "search":
            return ("search: read by `tdlab tune` only; `tdlab run` runs a study without it (a tuning writes its "
                    "best trial as such a study, best.yaml)")
        return f"{where}: unknown key"
    if kind == "missing":
        return f"{where}: required key is missing"
    number = _not_a_number(kind, error.get("input"))
    if number is not None:
        return f"{where}: {number}"
    message = error["msg"]
    if message.startswith("Value error, "):
        message = message[len("Value error, "):]
    if not where:  # a check across keys: its message names them
        return message
    if kind == "value_error" and isinstance(error.get("input"), dict):
        # A model's own check names its keys (``learner.traces: …``): no second ``learner:`` before it.
        return message if message.startswith((f"{where}.", f"{where}:")) else f"{where}: {message}"
    return f"{where}: {message} (got {excerpt(error.get('input'))})"


@dataclass(frozen=True)
class Problem:
    """Why a study mapping is not a valid :class:`Study`.

    ``key`` is the dotted key the problem is at ("" for a check across keys), ``message`` the sentence.
    """

    key: str
    message: str


def _validated(raw: dict) -> Study | list[Problem]:
    """A validated :class:`Study`, or its problems, the one to report first."""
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
        errors = [best] + [e for e in errors if e is not best]
        return [Problem(_location(e["loc"], raw)[0], _describe(e, raw)) for e in errors]


def validate(raw: dict, context: str = "") -> Study:
    """A validated :class:`Study`, or a :class:`UserError` naming the first bad key."""
    result = _validated(raw)
    if not isinstance(result, Study):
        raise UserError(context + result[0].message)
    return result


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


def _check_plot_hints(study: Study, grid_keys: list[str], cases: list) -> None:
    """``plots.learning_curves`` and ``plots.sweep`` may only name a key the study varies (or ``case``)."""
    varied = set(grid_keys) | {k for c in cases if isinstance(c, dict) for k in c if k != "label"}
    if cases:
        varied.add("case")
    choices = ", ".join(sorted(varied)) or "none: the study varies nothing"
    hints = study.plots.learning_curves
    for name in ("rows", "cols", "hue"):
        key = getattr(hints, name)
        if key is not None and key not in varied:
            raise UserError(f"plots.learning_curves.{name}: {key!r} is not a key the grid or the cases vary "
                            f"(they vary: {choices})")
    sweep = study.plots.sweep
    for name in ("x", "hue"):
        key = getattr(sweep, name) if sweep is not None else None
        if key is not None and key not in varied:
            raise UserError(f"plots.sweep.{name}: {key!r} is not a key the grid or the cases vary "
                            f"(they vary: {choices})")


def _design_is_well_formed(raw: dict) -> bool:
    """Whether ``raw`` varies something through a grid of non-empty lists and/or a list of cases."""
    grid, cases = raw.get("grid") or {}, raw.get("cases") or []
    if not isinstance(grid, dict) or not isinstance(cases, list) or not (grid or cases):
        return False
    return all(isinstance(k, str) and isinstance(v, list) and v for k, v in grid.items())


def _where(label: Any, values: dict[str, Any]) -> str:
    """How a refusal names one configuration: its case's label (if given) and the values its case and the grid set."""
    named = f" {excerpt(str(label), 50)}" if label is not None else ""
    given = shorten(", ".join(f"{k}={excerpt(readable(v))}" for k, v in values.items()), 150)
    return f"in configuration{named} ({given}): " if given else (f"in configuration{named}: " if named else "")


def settings_fingerprint(study: Study) -> str:
    """What two configurations that run the same settings share: :func:`expand` runs such configurations once."""
    return repr(study.model_dump(mode="json"))


def expand(raw: dict, notices: list[str] | None = None) -> tuple[Study, list[Configuration]]:
    """Validate a study and cross its cases with its grid into configurations.

    What is validated is what runs: each configuration, with its case's and its
    grid values set, is checked against every rule (those across keys too: a
    fixed ``traces: replacing`` with ``lambda`` given by the grid is a valid
    study), and a refusal names that configuration.  A mistake in a key that
    no case or grid value touches is the study's own and is reported as such, at
    the first configuration; a study that varies nothing is validated as it is.
    The returned :class:`Study` is the study itself, or, if only its
    configurations are complete, the study with the first configuration's values.

    Configurations that resolve to the same settings (two cases an override
    made equal, or a study that lists one twice) run once: the first is kept,
    and ``notices`` (if given) receives a sentence naming the ones merged into it.
    """
    base = _validated(raw)
    if not isinstance(base, Study) and not _design_is_well_formed(raw):
        # Nothing varies, or the grid or the cases are malformed (then that is what to say first).
        design = [p for p in base if p.key.split(".")[0] in ("grid", "cases")]
        raise UserError((design or base)[0].message)
    cases = raw.get("cases") or [{}]
    grid = raw.get("grid") or {}
    keys = list(grid)
    if isinstance(base, Study):
        _check_plot_hints(base, keys, raw.get("cases") or [])
    configurations: list[Configuration] = []
    seen: dict[str, Configuration] = {}
    merged: dict[int, list[str]] = {}
    for case_index, case in enumerate(cases):
        if not isinstance(case, dict):
            raise UserError(f"cases.{case_index}: expected a mapping of dotted keys to values, got {excerpt(case)}")
        case = dict(case)
        label_of_case = given_label = case.pop("label", None)
        if raw.get("cases") and label_of_case is None:
            label_of_case = case_label(case, case_index)
        for combo in itertools.product(*(grid[k] for k in keys)):
            values = {**case, **dict(zip(keys, combo))}
            resolved = copy.deepcopy({k: v for k, v in raw.items() if k not in ("grid", "cases")})
            for key, value in values.items():
                if key.startswith("grid.") or key in ("grid", "cases", "seeds", "seed", "name"):
                    raise UserError(f"{key}: cannot be varied by a grid or a case")
                set_dotted(resolved, key, copy.deepcopy(value))
            config = _validated(resolved)
            if not isinstance(config, Study):
                problem = config[0]
                # The study's own mistake: the study has it too, in a key this configuration does not set.
                the_studys_own = (not isinstance(base, Study) and problem in base and problem.key
                                  and not any(_related(problem.key, k) for k in values))
                raise UserError(problem.message if the_studys_own else _where(given_label, values) + problem.message)
            if not isinstance(base, Study):  # the study is complete only with its configurations' values
                base = validate({**resolved, "grid": raw.get("grid") or {}, "cases": raw.get("cases") or []})
                _check_plot_hints(base, keys, raw.get("cases") or [])
            parts = [str(label_of_case)] if label_of_case is not None else []
            parts += [f"{k.rsplit('.', 1)[-1]}={readable(v)}" for k, v in zip(keys, combo)]
            label = ", ".join(parts) or base.name
            fingerprint = settings_fingerprint(config)
            if fingerprint in seen:
                merged.setdefault(seen[fingerprint].index, []).append(label)
                continue
            configuration = Configuration(
                index=len(configurations),
                label=label,
                case=None if label_of_case is None else str(label_of_case),
                values=values,
                study=config,
            )
            seen[fingerprint] = configuration
            configurations.append(configuration)
    if notices is not None:
        for index, labels in merged.items():
            kept = configurations[index].label
            others = ", ".join(repr(x) for x in labels if x != kept)
            same = f" (and {others})" if others else ""
            notices.append(f"{len(labels) + 1} configurations resolve to the same settings as {kept!r}{same}: "
                           "it runs once")
    assert isinstance(base, Study)
    return base, configurations


@dataclass
class ResolvedStudy:
    """A study read, overridden, validated and expanded: what runs, before any agent or engine exists."""

    raw: dict  # the study as given, with the overrides applied (what config.yaml records)
    study: Study
    configurations: list[Configuration]
    notices: list[str]  # what the overrides changed that the study file does not show (relabelled, merged)
    overrides: dict[str, Any]  # what the caller changed (--seeds, --episodes, --set), as given


def resolve_study(source: str | Path | dict | Study, overrides: dict[str, Any] | None = None) -> ResolvedStudy:
    """Read ``source``, apply ``overrides`` (top-level or dotted keys), check its design, validate and expand it.

    Every refusal of the study's own content happens here, and this needs no
    engine, numba or pandas: the CLI calls it first, so a bad study file or
    ``--set`` value is answered at once.
    """
    from tdlab.experiment.budget import check_design

    notices: list[str] = []
    overrides = dict(overrides or {})
    raw = apply_overrides(read_study(source), overrides, notices)
    check_design(raw)
    validated, configurations = expand(raw, notices)
    return ResolvedStudy(raw, validated, configurations, notices, overrides)
