import numpy as np
import pytest

from biomotion.body import PART_INDEX
from biomotion.corrupt import corrupt
from biomotion.motion import Motion, write_motion_csv
from biomotion.tracks import read_candidates, read_truth

from conftest import run_cli

W, H, S = 640, 480, 100.0
A = np.sqrt(0.5)


def _motion():
    pos = np.zeros((3, 16, 3))
    pos[:, :, 1] = 1.0
    pos[:, PART_INDEX["head"]] = (0, 2.0, 0)
    pos[:, PART_INDEX["left_foot"]] = (0, 0.0, 0)
    pos[:, PART_INDEX["left_hip"]] = (-0.1, 1.0, 0)
    pos[:, PART_INDEX["right_hip"]] = (0.1, 1.0, 0)
    for t in range(3):
        pos[t, PART_INDEX["left_wrist"]] = (0.3 + 0.01 * t, 1.2, 0.4)
    return Motion(pos, 50.0)


@pytest.mark.parametrize("az,el,expect", [
    (0, 0, (W / 2 + S * 0.3, H / 2 - S * 0.2)),
    (90, 0, (W / 2 - S * 0.4, H / 2 - S * 0.2)),
    (45, 0, (W / 2 - S * 0.1 * A, H / 2 - S * 0.2)),
    (0, 30, (W / 2 + S * 0.3, H / 2 - S * (0.2 * np.cos(np.pi / 6) - 0.4 * 0.5))),
])
def test_project_known_points(tmp_path, az, el, expect):
    write_motion_csv(_motion(), tmp_path / "m.csv")
    code, out, err = run_cli("project", "--motion", tmp_path / "m.csv", "--azimuth", az, "--elevation", el,
                             "--px-per-m", S, "--size", f"{W}x{H}", "--world-azimuth", "--out", tmp_path / "t.csv")
    assert code == 0, err
    truth = read_truth(tmp_path / "t.csv")
    w = PART_INDEX["left_wrist"]
    np.testing.assert_allclose(truth.xy[0, w], expect, atol=1e-6)
    # velocity: +1 cm/frame along X; image vx = S * 0.01 * (X . right)
    right_x = {0: 1.0, 90: 0.0, 45: A}[az]
    np.testing.assert_allclose(truth.v[:, w, 0], S * 0.01 * right_x, atol=1e-6)
    np.testing.assert_allclose(truth.v[:, w, 1], 0.0, atol=1e-6)
    assert truth.visible.all()


def test_follow_keeps_pelvis_centred(tmp_path):
    code, _, err = run_cli("project", "--motion", "walk", "--frames", "120", "--azimuth", "0", "--follow",
                           "--out", tmp_path / "t.csv")
    assert code == 0, err
    t = read_truth(tmp_path / "t.csv")
    pel = (t.xy[:, PART_INDEX["left_hip"]] + t.xy[:, PART_INDEX["right_hip"]]) / 2
    np.testing.assert_allclose(pel[:, 0], W / 2, atol=1e-5)
    code, _, err = run_cli("project", "--motion", "walk", "--frames", "120", "--azimuth", "0",
                           "--out", tmp_path / "s.csv")
    s = read_truth(tmp_path / "s.csv")
    spel = (s.xy[:, PART_INDEX["left_hip"]] + s.xy[:, PART_INDEX["right_hip"]]) / 2
    assert np.ptp(spel[:, 0]) > 100  # static camera: the walker crosses the image


def test_project_bad_options(tmp_path):
    for args, msg in [(["--size", "640"], "bad size"), (["--px-per-m", "-3"], "px-per-m"),
                      (["--elevation", "95"], "elevation")]:
        code, _, err = run_cli("project", "--motion", "walk", "--azimuth", "0", *args, "--out", tmp_path / "t.csv")
        assert code == 2 and msg in err and "Traceback" not in err
        assert not (tmp_path / "t.csv").exists()


def test_corrupt_counts_and_flags(tmp_path):
    run_cli("project", "--motion", "walk", "--frames", "200", "--azimuth", "0", "--follow", "--out", tmp_path / "t.csv")
    truth = read_truth(tmp_path / "t.csv")
    code, out, err = run_cli("corrupt", tmp_path / "t.csv", "--spurious", "7", "--drop-per-frame", "1",
                             "--jitter", "0.5", "--seed", "3", "--out", tmp_path / "c.csv")
    assert code == 0, err
    c = read_candidates(tmp_path / "c.csv")
    nvis = truth.visible.sum(1)
    np.testing.assert_array_equal(c.counts(), nvis - 1 + 7)
    # same seed, same file; another seed, another file
    run_cli("corrupt", tmp_path / "t.csv", "--spurious", "7", "--drop-per-frame", "1", "--jitter", "0.5",
            "--seed", "3", "--out", tmp_path / "c2.csv")
    assert (tmp_path / "c.csv").read_bytes() == (tmp_path / "c2.csv").read_bytes()
    run_cli("corrupt", tmp_path / "t.csv", "--spurious", "7", "--seed", "4", "--out", tmp_path / "c3.csv")
    assert (tmp_path / "c.csv").read_bytes() != (tmp_path / "c3.csv").read_bytes()


def test_corrupt_jitter_and_drop_statistics():
    from biomotion.camera import OrthoCamera, project_motion
    from biomotion.motion import synthesize
    truth = project_motion(synthesize("walk", n_frames=400), OrthoCamera(follow=True))
    cands, src, _ = corrupt(truth, jitter=0.7, drop=0.2, seed=1)
    errs, kept = [], 0
    for t, arr in enumerate(cands.frames):
        s = src[t, :len(arr)]
        errs.append(arr[:, :2] - truth.xy[t, s])
        kept += len(arr)
    e = np.concatenate(errs)
    assert abs(e.std() - 0.7) < 0.03
    assert abs(kept / truth.visible.sum() - 0.8) < 0.02
    # spurious velocities look like real ones (same spread), not zero
    cands, src, _ = corrupt(truth, spurious=10, seed=2)
    fake = np.concatenate([f[src[t, :len(f)] == -1] for t, f in enumerate(cands.frames)])
    assert 0.5 < fake[:, 2].std() / truth.v[..., 0].std() < 2.0


def _rotate(motion, deg):
    """The motion turned about the vertical by ``deg`` degrees and moved away from the origin."""
    from scipy.spatial.transform import Rotation

    r = Rotation.from_euler("y", deg, degrees=True).as_matrix()
    pos = motion.positions @ r.T + np.array([5.0, 0.0, -3.0])
    return Motion(pos, motion.fps, motion.parts, motion.source)


@pytest.mark.parametrize("follow", [False, True])
@pytest.mark.parametrize("deg", [37.0, 90.0, 180.0, 301.5])
def test_relative_azimuth_is_the_same_view_of_a_rotated_motion(tmp_path, deg, follow):
    """--azimuth is relative to the subject: turning the whole motion in the world changes nothing."""
    from biomotion.motion import synthesize

    walk = synthesize("walk", seed=3, n_frames=120)
    write_motion_csv(walk, tmp_path / "a.csv")
    write_motion_csv(_rotate(walk, deg), tmp_path / "b.csv")
    extra = ["--follow"] if follow else []
    for name in ("a", "b"):
        code, out, err = run_cli("project", "--motion", tmp_path / f"{name}.csv", "--azimuth", 60, "--px-per-m", 150,
                                 *extra, "--out", tmp_path / f"{name}.truth.csv")
        assert code == 0, err
        assert "relative to the subject facing" in out
    a, b = read_truth(tmp_path / "a.truth.csv"), read_truth(tmp_path / "b.truth.csv")
    np.testing.assert_allclose(a.xy, b.xy, atol=1e-3)  # the CSV holds 6 decimals
    np.testing.assert_allclose(a.v, b.v, atol=1e-3)
    # and --world-azimuth does see the rotation
    run_cli("project", "--motion", tmp_path / "b.csv", "--azimuth", 60, "--px-per-m", 150, "--world-azimuth",
            *extra, "--out", tmp_path / "w.truth.csv")
    assert np.abs(read_truth(tmp_path / "w.truth.csv").v - a.v).max() > 1.0


def test_relative_azimuth_zero_sees_the_right_side():
    """At relative azimuth 0 the subject's right side faces the camera; at 90 its front."""
    from biomotion.camera import project_motion, subject_camera
    from biomotion.motion import synthesize

    for deg in (0.0, 123.0):
        walk = _rotate(synthesize("walk", seed=2, n_frames=120), deg)
        for az, near in ((0, "right_hip"), (180, "left_hip"), (90, None)):
            cam, view = subject_camera(walk, azimuth=az)
            _, depth = cam.project(walk)
            li, ri = PART_INDEX["left_hip"], PART_INDEX["right_hip"]
            if near == "right_hip":
                assert (depth[:, ri] < depth[:, li]).mean() > 0.95
            elif near == "left_hip":
                assert (depth[:, li] < depth[:, ri]).mean() > 0.95
            else:  # front view: the walker comes towards the camera
                pelvis = walk.positions[:, [li, ri]].mean(1)
                d = cam.basis()[2]
                assert (pelvis[-1] - pelvis[0]) @ d < -0.5
            assert view["relative"] and np.isfinite(view["world_azimuth_deg"])


def test_static_camera_frames_a_path_far_from_the_origin(tmp_path):
    from biomotion.motion import synthesize

    walk = _rotate(synthesize("walk", seed=2, n_frames=120), 70.0)
    walk.positions += np.array([40.0, 0.0, 25.0])
    write_motion_csv(walk, tmp_path / "far.csv")
    code, out, err = run_cli("project", "--motion", tmp_path / "far.csv", "--azimuth", 0, "--px-per-m", 100,
                             "--out", tmp_path / "t.csv")
    assert code == 0, err
    assert read_truth(tmp_path / "t.csv").visible.mean() > 0.99
    assert "leaves the frame" not in out
    code, out, err = run_cli("project", "--motion", tmp_path / "far.csv", "--azimuth", 0, "--px-per-m", 400,
                             "--out", tmp_path / "t.csv")
    assert code == 0 and "leaves the frame in" in out


def _turned_about_pelvis(motion, deg):
    """Each frame t of ``motion`` turned by ``deg[t]`` degrees about the vertical through its pelvis."""
    from scipy.spatial.transform import Rotation

    hips = motion.positions[:, [PART_INDEX["left_hip"], PART_INDEX["right_hip"]]].mean(1)
    pivot = hips * np.array([1.0, 0.0, 1.0])
    pos = np.stack([(p - c) @ Rotation.from_euler("y", d, degrees=True).as_matrix().T + c
                    for p, c, d in zip(motion.positions, pivot, deg)])
    return Motion(pos, motion.fps, motion.parts, motion.source)


@pytest.mark.parametrize("follow", [False, True])
def test_turned_projection(follow):
    """`project_turned`: no turn is `project_motion`; a turn is a camera turned the other way, for the
    positions and for the velocities; turning back a subject who turns in place gives its first
    frame's view in every frame."""
    from biomotion.camera import OrthoCamera, project_motion, project_turned
    from biomotion.motion import synthesize

    walk = synthesize("walk", seed=3, n_frames=90)
    cam = OrthoCamera(azimuth=40.0, px_per_m=150.0, follow=follow)
    plain, (turned, depth) = project_motion(walk, cam), project_turned(walk, cam, np.zeros(walk.n_frames))
    np.testing.assert_allclose(turned.xy, plain.xy, atol=1e-9)
    np.testing.assert_allclose(turned.v, plain.v, atol=1e-9)
    np.testing.assert_allclose(depth, cam.project(walk)[1], atol=1e-12)
    assert (turned.visible == plain.visible).all()

    # the subject turns, up to 120 degrees; seen with each frame turned back, it is the walk itself
    deg = np.linspace(0.0, 120.0, walk.n_frames) + 10.0 * np.sin(np.arange(walk.n_frames) / 5.0)
    spinning = _turned_about_pelvis(walk, deg)
    back, _ = project_turned(spinning, cam, -deg)
    np.testing.assert_allclose(back.xy, plain.xy, atol=1e-6)
    # its velocity is the spinning body's own, seen by a camera turned with it in that frame
    if not follow:
        for t in (1, 30, 89):
            cam_t = OrthoCamera(azimuth=40.0 + deg[t], px_per_m=150.0)
            centre = cam_t.centres(spinning)[:2]
            a, _ = cam_t.project_points(spinning.positions[t - 1:t + 1], centre)
            np.testing.assert_allclose(back.v[t], a[1] - a[0], atol=1e-6)
    # and differs from the walk's where the body turns (the turn's own velocity is real)
    assert np.nanmax(np.abs(back.v - plain.v)) > 0.5
    with pytest.raises(Exception, match="one angle per frame"):
        project_turned(walk, cam, np.zeros(3))


def test_training_views_relative_to_each_frame_follow_a_turning_subject():
    """`training_truths(each_frame=True)`: a walker who turns by 90 degrees trains, frame by frame,
    the view a straight walker trains; with the first frame's facing alone it does not."""
    from biomotion.label.run import training_truths
    from biomotion.motion import synthesize

    walk = synthesize("walk", seed=4, n_frames=240)
    deg = np.linspace(0.0, 90.0, walk.n_frames)
    turning = _turned_about_pelvis(walk, deg)

    def rel(t):  # positions relative to the neck (the follow camera's centring aside)
        return t.xy - t.xy[:, PART_INDEX["neck"]][:, None]

    kw = dict(px_per_m=200.0, follow=True)
    straight = training_truths([walk], [60.0], each_frame=True, **kw)[0]
    each = training_truths([turning], [60.0], each_frame=True, **kw)[0]
    first = training_truths([turning], [60.0], **kw)[0]
    mid = slice(30, 210)  # away from the ends of the facing's 0.5 s smoothing window
    assert np.nanmax(np.abs(rel(each) - rel(straight))[mid]) < 1.0
    assert np.nanmax(np.abs(rel(first) - rel(straight))[mid]) > 20.0
