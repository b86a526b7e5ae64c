"""The one exception type for mistakes a user can fix.

Everything a user supplies (a study file, a ``--set`` override, a preset name,
an output folder) is checked before any work starts.  A problem is raised as
:class:`UserError` with a message that names the bad key and value; the CLI
prints that message and exits with status 2, without a traceback.
"""


class UserError(ValueError):
    """Bad input from the user: a message that names the key and the value.

    The message is kept as the user will read it, wherever it is shown (the
    CLI, a notebook, a log): one line of at most ``MAX_MESSAGE`` (300)
    characters, cut in the middle if longer, with control characters escaped
    (:func:`tdlab.excerpt.shorten_message`), since it may quote user text.
    """

    def __init__(self, message: object = "") -> None:
        from tdlab.excerpt import shorten_message

        super().__init__(shorten_message(str(message)))


class RunFailed(RuntimeError):
    """A run that could not finish (a shard failed for good): the message names what failed and what was kept."""


class WorkKept(RunFailed):
    """The simulation finished but its run folder could not be written; its work is kept for a resume.

    ``failure`` says what failed (one line), ``kept`` is the kept-work folder
    (``OUT/.tdlab-resume``; None when nothing is kept there), ``user_error``
    whether the cause was the user's (the CLI then exits 2, else 1).  The
    text of the exception is the Python API's; :meth:`describe` words the
    hint for another caller (the CLI's "same command and --resume").
    """

    def __init__(self, failure: str, kept=None, user_error: bool = False):
        self.failure, self.kept, self.user_error = failure, kept, user_error
        super().__init__(self.describe("call tdlab.run again with the same arguments and resume=True"))

    def describe(self, how_to_continue: str) -> str:
        if self.kept is None:
            return f"{self.failure}; no run folder was written and no work is kept"
        return f"{self.failure}; the simulation's work is kept in {self.kept}: {how_to_continue}"


class FiguresFailed(RunFailed):
    """The run folder's data is written, but drawing its figures failed: ``tdlab plot`` redraws them."""

    def __init__(self, folder, failure: str):
        self.folder, self.failure = folder, failure
        super().__init__(f"the run folder {folder} is written, but drawing its figures failed ({failure}); "
                         f"draw them with `tdlab plot {folder}`")
