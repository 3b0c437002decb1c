"""The one exception type for user mistakes (bad files, bad options, wrong models).

The command line turns a `BiomotionError` into one line on stderr and exit status 2; anything
else is a bug and keeps its traceback. A `BiomotionWarning` (an input read only in part, a
count that differs from what a header announced) is shown by the command line as one
``biomotion: warning: ...`` line and does not change the exit status. Library code names its parameters (``px_per_m``) and
lists them in ``params``, so the command line can show its own flag (``--px-per-m``) instead.
"""

__all__ = ["BiomotionError", "BiomotionWarning", "warn"]


class BiomotionError(Exception):
    """A user-facing error: the message is shown as it is, without a traceback.

    Parameters
    ----------
    message : str
    params : names of the function or dataclass parameters the message refers to
    """

    def __init__(self, message: str = "", *, params: tuple[str, ...] | list[str] = ()):
        super().__init__(message)
        self.params = tuple(params)


class BiomotionWarning(UserWarning):
    """Something the user should know that does not stop the work (e.g. a file read in part)."""


def warn(message: str) -> None:
    """Issue a `BiomotionWarning` (shown by the command line as one ``biomotion: warning:`` line)."""
    import warnings

    warnings.warn(message, BiomotionWarning, stacklevel=2)
