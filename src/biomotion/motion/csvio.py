"""Motion CSV (docs/FORMATS.md): ``frame,time,part,x,y,z``, metres, Y up, time in seconds.

One row per part per frame where the part is present; a part absent in a frame has no row. The
frame rate follows from the times. Floats are written with Python's shortest round-trip repr, so
write → read returns the same numbers exactly.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ..body import PART_INDEX, PARTS
from ..errors import BiomotionError
from ..fileio import atomic_write, read_csv_rows
from .core import Motion

__all__ = ["read_motion_csv", "write_motion_csv", "MOTION_COLUMNS"]

MOTION_COLUMNS = ("frame", "time", "part", "x", "y", "z")


def write_motion_csv(motion: Motion, path: str | Path) -> None:
    """Write ``motion`` as a motion CSV (atomically: a temporary name, then renamed)."""
    idx = [PART_INDEX[p] for p in motion.parts]
    with atomic_write(path) as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(MOTION_COLUMNS)
        for f in range(motion.n_frames):
            t = repr(f / motion.fps)
            for p_i, part in zip(range(len(idx)), motion.parts):
                x, y, z = motion.positions[f, p_i]
                if np.isnan(x):
                    continue
                w.writerow((f, t, part, repr(float(x)), repr(float(y)), repr(float(z))))


def read_motion_csv(path: str | Path) -> Motion:
    """Read a motion CSV into a `Motion` over the 16 parts (absent rows are NaN)."""
    path = Path(path)
    rows = read_csv_rows(path, "motion")
    if not rows:
        raise BiomotionError(f"{path}: empty file")
    if tuple(h.strip() for h in rows[0]) != MOTION_COLUMNS:
        raise BiomotionError(f"{path}: not a motion CSV (expected columns {','.join(MOTION_COLUMNS)})")
    frames, times, parts, xyz = [], [], [], []
    for line_no, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        try:
            f, t, part, x, y, z = row
            frames.append(int(f))
            times.append(float(t))
            xyz.append((float(x), float(y), float(z)))
        except ValueError:
            raise BiomotionError(f"{path}:{line_no}: malformed row {','.join(row)[:80]!r}") from None
        if part not in PART_INDEX:
            raise BiomotionError(f"{path}:{line_no}: unknown part {part[:40]!r}")
        if not (np.isfinite(xyz[-1]).all() and np.isfinite(times[-1])):
            raise BiomotionError(f"{path}:{line_no}: NaN or infinite value")
        parts.append(PART_INDEX[part])
    if not frames:
        raise BiomotionError(f"{path}: no data rows")
    frames_a, times_a = np.array(frames), np.array(times)
    if frames_a.min() < 0:
        raise BiomotionError(f"{path}: negative frame number")
    from ..limits import check_limit

    n = int(frames_a.max()) + 1  # a motion is sampled regularly: a frame without rows is a gap
    check_limit(n, "frames", what=f"{path}: frame numbers up to")
    key = frames_a * len(PARTS) + np.array(parts)
    uniq_k, counts = np.unique(key, return_counts=True)
    if (counts > 1).any():
        k = int(uniq_k[np.argmax(counts > 1)])
        line = int(np.flatnonzero(key == k)[1]) + 2
        raise BiomotionError(f"{path}:{line}: frame {k // len(PARTS)} part {PARTS[k % len(PARTS)]} appears twice")
    pos = np.full((n, len(PARTS), 3), np.nan)
    pos[frames_a, np.array(parts)] = np.array(xyz)
    uniq_f, first = np.unique(frames_a, return_index=True)
    if len(uniq_f) < 2:
        raise BiomotionError(f"{path}: need at least two frames to know the frame rate")
    dt = np.diff(times_a[first]) / np.diff(uniq_f)
    if not (dt > 0).all():
        raise BiomotionError(f"{path}: times do not increase with frames")
    fps = float(np.median(1.0 / dt))
    fps = float(np.format_float_positional(fps, precision=9, unique=False, fractional=False)) if fps else fps
    if abs(fps - round(fps)) < 1e-6:
        fps = float(round(fps))
    return Motion(pos, fps, PARTS, source=str(path), meta={"format": "csv"})
