"""The ``tdlab`` command: a thin layer over the Python API.

    tdlab presets                         list the bundled studies
    tdlab run STUDY --out DIR [options]   run a preset or a YAML study
    tdlab tune STUDY --trials N --out DIR tune its search parameters with Optuna, in batches
    tdlab plot DIR                        redraw a run folder's figures
    tdlab render DIR --agent K --out F    a GIF/MP4 of agent K's greedy episodes (or --window)
    tdlab export DIR --agent K --out F    agent K's greedy policy as JSON, for tdlab/runtime.py
    tdlab drive POLICY --robot ROBOT      drive a robot (or the sim) with an exported policy
    tdlab emulate-robot [--fault KIND]    the robot's firmware on a pseudo-terminal, for rehearsals
    tdlab report RUN [RUN ...] --out F    one self-contained HTML report of a run or a comparison

Bad input ends with one message naming the key and value, exit status 2, and
nothing written.
"""

from __future__ import annotations

import sys
from contextlib import ExitStack
from pathlib import Path
from typing import List, Optional

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from tdlab.errors import RunFailed, UserError
from tdlab.excerpt import printable  # user text (labels, names) reaches the terminal with its control codes escaped

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Value-based RL studies (tabular and linear Q-learning) run as compiled populations.")
console = Console(stderr=True, soft_wrap=True)  # messages and the progress bar
out = Console()  # results: tables, summary lines, paths


@app.callback()
def _fresh_consoles() -> None:
    """Each invocation gets its own consoles, sized by the environment it runs in.

    rich reads ``COLUMNS`` when a console is made; a process that runs several
    commands (tdlab from Python, the tests) would otherwise keep the width of
    the environment it was imported in.
    """
    global console, out
    console = Console(stderr=True, soft_wrap=True)
    out = Console()

EXIT_BAD_INPUT = 2
EXIT_RUN_FAILED = 1


def _available_threads() -> int:
    """The most threads ``--threads`` may ask for: numba's ``NUMBA_NUM_THREADS`` (default: the usable cores).

    Read as numba reads it, without importing numba.
    """
    import os

    given = os.environ.get("NUMBA_NUM_THREADS", "").strip()
    if given.isdigit() and int(given) > 0:
        return int(given)
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _fail(message: str) -> None:
    from tdlab.excerpt import shorten_message

    console.print(f"[bold red]error:[/] {escape(shorten_message(message))}", highlight=False, markup=True)
    raise typer.Exit(EXIT_BAD_INPUT)


@app.command()
def presets() -> None:
    """List every preset with its one-line description (cut to the terminal's width; whole when piped)."""
    from tdlab.experiment.study import preset_descriptions

    descriptions = {name: " ".join(text.split()) for name, text in preset_descriptions().items()}
    column = max(map(len, descriptions), default=0) + 2
    room = out.width - column if out.is_terminal else None  # piped: every description whole
    out.print(f"[bold]{'preset'.ljust(column)}description[/]", highlight=False)
    for name, text in descriptions.items():
        if room is not None and len(text) > room:
            text = text[:max(room - 1, 0)] + "…"
        out.print(f"{name.ljust(column)}{text}", markup=False, highlight=False, soft_wrap=True)


def print_summary(summary) -> None:
    """The end-of-run table (:func:`tdlab.results.final_table.final_table`): final return with 95% CI, IQM, test return, divergences."""
    from tdlab.results.final_table import final_table

    headers, rows = final_table(summary)
    table = Table(title="final performance per configuration (over seeds)", header_style="bold")
    table.add_column(headers[0], overflow="fold", min_width=24)
    for header in headers[1:]:
        table.add_column(header, justify="right")
    for cells in rows:
        label, *numbers, diverged = cells
        table.add_row(escape(printable(label)), *numbers,  # user text: no markup, no control codes
                      f"[red]{diverged}[/]" if diverged != "0" else "0")
    # Piped (CI logs, `| tee`): no terminal width to fit, so keep every column whole.
    if out.is_terminal:
        out.print(table)
    else:
        Console(width=1000).print(table)


@app.command()
def run(
    ctx: typer.Context,
    study: str = typer.Argument(..., help="A preset name (see `tdlab presets`) or a study YAML file."),
    out_dir: Optional[Path] = typer.Option(None, "--out", "-o", help="Run folder to write (default runs/NAME)."),
    seeds: Optional[int] = typer.Option(None, "--seeds", help="Seeds (agents) per configuration."),
    episodes: Optional[int] = typer.Option(None, "--episodes", help="Training episodes per agent."),
    assignments: List[str] = typer.Option([], "--set", help="Override KEY=VALUE (dotted key, YAML value); repeatable."),
    engine: str = typer.Option("auto", "--engine", help="auto, compiled or python."),
    force: bool = typer.Option(False, "--force", help="Replace an --out folder holding an earlier tdlab run (never one with anything else in it)."),
    threads: Optional[int] = typer.Option(None, "--threads", help="Threads of the compiled engine (default: all cores)."),
    plots: bool = typer.Option(True, "--plots/--no-plots", help="Draw the figures into DIR/plots."),
    executor: str = typer.Option("local", "--executor", help="local (this process) or ray (Ray tasks, see docs/cluster.md)."),
    address: Optional[str] = typer.Option(None, "--address", help="Ray cluster to join: auto or ray://HOST:PORT "
                                          "(default: start Ray on this machine)."),
    shards: Optional[int] = typer.Option(None, "--shards", help="Ray: shards of the population (default 4 per CPU slot)."),
    cpus_per_shard: Optional[int] = typer.Option(None, "--cpus-per-shard", help="Ray: CPUs (numba threads) per shard."),
    max_retries: int = typer.Option(3, "--max-retries", help="Ray: retries of a shard whose worker died."),
    resume: bool = typer.Option(False, "--resume", help="Continue the interrupted run kept in --out."),
    checkpoint_every: float = typer.Option(60.0, "--checkpoint-every", help="Local engine: seconds between checkpoints."),
) -> None:
    """Run a study: every configuration × seed, then write the run folder and print the summary."""
    from tdlab.executors.options import ExecutorOptions
    from tdlab.experiment.study import parse_assignment, resolve_study
    from tdlab.results import rundir
    from tdlab.results.target import check_writable, default_folder

    try:
        # Everything the user gave is checked first, without the engine (numba, pandas): a refusal is instant.
        options = ExecutorOptions(executor, address, shards, cpus_per_shard, max_retries, checkpoint_every)
        from tdlab.engine import ENGINES  # the package alone is light

        if engine not in ENGINES:
            raise UserError(f"--engine: must be one of {', '.join(ENGINES)} (got {engine!r})")
        if threads is not None and not 1 <= threads <= _available_threads():
            raise UserError(f"--threads: must be between 1 and {_available_threads()} (got {threads})")
        overrides = dict(parse_assignment(a) for a in assignments)
        if seeds is not None:
            overrides["seeds"] = seeds
        if episodes is not None:
            overrides["episodes"] = episodes
        resolved = resolve_study(study, overrides)
        target = out_dir if out_dir is not None else default_folder(resolved.study.name)
        check_writable(target)
        _hold_until_the_end(ctx, target)  # one writer per folder: refused here if another run writes it
        rundir.check_target(target, force, resume)
        # An unknown env.id, a run that cannot fit: refused from the table of compiled environments
        # (and Gymnasium's registry), before the engine loads, as prepare would refuse them.
        from tdlab.experiment.precheck import refuse_before_the_engine

        refuse_before_the_engine(resolved.configurations, engine)  # type: ignore[arg-type]
        # The work starts: the environments, the estimate and the agents need the engine.
        from tdlab.api import execute, prepare

        if threads is not None:
            import numba

            numba.set_num_threads(threads)
        prepared = prepare(resolved, engine=engine)  # type: ignore[arg-type]
        if prepared.budget is not None:
            prepared.budget.check_disk(target)
    except UserError as exc:
        _fail(str(exc))
        return

    n_agents = len(prepared.agents)
    for notice in prepared.notices:
        console.print(f"[yellow]note:[/] {escape(printable(notice))}", highlight=False)
    console.print(f"[bold]{escape(printable(prepared.study.name))}[/]: {len(prepared.configurations)} configurations × "
                  f"{prepared.study.seeds} seeds = {n_agents} agents ({', '.join(sorted(set('compiled' if c else 'python' for c in prepared.compiled)))} engine"
                  f"{', on Ray' if options.kind == 'ray' else ''})"
                  + (f"; {prepared.budget.describe()}" if prepared.budget is not None else ""))
    from tdlab.executors.clock import SimulationClock
    from tdlab.progress_bar import RunProgress

    clock = SimulationClock()  # run.json's simulation seconds: the bar shows the same clock's reading
    from tdlab.api import write_run_folder
    from tdlab.errors import FiguresFailed, WorkKept
    from tdlab.stopping import Terminated, sigterm_interrupts

    phase = ["simulation"]  # then "writing" (the data, then the figures): what an interrupt may have stopped
    figures_failed: FiguresFailed | None = None
    signals = ExitStack()
    signals.enter_context(sigterm_interrupts())  # SIGTERM unwinds like Ctrl-C until the folder is written
    try:
        with RunProgress(prepared.total_episodes, clock, console, jupyter=False) as bar:
            results = execute(prepared, bar.progress, executor=options, out=target, resume=resume, status=bar.status,
                              clock=clock)
            # The bar's last word is the summary's figures (the same steps over the same seconds, from run.json).
            bar.finish(results.run["simulation_seconds"], results.run.get("agent_steps_per_second") or 0)
        phase[0] = "writing"
        with console.status("writing the run folder") as writing:
            def drawing() -> None:  # the data files are in place
                writing.update("drawing the figures")

            # The target was checked above: empty, or holding only this run's kept work.
            try:
                write_run_folder(results, target, plots=plots, before_figures=drawing)
            except FiguresFailed as exc:  # the folder is written: its summary is printed below
                figures_failed = exc
    except KeyboardInterrupt as exc:
        stopped = "stopped by SIGTERM" if isinstance(exc, Terminated) else "interrupted"
        # Written: the staged folder replaced the kept work (an interrupt in the figures, or just after the rename).
        written = phase[0] != "simulation" and rundir.is_run_folder(target) and not rundir.holds_kept_work(target)
        if written and plots:
            console.print(f"[yellow]{stopped} while drawing the figures:[/] the run folder {escape(str(target))} is "
                          f"written without them; draw them with `tdlab plot {escape(str(target))}`", highlight=False)
        elif written:
            console.print(f"[yellow]{stopped}:[/] the run folder {escape(str(target))} is written", highlight=False)
        else:
            console.print(f"[yellow]{stopped}: no run folder was written[/]")
            _mention_kept_work(target)
        raise typer.Exit(143 if isinstance(exc, Terminated) else 130)
    except WorkKept as exc:
        console.print(f"[bold red]run failed:[/] {escape(_short(exc.describe(_CONTINUE)))}", highlight=False)
        raise typer.Exit(EXIT_BAD_INPUT if exc.user_error else EXIT_RUN_FAILED)
    except RunFailed as exc:
        console.print(f"[bold red]run failed:[/] {escape(str(exc))}", highlight=False)
        console.print("no run folder was written", highlight=False)
        raise typer.Exit(EXIT_RUN_FAILED)
    except UserError as exc:
        _fail(str(exc))
        return
    except OSError as exc:  # keeping the work failed during the simulation (a full disk, the folder vanished)
        console.print(f"[bold red]run failed:[/] --out {escape(str(target))}: cannot keep the run's work "
                      f"({escape(exc.strerror or str(exc))}); no run folder was written", highlight=False)
        _mention_kept_work(target)
        raise typer.Exit(EXIT_RUN_FAILED)
    finally:
        signals.close()
    print_summary(results.summary)
    diverged = int(results.agents["diverged_episode"].notna().sum())
    if diverged:
        out.print(f"[red]{diverged} of {n_agents} agents diverged[/] (their TD error stopped being finite; "
                  f"agents.csv has the episode where each did)", highlight=False)
    rate = results.run.get("agent_steps_per_second") or 0
    compile_seconds = results.run.get("compile_seconds", 0.0)
    # One number for one thing: the steps this process simulated, over the seconds it simulated (run.json's).
    this_run, in_all = results.run.get("agent_steps_this_run", results.run["agent_steps"]), results.run["agent_steps"]
    earlier = f" (of {in_all:,} in all: the rest were simulated before the resume)" if this_run != in_all else ""
    out.print(f"{this_run:,} agent-steps in {results.run['simulation_seconds']:.1f} s of simulation "
              f"({rate:,.0f} per second){earlier}")
    if compile_seconds >= 1.0:
        out.print(f"compiling the engine took {compile_seconds:.1f} s more (once per tdlab version and kind of "
                  "study: the compiled code is cached, so later runs start in seconds)")
    out.print(f"run folder: {target}", markup=False, highlight=False, soft_wrap=True)  # paths are user text
    if figures_failed is not None:
        console.print(f"[bold red]figures failed:[/] {escape(_short(str(figures_failed)))}", highlight=False)
        raise typer.Exit(EXIT_RUN_FAILED)
    if plots:
        out.print(f"figures:    {target / rundir.PLOTS_DIR}", markup=False, highlight=False, soft_wrap=True)
        _print_skipped(target / rundir.PLOTS_DIR)


def _hold_until_the_end(ctx: typer.Context, target: Path) -> None:
    """Take the output folder's lock (:func:`tdlab.results.rundir.sole_writer`) and hold it until the command ends.

    The lock is released when the command's click context closes, however the
    command ends (a result, a refusal, Ctrl-C); a killed process loses it with its life.
    """
    from tdlab.results import rundir

    ctx.with_resource(rundir.sole_writer(target))


def _print_skipped(folder: Path) -> None:
    """The figures a run folder lacks and why (``plots/skipped.txt``), one line each."""
    from tdlab.plots import SKIPPED_FILE

    note = folder / SKIPPED_FILE
    if note.is_file():
        for line in note.read_text().splitlines():
            out.print(f"  not drawn: {line}", markup=False, highlight=False, soft_wrap=True)


#: How the CLI says to go on from kept work.
_CONTINUE = "continue with the same command and --resume"


def _short(message: str) -> str:
    from tdlab.excerpt import shorten_message

    return shorten_message(message)


def _mention_kept_work(target: Path) -> None:
    from tdlab.executors.resume import kept_work_folder

    kept = kept_work_folder(target)
    if kept is not None:
        console.print(f"the finished work is kept in {escape(str(kept))}; {_CONTINUE}", highlight=False)


@app.command()
def tune(
    study: str = typer.Argument(..., help="A study YAML file (or preset) with a `search:` section (docs/tuning.md)."),
    trials: int = typer.Option(..., "--trials", help="Trials to finish in all (a resumed tuning counts its earlier ones)."),
    batch: int = typer.Option(16, "--batch", help="Trials run together as one population (trials × seeds agents)."),
    out_dir: Path = typer.Option(..., "--out", "-o", help="The tuning folder to write (new or empty; --resume: the one to continue)."),
    storage: Optional[str] = typer.Option(None, "--storage", help="Optuna storage URL (default: sqlite in --out; any "
                                          "SQLAlchemy URL Optuna accepts, to share one study between machines)."),
    objective: str = typer.Option("final_return_mean", "--objective", help="The summary column a trial is scored by "
                                  "(e.g. final_return_iqm, final_return_ci_low, test_return_mean)."),
    direction: Optional[str] = typer.Option(None, "--direction", help="maximize or minimize (default: the objective's)."),
    sampler: str = typer.Option("tpe", "--sampler", help="tpe, cmaes, random or grid (Optuna's samplers)."),
    pruner: str = typer.Option("none", "--pruner", help="none, median or halving: stop a trial whose evaluation "
                               "rows fall behind, in the same run (the study needs evaluation:)."),
    seed: int = typer.Option(0, "--seed", help="The sampler's seed (the agents' seeds are the study's)."),
    resume: bool = typer.Option(False, "--resume", help="Continue the tuning kept in --out (and --storage): a stopped batch is drawn again."),
    seeds: Optional[int] = typer.Option(None, "--seeds", help="Seeds (agents) per trial."),
    episodes: Optional[int] = typer.Option(None, "--episodes", help="Training episodes per agent."),
    assignments: List[str] = typer.Option([], "--set", help="Override KEY=VALUE (dotted key, YAML value); repeatable."),
    engine: str = typer.Option("auto", "--engine", help="auto, compiled or python."),
    executor: str = typer.Option("local", "--executor", help="local (this process) or ray (each batch on the cluster)."),
    address: Optional[str] = typer.Option(None, "--address", help="Ray cluster to join: auto or ray://HOST:PORT."),
    plots: bool = typer.Option(True, "--plots/--no-plots", help="Draw the tuning's figures into DIR/plots."),
) -> None:
    """Tune a study's `search:` parameters with Optuna: batches of trials, each batch one compiled population."""
    from tdlab.tune.command import tune_command

    tune_command(console, out, _fail, study=study, trials=trials, batch=batch, out_dir=out_dir, storage=storage,
                 objective=objective, direction=direction, sampler=sampler, pruner=pruner, seed=seed, resume=resume,
                 seeds=seeds,
                 episodes=episodes, assignments=assignments, engine=engine, executor=executor, address=address,
                 plots=plots)


@app.command()
def plot(directory: Path = typer.Argument(..., help="A run folder written by `tdlab run`.")) -> None:
    """Redraw every figure of a run folder from its files alone."""
    from tdlab.results import rundir

    try:
        rundir.require_run_folder(directory)  # before matplotlib and pandas load: a refusal is instant
        from tdlab.plots import plot_run

        files = plot_run(directory)
    except UserError as exc:
        _fail(str(exc))
        return
    for path in files:
        out.print(str(path), markup=False, highlight=False, soft_wrap=True)
    _print_skipped(Path(directory) / "plots")


@app.command()
def render(
    directory: Path = typer.Argument(..., help="A run folder written by `tdlab run`."),
    agent: int = typer.Option(..., "--agent", help="Index of the agent to show (a row of agents.csv)."),
    episodes: int = typer.Option(1, "--episodes", help="Greedy episodes to record, one after the other."),
    out_file: Optional[Path] = typer.Option(None, "--out", "-o", help="Video file to write: .gif or .mp4."),
    seed: int = typer.Option(0, "--seed", help="Episode i (from 0) resets with seed S + i."),
    fps: Optional[float] = typer.Option(None, "--fps", help="Frames per second (default: the env's render_fps, else 30)."),
    window: bool = typer.Option(False, "--window", help="Show the episodes live in a window instead of writing --out."),
    force: bool = typer.Option(False, "--force", help="Replace an existing --out file."),
) -> None:
    """Record (or show) agent K's greedy episodes as a GIF or MP4.

    An episode of T steps gives T + 1 frames: the frame after reset, then one
    after each step.  N episodes follow each other, Σ (T_i + 1) frames in all,
    each captioned with its episode and step.
    """
    from tdlab.agent import load_agent
    from tdlab import video

    try:
        if out_file is None and not window:
            raise UserError("--out: give a video file (.gif or .mp4), or pass --window to watch live")
        if out_file is not None and window:
            raise UserError(f"--out {out_file} and --window: choose one (a file, or a live window)")
        if episodes < 1:
            raise UserError(f"--episodes: needs at least 1 (got {episodes})")
        if out_file is not None:
            from tdlab.out_files import check_out_file

            video.video_format(out_file)
            check_out_file(out_file, tuple(video.FORMATS), "a video", force)
            video.require_encoder(out_file)  # an .mp4 without the render extra: said before the agent loads
        if fps is not None:
            video.check_fps(fps, out_file)
        trained = load_agent(directory, agent)
        video.require_render_mode(trained, "human" if window else "rgb_array")
    except UserError as exc:
        _fail(str(exc))
        return

    try:
        if window:
            recorded = video.show_episodes(trained, episodes, seed=seed, fps=fps)
        else:
            assert out_file is not None
            if fps is None:
                env = trained.make_env(render_mode=None)
                fps = float(env.metadata.get("render_fps") or 30)
                env.close()
                fps = min(fps, video.GIF_MAX_FPS) if video.video_format(out_file) == "GIF" else fps
            with video.VideoWriter(out_file, fps) as writer:
                recorded = video.record_episodes(trained, episodes, seed=seed, on_frame=writer.append)
    except KeyboardInterrupt:
        console.print("[yellow]interrupted: no video was written[/]")
        raise typer.Exit(130)
    except UserError as exc:
        _fail(str(exc))
        return

    table = Table(title=f"agent {agent} ({escape(printable(trained.label))}), greedy", header_style="bold")
    for column in ("episode", "seed", "return", "steps"):
        table.add_column(column, justify="right")
    for i, episode in enumerate(recorded):
        table.add_row(str(i), str(episode.seed), f"{episode.episode_return:g}", str(episode.steps))
    out.print(table)
    if not window:
        out.print(f"wrote {out_file} ({writer.n_frames} frames at {fps:g} fps)", soft_wrap=True, markup=False,
                  highlight=False)


@app.command()
def export(
    directory: Path = typer.Argument(..., help="A run folder written by `tdlab run`."),
    agent: int = typer.Option(..., "--agent", help="Index of the agent to export (a row of agents.csv)."),
    out_file: Path = typer.Option(..., "--out", "-o", help="Policy file to write (.json)."),
    force: bool = typer.Option(False, "--force", help="Replace an existing --out file."),
) -> None:
    """Write agent K's greedy policy as a self-contained JSON file.

    The file is read by tdlab/runtime.py, one module that needs only the Python
    standard library (3.8 or newer): copy both onto the target computer and call
    Policy.load(FILE).act(observation).
    """
    from tdlab import runtime
    from tdlab.export import export_policy

    try:
        policy = export_policy(directory, agent, out_file, force=force)
    except UserError as exc:
        _fail(str(exc))
        return

    if policy.tabular:
        grid = f" ({' × '.join(str(n) for n in policy.bins)} bins)" if policy.kind == "bins" else ""
        size = f"tabular, {policy.n_states:,} states{grid}"
    else:
        size = f"linear, {policy.n_features:,} {policy.feature_summary}"
    label = f" ({printable(policy.label)})" if policy.label else ""
    out.print(f"wrote {out_file}: agent {policy.agent}{label} of {printable(policy.study)} on {policy.env_id}", soft_wrap=True,
              markup=False, highlight=False)
    out.print(f"  {size} × {policy.n_actions} actions: {', '.join(policy.action_names)}", soft_wrap=True,
              markup=False, highlight=False)
    out.print(f"  observation: {', '.join(policy.observation_names)}", soft_wrap=True, markup=False, highlight=False)
    out.print(f"  read it with {Path(runtime.__file__)} (standard library only): "
              "Policy.load(FILE).act(observation)", soft_wrap=True, markup=False, highlight=False)


@app.command(context_settings={"allow_extra_args": True, "ignore_unknown_options": True},
             add_help_option=False)
def drive(ctx: typer.Context) -> None:
    """Drive a robot with an exported policy (--robot sim, serial:PORT[@BAUD] or i2c:BUS[:ADDRESS]).

    The same loop as `python runtime.py drive` on the robot (tdlab/device,
    standard library only); `tdlab drive --help` lists every option and exit
    status.  Guide: docs/robot-hardware.md.
    """
    from tdlab.emulator.drive import main as drive_main

    raise typer.Exit(drive_main(list(ctx.args), prog="tdlab drive"))


@app.command("emulate-robot")
def emulate_robot(
    map_file: Optional[Path] = typer.Option(None, "--map", help="An arena map file (default: the thesis arena)."),
    start: Optional[str] = typer.Option(None, "--start", help="Start pose X,Y,HEADING (default: the map's start)."),
    faults: List[str] = typer.Option([], "--fault",
                                     help="silent-after:N, corrupt:P or sensor-stuck:N; repeatable."),
    log_file: Optional[Path] = typer.Option(None, "--log", help="Write every event as a JSON line to this new file."),
    rays: str = typer.Option("-90,-45,0,45,90", "--rays",
                             help="Ray angles in degrees, comma-separated, right to left (default: the thesis "
                                  "robot's five sensors, as the firmware's default build and the drive's default "
                                  "configuration have them)."),
    units_per_metre: float = typer.Option(100.0, "--units-per-metre", help="Arena px per metre (rays are sent in mm)."),
    watchdog_ms: int = typer.Option(500, "--watchdog-ms", help="Stop the servos after this long without a command."),
    seed: int = typer.Option(0, "--seed", help="Seed of the corrupt:P fault's random bit flips."),
) -> None:
    """Emulate the robot's firmware on a pseudo-terminal, backed by the simulated arena.

    Prints the terminal's device path as its first line, then serves the
    framed serial protocol until SIGINT/SIGTERM (drive it with
    `tdlab drive POLICY.json --robot serial:PATH`).
    """
    from tdlab.emulator.robot import EmulatedRobot
    from tdlab.emulator.serve import EventLog, parse_faults, parse_start, serve

    try:
        fault_settings = parse_faults(faults)
        if map_file is not None and not map_file.is_file():
            raise UserError(f"--map {map_file}: no map file there")
        pose = parse_start(start) if start is not None else None
        try:
            angles = [float(a) for a in rays.split(",")]
        except ValueError:
            raise UserError(f"--rays {rays}: needs angles in degrees separated by commas, e.g. -60,0,60") from None
        if not 0 < units_per_metre < float("inf"):
            raise UserError(f"--units-per-metre: must be > 0 (got {units_per_metre})")
        if not 1 <= watchdog_ms <= 60000:
            raise UserError(f"--watchdog-ms: must be between 1 and 60000 (got {watchdog_ms})")
        robot = EmulatedRobot(map_file=None if map_file is None else str(map_file), rays=angles, start=pose,
                              units_per_metre=units_per_metre, watchdog_ms=watchdog_ms,
                              stuck_after=fault_settings.get("sensor-stuck"))
        if pose is not None and robot.contact:
            raise UserError(f"--start {start}: the car there touches a wall or leaves the arena")
        log = EventLog(None if log_file is None else str(log_file))
    except UserError as exc:
        _fail(str(exc))
        return
    robot.on_event = log
    try:
        serve(robot, fault_settings, log, seed=seed)
    finally:
        log.close()


@app.command()
def report(
    runs: List[Path] = typer.Argument(..., metavar="RUN", help="One or more run folders written by `tdlab run`, "
                                      "or one tuning folder written by `tdlab tune`."),
    out_file: Path = typer.Option(..., "--out", "-o", help="HTML file to write (one self-contained page)."),
    curves: List[str] = typer.Option([], "--curve", help="A configuration whose learning curve is overlaid: LABEL, "
                                     "RUN:LABEL or #N; repeatable (default with several runs: the best of each)."),
    title: Optional[str] = typer.Option(None, "--title", help="The page's title (default: the study's name)."),
    force: bool = typer.Option(False, "--force", help="Replace an existing --out file."),
) -> None:
    """Write one self-contained HTML report of one run, or a comparison of several.

    Summary table (sortable), every figure with its caption, the resolved study,
    provenance; with several runs first their studies side by side, one summary
    table and chosen learning curves overlaid.  Figures are embedded: the file
    needs no network, reads on a phone and prints to PDF.
    """
    from tdlab.report import report as write_report
    from tdlab.tune.folder import is_tune_folder

    try:
        tunings = [r for r in runs if is_tune_folder(r)]
        if tunings and (len(runs) > 1 or curves):
            raise UserError(f"RUN {tunings[0]}: a tuning folder's report is a page of its own: give it alone, "
                            "without --curve")
        if tunings:
            from tdlab.tune.report import write_tune_report

            written = write_tune_report(runs[0], out_file, force=force, title=title)
        else:
            written = write_report(runs, out_file, force=force, curves=curves, title=title)
    except UserError as exc:
        _fail(str(exc))
        return
    out.print(f"wrote {written} ({written.stat().st_size / 1e6:.1f} MB, {len(runs)} run{'s' if len(runs) != 1 else ''})",
              soft_wrap=True, markup=False, highlight=False)


def main() -> None:
    """Entry point of the ``tdlab`` script."""
    try:
        app()
    except UserError as exc:  # pragma: no cover - commands catch their own
        console.print(f"[bold red]error:[/] {escape(str(exc))}")
        sys.exit(EXIT_BAD_INPUT)


if __name__ == "__main__":
    main()
