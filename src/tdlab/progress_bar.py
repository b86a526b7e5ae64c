"""A run's progress bar: episodes done of the total, the seconds of simulation, agent-steps per second.

In a terminal it is rich's live bar (``tdlab run`` shows it on stderr).  In
Jupyter it is one output of the running cell, replaced in place as the run
goes (IPython's display handle, the way Jupyter updates an output: it needs
no ipywidgets, shows in JupyterLab, Notebook and VS Code alike, and the saved
notebook holds the bar's final state, not one line per update).

>>> with RunProgress(prepared.total_episodes, clock) as bar:
...     results = execute(prepared, bar.progress, status=bar.status, clock=clock)
...     bar.finish(results.run["simulation_seconds"], results.run["agent_steps_per_second"])
"""

from __future__ import annotations

import io
import threading
import time

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

#: Jupyter: the shortest time between two updates of the bar's output (the last state is always shown).
JUPYTER_REFRESH_SECONDS = 0.25
#: Jupyter: the bar's width in characters.
JUPYTER_WIDTH = 100
#: Jupyter: how the bar's HTML is wrapped (the monospace block rich itself uses for a notebook).
_HTML_BLOCK = ('<pre style="white-space:pre;overflow-x:auto;line-height:normal;'
               "font-family:Menlo,'DejaVu Sans Mono',consolas,'Courier New',monospace\">{code}</pre>")


def in_jupyter() -> bool:
    """Whether this process is a Jupyter kernel (rich's test: IPython's ZMQ shell)."""
    return Console().is_jupyter


def _columns() -> list:
    return [TextColumn("[progress.description]{task.description}"), BarColumn(), MofNCompleteColumn(),
            TextColumn("episodes"), TextColumn("{task.fields[seconds]}"), TextColumn("{task.fields[rate]}")]


class RunProgress:
    """The bar of one run, used as a context manager; :meth:`progress` and :meth:`status` are the run's callbacks.

    ``clock`` is the run's :class:`~tdlab.executors.clock.SimulationClock`
    (the bar shows its seconds, which become ``run.json``'s).  ``console``:
    where the terminal bar goes (default: rich's, on stdout).  ``jupyter``:
    show the bar as a notebook output (default: when running in Jupyter).
    """

    def __init__(self, total: int, clock, console: Console | None = None, jupyter: bool | None = None):
        self.jupyter = in_jupyter() if jupyter is None else jupyter
        self._clock = clock
        self._steps = 0
        self._lock = threading.Lock()  # the Ray executor reports from its own thread
        self._handle = None
        self._shown_at = -float("inf")
        if self.jupyter:  # drawn on demand into text and HTML, never as a live terminal display
            self._render = Console(file=io.StringIO(), record=True, width=JUPYTER_WIDTH, force_jupyter=False,
                                   force_terminal=True, color_system="truecolor")
            self._bar = Progress(*_columns(), console=self._render, auto_refresh=False)
        else:
            self._bar = Progress(*_columns(), console=console, transient=False)
        self._task = self._bar.add_task("training", total=total, seconds="", rate="")

    # ---------------------------------------------------------------- the run's callbacks
    def progress(self, done: int, new_steps: int) -> None:
        """``done`` more episodes finished, with ``new_steps`` agent-steps simulated by this process.

        A resume's restored episodes come with no steps; the rate is this
        process's steps over the clock that leaves out compiling (and Ray's
        start-up): run.json's two figures.
        """
        with self._lock:
            self._steps += new_steps
            seconds = self._clock.seconds()
            self._figures(seconds, self._steps / seconds if seconds > 0 else 0.0, advance=done)
        self._show()

    def status(self, text: str) -> None:
        """What the run is doing besides training (resumed agents, Ray's shards), after the word "training"."""
        self.describe(f"training ({text})")

    def describe(self, text: str) -> None:
        """Replace the words before the bar (``training``, ``writing the run folder``…)."""
        with self._lock:
            self._bar.update(self._task, description=text)
        self._show()

    def extend(self, episodes: int) -> None:
        """``episodes`` more to run (a tuning adds each batch's as it starts)."""
        with self._lock:
            task = self._bar.tasks[0]
            self._bar.update(self._task, total=(task.total or 0) + episodes)
        self._show()

    def finish(self, seconds: float, rate: float) -> None:
        """The bar's last figures: the finished run's (run.json's simulation seconds and agent-steps per second)."""
        with self._lock:
            self._figures(seconds, rate)
        self._show(now=True)

    def _figures(self, seconds: float, rate: float, advance: int = 0) -> None:
        self._bar.update(self._task, advance=advance, seconds=f"{seconds:.1f} s of simulation",
                         rate=f"{rate:,.0f} agent-steps/s")

    # ---------------------------------------------------------------- showing it
    def __enter__(self) -> "RunProgress":
        if self.jupyter:
            from IPython.display import display

            self._handle = display(self._bundle(), raw=True, display_id=True)
            self._shown_at = time.monotonic()
        else:
            self._bar.start()
        return self

    def __exit__(self, *exc_info) -> None:
        if self.jupyter:
            self._show(now=True)
        else:
            self._bar.stop()

    def _show(self, now: bool = False) -> None:
        """Jupyter: replace the cell's bar output, at most every :data:`JUPYTER_REFRESH_SECONDS` unless ``now``."""
        if self._handle is None:
            return  # a terminal bar refreshes itself
        with self._lock:
            moment = time.monotonic()
            if not now and moment - self._shown_at < JUPYTER_REFRESH_SECONDS:
                return
            self._shown_at = moment
            bundle = self._bundle()
        self._handle.update(bundle, raw=True)

    def _bundle(self) -> dict[str, str]:
        """The bar as a notebook output: plain text and HTML of the same drawing."""
        self._render.print(self._bar.get_renderable())
        text = self._render.export_text(clear=False).rstrip("\n")
        return {"text/plain": text, "text/html": self._render.export_html(inline_styles=True, code_format=_HTML_BLOCK)}
