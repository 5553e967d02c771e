"""Skeleton graphs: cylinders and volumes with known answers."""

import numpy as np
import pandas as pd
import pytest

from vdt.skeleton import NODE_COLUMNS, Skeleton


def _stem(radii, source="measured"):
    n = len(radii)
    return pd.DataFrame({
        "node_id": np.arange(n), "parent": np.arange(n) - 1, "branch_id": 0, "order": 0,
        "x": 0.0, "y": 0.0, "z": np.arange(n) * 0.5, "radius": radii, "s": np.arange(n) * 0.5,
        "source": source, "section_id": -1,
    })[NODE_COLUMNS]


def test_cylinders_join_each_node_to_its_parent():
    sk = Skeleton(1, _stem([0.2, 0.18, 0.16]))
    c = sk.cylinders()
    assert len(c) == 2
    assert c["parent_cylinder"].tolist() == [-1, 0]
    assert c["length"].to_numpy() == pytest.approx([0.5, 0.5])
    assert np.allclose(c[["axis_x", "axis_y", "axis_z"]].to_numpy(), [[0, 0, 1], [0, 0, 1]])
    assert c["radius"].to_numpy() == pytest.approx([0.19, 0.17])


def test_volume_is_the_sum_of_frusta():
    sk = Skeleton(1, _stem([0.2, 0.1]))
    assert sk.volume() == pytest.approx(np.pi * 0.5 * (0.04 + 0.02 + 0.01) / 3)


def test_cylinder_source_is_the_less_certain_end():
    nodes = _stem([0.2, 0.18, 0.16])
    nodes.loc[1, "source"] = "inferred"
    assert Skeleton(1, nodes).cylinders()["source"].tolist() == ["inferred", "inferred"]


def test_bad_nodes_named():
    with pytest.raises(ValueError, match="columns"):
        Skeleton(1, pd.DataFrame({"x": [0.0]}))
    nodes = _stem([0.2, 0.1])
    nodes["source"] = "guessed"
    with pytest.raises(ValueError, match="sources"):
        Skeleton(1, nodes)


def _sections(rows):
    cols = ["section_id", "tree_id", "branch_id", "s", "kind", "x", "y", "z", "girth_diameter", "closed", "gap_filled"]
    return pd.DataFrame(rows, columns=cols)


def test_build_skeleton_marks_sources_bridges_gaps_and_reaches_the_top():
    from vdt.skeleton import build_skeleton

    tree = pd.Series({"tree_id": 3, "x": 1.0, "y": 2.0, "z": 10.0, "height": 6.0})
    rows = [
        (1, 3, 0, 0.5, "stem", 1.0, 2.0, 10.5, 0.30, True, False),
        (2, 3, 0, 1.0, "stem", 1.0, 2.0, 11.0, 0.28, True, True),
        (3, 3, 0, 1.5, "stem", 1.0, 2.0, 11.5, np.nan, False, False),
        (4, 3, 0, 3.0, "stem", 1.0, 2.0, 13.0, 0.20, True, False),  # 1.0 to 2.5 m missing
        (5, 3, -1, 3.0, "cut", 1.3, 2.0, 13.0, 0.05, True, False),
        (6, 9, 0, 0.5, "stem", 5.0, 5.0, 0.5, 0.5, True, False),  # another tree
    ]
    sk = build_skeleton(tree, _sections(rows), step=0.5)
    n = sk.nodes
    assert n["branch_id"].eq(0).all() and n["order"].eq(0).all()
    assert n["s"].tolist() == pytest.approx([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 6.0])
    assert n["source"].tolist() == ["inferred", "measured", "gap_filled", "inferred", "inferred", "inferred",
                                    "measured", "inferred"]
    assert n["radius"].tolist()[:7] == pytest.approx([0.15, 0.15, 0.14, 0.13, 0.12, 0.11, 0.10])
    assert n["z"].iloc[-1] == pytest.approx(16.0) and n["radius"].iloc[-1] == 0.0
    assert sk.info[0]["bridged"] == 2
    assert n["section_id"].tolist()[1:3] == [1, 2]
    assert n["parent"].tolist() == [-1, 0, 1, 2, 3, 4, 5, 6]


def test_a_section_far_wider_than_the_stem_below_is_not_taken_for_its_radius():
    from vdt.skeleton import MAX_WIDENING, build_skeleton

    tree = pd.Series({"tree_id": 1, "x": 0.0, "y": 0.0, "z": 0.0, "height": 4.0})
    d = [0.30, 0.28, 0.27, 0.30, 0.60, 0.55, 0.24, 0.25]  # a swelling of a tenth, then a crown clump read closed
    rows = [(k, 1, 0, 0.5 * (k + 1), "stem", 0.0, 0.0, 0.5 * (k + 1), dk, True, False) for k, dk in enumerate(d)]
    sk = build_skeleton(tree, _sections(rows), step=0.5)
    n = sk.nodes.iloc[1:9]  # the sections' nodes, between the base and the tip
    assert n["source"].tolist() == ["measured"] * 4 + ["inferred"] * 2 + ["measured"] * 2
    # the clump's radii come from the stem round it, interpolated along the axis
    assert n["radius"].tolist()[4:6] == pytest.approx([0.15 - 0.03 / 3, 0.15 - 2 * 0.03 / 3])
    assert sk.info[0]["too_wide"] == 2
    assert 0.30 < MAX_WIDENING * 0.28 and 0.60 > MAX_WIDENING * 0.30
    # a stem that only tapers keeps every section
    rows = [(k, 1, 0, 0.5 * (k + 1), "stem", 0.0, 0.0, 0.5 * (k + 1), 0.3 - 0.02 * k, True, False) for k in range(8)]
    assert build_skeleton(tree, _sections(rows), step=0.5).info[0]["too_wide"] == 0


def test_build_skeleton_hangs_branches_on_the_stem():
    from vdt.skeleton import build_skeleton

    tree = pd.Series({"tree_id": 1, "x": 0.0, "y": 0.0, "z": 0.0, "height": 5.0})
    rows = [(k, 1, 0, s, "stem", 0.0, 0.0, s, 0.2, True, False) for k, s in enumerate([0.5, 1.0, 1.5, 2.0, 2.5], 1)]
    rows += [(10, 1, 1, 0.5, "branch", 0.35, 0.0, 2.35, 0.06, True, False),
             (11, 1, 1, 0.75, "branch", 0.53, 0.0, 2.53, 0.05, True, False)]
    branches = pd.DataFrame([{"tree_id": 1, "branch_id": 1, "x": 0.0, "y": 0.0, "z": 2.0, "dx": 0.7071, "dy": 0.0,
                              "dz": 0.7071, "base_diameter": 0.06, "length": 1.0, "included_angle": 45.0,
                              "n_sections": 2}])
    sk = build_skeleton(tree, _sections(rows), branches, step=0.5)
    b = sk.nodes[sk.nodes.branch_id == 1]
    assert len(b) == 4 and (b["order"] == 1).all()
    stem_at_2 = sk.nodes[(sk.nodes.branch_id == 0) & np.isclose(sk.nodes.z, 2.0)]["node_id"].iloc[0]
    assert b["parent"].iloc[0] == stem_at_2
    assert b["source"].tolist() == ["inferred", "measured", "measured", "inferred"]
    assert b["s"].iloc[-1] == pytest.approx(1.0)
    assert sk.info[1]["included_angle"] == 45.0
    assert len(sk.cylinders()) == len(sk.nodes) - 1


def test_the_tip_follows_the_upper_stem_not_its_last_two_centres():
    from vdt.skeleton import build_skeleton

    # a stem leaning 10 degrees in x, measured to 8 m of a 20 m tree; its last
    # centre pulled 15 cm sideways by a branch (17 degrees off the one before)
    lean = np.tan(np.radians(10.0))
    tree = pd.Series({"tree_id": 1, "x": 0.0, "y": 0.0, "z": 0.0, "height": 20.0})
    zs = np.arange(0.5, 8.01, 0.5)
    rows = [(k, 1, 0, z / np.cos(np.radians(10.0)), "stem", lean * z, 0.0, z, 0.3, True, False)
            for k, z in enumerate(zs, 1)]
    rows[-1] = (*rows[-1][:5], lean * 8.0, 0.15, 8.0, *rows[-1][8:])
    tip = build_skeleton(tree, _sections(rows), step=0.5).nodes.iloc[-1]
    assert tip["source"] == "inferred" and tip["z"] == pytest.approx(20.0)
    # on along the stem's line: 12 m more at 10 degrees, give or take the jitter
    assert tip["x"] == pytest.approx(lean * 20.0, abs=0.5) and abs(tip["y"]) < 1.0


def test_the_tip_stands_over_the_trees_highest_point_where_known():
    from vdt.skeleton import build_skeleton

    # measured to 3 m only, leaning 20 degrees there; its top seen 0.5 m off its base at 20 m
    lean = np.tan(np.radians(20.0))
    rows = [(k, 1, 0, z, "stem", lean * z, 0.0, z, 0.3, True, False) for k, z in enumerate(np.arange(0.5, 3.01, 0.5), 1)]
    tree = pd.Series({"tree_id": 1, "x": 0.0, "y": 0.0, "z": 0.0, "height": 20.0, "x_top": 0.5, "y_top": 0.2})
    tip = build_skeleton(tree, _sections(rows), step=0.5).nodes.iloc[-1]
    assert (tip["x"], tip["y"], tip["z"]) == pytest.approx((0.5, 0.2, 20.0))
    # without it, on along the lean: 20 degrees for 17 m more
    tip = build_skeleton(tree.drop(["x_top", "y_top"]), _sections(rows), step=0.5).nodes.iloc[-1]
    assert tip["x"] == pytest.approx(lean * 20.0, abs=0.05)
