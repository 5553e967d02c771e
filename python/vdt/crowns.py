"""Crowns: what a plot's traced branches and stems reach past the first
segmentation (issue 6), for :func:`vdt.measure_plot` with branch tracing.

Where crowns interlock, the first segmentation (:func:`vdt.segmentation.segment_trees`)
gives a tree's far branch ends, and the top of a stem a taller neighbour
reaches over, to the neighbour. This module follows them on through the
plot's points:

- :func:`traced_reach`: each tree's traced branches followed on past its
  share of the points (:func:`followed_branches`), their twigs
  (:func:`branch_twigs`, which claim the leaves round them), and its
  stem's top: the seeds of a second segmentation;
- :func:`top_points`, :func:`top_seeds`, :func:`stem_top`: a stem's top
  followed on from its highest sections, through the noise filter's
  outliers too, the seeds of a third;
- :func:`upper_stem_options`: how a stem is tracked in the crown, seen
  through gaps in the leaves (also the pipeline's own stem slicing).

The pipeline (:mod:`vdt.pipeline`) slices the trees and runs the
segmentations; the functions here only say which points each tree
reaches. All lengths are metres, in the pipeline's local coordinates.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from . import branches, slicing

__all__ = ["traced_reach", "followed_branches", "branch_twigs", "stem_nodes", "top_points", "top_seeds", "stem_top",
           "upper_stem_options", "STEM_CLEARANCE", "CROWN_TOP_LENGTH", "CROWN_TOP_RADIUS"]

FloatArray = npt.NDArray[np.float64]

#: Above the crown base a stem piece narrower than its radius below over
#: this is a fragment (a twig, or the few points of the ring the wood score
#: kept), not the stem: its slice is a miss (:func:`vdt.slicing.track`).
UPPER_STEM_MAX_SHRINK = 2.0

#: Nor is it wider than this many times the narrowest of its last three
#: pieces: an upper stem tapers (:func:`vdt.slicing.track`).
UPPER_STEM_MAX_TAPER_WIDENING = 1.2


def upper_stem_options(max_thickness: float) -> dict[str, float]:
    """:func:`vdt.slicing.track`'s options for a stem in the crown, seen
    through gaps in the leaves: sparse slabs cut up to ``max_thickness``
    (m), fragments and pieces wider than a taper allows skipped."""
    return dict(max_shrink=UPPER_STEM_MAX_SHRINK, max_thickness=max_thickness,
                max_widening=UPPER_STEM_MAX_TAPER_WIDENING)


def traced_reach(first: tuple[Any, ...], xyz: FloatArray, free: npt.NDArray[np.intp], branch_step: float,
                 stem_step: float, thickness: float, max_thickness: float, seed: int = 0,
                 tops: tuple[cKDTree, npt.NDArray[np.intp]] | None = None, kd: cKDTree | None = None,
                 threads: int | None = None,
                 ) -> tuple[dict[int, npt.NDArray[np.intp]], dict[int, npt.NDArray[np.intp]]]:
    """The points each tree's traced branches and stem reach (``first``: a
    :func:`vdt.pipeline._slice_trees` with branch tracing), as seeds of a second
    segmentation, by tree id; and the points of the branches' twigs
    (:func:`vdt.branches.twig_lines`), by tree id, which claim the points
    round them after it (:func:`vdt.segmentation.claim_round`).

    The branches' are their slices' pieces, their pieces followed on
    through the plot's points ``free`` (the rows of ``xyz`` not ground)
    past the tree's (:func:`vdt.branches.follow_on`), and the thin ends past
    that (:func:`vdt.branches.tip_points`). On three simulated plots of each
    age (30 trees per age), these put more crown widths within 0.3 m (E-W
    70 to 83 %, 47 to 70 %, 37 to 57 % at 5, 10, 20 years; N-S 53 to 73 %,
    60 to 73 %, 67 to 80 %) and heights within 0.2 m (10 years: 73 to
    80 %); a third segmentation from the second's branches added one
    10-year width in 30 for a quarter more time.

    The stem's are its top (:func:`top_seeds`, through ``tops``, a
    :func:`top_points`; default the plot's points ``free``): where a taller neighbour's crown reaches over a
    tree's upper stem, the first segmentation gives the neighbour the stem
    and the leaves round its top.

    The twigs are those of the branches not passing another tree's stem
    (:func:`vdt.branches.passing_traces`), along their followed part
    (:func:`branch_twigs`). They are no seeds: their paths
    would open on past them, into a neighbour's top (see
    ``benches/RESULTS.md``, "Twigs claim the leaves round them").

    ``kd``: a KD-tree of ``xyz[free]``, if there is one already;
    ``threads``: of the twig search's core (None: all cores)."""
    _, _, jobs_meta, _, branch_rows = first
    if kd is None:
        kd = cKDTree(xyz[free])
    pieces, axes, radii, passing = followed_branches(first, kd, free, branch_step, thickness)
    nodes = stem_nodes(jobs_meta)
    known: dict[int, list[npt.NDArray[np.intp]]] = {}
    twigs: dict[int, list[npt.NDArray[np.intp]]] = {}
    found_twigs = branch_twigs(kd, branch_rows, axes, radii, passing, seed, stems=nodes, threads=threads)
    for b, found in zip(branch_rows, found_twigs):
        if found is None:
            continue
        known.setdefault(b["tree_id"], []).extend(pieces.get((b["tree_id"], b["branch_id"]), []))
        twigs.setdefault(b["tree_id"], []).extend(free[t.points] for t in found)
    if tops is None:
        tops = top_points(xyz, free, None)
    for tree_id, top in top_seeds(nodes, tops, len(xyz), stem_step, thickness, max_thickness).items():
        known.setdefault(tree_id, []).append(top)
    return ({t: np.unique(np.concatenate(v)) for t, v in known.items() if v},
            {t: np.unique(np.concatenate(v)) for t, v in twigs.items() if v})


def stem_nodes(jobs_meta: list[dict[str, Any]]) -> dict[int, list[tuple[float, FloatArray, float]]]:
    """Each tree's stem sections in ``jobs_meta`` (a :func:`vdt.pipeline._slice_trees`'s)
    as (arc length, centre, radius), lowest first, by tree id."""
    nodes: dict[int, list[tuple[float, FloatArray, float]]] = {}
    for m in jobs_meta:
        if m["kind"] == "stem":
            nodes.setdefault(m["tree_id"], []).append((m["s"], *m["axis_node"]))
    return {t: sorted(n, key=lambda node: node[0]) for t, n in nodes.items()}


def followed_branches(first: tuple[Any, ...], kd: cKDTree, free: npt.NDArray[np.intp], branch_step: float,
                      thickness: float) -> tuple[dict[tuple[int, int], list[npt.NDArray[np.intp]]],
                                                 list[FloatArray], list[FloatArray], npt.NDArray[np.bool_]]:
    """The traced branches of ``first`` (a :func:`vdt.pipeline._slice_trees` with branch
    tracing) followed on through the plot's points ``kd`` (of the rows
    ``free`` of the pipeline's points): each branch's points by (tree id,
    branch id), rows of the pipeline's points (its slices' pieces, the
    pieces followed on, :func:`vdt.branches.follow_on`, and the thin end,
    :func:`vdt.branches.tip_points`); per branch of ``first``, its axis
    (``(k, 3)``, m, base first) and radii (m, 5 mm at least) as far as it
    was followed; and whether it passes another tree's stem
    (:func:`vdt.branches.passing_traces`). ``benches/twig_replay.py``
    replays this on captured plots, so the bench follows what the pipeline
    follows."""
    _, _, jobs_meta, slice_members, branch_rows = first
    pieces: dict[tuple[int, int], list[npt.NDArray[np.intp]]] = {}
    for m, members in zip(jobs_meta, slice_members):
        if m["kind"] == "branch":
            pieces.setdefault((m["tree_id"], m["branch_id"]), []).append(members)
    axes, radii = [], []
    for b in branch_rows:
        more = branches.follow_on(kd, b["traced"], step=branch_step, thickness=thickness)
        more_axis, more_radii = slicing.axis_and_radii(more)
        axis = np.vstack([b["traced"].axis, more_axis])
        got = pieces.setdefault((b["tree_id"], b["branch_id"]), [])
        got.extend(free[sl.index[piece]] for sl, piece in more)
        got.append(free[branches.tip_points(kd, axis)])
        axes.append(axis)
        radii.append(np.maximum(np.r_[slicing.axis_and_radii(b["traced"].slices)[1], more_radii], 0.005))
    passing = branches.passing_traces(axes, [b["tree_id"] for b in branch_rows])
    return pieces, axes, radii, passing


#: How near (m, across) another tree's stem a twig found over a branch's
#: thin end may come (:func:`branch_twigs`).
STEM_CLEARANCE = 0.8


def branch_twigs(kd: cKDTree, branch_rows: list[dict[str, Any]], axes: list[FloatArray], radii: list[FloatArray],
                 passing: npt.NDArray[np.bool_], seed: int, *, over_thin_end: bool = False,
                 clearance: float = 0.5, stems: Mapping[int, list[tuple[float, FloatArray, float]]] | None = None,
                 stem_clearance: float = STEM_CLEARANCE, **options: Any) -> list[list[branches.Twig] | None]:
    """Each followed branch's twigs (:func:`vdt.branches.twig_lines` with
    ``options``) among the plot's points ``kd``, None for a branch passing
    another tree's stem; ``axes``, ``radii`` and ``passing`` as
    :func:`followed_branches` gives them. Each branch has its own draws
    (``seed`` and its place in ``branch_rows``), so its twigs do not hang
    on the branches before it.

    With ``over_thin_end`` they are looked for over its thin end past its
    last ring too (:func:`vdt.branches.with_thin_end`), as far as it keeps
    ``clearance`` (m) from the other trees' followed branches. That finds
    more twigs (on five captured plots 84 / 85 / 81 -> 95 / 89 / 87 % of
    those along the followed branch and its thin end, 5 / 10 / 20 years,
    ``benches/twig_replay.py``), but moves as many crown sides too far
    into a neighbour as it brings out to their true reach, so it is off
    (``benches/RESULTS.md``, "Twigs over the thin end"). Given the trees'
    ``stems`` (:func:`stem_nodes`, by tree id), a twig leaving the thin
    end is dropped if it comes within ``stem_clearance`` (m, across) of
    another tree's stem. A thin end whose twigs take mostly a neighbour's
    points has run into that neighbour's crown, and the nearest of its new
    points comes a median 0.55 m across from the neighbour's stem, against
    1.28 m where they are mostly the tree's own (five captured plots, 309
    thin ends). It drops most of those (52 of 70), and at 20 years the
    crowns gain, but at 5 years two more come out too wide N-S, so the
    thin ends stay off."""
    owners = [b["tree_id"] for b in branch_rows]
    dense = [branches.densified(a)[0] for a in axes] if over_thin_end else []
    others: dict[int, cKDTree] = {}  # by tree: the other trees' followed branches
    centres = {t: np.array([c for _, c, _ in n]).reshape(-1, 3) for t, n in (stems or {}).items()}
    out: list[list[branches.Twig] | None] = []
    for k, (b, axis, r) in enumerate(zip(branch_rows, axes, radii)):
        if passing[k]:
            out.append(None)
            continue
        if over_thin_end:
            tree_id = b["tree_id"]
            if tree_id not in others:
                theirs = [d for d, o, p in zip(dense, owners, passing) if o != tree_id and not p]
                others[tree_id] = cKDTree(np.vstack(theirs) if theirs else np.zeros((0, 3)))
            axis, r = branches.with_thin_end(kd, axis, r, avoid=others[tree_id], clearance=clearance)
        found = branches.twig_lines(kd, axis, r, seed=(seed, k), **options)
        line = branches.end_line(axes[k])  # the line with_thin_end carried the axis on along
        if centres and len(axis) > len(axes[k]) and line is not None:
            end, beyond = line
            theirs_stems = [c for t, c in centres.items() if t != b["tree_id"]]
            found = [t for t in found if (t.start - end) @ beyond <= 0
                     or not _near_a_stem(kd.data[t.points], theirs_stems, stem_clearance)]
        out.append(found)
    return out


def _near_a_stem(p: FloatArray, stems: list[FloatArray], clearance: float) -> bool:
    """Whether any of the points ``p`` (``(n, 3)``, m) lies within
    ``clearance`` (m) across of one of the ``stems`` (each its centres
    ``(k, 3)``, lowest first), at the point's height: the stem's centre
    there, or its lowest or highest one beyond its ends (a stem's centres
    rise along it, as :func:`numpy.interp` needs). From the axis, not the
    bark (:func:`vdt.branches.beyond_bark` with no radii): the clearance
    was measured so."""
    return len(p) > 0 and any(len(c) and (branches.beyond_bark(p, c, np.zeros(len(c))) < clearance).any()
                              for c in stems)


#: How far (m) above the last ring of a stem, and how far round its line,
#: the points of a crown's top reach (:func:`stem_top`).
CROWN_TOP_LENGTH, CROWN_TOP_RADIUS = 0.6, 0.15


def top_points(xyz: FloatArray, free: npt.NDArray[np.intp], outliers: FloatArray | None,
                ) -> tuple[cKDTree, npt.NDArray[np.intp]]:
    """What stem tops are followed through (:func:`top_seeds`): the plot's
    points ``free`` (rows of ``xyz``) and the noise filter's ``outliers``,
    as a tree of them and each one's row (``len(xyz) + i`` for outlier ``i``)."""
    if outliers is None or not len(outliers):
        return cKDTree(xyz[free]), free
    return cKDTree(np.vstack([xyz[free], outliers])), np.r_[free, len(xyz) + np.arange(len(outliers))]


def top_seeds(nodes: dict[int, list[tuple[float, FloatArray, float]]], tops: tuple[cKDTree, npt.NDArray[np.intp]],
              n: int, step: float, thickness: float, max_thickness: float) -> dict[int, npt.NDArray[np.intp]]:
    """Each tree's stem top (:func:`stem_top`, from its sections ``nodes``,
    by tree id) followed through ``tops`` (:func:`top_points`), as rows of
    the ``n`` points a segmentation knows: the outliers seed nothing. A
    stem's top among the leaves is a few points per slab, many of them the
    noise filter's: on three simulated 20-year plots, with them and a third
    segmentation from the stems the second one gives (:func:`vdt.measure_plot`),
    23 instead of 21 heights of 30 within 0.2 m (mean error 0.44 to 0.32 m)
    and 25 instead of 23 stems measured to within 0.5 m of their tops."""
    kd, rows = tops
    out = {}
    for tree_id, sections in nodes.items():
        top = rows[stem_top(kd, sections, step, thickness, max_thickness)]
        top = top[top < n]
        if len(top):
            out[tree_id] = top
    return out


def stem_top(kd: cKDTree, nodes: list[tuple[float, FloatArray, float]], step: float, thickness: float,
             max_thickness: float) -> npt.NDArray[np.intp]:
    """A stem's top among the points of ``kd`` (their rows): the stem
    followed on from its highest sections (``nodes``: arc length, centre
    and radius, lowest first) through those points, and the points on its
    line above its last ring (the leaves and shoots round the top, within
    :data:`CROWN_TOP_RADIUS` of it and up to :data:`CROWN_TOP_LENGTH`).

    Example:
        >>> import numpy as np
        >>> from scipy.spatial import cKDTree
        >>> rng = np.random.default_rng(0)
        >>> a, z = rng.uniform(0, 2 * np.pi, 20000), rng.uniform(0, 6, 20000)
        >>> stem = np.c_[0.05 * np.cos(a), 0.05 * np.sin(a), z]  # 10 cm thick, 6 m tall
        >>> nodes = [(h, np.array([0.0, 0.0, h]), 0.05) for h in (2.0, 2.5, 3.0)]  # measured to 3 m
        >>> top = stem_top(cKDTree(stem), nodes, 0.5, 0.05, 0.2)
        >>> round(float(stem[top, 2].max()), 1)  # followed on to its end
        6.0
    """
    if len(nodes) < 3:
        return np.zeros(0, np.intp)
    axis = np.array([c for _, c, _ in nodes[-3:]])
    if not np.linalg.norm(axis[-1] - axis[0]) > 0:
        return np.zeros(0, np.intp)
    rad = max(min(r for _, _, r in nodes[-3:]), 0.005)  # the narrowest of the last three: the taper carries on
    more = slicing.track(kd, axis[-1], axis[-1] - axis[0], rad, step=step, thickness=thickness, s0=nodes[-1][0],
                         max_misses=2, max_growth=3.0, max_radius=1.5 * rad + 0.01, **upper_stem_options(max_thickness))
    line = np.vstack([axis, slicing.axis_points(more)])
    rows = [sl.index[piece] for sl, piece in more]
    rows.append(branches.tip_points(kd, line, radius=CROWN_TOP_RADIUS, max_length=CROWN_TOP_LENGTH))
    return np.unique(np.concatenate(rows))
