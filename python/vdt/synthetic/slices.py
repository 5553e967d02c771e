"""Cross-section slices of a simulated scan, cut where the truth says the
sections are: for testing and benchmarking measurement methods apart from
tree detection and stem finding.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ..pointcloud import PointCloud
from .trees import BRANCH, STEM

__all__ = ["TruthSlice", "truth_slices"]


@dataclass(frozen=True)
class TruthSlice:
    """The points of one true cross-section and its truth.

    Attributes:
        xy: Points projected onto the section's plane, ``(n, 2)``, in metres,
            in a frame centred on the true axis point.
        xyz: The same points in 3D (for cylinder fits), ``(n, 3)``.
        truth: The section's row of :meth:`Scene.truth_sections` (``kind``,
            ``tree_id``, ``part_id``, ``s``, ``area``, ``girth_diameter``, ...).
    """

    xy: npt.NDArray[np.float64]
    xyz: npt.NDArray[np.float64]
    truth: dict[str, Any]


def truth_slices(points: PointCloud, sections: Any, *, thickness: float = 0.05, kinds: tuple[str, ...] = ("dbh", "stem", "branch_base"),
                 min_points: int = 3) -> list[TruthSlice]:
    """Cuts the wood points of each true section: a slab ``thickness`` metres
    thick perpendicular to the true axis, on the tree and part the section
    belongs to (labels from the simulator), projected onto its plane.

    Args:
        points: A simulated scan's points (with ``tree_id``, ``part_id``, ``classification``).
        sections: The truth table (:attr:`ScanResult.truth.sections`).
        thickness: Slab thickness along the axis (m).
        kinds: Which sections (``"dbh"``, ``"stem"``, ``"branch_base"``).
        min_points: Sections with fewer points are left out.
    """
    cls, tree, part = points["classification"], points["tree_id"], points["part_id"]
    order = np.lexsort((part, tree))
    key = np.c_[tree[order], part[order]]
    # Group points by (tree, part) once: each section then looks at its own part only.
    breaks = np.flatnonzero(np.any(np.diff(key, axis=0) != 0, axis=1)) + 1
    starts = np.r_[0, breaks]
    ends = np.r_[breaks, len(order)]
    groups = {(int(key[a, 0]), int(key[a, 1])): order[a:b] for a, b in zip(starts, ends)} if len(order) else {}
    out = []
    for row in sections.to_dict("records"):
        if row["kind"] not in kinds:
            continue
        idx = groups.get((int(row["tree_id"]), int(row["part_id"])))
        if idx is None:
            continue
        label = BRANCH if row["kind"] == "branch_base" else STEM
        idx = idx[cls[idx] == label]
        c = np.array([row["x"], row["y"], row["z"]])
        t = np.array([row["tx"], row["ty"], row["tz"]])
        d = points.xyz[idx] - c
        along = d @ t
        # Near the section only: a curved branch can come back through the plane far away.
        near = (np.abs(along) <= thickness / 2) & (np.linalg.norm(d, axis=1) < 2.0 * row["girth_diameter"] + 0.05)
        d = d[near]
        if len(d) < min_points:
            continue
        u = np.cross(t, [0.0, 0.0, 1.0] if abs(t[2]) < 0.9 else [1.0, 0.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(t, u)
        out.append(TruthSlice(np.c_[d @ u, d @ v], points.xyz[idx][near], row))
    return out
