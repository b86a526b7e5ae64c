"""Ray's token authentication on a real cluster: a run against one with it off warns; a refused client is one line.

A Ray head with ``RAY_AUTH_MODE=disabled`` is started in a process of its own
(its session folder under /tmp, shut down when the test closes its stdin), and
``tdlab run --executor ray --address`` joins it from another.  The local
instance the other Ray tests share has Ray's default (token) and warns nothing.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile

import pytest
import yaml

import tdlab
from tdlab.executors.ray_auth import AUTH_OFF_WARNING
from tdlab.results import rundir

from conftest import tiny_linear_study

pytestmark = pytest.mark.ci  # a Ray cluster of its own: with the other real-Ray tests

HEAD = """
import logging, sys, ray
ctx = ray.init(num_cpus=2, include_dashboard=False, logging_level=logging.ERROR, log_to_driver=False,
               _temp_dir=sys.argv[1])
print(ctx.address_info["gcs_address"], flush=True)
sys.stdin.read()  # until the test closes it
ray.shutdown()
"""


def ray_env(**changes) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("RAY_ADDRESS", "RAY_AUTH_MODE")}
    env.update(RAY_USAGE_STATS_ENABLED="0", COLUMNS="400", **changes)
    return env


@pytest.fixture(scope="module")
def unauthenticated_head():
    """The address of a real Ray head whose token authentication is off."""
    temp_dir = tempfile.mkdtemp(prefix="tdlab-ray-")  # short: Unix socket paths stay under ~100 characters
    head = subprocess.Popen([sys.executable, "-c", HEAD, temp_dir], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True, env=ray_env(RAY_AUTH_MODE="disabled"))
    try:
        address = head.stdout.readline().strip()
        assert address, "the Ray head did not start"
        yield address
    finally:
        head.stdin.close()
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            head.kill()
            head.wait()
        shutil.rmtree(temp_dir, ignore_errors=True)


def run_on(address: str, tmp_path, **env) -> subprocess.CompletedProcess:
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump(tiny_linear_study(seeds=1, episodes=10)))
    return subprocess.run([sys.executable, "-m", "tdlab.cli", "run", str(study), "--out", str(tmp_path / "run"),
                           "--executor", "ray", "--address", address, "--no-plots"], capture_output=True, text=True,
                          env=ray_env(**env), timeout=300)


def test_a_run_on_a_cluster_with_authentication_off_warns_once_and_runs(unauthenticated_head, tmp_path):
    done = run_on(unauthenticated_head, tmp_path, RAY_AUTH_MODE="disabled")
    assert done.returncode == 0, done.stderr
    assert done.stderr.count(AUTH_OFF_WARNING) == 1, done.stderr
    assert rundir.is_run_folder(tmp_path / "run")


def test_a_client_whose_token_the_cluster_refuses_is_one_line_naming_what_to_do(unauthenticated_head, tmp_path):
    done = run_on(unauthenticated_head, tmp_path)  # Ray's default: this client sends its token
    assert done.returncode == 2, done.stderr
    # Ray's C++ client logs its own line first (not tdlab's to silence); tdlab's answer is one line, the last.
    errors = [line for line in done.stderr.splitlines() if line.startswith("error:")]
    assert errors == [done.stderr.strip().splitlines()[-1]], done.stderr
    assert errors[0].startswith(f"error: --address {unauthenticated_head}: the Ray cluster refused this connection")
    assert errors[0].endswith("(docs/cluster.md)") and "Traceback" not in done.stderr
    assert not (tmp_path / "run").exists()


def test_a_run_on_a_ray_with_authentication_on_warns_nothing(ray_instance, tmp_path, capfd):
    tdlab.run(tiny_linear_study(seeds=1, episodes=5), executor="ray", out=tmp_path / "run", plots=False)
    assert "token authentication" not in capfd.readouterr().err
