"""Rendering throughput: the whole `synth` path beside bare pyrender rendering, same run.

For each size (640×480, 1280×720) it times, over the same 16-marker walk (+ distractors):
  * bare render      — MarkerRenderer.render alone (pyrender on OSMesa, fixes on, MSAA);
  * render + encode  — the same frames written with the mp4v encoder;
  * whole synth path — SyntheticVideo + write_synthetic_video (render, background with noise
                       and texture, composite, encode, truth CSV, JSON);
  * stock pyrender   — OffscreenRenderer, one node per sphere, no fixes (shader cache broken,
                       no MSAA), default shading: a short run, for reference.
Medians of --repeats runs; ratios are computed inside one run. Also prints where the time of
the whole path goes (render / compose / encode), timed stage by stage on one thread (the whole
path overlaps rendering with compose + encode on a writer thread). Note that "render + encode"
encodes the bare coverage frames (black with white discs), which mp4v encodes much faster than
the noisy, textured frames of the whole path.

Usage: python benchmarks/bench_render.py [--frames 150] [--repeats 3] [--msaa/--no-msaa]
"""

from __future__ import annotations

import os

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from biomotion.camera import OrthoCamera  # noqa: E402
from biomotion.motion import synthesize  # noqa: E402
from biomotion.render.scene import MarkerRenderer  # noqa: E402
from biomotion.render.synth import SynthSettings, SyntheticVideo, write_synthetic_video  # noqa: E402
from biomotion.video import VideoWriter  # noqa: E402


def bare(cam, motion, video, encode_to=None, msaa=True):
    C = cam.centres(motion)
    with MarkerRenderer(cam, len(video.sphere_radii_m), video.sphere_radii_m, msaa=msaa) as r:
        w = VideoWriter(encode_to, fps=60, size=(cam.width, cam.height), codec="mp4v") if encode_to else None
        t0 = time.perf_counter()
        for t in range(motion.n_frames):
            centres = np.concatenate([motion.positions[t], video.distractor_m[t]])
            img = r.render(centres, C[t], video.shown[t])
            if w:
                w.write(img)
        if w:
            w.close()
        return motion.n_frames / (time.perf_counter() - t0)


def stock(cam, motion, n=30):
    import pyrender
    import trimesh
    scene = pyrender.Scene()
    mesh = pyrender.Mesh.from_trimesh(trimesh.creation.icosphere(subdivisions=3, radius=0.03))
    nodes = [scene.add(mesh) for _ in range(16)]
    scene.add(pyrender.DirectionalLight(intensity=3.0))
    camn = scene.add(pyrender.OrthographicCamera(xmag=cam.width / 2 / cam.px_per_m, ymag=cam.height / 2 / cam.px_per_m))
    r = pyrender.OffscreenRenderer(cam.width, cam.height)
    C = cam.centres(motion)
    rr, u, d = cam.basis()
    t0 = time.perf_counter()
    for t in range(n):
        for k, node in enumerate(nodes):
            pose = np.eye(4)
            pose[:3, 3] = motion.positions[t, k]
            scene.set_pose(node, pose)
        pose = np.eye(4)
        pose[:3, :3] = np.stack([rr, u, -d], 1)
        pose[:3, 3] = C[t] - 20 * d
        scene.set_pose(camn, pose)
        r.render(scene)
    fps = n / (time.perf_counter() - t0)
    programs = len(r._renderer._program_cache._program_cache)
    r.delete()
    return fps, programs


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-msaa", action="store_true")
    args = ap.parse_args()
    msaa = not args.no_msaa
    tmp = Path(tempfile.mkdtemp())
    motion = synthesize("walk", seed=1, n_frames=args.frames)
    print(f"frames {args.frames}, MSAA {msaa}; frames per second (median of {args.repeats})")
    print(f"{'size':>10} {'bare render':>12} {'render+enc':>11} {'whole synth':>12} {'whole/bare+enc':>15} {'stock pyrender':>15}")
    for w, h in ((640, 480), (1280, 720)):
        cam = OrthoCamera(azimuth=45, px_per_m=200 * h / 480, width=w, height=h, follow=True)
        settings = SynthSettings(noise=10, texture=True, distractors=10, msaa=msaa, seed=1)
        res = {"bare": [], "enc": [], "whole": []}
        for _ in range(args.repeats):
            video = SyntheticVideo(motion, cam, settings)
            res["bare"].append(bare(cam, motion, video, msaa=msaa))
            res["enc"].append(bare(cam, motion, video, encode_to=tmp / "b.mp4", msaa=msaa))
            t0 = time.perf_counter()
            write_synthetic_video(SyntheticVideo(motion, cam, settings), tmp / "w.mp4", progress=False)
            res["whole"].append(args.frames / (time.perf_counter() - t0))
        med = {k: float(np.median(v)) for k, v in res.items()}
        sfps, programs = stock(cam, motion)
        print(f"{w}x{h:<5} {med['bare']:>12.0f} {med['enc']:>11.0f} {med['whole']:>12.0f} "
              f"{med['enc'] / med['whole']:>14.2f}x {sfps:>9.0f} ({programs} progs)", flush=True)
    # Where the whole path's time goes, stage by stage on one thread.
    for w, h in ((640, 480), (1280, 720)):
        cam = OrthoCamera(azimuth=45, px_per_m=200 * h / 480, width=w, height=h, follow=True)
        video = SyntheticVideo(motion, cam, SynthSettings(noise=10, texture=True, distractors=10, msaa=msaa, seed=1))
        C = cam.centres(motion)
        t_render = t_comp = t_enc = 0.0
        video.compose(np.zeros((h, w), np.uint8), 0)  # background prepared outside the timing
        with MarkerRenderer(cam, len(video.sphere_radii_m), video.sphere_radii_m, msaa=msaa) as r, \
                VideoWriter(tmp / "s.mp4", fps=60, size=(w, h), codec="mp4v") as wr:
            for t in range(motion.n_frames):
                a = time.perf_counter()
                cov = r.render(np.concatenate([motion.positions[t], video.distractor_m[t]]), C[t], video.shown[t])
                b = time.perf_counter()
                img = video.compose(cov, t, boxes=r.last_boxes)
                c = time.perf_counter()
                wr.write(img)
                d = time.perf_counter()
                t_render += b - a
                t_comp += c - b
                t_enc += d - c
        tot = t_render + t_comp + t_enc
        print(f"{w}x{h} time per frame: render {t_render / args.frames * 1e3:.2f} ms ({t_render / tot:.0%}), "
              f"compose {t_comp / args.frames * 1e3:.2f} ms ({t_comp / tot:.0%}), "
              f"encode {t_enc / args.frames * 1e3:.2f} ms ({t_enc / tot:.0%})")

if __name__ == "__main__":
    main()
