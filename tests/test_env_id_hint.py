"""An unknown ``env.id`` is refused with Gymnasium's own hint passed on (the version to use, the name meant)."""

from __future__ import annotations

import pytest
import yaml
from typer.testing import CliRunner

from tdlab.api import prepare
from tdlab.cli import app
from tdlab.errors import UserError

from conftest import tiny_linear_study


def study_on(env_id: str) -> dict:
    study = tiny_linear_study(env={"id": env_id})
    study.pop("grid")
    return study


@pytest.mark.parametrize("env_id, hint", [
    ("Taxi-v3", "Please use `Taxi-v4` instead"),                     # a version Gymnasium retired
    ("MountainCar-v1", "It provides versioned environments: [ `v0` ]"),  # a version it never had
    ("cartpole-v1", "Did you mean: `CartPole`?"),                     # a misspelt name
    ("tdlab/Chian-v0", "Did you mean: `Chain`?"),                     # tdlab's own, misspelt
    ("CartPole", "give its version, e.g. CartPole-v1"),               # no version: Gymnasium has no words for it
])
def test_an_unknown_env_id_passes_on_gymnasiums_hint(env_id, hint, tmp_path):
    with pytest.raises(UserError) as refused:
        prepare(study_on(env_id))
    message = str(refused.value)
    assert message.startswith(f"env.id: unknown environment {env_id!r} (not registered with Gymnasium: ")
    assert hint in message and len(message) <= 300

    (tmp_path / "study.yaml").write_text(yaml.safe_dump(study_on(env_id)))
    result = CliRunner().invoke(app, ["run", str(tmp_path / "study.yaml"), "--out", str(tmp_path / "run")],
                                env={"COLUMNS": "1000"})
    assert result.exit_code == 2, result.output
    assert result.output.strip() == f"error: {message}"
    assert not (tmp_path / "run").exists()


def test_an_id_gymnasium_has_nothing_to_say_about_is_refused_without_a_made_up_hint():
    with pytest.raises(UserError) as refused:
        prepare(study_on("NoSuchEnv-v0"))
    assert str(refused.value) == ("env.id: unknown environment 'NoSuchEnv-v0' (not registered with Gymnasium: "
                                  "Environment `NoSuchEnv` doesn't exist.)")
