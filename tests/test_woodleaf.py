"""Wood and leaf separation, checked against the simulator's labels.

The weights of :mod:`vdt.woodleaf` were calibrated on rubber-10y seed 5;
these tests check them on a different plot, rubber-5y seed 1 (3 trees,
6 mrad scan, stems meshed coarsely as in test_ground.py: the features look
at 10-20 cm neighbourhoods, so the fine bark mesh would only cost time).
"""

from __future__ import annotations

import numpy as np
import pytest

from vdt import PointCloud, _core
from vdt.synthetic import plot
from vdt.synthetic.trees import MeshResolution
from vdt.woodleaf import _K_CAP, FEATURES, WoodLeaf, _eigen_features, _majority, separate_wood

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


def _small_scene() -> np.ndarray:
    """A vertical cylinder (r = 0.1 m), a horizontal plane, a Gaussian blob
    and two lone points, a few hundred points in all."""
    rng = np.random.default_rng(7)
    th, z = rng.uniform(0, 2 * np.pi, 300), rng.uniform(0, 1, 300)
    cylinder = np.c_[0.1 * np.cos(th), 0.1 * np.sin(th), z]
    plane = np.c_[rng.uniform(1, 2, (300, 2)), np.full(300, 2.0)]
    blob = rng.normal([3, 3, 3], 0.05, (200, 3))
    lone = np.array([[10.0, 0, 0], [0, 10.0, 0]])
    return np.vstack([cylinder, plane, blob, lone])


def _reference_features(xyz: np.ndarray, radius: float, k: int) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The feature definitions, point by point, with brute-force neighbours:
    the k nearest nearer than radius, the point itself included."""
    d = np.linalg.norm(xyz[:, None, :] - xyz[None, :, :], axis=2)
    out = {name: np.empty(len(xyz)) for name in ("linearity", "planarity", "scattering", "verticality")}
    gap = np.zeros(len(xyz))
    for i in range(len(xyz)):
        nb = np.argsort(d[i], kind="stable")[:k]
        nb = nb[d[i, nb] < radius]
        if len(nb) < 3:
            values = (0.0, 0.0, 1.0, 0.0)
        else:
            w, v = np.linalg.eigh(np.cov(xyz[nb].T, bias=True))
            l3, l2, l1 = max(w[0], 0.0), w[1], w[2]
            main = v[:, 2]  # eigenvector of the largest eigenvalue
            values = (0.0, 0.0, 1.0, 0.0) if l1 <= 0 else ((l1 - l2) / l1, (l2 - l3) / l1, l3 / l1, abs(main[2]))
            gap[i] = (l1 - l2) / l1 if l1 > 0 else 0.0
        for name, value in zip(out, values):
            out[name][i] = value
    return out, gap


@pytest.mark.parametrize("radius, k", [(0.15, _K_CAP), (np.inf, 8), (0.3, 20)])
def test_core_features_match_a_brute_force_reference(radius, k) -> None:
    xyz = _small_scene()
    got = _eigen_features(xyz, radius, k)
    ref, gap = _reference_features(xyz, radius, k)
    for name in ("linearity", "planarity", "scattering"):
        np.testing.assert_allclose(got[name], ref[name], atol=1e-9, err_msg=name)
    # the main direction is only defined where l1 stands clear of l2
    clear = gap > 1e-3
    assert clear.mean() > 0.9
    np.testing.assert_allclose(got["verticality"][clear], ref["verticality"][clear], atol=1e-9)
    # known answers: the horizontal plane is flat and lies down
    plane = slice(300, 600)
    assert (got["scattering"][plane] < 1e-12).all() and (got["verticality"][plane] < 1e-9).all()
    if np.isfinite(radius):
        # the lone points have no shape: linearity 0, planarity 0, scattering 1, verticality 0
        for name, value in zip(("linearity", "planarity", "scattering", "verticality"), (0, 0, 1, 0)):
            assert (got[name][-2:] == value).all(), name


def test_core_majority_vote_matches_a_brute_force_vote() -> None:
    xyz = _small_scene()
    rng = np.random.default_rng(3)
    labels = rng.uniform(size=len(xyz)) < 0.5
    d = np.linalg.norm(xyz[:, None, :] - xyz[None, :, :], axis=2)
    nbs = [nb[d[i, nb] < 0.15] for i, nb in enumerate(np.argsort(d, axis=1, kind="stable")[:, :_K_CAP])]
    want = labels.copy()
    for _ in range(2):
        votes = np.array([want[nb].sum() * 2 - len(nb) for nb in nbs])  # > 0: majority true
        want = np.where(votes > 0, True, np.where(votes < 0, False, want))
    assert np.array_equal(_majority(labels, xyz, 0.15, 2), want)
    assert np.array_equal(_majority(labels, xyz, 0.15, 0), labels)


def test_core_rejects_bad_arrays() -> None:
    good = np.random.default_rng(1).uniform(0, 1, (20, 3))
    with pytest.raises(TypeError, match="shape"):
        _core.eigen_features(good[:, :2].copy(), radius=0.1, k=8)
    with pytest.raises(TypeError, match="C-contiguous"):
        _core.eigen_features(np.asfortranarray(good), radius=0.1, k=8)
    with pytest.raises(ValueError, match="radius"):
        _core.eigen_features(good, radius=0.0, k=8)
    with pytest.raises(ValueError, match="k must"):
        _core.eigen_features(good, radius=0.1, k=0)
    bad = good.copy()
    bad[4, 2] = np.inf
    with pytest.raises(ValueError, match="point 4"):
        _core.eigen_features(bad, radius=0.1, k=8)
    with pytest.raises(ValueError, match="labels"):
        _core.majority_vote(good, np.ones(5, bool), radius=0.1, k=8, rounds=1)


def test_a_lower_threshold_finds_more_branch_wood(scene_and_result) -> None:
    """``WoodLeaf.at``: the same cleanup at another threshold, no new features."""
    _, pc, r = scene_and_result
    cls = pc["classification"]
    assert np.array_equal(r.at(0.5), r.wood)
    low = r.at(0.15)
    branch_low, branch_default = low[cls == BRANCH].mean(), r.wood[cls == BRANCH].mean()
    print(f"\nbranch recall at 0.15: {branch_low:.3f}, at 0.5: {branch_default:.3f}")
    assert branch_low > branch_default + 0.1
    assert low.sum() >= r.wood.sum()
    assert np.array_equal(r.at(0.15, threads=1), low)
    with pytest.raises(ValueError, match="threshold"):
        r.at(1.5)
