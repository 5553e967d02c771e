"""Branches: the first-order branches of a measured stem, found where they
leave it and followed out slice by slice (issue 6, the skeleton's
branches).

:func:`branch_seeds` finds where branches leave a measured stem (straight
lines through the points in a shell round its bark) and
:func:`trace_branches` follows each of them out with
:func:`vdt.slicing.track`, reading its base ring, the direction it leaves
in and where its wood ends (:func:`extent_along`, :func:`tip_spread`).
Past a tree's own points, :func:`follow_on` and :func:`tip_points` carry
a traced branch on through the plot's (and ``trace_branches(...,
through=...)`` a track they cut short), :func:`twig_lines` finds the
twigs that leave it, and :func:`passing_traces` tells a neighbour's
branch that merely passes a stem, so that the segmentation can be mended
where crowns interlock. All lengths are metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from . import _core
from .pointcloud import as_kdtree, check_seed, check_threads, positive_lengths, principal_direction, unit_ray
from .slicing import Slice, axis_points, centre_radius, piece_at, plane_frame, track

__all__ = ["BranchSeed", "TracedBranch", "Twig", "extent_along", "tip_spread", "bark_density", "beyond_bark", "branch_seeds",
           "leaving_direction", "trace_branches", "follow_on", "tip_points", "thin_end", "with_thin_end", "end_line",
           "densified", "twig_lines", "passing_traces"]

FloatArray = npt.NDArray[np.float64]


def _near_line(tree: Any, start: FloatArray, t: FloatArray, lo: float, hi: float,
               radius: float) -> tuple[npt.NDArray[np.intp], FloatArray]:
    """The rows of ``tree``'s points within ``radius`` of the line from
    ``start`` along the unit ``t``, between ``lo`` and ``hi`` metres along
    it, and their distances from the line (m)."""
    mid, half = start + 0.5 * (lo + hi) * t, 0.5 * (hi - lo)
    near = np.asarray(tree.query_ball_point(mid, np.hypot(half, radius)), dtype=np.intp)
    rel = tree.data[near] - start
    along = rel @ t
    side = np.linalg.norm(rel - np.outer(along, t), axis=1)
    on = (along >= lo) & (along <= hi) & (side <= radius)
    return near[on], side[on]


def extent_along(
    points: Any,
    start: npt.ArrayLike,
    direction: npt.ArrayLike,
    *,
    radius: float = 0.1,
    step: float = 0.1,
    max_gap: float = 0.2,
    max_length: float = 2.0,
) -> float:
    """How far points go on along a ray: where a tracked branch really ends.

    :func:`~vdt.slicing.track` loses a branch where it thins to a centimetre or two and
    leaves close round it, well before its tip: a slice there has too few
    points for a ring. The points go on, though. From ``start`` (the last
    tracked centre) this walks along ``direction`` in ``step`` metres,
    looking for points within ``radius`` of the ray, and returns how far
    along the ray the farthest of them lies (m), stopping at the first gap
    longer than ``max_gap`` or at ``max_length``. On the simulated 10-year rubber plot adding it to
    the tracked length takes the median branch length from 0.81 to 0.95 of
    the truth.

    Args:
        points: A :class:`scipy.spatial.cKDTree` of the tree's points, or
            the points ``(n, 3)`` themselves (m).
        start: Where to start ``(3,)`` (m).
        direction: Direction ``(3,)``; need not be unit length.
        radius, step, max_gap, max_length: Lengths in metres.

    Returns:
        The distance (m), 0.0 if nothing lies beyond ``start``.

    Example:
        >>> import numpy as np
        >>> x = np.r_[np.arange(0.0, 0.95, 0.02), 1.5]  # a twig, and a leaf 0.5 m on
        >>> line = np.c_[x, np.zeros_like(x), np.zeros_like(x)]
        >>> round(extent_along(line, [0, 0, 0], [1, 0, 0], radius=0.03, step=0.05), 2)
        0.94
    """
    positive_lengths(radius=radius, step=step, max_gap=max_gap, max_length=max_length)
    tree = as_kdtree(points)
    c, t = unit_ray(start, direction)
    reached = 0.0
    for k in range(1, int(round(max_length / step)) + 1):
        d = k * step
        if d - reached > max_gap + radius + 1e-9:
            break
        hit = tree.query_ball_point(c + d * t, radius)
        if hit:
            # the farthest point found, not the probe: a probe a radius
            # past the tip still touches it
            reached = max(reached, min(float(np.max((tree.data[hit] - c) @ t)), max_length))
    return reached


def tip_spread(
    points: Any,
    start: npt.ArrayLike,
    direction: npt.ArrayLike,
    reach: float,
    *,
    window: float = 0.3,
    radius: float = 0.2,
) -> float:
    """How far the points round the end of a line scatter sideways (m).

    The points within ``radius`` of the line from ``start`` along
    ``direction`` and in its last ``window`` metres before ``reach`` (the
    end, e.g. from :func:`extent_along`) are taken; their spread is the
    root mean square of their distances from the line over the square root
    of two: the standard deviation of a round scatter along either axis
    across the line. A branch's leaves scatter round its axis alike in
    every direction, past its tip too, so this also says how far past the
    wood's end they reach: the farthest of a round Gaussian scatter lie
    about twice the spread beyond it (:data:`TIP_SPREAD_SHARE`).

    Args:
        points: A :class:`scipy.spatial.cKDTree` of the points, or the
            points ``(n, 3)`` themselves (m).
        start: Where the line starts ``(3,)`` (m).
        direction: Its direction ``(3,)``; need not be unit length.
        reach: Where along it the points end (m from ``start``).
        window, radius: Lengths (m) of the stretch read and of its reach
            to the sides.

    Returns:
        The spread (m); 0.0 with fewer than five points there.

    Example:
        >>> import numpy as np
        >>> rng = np.random.default_rng(0)
        >>> leaves = np.c_[rng.uniform(0, 1, 4000), rng.normal(0, 0.05, (4000, 2))]
        >>> round(tip_spread(leaves, [0, 0, 0], [1, 0, 0], 1.0), 2)
        0.05
    """
    positive_lengths(window=window, radius=radius)
    tree = as_kdtree(points)
    c, t = unit_ray(start, direction)
    if not np.isfinite(reach):
        raise ValueError(f"reach must be a finite distance (m), got {reach}")
    _, side = _near_line(tree, c, t, float(reach) - window, float(reach), radius)
    if len(side) < 5:
        return 0.0
    return float(np.sqrt(np.mean(side ** 2) / 2))


#: Smallest share of its cluster's points a line of :func:`_lines` holds.
#: Where a neighbour's branch runs through the shell round a stem it joins
#: the stem's branches there into one cluster of thousands of points, of
#: which a thin branch holds a few hundred: at a tenth (before 2026-12-23)
#: such branches had no line and no seed.
LINE_MIN_SHARE = 0.02

#: A line of :func:`_lines` within 25 degrees of an earlier one, its centre
#: within the tolerance of that line, is a strip of the same thick branch
#: (branches of a whorl 15 degrees apart lie 6 cm and more apart where they
#: cross the shell).
SAME_LINE_COS = float(np.cos(np.radians(25.0)))


def _lines(q: FloatArray, tol: float, min_points: int, rng: np.random.Generator,
           trials: int = 200, min_share: float = LINE_MIN_SHARE) -> list[npt.NDArray[np.intp]]:
    """The straight lines in a cluster of points, largest first (RANSAC):
    the indices of the points within ``tol`` of each, a line kept while it
    holds ``min_points`` and ``min_share`` of the cluster; a line along an
    earlier one (:data:`SAME_LINE_COS`) joins it, and one whose points lie
    mostly within ``tol`` of earlier lines' is left out (it runs across
    their fringes where they join)."""
    from scipy.spatial import cKDTree

    rest = np.arange(len(q))
    out: list[npt.NDArray[np.intp]] = []
    fitted: list[tuple[FloatArray, FloatArray]] = []  # each line's centre and direction
    while len(rest) >= max(min_points, 2):
        pts = q[rest]
        n = len(pts)
        # all trials' pairs at once: two distinct points each
        i = rng.integers(n, size=trials)
        j = (i + rng.integers(1, n, size=trials)) % n
        d = pts[j] - pts[i]
        length = np.linalg.norm(d, axis=1)
        ok = length >= 0.1  # two close points say little about a direction
        if not ok.any():
            break
        i, d = i[ok], d[ok] / length[ok, None]
        counts = np.empty(len(i), np.int64)
        step = max(1, 2_000_000 // (3 * n))  # about 50 MB of offsets at a time
        for a in range(0, len(i), step):
            rel = pts[None, :, :] - pts[i[a:a + step], None, :]
            along = np.einsum("tnk,tk->tn", rel, d[a:a + step])
            off = rel - along[:, :, None] * d[a:a + step, None, :]
            counts[a:a + step] = (np.einsum("tnk,tnk->tn", off, off) < tol * tol).sum(axis=1)
        k = int(np.argmax(counts))  # the first of the best
        rel = pts - pts[i[k]]
        best = np.linalg.norm(rel - np.outer(rel @ d[k], d[k]), axis=1) < tol
        # the drawn pair lies on the surface: refit through the line's points
        c, dd = pts[best].mean(axis=0), principal_direction(pts[best])
        rel = pts - c
        best = np.linalg.norm(rel - np.outer(rel @ dd, dd), axis=1) < tol
        if best.sum() < max(min_points, min_share * len(q)):
            break
        # a strip beside an earlier line, along it: the other side of a thick branch
        same = next((m for m, (c0, d0) in enumerate(fitted) if abs(float(d0 @ dd)) >= SAME_LINE_COS
                     and np.linalg.norm((c - c0) - ((c - c0) @ d0) * d0) < tol), None)
        if same is not None:
            out[same] = np.concatenate([out[same], rest[best]])
        elif not out or np.mean(cKDTree(q[np.concatenate(out)]).query(pts[best], distance_upper_bound=tol)[0]
                                < tol) <= 0.5:
            out.append(rest[best])
            fitted.append((c, dd))
        # else: the fringes of earlier lines, across them
        rest = rest[~best]
    return out


def beyond_bark(p: FloatArray, centres: FloatArray, radii: FloatArray) -> FloatArray:
    """How far (m) points ``(n, 3)`` lie out from a stem's surface,
    horizontally: from the axis through ``centres`` ``(m, 3)`` (sorted by
    height, interpolated in it) less the radius ``radii`` ``(m,)`` there."""
    z = p[:, 2]
    return (np.hypot(p[:, 0] - np.interp(z, centres[:, 2], centres[:, 0]),
                     p[:, 1] - np.interp(z, centres[:, 2], centres[:, 1])) - np.interp(z, centres[:, 2], radii))


def _back_to_stem(centre: FloatArray, d: FloatArray, centres: FloatArray) -> tuple[FloatArray, float]:
    """Where a branch through ``centre`` ``(3,)`` in direction ``d`` (unit,
    away from the stem) left the stem: back along its line to where it
    passes closest to the stem axis (through ``centres`` ``(m, 3)``, sorted
    by height), the axis there taken along the stem, which may lean. A line
    near the stem's own direction crosses it anywhere, so none is taken as
    steeper than :data:`MIN_SEED_ANGLE`. Returns that point and its
    distance back along the line (m)."""
    sx, sy = np.interp(centre[2], centres[:, 2], centres[:, 0]), np.interp(centre[2], centres[:, 2], centres[:, 1])
    w0 = centre - np.array([sx, sy, centre[2]])
    t = _stem_direction(centres, float(centre[2]))
    cos = float(d @ t)
    sin = float(np.sqrt(max(1.0 - cos * cos, 1e-12)))
    s0 = (float(d @ w0) - cos * float(t @ w0)) / (sin * sin)
    s0 = float(np.clip(s0, 0.0, float(np.hypot(w0[0], w0[1])) / max(sin, np.sin(np.radians(MIN_SEED_ANGLE)))))
    return centre - s0 * d, s0


def _stem_direction(centres: FloatArray, z: float) -> FloatArray:
    """The stem's direction (unit, upwards) at height ``z`` (m): the principal
    axis of its centres ``(m, 3)`` within 0.75 m, or of the nearest two
    (two neighbouring centres alone tilt it by their jitter)."""
    dz = np.abs(centres[:, 2] - z)
    t = principal_direction(centres[(dz <= 0.75) | (dz <= np.sort(dz)[1])])
    return -t if t[2] < 0 else t


#: Largest angle (degrees) from straight up a branch may leave the stem at
#: (:func:`branch_seeds`' ``max_zenith``; a direction read again from a thick
#: branch's rings is held to it too, :func:`_on_its_rings`).
MAX_ZENITH = 100.0


def _zenith(d: FloatArray) -> float:
    """Angle (degrees) of the unit direction ``d`` from straight up."""
    return float(np.degrees(np.arccos(np.clip(d[2], -1.0, 1.0))))


#: Smallest angle (degrees) between a branch seed's line and the stem that
#: :func:`branch_seeds` follows back to its closest approach to the stem axis;
#: a steeper line is followed back as if it left at this angle.
MIN_SEED_ANGLE = 20.0


#: Fewest and most points a branch seed needs (:func:`branch_seeds`): as
#: many as :data:`SEED_BARK_AREA` of the stem's bark holds, within these.
MIN_SEED_POINTS, MAX_SEED_POINTS = 15, 80

#: A branch seed holds at least as many points as this much (m²) of the
#: stem's bark does (:func:`bark_density`), up to :data:`MAX_SEED_POINTS`:
#: 80 points on the simulated plots, scanned at about 15,000 points per m²
#: of bark (see :func:`branch_seeds` for what it does there). An area, so
#: that a sparser cloud keeps its branches; no more than the simulator's
#: figure, because the bark below the crown of a tree near a scanner is
#: scanned up to six times as densely as its crown, and a floor that rose
#: with it found 211 instead of 229 branches at 20 years.
SEED_BARK_AREA = 0.005


def bark_density(xyz: npt.ArrayLike, stem_centres: npt.ArrayLike, stem_radii: npt.ArrayLike, *,
                 length: float = 1.0, band: float = 0.02) -> float:
    """Points per square metre of a stem's bark: the points ``xyz`` (``(n,
    3)``, m) within ``band`` (m) of the stem's surface over its lowest
    ``length`` (m) of sections (``stem_centres`` ``(k, 3)`` and
    ``stem_radii`` ``(k,)``, m, in any order), over the bark's area there.
    The scan's density where it sees a stem whole, below the crown: what
    a branch of the tree would show of itself at most. 0.0 where no
    point is near.

    Example:
        >>> import numpy as np
        >>> rng = np.random.default_rng(0)
        >>> t, z = rng.uniform(0, 2 * np.pi, 20000), rng.uniform(0, 2, 20000)
        >>> stem = np.c_[0.1 * np.cos(t), 0.1 * np.sin(t), z]  # 20,000 points on 1.26 m² of bark
        >>> round(bark_density(stem, [[0, 0, 0], [0, 0, 2]], [0.1, 0.1]), -2)
        15900.0
    """
    p = np.asarray(xyz, dtype=float).reshape(-1, 3)
    c = np.asarray(stem_centres, dtype=float).reshape(-1, 3)
    r = np.asarray(stem_radii, dtype=float).ravel()
    positive_lengths(length=length, band=band)
    if len(c) == 0 or len(c) != len(r):
        raise ValueError(f"{len(c)} stem centres and {len(r)} radii: give one radius per centre, one centre at least")
    order = np.argsort(c[:, 2])
    c, r = c[order], r[order]
    lo = float(c[0, 2])
    low = p[(p[:, 2] >= lo) & (p[:, 2] < lo + length)]
    near = int(np.sum(np.abs(beyond_bark(low, c, r)) < band))
    area = 2.0 * np.pi * float(np.interp(lo + 0.5 * length, c[:, 2], r)) * length
    return near / area if area > 0 else 0.0


@dataclass(frozen=True)
class BranchSeed:
    """Where a first-order branch leaves the stem, from :func:`branch_seeds`.

    Attributes:
        centre: Centroid ``(3,)`` (m) of the branch's points in the shell round the stem.
        direction: Unit direction ``(3,)`` of the branch there, pointing away from the stem.
        origin: Where that line meets the stem axis ``(3,)`` (m).
        s0: Arc length (m) from ``origin`` to ``centre`` along the branch.
        radius: A first guess of the branch's radius (m), from the points
            along its line: thin for a thick branch (see :func:`_on_its_rings`).
        n_points: Points of the seed cluster.
        on_axis: True where ``centre``, ``direction`` and ``radius`` were
            read from the branch's rings rather than from its points along
            a line: a thick branch (:func:`_on_its_rings`).
    """

    centre: FloatArray
    direction: FloatArray
    origin: FloatArray
    s0: float
    radius: float
    n_points: int
    on_axis: bool = False


def branch_seeds(
    xyz: npt.ArrayLike,
    stem_centres: npt.ArrayLike,
    stem_radii: npt.ArrayLike,
    *,
    z_min: float,
    shell: tuple[float, float] = (0.08, 0.4),
    eps: float = 0.05,
    min_points: int | None = None,
    max_offset: float = 0.15,
    max_zenith: float = MAX_ZENITH,
    min_junction: int = 10,
    line_tolerance: float | None = 0.05,
    seed: int = 0,
) -> list[BranchSeed]:
    """Finds the bases of first-order branches round a measured stem.

    A branch leaves the stem through a shell a few centimetres to a few
    decimetres outside its surface. The points in that shell (horizontal
    distance from the stem axis, minus the stem's radius, within ``shell``
    metres; above ``z_min``) are clustered by DBSCAN in 3D; each cluster of
    ``min_points`` or more is a branch (or several, see below), its main
    direction (the cluster's principal axis, turned to point away from the
    stem) the branch's direction where it leaves.

    A cluster is a first-order branch of this stem only if it points at the
    stem: followed back, its line must meet the stem within ``max_offset``
    metres of the stem's surface (a neighbour's branch or a twig passing by
    runs past it), and it must not point downwards more than ``max_zenith``
    degrees from the vertical allows (a leaf cluster's or a hanging twig's
    axis does; branches grow upwards and outwards). On the simulated
    10-year rubber plot these two tests drop about three in four false
    seeds and fewer than one true branch in ten.

    Where a branch left is where its line, followed back, passes closest
    to the stem's axis (the axis there, leaning or not; a line within
    :data:`MIN_SEED_ANGLE` of the stem's direction is followed back as if
    at that angle). The shell is decimetres out, and a branch 20 degrees
    off the stem leaves it about a metre below its seed cluster: followed
    back at 45 degrees from the vertical instead, as before 2026-12-18,
    the origins of such steep branches read 0.3 to 0.6 m high, and on
    three simulated 20-year plots the branches found within 35 cm of their
    true origins rose from 186 to 199 of 377 with this (and at 10 years
    from 91 to 94 of 105).

    Branches of a whorl leave the stem side by side, and their points
    in the shell touch: one cluster. So each cluster is split into the
    straight lines it holds (points within ``line_tolerance`` metres of a
    line; a line needs :data:`LINE_MIN_SHARE` of the cluster's points and
    ``min_points``), each line a seed. On the 10-year plot this raises the
    true branches with a seed within 10 degrees of their direction from 71
    to 90 of 105. A neighbour's branch passing through the shell joins the
    branches it touches into one cluster, so a line may hold as little as
    a fiftieth of its cluster; but strips along a thick branch are that
    branch, and lines across the fringes of those found are none (see
    :func:`_lines`). Small lines are more often a second trace of a
    branch, or a neighbour's branch, than a branch: a seed holds
    ``min_points``, by default as many as :data:`SEED_BARK_AREA` of the
    stem's bark does. On nine simulated plots (``benches/branch_replay.py``)
    the three together find 201 / 252 / 229 of 217 / 302 / 377 branches
    (5 / 10 / 20 years) instead of 201 / 247 / 221, and 97 / 90 / 83 % of
    the traces are true instead of 93 / 88 / 75 %.

    And it must grow out of the stem: the cluster starts at the shell's
    inner edge, and at least ``min_junction`` points fill the gap between
    the stem's surface and the shell along its line. A twig of a lower
    branch that grows up past the stem passes both tests above (its line
    can point at the stem) but leaves that gap empty. On the 10-year plot
    this cut the traced branches from 114 to 80 (most of those dropped
    were second traces of a branch, seeded at one of its twigs), and the
    74 branches found stayed found.

    Args:
        xyz: Wood points of one tree ``(n, 3)`` (m).
        stem_centres: Stem axis points ``(m, 3)`` (m), e.g. the measured
            sections' centres, in any order; the axis between them is
            interpolated in height.
        stem_radii: The stem's radius ``(m,)`` (m) at those points.
        z_min: Lowest z (m) to look at (a little under the crown base).
        shell: Inner and outer distance (m) of the shell beyond the stem surface.
        eps: DBSCAN radius (m).
        min_points: Smallest cluster (and line in it) taken for a branch;
            None: as many points as :data:`SEED_BARK_AREA` of the stem's
            bark holds (:func:`bark_density`), from :data:`MIN_SEED_POINTS`
            to :data:`MAX_SEED_POINTS`.
        max_offset: Largest miss (m) of the stem's surface by the cluster's line.
        max_zenith: Largest angle (deg) between the branch direction and straight up.
        min_junction: Fewest points between the stem's surface and the
            shell along the cluster's line (0 turns the junction test off).
            Ten suits TLS at a few millimetres' spacing; lower it for
            sparse clouds.
        line_tolerance: Largest distance (m) of a point from the line it is
            counted to when a cluster is split into lines (about a branch's
            diameter); None keeps each cluster whole.
        seed: Seed of the line search's random draws (RANSAC): same input,
            same seed, same seeds.

    Returns:
        One :class:`BranchSeed` per branch, lowest first.
    """
    from sklearn.cluster import DBSCAN

    p = np.asarray(xyz, dtype=float)
    c = np.asarray(stem_centres, dtype=float).reshape(-1, 3)
    r = np.asarray(stem_radii, dtype=float).ravel()
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"xyz must have shape (n, 3), got {p.shape}")
    if len(c) != len(r):
        raise ValueError(f"{len(c)} stem centres but {len(r)} radii")
    if line_tolerance is not None:
        positive_lengths(line_tolerance=line_tolerance)
    seed = check_seed(seed)
    if min_junction < 0:
        raise ValueError(f"min_junction must be 0 (no junction test) or more points, got {min_junction}")
    ok = np.isfinite(c).all(axis=1) & np.isfinite(r)
    c, r = c[ok], r[ok]
    if len(c) < 2 or len(p) == 0:
        return []
    order = np.argsort(c[:, 2])
    c, r = c[order], r[order]
    if min_points is None:
        min_points = int(np.clip(round(SEED_BARK_AREA * bark_density(p, c, r)), MIN_SEED_POINTS, MAX_SEED_POINTS))
    z = p[:, 2]
    sel = (z >= z_min) & (z <= c[-1, 2] + 0.3)
    out_d = beyond_bark(p[sel], c, r)
    in_shell = (out_d >= shell[0]) & (out_d <= shell[1])
    idx = np.flatnonzero(sel)[in_shell]
    shell_d = out_d[in_shell]
    # the gap between the stem's surface and the shell, bark left out
    gap = p[np.flatnonzero(sel)[(out_d >= 0.01) & (out_d < shell[0])]]
    if len(idx) < min_points:
        return []
    labels = DBSCAN(eps=eps, min_samples=5).fit_predict(p[idx])
    groups = []
    for k in np.unique(labels[labels >= 0]):
        members = np.flatnonzero(labels == k)
        if len(members) < min_points:
            continue
        if line_tolerance is None:
            groups.append(members)
        else:
            # each cluster's own draws, so that its lines do not hang on the
            # clusters before it
            rng = np.random.default_rng([seed, int(k)])
            groups += [members[g] for g in _lines(p[idx[members]], line_tolerance, min_points, rng)] or [members]
    seeds = []
    for members in groups:
        q = p[idx[members]]
        centre = q.mean(axis=0)
        d = principal_direction(q)
        sx, sy = np.interp(centre[2], c[:, 2], c[:, 0]), np.interp(centre[2], c[:, 2], c[:, 1])
        outward = np.array([centre[0] - sx, centre[1] - sy, 0.0])
        if float(d @ outward) < 0:
            d = -d
        origin, s0 = _back_to_stem(centre, d, c)
        miss = float(np.hypot(origin[0] - np.interp(origin[2], c[:, 2], c[:, 0]),
                              origin[1] - np.interp(origin[2], c[:, 2], c[:, 1])))
        if miss > np.interp(origin[2], c[:, 2], r) + max_offset or _zenith(d) > max_zenith:
            continue
        line = (q - centre) - np.outer((q - centre) @ d, d)
        radius = float(np.median(np.linalg.norm(line, axis=1)))
        if min_junction > 0:
            if float(shell_d[members].min()) > shell[0] + 0.02:
                continue
            g = gap - centre
            along = g @ d
            behind = (along < 0) & (np.linalg.norm(g - np.outer(along, d), axis=1) < radius + 0.03)
            if int(behind.sum()) < min_junction:
                continue
        seeds.append(BranchSeed(centre, d, origin, float(s0), max(radius, 0.005), int(len(q))))
    seeds.sort(key=lambda b: float(b.origin[2]))
    return seeds


#: A trace whose centres lie within this distance (m) of an earlier trace's
#: axis, for more than half of its slices, is that branch again (:func:`trace_branches`).
SAME_BRANCH_DISTANCE = 0.08
#: Two seeds leaving the stem within this distance (m) of each other ...
SAME_START_DISTANCE = 0.2
#: ... and within this angle (degrees) of one direction are one branch (:func:`trace_branches`).
SAME_START_ANGLE = 10.0


@dataclass(frozen=True)
class TracedBranch:
    """A first-order branch followed out from the stem, from :func:`trace_branches`.

    Attributes:
        seed: Where it leaves the stem.
        direction: Its unit direction ``(3,)`` where it leaves the stem,
            from its points from the bark out (:func:`leaving_direction`).
        origin: Where that line meets the stem axis ``(3,)`` (m): the seed's
            origin, found again along the truer line.
        slices: ``(slice, piece)`` pairs from the base outwards, as :func:`~vdt.slicing.track`
            gives them: ``slice.index[piece]`` are the branch's points in
            that slice (rows of the points given), ``slice.xy[piece]`` their
            coordinates in the slice's plane.
        thickness: The slices' thickness (m).
        axis: The pieces' centres ``(k, 3)`` (m), base first.
        included_angle: Angle (degrees) between the stem and the branch where it leaves.
        length: Along its axis from ``origin`` to its end (m).
    """

    seed: BranchSeed
    direction: FloatArray
    origin: FloatArray
    slices: list[tuple[Slice, npt.NDArray[np.intp]]] = field(repr=False)
    thickness: float
    axis: FloatArray = field(repr=False)
    included_angle: float
    length: float


#: Largest gap (m) in the points along a traced branch's line past its last
#: ring, beyond a probe's radius, that its thin end is followed across
#: (:func:`extent_along` in :func:`trace_branches`). Past the tip the line
#: runs out of the branch's leaves, and a wider gap is bridged into the
#: next branch's or crown's. Replayed on seven simulated plots
#: (``benches/branch_replay.py``; the last piece past a gap dropped, as
#: :func:`_track_branch` does), lengths within 20 % of the truth: 75 / 78
#: / 62 % (5 / 10 / 20 years) with 0.2 m, 80 / 79 / 62 % with 0.05 m; 0.1
#: m is between, and a probe wider (0.12 m) or narrower (0.05 to 0.07 m)
#: than 0.1 m gains at one age what it loses at another.
TIP_GAP = 0.05

#: Share of the sideways spread of the points round a traced branch's tip
#: that its length is cut back by (:func:`tip_spread`). A branch's leaves
#: scatter round its axis as far past its tip as to either side of it, so
#: the farthest point along the line (:func:`extent_along`) lies beyond the
#: wood's end; the spread is that scatter read sideways, where the branch
#: does not confound it. A bare tip spreads by the scan's noise only and
#: keeps its length. Replayed on nine simulated plots (three per age,
#: ``benches/branch_replay.py``), lengths within 20 % of the truth went
#: 156 / 197 / 136 -> 163 / 196 / 142 of 202 / 247 / 220 found branches
#: (5 / 10 / 20 years) with half the spread, 166 / 193 / 139 with all of it.
#: Leaves scattered evenly round a straight tip would call for more (the
#: farthest lie up to twice the spread past it), but where a branch bends
#: away from its last direction the straight line already stops short of
#: the tip, as at 10 years, and the whole cut takes those shorter still.
TIP_SPREAD_SHARE = 0.5

#: Points from this far to this far (m) out from the stem's surface tell a
#: branch's direction where it leaves (:func:`leaving_direction`).
LEAVING_SPAN = (0.03, 0.5)
#: Share of the turn seen along a branch's first half metre that its
#: direction is turned back by, towards its base (:func:`leaving_direction`).
BACK_TURN = 0.5


def leaving_direction(xyz: npt.ArrayLike, beyond: npt.ArrayLike, seed: BranchSeed, axis: npt.ArrayLike) -> FloatArray:
    """A first-order branch's direction where it leaves the stem.

    The seed's direction is the principal axis of the branch's points in
    the shell round the stem (:func:`branch_seeds`), a few decimetres out,
    and a branch bends upwards as it grows out: on three simulated 20-year
    rubber plots the included angles read from it were a median 2.1
    degrees too steep, within 5 degrees of the truth for 66 % of the
    branches found. Two things bring it nearer the base. The points taken
    are those along the seed's line (within two of its radii + 2 cm) from
    ``LEAVING_SPAN[0]`` beyond the bark, where the branch joins the stem,
    to ``LEAVING_SPAN[1]`` out. And the direction is turned back against
    the turn the branch makes over its first half metre (from the first
    traced centre to the third), by :data:`BACK_TURN` of it: where the
    curvature is even, the base leaves at the direction one step before
    the seed's. On those plots the angles come within 5 degrees for 72 %
    (10 years: 91 to 92 %; 5 years 95 to 97 %).

    A seed read from a thick branch's rings (``seed.on_axis``) already has
    the branch's own direction, and that is returned as it is: its axis
    is not the principal axis of a strip of the branch, which the turn
    back was tuned on (turned back, on three simulated 20-year plots, the
    angles of branches over 9 cm thick came within 5 degrees for 79
    instead of 86 %).

    Args:
        xyz: The tree's wood points ``(n, 3)`` (m).
        beyond: Their horizontal distance out from the stem's surface ``(n,)`` (m).
        seed: Where the branch leaves, from :func:`branch_seeds`.
        axis: The traced centres ``(k, 3)`` (m), base first.

    Returns:
        A unit vector ``(3,)`` pointing away from the stem. Where fewer than
        ten points lie along the seed's line, the seed's direction is the
        one turned back; where fewer than three centres were traced, none is.

    Raises:
        ValueError: ``beyond`` not one distance per point.
    """
    q = np.asarray(xyz, dtype=float).reshape(-1, 3)
    out = np.asarray(beyond, dtype=float).ravel()
    if len(out) != len(q):
        raise ValueError(f"{len(q)} points but {len(out)} distances beyond the bark: give one per point")
    a = np.asarray(axis, dtype=float).reshape(-1, 3)
    d = seed.direction
    if seed.on_axis:
        return d / np.linalg.norm(d)
    rel = q - seed.centre
    along = rel @ d
    near = ((np.linalg.norm(rel - np.outer(along, d), axis=1) < 2.0 * seed.radius + 0.02) & (np.abs(along) < 0.6)
            & (out >= LEAVING_SPAN[0]) & (out <= LEAVING_SPAN[1]))
    if int(near.sum()) >= 10:
        d = principal_direction(q[near])
        d = -d if float(d @ seed.direction) < 0 else d
    if len(a) >= 3 and np.linalg.norm(a[2] - a[0]) > 0:
        chord = (a[2] - a[0]) / np.linalg.norm(a[2] - a[0])
        d = d - BACK_TURN * (chord - d)
    return d / np.linalg.norm(d)


#: A thick branch's rings are read in slabs at its seed and this far (m)
#: either side of it along its line (:func:`_on_its_rings`).
RING_SPACING = 0.1


def _on_its_rings(kd: Any, seed: BranchSeed, thickness: float, centres: FloatArray,
                  radii: FloatArray) -> BranchSeed:
    """A thick branch's seed put on its axis, read from its rings.

    :func:`branch_seeds` fits a seed's line to the points within
    ``line_tolerance`` (5 cm) of it, and on a branch thicker than that
    those are a strip along its surface. The radius from that strip reads
    thin (on three simulated 20-year plots a median 0.39 of the true
    radius for branches over 4.5 cm), and the strip's line runs off the
    axis: a straight branch 12 to 16 cm thick, scanned all round, read
    included angles 6 to 16 degrees too small, its origin 0.2 to 0.45 m
    off, and another strip gave a second trace. The branch's rings are
    whole, though. Here the piece :func:`~vdt.slicing.track` would take (its own
    :func:`~vdt.slicing.piece_at`, with no cap) is cut in slabs ``thickness`` thick
    across the seed's line at its centre and :data:`RING_SPACING` either
    side; the pieces' centres lie on the axis (a circle's centre, however
    much of the ring was scanned), the line through the outer two is the
    direction, and the slabs are cut again across that.

    The seed is moved only where the rings are wider than the first cap of
    :func:`_track_branch` (:func:`_branch_cap`, 1.5 x its radius + 1 cm),
    which they would otherwise be cut down to, and not onto the stem: not
    where the rings are wider than 0.75 of the stem's radius there, nor where the line
    runs within :data:`MIN_SEED_ANGLE` of the stem, nor where its centre
    lies nearer the stem's surface than its radius (without these, 13 of
    the 20-year traces ran up the stem), nor where the line points down
    more than :data:`MAX_ZENITH` allows a seed (on the real pine plot
    ``LPine1_demo.laz`` one such line, 33 degrees off straight down, was
    traced 12.6 m down a stem). Replayed on three plots per age
    (``benches/branch_replay.py``), against the seeds as they were, with
    thick branches carried on past their cap: 20-year angles within 5
    degrees 72 -> 74 % (for branches over 4.5 cm, 78 -> 86 %), found 217
    -> 222 of 377, traced that are true 73 -> 76 %, lengths within 20 %
    64 % both; at 10 years 174 -> 173 found, the rest within a branch; at
    5 years, where no ring is that wide, the same.

    Returns:
        A new seed with ``on_axis=True``, or ``seed`` itself.
    """
    c, d = seed.centre, seed.direction
    ring = 0.0
    for _ in range(2):
        u, v = plane_frame(d)
        got, widths = [], []
        for off in (-RING_SPACING, 0.0, RING_SPACING):
            at = c + off * d
            found = piece_at(kd, at, d, u, v, seed.radius, thickness, np.inf, 0.0)
            if found is not None:
                _, _, _, centre2, r, shift = found
                got.append(at + centre2[0] * u + centre2[1] * v + shift * d)
                widths.append(r)
        if len(got) < 2 or not np.linalg.norm(got[-1] - got[0]) > 0:
            return seed
        line = (got[-1] - got[0]) / np.linalg.norm(got[-1] - got[0])
        d = line if float(line @ d) >= 0 else -line
        c, ring = np.mean(got, axis=0), float(np.median(widths))
    if not ring > _branch_cap(seed.radius):
        return seed
    stem = _stem_direction(centres, float(c[2]))
    off_stem = float(np.degrees(np.arccos(min(abs(float(stem @ d)), 1.0))))
    if (ring > 0.75 * float(np.interp(c[2], centres[:, 2], radii)) or off_stem < MIN_SEED_ANGLE
            or float(beyond_bark(c[None, :], centres, radii)[0]) < ring or _zenith(d) > MAX_ZENITH):
        return seed
    origin, s0 = _back_to_stem(c, d, centres)
    return replace(seed, centre=c, direction=d, origin=origin, s0=float(s0), radius=ring, on_axis=True)


def _without_last_past_gap(tracked: list[tuple[Slice, npt.NDArray[np.intp]]],
                           step: float) -> list[tuple[Slice, npt.NDArray[np.intp]]]:
    """A branch track less its last piece where that was found only past a
    gap (a slab or more without the piece), keeping three at least.

    Past a branch's end the track bridges into leaves, a twig or another
    branch: on three simulated plots, 72 of 78 such pieces lay more than
    8 cm off the true branch's axis, and dropping them took lengths within
    20 % from 75 / 76 / 62 to 75 / 78 / 62 % (5 / 10 / 20 years). Only the
    last: a gap inside a long branch, where leaves hide it, is bridged to
    the branch going on."""
    if len(tracked) > 3 and tracked[-1][0].s - tracked[-2][0].s > 1.5 * step:
        return tracked[:-1]
    return tracked


def _branch_cap(radius: float) -> float:
    """The widest piece (m) a branch's track takes where the branch reads
    ``radius`` (m): a branch thins outwards (:func:`_track_branch`'s first
    try, :func:`follow_on`)."""
    return 1.5 * radius + 0.01


#: Widest piece a branch's track takes, as a multiple of the stem's radius
#: where the branch leaves it (:func:`_track_branch`). A first-order branch
#: is thinner than its stem there; a track that widens past it runs along
#: the stem, or along a neighbour's (on the real pine plot
#: ``LPine1_demo.laz`` two such tracks read 6.9 and 7.1 m). The margin is for
#: the pieces' radius, read from points with noise and twigs round them.
#: Replayed on nine simulated plots (``benches/branch_replay.py``), traced
#: branches 234 / 283 / 297 -> 217 / 280 / 296 (5 / 10 / 20 years), found
#: 202 / 247 / 220 -> 201 / 247 / 221; at 1.0 times the stem's radius,
#: 209 / 280 / 290 traced but 200 / 247 / 217 found.
STEM_RADIUS_CAP = 1.25


#: Farthest (in its radii, + :data:`vdt.slicing.OFFSET_MARGIN`) a branch
#: track's next piece may lie off the axis carried on, straight or bending
#: as it bent (:func:`_track_branch`, :func:`vdt.slicing.track`'s
#: ``max_offset``). Past a branch's last clear ring the slab's nearest piece
#: is often a clump of its leaves beside the wood; a track that takes it
#: turns off the branch and stops (on a simulated 10-year plot, each of the
#: 11 found branches read over 20 % short has its wood going on past its
#: last ring, 9 with no gap over 10 cm, and for 10 the track's last one or
#: two pieces lie 4 to 29 cm off that wood, on leaves or a twig). On two simulated
#: 10-year plots the pieces on the branch's own wood lie a median 1.5 cm
#: off that axis (95 % within 5.3 cm), those off it 5.2 cm (a tenth past
#: 11.5 cm): 3 of 492 on the wood and 25 of 129 off it are more than 2
#: radii + 3 cm out. Over 90 simulated trees per age (``python
#: benches/skeleton_metrics.py --seeds 3 --draws 3``), lengths within 20 %
#: of the truth 485 / 596 / 430 -> 498 / 603 / 424 of the found branches
#: (80.0 / 79.3 / 65.2 -> 81.8 / 80.3 / 64.3 %; 5 / 10 / 20 years), found
#: 606 / 752 / 660 -> 609 / 751 / 659. The 20-year lengths lost were right
#: by luck: looked at (replayed), their tracks had run off the branch onto
#: leaves and twigs in line with it, which now stop them. Not for the
#: crowns' pass (:func:`vdt.measure_plot`): there the leaves such a track
#: reaches are mostly the branch's own, and held to the line too the
#: tracks lost 5 of the 90 N-S widths at 5 years, 3 E-W at 10.
BRANCH_MAX_OFFSET = 2.0


def _track_branch(kd: Any, seed: BranchSeed, step: float, thickness: float, stem_radius: float = np.inf,
                  max_offset: float = BRANCH_MAX_OFFSET) -> tuple[list[tuple[Slice, npt.NDArray[np.intp]]], float]:
    """One branch followed outwards from its seed (:func:`~vdt.slicing.track`), tried
    again, more leniently, where the track dies within three slices.

    The first try takes no piece wider than the base (``1.5 x`` the seed's
    radius + 1 cm): past a branch's thin end the track would run on into
    leaf clumps and other branches, which are wider (on the 10-year plot
    the cap took lengths within 20 % from 67 to 79 % of branches). But the
    seed's radius, read from its points' spread, is about 0.6 of the true
    one, and a sparse branch leaves a thin slab a handful of points; so a
    track that dies at once is tried again with the cap at ``2 x + 2 cm``,
    then also with slabs twice as thick. Over 30 trees per age this finds
    88 / 82 / 48 % of the branches instead of 83 / 78 / 39 % (5 / 10 / 20
    years). More branches have their length within 20 % (about 162 / 182
    / 109 against 151 / 174 / 93), if a smaller share of those found. A
    last piece found only past a gap is dropped
    (:func:`_without_last_past_gap`).

    A thick branch's seed reads thinner still, and the caps would stop its
    track short of its end: such seeds are read from the branch's rings
    first (:func:`_on_its_rings`). No cap is wider than
    :data:`STEM_RADIUS_CAP` times ``stem_radius`` (m), the stem's radius
    where the branch leaves it.

    Returns the ``(slice, piece)`` pairs and the slabs' thickness (m).
    """
    start = seed.centre - step * seed.direction  # the first cut goes through the seed itself: the base
    tracked: list[tuple[Slice, npt.NDArray[np.intp]]] = []
    lenient = 2.0 * seed.radius + 0.02
    for cap, th in ((_branch_cap(seed.radius), thickness), (lenient, thickness), (lenient, 2.0 * thickness)):
        tracked = track(kd, start, seed.direction, seed.radius, step=step, thickness=th, s0=seed.s0 - step,
                        max_growth=3.0, max_misses=3, max_radius=min(cap, STEM_RADIUS_CAP * stem_radius),
                        max_offset=max_offset)
        # a twig, a leaf cluster or a stub is not a first-order branch: those
        # are a metre long and more, so three slices at least
        if len(tracked) >= 3:
            break
    return _without_last_past_gap(tracked, step), th


def densified(axis: FloatArray, values: FloatArray | None = None, n: int = 10) -> tuple[FloatArray, FloatArray]:
    """A traced axis ``(k, 3)`` with ``n`` points per slice step, in order,
    and ``values`` ``(k,)`` (e.g. radii) interpolated along it (zeros if
    None), so that a point between two slices is near the axis too."""
    v = np.zeros(len(axis)) if values is None else np.asarray(values, dtype=float)
    f = np.linspace(0.0, 1.0, n, endpoint=False)
    pts = axis[:-1, None, :] + f[None, :, None] * np.diff(axis, axis=0)[:, None, :]
    vals = v[:-1, None] + f[None, :] * np.diff(v)[:, None]
    return np.vstack([pts.reshape(-1, 3), axis[-1:]]), np.concatenate([vals.ravel(), v[-1:]])


def _axis_tree(axis: FloatArray) -> Any:
    """A KD-tree of a traced branch's axis ``(k, 3)``, ten points per slice
    step (:func:`densified`)."""
    from scipy.spatial import cKDTree

    return cKDTree(densified(axis)[0])


def _runs_along(axis: FloatArray, kd: Any) -> bool:
    """Whether a trace's axis points ``(k, 3)`` run along another trace's
    axis (``kd``: its :func:`_axis_tree`): more than half within
    :data:`SAME_BRANCH_DISTANCE` of it."""
    return float(np.mean(kd.query(axis)[0] <= SAME_BRANCH_DISTANCE)) > 0.5


def _traced_again(axis: FloatArray, seed: BranchSeed, earlier: list[tuple[Any, BranchSeed]]) -> bool:
    """Whether a branch's axis points ``(k, 3)`` and seed are an earlier
    trace's again (``earlier``: their :func:`_axis_tree` and seed).

    A thick branch's points in the shell round the stem can hold two
    lines, one along each side, and so two seeds. Their slices need share
    no points (they are cut at other places along the branch), but their
    centres lie on one axis (:func:`_runs_along`), where the branches of a
    whorl part within a few decimetres. Of the 57 second traces on three
    10-year plots, this drops 37; a test of shared points dropped 15 (and
    none this keeps).

    Or the second trace parts from the first further out, onto another of
    the branch's twigs, while both seeds leave the stem at one place
    (origins within :data:`SAME_START_DISTANCE`) in one direction (within
    :data:`SAME_START_ANGLE`). On three simulated 20-year plots this
    drops 18 of the 41 second traces left, and on a 10-year one one true
    branch in 94 (25 cm and 15 degrees apart lost six: there branches
    leave beside each other 15 to 20 degrees round)."""
    cos = np.cos(np.radians(SAME_START_ANGLE))
    return any(_runs_along(axis, kd) or (float(np.linalg.norm(seed.origin - other.origin)) <= SAME_START_DISTANCE
                                         and float(seed.direction @ other.direction) >= cos)
               for kd, other in earlier)


def trace_branches(
    xyz: npt.ArrayLike,
    wood: npt.ArrayLike,
    stem_centres: npt.ArrayLike,
    stem_radii: npt.ArrayLike,
    *,
    z_min: float,
    step: float = 0.25,
    thickness: float = 0.05,
    kd: Any = None,
    seed: int = 0,
    through: Any = None,
    max_offset: float = BRANCH_MAX_OFFSET,
) -> list[TracedBranch]:
    """Finds the first-order branches of one tree and follows each outwards.

    Seeds come from the wood points round the measured stem
    (:func:`branch_seeds`), a thick branch's put on its axis from its rings
    (:func:`_on_its_rings`); each is then followed slice by slice through
    *all* the tree's points (:func:`~vdt.slicing.track`, tried again more leniently
    where it dies within three slices), because the wood/leaf score misses
    thin branches. A track of fewer than three slices is a twig, a leaf
    clump or a stub, and is dropped; so is a second trace of a branch
    already traced (its centres lie along that branch's axis). The
    branch's length runs from the stem axis to its last slice and on along
    its last direction as far as points go (:func:`extent_along`, across
    gaps of :data:`TIP_GAP` at most): past the last ring the tracker found,
    its thin end in the leaves is a line of points rather than a ring. The
    leaves round the tip scatter past it, so that reach is cut back by a
    share of how far they scatter sideways (:func:`tip_spread`,
    :data:`TIP_SPREAD_SHARE`).

    Args:
        xyz: The tree's points ``(n, 3)`` (m).
        wood: Its wood points: a mask ``(n,)`` or indices into ``xyz``.
        stem_centres: Stem axis points ``(m, 3)`` (m), e.g. the measured
            sections' centres, in any order.
        stem_radii: The stem's radius ``(m,)`` (m) at those points.
        z_min: Lowest z (m) a branch may leave the stem at (a little under the crown base).
        step: Spacing (m) of the slices along a branch.
        thickness: Their thickness (m).
        kd: A :class:`scipy.spatial.cKDTree` of ``xyz``, if there is one already.
        seed: Seed of :func:`branch_seeds`' line search.
        through: A :class:`scipy.spatial.cKDTree` of more points in the
            same coordinates, typically the whole plot's: a track that dies
            within three slices is followed on through them
            (:func:`follow_on`), and kept if it reaches three there, since
            the tree's points stopped short of its branch (where crowns
            interlock, the segmentation gives a branch's far part to the
            neighbour its path passes). Its ``slices`` are its pieces
            among ``xyz`` only; its length runs to where it was followed.
            :func:`vdt.measure_plot` does this in the pass whose branches
            seed its second segmentation: over 90 simulated trees per
            age, crown widths within 0.3 m 10-year N-S 79 -> 80 %, E-W
            71 -> 73 %, 20-year E-W 63 -> 64 % (mean errors 0.24 -> 0.20
            and 0.49 -> 0.44 m), one 5-year N-S width lost.
        max_offset: Farthest a track's next piece may lie off its axis
            carried on, in radii (+ :data:`vdt.slicing.OFFSET_MARGIN`), before
            it counts as a miss (:data:`BRANCH_MAX_OFFSET`); ``np.inf`` lets
            a track turn into the leaf clump beside a branch's thin end,
            mostly the branch's own leaves, as :func:`vdt.measure_plot`
            does where the tracks are to reach the crown rather than
            measure the branch.

    Returns:
        One :class:`TracedBranch` per branch, lowest seed first.

    Example:
        >>> import numpy as np
        >>> rng = np.random.default_rng(0)
        >>> t, z = rng.uniform(0, 2 * np.pi, 40000), rng.uniform(0, 6, 40000)
        >>> stem = np.c_[0.15 * np.cos(t), 0.15 * np.sin(t), z]
        >>> d = np.array([1.0, 0.0, 1.0]) / np.sqrt(2)  # a 2 m branch, 5 cm thick, at 45 degrees from 3 m up
        >>> a, s = rng.uniform(0, 2 * np.pi, 8000), rng.uniform(0, 2, 8000)
        >>> branch = np.outer(s, d) + 0.025 * np.c_[np.cos(a) * d[2], np.sin(a), -np.cos(a) * d[0]] + [0, 0, 3]
        >>> pts = np.vstack([stem, branch])
        >>> centres = np.c_[np.zeros(11), np.zeros(11), np.arange(0.5, 6, 0.5)]
        >>> [(round(b.length, 1), round(b.included_angle)) for b in
        ...  trace_branches(pts, np.ones(len(pts), bool), centres, np.full(11, 0.15), z_min=2.0)]
        [(2.0, 44)]
    """
    from scipy.spatial import cKDTree

    p = np.asarray(xyz, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"xyz must have shape (n, 3), got {p.shape}")
    positive_lengths(step=step, thickness=thickness)
    seed = check_seed(seed)
    w = np.asarray(wood)
    if w.dtype == bool:
        if w.shape != (len(p),):
            raise ValueError(f"wood must be a mask of {len(p)} points or indices into them, got shape {w.shape}")
        w = np.flatnonzero(w)
    c = np.asarray(stem_centres, dtype=float).reshape(-1, 3)
    r = np.asarray(stem_radii, dtype=float).ravel()
    if len(c) != len(r):
        raise ValueError(f"{len(c)} stem centres but {len(r)} radii")
    order = np.argsort(c[:, 2])
    centres = c[order]
    if kd is None:
        kd = cKDTree(p)
    out: list[TracedBranch] = []
    earlier: list[tuple[Any, BranchSeed]] = []  # the branches traced so far: axes and seeds
    pw = p[w]
    # the wood a branch's direction at its base is read from, once per tree
    # rather than the whole tree's wood once per branch
    radii = r[order]
    beyond = beyond_bark(pw, centres, radii)
    at_base = (beyond >= LEAVING_SPAN[0]) & (beyond <= LEAVING_SPAN[1])
    base_points, base_beyond = pw[at_base], beyond[at_base]
    for found in branch_seeds(pw, centres, radii, z_min=z_min, seed=seed):
        found = _on_its_rings(kd, found, thickness, centres, radii)
        tracked, th = _track_branch(kd, found, step, thickness,
                                    float(np.interp(found.origin[2], centres[:, 2], radii)), max_offset)
        # a track cut short where the tree's points stop goes on through the plot's
        further = _on_from(through, tracked, step, thickness) if through is not None and len(tracked) < 3 else []
        if len(tracked) + len(further) < 3:
            continue
        axis = axis_points(tracked)
        reach = np.vstack([axis, axis_points(further)]) if further else axis
        if _traced_again(reach, found, earlier):
            continue
        earlier.append((_axis_tree(reach), found))
        # the included angle: between the stem's direction where the branch
        # leaves and the branch's direction there, from its points at the base
        # (the chord to pieces further out bends, with the branch and the
        # leaves round it)
        t = _stem_direction(centres, float(found.origin[2]))
        leaving = leaving_direction(base_points, base_beyond, found, axis)
        angle = float(np.degrees(np.arccos(np.clip(abs(float(t @ leaving)), -1.0, 1.0))))
        # and it left the stem where that line meets the stem's axis: the
        # slices' arc lengths run from the seed's origin, the length from this
        origin, s0 = _back_to_stem(found.centre, leaving, centres)
        ahead = thin_end(through if further else kd, reach)
        length = float((further or tracked)[-1][0].s - found.s0 + s0 + max(ahead, 0.5 * th))
        out.append(TracedBranch(found, leaving, origin, tracked, th, axis, angle, length))
    return out


def follow_on(xyz: npt.ArrayLike, branch: TracedBranch, *, step: float = 0.25,
              thickness: float = 0.05) -> list[tuple[Slice, npt.NDArray[np.intp]]]:
    """Follows a traced branch on past its last slice through other points,
    typically the whole plot's: where crowns interlock, a tree's points
    stop short of its branches' far ends, which the segmentation gave to a
    neighbour (the neighbour's path to them, from its own wood touching the
    branch, was shorter). The tracker keeps to the branch's line and takes
    no piece wider than 1.5 times its end (+ 1 cm), and stops at the first
    slice without it.

    Args:
        xyz: Points ``(n, 3)`` (m), or a :class:`scipy.spatial.cKDTree` of them.
        branch: From :func:`trace_branches`, on the same coordinates.
        step, thickness: Slice spacing and thickness along the branch (m).

    Returns:
        ``(slice, piece)`` pairs as :func:`~vdt.slicing.track` gives them; the points
        are ``slice.index[piece]``, rows of ``xyz``.

    Example:
        >>> import numpy as np
        >>> rng = np.random.default_rng(0)
        >>> a, s = rng.uniform(0, 2 * np.pi, 4000), rng.uniform(0, 2, 4000)
        >>> rod = np.c_[s, 0.02 * np.cos(a), 0.02 * np.sin(a)]  # a 2 m branch along x, 4 cm thick
        >>> first = track(rod[rod[:, 0] < 1.0], [0.0, 0, 0], [1.0, 0, 0], 0.02, step=0.25)
        >>> b = TracedBranch(None, np.array([1.0, 0, 0]), np.zeros(3), first, 0.05, np.zeros((0, 3)), 90.0, 1.0)
        >>> round(float(follow_on(rod, b)[-1][0].s), 2)  # on to its end at 2 m
        2.0
    """
    return _on_from(xyz, branch.slices, step, thickness)


def _on_from(xyz: Any, slices: list[tuple[Slice, npt.NDArray[np.intp]]], step: float,
             thickness: float) -> list[tuple[Slice, npt.NDArray[np.intp]]]:
    """A track ``slices`` followed on from its last piece through ``xyz``
    (points or a KD-tree of them), as :func:`follow_on` does."""
    if not slices:
        return []
    sl, piece = slices[-1]
    centre, radius = centre_radius(sl.xy[piece])
    radius = max(radius, 0.005)
    return track(xyz, sl.point(centre), sl.tangent, radius, step=step, thickness=thickness, s0=sl.s,
                 max_misses=0, max_growth=3.0, max_radius=_branch_cap(radius))


def tip_points(xyz: Any, axis: npt.ArrayLike, *, radius: float = 0.05,
               max_length: float = 0.5) -> npt.NDArray[np.intp]:
    """The points of a branch's thin end past its last ring: within
    ``radius`` of the line on from its last centre along its last
    direction (that of its last three centres), as far as the points go
    (:func:`extent_along`, at most ``max_length``). Past where a
    neighbour's path took them, these tips decide a crown's width; a metre
    or two on, the line may as well run into the next crown.

    Args:
        xyz: Points ``(n, 3)`` (m), or a :class:`scipy.spatial.cKDTree` of them.
        axis: The branch's centres ``(k, 3)`` (m), base first (two at least).
        radius, max_length: Lengths in metres.

    Returns:
        Rows of ``xyz``.

    Example:
        >>> import numpy as np
        >>> x = np.r_[np.arange(0.0, 1.31, 0.02), 1.8]  # a twig to 1.3 m, a leaf 0.5 m on
        >>> twig = np.c_[x, np.zeros_like(x), np.zeros_like(x)]
        >>> axis = np.c_[[0.5, 0.75, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]  # its rings end at 1 m
        >>> round(float(twig[tip_points(twig, axis), 0].max()), 2)
        1.3
    """
    positive_lengths(radius=radius, max_length=max_length)
    tree = as_kdtree(xyz)
    line = end_line(axis)
    if line is None:
        return np.zeros(0, np.intp)
    end, d = line
    length = extent_along(tree, end, d, max_length=max_length)
    if length <= 0:
        return np.zeros(0, np.intp)
    return np.sort(_near_line(tree, end, d, 0.0, length, radius)[0])


def thin_end(xyz: Any, axis: npt.ArrayLike) -> float:
    """How far (m) a traced branch's thin end reaches past its last ring.

    Along the line of its last three centres the points go on
    (:func:`extent_along`, across gaps of :data:`TIP_GAP` at most); the
    leaves round the wood's end scatter past it, so half their sideways
    spread is taken off (:func:`tip_spread`, :data:`TIP_SPREAD_SHARE`).
    :func:`trace_branches` adds this to a branch's length.

    Args:
        xyz: Points ``(n, 3)`` (m), or a :class:`scipy.spatial.cKDTree` of them.
        axis: The branch's centres ``(k, 3)`` (m), base first.

    Returns:
        The distance (m) from the last centre, 0.0 with fewer than two centres.

    Example:
        >>> import numpy as np
        >>> x = np.arange(0.0, 1.31, 0.02)  # a bare twig to 1.3 m
        >>> twig = np.c_[x, np.zeros_like(x), np.zeros_like(x)]
        >>> axis = np.c_[[0.5, 0.75, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]  # its rings end at 1 m
        >>> round(thin_end(twig, axis), 2)
        0.3
    """
    tree = as_kdtree(xyz)
    line = end_line(axis)
    if line is None:
        return 0.0
    end, last = line
    ahead = extent_along(tree, end, last, max_gap=TIP_GAP)
    return max(ahead - TIP_SPREAD_SHARE * tip_spread(tree, end, last, ahead), 0.0)


def end_line(axis: npt.ArrayLike) -> tuple[FloatArray, FloatArray] | None:
    """A branch's line past its last ring: its last centre and the unit
    direction of its last three centres (``axis``: ``(k, 3)``, base
    first); None with fewer than two centres or none apart."""
    a = np.asarray(axis, dtype=float).reshape(-1, 3)
    if len(a) < 2:
        return None
    d = a[-1] - a[-3:][0]
    n = float(np.linalg.norm(d))
    return (a[-1], d / n) if n > 0 else None


def with_thin_end(xyz: Any, axis: npt.ArrayLike, radii: npt.ArrayLike, *, step: float = 0.1,
                  min_radius: float = 0.005, avoid: Any = None, clearance: float = 0.3,
                  ) -> tuple[FloatArray, FloatArray]:
    """A traced branch's axis and radii carried on over its thin end.

    Past its last ring a branch goes on as a line of points
    (:func:`thin_end`), its twigs too; :func:`twig_lines` looks for them
    only along the axis it is given. This adds centres every ``step``
    metres along the last direction as far as the thin end reaches, the
    radius tapering from the last ring's to ``min_radius`` at its tip,
    and stops before the first centre within ``clearance`` of a point of
    ``avoid``: where the line runs into another tree's traced branch, the
    points on it and the twigs round it are as likely that tree's.

    Args:
        xyz: Points ``(n, 3)`` (m), or a :class:`scipy.spatial.cKDTree` of them.
        axis: The branch's centres ``(k, 3)`` (m), base first.
        radii: Its radius there ``(k,)`` (m).
        step, min_radius: Lengths in metres.
        avoid: Points ``(m, 3)`` (m) the added centres keep ``clearance``
            (m) from, or a :class:`scipy.spatial.cKDTree` of them; None
            for none.

    Returns:
        The axis ``(k + j, 3)`` and radii ``(k + j,)`` (m); as given where
        the thin end is shorter than ``step``.

    Example:
        >>> import numpy as np
        >>> x = np.arange(0.0, 1.31, 0.02)  # a bare twig to 1.3 m
        >>> twig = np.c_[x, np.zeros_like(x), np.zeros_like(x)]
        >>> axis = np.c_[[0.5, 0.75, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
        >>> a, r = with_thin_end(twig, axis, [0.02, 0.02, 0.02])
        >>> np.round(a[:, 0], 1).tolist(), np.round(r * 1000).tolist()  # centres (m), radii (mm)
        ([0.5, 0.8, 1.0, 1.1, 1.2, 1.3], [20.0, 20.0, 20.0, 15.0, 10.0, 5.0])
        >>> other = [[1.55, 0.1, 0.0]]  # another tree's branch, 0.25 m past the tip
        >>> np.round(with_thin_end(twig, axis, [0.02] * 3, avoid=other)[0][:, 0], 1).tolist()
        [0.5, 0.8, 1.0, 1.1, 1.2]
    """
    positive_lengths(step=step, min_radius=min_radius, clearance=clearance)
    a = np.asarray(axis, dtype=float).reshape(-1, 3)
    r = np.asarray(radii, dtype=float).ravel()
    if len(r) != len(a):
        raise ValueError(f"{len(a)} axis points but {len(r)} radii")
    ahead = thin_end(xyz, a)
    if ahead < step:
        return a, r
    end, d = end_line(a)  # there is a line: the thin end reaches along it
    s = np.arange(1, int(np.floor(ahead / step + 1e-9)) + 1) * step
    taper = r[-1] + (min_radius - r[-1]) * s / s[-1]
    more = end + s[:, None] * d
    if avoid is not None:
        near = as_kdtree(avoid).query(more, distance_upper_bound=clearance)[0] < clearance
        if near.any():
            more, taper = more[:near.argmax()], taper[:near.argmax()]
    return np.vstack([a, more]), np.r_[r, np.maximum(taper, min_radius)]


#: Where a twig's lines are drawn from and through (:func:`twig_lines`):
#: points this far out from the branch's bark (m), where the twig leaves
#: it, ...
TWIG_FROM = (0.02, 0.08)
#: ... and points this far out, a few decimetres along it.
TWIG_THROUGH = (0.12, 0.3)
#: Radius (m) of the tube round a twig's line that holds its points.
TWIG_TUBE = 0.015


@dataclass(frozen=True)
class Twig:
    """A line of points leaving a traced branch: one of its twigs, from :func:`twig_lines`.

    Attributes:
        start: Where its line starts ``(3,)`` (m), a point just outside the branch's bark.
        direction: Its unit direction ``(3,)``, away from the branch.
        length: How far its points go on along the line from ``start`` (m).
        points: Its points: rows of the points given.
    """

    start: FloatArray
    direction: FloatArray
    length: float
    points: npt.NDArray[np.intp] = field(repr=False)


def twig_lines(
    xyz: Any,
    axis: npt.ArrayLike,
    radii: npt.ArrayLike,
    *,
    starts: int = 300,
    draws: int = 20,
    angles: tuple[float, float] = (15.0, 85.0),
    min_cover: float = 0.55,
    max_gap: float = 0.15,
    max_length: float = 1.0,
    seed: int | tuple[int, ...] = 0,
    threads: int | None = None,
) -> list[Twig]:
    """Finds the twigs of a traced branch: lines of points leaving its bark.

    A twig is a centimetre thick or less, under the noise of a scan and too
    thin for a ring in a slice, and the wood score cannot tell its points
    from the leaves' (on the simulated 10-year rubber plot 34 % of twig
    points and 31 % of leaf points pass the segmentation's wood threshold).
    But its points lie on a line that leaves the branch, where a leaf's lie
    on a patch. So lines are drawn from ``starts`` points :data:`TWIG_FROM`
    out from the bark (the branch's axis and radius interpolated between
    its slices), each through up to ``draws`` points :data:`TWIG_THROUGH`
    out; a line is a twig's if, followed back, it meets the branch's axis
    (passes within its radius + 2 cm of the axis's local line, behind its
    source) at ``angles`` degrees to it, and if points
    fill its tube (:data:`TWIG_TUBE`) evenly: ``min_cover`` of its 2.5 cm
    steps along the first 35 cm hold a point (the points thinned to one per
    centimetre first: a leaf's many points across a tube fill one step).
    The lines best filled are taken first, none within 15 degrees of one
    taken and starting on its line (within two tubes of it), and each is
    followed on until a gap of ``max_gap`` (m) along it, up to
    ``max_length``, its tube widening by its radius every 30 cm (a twig
    bends as it grows).

    On four simulated rubber plots (5 years seed 0, 10 years seeds 1 and
    3, 20 years seed 2; ``python benches/twig_replay.py``), of the twigs
    that reach the traced part of their branch 93 / 93 / 92 % are found
    (5 / 10 / 20 years), the lines reach 82 to 84 % of their length, and
    86 to 92 % of the points they take are their branch's tree's. With
    ``min_cover=0.7`` and ``max_gap=0.1`` 82 / 78 / 75 % are found; with
    those and a line's meeting with the axis read at the axis point
    nearest its source (which turns away any source more than a few
    centimetres out on a twig at 45 degrees), 68 / 68 / 63 %, at the
    same share of the tree's points.

    Args:
        xyz: Points ``(n, 3)`` (m), or a :class:`scipy.spatial.cKDTree` of them.
        axis: The branch's centres ``(k, 3)`` (m), base first (two at least).
        radii: Its radius there ``(k,)`` (m).
        starts, draws: How many lines are drawn: from how many points near
            the bark, through how many points further out each.
        angles: Smallest and largest angle (degrees) between a twig and its branch.
        min_cover: Share of a line's first 35 cm its points must fill.
        max_gap, max_length: Lengths (m) a twig is followed across and to.
        seed: Seed of the draws (an int, or several, as
            :func:`numpy.random.default_rng` takes them): same input and
            seed, same twigs.
        threads: Threads of the core's neighbour search and tube counts
            (None: all cores); the twigs do not depend on them.

    Returns:
        The twigs found, best filled first.

    Example:
        >>> import numpy as np
        >>> rng = np.random.default_rng(1)
        >>> s, a = rng.uniform(0, 2, 8000), rng.uniform(0, 2 * np.pi, 8000)
        >>> branch = np.c_[s, 0.03 * np.cos(a), 0.03 * np.sin(a)]  # along x, 6 cm thick
        >>> d = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)  # a twig from x = 1 m, at 45 degrees
        >>> twig = np.array([1.0, 0, 0]) + np.outer(rng.uniform(0.03, 0.6, 300), d)
        >>> axis = np.c_[np.arange(0.0, 2.01, 0.25), np.zeros(9), np.zeros(9)]
        >>> found = twig_lines(np.vstack([branch, twig]), axis, np.full(9, 0.03))
        >>> t = found[0]  # where it ends, from the twig's base on the branch's axis:
        >>> len(found), np.round(t.direction, 1).tolist(), round(float((t.start - [1.0, 0, 0]) @ d) + t.length, 1)
        (1, [0.7, 0.7, 0.0], 0.6)
    """
    from scipy.spatial import cKDTree

    tree = as_kdtree(xyz)
    p = tree.data
    a = np.asarray(axis, dtype=float).reshape(-1, 3)
    r = np.asarray(radii, dtype=float).ravel()
    if len(r) != len(a):
        raise ValueError(f"{len(a)} axis points but {len(r)} radii")
    positive_lengths(max_gap=max_gap, max_length=max_length)
    seed = tuple(check_seed(s) for s in seed) if isinstance(seed, tuple) else check_seed(seed)
    threads = check_threads(threads)
    if len(a) < 2 or len(p) == 0 or not (np.isfinite(a).all() and np.isfinite(r).all()):
        return []
    rng = np.random.default_rng(seed)
    dense, dense_r = densified(a, r)
    tangent = np.gradient(dense, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    on_axis = cKDTree(dense)
    # every point within reach of the densified axis, from one ball per
    # eight of its points (each wider by the gap to the next): the balls of
    # neighbouring points overlap all but a few centimetres
    centres = dense[np.r_[np.arange(0, len(dense), 8), len(dense) - 1]]
    pad = float(cKDTree(centres).query(dense)[0].max())
    near = tree.query_ball_point(centres, float(dense_r.max()) + TWIG_THROUGH[1] + 0.05 + pad)
    cand = np.unique(np.concatenate([np.asarray(n, np.intp) for n in near]))
    if len(cand) == 0:
        return []
    d, j = on_axis.query(p[cand])
    out = d - dense_r[j]
    # past either end of the branch the bark is not where the axis says
    t0, t1 = tangent[0], tangent[-1]
    within = ((p[cand] - a[0]) @ t0 > 0) & ((p[cand] - a[-1]) @ t1 < 0)
    sources = cand[(out >= TWIG_FROM[0]) & (out <= TWIG_FROM[1]) & within]
    through = cand[(out >= TWIG_THROUGH[0]) & (out <= TWIG_THROUGH[1])]
    shell = cand[(out >= TWIG_FROM[0]) & (out <= TWIG_THROUGH[1] + 0.05)]
    if len(sources) == 0 or len(through) == 0:
        return []
    # one point per centimetre cell: coverage needs no more, and leaves are dense
    shell = shell[np.unique(np.floor(p[shell] / 0.01).astype(np.int64), axis=0, return_index=True)[1]]
    span, step = TWIG_THROUGH[1] + 0.05, 0.025
    n_steps = int(round(span / step))
    cos_lo, cos_hi = np.cos(np.radians(angles[1])), np.cos(np.radians(angles[0]))
    picked = rng.choice(sources, min(starts, len(sources)), replace=False)
    p_through, p_shell = p[through], p[shell]
    # each source's through points (ascending: the draws take them so) and
    # shell points, as slices of two arrays of rows, not a list per source
    # rows picked out of the tree's float64 points are C-contiguous, as the core takes them
    from_picked = p[picked]
    ahead, ahead_at = _core.points_within(p_through, from_picked, radius=TWIG_THROUGH[1] + 0.05, threads=threads)
    around, around_at = _core.points_within(p_shell, from_picked, radius=span + TWIG_TUBE, threads=threads)
    foot = on_axis.query(p[picked])[1]
    kept_dirs: list[FloatArray] = []
    kept_from: list[npt.NDArray[np.int64]] = []
    for i, (src, k) in enumerate(zip(picked, foot)):
        nb = ahead[ahead_at[i]:ahead_at[i + 1]]
        if not len(nb) or around_at[i + 1] - around_at[i] < 8:
            continue
        dirs = p_through[rng.choice(nb, min(draws, len(nb)), replace=False)] - p[src]
        length = np.linalg.norm(dirs, axis=1)
        dirs = dirs[length > 0.05] / length[length > 0.05, None]
        # followed back, the line must meet the branch's axis, at an angle a
        # twig leaves at. Where they meet is the two lines' closest approach
        # (the axis straight near the source), not the axis point nearest
        # the source: from a source 8 cm out a 45-degree twig meets the
        # axis 8 cm back along it, and a line back to that nearest point
        # would pass 5 cm off it
        e, w = tangent[k], p[src] - dense[k]
        b, dw, ew = dirs @ e, dirs @ w, float(e @ w)
        sin2 = np.maximum(1.0 - b * b, 1e-12)
        t = (b * ew - dw) / sin2  # along the line from the source to the meeting
        along_axis = (ew - b * dw) / sin2  # and along the axis from its point nearest the source
        miss = np.linalg.norm(w[None, :] + t[:, None] * dirs - along_axis[:, None] * e[None, :], axis=1)
        cos = np.abs(b)
        dirs = dirs[(miss <= dense_r[k] + 0.02) & (t <= 0.05) & (np.abs(along_axis) <= 0.5)
                    & (cos >= cos_lo) & (cos <= cos_hi)]
        if len(dirs):
            kept_dirs.append(dirs)
            kept_from.append(np.full(len(dirs), i, np.int64))
    lines: list[tuple[float, int, int, FloatArray]] = []
    if kept_dirs:
        # how evenly each line's tube is filled, all lines at once in the core
        dirs, line_from = np.concatenate(kept_dirs), np.concatenate(kept_from)
        steps, held = _core.tube_cover(p_shell, from_picked, around, around_at, dirs, line_from, tube=TWIG_TUBE,
                                       span=span, step=step, threads=threads)
        cover = steps / n_steps
        for m in np.flatnonzero(cover >= min_cover):
            lines.append((float(cover[m]), int(held[m]), int(picked[line_from[m]]), dirs[m]))
    lines.sort(key=lambda x: (-x[0], -x[1]))
    taken: list[Twig] = []
    used: set[int] = set()  # the points of the twigs taken: no start of another
    cos_same = np.cos(np.radians(15.0))
    widest = TWIG_TUBE * (1 + max_length / 0.3)  # the tube's radius at its far end
    along_line = np.linspace(0.0, max_length, int(np.ceil(max_length / min(widest, 0.05))) + 1)
    ball_r = float(np.hypot(0.5 * along_line[1], widest)) * (1 + 1e-9)
    for _, _, src, dd in lines:
        if src in used or any(float(dd @ t.direction) > cos_same and _off_line(p[src], t) < 2 * TWIG_TUBE
                            for t in taken):
            continue
        start = p[src]
        # the tube's points from small balls along it: one ball round the
        # whole line would hold fifty times as many of the crown's points
        balls = start + np.outer(along_line, dd)
        rows = np.unique(np.concatenate([np.asarray(r, np.intp) for r in tree.query_ball_point(balls, ball_r)]))
        rel = p[rows] - start
        along = rel @ dd
        on = ((np.linalg.norm(rel - np.outer(along, dd), axis=1) <= TWIG_TUBE * (1 + np.maximum(along, 0) / 0.3))
              & (along >= 0) & (along <= max_length))
        ordered = np.sort(along[on])
        gaps = np.flatnonzero(np.diff(ordered) > max_gap)
        end = float(ordered[gaps[0]] if len(gaps) else ordered[-1])
        rows = rows[on & (along <= end)]
        used.update(rows.tolist())
        taken.append(Twig(start, dd, end, np.sort(rows)))
    return taken


def _off_line(point: FloatArray, twig: Twig) -> float:
    """How far (m) a point lies off a twig's line, the line taken on
    back past its start: a source nearer the bark on the same twig."""
    rel = point - twig.start
    return float(np.linalg.norm(rel - (rel @ twig.direction) * twig.direction))


def passing_traces(axes: list[FloatArray], owners: npt.ArrayLike) -> npt.NDArray[np.bool_]:
    """Which traced branches are another tree's branch passing the stem.

    A branch that touches a neighbour's stem gives the neighbour a seed
    where they touch (it points at that stem and joins it), and the
    neighbour's trace of it starts on the branch's own trace and runs along
    it (:func:`_runs_along`, a test of a second trace). Where two traces
    start on each other, neither can be told: both are passing.

    Args:
        axes: Each trace's axis points ``(k, 3)`` (m), base first, as far
            as it was followed (e.g. :attr:`TracedBranch.axis` and then
            :func:`follow_on`'s centres).
        owners: The tree each trace was traced from ``(len(axes),)``.

    Returns:
        A mask ``(len(axes),)``, True for a passing trace.

    Example:
        >>> import numpy as np
        >>> line = np.c_[np.linspace(0.0, 3.0, 13), np.zeros(13), np.full(13, 4.0)]
        >>> passing_traces([line, line[8:]], [1, 2]).tolist()  # tree 2's trace starts 2 m along tree 1's
        [False, True]
    """
    from scipy.spatial import cKDTree

    own = np.asarray(owners).ravel()
    if len(own) != len(axes):
        raise ValueError(f"{len(axes)} traces but {len(own)} owners")
    out = np.zeros(len(axes), bool)
    if len(axes) < 2:
        return out
    lines = [np.asarray(a, dtype=float).reshape(-1, 3) for a in axes]
    trees = [_axis_tree(a) for a in lines]
    # every trace's densified axis in one tree, to find whose traces a base lies on
    which = np.concatenate([np.full(len(t.data), i) for i, t in enumerate(trees)])
    everything = cKDTree(np.vstack([t.data for t in trees]))
    for i, a in enumerate(lines):
        near = np.unique(which[everything.query_ball_point(a[0], SAME_BRANCH_DISTANCE)])
        out[i] = any(own[j] != own[i] and _runs_along(a, trees[j]) for j in near)
    return out
