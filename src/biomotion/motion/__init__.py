"""3-D motion: the `Motion` container, synthetic gaits, and readers for BVH, ASF/AMC, C3D, CSV.

`load_motion` is the one entry point the command line uses: a style name gives a synthetic gait,
a path gives a file read by its extension; both are resampled to the requested frame rate.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import BiomotionError
from .asfamc import read_asf_amc
from .bvh import read_bvh
from .c3dio import read_c3d
from .core import Motion, resample
from .normalise import check_stature, derive_parts, facing_azimuth, infer_unit
from .csvio import read_motion_csv, write_motion_csv
from .synthetic import STYLES, synthesize

__all__ = ["Motion", "resample", "synthesize", "STYLES", "read_bvh", "read_asf_amc", "read_c3d",
           "read_motion_csv", "write_motion_csv", "load_motion", "facing_azimuth", "infer_unit"]


def _find_asf(amc: Path) -> Path:
    subject = amc.stem.split("_")[0]
    for cand in (amc.with_suffix(".asf"), amc.with_name(subject + ".asf")):
        if cand.is_file():
            return cand
    raise BiomotionError(f"{amc}: no skeleton file found (looked for {amc.with_suffix('.asf').name} "
                         f"and {subject}.asf beside it); pass --asf")


def load_motion(source: str, *, seed: int = 0, n_frames: int | None = None, fps: float | None = None,
                scale: float | None = None, asf: str | None = None, mapping: str | None = None,
                amc_fps: float = 120.0) -> Motion:
    """Load a motion from a style name or a file, resampled to ``fps`` and cut to ``n_frames``.

    Parameters
    ----------
    source : str
        A synthetic style (``walk``, ``walk-turns``, ``happy-walk``, ``dance``) or a path to a
        ``.bvh``, ``.amc`` (with its ``.asf``), ``.c3d`` (with ``mapping``) or motion ``.csv`` file.
    seed : int
        Seed of a synthetic gait.
    n_frames : int, optional
        Frames to keep (synthetic default 300; files: all).
    fps : float, optional
        Output frame rate; default: the source's own (synthetic: 60 Hz).
    scale : float, optional
        Metres per file unit, overriding the format's default.
    asf, mapping : str, optional
        Skeleton for an AMC file; marker-to-part mapping JSON for a C3D file.
    amc_fps : float
        Frame rate of an AMC file (not stored in it).

    Notes
    -----
    A file's unit is checked against the subject's stature (`biomotion.motion.normalise`):
    when the format's default gives an implausible one, the unit is inferred; with ``scale``
    the stature must be plausible. A neck the skeleton lacks is derived from the shoulders.
    ``meta["unit_note"]`` and ``meta["derived_parts"]`` say what was done.
    """
    from ..limits import FPS_RANGE, check_fps, check_limit

    if n_frames is not None and n_frames < 1:
        raise BiomotionError(f"n_frames must be at least 1, got {n_frames}", params=("n_frames",))
    if n_frames is not None:
        check_limit(n_frames, "frames", what="n_frames", param="n_frames")
    if fps is not None:
        check_fps(fps)
    if seed < 0:
        raise BiomotionError(f"seed must be >= 0, got {seed}", params=("seed",))
    if scale is not None and not (np.isfinite(scale) and scale > 0):
        raise BiomotionError(f"scale must be a positive number of metres per file unit, got {scale}",
                             params=("scale",))
    if source in STYLES:
        m = synthesize(source, seed=seed, n_frames=n_frames or 300, fps=fps or 60.0)
        return m
    path = Path(source)
    if not path.exists():
        raise BiomotionError(f"unknown motion {source!r}: not a style ({', '.join(STYLES)}) and no such file")
    if path.is_dir():
        raise BiomotionError(f"{source} is a folder, not a motion file")
    ext = path.suffix.lower()
    if ext == ".bvh":
        m = read_bvh(path, scale=scale, fps=fps)
    elif ext == ".amc":
        m = read_asf_amc(asf or _find_asf(path), path, fps=amc_fps, scale=scale, out_fps=fps)
    elif ext == ".c3d":
        if mapping is None:
            raise BiomotionError(f"{source}: a C3D file needs a marker-to-part mapping (mapping FILE.json)",
                             params=("mapping",))
        m = read_c3d(path, mapping)
    elif ext == ".csv":
        m = read_motion_csv(path)
        if scale is not None:
            m.positions *= scale
    else:
        raise BiomotionError(f"{source}: unknown motion file type {ext!r} (expected .bvh, .amc, .c3d or .csv)")
    m.meta["derived_parts"] = derive_parts(m)
    if scale is None:
        default = m.meta.get("unit_m", 1.0)  # the reader's unit (BVH, AMC, C3D); motion CSV: metres
        factor, note = infer_unit(m, default=default)
        if factor != 1.0:
            m.positions *= factor
        m.meta["unit_scale"] = default * factor
    else:
        note = f"--scale {scale:g}, " + check_stature(m)
        m.meta["unit_scale"] = scale
    m.meta["unit_note"] = note
    if fps is not None and ext in (".c3d", ".csv"):
        m = resample(m, fps)  # no skeleton: positions interpolated linearly
    if fps is None and not FPS_RANGE[0] <= m.fps <= FPS_RANGE[1]:
        raise BiomotionError(f"{source}: the file's frame rate {m.fps:g} Hz is outside [{FPS_RANGE[0]:g}, "
                             f"{FPS_RANGE[1]:g}] Hz; give one with fps", params=("fps",))
    if n_frames is not None:
        m = m.slice(0, n_frames)
    return m
