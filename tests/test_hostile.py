"""Hostile inputs (issue "Nothing lost, nothing silently wrong"): each gets one error line (or
one documented warning line), a non-zero exit where the result would be wrong, no output or
temporary file left behind, and its inputs byte-identical. Tests are grouped by the issue's
numbered items; the property-based parser tests are in test_parsers_fuzz.py."""

import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from biomotion.tracks import read_labels

from conftest import SAMPLE, run_cli


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("hostile")
    code, _, err = run_cli("synth", "--motion", "walk", "--frames", "30", "--azimuth", "60", "--px-per-m", "120",
                           "--size", "320x320", "--follow", "--distractors", "2", "--out", d / "ok.mp4")
    assert code == 0, err
    code, _, err = run_cli("detect", d / "ok.mp4", "--out", d / "ok.c.csv")
    assert code == 0, err
    code, _, err = run_cli("train", "--motion", "walk", "--frames", "120", "--azimuth", "55,60,65", "--px-per-m", "120",
                           "--out", d / "model.json")
    assert code == 0, err
    return d


def _one_error(code, err, *words):
    assert code == 2 and err.startswith("biomotion: error:") and err.count("\n") == 1, err
    assert "Traceback" not in err
    for w in words:
        assert w in err, err


def test_candidate_ids_round_trip_in_any_row_order(work, tmp_path):
    lines = (work / "ok.c.csv").read_text().splitlines()
    (tmp_path / "rev.csv").write_text("\n".join([lines[0], *reversed(lines[1:])]) + "\n")
    for name, src in (("a", work / "ok.c.csv"), ("b", tmp_path / "rev.csv")):
        code, _, err = run_cli("label", "--candidates", src, "--model", work / "model.json", "--allow-missing",
                               "--out", tmp_path / f"{name}.csv")
        assert code == 0, err
    a, b = read_labels(tmp_path / "a.csv"), read_labels(tmp_path / "b.csv")
    assert (a.candidate == b.candidate).all() and (a.candidate >= 0).sum() > 100
    dup = lines[:3] + [lines[2]]
    (tmp_path / "dup.csv").write_text("\n".join(dup) + "\n")
    code, _, err = run_cli("label", "--candidates", tmp_path / "dup.csv", "--model", work / "model.json",
                           "--out", tmp_path / "x.csv")
    _one_error(code, err, "appears twice")
    gap = [lines[0], lines[1].replace("0,0,", "0,5,", 1)]
    (tmp_path / "gap.csv").write_text("\n".join(gap) + "\n")
    code, _, err = run_cli("label", "--candidates", tmp_path / "gap.csv", "--model", work / "model.json",
                           "--out", tmp_path / "x.csv")
    _one_error(code, err, "candidate numbers must be 0..0")
    assert not (tmp_path / "x.csv").exists()


@pytest.mark.parametrize("argv,flag", [
    (["detect", "{d}/ok.mp4", "--out", "{d}/ok.mp4"], "--out"),
    (["label", "--candidates", "{d}/ok.c.csv", "--model", "{d}/model.json", "--out", "{d}/ok.c.csv"], "--out"),
    (["label", "--candidates", "{d}/ok.c.csv", "--model", "{d}/model.json", "--out", "{d}/model.json"], "--out"),
    (["corrupt", "{d}/ok.truth.csv", "--out", "{d}/ok.truth.csv"], "--out"),
    (["corrupt", "{d}/ok.truth.csv", "--out", "{d}/c.csv", "--truth-out", "{d}/c.csv"], "--truth-out"),
    (["eval-detect", "--candidates", "{d}/ok.c.csv", "--truth", "{d}/ok.truth.csv", "--json", "{d}/ok.truth.csv"], "--json"),
    (["train", "--truth", "{d}/ok.truth.csv", "--out", "{d}/ok.truth.csv"], "--out"),
    (["synth", "--motion", "{d}/run.truth.csv", "--azimuth", "0", "--out", "{d}/run.mp4"], "its truth CSV"),
])
def test_outputs_never_overwrite_inputs(work, tmp_path, argv, flag):
    d = tmp_path
    for f in ("ok.mp4", "ok.truth.csv", "ok.c.csv", "model.json"):
        shutil.copy(work / f, d / f)
    (d / "run.truth.csv").write_text("frame,time,part,x,y,z\n0,0,head,0,1.7,0\n")
    before = {f: (d / f).read_bytes() for f in os.listdir(d)}
    code, _, err = run_cli(*[a.format(d=d) for a in argv])
    _one_error(code, err, flag)
    assert {f: (d / f).read_bytes() for f in os.listdir(d)} == before  # nothing written, nothing touched


def test_an_output_through_a_link_to_an_input(work, tmp_path):
    shutil.copy(work / "ok.mp4", tmp_path / "ok.mp4")
    os.symlink(tmp_path / "ok.mp4", tmp_path / "link.csv")
    before = (tmp_path / "ok.mp4").read_bytes()
    code, _, err = run_cli("detect", tmp_path / "ok.mp4", "--out", tmp_path / "link.csv")
    _one_error(code, err, "would overwrite")
    assert (tmp_path / "ok.mp4").read_bytes() == before


def _cli(*args, timeout=60):
    """The CLI in a child process (a native crash must not take the test run down)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    return subprocess.run([sys.executable, "-m", "biomotion.pipeline.cli", *map(os.fsdecode, args)],
                          capture_output=True, text=True, timeout=timeout, env=env)


def test_non_utf8_file_names_are_refused_not_crashed(work, tmp_path):
    bad = os.fsdecode(os.fsencode(str(tmp_path)) + b"/\xff.mp4")
    shutil.copy(work / "ok.mp4", bad)
    for args in (["detect", bad, "--out", tmp_path / "c.csv"],
                 ["synth", "--motion", "walk", "--frames", "3", "--azimuth", "0", "--out",
                  os.fsdecode(os.fsencode(str(tmp_path)) + b"/\xfe.mp4")]):
        p = _cli(*args)
        _one_error(p.returncode, p.stderr, "not valid UTF-8")
    assert not (tmp_path / "c.csv").exists()


@pytest.mark.parametrize("flag,value", [("--nn-max", "nan"), ("--nn-max", "inf"), ("--fb-max", "nan"),
                                        ("--k-sigma", "inf"), ("--min-contrast", "nan"), ("--noise-sigma", "nan")])
def test_detect_numbers_are_checked_at_the_boundary(work, tmp_path, flag, value):
    p = _cli("detect", work / "ok.mp4", "--out", tmp_path / "c.csv", flag, value)
    _one_error(p.returncode, p.stderr, flag)
    assert not (tmp_path / "c.csv").exists()


def test_asf_hierarchy_cycle_is_refused_quickly(tmp_path):
    text = (SAMPLE / "cmu" / "35.asf").read_text().splitlines()
    out, inside = [], False
    for line in text:
        if line.startswith(":hierarchy"):
            inside = True
        if inside and line.strip() == "end":
            out.append("    ltibia root")
            inside = False
        out.append(line)
    (tmp_path / "cyc.asf").write_text("\n".join(out) + "\n")
    shutil.copy(SAMPLE / "cmu" / "35_01.amc", tmp_path / "cyc.amc")
    p = _cli("project", "--motion", tmp_path / "cyc.amc", "--azimuth", "0", "--out", tmp_path / "t.csv", timeout=30)
    _one_error(p.returncode, p.stderr, "cycle")
    assert not (tmp_path / "t.csv").exists()


@pytest.mark.parametrize("argv,words", [
    (["eval", "--labels", "{d}/l.csv", "--truth", "{d}/ok.truth.csv", "--radius", "nan"], ["--radius"]),
    (["eval-detect", "--candidates", "{d}/ok.c.csv", "--truth", "{d}/ok.truth.csv", "--radius", "0"], ["--radius"]),
    (["eval-detect", "--candidates", "{d}/ok.c.csv", "--truth", "{d}/ok.truth.csv", "--radius", "-3"], ["--radius"]),
    (["project", "--motion", "walk", "--fps", "0", "--azimuth", "0", "--out", "{d}/t.csv"], ["--fps"]),
    (["project", "--motion", "walk", "--fps", "1e9", "--azimuth", "0", "--out", "{d}/t.csv"], ["--fps"]),
    (["synth", "--motion", "walk", "--frames", "3", "--azimuth", "0", "--noise", "nan", "--out", "{d}/v.mp4"], ["--noise"]),
    (["synth", "--motion", "walk", "--frames", "3", "--azimuth", "0", "--glow", "inf", "--out", "{d}/v.mp4"], ["--glow"]),
    (["synth", "--motion", "walk", "--frames", "3", "--azimuth", "0", "--dropout", "nan", "--out", "{d}/v.mp4"], ["--dropout"]),
    (["corrupt", "{d}/ok.truth.csv", "--jitter", "inf", "--out", "{d}/c.csv"], ["--jitter"]),
    (["corrupt", "{d}/ok.truth.csv", "--drop", "nan", "--out", "{d}/c.csv"], ["--drop"]),
])
def test_bad_numbers_get_one_line(work, tmp_path, argv, words):
    d = tmp_path
    for f in ("ok.truth.csv", "ok.c.csv"):
        shutil.copy(work / f, d / f)
    code, _, err = run_cli("label", "--candidates", d / "ok.c.csv", "--model", work / "model.json", "--allow-missing",
                           "--out", d / "l.csv")
    assert code == 0, err
    before = set(os.listdir(d))
    code, _, err = run_cli(*[a.format(d=d) for a in argv])
    _one_error(code, err, *words)
    assert set(os.listdir(d)) == before


def test_max_nodes_is_checked_once_and_named_as_the_flag(work, tmp_path):
    code, _, err = run_cli("label", "--candidates", work / "ok.c.csv", "--model", work / "model.json",
                           "--max-nodes", "0", "--out", tmp_path / "l.csv")
    _one_error(code, err, "--max-nodes must be at least 1")
    code, _, err = run_cli("run", work / "ok.mp4", "--out", tmp_path / "r", "--max-nodes", "0")
    _one_error(code, err, "--max-nodes must be at least 1")
    assert not (tmp_path / "l.csv").exists() and not (tmp_path / "r").exists()


# ---------------------------------------------------------------- helpers

def _snapshot(d):
    return {f: (d / f).read_bytes() for f in sorted(os.listdir(d)) if (d / f).is_file()}


def _no_temporaries(d):
    left = [f for f in os.listdir(d) if ".part-" in f]
    assert not left, left


def _one_warning(err, *words):
    """Exactly one warning line holds ``words[0]``, and all of ``words``; no traceback."""
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if words[0] in ln]
    assert len(lines) == 1 and lines[0].startswith("biomotion: warning:"), err
    for w in words:
        assert w in lines[0], err


def _limited(nbytes):
    def set_limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))
    return set_limit


def _child(*args, timeout=120, env=None, preexec_fn=None, cwd=None):
    e = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path), **(env or {}))
    return subprocess.run([sys.executable, "-m", "biomotion.pipeline.cli", *map(os.fsdecode, args)],
                          capture_output=True, text=True, timeout=timeout, env=e, preexec_fn=preexec_fn, cwd=cwd)


# ---------------------------------------------------------------- item 2: failed writes

@pytest.mark.parametrize("ext,limit_kb,culprit", [("mp4", 100, "z.mp4"), ("mkv", 100, "z.mkv"),
                                                  ("mkv", 20, "z.truth.csv")])
def test_a_failed_video_write_is_an_error_and_publishes_nothing(tmp_path, ext, limit_kb, culprit):
    p = _child("synth", "--motion", "walk", "--frames", "60", "--azimuth", "45", "--size", "320x240",
               "--noise", "10", "--out", tmp_path / f"z.{ext}", preexec_fn=_limited(limit_kb * 1024))
    _one_error(p.returncode, p.stderr, "cannot write", culprit)
    assert os.listdir(tmp_path) == []  # no video, truth or JSON, and no temporary file


@pytest.fixture
def tiny_disk(tmp_path):
    """A 200 kB tmpfs (needs the right to mount, as root in CI; skipped elsewhere)."""
    d = tmp_path / "tiny"
    d.mkdir()
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=200k", "tmpfs", str(d)], capture_output=True, text=True)
    if p.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs to fill up here: {p.stderr.strip() or p.returncode}")
    yield d
    subprocess.run(["umount", str(d)], check=False)


def test_a_full_disk_is_one_line_and_leaves_nothing(work, tiny_disk):
    code, _, err = run_cli("synth", "--motion", "walk", "--frames", "60", "--azimuth", "45", "--size", "320x240",
                           "--noise", "10", "--out", tiny_disk / "z.mp4")
    _one_error(code, err, "cannot write", "z.mp4")
    code, _, err = run_cli("project", "--motion", "walk", "--frames", "600", "--azimuth", "45", "--out", tiny_disk / "t.csv")
    _one_error(code, err, "cannot write", "t.csv", "the disk is full")
    assert os.listdir(tiny_disk) == []


def test_a_failed_csv_write_is_one_line(work, tmp_path):
    p = _child("detect", work / "ok.mp4", "--out", tmp_path / "c.csv", preexec_fn=_limited(4096))
    _one_error(p.returncode, p.stderr, "cannot write", "c.csv", "file size limit")
    assert os.listdir(tmp_path) == []


def test_every_output_is_checked_before_the_work(tmp_path):
    (tmp_path / "z.json").mkdir()  # synth's settings JSON cannot be written
    code, _, err = run_cli("synth", "--motion", "walk", "--frames", "3", "--azimuth", "0", "--out", tmp_path / "z.mp4")
    _one_error(code, err, "z.json is a folder")
    assert sorted(os.listdir(tmp_path)) == ["z.json"]


def test_an_unwritable_folder_is_named_before_the_work(tmp_path, monkeypatch):
    # as root (CI) permissions do not apply, so the check is made to see a read-only folder
    ro = tmp_path / "ro"
    ro.mkdir()
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: False if str(p) == str(ro) else real(p, mode, **kw))
    code, _, err = run_cli("synth", "--motion", "walk", "--frames", "3", "--azimuth", "0", "--out", ro / "x.mp4")
    _one_error(code, err, "cannot write", "permission denied", "ro")
    assert "codec" not in err and os.listdir(ro) == []


# ---------------------------------------------------------------- item 6: limits, sparse frames

@pytest.mark.parametrize("argv,words", [
    (["synth", "--motion", "walk", "--frames", "1000000000", "--azimuth", "0", "--out", "{d}/v.mp4"], ["--frames", "limit"]),
    (["train", "--motion", "walk", "--frames", "1000000000", "--azimuth", "0", "--out", "{d}/m.json"], ["--frames", "limit"]),
    (["project", "--motion", "walk", "--frames", "1000000000", "--azimuth", "0", "--out", "{d}/t.csv"], ["--frames"]),
    (["corrupt", "{d}/ok.truth.csv", "--spurious", "1000000000", "--out", "{d}/c.csv"], ["--spurious", "limit"]),
    (["synth", "--motion", "walk", "--frames", "3", "--azimuth", "0", "--distractors", "100000", "--out", "{d}/v.mp4"],
     ["--distractors", "limit"]),
    (["synth", "--motion", "walk", "--frames", "5", "--azimuth", "0", "--size", "4096x4096", "--out", "{d}/v.mkv"],
     ["--size", "limit", "BIOMOTION_MAX_PIXELS"]),
    (["project", "--motion", "{sample}/cmu/12_01_240.bvh", "--fps", "100000", "--azimuth", "0", "--out", "{d}/t.csv"],
     ["--fps"]),
])
def test_one_bad_number_cannot_exhaust_memory(work, tmp_path, argv, words):
    shutil.copy(work / "ok.truth.csv", tmp_path / "ok.truth.csv")
    before = _snapshot(tmp_path)
    code, _, err = run_cli(*[a.format(d=tmp_path, sample=SAMPLE) for a in argv])
    _one_error(code, err, *words)
    assert _snapshot(tmp_path) == before


def test_a_limit_can_be_raised_or_lowered_by_its_variable(tmp_path, monkeypatch):
    monkeypatch.setenv("BIOMOTION_MAX_FRAMES", "50")
    code, _, err = run_cli("project", "--motion", "walk", "--frames", "60", "--azimuth", "0", "--out", tmp_path / "t.csv")
    _one_error(code, err, "limit of 50", "BIOMOTION_MAX_FRAMES")
    monkeypatch.setenv("BIOMOTION_MAX_FRAMES", "60")
    code, _, err = run_cli("project", "--motion", "walk", "--frames", "60", "--azimuth", "0", "--out", tmp_path / "t.csv")
    assert code == 0, err
    monkeypatch.setenv("BIOMOTION_MAX_FRAMES", "lots")
    code, _, err = run_cli("project", "--motion", "walk", "--frames", "6", "--azimuth", "0", "--out", tmp_path / "u.csv")
    _one_error(code, err, "BIOMOTION_MAX_FRAMES")


def test_a_far_frame_number_is_stored_sparsely(work, tmp_path):
    far = 100_000_000
    lines = (work / "ok.truth.csv").read_text().splitlines()
    (tmp_path / "t.csv").write_text("\n".join(lines + [lines[1].replace("0,", f"{far},", 1)]) + "\n")
    lines = (work / "ok.c.csv").read_text().splitlines()
    (tmp_path / "c.csv").write_text("\n".join(lines + [ln.replace("29,", f"{far},", 1) for ln in lines
                                                       if ln.startswith("29,")]) + "\n")
    steps = [
        ["label", "--candidates", tmp_path / "c.csv", "--model", work / "model.json", "--allow-missing",
         "--out", tmp_path / "l.csv"],
        ["eval", "--labels", tmp_path / "l.csv", "--truth", tmp_path / "t.csv", "--json", tmp_path / "e.json"],
        ["eval-detect", "--candidates", tmp_path / "c.csv", "--truth", tmp_path / "t.csv"],
        ["corrupt", tmp_path / "t.csv", "--spurious", "2", "--out", tmp_path / "k.csv"],
    ]
    # Each in a fresh child, whose own peak memory is measured: VmHWM of /proc/self/status (the
    # high-water mark of the program the child runs). ru_maxrss would not do: Linux carries the
    # forking parent's resident size over into it, and this test process may itself hold 1 GB.
    peak = ("import re, resource, sys\nfrom biomotion.pipeline.cli import main\nc = main(sys.argv[1:])\n"
            "try:\n    kb = int(re.search(r'VmHWM:\\s*(\\d+)', open('/proc/self/status').read()).group(1))\n"
            "except (OSError, AttributeError):\n    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
            "print(kb)\nsys.exit(c)")
    for argv in steps:
        p = subprocess.run([sys.executable, "-c", peak, *map(str, argv)], capture_output=True, text=True, timeout=120,
                           env=dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path)))
        assert p.returncode == 0, p.stderr
        assert int(p.stdout.split()[-1]) < 1_000_000, (argv[0], p.stdout.split()[-1])  # kB: under 1 GB
    from biomotion.tracks import read_candidates, read_truth

    assert read_labels(tmp_path / "l.csv").frame_numbers[-1] == far
    assert read_candidates(tmp_path / "k.csv").frame_numbers[-1] == far
    assert read_truth(tmp_path / "t.csv").n_frames == 31
    assert json.loads((tmp_path / "e.json").read_text())["frames"] == 31


# ---------------------------------------------------------------- item 7: bounded labelling

def _candidates_file(path, frames):
    rows = ["frame,candidate,x,y,vx,vy,track"]
    for t, arr in enumerate(frames):
        rows += [f"{t},{c},{x:.6g},{y:.6g},{vx:.6g},{vy:.6g}," for c, (x, y, vx, vy) in enumerate(arr)] or [f"{t},,,,,,"]
    path.write_text("\n".join(rows) + "\n")


def test_frames_without_any_candidate_get_the_detectors_advice_not_allow_missing(work, tmp_path):
    """A candidates file with no candidate at all (nothing was detected) says so, in one warning
    that points at the detector's thresholds; --allow-missing, which cannot help, is advised
    only where some frames had candidates but fewer than the parts."""
    _candidates_file(tmp_path / "none.csv", [np.zeros((0, 4))] * 3)
    code, _, err = run_cli("label", "--candidates", tmp_path / "none.csv", "--model", work / "model.json",
                           "--out", tmp_path / "l.csv")
    assert code == 0, err
    _one_warning(err, "no candidates in any of the 3 frame(s)", "--k-sigma", "--min-contrast")
    assert "--allow-missing" not in err
    _candidates_file(tmp_path / "few.csv", [np.zeros((0, 4)), np.random.default_rng(0).uniform(0, 300, (3, 4))])
    code, _, err = run_cli("label", "--candidates", tmp_path / "few.csv", "--model", work / "model.json",
                           "--out", tmp_path / "l2.csv")
    assert code == 0, err
    _one_warning(err, "2 frame(s) had fewer candidates than", "--allow-missing")


def test_a_frame_over_the_candidate_limit_is_not_searched(work, tmp_path, monkeypatch):
    rng = np.random.default_rng(0)
    frames = [rng.uniform(0, 300, (n, 4)) for n in (12, 40, 12)]
    _candidates_file(tmp_path / "c.csv", frames)
    monkeypatch.setenv("BIOMOTION_MAX_CANDIDATES", "30")
    code, _, err = run_cli("label", "--candidates", tmp_path / "c.csv", "--model", work / "model.json",
                           "--allow-missing", "--always-person", "--out", tmp_path / "l.csv")
    assert code == 0, err
    _one_warning(err, "1 frame(s) had more than 30 candidates", "BIOMOTION_MAX_CANDIDATES")
    lab = read_labels(tmp_path / "l.csv")
    assert (lab.candidate[1] == -1).all()


def test_the_view_and_scale_search_skips_crowded_frames(work):
    from biomotion.label import load_model
    from biomotion.label.compiled import compile_model
    from biomotion.label.scale import ScaleSearch, choose_view_and_scale

    cm = compile_model(load_model(work / "model.json"))
    rng = np.random.default_rng(2)
    crowded = [rng.uniform(0, 300, (80, 4)) for _ in range(3)]
    assert choose_view_and_scale([cm], crowded) is None  # 80 > 64: not searched, the window keeps its scale
    got = choose_view_and_scale([cm], crowded, search=ScaleSearch(max_candidates=80, coarse=2, fine=1, sample=1))
    assert got is not None and got[0] == 0


@pytest.mark.parametrize("kind", ["few", "coincident", "huge"])
def test_unusual_frames_finish_with_distinct_labels(work, tmp_path, kind):
    rng = np.random.default_rng(1)
    if kind == "few":  # 1-10 candidates a frame, missing parts allowed
        frames = [rng.uniform(100, 200, (int(rng.integers(1, 11)), 4)) for _ in range(60)]
    elif kind == "coincident":  # 30 points on one spot
        frames = [np.tile([150.0, 150.0, 1.0, 0.0], (30, 1)) for _ in range(20)]
    else:  # coordinates of 1e30
        frames = [np.concatenate([rng.uniform(100, 200, (16, 4)), np.full((4, 4), 1e30)]) for _ in range(20)]
    _candidates_file(tmp_path / "c.csv", frames)
    p = _child("label", "--candidates", tmp_path / "c.csv", "--model", work / "model.json", "--allow-missing",
               "--always-person", "--frames-out", tmp_path / "f.csv", "--out", tmp_path / "l.csv", timeout=120)
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr and "RuntimeWarning" not in p.stderr
    lab = read_labels(tmp_path / "l.csv")
    for row in lab.candidate:
        used = row[row >= 0]
        assert len(used) == len(set(used.tolist()))


# ---------------------------------------------------------------- item 8: kills

def _kill_inputs(d):
    code, _, err = run_cli("synth", "--motion", "walk", "--frames", "900", "--azimuth", "60", "--size", "320x240",
                           "--distractors", "4", "--follow", "--px-per-m", "120", "--out", d / "in.mp4")
    assert code == 0, err
    code, _, err = run_cli("detect", d / "in.mp4", "--out", d / "in.c.csv")
    assert code == 0, err


_KILLED = {
    "synth": ["synth", "--motion", "walk", "--frames", "20000", "--azimuth", "45", "--size", "320x240",
              "--out", "{o}/long.mp4"],
    "detect": ["detect", "{i}/in.mp4", "--out", "{o}/c.csv"],
    "label": ["label", "--candidates", "{i}/in.c.csv", "--allow-missing", "--scale", "auto", "--out", "{o}/l.csv"],
    "corrupt": ["corrupt", "{i}/big.truth.csv", "--spurious", "20", "--out", "{o}/c.csv", "--truth-out", "{o}/t.csv"],
    "project": ["project", "--motion", "walk", "--frames", "400000", "--azimuth", "0", "--out", "{o}/p.csv"],
}
_COMPLETE = {"synth": {"long.mp4", "long.truth.csv", "long.json"}, "detect": {"c.csv"}, "label": {"l.csv"},
             "corrupt": {"c.csv", "t.csv"}, "project": {"p.csv"}}


@pytest.fixture(scope="module")
def kill_inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("kill")
    _kill_inputs(d)
    code, _, err = run_cli("project", "--motion", "walk", "--frames", "60000", "--azimuth", "0",
                           "--out", d / "big.truth.csv")
    assert code == 0, err
    return d


@pytest.mark.slow
@pytest.mark.parametrize("command", sorted(_KILLED))
def test_a_kill_leaves_nothing_or_the_complete_outputs(kill_inputs, tmp_path, command):
    rng = np.random.default_rng(sum(map(ord, command)))
    before = _snapshot(kill_inputs)
    for k, sig in enumerate([signal.SIGTERM, signal.SIGHUP, signal.SIGTERM]):
        out = tmp_path / f"{sig.name}{k}"
        out.mkdir()
        argv = [a.format(i=kill_inputs, o=out) for a in _KILLED[command]]
        e = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
        p = subprocess.Popen([sys.executable, "-m", "biomotion.pipeline.cli", *argv], env=e,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(float(rng.uniform(1.5, 4.0)))  # after start-up (about 1 s), at a random moment of the work
        p.send_signal(sig)
        _, err = p.communicate(timeout=60)
        left = set(os.listdir(out))
        if p.returncode == 0:  # finished before the signal
            assert left == _COMPLETE[command], left
        elif p.returncode == -sig:  # the default action: still importing, or already exiting after the work
            assert left in (set(), _COMPLETE[command]), left
        else:
            assert p.returncode == 128 + sig, (p.returncode, err)
            assert err.strip().endswith(f"terminated by {sig.name}"), err
            assert left in (set(), _COMPLETE[command]), left  # all or nothing
        assert "Traceback" not in err
    assert _snapshot(kill_inputs) == before


_SWALLOWER = """
import os, signal, sys, threading, time
import biomotion.pipeline.commands.eval as ev
from biomotion.pipeline.cli import main

def swallowing(args):  # the signal lands where its exception is lost, and the work goes on
    global t0
    threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGTERM)).start()
    t0 = time.monotonic()
    try:
        time.sleep(5)
    except BaseException:
        pass
    while time.monotonic() < t0 + 20:
        time.sleep(0.01)
    return 0

ev.main = swallowing
code = main(["eval", "--labels", sys.argv[1], "--truth", sys.argv[1]])
print(code, round(time.monotonic() - t0, 2))
"""


def test_a_signal_a_library_swallows_still_stops_the_command(tmp_path):
    """A command whose work loses the `Terminated` a SIGTERM raised and goes on (as `synth` did
    once in 16 kills: a signal handled inside a callback whose exception Python cannot
    propagate) is stopped all the same, within a second: the exception is raised again."""
    (tmp_path / "x.csv").write_text("frame,part\n")
    e = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    out = subprocess.run([sys.executable, "-c", _SWALLOWER, str(tmp_path / "x.csv")], env=e, capture_output=True,
                         text=True, timeout=60)
    code, seconds = out.stdout.split()
    assert int(code) == 128 + signal.SIGTERM, out
    assert float(seconds) < 5, out
    assert "terminated by SIGTERM" in out.stderr


# ---------------------------------------------------------------- item 9: silent wrong results

@pytest.mark.parametrize("mass", [1.5, 0, "NaN"])
def test_a_model_field_out_of_range_is_refused(work, tmp_path, mass):
    doc = json.loads((work / "model.json").read_text())
    doc["missing_mass"] = mass
    (tmp_path / "m.json").write_text(json.dumps(doc).replace('"NaN"', "NaN"))
    before = _snapshot(tmp_path)
    code, _, err = run_cli("label", "--candidates", work / "ok.c.csv", "--model", tmp_path / "m.json",
                           "--allow-missing", "--out", tmp_path / "l.csv")
    _one_error(code, err, "missing_mass must be a probability in (0, 1)")
    assert _snapshot(tmp_path) == before


@pytest.mark.parametrize("field,value,words", [("var_floor", -1, "var_floor"), ("presence_floor", 0.7, "presence_floor")])
def test_other_model_fields_are_checked(work, tmp_path, field, value, words):
    doc = json.loads((work / "model.json").read_text())
    doc[field] = value
    (tmp_path / "m.json").write_text(json.dumps(doc))
    before = _snapshot(tmp_path)
    code, _, err = run_cli("label", "--candidates", work / "ok.c.csv", "--model", tmp_path / "m.json",
                           "--out", tmp_path / "l.csv")
    _one_error(code, err, words)
    assert _snapshot(tmp_path) == before


def _labels(work, d):
    code, _, err = run_cli("label", "--candidates", work / "ok.c.csv", "--model", work / "model.json", "--allow-missing",
                           "--out", d / "l.csv")
    assert code == 0, err
    return (d / "l.csv").read_text().splitlines()


def test_eval_matches_frames_by_number(work, tmp_path):
    lines = _labels(work, tmp_path)
    shifted = [lines[0]] + [f"{int(ln.split(',', 1)[0]) + 30},{ln.split(',', 1)[1]}" for ln in lines[1:]]
    (tmp_path / "late.csv").write_text("\n".join(shifted) + "\n")
    before = _snapshot(tmp_path)
    code, _, err = run_cli("eval", "--labels", tmp_path / "late.csv", "--truth", work / "ok.truth.csv",
                           "--json", tmp_path / "late.json")
    _one_error(code, err, "no frame numbers in common", "frames 30–59", "frames 0–29")
    assert _snapshot(tmp_path) == before
    half = [lines[0]] + [ln for ln in lines[1:] if int(ln.split(",", 1)[0]) < 20]
    (tmp_path / "half.csv").write_text("\n".join(half) + "\n")
    code, out, err = run_cli("eval", "--labels", tmp_path / "half.csv", "--truth", work / "ok.truth.csv",
                             "--json", tmp_path / "e.json")
    assert code == 0, err
    _one_warning(err, "10 frame(s) of the truth have no labels", "scoring the 20 frames")
    res = json.loads((tmp_path / "e.json").read_text())
    assert res["frames"] == 20 and res["frames_only_in_truth"] == 10 and res["frames_only_in_labels"] == 0
    code, out, err = run_cli("eval", "--labels", tmp_path / "l.csv", "--truth", work / "ok.truth.csv",
                             "--json", tmp_path / "full.json")
    full = json.loads((tmp_path / "full.json").read_text())
    assert full["frames"] == 30 and "note" not in full and err == ""


def test_eval_detect_counts_trailing_frames_without_candidates(work, tmp_path):
    lines = (work / "ok.c.csv").read_text().splitlines()
    keep = [lines[0]] + [ln for ln in lines[1:] if int(ln.split(",", 1)[0]) < 25] + [f"{t},,,,,," for t in range(25, 30)]
    (tmp_path / "c.csv").write_text("\n".join(keep) + "\n")
    code, _, err = run_cli("eval-detect", "--candidates", tmp_path / "c.csv", "--truth", work / "ok.truth.csv",
                           "--json", tmp_path / "e.json")
    assert code == 0, err
    full = json.loads((tmp_path / "e.json").read_text())
    assert full["frames"] == 30 and full["recall"] < 25 / 30 + 0.01  # the 5 empty frames count as not found


def test_truncated_inputs_are_read_with_a_warning(work, tmp_path):
    code, _, err = run_cli("synth", "--motion", "walk", "--frames", "60", "--azimuth", "45", "--size", "320x240",
                           "--noise", "10", "--out", tmp_path / "v.mkv")
    assert code == 0, err
    raw = (tmp_path / "v.mkv").read_bytes()
    (tmp_path / "cut.mkv").write_bytes(raw[:len(raw) // 3])
    p = _child("detect", tmp_path / "cut.mkv", "--out", tmp_path / "c.csv")
    assert p.returncode == 0, p.stderr
    _one_warning(p.stderr, "of the 60 frames its container announces could be decoded")
    assert "[matroska" not in p.stderr and "WARN" not in p.stderr  # FFmpeg's own log is quiet

    text = (SAMPLE / "cmu" / "12_01_240.bvh").read_text()
    (tmp_path / "short.bvh").write_text(text.replace("Frames: 240", "Frames: 100"))
    code, out, err = run_cli("project", "--motion", tmp_path / "short.bvh", "--azimuth", "0", "--out", tmp_path / "t.csv")
    assert code == 0, err
    _one_warning(err, "Frames: 100", "holds 240 frames", "reading the first 100")

    sys.path.insert(0, str(os.path.dirname(__file__)))
    from test_cli_options import _c3d

    c3d, mapping = _c3d(tmp_path)
    raw = c3d.read_bytes()
    (tmp_path / "cut.c3d").write_bytes(raw[:len(raw) * 3 // 4])
    code, out, err = run_cli("project", "--motion", tmp_path / "cut.c3d", "--mapping", mapping, "--azimuth", "0",
                             "--out", tmp_path / "c3.csv")
    assert code == 0, err
    _one_warning(err, "of the 20 frames its header announces could be read")


@pytest.mark.parametrize("argv,words", [
    (["project", "--motion", "{sample}/cmu/35_01.amc", "--scale", "nan", "--azimuth", "0", "--out", "{d}/t.csv"], ["--scale"]),
    (["project", "--motion", "{sample}/cmu/35_01.amc", "--scale", "-1", "--azimuth", "0", "--out", "{d}/t.csv"], ["--scale"]),
    (["label", "--candidates", "{d}/ok.c.csv", "--model", "{d}/model.json", "--scale", "nan", "--out", "{d}/l.csv"], ["--scale"]),
    (["label", "--candidates", "{d}/ok.c.csv", "--model", "{d}/model.json", "--scale", "0", "--out", "{d}/l.csv"], ["--scale"]),
    (["train", "--truth", "{d}/ok.truth.csv", "--dropout", "-1", "--out", "{d}/m.json"], ["--dropout"]),
    (["train", "--motion", "walk", "--frames", "30", "--azimuth", "0", "--dropout", "-1", "--out", "{d}/m.json"], ["--dropout"]),
    (["train", "--truth", "{d}/ok.truth.csv", "--presence-floor", "0.6", "--out", "{d}/m.json"], ["--presence-floor"]),
    (["train", "--truth", "{d}/ok.truth.csv", "--var-floor", "nan", "--out", "{d}/m.json"], ["--var-floor"]),
    (["project", "--motion", "walk", "--px-per-m", "1e-9", "--azimuth", "0", "--out", "{d}/t.csv"], ["--px-per-m"]),
    (["synth", "--motion", "walk", "--frames", "3", "--px-per-m", "1e-9", "--azimuth", "0", "--out", "{d}/v.mp4"], ["--px-per-m"]),
    (["synth", "--motion", "walk", "--frames", "3", "--azimuth", "0", "--flicker", "nan", "--out", "{d}/v.mp4"], ["--flicker"]),
])
def test_more_bad_numbers_get_one_line(work, tmp_path, argv, words):
    for f in ("ok.truth.csv", "ok.c.csv", "model.json"):
        shutil.copy(work / f, tmp_path / f)
    before = _snapshot(tmp_path)
    code, _, err = run_cli(*[a.format(d=tmp_path, sample=SAMPLE) for a in argv])
    _one_error(code, err, *words)
    assert _snapshot(tmp_path) == before


def test_duplicate_rows_are_refused(work, tmp_path):
    truth = (work / "ok.truth.csv").read_text().splitlines()
    (tmp_path / "t.csv").write_text("\n".join(truth + [truth[3]]) + "\n")
    code, _, err = run_cli("eval-detect", "--candidates", work / "ok.c.csv", "--truth", tmp_path / "t.csv",
                           "--json", tmp_path / "e.json")
    _one_error(code, err, "appears twice", f"{len(truth) + 1}")
    assert not (tmp_path / "e.json").exists()
    labels = _labels(work, tmp_path)
    (tmp_path / "l2.csv").write_text("\n".join(labels + [labels[5]]) + "\n")
    code, _, err = run_cli("eval", "--labels", tmp_path / "l2.csv", "--truth", work / "ok.truth.csv")
    _one_error(code, err, "appears twice")
    from biomotion.motion import synthesize, write_motion_csv

    write_motion_csv(synthesize("walk", seed=0, n_frames=5), tmp_path / "motion.csv")
    rows = (tmp_path / "motion.csv").read_text().splitlines()
    (tmp_path / "dup.csv").write_text("\n".join(rows + [rows[2]]) + "\n")
    code, _, err = run_cli("project", "--motion", tmp_path / "dup.csv", "--azimuth", "0", "--out", tmp_path / "p.csv")
    _one_error(code, err, "appears twice")
    assert not (tmp_path / "p.csv").exists()


# ---------------------------------------------------------------- item 10: one line, not a traceback

def _bvh_variant(tmp_path, name, edit):
    text = (SAMPLE / "cmu" / "12_01_240.bvh").read_text()
    (tmp_path / name).write_text(edit(text))
    return tmp_path / name


def _asf_variant(tmp_path, edit):
    (tmp_path / "v.asf").write_text(edit((SAMPLE / "cmu" / "35.asf").read_text()))
    shutil.copy(SAMPLE / "cmu" / "35_01.amc", tmp_path / "v.amc")
    return tmp_path / "v.amc"


def _first_dof(text, new):
    lines = text.splitlines()
    i = next(i for i, ln in enumerate(lines) if ln.strip().startswith("dof "))
    lines[i] = "    " + new
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("case", ["offset-before-root", "channels-before-root", "zzz", "amc-count", "asf-dof-rx",
                                  "asf-length-0", "mapping-number", "mapping-bytes", "model-deep"])
def test_malformed_files_get_one_line(work, tmp_path, case):
    out = tmp_path / "t.csv"
    argv = None
    if case == "offset-before-root":
        src = _bvh_variant(tmp_path, "a.bvh", lambda t: t.replace("HIERARCHY\n", "HIERARCHY\nOFFSET 0 0 0\n", 1))
    elif case == "channels-before-root":
        src = _bvh_variant(tmp_path, "a.bvh", lambda t: t.replace("HIERARCHY\n", "HIERARCHY\nCHANNELS 1 Xrotation\n", 1))
    elif case == "zzz":
        import re

        src = _bvh_variant(tmp_path, "a.bvh", lambda t: re.sub(r"CHANNELS 3 \w+ \w+ \w+", "CHANNELS 3 Zrotation Zrotation Zrotation", t, count=1))
    elif case == "amc-count":
        text = (SAMPLE / "cmu" / "35_01.amc").read_text().splitlines()
        i = next(i for i, ln in enumerate(text) if ln.startswith("lfemur"))
        text[i] += " 1.5"
        (tmp_path / "v.amc").write_text("\n".join(text) + "\n")
        shutil.copy(SAMPLE / "cmu" / "35.asf", tmp_path / "v.asf")
        src = tmp_path / "v.amc"
    elif case == "asf-dof-rx":
        src = _asf_variant(tmp_path, lambda t: _first_dof(t, "dof rx rx rx"))
    elif case == "asf-length-0":
        import re

        src = _asf_variant(tmp_path, lambda t: re.sub(r"length [0-9.]+", "length 0", t, count=1))
    elif case in ("mapping-number", "mapping-bytes"):
        sys.path.insert(0, str(os.path.dirname(__file__)))
        from test_cli_options import _c3d

        src, mapping = _c3d(tmp_path)
        if case == "mapping-number":
            mapping.write_text('{"parts": {"head": 5}}')
        else:
            mapping.write_bytes(b'{"parts": {"head": "\xff\xfe"}}')
        argv = ["project", "--motion", src, "--mapping", mapping, "--azimuth", "0", "--out", out]
    else:
        (tmp_path / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
        argv = ["label", "--candidates", work / "ok.c.csv", "--model", tmp_path / "deep.json", "--out", out]
    argv = argv or ["project", "--motion", src, "--azimuth", "0", "--out", out]
    before = _snapshot(tmp_path)
    p = _child(*argv, timeout=60)
    _one_error(p.returncode, p.stderr)
    assert _snapshot(tmp_path) == before  # inputs untouched, nothing written


# ---------------------------------------------------------------- item 11: messages that say what is wrong

def test_messages_name_the_real_cause(work, tmp_path):
    code, _, err = run_cli("synth", "--motion", "walk", "--frames", "3", "--azimuth", "0", "--fps", "1e9",
                           "--out", tmp_path / "v.mp4")
    _one_error(code, err, "--fps must be a frame rate in [1, 1000] Hz")
    code, _, err = run_cli("synth", "--motion", "walk", "--frames", "3", "--azimuth", "0", "--size", "8192x8192",
                           "--out", tmp_path / "v.mp4")
    _one_error(code, err, "--size", "limit")
    assert "codec" not in err and ".part-" not in err
    os.symlink(tmp_path / "loop1", tmp_path / "loop2")
    os.symlink(tmp_path / "loop2", tmp_path / "loop1")
    code, _, err = run_cli("detect", tmp_path / "loop1", "--out", tmp_path / "c.csv")
    _one_error(code, err, "a loop of symbolic links")
    code, out, err = run_cli("detect", work / "ok.mp4", "--noise-sigma", "2", "--out", tmp_path / "c.csv")
    assert code == 0 and "noise sigma 2.00, as given" in out, out
    assert os.listdir(tmp_path) == ["c.csv", "loop1", "loop2"] or set(os.listdir(tmp_path)) == {"c.csv", "loop1", "loop2"}


def test_a_graph_that_differs_under_the_same_name_says_so(work, tmp_path):
    code, _, err = run_cli("train", "--truth", work / "ok.truth.csv", "--graph", "b", "--out", tmp_path / "b.json")
    assert code == 0, err
    doc = json.loads((tmp_path / "b.json").read_text())
    doc["graph"]["name"] = "a"  # graph (b)'s triangles under the name of graph (a)
    (tmp_path / "m.json").write_text(json.dumps(doc))
    code, _, err = run_cli("label", "--candidates", work / "ok.c.csv", "--model", tmp_path / "m.json",
                           "--graph", "a", "--out", tmp_path / "l.csv")
    _one_error(code, err, "is not the built-in graph 'a'")


@pytest.mark.parametrize("case", ["no-hips", "gaps"])
def test_odd_motions_print_no_numpy_warnings(tmp_path, case):
    from biomotion.motion import synthesize, write_motion_csv

    write_motion_csv(synthesize("walk", seed=0, n_frames=40), tmp_path / "m.csv")
    rows = (tmp_path / "m.csv").read_text().splitlines()
    if case == "no-hips":
        rows = [r for r in rows if ",l_hip," not in r and ",r_hip," not in r]
    else:
        rows = [r for r in rows if not r.split(",")[0] in {str(t) for t in range(10, 20)}]
    (tmp_path / "m.csv").write_text("\n".join(rows) + "\n")
    p = _child("project", "--motion", tmp_path / "m.csv", "--azimuth", "30", "--out", tmp_path / "t.csv")
    assert "RuntimeWarning" not in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert p.returncode in (0, 2)


# ---------------------------------------------------------------- item 4: threads wound down

def test_a_failing_consumer_stops_every_stage_of_a_chain():
    import threading

    from biomotion.threads import prefetch

    def endless():
        i = 0
        while True:
            yield i
            i += 1

    chain = prefetch(prefetch(prefetch(endless()), lambda x: x * 2), lambda x: x + 1)
    with pytest.raises(RuntimeError):
        for k, _ in enumerate(chain):
            if k == 3:
                raise RuntimeError("consumer failed")
    chain.close()
    deadline = time.time() + 5
    while time.time() < deadline and any(t.name == "biomotion-prefetch" for t in threading.enumerate()):
        time.sleep(0.01)
    assert not [t for t in threading.enumerate() if t.name == "biomotion-prefetch"]


def test_a_signal_a_library_swallowed_still_stops_the_command(monkeypatch, capsys):
    """trimesh catches BaseException around ``import networkx``: a SIGHUP that lands there is
    swallowed and the import fails later with an unrelated error. The command must still stop
    as terminated (128 + signal), not with a traceback."""
    import biomotion.pipeline.cli as cli_mod

    def swallowing_run(args):
        try:
            cli_mod._terminate(signal.SIGHUP, None)  # what the handler does when the signal lands
        except BaseException:  # noqa: BLE001 - as the library does
            pass
        raise ValueError("duplicate name in dispatch namespace")  # the later, unrelated failure

    monkeypatch.setattr(cli_mod, "_run", swallowing_run)
    assert cli_mod.main(["eval", "--labels", "x.csv", "--truth", "y.csv"]) == 128 + signal.SIGHUP
    assert capsys.readouterr().err.strip().endswith("terminated by SIGHUP")
    monkeypatch.setattr(cli_mod, "_run", lambda args: (_ for _ in ()).throw(ValueError("plain bug")))
    with pytest.raises(ValueError):  # no signal: a bug still shows as one
        cli_mod.main(["eval", "--labels", "x.csv", "--truth", "y.csv"])
