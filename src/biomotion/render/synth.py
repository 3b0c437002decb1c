"""Synthetic point-light videos with exact ground truth.

A `SyntheticVideo` is prepared from a motion and a camera (the orthographic camera of
`project`, so the truth equals what ``biomotion project`` writes for the same settings, up to
the ``visible`` flags), then rendered frame by frame:

1. markers: one sphere per part (radius in metres) rendered by `MarkerRenderer` into a coverage
   mask α ∈ [0, 1] (4× MSAA edges), optionally softened by a Gaussian "glow" of σ pixels;
2. background: a constant grey level, plus an optional smooth random texture (low-resolution
   noise upsampled bicubically), plus Gaussian pixel noise σ (drawn from a seeded bank of
   precomputed noise frames, one chosen at random per frame), times a per-frame brightness
   flicker gain 1 + N(0, flicker²);
3. frame = gain · (bg + α · (marker_level − bg)), clipped to 0–255. The blend is computed only
   inside the pixel boxes the renderer reports around its spheres (α is exactly 0 elsewhere,
   where the frame is the precomputed 8-bit background); `write_synthetic_video` renders on the
   calling thread while a writer thread blends and encodes (large frames: one thread each).

Nuisances, each seeded: moving distractor spheres (in the image plane of the camera, random
depth within ±0.5 m of the view centre; constant velocity, random speed and lifetime, then
respawn), and per-part-per-frame marker drop-outs.

Truth ``visible`` is 0 for a part that is dropped, outside the image, or more than half covered
by a nearer sphere (marker or distractor), computed from the 3-D geometry: the covered fraction
of disc A by a nearer disc B is their lens area / (π r_A²).
"""

from __future__ import annotations

import json
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from .. import __version__
from ..camera import OrthoCamera, hidden_markers, project_motion
from ..fileio import atomic_paths, atomic_write, check_output_path
from ..limits import check_limit
from ..motion import Motion
from ..tracks import write_truth
from ..video import ThreadedWriter, VideoWriter, codec_for
from .settings import SynthSettings

__all__ = ["SynthSettings", "SyntheticVideo", "write_synthetic_video", "output_paths"]


def output_paths(video: str | Path) -> tuple[Path, Path, Path]:
    """(video, truth CSV, metadata JSON) paths for ``--out X.mp4``: X.mp4, X.truth.csv, X.json."""
    video = Path(video)
    return video, video.with_suffix(".truth.csv"), video.with_suffix(".json")


@dataclass
class SyntheticVideo:
    """A prepared synthetic video: truth and all 3-D sphere positions; pixels on demand."""

    motion: Motion
    camera: OrthoCamera
    settings: SynthSettings = field(default_factory=SynthSettings)

    def __post_init__(self) -> None:
        self.settings.check()
        st, cam = self.settings, self.camera
        rng = np.random.default_rng(st.seed)
        T, N = self.motion.n_frames, len(self.motion.parts)
        check_limit(T * st.distractors, "point_frames", what=f"{st.distractors} distractors x {T} frames =",
                    param="distractors")
        self.centres = cam.centres(self.motion)                     # (T, 3)
        truth = project_motion(self.motion, cam)
        _, depth = cam.project(self.motion)
        self.dropped = rng.random((T, N)) < st.dropout
        # Distractors: 2-D tracks in the image, placed in 3-D in the camera's image plane.
        K = st.distractors
        r, u, d = cam.basis()
        self.sphere_radii_m = np.concatenate([np.full(N, st.radius_m),
                                              st.radius_m * rng.uniform(*st.distractor_size, K)])
        dist_xy = np.full((T, K, 2), np.nan)
        dist_depth = rng.uniform(-0.5, 0.5, K)
        for k in range(K):
            t = -int(rng.integers(0, st.distractor_lifetime[1]))  # start mid-life
            while t < T:
                life = int(rng.integers(st.distractor_lifetime[0], st.distractor_lifetime[1] + 1))
                start = rng.uniform([0, 0], [cam.width, cam.height])
                ang = rng.uniform(0, 2 * np.pi)
                vel = rng.uniform(*st.distractor_speed_px) * np.array([np.cos(ang), np.sin(ang)])
                ts = np.arange(max(t, 0), min(t + life, T))
                dist_xy[ts, k] = start + vel * (ts - t)[:, None]
                t += life
        rel = (dist_xy[..., 0:1] - cam.width / 2) / cam.px_per_m * r + \
              -(dist_xy[..., 1:2] - cam.height / 2) / cam.px_per_m * u + dist_depth[None, :, None] * d
        self.distractor_m = self.centres[:, None, :] + rel              # (T, K, 3)
        self.distractor_xy = dist_xy
        # Visibility: present, not dropped, inside, and not more than half hidden by a nearer sphere.
        xy_all = np.concatenate([truth.xy, dist_xy], 1)
        depth_all = np.concatenate([depth, np.broadcast_to(dist_depth, (T, K))], 1)
        shown = np.concatenate([~np.isnan(truth.xy[..., 0]) & ~self.dropped, ~np.isnan(dist_xy[..., 0])], 1)
        hidden = hidden_markers(truth.xy, depth, self.sphere_radii_m[:N] * cam.px_per_m, xy_all, depth_all,
                                self.sphere_radii_m * cam.px_per_m, shown)
        truth.visible = truth.visible & ~self.dropped & ~hidden
        self.truth = truth
        self.shown = shown
        self.occluded = hidden & ~self.dropped
        # Per-frame pixel randomness drawn up front, so any frame can be rendered on its own
        # (in any order, in any process) with the same result.
        rng_px = np.random.default_rng([st.seed, 1])
        self._noise_index = rng_px.integers(0, 16, T)
        self._gain = np.maximum(0.0, 1.0 + st.flicker * rng_px.normal(size=T)) if st.flicker > 0 else np.ones(T)
        self._base = None  # background and noise bank, made on first use
        # the glow kernel's half-width: 4 sigma, OpenCV's own rule for float images
        self._glow_reach = int(np.ceil(4 * st.glow_px)) if st.glow_px > 0 else 0

    # ------------------------------------------------------------------ pixels
    def prepare_background(self) -> None:
        """Make the background and noise bank now (else on the first `compose`)."""
        if self._base is None:
            self._prepare_background()

    def _prepare_background(self) -> None:
        st, cam = self.settings, self.camera
        rng = np.random.default_rng([st.seed, 2])
        base = np.full((cam.height, cam.width), st.background_level, np.float32)
        if st.texture:
            gh = max(2, int(round(cam.height / st.texture_scale_px)) + 1)
            gw = max(2, int(round(cam.width / st.texture_scale_px)) + 1)
            low = rng.normal(0, 1, (gh, gw)).astype(np.float32)
            tex = cv2.resize(low, (cam.width, cam.height), interpolation=cv2.INTER_CUBIC)
            tex *= st.texture_amplitude / max(float(tex.std()), 1e-6)
            base += tex
        self._noise_bank = None
        if st.noise > 0:
            self._noise_bank = rng.standard_normal((16, cam.height, cam.width), dtype=np.float32)
            self._noise_bank *= np.float32(st.noise)
            self._background_u8 = np.clip(base + self._noise_bank, 0, 255).astype(np.uint8)
        else:
            self._background_u8 = np.clip(base, 0, 255).astype(np.uint8)[None]  # one for every frame
        self._base = base  # last: marks the background ready

    def compose(self, coverage: np.ndarray, t: int, *, boxes=None) -> np.ndarray:
        """Blend a coverage mask (H, W) uint8 over frame t's background -> (H, W) uint8.

        ``boxes`` (x0, y0, x1, y1 pixel boxes, rows top-down, as `MarkerRenderer.last_boxes`
        gives) says where the coverage may be non-zero; the blend is then done only there, on
        the same per-pixel arithmetic, so the frame equals the full-frame blend (to ≤ 1 grey
        level: float rounding of the blur on smaller regions).
        """
        self.prepare_background()
        st = self.settings
        k = int(self._noise_index[t])
        if boxes is None or st.flicker > 0:
            return self._blend(coverage, slice(None), slice(None), k, gain=float(self._gain[t]))
        img = self._background_u8[k % len(self._background_u8)].copy()
        for ys, xs in self._patches(boxes):
            img[ys, xs] = self._blend(coverage, ys, xs, k)
        return img

    def _blend(self, coverage, ys: slice, xs: slice, k: int, *, gain: float = 1.0) -> np.ndarray:
        """gain · (bg + α (marker_level − bg)) on rows ys, columns xs, α = glow-blurred coverage."""
        st = self.settings
        bg = self._base[ys, xs]
        if self._noise_bank is not None:
            bg = bg + self._noise_bank[k, ys, xs]
        pad = self._glow_reach
        if st.glow_px > 0:
            # blur a region wider by the kernel's reach, so the kept pixels see all their neighbours
            h, w = coverage.shape
            y0, y1 = ys.indices(h)[:2]
            x0, x1 = xs.indices(w)[:2]
            Y0, Y1, X0, X1 = max(0, y0 - pad), min(h, y1 + pad), max(0, x0 - pad), min(w, x1 + pad)
            alpha = coverage[Y0:Y1, X0:X1].astype(np.float32) * np.float32(1 / 255)
            alpha = cv2.GaussianBlur(alpha, (2 * pad + 1, 2 * pad + 1), st.glow_px,
                                     borderType=cv2.BORDER_REFLECT_101)[y0 - Y0:y1 - Y0, x0 - X0:x1 - X0]
        else:
            alpha = coverage[ys, xs].astype(np.float32) * np.float32(1 / 255)
        img = bg + alpha * (np.float32(st.marker_level) - bg)
        if gain != 1.0:
            img *= np.float32(gain)
        return np.clip(img, 0, 255).astype(np.uint8)

    def _patches(self, boxes):
        """Disjoint (rows, columns) slices covering every box grown by the glow's reach."""
        h, w = self.camera.height, self.camera.width
        pad = self._glow_reach
        rects = [[max(0, x0 - pad), max(0, y0 - pad), min(w, x1 + pad), min(h, y1 + pad)] for x0, y0, x1, y1 in boxes]
        merged = True
        while merged:  # merge overlapping rectangles until none overlap
            merged = False
            out: list[list[int]] = []
            for r in rects:
                for o in out:
                    if r[0] < o[2] and o[0] < r[2] and r[1] < o[3] and o[1] < r[3]:
                        o[:] = [min(o[0], r[0]), min(o[1], r[1]), max(o[2], r[2]), max(o[3], r[3])]
                        merged = True
                        break
                else:
                    out.append(list(r))
            rects = out
        return [(slice(y0, y1), slice(x0, x1)) for x0, y0, x1, y1 in rects if x1 > x0 and y1 > y0]

    def frames(self, *, progress: bool = False, start: int = 0, stop: int | None = None):
        """Yield frames start..stop−1 as grey uint8 arrays (H, W)."""
        for t, coverage, boxes in self.coverages(progress=progress, start=start, stop=stop):
            yield self.compose(coverage, t, boxes=boxes)

    def coverages(self, *, progress: bool = False, start: int = 0, stop: int | None = None):
        """Yield (t, coverage, boxes) for frames start..stop−1, before compositing: see
        `render_coverage`."""
        stop = self.motion.n_frames if stop is None else stop
        with self.renderer() as rend:
            for t in tqdm(range(start, stop), desc="synth", unit="frame", disable=not progress, leave=False):
                yield (t, *self.render_coverage(rend, t))
            self.program_count = rend.program_count

    def renderer(self):
        """A `MarkerRenderer` for this video's spheres and camera."""
        from .scene import MarkerRenderer

        return MarkerRenderer(self.camera, len(self.sphere_radii_m), self.sphere_radii_m, msaa=self.settings.msaa)

    def render_coverage(self, rend, t: int) -> tuple[np.ndarray, list]:
        """Frame t's marker and distractor coverage mask (H, W) uint8, rendered with ``rend``,
        and the pixel boxes outside which it is zero (see `compose`)."""
        centres = np.concatenate([self.motion.positions[t], self.distractor_m[t]], 0)
        shown = self.shown[t]
        if not shown.any():
            return np.zeros((self.camera.height, self.camera.width), np.uint8), []
        return rend.render(centres, self.centres[t], shown), rend.last_boxes

    def frame(self, rend, t: int) -> np.ndarray:
        """Render and compose frame t with renderer ``rend``."""
        coverage, boxes = self.render_coverage(rend, t)
        return self.compose(coverage, t, boxes=boxes)

    def metadata(self) -> dict:
        return {"biomotion_version": __version__, "camera": self.camera.to_dict(),
                "settings": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self.settings).items()},
                "motion": {"source": self.motion.source, "fps": self.motion.fps, "frames": self.motion.n_frames,
                           "meta": self.motion.meta},
                "truth": {"visible_fraction": float(self.truth.visible.mean()),
                          "occluded": int(self.occluded.sum()), "dropped": int(self.dropped.sum())}}


def write_synthetic_video(video: SyntheticVideo, out: str | Path, *, codec: str | None = None,
                          command: str | None = None, progress: bool | None = None,
                          view: dict | None = None) -> dict:
    """Render ``video`` to ``out`` (and its truth CSV and metadata JSON), atomically.

    ``view`` (from `biomotion.camera.subject_camera`: the subject's facing and the world angle
    used) is recorded in the metadata. Returns the metadata written, with the render time and rate.
    """
    out = check_output_path(out)
    codec = codec_for(out, codec)
    vid_path, truth_path, meta_path = output_paths(out)
    progress = sys.stderr.isatty() if progress is None else progress
    t0 = time.perf_counter()
    cam = video.camera
    with atomic_paths(vid_path, truth_path, meta_path) as (tmp, tmp_truth, tmp_meta):
        with ThreadPoolExecutor(1) as pool:
            # The main thread renders; a writer thread prepares the background (while the first
            # frame's shaders compile), then blends and encodes each frame — on frames larger
            # than 0.6 Mpx the encoding gets a thread of its own (1280×720: 49 → 54 frames/s; at
            # 640×480 the extra hand-off costs more than it gains: 122 → 114); the truth CSV is
            # written beside. The writer checks on closing that the video reads back whole.
            truth_done = pool.submit(write_truth, video.truth, tmp_truth)
            writer = VideoWriter(tmp, fps=video.motion.fps, size=(cam.width, cam.height), codec=codec,
                                 name=vid_path)
            if cam.width * cam.height > 600_000:
                writer = ThreadedWriter(writer)
            try:
                with ThreadedWriter(writer, prepare=lambda item: video.compose(item[1], item[0], boxes=item[2]),
                                    setup=video.prepare_background) as w:
                    for item in video.coverages(progress=progress):
                        w.write(item)
            finally:
                truth_done.result()
        dt = time.perf_counter() - t0
        meta = video.metadata()
        if view is not None:
            meta["view"] = view
        meta.update(command=command, codec=codec, video=str(vid_path), truth=str(truth_path),
                    render_seconds=dt, render_fps=video.motion.n_frames / dt if dt > 0 else None,
                    shader_programs=getattr(video, "program_count", None), pid=os.getpid())
        with atomic_write(tmp_meta) as fh:
            json.dump({k: v for k, v in meta.items() if k not in ("render_seconds", "render_fps", "pid")},
                      fh, indent=1, default=str)
            fh.write("\n")
    return meta

