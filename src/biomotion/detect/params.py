"""The detector's and the tracker's settings (`biomotion.detect.blobs`, `biomotion.detect.tracking`),
in a module of their own: the command line takes its options' defaults from them without
loading OpenCV, numba and scipy.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["BlobParams", "TrackParams"]


@dataclass
class BlobParams:
    """Detection settings (pixels and grey levels)."""

    k_sigma: float = 5.0
    min_contrast: float = 12.0
    noise_sigma: float | None = None
    min_area: int = 3
    max_area: int = 2000
    background_px: int = 31
    elongation: float = 1.5
    split_min_area: int = 20
    multi_area: float = 2.3
    multi_fill: float = 1.0
    cluster_fit: bool = True
    cluster_fill: float = 1.06
    cluster_rms: float = 0.1
    cluster_gain: float = 0.6
    split_ratio: float = 0.6


@dataclass
class TrackParams:
    """Linking settings (pixels): the constant-velocity prediction's gate ``predict_gate_px``
    (0: off) and how many frames a track that found no detection is still predicted
    (``coast_frames``; 0: none), then Lucas-Kanade's ``window``, ``levels``, ``fb_max`` and
    ``snap_px``, then the nearest-neighbour fallback's ``nn_max``.

    ``predict_gate_px`` and ``nn_max`` are distances a marker moves from frame to frame, which
    grow with the person's size in pixels: they are given for markers up to ``marker_px``
    across (the defaults were chosen on 200 px/m walks, whose markers are 12.6–12.8 px
    across), and `iter_candidates` multiplies both by d / ``marker_px`` for larger markers, d
    being the median blob diameter 2√(area/π) of the first frame with three or more blobs
    (``marker_px = 0``: never); Lucas-Kanade's pyramid gets one more level for each doubling of
    that factor (`biomotion.detect.tracking.lk_levels`), each level doubling the motion it follows.
    """

    predict_gate_px: float = 5.0
    coast_frames: int = 3
    window: int = 9
    levels: int = 1
    fb_max: float = 0.5
    snap_px: float = 1.5
    nn_max: float = 12.0
    use_lk: bool = True
    marker_px: float = 13.0
