"""tdlab: value-based reinforcement learning studies, run as compiled populations of agents.

``tdlab.run(study, **overrides)`` runs every configuration × seed of a study and
returns :class:`~tdlab.results.results.Results`; ``tdlab.presets()`` lists the
bundled studies; ``tdlab.report(run_dirs, out="report.html")`` writes one
self-contained HTML report of a run or a comparison of runs.
"""

__version__ = "0.1.0"

from tdlab import _compile_cache  # noqa: E402,F401  (before any kernel is defined)

import tdlab.envs  # noqa: E402,F401  (registers tdlab's environments with Gymnasium)
from tdlab.api import run  # noqa: E402
from tdlab.errors import UserError  # noqa: E402
from tdlab.experiment.study import preset_descriptions as presets  # noqa: E402
from tdlab.report import report  # noqa: E402
from tdlab.results.results import Results  # noqa: E402

__all__ = ["run", "presets", "report", "Results", "UserError", "__version__"]
