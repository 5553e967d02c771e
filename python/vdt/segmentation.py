"""Segmentation: finding the trees of a plot and giving every point to one
(issue 5, stage 3).

:func:`detect_stems` looks for stems in a band of heights around breast
height, where a stem is a near-vertical surface seen as an arc or ring and
little else is in the way; :func:`segment_trees` then grows every detected
stem through the rest of the cloud along shortest paths (scipy's Dijkstra on
a voxel graph), so crown points go to the stem they are best connected to,
not merely the nearest one; points known to be a tree's (its branches,
followed out from its stem) can seed it too. Whatever is neither a stem nor reachable from
one is reported, never silently dropped: rejected candidates with their
reason, and tall unassigned clusters that may be trees whose stem was hidden.

All lengths are metres, in the coordinates of the points given.

Example:
    >>> import numpy as np
    >>> from vdt.segmentation import detect_stems
    >>> rng = np.random.default_rng(0)
    >>> t = rng.uniform(0, 2 * np.pi, 4000); z = rng.uniform(0.9, 1.7, 4000)
    >>> stem = np.c_[3 + 0.15 * np.cos(t), 4 + 0.15 * np.sin(t), z]
    >>> found = detect_stems(stem, stem[:, 2])
    >>> len(found.stems), round(found.stems[0].diameter, 2)
    (1, 0.3)
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy import ndimage, sparse
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from .pointcloud import cell_share, check_seed, length_or_zero, points_and_heights, positive_lengths, voxelise

__all__ = ["Stem", "StemDetection", "Segmentation", "detect_stems", "segment_trees"]

FloatArray = npt.NDArray[np.float64]

#: ``tree_id`` of points that belong to no tree (ground, unreachable clutter).
UNASSIGNED = 0

#: Rounds of carrying cut-off clusters across gaps (:func:`segment_trees`):
#: a cluster reached in one round can carry the next.
MAX_BRIDGE_ROUNDS = 8

#: Stems are followed up through the points thinned to cubes of this size (m),
#: in slices this far apart and this thick (m), before the paths are grown.
FOLLOW_THIN = 0.02
FOLLOW_STEP = 0.5
FOLLOW_THICKNESS = 0.2
#: A followed slice whose piece holds more than this many times the stem's
#: median points has met another stem (or a fork) and gives no seeds.
FOLLOW_MERGED = 1.5
#: A followed stem ends where its track leans further than this from the
#: vertical (degrees): it has turned into a branch.
FOLLOW_MAX_TILT = 35.0
#: A stem followed less than this high above the band (m) gives no seeds.
FOLLOW_MIN_RISE = 3.0


@dataclass(frozen=True)
class Stem:
    """One stem found in the detection band.

    Attributes:
        tree_id: 1, 2, ... in order of detection (west to east, then south to north).
        x, y: Centre of the circle fitted to the band's points (m), at the
            band's middle height.
        diameter: That circle's diameter (m), a first guess, not the measurement.
        n_points: Points of the stem's cluster in the band.
        inlier_fraction: Share of them within the fit's tolerance of the circle.
        lean: ``(dx/dh, dy/dh)``, the stem's slope through the band (0 for vertical).
        index: Indices (into the points given) of the cluster's points near
            the circle: the seeds :func:`segment_trees` grows from.
    """

    tree_id: int
    x: float
    y: float
    diameter: float
    n_points: int
    inlier_fraction: float
    lean: tuple[float, float]
    index: npt.NDArray[np.intp] = field(repr=False)


@dataclass(frozen=True)
class StemDetection:
    """What :func:`detect_stems` found.

    Attributes:
        stems: Accepted stems.
        rejected: One dict per cluster not taken for a stem: ``x``, ``y``
            (its centroid, m), ``n_points``, ``reason``.
        params: The settings used.
    """

    stems: list[Stem]
    rejected: list[dict[str, Any]]
    params: dict[str, Any]


def _lean(xy: FloatArray, hz: FloatArray, layers: FloatArray) -> FloatArray:
    """Slope ``(dx/dh, dy/dh)`` of a stem through a band, from a robust line
    (Theil-Sen) through the centres of circles fitted layer by layer;
    zero when fewer than three layers can be fitted, at most 30 degrees."""
    from scipy.stats import theilslopes

    from .reference import fit_circle

    mids, centres = [], []
    for a, b in zip(layers[:-1], layers[1:]):
        sel = (hz >= a) & (hz < b)
        if sel.sum() < 15:
            continue
        try:
            c = np.asarray(fit_circle(xy[sel], method="pratt").centre)
        except Exception:  # a degenerate layer: its median will do
            c = np.median(xy[sel], axis=0)
        if not np.isfinite(c).all():
            c = np.median(xy[sel], axis=0)
        mids.append(0.5 * (a + b))
        centres.append(c)
    if len(mids) < 3:
        return np.zeros(2)
    c = np.array(centres)
    slope = np.array([theilslopes(c[:, d], mids)[0] for d in range(2)])
    norm = float(np.hypot(*slope))
    limit = np.tan(np.radians(30.0))
    return slope * (limit / norm) if norm > limit else slope


def _stem_test(xy: FloatArray, hz: FloatArray, band: tuple[float, float], *, min_diameter: float,
               max_diameter: float, min_inliers: float, seed: int) -> tuple[dict[str, Any] | None, str]:
    """Fits a circle to one band cluster and says whether it is a stem."""
    from .reference import fit_circle

    layers = np.linspace(band[0], band[1], 7)
    counts = np.histogram(hz, layers)[0]
    if (counts >= 3).sum() < 4:
        return None, f"not vertical: points in only {(counts >= 3).sum()} of 6 height layers of the band"
    # a leaning stem smears across a thick band: take the lean out first,
    # from per-layer centres, so the circle is fitted to one cross-section
    slope = _lean(xy, hz, layers)
    xy = xy - slope * (hz - 0.5 * (band[0] + band[1]))[:, None]
    sub = xy
    if len(sub) > 3000:  # an even subsample: the fit needs the shape, not every point
        sub = xy[np.linspace(0, len(xy) - 1, 3000).astype(int)]
    span = float(np.max(np.ptp(sub, axis=0)))
    try:
        f = fit_circle(sub, method="ransac", threshold=max(0.005, 0.02 * span), seed=seed)
    except Exception as e:  # collinear or too few: not a stem, and say why
        return None, f"no circle fits: {e}"
    d = 2.0 * f.radius
    if not (f.converged and np.isfinite(d)):
        return None, "no circle fits: the fit did not converge"
    if d < min_diameter:
        return None, f"too thin: circle diameter {d * 100:.1f} cm < min_diameter {min_diameter * 100:.1f} cm"
    if d > max_diameter:
        return None, f"too wide: circle diameter {d:.2f} m > max_diameter {max_diameter:.2f} m"
    c = np.asarray(f.centre)
    r = np.linalg.norm(xy - c, axis=1)
    tol = max(0.01, 0.1 * f.radius)
    near = np.abs(r - f.radius) < tol
    frac = float(near.mean())
    if frac < min_inliers:
        return None, (f"not a stem surface: only {frac:.0%} of the points lie within {tol * 100:.1f} cm of "
                      f"the best circle (min_inliers={min_inliers:.0%})")
    return {"x": float(c[0]), "y": float(c[1]), "diameter": d, "near": near, "frac": frac,
            "lean": (float(slope[0]), float(slope[1]))}, ""


def _merge_overlapping(found: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One stem per circle: on a sparse scan a stem's band can fall apart into
    clusters that each pass the test; those whose circles' centres lie within
    the larger radius of each other are one stem, kept with the best-supported
    fit and all their seeds."""
    out: list[dict[str, Any]] = []
    for r in sorted(found, key=lambda r: -r["n_points"]):
        for o in out:
            if np.hypot(r["x"] - o["x"], r["y"] - o["y"]) < 0.5 * max(r["diameter"], o["diameter"]):
                o["index"] = np.union1d(o["index"], r["index"])
                o["n_points"] += r["n_points"]
                break
        else:
            out.append(dict(r))
    return out


def detect_stems(
    xyz: npt.ArrayLike,
    height: npt.ArrayLike,
    *,
    band: tuple[float, float] = (1.0, 1.6),
    cell: float = 0.02,
    min_points: int = 50,
    min_diameter: float = 0.03,
    max_diameter: float = 2.0,
    min_inliers: float = 0.25,
    seed: int = 0,
) -> StemDetection:
    """Finds stems in a band of heights above the ground.

    The band's points are binned on a 2D grid of ``cell`` metres; occupied
    cells that touch (after closing one-cell gaps) form a cluster, and a
    cluster is a stem when its points stand through the band (at least four
    of six height layers hold points) and a RANSAC circle of plausible
    diameter has at least ``min_inliers`` of them near it. Clusters that fail
    are returned with the reason.

    Args:
        xyz: Points ``(n, 3)`` (m), ground removed or not (ground lies below the band).
        height: Their heights above the terrain ``(n,)`` (m).
        band: Lowest and highest height (m) of the search band.
        cell: Grid cell (m) for clustering; stems closer than about two cells merge.
        min_points: Fewest band points for a cluster to be tested.
        min_diameter, max_diameter: Plausible stem diameters (m).
        min_inliers: Least share of the cluster near its circle (branches,
            leaves and understory in the band lower it; a shrub is far below).
        seed: Seed of the RANSAC fits.

    Returns:
        A :class:`StemDetection`; stems numbered 1, 2, ... by position.

    Raises:
        ValueError: Bad shapes, NaN, a band not increasing, non-positive sizes.
    """
    p, h = points_and_heights(xyz, height)
    lo, hi = float(band[0]), float(band[1])
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo < hi):
        raise ValueError(f"band must be (low, high) heights in metres with 0 <= low < high, got {band}")
    positive_lengths(cell=cell, min_diameter=min_diameter, max_diameter=max_diameter)
    seed = check_seed(seed)
    if not 0.0 <= min_inliers <= 1.0:
        raise ValueError(f"min_inliers must be a fraction in [0, 1], got {min_inliers}")
    params = dict(band=(lo, hi), cell=cell, min_points=min_points, min_diameter=min_diameter,
                  max_diameter=max_diameter, min_inliers=min_inliers, seed=seed)
    in_band = np.flatnonzero((h >= lo) & (h <= hi))
    if len(in_band) == 0:
        return StemDetection([], [], params)
    xy = p[in_band, :2]
    origin = xy.min(axis=0)
    ij = np.floor((xy - origin) / cell).astype(np.int64)
    shape = tuple(ij.max(axis=0) + 1)
    if shape[0] * shape[1] > 400_000_000:
        raise ValueError(f"the detection band spans {shape[0] * cell:.0f} m x {shape[1] * cell:.0f} m: "
                         f"too large a grid at cell={cell} m; check the units (metres?) or tile the plot")
    occupied = np.zeros(shape, bool)
    occupied[ij[:, 0], ij[:, 1]] = True
    # closing bridges the one-cell holes between scan lines on a sparse stem
    closed = ndimage.binary_closing(occupied, structure=np.ones((3, 3), bool)) | occupied
    labels, n = ndimage.label(closed, structure=np.ones((3, 3), bool))
    lab = labels[ij[:, 0], ij[:, 1]]
    order = np.argsort(lab, kind="stable")
    bounds = np.searchsorted(lab[order], np.arange(1, n + 2))
    found: list[dict[str, Any]] = []
    rejected: list[dict[str, Any]] = []
    for k in range(n):
        idx = order[bounds[k]:bounds[k + 1]]
        if len(idx) == 0:
            continue
        cxy = xy[idx]
        if len(idx) < min_points:
            # single stray returns are the norm, not news: report only clusters of some size
            if len(idx) >= 10:
                rejected.append({"x": float(cxy[:, 0].mean()), "y": float(cxy[:, 1].mean()), "n_points": int(len(idx)),
                                 "reason": f"too few points in the band ({len(idx)} < min_points={min_points})"})
            continue
        res, why = _stem_test(cxy, h[in_band[idx]], (lo, hi), min_diameter=min_diameter,
                              max_diameter=max_diameter, min_inliers=min_inliers, seed=seed)
        if res is None:
            rejected.append({"x": float(cxy[:, 0].mean()), "y": float(cxy[:, 1].mean()),
                             "n_points": int(len(idx)), "reason": why})
            continue
        res["index"] = in_band[idx[res.pop("near")]]
        res["n_points"] = int(len(idx))
        found.append(res)
    found = _merge_overlapping(found)
    found.sort(key=lambda r: (round(r["x"], 1), r["y"]))
    stems = [Stem(k + 1, r["x"], r["y"], r["diameter"], r["n_points"], r["frac"], r["lean"], r["index"])
             for k, r in enumerate(found)]
    return StemDetection(stems, rejected, params)


@dataclass(frozen=True)
class Segmentation:
    """What :func:`segment_trees` did.

    Attributes:
        tree_id: Per point, the tree it belongs to (``Stem.tree_id``), or
            :data:`UNASSIGNED` (0) for ground and points no stem reaches.
        path_length: Per point, the shortest-path cost from its tree's
            stem seeds through the voxel graph (``inf`` if unassigned): its
            length in metres, with the stretches off the wood counted
            ``leaf_cost`` times when a wood mask was given, plus the seed's
            height above the band's middle where stems are followed.
        unassigned: One dict per cluster of unassigned points at least
            ``report_height`` tall: ``x``, ``y`` (centroid, m), ``z_min``,
            ``z_max``, ``n_points``, ``reason``. These may be trees whose
            stem was hidden in the detection band.
        params: The settings used, and counts.
    """

    tree_id: npt.NDArray[np.int32]
    path_length: FloatArray
    unassigned: list[dict[str, Any]]
    params: dict[str, Any]


def segment_trees(
    xyz: npt.ArrayLike,
    height: npt.ArrayLike,
    stems: StemDetection | list[Stem],
    *,
    exclude: npt.ArrayLike | None = None,
    wood: npt.ArrayLike | None = None,
    leaf_cost: float = 5.0,
    voxel: float = 0.08,
    max_gap: float = 0.5,
    float_gap: float = 1.5,
    report_height: float = 2.0,
    follow_stems: bool = True,
    known: Mapping[int, npt.ArrayLike] | None = None,
) -> Segmentation:
    """Gives every point to a tree by shortest paths from the detected stems.

    Points (less ``exclude``, typically the ground) are thinned to ``voxel``
    cells; cells whose centroids lie within ``1.8 voxel`` are joined by an
    edge as long as their distance, and Dijkstra's algorithm from all stems'
    seed cells at once gives each cell to the stem with the shortest path to
    it. Cells that no path reaches (occlusion cuts a crown off) are given to
    the nearest reached tree across a gap of at most ``max_gap``, in up to
    :data:`MAX_BRIDGE_ROUNDS` rounds so that a piece cut off from a piece
    that was itself cut off follows it. A cluster still cut off that
    floats, all of it at least ``report_height`` above the terrain, cannot
    be a tree standing on the ground: it is a crown top hidden behind the
    leaves below, and it may then jump up to ``float_gap`` (after the near
    jumps, so that a nearer part claims it first). On the simulated 20-year
    rubber plot two tops 0.65 m above the rest of their trees are carried
    so, and those trees' heights come within 0.2 m. The rest stay
    unassigned, and clusters of them taller than ``report_height`` are
    reported as possible undetected trees.

    Stems that lean across each other: above the point where they touch,
    the shortest path up one can be the other's, whose climb to that point
    was shorter, and then the whole upper stem and crown go with it. So each
    stem is first followed up from the band, slice by slice
    (:func:`vdt.slicing.track`, through the wood points when a mask is
    given), as long as every slice holds its ring, its points stay joined
    to the band's and it keeps within :data:`FOLLOW_MAX_TILT` of the
    vertical, and the cells of a stem followed at least
    :data:`FOLLOW_MIN_RISE` up are seeds too (not where two stems' pieces
    meet). Every seed starts at its height above the
    band's middle: a stem's climb counts as its rise, so a leaning stem is
    not handicapped against a straighter one it crosses. On three simulated
    20-year rubber plots (30 trees, tilts to 25 degrees) this takes the mean
    height error from 1.23 to 0.29 m (the worst from 9.5 to 1.7 m) and the
    branch points given to the right tree from 90.9 to 93.3 %.

    Where crowns interlock, the shortest path to the far end of a long
    branch can run up the neighbour's stem and across through leaves. A
    tree's own path runs along wood: given ``wood`` (a per-point mask, e.g.
    :meth:`vdt.woodleaf.WoodLeaf.at` a low threshold, so that thin branches
    count), an edge costs its length only between two wood cells (30 % or
    more of their points wood) and ``leaf_cost`` times it otherwise. On the
    simulated 10-year rubber plot (2 m spacing) this halves the E-W crown
    width error (0.76 to 0.38 m mean, ``benches/skeleton_metrics.py``);
    with the truth's wood labels it does better still, so there the
    wood/leaf score is what limits it.

    Args:
        xyz: Points ``(n, 3)`` (m).
        height: Heights above the terrain ``(n,)`` (m).
        stems: From :func:`detect_stems`.
        exclude: Mask of points to leave out (ground); they stay unassigned.
        wood: Mask of wood points: paths prefer them (``None``: all alike).
        leaf_cost: Cost per metre of an edge off the wood, relative to one on it (>= 1).
        voxel: Graph cell (m): coarser is faster and bridges more occlusion.
        max_gap: Largest jump (m) from a cut-off cluster to a tree.
        float_gap: Largest jump (m) from a cut-off cluster that floats
            (lowest point at least ``report_height`` above the terrain); no
            such longer jumps if it is not above ``max_gap``.
        report_height: Vertical extent (m) of an unassigned cluster worth
            reporting, and the height above the terrain from which a
            cut-off cluster floats.
        follow_stems: Follow each stem up before growing the paths (see
            above); False grows them from the band's seeds alone.
        known: Points known to be a tree's, by its ``tree_id``: indices
            into ``xyz``, e.g. the far ends of branches followed out from its
            stem (see :func:`vdt.pipeline.measure_plot`'s ``branch_step``).
            They are seeds too, starting at their height above the band's
            middle like a followed stem's; a cell two trees know is neither's.

    Raises:
        ValueError: Bad shapes, NaN, non-positive sizes, a mask of the wrong length.
    """
    p, h = points_and_heights(xyz, height)
    positive_lengths(voxel=voxel, max_gap=max_gap)
    length_or_zero("float_gap", float_gap, "no longer jumps")
    if not (np.isfinite(leaf_cost) and leaf_cost >= 1.0):
        raise ValueError(f"leaf_cost must be a factor of at least 1, got {leaf_cost}")
    is_wood = None
    if wood is not None:
        is_wood = np.asarray(wood, bool)
        if is_wood.shape != (len(p),):
            raise ValueError(f"wood must be a mask of {len(p)} points, got shape {is_wood.shape}")
    stem_list = stems.stems if isinstance(stems, StemDetection) else list(stems)
    keep = np.ones(len(p), bool)
    if exclude is not None:
        ex = np.asarray(exclude, bool)
        if ex.shape != (len(p),):
            raise ValueError(f"exclude must be a mask of {len(p)} points, got shape {ex.shape}")
        keep &= ~ex
    tree_id = np.full(len(p), UNASSIGNED, np.int32)
    path_length = np.full(len(p), np.inf)
    params: dict[str, Any] = dict(voxel=voxel, max_gap=max_gap, float_gap=float_gap, report_height=report_height,
                                  leaf_cost=leaf_cost if is_wood is not None else None, follow_stems=follow_stems)
    kept = np.flatnonzero(keep)
    if len(kept) == 0 or not stem_list:
        params.update(n_cells=0, n_bridged=0, n_bridged_floating=0, n_followed=0, n_known=0)
        return Segmentation(tree_id, path_length, _report(p, h, kept, np.zeros(len(kept), bool), voxel,
                                                          report_height), params)
    cells, inverse = voxelise(p[kept], voxel)
    kd = cKDTree(cells)
    pairs = kd.query_pairs(1.8 * voxel, output_type="ndarray")
    w = np.linalg.norm(cells[pairs[:, 0]] - cells[pairs[:, 1]], axis=1)
    if is_wood is not None:
        on_wood = cell_share(inverse, is_wood[kept], len(cells)) >= 0.3
        w = np.where(on_wood[pairs[:, 0]] & on_wood[pairs[:, 1]], w, leaf_cost * w)
    # a zero-length edge would read as "no edge" in a sparse matrix
    w = np.maximum(w, 1e-6)
    graph = sparse.coo_matrix((w, (pairs[:, 0], pairs[:, 1])), shape=(len(cells), len(cells))).tocsr()
    # the graph's connected parts: a followed stem's cells must be in its
    # band's, and the cells no path reaches are whole parts, carried whole
    comp = csgraph.connected_components(graph, directed=False)[1]

    # seed cells: each stem's seed points' cells, first stem wins a shared cell
    pos = np.full(len(p), -1, np.int64)
    pos[kept] = np.arange(len(kept))
    seed_cells, seed_tree, seed_cost = [], [], []
    taken: set[int] = set()
    # where each stem's paths start: the middle of its band's points
    band_z = [float(np.mean(p[s.index, 2])) for s in stem_list]
    for s, z0 in zip(stem_list, band_z):
        c = np.unique(inverse[pos[s.index][pos[s.index] >= 0]])
        c = np.array([v for v in c if v not in taken], np.int64)
        taken.update(c.tolist())
        seed_cells.append(c)
        seed_tree.append(np.full(len(c), s.tree_id, np.int32))
        # paths start at the band's middle, as the followed stem's climb does
        seed_cost.append(np.maximum(cells[c, 2] - z0, 0.0) if follow_stems else np.zeros(len(c)))
    band_cells = np.fromiter(taken, np.int64, len(taken))  # the band's seeds stay their stems'
    n_followed = 0
    if follow_stems and stem_list:
        on = None if is_wood is None else is_wood[kept]
        fc, ft, fd = _follow_stems(p, kept, inverse, stem_list, band_z, on)
        # no further than the stem's own points reach: a piece past a gap
        # (a crown top behind leaves) is the gap bridging's to judge
        joined = np.zeros(len(fc), bool)
        for c, s in zip(seed_cells, stem_list):
            joined |= (ft == s.tree_id) & np.isin(comp[fc], comp[c])
        free = joined & ~np.isin(fc, band_cells)
        seed_cells.append(fc[free])
        seed_tree.append(ft[free])
        seed_cost.append(fd[free])
        n_followed = int(free.sum())
    n_known = 0
    if known:
        kc, kt, kz = _known_cells(known, pos, inverse, cells, stem_list, band_z, len(p))
        free = ~np.isin(kc, band_cells)
        if n_followed:  # a followed stem's cells stay its own
            free &= ~np.isin(kc, seed_cells[-1])
        seed_cells.append(kc[free])
        seed_tree.append(kt[free])
        seed_cost.append(kz[free])
        n_known = int(free.sum())
    sc = np.concatenate(seed_cells) if seed_cells else np.zeros(0, np.int64)
    st = np.concatenate(seed_tree) if seed_tree else np.zeros(0, np.int32)
    cell_tree = np.full(len(cells), UNASSIGNED, np.int32)
    cell_dist = np.full(len(cells), np.inf)
    if len(sc):
        # one source per tree, joined to its seed cells by edges as long as
        # their rise above the band: paths from a followed stem start where
        # they leave it, at the cost of climbing it
        trees = np.unique(st)
        source = len(cells) + np.searchsorted(trees, st)
        aug = sparse.coo_matrix((np.r_[w, np.maximum(np.concatenate(seed_cost), 1e-6)],
                                 (np.r_[pairs[:, 0], source], np.r_[pairs[:, 1], sc])),
                                shape=(len(cells) + len(trees),) * 2).tocsr()
        dist, _, sources = csgraph.dijkstra(aug, directed=False, indices=len(cells) + np.arange(len(trees)),
                                            min_only=True, return_predecessors=True)
        dist, sources = dist[:len(cells)], sources[:len(cells)]
        reached = np.isfinite(dist)
        cell_tree[reached] = trees[sources[reached] - len(cells)]
        cell_dist[reached] = dist[reached]
    # crowns cut off by occlusion: hop to the nearest reached cell, whole
    # clusters at a time so a cluster is not split between trees
    lost = np.flatnonzero(cell_tree == UNASSIGNED)
    if len(lost) == len(cells):  # no stem reached anything: nowhere to carry to
        lost = lost[:0]
    # whole clusters are carried, so the clusters stay those of the first
    # round: the unreached parts of the graph, numbered from 0
    comp_all = np.unique(comp[lost], return_inverse=True)[1].ravel() if len(lost) else lost
    n_bridged = _bridge(cells, cell_tree, cell_dist, lost, comp_all, max_gap)
    n_floating = 0
    if float_gap > max_gap and len(lost):
        # a cluster that stays off the ground cannot be a tree of its own:
        # a crown top behind leaves, further from its tree than a gap between
        # parts; after the near jumps, so that a nearer part claims it first
        low = np.full(len(cells), np.inf)
        np.minimum.at(low, inverse, h[kept])
        bottom = np.full(comp_all.max() + 1, np.inf)
        np.minimum.at(bottom, comp_all, low[lost])
        floats = bottom[comp_all] >= report_height
        n_floating = _bridge(cells, cell_tree, cell_dist, lost[floats], comp_all[floats], float_gap)
        n_bridged += n_floating
    tree_id[kept] = cell_tree[inverse]
    path_length[kept] = cell_dist[inverse]
    params.update(n_cells=int(len(cells)), n_edges=int(len(pairs)), n_bridged=int(n_bridged),
                  n_bridged_floating=int(n_floating), n_followed=n_followed, n_known=n_known)
    unassigned_mask = cell_tree[inverse] == UNASSIGNED
    return Segmentation(tree_id, path_length, _report(p, h, kept, unassigned_mask, voxel, report_height), params)


#: How far (m) round a twig's points the points go with them (:func:`claim_round`):
#: about the spread of the leaves round a twig.
CLAIM_RADIUS = 0.3


def claim_round(
    tree_id: npt.ArrayLike,
    xyz: npt.ArrayLike,
    claims: Mapping[int, npt.ArrayLike],
    *,
    radius: float = CLAIM_RADIUS,
    movable: npt.ArrayLike | None = None,
) -> npt.NDArray[np.int32]:
    """Gives the points round points known to be a tree's to that tree,
    after the paths: each claimed point, and each ``movable`` point within
    ``radius`` of one, goes to the tree of the claimed point nearest it.

    Where crowns interlock, the shortest path to a twig's leaves can be a
    neighbour's: the twig is too thin for the wood score, and through
    leaves the neighbour's branch is nearer. A twig found along its own
    branch (:func:`vdt.branches.twig_lines`) says whose the leaves round it
    are. As seeds of the paths instead, the twigs' points also open paths
    on past them: on a simulated 20-year plot one tree's twigs so took the
    top of the tree beside it (height 1 m short of the truth to 6 m), and
    here they can take no more than their own round.

    A point two trees claim is neither's claim. Points not ``movable``
    (e.g. the wood, where a neighbour's stem or branch may lie within
    ``radius`` of a twig) keep their tree unless claimed themselves.

    Args:
        tree_id: Each point's tree ``(n,)``, e.g. :attr:`Segmentation.tree_id`.
        xyz: The points ``(n, 3)`` (m).
        claims: Points known to be each tree's, by tree id: indices into ``xyz``.
        radius: How far round a claimed point its claim reaches (m).
        movable: Mask ``(n,)`` of the points a claim may move (default all).

    Returns:
        The trees ``(n,)``, a new array.

    Example:
        >>> import numpy as np
        >>> xyz = np.c_[np.arange(6) * 0.2, np.zeros(6), np.zeros(6)]
        >>> claim_round([1, 1, 1, 2, 2, 2], xyz, {1: [3]}, radius=0.25).tolist()
        [1, 1, 1, 1, 1, 2]
    """
    out = np.array(tree_id, dtype=np.int32, copy=True).ravel()
    p = np.asarray(xyz, dtype=float).reshape(-1, 3)
    if len(out) != len(p):
        raise ValueError(f"{len(p)} points but {len(out)} tree ids")
    if not (np.isfinite(radius) and radius >= 0):
        raise ValueError(f"radius must be a length in metres >= 0, got {radius}")
    move = np.ones(len(p), bool) if movable is None else np.asarray(movable, bool)
    if move.shape != (len(p),):
        raise ValueError(f"movable must be a mask of {len(p)} points, got shape {move.shape}")
    rows, trees = [], []
    for tid, index in claims.items():
        k = np.unique(np.asarray(index, dtype=np.int64).ravel())
        if len(k) and (k.min() < 0 or k.max() >= len(p)):
            raise ValueError(f"claimed points of tree {tid} must be indices into the {len(p)} points")
        rows.append(k)
        trees.append(np.full(len(k), tid, np.int32))
    if not rows or not sum(map(len, rows)):
        return out
    r, t = _one_owner(np.concatenate(rows), np.concatenate(trees))
    if not len(r):
        return out
    if radius > 0:
        cand = np.flatnonzero(move)
        d, j = cKDTree(p[r]).query(p[cand], distance_upper_bound=radius, workers=-1)
        hit = np.isfinite(d)
        out[cand[hit]] = t[j[hit]]
    out[r] = t
    return out


def _follow_stems(p: FloatArray, kept: npt.NDArray[np.intp], inverse: npt.NDArray[np.int64], stems: list[Stem],
                  band_z: list[float], wood: npt.NDArray[np.bool_] | None,
                  ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int32], FloatArray]:
    """Each stem followed up from its band's middle (``band_z``), slice by slice
    (:func:`vdt.slicing.track`) through the kept points (their ``wood``
    ones, if given: through leaves a track would run on into whatever
    branch passes above) thinned to :data:`FOLLOW_THIN` cubes, as long as
    each slice holds the stem's ring. Returns the graph cells (``inverse``:
    the kept points' cells) of the pieces: their cells, trees and heights
    above the start (m). A cell two stems' pieces share is left out: there
    the stems touch."""
    from . import slicing

    use = np.arange(len(kept)) if wood is None else np.flatnonzero(wood)
    if len(use) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros(0)
    fine, fine_inverse = voxelise(p[kept[use]], FOLLOW_THIN)
    # any graph cell of a fine cube's points stands for it (both grids start
    # near the same corner, so with the default voxel there is just one)
    fine_cell = np.empty(len(fine), np.int64)
    fine_cell[fine_inverse] = inverse[use]
    kd = cKDTree(fine)
    cells, tree, cost = [], [], []
    for s, z0 in zip(stems, band_z):
        start = np.array([s.x, s.y, z0])
        tracked = slicing.track(kd, start, np.array([s.lean[0], s.lean[1], 1.0]), s.diameter / 2, step=FOLLOW_STEP,
                                thickness=FOLLOW_THICKNESS, max_misses=0)
        # a stem goes up: a track that bends away from the vertical has
        # left it along a branch (or the detection was a branch), so the
        # pieces stop there
        steep = [abs(float(sl.tangent[2])) >= np.cos(np.radians(FOLLOW_MAX_TILT)) for sl, _ in tracked]
        if not all(steep):
            tracked = tracked[:steep.index(False)]
        # a stump, a shrub or a false stem ends soon: it competes as before,
        # from the band alone (on real clouds, following such stubs kept
        # low clutter apart as trees of its own)
        if not tracked or tracked[-1][0].centre[2] - start[2] < FOLLOW_MIN_RISE:
            continue
        sizes = np.array([len(piece) for _, piece in tracked])
        for sl, piece in tracked:
            # where two stems touch, the slice's piece holds both rings: its
            # points are not this stem's alone
            if len(piece) > FOLLOW_MERGED * np.median(sizes):
                continue
            k = sl.index[piece]
            cells.append(fine_cell[k])
            tree.append(np.full(len(k), s.tree_id, np.int32))
            # the climb, not the length along the stem: a leaning stem is
            # not handicapped against a straighter one it crosses
            cost.append(np.maximum(fine[k, 2] - start[2], 0.0))
    if not cells:
        return np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros(0)
    c, t, d = np.concatenate(cells), np.concatenate(tree), np.concatenate(cost)
    # the lowest first, then one entry per (cell, tree)
    order = np.lexsort((d, t, c))
    c, t, d = c[order], t[order], d[order]
    first = np.r_[True, (c[1:] != c[:-1]) | (t[1:] != t[:-1])]
    c, t, d = c[first], t[first], d[first]
    shared = np.isin(c, c[np.r_[False, c[1:] == c[:-1]]])
    return c[~shared], t[~shared], d[~shared]


def _known_cells(known: Mapping[int, npt.ArrayLike], pos: npt.NDArray[np.int64], inverse: npt.NDArray[np.int64],
                 cells: FloatArray, stems: list[Stem], band_z: list[float], n: int,
                 ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int32], FloatArray]:
    """The graph cells of the points ``known`` to be each tree's (``pos``:
    each point's row among the kept points, -1 if left out), their trees,
    and their rise above the tree's band middle (m). A cell two trees know
    is left out."""
    ids = np.array([s.tree_id for s in stems])
    cells_of, trees_of = [], []
    for tid, index in known.items():
        if tid not in ids:
            raise ValueError(f"known points of tree {tid}, which is not one of the stems")
        k = np.asarray(index, dtype=np.int64).ravel()
        if len(k) and (k.min() < 0 or k.max() >= n):
            raise ValueError(f"known points of tree {tid} must be indices into the {n} points")
        c = np.unique(inverse[pos[k][pos[k] >= 0]])
        cells_of.append(c)
        trees_of.append(np.full(len(c), tid, np.int32))
    c = np.concatenate(cells_of) if cells_of else np.zeros(0, np.int64)
    t = np.concatenate(trees_of) if trees_of else np.zeros(0, np.int32)
    c, t = _one_owner(c, t)
    z0 = np.asarray(band_z)[np.argsort(ids)][np.searchsorted(np.sort(ids), t)]
    rise = np.maximum(cells[c, 2] - z0, 0.0)
    return c, t, rise


def _one_owner(items: npt.NDArray[np.int64], owners: npt.NDArray[np.int32],
               ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int32]]:
    """``items`` and their ``owners`` less every item listed more than once
    (two trees claim it: it is neither's)."""
    seen, counts = np.unique(items, return_counts=True)
    one = np.isin(items, seen[counts == 1])
    return items[one], owners[one]


def _bridge(cells: FloatArray, cell_tree: npt.NDArray[np.int32], cell_dist: FloatArray, lost: npt.NDArray[np.intp],
            comp: npt.NDArray[np.intp], gap: float) -> int:
    """Carries the still unassigned of the clusters ``comp`` (one label per
    cell of ``lost``) to the tree of the nearest assigned cell within ``gap``
    (m), whole clusters at a time, in up to :data:`MAX_BRIDGE_ROUNDS` rounds
    (a crown top is often cut off from a part that is itself cut off).
    Updates ``cell_tree`` and ``cell_dist`` in place; returns the cells carried."""
    n = 0
    for _ in range(MAX_BRIDGE_ROUNDS):
        pending = cell_tree[lost] == UNASSIGNED
        if not pending.any():
            break
        lost_idx, c = lost[pending], comp[pending]
        reached_idx = np.flatnonzero(cell_tree != UNASSIGNED)
        d, j = cKDTree(cells[reached_idx]).query(cells[lost_idx], distance_upper_bound=gap)
        best = np.full(comp.max() + 1, np.inf)
        np.minimum.at(best, c, d)
        if not np.isfinite(best).any():
            break
        # each cluster's cell nearest to a reached one: first in (cluster, distance) order
        order = np.lexsort((d, c))
        starts = np.r_[0, np.flatnonzero(np.diff(c[order])) + 1]
        first = np.full(len(best), -1, np.int64)
        first[c[order[starts]]] = order[starts]
        sel = np.isfinite(best)[c]
        k = first[c[sel]]
        target = reached_idx[j[k]]
        cell_tree[lost_idx[sel]] = cell_tree[target]
        cell_dist[lost_idx[sel]] = cell_dist[target] + d[k]
        n += int(sel.sum())
    return n


def _report(p: FloatArray, h: FloatArray, kept: npt.NDArray[np.intp], unassigned: npt.NDArray[np.bool_],
            voxel: float, report_height: float) -> list[dict[str, Any]]:
    """Clusters of unassigned points tall enough to be missed trees."""
    idx = kept[unassigned] if len(kept) else kept
    if len(idx) == 0:
        return []
    cells, inverse = voxelise(p[idx], voxel)
    pairs = cKDTree(cells).query_pairs(1.8 * voxel, output_type="ndarray")
    g = sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(cells),) * 2)
    _, comp = csgraph.connected_components(g, directed=False)
    lab = comp[inverse]
    out = []
    order = np.argsort(lab, kind="stable")
    bounds = np.searchsorted(lab[order], np.arange(lab.max() + 2))
    for c in range(lab.max() + 1):
        members = idx[order[bounds[c]:bounds[c + 1]]]
        if len(members) == 0:
            continue
        hh = h[members]
        if hh.max() - hh.min() < report_height:
            continue
        out.append({"x": float(p[members, 0].mean()), "y": float(p[members, 1].mean()),
                    "z_min": float(p[members, 2].min()), "z_max": float(p[members, 2].max()),
                    "n_points": int(len(members)),
                    "reason": (f"{hh.max() - hh.min():.1f} m tall cluster no detected stem reaches: "
                               f"a tree whose stem was not found in the detection band?")})
    return out
