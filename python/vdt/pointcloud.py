"""The point-cloud type every stage takes: coordinates in metres and named
per-point attributes, read from and written to LAS/LAZ through laspy.

Coordinates are float64 in the file's (or the simulator's) frame; LAS stores
them as integers at 0.1 mm resolution around an offset, which round-trips
any scan to well under its noise.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .export import atomic_path

__all__ = ["PointCloud"]

#: LAS fields that live in the point record itself; others become extra dimensions.
_STANDARD = {"intensity": "intensity", "classification": "classification", "return_number": "return_number",
             "number_of_returns": "number_of_returns"}
_SCALE = 1e-4


@dataclass
class PointCloud:
    """Points ``xyz`` (float64, shape ``(n, 3)``, metres) and per-point attributes.

    Attributes:
        xyz: Coordinates in metres.
        attributes: Named arrays of length ``n`` (e.g. ``classification``,
            ``intensity``, ``tree_id``, ``scan_id``, ``range``).
        meta: Free-form provenance (source file, simulator settings, ...).

    Example:
        >>> import numpy as np
        >>> pc = PointCloud(np.zeros((3, 3)), {"classification": np.array([2, 5, 64], np.uint8)})
        >>> len(pc), pc["classification"].tolist()
        (3, [2, 5, 64])
    """

    xyz: npt.NDArray[np.float64]
    attributes: dict[str, npt.NDArray[Any]] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.xyz = np.ascontiguousarray(self.xyz, dtype=np.float64)
        if self.xyz.ndim != 2 or self.xyz.shape[1] != 3:
            raise ValueError(f"xyz must have shape (n, 3) in metres, got {self.xyz.shape}")
        for name, a in self.attributes.items():
            if len(a) != len(self.xyz):
                raise ValueError(f"attribute {name!r} has {len(a)} values for {len(self.xyz)} points")

    def __len__(self) -> int:
        return len(self.xyz)

    def __getitem__(self, key: str) -> npt.NDArray[Any]:
        return self.attributes[key]

    def subset(self, mask: npt.ArrayLike) -> PointCloud:
        """The points selected by a boolean mask or index array."""
        m = np.asarray(mask)
        return PointCloud(self.xyz[m], {k: v[m] for k, v in self.attributes.items()}, dict(self.meta))

    @staticmethod
    def concat(clouds: list[PointCloud]) -> PointCloud:
        """Joins clouds that have the same attributes."""
        if not clouds:
            raise ValueError("nothing to concatenate")
        keys = clouds[0].attributes.keys()
        return PointCloud(
            np.concatenate([c.xyz for c in clouds]),
            {k: np.concatenate([c.attributes[k] for c in clouds]) for k in keys},
            dict(clouds[0].meta),
        )

    # -- LAS / LAZ ---------------------------------------------------------
    def write(self, path: str | os.PathLike[str]) -> Path:
        """Writes LAS 1.4 (point format 6) or, for a ``.laz`` name, LAZ.

        ``classification`` and ``intensity`` go to their LAS fields, every
        other attribute to an extra dimension of its own type. The file is
        written to a temporary name and renamed, so it is whole or absent.
        """
        import laspy

        path = Path(path)
        if path.suffix.lower() not in (".las", ".laz"):
            raise ValueError(f"{path}: the name must end in .las or .laz")
        header = laspy.LasHeader(point_format=6, version="1.4")
        lo = np.floor(self.xyz.min(axis=0)) if len(self) else np.zeros(3)
        header.offsets = lo
        header.scales = np.array([_SCALE] * 3)
        extra = {k: v for k, v in self.attributes.items() if k not in _STANDARD}
        for name, values in extra.items():
            header.add_extra_dim(laspy.ExtraBytesParams(name=name, type=_las_type(values)))
        las = laspy.LasData(header)
        las.x, las.y, las.z = self.xyz[:, 0], self.xyz[:, 1], self.xyz[:, 2]
        for name, field_name in _STANDARD.items():
            if name in self.attributes:
                setattr(las, field_name, self.attributes[name])
        for name, values in extra.items():
            setattr(las, name, values.astype(np.uint8) if values.dtype == np.bool_ else values)
        with atomic_path(path) as tmp:
            las.write(tmp)
        return path

    @classmethod
    def read_las(cls, path: str | os.PathLike[str]) -> PointCloud:
        """Reads a LAS or LAZ file (see :func:`vdt.read`, which reads every supported format)."""
        from .reading import read

        path = Path(path)
        if path.suffix.lower() not in (".las", ".laz"):
            raise ValueError(f"{path}: read_las reads .las or .laz files; use vdt.read for other formats")
        return read(path)


def _las_type(values: npt.NDArray[Any]) -> type:
    dt = np.asarray(values).dtype
    if dt == np.bool_:
        return np.uint8
    return dt.type


def voxelise(xyz: npt.NDArray[np.float64], size: float) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Thins points to cubic voxels of ``size`` metres: the centroid of each
    occupied voxel ``(m, 3)`` (in the order of the voxels' grid indices) and
    each point's voxel index ``(n,)``."""
    cell = np.floor((xyz - xyz.min(axis=0)) / size).astype(np.int64)
    # one integer key per cell; sorted unique keeps the result deterministic
    dims = cell.max(axis=0) + 1
    key = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
    _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    centroid = np.stack([np.bincount(inverse, xyz[:, j], len(counts)) for j in range(3)], axis=1) / counts[:, None]
    return centroid, inverse


def points_and_heights(xyz: npt.ArrayLike, height: npt.ArrayLike) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """``xyz (n, 3)`` and ``height (n,)`` (m) as float arrays, checked: the
    shapes match, there are points, all finite; else a ``ValueError`` saying so."""
    p = np.asarray(xyz, dtype=float)
    h = np.asarray(height, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"xyz must have shape (n, 3), got {p.shape}")
    if h.ndim != 1:
        raise ValueError(f"height must have shape (n,), got {h.shape}")
    if len(h) != len(p):
        raise ValueError(f"xyz has {len(p)} points but height has {len(h)} values")
    if len(p) == 0:
        raise ValueError("no points given")
    if not (np.isfinite(p).all() and np.isfinite(h).all()):
        raise ValueError("xyz and height must be finite (no NaN or inf)")
    return p, h


def principal_direction(points: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Unit direction ``(3,)`` of largest spread of ``points`` ``(n, 3)``
    (m), of arbitrary sign (callers turn it outwards or upwards); vertical
    for fewer than two points."""
    q = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(q) < 2:
        return np.array([0.0, 0.0, 1.0])
    _, _, vt = np.linalg.svd(q - q.mean(axis=0), full_matrices=False)
    return vt[0]


def cell_share(inverse: npt.NDArray[np.int64], mask: npt.ArrayLike, n_cells: int) -> npt.NDArray[np.float64]:
    """Per cell of :func:`voxelise` (``inverse`` maps points to cells), the
    share of its points where ``mask`` is true."""
    return np.bincount(inverse, np.asarray(mask, dtype=float), n_cells) / np.bincount(inverse, minlength=n_cells)


def positive_lengths(*, allow_none: bool = False, **values: Any) -> None:
    """Raise a ``ValueError`` naming the first of ``values`` (by keyword)
    that is not a positive, finite number of metres (None passes where
    ``allow_none``): every stage checks its lengths the same way and says
    so in the same words.

    Example:
        >>> positive_lengths(step=0.5, thickness=0.0)
        Traceback (most recent call last):
        ...
        ValueError: thickness must be a positive length in metres, got 0.0
    """
    for name, v in values.items():
        if v is None and allow_none:
            continue
        number = isinstance(v, (int, float, np.integer, np.floating, np.ndarray)) and not isinstance(v, bool) and np.ndim(v) == 0
        if not (number and np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a positive length in metres{' or None' if allow_none else ''}, got {v!r}")


def length_or_zero(name: str, value: Any, zero: str, kind: str = "length") -> None:
    """Raise a ``ValueError`` naming ``name`` if ``value`` is not a finite
    number of metres >= 0, saying what 0 means (``zero``): the lengths
    where 0 turns something off, checked alike.

    Example:
        >>> length_or_zero("float_gap", -1.0, "no longer jumps")
        Traceback (most recent call last):
        ...
        ValueError: float_gap must be a length in metres >= 0 (0: no longer jumps), got -1.0
    """
    number = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if not (number and np.isfinite(value) and value >= 0):
        raise ValueError(f"{name} must be a {kind} in metres >= 0 (0: {zero}), got {value!r}")


def lengths_at_most(**limits: tuple[float | None, float]) -> None:
    """Raise a ``ValueError`` naming the first of ``limits`` (by keyword,
    each ``(value, largest)`` in metres, None passing) whose value is more
    than its largest: a length given in centimetres (a slice 5 thick, not
    0.05) is a positive number too, and would be measured with, silently.

    Example:
        >>> lengths_at_most(thickness=(5.0, 1.0))
        Traceback (most recent call last):
        ...
        ValueError: thickness = 5 m is more than it can be (at most 1 m): lengths are in metres (5 cm is 0.05)
    """
    for name, (v, largest) in limits.items():
        if v is not None and v > largest:
            raise ValueError(f"{name} = {v:g} m is more than it can be (at most {largest:g} m): "
                             f"lengths are in metres ({v:g} cm is {v / 100:g})")


def check_threads(threads: Any, name: str = "threads") -> int:
    """``threads`` as the core takes it (0 for None: all cores), or a
    ``ValueError`` naming it (``name``) if it is not None or a whole number
    of at least 1: every entry point that runs in parallel checks it the
    same way.

    Example:
        >>> check_threads(None), check_threads(2)
        (0, 2)
        >>> check_threads(0, "jobs")
        Traceback (most recent call last):
        ...
        ValueError: jobs must be a whole number of threads >= 1, or None (all cores), got 0
    """
    if threads is None:
        return 0
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise ValueError(f"{name} must be a whole number of threads >= 1, or None (all cores), got {threads!r}")
    return int(threads)


#: Largest seed taken: the core draws from a 64-bit seed, and the stages
#: derive their own seeds from it by small offsets.
MAX_SEED = 2**63 - 1


def check_seed(seed: Any) -> int:
    """``seed`` as an ``int``, or a ``ValueError`` if it is not a whole
    number from 0 to :data:`MAX_SEED`: every entry point checks its seed
    the same way, before any work, so that a bad one is not taken for a
    failure of each tree or slice it reaches.

    Example:
        >>> check_seed(7)
        7
        >>> check_seed(-1)
        Traceback (most recent call last):
        ...
        ValueError: seed must be a whole number from 0 to 2**63 - 1 (the same seed, the same result), got -1
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed <= MAX_SEED:
        raise ValueError(f"seed must be a whole number from 0 to 2**63 - 1 (the same seed, the same result), got {seed!r}")
    return int(seed)


def unit_ray(start: npt.ArrayLike, direction: npt.ArrayLike) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """``start`` ``(3,)`` and ``direction`` made unit, checked finite and
    non-zero (else a ``ValueError`` saying so)."""
    c = np.asarray(start, dtype=float).reshape(3)
    t = np.asarray(direction, dtype=float).reshape(3)
    norm = float(np.linalg.norm(t))
    if not (np.isfinite(c).all() and np.isfinite(t).all() and norm > 0):
        raise ValueError("start and direction must be finite and direction non-zero")
    return c, t / norm


def as_kdtree(points: Any) -> Any:
    """A :class:`scipy.spatial.cKDTree` of ``points`` ``(n, 3)`` (m), or
    ``points`` itself if it is one already (a plot's tree is built once)."""
    from scipy.spatial import cKDTree

    return points if isinstance(points, cKDTree) else cKDTree(np.asarray(points, dtype=float).reshape(-1, 3))
