"""Amelioration (gap filling by a fitted ellipse) against known answers."""

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

import vdt
from vdt.amelioration import (
    FILL_MAX_SCATTER,
    IDEAL_MIN_COVERAGE,
    Completeness,
    Ellipse,
    FilledSlice,
    completeness,
    fill_gaps,
    fit_ellipse,
)
from vdt.synthetic import circle, ellipse

DEG = math.pi / 180


# --- exact point-to-ellipse distance -----------------------------------------------


def _brute_distance(e: Ellipse, p: np.ndarray, n: int = 200_000) -> float:
    """Dense sampling of the curve, then the best sample's neighbourhood
    refined by a bounded scalar search: independent of the root finding."""
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    d = np.hypot(*(e.sample(t) - p).T)
    k = int(np.argmin(d))
    step = 2 * np.pi / n
    r = minimize_scalar(lambda s: float(np.hypot(*(e.sample([s])[0] - p))),
                        bounds=(t[k] - 1.5 * step, t[k] + 1.5 * step), method="bounded",
                        options={"xatol": 1e-14})
    return min(float(r.fun), float(d[k]))


def _test_points(e: Ellipse) -> np.ndarray:
    rng = np.random.default_rng(7)
    c, s = math.cos(e.angle), math.sin(e.angle)

    def world(u, v):
        u, v = np.asarray(u, float), np.asarray(v, float)
        return np.c_[e.centre[0] + c * u - s * v, e.centre[1] + s * u + c * v]

    a, b = e.a, e.b
    local = [
        (0, 0), (1e-12, 0), (0, 1e-12), (1e-300, 1e-300), (1e-80, 1e-80), (0.2 * a, 1e-80),               # the centre and next to it
        (0.3 * a, 0), (0.9 * a, 0), (1.5 * a, 0), (a, 0),                 # on the major axis, in and out
        (0.3 * a, 1e-9), (0.5 * a, -1e-13), ((a * a - b * b) / a, 1e-6),  # near it, around the evolute's cusp
        (0, 0.5 * b), (0, 2 * b), (1e-9, 0.99 * b), (-1e-9, -b),          # on and near the minor axis
        (a * math.cos(0.7), b * math.sin(0.7)),                            # on the curve
        (1.0001 * a * math.cos(2.0), 1.0001 * b * math.sin(2.0)),          # just outside
        (0.999 * a * math.cos(-1.0), 0.999 * b * math.sin(-1.0)),          # just inside
        (5 * a, 3 * b),                                                     # far away
    ]
    u, v = np.array(local).T
    rnd = rng.uniform(-1.6, 1.6, (25, 2)) * [a, b]
    return np.r_[world(u, v), world(*rnd.T)]


@pytest.mark.parametrize("e", [
    Ellipse((0.3, -1.2), 0.2, 0.1, 0.4),
    Ellipse((0.0, 0.0), 0.15, 0.15, 0.0),          # a circle
    Ellipse((-2.0, 5.0), 0.3, 0.02, -1.2),         # very flat
], ids=["ellipse", "circle", "flat"])
def test_point_distance_is_exact_against_brute_force(e):
    pts = _test_points(e)
    d = e.point_distance(pts)
    brute = np.array([_brute_distance(e, p) for p in pts])
    assert np.max(np.abs(d - brute)) < 1e-7
    # The closest points lie on the curve, at that distance.
    q = e.closest_points(pts)
    u, v = e._local(q)
    assert np.allclose((u / e.a) ** 2 + (v / e.b) ** 2, 1.0, atol=1e-12)
    assert np.allclose(np.hypot(*(q - pts).T), d, atol=1e-12)


def test_signed_distance_and_measures():
    e = Ellipse((1.0, 2.0), 0.2, 0.1, 0.3)
    inside = np.array([[1.0, 2.0], [1.05, 2.02]])
    outside = np.array([[1.5, 2.0], [1.0, 2.5]])
    assert np.all(e.point_distance(inside, signed=True) < 0)
    assert np.all(e.point_distance(outside, signed=True) > 0)
    assert np.allclose(e.point_distance(e.points(50)), 0.0, atol=1e-15)
    assert e.area == pytest.approx(math.pi * 0.2 * 0.1)
    assert e.perimeter == pytest.approx(ellipse(0.2, 0.1).perimeter, rel=1e-6)
    assert Ellipse((0, 0), 0.1, 0.1, 0).perimeter == pytest.approx(2 * math.pi * 0.1, rel=1e-12)
    with pytest.raises(ValueError, match="a >= b > 0"):
        Ellipse((0, 0), 0.1, 0.2, 0)


# --- the fits -------------------------------------------------------------------------------


def _angle_error(x: float, y: float) -> float:
    return abs(math.remainder(x - y, math.pi))


TRUE = dict(a=0.2, b=0.1, angle=0.4, centre=(1.0, 2.0))


def test_fits_recover_a_noise_free_ellipse():
    shape = ellipse(TRUE["a"], TRUE["b"], TRUE["angle"], TRUE["centre"])
    xy = shape.sample(2000, seed=3)
    for method in ("paper", "geometric"):
        e = fit_ellipse(xy, method)
        assert e.method == method
        assert np.allclose(e.centre, TRUE["centre"], atol=1e-4)
        assert abs(e.a - TRUE["a"]) < 1e-4 and abs(e.b - TRUE["b"]) < 1e-4
        assert _angle_error(e.angle, TRUE["angle"]) < 0.5 * DEG
    geo = fit_ellipse(xy, "geometric")
    assert geo.rms < 1e-8 and _angle_error(geo.angle, TRUE["angle"]) < 1e-6
    # The paper's step 3 searches a 1-degree grid: its angle is the grid
    # value nearest the truth (23 degrees for 0.4 rad = 22.92 degrees).
    paper = fit_ellipse(xy, "paper")
    assert math.degrees(paper.angle) == pytest.approx(23.0, abs=1e-9)


@pytest.mark.parametrize("true_deg", [-89.7, -45.0, 0.2, 61.4, 89.6])
def test_paper_rotation_search_covers_every_orientation(true_deg):
    xy = ellipse(0.18, 0.11, math.radians(true_deg)).sample(800, seed=1)
    e = fit_ellipse(xy, "paper")
    deg = math.degrees(e.angle)
    assert -90 < deg <= 90
    assert deg == pytest.approx(round(deg), abs=1e-9)  # on the pi/180 grid
    assert math.degrees(_angle_error(e.angle, math.radians(true_deg))) <= 0.5 + 1e-9


def test_fits_recover_a_noisy_ellipse_within_noise_tolerances():
    sigma, n = 0.001, 2000
    shape = ellipse(TRUE["a"], TRUE["b"], TRUE["angle"], TRUE["centre"])
    xy = shape.sample(n, noise=sigma, seed=11)
    # A least-squares parameter has a standard error near sigma / sqrt(n / 2)
    # (the angle's divided by a - b); allow five of them.
    se = sigma / math.sqrt(n / 2)
    geo = fit_ellipse(xy, "geometric")
    assert np.allclose(geo.centre, TRUE["centre"], atol=5 * se)
    assert abs(geo.a - TRUE["a"]) < 5 * se and abs(geo.b - TRUE["b"]) < 5 * se
    assert _angle_error(geo.angle, TRUE["angle"]) < 5 * se / (TRUE["a"] - TRUE["b"])
    assert geo.rms == pytest.approx(sigma, rel=0.1)
    # The paper's farthest pair picks the outermost noise at both ends: a is
    # biased outward by up to the extremes of the noise (about 3 sigma here),
    # and the centre moves with the two extreme points. Near a major vertex
    # the curve falls away from its tangent by s² / (2 rho) (rho = b² / a), so
    # a 3-sigma point can win from s = sqrt(6 rho sigma) along the tangent:
    # the centre is that uncertain across the axis.
    paper = fit_ellipse(xy, "paper")
    assert -sigma < paper.a - TRUE["a"] < 4 * sigma
    assert abs(paper.b - TRUE["b"]) < 2 * sigma
    rho = TRUE["b"] ** 2 / TRUE["a"]
    assert np.hypot(*(np.subtract(paper.centre, TRUE["centre"]))) < math.sqrt(6 * rho * sigma)
    assert math.degrees(_angle_error(paper.angle, TRUE["angle"])) < 1.0


def test_robust_loss_resists_stray_points():
    shape = ellipse(0.2, 0.12, 0.3, (2.0, 3.0))
    xy = shape.sample(1000, noise=0.001, seed=4)
    k = np.random.default_rng(5).choice(len(xy), 60, replace=False)
    xy[k] += (xy[k] - [2.0, 3.0]) * 0.15  # 6 % of the points 2-3 cm outside (twigs, leaves)
    plain = fit_ellipse(xy, "geometric")
    robust = fit_ellipse(xy, "geometric", loss="soft_l1")
    assert abs(robust.a - 0.2) < 0.4 * abs(plain.a - 0.2)
    assert abs(robust.b - 0.12) < 0.4 * abs(plain.b - 0.12)
    assert abs(robust.a - 0.2) < 5e-4


def test_fits_keep_precision_on_georeferenced_coordinates():
    xy = ellipse(0.2, 0.1, 0.4, (512_345.6, 4_321_987.6)).sample(1000, seed=2)
    for method in ("paper", "geometric"):
        e = fit_ellipse(xy, method)
        assert np.allclose(e.centre, (512_345.6, 4_321_987.6), atol=1e-4, rtol=0)
        assert abs(e.a - 0.2) < 1e-4 and abs(e.b - 0.1) < 1e-4


def test_paper_fit_limit_when_the_gap_hides_a_major_vertex():
    # Step 1 takes the farthest recorded pair as the major axis: with one end
    # of the true axis occluded it is too short, and no rotation fixes it.
    # The geometric fit does not depend on the vertices being seen.
    xy = ellipse(0.2, 0.1, 0.0).sample(2000, gaps=[(-0.35, 0.35)], seed=2)
    paper, geo = fit_ellipse(xy, "paper"), fit_ellipse(xy, "geometric")
    assert paper.a < 0.19
    assert abs(geo.a - 0.2) < 1e-4 and abs(geo.b - 0.1) < 1e-4


# --- completeness -----------------------------------------------------------------------


def test_full_dense_circle_is_ideal():
    c = completeness(circle(0.15, (3.0, -1.0)).sample(2000, seed=1))
    assert isinstance(c, Completeness)
    assert c.grade == "ideal" and c.ideal
    assert not c.gap_passable and c.passable_gaps == ()
    assert c.coverage == 1.0
    assert c.largest_gap_chord < c.detector_diameter
    assert c.largest_gap_deg == pytest.approx(360 / 2000, rel=0.05)
    assert np.allclose(c.centre, (3.0, -1.0), atol=1e-9) and c.radius == pytest.approx(0.15, rel=1e-6)
    assert c.density == pytest.approx(2000 / (2 * math.pi * 0.15), rel=1e-3)
    # the detector is the tape's own
    params = vdt.tape.default_params(circle(0.15).sample(2000, seed=1))
    assert c.detector_diameter == pytest.approx(2 * (params["detector_radius"] + params["point_radius"]))


def test_circle_missing_a_quarter_is_medium_with_a_passable_90_degree_gap():
    xy = circle(0.15).sample(2000, gaps=[(1.0, 1.0 + math.pi / 2)], seed=1)
    c = completeness(xy)
    assert c.grade == "medium"
    assert c.gap_passable
    assert c.largest_gap_deg == pytest.approx(90, abs=0.5)
    assert c.largest_gap_chord == pytest.approx(2 * 0.15 * math.sin(math.pi / 4), rel=0.01)
    assert c.largest_gap[0] == pytest.approx(1.0, abs=0.01)
    assert c.coverage == pytest.approx(0.75, abs=0.003)
    assert len(c.passable_gaps) == 1
    # density counts points per metre of the recorded outline
    assert c.density == pytest.approx(2000 / (2 * math.pi * 0.15), rel=0.01)


def test_half_covered_slice_keeps_its_centre_and_a_small_arc_is_low():
    xy = circle(0.15, (1.0, 1.0)).sample(1000, gaps=[(0.0, math.pi)], seed=1)
    c = completeness(xy)
    assert np.allclose(c.centre, (1.0, 1.0), atol=1e-6)
    # the centroid would be 4 r / (3 pi) = 6.4 cm off toward the visible side
    assert np.hypot(*(xy.mean(axis=0) - (1.0, 1.0))) > 0.05
    assert c.coverage == pytest.approx(0.5, abs=0.01)
    arc = circle(0.15).sample(1000, gaps=[(math.pi / 2, 2 * math.pi)], seed=1)  # a quarter left
    assert completeness(arc).grade == "low"


def test_sparse_but_closed_slice_is_ideal_and_a_given_detector_changes_passability():
    # 60 points on a 15 cm circle: 1.6 cm apart, and the tape's detector
    # grows with the spacing, so nothing is passable and nothing uncovered.
    xy = circle(0.15).sample(60, seed=1)
    c = completeness(xy)
    assert c.grade == "ideal" and c.coverage >= IDEAL_MIN_COVERAGE
    # a small detector passes every gap
    small = completeness(xy, detector_radius=0.002)
    assert small.gap_passable and small.grade != "ideal"
    # a given centre is used as it is
    assert completeness(xy, centre=(0.0, 0.0)).centre == (0.0, 0.0)


# --- gap filling ------------------------------------------------------------------------------


def _check_filled(filled: FilledSlice, xy: np.ndarray) -> None:
    assert np.array_equal(filled.points[~filled.synthetic], xy)          # untouched, in order
    assert np.array_equal(filled.points[: len(xy)], xy)                  # and first
    assert filled.synthetic.dtype == bool and len(filled.synthetic) == len(filled.points)
    assert not filled.synthetic[: len(xy)].any()


SHAPES = {
    "circle": circle(0.15),
    "ellipse": ellipse(0.2, 0.12, 0.4),
}


def _gap(name: str, width_deg: float, where: str) -> tuple[float, float]:
    """A gap of ``width_deg`` centred on the shape's minor vertex (the major
    vertices stay recorded) or on a major vertex."""
    base = 0.4 if name == "ellipse" else 1.0
    centre = base + (math.pi / 2 if where == "minor" else 0.0)
    w = math.radians(width_deg)
    return centre - w / 2, centre + w / 2


CASES = [(name, width, method, where)
         for name in SHAPES
         for width in (30, 60, 90, 120)
         for method, where in (("paper", "minor"), ("geometric", "minor"), ("geometric", "major"))]


@pytest.mark.parametrize("name,width,method,where", CASES)
def test_filled_slice_closes_and_measures_the_true_area(name, width, method, where):
    shape = SHAPES[name]
    xy = shape.sample(800, gaps=[_gap(name, width, where)], seed=width)
    assert not vdt.measure_slice(xy, method="limit").closed
    filled = fill_gaps(xy, method=method)
    _check_filled(filled, xy)
    assert filled.filled and filled.synthetic.sum() > 0
    assert filled.completeness.gap_passable and filled.completeness.grade == "medium"
    assert len(filled.gaps) == 1
    assert math.degrees(filled.gaps[0][1] - filled.gaps[0][0]) == pytest.approx(width, abs=2)
    m = vdt.measure_slice(filled.points, method="limit")
    assert m.closed
    assert m.area == pytest.approx(shape.area, rel=0.02)
    assert abs(m.girth_diameter - shape.tape_diameter) < 0.02 * shape.tape_diameter
    # the filled slice has no gap left the detector could pass
    assert not completeness(filled.points, centre=filled.ellipse.centre).gap_passable


def test_synthetic_points_lie_on_the_ellipse_at_the_spacing():
    xy = circle(0.15).sample(800, gaps=[(0.5, 2.5)], seed=2)
    filled = fill_gaps(xy, method="geometric")
    syn = filled.points[filled.synthetic]
    # apart from the short links to the breakpoints, on the ellipse
    d = filled.ellipse.point_distance(syn)
    assert np.median(d) < 1e-9
    steps = np.hypot(*np.diff(syn, axis=0).T)
    assert steps.max() <= filled.spacing * (1 + 1e-9)
    params = vdt.tape.default_params(xy)
    assert filled.spacing == pytest.approx(0.5 * min(params["spacing"], params["detector_radius"]))
    # every synthetic point is inside the filled gap's angular interval
    c = filled.ellipse.centre
    ang = np.mod(np.arctan2(syn[:, 1] - c[1], syn[:, 0] - c[0]) - filled.gaps[0][0], 2 * np.pi)
    assert ang.max() <= filled.gaps[0][1] - filled.gaps[0][0] + 1e-9


def test_two_gaps_are_both_filled_and_a_given_spacing_is_used():
    shape = ellipse(0.2, 0.12, 0.4)
    xy = shape.sample(1200, gaps=[(1.4, 2.2), (4.2, 5.0)], seed=3)
    filled = fill_gaps(xy, method="geometric", spacing=0.0005)
    _check_filled(filled, xy)
    assert len(filled.gaps) == 2 and filled.spacing == 0.0005
    m = vdt.measure_slice(filled.points, method="limit")
    assert m.closed and m.area == pytest.approx(shape.area, rel=0.02)


def test_ideal_slice_is_returned_unchanged():
    xy = ellipse(0.2, 0.12, 0.4).sample(1500, seed=1)
    for method in ("paper", "geometric"):
        filled = fill_gaps(xy, method=method)
        assert not filled.filled and filled.gaps == ()
        assert filled.completeness.grade == "ideal"
        assert np.array_equal(filled.points, xy) and not filled.synthetic.any()
        assert filled.ellipse.method == method


def test_fill_gaps_is_deterministic():
    xy = circle(0.15).sample(700, noise=0.001, gaps=[(0.0, 1.5)], seed=9)
    f1, f2 = fill_gaps(xy), fill_gaps(xy)
    assert np.array_equal(f1.points, f2.points) and f1.ellipse == f2.ellipse


def test_points_on_either_side_of_a_flange_are_not_a_gap():
    # A thin radial flange: its two faces sit at nearly the same angle as the
    # stem's points, with long chords between them but no wedge to enter.
    t = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
    stem = np.c_[0.15 * np.cos(t), 0.15 * np.sin(t)]
    r = np.linspace(0.15, 0.25, 200)
    flange = np.r_[np.c_[r, np.full_like(r, 0.002)], np.c_[r, np.full_like(r, -0.002)]]
    xy = np.r_[stem, flange]
    assert vdt.measure_slice(xy, method="limit").closed
    c = completeness(xy, centre=(0.0, 0.0))
    assert not c.gap_passable and c.largest_gap_chord > c.detector_diameter
    assert not fill_gaps(xy).filled


def test_sparse_slice_stays_closed_under_the_detector_the_tape_rederives():
    # 21 points: the tape's detector comes from their spacing, so filling
    # (finer spacing) shrinks it and a second, narrower gap becomes passable;
    # fill_gaps judges the gaps again and closes that one too.
    shape = circle(0.224)
    xy = shape.sample(39, noise=0.001, gaps=[(4.76, 7.02), (7.52, 8.1)], seed=12)
    params = vdt.tape.default_params(xy)
    once = fill_gaps(xy, detector_radius=params["detector_radius"])
    assert len(once.gaps) == 1 and not vdt.measure_slice(once.points, method="limit").closed
    filled = fill_gaps(xy)
    _check_filled(filled, xy)
    assert len(filled.gaps) == 2
    m = vdt.measure_slice(filled.points, method="limit")
    assert m.closed and m.area == pytest.approx(shape.area, rel=0.05)


def test_too_short_an_arc_is_refused_not_invented():
    xy = circle(0.15).sample(40, noise=0.004, gaps=[(0.5, 5.6)], seed=3)
    with pytest.raises(ValueError, match="extent"):
        fill_gaps(xy, method="geometric")


# --- bad input ---------------------------------------------------------------------------------


@pytest.mark.parametrize("fn", [fit_ellipse, fill_gaps])
def test_bad_input_raises_clear_errors(fn):
    good = circle(0.15).sample(50, seed=1)
    with pytest.raises(ValueError, match="at least 5 points"):
        fn(good[:4])
    bad = good.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        fn(bad)
    line = np.c_[np.linspace(0, 1, 20), 2 * np.linspace(0, 1, 20)]
    with pytest.raises(ValueError, match="collinear"):
        fn(line)
    with pytest.raises(ValueError, match="method"):
        fn(good, method="hough")
    with pytest.raises(ValueError, match="shape"):
        fn(good.ravel())
    with pytest.raises(TypeError):
        fn(np.array([["a", "b"]] * 6))


def test_bad_options_raise():
    xy = circle(0.15).sample(200, gaps=[(0, 1)], seed=1)
    with pytest.raises(ValueError, match="at least 3 points"):
        completeness(xy[:2])
    with pytest.raises(ValueError, match="detector_radius"):
        completeness(xy, detector_radius=-1.0)
    with pytest.raises(ValueError, match="spacing"):
        fill_gaps(xy, spacing=1.0)
    with pytest.raises(ValueError, match="buffer"):
        fill_gaps(xy, buffer=0.0)
    with pytest.raises(ValueError, match="loss"):
        fit_ellipse(xy, "geometric", loss="l2")


def test_auto_fill_takes_a_circle_on_a_short_arc_and_an_ellipse_on_a_long_one():
    import math

    import vdt
    from vdt.synthetic import circle as circle_outline
    from vdt.synthetic import ellipse as ellipse_outline

    # 120 degrees recorded: too little for an ellipse's five parameters.
    short = circle_outline(0.05).sample(400, noise=0.001, gaps=[(2 * math.pi / 3, 2 * math.pi)], seed=5)
    f = fill_gaps(short, method="auto")
    assert f.ellipse.method == "circle" and f.filled
    m = vdt.measure_slice(short, method="limit", fill_gaps="auto")
    assert m.closed and abs(m.girth_diameter - 0.10) < 0.004
    # 270 degrees of an ellipse: the ellipse is kept.
    shape = ellipse_outline(0.15, 0.09, 0.2)
    long = shape.sample(1500, gaps=[(0.0, math.pi / 2)], seed=5)
    g = fill_gaps(long, method="auto")
    assert g.ellipse.method == "geometric"
    assert vdt.measure_slice(long, method="limit", fill_gaps="auto").area == pytest.approx(shape.area, rel=0.02)


def test_a_sparse_arc_the_detector_cannot_enter_is_filled_round_its_circle():
    # ten points over 120 degrees of a 10 cm branch, 1 mm noise: the tape's
    # detector, derived from so sparse a spacing, passes none of the gaps
    # on about half the draws, and the paper's rule then fills nothing and
    # leaves the slice open; the missing outline is filled all the same
    answers, unpassable = [], 0
    for seed in range(30):
        rng = np.random.default_rng(seed)
        t = np.sort(rng.uniform(0.0, math.radians(120), 10))
        r = 0.05 + rng.normal(0.0, 0.001, 10)
        xy = np.c_[r * np.cos(t), r * np.sin(t)] + [3.0, 4.0]
        c = completeness(xy)
        assert c.grade == "low"
        paper = vdt.measure_slice(xy, method="limit", fill_gaps="paper")
        m = vdt.measure_slice(xy, method="limit", fill_gaps=True)
        if not c.gap_passable:
            unpassable += 1
            assert not paper.closed  # nothing filled: the tape got inside
            assert fill_gaps(xy, method="paper").filled is False
        if m.closed:
            answers.append(m.girth_diameter)
    assert unpassable >= 10
    assert len(answers) >= 26
    assert np.all(np.abs(np.array(answers) - 0.10) < 0.01)
    assert abs(np.median(answers) - 0.10) < 0.003


def test_a_sparse_arc_that_shows_no_ring_is_not_filled_round_a_circle():
    # fourteen points over 140 degrees of a 10 cm branch, scattered 2 cm
    # across (clutter more than bark): where the detector passes no gap,
    # the missing outline is filled only if the points sit on their circle
    kinds = set()
    for seed in range(40):
        rng = np.random.default_rng(seed)
        t = np.sort(rng.uniform(0.0, math.radians(140), 14))
        r = 0.05 + rng.normal(0.0, 0.02, 14)
        xy = np.c_[r * np.cos(t), r * np.sin(t)]
        try:
            f = fill_gaps(xy, method="auto")
        except ValueError:  # an arc too short for its circle: refused
            continue
        if f.completeness.grade != "low" or f.completeness.gap_passable:
            continue
        ring = f.ellipse.rms <= FILL_MAX_SCATTER * f.ellipse.b
        assert f.filled == ring
        kinds.add(ring)
    assert kinds == {True, False}


def test_the_buffer_round_a_gap_stays_within_the_branch():
    # a detector wider than the branch (a sparse slice's): the buffer is
    # capped at half the fitted radius, so the links do not cut across
    t = np.radians([0, 12, 24, 36, 48, 60, 72, 84, 96, 108, 180])
    xy = np.c_[0.05 * np.cos(t), 0.05 * np.sin(t)]
    f = fill_gaps(xy, method="auto", detector_radius=0.13)
    assert f.filled
    synth = f.points[f.synthetic]
    # every synthetic point lies on or just inside the circle (a link from
    # a recorded point to its breakpoint is a chord of at most half a radius)
    rho = np.hypot(*synth.T)
    assert rho.max() < 0.0505 and rho.min() > 0.05 * math.cos(math.asin(0.25)) - 1e-4
    # a buffer of the detector's radius (the paper's rule) sends the links across
    g = fill_gaps(xy, method="circle", detector_radius=0.13, buffer=0.13)
    assert np.hypot(*g.points[g.synthetic].T).min() < 0.04


def test_core_ellipse_functions_refuse_bad_input():
    from vdt import _core

    u = np.array([0.1, 0.2])
    with pytest.raises(ValueError, match="a >= b > 0"):
        _core.ellipse_foot(u, u, 0.1, 0.2)
    with pytest.raises(ValueError, match="one length"):
        _core.ellipse_foot(u, u[:1], 0.2, 0.1)
    with pytest.raises(TypeError, match="float64"):
        _core.ellipse_foot(u.astype(np.float32), u, 0.2, 0.1)
    pts = np.ascontiguousarray(ellipse(0.2, 0.1).sample(50, seed=1))
    with pytest.raises(ValueError, match="unknown loss"):
        _core.fit_ellipse_geometric(pts, [0.0, 0.0, 0.2, 0.1, 0.0], loss="l2")
    with pytest.raises(ValueError, match="at least 5 points"):
        _core.fit_ellipse_geometric(pts[:4], [0.0, 0.0, 0.2, 0.1, 0.0])
    with pytest.raises(ValueError, match="positive semi-axes"):
        _core.fit_ellipse_geometric(pts, [0.0, 0.0, -0.2, 0.1, 0.0])
    (cx, cy, a, b, _), evaluations, converged, _ = _core.fit_ellipse_geometric(pts, [0.01, 0.0, 0.19, 0.11, 0.1])
    assert converged and evaluations < 100
    # the samples lie within about 1e-9 m of the curve
    assert abs(cx) < 1e-8 and abs(cy) < 1e-8 and abs(max(a, b) - 0.2) < 1e-8 and abs(min(a, b) - 0.1) < 1e-8
