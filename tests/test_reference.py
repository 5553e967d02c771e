"""The reference methods recover known circles and cylinders; bad input raises clearly."""

import math

import numpy as np
import pytest

from vdt.reference import CIRCLE_METHODS, CYLINDER_METHODS, CircleFit, CylinderFit, fit_circle, fit_cylinder
from vdt.synthetic import circle

R = 0.15
C = (431.7, -12.25)  # off the origin, so centring matters
SIGMA = 0.004  # range noise of the paper's Leica C10
FIT_METHODS = tuple(m for m in CIRCLE_METHODS if m != "hull")


def arc(deg: float, n_full: int, noise: float = 0.0, seed: int = 0, start: float = 0.3):
    """Points on an arc of ``deg`` degrees of the circle (R, C): n_full points round the whole circle, the rest cut."""
    a0 = start + math.radians(deg)
    return circle(R, C).sample(n_full, noise=noise, gaps=[(a0, start + 2 * math.pi)], seed=seed)


def centre_error(f: CircleFit, c=C) -> float:
    return math.hypot(f.centre[0] - c[0], f.centre[1] - c[1])


def cylinder_points(n, r, axis, point, length, noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    u = np.asarray(axis, float) / np.linalg.norm(axis)
    e1 = np.cross(u, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    t = rng.uniform(-length / 2, length / 2, n)
    th = rng.uniform(0, 2 * np.pi, n)
    rr = r + rng.normal(0.0, noise, n) if noise else np.full(n, r)
    return np.asarray(point) + t[:, None] * u + (rr * np.cos(th))[:, None] * e1 + (rr * np.sin(th))[:, None] * e2


TILT = math.radians(12.0)
AXIS = np.array([math.sin(TILT) * math.cos(0.7), math.sin(TILT) * math.sin(0.7), math.cos(TILT)])
BASE = np.array([512.3, 301.9, 1.3])


def angle_deg(a, b) -> float:
    return math.degrees(math.acos(min(1.0, abs(float(np.dot(a, b))))))


# --------------------------------------------------------------------------- circles, noise-free


@pytest.mark.parametrize("method", FIT_METHODS)
def test_noise_free_full_circle(method):
    f = fit_circle(circle(R, C).sample(2000, seed=1), method=method)
    # hough: the peak is refined to well under its 3 mm cell.
    tol = 1e-3 if method == "hough" else 1e-6
    assert centre_error(f) < tol
    assert f.radius == pytest.approx(R, abs=tol)
    assert f.diameter == pytest.approx(2 * f.radius)
    assert f.converged and f.method == method and f.n_points == 2000
    assert f.n_inliers == 2000
    assert f.rmse < tol


@pytest.mark.parametrize("method", FIT_METHODS)
def test_noise_free_arc_of_120_degrees(method):
    xy = arc(120, 3000, seed=2)
    f = fit_circle(xy, method=method)
    if method == "hough":
        # On an arc the accumulator's peak is a ridge (centre towards the arc,
        # radius smaller), flat over a few cells: a cell and a half at most.
        cell = 0.01 * np.ptp(xy, axis=0).max()
        assert centre_error(f) < 1.5 * cell and abs(f.radius - R) < 1.5 * cell
        f = fit_circle(xy, method="hough", polish=True)
    assert centre_error(f) < 1e-6
    assert f.radius == pytest.approx(R, abs=1e-6)


def test_three_points_define_the_circle():
    t = np.array([0.1, 2.0, 4.0])
    xy = np.c_[C[0] + R * np.cos(t), C[1] + R * np.sin(t)]
    for method in ("kasa", "pratt", "taubin", "lm"):
        f = fit_circle(xy, method=method)
        assert centre_error(f) < 1e-9 and f.radius == pytest.approx(R, abs=1e-9)


def test_hull_diameter_is_girth_over_pi():
    f = fit_circle(circle(R, C).sample(2000, seed=3), method="hull")
    assert f.diameter == pytest.approx(2 * R, abs=1e-4)
    assert centre_error(f) < 1e-6
    # A square of side a: girth 4a, so the tape reads 4a / pi; interior points do not count.
    a = 0.2
    sq = np.array([[0, 0], [a, 0], [a, a], [0, a], [0.05, 0.1], [0.1, 0.1]]) + 3.0
    f = fit_circle(sq, method="hull")
    assert f.diameter == pytest.approx(4 * a / math.pi, rel=1e-12)
    assert f.centre == pytest.approx((3.1, 3.1))


# --------------------------------------------------------------------------- circles, noisy


def test_lm_is_unbiased_on_noisy_full_circles():
    n = 2000
    se = SIGMA / math.sqrt(n)  # standard error of the radius; each centre coordinate: sqrt(2) se
    errs = []
    for seed in range(10):
        f = fit_circle(circle(R, C).sample(n, noise=SIGMA, seed=seed), method="lm")
        assert abs(f.radius - R) < 4 * se
        assert centre_error(f) < 5 * math.sqrt(2) * se
        assert f.rmse == pytest.approx(SIGMA, rel=0.1)
        errs.append(f.radius - R)
    # Mean of 10: standard error se / sqrt(10); 3.2 of those.
    assert abs(np.mean(errs)) < se


@pytest.mark.parametrize("span", [40, 120, 360])
def test_lm_is_the_least_squares_minimum_scipy_finds(span):
    # the core's solver against scipy's MINPACK on the same residuals: one
    # minimum, to far below a scan's noise, on short and long noisy arcs
    from scipy.optimize import least_squares

    for seed in range(5):
        xy = arc(span, 600 + 200 * seed, noise=SIGMA, seed=seed) + [5e5, 4e6]
        f = fit_circle(xy, method="lm")
        m = xy.mean(axis=0)
        q = xy - m
        ref = least_squares(lambda t: np.hypot(q[:, 0] - t[0], q[:, 1] - t[1]) - t[2],
                            [0.0, 0.0, float(np.ptp(q[:, 0]))], method="lm", xtol=1e-14, ftol=1e-14, gtol=1e-14)
        assert f.converged
        assert f.centre == pytest.approx(tuple(ref.x[:2] + m), abs=1e-7)
        assert f.radius == pytest.approx(abs(ref.x[2]), abs=1e-7)


def test_kasa_shrinks_on_a_short_noisy_arc_and_lm_does_not():
    kasa, lm = [], []
    for seed in range(10):
        xy = arc(120, 3000, noise=SIGMA, seed=seed)
        kasa.append(fit_circle(xy, method="kasa").radius - R)
        lm.append(fit_circle(xy, method="lm").radius - R)
    # Measured: Kasa -3.1 mm mean (sd 0.8 mm per fit), LM 0.0 mm (sd 0.7 mm).
    assert np.mean(kasa) < -0.002
    assert abs(np.mean(lm)) < 3 * 0.0008 / math.sqrt(10)
    assert np.mean(kasa) < np.mean(lm) - 0.002


def test_ransac_ignores_thirty_percent_outliers():
    rng = np.random.default_rng(7)
    good = circle(R, C).sample(1400, noise=0.001, seed=4)
    bad = np.asarray(C) + rng.uniform(-0.3, 0.3, (600, 2))
    xy = rng.permutation(np.vstack([good, bad]))
    lm = fit_circle(xy, method="lm")
    f = fit_circle(xy, method="ransac", seed=1)
    assert abs(lm.radius - R) > 0.01  # the outliers wreck a plain fit...
    assert centre_error(f) < 3e-4 and abs(f.radius - R) < 3e-4  # ...not RANSAC's
    assert 1400 <= f.n_inliers < 1500
    assert f.rmse < 0.002
    # Deterministic for a seed.
    assert fit_circle(xy, method="ransac", seed=1) == f


def test_hough_finds_a_circle_among_clutter():
    rng = np.random.default_rng(8)
    good = circle(R, C).sample(1000, noise=0.002, seed=5)
    clutter = np.asarray(C) + rng.uniform(-0.25, 0.25, (1000, 2))
    xy = rng.permutation(np.vstack([good, clutter]))
    f = fit_circle(xy, method="hough")
    cell = 0.01 * np.ptp(xy, axis=0).max()
    assert centre_error(f) < 0.5 * cell and abs(f.radius - R) < 0.5 * cell
    assert f.converged and 1000 <= f.n_inliers < 1200
    g = fit_circle(xy, method="hough", polish=True)
    assert centre_error(g) < 5e-4 and abs(g.radius - R) < 5e-4


def test_hough_explicit_cell_and_radius_range():
    xy = circle(R, C).sample(2000, noise=0.001, seed=6)
    f = fit_circle(xy, method="hough", cell=0.002, r_min=0.1, r_max=0.2)
    assert centre_error(f) < 1e-3 and abs(f.radius - R) < 1e-3


# --------------------------------------------------------------------------- cylinders


@pytest.mark.parametrize("method", CYLINDER_METHODS)
@pytest.mark.parametrize("length", [1.0, 0.2])  # 0.2 m: shorter than the stem is wide
def test_cylinder_recovers_a_tilted_stem(method, length):
    xyz = cylinder_points(2000, R, AXIS, BASE, length, seed=1)
    f = fit_cylinder(xyz, method=method)
    assert isinstance(f, CylinderFit) and f.converged
    assert angle_deg(f.axis, AXIS) < 0.2
    assert f.radius == pytest.approx(R, abs=1e-4)
    assert f.diameter == pytest.approx(2 * R, abs=2e-4)
    assert f.tilt_deg == pytest.approx(12.0, abs=0.2)
    assert f.axis[2] > 0 and np.linalg.norm(f.axis) == pytest.approx(1.0)
    # The point lies on the true axis.
    w = f.point - BASE
    assert np.linalg.norm(w - (w @ AXIS) * AXIS) < 1e-4
    assert f.n_points == 2000 and f.rmse < 1e-6


def test_cylinder_ransac_ignores_outliers():
    rng = np.random.default_rng(9)
    good = cylinder_points(1400, R, AXIS, BASE, 1.0, noise=0.002, seed=2)
    xyz = np.vstack([good, BASE + rng.uniform(-0.4, 0.4, (600, 3))])
    f = fit_cylinder(xyz, method="ransac", seed=3)
    assert angle_deg(f.axis, AXIS) < 0.2
    assert f.radius == pytest.approx(R, abs=5e-4)
    assert 1400 <= f.n_inliers < 1500
    assert fit_cylinder(xyz, method="ransac", seed=3).radius == f.radius


def test_upright_noisy_cylinder():
    xyz = cylinder_points(2000, R, [0, 0, 1], BASE, 1.0, noise=SIGMA, seed=4)
    f = fit_cylinder(xyz)
    assert f.tilt_deg < 0.5
    assert f.radius == pytest.approx(R, abs=5 * SIGMA / math.sqrt(2000))


# --------------------------------------------------------------------------- bad input

XY = circle(R).sample(200)
XYZ = cylinder_points(200, R, AXIS, BASE, 1.0)


@pytest.mark.parametrize(
    "xy, match",
    [
        (np.empty((0, 2)), "at least 3 points"),
        (XY[:2], "at least 3 points"),
        (np.vstack([XY, [[np.nan, 0.0]]]), "not finite"),
        (np.vstack([XY, [[np.inf, 0.0]]]), "not finite"),
        (XY * 1000.0, "metres"),
        (np.ones((5, 2)), "one spot"),
        (np.c_[np.linspace(0, 1, 10), 2 * np.linspace(0, 1, 10)], "lie on a line; a circle needs points around an arc"),
        (np.array([[0.0, 0.0], [0.1, 0.1], [0.1, 0.1]]), "lie on a line"),
        (np.zeros(10), r"shape \(n, 2\)"),
        (np.zeros((10, 4)), r"shape \(n, 2\)"),
    ],
)
@pytest.mark.parametrize("method", CIRCLE_METHODS)
def test_bad_slices(xy, match, method):
    with pytest.raises(ValueError, match=match):
        fit_circle(xy, method=method)


def test_non_numeric_slice():
    with pytest.raises(TypeError, match="real numbers"):
        fit_circle(np.array([["a", "b"]] * 5))
    with pytest.raises(TypeError, match="real numbers"):
        fit_cylinder([[None, 1, 2]] * 8)


def test_unknown_method_lists_the_valid_ones():
    with pytest.raises(ValueError, match="choose one of kasa, pratt, taubin, lm, ransac, hough, hull"):
        fit_circle(XY, method="circle")
    with pytest.raises(ValueError, match="choose one of lsq, ransac"):
        fit_cylinder(XYZ, method="lm")


@pytest.mark.parametrize(
    "method, kw, exc, match",
    [
        ("kasa", {"seed": 1}, TypeError, "its options are: none"),
        ("lm", {"threshold": 0.01}, TypeError, "its options are: max_iter"),
        ("ransac", {"threshold": 0.0}, ValueError, "threshold must be a positive length"),
        ("ransac", {"threshold": float("nan")}, ValueError, "threshold must be a positive length"),
        ("ransac", {"seed": -1}, ValueError, "seed must be a whole number from 0"),
        ("ransac", {"iterations": 0}, ValueError, "iterations must be an integer >= 1"),
        ("hough", {"cell": -0.01}, ValueError, "cell must be a positive length"),
        ("hough", {"r_min": 0.2, "r_max": 0.1}, ValueError, "r_max .* must be larger than r_min"),
        ("lm", {"max_iter": 1.5}, ValueError, "max_iter must be an integer"),
    ],
)
def test_bad_options(method, kw, exc, match):
    with pytest.raises(exc, match=match):
        fit_circle(XY, method=method, **kw)


@pytest.mark.parametrize(
    "xyz, match",
    [
        (XYZ[:5], "at least 6 points"),
        (XYZ[:, :2], r"shape \(n, 3\)"),
        (np.vstack([XYZ, [[np.nan, 0.0, 0.0]]]), "not finite"),
        (XYZ * 1000.0, "metres"),
        (np.ones((8, 3)), "one spot"),
        (np.outer(np.linspace(0, 1, 10), [1.0, 2.0, 3.0]), "lie on a line"),
    ],
)
@pytest.mark.parametrize("method", CYLINDER_METHODS)
def test_bad_sections(xyz, match, method):
    with pytest.raises(ValueError, match=match):
        fit_cylinder(xyz, method=method)


def test_bad_cylinder_options():
    with pytest.raises(TypeError, match="unknown option"):
        fit_cylinder(XYZ, method="lsq", seed=0)
    with pytest.raises(ValueError, match="neighbours must be an integer >= 3"):
        fit_cylinder(XYZ, method="ransac", neighbours=2)


def test_results_are_frozen():
    f = fit_circle(XY)
    with pytest.raises(AttributeError):
        f.radius = 1.0  # type: ignore[misc]
    g = fit_cylinder(XYZ)
    with pytest.raises(ValueError):
        g.axis[0] = 1.0
