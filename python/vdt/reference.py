"""The reference methods the tape is compared against: circle, Hough and cylinder fits.

One calling convention for all of them. A *slice* is the 2D points of one
cross-section, ``(n, 2)`` with x, y in metres; a *section* is the 3D points of
a short piece of stem, ``(n, 3)`` with x, y, z in metres (z up).

- :func:`fit_circle` fits a circle to a slice by one of :data:`CIRCLE_METHODS`:

  ``"kasa"``, ``"pratt"``, ``"taubin"``
      Algebraic fits, closed form. Fast and exact on noise-free points; on
      short noisy arcs they are biased towards small circles (Kasa most,
      Taubin least).
  ``"lm"``
      Geometric least squares (the sum of squared distances from the points
      to the circle), Levenberg-Marquardt started from Taubin. Unbiased to
      first order in the noise; the usual "circle fit" of forestry papers.
  ``"ransac"``
      Seeded RANSAC on 3-point circles, then ``"lm"`` on the inliers.
  ``"hough"``
      Hough transform over centre and radius, coarse to fine, with a
      sub-cell refinement of the peak (the centroid of its top votes);
      optionally polished by geometric least squares on the points near it.
  ``"hull"``
      Not a fit: the convex-hull girth. ``diameter`` is hull perimeter / pi,
      what a diameter tape wrapped round the points reads.

- :func:`fit_cylinder` fits a cylinder to a section by geometric least
  squares (``"lsq"``) or RANSAC on point pairs with normals (``"ransac"``),
  and returns its diameter perpendicular to its own axis.

Every method returns a frozen result (:class:`CircleFit`, :class:`CylinderFit`)
with the same fields, so methods can be tabulated side by side. All lengths are
metres; results are deterministic for a given ``seed``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from . import _core
from .pointcloud import check_seed, positive_lengths
from .tape import _as_points

__all__ = [
    "CIRCLE_METHODS",
    "CYLINDER_METHODS",
    "CircleFit",
    "CylinderFit",
    "fit_circle",
    "fit_cylinder",
]

CIRCLE_METHODS: tuple[str, ...] = ("kasa", "pratt", "taubin", "lm", "ransac", "hough", "hull")
"""Method names accepted by :func:`fit_circle`."""

CYLINDER_METHODS: tuple[str, ...] = ("lsq", "ransac")
"""Method names accepted by :func:`fit_cylinder`."""

MAX_EXTENT_M = 15.0
"""Widest plausible slice (m), as in the tape: wider is almost surely millimetres."""

MIN_CIRCLE_POINTS = 3
MIN_CYLINDER_POINTS = 6
"""A cylinder has 5 parameters; one more point leaves a residual to judge the fit by."""

FloatArray = npt.NDArray[np.float64]


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class CircleFit:
    """A circle fitted to a slice (all lengths in metres).

    Attributes:
        centre: Centre ``(x, y)`` in the input's coordinates.
        radius: Radius. For ``method="hull"`` it is girth / (2 pi): the radius
            of the circle whose circumference equals the perimeter of the
            points' convex hull (what a tape reads), and ``centre`` is the
            hull's area centroid.
        rmse: Root-mean-square distance from the points to the circle, over
            the points the fit used (the inliers for ``"ransac"`` and
            ``"hough"``, all points otherwise).
        n_points: Points given.
        n_inliers: Points the final fit used: for ``"ransac"`` those within
            ``threshold`` of the circle, for ``"hough"`` those within ``band``;
            ``n_points`` for the other methods.
        method: The method's name, one of :data:`CIRCLE_METHODS`.
        converged: False if the iterative solver stopped on its iteration
            limit, or RANSAC/Hough found no circle supported by 3 points.
            Closed-form methods are always True.
    """

    centre: tuple[float, float]
    radius: float
    rmse: float
    n_points: int
    n_inliers: int
    method: str
    converged: bool

    @property
    def diameter(self) -> float:
        """``2 * radius`` (m); for ``"hull"``, hull perimeter / pi."""
        return 2.0 * self.radius


@dataclass(frozen=True, eq=False)
class CylinderFit:
    """A cylinder fitted to a stem section (all lengths in metres).

    Attributes:
        point: The point of the axis nearest the centroid of the points
            (the inliers, for RANSAC), shape ``(3,)``.
        axis: Unit direction of the axis, shape ``(3,)``, pointing up
            (``axis[2] >= 0``).
        radius: Radius perpendicular to the axis.
        rmse: Root-mean-square distance from the points used to the surface.
        n_points: Points given.
        n_inliers: Points the final fit used (all for ``"lsq"``).
        method: ``"lsq"`` or ``"ransac"``.
        converged: False if the least-squares solver stopped on its
            iteration limit or RANSAC found no supported cylinder.
    """

    point: FloatArray
    axis: FloatArray
    radius: float
    rmse: float
    n_points: int
    n_inliers: int
    method: str
    converged: bool

    @property
    def diameter(self) -> float:
        """``2 * radius`` (m), perpendicular to the axis."""
        return 2.0 * self.radius

    @property
    def tilt_deg(self) -> float:
        """Angle between the axis and the vertical, degrees (0 for an upright stem)."""
        return math.degrees(math.acos(min(1.0, abs(float(self.axis[2])))))


# --------------------------------------------------------------------------- input checks


def _check_finite(arr: FloatArray, what: str) -> None:
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"point {i} of {what} is not finite ({arr[i].tolist()}); remove NaN/inf coordinates first, "
            f"e.g. {what}[np.isfinite({what}).all(axis=1)]"
        )


def _check_extent(arr: FloatArray, what: str) -> None:
    ext = arr[:, :2].max(axis=0) - arr[:, :2].min(axis=0)
    if ext.max() > MAX_EXTENT_M:
        raise ValueError(
            f"{what} spans {ext[0]:.1f} x {ext[1]:.1f} units horizontally; vdt works in metres and no stem is "
            f"wider than {MAX_EXTENT_M:g} m. If the coordinates are in millimetres or centimetres, divide them "
            f"by 1000 or 100; if this is a whole plot, cut one stem out first"
        )


def _spreads(centred: FloatArray) -> FloatArray:
    """RMS spread of centred points along their principal axes, largest first."""
    return np.linalg.svd(centred, compute_uv=False) / math.sqrt(len(centred))


def _check_spread(centred: FloatArray, what: str, shape: str) -> None:
    s = _spreads(centred)
    # Relative tolerances: georeferenced points (1e5..1e6 m) keep ~1e-10 m after centring.
    if s[0] <= 1e-12:
        raise ValueError(f"all points of {what} lie on one spot; a {shape} needs points around it")
    if s[1] <= 1e-8 * s[0]:
        raise ValueError(
            f"the points of {what} lie on a line; a {shape} needs points around an arc (check that the "
            f"columns are x, y{', z' if shape == 'cylinder' else ''} and not a profile)"
        )


def _centred(points: Any, dims: int) -> tuple[FloatArray, FloatArray]:
    """Checked points (a slice for dims 2, a section for dims 3), centred on
    their mean in float64, and the mean."""
    what, name, fit, least, why = (
        ("the slice", "xy", "circle", MIN_CIRCLE_POINTS, "around the stem") if dims == 2
        else ("the section", "xyz", "cylinder", MIN_CYLINDER_POINTS, "(5 parameters and one to spare)"))
    p = _as_points(points, name, dims=dims)
    if len(p) < least:
        raise ValueError(f"{what} has {len(p)} point(s); a {fit} fit needs at least {least} points {why}")
    _check_finite(p, name)
    _check_extent(p, what)
    # Centre first: algebraic fits square the coordinates, and georeferenced
    # x**2 would swamp the millimetres that matter.
    mean = p.mean(axis=0)
    c = p - mean
    _check_spread(c, what, fit)
    return c, mean


def _slice_points(xy: Any) -> tuple[FloatArray, FloatArray]:
    return _centred(xy, 2)


def _section_points(xyz: Any) -> tuple[FloatArray, FloatArray]:
    return _centred(xyz, 3)


def _take_options(method: str, given: dict[str, Any], defaults: dict[str, Any], fn: str) -> dict[str, Any]:
    unknown = sorted(set(given) - set(defaults))
    if unknown:
        valid = ", ".join(defaults) if defaults else "none"
        raise TypeError(
            f"{fn}(method={method!r}) got unknown option(s) {', '.join(map(repr, unknown))}; "
            f"its options are: {valid}"
        )
    return {**defaults, **given}


def _count(name: str, value: Any, minimum: int = 1) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")


# --------------------------------------------------------------------------- circle fits (on centred points)


def _residuals(p: FloatArray, cx: float, cy: float, r: float) -> FloatArray:
    return np.hypot(p[:, 0] - cx, p[:, 1] - cy) - r


def _scale(p: FloatArray) -> float:
    # Unit RMS radius keeps the algebraic moment matrices O(1) for any stem size.
    return float(math.sqrt(np.mean(np.einsum("ij,ij->i", p, p)))) or 1.0


def _circle_from_algebraic(a: FloatArray, s: float) -> tuple[float, float, float]:
    """Circle of ``a0 z + a1 x + a2 y + a3 = 0`` (z = x² + y², scaled units) in metres."""
    a0, a1, a2, a3 = a
    if abs(a0) < 1e-14 * max(1.0, abs(a1), abs(a2)):
        raise ValueError(
            "the points of the slice lie on a line (the algebraic fit found an infinite circle); "
            "a circle needs points around an arc"
        )
    cx, cy = -a1 / (2 * a0), -a2 / (2 * a0)
    r2 = cx * cx + cy * cy - a3 / a0
    return cx * s, cy * s, math.sqrt(max(r2, 0.0)) * s


def _kasa(p: FloatArray) -> tuple[float, float, float]:
    # Minimises sum (x² + y² + D x + E y + F)², linear in D, E, F.
    s = _scale(p)
    q = p / s
    z = np.einsum("ij,ij->i", q, q)
    A = np.c_[q, np.ones(len(q))]
    (d, e, f), *_ = np.linalg.lstsq(A, -z, rcond=None)
    return _circle_from_algebraic(np.array([1.0, d, e, f]), s)


def _taubin(p: FloatArray) -> tuple[float, float, float]:
    # On centred data the Taubin constraint is 4 mean(z) a0² + a1² + a2² = 1 and
    # the optimal a3 is -mean(z) a0, so the fit is the smallest right singular
    # vector of [(z - mean z) / (2 sqrt(mean z)), x, y].
    s = _scale(p)
    q = p / s
    m = q.mean(axis=0)
    q = q - m
    z = np.einsum("ij,ij->i", q, q)
    zm = z.mean()
    k = 2.0 * math.sqrt(zm)
    _, _, vt = np.linalg.svd(np.c_[(z - zm) / k, q], full_matrices=False)
    b = vt[-1]
    a0 = b[0] / k
    cx, cy, r = _circle_from_algebraic(np.array([a0, b[1], b[2], -zm * a0]), s)
    return cx + m[0] * s, cy + m[1] * s, r


def _pratt(p: FloatArray) -> tuple[float, float, float]:
    # Minimises |Z a|² subject to a1² + a2² - 4 a0 a3 = 1 (a^T B a = 1).
    # With Z^T Z = Y Y (Y = V S V^T) and w = Y a, this is the symmetric
    # eigenproblem Y B^-1 Y w = eta w; the fit is the smallest positive eta.
    s = _scale(p)
    q = p / s
    z = np.einsum("ij,ij->i", q, q)
    Z = np.c_[z, q, np.ones(len(q))]
    if len(q) < 4:
        # Three points: Z has a null space, and its vector is the exact circle.
        return _circle_from_algebraic(np.linalg.svd(Z)[2][-1], s)
    _, sv, vt = np.linalg.svd(Z, full_matrices=False)
    if sv[-1] <= 1e-12 * sv[0]:
        # The points lie exactly on a circle: the null vector is the fit.
        return _circle_from_algebraic(vt[-1], s)
    Y = vt.T @ np.diag(sv) @ vt
    b_inv = np.array([[0, 0, 0, -0.5], [0, 1, 0, 0], [0, 0, 1, 0], [-0.5, 0, 0, 0]])
    _, w = np.linalg.eigh(Y @ b_inv @ Y)
    a = vt.T @ ((vt @ w) / sv[:, None])  # one candidate per column
    # Of the candidates meeting the constraint (a^T B a > 0), the smallest
    # objective. Choosing by the sign of eta instead fails on near-exact
    # points, where the wanted eta is ~1e-20 and may round below zero.
    B = np.array([[0, 0, 0, -2], [0, 1, 0, 0], [0, 0, 1, 0], [-2, 0, 0, 0]], dtype=float)
    q = np.einsum("ik,ij,jk->k", a, B, a)
    obj = np.where(q > 0, np.sum((Z @ a) ** 2, axis=0) / np.where(q > 0, q, 1.0), np.inf)
    return _circle_from_algebraic(a[:, int(np.argmin(obj))], s)


def _lm(p: FloatArray, start: tuple[float, float, float] | None = None,
        max_iter: int = 100) -> tuple[float, float, float, bool]:
    """Geometric least squares; returns (cx, cy, r, converged)."""
    if start is None:
        start = _taubin(p)
    if len(p) == 3:
        # Three points determine the circle, and the algebraic fit is exact.
        return start[0], start[1], start[2], True
    s = _scale(p)
    q = p / s
    t0 = np.array(start) / s
    # in the core: the slicing stage fits every piece it tracks, thousands
    # per plot, where scipy's solver costs a millisecond a call
    (cx, cy, r), _, converged = _core.fit_circle_geometric(np.ascontiguousarray(q), tuple(t0),
                                                           max_evaluations=max_iter)
    return cx * s, cy * s, r * s, converged


def _three_point_circles(a: FloatArray, b: FloatArray, c: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Circumcircles of triangles (a, b, c), each ``(m, 2)``: centres x, y, radius, valid mask."""
    u, v = b - a, c - a
    uu = np.einsum("ij,ij->i", u, u)
    vv = np.einsum("ij,ij->i", v, v)
    d = 2.0 * (u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    # Nearly collinear triples give huge, meaningless circles.
    ok = np.abs(d) > 1e-9 * (uu + vv)
    d = np.where(ok, d, 1.0)
    ox = (v[:, 1] * uu - u[:, 1] * vv) / d
    oy = (u[:, 0] * vv - v[:, 0] * uu) / d
    return a[:, 0] + ox, a[:, 1] + oy, np.hypot(ox, oy), ok


def _best_hypothesis(p: FloatArray, cx: FloatArray, cy: FloatArray, r: FloatArray, ok: FloatArray,
                     threshold: float) -> int:
    """Index of the candidate circle with the most points within ``threshold`` (first on ties)."""
    scores = np.full(len(cx), -1, dtype=np.int64)
    # Chunks bound memory at about 32 MB whatever the number of points.
    step = max(1, 4_000_000 // len(p))
    for i in range(0, len(cx), step):
        sl = slice(i, i + step)
        d = np.hypot(p[None, :, 0] - cx[sl, None], p[None, :, 1] - cy[sl, None])
        scores[sl] = np.where(ok[sl], (np.abs(d - r[sl, None]) < threshold).sum(axis=1), -1)
    return int(np.argmax(scores))


def _ransac(p: FloatArray, threshold: float | None, iterations: int, seed: int, max_iter: int
            ) -> tuple[float, float, float, int, FloatArray, bool]:
    ext = p.max(axis=0) - p.min(axis=0)
    if threshold is None:
        threshold = 0.01 * float(ext.max())
    rng = np.random.default_rng(seed)
    n = len(p)
    idx = rng.integers(0, n, size=(iterations, 3))
    cx, cy, r, ok = _three_point_circles(p[idx[:, 0]], p[idx[:, 1]], p[idx[:, 2]])
    # Candidates far bigger than the slice are arcs of lines, not stems.
    ok &= r < 10.0 * float(ext.max())
    if not ok.any():
        c = _taubin(p)
        return *c, 0, np.zeros(n, dtype=bool), False
    k = _best_hypothesis(p, cx, cy, r, ok, threshold)
    circle = (float(cx[k]), float(cy[k]), float(r[k]))
    inl = np.abs(_residuals(p, *circle)) < threshold
    converged = True
    # Refit on the inliers and re-select them around the refit until the set is stable.
    for _ in range(10):
        if inl.sum() < 3:
            return *circle, int(inl.sum()), inl, False
        *circle, converged = _lm(p[inl], start=circle, max_iter=max_iter)
        new = np.abs(_residuals(p, *circle)) < threshold
        if np.array_equal(new, inl):
            break
        inl = new
    return circle[0], circle[1], circle[2], int(inl.sum()), inl, converged


def _vote(p: FloatArray, gx: FloatArray, gy: FloatArray, r0: float, h: float, nr: int,
          linear: bool) -> FloatArray:
    """Accumulator ``(len(gx), len(gy), nr)``: for every centre node, the histogram of
    point distances in radius bins ``r0 + k h`` (linear-interpolated votes if ``linear``)."""
    nx, ny = len(gx), len(gy)
    dx = p[None, :, 0] - gx[:, None]  # (nx, n)
    dy = p[None, :, 1] - gy[:, None]  # (ny, n)
    d = np.sqrt(dx[:, None, :] ** 2 + dy[None, :, :] ** 2)  # (nx, ny, n)
    t = (d - r0) / h
    cell = np.arange(nx * ny).reshape(nx, ny, 1) * nr
    if linear:
        k = np.floor(t)
        f = t - k
        k = k.astype(np.int64)
        acc = np.zeros(nx * ny * nr)
        for kk, w in ((k, 1.0 - f), (k + 1, f)):
            m = (kk >= 0) & (kk < nr)
            acc += np.bincount((cell + kk)[m], weights=w[m], minlength=nx * ny * nr)
    else:
        k = np.rint(t).astype(np.int64)
        m = (k >= 0) & (k < nr)
        acc = np.bincount((cell + k)[m], minlength=nx * ny * nr).astype(np.float64)
    return acc.reshape(nx, ny, nr)


def _peak_offset(a: FloatArray, i: int, j: int, k: int, w: int = 3, frac: float = 0.7) -> FloatArray:
    """Sub-cell offset of the accumulator peak at ``(i, j, k)``, in cells.

    The centroid of the votes above ``frac`` of the peak within ``w`` cells.
    On an arc the peak is a ridge (centre towards the arc, radius smaller)
    with a flat top that a quadratic fits poorly, but the votes along it are
    symmetric about the true circle, so their centroid finds it. ``w`` and
    ``frac`` were chosen on noise-free and 4 mm-noise full circles and
    120-degree arcs (errors of 0.3 cell median on the arcs)."""
    lo = np.maximum(np.array([i, j, k]) - w, 0)
    blk = a[lo[0]:lo[0] + 2 * w + 1, lo[1]:lo[1] + 2 * w + 1, lo[2]:lo[2] + 2 * w + 1]
    wt = np.clip(blk - frac * a[i, j, k], 0.0, None)
    grid = np.stack(np.meshgrid(*[np.arange(s) for s in blk.shape], indexing="ij"), -1)
    centroid = (grid * wt[..., None]).sum(axis=(0, 1, 2)) / wt.sum()
    return centroid + lo - np.array([i, j, k])


def _subsample(p: FloatArray, m: int) -> FloatArray:
    # A deterministic stride keeps the points spread along the outline.
    return p if len(p) <= m else p[np.linspace(0, len(p) - 1, m).astype(np.int64)]


def _hough(p: FloatArray, cell: float | None, r_min: float | None, r_max: float | None, band: float | None,
           polish: bool, max_points: int) -> tuple[float, float, float, int, FloatArray, bool]:
    lo, hi = p.min(axis=0), p.max(axis=0)
    D = float((hi - lo).max())
    h = 0.01 * D if cell is None else float(cell)
    r_min = 2.0 * h if r_min is None else float(r_min)
    r_max = D if r_max is None else float(r_max)
    if r_max <= r_min:
        raise ValueError(f"r_max ({r_max:g} m) must be larger than r_min ({r_min:g} m)")
    band = 2.0 * h if band is None else float(band)
    # Coarse to fine, zooming 3x per level: cells 9 h over the bounding box
    # grown by 0.75 D (centres of arcs down to about 90 degrees) on at most 400
    # points, then 3 h and h in windows of +-5 cells round the previous peak.
    # One fine accumulator over the whole search box would need ~400x the votes.
    H = 9.0 * h
    margin = 0.75 * D
    gx = np.arange(lo[0] - margin, hi[0] + margin + H, H)
    gy = np.arange(lo[1] - margin, hi[1] + margin + H, H)
    r0 = r_min
    nr = int(math.ceil((r_max - r_min) / H)) + 1
    acc = _vote(_subsample(p, 400), gx, gy, r0, H, nr, linear=False)
    i, j, k = np.unravel_index(int(np.argmax(acc)), acc.shape)
    if acc[i, j, k] < 3:
        return 0.0, 0.0, 0.0, 0, np.zeros(len(p), dtype=bool), False
    cx, cy, r = gx[i], gy[j], r0 + k * H
    span = 5
    last = np.array([span, span, span])
    for level in (1, 2):
        H = H / 3.0
        q = _subsample(p, max_points if level == 2 else min(1000, max_points))
        # On an arc the accumulator has a ridge (centre towards the arc, radius
        # smaller) that is flat at coarse cells, so the previous peak may be off
        # along it: a peak on the window's border moves the window there.
        for _ in range(6):
            off = np.arange(-span, span + 1) * H
            gx, gy = cx + off, cy + off
            r0 = max(r - span * H, 0.5 * h)
            # Votes shared linearly between radius bins, so the peak's shape
            # is smooth enough to interpolate.
            acc = _vote(q, gx, gy, r0, H, 2 * span + 1, linear=True)
            i, j, k = np.unravel_index(int(np.argmax(acc)), acc.shape)
            cx, cy, r = gx[i], gy[j], r0 + k * H
            last = np.array([i, j, k])
            if np.all((last > 0) & (last < 2 * span)) or (k == 0 and r0 == 0.5 * h):
                break
    d = _peak_offset(acc, *last)
    circle = (float(cx + d[0] * h), float(cy + d[1] * h), float(r + d[2] * h))
    inl = np.abs(_residuals(p, *circle)) < band
    converged = bool(inl.sum() >= 3)
    if polish and converged:
        *circle, converged = _lm(p[inl], start=circle)
        inl = np.abs(_residuals(p, *circle)) < band
    return circle[0], circle[1], circle[2], int(inl.sum()), inl, converged


def _hull(p: FloatArray) -> tuple[float, float, float]:
    hull = _core.convex_hull(np.ascontiguousarray(p, dtype=np.float64))
    nxt = np.roll(hull, -1, axis=0)
    perimeter = float(np.sum(np.hypot(*(nxt - hull).T)))
    cross = hull[:, 0] * nxt[:, 1] - nxt[:, 0] * hull[:, 1]
    area = 0.5 * float(cross.sum())
    cx = float(((hull[:, 0] + nxt[:, 0]) * cross).sum()) / (6.0 * area)
    cy = float(((hull[:, 1] + nxt[:, 1]) * cross).sum()) / (6.0 * area)
    return cx, cy, perimeter / (2.0 * math.pi)


_CIRCLE_OPTIONS: dict[str, dict[str, Any]] = {
    "kasa": {},
    "pratt": {},
    "taubin": {},
    "hull": {},
    "lm": {"max_iter": 100},
    "ransac": {"threshold": None, "iterations": 200, "seed": 0, "max_iter": 100},
    "hough": {"cell": None, "r_min": None, "r_max": None, "band": None, "polish": False, "max_points": 2000},
}


def fit_circle(xy: npt.ArrayLike, method: str = "lm", **options: Any) -> CircleFit:
    """Fits a circle to the points of one slice.

    Args:
        xy: Points, shape ``(n, 2)``, x and y in metres (any offset; a third
            column is ignored). At least 3 points, not all on a line.
        method: One of :data:`CIRCLE_METHODS` (see the module docstring).
        **options: Per method (lengths in metres):

            ``"lm"``: ``max_iter=100``, function evaluations of the solver.

            ``"ransac"``: ``threshold=None``, the largest distance from the
            circle of an inlier; default 1 % of the slice's larger bounding-box
            extent (3 mm for a 30 cm stem), about the scale of bark relief and
            scanner noise; pass ``2 * sigma`` or so for noisier data.
            ``iterations=200``, random 3-point samples (enough to draw an
            all-inlier sample with probability 0.999 when a third of the points
            are inliers). ``seed=0``. ``max_iter=100`` for the LS refit on the
            inliers, repeated until the inlier set is stable.

            ``"hough"``: ``cell=None``, the accumulator cell in centre and
            radius; default 1 % of the slice's larger extent (3 mm for a 30 cm
            stem; the peak is then refined to a fraction of a cell).
            Centres are searched within 0.75 extents of the bounding box and
            radii in ``[r_min, r_max]``, default ``[2 cell, extent]``: arcs
            of 90 degrees or more are found. ``band=None``, the distance
            from the circle within which a point counts as an inlier (default
            ``2 * cell``). ``polish=False``: if True, refine the Hough circle
            by geometric least squares on the inliers. ``max_points=2000``,
            the most points voting in the fine pass (an even subsample).

    Returns:
        The fitted circle, in the input's coordinates.

    Raises:
        TypeError: non-numeric points, or an option the method does not take.
        ValueError: wrong shape, fewer than 3 points, NaN/inf, points on one
            spot or on a line, a slice wider than 15 m (not metres?), an
            unknown method, or an invalid option value.

    Example:
        >>> import numpy as np
        >>> t = np.linspace(0, 2 * np.pi, 500, endpoint=False)
        >>> f = fit_circle(np.c_[3 + 0.15 * np.cos(t), 4 + 0.15 * np.sin(t)], method="taubin")
        >>> round(f.diameter, 6), f.n_points
        (0.3, 500)
    """
    if not isinstance(method, str) or method not in CIRCLE_METHODS:
        raise ValueError(f"unknown circle method {method!r}; choose one of {', '.join(CIRCLE_METHODS)}")
    opts = _take_options(method, options, _CIRCLE_OPTIONS[method], "fit_circle")
    p, mean = _slice_points(xy)
    n = len(p)
    n_in = n
    used: FloatArray | None = None
    converged = True
    if method == "kasa":
        cx, cy, r = _kasa(p)
    elif method == "pratt":
        cx, cy, r = _pratt(p)
    elif method == "taubin":
        cx, cy, r = _taubin(p)
    elif method == "lm":
        _count("max_iter", opts["max_iter"])
        cx, cy, r, converged = _lm(p, max_iter=opts["max_iter"])
    elif method == "ransac":
        positive_lengths(allow_none=True, threshold=opts["threshold"])
        _count("iterations", opts["iterations"])
        _count("max_iter", opts["max_iter"])
        check_seed(opts["seed"])
        cx, cy, r, n_in, inl, converged = _ransac(p, opts["threshold"], int(opts["iterations"]), int(opts["seed"]),
                                                  int(opts["max_iter"]))
        used = p[inl]
    elif method == "hough":
        positive_lengths(allow_none=True, **{name: opts[name] for name in ("cell", "r_min", "r_max", "band")})
        _count("max_points", opts["max_points"], minimum=3)
        cx, cy, r, n_in, inl, converged = _hough(p, opts["cell"], opts["r_min"], opts["r_max"], opts["band"],
                                                 bool(opts["polish"]), int(opts["max_points"]))
        used = p[inl]
    else:  # hull
        cx, cy, r = _hull(p)
    pts = p if used is None else used
    rmse = float(np.sqrt(np.mean(_residuals(pts, cx, cy, r) ** 2))) if len(pts) else math.nan
    return CircleFit(
        centre=(float(cx + mean[0]), float(cy + mean[1])),
        radius=float(r),
        rmse=rmse,
        n_points=n,
        n_inliers=int(n_in),
        method=method,
        converged=bool(converged),
    )


# --------------------------------------------------------------------------- cylinder fits (on centred points)


def _frame(u: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Two unit vectors completing ``u`` to an orthonormal frame."""
    a = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(u, a)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(u, e1)


def _axis_distances(p: FloatArray, c: FloatArray, u: FloatArray) -> FloatArray:
    w = p - c
    return np.linalg.norm(w - np.outer(w @ u, u), axis=1)


def _initial_cylinder(p: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """Axis, axis point and radius from PCA and a Taubin circle on the projection.

    The axis is the principal direction whose projection looks most like a
    circle (smallest relative circle rmse), not blindly the longest one: a
    section shorter than about 2.5 radii has its largest spread across the stem."""
    _, _, vt = np.linalg.svd(p, full_matrices=False)
    best: tuple[float, FloatArray, FloatArray, float] | None = None
    for u in vt:
        e1, e2 = _frame(u)
        q = np.c_[p @ e1, p @ e2]
        sp = _spreads(q - q.mean(axis=0))
        if sp[1] <= 1e-8 * sp[0]:
            continue
        cx, cy, r = _taubin(q)
        score = float(np.sqrt(np.mean(_residuals(q, cx, cy, r) ** 2))) / max(r, 1e-300)
        if best is None or score < best[0]:
            best = (score, u, cx * e1 + cy * e2, r)
    assert best is not None  # _check_spread guarantees a non-degenerate projection
    return best[1], best[2], best[3]


def _lsq_cylinder(p: FloatArray, u: FloatArray, c: FloatArray, r: float, max_iter: int
                  ) -> tuple[FloatArray, FloatArray, float, bool]:
    s = max(r, 1e-6)
    q = p / s
    converged = True
    # Two rounds: the tilt is parametrised about the current axis, so a second
    # round around the first answer keeps the parametrisation well conditioned
    # even if the first guess was tens of degrees off.
    for _ in range(2):
        e1, e2 = _frame(u)
        c0 = c / s

        def fun(t: FloatArray, e1: FloatArray = e1, e2: FloatArray = e2, u0: FloatArray = u,
                c0: FloatArray = c0) -> FloatArray:
            ax = u0 + t[2] * e1 + t[3] * e2
            ax = ax / np.linalg.norm(ax)
            return _axis_distances(q, c0 + t[0] * e1 + t[1] * e2, ax) - t[4]

        res = least_squares(fun, np.array([0.0, 0.0, 0.0, 0.0, r / s]), method="lm", x_scale=1.0,
                            xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=max_iter)
        t = res.x
        new_u = u + t[2] * e1 + t[3] * e2
        new_u /= np.linalg.norm(new_u)
        c = (c0 + t[0] * e1 + t[1] * e2) * s
        r = abs(float(t[4])) * s
        converged = bool(res.status > 0)
        turned = float(np.linalg.norm(new_u - u))
        u = new_u
        if turned < 1e-6:
            break
    return u, c, r, converged


def _normals(p: FloatArray, k: int) -> FloatArray:
    from scipy.spatial import cKDTree

    _, nb = cKDTree(p).query(p, k=k)
    nbp = p[nb]  # (n, k, 3)
    nbp = nbp - nbp.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nbp, nbp)
    _, vec = np.linalg.eigh(cov)
    return vec[:, :, 0]  # smallest spread: the surface normal


def _ransac_cylinder(p: FloatArray, threshold: float | None, iterations: int, seed: int, k: int, max_iter: int
                     ) -> tuple[FloatArray, FloatArray, float, FloatArray, bool]:
    n = len(p)
    ext = p[:, :2].max(axis=0) - p[:, :2].min(axis=0)
    if threshold is None:
        threshold = 0.01 * float(ext.max())
    nrm = _normals(p, min(k, n))
    rng = np.random.default_rng(seed)
    ij = rng.integers(0, n, size=(iterations, 2))
    pi, pj, ni, nj = p[ij[:, 0]], p[ij[:, 1]], nrm[ij[:, 0]], nrm[ij[:, 1]]
    # Two surface normals of a cylinder are both perpendicular to its axis.
    ax = np.cross(ni, nj)
    norm = np.linalg.norm(ax, axis=1)
    ok = norm > math.sin(math.radians(5.0))
    ax = ax / np.where(ok, norm, 1.0)[:, None]
    # In the plane perpendicular to the axis, the axis is where the two normal lines cross.
    def perp(v: FloatArray) -> FloatArray:
        return v - np.einsum("ij,ij->i", v, ax)[:, None] * ax

    a, b, w = perp(ni), perp(nj), perp(pj - pi)
    ab = np.einsum("ij,ij->i", a, b)
    aa = np.einsum("ij,ij->i", a, a)
    bb = np.einsum("ij,ij->i", b, b)
    den = aa * bb - ab * ab
    ok &= den > 1e-12
    den = np.where(ok, den, 1.0)
    aw, bw = np.einsum("ij,ij->i", a, w), np.einsum("ij,ij->i", b, w)
    si = (aw * bb - bw * ab) / den
    tj = (aw * ab - bw * aa) / den
    ci = pi + si[:, None] * a
    cj = pj + tj[:, None] * b
    cen = 0.5 * (ci + cj)
    r = 0.5 * (np.linalg.norm(perp(pi - cen), axis=1) + np.linalg.norm(perp(pj - cen), axis=1))
    ok &= (r > 0) & (r < 10.0 * float(ext.max()))
    if not ok.any():
        u, c, rr = _initial_cylinder(p)
        return u, c, rr, np.zeros(n, dtype=bool), False
    scores = np.full(iterations, -1, dtype=np.int64)
    step = max(1, 2_000_000 // n)
    for s0 in range(0, iterations, step):
        sl = slice(s0, s0 + step)
        wv = p[None, :, :] - cen[sl, None, :]
        along = np.einsum("mnj,mj->mn", wv, ax[sl])
        dist = np.sqrt(np.maximum(np.einsum("mnj,mnj->mn", wv, wv) - along ** 2, 0.0))
        scores[sl] = np.where(ok[sl], (np.abs(dist - r[sl, None]) < threshold).sum(axis=1), -1)
    best = int(np.argmax(scores))
    u, c, rr = ax[best], cen[best], float(r[best])
    inl = np.abs(_axis_distances(p, c, u) - rr) < threshold
    converged = True
    for _ in range(10):
        if inl.sum() < MIN_CYLINDER_POINTS:
            return u, c, rr, inl, False
        u, c, rr, converged = _lsq_cylinder(p[inl], u, c, rr, max_iter)
        new = np.abs(_axis_distances(p, c, u) - rr) < threshold
        if np.array_equal(new, inl):
            break
        inl = new
    return u, c, rr, inl, converged


_CYLINDER_OPTIONS: dict[str, dict[str, Any]] = {
    "lsq": {"max_iter": 200},
    "ransac": {"threshold": None, "iterations": 300, "seed": 0, "neighbours": 10, "max_iter": 200},
}


def fit_cylinder(xyz: npt.ArrayLike, method: str = "lsq", **options: Any) -> CylinderFit:
    """Fits a cylinder to the points of a stem section.

    Args:
        xyz: Points, shape ``(n, 3)``, x, y, z in metres (z up; any offset).
            At least 6 points, not all on a line.
        method: ``"lsq"``: least squares on the geometric distance to the
            surface (5 parameters: axis point, axis direction, radius),
            started from the principal axis of the points whose projection is
            most circular and a Taubin circle on that projection.
            ``"ransac"``: seeded RANSAC on pairs of points with normals (the
            axis is perpendicular to both normals and lies where the normal
            lines cross), then ``"lsq"`` on the inliers.
        **options: ``max_iter=200`` (solver evaluations, both methods). For
            ``"ransac"`` also: ``threshold=None``, the largest distance from
            the surface of an inlier, default 1 % of the section's larger
            horizontal extent (3 mm for a 30 cm stem); ``iterations=300``
            point pairs; ``seed=0``; ``neighbours=10`` points per normal
            estimate.

    Returns:
        The fitted cylinder; ``diameter`` is perpendicular to its ``axis``
        and ``tilt_deg`` the axis' angle from vertical.

    Raises:
        TypeError: non-numeric points, or an option the method does not take.
        ValueError: wrong shape, fewer than 6 points, NaN/inf, points on one
            spot or on a line, a section wider than 15 m horizontally (not
            metres?), an unknown method, or an invalid option value.
    """
    if not isinstance(method, str) or method not in CYLINDER_METHODS:
        raise ValueError(f"unknown cylinder method {method!r}; choose one of {', '.join(CYLINDER_METHODS)}")
    opts = _take_options(method, options, _CYLINDER_OPTIONS[method], "fit_cylinder")
    _count("max_iter", opts["max_iter"])
    p, mean = _section_points(xyz)
    n = len(p)
    if method == "lsq":
        u, c, r = _initial_cylinder(p)
        u, c, r, converged = _lsq_cylinder(p, u, c, r, int(opts["max_iter"]))
        used = p
    else:
        positive_lengths(allow_none=True, threshold=opts["threshold"])
        _count("iterations", opts["iterations"])
        _count("neighbours", opts["neighbours"], minimum=3)
        check_seed(opts["seed"])
        u, c, r, inl, converged = _ransac_cylinder(p, opts["threshold"], int(opts["iterations"]), int(opts["seed"]),
                                                   int(opts["neighbours"]), int(opts["max_iter"]))
        used = p[inl]
    if u[2] < 0:
        u = -u
    ref = used.mean(axis=0) if len(used) else np.zeros(3)
    c = c + float((ref - c) @ u) * u
    rmse = float(np.sqrt(np.mean((_axis_distances(used, c, u) - r) ** 2))) if len(used) else math.nan
    point = c + mean
    point.setflags(write=False)
    u = u.copy()
    u.setflags(write=False)
    return CylinderFit(point=point, axis=u, radius=float(r), rmse=rmse, n_points=n, n_inliers=len(used),
                       method=method, converged=bool(converged))
