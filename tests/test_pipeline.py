"""End to end: `biomotion run` and `biomotion batch` (local pool and Dask), plots, the demo's path."""

import csv
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from biomotion.pipeline.evaluate import evaluate_labels, format_report
from biomotion.tracks import Candidates, read_candidates, read_labels, read_truth, write_candidates

from conftest import run_cli

SYNTH = ["--frames", "60", "--azimuth", "60", "--px-per-m", "120", "--size", "320x320", "--follow",
         "--noise", "3"]


@pytest.fixture(scope="module")
def videos(tmp_path_factory):
    """Four short synthetic walks (with truth beside them) and two corrupt 'videos'."""
    d = tmp_path_factory.mktemp("videos")
    for seed in (1, 2, 3, 4):
        code, _, err = run_cli("synth", "--motion", "walk", "--seed", seed, *SYNTH, "--out", d / f"walk{seed}.mp4")
        assert code == 0, err
    (d / "broken.mp4").write_bytes(b"\x00\x01 not a video at all" * 100)
    (d / "empty.mp4").write_bytes(b"")
    return d


def _outputs(folder):
    return sorted(p.name for p in folder.iterdir())


def test_run_labels_a_video_against_its_truth(videos, tmp_path):
    out = tmp_path / "run"
    code, stdout, err = run_cli("run", videos / "walk1.mp4", "--out", out, "--allow-missing")
    assert code == 0, err
    assert _outputs(out) == ["candidates.csv", "errors.png", "eval.json", "eval.txt", "frames.csv", "labels.csv", "overlay.mp4",
                             "run.json"]  # nothing under a temporary name is left
    truth = read_truth(videos / "walk1.truth.csv")
    labels = read_labels(out / "labels.csv")
    res = evaluate_labels(labels, truth)
    assert labels.n_frames == truth.n_frames == 60
    assert res["label_error"] < 0.05, res  # an unseen walker, the default model
    rec = json.loads((out / "run.json").read_text())
    assert rec["status"] == "done" and rec["frames"] == 60 and rec["settings"]["model"] == "default"
    assert rec["eval"]["label_error"] == pytest.approx(res["label_error"])
    assert len(rec["per_frame"]["cost"]) == 60 and rec["versions"]["biomotion"]
    assert rec["view"]["azimuth"] == 60  # from the synth JSON beside the video
    assert "label-by-label" in stdout and (out / "eval.txt").read_text().startswith("frames 60")
    # the candidates written are the ones the labels index
    cands = read_candidates(out / "candidates.csv")
    t, n = np.argwhere(labels.candidate >= 0)[0]
    assert np.allclose(cands.frames[t][labels.candidate[t, n]], labels.values[t, n], atol=1e-5)


def test_run_no_overlay_and_explicit_truth(videos, tmp_path):
    shutil.copy(videos / "walk2.mp4", tmp_path / "alone.mp4")  # no truth beside this copy
    code, _, err = run_cli("run", tmp_path / "alone.mp4", "--out", tmp_path / "a", "--no-overlay")
    assert code == 0, err
    assert _outputs(tmp_path / "a") == ["candidates.csv", "frames.csv", "labels.csv", "run.json"]
    code, _, err = run_cli("run", tmp_path / "alone.mp4", "--out", tmp_path / "b", "--no-overlay",
                           "--truth", videos / "walk2.truth.csv", "--scale", "none", "--max-nodes", "50")
    assert code == 0, err
    rec = json.loads((tmp_path / "b" / "run.json").read_text())
    assert "eval" in rec and rec["settings"]["scale"] is None and rec["settings"]["max_nodes"] == 50


@pytest.mark.parametrize("name", ["broken.mp4", "empty.mp4", "missing.mp4"])
def test_run_bad_video_one_line_and_nothing_left(videos, tmp_path, name):
    code, _, err = run_cli("run", videos / name, "--out", tmp_path / "o")
    assert code == 2 and err.startswith("biomotion: error:") and err.count("\n") == 1, err
    assert not (tmp_path / "o").exists()


def test_run_model_option_and_bad_model(videos, tmp_path):
    code, _, err = run_cli("train", "--motion", "walk", "--seeds", "5,6", "--frames", "120", "--azimuth", "55,60,65",
                           "--px-per-m", "120", "--out", tmp_path / "m.json")
    assert code == 0, err
    code, _, err = run_cli("run", videos / "walk3.mp4", "--out", tmp_path / "o", "--model", tmp_path / "m.json",
                           "--no-overlay", "--allow-missing")
    assert code == 0, err
    assert json.loads((tmp_path / "o" / "run.json").read_text())["settings"]["model"] == str(tmp_path / "m.json")
    (tmp_path / "bad.json").write_text("{")
    code, _, err = run_cli("run", videos / "walk3.mp4", "--out", tmp_path / "p", "--model", tmp_path / "bad.json")
    assert code == 2 and "JSON" in err and not (tmp_path / "p").exists()


def test_run_reads_a_model_once_per_version_of_its_file(videos, tmp_path, monkeypatch):
    import biomotion.label.mixture as mixture
    from biomotion.label.default import default_model_path
    from biomotion.pipeline.run import run_video

    model = tmp_path / "model.json"
    shutil.copy(default_model_path(), model)
    reads = []
    real = mixture.load_labeller
    monkeypatch.setattr(mixture, "load_labeller", lambda path: (reads.append(path), real(path))[1])
    for i in range(2):
        run_video(videos / "walk1.mp4", tmp_path / f"r{i}", model=model, overlay=False, truth=False)
    assert len(reads) == 1
    model.write_text(model.read_text() + "\n")  # a new version of the file: read again
    rec = run_video(videos / "walk1.mp4", tmp_path / "r2", model=model, overlay=False, truth=False)
    assert len(reads) == 2 and rec["frames"] == 60


def _summary(out):
    with open(out / "summary.csv", newline="") as fh:
        return {r["name"]: r for r in csv.DictReader(fh)}


def test_batch_six_videos_two_corrupt_then_resume(videos, tmp_path):
    out = tmp_path / "batch"
    code, stdout, err = run_cli("batch", videos, "--out", out, "--workers", "2", "--no-overlay", "--allow-missing")
    assert code == 1  # some failed
    rows = _summary(out)
    assert sorted(rows) == ["broken", "empty", "walk1", "walk2", "walk3", "walk4"]
    assert [rows[f"walk{i}"]["status"] for i in (1, 2, 3, 4)] == ["done"] * 4
    assert rows["broken"]["status"] == rows["empty"]["status"] == "failed"
    assert "not a readable video" in rows["broken"]["error"] and "empty file" in rows["empty"]["error"]
    assert all(float(rows[f"walk{i}"]["label_error"]) < 0.1 and rows[f"walk{i}"]["frames"] == "60" for i in (1, 2, 3, 4))
    assert "4 done, 0 skipped, 2 failed" in stdout and "broken: failed" in err
    assert (out / "errors.png").stat().st_size > 0
    js = json.loads((out / "summary.json").read_text())
    assert js["counts"] == {"done": 4, "skipped": 0, "failed": 2}
    for i in (1, 2, 3, 4):
        assert _outputs(out / f"walk{i}") == ["candidates.csv", "errors.png", "eval.json", "eval.txt", "frames.csv", "labels.csv",
                                              "run.json"]
    assert not (out / "broken").exists()
    # a second batch skips the four finished files (and still reports the two broken ones)
    before = (out / "walk1" / "labels.csv").stat().st_mtime_ns
    code, stdout, _ = run_cli("batch", videos, "--out", out, "--workers", "2", "--no-overlay", "--allow-missing")
    assert code == 1 and "0 done, 4 skipped, 2 failed" in stdout
    rows = _summary(out)
    assert [rows[f"walk{i}"]["status"] for i in (1, 2, 3, 4)] == ["skipped"] * 4
    assert rows["walk1"]["label_error"]  # carried over from the finished run
    assert (out / "walk1" / "labels.csv").stat().st_mtime_ns == before
    # --no-resume processes them again
    code, stdout, _ = run_cli("batch", videos / "walk1.mp4", "--out", out, "--no-resume", "--no-overlay",
                              "--allow-missing", "--workers", "1")
    assert code == 0 and "1 done, 0 skipped, 0 failed" in stdout


def test_batch_inputs_globs_and_list_files(videos, tmp_path):
    (tmp_path / "list.txt").write_text(f"# two videos\n{videos / 'walk1.mp4'}\n\n{videos / 'walk2.mp4'}\n")
    code, stdout, err = run_cli("batch", tmp_path / "list.txt", str(videos / "walk[34].mp4"), "--out", tmp_path / "o",
                                "--workers", "1", "--no-overlay", "--allow-missing")
    assert code == 0, err
    assert sorted(_summary(tmp_path / "o")) == ["walk1", "walk2", "walk3", "walk4"]
    code, _, err = run_cli("batch", str(videos / "nothing*.mp4"), "--out", tmp_path / "p")
    assert code == 2 and "matches no file" in err
    (tmp_path / "x").mkdir()
    shutil.copy(videos / "walk1.mp4", tmp_path / "x" / "walk1.mp4")
    code, _, err = run_cli("batch", videos / "walk1.mp4", tmp_path / "x" / "walk1.mp4", "--out", tmp_path / "q")
    assert code == 2 and "share the name" in err


def test_batch_on_dask_gives_the_local_labels(videos, tmp_path):
    pytest.importorskip("distributed", reason="Dask distributed is an optional extra: pip install biomotion[distributed]")
    # the search bounded by DP runs only (--time-budget 0), so that the labels do not depend on the load
    args = [videos / "walk1.mp4", videos / "walk2.mp4", videos / "broken.mp4", "--no-overlay", "--allow-missing",
            "--workers", "2", "--time-budget", "0"]
    code, _, err = run_cli("batch", *args, "--out", tmp_path / "local")
    assert code == 1, err
    code, stdout, err = run_cli("batch", *args, "--out", tmp_path / "dask", "--scheduler", "local")
    assert code == 1, err
    assert "Dask LocalCluster of 2 workers" in stdout
    assert _summary(tmp_path / "dask")["broken"]["status"] == "failed"
    for name in ("walk1", "walk2"):
        assert (tmp_path / "dask" / name / "labels.csv").read_text() == (tmp_path / "local" / name / "labels.csv").read_text()
        assert _summary(tmp_path / "dask")[name]["status"] == "done"


def test_batch_bad_scheduler_address(videos, tmp_path):
    pytest.importorskip("distributed", reason="Dask distributed is an optional extra")
    code, _, err = run_cli("batch", videos / "walk1.mp4", "--out", tmp_path / "o", "--scheduler", "tcp://127.0.0.1:9")
    assert code == 2 and "cannot reach the Dask scheduler" in err


def test_batch_synth_renders_a_test_set_and_plot_views(tmp_path):
    out = tmp_path / "set"
    code, stdout, err = run_cli("batch", "walk", "--synth", " ".join(SYNTH[:2] + SYNTH[4:]), "--azimuths", "30,90",
                                "--out", out, "--workers", "2", "--render-only")
    assert code == 0, err
    for name in ("walk-az030", "walk-az090"):
        assert sorted(p.name for p in (out / name).iterdir()) == [f"{name}.json", f"{name}.mp4", f"{name}.truth.csv"]
        assert json.loads((out / name / f"{name}.json").read_text())["view"]["azimuth"] == int(name[-3:])
    code, stdout, err = run_cli("batch", "walk", "--synth", " ".join(SYNTH[:2] + SYNTH[4:]), "--azimuths", "30,90",
                                "--out", out, "--workers", "2", "--no-overlay", "--allow-missing")
    assert code == 0, err
    rows = _summary(out)
    assert all(rows[n]["status"] == "done" and rows[n]["label_error"] for n in ("walk-az030", "walk-az090"))
    code, stdout, err = run_cli("plot-views", out, "--out", tmp_path / "views.png", "--title", "two views")
    assert code == 0, err
    assert (tmp_path / "views.png").read_bytes()[:4] == b"\x89PNG"
    lines = (tmp_path / "views.csv").read_text().splitlines()
    assert lines[0].startswith("azimuth,label_error") and [ln.split(",")[0] for ln in lines[1:]] == ["30", "90"]
    code, _, err = run_cli("batch", "walk", "--synth", "--bogus 3", "--out", tmp_path / "z")
    assert code == 2 and "bad --synth options" in err
    code, _, err = run_cli("batch", "walk", "--azimuths", "0", "--out", tmp_path / "z")
    assert code == 2 and "need --synth" in err


def test_plot_views_needs_views_and_truth(videos, tmp_path):
    code, _, err = run_cli("run", videos / "walk4.mp4", "--out", tmp_path / "r", "--no-overlay", "--truth",
                           videos / "walk4.truth.csv")
    assert code == 0, err
    rec = json.loads((tmp_path / "r" / "run.json").read_text())
    rec.pop("view")
    (tmp_path / "r" / "run.json").write_text(json.dumps(rec))
    code, _, err = run_cli("plot-views", tmp_path / "r", "--out", tmp_path / "v.png")
    assert code == 2 and "recorded viewpoint" in err and not (tmp_path / "v.png").exists()


def test_eval_plot_writes_a_png(videos, tmp_path):
    code, _, err = run_cli("run", videos / "walk1.mp4", "--out", tmp_path / "r", "--no-overlay")
    assert code == 0, err
    code, out, err = run_cli("eval", "--labels", tmp_path / "r" / "labels.csv", "--truth", videos / "walk1.truth.csv",
                             "--plot", tmp_path / "parts.png")
    assert code == 0, err
    assert (tmp_path / "parts.png").read_bytes()[:4] == b"\x89PNG"
    code, _, err = run_cli("eval", "--labels", tmp_path / "r" / "labels.csv", "--truth", videos / "walk1.truth.csv",
                           "--plot", tmp_path / "parts.jpg")
    assert code == 2 and "PNG" in err and not (tmp_path / "parts.jpg").exists()


def test_candidates_keep_trailing_empty_frames(tmp_path):
    frames = [np.array([[1.0, 2.0, 0.5, 0.0]]), np.zeros((0, 4)), np.array([[3.0, 4.0, 0.0, 1.0]]), np.zeros((0, 4))]
    write_candidates(Candidates(frames), tmp_path / "c.csv")
    back = read_candidates(tmp_path / "c.csv")
    assert back.n_frames == 4 and list(back.counts()) == [1, 0, 1, 0]
    assert np.allclose(back.frames[2], frames[2])


def test_detect_failure_leaves_no_file(tmp_path):
    (tmp_path / "v.mp4").write_bytes(b"junk" * 50)
    code, _, err = run_cli("detect", tmp_path / "v.mp4", "--out", tmp_path / "c.csv")
    assert code == 2 and not (tmp_path / "c.csv").exists()


def test_library_errors_shown_with_the_command_flags(tmp_path):
    code, _, err = run_cli("synth", "--motion", "walk", "--frames", "5", "--azimuth", "0", "--radius", "-1",
                           "--out", tmp_path / "v.mp4")
    assert code == 2 and "--radius must be positive" in err and "radius_m" not in err
    code, _, err = run_cli("project", "--motion", "walk", "--frames", "0", "--azimuth", "0", "--out", tmp_path / "t.csv")
    assert code == 2 and "--frames must be at least 1" in err
    from biomotion.camera import OrthoCamera
    from biomotion.errors import BiomotionError

    with pytest.raises(BiomotionError, match="^px_per_m must be an image scale") as exc:
        OrthoCamera(azimuth=0, px_per_m=-1)
    assert exc.value.params == ("px_per_m",)


@pytest.mark.parametrize("name,bound", [
    ("35_01.amc", 0.05),       # CMU subject 35 (among the default model's training subjects)
    ("12_01_240.bvh", 0.12),   # CMU subject 12, never seen by the default model (BVH, MotionBuilder names)
])
def test_run_on_the_shipped_motion_capture_sample(tmp_path, name, bound):
    from conftest import SAMPLE

    code, _, err = run_cli("synth", "--motion", SAMPLE / "cmu" / name, "--fps", "60", "--frames", "120",
                           "--azimuth", "60", "--px-per-m", "120", "--size", "400x400", "--follow", "--noise", "3",
                           "--out", tmp_path / "v.mp4")
    assert code == 0, err
    code, _, err = run_cli("run", tmp_path / "v.mp4", "--out", tmp_path / "o", "--no-overlay", "--allow-missing")
    assert code == 0, err
    rec = json.loads((tmp_path / "o" / "run.json").read_text())
    assert rec["eval"]["label_error"] < bound, rec["eval"]


def test_hidden_found_counts_a_hidden_part_labelled_where_it_is():
    from biomotion.tracks import Labels, Truth

    T, N = 4, 16
    xy = np.stack([np.stack([np.full(N, 10.0 * t), 20.0 * np.arange(N)], -1) for t in range(T)])
    truth = Truth(xy=xy, v=np.zeros_like(xy), visible=np.ones((T, N), bool))
    truth.visible[1, 3] = truth.visible[2, 3] = truth.visible[3, 3] = False  # part 3 hidden in frames 1-3
    cand = np.tile(np.arange(N), (T, 1))
    values = np.concatenate([xy, np.zeros_like(xy)], -1)
    values[2, 3, :2] += 10.0   # frame 2: part 3 labelled 10 px from where it is (a real false reject)
    cand[3, 3] = -1            # frame 3: part 3 labelled missing (correct)
    values[3, 3] = np.nan
    r = evaluate_labels(Labels(cand, values), truth)
    assert r["false_reject"] == 2 and r["hidden_found"] == 1                 # frame 1 only
    assert r["label_error"] == pytest.approx(2 / (T * N)) and r["frame_error"] == pytest.approx(2 / T)
    assert r["label_error_hidden_found"] == pytest.approx(1 / (T * N))
    assert r["frame_error_hidden_found"] == pytest.approx(1 / T)
    assert "hidden found" in format_report(r)


def _projected_with_hidden(azimuth, px_per_m, *, mirrored=False):
    """A synthetic walk projected with the renderer's rule for hidden markers (0.03 m spheres);
    ``mirrored``: the body's mirror image through the image plane (depth reversed, left and
    right renamed), which projects onto the same dots."""
    from biomotion.body import LEFT_RIGHT_SWAP
    from biomotion.camera import hidden_markers, project_motion, subject_camera
    from biomotion.motion import synthesize

    m = synthesize("walk", seed=5, n_frames=150)
    cam, _ = subject_camera(m, azimuth=azimuth, px_per_m=px_per_m, follow=True)
    t = project_motion(m, cam)
    _, depth = cam.project(m)
    t.visible &= ~hidden_markers(t.xy, -depth if mirrored else depth, 0.03 * px_per_m)
    if mirrored:
        swap = np.array(LEFT_RIGHT_SWAP)
        t.xy, t.v, t.visible = t.xy[:, swap], t.v[:, swap], t.visible[:, swap]
    return t


@pytest.mark.parametrize("azimuth", [0, 10, 45, 90, 170, 180])
@pytest.mark.parametrize("px_per_m", [100, 200])
def test_mirror_truth_is_the_projection_of_the_mirrored_body(azimuth, px_per_m):
    from biomotion.body import LEFT_RIGHT_SWAP
    from biomotion.pipeline.evaluate import mirror_truth

    t = _projected_with_hidden(azimuth, px_per_m)
    want = _projected_with_hidden(azimuth, px_per_m, mirrored=True)
    xy, vis = mirror_truth(t.xy, t.visible, radius=3.0)
    np.testing.assert_array_equal(xy, want.xy)
    np.testing.assert_array_equal(vis, want.visible)
    if azimuth in (0, 180):  # the plain swap is not the mirror image's truth there
        assert (t.visible[:, np.array(LEFT_RIGHT_SWAP)] != want.visible).any(1).mean() > 0.5


def test_labels_right_for_the_mirror_image_score_zero_mod_mirror_only():
    """A side view labelled exactly as the mirror image's truth: wrong strictly, wrong at the
    overlapping hips and shoulders modulo the plain swap, right modulo the mirror image; and a
    labelling with the limbs mirrored but not the shoulders is still wrong there."""
    from biomotion.body import PART_INDEX
    from biomotion.tracks import Labels

    t = _projected_with_hidden(0, 200)
    m = _projected_with_hidden(0, 200, mirrored=True)
    T, N = m.visible.shape
    cand = np.where(m.visible, np.arange(N)[None], -1)
    values = np.where(m.visible[..., None], np.concatenate([m.xy, m.v], -1), np.nan)
    r = evaluate_labels(Labels(cand, values), t)
    assert r["label_error_mirror"] == 0 and r["frame_error_mirror"] == 0
    assert r["label_error_mirror_hidden_found"] == 0
    assert r["label_error"] > 0.3 and r["frame_error_mod_swap"] > 0.5
    assert r["per_part_error_mod_swap"]["left_hip"] + r["per_part_error_mod_swap"]["right_hip"] > 0.5
    sh = [PART_INDEX["left_shoulder"], PART_INDEX["right_shoulder"]]
    wrong = values.copy()
    wrong[:, sh] = np.where(t.visible[:, sh, None], np.concatenate([t.xy, t.v], -1)[:, sh], np.nan)
    cand2 = cand.copy()
    cand2[:, sh] = np.where(t.visible[:, sh], np.array(sh)[None], -1)
    apart = np.linalg.norm(t.xy[:, sh[0]] - t.xy[:, sh[1]], axis=-1) > 3.0   # farther apart than the radius
    r2 = evaluate_labels(Labels(cand2, wrong), t)
    assert r2["frame_error_mirror"] >= apart.mean() > 0.2
    assert "mod mirror image" in format_report(r)


def test_plotting_imports_can_be_loaded_ahead():
    """`plots.preload` imports matplotlib's figure and Agg canvas on a thread (`run` starts it
    when it will plot), in a fresh interpreter, so that the first plot need not."""
    code = ("import sys; from biomotion.pipeline.plots import preload; "
            "assert 'matplotlib.figure' not in sys.modules; t = preload(); t.join(60); "
            "print(t.is_alive(), 'matplotlib.figure' in sys.modules, 'matplotlib.backends.backend_agg' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "True", "True"]


def test_candidate_and_label_lines_are_what_the_csv_writer_writes():
    """The fast line formatting of the candidates and labels CSVs gives the csv module's text:
    an empty frame's marker row, tracks -1 written empty, NaN and inf, missing parts."""
    import csv
    import io

    from biomotion.body import PARTS
    from biomotion.tracks import candidate_lines, label_lines

    rng = np.random.default_rng(5)
    arr = rng.normal(size=(6, 4)) * 300
    arr[2, 3], arr[4, 0] = np.nan, -np.inf
    track = np.array([0, -1, 7, 3, -1, 12])
    cand = np.array([3, -1, 0, 5] + [1] * (len(PARTS) - 4))
    vals = rng.normal(size=(len(PARTS), 4)) * 50
    labelled = np.ones(len(PARTS), bool)
    labelled[2] = False
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow((9, "", "", "", "", "", ""))
    w.writerows((4, c, *(f"{v:.6f}" for v in row), "" if track[c] < 0 else int(track[c])) for c, row in enumerate(arr))
    w.writerows((4, c, *(f"{v:.6f}" for v in row), "") for c, row in enumerate(arr))
    w.writerows((4, p, "", "", "", "", "") if cand[n] < 0 else (4, p, int(cand[n]), *(f"{v:.6f}" for v in vals[n]))
                for n, p in enumerate(PARTS) if labelled[n])
    got = candidate_lines(9, np.zeros((0, 4))) + candidate_lines(4, arr, track) + candidate_lines(4, arr) + \
        label_lines(4, cand, vals, labelled)
    assert got == buf.getvalue()


def test_run_without_threads_writes_the_same_files(videos, tmp_path):
    """`run_video(threaded=False)` (a batch worker among as many as cores) runs the stages one
    after another and writes what the threaded run writes, byte for byte. The search is bounded
    by DP runs only: with the wall-time budget a frame on a loaded machine can run out of time in
    one run and not in the other (seen in CI: frame 42 inexact in one of the two)."""
    from biomotion.pipeline.run import run_video

    a = run_video(videos / "walk3.mp4", tmp_path / "a", overlay=False, allow_missing=True, time_budget=None)
    b = run_video(videos / "walk3.mp4", tmp_path / "b", overlay=False, allow_missing=True, time_budget=None,
                  threaded=False)
    assert a["frames"] == b["frames"] == 60
    for name in ("candidates.csv", "labels.csv", "frames.csv", "eval.txt"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name


def test_batch_workers_that_fill_the_cores_run_without_threads(videos, tmp_path, monkeypatch):
    """A worker set up as one of at least as many workers as cores runs its videos with
    ``threaded=False``; otherwise threaded, and a job's own setting wins."""
    import biomotion.pipeline.batch as batch
    import biomotion.pipeline.run as run

    seen = []
    monkeypatch.setattr(run, "run_video", lambda video, out, **kw: seen.append(kw["threaded"]) or {"frames": 1})
    monkeypatch.setattr(batch, "_SERIAL_RUNS", False)
    job = batch.plan_jobs([str(videos / "walk1.mp4")], tmp_path, {"overlay": False})[0]
    for serial in (True, False):
        batch._init_worker(False, serial)
        assert batch.process_job(job)["status"] == "done"
    job.settings["threaded"] = True
    batch._init_worker(False, True)
    batch.process_job(job)
    assert seen == [False, True, True]


def test_worker_preload_leaves_no_thread_to_fork(videos, tmp_path):
    """The fork server's preload (imports and warm-up, `biomotion.pipeline.worker_preload`)
    leaves only the main thread (a thread running at a fork is lost in the child), and workers
    forked from it finish their videos (with blob detection run in the warm-up, OpenCV calls in
    the server, this batch hung)."""
    code = "import threading, biomotion.pipeline.worker_preload as w; w.warm_up(); print(threading.active_count())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300)
    assert out.stdout.split() == ["1"], out.stderr
    cmd = [sys.executable, "-c", "from biomotion.pipeline.cli import console_main; console_main()", "batch",
           *(str(videos / f"walk{s}.mp4") for s in (1, 2, 3, 4)), "--out", str(tmp_path / "b"), "--workers", "2",
           "--no-overlay"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr
    assert all((tmp_path / "b" / f"walk{s}" / "run.json").is_file() for s in (1, 2, 3, 4))
