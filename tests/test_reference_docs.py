"""The reference tables of the docs match the code: every key, column, file and flag, no more, no less."""

import re
import typing
from pathlib import Path

import pydantic
import typer.main

import tdlab
from tdlab.cli import app
from tdlab.envs.compiled import COMPILED_ENVS
from tdlab.experiment.config import Study
from tdlab.plots import plot_results

DOCS = Path(__file__).resolve().parents[1] / "docs"


def table_after(text: str, heading: str) -> list[list[str]]:
    """The rows (cells) of the first Markdown table after ``heading``."""
    start = text.index(heading)
    rows, in_table = [], False
    for line in text[start:].splitlines()[1:]:
        if line.startswith("|"):
            in_table = True
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if not set("".join(cells)) <= set("-: "):
                rows.append(cells)
        elif in_table:
            break
    return rows[1:]  # without the header


def names(cell: str) -> list[str]:
    return re.findall(r"`([^`]+)`", cell)


def _models(annotation) -> list[type]:
    """The pydantic models an annotation is (a model, an optional one, or a union of ``kind``-tagged models)."""
    if isinstance(annotation, type) and issubclass(annotation, pydantic.BaseModel):
        return [annotation]
    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    if typing.get_origin(annotation) is typing.Annotated:
        return _models(args[0])
    found = [m for a in args for m in _models(a)]
    scalars = [a for a in args if not _models(a)]
    return found if found and not scalars else []  # a number-or-schedule value is documented as one key


def schema_keys(model: type, prefix: str = "") -> set[str]:
    keys = set()
    for name, field in model.model_fields.items():
        key = prefix + (field.alias or name)
        inner = _models(field.annotation)
        if inner:
            for m in inner:
                keys |= schema_keys(m, key + ".")
        else:
            keys.add(key)
    return keys


def documented_study_keys() -> set[str]:
    keys = set()
    for row in table_after((DOCS / "study-format.md").read_text(), "# The study file"):
        cell_names = names(row[0])
        first = cell_names[0]
        keys.add(first)
        parent = first.rsplit(".", 1)[0] if "." in first else ""
        for other in cell_names[1:]:
            keys.add(other if "." in other else f"{parent}.{other}")
    return keys


def test_every_study_key_is_in_the_study_format_table():
    expected = schema_keys(Study) | {"env.*"}  # env.*: the environment's own keyword arguments
    documented = documented_study_keys()
    assert documented == expected, (sorted(expected - documented), sorted(documented - expected))


def test_every_compiled_environment_keyword_is_documented():
    rows = table_after((DOCS / "reference.md").read_text(), "## Environment keyword arguments")
    documented = {(env, key) for row in rows for env in names(row[0]) for key in names(row[1])}
    expected = {(env_id, key) for env_id, spec in COMPILED_ENVS.items() for key in spec.kwargs}
    assert documented == expected, (sorted(expected - documented), sorted(documented - expected))


def test_every_summary_column_is_documented():
    rows = table_after((DOCS / "reference.md").read_text(), "## `summary.csv` columns")
    documented = {c for row in rows for c in names(row[0])}
    robot = tdlab.run("robot-collision-avoidance", seeds=2, episodes=5, test_episodes=2, set={"env.max_episode_steps": 50})
    cartpole = tdlab.run("cartpole-exploration", seeds=2, episodes=5, test_episodes=0)
    columns = set(robot.summary.columns) | set(cartpole.summary.columns)
    columns -= {"case"} | {c for c in columns if "." in c}  # key columns: one per varied key
    assert columns == documented, (sorted(columns - documented), sorted(documented - columns))


def test_every_file_of_a_run_folder_is_documented(tmp_path):
    rows = table_after((DOCS / "reference.md").read_text(), "## The run folder")
    documented = {names(row[0])[0].rstrip("/") for row in rows}
    results = tdlab.run("cartpole-exploration", seeds=1, episodes=4, test_episodes=1)
    results.save(tmp_path / "run", plots=plot_results)
    written = {p.name for p in (tmp_path / "run").iterdir()}
    assert written == documented, (sorted(written - documented), sorted(documented - written))


def test_every_cli_flag_is_documented():
    rows = table_after((DOCS / "reference.md").read_text(), "## Command line")
    documented = {(names(row[0])[0].split()[1], flag) for row in rows for flag in names(row[1])}
    documented |= {(names(row[0])[0].split()[1], None) for row in rows if not names(row[1])}
    expected = set()
    for name, command in typer.main.get_command(app).commands.items():
        flags = [f for p in command.params for f in (p.opts + p.secondary_opts) if f != "--help"]
        arguments = [p.name.upper() for p in command.params if isinstance(p, typer.core.TyperArgument)]
        flags = [f for f in flags if f.startswith("-")] + arguments
        expected |= {(name, f) for f in flags} if flags else {(name, None)}
    assert documented == expected, (sorted(expected - documented, key=str), sorted(documented - expected, key=str))
