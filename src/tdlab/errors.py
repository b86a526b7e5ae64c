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
