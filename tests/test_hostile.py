"""Hostile inputs (issue "Nothing lost, nothing silently wrong"): each gets one error line, a
non-zero exit, no output left behind and its inputs untouched. (A first part of that issue.)"""

import os
import shutil
import subprocess
import sys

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
