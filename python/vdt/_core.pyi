"""Type stubs of the compiled extension ``vdt._core`` (see ``src/`` in the repository).

Use the documented wrappers in :mod:`vdt` rather than these functions directly.
"""

from typing import Any

import numpy as np
import numpy.typing as npt

__version__: str
MAX_EXTENT_M: float

def measure_slices(
    points: npt.NDArray[np.float64],
    offsets: npt.NDArray[np.int64],
    *,
    method: str = "walk",
    detector_radius: float | npt.NDArray[np.float64] | None = None,
    point_radius: float = 0.0005,
    cell: float | npt.NDArray[np.float64] | None = None,
    margin: float | npt.NDArray[np.float64] | None = None,
    seed: int = 0,
    tol: float = 1e-4,
    window: int = 1000,
    max_bounces: int = 200_000,
    max_cells: int = 67_108_864,
    closed_min_fraction: float = 0.5,
    keep_footprint: bool = True,
    threads: int = 0,
) -> list[dict[str, Any] | Exception]:
    """Measure the slices ``points[offsets[k]:offsets[k+1]]`` (metres).

    ``points`` must be C-contiguous float64 of shape (n, 2) and ``offsets``
    int64 of shape (n_slices + 1,), else ``TypeError``. ``detector_radius``,
    ``cell`` and ``margin`` may be one value per slice (NaN = derive). Returns,
    per slice in input order, a dict of raw results or the exception that
    slice raised.
    """

def components(
    points: npt.NDArray[np.float64], *, eps: float | None = None, min_samples: int = 5
) -> tuple[npt.NDArray[np.int64], float]:
    """DBSCAN labels of C-contiguous float64 ``(n, 2)`` points (m) and the
    ``eps`` used (m; default: three times the median distance to the
    ``min_samples - 1``-th nearest other point, at least 1.5 cm). Labels are
    0, 1, ... by first core point, -1 for noise."""

def fit_circle_geometric(
    points: npt.NDArray[np.float64], start: tuple[float, float, float], *, max_evaluations: int = 100
) -> tuple[tuple[float, float, float], int, bool]:
    """Geometric circle fit of C-contiguous float64 ``(n, 2)`` points (m)
    from ``start = (cx, cy, r)``: ``((cx, cy, r), evaluations, converged)``."""

def convex_hull(points: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Convex hull of C-contiguous float64 ``(n, 2)`` points, counter-clockwise, ``(h, 2)``."""

def ellipse_foot(
    u: npt.NDArray[np.float64], v: npt.NDArray[np.float64], a: float, b: float
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Exact closest points of the ellipse ``x²/a² + y²/b² = 1`` (``a >= b > 0``, m)
    to the points ``(u[i], v[i])`` (C-contiguous 1-D float64, one length):
    ``(distance, foot_u, foot_v)``. ``ValueError`` for bad semi-axes."""

def fit_ellipse_geometric(
    points: npt.NDArray[np.float64],
    start: list[float],
    *,
    loss: str = "linear",
    f_scale: float | None = None,
) -> tuple[tuple[float, float, float, float, float], int, bool, float]:
    """Geometric ellipse fit of C-contiguous float64 ``(n, 2)`` points (m) from
    ``start = [cx, cy, a, b, angle]``: ``((cx, cy, a, b, angle), evaluations,
    converged, f_scale)``. ``loss`` as in ``scipy.optimize.least_squares``;
    ``ValueError`` for fewer than 5 points, NaN, a bad start or ``f_scale``."""

def scan(
    vertices: npt.NDArray[np.float64],
    triangles: npt.NDArray[np.uint32],
    origins: npt.NDArray[np.float64],
    *,
    object: npt.NDArray[np.uint32] | None = None,
    step: float = 1e-3,
    elevation_min: float = -0.7853981633974483,
    elevation_max: float = 1.5707963267948966,
    min_range: float = 0.1,
    max_range: float = 100.0,
    range_sigma: float = 0.004,
    angle_sigma: float = 60e-6,
    beam_exit_diameter: float = 0.0045,
    beam_divergence: float = 1e-4,
    mixed_pixels: bool = False,
    seed: int = 0,
    threads: int = 0,
) -> list[dict[str, Any]]:
    """Ray-cast the mesh from each origin (metres, radians); one dict of arrays per scan."""

def eigen_features(
    points: npt.NDArray[np.float64],
    *,
    radius: float,
    k: int,
    threads: int = 0,
) -> dict[str, npt.NDArray[np.float64]]:
    """Covariance eigen-features of every point's ``k`` nearest neighbours nearer than ``radius`` (m; ``inf`` for plain kNN).

    ``points`` must be C-contiguous float64 of shape (n, 3), else ``TypeError``;
    NaN or inf coordinates, ``radius <= 0`` or ``k < 1`` raise ``ValueError``.
    Returns float64 (n,) arrays ``linearity``, ``planarity``, ``scattering``,
    ``verticality`` (|z| of the main direction).
    """

def majority_vote(
    points: npt.NDArray[np.float64],
    labels: npt.NDArray[np.bool_],
    *,
    radius: float,
    k: int,
    rounds: int,
    threads: int = 0,
) -> npt.NDArray[np.bool_]:
    """Each label replaced ``rounds`` times by the majority of its point's ``k`` nearest neighbours within ``radius`` (ties keep it)."""

def fit_surfaces(
    points: npt.NDArray[np.float64],
    offsets: npt.NDArray[np.int64],
    *,
    threads: int = 0,
) -> list[dict[str, Any]]:
    """Local surface fits of the slices ``points[offsets[k]:offsets[k + 1]]`` (m), on ``threads`` threads (0: all cores).

    ``points`` must be C-contiguous float64 of shape (n, 2) and ``offsets``
    int64 rising from 0 to ``n``, else ``TypeError`` / ``ValueError``. One
    dict per slice: ``points`` and ``normals`` (m, 2), ``residuals`` (m,),
    ``sigma`` (the noise, m) and ``window`` (m).
    """

def mean_neighbour_distances(
    points: npt.NDArray[np.float64],
    *,
    k: int,
    threads: int = 0,
) -> npt.NDArray[np.float64]:
    """Each point's mean distance (m) to its ``k`` nearest other points (a repeated point counts at distance 0).

    ``points`` must be C-contiguous float64 of shape (n, 3), else ``TypeError``;
    NaN or inf coordinates or ``k < 1`` raise ``ValueError``. Float64 (n,).
    """

def default_params(
    points: npt.NDArray[np.float64],
    *,
    detector_radius: float | None = None,
    point_radius: float = 0.0005,
    cell: float | None = None,
    margin: float | None = None,
) -> dict[str, float]:
    """The tape settings (metres) used for these points: detector_radius, point_radius, cell, margin, spacing."""

def points_within(
    points: npt.NDArray[np.float64],
    queries: npt.NDArray[np.float64],
    *,
    radius: float,
    threads: int = 0,
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """The rows of ``points`` nearer than ``radius`` (m) to each of ``queries`` (both C-contiguous float64 (n, 3), else ``TypeError``).

    Returns ``(rows, at)``: query ``i``'s rows, ascending, are
    ``rows[at[i]:at[i + 1]]``. NaN or inf coordinates and a radius that is
    not positive and finite raise ``ValueError``.
    """

def tube_cover(
    points: npt.NDArray[np.float64],
    sources: npt.NDArray[np.float64],
    rows: npt.NDArray[np.int64],
    at: npt.NDArray[np.int64],
    lines: npt.NDArray[np.float64],
    line_source: npt.NDArray[np.int64],
    *,
    tube: float,
    span: float,
    step: float,
    threads: int = 0,
) -> tuple[npt.NDArray[np.uint32], npt.NDArray[np.uint32]]:
    """For each line (unit direction ``lines[l]`` from ``sources[line_source[l]]``), the ``step``-long steps of its first ``span`` (m) holding a point within ``tube`` (m) of it, and the points its tube holds.

    A line's candidates are its source's points ``points[rows[at[s]:at[s + 1]]]``.
    Returns ``(steps, held)``. Bad offsets, rows, sources, lengths or
    non-finite values raise ``ValueError``.
    """
