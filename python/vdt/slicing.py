"""Slicing: the stem axis of one tree and cross-section slices along it
(issue 5, stages 5 and 6).

:func:`stem_axis` follows the stem's wood points up as a smooth 3D curve,
:func:`cut_slices` cuts slabs perpendicular to that curve and projects them
on their planes (so a leaning stem gives circles, not ellipses), and
:func:`components` splits a slice into connected pieces (stem and branch
cuts). Where no smooth curve holds (an upper stem among branches, a
branch), :func:`track` follows the piece slice by slice instead, and
:func:`top_line` steers it past a last fragment to the stem's top. The
branches, found where they leave a measured stem and followed out, are
:mod:`vdt.branches`. All lengths are metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.polynomial import Polynomial

from .pointcloud import points_and_heights, positive_lengths, principal_direction, unit_ray

__all__ = ["StemAxis", "Slice", "stem_axis", "cut_slices", "components", "stem_component", "stem_ring", "centre_radius",
           "axis_points", "axis_and_radii", "top_line", "track", "plane_frame", "piece_at"]

FloatArray = npt.NDArray[np.float64]

#: Height step (m) of the table that maps arc length to height: the axis is
#: smooth, so linear interpolation on 5 mm is far below a millimetre off.
_TABLE_STEP = 0.005


@dataclass(frozen=True, eq=False)
class StemAxis:
    """A smooth stem axis ``x(h), y(h), z = base_z + h``, parametrised by arc length.

    ``h`` is the height of the axis above the ground at the stem base
    (``base_z``, the ground plane under the axis at ``h = 0``); the arc
    length ``s`` runs along the curve from that base point, so ``s >= h``
    with equality for a vertical stem (a stem leaning 10 degrees has
    ``s ~ h / cos(10 deg)``, 1.5 % more). This is the simulator's
    convention too: its stems' ``s`` is arc length from the ground point.

    Attributes:
        x, y: Polynomials of ``h`` (m) giving the axis' horizontal position (m).
        base_z: z of the base point (m).
        h_max: Height (m) of the highest level fitted; beyond it and below 0
            the polynomials are extrapolated.
        levels: ``(m, 4)`` the fitted level centres ``(x, y, z, h)`` (m),
            for diagnostics.
        weights: ``(m,)`` their final robust weights (0: rejected as outliers).
    """

    x: Polynomial
    y: Polynomial
    base_z: float
    h_max: float
    levels: FloatArray
    weights: FloatArray
    _h_table: FloatArray = field(repr=False)
    _s_table: FloatArray = field(repr=False)

    @property
    def length(self) -> float:
        """Arc length (m) from the base (``h = 0``) to ``h_max``."""
        return float(self._s_table[-1])

    def _h(self, s: npt.ArrayLike) -> FloatArray:
        s = np.atleast_1d(np.asarray(s, dtype=float))
        h = np.interp(s, self._s_table, self._h_table)
        # beyond the table, extrapolate with its end slopes (dh/ds) rather than clamp
        lo, hi = s < 0, s > self._s_table[-1]
        if lo.any() or hi.any():
            g0 = (self._h_table[1] - self._h_table[0]) / (self._s_table[1] - self._s_table[0])
            g1 = (self._h_table[-1] - self._h_table[-2]) / (self._s_table[-1] - self._s_table[-2])
            h = np.where(lo, s * g0, h)
            h = np.where(hi, self._h_table[-1] + (s - self._s_table[-1]) * g1, h)
        return h

    def height(self, s: npt.ArrayLike) -> FloatArray:
        """Height ``h`` (m) above the base of the axis points at arc lengths ``s`` (m)."""
        return self._h(s)

    def point(self, s: npt.ArrayLike) -> FloatArray:
        """Axis points ``(n, 3)`` (m) at arc lengths ``s`` (m) from the base."""
        h = self._h(s)
        return np.c_[self.x(h), self.y(h), self.base_z + h]

    def tangent(self, s: npt.ArrayLike) -> FloatArray:
        """Unit tangents ``(n, 3)`` (pointing up the stem) at arc lengths ``s`` (m)."""
        h = self._h(s)
        d = np.c_[self.x.deriv()(h), self.y.deriv()(h), np.ones_like(h)]
        return d / np.linalg.norm(d, axis=1, keepdims=True)


def _level_centre(xy: FloatArray) -> tuple[FloatArray, bool]:
    """Centre (2,) of one band's xy: a geometric circle fit refitted on its
    inliers (branch points in the band would drag a single fit), or the
    median when the fit fails or is implausible. Returns (centre, was_fit)."""
    from .reference import fit_circle

    med = np.median(xy, axis=0)
    if len(xy) < 8:
        return med, False
    span = float(np.max(np.ptp(xy, axis=0)))
    pts = xy
    centre = None
    for _ in range(2):
        try:
            f = fit_circle(pts, method="lm")
        except Exception:  # degenerate (collinear) bands: fall back to the median
            break
        c = np.asarray(f.centre, dtype=float)
        # a scan sees part of the stem: an arc whose fit runs off to a huge
        # circle is no better than the median
        if not (f.converged and np.isfinite(f.radius) and 0 < f.radius < span and np.linalg.norm(c - med) < span):
            break
        centre = c
        dist = np.abs(np.linalg.norm(xy - c, axis=1) - f.radius)
        keep = dist < max(3.0 * 1.4826 * float(np.median(dist)), 0.005)
        if keep.sum() < 8 or keep.all():
            break
        pts = xy[keep]
    return (centre, True) if centre is not None else (med, False)


def stem_axis(
    xyz: npt.ArrayLike,
    height: npt.ArrayLike,
    *,
    step: float = 0.25,
    band: float = 0.1,
    max_height: float | None = None,
    degree: int = 3,
    min_points: int = 10,
) -> StemAxis:
    """Estimates one tree's stem axis from its wood points.

    Every ``step`` metres of height from 0 the points whose height lies
    within ``band / 2`` of the level give a centre (a geometric circle fit
    to their xy, refitted on its inliers, or their median if it fails); then
    ``x(h)`` and ``y(h)`` are fitted to the centres by polynomials of
    ``degree`` by iteratively reweighted least squares (Tukey's biweight), so
    leaning and swept stems are followed while levels spoiled by branches
    or occlusion are down-weighted. The base height is the ground plane
    under the base centre, fitted to ``z - height`` of all points.

    Args:
        xyz: Wood points ``(n, 3)`` of one tree (m).
        height: Their heights above ground ``(n,)`` (m).
        step: Spacing of the levels (m).
        band: Thickness of each level's band (m).
        max_height: Highest level (m); default the highest point. Keep it
            below the crown base: a whorl of branches is not a stem.
        degree: Polynomial degree (lowered if few levels have points).
        min_points: Fewest points for a level to count.

    Returns:
        The :class:`StemAxis`.

    Raises:
        ValueError: Empty, non-finite or mismatched inputs, bad settings, or
            fewer than two levels with ``min_points`` points.
    """
    p, h = points_and_heights(xyz, height)
    positive_lengths(step=step, band=band)
    if degree < 1:
        raise ValueError(f"degree must be at least 1, got {degree}")
    top = float(h.max()) if max_height is None else float(max_height)
    if not np.isfinite(top) or top <= 0:
        raise ValueError(f"max_height must be positive (m), got {max_height}")
    # the base plane: ground is locally planar under one stem's footprint
    A = np.c_[p[:, 0], p[:, 1], np.ones(len(p))]
    plane = np.linalg.lstsq(A, p[:, 2] - h, rcond=None)[0] if len(p) >= 3 else np.array([0.0, 0.0, np.mean(p[:, 2] - h)])

    order = np.argsort(h)
    hs = h[order]
    rows, fitted = [], []
    for lev in np.arange(0.0, top + 1e-9, step):
        a, b = np.searchsorted(hs, [lev - band / 2, lev + band / 2])
        if b - a < min_points:
            continue
        idx = order[a:b]
        c, ok = _level_centre(p[idx, :2])
        rows.append([c[0], c[1], float(np.median(p[idx, 2])), lev])
        fitted.append(ok)
    if len(rows) < 2:
        raise ValueError(f"only {len(rows)} of the height levels every {step} m from 0 to {top:.2f} m hold {min_points} "
                         f"or more points (within {band / 2} m of the level): an axis needs two; give the stem's points "
                         f"over a longer stretch of its height")
    lv = np.array(rows)
    deg = min(degree, len(lv) - 1)
    w = np.where(np.array(fitted), 1.0, 0.5)  # a median centre is biased towards the scanner: trust it less
    x_poly = y_poly = None
    for _ in range(10):
        x_poly = Polynomial.fit(lv[:, 3], lv[:, 0], deg, w=np.sqrt(w))
        y_poly = Polynomial.fit(lv[:, 3], lv[:, 1], deg, w=np.sqrt(w))
        r = np.hypot(lv[:, 0] - x_poly(lv[:, 3]), lv[:, 1] - y_poly(lv[:, 3]))
        # scale floored at 2 mm: centres this close agree within the scan's noise
        scale = max(1.4826 * float(np.median(r)), 0.002)
        u = r / (4.685 * scale)
        w_new = np.where(u < 1, (1 - u * u) ** 2, 0.0) * np.where(np.array(fitted), 1.0, 0.5)
        if (w_new > 0).sum() <= deg:
            break
        if np.allclose(w_new, w, atol=1e-6):
            w = w_new
            break
        w = w_new
    assert x_poly is not None and y_poly is not None
    bx, by = float(x_poly(0.0)), float(y_poly(0.0))
    base_z = float(plane[0] * bx + plane[1] * by + plane[2])

    h_max = float(lv[:, 3].max())
    n = max(2, int(np.ceil(h_max / _TABLE_STEP)) + 1)
    ht = np.linspace(0.0, h_max, n)
    speed = np.sqrt(x_poly.deriv()(ht) ** 2 + y_poly.deriv()(ht) ** 2 + 1.0)
    st = np.r_[0.0, np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(ht))]
    return StemAxis(x_poly, y_poly, base_z, h_max, lv, w, ht, st)


@dataclass(frozen=True, eq=False)
class Slice:
    """One slab of points perpendicular to the stem axis.

    Attributes:
        s: Arc length (m) of its centre along the axis from the base.
        centre: The axis point ``(3,)`` (m).
        tangent: The unit axis tangent ``(3,)``, the slab's normal.
        xy: Points ``(k, 2)`` projected on the slab's plane (m), in the frame
            ``(u, v)`` centred on ``centre``: ``u, v`` are east and north
            rotated with the tangent (the simulator's frame), so a vertical
            stem's slice keeps its map orientation.
        index: ``(k,)`` indices of the points into the ``xyz`` given.
        is_dbh: The slice at breast height.
        u, v: The frame's axes ``(3,)``.
        thickness: The slab's thickness (m) along the tangent.
    """

    s: float
    centre: FloatArray
    tangent: FloatArray
    xy: FloatArray
    index: npt.NDArray[np.intp]
    is_dbh: bool = False
    u: FloatArray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]), repr=False)
    v: FloatArray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]), repr=False)
    thickness: float = 0.05

    def point(self, xy: npt.ArrayLike) -> FloatArray:
        """The 3D point ``(3,)`` (m) of slab coordinates ``xy`` ``(2,)``,
        e.g. a fitted centre."""
        x, y = np.asarray(xy, dtype=float).reshape(2)
        return self.centre + x * self.u + y * self.v


def plane_frame(t: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The in-plane axes ``(u, v)`` of a slice across the unit direction
    ``t``: east and north turned by the smallest rotation taking up to
    ``t`` (Rodrigues), so that slices along a curving axis do not twist
    and a vertical axis keeps east and north."""
    ez = np.array([0.0, 0.0, 1.0])
    k = np.cross(ez, t)
    sn, c = float(np.linalg.norm(k)), float(t[2])
    if sn < 1e-12:
        return np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    k /= sn

    def rot(a: FloatArray) -> FloatArray:
        return a * c + np.cross(k, a) * sn + k * (k @ a) * (1 - c)

    return rot(np.array([1.0, 0.0, 0.0])), rot(np.array([0.0, 1.0, 0.0]))


def cut_slices(
    xyz: npt.ArrayLike,
    height: npt.ArrayLike,
    axis: StemAxis,
    *,
    step: float = 0.5,
    thickness: float = 0.05,
    start: float = 0.5,
    stop: float | None = None,
    dbh_height: float = 1.3,
    max_radius: float | None = None,
) -> list[Slice]:
    """Cuts slabs perpendicular to the stem axis.

    Slabs are centred at arc lengths ``s = start, start + step, ...`` up to
    ``stop`` (default :attr:`StemAxis.length`), plus one at ``dbh_height``
    flagged ``is_dbh`` (if a regular slice falls within 0.1 mm of it, that
    one is flagged instead of adding a duplicate). A slab takes the points
    within ``thickness / 2`` of its plane, measured along the local tangent,
    so the cut of a leaning stem is its true (circular) cross-section.

    Args:
        xyz: Points ``(n, 3)`` (m), usually one tree's wood points.
        height: Their heights above ground ``(n,)`` (m); used only to check
            the inputs match (the slabs follow the axis, not the ground).
        axis: From :func:`stem_axis`.
        step, thickness, start, stop, dbh_height: Arc lengths (m) along the axis.
        max_radius: Keep only points within this distance (m) of the axis
            point; default all (split branch cuts off with :func:`components`).

    Returns:
        The slices in increasing ``s``, empty ones included (``k = 0``).
    """
    p, _ = points_and_heights(xyz, height)
    positive_lengths(step=step, thickness=thickness)
    if not np.isfinite(start) or start < 0:
        raise ValueError(f"start must be a non-negative arc length (m), got {start}")
    end = axis.length if stop is None else float(stop)
    if not np.isfinite(end):
        raise ValueError(f"stop must be finite (m), got {stop}")
    if max_radius is not None:
        positive_lengths(max_radius=max_radius)
    ss = list(np.arange(start, end + 1e-9, step)) if end >= start else []
    flags = [abs(s - dbh_height) < 1e-4 for s in ss]
    if dbh_height is not None and np.isfinite(dbh_height) and not any(flags):
        ss.append(float(dbh_height))
        flags.append(True)
    out = []
    for s, dbh in sorted(zip(ss, flags)):
        c = axis.point(s)[0]
        t = axis.tangent(s)[0]
        u, v = plane_frame(t)
        d = p - c
        sel = np.abs(d @ t) <= thickness / 2
        if max_radius is not None:
            sel &= np.linalg.norm(d, axis=1) <= max_radius
        idx = np.flatnonzero(sel)
        dd = d[idx]
        out.append(Slice(float(s), c, t, np.c_[dd @ u, dd @ v], idx, bool(dbh), u, v, float(thickness)))
    return out


def components(xy: npt.ArrayLike, *, eps: float | None = None, min_samples: int = 5) -> list[npt.NDArray[np.intp]]:
    """Splits a slice into connected pieces by DBSCAN.

    Args:
        xy: Slice points ``(k, 2)`` (m).
        eps: Neighbourhood radius (m). Default three times the median distance
            from a point to its ``min_samples - 1``-th nearest neighbour
            (DBSCAN's k-distance), at least 1.5 cm. Not the nearest-neighbour
            distance: along a scan line points are far closer than between
            lines, so that would break a sparsely scanned stem into pieces;
            the k-distance spans the lines, so a typical outline point is a
            core point and small occlusion gaps are bridged, while a branch
            cut more than a few centimetres off stays apart (within ~15 cm
            of its insertion a branch still touches the stem and merges).
        min_samples: Points within ``eps`` for a core point.

    Returns:
        Index arrays into ``xy``, one per component, largest first (ties by
        first index); DBSCAN's noise points are in none. Empty for no points.
    """
    from . import _core

    q = np.ascontiguousarray(xy, dtype=float)
    if q.ndim != 2 or q.shape[1] != 2:
        raise ValueError(f"xy must have shape (k, 2), got {q.shape}")
    if not np.isfinite(q).all():
        raise ValueError("xy must be finite (no NaN or inf)")
    if min_samples < 1:
        raise ValueError(f"min_samples must be at least 1, got {min_samples}")
    if eps is not None:
        positive_lengths(eps=eps)
    if len(q) == 0:
        return []
    # in the core: the tracker cuts slices one at a time, thousands per
    # plot, and scikit-learn's DBSCAN costs a millisecond or two per call
    # whatever its size (same partition; 35 times faster on a 70-point slice)
    labels, _ = _core.components(q, eps=eps, min_samples=min_samples)
    groups = [np.flatnonzero(labels == k) for k in np.unique(labels) if k >= 0]
    groups.sort(key=lambda g: (-len(g), int(g[0])))
    return groups


def stem_component(xy: npt.ArrayLike, groups: list[npt.NDArray[np.intp]], radius: float, *,
                   min_points: int = 10) -> npt.NDArray[np.intp] | None:
    """The points of a slice that belong to the stem (or branch) the slice
    was cut across, its axis at the origin, from the slice's components
    (:func:`components`).

    The main piece is the component whose inner edge (the 10th percentile
    of its points' distances from the origin) is nearest, if within
    ``2 radius + 5 cm`` (not the nearest centroid: where a branch leaves the
    stem the two are one component, and the branch pulls the centroid
    away). Other components at the same distance from the axis (median
    within 0.6 to 1.4 times the main piece's, plus 1 cm) are parts of the
    same ring that a sparsely scanned side split off, and join it.

    Args:
        xy: Slice points ``(k, 2)`` (m), the axis at ``(0, 0)``.
        groups: Index arrays into ``xy``.
        radius: Expected radius (m) of the piece.
        min_points: Smaller components are not candidates.

    Returns:
        Sorted indices into ``xy``, or None when no component qualifies.
    """
    q = np.asarray(xy, dtype=float)
    dist = np.linalg.norm(q, axis=1)
    best, best_d = None, np.inf
    for k, g in enumerate(groups):
        if len(g) < min_points:
            continue
        d = float(np.percentile(dist[g], 10))
        if d < best_d:
            best, best_d = k, d
    if best is None or best_d > 2.0 * radius + 0.05:
        return None
    m0 = float(np.median(dist[groups[best]]))
    parts = [groups[best]]
    for k, g in enumerate(groups):
        if k == best or len(g) < min_points:
            continue
        m = float(np.median(dist[g]))
        if 0.6 * m0 <= m <= 1.4 * m0 + 0.01:
            parts.append(g)
    return np.sort(np.concatenate(parts))


#: How far beyond the stem's circle :func:`stem_ring` keeps points: its
#: radius times ``1 + RING_SPREAD``, plus :data:`RING_MARGIN` metres or three
#: times the noise read on the ring's inner side, whichever is more.
RING_SPREAD = 0.2
RING_MARGIN = 0.01


def stem_ring(xy: npt.ArrayLike, *, spread: float = RING_SPREAD, margin: float = RING_MARGIN) -> npt.NDArray[np.intp]:
    """The points of a stem piece that lie on the stem's own ring, without
    the branch bases joined to it.

    In the crown a slice cuts the stem where branches leave it, and the
    branch's base is one component with the stem's ring. The tape then
    measures both, and a least-squares circle is pulled out towards the
    branch as well. So the ring is found by RANSAC (:func:`vdt.reference.fit_circle`,
    seeded: the same points give the same ring), which follows the most
    points on one circle, and the points within ``radius (1 + spread) +
    max(margin, 3 sigma)`` of its centre are kept. ``sigma`` is the noise
    read on the ring's inner side (1.4826 times the median depth of the
    points inside the circle): branch bases lie outside it, and on a noisy
    scan (the real ``treeiso/LPine1_demo.laz``, points 1 to 3 cm off their
    ring) a fixed margin would cut the stem's own outer noise, and its
    area with it. On the three simulated rubber plots this took the stem
    sections above the crown base that read more than 15 % of their true
    area too large from 20 / 17 / 17 to 14 / 7 / 8 (10 / 20 / 5 years).

    Where the stem itself is irregular (buttresses, flutes below the crown)
    a circle would cut real wood, so :func:`vdt.pipeline.measure_plot` uses
    this above the crown base only.

    Args:
        xy: The piece's points ``(k, 2)`` (m).
        spread: Fraction of the ring's radius kept beyond it (bark, a stem
            not quite round).
        margin: Least distance (m) kept beyond that, for noise.

    Returns:
        Sorted indices into ``xy``: all of them when no ring is found (fewer
        than 8 points, a fit that does not converge, fewer than 5 points on
        or within the ring).

    Example:
        >>> import numpy as np
        >>> t = np.linspace(0, 2 * np.pi, 120, endpoint=False)
        >>> ring = np.c_[0.06 * np.cos(t), 0.06 * np.sin(t)]
        >>> stub = np.c_[np.linspace(0.065, 0.16, 30), np.tile([-0.02, 0.02], 15)]  # a branch leaving it
        >>> pts = np.r_[ring, stub]
        >>> keep = stem_ring(pts)  # the ring and the stub's first 5 points, up to 7.8 cm out
        >>> len(keep), round(float(pts[keep, 0].max()), 3)
        (125, 0.078)
    """
    from .reference import fit_circle

    q = np.asarray(xy, dtype=float)
    everything = np.arange(len(q))
    if len(q) < 8:
        return everything
    try:
        fit = fit_circle(q, method="ransac")
    except (ValueError, RuntimeError, np.linalg.LinAlgError):
        return everything  # collinear or on one spot: nothing to tell ring from branch by
    if not fit.converged or fit.n_inliers < 5:
        return everything
    d = np.linalg.norm(q - np.asarray(fit.centre), axis=1)
    inner = fit.radius - d[d < fit.radius]
    sigma = 1.4826 * float(np.median(inner)) if len(inner) else 0.0
    keep = np.flatnonzero(d <= fit.radius * (1 + spread) + max(margin, 3.0 * sigma))
    return keep if len(keep) >= 5 else everything


def centre_radius(xy: FloatArray) -> tuple[FloatArray, float]:
    """Centre and radius of a slice piece: a geometric circle fit when it is
    plausible, else the bounding box's centre and half its larger side."""
    from .reference import fit_circle

    lo, hi = xy.min(axis=0), xy.max(axis=0)
    box_c, box_r = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo))
    if len(xy) >= 8:
        try:
            f = fit_circle(xy, method="lm")
            c = np.asarray(f.centre, dtype=float)
            if f.converged and 0 < f.radius < 2 * box_r + 1e-9 and np.linalg.norm(c - box_c) < box_r + 1e-9:
                return c, float(f.radius)
        except Exception:  # collinear or degenerate: the box will do
            pass
    return box_c, box_r


def axis_points(tracked: list[tuple[Slice, npt.NDArray[np.intp]]]) -> FloatArray:
    """The centres ``(k, 3)`` (m) of the pieces :func:`track` followed, in
    the points' coordinates: the axis of the stem or branch it tracked."""
    return axis_and_radii(tracked)[0]


def axis_and_radii(tracked: list[tuple[Slice, npt.NDArray[np.intp]]]) -> tuple[FloatArray, FloatArray]:
    """The centres ``(k, 3)`` (m) of the pieces :func:`track` followed, as
    :func:`axis_points` gives them, and their radii ``(k,)`` (m, from
    :func:`centre_radius`)."""
    if not tracked:
        return np.zeros((0, 3)), np.zeros(0)
    fits = [(sl, *centre_radius(sl.xy[piece])) for sl, piece in tracked]
    return np.array([sl.point(c) for sl, c, _ in fits]), np.array([r for _, _, r in fits])


def top_line(centres: npt.ArrayLike, radii: npt.ArrayLike, *,
             length: float = 3.0) -> tuple[FloatArray, FloatArray, float]:
    """Where a stem goes on above its last sections, to follow it further.

    :func:`track` steers by its last few pieces, and at a stem's top in the
    crown the last piece is often a fragment (a few points of the ring, or
    a twig beside it) whose centre is off by decimetres: the track's
    direction turns with it, and a metre on it cuts beside the stem. So
    the line here is the principal axis of all the centres within
    ``length`` metres of the last one, pointing up; it starts at the last
    centre's foot on that line, with the median radius of the last five.
    :func:`vdt.pipeline.measure_plot` follows stems on from there; over
    three simulated plots per age (90 trees, each measured three times)
    that put the stems' ends within 0.5 m of their true tops for 87 / 90
    / 46 % of trees instead of 70 / 73 / 33 % (5 / 10 / 20 years).

    Args:
        centres: The stem's section centres ``(k, 3)`` (m), lowest first (two at least).
        radii: Their radii ``(k,)`` (m).
        length: How far down from the last centre (m) the line is fitted.

    Returns:
        The start ``(3,)`` (m), the unit direction ``(3,)`` and the radius (m).

    Example:
        >>> import numpy as np
        >>> z = np.arange(8.0, 12.01, 0.5)
        >>> centres = np.c_[0.1 * z, np.zeros_like(z), z]  # a stem leaning 5.7 degrees
        >>> centres[-1, 1] += 0.15  # its last piece a fragment beside it
        >>> lean = np.array([0.1, 0.0, 1.0]) / np.hypot(0.1, 1.0)
        >>> off = lambda d: round(float(np.degrees(np.arccos(d @ lean / np.linalg.norm(d)))))
        >>> start, d, r = top_line(centres, np.full(len(z), 0.06))
        >>> off(d), off(centres[-1] - centres[-3])  # degrees off the stem: the line, the last chord
        (2, 8)
    """
    positive_lengths(length=length)
    c = np.asarray(centres, dtype=float).reshape(-1, 3)
    r = np.asarray(radii, dtype=float).ravel()
    if len(c) < 2 or len(r) != len(c):
        raise ValueError(f"top_line needs two centres or more and a radius for each, got {len(c)} and {len(r)}")
    near = c[np.linalg.norm(c - c[-1], axis=1) <= length]
    d = principal_direction(near) if len(near) >= 2 else c[-1] - c[-2]
    d = d / np.linalg.norm(d)
    if d[2] < 0:
        d = -d
    mid = near.mean(axis=0) if len(near) >= 2 else c[-1]
    return mid + float((c[-1] - mid) @ d) * d, d, float(np.median(r[-5:]))


#: Margin (m) on :func:`track`'s ``max_offset``: a thin branch's centres,
#: read from a few points on one side of its ring, wander by about a
#: centimetre from slice to slice, and its bend changes along it.
OFFSET_MARGIN = 0.03


def piece_at(kd: Any, c_pred: FloatArray, t: FloatArray, u: FloatArray, v: FloatArray, r: float, thickness: float,
             widest: float, narrowest: float) -> tuple[FloatArray, npt.NDArray[np.intp], npt.NDArray[np.intp], FloatArray,
                                                       float, float] | None:
    """:func:`track`'s slab at ``c_pred`` across ``t`` and the piece it
    follows there: the slab's points in the frame ``(u, v)``, their rows
    of ``kd``'s points, the piece (indices into those), its centre and
    radius, and the mean offset (m) of its points along ``t``; None where
    no piece between ``narrowest`` and ``widest`` (m) is found."""
    p = kd.data
    reach = 2.0 * r + 0.1
    idx = np.asarray(kd.query_ball_point(c_pred, np.hypot(reach, thickness / 2)), dtype=np.intp)
    d = p[idx] - c_pred if len(idx) else np.zeros((0, 3))
    along = d @ t
    sel = (np.abs(along) <= thickness / 2) & (np.linalg.norm(d - np.outer(along, t), axis=1) <= reach)
    idx, d, along = idx[sel], d[sel], along[sel]
    xy = np.c_[d @ u, d @ v]
    piece = stem_component(xy, components(xy) if len(xy) else [], r)
    if piece is None:
        return None
    centre2, r_new = centre_radius(xy[piece])
    if r_new > widest:
        # the piece ran into leaves, a twig or a fork: keep only its
        # points near the predicted axis
        near = piece[np.linalg.norm(xy[piece], axis=1) <= 1.5 * r + 0.01]
        if len(near) < 5:
            return None
        centre2, r_new = centre_radius(xy[near])
        if r_new > widest:
            return None
        piece = near
    if r_new < narrowest:
        return None
    return xy, idx, piece, centre2, r_new, float(np.mean(along[piece]))


def _offset(centre: FloatArray, bend: FloatArray, u: FloatArray, v: FloatArray) -> float:
    """How far (m) a piece's centre (in a slab's frame ``u, v``) lies off
    its track's line carried straight on, or carried on bending as it
    bent at the last step (``bend``: that turn over a step, 3D), whichever
    is nearer: a bending branch's next ring is off the straight line by its
    curvature."""
    return min(float(np.hypot(*centre)), float(np.hypot(centre[0] - bend @ u, centre[1] - bend @ v)))


def track(
    xyz: npt.ArrayLike,
    start: npt.ArrayLike,
    direction: npt.ArrayLike,
    radius: float,
    *,
    step: float = 0.5,
    thickness: float = 0.05,
    s0: float = 0.0,
    max_slices: int = 200,
    max_misses: int = 1,
    max_growth: float = 1.5,
    max_radius: float = np.inf,
    max_shrink: float = np.inf,
    max_thickness: float | None = None,
    max_widening: float = np.inf,
    max_offset: float = np.inf,
) -> list[tuple[Slice, npt.NDArray[np.intp]]]:
    """Follows a stem (or branch) slice by slice from a known point.

    From ``start`` (an axis point) the next slice is cut ``step`` metres on
    along ``direction``, perpendicular to it, keeping points within
    ``2 radius + 10 cm`` of the predicted axis point; its components are
    found (:func:`components`), the piece being followed is picked
    (:func:`stem_component`), and its centre and radius update the axis
    point, the direction (the mean of the old one and the last move: sweep
    is followed, a single bad centre is not) and the radius. A piece that
    grows beyond ``max_growth`` times the radius (the cut ran into leaves, a
    twig or a fork) is cut down to its points within 1.5 radii of the
    predicted axis, or counts as a miss; so does a piece wider than
    ``max_radius`` (a branch is thickest at its base, and a track that
    widens beyond it has run into something else). A piece narrower than
    the radius over ``max_shrink`` is a fragment, not the ring (a twig
    crossing the slab, or the few points of a ring the wood score kept),
    and counts as a miss too: a stem tapers, it does not halve in a step.
    Nor does it thicken upwards: a piece wider than ``max_widening`` times
    the narrowest of the last three is a miss (in an interlocked crown the
    slabs round a stem's thin top take in the branches round it, a
    neighbour's too, and each step's piece is a little wider).
    Nor does it jump sideways: a piece whose centre lies more than
    ``max_offset`` radii (+ :data:`OFFSET_MARGIN`) off the axis carried on,
    straight or bending as it bent at the last step, is a miss (past a
    branch's last clear ring the slab's nearest piece is often a clump of
    its leaves beside the wood, and a track that takes one turns off the
    branch and soon stops).
    Where a slab holds no piece, it is cut again twice as thick, and again,
    up to ``max_thickness``, before it counts as a miss: an upper stem in
    the crown is seen through gaps in the leaves, a handful of points per
    5 cm. Tracking stops after ``max_misses`` consecutive slices without
    the piece, or after ``max_slices``.

    Use it above the crown base, where a fitted axis is pulled about by
    branches but the stem is still a clear ring in each slice.

    Args:
        xyz: Points ``(n, 3)`` (m), typically one tree's wood points, or a
            :class:`scipy.spatial.cKDTree` of them (built once for many calls).
        start: Axis point ``(3,)`` (m) to start from (not sliced itself).
        direction: Axis direction there ``(3,)``.
        radius: The piece's radius at ``start`` (m).
        step, thickness: Slice spacing and thickness along the axis (m).
        s0: Arc length at ``start``; slices get ``s0 + step``, ``s0 + 2 step``...
        max_slices, max_misses, max_growth: When to stop.
        max_radius: Widest piece (m) taken, whatever the growth.
        max_shrink: Largest factor a piece may narrow by from one slice to
            the next (default: any).
        max_thickness: Thickest slab (m) cut where a thinner one holds no
            piece (default: ``thickness`` only).
        max_widening: Largest factor a piece may be wider by than the
            narrowest of the last three (default: any).
        max_offset: Farthest a piece's centre may lie off the axis carried
            on, in radii of the piece followed, plus :data:`OFFSET_MARGIN`
            (default: anywhere in the slab's reach).

    Returns:
        ``(slice, piece)`` pairs: the :class:`Slice` (all its points, centred
        on the predicted axis point) and the indices into ``slice.xy`` of the
        piece followed.
    """
    from scipy.spatial import cKDTree

    kd = xyz if isinstance(xyz, cKDTree) else None
    p = kd.data if kd is not None else np.asarray(xyz, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"xyz must have shape (n, 3), got {p.shape}")
    c, t = unit_ray(start, direction)
    positive_lengths(radius=radius, step=step, thickness=thickness)
    out: list[tuple[Slice, npt.NDArray[np.intp]]] = []
    if len(p) == 0:
        return out
    if kd is None:
        kd = cKDTree(p)
    thicknesses = [float(thickness)]
    while max_thickness is not None and 2 * thicknesses[-1] <= max_thickness + 1e-9:
        thicknesses.append(2 * thicknesses[-1])
    r, s, misses = float(radius), float(s0), 0
    recent = [r]  # the last three pieces' radii
    turn = np.zeros(3)  # how the direction turned at the last step
    while len(out) < max_slices:
        s += step
        c_pred = c + step * t
        u, v = plane_frame(t)
        found = None
        for th in thicknesses:
            found = piece_at(kd, c_pred, t, u, v, r, th, min(max_growth * r, max_radius, max_widening * min(recent)),
                             r / max_shrink)
            if (found is not None and max_offset < np.inf
                    and _offset(found[3], step * turn, u, v) > max_offset * r + OFFSET_MARGIN):
                found = None
            if found is not None:
                break
        if found is None:
            misses += 1
            if misses > max_misses:
                break
            c = c_pred
            continue
        xy, idx, piece, centre2, r_new, shift = found
        if th > thickness:
            # a thicker slab stands where its piece's points are: at a
            # stem's end they fill only its lower part
            s, c_pred = s + shift, c_pred + shift * t
        misses = 0
        sl = Slice(s, c_pred, t, xy, idx, False, u, v, th)
        new_c = sl.point(centre2)
        out.append((sl, piece))
        move = new_c - c
        t_new = t + move / np.linalg.norm(move)
        t_new /= np.linalg.norm(t_new)
        turn, t = t_new - t, t_new
        c, r = new_c, max(r_new, 0.005)
        recent = (recent + [r])[-3:]
    return out
