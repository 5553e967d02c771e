"""Wood and leaf separation, checked against the simulator's labels.

The weights of :mod:`vdt.woodleaf` were calibrated on rubber-10y seed 5;
these tests check them on a different plot, rubber-5y seed 1 (3 trees,
6 mrad scan, stems meshed coarsely as in test_ground.py: the features look
at 10-20 cm neighbourhoods, so the fine bark mesh would only cost time).
"""

from __future__ import annotations

import numpy as np
import pytest

from vdt import PointCloud
from vdt.synthetic import plot
from vdt.synthetic.trees import MeshResolution
from vdt.woodleaf import FEATURES, WoodLeaf, separate_wood

LEAF, STEM, BRANCH = 5, 64, 65
COARSE = MeshResolution(stem_around=48, stem_step=0.1, stem_around_upper=24)


@pytest.fixture(scope="module")
def scene_and_result():
    scene = plot("rubber-5y", seed=1, n_trees=3, resolution=COARSE)
    pc = scene.scan(resolution=6e-3).points
    trees = pc.subset(np.isin(pc["classification"], [LEAF, STEM, BRANCH]))  # no ground, no understory
    return scene, trees, separate_wood(trees)


def test_accuracy_against_simulator_labels(scene_and_result) -> None:
    scene, pc, r = scene_and_result
    cls = pc["classification"]
    truth = cls != LEAF
    acc = (r.wood == truth).mean()
    wood_recall, leaf_recall = r.wood[truth].mean(), (~r.wood[~truth]).mean()
    balanced = 0.5 * (wood_recall + leaf_recall)
    # stems below the crown base: each point's height above its tree's base
    t = scene.truth_trees().set_index("tree_id")
    tid = pc["tree_id"]
    below = (cls == STEM) & (pc.xyz[:, 2] - t["z"].reindex(tid).to_numpy()
                             < t["crown_base_height"].reindex(tid).to_numpy())
    stem_recall = r.wood[below].mean()
    print(f"\naccuracy {acc:.3f} balanced {balanced:.3f} wood recall {wood_recall:.3f} "
          f"leaf recall {leaf_recall:.3f} stem recall below crown base {stem_recall:.3f} "
          f"branch recall {r.wood[cls == BRANCH].mean():.3f} ({len(pc)} points, "
          f"{r.params['timings']['total']:.2f} s)")
    assert acc > 0.85, acc
    assert balanced > 0.8, balanced
    assert below.sum() > 1000 and stem_recall > 0.9, stem_recall


def test_result_shape_and_ranges(scene_and_result) -> None:
    _, pc, r = scene_and_result
    assert isinstance(r, WoodLeaf)
    assert r.wood.dtype == bool and r.wood.shape == (len(pc),)
    assert ((r.score >= 0) & (r.score <= 1)).all()
    assert set(r.features) == set(FEATURES)
    for name, f in r.features.items():
        assert f.shape == (len(pc),) and ((f >= 0) & (f <= 1 + 1e-9)).all(), name
    assert r.params["radius"] == 0.1 and r.params["threshold"] == 0.5
    with pytest.raises(AttributeError):
        r.wood = r.wood  # frozen


def test_deterministic_and_array_input(scene_and_result) -> None:
    _, pc, _ = scene_and_result
    sub = pc.subset(np.arange(0, len(pc), 4))
    a = separate_wood(sub)
    b = separate_wood(sub.xyz.copy())
    assert np.array_equal(a.wood, b.wood) and np.array_equal(a.score, b.score)


def test_intensity_and_knn_options(scene_and_result) -> None:
    _, pc, _ = scene_and_result
    sub = pc.subset(np.arange(0, len(pc), 8))
    truth = sub["classification"] != LEAF
    for r in (separate_wood(sub, intensity="intensity"), separate_wood(sub, k=16)):
        assert (r.wood == truth).mean() > 0.8
    named = separate_wood(sub, intensity="intensity")
    given = separate_wood(sub.xyz, intensity=sub["intensity"])
    assert np.array_equal(named.score, given.score)


def test_synthetic_shapes() -> None:
    # a vertical cylinder (a stem, r = 0.1 m) and a random cloud (a crown)
    rng = np.random.default_rng(0)
    th, z = rng.uniform(0, 2 * np.pi, 20000), rng.uniform(0, 2, 20000)
    stem = np.c_[0.1 * np.cos(th), 0.1 * np.sin(th), z]
    crown = rng.uniform([2, 2, 0], [3, 3, 1], (20000, 3))
    r = separate_wood(np.vstack([stem, crown]))
    middle = (z > 0.3) & (z < 1.7)  # the cut ends of the cylinder are no stem
    assert r.wood[:20000][middle].mean() > 0.95 and r.wood[20000:].mean() < 0.05


def test_bad_inputs_raise_clear_errors() -> None:
    good = np.random.default_rng(1).uniform(0, 1, (100, 3))
    with pytest.raises(ValueError, match="no points"):
        separate_wood(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="shape"):
        separate_wood(np.zeros((10, 2)))
    with pytest.raises(ValueError, match="shape"):
        separate_wood(np.zeros(9))
    bad = good.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        separate_wood(bad)
    with pytest.raises(ValueError, match="radius"):
        separate_wood(good, radius=0)
    with pytest.raises(ValueError, match="threshold"):
        separate_wood(good, threshold=1.5)
    with pytest.raises(ValueError, match="k must"):
        separate_wood(good, k=1)
    with pytest.raises(ValueError, match="intensity has"):
        separate_wood(good, intensity=np.ones(5))
    with pytest.raises(ValueError, match="names no attribute"):
        separate_wood(PointCloud(good), intensity="intensity")
