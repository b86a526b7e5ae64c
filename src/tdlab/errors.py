"""The one exception type for mistakes a user can fix.

Everything a user supplies (a study file, a ``--set`` override, a preset name,
an output folder) is checked before any work starts.  A problem is raised as
:class:`UserError` with a message that names the bad key and value; the CLI
prints that message and exits with status 2, without a traceback.
"""


class UserError(ValueError):
    """Bad input from the user: a message that names the key and the value."""


class RunFailed(RuntimeError):
    """A run that could not finish (a shard failed for good): the message names what failed and what was kept."""
