"""Tree and crown metrics: the paper's Table 2, per tree and per plot.

Per tree: :func:`crown_metrics` (height, crown widths north-south and
east-west, crown volume by convex hull and, optionally, by alpha shape) from
the tree's points; :func:`stem_tilt` (lean from vertical and its direction)
from two points of the stem axis; :func:`branch_metrics` (count, mean length
and mean included angle of the first-order branches) from per-branch values.
Per plot: :func:`plot_summary` (mean, standard deviation and count of every
column, and the ``"mean ± sd"`` text of Table 2).

The definitions follow the simulator's truth (:meth:`vdt.synthetic.Tree.truth`)
wherever a scan allows it, so that the two can be compared term by term. All
lengths are metres, areas square metres, volumes cubic metres, angles degrees.
Widths are measured along the input's x (east-west) and y (north-south)
axes: a projected coordinate system with y to the north is assumed.

Example:
    >>> import numpy as np, pandas as pd
    >>> from vdt.metrics import crown_metrics, plot_summary, stem_tilt
    >>> rng = np.random.default_rng(0)
    >>> xyz = rng.uniform([-1.0, -2.0, 3.0], [1.0, 2.0, 5.0], (2000, 3))
    >>> m = crown_metrics(xyz, xyz[:, 2], crown_base=3.0)
    >>> round(m["crown_width_ew"], 2), round(m["crown_width_ns"], 2), round(m["crown_volume"], 1)
    (2.0, 4.0, 15.4)
    >>> tilt, azimuth = stem_tilt([0, 0, 0], [0.0, 1.0, 1.0])
    >>> round(tilt, 6), round(azimuth, 6)
    (45.0, 90.0)
    >>> plot_summary(pd.DataFrame({"height": [6.0, 8.0]}))["text"].iloc[0]
    '7.00 ± 1.41'
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

__all__ = ["crown_metrics", "stem_tilt", "branch_metrics", "plot_summary", "SUMMARY_COLUMNS"]

FloatArray = npt.NDArray[np.float64]

#: Columns :func:`plot_summary` reports by default (those present): the
#: paper's Table 2. ``tilt_azimuth`` is left out: a mean of directions is
#: not a mean of numbers.
SUMMARY_COLUMNS = (
    "height", "dbh", "crown_width_ns", "crown_width_ew", "crown_volume", "crown_volume_alpha",
    "n_branches", "branch_length_mean", "included_angle_mean", "tilt",
)

#: Fewest crown points :func:`crown_metrics` measures; with fewer, its crown
#: values are NaN.
MIN_CROWN_POINTS = 4


# --------------------------------------------------------------------------
# Input checks


def _array(values: Any, name: str, func: str) -> FloatArray:
    try:
        a = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{func}: {name} must be numbers (metres), got {type(values).__name__}: {e}") from None
    return a


def _finite(a: FloatArray, name: str, func: str, fix: str) -> None:
    if not np.isfinite(a).all():
        bad = int((~np.isfinite(a)).reshape(len(a), -1).any(axis=1).sum()) if a.ndim else 1
        raise ValueError(f"{func}: {name} has {bad} entr{'y' if bad == 1 else 'ies'} not finite (NaN or inf); {fix}")


def _points(xyz: Any, func: str) -> FloatArray:
    p = _array(xyz, "xyz", func)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{func}: xyz must be an (n, 3) array of x, y, z in metres, got shape {p.shape}; "
                         "pass one row per point (e.g. cloud.xyz)")
    if len(p) == 0:
        raise ValueError(f"{func}: xyz is empty: pass the tree's points (at least one)")
    _finite(p, "xyz", func, "drop those points first, e.g. xyz[np.isfinite(xyz).all(axis=1)]")
    return p


def _scalar(v: Any, name: str, func: str, *, positive: bool = False) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{func}: {name} must be a number in metres, got {v!r}") from None
    if not math.isfinite(f) or (positive and f <= 0):
        what = "a positive, finite" if positive else "a finite"
        raise ValueError(f"{func}: {name} must be {what} number in metres, got {v!r}")
    return f


# --------------------------------------------------------------------------
# Crowns


def _hull_volume(p: FloatArray) -> float:
    """Convex-hull volume (m³) of ``p``; 0 when the points span no volume
    (all on a plane or a line: Qhull cannot build a 3D hull)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        return float(ConvexHull(p).volume)
    except QhullError:
        return 0.0


def _tetra_radius_volume(p: FloatArray, simplices: npt.NDArray[np.intp]) -> tuple[FloatArray, FloatArray]:
    """Circumradius (m) and volume (m³) of each tetrahedron. A flat
    tetrahedron has an infinite circumradius and no volume."""
    a = p[simplices[:, 0]]
    u, v, w = p[simplices[:, 1]] - a, p[simplices[:, 2]] - a, p[simplices[:, 3]] - a
    vw, wu, uv = np.cross(v, w), np.cross(w, u), np.cross(u, v)
    det = np.einsum("ij,ij->i", u, vw)  # 6 x signed volume
    # circumcentre - a = (|u|² v×w + |v|² w×u + |w|² u×v) / (2 u·(v×w))
    num = (u * u).sum(1)[:, None] * vw + (v * v).sum(1)[:, None] * wu + (w * w).sum(1)[:, None] * uv
    with np.errstate(divide="ignore", invalid="ignore"):
        radius = np.linalg.norm(num, axis=1) / np.abs(2.0 * det)
    radius[~np.isfinite(radius)] = np.inf
    return radius, np.abs(det) / 6.0


def _alpha_volume(p: FloatArray, alpha: float) -> float:
    """Volume (m³) of the alpha shape of ``p``: the union of the Delaunay
    tetrahedra whose circumradius is below ``alpha`` (m)."""
    from scipy.spatial import Delaunay, QhullError

    q = p - p.mean(axis=0)  # small numbers for Qhull and the circumradii
    try:
        tri = Delaunay(q)
    except QhullError:  # flat: no tetrahedra
        return 0.0
    radius, volume = _tetra_radius_volume(q, tri.simplices)
    return float(volume[radius < alpha].sum())


def crown_metrics(
    xyz: npt.ArrayLike,
    height: npt.ArrayLike,
    crown_base: float,
    *,
    alpha: float | None = None,
    trim: float = 0.0,
    base_z: float | None = None,
) -> dict[str, float]:
    """Height, crown widths and crown volume of ONE tree from its points.

    The crown points are the points with ``height >= crown_base``: stem
    points above the crown base included, which lie inside the crown and
    change nothing measurable (the simulator's truth takes branch, twig and
    leaf vertices instead, which a scan without labels cannot separate; on
    simulated rubber trees the two crowns' hulls differ by about 1 %).

    Values (a dict):

    - ``height``: with ``base_z``, the tree height as foresters take it:
      from the ground at the stem's foot to the highest point, ``max(z) -
      base_z`` (m; the simulator's truth too: its highest mesh point above
      the stem base). Without, the highest point above the terrain under
      it, ``max(height)``: the same on level ground, but on a slope the
      ground under a crown's top, metres off the stem, stands higher or
      lower than at the foot, by the slope times that offset (10 % and 2 m:
      0.2 m).
    - ``x_top``, ``y_top``: where that highest point stands (m, the frame
      of ``xyz``).
    - ``crown_width_ns``: extent of the crown points along y, north-south (m).
    - ``crown_width_ew``: extent along x, east-west (m).
    - ``crown_volume``: volume of the convex hull of the crown points
      (:class:`scipy.spatial.ConvexHull`, m³); 0.0 if they span no volume
      (all in one plane).
    - ``crown_volume_alpha`` (only if ``alpha`` is given): volume of the
      crown points' alpha shape (m³). The crown points are triangulated
      (:class:`scipy.spatial.Delaunay`, whose tetrahedra fill the convex
      hull exactly) and only the tetrahedra whose circumscribed sphere has
      a radius below ``alpha`` are kept: a sphere of radius ``alpha`` that
      fits between points without touching them carves space away, so
      hollows, gaps between branches and concavities wider than about
      ``2 alpha`` are left out. As ``alpha`` grows the shape fills up to the
      convex hull (``crown_volume``); for ``alpha`` of the order of the point
      spacing it falls apart into slivers around the scanned surfaces. A
      face of the hull with no points on it (a flat side sampled only at
      its rim) is bridged by flat tetrahedra of huge circumradius, which
      any moderate ``alpha`` leaves out too. On simulated rubber crowns
      (3 m wide, a 4 mm scan) the alpha volume is about 0.2, 0.5, 0.8 and
      0.9 of the hull at ``alpha`` = 0.1, 0.3, 1 and 2 m. The triangulation
      takes a few seconds per 100 000 points.
    - ``n_crown_points``: how many points are crown points.

    With fewer than :data:`MIN_CROWN_POINTS` (4) crown points (a tree whose
    crown base is at its top, or a wrong crown base) the crown values are
    NaN, not an error; ``height`` is still measured. (The simulator's truth
    reports 0.0 for a crown of fewer than 4 vertices.)

    Widths are the full extents by default (``trim=0``), as the truth's
    are: on simulated rubber trees they agree with the truth to 2 cm, while
    trimming 0.5 % of the points at each end (percentiles 0.5 / 99.5) makes
    them 0.4 to 0.6 m too narrow, because a crown's extent is set by a few
    branch tips and their leaves, not by a dense rim. So stray points are
    best removed before (:func:`vdt.ground.remove_noise`; :func:`vdt.measure_plot`
    does); ``trim`` (percent at each end) is there for clouds where that
    cannot be done, and it narrows the widths.

    Args:
        xyz: ``(n, 3)`` the tree's points, x, y, z in metres.
        height: ``(n,)`` their heights above the terrain (m).
        crown_base: Height of the crown base above the terrain (m).
        alpha: Radius (m) of the alpha shape, or None for no alpha volume.
        trim: Percent of the crown points left out at each end of each axis
            for the widths (0 <= trim < 50; default 0: full extent).
        base_z: The ground's z at the stem's foot (m, the frame of ``xyz``),
            or None (see ``height`` above).

    Returns:
        A dict of floats: ``height``, ``x_top``, ``y_top``, ``crown_width_ns``,
        ``crown_width_ew``, ``crown_volume``, (``crown_volume_alpha``),
        ``n_crown_points``.

    Raises:
        ValueError: ``xyz`` empty, not ``(n, 3)`` or not finite; ``height``
            not ``(n,)`` or not finite; ``crown_base`` not a finite number;
            ``alpha`` not positive; ``trim`` outside ``[0, 50)``; ``base_z``
            not a finite number.

    Example:
        >>> import numpy as np
        >>> g = np.linspace(-1.0, 1.0, 11)
        >>> cube = np.array(np.meshgrid(g, g, g + 4.0)).reshape(3, -1).T   # 2 m cube, 3..5 m up
        >>> m = crown_metrics(cube, cube[:, 2], crown_base=3.0, alpha=5.0)
        >>> m["height"], m["crown_width_ns"], round(m["crown_volume"], 6), round(m["crown_volume_alpha"], 6)
        (5.0, 2.0, 8.0, 8.0)
        >>> # the ground 0.2 m down at the stem's foot, 0.5 m up under the crown
        >>> crown_metrics(cube, cube[:, 2] - 0.5, crown_base=3.0, base_z=-0.2)["height"]
        5.2
    """
    func = "crown_metrics"
    p = _points(xyz, func)
    h = _array(height, "height", func)
    if h.shape != (len(p),):
        raise ValueError(f"{func}: height must be an ({len(p)},) array, one height above the terrain per "
                         f"point of xyz, got shape {h.shape}")
    _finite(h, "height", func, "drop those points from xyz and height first")
    cb = _scalar(crown_base, "crown_base", func)
    if alpha is not None:
        alpha = _scalar(alpha, "alpha", func, positive=True)
    try:
        trim = float(trim)
    except (TypeError, ValueError):
        raise ValueError(f"{func}: trim must be a percentage in [0, 50), got {trim!r}") from None
    if not 0.0 <= trim < 50.0:
        raise ValueError(f"{func}: trim must be a percentage in [0, 50) (0: full extent), got {trim!r}")

    crown = p[h >= cb]
    if base_z is not None:
        base_z = _scalar(base_z, "base_z", func)
    k = int(np.argmax(h if base_z is None else p[:, 2]))
    top = float(h[k]) if base_z is None else float(p[k, 2] - base_z)
    out: dict[str, float] = {"height": top, "x_top": float(p[k, 0]), "y_top": float(p[k, 1]),
                             "crown_width_ns": math.nan, "crown_width_ew": math.nan, "crown_volume": math.nan}
    if alpha is not None:
        out["crown_volume_alpha"] = math.nan
    out["n_crown_points"] = len(crown)
    if len(crown) < MIN_CROWN_POINTS:
        return out
    if trim > 0:
        lo, hi = np.percentile(crown[:, :2], [trim, 100.0 - trim], axis=0)
    else:
        lo, hi = crown[:, :2].min(axis=0), crown[:, :2].max(axis=0)
    out["crown_width_ew"] = float(hi[0] - lo[0])
    out["crown_width_ns"] = float(hi[1] - lo[1])
    out["crown_volume"] = _hull_volume(crown - crown.mean(axis=0))
    if alpha is not None:
        out["crown_volume_alpha"] = _alpha_volume(crown, alpha)
    return out


# --------------------------------------------------------------------------
# Stems


def _point3(v: Any, name: str) -> FloatArray:
    a = _array(v, name, "stem_tilt")
    if a.shape != (3,):
        raise ValueError(f"stem_tilt: {name} must be one point x, y, z (shape (3,)) in metres, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"stem_tilt: {name} is not finite (NaN or inf): {a.tolist()}; pass a measured point")
    return a


def stem_tilt(base: npt.ArrayLike, point: npt.ArrayLike) -> tuple[float, float]:
    """Tilt of a stem: the angle from vertical (degrees) of the chord from
    the stem ``base`` to an axis ``point``, and its azimuth (degrees,
    counter-clockwise from +x, in ``[0, 360)``).

    Exactly the simulator's ``tilt`` and ``tilt_azimuth``
    (:meth:`vdt.synthetic.Tree.truth`), which take the axis point at 1.3 m
    arc length: with ``d = point - base``, tilt = ``atan2(hypot(dx, dy), dz)``
    and azimuth = ``atan2(dy, dx) mod 360``. With +x east and +y north the
    azimuth is the mathematical one (0 east, 90 north), not a compass
    bearing (which is ``(90 - azimuth) mod 360``). A vertical chord has
    azimuth 0.

    Args:
        base: ``(3,)`` the stem base on the ground (m).
        point: ``(3,)`` a point of the stem axis above it (m), e.g. at breast height.

    Returns:
        ``(tilt, azimuth)`` in degrees.

    Raises:
        ValueError: Not ``(3,)``, not finite, ``point`` equal to ``base`` or
            below it (the arguments swapped?).

    Example:
        >>> t, a = stem_tilt([0.0, 0.0, 0.0], [-1.0, -1.0, 2 ** 0.5])
        >>> round(t, 9), round(a, 9)
        (45.0, 225.0)
    """
    b, q = _point3(base, "base"), _point3(point, "point")
    d = q - b
    if not np.any(d):
        raise ValueError("stem_tilt: point equals base: a chord needs two different points (e.g. the base "
                         "and the axis point at 1.3 m)")
    if d[2] < 0:
        raise ValueError(f"stem_tilt: point is {-d[2]:.3f} m below base; pass (base, point) with the axis "
                         "point above the base")
    tilt = math.degrees(math.atan2(math.hypot(d[0], d[1]), d[2]))
    azimuth = math.degrees(math.atan2(d[1], d[0])) % 360.0
    if azimuth >= 360.0:  # -1e-17 % 360 is 360.0 in floating point
        azimuth = 0.0
    return tilt, azimuth


# --------------------------------------------------------------------------
# Branches


def branch_metrics(lengths: npt.ArrayLike, angles: npt.ArrayLike) -> dict[str, float]:
    """Count, mean length and mean included angle of a tree's first-order
    branches, as the simulator's truth defines them: ``lengths`` the axis
    arc lengths from the stem axis to the tips (m), ``angles`` the included
    angles between the stem's tangent and the branch's base direction
    (degrees, 0 to 180).

    Returns:
        ``{"n_branches": n, "branch_length_mean": m, "included_angle_mean": deg}``;
        with no branches ``n_branches`` is 0 and the means are NaN.

    Raises:
        ValueError: Not 1-D, of different lengths, NaN or inf (drop
            unmeasured branches first), lengths not positive, angles outside
            ``[0, 180]``.

    Example:
        >>> branch_metrics([1.0, 2.0, 3.0], [40.0, 50.0, 45.0])
        {'n_branches': 3, 'branch_length_mean': 2.0, 'included_angle_mean': 45.0}
        >>> branch_metrics([], [])["branch_length_mean"]
        nan
    """
    func = "branch_metrics"
    L, A = _array(lengths, "lengths", func), _array(angles, "angles", func)
    for name, a in (("lengths", L), ("angles", A)):
        if a.ndim != 1:
            raise ValueError(f"{func}: {name} must be a 1-D array, one value per branch, got shape {a.shape}")
    if len(L) != len(A):
        raise ValueError(f"{func}: lengths and angles must have one value per branch each, got {len(L)} "
                         f"lengths and {len(A)} angles")
    _finite(L, "lengths", func, "drop the branches not measured first")
    _finite(A, "angles", func, "drop the branches not measured first")
    if (L <= 0).any():
        raise ValueError(f"{func}: lengths must be positive (metres), got {L[L <= 0].tolist()}")
    if ((A < 0) | (A > 180)).any():
        raise ValueError(f"{func}: angles must be included angles in degrees, in [0, 180], got "
                         f"{A[(A < 0) | (A > 180)].tolist()} (radians? use np.degrees)")
    n = len(L)
    return {"n_branches": n,
            "branch_length_mean": float(L.mean()) if n else math.nan,
            "included_angle_mean": float(A.mean()) if n else math.nan}


# --------------------------------------------------------------------------
# Plots


def plot_summary(trees: pd.DataFrame, columns: Sequence[str] | None = None, *,
                 digits: int | Mapping[str, int] = 2) -> pd.DataFrame:
    """Per plot, every metric as mean ± standard deviation over its trees,
    as in the paper's Table 2.

    Args:
        trees: One row per tree (e.g. ``PlotResult.trees`` with the metrics
            added, or ``scan.truth.trees``).
        columns: The columns to summarise, in this order; default those of
            :data:`SUMMARY_COLUMNS` present in ``trees``.
        digits: Decimals in the ``text`` column: one number for all, or a
            mapping column -> decimals (2 for columns not in it), e.g.
            ``{"dbh": 3}``.

    Returns:
        One row per column (the index: its name) with ``mean``, ``sd``
        (sample standard deviation, ddof=1), ``n`` (trees with a value:
        NaNs are left out) and ``text`` (``"7.00 ± 1.41"``; only the mean
        when n = 1 and the sd is undefined; empty when n = 0). A table
        with no rows gives n = 0 and NaNs (a plot where no tree was found
        is a result, not an error).

    Raises:
        TypeError: ``trees`` is not a DataFrame.
        ValueError: A requested column is absent or not numeric, a value is
            infinite, ``digits`` is not a whole number >= 0, or (default
            columns) none of :data:`SUMMARY_COLUMNS` is present.

    Example:
        >>> import pandas as pd
        >>> s = plot_summary(pd.DataFrame({"dbh": [0.1, 0.2, float("nan")], "height": [6.0, 8.0, 7.0]}))
        >>> s[["n", "text"]]
                n         text
        height  3  7.00 ± 1.00
        dbh     2  0.15 ± 0.07
    """
    func = "plot_summary"
    if not isinstance(trees, pd.DataFrame):
        raise TypeError(f"{func}: trees must be a pandas DataFrame, one row per tree, got {type(trees).__name__}")
    if columns is None:
        cols = [c for c in SUMMARY_COLUMNS if c in trees.columns]
        if not cols:
            raise ValueError(f"{func}: trees has none of the default columns {list(SUMMARY_COLUMNS)} "
                             f"(it has {list(trees.columns)}); name the columns to summarise with columns=[...]")
    else:
        cols = [columns] if isinstance(columns, str) else list(columns)
        missing = [c for c in cols if c not in trees.columns]
        if missing:
            raise ValueError(f"{func}: trees has no column {missing}; it has {list(trees.columns)}")
    for d in (digits.values() if isinstance(digits, Mapping) else [digits]):
        if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or d < 0:
            raise ValueError(f"{func}: digits must be a whole number of decimals >= 0 (or a mapping column -> "
                             f"decimals), got {d!r}")
    rows = []
    for c in cols:
        s = trees[c]
        if s.dtype == bool or not pd.api.types.is_numeric_dtype(s):
            raise ValueError(f"{func}: column {c!r} is not numeric (dtype {s.dtype}); leave it out of columns")
        v = s.to_numpy(dtype=np.float64)
        if np.isinf(v).any():
            raise ValueError(f"{func}: column {c!r} has infinite values; replace them by NaN to leave them out")
        v = v[~np.isnan(v)]
        n = len(v)
        mean = float(v.mean()) if n else math.nan
        sd = float(v.std(ddof=1)) if n > 1 else math.nan
        d = int(digits.get(c, 2)) if isinstance(digits, Mapping) else int(digits)
        text = "" if n == 0 else f"{mean:.{d}f}" if n == 1 else f"{mean:.{d}f} ± {sd:.{d}f}"
        rows.append({"mean": mean, "sd": sd, "n": n, "text": text})
    return pd.DataFrame(rows, index=pd.Index(cols), columns=["mean", "sd", "n", "text"])
