"""tdlab: value-based reinforcement learning studies, run as compiled populations of agents.

``tdlab.run(study, **overrides)`` runs every configuration × seed of a study and
returns :class:`~tdlab.results.results.Results`; ``tdlab.tune(study, trials=…)``
tunes its ``search`` parameters with Optuna; ``tdlab.presets()`` lists the
bundled studies; ``tdlab.report(run_dirs, out="report.html")`` writes one
self-contained HTML report of a run or a comparison of runs.

Importing tdlab is cheap: the engine, numba, pandas and matplotlib load when
first used (these names are looked up lazily, PEP 562), so ``tdlab --help``
answers at once.  Before any of them loads, numba's cache folder is chosen and
tdlab's environments are registered with Gymnasium on its first import.
"""

from tdlab._version import __version__  # noqa: E402

from tdlab import _compile_cache  # noqa: E402,F401  (numba's cache folder, set when numba is imported)

import tdlab.envs  # noqa: E402,F401  (registers tdlab's environments with Gymnasium when it is imported)
from tdlab.errors import UserError  # noqa: E402
# Eager, and light (its heavy parts load when a report is written): ``tdlab.report`` is also the name of a
# subpackage, which importing it would otherwise bind here in place of the function.
from tdlab.report import report  # noqa: E402
from tdlab.tune import tune  # noqa: E402  (the same for ``tdlab.tune``: Optuna loads when a tuning starts)

__all__ = ["run", "tune", "presets", "report", "Results", "UserError", "__version__"]



def _results_html(results) -> str:
    from tdlab.notebook.results_view import show_html

    return show_html(results)


def _results_text(results) -> str:
    from tdlab.notebook.results_view import results_text

    return results_text(results)


def _draw_figures(results, folder):
    from tdlab.plots import plot_results

    return plot_results(results, folder)


# Results draw figures and show a summary with the layers above them (tdlab.plots, tdlab.notebook): wired
# here, lazily (nothing heavy loads until a figure or a summary is asked for).
from tdlab.results import display as _display  # noqa: E402

_display.install(_results_html, _results_text, _draw_figures)

#: The public names that load heavy modules, and where each lives.
_LAZY = {
    "run": ("tdlab.api", "run"),
    "presets": ("tdlab.experiment.study", "preset_descriptions"),
    "Results": ("tdlab.results.results", "Results"),
}


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module 'tdlab' has no attribute {name!r}")
    import importlib

    module, attribute = _LAZY[name]
    value = getattr(importlib.import_module(module), attribute)
    globals()[name] = value  # looked up once
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
