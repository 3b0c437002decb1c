"""Every documented option of every command is exercised here or elsewhere, and --help tells the truth.

`test_every_option_is_exercised` fails when a command gains an option no test passes; the other
tests check that each option changes what its help says it changes.
"""

import json
import pathlib
import re
import shutil

import numpy as np
import pytest

from biomotion.pipeline.cli import build_parser
from biomotion.tracks import read_candidates

from conftest import SAMPLE, run_cli

TESTS = pathlib.Path(__file__).parent


def _subparsers():
    p = build_parser()
    sub = next(a for a in p._actions if a.__class__.__name__ == "_SubParsersAction")
    return sub.choices


def test_every_option_is_exercised():
    text = "\n".join(f.read_text() for f in TESTS.glob("test_*.py"))
    missing = {name: [o for a in sp._actions for o in a.option_strings
                      if o.startswith("--") and o != "--help" and f'"{o}"' not in text]
               for name, sp in _subparsers().items()}
    assert not {k: v for k, v in missing.items() if v}


@pytest.mark.parametrize("command", sorted(_subparsers()))
def test_help_runs_and_its_defaults_are_the_real_ones(command):
    code, out, err = run_cli(command, "--help")
    assert code == 0 and out.startswith("usage: biomotion " + command)
    for action in _subparsers()[command]._actions:
        m = re.search(r"\(default:? ([-+0-9.e]+)[;)]", action.help or "") or re.search(
            r"default ([-+0-9.e]+)\)?$", action.help or "")
        if m and action.default is not None and not isinstance(action.default, bool):
            try:
                assert float(m.group(1)) == pytest.approx(float(action.default)), (command, action.dest)
            except ValueError:  # a list default such as "0" for --seeds
                pass


def test_top_level_help_lists_every_command():
    code, out, _ = run_cli("--help")
    assert code == 0 and all(name in out for name in _subparsers())


def test_the_parser_is_built_without_the_heavy_libraries():
    """Every command's options, defaults included, come from light modules (`detect.params`,
    `label.defaults`, `render.settings`): building the parser, as ``--help`` does, loads neither
    OpenCV, numba, scipy nor the renderer (``biomotion --help`` took 1.85 s with them, 0.30 s
    without, on the 2-core VM)."""
    import subprocess
    import sys

    code = ("import sys; from biomotion.pipeline.cli import build_parser; build_parser(); "
            "print(*sorted(m for m in ('cv2', 'numba', 'scipy', 'matplotlib', 'pyrender') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert out.stdout.split() == [], out.stdout


# ----------------------------------------------------------------------------- detection options

@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    d = tmp_path_factory.mktemp("clip")
    code, _, err = run_cli("synth", "--motion", "walk", "--frames", "20", "--azimuth", "60", "--px-per-m", "120",
                           "--size", "320x320", "--follow", "--noise", "3", "--distractors", "3",
                           "--out", d / "w.mkv")
    assert code == 0, err
    return d / "w.mkv"


def _detect(clip, tmp_path, *flags):
    code, out, err = run_cli("detect", clip, "--out", tmp_path / "c.csv", *flags)
    assert code == 0, err
    counts = dict(re.findall(r"(\d+) (predicted|resumed|Lucas-Kanade|nearest|untracked)", out)[i][::-1] for i in range(5))
    return read_candidates(tmp_path / "c.csv").counts().sum(), {k: int(v) for k, v in counts.items()}


def test_detect_options_change_what_they_say(clip, tmp_path):
    n0, c0 = _detect(clip, tmp_path)
    assert n0 > 0 and c0["predicted"] > 0 and c0["Lucas-Kanade"] > 0
    assert sum(c0.values()) == n0
    assert _detect(clip, tmp_path, "--noise-sigma", "1000")[0] == 0          # threshold far above every marker
    assert _detect(clip, tmp_path, "--min-area", "100000", "--max-area", "200000")[0] == 0
    assert _detect(clip, tmp_path, "--min-area", "1", "--max-area", "2")[0] < n0
    assert _detect(clip, tmp_path, "--background-px", "15")[0] > 0
    assert _detect(clip, tmp_path, "--fit-clusters")[0] == n0  # on by default
    assert _detect(clip, tmp_path, "--no-fit-clusters")[0] <= n0  # the cluster fit only adds candidates
    _, c = _detect(clip, tmp_path, "--predict-gate", "0")
    assert c["predicted"] == 0 and c["resumed"] == 0 and c["Lucas-Kanade"] > c0["Lucas-Kanade"]
    _, c = _detect(clip, tmp_path, "--coast-frames", "0")
    assert c["resumed"] == 0 and c["predicted"] > 0
    _, c = _detect(clip, tmp_path, "--coast-frames", "20")
    assert c["resumed"] >= c0["resumed"]
    _, c = _detect(clip, tmp_path, "--predict-gate", "0", "--no-lk")
    assert c["Lucas-Kanade"] == 0 and c["nearest"] > 0
    _, c = _detect(clip, tmp_path, "--predict-gate", "0", "--no-lk", "--nn-max", "0")
    assert c["nearest"] == 0 and c["untracked"] == n0
    _, c = _detect(clip, tmp_path, "--marker-px", "0")  # markers of 120 px/m are smaller than 13 px: no change
    assert c == c0
    code, out, err = run_cli("detect", clip, "--out", tmp_path / "c.csv", "--marker-px", "2")
    m = re.search(r"markers ([0-9.]+) px across .* x([0-9.]+) \(([0-9.]+) and ([0-9.]+) px", out)
    assert code == 0 and m, out + err  # every marker "larger" than 2 px: both gates grown by d / 2
    assert float(m.group(2)) == pytest.approx(float(m.group(1)) / 2, abs=0.03)  # printed to 0.1 px, 0.01
    assert float(m.group(3)) == pytest.approx(5 * float(m.group(2)), rel=0.005)
    from biomotion.detect.tracking import lk_levels

    assert f"Lucas-Kanade on {lk_levels(1, float(m.group(2)))} pyramid levels" in out  # one more per doubling
    assert "px across" not in run_cli("detect", clip, "--out", tmp_path / "c.csv")[1]
    _, c = _detect(clip, tmp_path, "--predict-gate", "0", "--fb-max", "0")
    assert c["Lucas-Kanade"] < c0["Lucas-Kanade"] + c0["predicted"]
    code, _, err = run_cli("detect", clip, "--out", tmp_path / "x.csv", "--background-px", "2")
    assert code == 2 and "--background-px" in err and not (tmp_path / "x.csv").exists()
    code, _, err = run_cli("detect", clip, "--out", tmp_path / "x.csv", "--coast-frames", "-1")
    assert code == 2 and "--coast-frames" in err and not (tmp_path / "x.csv").exists()


def test_run_and_batch_pass_detection_options_through(clip, tmp_path):
    code, _, err = run_cli("run", clip, "--out", tmp_path / "r", "--no-overlay", "--min-area", "100000",
                           "--max-area", "200000", "--allow-missing")
    assert code == 0, err
    rec = json.loads((tmp_path / "r" / "run.json").read_text())
    assert rec["settings"]["blob"]["min_area"] == 100000 and rec["detect"]["detections"] == 0
    code, _, err = run_cli("batch", clip, "--out", tmp_path / "b", "--no-overlay", "--no-lk", "--nn-max", "5",
                           "--predict-gate", "2.5", "--coast-frames", "5", "--marker-px", "20",
                           "--fb-max", "0.25", "--noise-sigma", "4", "--background-px", "21", "--no-fit-clusters",
                           "--workers", "1", "--allow-missing")
    assert code == 0, err
    rec = json.loads((tmp_path / "b" / "w" / "run.json").read_text())
    assert rec["settings"]["track"] == {**rec["settings"]["track"], "use_lk": False, "nn_max": 5.0, "fb_max": 0.25,
                                           "predict_gate_px": 2.5, "coast_frames": 5, "marker_px": 20.0}
    assert rec["settings"]["blob"]["noise_sigma"] == 4.0 and rec["settings"]["blob"]["background_px"] == 21
    assert rec["settings"]["blob"]["cluster_fit"] is False and rec["detect"]["lk_tracked"] == 0


# ----------------------------------------------------------------------------- motion and rendering options

@pytest.mark.parametrize("command", ["project", "synth"])
def test_asf_option_finds_the_skeleton(tmp_path, command):
    shutil.copy(SAMPLE / "cmu" / "35_01.amc", tmp_path / "walk.amc")  # no .asf beside it
    out = tmp_path / ("t.csv" if command == "project" else "v.mp4")
    base = [command, "--motion", tmp_path / "walk.amc", "--frames", "10", "--azimuth", "0", "--out", out]
    code, _, err = run_cli(*base)
    assert code == 2 and "asf" in err.lower() and not out.exists()
    code, _, err = run_cli(*base, "--asf", SAMPLE / "cmu" / "35.asf")
    assert code == 0, err and out.exists()


def _c3d(tmp_path):
    import ezc3d

    from biomotion.body import PARTS
    from biomotion.motion import synthesize

    m = synthesize("walk", seed=1, n_frames=20, fps=60.0)
    zup = np.stack([m.positions[..., 0], -m.positions[..., 2], m.positions[..., 1]], -1) * 1000
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [60.0]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(f"M{i:02d}" for i in range(16))
    pts = np.ones((4, 16, m.n_frames))
    pts[:3] = zup.transpose(2, 1, 0)
    c["data"]["points"] = pts
    c.add_parameter("POINT", "UNITS", ["mm"])
    c.write(str(tmp_path / "m.c3d"))
    (tmp_path / "map.json").write_text(json.dumps({"parts": {p: f"M{i:02d}" for i, p in enumerate(PARTS)}, "up": "z"}))
    return tmp_path / "m.c3d", tmp_path / "map.json"


@pytest.mark.parametrize("command", ["project", "synth", "train"])
def test_mapping_option_reads_a_c3d(tmp_path, command):
    c3d, mapping = _c3d(tmp_path)
    out = tmp_path / {"project": "t.csv", "synth": "v.mp4", "train": "m.json"}[command]
    extra = [] if command == "train" else ["--frames", "10"]
    code, _, err = run_cli(command, "--motion", c3d, "--azimuth", "0", *extra, "--out", out)
    assert code == 2 and "--mapping" in err
    code, _, err = run_cli(command, "--motion", c3d, "--mapping", mapping, "--azimuth", "0", *extra, "--out", out)
    assert code == 0, err
    assert out.exists()


def test_train_asf_option(tmp_path):
    shutil.copy(SAMPLE / "cmu" / "35_01.amc", tmp_path / "walk.amc")
    code, _, err = run_cli("train", "--motion", tmp_path / "walk.amc", "--asf", SAMPLE / "cmu" / "35.asf",
                           "--frames", "60", "--out", tmp_path / "m.json")
    assert code == 0, err


def _first_frame(path):
    from biomotion.video import read_video_frames

    return next(iter(read_video_frames(path))).astype(int)


def test_synth_glow_msaa_and_record_command(tmp_path):
    base = ["synth", "--motion", "walk", "--frames", "3", "--azimuth", "60", "--size", "160x160", "--noise", "0"]
    for name, flags in (("a", []), ("glow", ["--glow", "2.5"]), ("nomsaa", ["--no-msaa"]),
                        ("cmd", ["--record-command"])):
        code, _, err = run_cli(*base, *flags, "--out", tmp_path / f"{name}.mkv")
        assert code == 0, err
    meta = {n: json.loads((tmp_path / f"{n}.json").read_text()) for n in ("a", "glow", "nomsaa", "cmd")}
    assert meta["glow"]["settings"]["glow_px"] == 2.5 and meta["nomsaa"]["settings"]["msaa"] is False
    a, glow, nomsaa = (_first_frame(tmp_path / f"{n}.mkv") for n in ("a", "glow", "nomsaa"))
    assert (glow > 40).sum() > (a > 40).sum()          # a wider glow lights more pixels
    assert not np.array_equal(a, nomsaa)
    assert meta["a"]["command"] is None and meta["cmd"]["command"]
    code, _, err = run_cli(*base, "--glow", "-1", "--out", tmp_path / "bad.mkv")
    assert code == 2 and "--glow" in err and "glow_px" not in err


# ----------------------------------------------------------------------------- training options

def _train(tmp_path, name, *flags):
    code, _, err = run_cli("train", "--motion", "walk", "--frames", "120", "--azimuth", "60", *flags,
                           "--out", tmp_path / f"{name}.json")
    assert code == 0, err
    return json.loads((tmp_path / f"{name}.json").read_text())


def test_train_options_are_recorded_and_take_effect(tmp_path):
    base = _train(tmp_path, "base")
    assert base["features"] == "relative" and base["provenance"]["camera"] == "follow"
    assert _train(tmp_path, "paper", "--features", "paper")["features"] == "paper"
    assert _train(tmp_path, "static", "--camera", "static")["provenance"]["camera"] == "static"
    both = _train(tmp_path, "both", "--camera", "both")
    assert both["triangles"][0]["n_samples"] == 2 * base["triangles"][0]["n_samples"]
    aug = _train(tmp_path, "aug", "--augment", "1", "--augment-bones", "0.05", "--augment-markers", "0.01",
                 "--augment-speed", "0.1", "--augment-seed", "3")
    assert aug["provenance"]["augment"] == {"copies": 1, "bones": 0.05, "markers": 0.01, "speed": 0.1, "seed": 3}
    aug2 = _train(tmp_path, "aug2", "--augment", "1", "--augment-bones", "0.05", "--augment-markers", "0.01",
                  "--augment-speed", "0.1", "--augment-seed", "4")
    assert aug["triangles"][0]["mean"] != aug2["triangles"][0]["mean"]  # the seed changes the copies
    floor = _train(tmp_path, "floor", "--var-floor", "9")
    assert floor["var_floor"] == 9.0
    assert np.linalg.eigvalsh(np.array(floor["triangles"][0]["cov"])).min() >= 9.0 - 1e-6
    pres = _train(tmp_path, "pres", "--dropout", "0.3", "--presence-floor", "0.2", "--dropout-seed", "1")
    q = np.array([t["presence"] for t in pres["triangles"]])
    assert pres["presence_floor"] == 0.2 and q.min() >= 0.2 and q.max() <= 0.8
    pres2 = _train(tmp_path, "pres2", "--dropout", "0.3", "--presence-floor", "0.2", "--dropout-seed", "2")
    assert pres["triangles"][0]["presence"] != pres2["triangles"][0]["presence"]
    code, _, err = run_cli("train", "--motion", "walk", "--augment", "1", "--augment-speed", "1.5",
                           "--out", tmp_path / "x.json")
    assert code == 2 and "--augment-speed" in err


def test_combine_puts_models_side_by_side_and_labelling_picks_the_one_that_fits(tmp_path):
    """Two models of different views combined: a front view labelled with the mixture gets the
    labels of the front model alone (chosen per window by likelihood), not the side one's; files
    that cannot be combined, or one file, are refused with one line and no output."""
    side = _train(tmp_path, "side", "--azimuth", "20")
    front = _train(tmp_path, "front", "--azimuth", "90")
    code, out, err = run_cli("combine", tmp_path / "side.json", tmp_path / "front.json", "--out", tmp_path / "both.json")
    assert code == 0, err
    assert "2 components from 2 files" in out
    doc = json.loads((tmp_path / "both.json").read_text())
    assert doc["azimuths"] == [None, None] and len(doc["components"]) == 2
    assert doc["components"][1]["triangles"][0]["mean"] == front["triangles"][0]["mean"] != side["triangles"][0]["mean"]
    code, _, err = run_cli("project", "--motion", "walk", "--seed", "5", "--frames", "60", "--azimuth", "90",
                           "--follow", "--out", tmp_path / "t.csv")
    assert code == 0, err
    code, _, err = run_cli("corrupt", tmp_path / "t.csv", "--spurious", "4", "--seed", "1", "--out", tmp_path / "c.csv")
    assert code == 0, err
    labels = {}
    for name in ("side", "front", "both"):
        code, _, err = run_cli("label", "--candidates", tmp_path / "c.csv", "--model", tmp_path / f"{name}.json",
                               "--allow-missing", "--scale", "1", "--time-budget", "0",
                               "--out", tmp_path / f"{name}.labels.csv")
        assert code == 0, err
        labels[name] = (tmp_path / f"{name}.labels.csv").read_text()
    assert labels["both"] == labels["front"] != labels["side"]
    code, _, err = run_cli("train", "--motion", "walk", "--frames", "60", "--azimuth", "90", "--features", "paper",
                           "--out", tmp_path / "paper.json")
    assert code == 0, err
    for inputs in ((tmp_path / "front.json", tmp_path / "paper.json"), (tmp_path / "front.json",)):
        code, _, err = run_cli("combine", *inputs, "--out", tmp_path / "bad.json")
        assert code == 2 and len(err.strip().splitlines()) == 1 and not (tmp_path / "bad.json").exists(), err


def test_train_occlusion_radius_hides_the_far_side_in_a_side_view(tmp_path):
    side, occluded = (_train(tmp_path, name, "--azimuth", "0,20", *flags)
                      for name, flags in (("side", ()), ("occ", ("--occlusion-radius", "0.03"))))
    q = {name: {p: min(t["presence"][t["parts"].index(p)] for t in m["triangles"] if p in t["parts"])
                for p in ("left_hip", "right_hip")} for name, m in (("side", side), ("occ", occluded))}
    assert q["side"]["left_hip"] == q["side"]["right_hip"] == 0.99  # every marker visible, clipped at 1 - floor
    # both views see the right side; the left hip hides behind the right one at 0 (all frames), not at 20
    assert q["occ"]["left_hip"] <= 0.55 and q["occ"]["right_hip"] == 0.99
    assert occluded["provenance"]["occlusion_radius_m"] == 0.03
    for bad in ("0", "-1", "nan"):
        code, _, err = run_cli("train", "--motion", "walk", "--occlusion-radius", bad, "--out", tmp_path / "x.json")
        assert code == 2 and "--occlusion-radius" in err


def test_train_side_graph_and_side_occlusion_set_only_the_side_components(tmp_path):
    code, out, err = run_cli("train", "--motion", "walk", "--frames", "120", "--views", "4", "--azimuth=-20,0,20",
                             "--side-graph", "c", "--side-occlusion-radius", "0.03", "--out", tmp_path / "mix.json")
    assert code == 0, err
    doc = json.loads((tmp_path / "mix.json").read_text())
    assert doc["azimuths"] == [0.0, 90.0, 180.0, 270.0]
    comps = doc["components"]
    assert [c["graph"]["name"] for c in comps] == ["c", "a", "c", "a"]

    def presence(c, part):
        return min(t["presence"][t["parts"].index(part)] for t in c["triangles"] if part in t["parts"])

    # at 0 the camera sees the right side, at 180 the left: the far hip hides behind the near one
    # (in the view at the centre of the three, not at +-20)
    assert presence(comps[0], "left_hip") <= 0.75 and presence(comps[0], "right_hip") == 0.99
    assert presence(comps[2], "right_hip") <= 0.75 and presence(comps[2], "left_hip") == 0.99
    # front and back components see every marker (no occlusion asked for them)
    assert all(presence(c, p) == 0.99 for c in comps[1::2] for p in ("left_hip", "right_hip"))
    assert comps[0]["provenance"]["view_azimuth"] == 0.0
    for flags, needle in ((("--side-graph", "c"), "need --views"), (("--views", "2", "--side-occlusion-radius", "0"),
                                                                   "--side-occlusion-radius")):
        code, _, err = run_cli("train", "--motion", "walk", "--frames", "30", *flags, "--out", tmp_path / "x.json")
        assert code == 2 and needle in err and not (tmp_path / "x.json").exists(), err


def test_corrupt_drop(tmp_path):
    code, _, err = run_cli("project", "--motion", "walk", "--frames", "50", "--azimuth", "60", "--out", tmp_path / "t.csv")
    assert code == 0, err
    for p in ("0", "0.5"):
        code, out, err = run_cli("corrupt", tmp_path / "t.csv", "--drop", p, "--out", tmp_path / f"c{p}.csv")
        assert code == 0, err
    n0, n5 = (read_candidates(tmp_path / f"c{p}.csv").counts().sum() for p in ("0", "0.5"))
    assert 0.35 * n0 < n5 < 0.65 * n0


def test_train_arm_posture_makes_a_component_that_labels_a_raised_forearm(tmp_path):
    """A front-view walker whose right forearm is raised: a plain model reads its elbow and wrist
    exchanged; combined with a model trained with --arm-posture right, the mixture labels them."""
    from biomotion.camera import project_motion, subject_camera
    from biomotion.motion import synthesize
    from biomotion.motion.augment import ARMS, arm_posture
    from biomotion.pipeline.evaluate import evaluate_labels
    from biomotion.tracks import read_labels, write_truth

    choices = next(a.choices for a in build_parser()._subparsers._group_actions[0].choices["train"]._actions
                   if a.dest == "arm_posture")
    assert tuple(choices) == ARMS
    common = ("--motion", "walk", "--seeds", "1,2,3,4", "--frames", "120", "--azimuth", "80,90,100", "--augment", "2")
    for name, flags in (("plain", ()), ("raised", ("--arm-posture", "right"))):
        code, _, err = run_cli("train", *common, *flags, "--out", tmp_path / f"{name}.json")
        assert code == 0, err
    assert json.loads((tmp_path / "raised.json").read_text())["provenance"]["arm_posture"] == "right"
    code, _, err = run_cli("train", "--truth", tmp_path / "x.csv", "--arm-posture", "left", "--out", tmp_path / "y.json")
    assert code == 2 and "--arm-posture needs --motion" in err and not (tmp_path / "y.json").exists()
    code, _, err = run_cli("combine", tmp_path / "plain.json", tmp_path / "raised.json", "--out", tmp_path / "mix.json")
    assert code == 0, err
    walker = arm_posture(synthesize("walk", seed=9, n_frames=60), seed=5, arms="right", flex=(110.0, 110.0),
                         abduct=(10.0, 10.0))
    cam, _ = subject_camera(walker, azimuth=90, px_per_m=100, follow=True)
    truth = project_motion(walker, cam)
    write_truth(truth, tmp_path / "t.csv")
    code, _, err = run_cli("corrupt", tmp_path / "t.csv", "--spurious", "4", "--seed", "1", "--out", tmp_path / "c.csv")
    assert code == 0, err
    wrong = {}
    for name in ("plain", "mix"):
        code, _, err = run_cli("label", "--candidates", tmp_path / "c.csv", "--model", tmp_path / f"{name}.json",
                               "--allow-missing", "--scale", "1", "--time-budget", "0",
                               "--out", tmp_path / f"{name}.labels.csv")
        assert code == 0, err
        r = evaluate_labels(read_labels(tmp_path / f"{name}.labels.csv"), truth)
        wrong[name] = max(r["per_part_error"][p] for p in ("right_elbow", "right_wrist"))
    assert wrong["plain"] > 0.5 and wrong["mix"] < 0.1, wrong
