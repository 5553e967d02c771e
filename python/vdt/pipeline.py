"""The plot pipeline: from a scan of a plot to a table of trees and a table
of cross-sections measured by the tape (the paper's Section 2.2).

:func:`measure_plot` runs the stages in order, each its own module:
reading (:mod:`vdt.reading`), ground (:mod:`vdt.ground`), segmentation
(:mod:`vdt.segmentation`), wood and leaf (:mod:`vdt.woodleaf`), slicing and
components (:mod:`vdt.slicing`), with branch tracing the crowns mended by
what the traced branches and stem tops reach (:mod:`vdt.crowns`, in a
second and third segmentation), then amelioration and the tape
(:func:`vdt.measure_slices`, all the plot's slices in one parallel call).
A tree that fails at any step is kept in the table with its reason and the
run goes on; so is a slice.

Processing happens in local coordinates (the input's minus a whole-metre
offset, so that KD-trees and fits work on small numbers); every position in
the results is back in the input's coordinates. All lengths are metres.

Example:
    >>> import vdt                                             # doctest: +SKIP
    >>> result = vdt.measure_plot("plot.laz")                  # doctest: +SKIP
    >>> result.trees[["tree_id", "x", "y", "dbh", "height"]]   # doctest: +SKIP
    >>> result.write("out/")                                   # doctest: +SKIP
"""

from __future__ import annotations

import copy
import json
import os
import platform
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
import pandas as pd
from scipy.spatial import cKDTree

from . import branches, crowns, slicing
from .export import atomic_path, write_csv
from .ground import filter_noise, ground_stage
from .pointcloud import PointCloud, check_seed, check_threads, length_or_zero, lengths_at_most, positive_lengths
from .metrics import branch_metrics, crown_metrics, plot_summary, stem_tilt
from .segmentation import Stem, claim_round, detect_stems, segment_trees
from .skeleton import Skeleton, build_skeleton
from .woodleaf import separate_wood

__all__ = ["PlotResult", "measure_plot", "WOOD_LEAF_CODES"]

FloatArray = npt.NDArray[np.float64]

#: Wood score threshold of the segmentation's wood mask (:meth:`vdt.woodleaf.WoodLeaf.at`):
#: low, so that thin branches count as wood (on simulated rubber plots it
#: finds 7 to 8 in 10 branch points, against 4 to 5 in 10 at the labels' 0.5).
PATH_WOOD_THRESHOLD = 0.15

#: Values of the per-point ``wood_leaf`` label.
WOOD_LEAF_CODES = {"not_tree": 0, "leaf": 1, "wood": 2}

#: Above breast height the stem takes no piece wider than this many times
#: its radius (at breast height or as detected, whichever is larger).
UPPER_STEM_MAX_WIDENING = 1.5

#: The stem's top is followed on along the line of its sections in the
#: upper this many metres (:func:`vdt.slicing.top_line`).
TOP_LINE_LENGTH = 3.0


def _stem_top_options(max_thickness: float) -> dict[str, float]:
    """:func:`vdt.slicing.track`'s options for the last try at a stem's top
    (:func:`_slice_tree`): slabs up to twice ``max_thickness`` (m), up to
    four slices in a row without the stem (its top among the leaves is
    seen in glimpses), and pieces up to 1.5 times the narrowest of the last
    three. Each alone gained less, re-tracking the measured stems of three
    20-year plots from their last sections: 47 % of their ends within
    0.5 m of the true tops, 57 % with the thicker slabs, 50 % with the
    gaps, 70 % with all three from :func:`vdt.slicing.top_line`'s line."""
    return dict(max_shrink=crowns.UPPER_STEM_MAX_SHRINK, max_thickness=2.0 * max_thickness, max_misses=4,
                max_widening=1.5)


#: Fewest points of a slice component worth measuring.
MIN_COMPONENT_POINTS = 10

#: A stem cut with fewer points than this is cut again twice as thick, up
#: to ``max_thickness``.
MIN_SLICE_POINTS = 40
#: A tree whose height is under this many times its DBH is noted as squat:
#: trees stand 20 to 100 times their DBH tall, open-grown ones seldom under
#: 15, while a stump, a rock, clutter taken for a stem, or a tree whose top
#: the cloud cuts off stands lower (on the real MLS_Clip: 2.6 m with a DBH
#: of 0.59 m). Only a note: the tree keeps its measurements.
MIN_SLENDERNESS = 10.0

#: Fewest points :func:`measure_plot` takes: a cloud with fewer holds no
#: stem slice of :data:`MIN_SLICE_POINTS` beside the ground round it (and
#: the noise filter asks each point for 8 neighbours), so it is a wrong or
#: truncated file rather than a plot with no trees.
MIN_PLOT_POINTS = 100

#: A DBH that differs from the median of the stem's other closed sections
#: within :data:`DBH_AROUND` (m, along the stem) of breast height by more
#: than this share is noted: a swelling, a branch or clutter at breast
#: height, or slices too sparse to agree (on the simulated rubber plots
#: the DBH stays within 5.3 % of that median; on the real pine_plot, whose
#: stems hold 25 to 85 points a slice, 4 trees in 15 are noted, one reading
#: 9.8 cm among sections of 11 to 22 cm). Only a note.
DBH_MAX_DEPARTURE = 0.10
DBH_AROUND = 1.25


@dataclass
class PlotResult:
    """What :func:`measure_plot` measured.

    Attributes:
        trees: One row per detected tree: ``tree_id``; ``x``, ``y``, ``z``
            the stem base (the axis where it meets the ground) and
            ``x_dbh``, ``y_dbh`` the stem centre at breast height, in the
            input's coordinates (m); ``dbh`` (the tape's girth diameter at
            1.3 m along the stem, m), ``dbh_area`` (its area-equivalent
            diameter), ``dbh_circle`` (a geometric circle fit to the same
            points, for comparison), ``dbh_completeness`` (ideal / medium /
            low), ``dbh_gap_filled``; ``height`` (from the ground at the
            stem's foot to the highest point, m, as foresters take it; on a
            slope not the height above the ground under the top) and
            ``x_top``, ``y_top`` (where that point stands, input
            coordinates); ``crown_base`` (estimated height of the lowest
            branches, m); ``stem_top`` (highest measured stem section, m of
            arc length); the metrics of the paper's Table 2:
            ``crown_width_ns``, ``crown_width_ew`` (m), ``crown_volume``
            (convex hull of the points above the crown base, m³;
            ``crown_volume_alpha`` too, their alpha shape's, with
            ``crown_alpha``), ``tilt``
            and ``tilt_azimuth`` (degrees, base to the DBH section's centre),
            ``n_branches``, ``branch_length_mean`` (m) and
            ``included_angle_mean`` (degrees; with ``branch_step`` only);
            ``stem_volume`` (the stem skeleton's frusta, m³); ``n_points``,
            ``n_wood``, ``n_sections``; ``status`` (``"ok"``, ``"no_dbh"`` or
            ``"failed"``) and ``reason`` (why a tree failed or has no DBH,
            and notes on one that is measured: a stem axis from all its
            points, sections stopped, a DBH unlike the stem round it
            (:data:`DBH_MAX_DEPARTURE`), a squat tree (:data:`MIN_SLENDERNESS`)).
        sections: One row per measured slice component: ``section_id``,
            ``tree_id``, ``branch_id`` (0 the stem, 1, 2, ... a traced
            first-order branch, -1 a cut), ``s`` (arc length, m: along the
            stem from the ground, or along the branch from the stem axis),
            ``height`` (of the axis point above the ground, m),
            ``thickness`` (m), ``is_dbh``, ``kind`` (``"stem"``,
            ``"branch"``, or ``"cut"``: another piece of a stem slice, a
            branch or twig passing by, or above the crown base a branch's
            base joined to the stem's ring and left out of the stem's
            section, :func:`vdt.slicing.stem_ring`), ``component`` (0 for the stem or
            branch, 1, 2, ... for cuts), ``x, y, z`` (centre of the
            measured cross-section, input coordinates), ``area`` (m²),
            ``perimeter`` (m), ``girth_diameter``, ``area_diameter`` (m),
            ``n_points``, ``n_synthetic`` (gap-filling points added),
            ``gap_filled``, ``completeness``, ``coverage``,
            ``detector_radius`` (m; twice or four times the default where the
            default one got inside), ``closed``, ``error``.
        rejected: Clusters not taken for trees, with ``x``, ``y`` (input
            coordinates), ``n_points``, ``kind`` (``"stem_candidate"``: a
            cluster in the detection band that failed the stem test;
            ``"unassigned"``: a tall cluster no stem reaches) and ``reason``.
        params: Every setting of the run.
        versions: Versions of vdt, Python and the libraries.
        timings: Seconds per stage.
        skeletons: One :class:`vdt.skeleton.Skeleton` per measured tree.
        preview: An even subsample of the points (``xyz``, input
            coordinates, and ``tree_id``) for :meth:`export`'s picture.
        labels: Per input point: ``tree_id`` (0: none; with branch
            tracing, the leaves round a traced branch's twigs are its
            tree's, though its stem and branches were measured without
            them), ``wood_leaf`` (:data:`WOOD_LEAF_CODES`) and ``slice_id``
            (the ``section_id`` the point was measured in, 0: none).
        source: The input: a path, or the in-memory cloud.
        offset: The local frame's origin in input coordinates (m).
        branches: One row per traced first-order branch: ``tree_id``,
            ``branch_id``, ``x, y, z`` (where its axis meets the stem's),
            ``dx, dy, dz`` (its unit direction there), ``base_diameter`` (the
            tape at its first section no wider than the stem there, m), ``length`` (along its axis from
            the stem axis to a half step past its last section, m),
            ``included_angle`` (degrees between stem and branch),
            ``n_sections``.
    """

    trees: pd.DataFrame
    sections: pd.DataFrame
    rejected: pd.DataFrame
    params: dict[str, Any]
    versions: dict[str, str]
    timings: dict[str, float]
    labels: dict[str, npt.NDArray[Any]] = field(repr=False)
    source: Any = field(default=None, repr=False)
    offset: FloatArray = field(default_factory=lambda: np.zeros(3))
    branches: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=_BRANCH_COLUMNS))
    skeletons: list[Skeleton] = field(default_factory=list, repr=False)
    preview: dict[str, npt.NDArray[Any]] = field(default_factory=dict, repr=False)

    def table2(self) -> pd.DataFrame:
        """The plot's trees as mean ± sd per metric, like the paper's Table 2
        (:func:`vdt.metrics.plot_summary`), over the trees measured (``status == "ok"``)."""
        return plot_summary(self.trees[self.trees["status"] == "ok"])

    def export(self, outdir: str | os.PathLike[str], *, formats: tuple[str, ...] = ("ply", "obj", "glb"),
               render: bool = True) -> dict[str, Path]:
        """Writes the reconstructed trees: ``trees.<format>`` meshes of the
        skeletons (frusta coloured by where each radius came from: measured,
        gap-filled, inferred), ``cylinders.csv`` (TreeQSM's column layout),
        ``table2.csv`` and, with ``render``, ``plot.png`` (the points beside
        the trees, from two viewpoints). Each file whole or not at all.
        Mesh coordinates are relative to :attr:`offset` (float32 formats
        would lose centimetres on map coordinates); ``run.json`` records it."""
        from .meshes import plot_mesh, plot_scene, write_cylinders, write_mesh

        out = Path(outdir)
        out.mkdir(parents=True, exist_ok=True)
        paths: dict[str, Path] = {}
        mesh = plot_mesh(self.skeletons)
        for fmt in formats:
            # glTF keeps one named object per tree; PLY and OBJ get one mesh
            what = plot_scene(self.skeletons) if fmt == "glb" else mesh
            paths[f"mesh_{fmt}"] = write_mesh(what, out / f"trees.{fmt}", origin=self.offset)
        paths["cylinders"] = write_cylinders(self.skeletons, out / "cylinders.csv")
        paths["table2"] = write_csv(self.table2(), out / "table2.csv")
        if render and self.preview:
            from .rendering import render_plot

            paths["render"] = render_plot(out / "plot.png", self.preview["xyz"], self.preview["tree_id"],
                                          self.skeletons, title=f"{len(self.skeletons)} trees")
        return paths

    def summary(self) -> str:
        """A short text report: counts, timings and the trees table."""
        t = self.trees
        ok = int((t["status"] == "ok").sum()) if len(t) else 0
        lines = [
            f"{len(t)} trees detected, {ok} with a DBH; {len(self.sections)} sections measured; "
            f"{len(self.rejected)} clusters not taken for trees",
            "timings (s): " + ", ".join(f"{k} {v:.1f}" for k, v in self.timings.items()),
        ]
        if len(t):
            cols = ["tree_id", "x", "y", "dbh", "dbh_circle", "height", "crown_base", "n_sections", "status"]
            lines.append(t[cols].to_string(index=False, float_format=lambda v: f"{v:.3f}"))
        return "\n".join(lines)

    def write(self, outdir: str | os.PathLike[str], *, points: bool = True) -> dict[str, Path]:
        """Writes ``trees.csv``, ``sections.csv``, ``rejected.csv``,
        ``run.json`` and (``points=True``) a copy of the input points with
        the extra dimensions ``tree_id``, ``wood_leaf`` and ``slice_id``
        (named ``vdt_<name>`` if the input already has that name): a LAS/LAZ
        input is copied record by record, other inputs become ``points.laz``.
        Each file is written to a temporary name and renamed: whole or absent.
        """
        out = Path(outdir)
        out.mkdir(parents=True, exist_ok=True)
        paths = {
            "trees": write_csv(self.trees, out / "trees.csv"),
            "sections": write_csv(self.sections, out / "sections.csv"),
            "rejected": write_csv(self.rejected, out / "rejected.csv"),
            "branches": write_csv(self.branches, out / "branches.csv"),
        }
        if points:
            paths["points"] = _write_points(self, out)
        run = {
            "source": str(self.source) if isinstance(self.source, (str, os.PathLike)) else type(self.source).__name__,
            "offset": [float(v) for v in self.offset],
            "params": self.params, "versions": self.versions, "timings": self.timings,
            "counts": {"trees": int(len(self.trees)), "sections": int(len(self.sections)),
                       "rejected": int(len(self.rejected)), "points": int(len(self.labels["tree_id"]))},
            "files": {k: p.name for k, p in paths.items()},
        }
        with atomic_path(out / "run.json") as tmp:
            tmp.write_text(json.dumps(run, indent=2, default=_json_default))
        paths["run"] = out / "run.json"
        return paths


def _json_default(v: Any) -> Any:
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    if isinstance(v, (np.ndarray, tuple)):
        return list(v)
    return str(v)


def _versions() -> dict[str, str]:
    import laspy
    import scipy
    import sklearn

    from . import __version__

    return {"vdt": __version__, "python": sys.version.split()[0], "platform": platform.platform(),
            "numpy": np.__version__, "scipy": scipy.__version__, "scikit-learn": sklearn.__version__,
            "pandas": pd.__version__, "laspy": laspy.__version__}


def _load(source: Any, units: str | float | None = None) -> tuple[PointCloud, bool]:
    """The input as a cloud, and whether we own it (may modify it); ``units``
    as :func:`vdt.read` takes them, for a path only."""
    from .reading import read

    if isinstance(source, (str, os.PathLike)):
        return read(source, units=units), True
    if units is not None:
        raise ValueError(f"units={units!r} is for a file path (vdt.read's units); scale the points of an array or "
                         "cloud to metres before passing them")
    if isinstance(source, PointCloud):
        return source, False
    points = getattr(source, "points", None)
    if isinstance(points, PointCloud):  # a simulator ScanResult
        return points, False
    if isinstance(source, (np.ndarray, list, tuple)):  # coordinates from a notebook
        xyz = np.array(source, dtype=float)  # a copy: the caller's array stays as it was
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise ValueError(f"points given as an array must have shape (n, 3), x y z in metres; got shape {xyz.shape}")
        return PointCloud(xyz), True
    raise TypeError("source must be a file path, an (n, 3) array of x y z (m), a vdt.PointCloud or a simulated "
                    f"scan, got {type(source).__name__}")


class _TreeFailure(Exception):
    """A tree that cannot be measured, for a reason said in the plot's terms
    (its message is the tree's ``reason`` as it stands)."""


def _crown_base(xy: FloatArray, h: FloatArray, stem: Stem, centre_h: float, *, step: float = 0.25,
                reach: float = 0.25) -> float:
    """Lowest height where a tree's points reach out from its stem: the
    first ``step`` band above breast height with a fifth of its points (and
    10 at least) more than ``reach`` beyond the stem surface, lowered by
    ``reach`` because a branch rises about that much before it is that far out
    (it leaves the stem at 40 to 50 degrees). The stem surface is the
    detection circle moved along the detected lean."""
    c = np.array([stem.x, stem.y]) + np.outer(h - centre_h, stem.lean)
    r = np.linalg.norm(xy - c, axis=1)
    out = r > stem.diameter / 2 + reach
    top = float(h.max()) if len(h) else 0.0
    for lo in np.arange(1.0, top, step):
        sel = (h >= lo) & (h < lo + step)
        n = int(sel.sum())
        k = int(out[sel].sum())
        if n and k >= max(10, 0.2 * n):
            return float(max(lo - reach, 1.3))
    return top


def _measure(xys: list[FloatArray], *, retries: int = 2, **options: Any) -> tuple[list[Any], list[float]]:
    """The tape on every component; a slice the detector got into is
    measured again with a detector twice as large, up to ``retries`` times.
    The default detector is sized from the densest part of the outline, and
    where one scanner stands close and the others far, the far side's scan
    lines leave gaps it slips through. Returns the results and the
    detector radius (m) each used."""
    from .tape import default_params, measure_slices

    results = measure_slices(xys, on_error="record", **options) if xys else []
    used = [float("nan")] * len(xys)
    for k, (xy, r) in enumerate(zip(xys, results)):
        if r.closed or r.error:
            used[k] = float(r.params.get("detector_radius", np.nan)) if r.params else float("nan")
            continue
        radius = float(default_params(xy)["detector_radius"])
        for _ in range(retries):
            radius *= 2.0
            again = measure_slices([xy], on_error="record", detector_radius=radius,
                                   **{k2: v for k2, v in options.items() if k2 != "progress"})[0]
            if again.closed or again.error:
                results[k] = again
                break
        used[k] = radius
    return results, used


def measure_plot(
    source: str | os.PathLike[str] | npt.ArrayLike | PointCloud | Any,
    *,
    step: float = 0.5,
    thickness: float = 0.05,
    max_thickness: float = 0.2,
    dbh_height: float = 1.3,
    band: tuple[float, float] = (1.0, 1.6),
    voxel: float = 0.08,
    max_gap: float = 0.5,
    float_gap: float = 1.5,
    leaf_cost: float = 5.0,
    use_existing_ground: bool | Literal["auto"] = "auto",
    method: Literal["walk", "limit"] = "walk",
    noise: Literal["compensate", "denoise", "off"] = "compensate",
    fill_gaps: bool | str = True,
    wood_radius: float = 0.1,
    min_tree_height: float = 2.0,
    branch_step: float | None = None,
    crown_alpha: float | None = None,
    jobs: int | None = None,
    seed: int = 0,
    progress: bool | None = None,
    units: str | float | None = None,
) -> PlotResult:
    """Measures every tree of a plot scan.

    Stages: noise removal, ground (PMF or the file's class 2), DTM and
    heights; wood and leaf separation; stems found in ``band`` and every
    point given to a tree by shortest paths that keep to wood; per tree, the stem axis,
    slices every ``step`` metres from 0.5 m up into the crown plus the DBH
    slice, cut perpendicular to the axis and split by DBSCAN into the stem
    and branch cuts; every component gap-filled where incomplete and
    measured by the tape, all in one parallel call.

    Args:
        source: A LAS/LAZ/PLY/text/NPY path (:func:`vdt.read`), an
            ``(n, 3)`` array of x, y, z (copied, not changed), a
            :class:`vdt.PointCloud`, or a simulated scan
            (:meth:`vdt.synthetic.Scene.scan`). Metres.
        step: Spacing of the slices along the stem (m).
        thickness: Slice thickness along the axis (m).
        max_thickness: A stem slice with under :data:`MIN_SLICE_POINTS`
            points is cut again twice as thick, up to this (m); the
            ``thickness`` column of the sections says what each got.
        dbh_height: Breast height along the stem (m).
        band: Heights (m) searched for stems (:func:`vdt.segmentation.detect_stems`).
        voxel: Graph cell (m) of the tree segmentation.
        max_gap: Widest occlusion gap (m) a crown part cut off from every
            stem is carried across to the nearest tree.
        float_gap: Widest gap (m) a cut-off crown part that floats (all of it
            at least 2 m above the terrain, so no tree of its own: a crown top
            behind leaves) is carried across; 0 for none beyond ``max_gap``.
        leaf_cost: How much dearer a metre of path through leaves is than
            one along wood when points are given to trees
            (:func:`vdt.segmentation.segment_trees`; 1 for plain distance).
        use_existing_ground: Use the file's ground class (see :func:`vdt.ground.ground_stage`).
        method, noise, fill_gaps: The tape's (:func:`vdt.measure_slices`).
        wood_radius: Neighbourhood (m) of the wood/leaf features.
        branch_step: Spacing (m) of slices along first-order branches, which
            are then found where they leave the stem above the crown base
            and followed outwards (:func:`vdt.branches.branch_seeds`,
            :func:`vdt.slicing.track`); default None, stems only. Over
            90 simulated rubber trees per age, 93 and 83 % of branches
            are found at 5 and 10 years, their angles within 5 degrees
            for 95 and 91 % and their lengths within 20 % for 80 and
            79 %; at 20 years, where a quarter of the branches are stubs
            under 0.8 m, 58 % (``benches/RESULTS.md``). The branches also
            mend the segmentation where crowns interlock: each is followed on
            through the plot's points past where its tree's share of them
            stops (:func:`vdt.branches.follow_on`,
            :func:`vdt.branches.tip_points`; a track cut within three
            slices goes on through them too), and what it reaches is the
            tree's in a second segmentation; crown widths within 0.3 m go
            from 53 / 60 / 67 % (N-S) and 70 / 47 / 37 % (E-W) to 73 / 73
            / 80 % and 83 / 70 / 57 % at 5 / 10 / 20 years, heights within
            0.2 m at 10 years from 73 to 80 %. So does each stem's top,
            followed on through the plot's points and the noise filter's
            outliers with the leaves round it: 10-year heights within 0.2
            m from 72 to 83 % (but 20-year from 80 to 73 %, see
            ``benches/RESULTS.md``). The stems that segmentation gives are
            followed again, and their tops seed a third: over 90 trees per
            age, heights within 0.2 m 93 to 96 % at 10 years and 70 to
            77 % at 20, stems measured to within 0.5 m of their tops 74
            to 81 % at 20, for a fifth to a third more time. And each traced
            branch's twigs (:func:`vdt.branches.twig_lines`) claim the
            leaves within 0.3 m of them for the tree's crown
            (:func:`vdt.segmentation.claim_round`): over 30 trees per age,
            the widths' mean errors fall from 0.19 / 0.28 / 0.27 m to 0.15
            / 0.23 / 0.25 m (N-S) and from 0.14 / 0.31 / 0.54 m to 0.13 /
            0.24 / 0.50 m (E-W). A run takes 3 to 4 times as long as
            one without (a simulated 10-year plot: 68 to 73 s against 17
            to 21 s on 2 cores).
        min_tree_height: A detected stem whose tree does not reach this
            height (m) is a stump, post or shrub: it goes to ``rejected``
            (kind ``"short"``) and its points to no tree.
        crown_alpha: Radius (m) of an alpha shape of each crown, or None
            (default) for none: ``trees`` gains ``crown_volume_alpha``,
            the volume of the crown points' alpha shape
            (:func:`vdt.metrics.crown_metrics`), which leaves out hollows
            and gaps between branches wider than about twice the radius;
            ``crown_volume`` stays the convex hull's. On simulated rubber
            crowns 1 m gives about 0.8 of the hull. The triangulation takes
            a few seconds per 100,000 crown points.
        jobs: Threads for the wood/leaf features, the twig search and the tape (default all
            cores); results do not depend on it.
        seed: Seed of the stem fits, the branch seeds' line search and the
            tape: same input and seed, same result.
        progress: Progress bars on stderr (default: when it is a terminal).
        units: What a file's coordinates are in, as :func:`vdt.read` takes
            it: None metres (a LAS/LAZ file whose CRS says feet or degrees
            is refused, naming the fix), ``"crs"`` converted by the CRS's
            units, or ``"ft"``, ``"us-ft"``, metres per unit. The results
            are then in metres; the labelled copy of a LAS/LAZ file's
            points keeps its own units. Only for a path: scale an array or
            cloud before passing it.

    Returns:
        A :class:`PlotResult`.

    Raises:
        TypeError: A source of another kind.
        ValueError: Unreadable files, no points, NaN coordinates, bad
            settings, a CRS in feet or degrees, no ground found — each naming the problem. Failures of
            single trees or slices do not raise: they are in the tables.
    """
    from tqdm.auto import tqdm

    positive_lengths(step=step, thickness=thickness, max_thickness=max_thickness, dbh_height=dbh_height, voxel=voxel,
                     wood_radius=wood_radius)
    length_or_zero("float_gap", float_gap, "no longer jumps")
    check_threads(jobs, "jobs")
    positive_lengths(allow_none=True, crown_alpha=crown_alpha, branch_step=branch_step)
    # a length in centimetres is a positive number too: caught before it is measured with
    lengths_at_most(step=(step, 5.0), thickness=(thickness, 1.0), max_thickness=(max_thickness, 2.0),
                    dbh_height=(dbh_height, 10.0), voxel=(voxel, 1.0), wood_radius=(wood_radius, 2.0),
                    branch_step=(branch_step, 2.0))
    length_or_zero("min_tree_height", min_tree_height, "keep every stem", kind="height")
    seed = check_seed(seed)
    show = sys.stderr.isatty() if progress is None else bool(progress)
    params: dict[str, Any] = dict(step=step, thickness=thickness, max_thickness=max_thickness, dbh_height=dbh_height, band=tuple(band),
                                  min_tree_height=min_tree_height, branch_step=branch_step, crown_alpha=crown_alpha,
                                  voxel=voxel, max_gap=max_gap, float_gap=float_gap, leaf_cost=leaf_cost, use_existing_ground=use_existing_ground,
                                  method=method,
                                  noise=noise, fill_gaps=fill_gaps, wood_radius=wood_radius, jobs=jobs, seed=seed)
    timings: dict[str, float] = {}
    stages = tqdm(total=6, desc="vdt", unit="stage", disable=not show, leave=False)

    def stage(name: str, t0: float) -> float:
        t = time.perf_counter()
        timings[name] = round(t - t0, 3)
        stages.set_postfix_str(name)
        stages.update(1)
        return t

    t = time.perf_counter()
    t_start = t
    cloud, owned = _load(source, units)
    # what the file's coordinates were scaled from, if they were
    params["units"] = cloud.meta.get("units")
    if len(cloud) == 0:
        raise ValueError("the point cloud is empty: nothing to measure")
    if not np.isfinite(cloud.xyz).all():
        bad = int((~np.isfinite(cloud.xyz)).any(axis=1).sum())
        raise ValueError(f"{bad} points have NaN or inf coordinates; remove them before measuring")
    if len(cloud) < MIN_PLOT_POINTS:
        raise ValueError(f"the point cloud has {len(cloud)} points, too few to measure a tree from: a plot scan has "
                         f"thousands to millions, and under {MIN_PLOT_POINTS} hold no stem slice to measure. Is it the "
                         "whole file?")
    n_input = len(cloud)
    offset = np.floor(cloud.xyz.min(axis=0))
    if owned:
        cloud.xyz -= offset
        local = cloud
    else:
        local = PointCloud(cloud.xyz - offset, cloud.attributes, dict(cloud.meta))
    extent = np.ptp(local.xyz, axis=0)
    if extent[2] > 500 or max(extent[0], extent[1]) > 5000:
        raise ValueError(f"the cloud spans {extent[0]:.0f} x {extent[1]:.0f} x {extent[2]:.0f} units: "
                         "coordinates must be metres (convert feet or millimetres first) and a plot at most a few km")
    t = stage("read", t)

    # noise removal first and on its own, so that the full cloud can be let
    # go before the ground stage's own copies are made: a plot is hundreds of MB
    # (the ground the filter takes for noise where it is scanned sparsely given back)
    denoised, kept_mask, n_ground_back = filter_noise(local, use_existing=use_existing_ground)
    kept_idx = np.flatnonzero(kept_mask)
    dropped_idx = np.flatnonzero(~kept_mask)
    dropped_xyz = local.xyz[dropped_idx]
    del local, cloud
    g = ground_stage(denoised, use_existing=use_existing_ground, denoise=False)
    del denoised
    xyz, height = g.cloud.xyz, g.height
    params["ground"] = {**g.params, "denoise": True, "noise_filter": {"k": 8, "std_ratio": 3.0},
                        "n_ground_back": n_ground_back}
    t = stage("ground", t)

    # wood and leaf before the trees: the segmentation's paths keep to wood
    above = np.flatnonzero(~g.ground)
    wood = np.zeros(len(xyz), bool)
    path_wood = np.zeros(len(xyz), bool)
    if len(above):
        wl = separate_wood(xyz[above], radius=wood_radius, threads=jobs)
        wood[above] = wl.wood
        path_wood[above] = wl.at(PATH_WOOD_THRESHOLD, threads=jobs)
        params["woodleaf"] = {k: v for k, v in wl.params.items() if k != "timings"}
        params["woodleaf"]["path_threshold"] = PATH_WOOD_THRESHOLD
        del wl
    del above
    t = stage("woodleaf", t)

    det = detect_stems(xyz, height, band=band, seed=seed)
    seg = segment_trees(xyz, height, det, exclude=g.ground, wood=path_wood, leaf_cost=leaf_cost, voxel=voxel,
                        max_gap=max_gap, float_gap=float_gap)
    stems, tree_of, short, detected = _drop_short(det.stems, seg.tree_id, height, min_tree_height)
    crown_of = tree_of  # the trees' crowns: their points and those their twigs claim
    band_mid = 0.5 * (band[0] + band[1])
    slice_options = dict(band_mid=band_mid, step=step, thickness=thickness, max_thickness=max_thickness,
                         dbh_height=dbh_height, branch_step=branch_step, crown_alpha=crown_alpha, seed=seed)
    if branch_step is not None and stems:
        # where crowns interlock, a tree's branches are followed on through
        # the plot's points past where its share of them stops, and the
        # points so reached are the tree's in a second segmentation
        t_reach = time.perf_counter()
        try:
            free = np.flatnonzero(~g.ground)
            free_kd = cKDTree(xyz[free])
            # a branch track the first segmentation cuts short goes on through
            # the plot's points, so that its far part seeds its tree too
            first = _slice_trees(stems, tree_of, xyz, height, wood & (tree_of > 0), offset,
                                 {**slice_options, "through": free_kd}, show, "branches", with_crowns=False)
            # one tree of the points stem tops are followed through, for both rounds
            tops = crowns.top_points(xyz, free, dropped_xyz)
            reach, twigs = crowns.traced_reach(first, xyz, free, branch_step, step, thickness, max_thickness, seed,
                                               tops=tops, kd=free_kd, threads=jobs)
            # the segmentation knows the trees by their stems' detected ids,
            # which a stump left out before them no longer matches
            known = {detected[tree_id - 1]: rows for tree_id, rows in reach.items()}
            again = segment_trees(xyz, height, det, exclude=g.ground, wood=path_wood, leaf_cost=leaf_cost,
                                  voxel=voxel, max_gap=max_gap, float_gap=float_gap, known=known)
            # the crowns so mended give many a stem more of its upper part:
            # its top, followed on from there, seeds a third segmentation
            # (20-year plots: heights within 0.2 m 73 to 77 %, see crowns.top_seeds)
            again_stems, again_of, _, again_detected = _drop_short(det.stems, again.tree_id, height, min_tree_height)
            bx, bh, bw, (b_of,), _, _ = _outliers_back(xyz, height, wood & (again_of > 0), [again_of], dropped_xyz,
                                                       g.dtm, voxel)
            stems_again = _slice_trees(again_stems, b_of, bx, bh, bw, offset, {**slice_options, "branch_step": None},
                                       show, "stem tops", with_crowns=False)
            del bx, bh, bw, b_of
            for tree_id, top in crowns.top_seeds(crowns.stem_nodes(stems_again[2]), tops, len(xyz), step,
                                                 thickness, max_thickness).items():
                d = again_detected[tree_id - 1]
                known[d] = np.union1d(known.get(d, np.zeros(0, np.intp)), top)
            again = segment_trees(xyz, height, det, exclude=g.ground, wood=path_wood, leaf_cost=leaf_cost,
                                  voxel=voxel, max_gap=max_gap, float_gap=float_gap, known=known)
            # the twigs claim the leaves round them for the crowns only: the
            # stems and branches are measured on the paths' points, since
            # the leaves round a branch's twigs fill the slabs along it
            # (10-year seed 1: 93 of 105 branches found, 87 with them)
            claimed = claim_round(again.tree_id, xyz, {detected[t - 1]: rows for t, rows in twigs.items()},
                                  movable=~wood & ~g.ground)
            n_claimed = int((claimed != again.tree_id).sum())
            kept = _drop_short(det.stems, again.tree_id, height, min_tree_height)
            # the crowns' trees numbered as the kept stems are (kept[3]: their ids as detected)
            new_id = np.zeros(len(det.stems) + 1, np.int32)
            new_id[kept[3]] = np.arange(1, len(kept[3]) + 1)
            # all or nothing: the trees and their points from one segmentation
            seg, (stems, tree_of, short, _), crown_of = again, kept, new_id[claimed]
            params["branch_reach"] = {"n_known": seg.params["n_known"], "n_trees": len(known),
                                      "n_twig_points": int(sum(map(len, twigs.values()))), "n_claimed": n_claimed}
            del first, reach, twigs, known, again, claimed, kept, stems_again, again_of, tops, free, free_kd
        except Exception as e:  # the crowns stay as the first segmentation gave them; the run goes on
            params["branch_reach"] = {"error": f"crowns not mended by the traced branches: {type(e).__name__}: {e}"}
        timings["branch_reach"] = round(time.perf_counter() - t_reach, 3)
    del path_wood
    params["detection"], params["segmentation"] = det.params, seg.params
    # the ground stage's cloud (with its attributes) and the segmentation's
    # per-point arrays are a plot's worth each, and the points measured from
    # here on are a new array: kept, they had raised the peak memory of a
    # 5.75 M-point plot by 180 MB
    dtm, unassigned = g.dtm, seg.unassigned
    del g, seg
    wood &= tree_of > 0
    # the noise filter's outliers that touch a tree are its points from here
    # on, its crown's too (a crown's outermost leaves are outliers most of all)
    claims = crown_of is not tree_of
    xyz, height, wood, labels, back, params["segmentation"]["n_reattached"] = _outliers_back(
        xyz, height, wood, [tree_of, crown_of] if claims else [tree_of], dropped_xyz, dtm, voxel)
    tree_of, crown_of = labels[0], labels[-1]
    point_idx = np.r_[kept_idx, dropped_idx[back]]  # each measured point's row of the input
    del kept_idx, dropped_idx, labels
    t = stage("segmentation", t)

    # --- per tree: axis, slices, components -----------------------------
    tree_rows, jobs_xy, jobs_meta, slice_members, branch_rows = _slice_trees(
        stems, tree_of, xyz, height, wood, offset, slice_options, show, "trees", crown_of=crown_of)
    for m, members in zip(jobs_meta, slice_members):
        if m["kind"] == "stem":  # a stem section's points are wood, whatever their score
            wood[members] = True
    t = stage("slicing", t)

    results, radii = _measure(jobs_xy, method=method, noise=noise, fill_gaps=fill_gaps, threads=jobs, seed=seed,
                              progress=show)
    sections = _sections_table(jobs_meta, jobs_xy, results, radii, offset)
    branch_table = _branches_table(branch_rows, sections, offset)
    _finish_trees(tree_rows, sections, jobs_xy, dbh_height)
    t = stage("tape", t)
    stages.close()
    timings["total"] = round(t - t_start, 3)

    # --- per-point labels over the input --------------------------------
    tree_id = np.zeros(n_input, np.int32)
    tree_id[point_idx] = crown_of
    wood_leaf = np.zeros(n_input, np.uint8)
    code = np.where(crown_of > 0, np.where(wood, WOOD_LEAF_CODES["wood"], WOOD_LEAF_CODES["leaf"]),
                    WOOD_LEAF_CODES["not_tree"])
    wood_leaf[point_idx] = code
    slice_id = np.zeros(n_input, np.int32)
    for sid, members in zip(sections["section_id"].to_numpy() if len(sections) else [], slice_members):
        slice_id[point_idx[members]] = sid

    rejected = pd.DataFrame(
        [{"kind": "stem_candidate", **r} for r in det.rejected] + [{"kind": "short", **r} for r in short]
        + [{"kind": "unassigned", **r} for r in unassigned],
        columns=["kind", "x", "y", "n_points", "reason"] + (["z_min", "z_max"] if unassigned else []),
    )
    if len(rejected):
        rejected["x"] += offset[0]
        rejected["y"] += offset[1]
        for c in ("z_min", "z_max"):
            if c in rejected:
                rejected[c] += offset[2]
    t = time.perf_counter()
    skeletons = _skeletons_and_tree_metrics(tree_rows, sections, branch_table, step, branch_step is not None)
    timings["skeleton"] = round(time.perf_counter() - t, 3)
    timings["total"] = round(time.perf_counter() - t_start, 3)
    columns = list(_TREE_COLUMNS)
    if crown_alpha is not None:  # asked for: the alpha shape's volume beside the hull's
        columns.insert(columns.index("crown_volume") + 1, "crown_volume_alpha")
    trees = pd.DataFrame(tree_rows, columns=columns)
    if not len(trees):  # typed even when empty, so tables and summaries of no trees still work
        trees = trees.astype({c: float for c in columns
                              if c not in ("tree_id", "dbh_completeness", "dbh_gap_filled", "status", "reason")})
        trees = trees.astype({"tree_id": int, "dbh_gap_filled": bool, "dbh_completeness": str, "status": str,
                              "reason": str})
    preview = _preview(point_idx, xyz, offset, tree_id)
    return PlotResult(trees, sections, rejected, params, _versions(), timings,
                      {"tree_id": tree_id, "wood_leaf": wood_leaf, "slice_id": slice_id},
                      source, offset, branch_table, skeletons, preview)


_TREE_COLUMNS = ["tree_id", "x", "y", "z", "x_dbh", "y_dbh", "dbh", "dbh_area", "dbh_circle", "dbh_completeness",
                 "dbh_gap_filled", "height", "x_top", "y_top", "crown_base", "stem_top", "crown_width_ns", "crown_width_ew",
                 "crown_volume", "tilt", "tilt_azimuth", "n_branches", "branch_length_mean", "included_angle_mean",
                 "stem_volume", "n_points", "n_wood", "n_sections", "status", "reason"]


def _slice_trees(stems: list[Stem], tree_of: npt.NDArray[np.int32], xyz: FloatArray, height: FloatArray,
                 wood: npt.NDArray[np.bool_], offset: FloatArray, options: dict[str, Any], show: bool, desc: str,
                 with_crowns: bool = True, crown_of: npt.NDArray[np.int32] | None = None,
                 ) -> tuple[list[dict[str, Any]], list[FloatArray], list[dict[str, Any]], list[npt.NDArray[np.intp]],
                            list[dict[str, Any]]]:
    """Every tree's row, crown metrics and slices (:func:`_slice_tree`):
    the rows, the slices' points and descriptions for the tape, their
    points' rows of ``xyz``, and the traced branches' rows. ``with_crowns``:
    the crown metrics too (not for a pass whose rows are let go), and its
    height, from the points ``crown_of`` gives each tree (default
    ``tree_of``)."""
    from tqdm.auto import tqdm

    order = np.argsort(tree_of, kind="stable")
    bounds = np.searchsorted(tree_of[order], np.arange(len(stems) + 2))
    crown_order, crown_bounds = order, bounds
    if crown_of is not None and crown_of is not tree_of:
        crown_order = np.argsort(crown_of, kind="stable")
        crown_bounds = np.searchsorted(crown_of[crown_order], np.arange(len(stems) + 2))
    tree_rows: list[dict[str, Any]] = []
    jobs_xy: list[FloatArray] = []
    jobs_meta: list[dict[str, Any]] = []
    slice_members: list[npt.NDArray[np.intp]] = []
    branch_rows: list[dict[str, Any]] = []
    for stem in tqdm(stems, desc=desc, unit="tree", disable=not show, leave=False):
        idx = order[bounds[stem.tree_id]:bounds[stem.tree_id + 1]]
        row = _tree_row(stem, idx, xyz, height, wood, offset)
        try:
            _slice_tree(stem, idx, xyz, height, wood, offset, options["band_mid"], options["step"],
                        options["thickness"], options["max_thickness"], options["dbh_height"],
                        row, jobs_xy, jobs_meta, slice_members, options["branch_step"], branch_rows,
                        seed=options["seed"], through=options.get("through"))
        except _TreeFailure as e:
            row["status"], row["reason"] = "failed", str(e)
        except Exception as e:  # one bad tree must not cost the plot: record it, go on
            row["status"], row["reason"] = "failed", f"{type(e).__name__}: {e}"
        if not with_crowns:
            tree_rows.append(row)
            continue
        try:
            cidx = crown_order[crown_bounds[stem.tree_id]:crown_bounds[stem.tree_id + 1]]
            cb = row["crown_base"] if np.isfinite(row["crown_base"]) else _crown_base(
                xyz[cidx, :2], height[cidx], stem, options["band_mid"])
            # the height from the ground at the stem's foot, as foresters take it
            # (and the simulator's truth): not from the ground under the top
            foot = row["z"] - offset[2] if np.isfinite(row["z"]) else None
            cm = crown_metrics(xyz[cidx], height[cidx], cb, alpha=options["crown_alpha"], base_z=foot)
            row.update({k: cm[k] for k in ("height", "crown_width_ns", "crown_width_ew", "crown_volume",
                                           "crown_volume_alpha") if k in cm},
                       x_top=float(cm["x_top"] + offset[0]), y_top=float(cm["y_top"] + offset[1]))
        except Exception as e:  # the tree keeps its other measurements
            row["reason"] = _join(row["reason"], f"crown metrics failed: {e}")
        tree_rows.append(row)
    return tree_rows, jobs_xy, jobs_meta, slice_members, branch_rows


def _outliers_back(xyz: FloatArray, height: FloatArray, wood: npt.NDArray[np.bool_],
                   labels: list[npt.NDArray[np.int32]], outliers: FloatArray, dtm: Any, voxel: float,
                   ) -> tuple[FloatArray, FloatArray, npt.NDArray[np.bool_], list[npt.NDArray[np.int32]],
                              npt.NDArray[np.intp], int]:
    """The noise filter's ``outliers`` that touch a tree (:func:`_reattach`,
    within two voxels) taken back: the filter is there for the ground's
    sake, and sparse twig tips and crown tops are many of its outliers (on
    three simulated 20-year plots it took 120,000 to 134,000 points of
    trees, and without them the stems' last tries reached 50 % of the tops
    within 0.5 m, against 70 % with them). Each of ``labels`` (per-point
    tree ids of ``xyz``) gives the outliers its trees; those any of them
    gives a tree are appended to ``xyz``, ``height`` (above ``dtm``),
    ``wood`` (as leaves) and every label array. Returns the four, the
    outliers' rows taken back, and how many the first labels gave a tree."""
    got = [_reattach(outliers, xyz, lab, dtm, reach=2.0 * voxel) for lab in labels]
    back = np.flatnonzero(np.any([g > 0 for g in got], axis=0)) if got else np.zeros(0, np.intp)
    n_first = int((got[0] > 0).sum()) if got else 0
    if not len(back):
        return xyz, height, wood, labels, back, n_first
    bx = outliers[back]
    return (np.vstack([xyz, bx]), np.r_[height, bx[:, 2] - dtm.height(bx[:, 0], bx[:, 1])],
            np.r_[wood, np.zeros(len(back), bool)], [np.r_[lab, g[back]] for lab, g in zip(labels, got)], back,
            n_first)


def _drop_short(stems: list[Stem], tree_id: npt.NDArray[np.int32], height: FloatArray,
                min_height: float) -> tuple[list[Stem], npt.NDArray[np.int32], list[dict[str, Any]], list[int]]:
    """Leaves out trees lower than ``min_height`` and numbers the rest 1, 2, ...
    Returns the stems kept, the renumbered per-point tree ids, the rejects,
    and the kept stems' ids as given (those of ``stems``)."""
    top = np.full(len(stems) + 1, -np.inf)
    np.maximum.at(top, tree_id, height)
    new_id = np.zeros(len(stems) + 1, np.int32)
    kept, short, given = [], [], []
    for s in stems:
        if top[s.tree_id] < min_height:
            short.append({"x": s.x, "y": s.y, "n_points": int((tree_id == s.tree_id).sum()),
                          "reason": f"its points reach {top[s.tree_id]:.2f} m, under min_tree_height="
                                    f"{min_height} m: a stump, post or shrub?"})
            continue
        new_id[s.tree_id] = len(kept) + 1
        kept.append(replace(s, tree_id=len(kept) + 1))
        given.append(s.tree_id)
    return kept, new_id[tree_id], short, given


def _skeletons_and_tree_metrics(rows: list[dict[str, Any]], sections: pd.DataFrame, branch_table: pd.DataFrame,
                                step: float, traced: bool) -> list[Skeleton]:
    """Per measured tree: its skeleton, stem volume, tilt and branch metrics."""
    skeletons = []
    for row in rows:
        if row["status"] == "failed" or not np.isfinite(row["x"]):
            continue
        sec = sections[(sections.tree_id == row["tree_id"]) & (sections.kind == "stem") & sections.is_dbh]
        if len(sec):
            c = sec.iloc[0]
            try:
                row["tilt"], row["tilt_azimuth"] = stem_tilt([row["x"], row["y"], row["z"]], [c["x"], c["y"], c["z"]])
            except ValueError as e:
                row["reason"] = _join(row["reason"], f"no tilt: {e}")
        if traced:
            b = branch_table[branch_table.tree_id == row["tree_id"]]
            row.update(branch_metrics(b["length"].to_numpy(float), b["included_angle"].to_numpy(float)))
        try:
            sk = build_skeleton(pd.Series(row), sections, branch_table if traced else None, step=step)
        except Exception as e:  # a tree without a skeleton keeps its table row
            row["reason"] = _join(row["reason"], f"no skeleton: {e}")
            continue
        stem_only = Skeleton(sk.tree_id, sk.nodes[sk.nodes.branch_id == 0], {})
        row["stem_volume"] = stem_only.volume()
        skeletons.append(sk)
    return skeletons


def _preview(point_idx: npt.NDArray[np.intp], xyz: FloatArray, offset: FloatArray, tree_id: npt.NDArray[np.int32],
             max_points: int = 200_000) -> dict[str, npt.NDArray[Any]]:
    """An even subsample of the points (input coordinates) and their trees
    (``tree_id`` over the input; ``point_idx``: each point's row of it), for pictures."""
    take = np.linspace(0, len(xyz) - 1, min(max_points, len(xyz))).astype(np.intp) if len(xyz) else np.zeros(0, np.intp)
    return {"xyz": xyz[take] + offset, "tree_id": tree_id[point_idx[take]]}


def _reattach(points: FloatArray, xyz: FloatArray, tree_id: npt.NDArray[np.int32], dtm: Any, *,
              reach: float, min_height: float = 0.3, rounds: int = 4) -> npt.NDArray[np.int32]:
    """Tree of each of ``points``: that of the nearest tree point within
    ``reach`` (m), if the point is ``min_height`` above the terrain; else 0.
    Points given a tree then reach further ones, for ``rounds`` rounds: a
    sparse twig tip is a chain of isolated points, not one."""
    out = np.zeros(len(points), np.int32)
    on_tree = np.flatnonzero(tree_id > 0)
    if not len(points) or not len(on_tree):
        return out
    todo = np.flatnonzero(points[:, 2] - dtm.height(points[:, 0], points[:, 1]) >= min_height)
    ref, ref_id = xyz[on_tree], tree_id[on_tree]
    for _ in range(rounds):
        if not len(todo):
            break
        d, j = cKDTree(ref).query(points[todo], distance_upper_bound=reach, workers=-1)
        hit = np.isfinite(d)
        if not hit.any():
            break
        got = todo[hit]
        out[got] = ref_id[j[hit]]
        ref, ref_id = points[got], out[got]
        todo = todo[~hit]
    return out


def _tree_row(stem: Stem, idx: npt.NDArray[np.intp], xyz: FloatArray, height: FloatArray, wood: npt.NDArray[np.bool_],
              offset: FloatArray) -> dict[str, Any]:
    top = xyz[idx[np.argmax(height[idx])], :2] + offset[:2] if len(idx) else np.full(2, np.nan)
    return {
        "tree_id": stem.tree_id, "x": np.nan, "y": np.nan, "z": np.nan,
        "x_dbh": stem.x + offset[0], "y_dbh": stem.y + offset[1],
        "dbh": np.nan, "dbh_area": np.nan, "dbh_circle": np.nan, "dbh_completeness": "", "dbh_gap_filled": False,
        "height": float(height[idx].max()) if len(idx) else np.nan, "x_top": float(top[0]), "y_top": float(top[1]),
        "crown_base": np.nan, "stem_top": np.nan,
        "crown_width_ns": np.nan, "crown_width_ew": np.nan, "crown_volume": np.nan, "tilt": np.nan,
        "tilt_azimuth": np.nan, "n_branches": np.nan, "branch_length_mean": np.nan, "included_angle_mean": np.nan,
        "stem_volume": np.nan,
        "n_points": int(len(idx)), "n_wood": int(wood[idx].sum()), "n_sections": 0,
        "status": "ok", "reason": "",
    }


def _trace_branches(p: FloatArray, kd: cKDTree, wood: npt.NDArray[np.intp], stem_nodes: list[tuple[FloatArray, float]],
                    z_min: float, step: float, thickness: float, add: Any, branch_rows: list[dict[str, Any]],
                    tree_id: int, base_z: float, seed: int, through: cKDTree | None = None) -> None:
    """The tree's first-order branches (:func:`vdt.branches.trace_branches`,
    short tracks followed on ``through`` the plot's points if given),
    their slices queued for the tape (``add``) and their rows for the
    branch table (``branch_rows``)."""
    centres = np.array([c for c, _ in stem_nodes])
    radii = np.array([r for _, r in stem_nodes])
    everything = np.arange(len(p))
    # the pass followed on through the plot's points is the crowns': a track
    # that turns into the leaf clump beside a branch's thin end takes the
    # branch's own leaves, mostly, to its tree (held to its line there too,
    # 90 simulated trees per age lost 5 N-S widths at 5 years and 3 E-W at
    # 10); the branches measured are held to it
    max_offset = np.inf if through is not None else branches.BRANCH_MAX_OFFSET
    # seeds from a little under the crown base: the lowest branches leave there
    for bid, b in enumerate(branches.trace_branches(p, wood, centres, radii, z_min=z_min - 0.3, step=step,
                                                   thickness=thickness, kd=kd, seed=seed, through=through,
                                                   max_offset=max_offset),
                         start=1):
        for tsl, piece in b.slices:
            add(tsl, everything, piece, float(tsl.centre[2] - base_z), b.thickness, branch_id=bid)
        branch_rows.append({"tree_id": tree_id, "branch_id": bid, "origin": b.origin, "direction": b.direction,
                         "included_angle": b.included_angle, "length": b.length, "n_sections": len(b.slices),
                         "traced": b})


def _slice_tree(stem: Stem, idx: npt.NDArray[np.intp], xyz: FloatArray, height: FloatArray,
                wood: npt.NDArray[np.bool_], offset: FloatArray, band_mid: float, step: float, thickness: float, max_thickness: float,
                dbh_height: float, row: dict[str, Any], jobs_xy: list[FloatArray], jobs_meta: list[dict[str, Any]],
                members: list[npt.NDArray[np.intp]], branch_step: float | None = None,
                branch_rows: list[dict[str, Any]] | None = None, seed: int = 0,
                through: cKDTree | None = None) -> None:
    """Axis, slices and components of one tree; appends its slice components
    to the batch (all of a tree's or none, so a failure leaves no half tree).
    ``through``: the plot's points its short branch tracks go on through.

    Below the crown base the stem axis is a smooth fit (:func:`vdt.slicing.stem_axis`);
    above it branches pull such a fit about, so the stem is followed slice
    by slice instead (:func:`vdt.slicing.track`). Above breast height
    neither takes a piece wider than :data:`UPPER_STEM_MAX_WIDENING` times
    the stem there: the stem stops below it."""
    p, h = xyz[idx], height[idx]
    cb = _crown_base(p[:, :2], h, stem, band_mid)
    row["crown_base"] = cb
    radius = stem.diameter / 2
    # the stem: a corridor round the detected stem line, widening upwards for sweep
    c = np.array([stem.x, stem.y]) + np.outer(h - band_mid, stem.lean)
    r = np.linalg.norm(p[:, :2] - c, axis=1)
    corridor = r <= 1.5 * radius + 0.1 + 0.1 * np.maximum(h - band_mid, 0.0)
    w = wood[idx]
    top = max(cb, dbh_height + step)
    sel = corridor & w & (h <= top + 0.25)
    if sel.sum() < 100:
        sel = corridor & (h <= top + 0.25)
        row["reason"] = _join(row["reason"], "few wood points on the stem: axis from all points")
    try:
        axis = slicing.stem_axis(p[sel], h[sel], max_height=top)
    except ValueError as e:
        # said in the plot's terms: the user sees a tree, not an axis fit
        raise _TreeFailure(f"no stem axis: the {int(sel.sum())} points of its stem up to {top:.2f} m above the "
                           f"terrain lie at too few heights (a stem the scanners hardly saw, or not a stem)") from e
    row["x"], row["y"], row["z"] = axis.point(0.0)[0] + offset
    # the stem corridor counts whatever the wood/leaf score says: the score
    # is least sure on the stem just below and in the crown (leaves around,
    # few points), and the slices' components sort stem from the rest anyway
    wi = np.flatnonzero(w | corridor)
    near = wi[r[wi] <= 2.0 * radius + 0.5 + 0.1 * np.maximum(h[wi] - band_mid, 0.0)]
    new_xy: list[FloatArray] = []
    new_meta: list[dict[str, Any]] = []
    new_members: list[npt.NDArray[np.intp]] = []

    stem_nodes: list[tuple[FloatArray, float]] = []
    new_branches: list[dict[str, Any]] = []

    def add(sl: slicing.Slice, point_index: npt.NDArray[np.intp], piece: npt.NDArray[np.intp] | None,
            axis_height: float, th: float, branch_id: int = 0,
            groups: list[npt.NDArray[np.intp]] | None = None,
            fit: tuple[FloatArray, float] | None = None) -> None:
        """Queues a slice's piece (the stem's, or branch ``branch_id``'s) for
        the tape; in a stem slice the other components (``groups``, found
        here unless given) too, as cuts. ``fit``: the stem piece's
        :func:`vdt.slicing.centre_radius`, if already known."""
        in_piece = np.zeros(len(sl.xy), bool)
        pieces: list[tuple[str, npt.NDArray[np.intp]]] = []
        if piece is not None:
            in_piece[piece] = True
            bases = piece[:0]
            if branch_id == 0:
                c2, rad = slicing.centre_radius(sl.xy[piece]) if fit is None else fit
                stem_nodes.append((sl.point(c2), rad))
                if axis_height > cb:
                    # in the crown, branch bases joined to the ring are cuts of their own, not stem
                    # (the node above stays the whole piece's: refitted on the ring, it moved the
                    # branch seeds, and the 10-year crowns lost N-S widths, see benches/RESULTS.md)
                    ring = piece[slicing.stem_ring(sl.xy[piece])]
                    piece, bases = ring, np.setdiff1d(piece, ring)
            pieces.append(("stem" if branch_id == 0 else "branch", piece))
            pieces += [("cut", bases[g]) for g in slicing.components(sl.xy[bases]) if len(g) >= MIN_COMPONENT_POINTS]
        if branch_id == 0:
            pieces += [("cut", g) for g in (slicing.components(sl.xy) if groups is None else groups)
                       if len(g) >= MIN_COMPONENT_POINTS and not in_piece[g].any()]
        comp = 1
        for kind, g in pieces:
            new_xy.append(np.ascontiguousarray(sl.xy[g]))
            new_meta.append({"tree_id": stem.tree_id, "s": sl.s, "height": axis_height, "thickness": th,
                             "is_dbh": sl.is_dbh and kind == "stem", "kind": kind,
                             "branch_id": branch_id if kind != "cut" else -1,
                             "component": 0 if kind != "cut" else comp, "centre": sl.centre, "u": sl.u, "v": sl.v})
            if kind == "stem":  # its axis point and radius, as fitted above
                new_meta[-1]["axis_node"] = stem_nodes[-1]
            new_members.append(idx[point_index[sl.index[g]]])
            comp += 1 if kind == "cut" else 0

    slices = slicing.cut_slices(p[near], h[near], axis, step=step, thickness=thickness, start=step,
                                dbh_height=dbh_height, max_radius=2.0 * radius + 0.3)
    last = None
    dbh_radius = 0.0  # the DBH section's, once measured
    tree_kd: cKDTree | None = None  # all the tree's points: the upper stem's and the branches' tracking
    for sl in slices:
        th = thickness
        groups = slicing.components(sl.xy)
        piece = slicing.stem_component(sl.xy, groups, radius) if len(sl.xy) else None
        # a sparse scan leaves a thin slab a few points: thicken it (the cut
        # stays perpendicular to the axis, so a leaning stem stays round)
        while (piece is None or len(piece) < MIN_SLICE_POINTS) and 2 * th <= max_thickness + 1e-9:
            th *= 2
            sl = slicing.cut_slices(p[near], h[near], axis, step=step, thickness=th, start=sl.s, stop=sl.s,
                                    dbh_height=sl.s if sl.is_dbh else np.nan, max_radius=2.0 * radius + 0.3)[0]
            groups = slicing.components(sl.xy)
            piece = slicing.stem_component(sl.xy, groups, radius) if len(sl.xy) else None
        if len(sl.xy) < MIN_COMPONENT_POINTS:
            continue
        # a stem tapers above breast height: a piece much wider than the
        # stem there has run into a crown, a fork or a neighbour (on the
        # real MLS_Clip a 59 cm stem, followed on, grew half again per
        # slice into sections of 1.5 to 6.4 m); the stem stops below it
        fit = slicing.centre_radius(sl.xy[piece]) if piece is not None else None
        if fit is not None and sl.s > dbh_height and fit[1] > UPPER_STEM_MAX_WIDENING * max(radius, dbh_radius):
            row["reason"] = _join(row["reason"], f"stem sections stop at {sl.s:.1f} m: wider there than "
                                  f"{UPPER_STEM_MAX_WIDENING:g} times the stem below (a crown, a fork or a neighbour)")
            break
        add(sl, near, piece, float(axis.height(sl.s)[0]), th, groups=groups, fit=fit)
        if piece is not None and sl.is_dbh:
            dbh_radius = stem_nodes[-1][1]
        if piece is not None and not sl.is_dbh:
            last = (sl, *stem_nodes[-1])  # the centre and radius add() just found
    if last is not None:
        sl, start, rad = last
        widest = UPPER_STEM_MAX_WIDENING * max(radius, dbh_radius)
        upper = dict(max_radius=widest, **crowns.upper_stem_options(max_thickness))
        for tsl, piece in slicing.track(p[wi], start, sl.tangent, rad, step=step, thickness=thickness, s0=sl.s,
                                        **upper):
            add(tsl, wi, piece, float(tsl.centre[2] - axis.base_z), tsl.thickness)
            last = (tsl, *stem_nodes[-1])
        # the upper stem is thin and among leaves, where the wood/leaf score
        # often calls it leaf: on from where the wood ran out, through all
        # the tree's points (on the 20-year plot the wood alone stopped
        # tall stems at half their height, below a third of their branches)
        sl, start, _ = last
        # from the narrowest of the last three: the taper carries on
        rad = min(r for _, r in stem_nodes[-3:])
        everything = np.arange(len(p))
        tree_kd = cKDTree(p)
        for tsl, piece in slicing.track(tree_kd, start, sl.tangent, rad, step=step, thickness=thickness, s0=sl.s,
                                        max_misses=2, **upper):
            add(tsl, everything, piece, float(tsl.centre[2] - axis.base_z), tsl.thickness)
            last = (tsl, *stem_nodes[-1])
        # where that stopped, the stem's last pieces (fragments among the
        # leaves, often) may have turned the track off the stem: on again
        # along the line of its upper sections, through longer gaps
        if len(stem_nodes) >= 3:
            start, direction, rad = slicing.top_line([c for c, _ in stem_nodes], [r for _, r in stem_nodes],
                                                     length=TOP_LINE_LENGTH)
            for tsl, piece in slicing.track(tree_kd, start, direction, rad, step=step, thickness=thickness,
                                            s0=last[0].s, max_radius=widest, **_stem_top_options(max_thickness)):
                add(tsl, everything, piece, float(tsl.centre[2] - axis.base_z), tsl.thickness)
    if branch_step is not None and len(stem_nodes) >= 2:
        n_stem = len(new_xy)
        try:
            _trace_branches(p, cKDTree(p) if tree_kd is None else tree_kd, wi, stem_nodes, axis.base_z + cb, branch_step,
                            thickness, add, new_branches, stem.tree_id, axis.base_z, seed, through)
        except Exception as e:  # the stem is measured without its branches, and says why
            del new_xy[n_stem:], new_meta[n_stem:], new_members[n_stem:]
            new_branches.clear()
            row["reason"] = _join(row["reason"], f"branches not traced: {type(e).__name__}: {e}")
    jobs_xy.extend(new_xy)
    jobs_meta.extend(new_meta)
    members.extend(new_members)
    if branch_rows is not None:
        branch_rows.extend(new_branches)


_SECTION_COLUMNS = ["section_id", "tree_id", "branch_id", "s", "height", "thickness", "is_dbh", "kind", "component", "x", "y", "z", "area",
                    "perimeter", "girth_diameter", "area_diameter", "n_points", "n_synthetic", "gap_filled",
                    "completeness", "coverage", "detector_radius", "closed", "error"]


def _sections_table(meta: list[dict[str, Any]], xys: list[FloatArray], results: list[Any], radii: list[float],
                    offset: FloatArray) -> pd.DataFrame:
    rows = []
    for sid, (m, xy, res, radius) in enumerate(zip(meta, xys, results, radii), start=1):
        row = {"section_id": sid, "tree_id": m["tree_id"], "branch_id": m["branch_id"], "s": m["s"],
               "height": m["height"], "thickness": m["thickness"], "is_dbh": m["is_dbh"], "kind": m["kind"],
               "component": m["component"], "n_points": int(len(xy)), "detector_radius": radius}
        try:
            row.update(_section_values(m, xy, res, offset))
        except Exception as e:  # one section must not cost the plot: recorded, not measured
            centre = _in_input(m, *np.mean(xy, axis=0), offset)
            row.update({"x": centre[0], "y": centre[1], "z": centre[2], "closed": False, "n_synthetic": 0,
                        "gap_filled": False, "completeness": "", "error": f"not measured: {type(e).__name__}: {e}"})
        rows.append(row)
    return pd.DataFrame(rows, columns=_SECTION_COLUMNS)


def _in_input(m: dict[str, Any], cx: float, cy: float, offset: FloatArray) -> FloatArray:
    """The point ``(cx, cy)`` of a slice's plane (``m``: its description)
    in the input's coordinates (``offset``: the local frame's origin there)."""
    return m["centre"] + cx * m["u"] + cy * m["v"] + offset


def _section_values(m: dict[str, Any], xy: FloatArray, res: Any, offset: FloatArray) -> dict[str, Any]:
    """A measured section's columns: its centre in the input's coordinates, its tape values, gap filling and error."""
    closed = bool(res.closed)
    centre = _in_input(m, *(res.centre if closed else np.mean(xy, axis=0)), offset)
    gf = res.gap_fill
    comp = gf.completeness if gf is not None else None
    return {
        "x": centre[0], "y": centre[1], "z": centre[2],
        "area": res.area if closed else np.nan, "perimeter": res.perimeter if closed else np.nan,
        "girth_diameter": res.girth_diameter if closed else np.nan,
        "area_diameter": res.area_diameter if closed else np.nan,
        "n_synthetic": int(gf.n_synthetic) if gf is not None else 0,
        "gap_filled": bool(gf is not None and gf.n_synthetic > 0),
        "completeness": comp.grade if comp is not None else "",
        "coverage": comp.coverage if comp is not None else np.nan,
        "closed": closed,
        "error": res.error or ("" if closed else "the detector got inside through an opening in the outline, also at "
                                 "the largest detector tried (detector_radius): not closed"),
    }


_BRANCH_COLUMNS = ["tree_id", "branch_id", "x", "y", "z", "dx", "dy", "dz", "base_diameter", "length",
                   "included_angle", "n_sections"]


def _branches_table(rows: list[dict[str, Any]], sections: pd.DataFrame, offset: FloatArray) -> pd.DataFrame:
    """The traced branches' rows. A branch's base diameter is its first
    closed section's, passing over first sections wider than the stem
    where the branch leaves it: cut within a few centimetres of the bark,
    such a slice holds stem too (on the simulated 10-year plot one read
    21 cm for an 8 cm branch off a 14 cm stem)."""
    out: list[dict[str, Any]] = []
    if not rows:
        return pd.DataFrame(out, columns=_BRANCH_COLUMNS)
    closed = sections[sections["closed"]]
    pieces = {key: g.sort_values("s") for key, g in closed.groupby(["tree_id", "branch_id"])}
    no_sections = closed.iloc[:0]
    for b in rows:
        o = b["origin"] + offset
        d = pieces.get((b["tree_id"], b["branch_id"]), no_sections)["girth_diameter"].to_numpy()
        stem = pieces.get((b["tree_id"], 0), no_sections)
        if len(stem) and len(d):
            widest = float(stem["girth_diameter"].iloc[int(np.abs(stem["z"].to_numpy() - o[2]).argmin())])
            d = d[d <= widest] if (d <= widest).any() else d
        base = float(d[0]) if len(d) else np.nan
        out.append({"tree_id": b["tree_id"], "branch_id": b["branch_id"], "x": o[0], "y": o[1], "z": o[2],
                    "dx": b["direction"][0], "dy": b["direction"][1], "dz": b["direction"][2],
                    "base_diameter": base, "length": b["length"], "included_angle": b["included_angle"],
                    "n_sections": b["n_sections"]})
    return pd.DataFrame(out, columns=_BRANCH_COLUMNS)


def _finish_trees(rows: list[dict[str, Any]], sections: pd.DataFrame, xys: list[FloatArray],
                  dbh_height: float) -> None:
    from .reference import fit_circle

    by_tree = {tid: g for tid, g in sections.groupby("tree_id")} if len(sections) else {}
    xy_by_id = dict(zip(sections["section_id"], xys)) if len(sections) else {}
    for row in rows:
        if row["status"] == "failed":
            continue
        sec = by_tree.get(row["tree_id"])
        if sec is None or not len(sec):
            row["status"], row["reason"] = "no_dbh", _join(row["reason"], "no slice with enough wood points")
            continue
        stem = sec[sec["kind"] == "stem"]
        row["n_sections"] = int(len(stem))
        row["stem_top"] = float(stem["s"].max()) if len(stem) else np.nan
        d = stem[stem["is_dbh"]]
        if not len(d):
            # a tree lower than the DBH height has none: say so, not that its slice was empty
            why = (f"the tree is {row['height']:.2f} m tall, lower than the DBH height ({dbh_height:g} m)"
                   if row["height"] < dbh_height else "no stem component in the DBH slice")
            row["status"], row["reason"] = "no_dbh", _join(row["reason"], why)
            continue
        d = d.iloc[0]
        row["x_dbh"], row["y_dbh"] = d["x"], d["y"]
        row["dbh_completeness"], row["dbh_gap_filled"] = d["completeness"], bool(d["gap_filled"])
        try:
            row["dbh_circle"] = 2.0 * fit_circle(xy_by_id[d["section_id"]], method="lm").radius
        except Exception as e:  # the tape may still have it: note and go on
            row["reason"] = _join(row["reason"], f"circle fit failed: {e}")
        if not d["closed"]:
            row["status"], row["reason"] = "no_dbh", _join(row["reason"], f"DBH slice not measured: {d['error']}")
            continue
        row["dbh"], row["dbh_area"] = d["girth_diameter"], d["area_diameter"]
        around = stem[stem["closed"] & ~stem["is_dbh"] & ((stem["s"] - d["s"]).abs() <= DBH_AROUND)]
        if len(around) >= 3:
            m = float(np.median(around["girth_diameter"]))
            if abs(row["dbh"] / m - 1.0) > DBH_MAX_DEPARTURE:
                row["reason"] = _join(row["reason"], f"the DBH slice reads {row['dbh']:.3f} m, the stem's other sections "
                                      f"within {DBH_AROUND:g} m of it {m:.3f} m (median): a swelling, a branch or "
                                      "clutter at breast height, or slices too sparse to agree (see their completeness "
                                      "in the sections)")
        if row["height"] < MIN_SLENDERNESS * row["dbh"]:
            row["reason"] = _join(row["reason"], f"squat: {row['height']:.1f} m tall with a DBH of {row['dbh']:.2f} m "
                                  f"(under {MIN_SLENDERNESS:.0f} times it): a stump, a rock or clutter taken for a "
                                  "stem, or a tree whose top the cloud cuts off?")


def _join(a: str, b: str) -> str:
    return f"{a}; {b}" if a else b


def _write_points(result: PlotResult, out: Path) -> Path:
    """The input's points with the labels as extra dimensions."""
    import laspy

    src = result.source
    labels = result.labels
    if isinstance(src, (str, os.PathLike)) and Path(src).suffix.lower() in (".las", ".laz"):
        path = out / f"points{Path(src).suffix.lower()}"
        with laspy.open(src) as reader:
            header = reader.header
            existing = set(header.point_format.dimension_names)
            names = {k: (k if k not in existing else f"vdt_{k}") for k in labels}
            # a copy: adding dimensions to the reader's own format would change how it reads
            new_header = laspy.LasHeader(point_format=copy.deepcopy(header.point_format), version=header.version)
            new_header.offsets, new_header.scales = header.offsets, header.scales
            for vlr in header.vlrs:
                if not isinstance(vlr, laspy.vlrs.known.ExtraBytesVlr):
                    new_header.vlrs.append(vlr)
            new_header.add_extra_dims([laspy.ExtraBytesParams(name=names[k], type=v.dtype.type)
                                       for k, v in labels.items()])
            with atomic_path(path) as tmp:
                with laspy.open(tmp, mode="w", header=new_header) as writer:
                    start = 0
                    for chunk in reader.chunk_iterator(1_000_000):
                        rec = laspy.ScaleAwarePointRecord.zeros(len(chunk), header=new_header)
                        for name in chunk.point_format.dimension_names:
                            rec[name] = chunk[name]
                        for k, v in labels.items():
                            rec[names[k]] = v[start:start + len(chunk)]
                        writer.write_points(rec)
                        start += len(chunk)
        return path
    if isinstance(src, (str, os.PathLike)):
        from .reading import read

        cloud = read(src)
    else:
        cloud, _ = _load(src)
    attrs = dict(cloud.attributes)
    for k, v in labels.items():
        attrs[k if k not in attrs else f"vdt_{k}"] = v
    return PointCloud(cloud.xyz, attrs, dict(cloud.meta)).write(out / "points.laz")
