"""Tree detection and single-tree segmentation on shapes with known answers."""

import numpy as np
import pytest

from vdt import segmentation
from vdt.segmentation import UNASSIGNED, detect_stems, segment_trees


def cylinder(x, y, r, z0, z1, n, rng, lean=(0.0, 0.0), noise=0.002):
    t = rng.uniform(0, 2 * np.pi, n)
    z = rng.uniform(z0, z1, n)
    rr = r + rng.normal(0, noise, n)
    return np.c_[x + lean[0] * z + rr * np.cos(t), y + lean[1] * z + rr * np.sin(t), z]


def blob(c, sd, n, rng):
    return np.asarray(c) + rng.normal(0, sd, (n, 3))


def along_x(x0, x1, z, r, n, rng):
    """A branch of radius ``r`` along x from ``x0`` to ``x1`` at height ``z``."""
    x = rng.uniform(x0, x1, n)
    t = rng.uniform(0, 2 * np.pi, len(x))
    return np.c_[x, r * np.cos(t), z + r * np.sin(t)]


def test_stems_found_with_centre_diameter_and_lean():
    rng = np.random.default_rng(1)
    pts = np.vstack([
        cylinder(0.0, 0.0, 0.10, 0.0, 3.0, 20000, rng),
        cylinder(3.0, 1.0, 0.20, 0.0, 3.0, 30000, rng, lean=(0.25, 0.0)),  # 14 degrees
        cylinder(-2.0, 4.0, 0.05, 0.0, 3.0, 8000, rng),
    ])
    found = detect_stems(pts, pts[:, 2])
    assert len(found.stems) == 3 and not found.rejected
    by_x = sorted(found.stems, key=lambda s: s.x)
    # centres at the band's middle (1.3 m): the leaning one has moved 0.325 m east
    for s, (x, y, d) in zip(by_x, [(-2.0, 4.0, 0.10), (0.0, 0.0, 0.20), (3.0 + 0.25 * 1.3, 1.0, 0.40)]):
        assert s.x == pytest.approx(x, abs=0.005) and s.y == pytest.approx(y, abs=0.005)
        assert s.diameter == pytest.approx(d, abs=0.005)
        assert s.inlier_fraction > 0.9
    assert by_x[2].lean[0] == pytest.approx(0.25, abs=0.03)
    assert [s.tree_id for s in found.stems] == [1, 2, 3]


def test_shrub_and_thin_rod_rejected_with_reasons():
    rng = np.random.default_rng(2)
    shrub = blob([5.0, 5.0, 1.3], 0.3, 20000, rng)
    rod = cylinder(-3.0, -3.0, 0.005, 0.0, 3.0, 3000, rng, noise=0.0005)
    floating = blob([0.0, 5.0, 1.05], 0.01, 500, rng)  # a dense clump low in the band only
    stem = cylinder(0.0, 0.0, 0.12, 0.0, 3.0, 20000, rng)
    pts = np.vstack([shrub, rod, floating, stem])
    found = detect_stems(pts, pts[:, 2])
    assert len(found.stems) == 1 and found.stems[0].x == pytest.approx(0.0, abs=0.01)
    reasons = {(round(r["x"]), round(r["y"])): r["reason"] for r in found.rejected}
    assert "stem surface" in reasons[(5, 5)]
    assert "too thin" in reasons[(-3, -3)]
    assert "not vertical" in reasons[(0, 5)]


def test_segmentation_follows_connectivity_and_reports_stemless_clusters():
    rng = np.random.default_rng(3)
    # two trees 3 m apart whose crowns (spheres of points) touch; tree A's
    # crown leans over towards B, so "nearest stem" would give it to B
    a_stem = cylinder(0.0, 0.0, 0.1, 0.0, 4.0, 20000, rng)
    b_stem = cylinder(3.0, 0.0, 0.1, 0.0, 4.0, 20000, rng)
    a_crown = np.vstack([blob([0.0, 0.0, 4.5], 0.3, 20000, rng),
                         np.c_[np.linspace(0, 1.7, 400), np.zeros(400), np.linspace(4.5, 5.6, 400)],
                         blob([1.7, 0.0, 5.6], 0.1, 8000, rng)])
    b_crown = blob([3.0, 0.0, 4.5], 0.3, 20000, rng)
    loner = cylinder(10.0, 10.0, 0.5, 2.5, 6.0, 20000, rng)  # tall, but nothing at breast height
    pts = np.vstack([a_stem, b_stem, a_crown, b_crown, loner])
    truth = np.r_[np.full(len(a_stem), 1), np.full(len(b_stem), 2), np.full(len(a_crown), 1),
                  np.full(len(b_crown), 2), np.zeros(len(loner), int)]
    found = detect_stems(pts, pts[:, 2])
    assert len(found.stems) == 2
    seg = segment_trees(pts, pts[:, 2], found, voxel=0.08)
    assigned = seg.tree_id != UNASSIGNED
    assert (seg.tree_id[truth == 0] == UNASSIGNED).all()
    agree = (seg.tree_id == truth)[truth > 0].mean()
    assert agree > 0.97
    # the part of A's crown over B's side went to A: it hangs on A's branch
    far = (truth == 1) & (pts[:, 0] > 1.55) & (pts[:, 2] > 5.4)
    assert (seg.tree_id[far] == 1).mean() > 0.95
    assert np.isfinite(seg.path_length[assigned]).all() and np.isinf(seg.path_length[~assigned]).all()
    assert len(seg.unassigned) == 1 and seg.unassigned[0]["x"] == pytest.approx(10.0, abs=0.2)
    assert "no detected stem" in seg.unassigned[0]["reason"]


def test_cut_off_crown_bridged_across_a_small_gap():
    rng = np.random.default_rng(4)
    stem = cylinder(0.0, 0.0, 0.1, 0.0, 3.0, 15000, rng)
    crown = blob([0.0, 0.0, 3.8], 0.15, 5000, rng)  # 0.3 m or so above the stem top: occluded
    pts = np.vstack([stem, crown])
    seg = segment_trees(pts, pts[:, 2], detect_stems(pts, pts[:, 2]), max_gap=0.5)
    assert (seg.tree_id == 1).mean() > 0.995 and seg.params["n_bridged"] > 0
    seg = segment_trees(pts, pts[:, 2], detect_stems(pts, pts[:, 2]), max_gap=0.05, float_gap=0.0)
    assert (seg.tree_id[len(stem):] == UNASSIGNED).mean() > 0.9


def test_floating_crown_top_jumps_further_than_a_standing_cluster():
    """A crown top 0.8 m above the rest of its tree, off the ground, is a
    part of that tree (float_gap); a cluster as far away that stands on the
    ground may be a tree of its own and stays unassigned (max_gap)."""
    rng = np.random.default_rng(6)
    stem = cylinder(0.0, 0.0, 0.1, 0.0, 4.0, 20000, rng)
    top = np.c_[rng.uniform(-0.2, 0.2, (4000, 2)), rng.uniform(4.8, 5.6, 4000)]  # 0.8 m gap
    standing = cylinder(0.95, 0.0, 0.03, 0.0, 3.0, 6000, rng)  # 0.8 m beside the stem's surface
    pts = np.vstack([stem, top, standing])
    found = detect_stems(pts, pts[:, 2], min_diameter=0.1)
    assert len(found.stems) == 1
    n = len(stem)
    seg = segment_trees(pts, pts[:, 2], found, max_gap=0.5)
    assert (seg.tree_id[n:n + len(top)] == found.stems[0].tree_id).all()
    assert (seg.tree_id[n + len(top):] == UNASSIGNED).all()
    assert seg.params["n_bridged_floating"] > 0
    assert len(seg.unassigned) == 1 and seg.unassigned[0]["x"] == pytest.approx(0.95, abs=0.05)
    # beyond float_gap, or with it off, the top stays cut off
    for far in (dict(float_gap=0.7), dict(float_gap=0.0)):
        off = segment_trees(pts, pts[:, 2], found, max_gap=0.5, **far)
        assert (off.tree_id[n:n + len(top)] == UNASSIGNED).all() and off.params["n_bridged_floating"] == 0
    with pytest.raises(ValueError, match="float_gap"):
        segment_trees(pts, pts[:, 2], found, float_gap=-1.0)


@pytest.mark.parametrize("bad, match", [
    (dict(xyz=np.full((10, 3), np.nan)), "finite"),
    (dict(xyz=np.zeros((10, 2))), "shape"),
    (dict(band=(2.0, 1.0)), "band"),
    (dict(cell=0.0), "cell"),
])
def test_bad_input_named(bad, match):
    pts = np.random.default_rng(0).uniform(0, 2, (10, 3))
    xyz = bad.pop("xyz", pts)
    height = np.zeros(len(xyz))
    with pytest.raises(ValueError, match=match):
        detect_stems(xyz, height, **bad)


def test_a_stem_split_by_sparse_scanning_is_one_stem():
    rng = np.random.default_rng(5)
    # two arcs of one stem with a 6 cm gap between them at both ends: two clusters, one circle
    t = np.r_[rng.uniform(0.3, 2.8, 3000), rng.uniform(3.45, 5.95, 3000)]
    z = rng.uniform(0.9, 1.7, len(t))
    pts = np.c_[0.2 * np.cos(t), 0.2 * np.sin(t), z]
    found = detect_stems(pts, z)
    assert len(found.stems) == 1
    s = found.stems[0]
    assert s.diameter == pytest.approx(0.4, abs=0.01) and s.n_points == ((z >= 1.0) & (z <= 1.6)).sum()


def test_paths_that_keep_to_wood_give_a_long_branch_to_its_own_tree():
    """Tree A's long branch runs over tree B, through B's leaves, and on.
    By plain distance its far end is nearer B's stem (up B, across the
    leaves); along wood it is A's."""
    rng = np.random.default_rng(4)
    a_stem = cylinder(0.0, 0.0, 0.1, 0.0, 3.6, 20000, rng)
    b_stem = cylinder(2.0, 0.0, 0.1, 0.0, 2.5, 15000, rng)
    branch = along_x(0.1, 4.0, 3.5, 0.03, 12000, rng)  # A's, at 3.5 m, 4 m long
    d = rng.normal(size=(30000, 3))
    leaves = np.array([2.0, 0.0, 2.95]) + 0.6 * d / np.linalg.norm(d, axis=1)[:, None] * rng.uniform(0, 1, (30000, 1)) ** (1 / 3)
    pts = np.vstack([a_stem, b_stem, branch, leaves])
    truth = np.r_[np.full(len(a_stem), 1), np.full(len(b_stem), 2), np.full(len(branch), 1), np.full(len(leaves), 2)]
    wood = np.r_[np.ones(len(a_stem) + len(b_stem) + len(branch), bool), np.zeros(len(leaves), bool)]
    found = detect_stems(pts, pts[:, 2])
    assert len(found.stems) == 2
    a_id = min(found.stems, key=lambda s: s.x).tree_id
    far = (truth == 1) & (pts[:, 0] > 2.8)
    plain = segment_trees(pts, pts[:, 2], found)
    along_wood = segment_trees(pts, pts[:, 2], found, wood=wood, leaf_cost=5.0)
    assert (plain.tree_id[far] == a_id).mean() < 0.05  # what plain distance gets wrong
    assert (along_wood.tree_id[far] == a_id).mean() > 0.95
    b_id = max(found.stems, key=lambda s: s.x).tree_id
    # B keeps its leaves but for the top of them, against A's branch, which may go either way
    assert (along_wood.tree_id[truth == 2] == b_id).mean() > 0.85
    assert along_wood.params["leaf_cost"] == 5.0 and plain.params["leaf_cost"] is None
    with pytest.raises(ValueError, match="leaf_cost"):
        segment_trees(pts, pts[:, 2], found, wood=wood, leaf_cost=0.5)
    with pytest.raises(ValueError, match="wood must be a mask"):
        segment_trees(pts, pts[:, 2], found, wood=wood[:10])


def test_cut_off_pieces_are_carried_across_gaps_in_a_chain():
    """A crown top hidden behind a piece that is itself cut off: each gap
    0.4 m (under max_gap), the top 0.8 m from anything a path reaches."""
    rng = np.random.default_rng(5)
    stem = cylinder(0.0, 0.0, 0.1, 0.0, 4.0, 20000, rng)
    crown = blob([0.0, 0.0, 4.3], 0.15, 8000, rng)  # reached: touches the stem top
    piece = np.c_[rng.uniform(-0.2, 0.2, (4000, 2)), rng.uniform(5.2, 5.6, 4000)]
    top = np.c_[rng.uniform(-0.2, 0.2, (4000, 2)), rng.uniform(6.0, 6.4, 4000)]
    # the crown's points stop near 4.8 m: 0.4 m to the piece, 0.4 m on to the top
    crown = crown[crown[:, 2] < 4.8]
    pts = np.vstack([stem, crown, piece, top])
    found = detect_stems(pts, pts[:, 2])
    assert len(found.stems) == 1
    seg = segment_trees(pts, pts[:, 2], found, max_gap=0.5)
    n = len(stem) + len(crown)
    assert (seg.tree_id[n:] == found.stems[0].tree_id).all()
    assert seg.params["n_bridged"] > 0
    # with gaps wider than max_gap nothing is carried, and the rest is reported
    tight = segment_trees(pts, pts[:, 2], found, max_gap=0.3, float_gap=0.0)
    assert (tight.tree_id[n:] == UNASSIGNED).all()


def test_followed_stems_keep_their_own_above_a_crossing():
    """Two stems touch at 3 m: A leans at 0.5 (27 degrees), B at -0.1. By
    shortest paths from the band, everything above the crossing is nearer
    B's seeds (its climb to the crossing is shorter), so A's upper stem and
    crown go to B. Followed up slice by slice, each stem keeps its own."""
    rng = np.random.default_rng(11)
    a_stem = cylinder(0.0, 0.0, 0.1, 0.0, 6.0, 40000, rng, lean=(0.5, 0.0))
    b_stem = cylinder(1.8, 0.0, 0.1, 0.0, 6.0, 36000, rng, lean=(-0.1, 0.0))
    a_crown, b_crown = blob((3.0, 0.0, 6.2), 0.25, 8000, rng), blob((1.2, 0.0, 6.2), 0.25, 8000, rng)
    pts = np.vstack([a_stem, b_stem, a_crown, b_crown])
    truth = np.r_[np.full(len(a_stem), 1), np.full(len(b_stem), 2), np.full(len(a_crown), 1), np.full(len(b_crown), 2)]
    found = detect_stems(pts, pts[:, 2])
    assert len(found.stems) == 2
    a_id = min(found.stems, key=lambda s: s.x).tree_id
    b_id = max(found.stems, key=lambda s: s.x).tree_id
    upper_a = (truth == 1) & (pts[:, 2] > 4.0)
    upper_b = (truth == 2) & (pts[:, 2] > 4.0)
    grown = segment_trees(pts, pts[:, 2], found, follow_stems=False)
    assert (grown.tree_id[upper_a] == a_id).mean() < 0.2  # what paths from the band alone get wrong
    followed = segment_trees(pts, pts[:, 2], found)
    assert (followed.tree_id[upper_a] == a_id).mean() > 0.9
    assert (followed.tree_id[upper_b] == b_id).mean() > 0.9
    assert followed.params["follow_stems"] and followed.params["n_followed"] > 0
    assert grown.params["n_followed"] == 0


def test_known_points_are_their_trees_seeds():
    """Tree A's branch runs over the top of tree B's stem and on: along wood
    too, its far end is nearer B (up B's stem, across where they touch).
    Known to be A's (as a branch followed out from A's stem would tell),
    the far end is A's; points both trees claim count for neither."""
    rng = np.random.default_rng(5)
    a_stem = cylinder(0.0, 0.0, 0.1, 0.0, 3.6, 20000, rng)
    b_stem = cylinder(2.0, 0.0, 0.1, 0.0, 3.55, 18000, rng)
    branch = along_x(0.1, 4.0, 3.5, 0.03, 12000, rng)  # A's, at 3.5 m, 4 m long
    pts = np.vstack([a_stem, b_stem, branch])
    wood = np.ones(len(pts), bool)
    found = detect_stems(pts, pts[:, 2])
    assert len(found.stems) == 2
    a_id = min(found.stems, key=lambda s: s.x).tree_id
    b_id = max(found.stems, key=lambda s: s.x).tree_id
    in_branch = np.arange(len(pts)) >= len(a_stem) + len(b_stem)
    far = in_branch & (pts[:, 0] > 2.8)
    plain = segment_trees(pts, pts[:, 2], found, wood=wood)
    assert (plain.tree_id[far] == b_id).mean() > 0.95  # what paths alone get wrong
    traced = np.flatnonzero(in_branch & (pts[:, 0] > 1.0))
    seeded = segment_trees(pts, pts[:, 2], found, wood=wood, known={a_id: traced})
    assert (seeded.tree_id[far] == a_id).mean() > 0.99
    assert (seeded.tree_id[:len(a_stem)] == a_id).mean() > 0.99
    assert (seeded.tree_id[len(a_stem):len(a_stem) + len(b_stem)] == b_id).mean() > 0.95
    assert seeded.params["n_known"] > 0 and plain.params["n_known"] == 0
    both = segment_trees(pts, pts[:, 2], found, wood=wood, known={a_id: traced, b_id: traced})
    assert both.params["n_known"] == 0 and np.array_equal(both.tree_id, plain.tree_id)
    with pytest.raises(ValueError, match="not one of the stems"):
        segment_trees(pts, pts[:, 2], found, known={99: traced})
    with pytest.raises(ValueError, match="indices into the"):
        segment_trees(pts, pts[:, 2], found, known={a_id: [len(pts)]})


def test_claim_round_gives_the_points_round_a_twig_to_its_tree():
    """Leaves round tree 1's twig, which the paths gave to tree 2, go to
    tree 1; tree 2's points further off, and its wood near the twig
    (not movable), stay tree 2's; a point both trees claim is neither's."""
    rng = np.random.default_rng(2)
    twig = np.c_[np.linspace(0, 0.6, 30), np.zeros(30), np.zeros(30)]
    leaves = twig[rng.integers(0, 30, 200)] + rng.normal(0, 0.08, (200, 3))
    far = rng.uniform(1.0, 2.0, (100, 3))
    wood = np.array([[0.3, 0.1, 0.0]])
    xyz = np.vstack([twig, leaves, far, wood])
    tree_id = np.full(len(xyz), 2)
    movable = np.ones(len(xyz), bool)
    movable[-1] = False
    got = segmentation.claim_round(tree_id, xyz, {1: np.arange(30)}, radius=0.3, movable=movable)
    near = np.linalg.norm(leaves[:, None] - twig[None], axis=2).min(axis=1) <= 0.3
    assert (got[:30] == 1).all()
    assert (got[30:230][near] == 1).all() and (got[30:230][~near] == 2).all()
    assert (got[230:330] == 2).all() and got[-1] == 2
    assert (tree_id == 2).all()  # a new array
    both = segmentation.claim_round(tree_id, xyz, {1: np.arange(30), 3: [0]}, radius=0.0)
    assert both[0] == 2 and (both[1:30] == 1).all()


def test_claim_round_names_bad_input():
    xyz = np.zeros((4, 3))
    with pytest.raises(ValueError, match="4 points but 3 tree ids"):
        segmentation.claim_round([1, 1, 1], xyz, {})
    with pytest.raises(ValueError, match="indices into the 4 points"):
        segmentation.claim_round([1, 1, 1, 1], xyz, {2: [4]})
    with pytest.raises(ValueError, match="movable must be a mask of 4 points"):
        segmentation.claim_round([1, 1, 1, 1], xyz, {2: [0]}, movable=[True])
    assert segmentation.claim_round([1, 1, 1, 1], xyz, {}).tolist() == [1, 1, 1, 1]
