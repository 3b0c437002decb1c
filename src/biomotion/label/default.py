"""The default model shipped in the package, and the one command that rebuilds it.

``python -m biomotion.label.default --out src/biomotion/data/default_model.json`` (``make
default-model``) trains a 12-view mixture (`biomotion.label.mixture`), graph (a), relative
features (invariant to camera motion; the scale is searched at labelling time), on data the
project may redistribute. The two side components (0 and 180°) use graph (c), trained with
the markers that each view hides behind nearer ones (0.03 m spheres, as synth renders them):
graph (a) joins arms and legs only through the hips, which coincide in a side view, and the
components with graph (b) used before let the arms swap apart from the legs. On tuning walkers
61 and 62 at 0 and 180° this took the error modulo left/right from 26.9–30.6% to 13.5–19.0%
(the two mixtures through ``biomotion run``; docs/GENERALISATION.md, "Side views"):

* synthetic gaits: ``walk`` seeds 101–108, ``happy-walk`` seeds 101–104 (300 frames each);
* the CMU motion capture (mocap.cs.cmu.edu) of the folder given by ``--mocap`` (default
  ``$BIOMOTION_MOCAP``): every ASF/AMC trial under ``cmu/`` (ten
  subjects: 02, 03, 05, 09, 16, 17, 35, 49, 93, 127), resampled to 60 Hz — never the
  non-commercial Bandai-Namco files. The CMU BVH conversions (subjects 01, 12, 60, 131) are left
  out: their skeletons put the neck, head and shoulders elsewhere (neck 0.30–0.41 m above the
  pelvis against 0.53–0.57 m in the ASF files; see docs/GENERALISATION.md), and training on
  the mixed conventions raised the error on a held-out ASF subject from 2.5% to 9.3%;
* two augmented copies of every motion (`biomotion.motion.augment`: bone lengths ±10%, markers
  2 cm off the joints, speed ±20%), projected at 200 px/m with view offsets −10, 0, +10° around
  each component's azimuth (0, 30, …, 330), 2% random drop-outs for the presence priors.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

__all__ = ["default_model_path", "find_mocap", "build_default_model", "DEFAULT_SETTINGS"]

DEFAULT_SETTINGS = {"graph": "a", "side_graph": "c", "side_occlusion_radius_m": 0.03, "features": "relative",
                    "views": 12, "offsets": [-10.0, 0.0, 10.0],
                    "px_per_m": 200.0, "fps": 60.0, "dropout": 0.02, "augment": 2, "synthetic":
                    {"walk": list(range(101, 109)), "happy-walk": list(range(101, 105))}, "frames": 300}


def default_model_path() -> Path:
    """Path of the model shipped inside the package."""
    return Path(__file__).resolve().parents[1] / "data" / "default_model.json"


def find_mocap(explicit: str | None = None) -> Path | None:
    """The motion-capture folder: ``explicit``, else ``$BIOMOTION_MOCAP``, else the developers'
    shared data folder beside the repository if there is one (None when none exists)."""
    cands = [explicit, os.environ.get("BIOMOTION_MOCAP"),
             str(Path(__file__).resolve().parents[3].parent / "shared" / "data" / "mocap")]
    for c in cands:
        if c and Path(c).is_dir():
            return Path(c)
    return None


def cmu_files(mocap: Path) -> list[Path]:
    """Every CMU ASF/AMC trial (.amc) under ``mocap/cmu``."""
    return sorted((mocap / "cmu").glob("*.amc"))


def build_default_model(out: str | Path, *, mocap: str | None = None, settings: dict | None = None,
                        say=print) -> dict:
    """Train the default mixture and write it to ``out``; returns the provenance recorded."""
    from ..body import get_graph
    from ..errors import BiomotionError
    from ..motion import load_motion, synthesize
    from ..motion.augment import augment_motions
    from .mixture import fit_view_mixture, save_mixture
    from .run import training_truths

    st = dict(DEFAULT_SETTINGS, **(settings or {}))
    folder = find_mocap(mocap)
    if folder is None:
        raise BiomotionError("no motion-capture folder (pass mocap=DIR or set BIOMOTION_MOCAP)", params=("mocap",))
    files = cmu_files(folder)
    if not files:
        raise BiomotionError(f"{folder}/cmu holds no .amc files")
    motions = [synthesize(style, seed=s, n_frames=st["frames"]) for style, seeds in st["synthetic"].items()
               for s in seeds]
    for f in files:
        motions.append(load_motion(str(f), fps=st["fps"]))
    say(f"default model: {len(motions)} motions ({len(files)} CMU files from {folder / 'cmu'}), "
        f"{st['augment']} augmented copies each, {st['views']} views")
    motions = augment_motions(motions, copies=st["augment"], seed=0)

    def project(azs, occlusion_radius_m=st.get("occlusion_radius_m")):
        return training_truths(motions, azs, px_per_m=st["px_per_m"], dropout=st["dropout"], seed=1,
                               occlusion_radius_m=occlusion_radius_m)

    prov = {"built_by": "python -m biomotion.label.default", "settings": st,
            "cmu_files": [f.name for f in files],
            "acknowledgement": "The data used in this project was obtained from mocap.cs.cmu.edu. "
                               "The database was created with funding from NSF EIA-0196217."}
    mix = fit_view_mixture(project, get_graph(st["graph"]), views=st["views"], spread=st["offsets"],
                           side_graph=get_graph(st["side_graph"]) if st.get("side_graph") else None,
                           side_project=(lambda azs: project(azs, st["side_occlusion_radius_m"]))
                           if st.get("side_occlusion_radius_m") else None,
                           features=st["features"], provenance=prov)
    save_mixture(mix, out)
    say(f"wrote {out} ({Path(out).stat().st_size / 1e6:.2f} MB)")
    return prov


def main(argv: list[str] | None = None) -> int:
    from ..errors import BiomotionError

    p = argparse.ArgumentParser(description="Rebuild biomotion's default model (see this module's docstring).")
    p.add_argument("--out", default=str(default_model_path()), help="output JSON (default: the packaged model)")
    p.add_argument("--mocap", default=None, help="motion-capture folder holding cmu/ (default $BIOMOTION_MOCAP)")
    args = p.parse_args(argv)
    try:
        build_default_model(args.out, mocap=args.mocap)
    except BiomotionError as exc:
        print(f"biomotion: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
