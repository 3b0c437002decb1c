"""The orthographic camera shared by `project` and the renderer (docs/FORMATS.md, "Conventions").

The camera looks along direction d towards the subject; ``azimuth`` 0° puts it on the subject's
right side (+Z at heading 0), 90° in front (+X); ``elevation`` raises it, looking down:

    c = (cos e · sin a,  sin e,  cos e · cos a)      (unit vector from the scene to the camera)
    d = −c,   right r = normalise(d × Y),   up u = r × d.

A 3-D point P (metres) maps to pixel coordinates (x right, y down, origin at the top-left
pixel's corner)

    x = W/2 + s · (P − C)·r,      y = H/2 − s · (P − C)·u,      depth = (P − C)·d,

with s pixels per metre and C the view centre: fixed for a static camera (the centre of the
box around the pelvis's ground path, at the body's mid height, so the whole path is framed
wherever it lies in the world), or the pelvis of each frame with ``follow`` (its height fixed,
so vertical bounce stays visible).

``OrthoCamera.azimuth`` is a *world* angle. `subject_camera` turns the angle a user gives —
relative to the subject's own facing at the first frame (paper §4: 0 = right side, 90 =
front) — into the world angle a = α + φ − 90 (`biomotion.motion.normalise`).

Image velocity is v(t) = p(t) − p(t−1) in pixels per frame; frame 0 uses p(1) − p(0).

`project_turned` sees each frame t's body turned by an angle θ_t about the vertical through
its pelvis p_t (R_t that rotation): positions p_t + R_t (X_t − p_t), velocities
R_t [(X_t − X_{t−1}) − (C_t − C_{t−1})], so that turning every frame back by the subject's
change of facing gives each frame the camera's view relative to the body, and the turn adds no
velocity of its own (training views relative to every frame's facing:
`biomotion.label.run.training_truths`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from .errors import BiomotionError
from .motion.core import Motion

if TYPE_CHECKING:
    from .tracks import Truth

__all__ = ["OrthoCamera", "image_velocities", "parse_size", "project_motion", "project_turned", "subject_camera",
           "frames_leaving", "disc_coverage", "hidden_markers"]


def parse_size(text: str) -> tuple[int, int]:
    """Parse ``"WxH"`` into (width, height) in pixels."""
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise BiomotionError(f"bad size {text!r}: expected WIDTHxHEIGHT, e.g. 640x480") from None
    from .limits import check_limit, limit

    side = limit("side")
    if not (8 <= w <= side and 8 <= h <= side):
        raise BiomotionError(f"bad size {text!r}: width and height must be between 8 and {side} pixels",
                             params=("size",))
    check_limit(w * h, "pixels", what=f"size {text}: width x height =", param="size")
    return w, h


@dataclass(frozen=True)
class OrthoCamera:
    """An orthographic camera: angles in degrees, scale in pixels per metre, size in pixels."""

    azimuth: float = 0.0
    elevation: float = 0.0
    px_per_m: float = 100.0
    width: int = 640
    height: int = 480
    follow: bool = False

    def __post_init__(self) -> None:
        from .limits import PX_PER_M_RANGE

        lo, hi = PX_PER_M_RANGE
        if not (np.isfinite(self.px_per_m) and lo <= self.px_per_m <= hi):
            raise BiomotionError(f"px_per_m must be an image scale in [{lo:g}, {hi:g}] pixels per metre, "
                                 f"got {self.px_per_m}", params=("px_per_m",))
        if not (-89.0 <= self.elevation <= 89.0):
            raise BiomotionError(f"elevation must be within ±89 degrees, got {self.elevation}", params=("elevation",))
        if not np.isfinite(self.azimuth):
            raise BiomotionError("azimuth must be a number", params=("azimuth",))

    def to_dict(self) -> dict:
        return asdict(self)

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit vectors (right, up, view direction), each shape (3,) (fresh copies)."""
        return tuple(v.copy() for v in self._basis)

    @cached_property
    def _basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # computed once per camera: np.cross makes this ~0.1 ms, and renderers ask every frame
        a, e = np.deg2rad(self.azimuth), np.deg2rad(self.elevation)
        c = np.array([np.cos(e) * np.sin(a), np.sin(e), np.cos(e) * np.cos(a)])
        d = -c
        r = np.cross(d, [0.0, 1.0, 0.0])
        r /= np.linalg.norm(r)
        u = np.cross(r, d)
        return r, u, d

    def centres(self, motion: Motion) -> np.ndarray:
        """View centre C for each frame, shape (T, 3), metres (frames with no part, or no hips,
        are allowed: numpy's all-NaN warnings are silenced here)."""
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return self._centres(motion)

    def _centres(self, motion: Motion) -> np.ndarray:
        parts = list(motion.parts)
        hips = motion.positions[:, [parts.index("left_hip"), parts.index("right_hip")]]
        pelvis = np.nanmean(hips, axis=1)
        if np.isnan(pelvis).all():
            pelvis = np.nanmean(motion.positions, axis=1)
        mid_y = np.nanmean((np.nanmax(motion.positions[..., 1], 1) + np.nanmin(motion.positions[..., 1], 1)) / 2)
        if self.follow:
            c = pelvis.copy()
            # Frames where the pelvis is absent keep the last known centre.
            for t in range(1, len(c)):
                if np.isnan(c[t]).any():
                    c[t] = c[t - 1]
            c[np.isnan(c)] = np.nanmean(pelvis)
        else:
            mid = (np.nanmin(pelvis, axis=0) + np.nanmax(pelvis, axis=0)) / 2
            c = np.broadcast_to(mid, pelvis.shape).copy()
        c[:, 1] = mid_y
        return c

    def project_points(self, points: np.ndarray, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project points (T, N, 3) with view centres (T, 3).

        Returns
        -------
        xy : ndarray (T, N, 2), pixels;  depth : ndarray (T, N), metres along the view direction.
        """
        r, u, d = self.basis()
        rel = points - centres[:, None, :]
        x = self.width / 2 + self.px_per_m * rel @ r
        y = self.height / 2 - self.px_per_m * rel @ u
        return np.stack([x, y], -1), rel @ d

    def project(self, motion: Motion) -> tuple[np.ndarray, np.ndarray]:
        """Project a whole motion: (xy (T, N, 2) pixels, depth (T, N) metres)."""
        return self.project_points(motion.positions, self.centres(motion))

    def inside(self, xy: np.ndarray) -> np.ndarray:
        """True where a pixel position lies inside the image, shape xy.shape[:-1]."""
        with np.errstate(invalid="ignore"):
            return (xy[..., 0] >= 0) & (xy[..., 0] < self.width) & (xy[..., 1] >= 0) & (xy[..., 1] < self.height)


def subject_camera(motion: Motion, *, azimuth: float, elevation: float = 0.0, px_per_m: float = 100.0,
                   width: int = 640, height: int = 480, follow: bool = False,
                   world: bool = False) -> tuple[OrthoCamera, dict]:
    """A camera at ``azimuth`` degrees relative to the subject's facing at the first frame.

    Parameters
    ----------
    motion : Motion
    azimuth : float
        Degrees: 0 sees the subject's right side, 90 its front (paper §4), for any source file.
        With ``world=True`` it is taken as a world angle instead (0 = camera on +Z).
    elevation, px_per_m, width, height, follow
        As `OrthoCamera`.

    Returns
    -------
    camera : OrthoCamera, with the world azimuth
    view : dict with ``azimuth`` (as given), ``relative`` (bool), ``facing_deg`` (φ, the
        subject's world facing at frame 0) and ``world_azimuth_deg``.
    """
    from .motion.normalise import facing_azimuth, world_azimuth

    if not np.isfinite(azimuth):
        raise BiomotionError("azimuth must be a number")
    phi = facing_azimuth(motion)
    world_az = float(azimuth) if world else world_azimuth(float(azimuth), phi)
    cam = OrthoCamera(azimuth=world_az, elevation=elevation, px_per_m=px_per_m, width=width, height=height,
                      follow=follow)
    return cam, {"azimuth": float(azimuth), "relative": not world, "facing_deg": round(phi, 6),
                 "world_azimuth_deg": round(world_az, 6)}


def frames_leaving(truth: "Truth", camera: OrthoCamera) -> int:
    """Frames in which some part present in 3-D projects outside the image."""
    present = ~np.isnan(truth.xy[..., 0])
    return int((present & ~camera.inside(truth.xy)).any(axis=1).sum())


def image_velocities(xy: np.ndarray) -> np.ndarray:
    """Two-frame velocities v(t) = p(t) − p(t−1), v(0) = p(1) − p(0); shape as ``xy`` (T, N, 2)."""
    v = np.empty_like(xy)
    if xy.shape[0] < 2:
        v[:] = 0.0
        return v
    v[1:] = xy[1:] - xy[:-1]
    v[0] = xy[1] - xy[0]
    return v


def project_motion(motion: Motion, camera: OrthoCamera) -> "Truth":
    """Project a motion into a `Truth` (no occlusion: visible = present and inside the image)."""
    from .tracks import Truth

    xy, _ = camera.project(motion)
    v = _absent_neighbours(xy, image_velocities(xy))
    visible = ~np.isnan(xy[..., 0]) & camera.inside(xy)
    return Truth(xy, v, visible, tuple(motion.parts))


def _absent_neighbours(xy: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Velocities ``v`` (T, N, 2) of positions ``xy`` completed where a sample is absent: one whose
    previous sample is absent falls back to the forward difference, one with neither is 0, and
    an absent part's is NaN."""
    fwd = np.empty_like(xy)
    fwd[:-1] = xy[1:] - xy[:-1]
    fwd[-1] = np.nan
    v = np.where(np.isnan(v) & ~np.isnan(xy), fwd, v)
    v[np.isnan(v)] = 0.0
    v[np.isnan(xy)] = np.nan
    return v


def project_turned(motion: Motion, camera: OrthoCamera, turn_deg: np.ndarray) -> tuple["Truth", np.ndarray]:
    """Project ``motion`` with each frame's body turned about its pelvis's vertical axis.

    Frame t is seen as ``camera`` would see the body turned by ``turn_deg[t]`` degrees about
    the vertical line through its pelvis (positive: the facing's world azimuth grows), with its
    velocity turned the same way: with R_t that rotation, C_t the camera's view centre and
    X_t the markers, the image position is that of p_t + R_t (X_t − p_t) and the image velocity
    (`image_velocities`' two-frame difference) that of R_t [(X_t − X_{t−1}) − (C_t − C_{t−1})],
    so that a turn of the body over time adds no rotational velocity of its own. Turning each
    frame back by the subject's change of facing since the first frame gives every frame the
    view ``camera`` has of the first: the view relative to the body, frame by frame.

    Parameters
    ----------
    motion : Motion, T frames
    camera : OrthoCamera
    turn_deg : ndarray (T,), degrees

    Returns
    -------
    truth : Truth (no occlusion: visible = present and inside the image), as `project_motion`
    depth : ndarray (T, N), metres along the view direction of the turned markers
    """
    from .tracks import Truth

    turn = np.deg2rad(np.asarray(turn_deg, float))
    if turn.shape != (motion.n_frames,):
        raise BiomotionError(f"turn_deg must have one angle per frame ({motion.n_frames}), got shape {turn.shape}")
    X = motion.positions
    C = camera.centres(motion)
    pivot = OrthoCamera(follow=True).centres(motion)  # the pelvis, horizontally (a vertical axis)
    cos, sin = np.cos(turn)[:, None], np.sin(turn)[:, None]

    def turned(points, about, k=slice(None)):  # R_t (points − about) + about, frames k, about the y axis
        rel = points - about[:, None, :]
        out = rel.copy()
        out[..., 0] = cos[k] * rel[..., 0] + sin[k] * rel[..., 2]
        out[..., 2] = -sin[k] * rel[..., 0] + cos[k] * rel[..., 2]
        return out + about[:, None, :]

    def turned_step(d, k=slice(None)):  # R_t d for centre displacements d (t, 3)
        return turned(d[:, None, :], np.zeros_like(d), k)[:, 0]

    xy, depth = camera.project_points(turned(X, pivot), C)
    v = np.zeros_like(xy)
    if len(X) > 1:
        # frame t − 1's markers turned by frame t's rotation, seen from a centre moved back by the
        # turned camera step: their image difference with xy is the turned velocity
        xy_prev, _ = camera.project_points(turned(X[:-1], pivot[1:], slice(1, None)),
                                           C[1:] - turned_step(C[1:] - C[:-1], slice(1, None)))
        v[1:] = xy[1:] - xy_prev
        # the first frame's velocity is its next frame's difference, as `image_velocities` has it
        nxt, _ = camera.project_points(turned(X[1:2], pivot[:1], slice(0, 1)),
                                       C[:1] + turned_step(C[1:2] - C[:1], slice(0, 1)))
        v[0] = nxt[0] - xy[0]
    v = _absent_neighbours(xy, v)
    return Truth(xy, v, ~np.isnan(xy[..., 0]) & camera.inside(xy), tuple(motion.parts)), depth


def disc_coverage(c_a: np.ndarray, r_a: np.ndarray, c_b: np.ndarray, r_b: np.ndarray) -> np.ndarray:
    """Fraction of disc A covered by disc B (broadcasting): lens area / (π r_A²).

    ``c_a``, ``c_b`` are centres (..., 2), ``r_a``, ``r_b`` radii (...), in one unit.
    """
    d = np.linalg.norm(c_a - c_b, axis=-1)
    r1, r2 = np.broadcast_arrays(r_a, r_b)
    out = np.zeros(np.broadcast(d, r1).shape)
    inside = d <= np.abs(r2 - r1)
    out = np.where(inside, np.minimum(r1, r2) ** 2 / r1 ** 2, out)
    part = (d < r1 + r2) & ~inside
    with np.errstate(invalid="ignore", divide="ignore"):
        a1 = r1 ** 2 * np.arccos(np.clip((d ** 2 + r1 ** 2 - r2 ** 2) / (2 * d * r1), -1, 1))
        a2 = r2 ** 2 * np.arccos(np.clip((d ** 2 + r2 ** 2 - r1 ** 2) / (2 * d * r2), -1, 1))
        k = np.sqrt(np.clip((-d + r1 + r2) * (d + r1 - r2) * (d - r1 + r2) * (d + r1 + r2), 0, None))
        lens = (a1 + a2 - 0.5 * k) / (np.pi * r1 ** 2)
    return np.where(part, lens, out)


def hidden_markers(xy: np.ndarray, depth: np.ndarray, radius: np.ndarray, others_xy: np.ndarray | None = None,
                   others_depth: np.ndarray | None = None, others_radius: np.ndarray | None = None,
                   others_shown: np.ndarray | None = None) -> np.ndarray:
    """Which markers are hidden: more than half of a marker's disc covered by a nearer sphere.

    Parameters
    ----------
    xy : ndarray (T, N, 2)        the markers' image positions, pixels (NaN: absent)
    depth : ndarray (T, N)        their depths along the view direction (larger is farther)
    radius : ndarray (N,)         their radii in pixels
    others_xy, others_depth, others_radius : (T, K, 2), (T, K), (K,), optional
        The spheres that can hide them (default: the markers themselves).
    others_shown : ndarray (T, K) bool, optional
        Which of those are drawn (default: those with a position).

    Returns
    -------
    ndarray (T, N) bool
    """
    if others_xy is None:
        others_xy, others_depth, others_radius = xy, depth, radius
    if others_shown is None:
        others_shown = ~np.isnan(others_xy[..., 0])
    T, N = depth.shape
    radius = np.broadcast_to(np.asarray(radius, float), (N,))
    others_radius = np.broadcast_to(np.asarray(others_radius, float), (others_xy.shape[1],))
    hidden = np.zeros((T, N), bool)
    for a in range(0, T, 4096):  # in chunks of frames: (frames, N, K) at a time
        b = min(a + 4096, T)
        cover = disc_coverage(xy[a:b, :, None, :], radius[None, :, None], others_xy[a:b, None, :, :],
                              others_radius[None, None, :])
        nearer = others_depth[a:b, None, :] < depth[a:b, :, None]
        hidden[a:b] = ((cover > 0.5) & nearer & others_shown[a:b, None, :]).any(axis=2)
    return hidden
