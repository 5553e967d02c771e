"""Skeletons: each tree rebuilt as a graph of nodes joined to their parents,
from the cross-sections the tape measured (issue 6).

A node is a point on a stem or branch axis with a radius. Every node says
where its radius came from (:data:`SOURCES`): ``"measured"`` (the tape on a
closed, complete slice), ``"gap_filled"`` (the tape on a slice whose gaps
were filled from a fitted outline) or ``"inferred"`` (no measurement:
interpolated along the axis or predicted from its neighbours). Keeping them
apart is the paper's point: measured and predicted are different kinds of
knowledge.

All lengths are metres, in the input's coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from .pointcloud import principal_direction

__all__ = ["SOURCES", "NODE_COLUMNS", "Skeleton", "build_skeleton"]

FloatArray = npt.NDArray[np.float64]

#: Where a node's radius came from.
SOURCES = ("measured", "gap_filled", "inferred")

#: How much wider (a factor) a stem section may read than the median of the
#: last three below it that were kept, before its radius counts as not
#: measured (:func:`build_skeleton`). A stem tapers; a whorl swells it by a
#: fifth or so. Twice as wide is a crown clump or a neighbour's wood that
#: the tape closed round: on the real pine_plot.laz two sections 60 m up a
#: 29 cm pine read 38 and 41 cm, over sections of 17 to 22 cm below.
MAX_WIDENING = 1.3

#: Columns of :attr:`Skeleton.nodes`.
NODE_COLUMNS = ["node_id", "parent", "branch_id", "order", "x", "y", "z", "radius", "s", "source", "section_id"]


@dataclass
class Skeleton:
    """One tree's skeleton.

    Attributes:
        tree_id: The tree (``PlotResult.trees.tree_id``).
        nodes: One row per node (:data:`NODE_COLUMNS`): ``node_id`` (0, 1,
            ... in this tree), ``parent`` (the node it hangs from; -1 for the
            stem base, the root), ``branch_id`` (0 for the stem, 1, 2, ...
            for branches), ``order`` (0 stem, 1 first-order branch, ...),
            ``x, y, z`` (axis point, m), ``radius`` (m; half the
            area-equivalent diameter where measured), ``s`` (arc length from the start of its branch,
            m), ``source`` (one of :data:`SOURCES`), ``section_id`` (the
            measured section, or -1).
        info: Per-branch facts (``branch_id`` to a dict: ``length`` (m),
            ``base_diameter`` (m), ``included_angle`` (degrees between the
            stem and the branch's base direction), ``bridged`` (gaps
            crossed without a measurement); the stem's also ``too_wide``
            (sections whose radius was set aside, see :func:`build_skeleton`)).
    """

    tree_id: int
    nodes: pd.DataFrame
    info: dict[int, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        missing = [c for c in NODE_COLUMNS if c not in self.nodes.columns]
        if missing:
            raise ValueError(f"skeleton nodes lack columns {missing}")
        bad = set(self.nodes["source"]) - set(SOURCES)
        if bad:
            raise ValueError(f"unknown node sources {sorted(bad)}; use {SOURCES}")

    def cylinders(self) -> pd.DataFrame:
        """The skeleton as cylinders in the column layout of TreeQSM's
        cylinder table: one per node with a parent, from the parent to the
        node. Columns: ``tree_id``, ``cylinder_id``, ``parent_cylinder``
        (-1 at the root), ``branch_id``, ``order``, ``start_x, start_y,
        start_z``, ``axis_x, axis_y, axis_z`` (unit), ``length``, ``radius``
        (mean of the two end radii, m), ``radius_start``, ``radius_end``,
        ``source`` (the less certain of the two ends)."""
        nodes = self.nodes
        node_ids = nodes["node_id"].to_numpy(np.int64)
        parent = nodes["parent"].to_numpy(np.int64)
        position = pd.Series(np.arange(len(nodes)), index=node_ids)
        has = parent >= 0
        child = np.flatnonzero(has)
        par = position.reindex(parent[has]).to_numpy()
        xyz = nodes[["x", "y", "z"]].to_numpy(float)
        radius = nodes["radius"].to_numpy(float)
        start, d = xyz[par], xyz[child] - xyz[par]
        length = np.linalg.norm(d, axis=1)
        axis = np.where(length[:, None] > 0, d / np.where(length > 0, length, 1.0)[:, None], [0.0, 0.0, 1.0])
        # a cylinder's id is its rank among the nodes with a parent, in node
        # order; its parent cylinder is the parent node's, if made before it
        cid = np.full(len(nodes), -1, np.int64)
        cid[child] = np.arange(len(child))
        parent_cyl = np.where(par < child, cid[par], -1)
        rank = {s: k for k, s in enumerate(SOURCES)}
        src_rank = nodes["source"].map(rank).to_numpy()
        source = np.array(SOURCES, dtype=object)[np.maximum(src_rank[child], src_rank[par])]
        return pd.DataFrame({
            "tree_id": self.tree_id, "cylinder_id": np.arange(len(child)), "parent_cylinder": parent_cyl,
            "branch_id": nodes["branch_id"].to_numpy(int)[child], "order": nodes["order"].to_numpy(int)[child],
            "start_x": start[:, 0], "start_y": start[:, 1], "start_z": start[:, 2],
            "axis_x": axis[:, 0], "axis_y": axis[:, 1], "axis_z": axis[:, 2], "length": length,
            "radius": 0.5 * (radius[par] + radius[child]),
            "radius_start": radius[par], "radius_end": radius[child], "source": source,
        })

    def volume(self) -> float:
        """Total volume (m³) of the skeleton's frusta."""
        c = self.cylinders()
        if not len(c):
            return 0.0
        r0, r1, h = c["radius_start"].to_numpy(), c["radius_end"].to_numpy(), c["length"].to_numpy()
        return float(np.sum(np.pi * h * (r0 * r0 + r0 * r1 + r1 * r1) / 3.0))


def _source(row: Any) -> str:
    if not bool(row["closed"]):
        return "inferred"
    return "gap_filled" if bool(row["gap_filled"]) else "measured"


def _diameter(sec: pd.DataFrame) -> FloatArray:
    """The diameter a node's radius is half of: the area-equivalent one where
    the sections have it (a frustum then holds the measured cross-section's
    area, so volumes come out right on lobed or elliptic stems, where the
    girth reads more), else the tape's girth diameter."""
    col = "area_diameter" if "area_diameter" in sec.columns else "girth_diameter"
    return sec[col].to_numpy(dtype=float)


def _too_wide(r: FloatArray) -> npt.NDArray[np.bool_]:
    """Which radii (NaN: none), in order up the stem, exceed
    :data:`MAX_WIDENING` times the median of the last three kept below them."""
    out = np.zeros(len(r), bool)
    kept: list[float] = []
    for i, v in enumerate(r):
        if not np.isfinite(v):
            continue
        if kept and v > MAX_WIDENING * float(np.median(kept[-3:])):
            out[i] = True
        else:
            kept.append(float(v))
    return out


def _fill_radii(s: FloatArray, r: FloatArray) -> FloatArray:
    """Missing radii (NaN) interpolated along the axis from the measured ones
    (held flat beyond them); all NaN if none was measured."""
    known = np.isfinite(r)
    if not known.any():
        return r
    return np.interp(s, s[known], r[known])



def build_skeleton(tree: Any, sections: pd.DataFrame, branches: pd.DataFrame | None = None, *,
                   step: float = 0.5) -> Skeleton:
    """One tree's skeleton from its measured sections (``PlotResult``'s tables).

    The stem runs from its base on the ground (the ``x, y, z`` of the tree's
    row) through the centre of every stem section, in arc length order, to
    an inferred tip at the tree's height (over its highest point, if the row
    has its ``x_top``, ``y_top``; else on along the direction of the stem's
    upper half, its last 3 m at least). A node's radius is half the
    section's area-equivalent diameter (so that a frustum holds the measured
    cross-section's area and volumes come out right on lobed or elliptic
    stems, where the girth reads more; the girth diameter if the table has
    no ``area_diameter``): ``"measured"`` on a closed slice, ``"gap_filled"`` where
    gaps were filled first; a slice the tape could not close, a stretch with
    no slice (more than 1.5 ``step`` between two: nodes are added every
    ``step``, linearly, and counted in ``info[0]["bridged"]``), the base and
    the tip are ``"inferred"``, and so is a section more than
    :data:`MAX_WIDENING` times as wide as the median of the last three
    kept below it (counted in ``info[0]["too_wide"]``): a stem tapers, and
    such a section is a crown clump or a neighbour's wood the tape closed
    round. Each traced branch (``branches``, with its
    ``kind == "branch"`` sections) hangs from the stem node nearest below
    where it leaves, starts on the stem axis and ends in an inferred tip at
    its length.

    Args:
        tree: The tree's row of ``PlotResult.trees`` (``tree_id``, ``x``,
            ``y``, ``z``, ``height``; ``x_top``, ``y_top`` if known).
        sections: ``PlotResult.sections`` (any trees; this tree's are used).
        branches: ``PlotResult.branches`` (optional).
        step: The slice spacing (m) the run used.

    Returns:
        The :class:`Skeleton`; its ``info`` holds per branch (0: the stem)
        ``length``, ``base_diameter``, ``included_angle`` and ``bridged``.
    """
    tid = int(tree["tree_id"])
    sec = sections[(sections["tree_id"] == tid) & (sections["kind"] == "stem")].sort_values("s")
    sec = sec.drop_duplicates("s")
    rows: list[dict[str, Any]] = []

    def node(parent: int, branch: int, order: int, p: FloatArray, radius: float, s_: float, source: str,
             section: int) -> int:
        rows.append({"node_id": len(rows), "parent": parent, "branch_id": branch, "order": order, "x": float(p[0]),
                     "y": float(p[1]), "z": float(p[2]), "radius": radius, "s": float(s_), "source": source,
                     "section_id": section})
        return len(rows) - 1

    base = np.array([tree["x"], tree["y"], tree["z"]], dtype=float)
    info: dict[int, dict[str, Any]] = {}
    if not np.isfinite(base).all() or not len(sec):
        return Skeleton(tid, pd.DataFrame(rows, columns=NODE_COLUMNS), info)
    pts = sec[["x", "y", "z"]].to_numpy(dtype=float)
    ss = sec["s"].to_numpy(dtype=float)
    rr = np.where(sec["closed"].to_numpy(bool), 0.5 * _diameter(sec), np.nan)
    src = [_source(r) for _, r in sec.iterrows()]
    # a section far wider than the stem below it is no measure of the stem
    wide = _too_wide(rr)
    rr[wide] = np.nan
    src = ["inferred" if w else so for w, so in zip(wide, src)]
    ids = sec["section_id"].to_numpy(int)
    # bridge the gaps: inferred nodes every step between sections too far apart
    P, S, R, SRC, IDS = [base], [0.0], [np.nan], ["inferred"], [-1]

    def push(p_: FloatArray, s_: float, r_: float, so: str, i_: int) -> None:
        P.append(p_)
        S.append(float(s_))
        R.append(r_)
        SRC.append(so)
        IDS.append(i_)

    bridged = 0
    for k in range(len(ss)):
        if k > 0 and ss[k] - S[-1] > 1.5 * step:
            p0, s0 = np.asarray(P[-1]), S[-1]
            for sj in np.arange(s0 + step, ss[k] - 0.25 * step, step):
                f = (sj - s0) / (ss[k] - s0)
                push((1 - f) * p0 + f * pts[k], sj, np.nan, "inferred", -1)
                bridged += 1
        push(pts[k], ss[k], rr[k], src[k], int(ids[k]))
    R_arr = _fill_radii(np.array(S), np.array(R, dtype=float))
    parent = -1
    stem_ids = []
    for p_, s_, r_, so, i_ in zip(P, S, R_arr, SRC, IDS):
        parent = node(parent, 0, 0, np.asarray(p_), float(r_), s_, so, i_)
        stem_ids.append(parent)
    # an inferred tip at the tree's height: over its highest point where
    # the row says where that is, else on along the stem's upper half (at
    # least its last 3 m). The last two centres alone, pulled about by
    # branches in the crown, sent tips off metres sideways (on the real
    # LPine1_demo, 44 degrees from the vertical where the upper half leans
    # 7), and so does any direction run on for 20 m from a stem measured to 3
    top = float(tree["height"])
    last = np.asarray(P[-1])
    top_xy = np.array([tree.get("x_top", np.nan), tree.get("y_top", np.nan)], dtype=float)
    if np.isfinite(top_xy).all():
        d = np.r_[top_xy, base[2] + top] - last
    else:
        S_arr = np.array(S)
        d = principal_direction(np.asarray(P)[S_arr >= min(S_arr[-1] / 2, S_arr[-1] - 3.0)])
        d = d if d[2] >= 0 else -d
    if np.isfinite(top) and d[2] > 0 and base[2] + top > last[2] + 0.05:
        tip = last + d * ((base[2] + top - last[2]) / d[2])
        node(parent, 0, 0, tip, 0.0, S[-1] + float(np.linalg.norm(tip - last)), "inferred", -1)
    info[0] = {"length": float(S[-1]), "bridged": bridged, "too_wide": int(wide.sum()),
               "base_diameter": float(2 * R_arr[0]) if np.isfinite(R_arr[0]) else np.nan, "included_angle": np.nan}

    if branches is not None and len(branches):
        stem_nodes = pd.DataFrame(rows)
        for _, b in branches[branches["tree_id"] == tid].iterrows():
            bid = int(b["branch_id"])
            bs = sections[(sections["tree_id"] == tid) & (sections["branch_id"] == bid)].sort_values("s")
            if not len(bs):
                continue
            origin = np.array([b["x"], b["y"], b["z"]], dtype=float)
            below = stem_nodes[(stem_nodes["branch_id"] == 0) & (stem_nodes["z"] <= origin[2])]
            attach = int(below["node_id"].iloc[-1]) if len(below) else 0
            br = np.where(bs["closed"].to_numpy(bool), 0.5 * _diameter(bs), np.nan)
            bss = bs["s"].to_numpy(dtype=float)
            br = _fill_radii(bss, br)
            r0 = float(br[0]) if np.isfinite(br[0]) else 0.01
            parent = node(attach, bid, 1, origin, r0, 0.0, "inferred", -1)
            for (_, row), r_, s_ in zip(bs.iterrows(), br, bss):
                parent = node(parent, bid, 1, np.array([row["x"], row["y"], row["z"]], dtype=float),
                              float(r_) if np.isfinite(r_) else r0, s_, _source(row), int(row["section_id"]))
            d = np.array([b["dx"], b["dy"], b["dz"]], dtype=float)
            end = np.array([rows[-1]["x"], rows[-1]["y"], rows[-1]["z"]])
            extra = float(b["length"]) - float(bss[-1])
            if extra > 0.01:
                node(parent, bid, 1, end + extra * d / np.linalg.norm(d), 0.0, float(b["length"]), "inferred", -1)
            info[bid] = {"length": float(b["length"]), "base_diameter": float(b["base_diameter"]),
                         "included_angle": float(b["included_angle"]), "bridged": 0}
    return Skeleton(tid, pd.DataFrame(rows, columns=NODE_COLUMNS), info)
