"""Slicing stage: stem axis, slices perpendicular to it and their
components, checked against the simulator's true axes and sections.

Scans are coarse (4 and 6 mrad) and stems meshed coarsely (96 vertices around):
the axis and a tape at 1 cm tolerance need neither the fine bark mesh nor
dense points, and the whole module runs in a few seconds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import vdt
from vdt.slicing import Slice, StemAxis, components, cut_slices, stem_axis, stem_component, stem_ring
from _shapes import angle_deg, tube
from vdt.synthetic import Mesh, Scene, Stem, Tree, plot
from vdt.synthetic.scene import Ground
from vdt.synthetic.trees import BRANCH, STEM, MeshResolution

COARSE = MeshResolution(stem_around=96, stem_step=0.03, stem_around_upper=48)

_cache: dict[str, tuple] = {}


def _wood(scene, pts, classes=(STEM,)):
    m = (pts["tree_id"] == 0) & np.isin(pts["classification"], classes)
    xyz = pts.xyz[m]
    return xyz, xyz[:, 2] - scene.ground.height(xyz[:, 0], xyz[:, 1]), np.flatnonzero(m)


def _top(scan, cap: float = 5.0) -> float:
    """Highest axis level to fit: the crown base (NaN for a bare stem), at most ``cap`` m."""
    return float(np.nanmin([scan.truth.trees["crown_base_height"][0], cap]))


def _rubber():
    """One 5-year rubber tree on its (sloping, bumpy) plot."""
    if "rubber" not in _cache:
        scene = plot("rubber-5y", seed=0, n_trees=1, resolution=COARSE)
        # 4 mrad: at 6 the crown's stem gets one or two scan lines per slab
        scan = scene.scan(resolution=4e-3)
        _cache["rubber"] = (scene, scan)
    return _cache["rubber"]


def _leaning():
    """A bare stem leaning 20 degrees and swept 10 cm, on flat ground."""
    if "leaning" not in _cache:
        stem = Stem(0.0, 0.0, 0.0, length=8.0, radius=0.1, lean_deg=20.0, lean_azimuth_deg=30.0,
                    sweep=0.1, sweep_azimuth_deg=120.0)
        tree = Tree(0, stem, leaf_density=0.0, resolution=COARSE)
        scene = Scene([tree], Ground(), Mesh.empty(), (-6.0, -6.0, 6.0, 6.0), COARSE)
        _cache["leaning"] = (scene, scene.scan(resolution=6e-3))
    return _cache["leaning"]


# -- axis -------------------------------------------------------------------


@pytest.mark.parametrize("case", ["rubber", "leaning"])
def test_axis_passes_within_a_centimetre_of_the_true_axis(case: str) -> None:
    scene, scan = _rubber() if case == "rubber" else _leaning()
    xyz, h, _ = _wood(scene, scan.points)
    top = _top(scan)
    axis = stem_axis(xyz, h, max_height=top)
    assert isinstance(axis, StemAxis)
    stem = scene.trees[0].stem
    for s in (1.3, 3.0):
        assert np.linalg.norm(axis.point(s)[0] - stem.point_at(s)[0]) < 0.01, s
    # the base is the stem's ground point, and s is arc length from it
    assert np.linalg.norm(axis.point(0.0)[0] - stem.point_at(0.0)[0]) < 0.02
    assert axis.length > top - 0.25  # levels every 0.25 m up to the top


def test_tangent_follows_a_leaning_stem_within_two_degrees() -> None:
    scene, scan = _leaning()
    assert scan.truth.trees["tilt"][0] > 5.0
    xyz, h, _ = _wood(scene, scan.points)
    axis = stem_axis(xyz, h, max_height=5.0)
    stem = scene.trees[0].stem
    for s in (0.5, 1.3, 3.0, 4.5):
        assert angle_deg(axis.tangent(s)[0], stem.axis.tangent(s)[0]) < 2.0, s
    # arc length exceeds height on a leaning stem: about 1 / cos(20 deg)
    assert axis.height(3.0)[0] == pytest.approx(3.0 * math.cos(math.radians(20.0)), abs=0.05)


# -- slices -----------------------------------------------------------------


def test_slices_every_half_metre_up_to_the_crown_base_and_one_at_dbh() -> None:
    scene, scan = _rubber()
    xyz, h, _ = _wood(scene, scan.points)
    cbh = float(scan.truth.trees["crown_base_height"][0])
    axis = stem_axis(xyz, h, max_height=cbh)
    slices = cut_slices(xyz, h, axis, stop=cbh)
    assert all(isinstance(sl, Slice) for sl in slices)
    regular = [sl.s for sl in slices if not sl.is_dbh]
    np.testing.assert_allclose(regular, np.arange(0.5, cbh + 1e-9, 0.5))
    dbh = [sl for sl in slices if sl.is_dbh]
    assert len(dbh) == 1 and dbh[0].s == 1.3
    assert [sl.s for sl in slices] == sorted(sl.s for sl in slices)
    for sl in slices:
        assert len(sl.index) == len(sl.xy) > 50
        # the points lie in the slab, and xy is their offset in the slab's plane
        d = xyz[sl.index] - sl.centre
        assert np.abs(d @ sl.tangent).max() <= 0.025 + 1e-12
        np.testing.assert_allclose(np.hypot(*sl.xy.T) ** 2 + (d @ sl.tangent) ** 2, (d * d).sum(1), atol=1e-12)


@pytest.mark.parametrize("case", ["rubber", "leaning"])
def test_dbh_slice_girth_is_within_a_centimetre_of_the_truth(case: str) -> None:
    scene, scan = _rubber() if case == "rubber" else _leaning()
    xyz, h, _ = _wood(scene, scan.points)
    axis = stem_axis(xyz, h, max_height=_top(scan))
    (sl,) = [s for s in cut_slices(xyz, h, axis, stop=2.0) if s.is_dbh]
    m = vdt.measure_slice(sl.xy, method="limit", fill_gaps=True)
    assert abs(m.girth_diameter - float(scan.truth.trees["dbh"][0])) < 0.01


def _second_harmonic(xy: np.ndarray) -> float:
    """Amplitude (m) of the cos 2θ, sin 2θ terms of the radius about the fitted
    centre: half the difference of an ellipse's axes, ~0 for a circle."""
    c = np.asarray(vdt.fit_circle(xy, method="lm").centre)
    d = xy - c
    th, r = np.arctan2(d[:, 1], d[:, 0]), np.hypot(d[:, 0], d[:, 1])
    A = np.c_[np.ones_like(th), np.cos(2 * th), np.sin(2 * th)]
    coef = np.linalg.lstsq(A, r, rcond=None)[0]
    return float(np.hypot(coef[1], coef[2]))


def test_leaning_stem_slice_is_a_circle_where_a_horizontal_cut_is_an_ellipse() -> None:
    scene, scan = _leaning()
    xyz, h, _ = _wood(scene, scan.points)
    axis = stem_axis(xyz, h, max_height=5.0)
    (sl,) = [s for s in cut_slices(xyz, h, axis, stop=2.0) if s.is_dbh]
    horizontal = np.abs(xyz[:, 2] - sl.centre[2]) < 0.025
    # a 20 degree lean stretches a horizontal cut by 1/cos 20: (a - b)/2 ~ 3 mm on a 10 cm radius
    assert _second_harmonic(xyz[horizontal, :2]) > 2.5e-3
    assert _second_harmonic(sl.xy) < 1.0e-3
    assert float(vdt.fit_circle(sl.xy).radius) == pytest.approx(float(scan.truth.trees["dbh"][0]) / 2, abs=3e-3)


# -- components ---------------------------------------------------------------


def _above_first_branch(offset: float) -> tuple[Slice, np.ndarray, float, Tree]:
    """The rubber tree's wood slice ``offset`` m above its first branch's
    insertion: the slice, its points' true classes, its arc length, the tree."""
    scene, scan = _rubber()
    pts = scan.points
    xyz, h, rows = _wood(scene, pts, classes=(STEM, BRANCH))
    tree = scene.trees[0]
    first = min(b.position for b in tree.branches)
    axis = stem_axis(xyz, h, max_height=first + 0.75)
    s_cut = first + offset
    (sl,) = [s for s in cut_slices(xyz, h, axis, start=s_cut, stop=s_cut, dbh_height=1.3) if s.s == s_cut]
    return sl, pts["classification"][rows[sl.index]], s_cut, tree


def test_components_of_a_slice_through_a_whorl_put_the_stem_first() -> None:
    # 25 cm above the insertion the branch is cut clear of the stem (closer, it touches it)
    sl, labels, _, _ = _above_first_branch(0.25)
    assert (labels == BRANCH).sum() > 50  # the slab does cut branches
    comps = components(sl.xy)
    assert len(comps) >= 2
    assert [len(c) for c in comps] == sorted((len(c) for c in comps), reverse=True)
    stem_pts = labels[comps[0]] == STEM
    assert stem_pts.mean() > 0.95
    assert stem_pts.sum() > 0.9 * (labels == STEM).sum()
    assert (labels[comps[1]] == BRANCH).mean() > 0.95
    # no point in two components, all indices valid
    allidx = np.concatenate(comps)
    assert len(np.unique(allidx)) == len(allidx) and allidx.max() < len(sl.xy)


def test_stem_ring_leaves_out_the_branch_base_joined_to_the_stem() -> None:
    """10 cm above a branch's insertion its base is one component with the
    stem's ring: measured whole it reads three times the stem's true area;
    its ring alone reads within 10 %, and keeps every stem point."""
    sl, labels, s_cut, tree = _above_first_branch(0.1)
    piece = stem_component(sl.xy, components(sl.xy), 0.05)
    assert (labels[piece] == BRANCH).sum() > 50  # the branch's base is in the stem's piece
    ring = piece[stem_ring(sl.xy[piece])]
    assert (labels[ring] == STEM).sum() == (labels[piece] == STEM).sum()
    assert (labels[ring] == BRANCH).mean() < 0.05
    true = tree.stem.outline_at(s_cut).area
    assert vdt.measure_slice(sl.xy[piece], fill_gaps=True).area > 2 * true
    assert vdt.measure_slice(sl.xy[ring], fill_gaps=True).area == pytest.approx(true, rel=0.1)


def test_stem_ring_keeps_a_round_piece_and_what_it_cannot_judge() -> None:
    rng = np.random.default_rng(1)
    t = rng.uniform(0, 2 * np.pi, 300)
    ring = np.c_[0.1 * np.cos(t), 0.1 * np.sin(t)] + rng.normal(0, 0.004, (300, 2))  # 4 mm noise
    assert len(stem_ring(ring)) == 300
    # a noisy scan's ring (points 2 cm off it): its outer noise is stem, not branch
    noisy = np.c_[0.1 * np.cos(t), 0.1 * np.sin(t)] + rng.normal(0, 0.02, (300, 2))
    assert len(stem_ring(noisy)) >= 297
    assert list(stem_ring(ring[:7])) == list(range(7))  # too few points for a ring
    line = np.c_[np.linspace(0, 0.2, 20), np.zeros(20)]
    assert list(stem_ring(line)) == list(range(20))  # nothing to tell ring from branch by


def test_components_default_eps_and_simple_clusters() -> None:
    rng = np.random.default_rng(0)
    t = rng.uniform(0, 2 * np.pi, 400)
    stem = np.c_[0.1 * np.cos(t), 0.1 * np.sin(t)]
    t2 = rng.uniform(0, 2 * np.pi, 60)
    branch = np.c_[0.3 + 0.02 * np.cos(t2), 0.02 * np.sin(t2)]
    noise = np.array([[1.0, 1.0], [-1.0, 1.0]])
    xy = np.concatenate([branch, stem, noise])
    comps = components(xy)
    assert len(comps) == 2
    np.testing.assert_array_equal(comps[0], np.arange(60, 460))
    np.testing.assert_array_equal(comps[1], np.arange(60))
    assert components(np.zeros((0, 2))) == []


@pytest.mark.parametrize("n_ring", [3, 40, 400, 3000])
def test_components_are_scikit_learns_dbscan(n_ring: int) -> None:
    # the core's DBSCAN against the reference implementation, with the
    # default eps defined through scipy's k nearest neighbours: the same
    # partition on noisy rings, a branch, leaf clumps and strays, dense or sparse
    from scipy.spatial import cKDTree
    from sklearn.cluster import DBSCAN

    rng = np.random.default_rng(n_ring)
    t = rng.uniform(0, 2 * np.pi, n_ring)
    parts = [np.c_[0.12 * np.cos(t), 0.12 * np.sin(t)] + rng.normal(0, 0.003, (n_ring, 2)),
             np.c_[0.3, 0.05] + rng.normal(0, 0.01, (n_ring // 5 + 2, 2)),
             rng.uniform(-0.6, 0.6, (n_ring // 10 + 3, 2))]
    xy = np.concatenate(parts)[rng.permutation(sum(len(p) for p in parts))]
    k = min(5, len(xy))
    eps = max(3.0 * float(np.median(cKDTree(xy).query(xy, k=k)[0][:, -1])), 0.015)
    for e in (None, 0.01, 0.05):
        labels = DBSCAN(eps=eps if e is None else e, min_samples=5).fit_predict(xy)
        want = sorted(tuple(np.flatnonzero(labels == c)) for c in set(labels.tolist()) if c >= 0)
        got = sorted(tuple(g) for g in components(xy, eps=e))
        assert got == want
    assert vdt._core.components(xy)[1] == eps


# -- bad inputs -----------------------------------------------------------------


def test_bad_inputs_raise_clear_value_errors() -> None:
    xyz = np.c_[np.zeros(50), np.zeros(50), np.linspace(0, 3, 50)]
    h = xyz[:, 2].copy()
    with pytest.raises(ValueError, match="no points"):
        stem_axis(np.zeros((0, 3)), np.zeros(0))
    with pytest.raises(ValueError, match="50 points but height has 49"):
        stem_axis(xyz, h[:-1])
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        stem_axis(xyz[:, :2], h)
    bad = xyz.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        stem_axis(bad, h)
    with pytest.raises(ValueError, match="finite"):
        stem_axis(xyz, np.where(np.arange(50) == 7, np.nan, h))
    with pytest.raises(ValueError, match="step must be a positive"):
        stem_axis(xyz, h, step=0.0)
    with pytest.raises(ValueError, match=r"only 0 of the height levels every 0.25 m from 0 to 0.24 m hold 10 or more "
                                         r"points .*an axis needs two"):
        stem_axis(xyz[:5], h[:5])
    scene, scan = _leaning()
    wx, wh, _ = _wood(scene, scan.points)
    axis = stem_axis(wx, wh, max_height=3.0)
    with pytest.raises(ValueError, match="points but height"):
        cut_slices(wx, wh[:-1], axis)
    with pytest.raises(ValueError, match="thickness must be a positive"):
        cut_slices(wx, wh, axis, thickness=-0.05)
    with pytest.raises(ValueError, match=r"shape \(k, 2\)"):
        components(np.zeros((10, 3)))
    with pytest.raises(ValueError, match="finite"):
        components(np.array([[0.0, np.nan], [0.0, 0.0]]))


def test_track_follows_a_leaning_tube_to_its_end() -> None:
    from vdt.slicing import track

    rng = np.random.default_rng(0)
    d = np.array([math.sin(math.radians(30)), 0.0, math.cos(math.radians(30))])
    pts = tube([0.0, 0.0, 0.0], d, 0.05, 3.0, 30000, rng)
    # started a little off the axis and 10 degrees off its direction
    start = np.array([0.01, 0.0, 0.0])
    d0 = np.array([math.sin(math.radians(20)), 0.0, math.cos(math.radians(20))])
    out = track(pts, start, d0, 0.05, step=0.25, thickness=0.05)
    # every 0.25 m to the end: the last slab, at 2.75 or at 3.0 (half off the end)
    assert [round(sl.s, 2) for sl, _ in out[:11]] == [round(0.25 * k, 2) for k in range(1, 12)]
    assert len(out) in (11, 12)
    for sl, piece in out:
        c2, r = vdt.slicing.centre_radius(sl.xy[piece])
        centre = sl.centre + c2[0] * sl.u + c2[1] * sl.v
        off = np.linalg.norm(np.cross(centre, d))  # distance from the true axis
        assert off < 0.01 and r == pytest.approx(0.05, abs=0.005)
    assert angle_deg(out[-1][0].tangent, d) < 3.0
    # a KD-tree built once gives the same slices
    from scipy.spatial import cKDTree

    again = track(cKDTree(pts), start, d0, 0.05, step=0.25, thickness=0.05)
    assert [(sl.s, sl.index.tolist(), piece.tolist()) for sl, piece in again] == \
        [(sl.s, sl.index.tolist(), piece.tolist()) for sl, piece in out]


def test_track_stops_where_the_piece_gets_wider_than_max_radius() -> None:
    """A thin branch ends against something thicker on its line (another
    branch, a leaf clump): the growth test lets the track run on into it,
    a cap on the radius stops it at the branch's end."""
    from vdt.slicing import track

    rng = np.random.default_rng(7)
    d = np.array([1.0, 0.0, 0.0])
    thin = tube([0.0, 0.0, 0.0], d, 0.03, 2.0, 20000, rng)
    thick = tube([2.0, 0.0, 0.0], d, 0.08, 1.5, 30000, rng)
    pts = np.vstack([thin, thick])
    on = track(pts, [0.0, 0.0, 0.0], d, 0.03, step=0.25, thickness=0.05, max_growth=3.0)
    capped = track(pts, [0.0, 0.0, 0.0], d, 0.03, step=0.25, thickness=0.05, max_growth=3.0, max_radius=0.055)
    assert max(sl.s for sl, _ in on) > 3.0  # ran on through the thick part
    assert max(sl.s for sl, _ in capped) == pytest.approx(2.0, abs=0.01)


def test_track_cuts_a_sparse_stem_thicker_and_places_the_slab_where_its_points_are() -> None:
    """An upper stem seen through gaps in the leaves: 2 m of a 10 cm stem
    at 120 points a metre, six per 5 cm slab. At 5 cm the track dies
    at once; cut up to 20 cm thick where thin slabs hold no ring, it
    follows the stem to within a slice of its end, and no slab stands
    past its points."""
    from vdt.slicing import track

    rng = np.random.default_rng(11)
    top = 2.0
    pts = tube([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.05, top, 240, rng)
    thin = track(pts, [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.05, step=0.25, thickness=0.05, max_misses=0)
    thick = track(pts, [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.05, step=0.25, thickness=0.05, max_misses=0,
                  max_thickness=0.2)
    assert len(thin) < 3
    assert len(thick) >= 6 and top - 0.3 <= max(sl.s for sl, _ in thick) <= top
    for sl, piece in thick:
        assert sl.thickness in (0.05, 0.1, 0.2)
        assert vdt.slicing.centre_radius(sl.xy[piece])[1] == pytest.approx(0.05, abs=0.01)
        # the slab's centre is its piece's points' mean height
        z = pts[sl.index[piece], 2]
        assert sl.centre[2] == pytest.approx(z.mean(), abs=1e-9) or sl.thickness == 0.05


def test_track_skips_a_fragment_narrower_than_max_shrink_allows() -> None:
    """Where the scan kept only a twig's worth of a 20 cm stem's ring (a
    tight clump of points by its side), the track takes it for the stem
    and shrinks onto it, and then cannot take the whole ring again; a
    fragment narrower than half the stem is a miss instead."""
    from vdt.slicing import track

    rng = np.random.default_rng(12)
    stem = tube([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.1, 4.0, 40000, rng)
    gap = (stem[:, 2] > 1.9) & (stem[:, 2] < 2.1)
    clump = np.c_[rng.normal(0.09, 0.004, 40), rng.normal(0.0, 0.004, 40), rng.uniform(1.9, 2.1, 40)]
    pts = np.vstack([stem[~gap], clump])
    plain = track(pts, [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.1, step=0.5, thickness=0.05)
    strict = track(pts, [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.1, step=0.5, thickness=0.05, max_shrink=2.0)
    assert max(sl.s for sl, _ in plain) == pytest.approx(2.0)  # onto the clump, and no further
    assert [round(sl.s, 2) for sl, _ in strict] == [0.5, 1.0, 1.5, 2.5, 3.0, 3.5, 4.0]
    assert all(vdt.slicing.centre_radius(sl.xy[pc])[1] == pytest.approx(0.1, abs=0.01) for sl, pc in strict)


def test_track_passes_over_a_leaf_clump_beside_a_branch_that_jumps_more_than_max_offset() -> None:
    """A 3 cm branch along x, hidden by leaves from 1.15 to 1.4 m, where a
    clump of its leaves hangs 12 cm to its side: the plain track takes the
    clump, turns off the branch and stops; one held to 2 radii + 3 cm of
    its line counts that slab a miss and follows the branch to its end."""
    from vdt.slicing import track

    rng = np.random.default_rng(21)
    d = np.array([1.0, 0.0, 0.0])
    branch = tube([0.0, 0.0, 0.0], d, 0.015, 2.5, 25000, rng)
    branch = branch[(branch[:, 0] < 1.15) | (branch[:, 0] > 1.4)]
    clump = rng.normal([1.25, 0.085, 0.0], 0.015, (150, 3))
    pts = np.vstack([branch, clump])
    is_clump = np.r_[np.zeros(len(branch), bool), np.ones(len(clump), bool)]

    plain = track(pts, [0.0, 0.0, 0.0], d, 0.015, step=0.25, thickness=0.05, max_growth=3.0, max_misses=3)
    held = track(pts, [0.0, 0.0, 0.0], d, 0.015, step=0.25, thickness=0.05, max_growth=3.0, max_misses=3,
                 max_offset=2.0)
    assert any(is_clump[sl.index[pc]].any() for sl, pc in plain)
    assert max(sl.s for sl, _ in plain) < 2.0
    assert not any(is_clump[sl.index[pc]].any() for sl, pc in held)
    assert max(sl.s for sl, _ in held) == pytest.approx(2.5, abs=0.01)
    assert 1.25 not in [round(sl.s, 2) for sl, _ in held]  # the clump's slab, a miss
    for sl, pc in held:
        assert abs(sl.point(vdt.slicing.centre_radius(sl.xy[pc])[0])[1]) < 0.01  # on the branch's axis


def test_track_stops_where_a_stem_would_thicken_upwards_more_than_max_widening() -> None:
    """A 10 cm stem to 2.25 m whose line then runs into something widening by
    a sixth every half metre (a neighbour's crown round its thin top): each
    step is within the growth test, but a stem tapers, and no piece more
    than a fifth wider than the narrowest of the last three is taken."""
    from vdt.slicing import track

    rng = np.random.default_rng(13)
    t, z = rng.uniform(0, 2 * np.pi, 60000), rng.uniform(0, 4.0, 60000)
    r = np.where(z < 2.25, 0.05, 0.05 * 1.16 ** (np.floor((z - 2.25) / 0.5) + 1))
    pts = np.c_[r * np.cos(t), r * np.sin(t), z]
    plain = track(pts, [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.05, step=0.5, thickness=0.05)
    tapering = track(pts, [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.05, step=0.5, thickness=0.05, max_widening=1.2)
    assert max(sl.s for sl, _ in plain) >= 3.5  # on through the widening
    # 2.0 is the last slab at 10 cm; at 2.5 the piece is 16 % wider (taken),
    # at 3.0 35 % (not), and so on
    assert max(sl.s for sl, _ in tapering) == pytest.approx(2.5)


def test_top_line_steers_past_a_last_fragment_to_the_stems_top() -> None:
    """A stem leaning 10 degrees, 6 cm thick, to its top at 6 m along its
    axis, measured every 0.5 m to 4 m, where the last piece was a fragment
    whose centre lies 25 cm beside it (a twig's). The chord of the last
    three centres is then 14 degrees off the stem, and a track along it
    from there cuts beside the stem; along the line of the upper sections
    the stem is followed to its top."""
    from vdt.slicing import top_line, track

    rng = np.random.default_rng(21)
    lean = np.array([math.sin(math.radians(10.0)), 0.0, math.cos(math.radians(10.0))])
    pts = tube([0.0, 0.0, 0.0], lean, 0.06, 6.0, 30000, rng)
    s = np.arange(0.5, 4.01, 0.5)
    centres = np.outer(s, lean)
    centres[-1] += [0.0, 0.25, 0.0]
    radii = np.full(len(s), 0.06)
    start, d, r = top_line(centres, radii)
    assert angle_deg(d, lean) < 5.0
    assert angle_deg(centres[-1] - centres[-3], lean) > 13.0
    assert r == pytest.approx(0.06)
    along = track(pts, start, d, r, step=0.5, thickness=0.05, s0=4.0, max_misses=4)
    assert max(sl.s for sl, _ in along) >= 5.5
    chord = track(pts, centres[-1], centres[-1] - centres[-3], r, step=0.5, thickness=0.05, s0=4.0, max_misses=4)
    assert max([sl.s for sl, _ in chord], default=4.0) <= 4.5


def test_top_line_says_what_it_needs() -> None:
    from vdt.slicing import top_line

    with pytest.raises(ValueError, match="two centres or more"):
        top_line([[0.0, 0.0, 1.0]], [0.1])
    with pytest.raises(ValueError, match="a radius for each"):
        top_line([[0.0, 0.0, 1.0], [0.0, 0.0, 2.0]], [0.1])
    with pytest.raises(ValueError, match="length"):
        top_line([[0.0, 0.0, 1.0], [0.0, 0.0, 2.0]], [0.1, 0.1], length=0.0)
    # a line pointing down is turned up: a stem's top is above it
    _, d, _ = top_line([[0.0, 0.0, 2.0], [0.0, 0.0, 1.0]], [0.1, 0.1])
    assert d[2] == pytest.approx(1.0)

def test_slicing_docstring_examples_run() -> None:
    import doctest

    import vdt.slicing

    failed, tried = doctest.testmod(vdt.slicing, raise_on_error=False, verbose=False)
    assert tried >= 1 and failed == 0
