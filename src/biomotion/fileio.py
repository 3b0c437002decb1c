"""Small file helpers: atomic writes (temporary name, then rename) and output paths.

An interrupted run never leaves a file that looks finished: every output is written to
``<name>.part-<pid>`` in the same folder and renamed over ``<name>`` only once complete.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import IO, Iterator

from .errors import BiomotionError

__all__ = ["atomic_write", "atomic_path", "check_output_path"]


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


@contextlib.contextmanager
def atomic_path(path: str | Path, *, suffix_keep: bool = True) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it to ``path`` on success, delete on error.

    With ``suffix_keep`` the temporary name keeps the extension (video writers pick the container
    from it): ``name.part-PID.ext``.
    """
    path = check_output_path(path)
    tmp = path.with_name(f"{path.stem}.part-{os.getpid()}{path.suffix}" if suffix_keep
                         else f"{path.name}.part-{os.getpid()}")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "w") -> Iterator[IO]:
    """Open a temporary text file next to ``path``; rename it to ``path`` when the block succeeds."""
    with atomic_path(path) as tmp:
        try:
            fh = open(tmp, mode, newline="" if "b" not in mode else None,
                      **({} if "b" in mode else {"encoding": "utf-8"}))
        except OSError as exc:
            raise BiomotionError(f"cannot write {path}: {exc.strerror}") from None
        with fh:
            yield fh
