"""Labelling metrics (paper §4; docs/MODEL.md, "Metrics").

A part in a frame is *correct* when the labeller chose a candidate within ``radius`` pixels of
the part's true image position and the part is visible, or when it said "missing" and the part
is not visible. Otherwise it is one of:

* false accept — labelled missing but visible (present);
* false reject — a candidate chosen for a part that is not visible (absent);
* wrong label  — visible, and the chosen candidate is not within the radius.

label-by-label error = wrong parts / all parts; frame-by-frame error = frames with at least one
wrong part / all frames. "Modulo left/right swap" scores each frame against the truth and
against the truth with every left part exchanged for its right twin, and keeps the better
(a side view cannot tell left from right, paper §4.3).

"Modulo the mirror image" is the same with the truth of the body's mirror image through the
image plane, which projects onto exactly the same dots. Mirroring exchanges each left part's
position with its right twin's, as the swap does, and it reverses depth, so a marker hidden
behind a nearer one comes in front of it. The truth does not say which marker hides which: a
marker it marks not visible and the nearest visible marker, when that lies within 2 · ``radius``
(overlapping discs), exchange their visibility, and then the parts take their twins' positions
and visibility. In a side view the hips (and the shoulders) overlap, the near one visible: the
plain swap scores the labels against a body with left and right renamed but the same side in
front, which no body projecting to those dots is, and a labelling exactly right for the mirror
image is counted wrong at the hips or shoulders in every frame. Elsewhere the two agree. (On
projected synthetic walks at 100 and 200 px/m, 0–180°, with the renderer's rule for hidden
markers and 0.03 m spheres, this gives the projection of the mirrored body exactly; at 400
px/m, whose spheres are 12 px, it needs ``radius`` scaled with the person, 6 px.)

"Hidden found" (an extra figure; the paper's errors above are unchanged) also counts as correct
a part that is not visible but that the labeller put within ``radius`` of its true position: a
marker more than half behind a nearer sphere is not visible by the truth's rule, yet the
detector often still finds it (two overlapping discs are split into two centroids), and
labelling it where it is is not a mistake a user would see. A candidate near a hidden part is
the same blob as its occluder's only when the two are within the radius of each other; the
occluder then has no candidate and is still counted wrong.

The floor of `evaluate_detections` (``label_error_floor``) is the lowest label-by-label error
any labelling of a candidates file can have: in each frame the visible markers that a maximum
matching to distinct candidates within ``radius`` leaves out are wrong whatever the labeller
does (a part takes one candidate, a candidate one part); hidden parts can be said missing.

Frames are matched by their numbers (``frame_numbers`` of the labels or candidates and of the
truth); frames only one side holds are not scored, and are counted in the result
(``frames_only_in_labels``, ``frames_only_in_truth``) and in its note. No frame in common is an
error.
"""

from __future__ import annotations

import numpy as np

from ..body import LEFT_RIGHT_SWAP, PARTS
from ..errors import BiomotionError
from ..tracks import Labels, Truth, match_frames

__all__ = ["evaluate_labels", "format_report", "evaluate_detections", "format_detection_report", "mirror_truth"]


def _outcomes(chosen_xy: np.ndarray, labelled_missing: np.ndarray, truth_xy: np.ndarray,
              visible: np.ndarray, radius: float) -> dict:
    with np.errstate(invalid="ignore"):
        dist = np.linalg.norm(chosen_xy - truth_xy, axis=-1)
    near = dist <= radius
    false_accept = labelled_missing & visible
    false_reject = ~labelled_missing & ~visible
    wrong_label = ~labelled_missing & visible & ~near
    return {"false_accept": false_accept, "false_reject": false_reject, "wrong_label": wrong_label,
            "wrong": false_accept | false_reject | wrong_label, "hidden_found": false_reject & near}


def mirror_truth(xy: np.ndarray, visible: np.ndarray, *, radius: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    """The truth of the mirror image (see the module docstring).

    Parameters
    ----------
    xy : ndarray (T, 16, 2), true image positions (px; NaN where there is none)
    visible : ndarray (T, 16) bool
    radius : match radius, px: a hidden marker and its nearest visible one within 2 · radius
        exchange their visibility

    Returns
    -------
    (xy, visible) of the mirror image, same shapes.
    """
    swap = np.array(LEFT_RIGHT_SWAP)
    placed = ~np.isnan(xy[..., 0])
    with np.errstate(invalid="ignore"):
        dist = np.linalg.norm(xy[:, :, None] - xy[:, None], axis=-1)        # (T, N, N)
    dist = np.where((visible & placed)[:, None, :], dist, np.inf)          # to visible markers only
    nearest = np.argmin(dist, axis=2)
    near_d = np.take_along_axis(dist, nearest[..., None], 2)[..., 0]
    hidden = placed & ~visible & (near_d <= 2 * radius)
    flip = hidden.copy()
    t, i = np.nonzero(hidden)
    flip[t, nearest[t, i]] = True
    return xy[:, swap], (visible ^ flip)[:, swap]


def _best_of(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per frame the fewer wrong parts of two scorings (T, n) bool: (wrong per frame, per part)."""
    use_b = b.sum(1) < a.sum(1)
    return np.minimum(a.sum(1), b.sum(1)), np.where(use_b[:, None], b, a)


def evaluate_labels(labels: Labels, truth: Truth, *, radius: float = 3.0) -> dict:
    """Compare a labelling with the truth; return a dict of metrics (rates in [0, 1]).

    Frames present in both files are scored, over the parts the labeller covered.
    """
    _check_radius(radius)
    il, it, only_l, only_t, note = _matched(labels.frame_numbers, truth.frame_numbers, "labels")
    n_frames = len(il)
    cols = np.flatnonzero(labels.labelled)
    chosen = labels.values[il, :, :2]
    miss = labels.candidate[il] < 0
    vis = truth.visible[it]
    txy = truth.xy[it]
    out = _outcomes(chosen[:, cols], miss[:, cols], txy[:, cols], vis[:, cols], radius)
    swap = np.array(LEFT_RIGHT_SWAP)
    # Swapped truth: part n is compared with the truth of its twin.
    out_sw = _outcomes(chosen[:, cols], miss[:, cols], txy[:, swap][:, cols], vis[:, swap][:, cols], radius)
    mxy, mvis = mirror_truth(txy, vis, radius=radius)
    out_mi = _outcomes(chosen[:, cols], miss[:, cols], mxy[:, cols], mvis[:, cols], radius)
    wrong = out["wrong"]
    found_hidden = out["hidden_found"]
    wrong_found = wrong & ~found_hidden
    per_frame = wrong.sum(1)
    per_frame_sw, wrong_mod = _best_of(wrong, out_sw["wrong"])
    per_frame_mi, wrong_mi = _best_of(wrong, out_mi["wrong"])
    per_frame_mi_found, _ = _best_of(wrong_found, out_mi["wrong"] & ~out_mi["hidden_found"])
    n_parts = len(cols)
    total = n_frames * n_parts
    res = {
        "frames": int(n_frames), "frames_only_in_labels": only_l, "frames_only_in_truth": only_t,
        "parts": [PARTS[c] for c in cols], "radius_px": radius,
        "label_error": float(per_frame.sum() / total), "frame_error": float((per_frame > 0).mean()),
        "label_error_mod_swap": float(per_frame_sw.sum() / total),
        "frame_error_mod_swap": float((per_frame_sw > 0).mean()),
        "label_error_mirror": float(per_frame_mi.sum() / total),
        "frame_error_mirror": float((per_frame_mi > 0).mean()),
        "label_error_mirror_hidden_found": float(per_frame_mi_found.sum() / total),
        "frame_error_mirror_hidden_found": float((per_frame_mi_found > 0).mean()),
        "hidden_found": int(found_hidden.sum()),
        "label_error_hidden_found": float(wrong_found.sum() / total),
        "frame_error_hidden_found": float(wrong_found.any(1).mean()),
        "false_accept": int(out["false_accept"].sum()), "false_reject": int(out["false_reject"].sum()),
        "wrong_label": int(out["wrong_label"].sum()),
        "false_accept_rate": float(out["false_accept"].sum() / total),
        "false_reject_rate": float(out["false_reject"].sum() / total),
        "wrong_label_rate": float(out["wrong_label"].sum() / total),
        "visible_fraction": float(vis[:, cols].mean()),
        "per_part_error": {PARTS[c]: float(wrong[:, n].mean()) for n, c in enumerate(cols)},
        "per_part_error_mod_swap": {PARTS[c]: float(wrong_mod[:, n].mean()) for n, c in enumerate(cols)},
        "per_part_error_mirror": {PARTS[c]: float(wrong_mi[:, n].mean()) for n, c in enumerate(cols)},
        **{f"per_part_{kind}": {PARTS[c]: float(out[kind][:, n].mean()) for n, c in enumerate(cols)}
           for kind in ("false_accept", "false_reject", "wrong_label")},
    }
    if note:
        res["note"] = note
    return res


def _check_radius(radius: float) -> None:
    if not (np.isfinite(radius) and radius > 0):
        raise BiomotionError(f"radius must be a positive number, got {radius}", params=("radius",))


def _span(numbers: np.ndarray) -> str:
    return f"{numbers[0]}–{numbers[-1]}" if len(numbers) else "none"


def _matched(a: np.ndarray, truth: np.ndarray, what: str):
    """Indices of the frames ``a`` and the truth share; counts of the others; a note on them."""
    ia, it, only_a, only_t = match_frames(a, truth)
    if len(ia) == 0:
        raise BiomotionError(f"no frame numbers in common between the {what} (frames {_span(a)}) "
                             f"and the truth (frames {_span(truth)})")
    parts = []
    if only_a:
        parts.append(f"{only_a} frame(s) of the {what} have no truth")
    if only_t:
        parts.append(f"{only_t} frame(s) of the truth have no {what}")
    note = "; ".join(parts) + f": scoring the {len(ia)} frames both hold" if parts else ""
    return ia, it, int(only_a), int(only_t), note


def format_report(r: dict) -> str:
    """A readable table of `evaluate_labels` results."""
    lines = [f"frames {r['frames']}, parts {len(r['parts'])}, radius {r['radius_px']:g} px, "
             f"visible {r['visible_fraction']:.1%}"]
    if r.get("note"):
        lines.append("note: " + r["note"])
    lines += [
        f"{'':24s}{'label-by-label':>16s}{'frame-by-frame':>16s}",
        f"{'error':24s}{r['label_error']:>16.2%}{r['frame_error']:>16.2%}",
        f"{'error mod L/R swap':24s}{r['label_error_mod_swap']:>16.2%}{r['frame_error_mod_swap']:>16.2%}",
        f"{'error mod mirror image':24s}{r['label_error_mirror']:>16.2%}{r['frame_error_mirror']:>16.2%}",
        f"{'error, hidden found ok':24s}{r['label_error_hidden_found']:>16.2%}{r['frame_error_hidden_found']:>16.2%}"
        f"   ({r['hidden_found']} hidden parts labelled where they are)",
        f"{'  and mod mirror image':24s}{r['label_error_mirror_hidden_found']:>16.2%}"
        f"{r['frame_error_mirror_hidden_found']:>16.2%}",
        f"false accept {r['false_accept']} ({r['false_accept_rate']:.2%})   "
        f"false reject {r['false_reject']} ({r['false_reject_rate']:.2%})   "
        f"wrong label {r['wrong_label']} ({r['wrong_label_rate']:.2%})",
        f"{'part':16s}{'error':>10s}{'mod swap':>10s}{'mirror':>10s}",
    ]
    for p, e in r["per_part_error"].items():
        lines.append(f"{p:16s}{e:>10.2%}{r['per_part_error_mod_swap'][p]:>10.2%}{r['per_part_error_mirror'][p]:>10.2%}")
    return "\n".join(lines)


def evaluate_detections(cands, truth: Truth, *, radius: float = 3.0) -> dict:
    """Score candidates against the visible markers of the truth.

    A visible marker is *found* when some candidate lies within ``radius`` px; markers whose
    nearest candidate is also the nearest of another visible marker count as *merged*. A
    candidate within ``radius`` of no visible marker is *spurious*. Position and velocity errors
    are over found markers (their nearest candidate), in px and px/frame.

    ``label_error_floor`` is the lowest label-by-label error (`evaluate_labels`, over the
    truth's parts) that any labelling of these candidates can have: a part can take one
    candidate and a candidate one part, so in each frame at most as many visible markers can
    be labelled right as a maximum matching of visible markers to distinct candidates within
    ``radius`` pairs (scipy's assignment solver); the others (``unservable_markers``: not
    found, or sharing the only near candidate with another marker) are wrong whatever the
    labeller does, and a hidden part costs nothing (it can be said missing). The labelling that
    takes such a matching and leaves the rest missing reaches it.
    """
    _check_radius(radius)
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial import cKDTree

    ic, itr, only_c, only_t, note = _matched(cands.frame_numbers, truth.frame_numbers, "candidates")
    n_frames = len(ic)
    found = visible = merged = spurious = unservable = 0
    pos_err, vel_err = [], []
    for k, t in zip(ic.tolist(), itr.tolist()):
        c = cands.frames[k]
        vis = np.flatnonzero(truth.visible[t])
        visible += len(vis)
        if len(c) == 0:
            unservable += len(vis)
            continue
        txy = truth.xy[t, vis]
        if len(vis):
            d, j = cKDTree(c[:, :2]).query(txy)
            ok = d <= radius
            found += int(ok.sum())
            pos_err.extend(d[ok])
            vel_err.extend(np.linalg.norm(c[j[ok], 2:] - truth.v[t, vis[ok]], axis=1))
            uniq, cnt = np.unique(j[ok], return_counts=True)
            merged += int(cnt[cnt > 1].sum())
            near = np.linalg.norm(txy[:, None] - c[None, :, :2], axis=2) <= radius
            rows, cols = linear_sum_assignment(near, maximize=True)
            unservable += len(vis) - int(near[rows, cols].sum())
            dc, _ = cKDTree(txy).query(c[:, :2])
            spurious += int((dc > radius).sum())
        else:
            spurious += len(c)
    pos_err, vel_err = np.array(pos_err), np.array(vel_err)

    def q(a, p):
        return float(np.percentile(a, p)) if len(a) else float("nan")

    return {"frames": int(n_frames), "frames_only_in_candidates": only_c, "frames_only_in_truth": only_t,
            **({"note": note} if note else {}), "visible_markers": int(visible), "found": int(found),
            "recall": found / visible if visible else float("nan"), "merged_markers": int(merged),
            "unservable_markers": int(unservable),
            "label_error_floor": unservable / (n_frames * truth.xy.shape[1]) if n_frames else float("nan"),
            "spurious_per_frame": spurious / n_frames if n_frames else 0.0,
            "candidates_per_frame": float(np.mean([len(cands.frames[k]) for k in ic])),
            "position_error_median_px": q(pos_err, 50), "position_error_p95_px": q(pos_err, 95),
            "velocity_error_median_px_per_frame": q(vel_err, 50), "velocity_error_p95_px_per_frame": q(vel_err, 95),
            "radius_px": radius}


def format_detection_report(r: dict) -> str:
    return "\n".join([
        f"frames {r['frames']}, visible markers {r['visible_markers']}, radius {r['radius_px']:g} px",
        *(["note: " + r["note"]] if r.get("note") else []),
        f"recall {r['recall']:.3%} ({r['found']} found), merged markers {r['merged_markers']}",
        f"lowest label error any labelling can reach {r['label_error_floor']:.3%} "
        f"({r['unservable_markers']} visible markers without a candidate of their own within the radius)",
        f"candidates per frame {r['candidates_per_frame']:.2f}, spurious per frame {r['spurious_per_frame']:.2f}",
        f"position error median {r['position_error_median_px']:.3f} px, 95th {r['position_error_p95_px']:.3f} px",
        f"velocity error median {r['velocity_error_median_px_per_frame']:.3f} px/frame, "
        f"95th {r['velocity_error_p95_px_per_frame']:.3f} px/frame",
    ])
