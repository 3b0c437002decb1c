"""The one exception type for user mistakes (bad files, bad options, wrong models).

The command line turns a `BiomotionError` into one line on stderr and exit status 2; anything
else is a bug and keeps its traceback. Library code names its parameters (``px_per_m``) and
lists them in ``params``, so the command line can show its own flag (``--px-per-m``) instead.
"""

__all__ = ["BiomotionError"]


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
