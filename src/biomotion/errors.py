"""The one exception type for user mistakes (bad files, bad options, wrong models).

The command line turns a `BiomotionError` into one line on stderr and exit status 2; anything
else is a bug and keeps its traceback.
"""

__all__ = ["BiomotionError"]


class BiomotionError(Exception):
    """A user-facing error: the message is shown as it is, without a traceback."""
