"""Range noise on a slice: estimated from the points, and compensated so the
tape touches the surface a real tape would.

Range noise scatters points on both sides of the bark and the tape rides on
the outermost ones, so on a raw slice it reads too large by roughly three
noise sigmas in diameter. Two steps, neither presupposing a shape:

1. **Denoise.** Around each point, the surface is fitted by a weighted local
   quadratic in the frame of its neighbours' principal axes (a moving
   least-squares fit); the point moves along the local normal onto the fit.
   The residuals give the noise, ``sigma`` (a robust standard deviation);
   points farther than four sigmas from their fit are strays and go to the
   denoised place of their nearest regular neighbour.
2. **Compensate.** Denoising also flattens the bark's real ridges, on which a
   tape rides. So the denoised points get fresh noise of the estimated sigma
   along their normals, and the tape is run on both the raw and the
   re-noised points (four draws in antithetic pairs, so one unlucky draw
   does not move the answer): their difference is what the raw points have beyond
   noise alone (the ridges), and it is added back to the denoised
   measurement. With no noise the re-noised points equal the denoised ones
   and the result is the raw measurement; with pure noise on a smooth stem
   the difference vanishes and the result is the denoised measurement.

The fits run in the Rust core (``rust/src/noise.rs``). All lengths are metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from . import _core

__all__ = ["SurfaceFit", "fit_surface", "fit_surfaces", "renoise"]

#: Settings of the fits, fixed in the core (``rust/src/noise.rs``): fewest
#: neighbours of a fit, its window in noise sigmas, and the distance from its
#: fit (in sigmas) beyond which a point is a stray.
MIN_NEIGHBOURS = 12
WINDOW_SIGMAS = 6.0
OUTLIER_SIGMAS = 4.0


@dataclass(frozen=True)
class SurfaceFit:
    """The local surface fit of a slice.

    Attributes:
        points: Each point moved onto its local fit (denoised), ``(n, 2)`` (m).
        normals: Unit normal of the local fit at each point, ``(n, 2)``.
        residuals: Signed distance of each point from its fit (m).
        sigma: Robust standard deviation of the residuals (m): the noise.
        window: Width (m) of the Gaussian weights of the local fits.
    """

    points: npt.NDArray[np.float64]
    normals: npt.NDArray[np.float64]
    residuals: npt.NDArray[np.float64]
    sigma: float
    window: float

    @classmethod
    def unchanged(cls, xy: npt.NDArray[np.float64]) -> SurfaceFit:
        """No fit: the points as they are, no noise (too few points to fit)."""
        return cls(xy.copy(), np.zeros_like(xy), np.zeros(len(xy)), 0.0, 0.0)


def fit_surfaces(slices: list[npt.NDArray[np.float64]], *, threads: int = 0) -> list[SurfaceFit]:
    """:func:`fit_surface` of many slices (``(n_k, 2)`` float64, finite,
    metres), in parallel in the core on ``threads`` threads (0 = all cores)."""
    if not slices:
        return []
    pts = [np.ascontiguousarray(p, dtype=np.float64).reshape(-1, 2) for p in slices]
    offsets = np.zeros(len(pts) + 1, dtype=np.int64)
    np.cumsum([len(p) for p in pts], out=offsets[1:])
    flat = np.ascontiguousarray(np.concatenate(pts)) if len(pts) > 1 else pts[0]
    raw = _core.fit_surfaces(flat, offsets, threads=threads)
    return [SurfaceFit(r["points"], r["normals"], r["residuals"], float(r["sigma"]), float(r["window"])) for r in raw]


def fit_surface(xy: npt.ArrayLike) -> SurfaceFit:
    """Fits the slice's surface locally and estimates its noise.

    Around each point its nearest neighbours (as many as lie within the
    window along the outline) are fitted by a weighted quadratic in the
    frame of their principal axes; the point moves onto the fit along the
    local normal. The window is set from the data: a first pass with a wide
    window on a subset of points gives a rough sigma; the second uses six
    sigmas (at least 8 mm, at most a quarter of the slice's extent), wide
    enough to average the noise across the surface, narrow enough to follow
    its shape. Residuals are scaled by the fits' hat matrix, so their clipped
    standard deviation is an unbiased noise estimate. Points farther than
    four sigmas from their fit go to the place of their nearest regular
    neighbour. Computed in the Rust core.

    Example:
        >>> from vdt.synthetic import circle
        >>> fit = fit_surface(circle(0.15).sample(1500, noise=0.004, seed=0))
        >>> round(fit.sigma, 3)
        0.004
    """
    xy = np.ascontiguousarray(xy, dtype=np.float64)
    if len(xy) < MIN_NEIGHBOURS:
        return SurfaceFit.unchanged(xy)
    return fit_surfaces([xy], threads=1)[0]


def renoise(fit: SurfaceFit, seed: int = 0) -> npt.NDArray[np.float64]:
    """The denoised points with fresh Gaussian noise of the estimated sigma
    along their normals (the parametric bootstrap of the compensation)."""
    rng = np.random.default_rng([seed, 0x401])
    return fit.points + fit.normals * rng.normal(0.0, fit.sigma, len(fit.points))[:, None]
