"""The body model: 16 parts, left/right pairs, and decomposable triangulated graphs as data.

A *decomposable triangulated graph* (Song et al. 1999, §3 and Fig. 2) is described by an
elimination order: a list of stages ``(free, (a, b))`` where the free part ``free`` is, at the
time it is eliminated, in exactly one triangle of the remaining graph, ``(free, a, b)``, and
``a``–``b`` is an edge of the remaining graph; the last three parts form the final triangle.
The joint density then factorises as (paper eq. 3)

    P(all parts) = prod_t P(free_t | a_t, b_t) * P(final triangle).

`validate_graph` checks that a description really is such a graph.
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import BiomotionError

__all__ = [
    "PARTS",
    "PART_INDEX",
    "LEFT_RIGHT_PAIRS",
    "LEFT_RIGHT_SWAP",
    "BONES",
    "LIMB_BONES",
    "Graph",
    "GRAPH_A",
    "GRAPH_B",
    "GRAPH_C",
    "GRAPHS",
    "validate_graph",
    "get_graph",
]

#: The 16 parts, in the canonical order used by every array in the project.
PARTS: tuple[str, ...] = (
    "head", "neck", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hip", "right_hip", "left_knee", "right_knee",
    "left_ankle", "right_ankle", "left_foot", "right_foot",
)
PART_INDEX: dict[str, int] = {name: i for i, name in enumerate(PARTS)}

#: (left, right) name pairs.
LEFT_RIGHT_PAIRS: tuple[tuple[str, str], ...] = tuple(
    (p, "right_" + p[len("left_"):]) for p in PARTS if p.startswith("left_")
)

#: Index permutation that swaps every left part with its right twin.
LEFT_RIGHT_SWAP: tuple[int, ...] = tuple(
    PART_INDEX[
        "right_" + p[5:] if p.startswith("left_") else "left_" + p[6:] if p.startswith("right_") else p
    ]
    for p in PARTS
)

#: Skeleton segments (for drawing and bone-length checks); pelvis and shoulder girdles included.
BONES: tuple[tuple[str, str], ...] = (
    ("head", "neck"),
    ("neck", "left_shoulder"), ("neck", "right_shoulder"),
    ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
    ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"),
    ("left_hip", "right_hip"),
    ("left_hip", "left_knee"), ("left_knee", "left_ankle"), ("left_ankle", "left_foot"),
    ("right_hip", "right_knee"), ("right_knee", "right_ankle"), ("right_ankle", "right_foot"),
)

#: The segments that are one rigid bone in every motion source (limbs and the pelvis); the
#: neck–shoulder and head–neck segments pass through clavicle/neck joints in real skeletons.
LIMB_BONES: tuple[tuple[str, str], ...] = tuple(
    b for b in BONES if "neck" not in b)


@dataclass(frozen=True)
class Graph:
    """A decomposable triangulated graph over (a subset of) the parts.

    Attributes
    ----------
    name : str
        Short identifier (``"a"``, ``"b"``, ...).
    stages : tuple of (str, (str, str))
        Elimination order: ``(free part, (neighbour 1, neighbour 2))``.
    final : tuple of 3 str
        The last triangle.
    """

    name: str
    stages: tuple[tuple[str, tuple[str, str]], ...]
    final: tuple[str, str, str]

    @property
    def parts(self) -> tuple[str, ...]:
        """The graph's parts, in elimination order (free parts first, then the final triangle)."""
        return tuple(s[0] for s in self.stages) + tuple(self.final)

    @property
    def triangles(self) -> tuple[tuple[str, str, str], ...]:
        """Every triangle as (i, j, k): stage triangles (free, a, b), then the final one."""
        return tuple((f, a, b) for f, (a, b) in self.stages) + (tuple(self.final),)

    def to_dict(self) -> dict:
        return {"name": self.name, "stages": [[f, [a, b]] for f, (a, b) in self.stages],
                "final": list(self.final)}

    @classmethod
    def from_dict(cls, d: dict) -> "Graph":
        try:
            g = cls(name=str(d["name"]),
                    stages=tuple((str(f), (str(ab[0]), str(ab[1]))) for f, ab in d["stages"]),
                    final=tuple(str(p) for p in d["final"]))  # type: ignore[arg-type]
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise BiomotionError(f"malformed graph description: {exc}") from None
        validate_graph(g)
        return g


def validate_graph(graph: Graph, *, parts: tuple[str, ...] | None = None) -> None:
    """Check that ``graph`` is a decomposable triangulated graph; raise `BiomotionError` if not.

    Rules: every part appears exactly once as a free part or in the final triangle; a stage's
    three parts are distinct and its neighbours have not been eliminated; at its elimination a
    free part's remaining neighbours are exactly its two stage neighbours (so it lies in exactly
    one remaining triangle), and those two neighbours are joined by an edge of the remaining graph.

    Parameters
    ----------
    graph : Graph
    parts : tuple of str, optional
        If given, the graph must cover exactly these parts.
    """
    known = set(PARTS) if parts is None else set(parts)
    if len(graph.final) != 3 or len(set(graph.final)) != 3:
        raise BiomotionError(f"graph {graph.name!r}: the final triangle must have 3 distinct parts")
    order = [f for f, _ in graph.stages] + list(graph.final)
    for p in order + [q for _, ab in graph.stages for q in ab]:
        if p not in known:
            raise BiomotionError(f"graph {graph.name!r}: unknown part {p!r}")
    dupes = {p for p in order if order.count(p) > 1}
    if dupes:
        raise BiomotionError(f"graph {graph.name!r}: parts eliminated twice: {sorted(dupes)}")
    if parts is not None and set(order) != set(parts):
        raise BiomotionError(f"graph {graph.name!r}: does not cover parts {sorted(set(parts) - set(order))}")

    # Build the edge set from all triangles, then eliminate in order.
    edges: set[frozenset[str]] = set()
    for i, j, k in graph.triangles:
        if len({i, j, k}) != 3:
            raise BiomotionError(f"graph {graph.name!r}: triangle {(i, j, k)} repeats a part")
        edges |= {frozenset((i, j)), frozenset((j, k)), frozenset((i, k))}
    remaining = set(order)
    for free, (a, b) in graph.stages:
        if a not in remaining or b not in remaining:
            raise BiomotionError(
                f"graph {graph.name!r}: stage {free!r} uses a part already eliminated ({a!r} or {b!r})")
        nbrs = {q for e in edges if free in e for q in e if q != free and q in remaining}
        if nbrs != {a, b}:
            raise BiomotionError(
                f"graph {graph.name!r}: when {free!r} is eliminated its neighbours are {sorted(nbrs)},"
                f" not exactly ({a!r}, {b!r}); it must lie in exactly one remaining triangle")
        if frozenset((a, b)) not in edges:
            raise BiomotionError(f"graph {graph.name!r}: {a!r} and {b!r} are not joined by an edge")
        remaining.discard(free)
    if remaining != set(graph.final):
        raise BiomotionError(f"graph {graph.name!r}: parts left at the end {sorted(remaining)} "
                             f"are not the final triangle {graph.final}")


def _graph(name, stages, final) -> Graph:
    g = Graph(name=name, stages=tuple((f, tuple(ab)) for f, ab in stages), final=tuple(final))
    validate_graph(g, parts=PARTS)
    return g


#: Graph (a), in the spirit of the paper's Fig. 2(a) (docs/MODEL.md, "Body model").
GRAPH_A = _graph("a", [
    ("left_wrist", ("left_elbow", "left_shoulder")),
    ("right_wrist", ("right_elbow", "right_shoulder")),
    ("left_foot", ("left_ankle", "left_knee")),
    ("right_foot", ("right_ankle", "right_knee")),
    ("left_ankle", ("left_knee", "left_hip")),
    ("right_ankle", ("right_knee", "left_knee")),
    ("left_elbow", ("left_shoulder", "left_hip")),
    ("right_elbow", ("right_shoulder", "right_hip")),
    ("head", ("neck", "left_shoulder")),
    ("right_knee", ("left_knee", "right_hip")),
    ("left_knee", ("left_hip", "right_hip")),
    ("left_shoulder", ("neck", "left_hip")),
    ("right_shoulder", ("neck", "right_hip")),
], ("neck", "left_hip", "right_hip"))

#: Graph (b): valid but deliberately worse — triangles join distant parts (wrists with feet,
#: elbows with knees), so that rigid neighbours rarely share a triangle (paper Table 1).
GRAPH_B = _graph("b", [
    ("left_wrist", ("right_foot", "right_knee")),
    ("right_wrist", ("left_foot", "left_knee")),
    ("left_elbow", ("right_knee", "right_ankle")),
    ("right_elbow", ("left_knee", "left_ankle")),
    ("head", ("left_ankle", "right_ankle")),
    ("right_foot", ("right_knee", "right_ankle")),
    ("left_foot", ("left_knee", "left_ankle")),
    ("neck", ("left_ankle", "right_ankle")),
    ("left_ankle", ("left_knee", "right_ankle")),
    ("right_ankle", ("left_knee", "right_knee")),
    ("left_shoulder", ("left_knee", "right_knee")),
    ("right_shoulder", ("left_knee", "right_knee")),
    ("left_knee", ("right_knee", "left_hip")),
], ("right_knee", "left_hip", "right_hip"))

#: Graph (c), for side views. In a side view the two hips, and the two shoulders, project onto
#: nearly one point, so graph (a), which joins the arms to the legs only through them, cannot
#: tell which arm goes with which leg. Here each arm hangs on the *opposite* knee (a walker's
#: left arm swings with the right leg), the knees and the neck form the final triangle, and the
#: hips hang on the neck and their own knee; the limbs keep their rigid chains (wrist-elbow-
#: shoulder, foot-ankle-knee). Built in this order from the final triangle, each part joined
#: to an edge that exists: hips, ankles, feet, shoulders, elbows, wrists, head.
GRAPH_C = _graph("c", [
    ("head", ("neck", "left_shoulder")),
    ("right_wrist", ("right_elbow", "right_shoulder")),
    ("left_wrist", ("left_elbow", "left_shoulder")),
    ("right_elbow", ("right_shoulder", "left_knee")),
    ("left_elbow", ("left_shoulder", "right_knee")),
    ("right_shoulder", ("neck", "left_knee")),
    ("left_shoulder", ("neck", "right_knee")),
    ("right_foot", ("right_ankle", "right_knee")),
    ("left_foot", ("left_ankle", "left_knee")),
    ("right_ankle", ("right_knee", "right_hip")),
    ("left_ankle", ("left_knee", "left_hip")),
    ("right_hip", ("neck", "right_knee")),
    ("left_hip", ("neck", "left_knee")),
], ("neck", "left_knee", "right_knee"))

GRAPHS: dict[str, Graph] = {"a": GRAPH_A, "b": GRAPH_B, "c": GRAPH_C}


def get_graph(name: str) -> Graph:
    """Return a built-in graph by name (``"a"`` or ``"b"``)."""
    try:
        return GRAPHS[name]
    except KeyError:
        raise BiomotionError(f"unknown graph {name!r}; choose one of {sorted(GRAPHS)}") from None
