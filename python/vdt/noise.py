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
   re-noised points: their difference is what the raw points have beyond
   noise alone (the ridges), and it is added back to the denoised
   measurement. With no noise the re-noised points equal the denoised ones
   and the result is the raw measurement; with pure noise on a smooth stem
   the difference vanishes and the result is the denoised measurement.

All lengths are metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

__all__ = ["SurfaceFit", "fit_surface", "renoise"]

#: Fewest and most neighbours in a local fit.
MIN_NEIGHBOURS = 12
MAX_NEIGHBOURS = 160
#: Smallest and largest fit window, as metres and as a fraction of the slice's extent.
MIN_WINDOW = 0.008
MAX_WINDOW_FRACTION = 0.25
#: A point farther than this many sigmas from its local fit is a stray.
OUTLIER_SIGMAS = 4.0
#: Points at which the first, rough noise estimate is taken.
SIGMA_PROBES = 300
#: Width of the local fits in noise sigmas: wide enough to average the noise
#: across the surface, narrow enough to follow its shape.
WINDOW_SIGMAS = 6.0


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


def _local_fit(xy: npt.NDArray[np.float64], tree: cKDTree, k: int, window: float):
    # ``xy`` are the points to fit at, all of them points of ``tree``.
    """Per point, a weighted quadratic fit of its ``k`` nearest neighbours in
    the frame of their principal axes. Returns the projected points, the
    unit normals of the fits there, and the residuals scaled to the noise's
    own variance (a residual of a fit that includes its point is smaller
    than the noise by a factor known from the fit's hat matrix)."""
    _, idx = tree.query(xy, k=k)
    nb = tree.data[idx]  # (n, k, 2); the point itself is its own nearest neighbour, column 0
    c = nb.mean(axis=1)
    q = nb - c[:, None, :]
    cov = np.einsum("nki,nkj->nij", q, q)
    _, vecs = np.linalg.eigh(cov)
    t, nrm = vecs[:, :, 1], vecs[:, :, 0]
    xs = np.einsum("nki,ni->nk", q, t)
    ys = np.einsum("nki,ni->nk", q, nrm)
    w = np.exp(-0.5 * (xs / (window / 2)) ** 2)
    a = np.stack([np.ones_like(xs), xs, xs * xs], axis=-1)  # (n, k, 3)
    wa = a * w[..., None]
    ata_inv = np.linalg.inv(np.matmul(wa.transpose(0, 2, 1), a) + 1e-18 * np.eye(3))
    # Hat-matrix row of the point: var(residual) = sigma^2 * sum_j (delta_0j - H_0j)^2.
    h = np.matmul(np.matmul(a[:, :1, :], ata_inv), wa.transpose(0, 2, 1))[:, 0, :]  # (n, k)
    coef = np.matmul(ata_inv, np.matmul(wa.transpose(0, 2, 1), ys[..., None]))[..., 0]
    xi, yi = xs[:, 0], ys[:, 0]
    yf = coef[:, 0] + coef[:, 1] * xi + coef[:, 2] * xi * xi
    h[:, 0] -= 1.0
    shrink = np.sqrt(np.maximum(np.einsum("nk,nk->n", h, h), 1e-12))
    # The normal of the fitted curve at the point, not of the chord.
    slope = coef[:, 1] + 2 * coef[:, 2] * xi
    normal = nrm - slope[:, None] * t
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    proj = c + t * xi[:, None] + nrm * yf[:, None]
    return proj, normal, (yi - yf) / shrink


def _robust_sigma(r: npt.NDArray[np.float64]) -> float:
    """Standard deviation of the residuals within 3 robust sigmas (MAD) of
    their median, rescaled for the clipping: as robust to stray points as the
    MAD, and nearly as efficient as the plain standard deviation."""
    med = np.median(r)
    mad = 1.4826 * np.median(np.abs(r - med))
    if mad == 0.0:
        return 0.0
    kept = r[np.abs(r - med) < 3.0 * mad]
    # A Gaussian cut at +-3 sigma keeps 97.3 % of its variance.
    return float(np.std(kept) / np.sqrt(0.97334))


def _neighbours_for(window: float, n: int, extent: float) -> int:
    # Points within +-window/2 of the surface along an outline of about pi * extent.
    k = int(np.ceil(n * 1.5 * window / (np.pi * extent)))
    return int(np.clip(k, MIN_NEIGHBOURS, min(MAX_NEIGHBOURS, n)))


def fit_surface(xy: npt.ArrayLike) -> SurfaceFit:
    """Fits the slice's surface locally and estimates its noise.

    The window is set from the data: a first pass with a wide window gives a
    rough sigma; the second uses six sigmas (at least ``MIN_WINDOW``, at most
    ``MAX_WINDOW_FRACTION`` of the slice's extent), wide enough to average the
    noise across the surface, narrow enough to follow its shape.

    Example:
        >>> from vdt.synthetic import circle
        >>> fit = fit_surface(circle(0.15).sample(1500, noise=0.004, seed=0))
        >>> round(fit.sigma, 3)
        0.004
    """
    xy = np.ascontiguousarray(xy, dtype=np.float64)
    n = len(xy)
    if n < MIN_NEIGHBOURS:
        return SurfaceFit.unchanged(xy)
    tree = cKDTree(xy)
    extent = float(np.ptp(xy, axis=0).max())
    # First pass, wide window, for a rough sigma only: a spread-out subset of the points is enough.
    probe = xy[:: max(1, n // SIGMA_PROBES)]
    window = max(extent / 8, MIN_WINDOW)
    _, _, res = _local_fit(probe, tree, _neighbours_for(window, n, extent), window)
    window = float(np.clip(WINDOW_SIGMAS * _robust_sigma(res), MIN_WINDOW, MAX_WINDOW_FRACTION * extent))
    proj, normal, res = _local_fit(xy, tree, _neighbours_for(window, n, extent), window)
    sigma = _robust_sigma(res)
    # A point far off its own fit is a stray (a twig, a leaf, a mixed pixel),
    # and its fit may be a wild extrapolation: it goes to the denoised
    # position of its nearest point that is not a stray, onto the surface.
    # (With no noise the fits still move points by rounding-sized amounts: a
    # quarter of the window is the least that counts.)
    stray = ~(np.linalg.norm(proj - xy, axis=1) <= max(OUTLIER_SIGMAS * sigma, 0.25 * window))
    if stray.any() and not stray.all():
        keep = np.flatnonzero(~stray)
        _, j = cKDTree(xy[keep]).query(xy[stray])
        proj[stray] = proj[keep[j]]
        normal[stray] = normal[keep[j]]
    return SurfaceFit(proj, normal, res, float(sigma), window)


def renoise(fit: SurfaceFit, seed: int = 0) -> npt.NDArray[np.float64]:
    """The denoised points with fresh Gaussian noise of the estimated sigma
    along their normals (the parametric bootstrap of the compensation)."""
    rng = np.random.default_rng([seed, 0x401])
    return fit.points + fit.normals * rng.normal(0.0, fit.sigma, len(fit.points))[:, None]
