"""Markers the body hides: of two twins labelled on candidates too close together, the farther is hidden.

A marker is *visible* when no more than half of its disc is covered by a nearer sphere (the
renderer's rule and the truth's, `biomotion.camera.hidden_markers`; a camera's too). For two
markers of one radius r whose image centres lie d apart, the covered fraction of either is the
lens area of the two discs over π r²,

    f(d) = (2 r² acos(d / 2r) − (d / 2) √(4r² − d²)) / (π r²),

which falls from 1 at d = 0 to ½ at d = `HALF_COVER_RATIO` · r (0.808 r) and to 0 at d = 2r.
So wherever two markers' centres lie closer than 0.808 r, the farther of them is hidden, and the
truth calls it not visible: the right label for it is "missing".

The detector does not know that: two overlapping discs make one blob, and it splits a blob the
size of two markers into two centroids (`biomotion.detect.blobs`), which lie within a pixel of
the two centres even when one disc covers most of the other. The DP then gives both candidates
to the two parts, and the farther part counts as a false reject in every such frame. Seen from
a side, the hips, the shoulders, the elbows and the wrists of the two sides pass one behind the
other in every stride; seen from the front or the back, the ankle and the toe base do (the
twins of `biomotion.label.fullbody.nearer_pairs`).

`hide_covered_twins` labels the farther part of such a pair missing: where both twins are
labelled on candidates less than 0.808 r apart, r being the markers' radius in image pixels, the
part the component's view puts farther from the camera (`nearer_pairs`: at subject-relative
azimuth a the subject's right axis points towards the camera by cos a and its forward axis by
sin a) gets "missing". Pairs are judged only where the view is more than 15° from square to
their axis (|cos a| or |sin a| above sin 15°): nearer square, the two lie at about one depth
and their discs do not overlap in a walk (the shoulders seen from the front are 0.36 m apart).
The radius is the training markers' (`marker_radius_px`: 0.03 m spheres at 200 px/m for the
default model, 6 px), times the window's scale.

Measured on the tuning videos of `benchmarks/any_view.py --tune` (walk 61 at every 15°,
walk-turns 62 and dance 63 at 0, 90, 180, 270°, through `biomotion run`, the step applied to
the labels it wrote): the mean label error modulo the mirror image went from 4.35% to 3.55%
(walk 61 at 0° 7.50% → 3.66%, at 180° 9.44% → 5.47%, at 90° 1.81% → 0.38%); 30° from square
instead of 15°, 3.66%; the distance 4.0 or 5.5 px instead of 4.85, 3.86% and 3.82%.
"""

from __future__ import annotations

import numpy as np

from ..body import PART_INDEX
from .fullbody import nearer_pairs

__all__ = ["HALF_COVER_RATIO", "DEFAULT_MARKER_RADIUS_PX", "SQUARE_DEG", "hide_covered_twins", "marker_radius_px"]

#: d / r at which one of two discs of radius r, centres d apart, covers half of the other.
HALF_COVER_RATIO = 0.8079455065990344
#: The markers' radius in the default model's pixels: 0.03 m spheres (synth's) at 200 px/m.
DEFAULT_MARKER_RADIUS_PX = 6.0
#: Within this many degrees of square to a pair's axis, the pair is not judged.
SQUARE_DEG = 15.0


def marker_radius_px(provenance: dict) -> float:
    """The training markers' radius in a model's pixels, from its (or its mixture's) provenance.

    The radius is the occlusion radius it was trained with (``side_occlusion_radius_m``, else
    ``occlusion_radius_m``), else synth's default sphere (0.03 m), times its ``px_per_m``; the
    default model's settings sit under ``settings``. Without ``px_per_m`` (a model trained on
    truth files), `DEFAULT_MARKER_RADIUS_PX`.
    """
    from ..render.settings import SynthSettings

    settings = provenance.get("settings", provenance) if isinstance(provenance, dict) else {}
    px = settings.get("px_per_m")
    if not isinstance(px, (int, float)) or not px > 0:
        return DEFAULT_MARKER_RADIUS_PX
    r = settings.get("side_occlusion_radius_m") or settings.get("occlusion_radius_m") or SynthSettings.radius_m
    return float(r) * float(px)


def hide_covered_twins(candidate: np.ndarray, values: np.ndarray, *, azimuth: float | None,
                       radius_px: float, parts: tuple[str, ...]) -> int:
    """Label missing the farther of two twins labelled on candidates closer than 0.808 radii (in place).

    Parameters
    ----------
    candidate : ndarray (T, 16) int, candidate per part (−1 missing), over `biomotion.body.PARTS`
    values : ndarray (T, 16, 4), the chosen candidates' (x, y, vx, vy), image pixels (NaN where missing)
    azimuth : the labelling component's subject-relative view azimuth, degrees (None: unknown,
        nothing done)
    radius_px : the markers' radius in image pixels (the training markers' times the frames' scale)
    parts : the model's parts (the pairs judged are those it holds)

    Returns
    -------
    int, the number of parts labelled missing.
    """
    if azimuth is None or not radius_px > 0 or not len(candidate):
        return 0
    within = HALF_COVER_RATIO * radius_px
    hidden = 0
    for near, far in nearer_pairs(parts, azimuth, square=SQUARE_DEG):
        n, f = PART_INDEX[parts[near]], PART_INDEX[parts[far]]
        both = (candidate[:, n] >= 0) & (candidate[:, f] >= 0)
        gap = np.linalg.norm(values[:, n, :2] - values[:, f, :2], axis=1)
        covered = np.flatnonzero(both & (gap < within))
        candidate[covered, f] = -1
        values[covered, f] = np.nan
        hidden += len(covered)
    return hidden
