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
