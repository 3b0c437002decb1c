"""Bright-blob detection with sub-pixel, background-subtracted centroids.

Per frame (grey uint8):

1. local background B: a morphological opening with a square of ``background_px`` (larger than
   a marker: bright blobs smaller than the square vanish, smooth texture stays), computed on
   the Gaussian pyramid's level 2 (4× smaller) and upsampled bilinearly (0.25 ms a 640×480
   frame against 0.6 ms at full size; the texture it models is smooth); R = I − B, clipped at 0;
2. foreground = R > threshold, the threshold being ``k_sigma`` times the noise level σ of the
   residual (estimated robustly, 1.4826 · MAD, from the first frame unless given), and at least
   ``min_contrast`` grey levels;
3. connected components (8-connected, OpenCV); per-component sums over the foreground pixels
   give, in one compiled pass over the crop (`_blob_sums`, numba, without the GIL), the area,
   the intensity-weighted centroid, the light's second moments, contact with the image border
   and the bounding box (from which a blob that needs its pixels gets them); components outside
   [min_area, max_area] are dropped;
4. centroid of a single blob: intensity-weighted mean over its pixels of w = R − threshold/2,
   x = Σ w·(u + ½) / Σ w, pixel centres at u + ½ (docs/FORMATS.md, "Conventions": the origin is the top-left
   pixel's corner);
5. two markers in one blob: a union of two equal discs of radius r whose centres are ρ·r apart
   has second moments λ1 = r² f1(ρ) along the line of centres and λ2 = r² f2(ρ) across it,
   with λ1/λ2 rising from 1 (ρ = 0) to 5 (ρ = 2, touching) and 1 + ρ² beyond (apart, glows
   touching). The moments are those of the blob's light R, which for flat markers is their
   coverage, so they are sub-pixel exact. A blob whose mask has
   λ1/λ2 ≥ ``elongation`` (default 1.5, ρ ≈ 0.5; a single disc gives 1.0 ± 0.05) is taken as two
   markers: ρ is read off λ1/λ2, r² = λ2 / f2(ρ), and the centres are the mask centroid
   ± ρ·r/2 along the major axis. (A far marker more than half covered, ρ < 0.81, is invisible
   in the truth; splitting there costs one spurious candidate.) Blobs touching the image
   border are not split (a cut disc is elongated too);
6. three or more markers: a blob at least ``multi_area`` times the frame's median blob area,
   or whose pixel count is under ``multi_fill`` × 4π√det(moments) (a single disc gives ~1.15,
   three touching discs ~0.85), and whose distance transform has three or more separated
   maxima is split, each pixel going to its nearest maximum. Tighter clusters of three are
   not separated (they fall back to steps 4–5);
7. (``cluster_fit``, on by default) the discs of a blob split in two or three are refitted by
   least squares (Levenberg-Marquardt, analytic Jacobian) to its coverage image R/L, L the
   frame's marker brightness, with a centre and a radius each and model coverage
   max_k clip(r_k − |p − c_k| + ½, 0, 1), started at the equal-disc solution; the refit is
   kept when it cuts the RMS coverage residual below ``cluster_gain`` of the equal discs' (it
   does for a marker beside a distractor 0.7–1.3 times its size, or partly behind a larger
   sphere, whose centres the moments' split of equal discs misplaces by a pixel or more at
   500 px/m; two equal discs keep the moments' split, exact to ~0.005 px). A blob the
   solution still does not explain — RMS above ``cluster_rms`` — gets one more disc, fitted
   the same way and kept when it cuts the RMS below ``cluster_gain`` of the old one. Chains
   of three touching markers come out within 0.1 px.
   The fit is compiled (numba) and sums the normal equations over the ramp pixels only: about
   0.1 ms a fitted blob. In a side view the neck and the two shoulders, or a wrist and the two
   hips, often form one blob of three; with the fit, 94–100% of the visible markers of side
   views at 250 px/m have a candidate within 3 px, against 88–96% without (second clips of
   CMU 02, 16 and 03, from pixels, noise 10 and 10 distractors), and their label error (leave-
   one-subject-out models, modulo left/right) falls from 31% to 26% at 0°, 4.1% to 2.4% at
   150°, 2.8% to 2.3% at 30° (2.9% and 2.8% at 90°, 28.4% and 28.2% at 180°).

Measured choice (on 2-core Debian machines; benchmarks/bench_detect.py): threshold + connected
components with vectorised per-component sums costs well under 1 ms a 640×480 frame and gives
~0.02–0.04 px centroids; SimpleBlobDetector is slower at equal quality, its centroids are
unweighted, and it looks for dark blobs unless blobColor=255.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np
from numba import njit

from .params import BlobParams

__all__ = ["BlobParams", "estimate_noise", "detect_blobs", "background", "two_disc_moments"]

_BG_SCALE = 4


def _level2(grey: np.ndarray, half: np.ndarray | None) -> np.ndarray:
    """The image's Gaussian pyramid level 2, from level 1 (``half``) when given."""
    return cv2.pyrDown(cv2.pyrDown(grey) if half is None else half)


def _opening_small(level2: np.ndarray, size_px: int) -> np.ndarray:
    """The background opening on pyramid level 2, (⌈⌈H/2⌉/2⌉, ⌈⌈W/2⌉/2⌉) uint8."""
    ks = max(3, int(round(size_px / _BG_SCALE)))
    return cv2.morphologyEx(level2, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_RECT, (ks, ks)))


def _upsample(small: np.ndarray, x0: int, y0: int, x1: int, y1: int, w: int, h: int) -> np.ndarray:
    """Rows y0..y1, columns x0..x1 (level-2 pixels) of ``small`` upsampled 4× bilinearly and
    cropped to the image (w, h): the same values as upsampling all of it, away from the cut."""
    out = cv2.resize(small[y0:y1, x0:x1], (4 * (x1 - x0), 4 * (y1 - y0)), interpolation=cv2.INTER_LINEAR)
    return out[:h - 4 * y0, :w - 4 * x0]


def background(grey: np.ndarray, size_px: int, *, half: np.ndarray | None = None) -> np.ndarray:
    """Opening of the image by a (size_px × size_px) square, computed on the image's Gaussian
    pyramid level 2 (4× smaller) and upsampled 4× bilinearly: (H, W) uint8.

    ``half``: the image's pyramid level 1 (cv2.pyrDown(grey)), when the caller has it already.
    """
    h, w = grey.shape
    if min(h, w) < 8 * _BG_SCALE:
        k = cv2.getStructuringElement(cv2.MORPH_RECT, (size_px, size_px))
        return cv2.morphologyEx(grey, cv2.MORPH_OPEN, k)
    small = _opening_small(_level2(grey, half), size_px)
    return _upsample(small, 0, 0, small.shape[1], small.shape[0], w, h)


def estimate_noise(grey: np.ndarray, *, background_px: int = 31) -> float:
    """Robust noise σ of the residual I − B (1.4826 · median absolute deviation)."""
    r = grey.astype(np.int16) - background(grey, background_px).astype(np.int16)
    med = np.median(r)
    return float(1.4826 * np.median(np.abs(r - med)))


@lru_cache(maxsize=1)
def two_disc_moments(n: int = 301) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ρ, f1(ρ), f2(ρ)) for 0 ≤ ρ ≤ 3: second moments of the union of two unit discs ρ apart,
    per unit r², along and across the line of centres.

    For x ≥ 0 the union is the disc centred at (ρ/2, 0) (a point nearer the right centre that
    lies in the left disc lies in the right one), so with h(x) = √(1 − (x − ρ/2)²) on
    max(0, ρ/2 − 1) ≤ x ≤ ρ/2 + 1: A = 4∫h, f1 = 4∫x²h / A, f2 = (4/3)∫h³ / A. Beyond ρ = 2
    the discs are apart (f1 = (1 + ρ²)/4, f2 = 1/4), as two markers whose glows just touch are.
    """
    rho = np.linspace(0.0, 3.0, n)[:, None]
    lo = np.maximum(0.0, rho / 2 - 1)
    u = lo + np.linspace(0.0, 1.0, 2001)[None, :] * (rho / 2 + 1 - lo)  # x samples per ρ
    h = np.sqrt(np.clip(1.0 - (u - rho / 2) ** 2, 0, None))
    area = np.trapezoid(h, u, axis=1)
    f1 = np.trapezoid(u ** 2 * h, u, axis=1) / area
    f2 = np.trapezoid(h ** 3, u, axis=1) / 3 / area
    return rho[:, 0], f1, f2


def _two_disc_centres(mx, my, ratio, l2, cxx, cyy, cxy) -> tuple[np.ndarray, float]:
    """Centres (2, 2) and radius of two equal discs from their union's centroid, central
    moments, minor eigenvalue l2 and eigenvalue ratio λ1/λ2."""
    rho, f1, f2 = two_disc_moments()
    p = float(np.interp(ratio, f1 / f2, rho))
    r = np.sqrt(max(l2, 0.0) / float(np.interp(p, rho, f2)))
    ang = 0.5 * np.arctan2(2 * cxy, cxx - cyy)  # major axis
    e = np.array([np.cos(ang), np.sin(ang)]) * (p * r / 2)
    return np.array([[mx, my]]) + np.array([[1.0], [-1.0]]) * e, float(r)


def detect_blobs(grey: np.ndarray, params: BlobParams, *, half: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Detect bright blobs in one grey frame (``half``: cv2.pyrDown(grey), if already made).

    Returns
    -------
    xy : ndarray (n, 2) float64, sub-pixel centroids in pixels
    area : ndarray (n,) int, areas in pixels of the blobs they came from
    """
    if grey.ndim != 2:
        raise ValueError("detect_blobs needs a single-channel image")
    h, w = grey.shape
    sigma = params.noise_sigma if params.noise_sigma is not None else \
        estimate_noise(grey, background_px=params.background_px)
    thr = max(params.k_sigma * sigma, params.min_contrast)
    found = _foreground(grey, thr, params.background_px, half)
    if found is None:
        return np.zeros((0, 2)), np.zeros(0, int)
    resid, labels, n, x0, y0 = found
    count, sums, touching, box = _blob_sums(resid, labels, n, x0, y0, w, h)
    keep = (count >= params.min_area) & (count <= params.max_area)
    keep[0] = False
    ids = np.flatnonzero(keep)
    if len(ids) == 0:
        return np.zeros((0, 2)), np.zeros(0, int)
    area = count[ids]
    # sums of the blob's light R (its coverage, for flat markers): moments up to the second
    a, sx, sy, slx, sly, slxx, slyy, slxy = sums[:, ids]
    mx, my = slx / a, sly / a
    cxx = slxx / a - mx * mx
    cyy = slyy / a - my * my
    cxy = slxy / a - mx * my
    # the weighted centroid with w = R − thr/2: Σw·x = Σ R·x − (thr/2) Σx
    sw = a - 0.5 * thr * area
    cx, cy = (mx * a - 0.5 * thr * sx) / sw, (my * a - 0.5 * thr * sy) / sw
    tr, det = cxx + cyy, cxx * cyy - cxy * cxy
    disc = np.sqrt(np.clip(tr * tr / 4 - det, 0, None))
    l2 = tr / 2 - disc
    ratio = (tr / 2 + disc) / np.maximum(l2, 1e-9)
    at_border = touching[ids]
    big = area >= params.split_min_area
    pair = big & (ratio >= params.elongation) & ~at_border
    single = ~pair
    sizes = np.sort(area[single & big])
    med = float(sizes[len(sizes) // 2]) if len(sizes) >= 3 else float("inf")
    # a single disc's pixel count is ~1.15 × 4π√det of its light's moments; a cluster of
    # discs spreads its light further for its area (three touching discs: ~0.85)
    disc_area = 4 * np.pi * np.sqrt(np.maximum(det, 1e-9))  # πr² of a disc with these moments
    fill = area / disc_area
    multi = big & ((area >= params.multi_area * med) | (fill < params.multi_fill))

    # marker brightness: a disc of level L has Σ R = L π r²
    simple = single & ~multi & big
    frame_level = float(np.median((a / disc_area)[simple])) if params.cluster_fit and simple.sum() >= 3 else None
    check = big & ~at_border & (pair | multi | (fill < params.cluster_fill)) & params.cluster_fit
    out = [np.stack([cx[single & ~multi & ~check], cy[single & ~multi & ~check]], 1)]
    areas = [area[single & ~multi & ~check]]
    for k in np.flatnonzero(pair | multi | check):
        if multi[k] or check[k]:  # this blob's pixels (row by row), when needed
            xs, ys, res = _blob_pixels(resid, labels, ids[k], box[:, ids[k]], x0, y0)
        parts = _split_multi(xs, ys, res - 0.5 * thr, params) if multi[k] else None
        r = None
        if parts is None and pair[k]:
            parts, r = _two_disc_centres(mx[k], my[k], ratio[k], l2[k], cxx[k], cyy[k], cxy[k])
        if parts is None:
            parts = np.array([[cx[k], cy[k]]])
        if check[k] and len(parts) < 4:
            L = frame_level if frame_level is not None else float(np.percentile(res, 90))
            parts = _refine_cluster(xs, ys, res / L, parts, r, params)
        out.append(parts)
        areas.append(np.full(len(parts), area[k]))
    xy, ar = np.concatenate(out).reshape(-1, 2), np.concatenate(areas).astype(int)
    inside = np.isfinite(xy).all(1) & (xy[:, 0] >= 0) & (xy[:, 0] <= w) & (xy[:, 1] >= 0) & (xy[:, 1] <= h)
    return xy[inside], ar[inside]  # every centre in the image, whatever a split or fit gave


@njit(cache=True, nogil=True)
def _top_disc(theta: np.ndarray, x: float, y: float) -> tuple[int, float, float, float, float]:
    """The disc of θ = (x1, y1, r1, …, xk, yk, rk) whose ramp value u = r − |p − c| + ½ at the
    pixel centre p = (x, y) is largest: (index, u, p − c as dx, dy, |p − c|)."""
    best, ub, bdx, bdy, bd = 0, -np.inf, 0.0, 0.0, 1.0
    for j in range(theta.shape[0] // 3):
        dx = x - theta[3 * j]
        dy = y - theta[3 * j + 1]
        d = np.sqrt(dx * dx + dy * dy)
        u = theta[3 * j + 2] - d + 0.5
        if u > ub:
            best, ub, bdx, bdy, bd = j, u, dx, dy, d
    return best, ub, bdx, bdy, bd


@njit(cache=True, nogil=True)
def _disc_model(theta: np.ndarray, gx: np.ndarray, gy: np.ndarray, model: np.ndarray) -> None:
    """Coverage of pixel centres (gx, gy) by the union of discs θ = (x1, y1, r1, …, xk, yk, rk):
    max over discs of clip(r_j − distance + ½, 0, 1) (a one-pixel ramp at the edge), written to
    ``model`` (n,) (compiled, numba; its derivatives are summed by `_normal_equations`). The
    union is also what a nearer sphere leaves visible of one it partly covers, and the discs
    may differ in size (a distractor is 0.7–1.3 times a marker)."""
    for i in range(gx.shape[0]):
        model[i] = min(max(_top_disc(theta, gx[i], gy[i])[1], 0.0), 1.0)


@njit(cache=True, nogil=True)
def _normal_equations(theta: np.ndarray, gx: np.ndarray, gy: np.ndarray, obs: np.ndarray,
                      jtj: np.ndarray, g: np.ndarray) -> float:
    """Residual f = model − obs of `_disc_model` at θ: returns fᵀf and writes JᵀJ (p, p) and
    Jᵀf (p,) in one pass. A pixel's row of J has at most three non-zero entries, and only on
    the ramp of the disc that gives the max: ∂/∂c = (p − c)/|p − c| for its centre and
    ∂/∂r = 1 for its radius, so the sums skip the (n, p) matrix."""
    p = theta.shape[0]
    jtj[:, :] = 0.0
    g[:] = 0.0
    cost = 0.0
    for i in range(gx.shape[0]):
        best, ub, bdx, bdy, bd = _top_disc(theta, gx[i], gy[i])
        f = min(max(ub, 0.0), 1.0) - obs[i]
        cost += f * f
        if 0.0 < ub < 1.0:
            dd = max(bd, 1e-9)
            ia, ib, ic = 3 * best, 3 * best + 1, 3 * best + 2
            ja, jb = bdx / dd, bdy / dd
            jtj[ia, ia] += ja * ja
            jtj[ia, ib] += ja * jb
            jtj[ia, ic] += ja
            jtj[ib, ib] += jb * jb
            jtj[ib, ic] += jb
            jtj[ic, ic] += 1.0
            g[ia] += ja * f
            g[ib] += jb * f
            g[ic] += f
    for a in range(p):  # the upper triangle was summed; mirror it
        for b in range(a + 1, p):
            jtj[b, a] = jtj[a, b]
    return cost


@njit(cache=True, nogil=True)
def _levenberg_marquardt(theta: np.ndarray, gx: np.ndarray, gy: np.ndarray, obs: np.ndarray,
                         iterations: int = 15) -> tuple[np.ndarray, float]:
    """Least-squares fit of `_disc_model` to ``obs`` from ``theta``: damped Gauss-Newton steps
    (JᵀJ + λ diag(JᵀJ)) δ = −Jᵀ f, λ shrunk after a step that lowers the cost and grown after
    one that does not. Returns (θ, RMS residual). Compiled (numba), with the normal equations
    summed over the edge pixels only (`_normal_equations`)."""
    n, p = gx.shape[0], theta.shape[0]
    jtj, g = np.empty((p, p)), np.empty(p)
    jtj2, g2 = np.empty((p, p)), np.empty(p)
    theta = theta.copy()
    cost = _normal_equations(theta, gx, gy, obs, jtj, g)
    lam = 1e-2
    for _ in range(iterations):
        a = jtj.copy()
        for c in range(p):
            a[c, c] += lam * (jtj[c, c] + 1e-9)
        try:
            step = np.linalg.solve(a, -g)
        except Exception:  # singular (numba raises LinAlgError)
            break
        cand = theta + step
        c2 = _normal_equations(cand, gx, gy, obs, jtj2, g2)
        if c2 < cost:
            small = cost - c2 < 1e-6 * cost
            theta, cost, lam = cand, c2, lam / 3
            jtj, jtj2 = jtj2, jtj
            g, g2 = g2, g
            if small:
                break
        else:
            lam *= 4
            if lam > 1e6:
                break
    return theta, float(np.sqrt(cost / n))


def _refine_cluster(xs, ys, cov, centres: np.ndarray, r: float | None, params: BlobParams) -> np.ndarray:
    """Fit a blob's disc solution to its light, and when the light is still not explained,
    fit one more disc (least squares on the coverage image).

    cov : (n,) observed coverage R / L of the blob's pixels (column xs, row ys)
    centres : (k, 2) current solution; r : its disc radius, or None (estimated from the area)
    Returns the accepted centres: for k ≥ 2 the discs refitted with a radius each when that
    lowers the RMS coverage residual below ``cluster_gain`` times the equal-disc one (the
    moments' split assumes equal discs), then the (k+1)-disc fit when it lowers the RMS
    below ``cluster_gain`` times the k-disc one, which itself exceeded ``cluster_rms``.
    """
    if r is None:
        r = float(np.sqrt(max(float(cov.sum()), 1.0) / (np.pi * len(centres))))
    return _fit_discs(xs.astype(np.int64), ys.astype(np.int64), cov.astype(np.float64),
                              np.ascontiguousarray(centres, dtype=np.float64), float(r),
                              float(params.cluster_rms), float(params.cluster_gain))


@njit(cache=True, nogil=True)
def _inside(theta, x0, y0, ww, hh, r_lo, r_hi) -> bool:
    """Every disc of θ centred inside the box (x0, y0, ww, hh) with a radius in [r_lo, r_hi]
    (comparisons with NaN fail, so a diverged fit is refused)."""
    for j in range(theta.shape[0] // 3):
        cx, cy, rj = theta[3 * j], theta[3 * j + 1], theta[3 * j + 2]
        if not (x0 <= cx <= x0 + ww and y0 <= cy <= y0 + hh and r_lo <= rj <= r_hi):
            return False
    return True


@njit(cache=True, nogil=True)
def _fit_discs(xs, ys, cov, centres, r, rms_limit, gain):
    """`_refine_cluster` compiled: the blob's coverage image on its bounding box grown by 2 px;
    for two or more discs a fit of their centres and radii started at the equal-disc solution,
    kept when its RMS residual is under ``gain`` times the old (equal discs: about 0.7, so the
    moments' split stays; a disc and one 0.7 or 1.5 times its size: 0.05) and every radius
    stays within ½–2× the start; then, when the RMS exceeds ``rms_limit``, a (k+1)-disc fit
    started at the worst-explained pixel, kept when its RMS is under ``gain`` times the old and
    every radius and centre lie inside the box."""
    x0, y0 = xs.min() - 2, ys.min() - 2
    hh, ww = ys.max() - y0 + 3, xs.max() - x0 + 3
    obs = np.zeros(hh * ww)
    for i in range(xs.shape[0]):
        obs[(ys[i] - y0) * ww + (xs[i] - x0)] = min(max(cov[i], 0.0), 1.2)
    gx, gy = np.empty(hh * ww), np.empty(hh * ww)
    for a in range(hh):
        for b in range(ww):
            gx[a * ww + b] = x0 + b + 0.5
            gy[a * ww + b] = y0 + a + 0.5
    k = centres.shape[0]
    theta = np.empty(3 * k)
    for j in range(k):
        theta[3 * j], theta[3 * j + 1], theta[3 * j + 2] = centres[j, 0], centres[j, 1], r
    model = np.empty(hh * ww)
    _disc_model(theta, gx, gy, model)
    resid = model - obs
    rms = np.sqrt(np.mean(resid * resid))
    if k >= 2:  # the split of the moments assumes equal discs: fit a radius to each
        fit, rms_fit = _levenberg_marquardt(theta, gx, gy, obs, 15)
        if rms_fit < gain * rms and _inside(fit, x0, y0, ww, hh, 0.5 * r, 2.0 * r):
            theta, rms = fit, rms_fit
            _disc_model(theta, gx, gy, model)  # the kept solution's coverage, for the worst pixel below
    if rms <= rms_limit:
        return theta.reshape(-1, 3)[:, :2].copy()
    worst = int(np.argmax(obs - model))  # the light the solution leaves unexplained
    start = np.empty(3 * k + 3)
    start[:3 * k] = theta
    start[3 * k], start[3 * k + 1], start[-1] = gx[worst], gy[worst], r * 0.95
    fit, rms_new = _levenberg_marquardt(start, gx, gy, obs, 15)
    if not rms_new < gain * rms or not _inside(fit, x0, y0, ww, hh, 1e-9, max(hh, ww)):
        return theta.reshape(-1, 3)[:, :2].copy()
    return fit.reshape(-1, 3)[:, :2].copy()


def _foreground(grey: np.ndarray, thr: float, background_px: int, half: np.ndarray | None):
    """The residual R on a crop of the image and its foreground's 8-connected blob labels
    (R > thr): (R (h', w') uint8, labels (h', w') int32, n_labels counting the background,
    x0, y0 the crop's top-left pixel), or None when no pixel is foreground.

    The full-size work (residual, threshold, labelling) is confined to the box around every
    level-2 pixel whose residual exceeds thr/4 (any blob of a few pixels shows there; a lone
    noise pixel need not), grown by 12 px — or to the whole frame when that box covers most
    of it. A single walker in a 640×480 frame needs about a tenth of the frame.
    """
    h, w = grey.shape
    if min(h, w) < 8 * _BG_SCALE:  # tiny image: no pyramid
        x0 = y0 = 0
        resid = cv2.subtract(grey, background(grey, background_px))
    else:
        q = _level2(grey, half)
        small = _opening_small(q, background_px)
        sh, sw = small.shape
        _, hot = cv2.threshold(cv2.subtract(q, small), 0.25 * thr, 255, cv2.THRESH_BINARY)
        pts = cv2.findNonZero(hot)
        if pts is None:
            return None
        bx, by, bw, bh = cv2.boundingRect(pts)
        qx0, qy0, qx1, qy1 = max(0, bx - 3), max(0, by - 3), min(sw, bx + bw + 3), min(sh, by + bh + 3)
        if (qx1 - qx0) * (qy1 - qy0) > 0.6 * sw * sh:
            qx0, qy0, qx1, qy1 = 0, 0, sw, sh
        x0, y0 = 4 * qx0, 4 * qy0
        bg = _upsample(small, qx0, qy0, qx1, qy1, w, h)
        resid = cv2.subtract(grey[y0:y0 + bg.shape[0], x0:x0 + bg.shape[1]], bg)  # saturating: R >= 0
    _, mask = cv2.threshold(resid, thr, 255, cv2.THRESH_BINARY)
    n, labels = cv2.connectedComponents(mask, connectivity=8, ltype=cv2.CV_32S)
    if n < 2:
        return None
    return resid, labels, n, x0, y0


@njit(cache=True, nogil=True)
def _blob_sums(resid: np.ndarray, labels: np.ndarray, n: int, x0: int, y0: int, w: int, h: int):
    """Per-blob sums over the foreground pixels of a residual crop, in one pass (compiled).

    ``resid`` (h', w') uint8 is R on the crop whose top-left pixel is (x0, y0) of the (w, h)
    image, ``labels`` (h', w') its blob labels (0: background) from 1 to n − 1. With pixel
    centres x = u + ½, y = v + ½ (image coordinates) and r = R at the pixel, returns per label
    (n,): the pixel count; the sums (8, n) Σr, Σx, Σy, Σr·x, Σr·y, Σr·x·x, Σr·y·y, Σr·x·y
    (taken row by row, left to right); whether a pixel lies on the image's border; and the
    bounding box (4, n) first column, first row, last column, last row in crop pixels.
    """
    hh, ww = labels.shape
    count = np.zeros(n, np.int64)
    sums = np.zeros((8, n))
    touching = np.zeros(n, np.bool_)
    box = np.empty((4, n), np.int64)
    box[0, :] = ww
    box[1, :] = hh
    box[2, :] = -1
    box[3, :] = -1
    for i in range(hh):
        y = (i + y0) + 0.5
        edge_row = i + y0 == 0 or i + y0 == h - 1
        for j in range(ww):
            k = labels[i, j]
            if k == 0:
                continue
            r = float(resid[i, j])
            x = (j + x0) + 0.5
            count[k] += 1
            rx, ry = r * x, r * y
            sums[0, k] += r
            sums[1, k] += x
            sums[2, k] += y
            sums[3, k] += rx
            sums[4, k] += ry
            sums[5, k] += rx * x
            sums[6, k] += ry * y
            sums[7, k] += rx * y
            if edge_row or j + x0 == 0 or j + x0 == w - 1:
                touching[k] = True
            box[0, k] = min(box[0, k], j)
            box[1, k] = min(box[1, k], i)
            box[2, k] = max(box[2, k], j)
            box[3, k] = max(box[3, k], i)
    return count, sums, touching, box


def _blob_pixels(resid: np.ndarray, labels: np.ndarray, k: int, box: np.ndarray, x0: int, y0: int):
    """One blob's pixels, row by row: image column and row (n,) int, R (n,) float64."""
    c0, r0, c1, r1 = (int(v) for v in box)
    rows, cols = np.nonzero(labels[r0:r1 + 1, c0:c1 + 1] == k)
    return cols + (c0 + x0), rows + (r0 + y0), resid[rows + r0, cols + c0].astype(np.float64)


def _split_multi(xs: np.ndarray, ys: np.ndarray, ws: np.ndarray, params: BlobParams) -> np.ndarray | None:
    """Centroids of the discs of a blob of several markers (pixel columns xs, rows ys, weights
    ws = R − thr/2), split at its distance-transform maxima; None when it has fewer than three
    separated maxima (then: one or two discs)."""
    x0, y0 = xs.min() - 1, ys.min() - 1
    comp = np.zeros((ys.max() - y0 + 2, xs.max() - x0 + 2), np.uint8)
    comp[ys - y0, xs - x0] = 1
    dist = cv2.distanceTransform(comp, cv2.DIST_L2, 5)
    peak = (dist >= cv2.dilate(dist, np.ones((3, 3), np.uint8))) & (dist >= params.split_ratio * dist.max())
    _, _, _, centres = cv2.connectedComponentsWithStats(peak.astype(np.uint8), connectivity=8)
    seeds = centres[1:, ::-1]  # (row, col): the mean pixel of each peak region
    keep = np.empty((0, 2))
    r = dist.max()  # seeds closer than a disc radius belong to one disc
    for s in seeds:
        if not len(keep) or (np.hypot(*(s - keep).T) >= r).all():
            keep = np.vstack([keep, s])
    if len(keep) < 3:
        return None
    seeds_xy = keep[:, ::-1] + [x0, y0]
    owner = np.argmin(((xs[:, None] - seeds_xy[None, :, 0]) ** 2 + (ys[:, None] - seeds_xy[None, :, 1]) ** 2), 1)
    out = []
    for k in range(len(keep)):
        m = owner == k
        s = ws[m].sum()
        if s > 0:
            out.append(((ws[m] * (xs[m] + 0.5)).sum() / s, (ws[m] * (ys[m] + 0.5)).sum() / s))
    return np.array(out).reshape(-1, 2)
