"""Small file helpers: atomic writes (temporary names, then renames), output checks.

An interrupted or failed command never leaves a file that looks finished: every output is
written to ``<name>.part-<pid><ext>`` in the same folder and renamed over ``<name>`` only once
complete. A command with several outputs (a video with its truth CSV and settings JSON)
publishes them together with `atomic_paths`: all are renamed, with SIGINT, SIGTERM and SIGHUP
held back meanwhile, or none. A write that fails (disk full, file size limit, read-only folder)
becomes one `BiomotionError` naming the output, not a traceback.
"""

from __future__ import annotations

import contextlib
import errno
import os
import signal
from pathlib import Path
from typing import IO, Iterator

from .errors import BiomotionError

__all__ = ["atomic_write", "atomic_path", "atomic_paths", "check_output_path", "check_writable",
           "is_temporary", "write_error", "read_csv_rows"]

#: errno values that mean "this output cannot be written" (rather than a bug or a bad input)
_WRITE_ERRORS = {errno.ENOSPC, errno.EFBIG, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EIO}
_HELD_SIGNALS = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}


def _tag() -> str:
    """What this process's temporary names carry: ``.part-PID``."""
    return f".part-{os.getpid()}"


def write_error(path: str | Path, exc: OSError) -> BiomotionError:
    """The one-line error for an output that could not be written (named by its final name)."""
    path = Path(str(path).replace(_tag(), ""))
    hint = {errno.ENOSPC: " (the disk is full)", errno.EDQUOT: " (the disk quota is used up)",
            errno.EFBIG: " (over the file size limit: see ulimit -f)"}.get(exc.errno, "")
    return BiomotionError(f"cannot write {path}: {exc.strerror or exc}{hint}")


def check_output_path(path: str | Path) -> Path:
    """Return ``path`` as a Path after checking that its folder exists (or creating it)."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BiomotionError(f"cannot create folder {parent}: {exc.strerror}") from None
    if path.is_dir():
        raise BiomotionError(f"{path} is a folder, not a file name")
    return path


def check_writable(path: str | Path, *, folder: bool = False) -> None:
    """Check, before any work and without writing anything, that ``path`` can be created.

    ``path`` must not be a folder (unless ``folder``) nor anything but a regular file, and its
    nearest existing ancestor must be a folder this process may write into.
    """
    path = Path(path)
    try:
        st = os.stat(path) if os.path.lexists(path) else None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise BiomotionError(f"{path}: a loop of symbolic links") from None
        st = None  # a dangling link: writing replaces it
    if st is not None:
        import stat

        if stat.S_ISDIR(st.st_mode) and not folder:
            raise BiomotionError(f"{path} is a folder, not a file name")
        if not stat.S_ISDIR(st.st_mode) and (folder or not stat.S_ISREG(st.st_mode)):
            raise BiomotionError(f"{path} exists and is not a {'folder' if folder else 'regular file'}")
    parent = path.parent if str(path.parent) else Path(".")
    while not parent.exists():
        if parent.is_symlink() or parent == parent.parent:
            break
        parent = parent.parent
    if parent.exists() and not parent.is_dir():
        raise BiomotionError(f"cannot write {path}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise BiomotionError(f"cannot write {path}: permission denied (folder {parent})")


def is_temporary(path: Path) -> bool:
    """True for a temporary name of this process (written in place, renamed by its owner)."""
    return _tag() in path.name


def _temporary(path: Path, suffix_keep: bool) -> Path:
    return path.with_name(f"{path.stem}{_tag()}{path.suffix}" if suffix_keep else f"{path.name}{_tag()}")


@contextlib.contextmanager
def atomic_paths(*paths: str | Path, suffix_keep: bool = True) -> Iterator[list[Path]]:
    """Yield temporary paths for ``paths``; rename all of them on success, delete all on error.

    With ``suffix_keep`` the temporary names keep the extension (video writers pick the
    container from it): ``name.part-PID.ext``. A path that is already a temporary name of this
    process (an outer `atomic_paths` owns it) is yielded as it is. The renames run with SIGINT,
    SIGTERM and SIGHUP held, so a kill leaves all of the outputs or none.
    """
    finals = [check_output_path(p) for p in paths]
    temps = [p if is_temporary(p) else _temporary(p, suffix_keep) for p in finals]
    owned = [(t, p) for t, p in zip(temps, finals) if t != p]
    try:
        yield temps
        held = _hold_signals()
        try:
            for tmp, final in owned:
                os.replace(tmp, final)
        finally:
            _release_signals(held)
    except OSError as exc:
        _remove(t for t, _ in owned)
        if exc.errno in _WRITE_ERRORS:
            name = next((p for t, p in owned if exc.filename in (str(t), str(p))), finals[0])
            raise write_error(name, exc) from None
        raise
    except BaseException:
        _remove(t for t, _ in owned)
        raise


def _remove(paths) -> None:
    for p in paths:
        with contextlib.suppress(OSError):
            os.unlink(p)


def _hold_signals():
    try:
        return signal.pthread_sigmask(signal.SIG_BLOCK, _HELD_SIGNALS)
    except (ValueError, OSError):  # pragma: no cover - not in the main interpreter
        return None


def _release_signals(held) -> None:
    if held is not None:
        signal.pthread_sigmask(signal.SIG_SETMASK, held)


@contextlib.contextmanager
def atomic_path(path: str | Path, *, suffix_keep: bool = True) -> Iterator[Path]:
    """`atomic_paths` for one output."""
    with atomic_paths(path, suffix_keep=suffix_keep) as (tmp,):
        yield tmp


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "w") -> Iterator[IO]:
    """Open a temporary text file next to ``path``; rename it to ``path`` when the block succeeds."""
    with atomic_path(path) as tmp:
        try:
            fh = open(tmp, mode, newline="" if "b" not in mode else None,
                      **({} if "b" in mode else {"encoding": "utf-8"}))
        except OSError as exc:
            raise write_error(path, exc) from None
        with fh:
            yield fh


def read_csv_rows(path: str | Path, kind: str) -> list[list[str]]:
    """Every row of a UTF-8 CSV file (the header first); one `BiomotionError` for a file that is
    missing, a folder, unreadable, not UTF-8 or not CSV (``kind`` names the file in messages)."""
    import csv

    path = Path(path)
    if not path.exists():
        raise BiomotionError(f"cannot read {path}: no such file")
    if path.is_dir():
        raise BiomotionError(f"{path} is a folder, not a {kind} file")
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise BiomotionError(f"cannot read {path}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise BiomotionError(f"{path}: not a {kind} CSV (not UTF-8 text)") from None
    try:
        return list(csv.reader(text.splitlines()))
    except csv.Error as exc:
        raise BiomotionError(f"{path}: not a {kind} CSV ({exc})") from None
