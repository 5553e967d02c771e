"""Synthetic trees and plots: their meshes and truth match known answers."""

import math

import numpy as np
import pytest

from vdt.synthetic import (
    BRANCH,
    GROUND,
    LEAF,
    STEM,
    UNDERSTORY,
    Branch,
    Mesh,
    MeshResolution,
    Stem,
    Tree,
    concat,
    lobed,
    paper_layout,
    plot,
)
from vdt.synthetic.trees import _SectionRadius

# truth does not depend on how finely stems are meshed: coarse keeps tests fast
COARSE = MeshResolution(stem_around=64, stem_step=0.05, stem_around_upper=32, stem_step_upper=0.2, branch_around=12)


def _bare(stem: Stem) -> Tree:
    return Tree(0, stem, leaf_density=0.0)


def test_straight_circular_stem_dbh_is_twice_the_taper_radius_at_breast_height():
    stem = Stem(1.0, 2.0, 0.5, length=10.0, radius=0.2, taper=lambda s: 0.2 - 0.01 * s, bark_amplitude=0.0)
    t = _bare(stem).truth()
    assert t["dbh"] == pytest.approx(2 * (0.2 - 0.013), rel=1e-9)
    assert t["dbh_area"] == pytest.approx(2 * (0.2 - 0.013), rel=1e-8)  # a 50k-gon: area short by ~3e-9
    assert t["tilt"] == pytest.approx(0.0, abs=1e-9)
    assert (t["x"], t["y"]) == (1.0, 2.0)
    assert t["height"] == pytest.approx(10.0, abs=1e-9)  # the tip, no leaves
    # a frustum from r 0.2 to 0.1 over 10 m
    assert t["stem_volume"] == pytest.approx(math.pi * 10.0 * (0.04 + 0.02 + 0.01) / 3, rel=1e-6)


def test_lobed_stem_dbh_is_its_outlines_hull_perimeter_over_pi():
    stem = Stem(0.0, 0.0, 0.0, length=8.0, radius=0.15, lobes=((5, 0.15, 0.0),), bark_amplitude=0.0)
    ref = lobed(0.15, 0.15, 5)  # non-convex: the hull bridges the bays
    t = _bare(stem).truth()
    assert t["dbh"] == pytest.approx(ref.hull_perimeter / math.pi, rel=1e-9)
    assert t["dbh_area"] == pytest.approx(ref.area_diameter, rel=1e-9)
    assert t["dbh"] > t["dbh_area"]


def test_fft_truth_polygon_is_the_same_radius_function():
    stem = Stem(0, 0, 0, length=9.0, radius=0.12, eccentricity=0.4, lobes=((3, 0.05, 20.0),), buttresses=4, bark_seed=7)
    for s in (0.2, 1.3, 5.0):
        r = _SectionRadius(stem, s)
        theta = np.linspace(0, 2 * np.pi, 4096, endpoint=False)
        np.testing.assert_allclose(r.on_grid(4096), r(theta), rtol=0, atol=1e-14)


def test_mesh_ring_at_breast_height_lies_on_the_true_outline():
    stem = Stem(0.3, -0.2, 1.0, length=9.0, radius=0.14, lean_deg=8.0, lean_azimuth_deg=40.0, sweep=0.05,
                eccentricity=0.3, ellipse_angle_deg=30.0, lobes=((4, 0.04, 0.0), (12, 0.01, 0.0)),
                bark_amplitude=0.002, bark_seed=3)
    res = MeshResolution()
    m = stem.mesh(res)
    p, t, u, v = stem.frame_at(1.3)
    d = m.vertices - p
    ring = np.abs(d @ t) < 1e-9
    ring &= np.linalg.norm(d, axis=1) < 0.5
    assert ring.sum() == res.stem_around
    x, y = d[ring] @ u, d[ring] @ v
    outline = stem.outline_at(1.3)
    dev = np.abs(np.hypot(x, y) - outline.radius(np.arctan2(y, x)))
    assert dev.max() < 1e-4
    # and the frame is orthonormal with the tangent
    np.testing.assert_allclose([t @ t, u @ u, v @ v, t @ u, t @ v, u @ v], [1, 1, 1, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(np.cross(u, v), t, atol=1e-12)


def test_leaning_stem_tilt_equals_the_lean():
    stem = Stem(0, 0, 0, length=9.0, radius=0.1, lean_deg=12.5, lean_azimuth_deg=70.0, bark_amplitude=0.0)
    t = _bare(stem).truth()
    assert t["tilt"] == pytest.approx(12.5, abs=0.1)
    assert t["tilt_azimuth"] == pytest.approx(70.0, abs=0.1)
    assert t["tilt_top"] == pytest.approx(12.5, abs=0.1)  # straight


def test_branch_truth_on_a_leaning_stem():
    stem = Stem(0, 0, 0, length=9.0, radius=0.1, lean_deg=10.0, bark_amplitude=0.0)
    b = Branch(4.0, 90.0, 40.0, 2.0, 0.06, tip_diameter=0.01)
    tree = Tree(0, stem, (b,), leaf_density=0.0, resolution=COARSE)
    t = tree.truth()
    assert t["n_branches"] == 1
    assert t["included_angle_mean"] == pytest.approx(40.0, abs=1e-9)
    assert t["branch_length_mean"] == 2.0
    assert t["crown_base_height"] == pytest.approx(4.0 * math.cos(math.radians(10.0)), abs=1e-6)
    sec = tree.sections()
    base = sec[sec.kind == "branch_base"].iloc[0]
    # a circle: girth and area diameters agree and follow the taper
    assert base.girth_diameter == pytest.approx(base.area_diameter)
    assert 0.01 < base.girth_diameter < 0.06
    assert base.s > 0.1  # beyond the stem surface
    stem_rows = sec[sec.kind == "stem"]
    np.testing.assert_allclose(stem_rows.s, np.arange(0.5, 9.0 + 1e-9, 0.5))


def test_stem_mesh_is_closed_above_the_ground():
    """Every edge is shared by two triangles except the open bottom ring
    (under the ground): the fine-to-coarse seam leaves no crack."""
    stem = Stem(0, 0, 0, length=6.0, radius=0.1, bark_seed=1)
    res = MeshResolution(stem_around=48, stem_around_upper=12, stem_step=0.05, stem_step_upper=0.1)
    m = stem.mesh(res)
    e = np.sort(np.concatenate([m.triangles[:, [0, 1]], m.triangles[:, [1, 2]], m.triangles[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    assert np.sum(counts == 1) == res.stem_around  # the bottom ring
    assert np.all(counts <= 2)
    assert m.vertices[:, 2].min() == pytest.approx(-stem.below_ground, abs=1e-9)


def test_mesh_concat_keeps_labels_and_offsets_indices():
    a = Mesh(np.eye(3), [[0, 1, 2]], STEM, 1, 0)
    b = Mesh(np.eye(3) + 1, [[2, 1, 0]], LEAF, 2, 3)
    m = concat([a, b])
    assert m.n_triangles == 2 and m.triangles.dtype == np.uint32
    np.testing.assert_array_equal(m.triangles[1], [5, 4, 3])
    np.testing.assert_array_equal(m.label, [STEM, LEAF])
    np.testing.assert_array_equal(m.tree_id, [1, 2])
    assert m.label.dtype == np.uint8 and m.tree_id.dtype == np.int32 and m.part_id.dtype == np.int32


def test_same_seed_same_scene_other_seed_other_scene():
    kw = dict(n_trees=2, resolution=COARSE, leaf_density=50.0)
    a, b, c = plot("rubber-5y", 3, **kw), plot("rubber-5y", 3, **kw), plot("rubber-5y", 4, **kw)
    ma, mb, mc = a.mesh(), b.mesh(), c.mesh()
    np.testing.assert_array_equal(ma.vertices, mb.vertices)
    np.testing.assert_array_equal(ma.triangles, mb.triangles)
    np.testing.assert_array_equal(ma.label, mb.label)
    assert a.truth_trees().equals(b.truth_trees())
    assert a.truth_sections().equals(b.truth_sections())
    assert ma.n_vertices != mc.n_vertices or not np.array_equal(ma.vertices, mc.vertices)
    assert not a.truth_trees()["dbh"].equals(c.truth_trees()["dbh"])


def test_rubber_10y_magnitudes():
    scene = plot("rubber-10y", 0, resolution=COARSE, leaf_density=100.0)
    t = scene.truth_trees()
    assert len(t) == 10
    assert abs(t.height.mean() - 9.18) < 1.5
    assert t.crown_width_ew.mean() > t.crown_width_ns.mean()
    assert 0.15 < t.dbh.mean() < 0.25
    assert abs(t.included_angle_mean.mean() - 41.11) < 8
    assert abs(t.branch_length_mean.mean() - 2.49) < 0.6
    for col in ("tree_id", "x", "y", "dbh", "dbh_area", "height", "crown_width_ns", "crown_width_ew",
                "crown_volume", "n_branches", "branch_length_mean", "included_angle_mean", "tilt",
                "crown_base_height"):
        assert col in t.columns


def test_paper_layout_is_two_rows_of_five_narrow_wide():
    scene = plot("rubber-5y", 0, jitter=0.0, resolution=COARSE, leaf_density=0.0, twigs=False)
    xy = np.array([[tr.stem.x, tr.stem.y] for tr in scene.trees])
    assert len(xy) == 10
    xs = np.unique(np.round(xy[:, 0], 9))
    np.testing.assert_allclose(np.diff(xs), [2.0])  # the narrow row
    for x in xs:
        ys = np.sort(xy[np.isclose(xy[:, 0], x), 1])
        np.testing.assert_allclose(np.diff(ys), [2.0] * 4)  # 2 m apart in rows (N-S)
    wide = paper_layout(20)
    np.testing.assert_allclose(np.diff(np.unique(wide[:, 0])), [2.0, 4.0, 2.0])  # narrow, wide, narrow


def test_free_layout_at_given_positions():
    pos = [(0.0, 0.0), (3.0, 1.0), (-2.0, 4.0)]
    scene = plot("rubber-5y", 1, positions=pos, resolution=COARSE, leaf_density=0.0)
    np.testing.assert_allclose([[t.stem.x, t.stem.y] for t in scene.trees], pos)
    assert scene.info["layout"] == "free"


def test_trees_stand_on_the_terrain():
    scene = plot("rubber-5y", 2, n_trees=3, slope_deg=8.0, roughness=0.1, resolution=COARSE,
                 leaf_density=0.0, understory=True)
    g = scene.ground
    m = scene.mesh()
    for tree in scene.trees:
        st = tree.stem
        assert st.z == pytest.approx(float(g.height(st.x, st.y)), abs=1e-12)
        sm = m.select((m.tree_id == tree.tree_id) & (m.label == STEM))
        v = sm.vertices[np.unique(sm.triangles)]
        # the stem starts under the ground all the way round
        low = v[v[:, 2] < st.z]
        assert len(low) and np.all(low[:, 2].min() < g.height(low[:, 0], low[:, 1]).min() - 0.05)
        near = np.hypot(v[:, 0] - st.x, v[:, 1] - st.y) < 0.5
        ring = v[near & (np.abs(v[:, 2] - v[near, 2].min()) < 1e-6)]
        assert np.all(ring[:, 2] < g.height(ring[:, 0], ring[:, 1]))
    gm = scene.ground_mesh
    np.testing.assert_allclose(gm.vertices[:, 2], g.height(gm.vertices[:, 0], gm.vertices[:, 1]))
    assert set(np.unique(m.label)) == {GROUND, UNDERSTORY, STEM, BRANCH}
    assert np.all(m.tree_id[m.label == UNDERSTORY] == -1)
    assert np.all(m.part_id[(m.label == GROUND) | (m.label == UNDERSTORY)] == -1)


def test_truth_sections_table():
    scene = plot("rubber-5y", 0, n_trees=1, resolution=COARSE, leaf_density=0.0, twigs=False)
    sec = scene.truth_sections()
    for col in ("tree_id", "s", "x", "y", "z", "area", "girth_diameter", "area_diameter", "kind", "part_id"):
        assert col in sec.columns
    tree = scene.trees[0]
    assert (sec.kind == "branch_base").sum() == len(tree.branches)
    stem = sec[sec.kind == "stem"]
    assert np.all(np.diff(stem.girth_diameter.to_numpy()[2:]) < 0)  # tapers above the butt
    dbh = tree.truth()["dbh"]
    assert stem.girth_diameter.iloc[1] > dbh > stem.girth_diameter.iloc[2]  # s = 1.0 > 1.3 > 1.5


def test_first_order_maps_each_twig_to_the_branch_it_grows_from():
    tree = plot("rubber-10y", 0, resolution=COARSE).trees[0]
    n = len(tree.branches)
    twigs = tree.tubes[n:]
    assert twigs, "the preset's branches carry twigs"
    assert tree.first_order(np.arange(n + 1)).tolist() == list(range(n + 1))
    assert tree.first_order([-1, len(tree.tubes) + 1]).tolist() == [-1, -1]
    for tw in twigs:
        k = int(tree.first_order([tw.part_id])[0])
        parent = tree.tubes[k - 1]
        along = parent.axis.point(np.linspace(0.0, parent.spec.length, 20001))
        # the twig starts on its parent's axis (sampled every 0.1 mm or finer)
        assert np.min(np.linalg.norm(along - tw.axis.point(np.array([0.0]))[0], axis=1)) < 1e-3


def test_synthetic_trees_docstring_examples_run():
    import doctest

    import vdt.synthetic.trees

    failed, tried = doctest.testmod(vdt.synthetic.trees, raise_on_error=False, verbose=False)
    assert tried > 0 and failed == 0
