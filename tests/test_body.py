import pytest

from biomotion.body import GRAPH_A, GRAPH_B, GRAPH_C, LEFT_RIGHT_SWAP, PARTS, Graph, validate_graph
from biomotion.errors import BiomotionError


def test_parts_and_swap():
    assert len(PARTS) == 16 and PARTS[0] == "head"
    assert sorted(LEFT_RIGHT_SWAP) == list(range(16))
    for i, j in enumerate(LEFT_RIGHT_SWAP):
        a, b = PARTS[i], PARTS[j]
        assert a.replace("left_", "X").replace("right_", "X") == b.replace("left_", "X").replace("right_", "X")
        assert LEFT_RIGHT_SWAP[j] == i


@pytest.mark.parametrize("g", [GRAPH_A, GRAPH_B, GRAPH_C])
def test_builtin_graphs_valid_and_cover(g):
    validate_graph(g, parts=PARTS)
    assert sorted(g.parts) == sorted(PARTS)
    assert len(g.triangles) == 14
    assert Graph.from_dict(g.to_dict()) == g


def test_graph_a_matches_design():
    # wrists in one triangle each, each hip in five
    count = {p: sum(p in t for t in GRAPH_A.triangles) for p in PARTS}
    assert count["left_wrist"] == count["right_wrist"] == 1
    assert count["left_hip"] == count["right_hip"] == 5


def test_graphs_differ():
    assert set(GRAPH_A.triangles) != set(GRAPH_B.triangles)
    assert len({frozenset(map(frozenset, g.triangles)) for g in (GRAPH_A, GRAPH_B, GRAPH_C)}) == 3


def test_graph_c_joins_each_arm_to_the_opposite_leg_and_keeps_the_limb_chains():
    tris = [set(t) for t in GRAPH_C.triangles]
    for side, other in (("left", "right"), ("right", "left")):
        # the arm meets the opposite knee (its swing partner), never its own leg
        assert any({f"{side}_elbow", f"{side}_shoulder", f"{other}_knee"} <= t for t in tris)
        assert not any(f"{side}_elbow" in t and f"{side}_knee" in t for t in tris)
        # rigid chains kept: wrist-elbow-shoulder and foot-ankle-knee share a triangle each
        assert {f"{side}_wrist", f"{side}_elbow", f"{side}_shoulder"} in tris
        assert {f"{side}_foot", f"{side}_ankle", f"{side}_knee"} in tris
    # no triangle holds both hips or both shoulders (they coincide in a side view)
    assert not any({"left_hip", "right_hip"} <= t or {"left_shoulder", "right_shoulder"} <= t for t in tris)


def _g(stages, final):
    return Graph("x", tuple((f, tuple(ab)) for f, ab in stages), tuple(final))


def test_validator_rejects_non_decomposable():
    parts = ("head", "neck", "left_hip", "right_hip", "left_knee")
    # head is eliminated while its neighbours are neck, left_hip AND left_knee (two triangles).
    two_triangles = _g([("head", ("neck", "left_hip")), ("left_knee", ("head", "neck")),
                        ("neck", ("left_hip", "right_hip"))], ("left_hip", "right_hip", "left_knee"))
    with pytest.raises(BiomotionError, match="exactly one remaining triangle|eliminated"):
        validate_graph(two_triangles, parts=parts)
    # Unknown part names.
    with pytest.raises(BiomotionError, match="unknown part"):
        validate_graph(_g([("d", ("a", "b"))], ("a", "b", "c")))
    # A part eliminated twice.
    dup = _g([("head", ("neck", "left_hip")), ("head", ("neck", "left_hip"))], ("neck", "left_hip", "right_hip"))
    with pytest.raises(BiomotionError, match="twice"):
        validate_graph(dup)
    # Not covering the requested parts.
    with pytest.raises(BiomotionError, match="cover"):
        validate_graph(_g([], ("neck", "left_hip", "right_hip")), parts=parts)


def test_validator_rejects_eliminated_neighbour():
    g = _g([("head", ("neck", "left_hip")), ("neck", ("left_hip", "right_hip")),
            ("left_knee", ("neck", "left_hip"))], ("left_hip", "right_hip", "left_knee"))
    with pytest.raises(BiomotionError):
        validate_graph(g, parts=("head", "neck", "left_hip", "right_hip", "left_knee"))
