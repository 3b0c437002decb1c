"""The ``biomotion`` command line: the parser, and the one place errors become exit statuses.

Each sub-command lives in its own module of `biomotion.pipeline.commands`, reading and writing
the plain files of docs/FORMATS.md. A user mistake (missing file, bad format, bad option) ends
with one ``biomotion: error: ...`` line on stderr and exit status 2; outputs are written
atomically, so a failed command leaves no file behind. Library errors name parameters
(``px_per_m``); here they are shown with the command's own flag (``--px-per-m``).

Before any work, every output is checked: it must not be (or resolve to) an input or another
output, and its folder must be writable. SIGTERM and SIGHUP stop a command as Ctrl-C does
(exit status 128 + the signal's number), so their temporary files are removed too.
"""

from __future__ import annotations

import argparse
import errno
import os
import re
import signal
import sys
import warnings

from .. import __version__
from ..errors import BiomotionError, BiomotionWarning
from .commands import COMMANDS

__all__ = ["main", "build_parser"]

_python_showwarning = warnings.showwarning

#: Library parameter names whose flag is not simply the name with dashes.
_FLAG_ALIASES = {"radius_m": "--radius", "glow_px": "--glow", "n_frames": "--frames", "synth_options": "--synth"}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="biomotion",
        description="Detect and label the body parts of a point-light walker "
                    "(Song, Goncalves, Di Bernardo & Perona, ICCV 1999).")
    parser.add_argument("--version", action="version", version=f"biomotion {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for mod in COMMANDS:
        p = mod.add_parser(sub)
        p.set_defaults(func=mod.main, _flags=_flags_of(p))
    return parser


def _flags_of(p: argparse.ArgumentParser) -> dict:
    flags = {}
    for action in p._actions:
        longs = [o for o in action.option_strings if o.startswith("--")]
        if longs:
            flags[action.dest] = longs[0]
    return flags


def _with_flags(exc: BiomotionError, flags: dict) -> str:
    """The error message with each parameter it names written as the command's flag."""
    msg = str(exc)
    for name in getattr(exc, "params", ()):
        flag = flags.get(name) or _FLAG_ALIASES.get(name)
        if flag:
            msg = re.sub(rf"(?<![\w-]){re.escape(name)}(?!\w)", flag, msg)
    return msg


#: Options naming files a command reads, and files it writes (folders of run/batch excluded).
_INPUT_DESTS = ("video", "candidates", "truth", "labels", "model", "models", "motion", "asf", "mapping")
_OUTPUT_DESTS = ("out", "truth_out", "json", "plot", "frames_out")
_FOLDER_OUTPUTS = ("run", "batch", "experiment")


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse an output that is (or resolves to, through links) an input or another output, or
    that cannot be written."""
    from pathlib import Path

    from ..fileio import check_writable

    inputs = {}
    for dest in _INPUT_DESTS:
        values = getattr(args, dest, None)
        for v in values if isinstance(values, list) else [values]:
            if isinstance(v, str) and os.path.islink(v) and not os.path.exists(v):
                try:
                    os.stat(v)
                except OSError as exc:
                    what = "a loop of symbolic links" if exc.errno == errno.ELOOP else "a broken symbolic link"
                    raise BiomotionError(f"cannot read {v}: {what}") from None
            if isinstance(v, str) and Path(v).is_file():
                inputs[Path(v).resolve()] = args._flags.get(dest, dest)
    outputs = []
    for dest in _OUTPUT_DESTS:
        v = getattr(args, dest, None)
        if isinstance(v, str) and not (dest == "out" and args.command in _FOLDER_OUTPUTS):
            outputs.append((Path(v), args._flags.get(dest, dest)))
    if args.command == "synth" and outputs:
        from ..render.synth import output_paths

        _, truth, meta = output_paths(args.out)
        outputs += [(truth, "--out (its truth CSV)"), (meta, "--out (its settings JSON)")]
    if args.command in _FOLDER_OUTPUTS and isinstance(getattr(args, "out", None), str):
        check_writable(args.out, folder=True)
    seen = {}
    for path, flag in outputs:
        check_writable(path)
        try:
            r = path.resolve()
        except RuntimeError:  # a loop of links (Python < 3.13)
            raise BiomotionError(f"{path}: a loop of symbolic links") from None
        if r in inputs:
            raise BiomotionError(f"{path}: {flag} would overwrite the input given as {inputs[r]}; choose another name")
        if r in seen:
            raise BiomotionError(f"{path}: {flag} and {seen[r]} name the same file")
        seen[r] = flag


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised in the main thread like Ctrl-C's KeyboardInterrupt."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


#: The signals received during `main` (a library may swallow the `Terminated` it raised, as
#: trimesh does around ``import networkx``, and fail later with an unrelated error).
_RECEIVED: list = []


#: Seconds between the raisings again of a `Terminated` that nobody is handling (`_again`).
_AGAIN_S = 0.5


def _terminate(signum, frame):
    exc = Terminated(signum)
    _RECEIVED.append(exc)
    if hasattr(signal, "setitimer"):  # POSIX: until main returns, raise it again if a library swallows it
        signal.signal(signal.SIGALRM, _again)
        signal.setitimer(signal.ITIMER_REAL, _AGAIN_S, _AGAIN_S)
    raise exc


def _again(signum, frame):
    """Raise the `Terminated` received again, unless it is being handled (the work unwinding,
    its temporary files being removed). The first one can be lost while the work goes on: a
    signal handled inside a callback whose exception Python cannot propagate (`_unraisable`),
    or a library that catches it; `synth`, killed while pyrender drew, once rendered on to the
    end of a 20,000-frame video (its kill test timed out in 2 of 36 tries on a loaded machine,
    none in 24 with this)."""
    if not _RECEIVED or _signal_inside(sys.exc_info()[1]) is not None:
        return
    raise _RECEIVED[-1]


def _install_signal_handlers() -> dict:
    """Make SIGTERM and SIGHUP raise `Terminated` (in the main thread only); return the old handlers."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}
    old = {}
    for sig in (signal.SIGTERM, signal.SIGHUP):
        old[sig] = signal.signal(sig, _terminate)
    if hasattr(signal, "setitimer"):
        old[signal.SIGALRM] = signal.getsignal(signal.SIGALRM)
    return old


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """A `BiomotionWarning` as one line; anything else as Python shows it."""
    if issubclass(category, BiomotionWarning):
        print(f"biomotion: warning: {message}", file=sys.stderr, flush=True)
    else:
        _python_showwarning(message, category, filename, lineno, file, line)


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    _RECEIVED.clear()
    old = _install_signal_handlers()
    old_hook = sys.unraisablehook
    sys.unraisablehook = _unraisable
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", BiomotionWarning)
            warnings.showwarning = _show_warning
            parser = build_parser()
            args = parser.parse_args(argv)
            return _run(args)
    except KeyboardInterrupt as exc:
        return _stopped(exc)
    except Exception as exc:  # a signal that arrived inside a library (numba) comes out wrapped
        cause = _signal_inside(exc) or (_RECEIVED[-1] if _RECEIVED else None)
        if cause is None:
            raise
        return _stopped(cause)
    finally:
        if old and hasattr(signal, "setitimer"):
            signal.setitimer(signal.ITIMER_REAL, 0)
        sys.unraisablehook = old_hook
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _unraisable(unraisable) -> None:
    """A `Terminated` raised where Python cannot propagate it (inside a C callback, such as
    llvmlite's object cache while numba compiles) is not printed as "Exception ignored"; any
    other unraisable exception is shown as usual."""
    if isinstance(unraisable.exc_value, Terminated):
        return
    sys.__unraisablehook__(unraisable)


def _stopped(exc: KeyboardInterrupt) -> int:
    """The one line and the exit status of a command stopped by a signal (Ctrl-C: 130)."""
    if isinstance(exc, Terminated):
        print(f"biomotion: terminated by {signal.Signals(exc.signum).name}", file=sys.stderr)
        return 128 + exc.signum
    print("biomotion: interrupted", file=sys.stderr)
    return 130


def _signal_inside(exc: BaseException) -> KeyboardInterrupt | None:
    """The `Terminated` or KeyboardInterrupt an exception was raised while handling, if any."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def _run(args: argparse.Namespace) -> int:
    """The command, with user mistakes and failed writes turned into one line and status 2."""
    try:
        _check_outputs(args)
        return int(args.func(args) or 0)
    except BiomotionError as exc:
        print(f"biomotion: error: {_with_flags(exc, args._flags)}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        return 1
    except OSError as exc:  # an output that could not be written, or a file that vanished
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"biomotion: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2


def console_main() -> None:
    """The ``biomotion`` program: `main`, then exit with its status.

    A command stopped by a signal exits at once (`os._exit`, after flushing stdout and
    stderr) instead of through the interpreter's shutdown: its outputs were already removed as
    the signal unwound the work, and a library thread still running at shutdown (OpenCV's or
    numba's) can abort the process from a C++ destructor ("terminate called without an active
    exception": status −6 instead of 128 + signal; seen once in the kill test of ``detect``).
    """
    code = main()
    if _RECEIVED:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    console_main()
