"""The recorded-log error and warning classes, in a module of their own so that the command line
can catch them without importing the log readers (irsfusion.logs imports pandas and numba: about
0.4 s of every command's start, a report's included; issue 26). irsfusion.logs re-exports both:
``irsfusion.logs.LogError is irsfusion.logerrors.LogError``."""

__all__ = ["LogError", "LogWarning"]


class LogError(ValueError):
    """A recorded log is unreadable or implausible; the message names file, line and column."""


class LogWarning(UserWarning):
    """Something was dropped from a log (duplicates); the data are still usable."""
