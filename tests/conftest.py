import os
from pathlib import Path

import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

MOCAP = Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap"


def mocap_files(pattern: str) -> list[Path]:
    return sorted(MOCAP.glob(pattern)) if MOCAP.is_dir() else []


@pytest.fixture
def mocap_dir() -> Path:
    if not MOCAP.is_dir():
        pytest.skip("../shared/data/mocap is absent")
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
