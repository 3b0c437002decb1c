"""Property-based tests of every file parser (hypothesis): arbitrary bytes, and valid files
mutated at random, either parse or raise `BiomotionError` — never another exception — within a
time bound (hypothesis' deadline) and a memory bound (tracemalloc's peak, which numpy's
allocations count in). A parser may also warn (`BiomotionWarning`), as for a truncated file."""

import json
import os
import tracemalloc
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from biomotion.errors import BiomotionError, BiomotionWarning
from biomotion.label.mixture import load_labeller
from biomotion.motion.asfamc import read_asf_amc
from biomotion.motion.bvh import read_bvh
from biomotion.motion.c3dio import read_c3d_mapping
from biomotion.motion.csvio import read_motion_csv
from biomotion.tracks import read_candidates, read_labels, read_truth

from conftest import SAMPLE

MEMORY_BOUND = 200 * 2**20  # bytes, per parse
FUZZ = settings(max_examples=int(os.environ.get("FUZZ_EXAMPLES", 40)), deadline=3000, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                       HealthCheck.too_slow])


def _valid_samples(tmp: Path) -> dict[str, bytes]:
    """A small valid file of each kind (made here, so the test needs nothing outside the repo)."""
    from biomotion.body import PARTS
    from biomotion.camera import OrthoCamera, project_motion
    from biomotion.corrupt import corrupt
    from biomotion.label import fit_model, save_model
    from biomotion.body import get_graph
    from biomotion.motion import synthesize, write_motion_csv
    from biomotion.tracks import Labels, write_candidates, write_labels, write_truth
    import numpy as np

    motion = synthesize("walk", seed=3, n_frames=40)
    truth = project_motion(motion, OrthoCamera(azimuth=45, follow=True))
    cands, _, _ = corrupt(truth, spurious=2, seed=1)
    write_truth(truth.__class__(truth.xy[:6], truth.v[:6], truth.visible[:6]), tmp / "t.csv")
    write_candidates(cands.__class__(cands.frames[:6], cands.tracks[:6]), tmp / "c.csv")
    lab = Labels(np.tile(np.arange(16), (4, 1)), np.zeros((4, 16, 4)))
    write_labels(lab, tmp / "l.csv")
    write_motion_csv(motion.slice(0, 5), tmp / "m.csv")
    save_model(fit_model([truth], get_graph("a")), tmp / "model.json")
    (tmp / "map.json").write_text(json.dumps({"parts": {p: f"M{i}" for i, p in enumerate(PARTS)}, "up": "z"}))
    bvh = (SAMPLE / "cmu" / "12_01_240.bvh").read_text().splitlines()
    head = bvh.index("MOTION")
    short = bvh[:head + 1] + ["Frames: 3", bvh[head + 2]] + bvh[head + 3:head + 6]
    amc = (SAMPLE / "cmu" / "35_01.amc").read_text().splitlines()
    cut = [i for i, ln in enumerate(amc) if ln.strip() == "4"][0]
    return {"truth": (tmp / "t.csv").read_bytes(), "candidates": (tmp / "c.csv").read_bytes(),
            "labels": (tmp / "l.csv").read_bytes(), "motion": (tmp / "m.csv").read_bytes(),
            "model": (tmp / "model.json").read_bytes(), "mapping": (tmp / "map.json").read_bytes(),
            "bvh": ("\n".join(short) + "\n").encode(), "asf": (SAMPLE / "cmu" / "35.asf").read_bytes(),
            "amc": ("\n".join(amc[:cut]) + "\n").encode()}


@pytest.fixture(scope="module")
def samples(tmp_path_factory):
    return _valid_samples(tmp_path_factory.mktemp("valid"))


def _parse(kind: str, path: Path, d: Path):
    if kind == "truth":
        return read_truth(path)
    if kind == "candidates":
        return read_candidates(path)
    if kind == "labels":
        return read_labels(path)
    if kind == "motion":
        return read_motion_csv(path)
    if kind == "model":
        return load_labeller(path)
    if kind == "mapping":
        return read_c3d_mapping(path)
    if kind == "bvh":
        return read_bvh(path)
    if kind == "asf":  # the mutated ASF with the valid AMC
        return read_asf_amc(path, d / "valid.amc")
    if kind == "amc":  # the mutated AMC with the valid ASF
        return read_asf_amc(d / "valid.asf", path)
    raise AssertionError(kind)


def _only_clean_errors(kind: str, data: bytes, d: Path) -> None:
    path = d / f"fuzz.{kind}"
    path.write_bytes(data)
    tracemalloc.start()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", BiomotionWarning)
            warnings.simplefilter("error", RuntimeWarning)  # a numpy warning would reach the user's screen
            _parse(kind, path, d)
    except BiomotionError as exc:
        assert str(exc) and "\n" not in str(exc)
    finally:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    assert peak < MEMORY_BOUND, peak


KINDS = ["truth", "candidates", "labels", "motion", "model", "mapping", "bvh", "asf", "amc"]


@st.composite
def mutated(draw, original: bytes):
    """``original`` with a few random edits: bytes replaced, deleted, inserted, or a line doubled."""
    data = bytearray(original)
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["replace", "delete", "insert", "duplicate", "truncate", "digits"]))
        pos = draw(st.integers(0, max(len(data) - 1, 0)))
        if op == "replace":
            chunk = draw(st.binary(min_size=1, max_size=8))
            data[pos:pos + len(chunk)] = chunk
        elif op == "delete":
            del data[pos:pos + draw(st.integers(1, 40))]
        elif op == "insert":
            data[pos:pos] = draw(st.sampled_from([b",", b"\n", b"nan", b"-1", b"1e308", b"99999999999", b"{", b"]",
                                                  b"\xff", b" ", b"0", b"inf", b'"', b"End Site", b"root"]))
        elif op == "duplicate":
            lines = bytes(data).split(b"\n")
            k = min(pos % max(len(lines), 1), len(lines) - 1)
            lines.insert(k, lines[k])
            data = bytearray(b"\n".join(lines))
        elif op == "truncate":
            del data[pos:]
        else:  # a number made huge
            data[pos:pos] = b"123456789012"
    return bytes(data)


@pytest.mark.parametrize("kind", KINDS)
def test_arbitrary_bytes_raise_only_the_one_error(samples, tmp_path, kind):
    (tmp_path / "valid.asf").write_bytes(samples["asf"])
    (tmp_path / "valid.amc").write_bytes(samples["amc"])
    _parse(kind, _write(tmp_path, kind, samples[kind]), tmp_path)  # the valid sample parses

    @FUZZ
    @given(st.binary(max_size=2000))
    def check(data):
        _only_clean_errors(kind, data, tmp_path)

    check()


@pytest.mark.parametrize("kind", KINDS)
def test_mutated_valid_files_raise_only_the_one_error(samples, tmp_path, kind):
    (tmp_path / "valid.asf").write_bytes(samples["asf"])
    (tmp_path / "valid.amc").write_bytes(samples["amc"])

    @FUZZ
    @given(mutated(samples[kind]))
    def check(data):
        _only_clean_errors(kind, data, tmp_path)

    check()


def _write(d: Path, kind: str, data: bytes) -> Path:
    path = d / f"valid-copy.{kind}"
    path.write_bytes(data)
    return path


def _careful_or_error(read, path: Path, monkeypatch, fast_name: str):
    """``read(path)`` with the column-wise fast path switched off: the result or the message."""
    import biomotion.tracks as tracks

    with monkeypatch.context() as mp:
        mp.setattr(tracks, fast_name, lambda rows: None)
        try:
            return read(path)
        except BiomotionError as exc:
            return str(exc)


@pytest.mark.parametrize("kind", ["truth", "labels"])
def test_the_fast_reader_equals_the_careful_one(samples, tmp_path, kind, monkeypatch):
    """Truth and labels files are read column-wise when well formed (`tracks._truth_fast`,
    `_labels_fast`) and row by row otherwise. On valid files mutated at random (and on the valid
    ones), both give the same arrays, or the same one-line error."""
    import numpy as np

    read, fast_name = (read_truth, "_truth_fast") if kind == "truth" else (read_labels, "_labels_fast")
    seen = {"parsed": 0}

    def same(data: bytes) -> None:
        path = tmp_path / f"eq.{kind}"
        path.write_bytes(data)
        try:
            got = read(path)
        except BiomotionError as exc:
            got = str(exc)
        want = _careful_or_error(read, path, monkeypatch, fast_name)
        if isinstance(want, str):
            assert got == want
            return
        seen["parsed"] += 1
        for name in ("frame_numbers", "xy", "v", "visible", "candidate", "values", "labelled"):
            if hasattr(want, name):
                np.testing.assert_array_equal(getattr(got, name), getattr(want, name))

    import biomotion.tracks as tracks
    from biomotion.fileio import read_csv_rows

    lines = samples[kind].decode().splitlines()
    if kind == "labels":  # a missing part (empty fields) and a frame with no rows (sparse frame numbers)
        lines = lines[:3] + [lines[3].split(",")[0] + "," + lines[3].split(",")[1] + ",,,,,"] + lines[4:]
        lines += [ln.replace(ln.split(",")[0], "9", 1) for ln in lines[1:17]]
    variants = ["\n".join(lines + [""]), "\n".join([lines[0]] + [ln.replace(",", " ,", 1) for ln in lines[1:]] + [""])]
    for text in variants:
        (tmp_path / "v.csv").write_text(text)
        assert getattr(tracks, fast_name)(read_csv_rows(tmp_path / "v.csv", kind)[1:]) is not None
        same(text.encode())

    @FUZZ
    @given(mutated(samples[kind]))
    def check(data):
        same(data)

    check()
    assert seen["parsed"] >= 2
