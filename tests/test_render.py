import json
import resource

import numpy as np
import pytest

from biomotion.body import PART_INDEX
from biomotion.camera import OrthoCamera
from biomotion.motion import Motion, synthesize, write_motion_csv
from biomotion.camera import disc_coverage
from biomotion.render.synth import SynthSettings, SyntheticVideo
from biomotion.video import read_video_frames
from biomotion.tracks import read_truth

from conftest import run_cli


def _centroid(img, x, y, r):
    x0, y0 = int(np.floor(x - r)), int(np.floor(y - r))
    x1, y1 = int(np.ceil(x + r)) + 1, int(np.ceil(y + r)) + 1
    roi = img[y0:y1, x0:x1].astype(float)
    bg = np.median(img)
    w = np.clip(roi - bg, 0, None)
    yy, xx = np.mgrid[y0:y1, x0:x1]
    return (w * (xx + 0.5)).sum() / w.sum(), (w * (yy + 0.5)).sum() / w.sum()


@pytest.mark.parametrize("az,el", [(0, 0), (45, 0), (90, 0), (30, 25)])
def test_rendered_centroids_on_lossless_video(tmp_path, az, el):
    out = tmp_path / "v.mkv"
    code, _, err = run_cli("synth", "--motion", "walk", "--seed", "2", "--frames", "40", "--azimuth", az,
                           "--elevation", el, "--px-per-m", "200", "--follow", "--noise", "0", "--out", out)
    assert code == 0, err
    truth = read_truth(tmp_path / "v.truth.csv")
    frames = list(read_video_frames(out))
    assert len(frames) == 40
    r_px = 0.03 * 200
    errs = []
    for t, img in enumerate(frames):
        xy = truth.xy[t]
        for n in range(16):
            if not truth.visible[t, n]:
                continue
            d = np.linalg.norm(xy - xy[n], axis=1)
            d[n] = np.inf
            if d.min() < 2 * r_px + 7:  # a neighbour (with its glow) would enter the window
                continue
            cx, cy = _centroid(img, *xy[n], r_px + 2.5)
            errs.append(np.hypot(cx - xy[n, 0], cy - xy[n, 1]))
    errs = np.array(errs)
    assert len(errs) > 300
    assert np.median(errs) <= 0.3 and errs.max() <= 1.0, (np.median(errs), errs.max())


def test_occluded_marker_is_not_visible():
    pos = synthesize("walk", n_frames=3).positions.copy()
    # put the left wrist exactly behind the right wrist as seen from azimuth 0 (camera on +Z)
    pos[:, PART_INDEX["left_wrist"]] = pos[:, PART_INDEX["right_wrist"]] - [0, 0, 0.2]
    # and the left elbow slightly off the right elbow: 40% covered only
    pos[:, PART_INDEX["left_elbow"]] = pos[:, PART_INDEX["right_elbow"]] + [0.035, 0, -0.2]
    v = SyntheticVideo(Motion(pos, 60.0), OrthoCamera(azimuth=0, px_per_m=200, follow=True), SynthSettings(noise=0))
    assert not v.truth.visible[:, PART_INDEX["left_wrist"]].any()
    assert v.truth.visible[:, PART_INDEX["right_wrist"]].all()
    assert v.truth.visible[:, PART_INDEX["left_elbow"]].all()
    # from the other side the right wrist is the hidden one
    v2 = SyntheticVideo(Motion(pos, 60.0), OrthoCamera(azimuth=180, px_per_m=200, follow=True), SynthSettings(noise=0))
    assert not v2.truth.visible[:, PART_INDEX["right_wrist"]].any()
    assert v2.truth.visible[:, PART_INDEX["left_wrist"]].all()


def test_sphere_coverage_area_and_antialiasing():
    """One sphere of radius r px covers pi r^2 pixels (sum of coverage / 255), with soft edges."""
    from biomotion.render.scene import MarkerRenderer

    cam = OrthoCamera(azimuth=30, px_per_m=200, width=160, height=120)
    with MarkerRenderer(cam, 2, [0.03, 0.05]) as rend:
        cov = rend.render(np.array([[0.1, 0.9, 0.0], [-0.1, 0.9, 0.0]]), np.array([0.0, 0.9, 0.0]), np.ones(2, bool))
        boxes = rend.last_boxes
    left, right = cov[:, :80].astype(float), cov[:, 80:].astype(float)
    # azimuth 30 puts x=+0.1 m on the image's right half
    assert right.sum() / 255 == pytest.approx(np.pi * 6.0 ** 2, rel=0.03)
    assert left.sum() / 255 == pytest.approx(np.pi * 10.0 ** 2, rel=0.03)
    edge = (cov > 0) & (cov < 255)
    assert edge.sum() > 30  # MSAA: partially covered pixels along the silhouettes
    inside = np.zeros(cov.shape, bool)
    for x0, y0, x1, y1 in boxes:
        inside[y0:y1, x0:x1] = True
    assert cov[~inside].max() == 0 and len(boxes) == 2


def test_compose_in_boxes_equals_full_frame():
    """Blending only inside the renderer's boxes gives the full-frame blend (overlaps, borders)."""
    m = synthesize("dance", seed=3, n_frames=30)
    cam = OrthoCamera(azimuth=45, px_per_m=200, width=320, height=400, follow=True)
    v = SyntheticVideo(m, cam, SynthSettings(noise=6, texture=True, distractors=25, glow_px=1.0, seed=4))
    worst = 0
    with v.renderer() as rend:
        for t in range(30):
            cov, boxes = v.render_coverage(rend, t)
            worst = max(worst, int(np.abs(v.compose(cov, t).astype(int) - v.compose(cov, t, boxes=boxes)).max()))
    assert worst <= 1  # float rounding of the blur on a smaller region


def test_disc_coverage_values():
    z = np.zeros(2)
    assert disc_coverage(z, 1.0, z, 1.0) == pytest.approx(1.0)
    assert disc_coverage(z, 1.0, np.array([2.0, 0]), 1.0) == pytest.approx(0.0)
    assert disc_coverage(z, 2.0, z, 1.0) == pytest.approx(0.25)
    # equal discs half covered at centre distance ~0.8079 r
    assert disc_coverage(z, 1.0, np.array([0.8079, 0]), 1.0) == pytest.approx(0.5, abs=1e-3)


def test_same_seed_same_files(tmp_path):
    args = ["--motion", "walk", "--seed", "4", "--frames", "20", "--azimuth", "45", "--follow", "--texture",
            "--distractors", "5", "--dropout", "0.05", "--noise", "8", "--flicker", "0.05"]
    assert run_cli("synth", *args, "--out", tmp_path / "a.mkv")[0] == 0
    assert run_cli("synth", *args, "--out", tmp_path / "b.mkv")[0] == 0
    assert (tmp_path / "a.truth.csv").read_bytes() == (tmp_path / "b.truth.csv").read_bytes()
    fa, fb = list(read_video_frames(tmp_path / "a.mkv")), list(read_video_frames(tmp_path / "b.mkv"))
    assert len(fa) == 20 and all(np.array_equal(x, y) for x, y in zip(fa, fb))
    meta = json.loads((tmp_path / "a.json").read_text())
    assert meta["settings"]["seed"] == 4 and meta["view"]["azimuth"] == 45 and meta["view"]["relative"]
    # the world angle recorded is the relative one turned by the subject's facing (about +X here)
    assert meta["camera"]["azimuth"] == pytest.approx(45 + meta["view"]["facing_deg"] - 90)
    assert abs(meta["view"]["facing_deg"] - 90) < 5
    # another seed changes the pixels
    assert run_cli("synth", *args[:2], "--seed", "5", *args[4:], "--out", tmp_path / "c.mkv")[0] == 0
    assert not np.array_equal(list(read_video_frames(tmp_path / "c.mkv"))[0], fa[0])


def test_truth_equals_project(tmp_path):
    args = ["--motion", "walk", "--frames", "30", "--azimuth", "30", "--elevation", "10", "--px-per-m", "150"]
    run_cli("synth", *args, "--out", tmp_path / "v.mp4")
    run_cli("project", *args, "--out", tmp_path / "p.csv")
    a, b = read_truth(tmp_path / "v.truth.csv"), read_truth(tmp_path / "p.csv")
    np.testing.assert_array_equal(a.xy, b.xy)
    np.testing.assert_array_equal(a.v, b.v)


def test_flags_change_what_they_say(tmp_path):
    base = ["--motion", "walk", "--frames", "10", "--azimuth", "45", "--follow"]
    run_cli("synth", *base, "--noise", "0", "--out", tmp_path / "clean.mkv")
    run_cli("synth", *base, "--noise", "10", "--out", tmp_path / "noisy.mkv")
    run_cli("synth", *base, "--dropout", "0.5", "--out", tmp_path / "drop.mkv")
    clean, noisy = next(read_video_frames(tmp_path / "clean.mkv")), next(read_video_frames(tmp_path / "noisy.mkv"))
    corner = (slice(0, 60), slice(0, 60))
    assert clean[corner].std() < 0.5 and 8 < noisy[corner].std() < 12
    assert read_truth(tmp_path / "drop.truth.csv").visible.mean() < 0.7


def test_sources_render(tmp_path, mocap_dir):
    m = synthesize("dance", seed=1, n_frames=8)
    write_motion_csv(m, tmp_path / "m.csv")
    bvh = mocap_dir / "bandai-namco-1" / "dataset-1_walk_normal_001.bvh"
    for src in ["happy-walk", str(tmp_path / "m.csv"), str(bvh)]:
        code, out, err = run_cli("synth", "--motion", src, "--frames", "8", "--azimuth", "45", "--follow",
                                 "--px-per-m", "150", "--out", tmp_path / "s.mp4")
        assert code == 0, err
        t = read_truth(tmp_path / "s.truth.csv")
        assert t.n_frames == 8 and t.visible.mean() > 0.7
        assert len(list(read_video_frames(tmp_path / "s.mp4"))) == 8


def test_shader_cache_stays_tiny():
    m = synthesize("walk", n_frames=300)
    v = SyntheticVideo(m, OrthoCamera(azimuth=45, follow=True), SynthSettings(noise=0, glow_px=0))
    rss0 = None
    for t, _ in enumerate(v.frames()):
        if t == 50:
            rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    assert v.program_count <= 2
    growth_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) / 1024
    assert growth_mb < 50  # broken cache: ~3 MB a frame, ~750 MB here


@pytest.mark.parametrize("args,match", [
    (["--motion", "jog"], "unknown motion"),
    (["--motion", "walk", "--size", "12x"], "bad size"),
    (["--motion", "walk", "--radius", "-0.1"], "radius"),
    (["--motion", "walk", "--codec", "ffv1"], "cannot be written"),
    (["--motion", "walk", "--dropout", "2"], "dropout"),
])
def test_synth_errors(tmp_path, args, match):
    code, out, err = run_cli("synth", *args, "--frames", "3", "--azimuth", "0", "--out", tmp_path / "x.mp4")
    assert code == 2 and match in err and "Traceback" not in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_synth_without_osmesa(tmp_path, monkeypatch):
    import biomotion.render.scene as scene
    monkeypatch.setattr(scene, "osmesa_available", lambda: False)
    code, out, err = run_cli("synth", "--motion", "walk", "--frames", "3", "--azimuth", "0", "--out", tmp_path / "x.mp4")
    assert code == 2 and "libOSMesa" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_failure_mid_render_leaves_no_files(tmp_path, monkeypatch):
    from biomotion.render.synth import write_synthetic_video

    v = SyntheticVideo(synthesize("walk", n_frames=20), OrthoCamera(azimuth=45, follow=True), SynthSettings())
    real = SyntheticVideo.render_coverage

    def failing(self, rend, t):
        if t == 5:
            raise RuntimeError("renderer died")
        return real(self, rend, t)

    monkeypatch.setattr(SyntheticVideo, "render_coverage", failing)
    with pytest.raises(RuntimeError, match="renderer died"):
        write_synthetic_video(v, tmp_path / "x.mp4", progress=False)
    assert list(tmp_path.iterdir()) == []


def test_hidden_markers_hides_only_the_farther_of_two_overlapping_markers():
    from biomotion.camera import hidden_markers

    xy = np.array([[[100.0, 100.0], [100.5, 100.0], [140.0, 100.0]]])  # markers 0, 1 overlap; 2 is apart
    depth = np.array([[1.0, 2.0, 0.0]])
    assert hidden_markers(xy, depth, 6.0).tolist() == [[False, True, False]]
    assert hidden_markers(xy, depth[:, [1, 0, 2]], 6.0).tolist() == [[True, False, False]]
    xy[0, 1] = [110.0, 100.0]  # now 10 px apart: under half covered
    assert not hidden_markers(xy, depth, 6.0).any()
