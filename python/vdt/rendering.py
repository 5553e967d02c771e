"""A plot and its reconstructed trees rendered side by side, as in the seed
paper's Figures 10 and 11: for each viewpoint, the points coloured by tree
(left) beside the trees' skeletons drawn as frusta coloured by where their
radii came from (right), at the same scale and framing.

Drawn with matplotlib's mplot3d on a :class:`matplotlib.figure.Figure` with
the Agg canvas: no display, no pyplot, nothing left open.

>>> render_plot("out/plot.png", cloud.xyz, result.labels["tree_id"], skeletons)  # doctest: +SKIP
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .export import atomic_path
from .meshes import SOURCES, _palette, _rings

if TYPE_CHECKING:  # pragma: no cover
    from .skeleton import Skeleton

__all__ = ["render_plot"]

#: Colour of ground and unassigned points.
UNASSIGNED_COLOUR = (0.62, 0.62, 0.62, 1.0)

_SOURCE_LABELS = {"measured": "measured", "gap_filled": "gap-filled", "inferred": "inferred"}


def render_plot(path: str | os.PathLike[str], points_xyz: npt.ArrayLike, tree_id: npt.ArrayLike,
                skeletons: Iterable[Skeleton], *, views: Sequence[tuple[float, float]] = ((20, -60), (20, 30)),
                max_points: int = 200_000, title: str | None = None, sides: int = 8,
                max_faces: int = 150_000, colours: Mapping[str, Any] | None = None,
                figsize: tuple[float, float] | None = None, dpi: int = 100, point_size: float | None = None,
                unassigned: int = 0, frame: str = "trees", margin: float = 1.0) -> Path:
    """Renders a plot's points and its reconstructed trees to a PNG, written
    atomically.

    One row per viewpoint, two panels per row sharing limits and an equal
    scale on all three axes: left the points (subsampled evenly, every k-th
    in the order given, to at most ``max_points``), coloured by ``tree_id``
    (a qualitative palette cycled by id; ground and unassigned points,
    ``tree_id == unassigned`` or negative, grey); right the skeletons, every cylinder of
    :meth:`Skeleton.cylinders` a shaded frustum of ``sides`` quads coloured by
    its source (:data:`vdt.meshes.SOURCE_COLOURS`, legend), each tree
    labelled with its id above the top of its stem. If the frusta would need
    more than ``max_faces`` quads, ``sides`` is lowered (to 3 at the least)
    and, beyond that, the cylinders are drawn as lines whose width follows
    the radius. Coordinates beyond 1 km are shown relative to a round origin
    named in the axis labels. The panels frame the trees (their points and
    skeletons, ``margin`` metres round them) and leave out the ground
    beyond, since a scan's ground reaches far past the plot's trees and
    would shrink them to a corner; ``frame="all"`` frames every point.

    Args:
        path: The PNG to write (directories are made).
        points_xyz: ``(n, 3)`` points, m; rows with a non-finite coordinate
            are left out.
        tree_id: ``(n,)`` integer tree of each point
            (``PlotResult.labels["tree_id"]``).
        skeletons: The trees' skeletons (any number, also none).
        views: ``(elevation, azimuth)`` of each row, degrees.
        max_points: Most points drawn per panel.
        title: Figure title; by default the counts of trees and points.
        sides: Quads round each frustum.
        max_faces: Most quads drawn per panel before simplifying.
        colours: Colours per source, as in :func:`vdt.meshes.skeleton_mesh`.
        figsize: Inches; by default 12 wide and 5.5 per view.
        dpi: Pixels per inch: the image is ``figsize * dpi`` pixels.
        point_size: Marker area of a point, points²; by default from 0.5
            (200 000 points or more) to 4 (25 000 or fewer).
        unassigned: The id of points on no tree: 0 as
            :func:`vdt.measure_plot` labels them (the simulator's truth uses
            -1, its trees counting from 0). Negative ids are always
            unassigned.
        frame: ``"trees"`` (the trees' points and skeletons; every point
            when there are neither) or ``"all"`` (every point).
        margin: Metres added round the trees' frame on every side.

    Returns:
        The path written.

    Raises:
        ValueError: For points not ``(n, 3)``, a ``tree_id`` of another
            length, no views, ``max_points < 1``, an unknown ``frame`` or a
            negative ``margin``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import LightSource
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch
    from matplotlib.ticker import MaxNLocator
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    xyz = np.asarray(points_xyz, dtype=float)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"points_xyz must be (n, 3), got shape {xyz.shape}")
    ids = np.asarray(tree_id).reshape(-1)
    if len(ids) != len(xyz):
        raise ValueError(f"tree_id has {len(ids)} values for {len(xyz)} points")
    views = [tuple(map(float, v)) for v in views]
    if not views or any(len(v) != 2 for v in views):
        raise ValueError(f"views must be (elevation, azimuth) pairs, got {views!r}")
    if int(max_points) < 1:
        raise ValueError(f"max_points must be at least 1, got {max_points}")
    if frame not in ("trees", "all"):
        raise ValueError(f'frame must be "trees" or "all", got {frame!r}')
    if not (np.isfinite(margin) and margin >= 0):
        raise ValueError(f"margin must be a length of at least 0 m, got {margin}")
    skeletons = list(skeletons)
    palette = {s: c / 255.0 for s, c in _palette(colours).items()}

    ok = np.all(np.isfinite(xyz), axis=1)
    xyz, ids = xyz[ok], ids[ok]
    if frame == "trees":
        on_tree = (ids >= 0) & (ids != unassigned)
        nodes = [s.nodes[["x", "y", "z"]].to_numpy(float) for s in skeletons]
        framed = np.concatenate([xyz[on_tree]] + [n[np.isfinite(n).all(axis=1)] for n in nodes])
        if len(framed):
            lo_t, hi_t = framed.min(axis=0) - margin, framed.max(axis=0) + margin
            inside = np.all((xyz >= lo_t) & (xyz <= hi_t), axis=1)
            xyz, ids = xyz[inside], ids[inside]
    n_points = len(xyz)
    if n_points > max_points:
        pick = np.unique(np.round(np.linspace(0, n_points - 1, int(max_points))).astype(np.int64))
        xyz, ids = xyz[pick], ids[pick]
    point_colour = _point_colours(ids, unassigned)
    if point_size is None:
        point_size = float(np.clip(1e5 / max(len(xyz), 1), 0.5, 4.0))

    # The frusta: one ring pair per drawable cylinder, of every tree.
    cylinders = [s.cylinders() for s in skeletons]
    n_cyl = sum(len(c) for c in cylinders)
    as_lines = n_cyl * 3 > max_faces
    sides = max(3, min(int(sides), max_faces // max(n_cyl, 1)))
    quads, quad_colour, segments, seg_radius, seg_colour = [], [], [], [], []
    for c in cylinders:
        if not len(c):
            continue
        ring0, ring1, keep = _rings(c, sides)
        src = c["source"].to_numpy()[keep]
        rgba = np.array([palette[s] for s in src]).reshape(-1, 4)
        if as_lines:
            segments.append(np.stack([ring0.mean(axis=1), ring1.mean(axis=1)], axis=1))
            seg_radius.append(c[["radius_start", "radius_end"]].to_numpy(float)[keep].mean(axis=1))
            seg_colour.append(rgba)
        else:
            nxt = np.roll(np.arange(sides), -1)
            quads.append(np.stack([ring0, ring0[:, nxt], ring1[:, nxt], ring1], axis=2).reshape(-1, 4, 3))
            quad_colour.append(np.repeat(rgba, sides, axis=0))
    labels = []
    for s in skeletons:
        nodes = s.nodes[np.isfinite(s.nodes[["x", "y", "z"]].to_numpy(float)).all(axis=1)]
        if len(nodes):  # above the top of the stem, at the height of the tree's highest node
            stem = nodes[nodes["branch_id"] == 0]
            top = (stem if len(stem) else nodes).sort_values("z").iloc[-1]
            labels.append((float(top["x"]), float(top["y"]), float(nodes["z"].max()), str(s.tree_id)))

    # Shared limits, an equal scale, and a round origin for map coordinates.
    extent = [xyz] + [q.reshape(-1, 3) for q in quads] + [g.reshape(-1, 3) for g in segments]
    extent.append(np.array([lab[:3] for lab in labels]).reshape(-1, 3))
    allpts = np.concatenate(extent)
    if not len(allpts):
        lo, hi = np.zeros(3), np.ones(3)
    else:
        lo, hi = allpts.min(axis=0), allpts.max(axis=0)
    origin = np.where(np.maximum(np.abs(lo), np.abs(hi)) > 1000.0, np.floor(lo / 100.0) * 100.0, 0.0)
    pad = 0.02 * max(float((hi - lo).max()), 1.0)
    lo, hi = lo - origin - pad, hi - origin + pad
    box = hi - lo

    if figsize is None:
        figsize = (12.0, 5.5 * len(views))
    fig = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)
    light = LightSource(azdeg=315, altdeg=45)
    n_trees = len(skeletons)
    axis_names = [f"{a} − {o:.0f} (m)" if o else f"{a} (m)" for a, o in zip("xyz", origin)]
    for row, (elev, azim) in enumerate(views):
        ax_p = fig.add_subplot(len(views), 2, 2 * row + 1, projection="3d")
        ax_t = fig.add_subplot(len(views), 2, 2 * row + 2, projection="3d")
        if len(xyz):
            p = xyz - origin
            ax_p.scatter(p[:, 0], p[:, 1], p[:, 2], c=point_colour, s=point_size, marker=".", linewidths=0,
                         depthshade=False)
        if quads:
            verts = np.concatenate(quads) - origin
            ax_t.add_collection3d(Poly3DCollection(verts, facecolors=np.concatenate(quad_colour), linewidths=0,
                                                   shade=True, lightsource=light))
        elif segments:
            seg = np.concatenate(segments) - origin
            # Width in points of a diameter at this panel's scale.
            panel_in = figsize[0] / 2.0 * 0.7
            width = 2.0 * np.concatenate(seg_radius) / float(box.max()) * panel_in * 72.0
            ax_t.add_collection3d(Line3DCollection(seg, colors=np.concatenate(seg_colour),
                                                   linewidths=np.clip(width, 0.3, None)))
        for x, y, z, text in labels:
            ax_t.text(x - origin[0], y - origin[1], z - origin[2] + 0.02 * box[2], text, fontsize=8,
                      ha="center", va="bottom", color="black")
        for ax in (ax_p, ax_t):
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
            ax.set_zlim(lo[2], hi[2])
            ax.set_box_aspect(tuple(box))
            ax.view_init(elev=elev, azim=azim)
            ax.set_xlabel(axis_names[0], fontsize=8)
            ax.set_ylabel(axis_names[1], fontsize=8)
            ax.set_zlabel(axis_names[2], fontsize=8)
            ax.tick_params(labelsize=7)
            for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
                axis.set_major_locator(MaxNLocator(5))
        ax_p.set_title(f"points (elevation {elev:g}°, azimuth {azim:g}°)", fontsize=10)
        ax_t.set_title(f"reconstructed trees (elevation {elev:g}°, azimuth {azim:g}°)", fontsize=10)
        if row == 0:
            tree_handle = Patch(color=_tree_colours()[0], label="points of a tree (a colour each)")
            ax_p.legend(handles=[tree_handle, Patch(color=UNASSIGNED_COLOUR, label="ground / unassigned")],
                        loc="upper left", fontsize=8)
            ax_t.legend(handles=[Patch(color=palette[s], label=_SOURCE_LABELS[s]) for s in SOURCES],
                        loc="upper left", fontsize=8, title="radius", title_fontsize=8)
    if title is None:
        shown = f", {len(xyz):,} shown" if len(xyz) < n_points else ""
        title = f"{n_trees} reconstructed tree{'s' * (n_trees != 1)} and {n_points:,} points{shown}"
    fig.suptitle(title)
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.05, top=max(0.6, 1.0 - 0.8 / figsize[1]), wspace=0.05,
                        hspace=0.2)
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    fig.clear()
    return path


def _tree_colours() -> npt.NDArray[np.float64]:
    """matplotlib's tab20 without its two greys (those are for unassigned
    points), its strong shades first."""
    from matplotlib import colormaps

    c = np.asarray(colormaps["tab20"].colors, dtype=float)
    return np.concatenate([np.delete(c[0::2], 7, axis=0), np.delete(c[1::2], 7, axis=0)])


def _point_colours(ids: npt.NDArray[Any], unassigned: int) -> npt.NDArray[np.float64]:
    """RGBA per point: a tree colour cycled by id, grey for ``unassigned``
    and negative ids."""
    palette = _tree_colours()
    ids = np.asarray(ids).astype(np.int64)
    out = np.tile(np.asarray(UNASSIGNED_COLOUR, dtype=float), (len(ids), 1))
    tree = np.flatnonzero((ids >= 0) & (ids != unassigned))
    out[tree, :3] = palette[(ids[tree] - unassigned - 1) % len(palette)]  # the first tree blue
    return out
