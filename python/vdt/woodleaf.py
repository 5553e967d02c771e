"""Wood and leaf separation (issue 5, stage 4): which points of a tree scan
are stems and branches, which are leaves, from the shape of each point's
neighbourhood.

Method, in three steps:

1. **Geometric features.** The cloud is thinned to one support point per
   voxel of ``radius / 4`` (the centroid of the voxel's points), so that the
   neighbourhood of every point holds a bounded number of roughly evenly
   spaced samples whatever the scanner's density (a stem a metre from the
   scanner is sampled a hundred times denser than one ten metres away).
   For each support point the covariance of its support neighbours gives
   eigenvalues ``l1 >= l2 >= l3`` and

   - linearity ``(l1 - l2) / l1`` (stems and branches: high),
   - planarity ``(l2 - l3) / l1`` (a stem's surface patch: moderate),
   - scattering ``l3 / l1`` (leaf clusters: high),
   - verticality ``|e1_z|``, the vertical component of the main direction
     (stems: near 1).

   They are computed at two scales, ``radius`` and ``2 * radius``: a single
   leaf is flat at a few centimetres but a cluster of leaves is scattered
   at twenty, while a stem stays linear or cylinder-like at both.
   Every point takes the features of its voxel.

2. **Score.** A logistic rule ``score = 1 / (1 + exp(-(b + w . f)))`` on
   those features (and, if given, the intensity), with the weights in
   :data:`WEIGHTS`. They were calibrated once by logistic regression on a
   *different* simulated plot (``plot("rubber-10y", seed=5, n_trees=3)``,
   scanned at 6 mrad) than the one the tests check (``rubber-5y``, seed 1),
   and rounded; they are not refitted at run time.

3. **Cleanup.** Each support point's label is replaced by the majority of
   the labels of its support neighbours within ``radius`` (twice), which
   flips isolated mislabels: a lone "leaf" voxel on a stem, a lone "wood"
   voxel in the crown.

The neighbour searches, the eigen decompositions and the vote run in the
Rust core (``vdt._core``, on all cores); results do not depend on the
number of cores. All lengths are metres.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from . import _core
from .pointcloud import PointCloud, cell_share, check_threads, voxelise

__all__ = ["WoodLeaf", "separate_wood", "geometric_features", "WEIGHTS", "FEATURES"]

#: Feature names, in the order of :data:`WEIGHTS`; ``_2`` is the ``2 * radius`` scale.
FEATURES = (
    "linearity", "planarity", "scattering", "verticality",
    "linearity_2", "planarity_2", "scattering_2", "verticality_2",
)

#: Logistic weights (intercept first, then one per :data:`FEATURES`),
#: calibrated on rubber-10y seed 5 (see the module docstring).
WEIGHTS: dict[str, float] = {
    "intercept": -3.59,
    # fine scale: a stem's 10 cm patch is a curved surface (planar, vertical);
    # leaves along a twig look linear here, so linearity counts against wood
    "linearity": -1.94, "planarity": 2.24, "scattering": -0.30, "verticality": 2.73,
    # coarse scale: leaf clusters become scattered, stems and branches do not
    "linearity_2": 2.76, "planarity_2": 2.92, "scattering_2": -5.67, "verticality_2": 1.94,
}

#: Weight of the intensity term ``(I - median) / IQR`` of the cloud's
#: intensities, fitted with the same scene as :data:`WEIGHTS` (jointly with
#: them). It comes out small: in the simulator the 0.45 vs 0.55 reflectance
#: of leaves and bark is swamped by the incidence-angle and range falloff.
INTENSITY_WEIGHT = 0.0

#: At most this many support neighbours per neighbourhood: a ball of
#: ``radius`` on a surface holds about 50 support points at ``radius / 4``
#: spacing, so the cap only bites in dense clutter.
_K_CAP = 96


@dataclass(frozen=True)
class WoodLeaf:
    """The result of :func:`separate_wood`.

    Attributes:
        wood: Boolean mask, ``True`` for wood (stem and branch) points.
        score: Per-point wood score in ``[0, 1]`` (before the cleanup; the
            mask is ``score >= threshold`` after majority smoothing).
        features: Per-point arrays ``linearity``, ``planarity``,
            ``scattering``, ``verticality`` (at ``radius``) and the same with
            suffix ``_2`` (at ``2 * radius``); dimensionless, in ``[0, 1]``.
            Computed on demand from ``support_features`` (per voxel) and
            ``inverse`` (each point's voxel).
        params: The settings used and timings (s).
    """

    wood: npt.NDArray[np.bool_]
    score: npt.NDArray[np.float64]
    support_features: dict[str, npt.NDArray[np.float64]] = field(repr=False)
    inverse: npt.NDArray[np.int64] = field(repr=False)
    params: dict[str, Any] = field(default_factory=dict)
    support: npt.NDArray[np.float64] | None = field(default=None, repr=False)

    def at(self, threshold: float, *, threads: int | None = None) -> npt.NDArray[np.bool_]:
        """The wood mask at another score ``threshold``, with the same
        majority-vote cleanup, without computing the features again.

        A low threshold (0.15) finds most thin branches at the price of many
        leaves: what :func:`vdt.segmentation.segment_trees` wants for its
        paths, not what a stem fit wants. ``threads`` as for
        :func:`separate_wood` (the answer does not depend on it).

        Raises:
            ValueError: a threshold outside [0, 1], or a result built without its support points.
        """
        if not 0.0 <= threshold <= 1.0:
            raise ValueError(f"threshold must be in [0, 1], got {threshold}")
        if self.support is None:
            raise ValueError("this WoodLeaf keeps no support points: make it with separate_wood()")
        return _labels(self.score, self.inverse, self.support, threshold, self.params["radius"],
                       self.params["smoothing"], check_threads(threads))

    @property
    def features(self) -> dict[str, npt.NDArray[np.float64]]:
        """Per-point feature arrays, expanded on demand from the voxels'
        (``support_features[name][inverse]``): a plot's worth of them is
        eight float64 arrays the size of the cloud."""
        return {name: v[self.inverse] for name, v in self.support_features.items()}

    @property
    def leaf(self) -> npt.NDArray[np.bool_]:
        """Boolean mask of leaf points (the complement of :attr:`wood`)."""
        return ~self.wood


def _as_xyz(cloud_or_xyz: PointCloud | npt.ArrayLike) -> npt.NDArray[np.float64]:
    xyz = cloud_or_xyz.xyz if isinstance(cloud_or_xyz, PointCloud) else np.asarray(cloud_or_xyz, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"points must have shape (n, 3) in metres, got {xyz.shape}")
    if len(xyz) == 0:
        raise ValueError("no points to separate")
    if not np.isfinite(xyz).all():
        raise ValueError(f"points contain {int((~np.isfinite(xyz)).any(axis=1).sum())} rows with NaN or inf")
    return np.ascontiguousarray(xyz)


def _eigen_features(support: npt.NDArray[np.float64], radius: float,
                    k: int = _K_CAP, threads: int = 0) -> dict[str, npt.NDArray[np.float64]]:
    """Covariance eigen-features of every support point's ``k`` nearest
    support neighbours within ``radius`` (``inf`` for plain kNN), the point
    itself included; a neighbourhood of fewer than 3 points (or of one
    place) gets linearity 0, planarity 0, scattering 1, verticality 0."""
    support = np.ascontiguousarray(support, dtype=np.float64)
    return dict(_core.eigen_features(support, radius=float(radius), k=int(k), threads=threads))


def geometric_features(
    cloud_or_xyz: PointCloud | npt.ArrayLike, *, radius: float = 0.1
) -> tuple[dict[str, npt.NDArray[np.float64]], npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """Per-voxel features at ``radius`` and ``2 * radius`` (metres).

    Returns:
        ``(features, inverse, support)``: the features of each support
        point (voxel centroid, voxel size ``radius / 4``), each input point's
        support index, and the support points.
    """
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be a positive length in metres, got {radius}")
    xyz = _as_xyz(cloud_or_xyz)
    support, inverse = voxelise(xyz, radius / 4)
    f = _eigen_features(support, radius)
    f2 = _eigen_features(support, 2 * radius)
    f.update({f"{name}_2": v for name, v in f2.items()})
    return f, inverse, support


def _linear(features: dict[str, npt.NDArray[np.float64]]) -> npt.NDArray[np.float64]:
    """The logistic model's linear predictor (its log-odds of wood)."""
    z = np.full(len(features[FEATURES[0]]), WEIGHTS["intercept"])
    for name in FEATURES:
        z += WEIGHTS[name] * features[name]
    return z


def _intensity_term(intensity: Any, cloud_or_xyz: Any, n: int) -> npt.NDArray[np.float64] | None:
    if intensity is None:
        return None
    if isinstance(intensity, str):
        if not isinstance(cloud_or_xyz, PointCloud) or intensity not in cloud_or_xyz.attributes:
            raise ValueError(f"intensity {intensity!r} names no attribute of the cloud")
        intensity = cloud_or_xyz[intensity]
    i = np.asarray(intensity, dtype=np.float64).ravel()
    if len(i) != n:
        raise ValueError(f"intensity has {len(i)} values for {n} points")
    if not np.isfinite(i).all():
        raise ValueError("intensity contains NaN or inf")
    # robust standardisation: raw units differ between scanners and files
    q25, q50, q75 = np.percentile(i, [25, 50, 75])
    return INTENSITY_WEIGHT * (i - q50) / max(q75 - q25, 1e-12)


def _labels(score: npt.NDArray[np.float64], inverse: npt.NDArray[np.int64], support: npt.NDArray[np.float64],
            threshold: float, radius: float, smoothing: int, threads: int) -> npt.NDArray[np.bool_]:
    """Per point: wood if most of its voxel's points score ``threshold`` or
    more, after ``smoothing`` rounds of the neighbours' majority vote. The
    vote is on voxels, not points: a voxel's points share one neighbourhood."""
    lab = cell_share(inverse, score >= threshold, len(support)) >= 0.5
    if smoothing:
        lab = _majority(lab, support, radius, smoothing, threads)
    return lab[inverse]


def _majority(labels: npt.NDArray[np.bool_], support: npt.NDArray[np.float64],
              radius: float, iterations: int, threads: int = 0) -> npt.NDArray[np.bool_]:
    """Majority vote of each support point's (at most :data:`_K_CAP`)
    neighbours within ``radius``, itself included; ties keep its label."""
    return _core.majority_vote(support, np.ascontiguousarray(labels, dtype=bool), radius=float(radius),
                               k=_K_CAP, rounds=int(iterations), threads=threads)


def separate_wood(
    cloud_or_xyz: PointCloud | npt.ArrayLike,
    *,
    radius: float = 0.1,
    k: int | None = None,
    intensity: npt.ArrayLike | str | None = None,
    threshold: float | None = None,
    smoothing: int = 2,
    threads: int | None = None,
) -> WoodLeaf:
    """Separates wood (stems, branches) from leaves in a tree point cloud.

    Args:
        cloud_or_xyz: A :class:`~vdt.PointCloud` or an ``(n, 3)`` array (m);
            trees only (remove ground and understory first).
        radius: Neighbourhood radius (m) of the fine scale; the coarse scale
            is ``2 * radius`` and the voxel thinning ``radius / 4``.
        k: If given, neighbourhoods are the ``k`` nearest support points
            (no radius bound) at the fine scale and ``2 k`` at the coarse one,
            instead of balls.
        intensity: Per-point intensities (any unit), or the name of the
            cloud's attribute holding them, for an extra score term weighted
            by :data:`INTENSITY_WEIGHT`. That weight, fitted on simulated
            scans, is 0: there the reflectance contrast of bark and leaves is
            lost under incidence and range effects, so today intensity does
            not change the answer; set the weight for calibrated real data.
        threshold: Score at or above which a point is wood (default 0.5).
        smoothing: Rounds of neighbour majority vote (0 for none).
        threads: Threads for the features and the vote (default all cores);
            the result does not depend on it.

    Returns:
        A :class:`WoodLeaf`.

    Raises:
        ValueError: empty input, a wrong shape, NaN or inf coordinates or
            intensities, a non-positive radius or k, a threshold outside [0, 1].
    """
    t0 = time.perf_counter()
    threshold = 0.5 if threshold is None else float(threshold)
    if not 0.0 <= threshold <= 1.0:
        raise ValueError(f"threshold must be in [0, 1], got {threshold}")
    if k is not None and (int(k) != k or k < 3):
        raise ValueError(f"k must be an integer of at least 3, got {k}")
    if smoothing < 0:
        raise ValueError(f"smoothing must be >= 0 rounds, got {smoothing}")
    nthreads = check_threads(threads)
    xyz = _as_xyz(cloud_or_xyz)
    extra = _intensity_term(intensity, cloud_or_xyz, len(xyz))
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be a positive length in metres, got {radius}")

    support, inverse = voxelise(xyz, radius / 4)
    t1 = time.perf_counter()
    if k is None:
        fs = _eigen_features(support, radius, threads=nthreads)
        fs2 = _eigen_features(support, 2 * radius, threads=nthreads)
    else:
        fs = _eigen_features(support, np.inf, int(k), nthreads)
        fs2 = _eigen_features(support, np.inf, 2 * int(k), nthreads)
    fs.update({f"{name}_2": v for name, v in fs2.items()})
    t2 = time.perf_counter()

    support_features = {name: fs[name] for name in FEATURES}
    # the linear score per voxel, then per point: the same as scoring every
    # point's copy of its voxel's features, without the copies
    z = _linear(support_features)[inverse]
    if extra is not None:
        z += extra
    score = 1.0 / (1.0 + np.exp(-z))
    wood = _labels(score, inverse, support, threshold, radius, smoothing, nthreads)
    t3 = time.perf_counter()
    params = {
        "radius": radius, "k": k, "threshold": threshold, "smoothing": smoothing,
        "voxel": radius / 4, "n_support": len(support), "intensity": intensity is not None,
        "weights": dict(WEIGHTS), "intensity_weight": INTENSITY_WEIGHT if intensity is not None else None,
        "timings": {"voxels": t1 - t0, "features": t2 - t1, "score_and_cleanup": t3 - t2, "total": t3 - t0},
    }
    return WoodLeaf(wood=wood, score=score, support_features=support_features, inverse=inverse, params=params,
                    support=support)
