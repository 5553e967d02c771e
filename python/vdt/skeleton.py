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

__all__ = ["SOURCES", "NODE_COLUMNS", "Skeleton"]

#: Where a node's radius came from.
SOURCES = ("measured", "gap_filled", "inferred")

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
            ``x, y, z`` (axis point, m), ``radius`` (m; girth diameter / 2
            where measured), ``s`` (arc length from the start of its branch,
            m), ``source`` (one of :data:`SOURCES`), ``section_id`` (the
            measured section, or -1).
        info: Per-branch facts (``branch_id`` to a dict: ``length`` (m),
            ``base_diameter`` (m), ``included_angle`` (degrees between the
            stem and the branch's base direction), ``bridged`` (gaps
            crossed without a measurement)).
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
        n = self.nodes.set_index("node_id")
        rows = []
        cyl_of_node: dict[int, int] = {}
        rank = {s: k for k, s in enumerate(SOURCES)}
        for node_id, row in n.iterrows():
            p = int(row["parent"])
            if p < 0:
                continue
            a = n.loc[p]
            start = np.array([a["x"], a["y"], a["z"]], dtype=float)
            end = np.array([row["x"], row["y"], row["z"]], dtype=float)
            d = end - start
            length = float(np.linalg.norm(d))
            axis = d / length if length > 0 else np.array([0.0, 0.0, 1.0])
            cid = len(rows)
            cyl_of_node[int(node_id)] = cid
            src = max(row["source"], a["source"], key=lambda s: rank[s])
            rows.append({
                "tree_id": self.tree_id, "cylinder_id": cid, "parent_cylinder": cyl_of_node.get(p, -1),
                "branch_id": int(row["branch_id"]), "order": int(row["order"]),
                "start_x": start[0], "start_y": start[1], "start_z": start[2],
                "axis_x": axis[0], "axis_y": axis[1], "axis_z": axis[2], "length": length,
                "radius": 0.5 * (float(a["radius"]) + float(row["radius"])),
                "radius_start": float(a["radius"]), "radius_end": float(row["radius"]), "source": src,
            })
        return pd.DataFrame(rows)

    def volume(self) -> float:
        """Total volume (m³) of the skeleton's frusta."""
        c = self.cylinders()
        if not len(c):
            return 0.0
        r0, r1, h = c["radius_start"].to_numpy(), c["radius_end"].to_numpy(), c["length"].to_numpy()
        return float(np.sum(np.pi * h * (r0 * r0 + r0 * r1 + r1 * r1) / 3.0))


def _empty_nodes() -> pd.DataFrame:
    return pd.DataFrame({c: pd.Series(dtype=t) for c, t in zip(
        NODE_COLUMNS, ["int64", "int64", "int64", "int64", "float64", "float64", "float64", "float64", "float64",
                       "object", "int64"])})
