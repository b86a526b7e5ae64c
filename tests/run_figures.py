"""One number for one thing: a run's progress bar, summary line and run.json say the same throughput and seconds."""

from __future__ import annotations

import json
import re
from pathlib import Path

#: The progress bar's figures: "12.3 s of simulation 4,567 agent-steps/s".
BAR = re.compile(r"([\d.]+) s of simulation\s+([\d,]+) agent-steps/s")
#: The summary line: "123,456 agent-steps in 12.3 s of simulation (4,567 per second)".
SUMMARY = re.compile(r"([\d,]+) agent-steps in ([\d.]+) s of simulation \(([\d,]+) per second\)")


def assert_figures_agree(output: str, folder: Path) -> dict:
    """The bar's last figures are the summary line's, and both are run.json's; returns run.json."""
    run = json.loads((folder / "run.json").read_text())
    text = " ".join(output.split())
    bars, summaries = BAR.findall(text), SUMMARY.findall(text)
    assert bars, f"no progress bar figures in: {text[-600:]}"
    assert len(summaries) == 1, f"not one summary line in: {text[-600:]}"
    bar_seconds, bar_rate = bars[-1]
    steps, seconds, rate = summaries[0]
    assert (bar_seconds, bar_rate) == (seconds, rate), (bars[-1], summaries[0])
    assert steps == f"{run['agent_steps_this_run']:,}"
    assert seconds == f"{run['simulation_seconds']:.1f}"
    assert rate == f"{run['agent_steps_per_second']:,.0f}"
    # The rate is this run's steps over its simulation seconds: run.json rounds the rate to 0.1 and the
    # seconds to 1e-6, so their product is the steps up to 0.05 s⁻¹ × seconds + rate × 5e-7 s.
    assert abs(run["agent_steps_per_second"] * run["simulation_seconds"] - run["agent_steps_this_run"]) \
        <= 0.05 * run["simulation_seconds"] + 5e-7 * run["agent_steps_per_second"] + 1e-9 * run["agent_steps_this_run"]
    # Simulation seconds leave out compiling (and Ray's start-up), and nothing else is left out.
    left_out = run["compile_seconds"] + run["executor"].get("startup_seconds", 0.0)
    assert run["simulation_seconds"] <= run["seconds"] - left_out + 1e-3
    return run
