"""The command line's error for a bad value: printed without a traceback, exit status 2.

Its own module so that the commands' modules (``vehiclesim.cli``,
``vehiclesim.analysis.campaign_command``) raise it without importing each other.
"""


class UsageError(Exception):
    """A bad command-line value: printed without traceback, exit status 2."""
