"""Pipeline stages 1-2: noise removal, ground classification, terrain model
and heights above ground.

1. :func:`remove_noise` drops isolated points (statistical outlier removal);
   :func:`dropped_ground` gives back those of them that are ground scanned
   sparsely, which the filter cannot tell from noise; :func:`filter_noise`
   does both.
2. :func:`classify_ground` marks ground points with the progressive
   morphological filter (PMF) of Zhang et al. (2003), the filter the seed
   paper used; :func:`dtm` rasterises the ground into a terrain model and
   :func:`normalise_heights` gives every point its height above it.

:func:`ground_stage` runs them in order and returns a :class:`GroundResult`.

All lengths are metres, all coordinates in the cloud's frame.

Example:
    >>> from vdt.synthetic import plot
    >>> scene = plot("rubber-5y", seed=0)
    >>> r = ground_stage(scene.scan(resolution=8e-3).points)   # doctest: +SKIP
    >>> r.dtm.height(0.0, 0.0), r.height.max()                 # doctest: +SKIP
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from scipy import ndimage
from scipy.spatial import cKDTree

from . import _core
from .pointcloud import PointCloud, positive_lengths

__all__ = [
    "DTM",
    "GroundResult",
    "classify_ground",
    "dropped_ground",
    "dtm",
    "filter_noise",
    "ground_stage",
    "normalise_heights",
    "pmf_windows",
    "remove_noise",
]

#: LAS class of ground points.
GROUND_CLASS = 2
#: Largest raster any stage builds; beyond it the cell is surely a mistake.
MAX_CELLS = 100_000_000
#: Ground cells within :data:`TERRAIN_LINK` (m) of each other whose heights
#: differ by no more than :data:`TERRAIN_LINK_RISE` times their distance
#: plus :data:`TERRAIN_STEP` (m) are one stretch of terrain; a stretch that
#: stands higher or lower off the main one than ``slope`` (the PMF's
#: steepest terrain) allows, give or take :data:`TERRAIN_ROUGHNESS` (m), is a
#: crown or a stray cluster, not terrain (:func:`classify_ground`).
TERRAIN_LINK = 2.0
TERRAIN_LINK_RISE = 1.0
TERRAIN_STEP = 0.5
TERRAIN_ROUGHNESS = 1.0
#: The largest stretches each tried as the main one.
TERRAIN_CANDIDATES = 5
#: Largest share of the points a terrain may leave more than
#: :data:`TERRAIN_ROUGHNESS` below it (noise, a stray cluster): under a
#: crown taken for terrain there stand whole stems.
TERRAIN_MAX_BELOW = 0.01
#: A point the noise filter dropped may be ground when at least
#: :data:`GROUND_BACK_NEIGHBOURS` other dropped points lie within
#: :data:`GROUND_BACK_RADIUS` (m) of it horizontally and
#: :data:`GROUND_BACK_RISE` (m) of its level: a surface scanned sparsely,
#: not an isolated point (:func:`dropped_ground`).
GROUND_BACK_RADIUS = 1.0
GROUND_BACK_NEIGHBOURS = 3
GROUND_BACK_RISE = 0.3
#: Points per k-nearest-neighbour query; bounds memory to ~ chunk * (k+1) * 16 bytes.
_CHUNK = 262_144

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


# --------------------------------------------------------------------------
# Input checks


def _xyz(cloud: PointCloud | npt.ArrayLike, what: str = "cloud") -> FloatArray:
    xyz = cloud.xyz if isinstance(cloud, PointCloud) else np.asarray(cloud, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"{what}: points must have shape (n, 3) in metres, got {xyz.shape}")
    if len(xyz) == 0:
        raise ValueError(f"{what}: the cloud is empty; pass a cloud with points")
    bad = ~np.isfinite(xyz).all(axis=1)
    if bad.any():
        raise ValueError(
            f"{what}: {int(bad.sum())} points have non-finite coordinates (NaN or inf); "
            "drop them first, e.g. cloud.subset(np.isfinite(cloud.xyz).all(axis=1))"
        )
    return xyz


@dataclass(frozen=True)
class _Grid:
    """A raster of ``(ny, nx)`` square cells whose lower-left corner is ``origin``."""

    origin: tuple[float, float]
    cell: float
    shape: tuple[int, int]  # (ny, nx)

    @classmethod
    def around(cls, xy: FloatArray, cell: float, what: str) -> _Grid:
        lo = xy.min(axis=0)
        hi = xy.max(axis=0)
        nx, ny = (np.floor((hi - lo) / cell).astype(np.int64) + 1).tolist()
        if nx * ny > MAX_CELLS:
            raise ValueError(
                f"{what}: cell={cell} m over {hi[0] - lo[0]:.1f} m x {hi[1] - lo[1]:.1f} m would make "
                f"{nx * ny:,} cells (limit {MAX_CELLS:,}); pass a larger cell or crop the cloud"
            )
        return cls((float(lo[0]), float(lo[1])), cell, (int(ny), int(nx)))

    def index(self, xy: FloatArray) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
        ny, nx = self.shape
        i = np.clip(((xy[:, 0] - self.origin[0]) / self.cell).astype(np.intp), 0, nx - 1)
        j = np.clip(((xy[:, 1] - self.origin[1]) / self.cell).astype(np.intp), 0, ny - 1)
        return j, i


def _fill_nearest(z: FloatArray, empty: BoolArray) -> FloatArray:
    """Empty cells take the value of the nearest filled cell."""
    if not empty.any():
        return z
    idx = ndimage.distance_transform_edt(empty, return_distances=False, return_indices=True)
    return z[tuple(idx)]


def _bilinear(z: FloatArray, origin: tuple[float, float], cell: float, x: FloatArray, y: FloatArray) -> FloatArray:
    """Bilinear interpolation between cell centres; beyond the outer centres
    the edge cell's value holds (clamping, not a linear extrapolation that
    would run away on a tilted edge)."""
    if len(x) > _CHUNK:
        # in chunks: a dozen temporaries the size of a plot's cloud would
        # otherwise be the whole pipeline's peak of memory
        return np.concatenate([_bilinear(z, origin, cell, x[a:a + _CHUNK], y[a:a + _CHUNK])
                               for a in range(0, len(x), _CHUNK)])
    ny, nx = z.shape
    u = np.clip((x - origin[0]) / cell - 0.5, 0.0, nx - 1)
    v = np.clip((y - origin[1]) / cell - 0.5, 0.0, ny - 1)
    i0 = np.minimum(u.astype(np.intp), max(nx - 2, 0))
    j0 = np.minimum(v.astype(np.intp), max(ny - 2, 0))
    i1 = np.minimum(i0 + 1, nx - 1)
    j1 = np.minimum(j0 + 1, ny - 1)
    fu = u - i0
    fv = v - j0
    return (
        z[j0, i0] * (1 - fu) * (1 - fv)
        + z[j0, i1] * fu * (1 - fv)
        + z[j1, i0] * (1 - fu) * fv
        + z[j1, i1] * fu * fv
    )


# --------------------------------------------------------------------------
# 1. Noise


def remove_noise(cloud: PointCloud, *, k: int = 8, std_ratio: float = 3.0) -> tuple[PointCloud, BoolArray]:
    """Statistical outlier removal.

    Each point's mean distance to its ``k`` nearest neighbours (metres) is
    compared with the distribution of that mean over the cloud; points
    beyond ``mean + std_ratio * std`` are isolated and dropped.

    Args:
        cloud: The points.
        k: Neighbours per point (default 8).
        std_ratio: How many standard deviations above the mean distance a
            point may lie before it is dropped (default 3.0); smaller removes more.

    Returns:
        ``(kept, mask)``: the cloud of kept points (attributes carried along)
        and the boolean mask of kept points over the input.

    Raises:
        ValueError: empty cloud, non-finite coordinates, fewer than ``k + 1``
            points, or ``k < 1`` / ``std_ratio <= 0``.
    """
    mask = _noise_mask(cloud, k, std_ratio)
    return cloud.subset(mask), mask


def filter_noise(
    cloud: PointCloud,
    *,
    k: int = 8,
    std_ratio: float = 3.0,
    use_existing: bool | Literal["auto"] = "auto",
    **pmf: Any,
) -> tuple[PointCloud, BoolArray, int]:
    """The noise filter as :func:`ground_stage` and :func:`vdt.measure_plot`
    run it: :func:`remove_noise`, with the dropped points that lie on the
    ground given back (:func:`dropped_ground`; ``use_existing`` and ``pmf``
    as there).

    Returns:
        ``(kept, mask, n_ground_back)``: the cloud of kept points, the
        boolean mask of them over the input, and how many of them are
        ground the filter alone would have dropped.

    Raises:
        ValueError: as :func:`remove_noise` and :func:`dropped_ground` do.
    """
    mask = _noise_mask(cloud, k, std_ratio)
    back = dropped_ground(cloud, mask, use_existing=use_existing, **pmf)
    mask |= back
    return cloud.subset(mask), mask, int(back.sum())


def _noise_mask(cloud: PointCloud, k: int, std_ratio: float) -> BoolArray:
    xyz = _xyz(cloud, "remove_noise")
    k = int(k)
    if k < 1:
        raise ValueError(f"remove_noise: k must be at least 1, got {k}")
    if not (np.isfinite(std_ratio) and std_ratio > 0):
        raise ValueError(f"remove_noise: std_ratio must be positive, got {std_ratio!r}")
    if len(xyz) <= k:
        raise ValueError(f"remove_noise: {len(xyz)} points but k={k} neighbours asked; pass a smaller k")
    # the core's grid rather than scipy's k-d tree: the same distances, on a
    # 6.5 M-point plot in 8 s against 14 s on 2 cores
    mean_d = _core.mean_neighbour_distances(np.ascontiguousarray(xyz, dtype=np.float64), k=k)
    limit = mean_d.mean() + std_ratio * mean_d.std()
    mask: BoolArray = mean_d <= limit
    return mask


# --------------------------------------------------------------------------
# 2. Ground


def pmf_windows(cell: float, max_window: float, *, growth: str = "exponential") -> list[int]:
    """Window sizes of the PMF in cells (odd, so each is centred on a cell).

    ``"exponential"``: ``2 * 2**k + 1`` cells (3, 5, 9, 17, ...), Zhang et
    al.'s choice for large objects in few steps; ``"linear"``: ``2 k + 1``
    (3, 5, 7, ...), slower but gentler on rough terrain. Windows stop at the
    largest odd size of at most ``max_window`` metres, which is always the last.
    """
    top = int(max_window / cell + 1e-9)  # 0.3 / 0.1 is 2.999...
    top -= 1 - top % 2  # largest odd count that fits
    if top < 3:
        raise ValueError(
            f"classify_ground: max_window={max_window} m is under three cells of {cell} m; "
            "pass a larger max_window (wider than the largest tree crown) or a smaller cell"
        )
    if growth not in ("exponential", "linear"):
        raise ValueError(f'classify_ground: growth must be "exponential" or "linear", got {growth!r}')
    w: list[int] = []
    k = 0 if growth == "exponential" else 1
    while (size := 2 * 2**k + 1 if growth == "exponential" else 2 * k + 1) < top:
        w.append(size)
        k += 1
    w.append(top)
    return w


def classify_ground(
    cloud: PointCloud | npt.ArrayLike,
    *,
    cell: float = 0.5,
    max_window: float = 8.0,
    slope: float = 0.3,
    initial_distance: float = 0.15,
    max_distance: float = 2.5,
    growth: Literal["exponential", "linear"] = "exponential",
) -> BoolArray:
    """Ground points by the progressive morphological filter (Zhang et al. 2003).

    The lowest point of each ``cell`` x ``cell`` square makes a minimum
    surface (empty cells take their nearest filled neighbour's value). That
    surface is opened (erosion then dilation, square windows) with windows
    growing from 3 cells up to ``max_window``; at window ``w_k`` a cell whose
    surface rises more than ``dh_k = initial_distance + slope * (w_k -
    w_{k-1}) * cell`` (at most ``max_distance``) above its opening is an
    object (tree, shrub) and stops being ground. The opening removes objects
    narrower than the window but keeps planes and slopes, so the
    elevation threshold lets real terrain through.

    The ground surface is then the minimum surface on the cells that stayed
    ground and the last opening elsewhere (under large objects), and a
    point is ground if it lies less than ``initial_distance`` above it
    (points below it are ground too). The tight final threshold, rather than
    the last and largest ``dh_k`` (about a metre at the defaults), keeps stem
    bases and low shrubs off the ground.

    Where the ground is seen only in scraps (a clip that cut it away, a
    cloud whose ground was removed, dense understorey), the filling of empty
    cells spreads the lowest point of a crown into a plateau the opening
    keeps. So the cells that stayed ground must lie on one terrain: they
    are joined into stretches, and a stretch standing higher or lower off
    the main one than ``slope`` allows, give or take a metre, is dropped
    (a crown, or a stray cluster under the ground); a terrain that would
    leave more than 1 % of the points over a metre under it is a crown with
    stems beneath, and is not taken for the main one (on a tree whose ground
    was not scanned at all, the stem's foot then is). See
    :func:`_one_terrain`; a cloud whose ground is one stretch is untouched.

    Args:
        cloud: The points (a :class:`~vdt.PointCloud` or an ``(n, 3)`` array, metres).
        cell: Grid cell (m), about the ground point spacing under the
            canopy, and small enough that terrain is nearly planar in it (default 0.5).
        max_window: Largest opening window (m): wider than the widest object
            that is not ground (a crown whose ground is hidden), default 8.0.
        slope: Steepest terrain slope expected (rise over run, 0.3 = 17 deg);
            scales the threshold with window size (default 0.3).
        initial_distance: Elevation threshold at the smallest window and the
            final ground tolerance above the surface (m), a few range-noise
            sigmas plus terrain roughness in a cell (default 0.15).
        max_distance: Cap on the elevation threshold (m), below the height of
            the lowest solid object to be removed (default 2.5).
        growth: ``"exponential"`` (default) or ``"linear"`` window growth
            (:func:`pmf_windows`).

    Returns:
        Boolean mask, ``True`` for ground points.

    Raises:
        ValueError: empty cloud, non-finite coordinates, non-positive
            parameters, a grid over 100 M cells, a ``max_window`` under three cells.
    """
    xyz = _xyz(cloud, "classify_ground")
    positive_lengths(cell=cell, max_window=max_window, initial_distance=initial_distance, max_distance=max_distance)
    cell, max_window, initial_distance, max_distance = map(float, (cell, max_window, initial_distance, max_distance))
    if not (np.isfinite(slope) and slope >= 0):
        raise ValueError(f"slope must be a non-negative rise over run, got {slope!r}")
    windows = pmf_windows(cell, max_window, growth=growth)
    grid = _Grid.around(xyz[:, :2], cell, "classify_ground")
    j, i = grid.index(xyz[:, :2])
    flat = j * grid.shape[1] + i
    zmin = np.full(grid.shape[0] * grid.shape[1], np.inf)
    np.minimum.at(zmin, flat, xyz[:, 2])
    zmin = zmin.reshape(grid.shape)
    empty = ~np.isfinite(zmin)
    zmin = _fill_nearest(zmin, empty)

    surface = zmin
    ground_cell = ~empty  # filled-in cells never count as ground evidence
    previous = 1
    for w in windows:
        opened = ndimage.grey_opening(surface, size=(w, w), mode="nearest")
        dh = min(initial_distance + slope * (w - previous) * cell, max_distance)
        ground_cell &= (zmin - opened) <= dh
        surface = opened
        previous = w

    # where the ground is seen in patches, the nearest-cell filling spreads
    # the lowest point of a crown or of a stray cluster below the ground
    # over a plateau wider than the windows, which the opening keeps (on
    # the real LPine1_demo, where 4 % of the cells hold ground, crowns 8 m
    # up passed as terrain and trees were measured from there): keep the
    # ground cells that lie on one terrain with the main stretch of it
    ground_cell, upper, lower = _one_terrain(zmin, ground_cell, cell, slope, flat, xyz[:, 2])
    if upper is not None:
        # and under such a plateau the opening is the plateau: the nearest ground there instead
        off = (surface > upper + TERRAIN_ROUGHNESS) | (surface < lower - TERRAIN_ROUGHNESS)
        surface = np.where(off, _fill_nearest(zmin, ~ground_cell), surface)
    final = np.where(ground_cell, zmin, surface)
    # Bilinear between cell minima, not the point's own cell minimum: on a
    # slope a cell's far side stands a whole cell's rise above its minimum.
    ref = _bilinear(final, grid.origin, cell, xyz[:, 0], xyz[:, 1])
    mask: BoolArray = (xyz[:, 2] - ref) <= initial_distance
    return mask


def _cone(z: FloatArray, seeds: BoolArray, cell: float, rise: float) -> FloatArray:
    """Per cell, the lowest ``z[c'] + rise * |c - c'|`` over the ``seeds``
    cells ``c'``: the highest a terrain no steeper than ``rise`` can stand
    if those cells are ground (distances along 8-connected grid paths, at
    most 8 % over the straight line)."""
    from scipy import sparse
    from scipy.sparse import csgraph

    ny, nx = z.shape
    n = ny * nx
    idx = np.arange(n).reshape(ny, nx)
    a = [idx[:, :-1], idx[:-1, :], idx[:-1, :-1], idx[:-1, 1:]]
    b = [idx[:, 1:], idx[1:, :], idx[1:, 1:], idx[1:, :-1]]
    step = [1.0, 1.0, np.sqrt(2.0), np.sqrt(2.0)]
    src = np.flatnonzero(seeds.ravel())
    low = float(z.ravel()[src].min())
    # one source joined to every seed cell by its height above the lowest
    rows = np.concatenate([x.ravel() for x in a] + [np.full(len(src), n)])
    cols = np.concatenate([x.ravel() for x in b] + [src])
    w = np.concatenate([np.full(x.size, rise * cell * st) for x, st in zip(a, step)]
                       + [np.maximum(z.ravel()[src] - low, 1e-9)])  # a zero weight reads as no edge
    g = sparse.coo_matrix((w, (rows, cols)), shape=(n + 1, n + 1)).tocsr()
    d = csgraph.dijkstra(g, directed=False, indices=n)
    return (d[:n] + low).reshape(ny, nx)


def _one_terrain(z: FloatArray, ground: BoolArray, cell: float, slope: float, point_cell: npt.NDArray[np.intp],
                 point_z: FloatArray) -> tuple[BoolArray, FloatArray | None, FloatArray | None]:
    """The ground cells on one terrain, and the highest and lowest that
    terrain can stand in every cell (None, None where all the ground cells
    are one stretch: nothing to check). ``point_cell`` and ``point_z``: each
    point's flat cell index and height.

    Ground cells are joined into stretches (:data:`TERRAIN_LINK`,
    :data:`TERRAIN_LINK_RISE`, :data:`TERRAIN_STEP`). Each of the largest
    stretches (:data:`TERRAIN_CANDIDATES`) is tried as the main one: with
    it go the cells no steeper climb than ``slope`` (give or take
    :data:`TERRAIN_ROUGHNESS`) reaches from it, up or down. A try that
    leaves more than :data:`TERRAIN_MAX_BELOW` of the points under it is a
    crown, with stems standing beneath; of the others, the one that keeps
    the most cells is the terrain (the largest stretch alone will not do:
    where ground is seen in scraps, a crown's lowest points can make a
    bigger one than any scrap of the ground). If every try leaves that many
    under it (a tree whose ground was cut away, its stem standing on its
    lowest points), the one that leaves the fewest."""
    from scipy import sparse
    from scipy.sparse import csgraph

    j, i = np.nonzero(ground)
    if len(j) < 2:
        return ground, None, None
    zz = z[j, i]
    ij = np.c_[i, j]
    # neighbouring cells first; then, across gaps, only from the cells at the
    # edge of a stretch (fewer than eight joined neighbours): on a plot of
    # dense ground every cell's pairs within the link distance would be tens
    # of millions
    ny, nx = ground.shape
    number = np.full(ground.shape, -1, np.int64)
    number[j, i] = np.arange(len(j))
    links = []
    for dj, di in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = number[:ny - dj, max(0, -di):nx - max(0, di)]
        b = number[dj:, max(0, di):nx - max(0, -di)]
        both = (a >= 0) & (b >= 0)
        links.append(np.c_[a[both], b[both]])
    pairs = np.vstack(links)
    gap = np.hypot(*(ij[pairs[:, 0]] - ij[pairs[:, 1]]).T) * cell
    on = np.abs(zz[pairs[:, 0]] - zz[pairs[:, 1]]) <= TERRAIN_LINK_RISE * gap + TERRAIN_STEP
    pairs = pairs[on]
    edge = np.flatnonzero(np.bincount(pairs.ravel(), minlength=len(j)) < 8)
    far = edge[cKDTree(ij[edge] * cell).query_pairs(TERRAIN_LINK, output_type="ndarray")]
    d = np.hypot(*(ij[far[:, 0]] - ij[far[:, 1]]).T) * cell
    far = far[np.abs(zz[far[:, 0]] - zz[far[:, 1]]) <= TERRAIN_LINK_RISE * d + TERRAIN_STEP]
    pairs = np.vstack([pairs, far])
    g = sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(j), len(j)))
    n, comp = csgraph.connected_components(g, directed=False)
    if n == 1:
        return ground, None, None

    def bounds(cells: BoolArray) -> tuple[FloatArray, FloatArray]:
        rise = max(slope, 1e-3)  # a flat cone still orders the cells by distance
        return _cone(z, cells, cell, rise), -_cone(-z, cells, cell, rise)

    tries = []
    for k in np.argsort(-np.bincount(comp), kind="stable")[:TERRAIN_CANDIDATES]:
        seeds = np.zeros_like(ground)
        seeds[j[comp == k], i[comp == k]] = True
        upper, lower = bounds(seeds)
        keep = (comp == k) | ((zz <= upper[j, i] + TERRAIN_ROUGHNESS) & (zz >= lower[j, i] - TERRAIN_ROUGHNESS))
        below = int(np.count_nonzero(point_z < lower.ravel()[point_cell] - TERRAIN_ROUGHNESS))
        tries.append((below > TERRAIN_MAX_BELOW * len(point_z), below if below > TERRAIN_MAX_BELOW * len(point_z) else 0,
                      -int(keep.sum()), keep))
    best = min(tries, key=lambda t: t[:3])[3]
    out = np.zeros_like(ground)
    out[j[best], i[best]] = True
    return (out, *bounds(out))


def dropped_ground(
    cloud: PointCloud,
    kept: BoolArray,
    *,
    use_existing: bool | Literal["auto"] = "auto",
    **pmf: Any,
) -> BoolArray:
    """Of the points the noise filter dropped (``~kept``), those that lie on the ground.

    Where the ground was scanned sparsely (a clip thinned, far from the
    scanners, under dense understorey) its points lie tens of centimetres
    apart, while a stem's lie millimetres apart: to the statistical outlier
    removal (:func:`remove_noise`) they look isolated. On the real spanner
    ``TLS_Clip.laz`` it dropped the lowest points of 655 of its 701 square
    metres; the PMF then took a stem's underside 4 m up for terrain, and a
    tree was measured from there. Yet ground seen sparsely is still a
    surface, where the noise the filter is there for lies alone: a dropped
    point with at least :data:`GROUND_BACK_NEIGHBOURS` other dropped points
    within :data:`GROUND_BACK_RADIUS` of it horizontally and
    :data:`GROUND_BACK_RISE` of its level is scanned surface. The PMF
    (:func:`classify_ground`, ``pmf``) runs on the kept points with those,
    or the file's ground class is read, as :func:`ground_stage` would; the
    dropped points it calls ground are the answer. Noise under the ground,
    which would pull the PMF's surface down, is left out before it runs.

    Args:
        cloud: The unfiltered points (metres).
        kept: The noise filter's mask over ``cloud`` (:func:`remove_noise`).
        use_existing: Whether the file's ground class stands for the PMF,
            as in :func:`ground_stage`.
        pmf: :func:`classify_ground` settings (metres).

    Returns:
        Boolean mask over ``cloud``, ``True`` for dropped points on the ground.

    Example:
        >>> rng = np.random.default_rng(0)
        >>> floor = np.c_[rng.uniform(0, 10, (400, 2)), np.zeros(400)]     # 4 points per m2
        >>> stem = np.c_[rng.normal(5, 0.01, (20000, 2)), rng.uniform(0, 5, 20000)]
        >>> pc = PointCloud(np.vstack([floor, stem]))
        >>> _, kept = remove_noise(pc)
        >>> int((~kept[:400]).sum()) > 300, int(dropped_ground(pc, kept)[:400].sum()) > 300
        (True, True)
    """
    xyz = _xyz(cloud, "dropped_ground")
    kept = np.asarray(kept, dtype=bool)
    if kept.shape != (len(xyz),):
        raise ValueError(f"dropped_ground: kept must be a mask of the cloud's {len(xyz)} points, got shape {kept.shape}")
    out = np.zeros(len(xyz), bool)
    dropped = np.flatnonzero(~kept)
    if len(dropped) == 0:
        return out
    # a ball in coordinates whose heights are stretched: GROUND_BACK_RADIUS
    # across, GROUND_BACK_RISE up and down
    q = xyz[dropped] * np.array([1.0, 1.0, GROUND_BACK_RADIUS / GROUND_BACK_RISE])
    # the nearest few only: in a crown the dropped points lie hundreds to a ball
    dist, _ = cKDTree(q).query(q, k=GROUND_BACK_NEIGHBOURS + 1, distance_upper_bound=GROUND_BACK_RADIUS)
    surface = dropped[np.isfinite(dist[:, -1])]
    if len(surface) == 0:
        return out
    existing = _existing_ground(cloud, use_existing)
    if existing is not None:
        out[surface[existing[surface]]] = True
        return out
    tried = kept.copy()
    tried[surface] = True
    on = np.zeros(len(xyz), bool)
    on[tried] = classify_ground(xyz[tried], **pmf)
    out[surface[on[surface]]] = True
    return out


# --------------------------------------------------------------------------
# 3. Terrain model


@dataclass(frozen=True)
class DTM:
    """A raster terrain model.

    Attributes:
        origin: ``(x, y)`` of the grid's lower-left corner (m).
        cell: Cell size (m).
        z: Terrain height (m), shape ``(ny, nx)``; ``z[j, i]`` is the height
            at the cell centre ``origin + ((i + 0.5) cell, (j + 0.5) cell)``.
        filled: ``True`` where the cell had no ground point and was interpolated.
    """

    origin: tuple[float, float]
    cell: float
    z: FloatArray
    filled: BoolArray = field(default_factory=lambda: np.zeros((0, 0), bool))

    @property
    def shape(self) -> tuple[int, int]:
        """``(ny, nx)``."""
        return self.z.shape  # type: ignore[return-value]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of the grid (m)."""
        ny, nx = self.z.shape
        x0, y0 = self.origin
        return (x0, y0, x0 + nx * self.cell, y0 + ny * self.cell)

    def height(self, x: npt.ArrayLike, y: npt.ArrayLike) -> FloatArray:
        """Terrain height (m) at ``(x, y)``: bilinear between cell centres,
        vectorised (any broadcastable shapes); outside the grid the nearest
        edge cell's height."""
        xb, yb = np.broadcast_arrays(np.asarray(x, np.float64), np.asarray(y, np.float64))
        out = _bilinear(self.z, self.origin, self.cell, xb.ravel(), yb.ravel())
        return out.reshape(xb.shape)

    __call__ = height


def dtm(
    cloud_or_ground_xyz: PointCloud | npt.ArrayLike,
    *,
    cell: float = 0.25,
    statistic: Literal["mean", "min"] = "mean",
) -> DTM:
    """A raster terrain model from ground points.

    Each cell takes the ``statistic`` of its ground points' heights: the
    mean (default; averages range noise away), moved from the points'
    centroid to the cell centre along the raster's local gradient, or the
    minimum (no such correction; biased low by the noise and the in-cell slope). Cells without
    ground points are interpolated linearly between the filled cells
    (:func:`scipy.interpolate.griddata`) and, outside their convex hull,
    take the nearest filled cell.

    Args:
        cloud_or_ground_xyz: Ground points only: a :class:`~vdt.PointCloud`
            or an ``(n, 3)`` array (m); e.g. ``cloud.subset(classify_ground(cloud))``.
        cell: Cell size (m), default 0.25.
        statistic: ``"mean"`` or ``"min"``.

    Raises:
        ValueError: no points (``"no ground points: ..."``), non-finite
            coordinates, a grid over 100 M cells.
    """
    if isinstance(cloud_or_ground_xyz, PointCloud):
        n = len(cloud_or_ground_xyz)
    else:
        a = np.asarray(cloud_or_ground_xyz, dtype=np.float64)
        n = len(a) if a.ndim == 2 else -1
    if n == 0:
        raise ValueError(
            "no ground points: the cloud may be cropped above the ground; "
            "pass use_existing=False or a larger max_window"
        )
    xyz = _xyz(cloud_or_ground_xyz, "dtm")
    positive_lengths(cell=cell)
    cell = float(cell)
    if statistic not in ("mean", "min"):
        raise ValueError(f'dtm: statistic must be "mean" or "min", got {statistic!r}')
    grid = _Grid.around(xyz[:, :2], cell, "dtm")
    ny, nx = grid.shape
    j, i = grid.index(xyz[:, :2])
    flat = j * nx + i
    count = np.bincount(flat, minlength=ny * nx)
    if statistic == "mean":
        z = np.bincount(flat, weights=xyz[:, 2], minlength=ny * nx) / np.maximum(count, 1)
    else:
        z = np.full(ny * nx, np.inf)
        np.minimum.at(z, flat, xyz[:, 2])
    z = z.reshape(ny, nx)
    empty = (count == 0).reshape(ny, nx)
    if empty.any():
        z = _interpolate_holes(z, empty)
    if statistic == "mean" and min(nx, ny) >= 2:
        # A cell's mean height belongs to its points' centroid, which on a
        # slope with uneven sampling (near a scanner, beside a stem) is not
        # the cell centre; move it there along the raster's own gradient.
        n = np.maximum(count, 1)
        cx = (np.bincount(flat, weights=xyz[:, 0], minlength=ny * nx) / n).reshape(ny, nx)
        cy = (np.bincount(flat, weights=xyz[:, 1], minlength=ny * nx) / n).reshape(ny, nx)
        dx = np.where(empty, 0.0, cx - (grid.origin[0] + (np.arange(nx) + 0.5) * cell)[None, :])
        dy = np.where(empty, 0.0, cy - (grid.origin[1] + (np.arange(ny) + 0.5) * cell)[:, None])
        gy, gx = np.gradient(z, cell)
        z = z - gx * dx - gy * dy
        if empty.any():  # the holes again, now from corrected rims
            z = _interpolate_holes(z, empty)
    return DTM(grid.origin, cell, z, empty)


def _interpolate_holes(z: FloatArray, empty: BoolArray) -> FloatArray:
    from scipy.interpolate import griddata

    z = z.copy()
    full = ~empty
    # Only filled cells that border a hole shape the interpolation; the
    # triangulation then stays small on large rasters with few holes.
    rim = full & ndimage.binary_dilation(empty, structure=np.ones((3, 3), bool))
    src = np.argwhere(rim)
    dst = np.argwhere(empty)
    if len(src) >= 3:
        try:
            lin = griddata(src, z[rim], dst, method="linear")
        except Exception:  # collinear rim (a single row of cells): nearest only
            lin = np.full(len(dst), np.nan)
    else:
        lin = np.full(len(dst), np.nan)
    z[empty] = lin
    still = np.isnan(z)
    if still.any():
        z = _fill_nearest(z, still)
    return z


# --------------------------------------------------------------------------
# 4. Heights and the stage


def normalise_heights(cloud: PointCloud | npt.ArrayLike, dtm: DTM) -> FloatArray:
    """Height of every point above the terrain (m): ``z - dtm.height(x, y)``."""
    xyz = _xyz(cloud, "normalise_heights")
    return xyz[:, 2] - dtm.height(xyz[:, 0], xyz[:, 1])


@dataclass
class GroundResult:
    """What :func:`ground_stage` found.

    Attributes:
        cloud: The points after noise removal.
        ground: Ground mask over ``cloud``.
        dtm: The terrain model from the ground points.
        height: Height above the terrain of every point of ``cloud`` (m).
        params: The settings used; ``"source"``: ``"existing"`` (the
            file's class 2) or ``"pmf"``; with ``denoise``,
            ``"n_ground_back"``: how many points the noise filter dropped
            were given back as ground (:func:`dropped_ground`).
        timings: Seconds per step (``noise``, ``ground``, ``dtm``, ``height``, ``total``).
        kept: Mask over the input cloud of the points in :attr:`cloud` (all
            ``True`` without noise removal): how results map back to the input.
    """

    cloud: PointCloud
    ground: BoolArray
    dtm: DTM
    height: FloatArray
    params: dict[str, Any]
    timings: dict[str, float]
    kept: BoolArray | None = None


def _existing_ground(cloud: PointCloud, use_existing: bool | Literal["auto"]) -> BoolArray | None:
    """The file's ground (class 2) over ``cloud`` if :func:`ground_stage`
    is to keep it (``use_existing``), else None (the PMF's turn)."""
    cls = cloud.attributes.get("classification")
    existing = None if cls is None else (np.asarray(cls) == GROUND_CLASS)
    if use_existing is True and (existing is None or not existing.any()):
        raise ValueError(
            "no ground points: use_existing=True but the cloud has no classification 2 points; "
            "pass use_existing=False to classify the ground with the PMF"
        )
    if existing is not None and (use_existing is True or (use_existing == "auto" and existing.mean() >= 0.01)):
        return existing
    return None


def ground_stage(
    cloud: PointCloud,
    *,
    use_existing: bool | Literal["auto"] = "auto",
    denoise: bool = True,
    k: int = 8,
    std_ratio: float = 3.0,
    cell: float = 0.5,
    max_window: float = 8.0,
    slope: float = 0.3,
    initial_distance: float = 0.15,
    max_distance: float = 2.5,
    growth: Literal["exponential", "linear"] = "exponential",
    dtm_cell: float = 0.25,
    statistic: Literal["mean", "min"] = "mean",
) -> GroundResult:
    """Noise removal, ground classification, terrain model and heights.

    Args:
        cloud: The points.
        use_existing: ``"auto"`` (default): keep the file's ground (LAS class
            2) if at least 1 % of the points carry it, else run the PMF;
            ``True``: always keep it; ``False``: always run the PMF.
        denoise: Run the noise filter first (:func:`filter_noise`, ``k``,
            ``std_ratio``); the PMF's minimum surface is pulled down by any
            point below the ground. The dropped points that lie on the
            ground, scanned sparsely, are given back.
        cell, max_window, slope, initial_distance, max_distance, growth:
            :func:`classify_ground` (metres).
        dtm_cell, statistic: :func:`dtm` (metres).

    Raises:
        ValueError: as the stages do; ``use_existing=True`` on a cloud
            without class 2 points; no ground found.
    """
    if use_existing not in ("auto", True, False):
        raise ValueError(f'use_existing must be "auto", True or False, got {use_existing!r}')
    _xyz(cloud, "ground_stage")
    params: dict[str, Any] = dict(
        use_existing=use_existing, denoise=denoise, k=k, std_ratio=std_ratio, cell=cell,
        max_window=max_window, slope=slope, initial_distance=initial_distance,
        max_distance=max_distance, growth=growth, dtm_cell=dtm_cell, statistic=statistic,
    )
    timings: dict[str, float] = {}
    t0 = t = time.perf_counter()
    existing = _existing_ground(cloud, use_existing)
    kept = np.ones(len(cloud), bool)
    pmf = dict(cell=cell, max_window=max_window, slope=slope, initial_distance=initial_distance,
               max_distance=max_distance, growth=growth)
    if denoise:
        cloud, kept, params["n_ground_back"] = filter_noise(cloud, k=k, std_ratio=std_ratio,
                                                            use_existing=use_existing, **pmf)
        existing = None if existing is None else existing[kept]
    timings["noise"] = time.perf_counter() - t

    t = time.perf_counter()
    if existing is not None:
        ground = existing
        params["source"] = "existing"
    else:
        ground = classify_ground(cloud, **pmf)
        params["source"] = "pmf"
    timings["ground"] = time.perf_counter() - t

    t = time.perf_counter()
    model = dtm(cloud.xyz[ground], cell=dtm_cell, statistic=statistic)
    timings["dtm"] = time.perf_counter() - t
    t = time.perf_counter()
    height = normalise_heights(cloud, model)
    timings["height"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t0
    return GroundResult(cloud, ground, model, height, params, timings, kept)
