"""Amelioration: gap filling of occluded slices by a fitted ellipse (seed paper, Section 2.2.2).

A slice whose points leave a gap wider than the tape's detector lets the
detector inside the stem, and the tape reports it ``closed=False``. The paper
turns such a *non-ideal* slice into a *synthetic ideal* one: it fits an
ellipse to the recorded points and adds synthetic boundary points along the
ellipse across the gaps, keeping every recorded point as it is (Figure 3).
This module provides the three pieces:

- :func:`completeness` grades a slice: angular coverage around a provisional
  centre, its largest gap compared with the detector's diameter, point
  density, and a class ``"ideal"`` / ``"medium"`` / ``"low"``.
- :func:`fit_ellipse` fits an :class:`Ellipse`, either step by step as the
  paper does (``method="paper"``: farthest pair, perpendicular minor axis,
  rotation search minimising exact point-to-ellipse distances) or by a
  direct least-squares fit refined on geometric distances
  (``method="geometric"``).
- :func:`fill_gaps` adds the synthetic boundary points and returns a
  :class:`FilledSlice` whose ``points`` the tape can measure.

Lengths are metres, angles radians unless a name ends in ``_deg``. Angles
around a centre are measured counter-clockwise from the +x axis.

Example:
    >>> import numpy as np, vdt
    >>> from vdt.synthetic import circle
    >>> from vdt.amelioration import fill_gaps
    >>> xy = circle(0.15).sample(800, gaps=[(0.0, np.pi / 2)], seed=1)
    >>> vdt.measure_slice(xy, method="limit").closed
    False
    >>> filled = fill_gaps(xy)
    >>> filled.completeness.grade, filled.filled
    ('medium', True)
    >>> m = vdt.measure_slice(filled.points, method="limit")
    >>> m.closed, abs(m.area / circle(0.15).area - 1) < 0.02
    (True, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from . import _core
from .tape import _as_points, default_params

__all__ = [
    "Completeness",
    "Ellipse",
    "FilledSlice",
    "completeness",
    "fit_ellipse",
    "fill_gaps",
    "IDEAL_MIN_COVERAGE",
    "MEDIUM_MIN_COVERAGE",
    "COVERAGE_MIN_GAP_DEG",
    "COVERAGE_STEP_FACTOR",
    "MAX_AXIS_FACTOR",
    "BUFFER_MAX_FRACTION",
    "FILL_MAX_SCATTER",
]

FloatArray = npt.NDArray[np.float64]
Grade = Literal["ideal", "medium", "low"]
FitMethod = Literal["paper", "geometric"]
FillMethod = Literal["auto", "paper", "geometric", "circle"]

# --- completeness classes -------------------------------------------------
#: A slice is "ideal" when the detector can pass none of its gaps and at
#: least this fraction of the full turn is covered by recorded points.
IDEAL_MIN_COVERAGE = 0.9
#: A slice that is not ideal is "medium" when at least this fraction of the
#: turn is covered (the paper's stems along the bole), else "low" (its
#: branch bases).
MEDIUM_MIN_COVERAGE = 0.5
#: An angular gap between neighbouring points (sorted by angle around the
#: centre) counts as uncovered when the detector can pass it, or when it is
#: wider than both this many degrees and ``COVERAGE_STEP_FACTOR`` times the
#: median angular step. The second rule keeps the ordinary spacing of a
#: sparse slice from counting as missing.
COVERAGE_MIN_GAP_DEG = 5.0
COVERAGE_STEP_FACTOR = 4.0

# --- the paper's fit ----------------------------------------------------------
#: Step 2 measures the minor axis from the points within this fraction of
#: the semi-major axis of the minor-axis line (widened if it holds none).
MINOR_BAND_FRACTION = 0.05
#: Step 3's rotation grid: -pi/2 to pi/2 (excluded) in steps of pi/180.
ROTATION_STEPS = 180

# --- gap filling -----------------------------------------------------------------
#: :func:`fill_gaps` refuses an ellipse whose major axis is longer than this
#: many times the recorded points' largest extent (their farthest pair): the
#: recorded arc is then too short or too noisy to say where the rest of the
#: outline runs (a 60-degree arc of a circle is at 2, a 90-degree arc at
#: 1.41), and the synthetic
#: boundary would be invented, metres long.
MAX_AXIS_FACTOR = 1.5
#: Rounds of filling: after each, gaps are judged again with the detector the
#: tape would derive from the filled slice (only when no detector is given).
_FILL_ROUNDS = 4
#: The buffer round a gap's last recorded points (:func:`fill_gaps`' step 3)
#: is the detector's radius, but at most this fraction of the fitted
#: ellipse's minor semi-axis. On a sparse slice the tape's detector, derived
#: from the point spacing, can be wider than the branch itself (13 cm round
#: a 10 cm branch base of ten points), and a buffer that wide sends the links
#: from the recorded points to the breakpoints across the circle. On the
#: three default simulated plots' branch bases (``benches/accuracy.py``) the
#: cap takes the tape's RMSE from 0.51 to 0.48 cm; DBH and stems unchanged.
BUFFER_MAX_FRACTION = 0.5
#: A low slice's missing outline (beyond the gaps the detector could pass)
#: is filled only where its points sit on the fitted curve within this
#: fraction of its minor semi-axis (rms): more scattered, the slice shows no
#: ring, and a circle through it would be invented. On the real MLS_Clip
#: cloud two DBH slices of 29 and 45 points scatter 0.38 and 0.49 of their
#: radius, and filled they read 68 and 99 cm against circle fits of 60 and
#: 81; the simulated branch bases keep their 0.48 cm.
FILL_MAX_SCATTER = 0.3

def _finite_points(xy: Any, minimum: int, what: str) -> FloatArray:
    pts = _as_points(xy)
    if len(pts) < minimum:
        raise ValueError(f"{what} needs at least {minimum} points, got {len(pts)}")
    if not np.all(np.isfinite(pts)):
        bad = int(np.count_nonzero(~np.isfinite(pts).all(axis=1)))
        raise ValueError(f"xy holds {bad} point(s) with NaN or inf coordinates; drop them before {what}")
    return pts


def _check_not_collinear(pts: FloatArray, what: str) -> None:
    c = pts - pts.mean(axis=0)
    s = np.linalg.svd(c, compute_uv=False)
    if s[0] == 0.0 or s[1] <= 1e-9 * s[0]:
        raise ValueError(f"{what}: the points are collinear (or all equal); a cross-section needs a 2D spread")


# ----------------------------------------------------------------------------------
# Exact distance to an ellipse
# ----------------------------------------------------------------------------------


def _foot_local(u: Any, v: Any, a: float, b: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Exact closest point of the axis-aligned ellipse ``x²/a² + y²/b² = 1``
    (``a >= b > 0``) to the points ``(u, v)`` (arrays of any one shape).

    Returns ``(distance, foot_u, foot_v)``, distance unsigned. The root
    finding (a safeguarded Halley iteration on the Lagrange condition, exact
    to float64 rounding) runs in the core: ``vdt::ellipse::foot_point``.
    """
    u, v = np.broadcast_arrays(np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64))
    shape = u.shape
    d, fu, fv = _core.ellipse_foot(np.ascontiguousarray(u.ravel()), np.ascontiguousarray(v.ravel()),
                                   float(a), float(b))
    return d.reshape(shape), fu.reshape(shape), fv.reshape(shape)


@dataclass(frozen=True)
class Ellipse:
    """An ellipse in the plane.

    Attributes:
        centre: Centre ``(x, y)`` (m).
        a: Semi-major axis (m), ``a >= b``.
        b: Semi-minor axis (m), ``b > 0``.
        angle: Angle of the major axis from the +x axis, counter-clockwise
            (radians, in ``(-pi/2, pi/2]``).
        rms: Root-mean-square exact (orthogonal) distance of the fitted points
            to the ellipse (m); NaN if not fitted to points.
        method: How it was obtained (``"paper"``, ``"geometric"``, ...).
    """

    centre: tuple[float, float]
    a: float
    b: float
    angle: float
    rms: float = float("nan")
    method: str = ""

    def __post_init__(self) -> None:
        if not (np.isfinite(self.a) and np.isfinite(self.b) and self.a >= self.b > 0):
            raise ValueError(f"an ellipse needs finite semi-axes a >= b > 0, got a={self.a!r}, b={self.b!r}")

    def _local(self, xy: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        pts = _as_points(xy)
        c, s = math.cos(self.angle), math.sin(self.angle)
        dx, dy = pts[:, 0] - self.centre[0], pts[:, 1] - self.centre[1]
        return c * dx + s * dy, -s * dx + c * dy

    def point_distance(self, xy: npt.ArrayLike, *, signed: bool = False) -> FloatArray:
        """Exact shortest distance (m) from each point to the ellipse curve.

        Args:
            xy: Points, shape ``(n, 2)`` (m).
            signed: Negative inside the ellipse.
        """
        u, v = self._local(xy)
        d, _, _ = _foot_local(u, v, self.a, self.b)
        if signed:
            d = np.where((u / self.a) ** 2 + (v / self.b) ** 2 < 1.0, -d, d)
        return d

    def closest_points(self, xy: npt.ArrayLike) -> FloatArray:
        """The exact closest point on the ellipse to each point, ``(n, 2)`` (m)."""
        u, v = self._local(xy)
        _, fu, fv = _foot_local(u, v, self.a, self.b)
        return self._world(fu, fv)

    def _world(self, u: FloatArray, v: FloatArray) -> FloatArray:
        c, s = math.cos(self.angle), math.sin(self.angle)
        return np.c_[self.centre[0] + c * u - s * v, self.centre[1] + s * u + c * v]

    def sample(self, t: npt.ArrayLike) -> FloatArray:
        """Points at parameters ``t`` (radians, the eccentric anomaly:
        ``(a cos t, b sin t)`` in the ellipse's frame), shape ``(len(t), 2)``."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        return self._world(self.a * np.cos(t), self.b * np.sin(t))

    def points(self, n: int) -> FloatArray:
        """``n`` points equally spaced in the parameter ``t``, counter-clockwise."""
        return self.sample(np.linspace(0.0, 2.0 * np.pi, n, endpoint=False))

    def parameter_of(self, xy: npt.ArrayLike) -> FloatArray:
        """Parameter ``t`` in ``[0, 2 pi)`` of each point's closest point on the ellipse."""
        u, v = self._local(xy)
        _, fu, fv = _foot_local(u, v, self.a, self.b)
        return np.mod(np.arctan2(fv / self.b, fu / self.a), 2.0 * np.pi)

    @property
    def area(self) -> float:
        """Area ``pi a b`` (m²)."""
        return math.pi * self.a * self.b

    @property
    def perimeter(self) -> float:
        """Perimeter (m), Ramanujan's second approximation (relative error
        below 4e-5 up to an axis ratio of 10)."""
        h = ((self.a - self.b) / (self.a + self.b)) ** 2
        return math.pi * (self.a + self.b) * (1.0 + 3.0 * h / (10.0 + math.sqrt(4.0 - 3.0 * h)))


def _normalise_angle(angle: float) -> float:
    """Angle of an axis (defined modulo pi) in ``(-pi/2, pi/2]``."""
    out = math.remainder(angle, math.pi)
    return math.pi / 2 if out <= -math.pi / 2 else out


def _make_ellipse(cx: float, cy: float, a: float, b: float, angle: float, pts: FloatArray, method: str) -> Ellipse:
    a, b = abs(a), abs(b)
    if b > a:
        a, b, angle = b, a, angle + math.pi / 2
    e = Ellipse((float(cx), float(cy)), float(a), float(b), _normalise_angle(angle), method=method)
    rms = float(np.sqrt(np.mean(e.point_distance(pts) ** 2)))
    return Ellipse(e.centre, e.a, e.b, e.angle, rms, method)


# ----------------------------------------------------------------------------------
# The paper's fit
# ----------------------------------------------------------------------------------


def _farthest_pair(pts: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The two points farthest apart: rotating calipers over the convex hull
    (a dense slice's hull holds nearly all its points, so all pairs of hull
    vertices would cost O(n²) memory and time)."""
    hull = _core.convex_hull(np.ascontiguousarray(pts))
    h = len(hull)
    if h < 3:
        d2 = np.sum((pts[:, None, :] - pts[None, :, :]) ** 2, axis=-1)
        i, j = np.unravel_index(int(np.argmax(d2)), d2.shape)
        p, q = pts[i], pts[j]
    else:
        xs, ys = hull[:, 0].tolist(), hull[:, 1].tolist()

        def twice_area(i: int, k: int, m: int) -> float:
            return (xs[k] - xs[i]) * (ys[m] - ys[i]) - (ys[k] - ys[i]) * (xs[m] - xs[i])

        def dist2(i: int, k: int) -> float:
            return (xs[i] - xs[k]) ** 2 + (ys[i] - ys[k]) ** 2

        best, pair = -1.0, (0, 1)
        j = 1
        for i in range(h):
            ni = (i + 1) % h
            # Advance the antipodal vertex while it moves away from edge (i, ni).
            while twice_area(i, ni, (j + 1) % h) > twice_area(i, ni, j):
                j = (j + 1) % h
            for k in (i, ni):
                d = dist2(k, j)
                if d > best:
                    best, pair = d, (k, j)
        p, q = hull[pair[0]], hull[pair[1]]
    # Order the pair so the axis direction does not depend on the hull's start.
    if (q[0], q[1]) < (p[0], p[1]):
        p, q = q, p
    return p, q


def _paper_fit(pts: FloatArray) -> Ellipse:
    # Step 1: the long axis is the farthest pair of points; its midpoint is
    # the centre.
    p, q = _farthest_pair(pts)
    centre = 0.5 * (p + q)
    a = 0.5 * float(np.hypot(*(q - p)))
    axis_angle = math.atan2(q[1] - p[1], q[0] - p[0])
    c, s = math.cos(axis_angle), math.sin(axis_angle)
    d = pts - centre
    u = c * d[:, 0] + s * d[:, 1]
    v = -s * d[:, 0] + c * d[:, 1]

    # Step 2: the short axis is perpendicular through the centre; its
    # half-length on each side is read from the points near that line. Each
    # point of the band gives b through the ellipse equation with the known a,
    # so a band of finite width adds no bias; the median resists stray points.
    # A side without points is mirrored from the other (the paper's p'_{k+1}).
    width = MINOR_BAND_FRACTION * a
    while True:
        band = np.abs(u) <= width
        if np.any(band & (v != 0.0)) or width >= a:
            break
        width *= 2.0
    ok = band & (np.abs(u) < a)
    b_i = np.abs(v[ok]) / np.sqrt(1.0 - (u[ok] / a) ** 2)
    sides = [b_i[v[ok] > 0], b_i[v[ok] < 0]]
    halves = [float(np.median(x)) for x in sides if len(x)]
    if not halves:
        raise ValueError("fit_ellipse: no point lies off the long axis; the points are (nearly) collinear")
    b = float(np.mean(halves))
    if not b > 0:
        raise ValueError("fit_ellipse: the short axis came out zero; the points are (nearly) collinear")
    a_, b_ = max(a, b), min(a, b)

    # Step 3: with the centre and both axes fixed, the ellipse is turned about
    # its centre through every orientation from -pi/2 to pi/2 in steps of
    # pi/180, keeping the one with the least sum of exact distances. Step 1
    # already suggests an orientation, but on an occluded slice the farthest
    # pair need not be the true major axis; the search lets the data choose
    # (and, on a complete slice, lands within half a degree of step 1).
    thetas = -math.pi / 2 + math.pi / ROTATION_STEPS * np.arange(ROTATION_STEPS)
    ct, st = np.cos(thetas)[:, None], np.sin(thetas)[:, None]
    uu = ct * d[:, 0] + st * d[:, 1]
    vv = -st * d[:, 0] + ct * d[:, 1]
    dist, _, _ = _foot_local(uu, vv, a_, b_)
    best = float(thetas[int(np.argmin(dist.sum(axis=1)))])
    return _make_ellipse(centre[0], centre[1], a_, b_, best, pts, "paper")


# ----------------------------------------------------------------------------------
# The geometric fit
# ----------------------------------------------------------------------------------


def _conic_to_ellipse(coef: FloatArray) -> tuple[float, float, float, float, float] | None:
    A, B, C, D, E, F = (float(x) for x in coef)
    if not 4.0 * A * C - B * B > 0.0:
        return None
    M = np.array([[2 * A, B], [B, 2 * C]])
    cx, cy = np.linalg.solve(M, [-D, -E])
    f0 = F + 0.5 * (D * cx + E * cy)
    Q = np.array([[A, B / 2], [B / 2, C]])
    if f0 > 0:  # make the quadratic form positive definite and its value -1 on the curve
        Q, f0 = -Q, -f0
    lam, vec = np.linalg.eigh(Q)
    if not (lam[0] > 0 and f0 < 0):
        return None
    a, b = math.sqrt(-f0 / lam[0]), math.sqrt(-f0 / lam[1])
    angle = math.atan2(vec[1, 0], vec[0, 0])
    return float(cx), float(cy), a, b, angle


def _direct_fit(pts: FloatArray) -> tuple[float, float, float, float, float] | None:
    """Direct least-squares ellipse (Fitzgibbon's constraint 4AC - B² = 1,
    solved in Halir and Flusser's numerically stable block form) on points
    centred and scaled for conditioning."""
    m = pts.mean(axis=0)
    scale = float(np.sqrt(np.mean(np.sum((pts - m) ** 2, axis=1))))
    x, y = ((pts - m) / scale).T
    D1 = np.c_[x * x, x * y, y * y]
    D2 = np.c_[x, y, np.ones_like(x)]
    S1, S2, S3 = D1.T @ D1, D1.T @ D2, D2.T @ D2
    try:
        T = -np.linalg.solve(S3, S2.T)
    except np.linalg.LinAlgError:
        return None
    M = S1 + S2 @ T
    M = np.array([M[2] / 2, -M[1], M[0] / 2])  # C1^-1 M for the constraint matrix C1
    w, V = np.linalg.eig(M)
    V = np.real(V)
    cond = 4 * V[0] * V[2] - V[1] ** 2
    good = np.flatnonzero(cond > 0)
    if len(good) == 0:
        return None
    a1 = V[:, good[0]]
    coef = np.r_[a1, T @ a1]
    out = _conic_to_ellipse(coef)
    if out is None:
        return None
    cx, cy, a, b, angle = out
    return m[0] + scale * cx, m[1] + scale * cy, scale * a, scale * b, angle


def _circle_fit(pts: FloatArray) -> tuple[float, float, float]:
    """Circle by least squares on geometric distances (algebraic start, then
    Gauss-Newton): unbiased on a half-covered noise-free arc, unlike the
    centroid."""
    m = pts.mean(axis=0)
    d = pts - m
    A = np.c_[d, np.ones(len(d))]
    rhs = np.sum(d * d, axis=1)
    sol, *_ = np.linalg.lstsq(A, rhs, rcond=None)
    c = sol[:2] / 2
    r = math.sqrt(max(sol[2] + c @ c, 0.0))
    for _ in range(30):
        diff = d - c
        rho = np.hypot(diff[:, 0], diff[:, 1])
        rho = np.where(rho > 0, rho, 1e-300)
        res = rho - r
        J = np.c_[-diff / rho[:, None], -np.ones(len(d))]
        step, *_ = np.linalg.lstsq(J, -res, rcond=None)
        c = c + step[:2]
        r = r + step[2]
        if np.max(np.abs(step)) < 1e-13 * max(abs(r), 1e-12):
            break
    return float(m[0] + c[0]), float(m[1] + c[1]), abs(float(r))


def _geometric_fit(pts: FloatArray, loss: str, f_scale: float | None) -> Ellipse:
    m = pts.mean(axis=0)
    local = pts - m  # georeferenced offsets would cost the fit its precision
    start = _direct_fit(local)
    if start is None or not all(np.isfinite(start)):
        # The direct fit found no ellipse (short or noisy arcs can give a
        # hyperbola): start from the paper's fit instead.
        e0 = _paper_fit(local)
        start = (e0.centre[0], e0.centre[1], e0.a, e0.b, e0.angle)
    try:
        (cx, cy, a, b, th), _, _, _ = _core.fit_ellipse_geometric(np.ascontiguousarray(local), list(start), loss=loss,
                                                                  f_scale=f_scale)
    except ValueError as e:
        raise ValueError(f"fit_ellipse: {e}") from None
    return _make_ellipse(cx + m[0], cy + m[1], a, b, th, pts, "geometric")


def fit_ellipse(
    xy: npt.ArrayLike,
    method: FitMethod = "paper",
    *,
    loss: Literal["linear", "soft_l1", "huber", "cauchy", "arctan"] = "linear",
    f_scale: float | None = None,
) -> Ellipse:
    """Fits an ellipse to the points of one slice component.

    ``method="paper"`` follows Section 2.2.2 of the seed paper:

    1. The long axis is the farthest pair of points (found on the convex
       hull); ``a`` is half its length and its midpoint is the centre.
    2. The short axis is perpendicular to it through the centre. Each point
       within ``MINOR_BAND_FRACTION * a`` of that line gives
       ``b = |v| / sqrt(1 - u²/a²)`` (its coordinates ``u`` along and ``v``
       across the long axis); the median is taken on each side and the two
       sides averaged, or the one side used alone when the other has no
       points (the paper's mirrored endpoint ``p'_{k+1}``).
    3. The rotation: the paper turns the ellipse of step 1-2 about its centre
       from ``-pi/2`` to ``pi/2`` in steps of ``pi/180`` and keeps the angle
       with the least sum of exact point-to-ellipse distances (the Lagrange
       condition of its Equation (8), solved exactly here). Read literally,
       the angle of step 1 is then only used to place the short axis of step
       2: centre and axes stay fixed and all 180 orientations are tried, so
       the result's ``angle`` lies on the 1-degree grid (within half a degree
       of the true one on a complete ellipse). This lets the data override
       step 1 when occlusion hid the true major axis.

    Its limits follow from step 1: a gap over an end of the major axis
    shortens the farthest pair, so ``a`` (and the centre) are then wrong, and
    range noise lengthens it (the farthest pair picks the outermost noise).

    ``method="geometric"``: a direct least-squares ellipse (Fitzgibbon et al.
    1999 in the block form of Halir and Flusser 1998), then the centre, axes
    and angle refined by Levenberg-Marquardt on the exact signed orthogonal
    distances (analytic Jacobian), in the core (``vdt::ellipse::fit_geometric``:
    a few microseconds to a millisecond per slice). ``loss`` other than
    ``"linear"`` makes it robust to stray points (the losses of
    ``scipy.optimize.least_squares``, by iterative reweighting); ``f_scale``
    (m) is the residual beyond which points are down-weighted, by default
    1.4826 times the median absolute deviation of the starting residuals.

    Args:
        xy: Points ``(n, 2)`` in metres, ``n >= 5``.
        method: ``"paper"`` or ``"geometric"``.
        loss: Loss of the geometric refinement (as in ``scipy.optimize.least_squares``).
        f_scale: Soft threshold of a robust loss (m).

    Returns:
        The :class:`Ellipse`, with the rms of the exact distances.

    Raises:
        ValueError: fewer than 5 points, NaN or inf, collinear points, an
            unknown method.
        TypeError: non-numeric points.
    """
    if method not in ("auto", "paper", "geometric", "circle"):
        raise ValueError(f'method must be "auto", "paper", "geometric" or "circle", got {method!r}')
    if loss not in ("linear", "soft_l1", "huber", "cauchy", "arctan"):
        raise ValueError(f"unknown loss {loss!r}; use linear, soft_l1, huber, cauchy or arctan")
    if f_scale is not None and not (np.isfinite(f_scale) and f_scale > 0):
        raise ValueError(f"f_scale must be a positive length in metres, got {f_scale!r}")
    pts = _finite_points(xy, 5, "an ellipse fit")
    _check_not_collinear(pts, "fit_ellipse")
    if method == "paper":
        # Work about the mean so georeferenced coordinates keep their precision.
        m = pts.mean(axis=0)
        e = _paper_fit(pts - m)
        return _make_ellipse(e.centre[0] + m[0], e.centre[1] + m[1], e.a, e.b, e.angle, pts, "paper")
    return _geometric_fit(pts, loss, f_scale)


# ----------------------------------------------------------------------------------
# Completeness
# ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Completeness:
    """How completely the points of a slice cover its outline.

    Attributes:
        centre: The centre angles are measured around ``(x, y)`` (m).
        radius: Mean radius of the outline about ``centre`` (m): the fitted
            circle's radius, or the median distance of the points to a given
            centre.
        n_points: Number of points.
        coverage: Fraction of the full turn covered by recorded points: one
            minus the angular gaps that are uncovered (passable by the
            detector, or wider than ``max(COVERAGE_MIN_GAP_DEG,
            COVERAGE_STEP_FACTOR * median step)``), over 360 degrees.
        largest_gap_deg: Angle (degrees) of the gap, between points
            neighbouring in angle, whose chord is longest.
        largest_gap_chord: That chord (m): the distance between the two
            points bounding the gap.
        largest_gap: That gap as ``(start, end)`` (radians, counter-clockwise,
            ``start`` in ``[0, 2 pi)``, ``end = start + width``).
        detector_diameter: ``2 (detector_radius + point_radius)`` (m), the
            widest gap the tape's detector cannot pass.
        gap_passable: True if some gap's chord exceeds ``detector_diameter``
            (the tape would report the slice ``closed=False``), and so does
            its opening: the width ``2 rho sin(angle / 2)`` of the empty wedge
            at the nearer bounding point's radius ``rho``. The second test
            keeps points on either side of a flange or a bay, neighbours in
            angle but not along the outline, from counting as a gap.
        passable_gaps: Every such gap as ``(start, end)`` (radians, as above).
        density: Points per metre of recorded outline,
            ``n_points / (coverage * 2 pi radius)``.
        grade: ``"ideal"`` (no passable gap and coverage >=
            ``IDEAL_MIN_COVERAGE``), ``"medium"`` (coverage >=
            ``MEDIUM_MIN_COVERAGE``) or ``"low"``.
    """

    centre: tuple[float, float]
    radius: float
    n_points: int
    coverage: float
    largest_gap_deg: float
    largest_gap_chord: float
    largest_gap: tuple[float, float]
    detector_diameter: float
    gap_passable: bool
    passable_gaps: tuple[tuple[float, float], ...]
    density: float
    grade: Grade

    @property
    def ideal(self) -> bool:
        """``grade == "ideal"``."""
        return self.grade == "ideal"


@dataclass(frozen=True)
class _Gaps:
    start: FloatArray  # angle of the point opening each gap, radians in [0, 2 pi)
    width: FloatArray  # angular width, radians
    chord: FloatArray  # m
    opening: FloatArray  # m, width of the empty wedge at the nearer bounding point's radius
    first: npt.NDArray[np.intp]  # index of the point opening the gap (counter-clockwise)
    second: npt.NDArray[np.intp]  # index of the point closing it


def _angular_gaps(pts: FloatArray, centre: tuple[float, float]) -> _Gaps:
    ang = np.mod(np.arctan2(pts[:, 1] - centre[1], pts[:, 0] - centre[0]), 2.0 * np.pi)
    order = np.argsort(ang, kind="stable")
    sa = ang[order]
    nxt = np.roll(order, -1)
    width = np.diff(np.r_[sa, sa[0] + 2.0 * np.pi])
    chord = np.hypot(*(pts[nxt] - pts[order]).T)
    rho = np.hypot(pts[:, 0] - centre[0], pts[:, 1] - centre[1])
    opening = 2.0 * np.minimum(rho[order], rho[nxt]) * np.sin(0.5 * np.minimum(width, np.pi))
    return _Gaps(sa, width, chord, opening, order, nxt)


def _passable(gaps: _Gaps, diameter: float) -> npt.NDArray[np.bool_]:
    # Neighbours in angle need not be neighbours along the outline: on either
    # side of a buttress flange or a deep bay they sit at nearly the same
    # angle with a long chord between them, and no empty wedge the detector
    # could enter. A gap is passable only if the empty wedge itself, measured
    # at the nearer point's radius, is wider than the detector.
    return (gaps.chord > diameter) & (gaps.opening > diameter)


def _detector(pts: FloatArray, detector_radius: float | None, point_radius: float) -> dict[str, float]:
    if detector_radius is not None and not (np.isfinite(detector_radius) and detector_radius > 0):
        raise ValueError(f"detector_radius must be a positive length in metres, got {detector_radius!r}")
    return default_params(pts, detector_radius=detector_radius, point_radius=point_radius)


def _uncovered(gaps: _Gaps, passable: npt.NDArray[np.bool_]) -> npt.NDArray[np.bool_]:
    # a gap is missing outline when the detector can pass it, or when it is
    # wider than the slice's ordinary spacing allows (COVERAGE_MIN_GAP_DEG,
    # COVERAGE_STEP_FACTOR)
    threshold = max(math.radians(COVERAGE_MIN_GAP_DEG), COVERAGE_STEP_FACTOR * float(np.median(gaps.width)))
    return passable | (gaps.width > threshold)


def _grade(pts: FloatArray, centre: tuple[float, float], radius: float, params: dict[str, float]) -> tuple[Completeness, _Gaps]:
    gaps = _angular_gaps(pts, centre)
    diameter = 2.0 * (params["detector_radius"] + params["point_radius"])
    passable = _passable(gaps, diameter)
    uncovered = _uncovered(gaps, passable)
    coverage = float(np.clip(1.0 - gaps.width[uncovered].sum() / (2.0 * np.pi), 0.0, 1.0))
    k = int(np.argmax(gaps.chord))
    grade: Grade
    if not passable.any() and coverage >= IDEAL_MIN_COVERAGE:
        grade = "ideal"
    elif coverage >= MEDIUM_MIN_COVERAGE:
        grade = "medium"
    else:
        grade = "low"
    outline = coverage * 2.0 * np.pi * radius

    def interval(i: int) -> tuple[float, float]:
        return float(gaps.start[i]), float(gaps.start[i] + gaps.width[i])

    comp = Completeness(
        centre=(float(centre[0]), float(centre[1])),
        radius=float(radius),
        n_points=len(pts),
        coverage=coverage,
        largest_gap_deg=math.degrees(float(gaps.width[k])),
        largest_gap_chord=float(gaps.chord[k]),
        largest_gap=interval(k),
        detector_diameter=diameter,
        gap_passable=bool(passable.any()),
        passable_gaps=tuple(interval(i) for i in np.flatnonzero(passable)),
        density=float(len(pts) / outline) if outline > 0 else 0.0,
        grade=grade,
    )
    return comp, gaps


def completeness(
    xy: npt.ArrayLike,
    *,
    detector_radius: float | None = None,
    centre: tuple[float, float] | None = None,
    point_radius: float = 0.0005,
) -> Completeness:
    """Grades how completely a slice component's points cover its outline.

    The provisional centre is, unless given, the centre of a circle fitted by
    least squares on geometric distances: on a noise-free arc it is exact
    however little of the turn is covered (the centroid of the points is
    pulled toward the visible side). Points are sorted by angle around it and
    the gaps between angular neighbours are measured: in angle, and by the
    chord between the two points bounding them, which is what the tape's
    detector has to pass through.

    Args:
        xy: Points ``(n, 2)`` in metres, ``n >= 3``.
        detector_radius: The tape's detector radius (m); default the tape's own
            rule (:func:`vdt.tape.default_params`).
        centre: Centre ``(x, y)`` (m) to measure angles around.
        point_radius: Radius of each point's disc in the tape (m).

    Returns:
        The :class:`Completeness`; see its attributes for the definitions and
        the module constants for the class thresholds.

    Raises:
        ValueError: fewer than 3 points, NaN or inf, collinear points, a
            non-positive detector radius.
    """
    pts = _finite_points(xy, 3, "completeness")
    _check_not_collinear(pts, "completeness")
    params = _detector(pts, detector_radius, point_radius)
    if centre is None:
        m = pts.mean(axis=0)
        cx, cy, radius = _circle_fit(pts - m)
        c = (cx + m[0], cy + m[1])
    else:
        c = (float(centre[0]), float(centre[1]))
        if not (np.isfinite(c[0]) and np.isfinite(c[1])):
            raise ValueError(f"centre must be finite (x, y) in metres, got {centre!r}")
        radius = float(np.median(np.hypot(pts[:, 0] - c[0], pts[:, 1] - c[1])))
    return _grade(pts, c, radius, params)[0]


# ----------------------------------------------------------------------------------
# Gap filling
# ----------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class FilledSlice:
    """A slice with its passable gaps closed by synthetic boundary points.

    Attributes:
        points: ``(n + m, 2)`` points (m): the ``n`` recorded ones first,
            unchanged and in their order, then the ``m`` synthetic ones.
        synthetic: Boolean mask, True for the synthetic points.
        ellipse: The fitted ellipse the synthetic points lie on (apart from
            the short links from each gap's last recorded point to its
            breakpoint).
        completeness: The slice's :class:`Completeness` before filling,
            measured around the ellipse's centre.
        gaps: The gaps filled, as ``(start, end)`` angles around the
            ellipse's centre (radians, counter-clockwise, ``start`` in
            ``[0, 2 pi)``, ``end = start + width``), from the last recorded
            point before each gap to the first after it.
        spacing: Spacing of the synthetic points (m).
        filled: True if any synthetic point was added.
    """

    points: FloatArray
    synthetic: npt.NDArray[np.bool_]
    ellipse: Ellipse
    completeness: Completeness
    gaps: tuple[tuple[float, float], ...]
    spacing: float
    filled: bool

    @property
    def recorded(self) -> FloatArray:
        """The recorded points, ``points[~synthetic]``."""
        return self.points[~self.synthetic]


def _arc(e: Ellipse, t0: float, t1: float, spacing: float) -> FloatArray:
    """Points along the ellipse from parameter ``t0`` to ``t1 >= t0``, both
    ends included, equally spaced in arc length at most ``spacing`` apart."""
    m = max(64, int(math.ceil((t1 - t0) * 512)))
    t = np.linspace(t0, t1, m + 1)
    p = e.sample(t)
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(p, axis=0).T))]
    k = max(1, int(math.ceil(s[-1] / spacing * 1.02)))  # 2% margin: the dense polygon is shorter than the arc
    return e.sample(np.interp(np.linspace(0.0, s[-1], k + 1), s, t))


def _link(p: FloatArray, q: FloatArray, spacing: float) -> FloatArray:
    """Points strictly between ``p`` and ``q`` on the segment, at most ``spacing`` apart."""
    k = int(math.ceil(float(np.hypot(*(q - p))) / spacing))
    if k <= 1:
        return np.empty((0, 2))
    f = np.arange(1, k)[:, None] / k
    return p + (q - p) * f


def _breakpoint(e: Ellipse, p: FloatArray, t_foot: float, direction: float, buffer: float, limit: float) -> float:
    """Parameter where the ellipse, followed from ``p``'s foot point in
    ``direction`` (+1 counter-clockwise), leaves the buffer of radius
    ``buffer`` around the recorded point ``p`` (the paper's Figure 3e); at
    most ``limit`` radians of parameter away."""
    t = t_foot + direction * np.linspace(0.0, limit, 2049)
    d = np.hypot(*(e.sample(t) - p).T)
    out = np.flatnonzero(d >= buffer)
    return float(t[out[0]]) if len(out) else float(t_foot + direction * limit)


def _fill_round(pts: FloatArray, gaps: _Gaps, todo: npt.NDArray[np.intp], e: Ellipse, spacing: float,
                buffer: float) -> list[FloatArray]:
    """Synthetic points closing the gaps ``todo`` of ``pts``."""
    two_pi = 2.0 * np.pi
    ends = np.unique(np.r_[gaps.first[todo], gaps.second[todo]])
    t_end = dict(zip(ends.tolist(), e.parameter_of(pts[ends]).tolist()))

    # Parameter of a polar angle around the centre (for the check on the
    # feet's order): the point at polar angle phi has tan t = (a/b) tan phi'.
    def t_of_polar(phi: float) -> float:
        ph = phi - e.angle
        return math.atan2(e.a * math.sin(ph), e.b * math.cos(ph))

    pieces: list[FloatArray] = []
    for g in todo:
        i, j = int(gaps.first[g]), int(gaps.second[g])
        p, q = pts[i], pts[j]
        tp = t_end[i]
        tq = tp + float(np.mod(t_end[j] - tp, two_pi))
        expected = float(np.mod(t_of_polar(gaps.start[g] + gaps.width[g]) - t_of_polar(gaps.start[g]), two_pi))
        if tq - tp - expected > np.pi:
            # The feet swapped order (a bounding point far off a poor fit):
            # the counter-clockwise arc would run round the whole ellipse.
            tq -= two_pi
        if tq > tp:
            half = 0.5 * (tq - tp)
            bp = _breakpoint(e, p, tp, +1.0, buffer, half)
            bq = _breakpoint(e, q, tq, -1.0, buffer, half)
            if bq < bp:  # the buffers overlap across a short arc: fill foot to foot
                bp, bq = tp, tq
            arc = _arc(e, bp, bq, spacing)
            pieces += [_link(p, arc[0], spacing), arc, _link(arc[-1], q, spacing)]
        else:
            pieces.append(_link(p, q, spacing))
    return pieces


def fill_gaps(
    xy: npt.ArrayLike,
    *,
    method: FillMethod = "paper",
    detector_radius: float | None = None,
    spacing: float | None = None,
    buffer: float | None = None,
    point_radius: float = 0.0005,
    loss: Literal["linear", "soft_l1", "huber", "cauchy", "arctan"] = "linear",
) -> FilledSlice:
    """Closes every gap of a slice the tape's detector could pass with
    synthetic boundary points along a fitted ellipse (the paper's amelioration).

    1. An ellipse is fitted (:func:`fit_ellipse` with ``method``), or with
       ``method="circle"`` a circle (geometric least squares; the paper's
       Figure 3c draws one). ``method="auto"`` takes the geometric ellipse
       when at least half the outline is recorded and the ellipse is
       plausible (see below), else the circle: on a short arc an ellipse's
       five parameters are barely determined, a circle's three are.
    2. Points are sorted by angle around its centre; a gap between angular
       neighbours the detector could pass (chord and empty wedge both wider
       than its diameter ``2 (detector_radius + point_radius)``, see
       :class:`Completeness`) is filled. So is, on a slice graded low
       (under half its outline recorded) whose points sit on the fitted
       curve (:data:`FILL_MAX_SCATTER`), every gap its coverage counts as
       missing outline (wider than ``COVERAGE_MIN_GAP_DEG`` and
       ``COVERAGE_STEP_FACTOR`` times the median angular step), except
       with ``method="paper"``, which does as the paper does: on a sparse
       slice the tape's detector, derived from the point spacing, is wide
       and passes none of the gaps, and the tape closes round the recorded
       arc alone (a 6.2 cm branch base with ten points over 30 % of its
       outline read 2.6 cm; on the three default simulated plots the
       branch bases' RMSE falls from 0.65 to 0.51 cm, with 262 answers of
       267 instead of 256). A medium slice the tape closes as it is keeps
       its recorded points alone: its measurement stays a measurement. If
       there is no gap to fill (every ideal slice, and any other the tape
       closes as it is) the slice is returned unchanged.
    3. Breakpoints (Figure 3e): from the foot point on the ellipse of the
       last recorded point on each side of the gap, the ellipse is followed
       into the gap until it leaves a buffer of radius ``buffer`` around that
       point; that point of the ellipse is the breakpoint.
    4. Synthetic points are added on the straight link from each bounding
       recorded point to its breakpoint (Figure 3f) and along the ellipse
       between the two breakpoints (Figure 3g), at most ``spacing`` apart.

    When no ``detector_radius`` is given, the gaps are judged again (up to
    ``_FILL_ROUNDS`` times) with the detector the tape would derive from the
    filled slice, which the synthetic points' finer spacing can make smaller
    on a sparse slice. Recorded points are never moved, dropped or reordered.
    A fit whose major axis exceeds ``MAX_AXIS_FACTOR`` times the points'
    extent is refused rather than used to invent metres of boundary.

    Args:
        xy: Points ``(n, 2)`` in metres, ``n >= 5``.
        method: ``"paper"``, ``"geometric"``, ``"circle"`` or ``"auto"``.
        detector_radius: The detector the slice will be measured with (m);
            default the tape's own rule (:func:`vdt.tape.default_params`).
        spacing: Spacing of the synthetic points (m). Default half the
            smaller of the slice's own spacing (``default_params``) and the
            detector radius: the detector then cannot pass between synthetic
            points even when the tape re-derives a smaller detector from the
            filled slice (its rule never goes below 1.5 times the spacing).
        buffer: Radius of the buffer around a gap's last recorded points (m);
            default the detector radius, at most :data:`BUFFER_MAX_FRACTION`
            of the fitted ellipse's minor semi-axis (the paper's method: the
            detector radius).
        point_radius: Radius of each point's disc in the tape (m).
        loss: Loss of the geometric fit (see :func:`fit_ellipse`).

    Returns:
        The :class:`FilledSlice`.

    Raises:
        ValueError: fewer than 5 points, NaN or inf, collinear points, an
            unknown method, a non-positive radius, spacing or buffer, a
            spacing the detector could pass, or an ellipse longer than
            ``MAX_AXIS_FACTOR`` times the points' extent.
    """
    if method not in ("auto", "paper", "geometric", "circle"):
        raise ValueError(f'method must be "auto", "paper", "geometric" or "circle", got {method!r}')
    pts = _finite_points(xy, 5, "gap filling")
    _check_not_collinear(pts, "fill_gaps")
    params = _detector(pts, detector_radius, point_radius)
    R = params["detector_radius"]
    diameter = 2.0 * (R + params["point_radius"])
    if spacing is None:
        spacing = 0.5 * min(params["spacing"], R) if params["spacing"] > 0 else 0.5 * R
    elif not (np.isfinite(spacing) and 0 < spacing < diameter):
        raise ValueError(f"spacing must be positive and below the detector's diameter {diameter:.4g} m, got {spacing!r}")
    paper = method == "paper"
    buffer_given = buffer is not None
    if buffer is None:
        buffer = R
    elif not (np.isfinite(buffer) and buffer > 0):
        raise ValueError(f"buffer must be a positive length in metres, got {buffer!r}")

    p0, p1 = _farthest_pair(pts - pts.mean(axis=0))
    extent = float(np.hypot(*(p1 - p0)))

    def circle() -> Ellipse:
        cx, cy, r = _circle_fit(pts)
        return _make_ellipse(cx, cy, r, r, 0.0, pts, "circle")

    if method == "circle":
        e = circle()
    else:
        try:
            e = fit_ellipse(pts, "geometric" if method == "auto" else method, loss=loss)
        except ValueError:
            if method != "auto":
                raise
            e = circle()
    radius = float(np.median(np.hypot(pts[:, 0] - e.centre[0], pts[:, 1] - e.centre[1])))
    comp, gaps = _grade(pts, e.centre, radius, params)
    if method == "auto" and e.method != "circle" and (comp.grade == "low" or 2.0 * e.a > MAX_AXIS_FACTOR * extent):
        e = circle()
        radius = float(np.median(np.hypot(pts[:, 0] - e.centre[0], pts[:, 1] - e.centre[1])))
        comp, gaps = _grade(pts, e.centre, radius, params)
    to_fill = _passable(gaps, diameter)
    if comp.grade == "low" and not paper and e.rms <= FILL_MAX_SCATTER * e.b:
        to_fill = _uncovered(gaps, to_fill)
    todo = np.flatnonzero(to_fill)
    if len(todo) == 0:
        return FilledSlice(pts, np.zeros(len(pts), dtype=bool), e, comp, (), float(spacing), False)
    if not (buffer_given or paper):
        buffer = min(buffer, BUFFER_MAX_FRACTION * e.b)
    if 2.0 * e.a > MAX_AXIS_FACTOR * extent:
        raise ValueError(
            f"fill_gaps: the {method} ellipse (major axis {2 * e.a:.3g} m) is more than {MAX_AXIS_FACTOR:g} times "
            f"the recorded points' extent ({extent:.3g} m); {comp.coverage:.0%} of the outline is recorded "
            f"(grade {comp.grade!r}), too little to close its gaps reliably"
            + ("; try method='paper'" if method == "geometric" else "")
        )

    pieces: list[FloatArray] = []
    filled: list[tuple[float, float]] = []
    current = pts
    for _round in range(_FILL_ROUNDS):
        pieces_round = _fill_round(current, gaps, todo, e, spacing, buffer)
        filled += [(float(gaps.start[g]), float(gaps.start[g] + gaps.width[g])) for g in todo]
        pieces += pieces_round
        if detector_radius is not None:
            break
        # The tape re-derives its detector from the filled slice, and the
        # synthetic points' finer spacing can make it smaller than the one
        # the gaps were judged with (on sparse slices, where the spacing sets
        # it): gaps it could now pass are filled too.
        current = np.concatenate([pts, *pieces])
        params = default_params(current, point_radius=point_radius)
        diameter = 2.0 * (params["detector_radius"] + params["point_radius"])
        spacing = min(spacing, 0.5 * params["detector_radius"])
        gaps = _angular_gaps(current, e.centre)
        todo = np.flatnonzero(_passable(gaps, diameter))
        if len(todo) == 0:
            break

    synth = np.concatenate(pieces) if pieces else np.empty((0, 2))
    out = np.concatenate([pts, synth])
    mask = np.r_[np.zeros(len(pts), dtype=bool), np.ones(len(synth), dtype=bool)]
    return FilledSlice(out, mask, e, comp, tuple(filled), float(spacing), bool(len(synth)))
