import numpy as np
import pytest

from biomotion.body import BONES, LIMB_BONES, PART_INDEX, PARTS
from biomotion.errors import BiomotionError
from biomotion.motion import (STYLES, Motion, load_motion, read_motion_csv, resample, synthesize,
                              write_motion_csv)

from conftest import SAMPLE, mocap_files, run_cli


def bone_lengths(m: Motion, bones=BONES) -> np.ndarray:
    P = m.positions
    return np.stack([np.linalg.norm(P[:, PART_INDEX[a]] - P[:, PART_INDEX[b]], axis=1) for a, b in bones], 1)


def pelvis(m):
    return (m.part("left_hip") + m.part("right_hip")) / 2


@pytest.mark.parametrize("style", STYLES)
@pytest.mark.parametrize("seed", [0, 1, 7])
def test_synthetic_rigid_and_above_ground(style, seed):
    m = synthesize(style, seed=seed, n_frames=600)
    assert m.positions.shape == (600, 16, 3) and np.isfinite(m.positions).all()
    L = bone_lengths(m)
    rel = (L.max(0) - L.min(0)) / L.mean(0)
    assert rel.max() < 1e-6
    assert m.positions[..., 1].min() > -0.01


@pytest.mark.parametrize("seed", range(5))
def test_walk_speed_and_cadence(seed):
    m = synthesize("walk", seed=seed, n_frames=1200)
    p = pelvis(m)
    speed = np.linalg.norm(p[-1, [0, 2]] - p[0, [0, 2]]) / ((m.n_frames - 1) / m.fps)
    assert 1.0 <= speed <= 1.7
    # Cadence from the ankle height's dominant frequency (one peak per stride = 2 steps).
    y = m.part("left_ankle")[:, 1] - m.part("left_ankle")[:, 1].mean()
    spec = np.abs(np.fft.rfft(y * np.hanning(len(y))))
    freqs = np.fft.rfftfreq(len(y), 1 / m.fps)
    stride_hz = freqs[np.argmax(spec[1:]) + 1]
    assert 1.5 <= 2 * stride_hz <= 2.3
    assert abs(2 * stride_hz - m.meta["cadence_steps_s"]) < 0.1


def test_dance_wrists_faster_than_walk():
    def wrist_speed(style):
        speeds = []
        for seed in range(3):
            m = synthesize(style, seed=seed, n_frames=600)
            for part in ("left_wrist", "right_wrist"):
                # speed relative to the pelvis, so walking speed itself does not count
                rel = m.part(part) - pelvis(m)
                speeds.append(np.linalg.norm(np.diff(rel, axis=0), axis=1).mean() * m.fps)
        return np.mean(speeds)

    assert wrist_speed("dance") > 1.5 * wrist_speed("walk")


def test_seeds_give_different_plausible_people():
    ms = [synthesize("walk", seed=s) for s in range(4)]
    statures = [m.stature() for m in ms]
    assert len({round(s, 4) for s in statures}) == 4
    assert all(1.4 < s < 1.9 for s in statures)
    legs = [bone_lengths(m, [("left_hip", "left_knee")])[0, 0] for m in ms]
    assert np.ptp(legs) > 0.002
    # same seed, same person
    np.testing.assert_array_equal(synthesize("walk", seed=3).positions, synthesize("walk", seed=3).positions)


@pytest.mark.parametrize("path", ["cmu/35_01.amc", "cmu/12_01_240.bvh"])
def test_synthetic_foot_marker_sits_where_motion_capture_puts_it(path):
    """The foot part is the toe base in every motion-capture source; a synthetic walker's foot
    marker is as far from its ankle, relative to the stature, as the bundled CMU subjects'."""
    def ratio(m: Motion) -> float:
        return float(np.nanmedian(np.linalg.norm(m.part("left_foot") - m.part("left_ankle"), axis=1)) / m.stature())

    r_real = ratio(load_motion(SAMPLE / path))
    for seed in range(4):
        r_syn = ratio(synthesize("walk", seed=seed))
        assert abs(r_syn - r_real) < 0.25 * r_real, (seed, r_syn, r_real)


def test_walk_turns_changes_heading():
    m = synthesize("walk-turns", seed=2, n_frames=900)
    d = np.diff(pelvis(m)[:, [0, 2]], axis=0)
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    assert np.ptp(heading) > np.deg2rad(25)
    s = synthesize("walk", seed=2, n_frames=900)
    d = np.diff(pelvis(s)[:, [0, 2]], axis=0)
    assert np.ptp(np.unwrap(np.arctan2(d[:, 1], d[:, 0]))) < np.deg2rad(10)


def test_csv_round_trip_exact(tmp_path):
    m = synthesize("dance", seed=4, n_frames=50)
    m.positions[10, 3] = np.nan  # a part absent in one frame: no row
    write_motion_csv(m, tmp_path / "m.csv")
    back = read_motion_csv(tmp_path / "m.csv")
    assert back.fps == m.fps
    np.testing.assert_array_equal(back.positions, m.positions)
    text = (tmp_path / "m.csv").read_text().splitlines()
    assert text[0] == "frame,time,part,x,y,z" and len(text) == 1 + 50 * 16 - 1


def test_c3d_round_trip_exact(tmp_path):
    import ezc3d
    m = synthesize("walk", seed=1, n_frames=40, fps=100.0)
    # Write a Z-up C3D in millimetres with made-up marker names, two markers for the head.
    names = [f"M{i:02d}" for i in range(16)] + ["HEAD2"]
    yup = m.positions * 1000.0
    zup = np.stack([yup[..., 0], -yup[..., 2], yup[..., 1]], -1)  # inverse of (x,y,z)->(x,z,-y)
    zup = np.concatenate([zup, zup[:, :1]], 1)
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(names)
    pts = np.ones((4, len(names), m.n_frames))
    pts[:3] = zup.transpose(2, 1, 0)
    c["data"]["points"] = pts
    c.add_parameter("POINT", "UNITS", ["mm"])
    c.write(str(tmp_path / "t.c3d"))
    mapping = {"parts": {p: f"M{i:02d}" for i, p in enumerate(PARTS)}, "up": "z"}
    mapping["parts"]["head"] = ["M00", "HEAD2"]
    import json
    (tmp_path / "map.json").write_text(json.dumps(mapping))
    back = load_motion(str(tmp_path / "t.c3d"), mapping=str(tmp_path / "map.json"))
    assert back.fps == 100.0 and back.positions.shape == m.positions.shape
    # C3D stores float32: exact to float32 precision of the millimetre values
    np.testing.assert_allclose(back.positions, m.positions, atol=1e-6, rtol=0)
    # ... and bit-exact against the float32 values the file holds, converted to Y-up metres
    z32 = np.float32(zup[:, :16]).astype(np.float64)
    z32[:, 0] = (z32[:, 0] + np.float32(zup[:, 16]).astype(np.float64)) / 2  # head = mean of 2 markers
    expected = np.stack([z32[..., 0], z32[..., 2], -z32[..., 1]], -1) * 0.001
    np.testing.assert_array_equal(back.positions, expected)


def test_resample_halves_and_keeps_samples():
    m = synthesize("walk", seed=0, n_frames=121, fps=60.0)
    r = resample(m, 30.0)
    assert r.fps == 30.0 and r.n_frames == 61
    np.testing.assert_allclose(r.positions, m.positions[::2], atol=1e-12)
    u = resample(m, 120.0)
    np.testing.assert_allclose(u.positions[1], (m.positions[0] + m.positions[1]) / 2, atol=1e-12)


BVH_FILES = [SAMPLE / "cmu" / "12_01_240.bvh", *mocap_files("*/*.bvh")]


@pytest.mark.parametrize("path", BVH_FILES, ids=[p.name for p in BVH_FILES])
def test_real_bvh_loads_rigid(path):
    m = load_motion(str(path), fps=60.0)
    assert not m.missing_parts()
    assert np.isfinite(m.positions).all()
    L = bone_lengths(m, LIMB_BONES)
    assert (L.max(0) - L.min(0)).max() < 1e-3  # rigid to 1 mm
    st = m.stature()
    lo = 0.9 if "_scaled" in path.name else 1.2  # the salsa files are scaled to a ~1.1 m figure
    assert lo < st < 2.0, f"{path.name}: stature {st:.2f} m"
    print(f"{path.name}: {m.meta['convention']}, stature {st:.2f} m")


def test_real_asf_amc():
    m = load_motion(str(SAMPLE / "cmu" / "35_01.amc"))  # the sample shipped in tests/data
    assert m.fps == 120.0 and m.n_frames == 358 and not m.missing_parts()
    L = bone_lengths(m, LIMB_BONES)
    assert (L.max(0) - L.min(0)).max() < 1e-3
    assert 1.4 < m.stature() < 1.9
    # a walk: the pelvis travels more than a metre
    assert np.linalg.norm(pelvis(m)[-1] - pelvis(m)[0]) > 1.0
    # shoulders above hips, head above neck (Y up after the unit conversion)
    assert (m.part("head")[:, 1] > m.part("neck")[:, 1]).all()
    assert (m.part("left_shoulder")[:, 1] > m.part("left_hip")[:, 1]).all()


@pytest.mark.parametrize("content,match", [
    ("", "empty"),
    ("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0\n", "malformed"),
    ("HIERARCHY\nROOT Foo\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0.01\n0 0 0\n", "unknown BVH joint names"),
    ("hello world", "not a BVH"),
])
def test_bad_bvh(tmp_path, content, match):
    f = tmp_path / "bad.bvh"
    f.write_text(content)
    with pytest.raises(BiomotionError, match=match):
        load_motion(str(f))
    code, out, err = run_cli("project", "--motion", f, "--azimuth", "0", "--out", tmp_path / "o.csv")
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "o.csv").exists()


def test_bvh_with_nan(tmp_path, mocap_dir):
    text = (mocap_dir / "bandai-namco-1" / "dataset-1_walk_normal_002.bvh").read_text()
    head, motion = text.split("Frame Time:")
    lines = motion.splitlines()
    lines[3] = "nan " + lines[3].split(" ", 1)[1]
    f = tmp_path / "nan.bvh"
    f.write_text(head + "Frame Time:" + "\n".join(lines))
    with pytest.raises(BiomotionError, match="NaN"):
        load_motion(str(f))


def test_bad_motion_csv(tmp_path):
    f = tmp_path / "m.csv"
    f.write_text("frame,time,part,x,y,z\n0,0,head,1,2,nan\n1,0.1,head,1,2,3\n")
    with pytest.raises(BiomotionError, match="NaN"):
        load_motion(str(f))
    f.write_text("frame,time,part,x,y,z\n0,0,nose,1,2,3\n")
    with pytest.raises(BiomotionError, match="unknown part"):
        load_motion(str(f))
    f.write_text("")
    with pytest.raises(BiomotionError, match="empty"):
        load_motion(str(f))


def test_missing_file_cli(tmp_path):
    code, out, err = run_cli("project", "--motion", tmp_path / "nope.bvh", "--azimuth", "0", "--out", tmp_path / "o.csv")
    assert code == 2 and "no such file" in err and "Traceback" not in err
