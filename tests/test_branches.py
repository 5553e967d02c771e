"""Branch stage: seeds where branches leave a stem, branches traced out from
them, followed on past the tree's points, and their twigs, checked on
analytic tubes and bending branches with known ends and angles.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from _shapes import angle_deg, tube
from vdt import branches, slicing

def test_branch_seeds_find_each_branch_where_it_leaves_the_stem() -> None:
    from vdt.branches import branch_seeds

    rng = np.random.default_rng(1)
    stem = tube([0.0, 0.0, 0.0], [0, 0, 1], 0.12, 8.0, 80000, rng)
    truth = []
    parts = [stem]
    for z, az, angle in [(4.0, 0.0, 45.0), (4.6, 120.0, 40.0), (5.3, 240.0, 55.0)]:
        d = np.array([math.sin(math.radians(angle)) * math.cos(math.radians(az)),
                      math.sin(math.radians(angle)) * math.sin(math.radians(az)), math.cos(math.radians(angle))])
        parts.append(tube([0.0, 0.0, z], d, 0.035, 2.0, 12000, rng))
        truth.append((np.array([0.0, 0.0, z]), d))
    pts = np.vstack(parts)
    # keep the branch points outside the stem (the tubes start on the axis)
    pts = pts[(np.hypot(pts[:, 0], pts[:, 1]) > 0.11) | (pts[:, 2] < 3.5)]
    centres = np.c_[np.zeros(17), np.zeros(17), np.arange(0.0, 8.5, 0.5)]
    seeds = branch_seeds(pts, centres, np.full(17, 0.12), z_min=3.0)
    assert len(seeds) == 3
    for seed, (origin, d) in zip(seeds, truth):
        assert angle_deg(seed.direction, d) < 5.0
        assert np.linalg.norm(seed.origin - origin) < 0.08
        assert seed.radius < 0.05


@pytest.mark.parametrize("lean_deg", [0.0, 10.0])
def test_a_steep_branch_is_followed_back_to_where_it_leaves_the_stem(lean_deg) -> None:
    """A branch 25 degrees off a stem (vertical, or leaning 10 degrees away
    from it): its points in the shell round the stem are half a metre and
    more up the branch, and its line meets the stem's axis lower than a
    line back at 45 degrees would (about 0.35 m lower here)."""
    from vdt.branches import branch_seeds

    rng = np.random.default_rng(6)
    lean = np.radians(lean_deg)
    t = np.array([-np.sin(lean), 0.0, np.cos(lean)])  # the stem leans away from the branch
    stem = tube([0.0, 0.0, 0.0], t, 0.12, 8.0, 80000, rng)
    origin = 4.0 * t
    a = np.radians(25.0 - lean_deg)  # 25 degrees from the stem, on the side it leans from
    d = np.array([np.sin(a), 0.0, np.cos(a)])
    branch = tube(origin, d, 0.035, 2.5, 15000, rng)
    branch = branch[np.linalg.norm(np.cross(branch - origin, t), axis=1) > 0.11]  # outside the stem
    pts = np.vstack([stem, branch])
    centres = np.outer(np.arange(0.0, 8.5, 0.5), t)
    seeds = branch_seeds(pts, centres, np.full(17, 0.12), z_min=3.0)
    assert len(seeds) == 1
    assert angle_deg(seeds[0].direction, d) < 3.0
    assert np.linalg.norm(seeds[0].origin - origin) < 0.1
    # s0 runs from the origin to the seed's centre, along the branch
    assert np.linalg.norm(seeds[0].origin + seeds[0].s0 * seeds[0].direction - seeds[0].centre) < 1e-9


def test_branch_seeds_leave_out_what_does_not_grow_from_the_stem() -> None:
    """A neighbour's branch passing the stem sideways and a cluster hanging
    downwards are no branches of this stem; the one growing out of it is."""
    from vdt.branches import branch_seeds

    rng = np.random.default_rng(2)
    stem = tube([0.0, 0.0, 0.0], [0, 0, 1], 0.12, 8.0, 80000, rng)
    out = np.array([math.sin(math.radians(45)), 0.0, math.cos(math.radians(45))])
    grows = tube([0.0, 0.0, 4.0], out, 0.035, 2.0, 12000, rng)
    # tangential: runs along y, 0.3 m east of the axis, never meeting the stem
    passes = tube([0.3, -1.0, 5.0], [0, 1, 0.2], 0.03, 2.0, 12000, rng)
    # hangs: from the stem surface downwards and outwards, 150 deg from vertical
    down = np.array([0.0, -math.sin(math.radians(30)), -math.cos(math.radians(30))])
    hangs = tube([0.0, 0.0, 6.5], down, 0.03, 1.0, 6000, rng)
    pts = np.vstack([stem, grows, passes, hangs])
    pts = pts[(np.hypot(pts[:, 0], pts[:, 1]) > 0.11) | (pts[:, 2] < 3.5)]
    centres = np.c_[np.zeros(17), np.zeros(17), np.arange(0.0, 8.5, 0.5)]
    seeds = branch_seeds(pts, centres, np.full(17, 0.12), z_min=3.0)
    assert len(seeds) == 1
    assert angle_deg(seeds[0].direction, out) < 5.0
    # with the tests off, the other two are found as well
    loose = branch_seeds(pts, centres, np.full(17, 0.12), z_min=3.0, max_offset=10.0, max_zenith=180.0,
                         min_junction=0)
    assert len(loose) == 3


def test_branch_seeds_leave_out_a_twig_that_points_at_the_stem_but_does_not_join_it() -> None:
    """A twig of a lower branch growing up past the stem: its line meets the
    stem (so the offset test passes), but it starts 15 cm out and leaves the
    gap to the stem's surface empty."""
    from vdt.branches import branch_seeds

    rng = np.random.default_rng(4)
    stem = tube([0.0, 0.0, 0.0], [0, 0, 1], 0.12, 8.0, 80000, rng)
    d = np.array([math.sin(math.radians(45)), 0.0, math.cos(math.radians(45))])
    grows = tube([0.0, 0.0, 4.0], d, 0.035, 2.0, 12000, rng)
    # the same direction on the far side, on the line from the axis at
    # z = 6, but starting 0.15 m beyond the stem's surface
    d2 = np.array([-d[0], 0.0, d[2]])
    start = np.array([0.0, 0.0, 6.0]) + (0.12 + 0.15) / d[0] * d2
    twig = tube(start, d2, 0.02, 1.0, 4000, rng)
    pts = np.vstack([stem, grows, twig])
    pts = pts[(np.hypot(pts[:, 0], pts[:, 1]) > 0.11) | (pts[:, 2] < 3.5)]
    centres = np.c_[np.zeros(17), np.zeros(17), np.arange(0.0, 8.5, 0.5)]
    seeds = branch_seeds(pts, centres, np.full(17, 0.12), z_min=3.0)
    assert len(seeds) == 1 and angle_deg(seeds[0].direction, d) < 5.0
    both = branch_seeds(pts, centres, np.full(17, 0.12), z_min=3.0, min_junction=0)
    assert len(both) == 2 and angle_deg(both[1].direction, d2) < 5.0


def test_a_small_branch_is_seeded_where_a_neighbours_branch_joins_the_shell_into_one_cluster() -> None:
    """A neighbour's thick branch runs through the shell round the stem and
    crosses a thin branch of the stem there: DBSCAN makes one cluster of
    both, of which the thin branch holds about a twentieth. Its line is
    still found (drawn through near pairs), and the neighbour's is no seed
    (it misses the stem)."""
    from vdt.branches import branch_seeds

    rng = np.random.default_rng(7)
    stem = tube([0.0, 0.0, 0.0], [0, 0, 1], 0.12, 8.0, 80000, rng)
    d = np.array([math.sin(math.radians(45)), 0.0, math.cos(math.radians(45))])
    thin = tube([0.0, 0.0, 5.0], d, 0.02, 2.0, 3000, rng)
    # through (0.3, 0, 5.3), where the thin branch is, along y
    passing = tube([0.3, -1.0, 5.1], [0, 1, 0.2], 0.04, 2.0, 30000, rng)
    pts = np.vstack([stem, thin, passing])
    pts = pts[(np.hypot(pts[:, 0], pts[:, 1]) > 0.11) | (pts[:, 2] < 3.5)]
    centres = np.c_[np.zeros(17), np.zeros(17), np.arange(0.0, 8.5, 0.5)]
    seeds = branch_seeds(pts, centres, np.full(17, 0.12), z_min=3.0)
    assert len(seeds) == 1
    assert angle_deg(seeds[0].direction, d) < 5.0
    assert np.linalg.norm(seeds[0].origin - [0.0, 0.0, 5.0]) < 0.08


def test_branch_seeds_need_fewer_points_on_a_sparser_cloud() -> None:
    """The smallest seed is an area of bark's worth of points. On a sparse
    scan (about 1,600 points per m² of bark, 2.5 cm apart, against 15,000
    on the simulated plots) three thin branches hold 50 to 80 points each in
    the shell round the stem: all three are seeded, in their directions,
    where the floor of a dense scan (:data:`MAX_SEED_POINTS`) drops them."""
    from vdt.branches import MAX_SEED_POINTS, bark_density, branch_seeds

    rng = np.random.default_rng(3)
    parts = [tube([0.0, 0.0, 0.0], [0, 0, 1], 0.12, 8.0, 9500, rng)]
    dirs = []
    for z, az, angle in [(4.0, 0.0, 45.0), (4.6, 120.0, 40.0), (5.3, 240.0, 55.0)]:
        d = np.array([math.sin(math.radians(angle)) * math.cos(math.radians(az)),
                      math.sin(math.radians(angle)) * math.sin(math.radians(az)), math.cos(math.radians(angle))])
        parts.append(tube([0.0, 0.0, z], d, 0.015, 2.0, 300, rng))
        dirs.append(d)
    pts = np.vstack(parts)
    pts = pts[(np.hypot(pts[:, 0], pts[:, 1]) > 0.11) | (pts[:, 2] < 3.5)]
    centres = np.c_[np.zeros(17), np.zeros(17), np.arange(0.0, 8.5, 0.5)]
    assert bark_density(pts, centres, np.full(17, 0.12)) == pytest.approx(9500 / (2 * np.pi * 0.12 * 8.0), rel=0.1)
    seeds = branch_seeds(pts, centres, np.full(17, 0.12), z_min=3.0, min_junction=3)
    assert len(seeds) == 3
    assert all(angle_deg(s.direction, d) < 5.0 for s, d in zip(seeds, dirs))
    assert len(branch_seeds(pts, centres, np.full(17, 0.12), z_min=3.0, min_junction=3,
                            min_points=MAX_SEED_POINTS)) < 3


def test_bark_density_says_what_it_needs() -> None:
    from vdt.branches import bark_density

    pts = np.zeros((10, 3))
    with pytest.raises(ValueError, match="one radius per centre"):
        bark_density(pts, [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]], [0.1])
    with pytest.raises(ValueError, match="one centre at least"):
        bark_density(pts, np.zeros((0, 3)), [])
    with pytest.raises(ValueError, match="length"):
        bark_density(pts, [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]], [0.1, 0.1], length=0.0)
    # centres in any order; no point on the bark, no density
    assert bark_density(pts + [1.0, 0.0, 0.5], [[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]], [0.1, 0.1]) == 0.0


def test_branch_seeds_split_a_whorl_into_its_branches() -> None:
    """Two branches leaving the stem at the same height 30 degrees apart:
    their shell points form one cluster, whose axis runs between them."""
    from vdt.branches import branch_seeds

    rng = np.random.default_rng(5)
    stem = tube([0.0, 0.0, 0.0], [0, 0, 1], 0.12, 8.0, 80000, rng)
    dirs = []
    for az in (0.0, 30.0):
        dirs.append(np.array([math.sin(math.radians(45)) * math.cos(math.radians(az)),
                              math.sin(math.radians(45)) * math.sin(math.radians(az)), math.cos(math.radians(45))]))
    pts = np.vstack([stem] + [tube([0.0, 0.0, 4.0], d, 0.035, 2.0, 12000, rng) for d in dirs])
    pts = pts[(np.hypot(pts[:, 0], pts[:, 1]) > 0.11) | (pts[:, 2] < 3.5)]
    centres = np.c_[np.zeros(17), np.zeros(17), np.arange(0.0, 8.5, 0.5)]
    whole = branch_seeds(pts, centres, np.full(17, 0.12), z_min=3.0, line_tolerance=None)
    assert len(whole) == 1 and min(angle_deg(whole[0].direction, d) for d in dirs) > 8.0
    seeds = branch_seeds(pts, centres, np.full(17, 0.12), z_min=3.0)
    assert len(seeds) == 2
    got = sorted(seeds, key=lambda b: float(np.arctan2(b.direction[1], b.direction[0])))
    for seed, d in zip(got, dirs):
        assert angle_deg(seed.direction, d) < 5.0
        assert np.linalg.norm(seed.origin - [0.0, 0.0, 4.0]) < 0.08
    # the draws are seeded: the same points give the same seeds, and other
    # draws (seed=) the same two branches
    again = branch_seeds(pts, centres, np.full(17, 0.12), z_min=3.0)
    assert [b.origin.tolist() for b in again] == [b.origin.tolist() for b in seeds]
    for draw in (1, 2, 3):
        other = branch_seeds(pts, centres, np.full(17, 0.12), z_min=3.0, seed=draw)
        assert len(other) == 2
        got = sorted(other, key=lambda b: float(np.arctan2(b.direction[1], b.direction[0])))
        assert all(angle_deg(b.direction, d) < 5.0 for b, d in zip(got, dirs))
    with pytest.raises(ValueError, match="line_tolerance"):
        branch_seeds(pts, centres, np.full(17, 0.12), z_min=3.0, line_tolerance=0.0)
    with pytest.raises(ValueError, match="min_junction"):
        branch_seeds(pts, centres, np.full(17, 0.12), z_min=3.0, min_junction=-1)


def test_extent_along_reaches_the_end_of_a_thin_line_and_stops_at_a_gap() -> None:
    from vdt.branches import extent_along

    rng = np.random.default_rng(3)
    d = np.array([1.0, 1.0, 0.5]) / 1.5
    s = np.r_[rng.uniform(0.0, 1.23, 300), rng.uniform(1.7, 2.0, 50)]  # a 47 cm gap, then more
    pts = np.outer(s, d) + rng.normal(0.0, 0.01, (len(s), 3))
    got = extent_along(pts, [0.0, 0.0, 0.0], d, radius=0.05, step=0.05, max_gap=0.2)
    assert abs(got - 1.25) <= 0.05
    # a longer gap allowed: reaches the far piece's end
    assert abs(extent_along(pts, [0.0, 0.0, 0.0], d, radius=0.05, step=0.05, max_gap=0.6) - 2.0) <= 0.06
    # nothing ahead (beyond the search radius behind the line's start)
    assert extent_along(pts, -0.2 * d, -d, radius=0.05, step=0.05) == 0.0
    with pytest.raises(ValueError, match="direction"):
        extent_along(pts, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="radius"):
        extent_along(pts, [0.0, 0.0, 0.0], d, radius=-1.0)


def test_tip_spread_reads_a_round_scatter_and_cuts_a_leafy_tip_back(monkeypatch) -> None:
    from vdt.branches import tip_spread

    rng = np.random.default_rng(5)
    d = np.array([1.0, 2.0, 2.0]) / 3.0
    a = np.cross(d, [0.0, 0.0, 1.0])
    a /= np.linalg.norm(a)
    b = np.cross(d, a)
    for sigma in (0.02, 0.05):
        g = rng.normal(0.0, sigma, (5000, 2))
        pts = np.outer(rng.uniform(0.0, 1.0, 5000), d) + np.outer(g[:, 0], a) + np.outer(g[:, 1], b)
        assert tip_spread(pts, [0.0, 0.0, 0.0], d, 1.0) == pytest.approx(sigma, rel=0.1)
    # a thin bare line spreads by its noise only; fewer than five points read as none
    line = np.outer(np.linspace(0.0, 1.0, 200), d) + rng.normal(0.0, 0.002, (200, 3))
    assert tip_spread(line, [0.0, 0.0, 0.0], d, 1.0) < 0.004
    assert tip_spread(line[:3], [0.0, 0.0, 0.0], d, 1.0) == 0.0
    with pytest.raises(ValueError, match="direction"):
        tip_spread(line, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 1.0)
    with pytest.raises(ValueError, match="window"):
        tip_spread(line, [0.0, 0.0, 0.0], d, 1.0, window=0.0)
    # a 2 m branch whose outer half bears leaves scattered 10 cm round it:
    # the farthest leaves lie up to 20 cm past its tip, and the cut brings
    # its length back towards the truth without going short of it
    pts, label = _stem_with_branches(rng, [(4.0, 0.0, 60.0, 2.0)])
    bd = np.array([np.sin(np.radians(60.0)), 0.0, np.cos(np.radians(60.0))])
    leaves = np.outer(rng.uniform(1.0, 2.0, 4000), bd) + [0.0, 0.0, 4.0] + np.clip(rng.normal(0, 1, (4000, 3)), -2, 2) * 0.1
    xyz, wood = np.vstack([pts, leaves]), np.r_[np.ones(len(pts), bool), np.zeros(4000, bool)]
    centres = np.c_[np.zeros(15), np.zeros(15), np.arange(0.5, 8.0, 0.5)]
    (cut,) = branches.trace_branches(xyz, wood, centres, np.full(15, 0.15), z_min=2.0)
    monkeypatch.setattr(branches, "TIP_SPREAD_SHARE", 0.0)
    (uncut,) = branches.trace_branches(xyz, wood, centres, np.full(15, 0.15), z_min=2.0)
    assert 2.0 <= cut.length < uncut.length - 0.02


def _even_tube(d, radius, length, n):
    """``n`` points spread evenly over a tube from the origin along ``d``."""
    d = np.asarray(d, float) / np.linalg.norm(d)
    a = np.cross(d, [0.0, 0.0, 1.0])
    a /= np.linalg.norm(a)
    b = np.cross(d, a)
    t, s = np.arange(n) * 2.399963, np.linspace(0.0, length, n)  # golden-angle turns
    return np.outer(s, d) + radius * (np.outer(np.cos(t), a) + np.outer(np.sin(t), b))


@pytest.mark.parametrize("n_points, seed_radius, thickness", [
    (20000, 0.03, 0.05),   # a good seed: the first try
    (20000, 0.012, 0.05),  # the seed's radius reads low: the base's cap would stop it at once
    (300, 0.03, 0.1),      # sparse: 7 points in a 5 cm slab, too few for a ring
])
def test_a_branch_track_that_dies_at_once_is_tried_again(n_points, seed_radius, thickness):
    from scipy.spatial import cKDTree

    d = np.array([1.0, 0.0, 1.0]) / np.sqrt(2.0)
    kd = cKDTree(_even_tube(d, 0.035, 2.0, n_points))
    seed = branches.BranchSeed(centre=0.3 * d, direction=d, origin=np.zeros(3), s0=0.3, radius=seed_radius, n_points=50)
    tracked, th = branches._track_branch(kd, seed, 0.25, 0.05)
    assert th == thickness
    # followed to its end (2 m), a slice every 0.25 m from the base on
    assert len(tracked) == 7 and tracked[-1][0].s == pytest.approx(1.8)
    for sl, piece in tracked:
        centre = sl.point(slicing.centre_radius(sl.xy[piece])[0])
        assert np.linalg.norm(np.cross(centre, d)) < 0.01  # on the tube's axis
    # a stub stays a stub: under three slices however leniently it is tracked
    stub, _ = branches._track_branch(cKDTree(_even_tube(d, 0.035, 0.7, 20000)), seed, 0.25, 0.05)
    assert len(stub) < 3


def _seed(origin, d):
    d = np.asarray(d, float) / np.linalg.norm(d)
    return branches.BranchSeed(centre=np.asarray(origin, float) + 0.3 * d, direction=d, origin=np.asarray(origin, float),
                              s0=0.3, radius=0.03, n_points=50)


def test_a_branch_traced_from_two_seeds_counts_once():
    d = np.array([1.0, 0.0, 1.0]) / np.sqrt(2.0)
    side = np.array([0.0, 1.0, 0.0])
    first = np.outer(np.arange(0.25, 2.0, 0.25), d)
    earlier = [(branches._axis_tree(first), _seed([0.0, 0.0, 0.0], d))]
    # the same branch from a seed on its other side: centres 3 cm off, cut
    # half a step apart, so its slices share no points with the first's
    # (and the seed a little higher, its line a little off)
    c, s_ = np.cos(np.radians(30)), np.sin(np.radians(30))
    sibling_d = np.array([c * d[0], s_ * d[0], d[2]])  # 30 degrees round
    again = np.outer(np.arange(0.37, 2.0, 0.25), d) + 0.03 * side
    assert branches._traced_again(again, _seed([0.0, 0.0, 0.5], sibling_d), earlier)
    # a branch of the same whorl, 30 degrees round: they part within decimetres
    sibling = np.outer(np.arange(0.25, 2.0, 0.25), sibling_d)
    assert not branches._traced_again(sibling, _seed([0.0, 0.0, 0.0], sibling_d), earlier)
    assert not branches._traced_again(again, _seed([0.0, 0.0, 0.0], d), [])
    # a trace onto another twig of the branch: its axis parts from the first
    # at once, but it leaves the stem where the first does, 5 degrees off
    c5, s5 = np.cos(np.radians(5)), np.sin(np.radians(5))
    twig_d = np.array([c5 * d[0], s5 * d[0], d[2]])
    twig = np.outer(np.arange(0.25, 2.0, 0.25), sibling_d)  # runs off as the sibling does
    assert branches._traced_again(twig, _seed([0.0, 0.0, 0.1], twig_d), earlier)
    # ... but not from 30 cm higher up the stem
    assert not branches._traced_again(twig, _seed([0.0, 0.0, 0.3], twig_d), earlier)


def _stem_with_branches(rng, branches, stem_radius=0.15, height=8.0, n_stem=60000, n_branch=8000):
    """A vertical stem at the origin with straight 5 cm branches, each
    ``(z, azimuth deg, zenith deg, length)``; its points and the branch label
    of each (0 the stem, 1, 2, ...)."""
    t, z = rng.uniform(0, 2 * np.pi, n_stem), rng.uniform(0, height, n_stem)
    parts, labels = [np.c_[stem_radius * np.cos(t), stem_radius * np.sin(t), z]], [np.zeros(n_stem, int)]
    for k, (z0, az, zen, length) in enumerate(branches, start=1):
        az, zen = np.radians(az), np.radians(zen)
        d = np.array([np.sin(zen) * np.cos(az), np.sin(zen) * np.sin(az), np.cos(zen)])
        a = np.cross(d, [0.0, 0.0, 1.0])
        a /= np.linalg.norm(a)
        b = np.cross(d, a)
        u, s = rng.uniform(0, 2 * np.pi, n_branch), rng.uniform(0, length, n_branch)
        parts.append(np.outer(s, d) + 0.025 * (np.outer(np.cos(u), a) + np.outer(np.sin(u), b)) + [0, 0, z0])
        labels.append(np.full(n_branch, k))
    return np.vstack(parts), np.concatenate(labels)


def test_trace_branches_follows_each_branch_to_its_end():
    rng = np.random.default_rng(3)
    # the steepest, 30 degrees off the stem, leaves it 0.2 m lower than a
    # line back at 45 degrees from its seed would say
    truth = [(3.0, 0.0, 45.0, 2.0), (4.0, 120.0, 60.0, 1.5), (5.0, 240.0, 50.0, 2.5), (6.0, 0.0, 30.0, 1.5)]
    pts, label = _stem_with_branches(rng, truth)
    centres = np.c_[np.zeros(15), np.zeros(15), np.arange(0.5, 8.0, 0.5)]
    traced = branches.trace_branches(pts, label >= 0, centres, np.full(15, 0.15), z_min=2.0)
    assert len(traced) == 4
    for b, (z0, az, zen, length) in zip(traced, truth):  # lowest first
        assert b.length == pytest.approx(length, rel=0.05)
        assert b.included_angle == pytest.approx(zen, abs=5.0)
        assert b.origin[2] == pytest.approx(z0, abs=0.1)
        assert b.axis.shape == (len(b.slices), 3) and b.thickness == 0.05
        # every slice's piece is this branch's points, none of the stem's or another's
        own = np.concatenate([sl.index[piece] for sl, piece in b.slices])
        assert np.all(label[own] == truth.index((z0, az, zen, length)) + 1)
    # the wood as indices reads as the mask does; a shared KD-tree changes nothing
    from scipy.spatial import cKDTree

    again = branches.trace_branches(pts, np.arange(len(pts)), centres, np.full(15, 0.15), z_min=2.0, kd=cKDTree(pts))
    assert [b.length for b in again] == [b.length for b in traced]
    # none above the stem's measured top, none below z_min
    assert branches.trace_branches(pts, label >= 0, centres, np.full(15, 0.15), z_min=6.5) == []


def _bending_branch(rng, z0, azimuth, zenith, length, bend, n=12000, radius=0.025):
    """Points of a branch leaving a vertical stem's axis at ``z0`` at
    ``zenith`` degrees from the vertical towards ``azimuth``, straight for
    the first 30 % of its ``length`` and then bending upwards by ``bend``
    degrees in all, evenly (as the simulator's branches do)."""
    s = np.sort(rng.uniform(0, length, n))
    zen = np.radians(zenith) - np.radians(bend) * np.clip((s - 0.3 * length) / (0.7 * length), 0, 1)
    az = np.radians(azimuth)
    d = np.c_[np.sin(zen) * np.cos(az), np.sin(zen) * np.sin(az), np.cos(zen)]
    axis = np.cumsum(d * np.diff(np.r_[0.0, s])[:, None], axis=0)
    a = np.cross(d, [0.0, 0.0, 1.0])
    a /= np.linalg.norm(a, axis=1)[:, None]
    b = np.cross(d, a)
    u = rng.uniform(0, 2 * np.pi, n)
    return axis + radius * (np.cos(u)[:, None] * a + np.sin(u)[:, None] * b) + [0.0, 0.0, z0]


def test_included_angles_of_bending_branches_are_read_at_the_base():
    """Branches that bend upwards by 40 to 60 degrees: the seed's direction,
    a few decimetres out, reads every angle too steep (a mean 2.2 degrees,
    4.6 at worst); read from the points from the bark out and turned back
    by the bend seen along the branch, they come within 3.5 degrees and
    within 1 degree on average."""
    rng = np.random.default_rng(11)
    t, z = rng.uniform(0, 2 * np.pi, 80000), rng.uniform(0, 9, 80000)
    truth = [(2.5, 0.0, 60.0, 2.0, 50.0), (3.5, 60.0, 45.0, 1.8, 40.0), (4.5, 120.0, 70.0, 1.5, 60.0),
             (5.5, 180.0, 55.0, 2.0, 50.0), (6.5, 240.0, 50.0, 1.5, 40.0), (7.5, 300.0, 65.0, 1.5, 50.0)]
    pts = np.vstack([np.c_[0.15 * np.cos(t), 0.15 * np.sin(t), z]] + [_bending_branch(rng, *b) for b in truth])
    centres = np.c_[np.zeros(17), np.zeros(17), np.arange(0.5, 9.0, 0.5)]
    traced = branches.trace_branches(pts, np.ones(len(pts), bool), centres, np.full(17, 0.15), z_min=2.0)
    assert len(traced) == len(truth)
    err = np.array([b.included_angle - zenith for b, (_, _, zenith, _, _) in zip(traced, truth)])
    assert np.abs(err).max() <= 3.5 and abs(err.mean()) <= 1.0
    for b, (z0, _, _, length, _) in zip(traced, truth):
        # the direction given is the one the angle is read from, and the
        # origin and the length are along it
        assert np.degrees(np.arccos(b.direction[2])) == pytest.approx(b.included_angle, abs=1e-6)
        assert np.linalg.norm(b.direction) == pytest.approx(1.0)
        assert np.linalg.norm(np.cross(b.seed.centre - b.origin, b.direction)) < 1e-9
        assert b.origin[2] == pytest.approx(z0, abs=0.1) and np.hypot(*b.origin[:2]) < 0.02
        assert b.length == pytest.approx(length, rel=0.1)
    # with no points along its line and no track, the seed's own direction
    seed = traced[0].seed
    assert np.allclose(branches.leaving_direction(np.zeros((0, 3)), np.zeros(0), seed, seed.centre[None]),
                       seed.direction)
    with pytest.raises(ValueError, match="3 points but 2 distances"):
        branches.leaving_direction(np.zeros((3, 3)), np.zeros(2), seed, seed.centre[None])


def _branch_ends(rng, beyond):
    """A vertical stem 15 cm in radius with four straight 2 m branches
    (2.5 cm thick at the base, tapering) leaving its axis at 45 degrees, 2.5
    to 4.3 m up, each with the points ``beyond(rng, base, d, e1, e2)`` adds
    past its end (``base`` where it leaves the axis, ``d`` its direction,
    ``e1, e2`` across it)."""
    t, z = rng.uniform(0, 2 * np.pi, 40000), rng.uniform(0, 6, 40000)
    pts = [np.c_[0.15 * np.cos(t), 0.15 * np.sin(t), z]]
    for k, az in enumerate(np.radians([0.0, 90.0, 180.0, 270.0])):
        d = np.array([np.cos(az), np.sin(az), 1.0]) / np.sqrt(2)
        e1 = np.cross(d, [0.0, 0.0, 1.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(d, e1)
        base = np.array([0.0, 0.0, 2.5 + 0.6 * k])
        a, s = rng.uniform(0, 2 * np.pi, 6000), rng.uniform(0, 2.0, 6000)
        r = 0.025 * (1 - 0.6 * s / 2.0)
        pts.append(base + np.outer(s, d) + r[:, None] * (np.cos(a)[:, None] * e1 + np.sin(a)[:, None] * e2))
        pts.append(beyond(rng, base, d, e1, e2))
    return np.vstack(pts), np.c_[np.zeros(12), np.zeros(12), np.arange(0.5, 6.1, 0.5)]


def test_a_branch_ends_where_its_leaves_do_not_where_the_next_crown_begins():
    """Leaves round a branch's outer half reach 12 cm past its tip; 25 cm
    further on along its line the next crown's leaves begin. The branch's
    thin end is followed through its own leaves, not across that gap (with
    gaps of 20 cm bridged, most lengths read 3 m instead of 2)."""
    def leaves(rng, base, d, e1, e2):
        s = rng.uniform(1.0, 2.0, 1500)
        own = base + np.outer(s, d) + np.clip(rng.normal(0, 1, (1500, 3)), -2, 2) * 0.06
        s = rng.uniform(2.0 + 2 * 0.06 + 0.25, 3.0, 300)  # past the leaves' reach and a 25 cm gap
        wide = rng.uniform(-0.25, 0.25, (300, 2))
        return np.vstack([own, base + np.outer(s, d) + wide[:, :1] * e1 + wide[:, 1:] * e2])

    for seed in range(3):
        pts, centres = _branch_ends(np.random.default_rng(seed), leaves)
        traced = branches.trace_branches(pts, np.ones(len(pts), bool), centres, np.full(12, 0.15), z_min=2.0)
        assert len(traced) == 4
        for b in traced:
            assert 2.0 <= b.length <= 2.2  # the tip, and the leaves 12 cm past it at most


def test_a_piece_found_only_past_a_gap_does_not_lengthen_a_branch():
    """Half a metre past each branch's end, after two slabs without it, a
    twig of another branch runs alongside its line 8 cm off it: a ring the
    tracker would take as the branch going on (2.6 m instead of 2)."""
    def twig(rng, base, d, e1, e2):
        a, s = rng.uniform(0, 2 * np.pi, 300), rng.uniform(-0.1, 0.1, 300)
        return base + 2.55 * d + 0.08 * e1 + np.outer(s, d) + 0.012 * (np.cos(a)[:, None] * e1 + np.sin(a)[:, None] * e2)

    pts, centres = _branch_ends(np.random.default_rng(0), twig)
    traced = branches.trace_branches(pts, np.ones(len(pts), bool), centres, np.full(12, 0.15), z_min=2.0)
    assert len(traced) == 4
    for b in traced:
        assert b.length == pytest.approx(2.0, abs=0.05)
        assert b.slices[-1][0].s < 2.0


def test_trace_branches_says_what_is_wrong_with_its_input():
    pts = np.zeros((10, 3))
    with pytest.raises(ValueError, match=r"xyz must have shape \(n, 3\)"):
        branches.trace_branches(pts[:, :2], np.ones(10, bool), pts, np.ones(10), z_min=0.0)
    with pytest.raises(ValueError, match="wood must be a mask of 10 points"):
        branches.trace_branches(pts, np.ones(9, bool), pts, np.ones(10), z_min=0.0)
    with pytest.raises(ValueError, match="step"):
        branches.trace_branches(pts, np.ones(10, bool), pts, np.ones(10), z_min=0.0, step=0.0)
    with pytest.raises(ValueError, match="10 stem centres but 3 radii"):
        branches.trace_branches(pts, np.ones(10, bool), pts, np.ones(3), z_min=0.0)


def test_follow_on_reaches_a_branch_end_beyond_the_trees_points_and_stops_there():
    """A 3 m branch, 5 cm thick, of which the tree holds the first 1.5 m;
    beside it a neighbour's clump of leaves, and another 0.4 m past its
    end. Followed on through all points, it reaches the end and takes
    neither clump."""
    rng = np.random.default_rng(2)
    d = np.array([np.sin(np.radians(60)), 0.0, np.cos(np.radians(60))])
    a = np.array([np.cos(np.radians(60)), 0.0, -np.sin(np.radians(60))])
    b = np.cross(d, a)
    s, t = rng.uniform(0, 3.0, 30000), rng.uniform(0, 2 * np.pi, 30000)
    branch = np.outer(s, d) + 0.025 * (np.outer(np.cos(t), a) + np.outer(np.sin(t), b))
    beside = 2.2 * d + 0.3 * b + rng.normal(0, 0.05, (5000, 3))
    beyond = 3.6 * d + rng.normal(0, 0.05, (5000, 3))
    plot_points = np.vstack([branch, beside, beyond])
    first = slicing.track(branch[s < 1.5], [0.0, 0.0, 0.0], d, 0.025, step=0.25, thickness=0.05)
    assert 1.0 <= first[-1][0].s <= 1.5
    traced = branches.TracedBranch(None, d, np.zeros(3), first, 0.05, np.zeros((0, 3)), 30.0, first[-1][0].s)
    more = branches.follow_on(plot_points, traced)
    ends = np.array([sl.point(slicing.centre_radius(sl.xy[piece])[0]) for sl, piece in more])
    assert more[-1][0].s == pytest.approx(3.0, abs=0.25)
    assert np.linalg.norm(np.cross(ends, d), axis=1).max() < 0.01  # on the branch's line
    taken = np.concatenate([sl.index[piece] for sl, piece in more])
    assert taken.max() < len(branch)  # none of the clumps
    nothing = branches.TracedBranch(None, d, np.zeros(3), [], 0.05, np.zeros((0, 3)), 0.0, 0.0)
    assert branches.follow_on(plot_points, nothing) == []


def test_a_branch_the_trees_points_cut_short_is_followed_on_through_the_plots():
    """A 2.5 m branch of which the tree holds only the first 0.6 m (the
    segmentation gave the rest to a neighbour): within the tree's points
    its track dies within three slices and it is no branch; followed on
    through the plot's points it is one, as long as the whole branch."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(4)
    pts, label = _stem_with_branches(rng, [(4.0, 30.0, 60.0, 2.5)], n_branch=12000)
    d = np.array([np.sin(np.radians(60)) * np.cos(np.radians(30)), np.sin(np.radians(60)) * np.sin(np.radians(30)),
                  np.cos(np.radians(60))])
    along = (pts - [0.0, 0.0, 4.0]) @ d
    tree = (label == 0) | (along <= 0.6)
    centres = np.c_[np.zeros(15), np.zeros(15), np.arange(0.5, 8.0, 0.5)]
    radii = np.full(15, 0.15)
    assert branches.trace_branches(pts[tree], np.ones(tree.sum(), bool), centres, radii, z_min=2.0) == []
    (b,) = branches.trace_branches(pts[tree], np.ones(tree.sum(), bool), centres, radii, z_min=2.0,
                                   through=cKDTree(pts))
    assert b.length == pytest.approx(2.5, rel=0.05)
    assert b.included_angle == pytest.approx(60.0, abs=5.0)
    assert b.origin[2] == pytest.approx(4.0, abs=0.1)
    # its slices are its pieces among the tree's points, the branch's own
    assert 1 <= len(b.slices) < 3
    own = np.flatnonzero(tree)[np.concatenate([sl.index[piece] for sl, piece in b.slices])]
    assert np.all(label[own] == 1)
    # a branch the tree holds whole reads as it did: the plot's points change nothing
    (whole,) = branches.trace_branches(pts, np.ones(len(pts), bool), centres, radii, z_min=2.0)
    (again,) = branches.trace_branches(pts, np.ones(len(pts), bool), centres, radii, z_min=2.0, through=cKDTree(pts))
    assert again.length == whole.length and len(again.slices) == len(whole.slices)


def test_passing_traces_are_told_by_where_they_start():
    """A's branch, 3 m long, passes B's stem 2 m out: B's trace of it starts
    on A's and runs along it. A crossing branch of B that starts elsewhere
    is B's own; a second trace within one tree is not this test's; two
    traces that start on each other are both unsure."""
    x = np.linspace(0.0, 3.0, 13)
    a = np.c_[x, np.zeros(13), np.full(13, 4.0)]
    b_passing = a[8:] + [0.0, 0.02, 0.0]
    b_own = np.c_[np.full(9, 2.0), np.linspace(-1.0, 1.0, 9), np.full(9, 4.0)]  # across A's at right angles
    assert branches.passing_traces([a, b_passing, b_own], [1, 2, 2]).tolist() == [False, True, False]
    assert branches.passing_traces([a, b_passing], [1, 1]).tolist() == [False, False]
    assert branches.passing_traces([a[:7], a[:7]], [1, 2]).tolist() == [True, True]
    assert branches.passing_traces([a], [1]).tolist() == [False]
    with pytest.raises(ValueError, match="2 traces but 1 owners"):
        branches.passing_traces([a, a], [1])


def test_tip_points_run_on_along_the_last_direction_half_a_metre_at_most():
    rng = np.random.default_rng(6)
    d = np.array([0.6, 0.0, 0.8])
    s = rng.uniform(0.0, 3.0, 3000)
    twig = np.outer(s, d) + rng.normal(0, 0.005, (3000, 3))
    aside = 1.2 * d + [0.0, 0.2, 0.0] + rng.normal(0, 0.01, (200, 3))  # a neighbour's leaves beside it
    pts = np.vstack([twig, aside])
    axis = np.outer([0.25, 0.5, 0.75, 1.0], d)
    got = branches.tip_points(pts, axis)
    along = (pts[got] - axis[-1]) @ d
    assert got.max() < len(twig)  # none of the leaves beside it
    assert along.min() >= 0 and along.max() == pytest.approx(0.5, abs=0.02)
    assert branches.tip_points(pts, axis, max_length=0.2).size < got.size
    assert branches.tip_points(pts, axis[:1]).size == 0
    with pytest.raises(ValueError, match="radius"):
        branches.tip_points(pts, axis, radius=0.0)


def _thick_curved_branch(rng, radius=0.08, length=3.0, bend=8.0):
    """A vertical stem 20 cm in radius and one branch ``radius`` thick,
    ``length`` long from the stem's axis (3 m up), leaving at 45 degrees and
    bending upwards on a circle of ``bend`` metres, scanned on its upper
    side only: its ring is a half circle. Returns the points and the stem's
    axis points."""
    t, z = rng.uniform(0, 2 * np.pi, 60000), rng.uniform(0, 7, 60000)
    stem = np.c_[0.2 * np.cos(t), 0.2 * np.sin(t), z]
    s = rng.uniform(0, length, 40000)
    heading = np.radians(45.0) + s / bend
    axis = np.c_[bend * (np.sin(heading) - np.sin(np.radians(45.0))), np.zeros(len(s)),
                 3.0 - bend * (np.cos(heading) - np.cos(np.radians(45.0)))]
    e1 = np.c_[np.sin(heading), np.zeros(len(s)), -np.cos(heading)]  # across the branch, in its plane
    a = rng.uniform(-np.pi / 2, np.pi / 2, len(s))
    ring = radius * (np.cos(a)[:, None] * e1 + np.sin(a)[:, None] * [0.0, 1.0, 0.0])
    branch = axis + ring + rng.normal(0, 0.002, (len(s), 3))
    return np.vstack([stem, branch]), np.c_[np.zeros(13), np.zeros(13), np.arange(0.5, 7.0, 0.5)]


def test_a_thick_branch_is_sliced_to_its_end_though_its_seed_reads_thin():
    """The seed's radius comes from a strip of the ring along its line and
    reads a third of this 8 cm branch's; tracked with caps from it, the
    slices stopped 1.5 to 1.9 m along the 3 m branch, and on three draws
    of four a second strip gave a second trace. Read from its rings, the
    seed has the branch's radius, and one trace reaches its end."""
    for seed in range(4):
        pts, centres = _thick_curved_branch(np.random.default_rng(seed))
        traced = branches.trace_branches(pts, np.ones(len(pts), bool), centres, np.full(13, 0.2), z_min=2.0)
        assert len(traced) == 1
        b = traced[0]
        assert b.seed.on_axis
        assert abs(b.seed.radius - 0.08) < 0.01
        assert b.slices[-1][0].s > 2.75  # the last slice within 25 cm of the tip
        assert abs(b.length - 3.0) < 0.2


def _straight_branch(rng, radius, elevation):
    """A vertical stem 20 cm in radius and one straight branch ``radius``
    thick and 3 m long, leaving its axis 3 m up at ``elevation`` degrees
    above the horizontal, scanned all round. Returns the points and the
    stem's axis points."""
    t, z = rng.uniform(0, 2 * np.pi, 60000), rng.uniform(0, 7, 60000)
    stem = np.c_[0.2 * np.cos(t), 0.2 * np.sin(t), z]
    e = np.radians(elevation)
    d, across = np.array([np.cos(e), 0.0, np.sin(e)]), np.array([np.sin(e), 0.0, -np.cos(e)])
    s, a = rng.uniform(0, 3.0, 40000), rng.uniform(0, 2 * np.pi, 40000)
    branch = ([0.0, 0.0, 3.0] + np.outer(s, d) + radius * (np.outer(np.cos(a), across) + np.outer(np.sin(a), [0, 1.0, 0]))
              + rng.normal(0, 0.002, (len(s), 3)))
    branch = branch[np.hypot(branch[:, 0], branch[:, 1]) > 0.2]  # inside the stem, unseen
    return np.vstack([stem, branch]), np.c_[np.zeros(13), np.zeros(13), np.arange(0.5, 7.0, 0.5)]


@pytest.mark.parametrize("radius, elevation", [(0.06, 45.0), (0.08, 30.0), (0.08, 60.0)])
def test_a_thick_branch_leaves_at_its_own_angle(radius, elevation):
    """A branch thicker than the seeds' 5 cm line tolerance, scanned all
    round: its seeds were strips of its surface, tilted off its axis, and
    it read an included angle 6 to 16 degrees too small with its origin
    0.2 to 0.45 m off (and a second trace from another strip). Read from
    its rings, the angle comes within a degree and the origin within 3 cm."""
    pts, centres = _straight_branch(np.random.default_rng(1), radius, elevation)
    traced = branches.trace_branches(pts, np.ones(len(pts), bool), centres, np.full(13, 0.2), z_min=2.0)
    assert len(traced) == 1
    b = traced[0]
    assert b.seed.on_axis and abs(b.seed.radius - radius) < 0.01
    assert abs(b.included_angle - (90.0 - elevation)) < 1.0
    assert np.linalg.norm(b.origin - [0.0, 0.0, 3.0]) < 0.03
    assert abs(b.length - 3.0) < 0.2


def test_a_thick_seed_read_pointing_down_keeps_its_seed():
    """Rings read along a line pointing down more than a seed may
    (MAX_ZENITH) do not move the seed: on a real pine plot such a line was
    traced 12.6 m down a stem. The same branch pointing up is moved."""
    from scipy.spatial import cKDTree

    for elevation, moved in ((-55.0, False), (30.0, True)):
        pts, centres = _straight_branch(np.random.default_rng(3), 0.08, elevation)
        e = np.radians(elevation)
        d = np.array([np.cos(e), 0.0, np.sin(e)])
        seed = branches.BranchSeed(centre=np.array([0.0, 0.0, 3.0]) + 0.6 * d, direction=d, origin=np.array([0.0, 0.0, 3.0]),
                                  s0=0.6, radius=0.02, n_points=50)
        got = branches._on_its_rings(cKDTree(pts), seed, 0.05, centres, np.full(13, 0.2))
        assert got.on_axis == moved
        if not moved:
            assert got is seed


def test_a_branch_track_is_no_wider_than_its_stem():
    """A track that widens past the stem's radius where the branch leaves
    (times STEM_RADIUS_CAP) runs along a stem, not a branch: it stops."""
    from scipy.spatial import cKDTree

    d = np.array([1.0, 0.0, 1.0]) / np.sqrt(2.0)
    kd = cKDTree(_even_tube(d, 0.035, 2.0, 20000))
    seed = branches.BranchSeed(centre=0.3 * d, direction=d, origin=np.zeros(3), s0=0.3, radius=0.03, n_points=50)
    tracked, _ = branches._track_branch(kd, seed, 0.25, 0.05, stem_radius=0.05)
    assert len(tracked) == 7  # a stem 5 cm in radius: the 3.5 cm branch is followed to its end
    # a stem 2 cm in radius: 1.25 times that is under the branch's 3.5 cm
    assert len(branches._track_branch(kd, seed, 0.25, 0.05, stem_radius=0.02)[0]) < 3


def test_a_thin_branch_keeps_its_seed():
    """A branch within the line tolerance is its seed's line: its seed is
    not read again from rings."""
    pts, centres = _straight_branch(np.random.default_rng(2), 0.02, 45.0)
    traced = branches.trace_branches(pts, np.ones(len(pts), bool), centres, np.full(13, 0.2), z_min=2.0)
    assert len(traced) == 1 and not traced[0].seed.on_axis
    assert abs(traced[0].included_angle - 45.0) < 1.5


def _branch_with_twigs(rng):
    """A branch along x (3 m, 3 cm in radius), three twigs off it, leaves
    round it (5 cm discs 10 to 40 cm out) and a neighbour's twig passing
    9 cm from its axis. Returns the points, the branch's axis and radii,
    and each twig's base, unit direction, length and first point's row."""
    s, a = rng.uniform(0, 3, 20000), rng.uniform(0, 2 * np.pi, 20000)
    parts = [np.c_[s, 0.03 * np.cos(a), 0.03 * np.sin(a)]]
    twigs = []
    n = len(parts[0])
    for x, angle, azimuth, length in ((0.8, 40.0, 90.0, 0.6), (1.5, 60.0, 200.0, 0.5), (2.2, 45.0, 320.0, 0.8)):
        t, az = np.radians(angle), np.radians(azimuth)
        d = np.array([np.cos(t), np.sin(t) * np.cos(az), np.sin(t) * np.sin(az)])
        base = np.array([x, 0.0, 0.0])
        parts.append(base + np.outer(rng.uniform(0.03, length, 300), d))
        twigs.append((base, d, length, n))
        n += 300
    for _ in range(40):  # leaves: flat discs
        c = np.array([rng.uniform(0.2, 2.8), 0, 0]) + rng.uniform(0.13, 0.43) * np.r_[0, np.cos(b := rng.uniform(0, 2 * np.pi)), np.sin(b)]
        e1, e2 = np.linalg.qr(rng.normal(size=(3, 2)))[0].T
        r, th = 0.05 * np.sqrt(rng.uniform(0, 1, 60)), rng.uniform(0, 2 * np.pi, 60)
        parts.append(c + np.outer(r * np.cos(th), e1) + np.outer(r * np.sin(th), e2))
    passing = np.outer(rng.uniform(-0.5, 0.5, 300), [0.5, 1.0, 0.0]) + [1.2, 0.0, 0.09]
    parts.append(passing)
    pts = np.vstack(parts) + rng.normal(0, 0.003, (sum(map(len, parts)), 3))
    axis = np.c_[np.arange(0.0, 3.01, 0.25), np.zeros(13), np.zeros(13)]
    return pts, axis, np.full(13, 0.03), twigs


def test_twig_lines_find_each_twig_and_no_leaf_or_passing_twig():
    rng = np.random.default_rng(3)
    pts, axis, radii, twigs = _branch_with_twigs(rng)
    found = branches.twig_lines(pts, axis, radii, seed=1)
    assert len(found) == 3
    for base, d, length, first in twigs:
        match = [t for t in found if np.degrees(np.arccos(np.clip(t.direction @ d, -1, 1))) < 6.0]
        assert len(match) == 1
        t = match[0]
        rows = np.arange(first, first + 300)
        assert np.isin(rows, t.points).mean() > 0.8  # most of the twig's points,
        assert np.isin(t.points, rows).mean() > 0.9  # and little else
        # the line ends where the twig does, measured from its start by the bark
        assert float((t.start - base) @ d) + t.length == pytest.approx(length, abs=0.05)
    # the same twigs again, on one thread or two
    for threads in (1, 2):
        again = branches.twig_lines(pts, axis, radii, seed=1, threads=threads)
        assert [t.points.tolist() for t in again] == [t.points.tolist() for t in found]
    with pytest.raises(ValueError, match="threads"):
        branches.twig_lines(pts, axis, radii, threads=0)


def test_twig_lines_of_a_bare_branch_are_none_and_bad_input_is_named():
    rng = np.random.default_rng(4)
    pts, axis, radii, _ = _branch_with_twigs(rng)
    assert branches.twig_lines(pts[:20000], axis, radii) == []  # the branch alone
    assert branches.twig_lines(pts, axis[:1], radii[:1]) == []
    with pytest.raises(ValueError, match="13 axis points but 12 radii"):
        branches.twig_lines(pts, axis, radii[:12])
    with pytest.raises(ValueError, match="max_gap"):
        branches.twig_lines(pts, axis, radii, max_gap=0.0)


def test_the_points_twig_lines_draw_from_are_a_ball_query_s_points_per_source():
    from scipy.spatial import cKDTree

    from vdt import _core

    rng = np.random.default_rng(3)
    src, pts = rng.uniform(0, 1, (40, 3)), rng.uniform(0, 1, (3000, 3))
    src[7] = 50.0  # a source with no point in reach
    want = cKDTree(pts).query_ball_point(src, 0.2)
    for threads in (1, 2):
        rows, at = _core.points_within(pts, src, radius=0.2, threads=threads)
        assert len(at) == len(src) + 1 and at[-1] == len(rows) and at[8] == at[7]
        for i, w in enumerate(want):
            assert rows[at[i]:at[i + 1]].tolist() == sorted(w)  # ascending, as the draws take them
    none, none_at = _core.points_within(pts + 100.0, src, radius=0.2)
    assert len(none) == 0 and (none_at == 0).all() and len(none_at) == len(src) + 1
    with pytest.raises(ValueError, match="radius"):
        _core.points_within(pts, src, radius=np.inf)
    with pytest.raises(TypeError, match=r"\(n, 3\)"):
        _core.points_within(pts[:, :2].copy(), src, radius=0.2)


def test_tube_cover_counts_the_filled_steps_and_points_of_each_line():
    from vdt import _core

    rng = np.random.default_rng(4)
    pts = rng.uniform(-0.3, 0.3, (4000, 3))
    sources = rng.uniform(-0.1, 0.1, (5, 3))
    rows, at = _core.points_within(pts, sources, radius=0.4)
    d = rng.normal(size=(60, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    of = rng.integers(0, 5, 60).astype(np.int64)
    tube, span, step = 0.03, 0.35, 0.025
    for threads in (1, 2):
        steps, held = _core.tube_cover(pts, sources, rows, at, d, of, tube=tube, span=span, step=step, threads=threads)
        for m in range(60):  # the same count in numpy
            q = pts[rows[at[of[m]]:at[of[m] + 1]]] - sources[of[m]]
            along = q @ d[m]
            inside = (along >= 0) & (along < span) & (np.einsum("ij,ij->i", q, q) - along**2 <= tube**2)
            assert held[m] == inside.sum()
            assert steps[m] == len(np.unique(np.floor(along[inside] / step)))
    assert steps.max() <= 14 and (steps <= held).all() and held.max() > 0
    with pytest.raises(ValueError, match="offsets"):
        _core.tube_cover(pts, sources, rows, at[:-1], d, of, tube=tube, span=span, step=step)
    with pytest.raises(ValueError, match="source"):
        _core.tube_cover(pts, sources, rows, at, d, of + 5, tube=tube, span=span, step=step)
    with pytest.raises(ValueError, match="tube"):
        _core.tube_cover(pts, sources, rows, at, d, of, tube=0.0, span=span, step=step)
    with pytest.raises(ValueError, match="below 0"):
        _core.tube_cover(pts, sources, rows, at, d, of - 1, tube=tube, span=span, step=step)


def test_twig_lines_find_a_sparsely_scanned_twig_and_follow_it_past_a_leaf_gap():
    """A twig seen from afar: a point every 4 cm (a 2.5 cm step of its line
    in three holds none) and 12 cm of it hidden behind a leaf. The defaults
    take it and follow it to its end; the stricter settings they replaced
    (``min_cover=0.7``, ``max_gap=0.1``) miss it or stop at the gap."""
    rng = np.random.default_rng(5)
    s, a = rng.uniform(0, 3, 20000), rng.uniform(0, 2 * np.pi, 20000)
    branch = np.c_[s, 0.03 * np.cos(a), 0.03 * np.sin(a)]
    d = np.array([1.0, 0.0, 1.0]) / np.sqrt(2)
    u = np.arange(0.03, 0.81, 0.04)
    u = u[(u < 0.45) | (u > 0.54)]  # points at 0.43 and 0.55 m
    twig = np.array([1.5, 0.0, 0.0]) + np.outer(u, d)
    pts = np.vstack([branch, twig]) + rng.normal(0, 0.002, (len(branch) + len(twig), 3))
    axis = np.c_[np.arange(0.0, 3.01, 0.25), np.zeros(13), np.zeros(13)]
    radii = np.full(13, 0.03)
    found = branches.twig_lines(pts, axis, radii, seed=0)
    assert len(found) == 1
    t = found[0]
    assert np.degrees(np.arccos(np.clip(t.direction @ d, -1, 1))) < 6.0
    assert float((t.start - [1.5, 0, 0]) @ d) + t.length == pytest.approx(u[-1], abs=0.03)  # past the gap
    assert set(t.points.tolist()) <= set(range(len(branch), len(pts)))  # the twig's points only
    strict = branches.twig_lines(pts, axis, radii, seed=0, min_cover=0.7, max_gap=0.1)
    assert not strict or max(float((x.start - [1.5, 0, 0]) @ d) + x.length for x in strict) < 0.5


def _branch_with_a_thin_end(rng):
    """A branch 6 cm thick ringed to 1 m, its thin end tapering on to 1 cm
    at 1.8 m, and a twig leaving that at 1.4 m, 45 degrees out; the axis and
    radii as far as rings were found (to 1 m). The twig's rows are last."""
    s, a = rng.uniform(0, 1.0, 8000), rng.uniform(0, 2 * np.pi, 8000)
    branch = np.c_[s, 0.03 * np.cos(a), 0.03 * np.sin(a)]
    x, a = rng.uniform(1.0, 1.8, 800), rng.uniform(0, 2 * np.pi, 800)
    r = 0.03 - 0.025 * (x - 1.0) / 0.8
    thin = np.c_[x, r * np.cos(a), r * np.sin(a)]
    d = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    twig = np.array([1.4, 0.0, 0.0]) + np.outer(rng.uniform(0.02, 0.5, 200), d)
    pts = np.vstack([branch, thin, twig])
    pts += rng.normal(0, 0.002, pts.shape)
    return pts, np.c_[np.arange(0.0, 1.01, 0.25), np.zeros(5), np.zeros(5)], np.full(5, 0.03), d


def test_with_thin_end_carries_the_axis_to_where_the_points_end_and_tapers_it():
    pts, axis, radii, _ = _branch_with_a_thin_end(np.random.default_rng(6))
    reach = branches.thin_end(pts, axis)
    assert reach == pytest.approx(0.8, abs=0.05)  # the thin end runs on to 1.8 m
    a, r = branches.with_thin_end(pts, axis, radii)
    assert np.array_equal(a[:5], axis) and np.array_equal(r[:5], radii)  # the rings' part as it was
    assert np.allclose(np.diff(a[4:, 0]), 0.1) and np.allclose(a[5:, 1:], 0.0)  # on along the last direction
    assert 1.0 + reach - 0.1 < a[-1, 0] <= 1.0 + reach
    assert np.all(np.diff(r[4:]) < 0) and r[-1] == pytest.approx(0.005)
    # another tree's branch across the line 0.5 m past the last ring: the
    # centres stop short of it by the clearance
    across = np.c_[np.full(11, 1.5), np.linspace(-0.5, 0.5, 11), np.zeros(11)]
    a, _ = branches.with_thin_end(pts, axis, radii, avoid=across, clearance=0.25)
    assert len(a) > 5 and a[-1, 0] == pytest.approx(1.2)
    # a bare end: nothing past the last ring, nothing added
    bare = pts[pts[:, 0] < 1.0]
    a, r = branches.with_thin_end(bare, axis, radii)
    assert np.array_equal(a, axis) and np.array_equal(r, radii)
    with pytest.raises(ValueError, match="5 axis points but 4 radii"):
        branches.with_thin_end(pts, axis, radii[:4])


def test_twig_lines_over_the_thin_end_find_the_twig_past_the_last_ring():
    pts, axis, radii, d = _branch_with_a_thin_end(np.random.default_rng(6))
    assert branches.twig_lines(pts, axis, radii, seed=0) == []  # past the rings' axis: not looked for
    found = branches.twig_lines(pts, *branches.with_thin_end(pts, axis, radii), seed=0)
    assert len(found) == 1
    t = found[0]
    assert np.degrees(np.arccos(np.clip(t.direction @ d, -1, 1))) < 6.0
    twig_rows = np.arange(len(pts) - 200, len(pts))
    assert np.isin(t.points, twig_rows).mean() > 0.9 and np.isin(twig_rows, t.points).mean() > 0.7
    assert float((t.start - [1.4, 0, 0]) @ d) + t.length == pytest.approx(0.5, abs=0.05)


def test_twigs_over_the_thin_end_keep_clear_of_another_trees_stem():
    from scipy.spatial import cKDTree
    from vdt import crowns

    pts, axis, radii, _ = _branch_with_a_thin_end(np.random.default_rng(6))
    kd = cKDTree(pts)

    def twigs(stems, **kw):
        return crowns.branch_twigs(kd, [{"tree_id": 1}], [axis], [radii], np.array([False]), 0,
                                   over_thin_end=True, stems=stems, **kw)[0]

    def stem(x, y):  # a vertical stem's sections: arc length, centre, radius
        return [(z + 1.0, np.array([x, y, z]), 0.05) for z in np.linspace(-1.0, 1.0, 5)]

    far = {1: stem(-1.0, 0.0), 2: stem(5.0, 5.0)}
    assert len(twigs(far)) == 1  # the twig past the last ring (its tip at about 1.75, 0.35)
    near = {1: stem(-1.0, 0.0), 2: stem(1.9, 0.6)}  # another tree's stem 0.3 m off its tip
    assert twigs(near) == []
    assert len(twigs(near, stem_clearance=0.2)) == 1
    assert len(twigs({1: near[1]})) == 1  # its own stem does not count
    assert len(twigs(None)) == 1  # no stems given: no test
    # followed as far as 1.5 m, the twig leaves the followed part: no test
    longer = np.c_[np.arange(0.0, 1.51, 0.25), np.zeros(7), np.zeros(7)]
    radii = np.r_[np.full(5, 0.03), 0.02, 0.015]
    kept = crowns.branch_twigs(kd, [{"tree_id": 1}], [longer], [radii], np.array([False]), 0,
                               over_thin_end=True, stems=near)[0]
    assert len(kept) == 1


def test_branches_docstring_examples_run() -> None:
    import doctest

    failed, tried = doctest.testmod(branches, raise_on_error=False, verbose=False)
    assert tried >= 1 and failed == 0


def test_a_branch_track_is_held_to_its_line_past_a_leaf_clump_beside_its_hidden_part():
    """A 2.2 m branch, 4 cm thick, hidden by leaves 1.25 to 1.5 m out, where
    a clump of its leaves hangs 8.5 cm to its side: let to turn (``max_offset``
    unbounded, as the crowns' pass is) the track takes the clump and stops
    there; held to its line it passes over that slab and reads the whole
    length."""
    rng = np.random.default_rng(0)
    t, z = rng.uniform(0, 2 * np.pi, 40000), rng.uniform(0, 6, 40000)
    stem = np.c_[0.15 * np.cos(t), 0.15 * np.sin(t), z]
    d = np.array([1.0, 0.0, 1.0]) / np.sqrt(2)
    a, s = rng.uniform(0, 2 * np.pi, 12000), rng.uniform(0, 2.2, 12000)
    keep = (s < 1.25) | (s > 1.5)
    a, s = a[keep], s[keep]
    branch = np.outer(s, d) + 0.02 * np.c_[np.cos(a) * d[2], np.sin(a), -np.cos(a) * d[0]] + [0, 0, 3]
    clump = rng.normal(0, 0.012, (150, 3)) + [0, 0, 3] + 1.31 * d + [0, 0.085, 0]
    pts = np.vstack([stem, branch, clump])
    in_clump = np.r_[np.zeros(len(stem) + len(branch), bool), np.ones(len(clump), bool)]
    centres = np.c_[np.zeros(11), np.zeros(11), np.arange(0.5, 6, 0.5)]
    args = (pts, np.ones(len(pts), bool), centres, np.full(11, 0.15))
    (held,) = branches.trace_branches(*args, z_min=2.0)
    (turned,) = branches.trace_branches(*args, z_min=2.0, max_offset=np.inf)
    assert held.length == pytest.approx(2.2, abs=0.1)
    assert not any(in_clump[sl.index[pc]].any() for sl, pc in held.slices)
    assert np.abs(held.axis[:, 1]).max() < 0.01  # on the branch's line throughout
    assert any(in_clump[sl.index[pc]].any() for sl, pc in turned.slices)
    assert turned.length < 1.6
