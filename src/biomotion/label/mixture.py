"""A mixture of view models: one triangulated-graph model per sector of viewing azimuths.

The paper's model tolerates 30–40° of viewpoint change. A `ViewMixture` holds K `LabelModel`s,
component k fit on projections at subject-relative azimuth 360·k/K plus a few offsets, so that
together they cover the full circle (Song, Goncalves & Perona, PAMI 2003, mix triangulated
graphs in the same spirit). Labelling picks, for each window of frames, the component and scale
with the highest likelihood (`biomotion.label.scale.choose_view_and_scale`) and runs the exact
DP of that component. A plain model file is a mixture of one.

File: JSON ``{"format": "biomotion-label-mixture", "version": 1, "azimuths": [...],
"components": [<model document of `save_model`>, ...]}``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from ..body import Graph
from ..errors import BiomotionError
from ..fileio import atomic_write
from .model import (MODEL_FORMAT, LabelModel, fit_model, model_from_dict, model_from_document, model_to_dict,
                    read_model_json)

__all__ = ["MIXTURE_FORMAT", "ViewMixture", "is_side_view", "fit_view_mixture", "save_mixture", "load_labeller", "parse_labeller"]

MIXTURE_FORMAT = "biomotion-label-mixture"
MIXTURE_VERSION = 1


@dataclass
class ViewMixture:
    """K view components: ``azimuths[k]`` (degrees, subject-relative; None for a plain model)."""

    models: list[LabelModel]
    azimuths: list[float | None]
    provenance: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.models or len(self.models) != len(self.azimuths):
            raise BiomotionError("a view mixture needs one azimuth per component and at least one component")
        parts = set(self.models[0].parts)
        if any(set(m.parts) != parts for m in self.models) or len({m.features for m in self.models}) != 1:
            raise BiomotionError("view mixture components must cover the same parts with one feature kind")

    @property
    def parts(self) -> tuple[str, ...]:
        return self.models[0].parts

    @property
    def features(self) -> str:
        return self.models[0].features


def is_side_view(azimuth: float, *, within: float = 15.0) -> bool:
    """Whether a subject-relative azimuth (degrees) lies within ``within`` degrees of a pure side
    view (0 or 180): the views where a mixture uses its side components."""
    a = azimuth % 180.0
    return min(a, 180.0 - a) <= within


def fit_view_mixture(project: Callable[[list[float]], list], graph: Graph, *, views: int,
                     spread: list[float] = (0.0,), provenance: dict | None = None,
                     side_graph: Graph | None = None, side_within: float = 15.0,
                     side_project: Callable[[list[float]], list] | None = None, **fit) -> ViewMixture:
    """Fit ``views`` components; component k on ``project([360·k/views + o for o in spread])``.

    ``project`` maps a list of subject-relative azimuths to training tracks; ``fit`` goes to
    `fit_model` (var_floor, presence_floor, features). Components centred within
    ``side_within`` degrees of a pure side view (0 or 180) are *side components*: with
    ``side_graph`` they use that graph (graph (a), whose arms and legs meet only at the hips,
    lets them swap apart in a side view; graph (c) is made for it), and with ``side_project``
    their tracks come from it instead of ``project`` (e.g. with the markers each side view
    hides, so that the presence priors tell the near side from the far one).
    """
    if not 1 <= views <= 72:
        raise BiomotionError(f"views must be between 1 and 72, got {views}", params=("views",))
    models, azimuths = [], []
    for k in range(views):
        centre = 360.0 * k / views
        azs = [(centre + o) % 360.0 for o in spread]
        side = is_side_view(centre, within=side_within)
        g = side_graph if (side_graph is not None and side) else graph
        tracks = (side_project if (side_project is not None and side) else project)(azs)
        models.append(fit_model(tracks, g, provenance={"view_azimuth": centre, "azimuths": azs}, **fit))
        azimuths.append(centre)
    return ViewMixture(models, azimuths, dict(provenance or {}))


def save_mixture(mix: ViewMixture, path: str | Path) -> None:
    """Write a mixture as one JSON file (compact: a 12-view model is about 1 MB)."""
    doc = {"format": MIXTURE_FORMAT, "version": MIXTURE_VERSION, "azimuths": mix.azimuths,
           "provenance": mix.provenance, "components": [model_to_dict(m) for m in mix.models]}
    with atomic_write(path) as fh:
        json.dump(doc, fh, separators=(",", ":"))
        fh.write("\n")


def parse_labeller(doc, *, where: str) -> ViewMixture:
    """A `ViewMixture` from a parsed model or mixture document (raises `BiomotionError`)."""
    if not isinstance(doc, dict):
        raise BiomotionError(f"{where}: not a biomotion label model")
    if doc.get("format") == MODEL_FORMAT:
        return ViewMixture([model_from_document(doc, where=where)], [None])
    if doc.get("format") != MIXTURE_FORMAT:
        raise BiomotionError(f"{where}: not a biomotion label model (no format {MODEL_FORMAT!r} or {MIXTURE_FORMAT!r})")
    if doc.get("version") != MIXTURE_VERSION:
        raise BiomotionError(f"{where}: mixture version {doc.get('version')!r}; this biomotion reads {MIXTURE_VERSION}")
    try:
        comps = doc["components"]
        azimuths = [None if a is None else float(a) for a in doc["azimuths"]]
        if not isinstance(comps, list):
            raise TypeError("components is not a list")
        models = [model_from_dict(c, where=f"{where} component {i}") for i, c in enumerate(comps)]
    except (KeyError, TypeError, ValueError) as exc:
        raise BiomotionError(f"{where}: malformed mixture ({type(exc).__name__}: {exc})") from None
    return ViewMixture(models, azimuths, dict(doc.get("provenance", {})))


def load_labeller(path: str | Path) -> ViewMixture:
    """Read a model or mixture file as a `ViewMixture` (a plain model is a mixture of one)."""
    doc = read_model_json(path)
    return parse_labeller(doc, where=str(path))
