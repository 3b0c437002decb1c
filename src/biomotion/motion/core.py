"""The `Motion` container: 3-D trajectories of the 16 parts, and resampling in time.

Positions are metres, Y up (docs/FORMATS.md, "Conventions"). A part that a source lacks, or that is absent in a
frame, is NaN. Resampling to another frame rate interpolates each coordinate linearly in time
(a part absent at either neighbouring sample stays absent).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ..body import PARTS
from ..errors import BiomotionError

__all__ = ["Motion", "resample", "resample_transforms", "kinematic_reader"]


@dataclass
class Motion:
    """3-D marker trajectories.

    Attributes
    ----------
    positions : ndarray, shape (T, N, 3), float64
        Metres, Y up; NaN where a part is absent.
    fps : float
        Frames per second.
    parts : tuple of str, length N
        Part names (normally `biomotion.body.PARTS`).
    source : str
        Where the motion came from (a style name and seed, or a file path).
    meta : dict
        Anything else worth recording (stature, missing parts, original rate, ...).
    """

    positions: np.ndarray
    fps: float
    parts: tuple[str, ...] = PARTS
    source: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.positions = np.asarray(self.positions, dtype=np.float64)
        if self.positions.ndim != 3 or self.positions.shape[2] != 3:
            raise BiomotionError(f"motion positions must be (T, N, 3), got {self.positions.shape}")
        if self.positions.shape[1] != len(self.parts):
            raise BiomotionError("motion has a different number of parts than names")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise BiomotionError(f"frame rate must be positive, got {self.fps}")
        if np.isinf(self.positions).any():
            raise BiomotionError(f"{self.source or 'motion'}: infinite coordinates")

    @property
    def n_frames(self) -> int:
        return self.positions.shape[0]

    @property
    def times(self) -> np.ndarray:
        """Time of each frame in seconds, shape (T,)."""
        return np.arange(self.n_frames) / self.fps

    def missing_parts(self) -> list[str]:
        """Parts absent in every frame."""
        absent = np.isnan(self.positions).any(axis=2).all(axis=0)
        return [p for p, a in zip(self.parts, absent) if a]

    def part(self, name: str) -> np.ndarray:
        """Trajectory of one part, shape (T, 3)."""
        return self.positions[:, self.parts.index(name)]

    def stature(self) -> float:
        """Median over frames of the head's height above the lowest foot/ankle marker (metres)."""
        feet = [self.parts.index(p) for p in ("left_ankle", "right_ankle", "left_foot", "right_foot")
                if p in self.parts]
        head = self.parts.index("head")
        low = np.nanmin(self.positions[:, feet, 1], axis=1)
        return float(np.nanmedian(self.positions[:, head, 1] - low))

    def slice(self, start: int = 0, stop: int | None = None) -> "Motion":
        return Motion(self.positions[start:stop].copy(), self.fps, self.parts, self.source, dict(self.meta))


def _resampled_count(duration: float, fps: float) -> int:
    """Frames of a motion of ``duration`` seconds at ``fps``, checked against the frame limit."""
    from ..limits import check_limit

    n = float(np.floor(duration * fps + 1e-9)) + 1
    check_limit(n, "frames", what=f"resampled to {fps:g} Hz, the motion would have", param="fps")
    return int(n)


def resample(motion: Motion, fps: float) -> Motion:
    """Resample ``motion`` to ``fps`` frames per second by linear interpolation in time.

    The new frames are at times k / fps for k = 0 .. floor(duration * fps), duration being the
    time of the last original frame.
    """
    if not (np.isfinite(fps) and fps > 0):
        raise BiomotionError(f"frame rate must be positive, got {fps}")
    if abs(fps - motion.fps) < 1e-9:
        return motion
    t_old = motion.times
    n_new = _resampled_count(t_old[-1], fps)
    t_new = np.arange(n_new) / fps
    # Position of each new time between old samples.
    u = t_new * motion.fps
    i0 = np.clip(np.floor(u).astype(int), 0, motion.n_frames - 1)
    i1 = np.clip(i0 + 1, 0, motion.n_frames - 1)
    w = (u - i0)[:, None, None]
    p0, p1 = motion.positions[i0], motion.positions[i1]
    # Where w == 0 take p0 exactly (so a NaN in p1 does not spread to exact samples).
    out = np.where(w == 0, p0, (1 - w) * p0 + w * p1)
    meta = dict(motion.meta, source_fps=motion.meta.get("source_fps", motion.fps))
    return Motion(out, float(fps), motion.parts, motion.source, meta)


def resample_transforms(rot: Rotation, trans: np.ndarray, src_fps: float, fps: float
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Resample local joint transforms in time, for rigid skeletons.

    Rotations are interpolated by slerp, translations linearly, so forward kinematics on the
    result keeps every bone's length exactly (linear interpolation of *positions* would not).

    Parameters
    ----------
    rot : Rotation of shape (F·J,), frame-major;  trans : ndarray (F, J, 3)
    src_fps, fps : source and output frame rates (Hz)

    Returns
    -------
    rot : ndarray (F', J, 3, 3);  trans : ndarray (F', J, 3)
    """
    F, J = trans.shape[:2]
    if not (np.isfinite(fps) and fps > 0):
        raise BiomotionError(f"frame rate must be positive, got {fps}")
    if abs(fps - src_fps) < 1e-9 or F < 2:
        return rot.as_matrix().reshape(F, J, 3, 3), trans
    t_old = np.arange(F) / src_fps
    n_new = _resampled_count(t_old[-1], fps)
    t_new = np.minimum(np.arange(n_new) / fps, t_old[-1])
    quats = rot.as_quat().reshape(F, J, 4)
    out_r = np.empty((n_new, J, 3, 3))
    for j in range(J):
        out_r[:, j] = Slerp(t_old, Rotation.from_quat(quats[:, j]))(t_new).as_matrix()
    u = t_new * src_fps
    i0 = np.clip(np.floor(u).astype(int), 0, F - 1)
    i1 = np.clip(i0 + 1, 0, F - 1)
    w = (u - i0)[:, None, None]
    out_t = (1 - w) * trans[i0] + w * trans[i1]
    return out_r, out_t


def kinematic_reader(read):
    """Wrap a skeleton reader (BVH, ASF/AMC): numbers so large that forward kinematics
    overflows give one `BiomotionError` instead of numpy warnings and infinite positions."""
    import functools

    @functools.wraps(read)
    def wrapper(*args, **kwargs) -> Motion:
        with np.errstate(over="ignore", invalid="ignore"):
            m = read(*args, **kwargs)
        present = [i for i, p in enumerate(m.parts) if p not in m.meta.get("lacking_parts", ())]
        if not np.isfinite(m.positions[:, present]).all():
            raise BiomotionError(f"{m.source}: values too large: the joint positions overflow")
        return m

    return wrapper
