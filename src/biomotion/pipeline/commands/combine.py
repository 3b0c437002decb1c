"""``biomotion combine``: several model or mixture files into one mixture.

`label`, `run` and `batch` choose, for each window of frames, the component and scale of a
mixture with the highest likelihood (`biomotion.label.scale.choose_view_and_scale`), whatever
each component was trained on. So models of different people, motions or marker conventions
can be offered side by side, as the view components of `train --views` are: on the
leave-one-subject-out benchmark, a model trained on every other subject and one trained on the
ASF/AMC subjects alone, at the same view, were chosen per window (`benchmarks/generalize.py
--train-sources both`; docs/GENERALISATION.md, "Which subjects train the models").
"""

from __future__ import annotations

from ...errors import BiomotionError
from .common import say

NAME = "combine"


def add_parser(sub):
    p = sub.add_parser(NAME, help="merge model and mixture files into one mixture",
                       description="Put the components of two or more model or view-mixture files into one "
                                   "mixture file, in the order given. Labelling chooses, for each window of "
                                   "frames, the component with the highest likelihood, so models trained on "
                                   "different data can be offered side by side. The components must cover the "
                                   "same parts with one feature kind.")
    p.add_argument("models", nargs="+", metavar="MODEL.json", help="model or mixture files (two or more)")
    p.add_argument("--out", required=True, metavar="M.json", help="output mixture file")
    return p


def main(args) -> int:
    from ...label.mixture import ViewMixture, load_labeller, save_mixture

    if len(args.models) < 2:
        raise BiomotionError("combine needs two or more model files")
    mixes = [load_labeller(path) for path in args.models]
    sources = [{"file": str(path), "components": len(mix.models), "provenance": mix.provenance}
               for path, mix in zip(args.models, mixes)]
    try:
        mix = ViewMixture([m for x in mixes for m in x.models], [a for x in mixes for a in x.azimuths],
                          {"combined": sources})
    except BiomotionError as exc:
        raise BiomotionError(f"cannot combine {', '.join(map(str, args.models))}: {exc}") from None
    save_mixture(mix, args.out)
    views = sorted({a for a in mix.azimuths if a is not None})
    say(f"{len(mix.models)} components from {len(mixes)} files ("
        + ", ".join(f"{s['components']} from {s['file']}" for s in sources) + ")"
        + (f"; views {', '.join(f'{a:g}' for a in views)}" if views else "") + f" -> {args.out}")
    return 0
