"""Bright-blob detection with sub-pixel, background-subtracted centroids.

Per frame (grey uint8):

1. local background B = morphological opening of the image with a disc larger than a marker
   (bright blobs smaller than the disc vanish, smooth texture stays); residual R = I − B;
2. foreground = R > threshold, the threshold being ``k_sigma`` times the noise level σ of the
   residual (estimated robustly, 1.4826 · MAD, from the first frame unless given), and at least
   ``min_contrast`` grey levels;
3. connected components (cv2.connectedComponentsWithStats, 8-connected) filtered by area;
4. touching markers: a component at least 1.4× the frame's median blob area whose distance
   transform has several separated maxima (one per disc, found as local maxima above
   ``split_ratio`` of the largest) is split, each pixel going to its nearest maximum;
5. centroid of each (part of a) component: intensity-weighted mean of the residual R above half
   the threshold over its bounding box grown by ``pad`` pixels — x = Σ w·(u + ½) / Σ w with pixel
   centres at u + ½ (DESIGN.md §4: the origin is the top-left pixel's corner).

The background opening uses a square kernel: OpenCV erodes/dilates rectangles in constant time
per pixel (0.6 ms a 640×480 frame against 9 ms for a 31 px ellipse), and a square removes every
blob smaller than itself just as well.

Measured choice (../shared/STACK.md and our bench): threshold + connected components costs about
1 ms a 640×480 frame and gives ~0.02–0.1 px centroids; SimpleBlobDetector with few thresholds is
faster but its centroids are worse, and it looks for dark blobs unless blobColor=255.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["BlobParams", "estimate_noise", "detect_blobs", "background"]


@dataclass
class BlobParams:
    """Detection settings (pixels and grey levels)."""

    k_sigma: float = 5.0
    min_contrast: float = 12.0
    noise_sigma: float | None = None
    min_area: int = 3
    max_area: int = 2000
    background_px: int = 31
    pad: int = 2
    split_ratio: float = 0.6
    split_min_area: int = 40


def background(grey: np.ndarray, size_px: int) -> np.ndarray:
    """Morphological opening with a (size_px × size_px) square: the image without small bright blobs."""
    k = cv2.getStructuringElement(cv2.MORPH_RECT, (size_px, size_px))
    return cv2.morphologyEx(grey, cv2.MORPH_OPEN, k)


def estimate_noise(grey: np.ndarray, *, background_px: int = 31) -> float:
    """Robust noise σ of the residual I − opening(I) (1.4826 · median absolute deviation)."""
    r = grey.astype(np.int16) - background(grey, background_px).astype(np.int16)
    med = np.median(r)
    return float(1.4826 * np.median(np.abs(r - med)))


def detect_blobs(grey: np.ndarray, params: BlobParams) -> tuple[np.ndarray, np.ndarray]:
    """Detect bright blobs in one grey frame.

    Returns
    -------
    xy : ndarray (n, 2) float64, sub-pixel centroids in pixels
    area : ndarray (n,) int, component areas in pixels
    """
    if grey.ndim != 2:
        raise ValueError("detect_blobs needs a single-channel image")
    bg = background(grey, params.background_px)
    resid = cv2.subtract(grey, bg)  # saturating uint8: R clipped at 0
    sigma = params.noise_sigma if params.noise_sigma is not None else estimate_noise(grey, background_px=params.background_px)
    thr = max(params.k_sigma * sigma, params.min_contrast)
    _, mask = cv2.threshold(resid, thr, 255, cv2.THRESH_BINARY)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    h, w = grey.shape
    out, areas = [], []
    sizes = stats[1:, cv2.CC_STAT_AREA]
    sizes = sizes[(sizes >= params.min_area) & (sizes <= params.max_area)]
    # only blobs clearly larger than a typical one in this frame can be several markers
    split_from = max(params.split_min_area, 1.4 * float(np.median(sizes))) if len(sizes) >= 3 \
        else params.split_min_area
    for i in range(1, n):
        x0, y0, bw, bh, area = stats[i]
        if area < params.min_area or area > params.max_area:
            continue
        xa, ya = max(x0 - params.pad, 0), max(y0 - params.pad, 0)
        xb, yb = min(x0 + bw + params.pad, w), min(y0 + bh + params.pad, h)
        roi = resid[ya:yb, xa:xb].astype(np.float64)
        wts = np.clip(roi - 0.5 * thr, 0, None)  # the blob's own light above the noise
        comp = labels[ya:yb, xa:xb] == i
        for part_w in _split(comp, wts, params) if area >= split_from else [wts * comp]:
            s = part_w.sum()
            if s <= 0:
                continue
            cx = (part_w.sum(0) @ (np.arange(xa, xb) + 0.5)) / s
            cy = (part_w.sum(1) @ (np.arange(ya, yb) + 0.5)) / s
            out.append((cx, cy))
            areas.append(int(area))
    return np.array(out, dtype=np.float64).reshape(-1, 2), np.array(areas, dtype=int)


def _split(comp: np.ndarray, wts: np.ndarray, params: BlobParams) -> list[np.ndarray]:
    """Split a component mask into discs at the maxima of its distance transform."""
    dist = cv2.distanceTransform(comp.astype(np.uint8), cv2.DIST_L2, 5)
    peak = (dist >= cv2.dilate(dist, np.ones((3, 3), np.uint8))) & (dist >= params.split_ratio * dist.max())
    n, lab = cv2.connectedComponents(peak.astype(np.uint8), connectivity=8)
    if n <= 2:
        return [wts * comp]
    seeds = np.array([np.argwhere(lab == k).mean(0) for k in range(1, n)])  # (k, 2) row, col
    # seeds closer than the disc radius belong to one disc (a plateau broken by pixel noise)
    r = dist.max()
    keep = []
    for s_ in seeds:
        if all(np.hypot(*(s_ - k_)) >= r for k_ in keep):
            keep.append(s_)
    if len(keep) < 2:
        return [wts * comp]
    rr, cc = np.mgrid[0:comp.shape[0], 0:comp.shape[1]]
    d2 = np.stack([(rr - sr) ** 2 + (cc - sc) ** 2 for sr, sc in keep])
    owner = d2.argmin(0)
    return [wts * comp * (owner == k) for k in range(len(keep))]
