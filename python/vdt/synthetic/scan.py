"""Terrestrial laser scanning of a synthetic scene, with ground truth.

The scene's triangle mesh is ray-cast by the Rust core (parry3d's BVH) from
every scan position; each return keeps the triangle it came from, hence its
class (ground, stem, branch, leaf, understory), tree and part. Then the
errors of a real survey are added: per-scan registration error (a small
rigid shift and yaw), on top of the instrument's range and angular noise,
beam footprint and optional mixed pixels applied in the core.
All lengths are metres, angles radians.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .. import _core
from ..pointcloud import PointCloud, check_seed, check_threads

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

    from .scene import Scene

__all__ = ["ScanResult", "Truth", "scan", "default_positions", "REFLECTANCE"]

#: Reflectance per class at the scanner's wavelength, for the intensity model.
REFLECTANCE = {2: 0.25, 3: 0.35, 5: 0.45, 64: 0.55, 65: 0.55}


@dataclass(frozen=True)
class Truth:
    """What the scanned scene really is.

    Attributes:
        trees: One row per tree (``tree_id``, ``x``, ``y``, ``dbh``, ``height``, ...).
        sections: One row per true cross-section (stem every 0.5 m, branch bases).
    """

    trees: pd.DataFrame
    sections: pd.DataFrame


@dataclass
class ScanResult:
    """A simulated survey.

    Attributes:
        points: Every return, with attributes ``classification`` (2 ground,
            3 understory, 5 leaf, 64 stem, 65 branch), ``tree_id`` (-1 off
            trees), ``part_id`` (0 stem, k branch k, -1 other), ``scan_id``,
            ``range`` (m), ``intensity`` and ``mixed`` (a mixed pixel).
        truth: The scene's ground truth.
        positions: Scanner positions, shape ``(s, 3)`` (m).
        settings: The scan settings used.
    """

    points: PointCloud
    truth: Truth
    positions: npt.NDArray[np.float64]
    settings: dict[str, Any] = field(default_factory=dict)

    def write(self, path: str | os.PathLike[str]) -> dict[str, Path]:
        """Writes the points as LAS/LAZ and the truth as ``<stem>_trees.csv``
        and ``<stem>_sections.csv`` beside it, each file whole or not at all."""
        from ..export import write_csv

        path = Path(path)
        out = {"points": self.points.write(path)}
        out["trees"] = write_csv(self.truth.trees, path.with_name(f"{path.stem}_trees.csv"))
        out["sections"] = write_csv(self.truth.sections, path.with_name(f"{path.stem}_sections.csv"))
        return out


def default_positions(bounds: Sequence[float], height_at, *, outside: float = 2.0, height: float = 1.5) -> npt.NDArray[np.float64]:
    """Five scan positions as in the paper: one beyond each corner of the
    plot's tree extent (``outside`` metres out) and one at its centre, each
    ``height`` metres above the terrain.

    Args:
        bounds: ``(xmin, ymin, xmax, ymax)`` of the trees (m).
        height_at: Terrain height ``z(x, y)`` (vectorised).
    """
    x0, y0, x1, y1 = bounds
    xy = np.array([
        [x0 - outside, y0 - outside],
        [x1 + outside, y0 - outside],
        [x1 + outside, y1 + outside],
        [x0 - outside, y1 + outside],
        [(x0 + x1) / 2 + 0.5, (y0 + y1) / 2 + 0.5],  # off the row axis, between trees
    ])
    z = np.asarray(height_at(xy[:, 0], xy[:, 1]), dtype=float) + height
    return np.c_[xy, z]


def scan(
    scene: Scene,
    positions: npt.ArrayLike | None = None,
    *,
    resolution: float = 2e-3,
    elevation_range: tuple[float, float] = (-np.pi / 4, np.pi / 2),
    max_range: float = 60.0,
    range_sigma: float = 0.004,
    angle_sigma: float = 60e-6,
    beam_exit_diameter: float = 0.0045,
    beam_divergence: float = 1e-4,
    mixed_pixels: bool = False,
    registration_sigma: float = 0.003,
    registration_yaw_sigma: float = 2e-4,
    scanner_height: float = 1.5,
    seed: int = 0,
    threads: int | None = None,
) -> ScanResult:
    """Scans ``scene`` from ``positions`` like a terrestrial laser scanner.

    Args:
        scene: The scene (:func:`vdt.synthetic.plot`).
        positions: Scanner positions ``(s, 3)`` in metres, or ``(s, 2)`` to
            stand ``scanner_height`` above the terrain. Default: the paper's
            five, around and inside the plot (:func:`default_positions`).
        resolution: Angular step between pulses (rad); the default 2 mrad is 1 cm at 5 m.
        elevation_range: Lowest and highest elevation scanned (rad).
        max_range: Farthest return (m).
        range_sigma: Range noise (m); the paper's Leica C10: 4 mm.
        angle_sigma: Angular noise per axis (rad).
        beam_exit_diameter: Beam diameter at the scanner (m).
        beam_divergence: Full-angle divergence (rad): the footprint grows
            by this much per metre of range.
        mixed_pixels: Average the ranges of two surfaces that share a footprint.
        registration_sigma: Per-scan registration error, standard deviation
            of the shift along each axis (m); the paper reports 4 to 9 mm.
        registration_yaw_sigma: Per-scan registration error in yaw (rad).
        scanner_height: Height above the terrain for 2D positions (m).
        seed: Seed of all noise; the same seed gives the same scan.
        threads: Threads for the ray casting (default: all cores).
    """
    mesh = scene.mesh()
    if positions is None:
        pos = default_positions(scene.tree_bounds(), scene.ground.height, height=scanner_height)
    else:
        pos = np.asarray(positions, dtype=float)
        if pos.ndim != 2 or pos.shape[1] not in (2, 3):
            raise ValueError(f"positions must have shape (s, 2) or (s, 3) in metres, got {pos.shape}")
        if pos.shape[1] == 2:
            pos = np.c_[pos, scene.ground.height(pos[:, 0], pos[:, 1]) + scanner_height]
    # One object per (class, tree, part): a beam straddling two is a mixed pixel.
    _, object_id = np.unique(np.c_[mesh.label, mesh.tree_id, mesh.part_id], axis=0, return_inverse=True)
    raw = _core.scan(
        np.ascontiguousarray(mesh.vertices, dtype=np.float64),
        np.ascontiguousarray(mesh.triangles, dtype=np.uint32),
        np.ascontiguousarray(pos),
        object=np.ascontiguousarray(object_id.ravel(), dtype=np.uint32),
        step=resolution,
        elevation_min=elevation_range[0],
        elevation_max=elevation_range[1],
        max_range=max_range,
        range_sigma=range_sigma,
        angle_sigma=angle_sigma,
        beam_exit_diameter=beam_exit_diameter,
        beam_divergence=beam_divergence,
        mixed_pixels=mixed_pixels,
        seed=check_seed(seed),
        threads=check_threads(threads),
    )
    rng = np.random.default_rng([seed, 0x5CA7])
    clouds = []
    for k, (r, origin) in enumerate(zip(raw, pos)):
        tri = r["triangle"]
        xyz = r["points"]
        if registration_sigma > 0 or registration_yaw_sigma > 0:
            # A registration error moves a whole scan rigidly about its scanner.
            shift = rng.normal(0.0, registration_sigma, 3)
            yaw = rng.normal(0.0, registration_yaw_sigma)
            c, s = np.cos(yaw), np.sin(yaw)
            d = xyz[:, :2] - origin[:2]
            xyz = np.c_[origin[0] + c * d[:, 0] - s * d[:, 1], origin[1] + s * d[:, 0] + c * d[:, 1], xyz[:, 2]]
            xyz = xyz + shift
        label = mesh.label[tri]
        refl = np.vectorize(REFLECTANCE.get, otypes=[float])(label) if len(label) else np.zeros(0)
        falloff = np.minimum(1.0, (10.0 / np.maximum(r["range"], 0.1)) ** 2)
        intensity = np.clip(65535 * refl * r["cos_incidence"] * falloff, 0, 65535).astype(np.uint16)
        clouds.append(PointCloud(xyz, {
            "classification": label.astype(np.uint8),
            "intensity": intensity,
            "tree_id": mesh.tree_id[tri].astype(np.int32),
            "part_id": mesh.part_id[tri].astype(np.int32),
            "scan_id": np.full(len(tri), k, dtype=np.uint16),
            "range": r["range"].astype(np.float32),
            "mixed": r["mixed"],
        }))
    settings = dict(resolution=resolution, elevation_range=elevation_range, max_range=max_range,
                    range_sigma=range_sigma, angle_sigma=angle_sigma, beam_exit_diameter=beam_exit_diameter,
                    beam_divergence=beam_divergence, mixed_pixels=mixed_pixels,
                    registration_sigma=registration_sigma, registration_yaw_sigma=registration_yaw_sigma,
                    seed=seed)
    points = PointCloud.concat(clouds)
    points.meta = {"simulated": True, "scan_positions": pos.tolist(), **settings}
    return ScanResult(points, Truth(scene.truth_trees(), scene.truth_sections()), pos, settings)
