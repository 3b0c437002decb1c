"""The labelling model: one Gaussian per triangle of a graph, fit, saved and loaded as JSON.

For each triangle (i, j, k) of the graph (stage triangles (free | a, b), then the final one)
the model holds:

* mean μ (10) and covariance Σ (10×10) of the paper's 10-D feature X (eq. 2), fit on frames
  where all three parts are visible, with an eigenvalue floor (`gaussian.fit_gaussian`);
  the marginal of the two neighbours (j, k) — the 6-D sub-vector — is B Σ Bᵀ; the conditional
  density of a stage is p(i | j, k) = p(i, j, k) / p(j, k) (eq. 4);
* missing-part densities (paper §5): for each member r, log V_r of the 99% ellipsoid of its
  4-D (velocity, position relative to the other two) sub-vector, and of its 2-D velocity alone;
* presence priors: the probability q_r that member r is visible, from the training data's
  ``visible`` flags, clipped to [``presence_floor``, 1 − ``presence_floor``]; a presence pattern
  S has prior Π_{r∈S} q_r · Π_{r∉S} (1 − q_r) (members independent).

Beside the triangles, a model may hold a full-body Gaussian over every part (``full_body``;
`biomotion.label.fullbody`), which checks each frame's legs after the DP. Files without it
(written before it existed, or fit with ``full_body=False``) label without that check.

Training data are 2-D tracks (`Truth`): truth CSVs, or 3-D motion projected at several azimuths.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .. import __version__
from ..body import PART_INDEX, Graph
from ..errors import BiomotionError
from ..fileio import atomic_write
from ..tracks import Truth
from .features import FEATURE_KINDS, pattern_projection, role_vectors, triangle_features
from .fullbody import FullBodyGaussian, fit_full_body
from .gaussian import fit_gaussian, log_ellipsoid_volume

__all__ = ["TriangleModel", "LabelModel", "fit_model", "widen_model", "save_model", "load_model", "model_to_dict", "model_from_dict",
           "model_from_document",
           "READABLE_VERSIONS", "read_model_json", "MODEL_FORMAT",
           "MODEL_VERSION"]

MODEL_FORMAT = "biomotion-label-model"
MODEL_VERSION = 2
#: Model file versions this biomotion reads (version 1 had no ``features`` field: paper features).
READABLE_VERSIONS = (1, 2)


@dataclass
class TriangleModel:
    """Gaussian of one triangle (i, j, k): mean (10,), cov (10, 10), presence q (3,), volumes."""

    parts: tuple[str, str, str]
    mean: np.ndarray
    cov: np.ndarray
    n_samples: int
    presence: np.ndarray
    log_vol4: np.ndarray = field(default=None)  # type: ignore[assignment]
    log_vol2: np.ndarray = field(default=None)  # type: ignore[assignment]
    mass: float = 0.99
    features: str = "paper"

    def __post_init__(self) -> None:
        if self.features not in FEATURE_KINDS:
            raise BiomotionError(f"triangle {self.parts}: unknown feature kind {self.features!r}")
        _check_mass(self.mass)
        self.mean = np.asarray(self.mean, float)
        self.cov = np.asarray(self.cov, float)
        self.presence = np.asarray(self.presence, float)
        if self.mean.shape != (10,) or self.cov.shape != (10, 10) or self.presence.shape != (3,):
            raise BiomotionError(f"triangle {self.parts}: bad mean/cov/presence shapes")
        if not (np.isfinite(self.mean).all() and np.isfinite(self.cov).all()):
            raise BiomotionError(f"triangle {self.parts}: non-finite mean or covariance")
        if np.linalg.eigvalsh((self.cov + self.cov.T) / 2).min() <= 0:
            raise BiomotionError(f"triangle {self.parts}: covariance is not positive definite")
        if not ((self.presence > 0) & (self.presence < 1)).all():
            raise BiomotionError(f"triangle {self.parts}: presence priors must be in (0, 1)")
        self.log_vol4 = np.array([log_ellipsoid_volume(self.sub_cov(role_vectors(r, kind=self.features)), mass=self.mass)
                                  for r in range(3)])
        self.log_vol2 = np.array([log_ellipsoid_volume(self.sub_cov(role_vectors(r, velocity_only=True)), mass=self.mass)
                                  for r in range(3)])

    def sub_cov(self, b: np.ndarray) -> np.ndarray:
        return b @ self.cov @ b.T

    def pattern_gaussian(self, pattern) -> tuple[np.ndarray, np.ndarray]:
        """Mean and covariance of the pattern's feature F_S = B_S X."""
        b = pattern_projection(tuple(pattern), self.features)
        return b @ self.mean, b @ self.cov @ b.T

    def extra_cost(self, pattern, *, roles=(0, 1, 2)) -> float:
        """Missing-part and prior terms of a presence pattern, in nats (added to the Gaussian cost).

        Σ over missing members r of log V_r (uniform density over its 99% ellipsoid) − log prior.
        When no member of ``roles`` is present, j (role 1, in both the triangle and the pair) counts only its
        velocity volume, since absolute position is not modelled (translation invariance); with
        relative features j counts nothing (absolute velocity is not modelled either). This
        keeps every pattern's density over the same number of dimensions.
        ``roles`` = (1, 2) gives the marginal of the pair (j, k).
        """
        cost = 0.0
        for r in roles:
            q = self.presence[r]
            cost += -np.log(q) if pattern[r] else self.log_vol4[r] - np.log1p(-q)
        if not any(pattern[r] for r in roles):
            # j: velocity only (paper), or nothing (relative)
            cost += (self.log_vol2[1] if self.features == "paper" else 0.0) - self.log_vol4[1]
        return float(cost)

    def to_dict(self) -> dict:
        m_mean, m_cov = self.pattern_gaussian((False, True, True))
        return {"parts": list(self.parts), "n_samples": int(self.n_samples),
                "mean": self.mean.tolist(), "cov": self.cov.tolist(),
                "marginal": {"parts": list(self.parts[1:]), "mean": m_mean.tolist(), "cov": m_cov.tolist()},
                "presence": self.presence.tolist(),
                "missing_log_volume_4d": self.log_vol4.tolist(),
                "missing_log_volume_velocity": self.log_vol2.tolist()}


@dataclass
class LabelModel:
    """A graph and one `TriangleModel` per triangle (``graph.triangles`` order)."""

    graph: Graph
    triangles: list[TriangleModel]
    var_floor: float = 0.25
    presence_floor: float = 0.01
    mass: float = 0.99
    provenance: dict = field(default_factory=dict)
    full_body: FullBodyGaussian | None = None  # the leg check's density (`biomotion.label.fullbody`)

    def __post_init__(self) -> None:
        _check_mass(self.mass)
        if self.full_body is not None and tuple(self.full_body.parts) != tuple(self.graph.parts):
            raise BiomotionError("the full-body Gaussian must cover the model's parts, in its order")
        if not (np.isfinite(self.var_floor) and self.var_floor > 0):
            raise BiomotionError(f"var_floor must be a positive number of px^2, got {self.var_floor}",
                                 params=("var_floor",))
        _check_presence_floor(self.presence_floor)
        want = [tuple(t) for t in self.graph.triangles]
        have = [tuple(t.parts) for t in self.triangles]
        if want != have:
            raise BiomotionError(f"model triangles do not match graph {self.graph.name!r}")
        kinds = {t.features for t in self.triangles}
        if len(kinds) != 1:
            raise BiomotionError(f"model triangles mix feature kinds {sorted(kinds)}")

    @property
    def parts(self) -> tuple[str, ...]:
        return self.graph.parts

    @property
    def features(self) -> str:
        """The feature kind of every triangle: ``"paper"`` or ``"relative"``."""
        return self.triangles[0].features

    @property
    def dims(self) -> int:
        """Dimensions of the labelling density: 4N − 2 (paper features) or 4N − 4 (relative).

        A labelling with every part present is a density over this many image coordinates,
        so rescaling all candidates by s changes its cost by ``dims · log s``; each part
        labelled missing changes that (`KernelLayout.dims` counts it stage by stage;
        `biomotion.label.scale`).
        """
        n = len(self.parts)
        return 4 * n - (2 if self.features == "paper" else 4)

    def check_graph(self, graph: Graph) -> None:
        """Refuse a graph this model was not fit for."""
        if graph.to_dict() != self.graph.to_dict():
            if graph.name == self.graph.name:
                raise BiomotionError(f"this model's graph {self.graph.name!r} is not the built-in graph "
                                     f"{graph.name!r}: its triangles or parts differ")
            raise BiomotionError(f"this model was fit for graph {self.graph.name!r}, not {graph.name!r}")


def _check_mass(mass: float) -> None:
    if not (np.isfinite(mass) and 0 < mass < 1):
        raise BiomotionError(f"missing_mass must be a probability in (0, 1), got {mass}", params=("missing_mass",))


def _check_presence_floor(floor: float) -> None:
    if not (np.isfinite(floor) and 0 < floor < 0.5):
        raise BiomotionError(f"presence_floor must be in (0, 0.5), got {floor}", params=("presence_floor",))


def _presence(visible: np.ndarray, floor: float) -> np.ndarray:
    q = visible.mean(axis=0) if len(visible) else np.full(visible.shape[1], 1 - floor)
    return np.clip(q, floor, 1 - floor)


def fit_model(truths: list[Truth], graph: Graph, *, var_floor: float = 0.25, presence_floor: float = 0.01,
              mass: float = 0.99, features: str = "paper", provenance: dict | None = None,
              full_body: bool = True) -> LabelModel:
    """Fit a `LabelModel` on 2-D tracks.

    Parameters
    ----------
    truths : list of Truth
        Training tracks (concatenated; frames where a triangle's three parts are visible count).
    graph : Graph
    var_floor : float
        Eigenvalue floor of each 10-D covariance, px² (and (px/frame)²); default 0.25 (σ 0.5 px).
    presence_floor : float
        Presence priors are clipped to [floor, 1 − floor].
    mass : float
        Probability mass of the missing-part ellipsoid (default 0.99).
    features : {"paper", "relative"}
        Feature kind (`biomotion.label.features`): the paper's absolute velocities, or velocities
        relative to a reference part of each triangle (invariant to camera motion).
    full_body : bool
        Also fit the full-body Gaussian that checks each frame's legs
        (`biomotion.label.fullbody`); False gives the paper's model alone.
    """
    if features not in FEATURE_KINDS:
        raise BiomotionError(f"unknown feature kind {features!r}; expected one of {', '.join(FEATURE_KINDS)}")
    if not truths:
        raise BiomotionError("no training data")
    _check_presence_floor(presence_floor)
    if not (np.isfinite(var_floor) and var_floor > 0):
        raise BiomotionError(f"var_floor must be a positive number of px^2, got {var_floor}", params=("var_floor",))
    feats = np.concatenate([t.features() for t in truths], axis=0)  # (T, 16, 4), NaN = not visible
    visible = np.concatenate([t.visible for t in truths], axis=0)
    tris = []
    for i, j, k in graph.triangles:
        idx = [PART_INDEX[p] for p in (i, j, k)]
        ok = visible[:, idx].all(axis=1)
        if ok.sum() < 12:
            raise BiomotionError(f"too little training data for triangle ({i}, {j}, {k}): "
                                 f"{int(ok.sum())} frames with all three visible")
        x = triangle_features(feats[ok, idx[0]], feats[ok, idx[1]], feats[ok, idx[2]])
        mu, cov = fit_gaussian(x, var_floor=var_floor)
        tris.append(TriangleModel((i, j, k), mu, cov, int(ok.sum()), _presence(visible[:, idx], presence_floor), mass=mass,
                                  features=features))
    prov = dict(provenance or {})
    prov.setdefault("frames", int(feats.shape[0]))
    prov.setdefault("biomotion_version", __version__)
    body = fit_full_body(truths, graph.parts) if full_body else None
    return LabelModel(graph, tris, var_floor=var_floor, presence_floor=presence_floor, mass=mass, provenance=prov,
                      full_body=body)


def widen_model(model: LabelModel, factor: float) -> LabelModel:
    """The same model with every triangle's covariance multiplied by ``factor`` (≥ 1).

    A model fit on a few people holds their spread, not a new person's: the new person's
    triangles fall in the Gaussians' tails, where "missing" (uniform over the 99% ellipsoid)
    becomes cheaper than the part itself. Widening Σ → f·Σ divides each stage's Mahalanobis
    term by f and adds (d/2)·log f to its constant, d = 4 the stage's dimensions; the
    missing-part volumes are those of the widened Gaussian (log V grows by 2·log f), so a part
    seen near its mean costs the same against "missing" as before and one in the tails costs
    less. The means, presence priors and full-body Gaussian are unchanged.

    Every labelling's cost changes by the same K·log f (K: half the coordinates the labelling
    density spans, the same for every presence pattern) less (1 − 1/f) times its Mahalanobis
    terms, so no labelling, and no frame, scores higher as a person under the fitted model
    than under the widened one (`biomotion.label.run.SequenceLabeller` uses this to skip the
    fitted model's second opinion where it cannot pass its threshold).

    Parameters
    ----------
    model : LabelModel
    factor : float
        Covariance multiplier, ≥ 1; 1 returns ``model`` itself.

    Returns
    -------
    LabelModel
    """
    if not (np.isfinite(factor) and factor >= 1):
        raise BiomotionError(f"the covariance widening factor must be a number >= 1, got {factor!r}",
                             params=("widen",))
    if factor == 1:
        return model
    # each triangle's missing-part volumes are recomputed from the widened covariance (__post_init__)
    return replace(model, triangles=[replace(t, cov=t.cov * float(factor)) for t in model.triangles],
                   provenance=dict(model.provenance))


def model_to_dict(model: LabelModel) -> dict:
    """The JSON document of a model (see `save_model`)."""
    return {"format": MODEL_FORMAT, "version": MODEL_VERSION, "parts": list(model.parts),
           "graph": model.graph.to_dict(), "features": model.features, "feature": "X = (vx_i,vx_j,vx_k,vy_i,vy_j,vy_k,px_i-px_j,px_k-px_j,py_i-py_j,py_k-py_j)",
           "var_floor": model.var_floor, "presence_floor": model.presence_floor, "missing_mass": model.mass,
           "provenance": model.provenance, "triangles": [t.to_dict() for t in model.triangles],
           **({"full_body": model.full_body.to_dict()} if model.full_body is not None else {})}


def save_model(model: LabelModel, path: str | Path) -> None:
    """Write a model as versioned, human-readable JSON."""
    doc = model_to_dict(model)
    with atomic_write(path) as fh:
        json.dump(doc, fh, indent=1)
        fh.write("\n")


def read_model_json(path: str | Path):
    """The parsed JSON of a model file; unreadable or invalid files raise `BiomotionError`."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise BiomotionError(f"cannot read model {path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise BiomotionError(f"cannot read model {path}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise BiomotionError(f"{path}: not a model file (invalid JSON: {exc.msg}, line {exc.lineno})") from None
    except RecursionError:
        raise BiomotionError(f"{path}: not a model file (JSON nested too deep)") from None


def load_model(path: str | Path) -> LabelModel:
    """Read a model JSON; a malformed file or another version raises `BiomotionError`."""
    return model_from_document(read_model_json(path), where=str(path))


def model_from_document(doc, *, where: str) -> LabelModel:
    """A `LabelModel` from a parsed model file: its format and version checked, then `model_from_dict`."""
    if not isinstance(doc, dict) or doc.get("format") != MODEL_FORMAT:
        raise BiomotionError(f"{where}: not a biomotion label model (no format {MODEL_FORMAT!r})")
    if doc.get("version") not in READABLE_VERSIONS:
        raise BiomotionError(f"{where}: model version {doc.get('version')!r}; this biomotion reads versions "
                             f"{', '.join(map(str, READABLE_VERSIONS))}")
    return model_from_dict(doc, where=where)


def model_from_dict(doc: dict, *, where: str = "model") -> LabelModel:
    """Build a `LabelModel` from the parsed JSON of `save_model` (raises `BiomotionError`)."""
    try:
        graph = Graph.from_dict(doc["graph"])
        mass = float(doc.get("missing_mass", 0.99))
        kind = str(doc.get("features", "paper"))
        if kind not in FEATURE_KINDS:
            raise BiomotionError(f"{where}: unknown feature kind {kind!r}")
        tris = [TriangleModel(tuple(t["parts"]), np.array(t["mean"]), np.array(t["cov"]), int(t["n_samples"]),
                              np.array(t["presence"]), mass=mass, features=kind) for t in doc["triangles"]]
        try:
            body = FullBodyGaussian.from_dict(doc["full_body"]) if doc.get("full_body") is not None else None
        except BiomotionError as exc:
            raise BiomotionError(f"{where}: {exc}") from None
        return LabelModel(graph, tris, var_floor=float(doc["var_floor"]), presence_floor=float(doc["presence_floor"]),
                          mass=mass, provenance=dict(doc.get("provenance", {})), full_body=body)
    except (KeyError, TypeError, ValueError) as exc:
        raise BiomotionError(f"{where}: malformed model ({type(exc).__name__}: {exc})") from None

