import os
from pathlib import Path

import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

#: The small redistributable CMU sample shipped with the repository (tests/data/README.md).
SAMPLE = Path(__file__).parent / "data"

#: The larger motion-capture set (CMU, Bandai-Namco): $BIOMOTION_MOCAP, or the project's shared
#: folder beside the repository; None when neither exists (the real-data tests then skip).
NO_MOCAP = "no motion-capture folder: set BIOMOTION_MOCAP=DIR (a folder holding cmu/ and bandai-namco-1/)"


def _mocap() -> Path | None:
    from biomotion.label.default import find_mocap

    return find_mocap()


MOCAP = _mocap()


def mocap_files(pattern: str) -> list[Path]:
    return sorted(MOCAP.glob(pattern)) if MOCAP is not None else []


@pytest.fixture
def mocap_dir() -> Path:
    if MOCAP is None:
        pytest.skip(NO_MOCAP)
    return MOCAP


def run_cli(*args: str):
    """Run the biomotion CLI in-process; return (exit code, stdout, stderr)."""
    import contextlib
    import io

    from biomotion.pipeline.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in args])
        except SystemExit as exc:  # argparse errors
            code = exc.code
    return code, out.getvalue(), err.getvalue()
