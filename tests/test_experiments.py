"""`biomotion experiment` (the paper's experiments, docs/RESULTS.md): each runs in its --quick
form on the synthetic subject, and its numbers obey what the protocol implies (not stored values)."""

import json

import numpy as np
import pytest

from biomotion.body import PARTS
from biomotion.experiments import run_experiment

from conftest import run_cli


def _rate(x):
    assert 0.0 <= x <= 1.0, x
    return x


def test_table1_cli_writes_its_table_json_and_figure(tmp_path):
    code, out, err = run_cli("experiment", "table1", "--quick", "--out", tmp_path)
    assert code == 0, err
    assert "| (a) |" in out and "paper label" in out
    res = json.loads((tmp_path / "table1-synthetic-clean-quick.json").read_text())
    assert (tmp_path / "table1-synthetic-clean-quick.png").stat().st_size > 1000
    a, b = res["results"]["a"], res["results"]["b"]
    assert _rate(a["label_error"]) <= 0.05  # same walker, same view: near perfect, as in the paper
    assert _rate(a["frame_error"]) >= a["label_error"] and _rate(b["frame_error"]) >= b["label_error"]
    assert a["frames"] == b["frames"] > 100


def test_fig5_local_errors(tmp_path):
    res, table = run_experiment("fig5", quick=True)
    for g in ("a", "b"):
        r = res["graphs"][g]
        assert len(r["joint_error"]) == len(r["conditional_error"]) == 14
        joint, cond = np.array(r["joint_error"]), np.array(r["conditional_error"])
        assert ((0 <= joint) & (joint <= 1)).all() and ((0 <= cond) & (cond <= 1)).all()
        assert cond.mean() <= joint.mean()  # one free marker among 14 is easier than a triplet among 3360
    assert "| (b) | 14 |" in table


@pytest.mark.slow
def test_fig7_view_sweeps():
    res, _ = run_experiment("fig7", quick=True)
    for name, pts in res["curves"].items():
        for p in pts:
            assert _rate(p["frame_error_mod_swap"]) <= _rate(p["frame_error"]) + 1e-12
    at = {p["azimuth"]: p for p in res["curves"]["train 90"]}
    assert at[90]["label_error"] <= 0.05  # trained and tested at 90 degrees
    assert at[90]["label_error"] < at[0]["label_error"] and at[90]["label_error"] < at[180]["label_error"]


@pytest.mark.parametrize("name", ["table2", "table3"])
def test_segment_tables(name):
    res, table = run_experiment(name, quick=True)
    r = res["results"]
    for seq in ("W3", "HW", "DA", "ALL"):
        e = r[seq]
        parts = (e["false_accept_rate"], e["false_reject_rate"], e["wrong_label_rate"])
        assert abs(sum(parts) - _rate(e["label_error"])) < 1e-9  # every error is one of the three kinds
        assert e["label_error_mod_swap"] <= e["label_error"] + 1e-12
        if name == "table2":
            assert e["false_accept_rate"] == 0 == e["false_reject_rate"]  # no missing state, all present
        assert set(e["per_part_error"]) == set(PARTS)
    w = [r[s]["frames"] for s in ("W3", "HW", "DA")]
    assert r["ALL"]["frames"] == sum(w)
    assert abs(r["ALL"]["label_error"] - np.average([r[s]["label_error"] for s in ("W3", "HW", "DA")], weights=w)) < 1e-9
    assert "paper frame error" in table


def test_table4_removed_parts():
    res, _ = run_experiment("table4", quick=True)
    runs = res["runs"]
    assert runs["none"]["ALL"]["false_reject_rate"] == 0  # clean data, every part present
    for name, r in runs.items():
        if name != "none":
            # the removed part is absent in every frame: labelling it is a false reject, never a false accept
            assert r["ALL"]["per_part_false_accept"][name] == 0
    assert set(res["overall"]) == {"ALL", "W3", "HW", "DA"}


def test_from_pixels_uses_rendered_video(tmp_path):
    code, out, err = run_cli("experiment", "table1", "--quick", "--from-pixels", "--out", tmp_path)
    assert code == 0, err
    res = json.loads((tmp_path / "table1-synthetic-pixels-quick.json").read_text())
    assert res["mode"] == "pixels" and list((tmp_path / "cache").glob("*.c.csv"))  # rendered, detected, cached
    a = res["results"]["a"]
    assert 0 < a["frames"] and _rate(a["label_error"]) < 0.2


def test_an_unknown_subject_or_missing_data_is_one_line(monkeypatch, tmp_path):
    monkeypatch.setenv("BIOMOTION_MOCAP", str(tmp_path))  # a folder without the Bandai-Namco files
    import biomotion.label.default as default

    monkeypatch.setattr(default, "find_mocap", lambda explicit: tmp_path)
    code, _, err = run_cli("experiment", "table1", "--subject", "bandai", "--quick")
    assert code == 2 and err.startswith("biomotion: error:") and "BIOMOTION_MOCAP" in err and err.count("\n") == 1


def test_the_rendered_cache_is_not_reused_across_detector_defaults(monkeypatch, tmp_path):
    """`evaluation_data` caches detected clips under a key that holds the detector's default
    settings: the same clip is read back while they stay, and detected again when one changes."""
    from dataclasses import dataclass

    import biomotion.detect as detect
    import biomotion.experiments as ex
    from biomotion.motion.synthetic import synthesize

    calls = []
    real = ex._rendered

    def counted(motion, azimuth, *, seed):
        calls.append(seed)
        return real(motion, azimuth, seed=seed)

    monkeypatch.setattr(ex, "_rendered", counted)
    seq = ex.Sequence("walk", [synthesize("walk", seed=5, n_frames=6)], "synthetic")
    first = ex.evaluation_data(seq, 45, from_pixels=True, cache=tmp_path)
    again = ex.evaluation_data(seq, 45, from_pixels=True, cache=tmp_path)
    assert len(calls) == 1  # read back (to the CSV's 6 decimals)
    assert np.allclose(np.concatenate(first[0].frames), np.concatenate(again[0].frames), rtol=0, atol=1e-6)

    @dataclass
    class OtherTrackParams(detect.TrackParams):
        coast_frames: int = detect.TrackParams().coast_frames + 1

    monkeypatch.setattr(detect, "TrackParams", OtherTrackParams)
    ex.evaluation_data(seq, 45, from_pixels=True, cache=tmp_path)
    assert len(calls) == 2 and len(list(tmp_path.glob("*.c.csv"))) == 2
