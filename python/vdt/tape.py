"""The virtual diameter tape on slices: :func:`measure_slice` and :func:`measure_slices`.

A slice is the 2D points (x, y in metres) of one cross-section of a stem or
branch. Each point becomes a solid disc of radius ``point_radius``; a detector
disc of radius ``detector_radius`` is released outside, flies straight and
bounces to a random heading at every collision (``method="walk"``, the paper's
procedure), or the place where that bouncing converges is computed directly
(``method="limit"``). The region the detector never touched is the
cross-section.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from . import _core
from . import amelioration
from .measurement import GapFill, NoiseInfo, SliceMeasurement
from .noise import MIN_NEIGHBOURS, SurfaceFit, fit_surfaces, renoise
from .pointcloud import check_seed, check_threads

__all__ = ["measure_slice", "measure_slices", "default_params"]

Method = Literal["walk", "limit"]
Noise = Literal["compensate", "denoise", "off"]
FillMethod = Literal["auto", "geometric", "paper", "circle"]

#: Re-noised versions of a slice measured for the noise compensation (in antithetic pairs).
RENOISE_DRAWS = 4


def _fill_method(fill_gaps: Any) -> str | None:
    if fill_gaps is False or fill_gaps is None:
        return None
    if fill_gaps is True:
        return "auto"
    if fill_gaps in ("auto", "geometric", "paper", "circle"):
        return str(fill_gaps)
    raise ValueError(f'fill_gaps must be False, True, "auto", "geometric", "paper" or "circle", got {fill_gaps!r}')


def _as_points(xy: Any, what: str = "xy", dims: int = 2) -> npt.NDArray[np.float64]:
    """Float64, C-contiguous ``(n, dims)`` points, or a clear error. For
    ``dims=2`` a third column (z) is accepted and dropped."""
    arr = np.asarray(xy)
    names = "x, y" if dims == 2 else "x, y, z"
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise TypeError(
            f"{what} must hold real numbers ({names} in metres), got dtype {arr.dtype}; "
            f"pass a float array of shape (n, {dims})"
        )
    allowed = (2, 3) if dims == 2 else (dims,)
    if arr.ndim != 2 or arr.shape[1] not in allowed:
        extra = " (a third column, z, is ignored)" if dims == 2 else ""
        raise ValueError(f"{what} must have shape (n, {dims}) with {names} in metres{extra}, got shape {arr.shape}")
    return np.ascontiguousarray(arr[:, :dims], dtype=np.float64)


def _options(**kw: Any) -> dict[str, Any]:
    method = kw["method"]
    if method not in ("walk", "limit"):
        raise ValueError(f'method must be "walk" or "limit", got {method!r}')
    for name in ("detector_radius", "cell", "margin"):
        v = kw.get(name)
        # NaN means "derive" in the per-slice arrays the core gets, so it must not come from the user.
        if v is not None and not (isinstance(v, (int, float, np.floating, np.integer)) and np.isfinite(v)):
            raise ValueError(f"{name} must be a positive number of metres, got {v}")
    if kw.get("seed") is not None:
        kw["seed"] = check_seed(kw["seed"])
    return kw


def _run_core(point_sets: list[npt.NDArray[np.float64]], threads: int, **opts: Any) -> list[Any]:
    """One call of the core on many point sets (one contiguous array + offsets)."""
    offsets = np.zeros(len(point_sets) + 1, dtype=np.int64)
    np.cumsum([len(p) for p in point_sets], out=offsets[1:])
    flat = np.concatenate(point_sets) if len(point_sets) > 1 else point_sets[0]
    return _core.measure_slices(np.ascontiguousarray(flat), offsets, threads=threads, **opts)


def _shared_settings(point_sets: list[npt.NDArray[np.float64]], opts: dict[str, Any]) -> dict[str, Any]:
    """Per-slice detector, cell and margin derived from the raw points, so that
    every version of a slice (raw, denoised, re-noised) is measured alike."""
    arrays: dict[str, list[float]] = {"detector_radius": [], "cell": [], "margin": []}
    for p in point_sets:
        try:
            d = _core.default_params(p, detector_radius=opts["detector_radius"], point_radius=opts["point_radius"],
                                     cell=opts["cell"], margin=opts["margin"])
        except ValueError:
            # Leave it to the core, which reports this slice's error itself.
            d = {k: float("nan") if opts[k] is None else float(opts[k]) for k in arrays}
        for k in arrays:
            arrays[k].append(d[k])
    return {k: np.array(v, dtype=np.float64) for k, v in arrays.items()}


def _fill(points: npt.NDArray[np.float64], method: str | None, detector_radius: float) -> GapFill | None:
    """Fills the slice's passable gaps, or says why it could not."""
    if method is None:
        return None
    try:
        f = amelioration.fill_gaps(points, method=method,
                                   detector_radius=None if np.isnan(detector_radius) else float(detector_radius))
    except (ValueError, RuntimeError, np.linalg.LinAlgError) as e:
        return GapFill(method=method, synthetic=np.zeros(0), n_synthetic=0, completeness=None, ellipse=None,
                       error=str(e))
    extra = f.points[f.synthetic]
    return GapFill(method=method, synthetic=extra, n_synthetic=len(extra), completeness=f.completeness,
                   ellipse=f.ellipse)


def _with(points: npt.NDArray[np.float64], fill: GapFill | None) -> npt.NDArray[np.float64]:
    return points if fill is None or fill.n_synthetic == 0 else np.vstack([points, fill.synthetic])


def _measure_chunk(good: list[npt.NDArray[np.float64]], *, noise: str, fill_method: str | None, threads: int,
                   opts: dict[str, Any]) -> list[Any]:
    """Measures slices with the chosen noise handling and gap filling;
    returns, per slice, a :class:`SliceMeasurement` or the exception it raised."""
    if noise == "off" and fill_method is None:
        raw = _run_core(good, threads, **opts)
        return [r if isinstance(r, BaseException) else SliceMeasurement._from_raw(r, p) for r, p in zip(raw, good)]
    # Slices the core will reject (NaN, too few points) go to it untouched, for its message.
    usable = [len(p) >= 3 and np.isfinite(p).all() for p in good]
    fits = [SurfaceFit.unchanged(p) for p in good]
    if noise != "off":
        fit_at = [k for k, ok in enumerate(usable) if ok and len(good[k]) >= MIN_NEIGHBOURS]
        for k, f in zip(fit_at, fit_surfaces([good[k] for k in fit_at], threads=threads)):
            fits[k] = f
    shared = _shared_settings(good, opts)
    main_opts = {**opts, **shared}
    # Gaps are found and bridged on the denoised points, where the ellipse fit is not thrown by noise.
    fills = [_fill(f.points, fill_method, r) if ok else None
             for f, r, ok in zip(fits, shared["detector_radius"], usable)]
    measured = _run_core([_with(f.points, g) for f, g in zip(fits, fills)], threads, **main_opts)
    if noise != "compensate":
        info = (lambda f: None) if noise == "off" else (lambda f: _noise_info(f, "denoise"))
        return [r if isinstance(r, BaseException) else SliceMeasurement._from_raw(r, p, noise=info(f), gap_fill=g)
                for r, p, f, g in zip(measured, good, fits, fills)]
    # The correction's runs use the exact limit: quick, and free of walk
    # scatter. The re-noised slice is drawn RENOISE_DRAWS times in antithetic
    # pairs (noise e and -e), so one unlucky draw does not move the answer.
    n = len(good)
    versions = [_with(p, g) for p, g in zip(good, fills)]
    for d in range(RENOISE_DRAWS // 2):
        for f, g in zip(fits, fills):
            # (No fit, no noise: a slice the core will reject keeps its points as they are.)
            e = renoise(f, opts["seed"] + d) - f.points if f.sigma > 0 else np.zeros_like(f.points)
            versions += [_with(f.points + e, g), _with(f.points - e, g)]
    draws = 2 * (RENOISE_DRAWS // 2)
    # Per-slice settings in the same layout: the slices, then each slice twice per draw pair.
    ref_opts = {**opts, **{k: np.r_[v, np.tile(np.repeat(v, 2), draws // 2)] for k, v in shared.items()},
                "method": "limit", "keep_footprint": False}
    refs = _run_core(versions, threads, **ref_opts)
    out: list[Any] = []
    for k, (r, p, f, g) in enumerate(zip(measured, good, fits, fills)):
        if isinstance(r, BaseException):
            out.append(r)
            continue
        # versions: raw slices, then per draw pair d: (+e, -e) for every slice in turn
        renoised = [refs[n + 2 * (d * n + k) + s] for d in range(draws // 2) for s in (0, 1)]
        out.append(SliceMeasurement._from_raw(r, p, noise=_noise_info(f, "compensate", refs[k], renoised),
                                              gap_fill=g))
    return out


def _noise_info(fit: SurfaceFit, mode: str, raw: Any = None, renoised: list[Any] | None = None) -> NoiseInfo:
    correction = None
    ok = lambda r: not isinstance(r, BaseException) and r["closed"]  # noqa: E731
    if raw is not None and ok(raw) and renoised and all(ok(b) for b in renoised):
        a = raw["regions"][0]
        correction = {k: a[k] - float(np.mean([b["regions"][0][k] for b in renoised]))
                      for k in ("area", "perimeter", "hull_perimeter")}
    return NoiseInfo(mode=mode, sigma=fit.sigma, window=fit.window, correction=correction)


def default_params(xy: npt.ArrayLike, *, detector_radius: float | None = None, point_radius: float = 0.0005,
                   cell: float | None = None, margin: float | None = None) -> dict[str, float]:
    """The tape's settings for a slice, defaults derived by the rules of
    :func:`measure_slice`: ``detector_radius``, ``point_radius``, ``cell``,
    ``margin`` and the points' ``spacing`` (all metres).

    Example:
        >>> import numpy as np
        >>> t = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
        >>> round(default_params(np.c_[0.15 * np.cos(t), 0.15 * np.sin(t)])["detector_radius"], 4)
        0.003
    """
    return dict(_core.default_params(_as_points(xy), detector_radius=detector_radius, point_radius=point_radius,
                                     cell=cell, margin=margin))


def measure_slice(
    xy: npt.ArrayLike,
    *,
    detector_radius: float | None = None,
    cell: float | None = None,
    method: Method = "walk",
    seed: int = 0,
    tol: float = 1e-4,
    window: int = 1000,
    max_bounces: int = 200_000,
    point_radius: float = 0.0005,
    margin: float | None = None,
    max_cells: int = 64 * 1024 * 1024,
    closed_min_fraction: float = 0.5,
    keep_footprint: bool = True,
    noise: Noise = "compensate",
    fill_gaps: bool | FillMethod = False,
) -> SliceMeasurement:
    """Measures one slice with the virtual diameter tape.

    Args:
        xy: Points of the slice, shape ``(n, 2)``, x and y in metres (any
            offset, e.g. georeferenced; a third column is ignored).
        detector_radius: Radius of the detector disc (m). Default
            ``max(1.5 s, D / 100)``, ``s`` the 95th percentile of each point's
            distance to its second neighbour and ``D`` the slice's larger
            extent: the detector then needs a gap of three spacings to slip
            between points. The value used is in ``params``.
        cell: Raster cell (m). Default ``detector_radius / 3``; at most
            ``detector_radius / 2``.
        method: ``"walk"`` (the paper's random tape) or ``"limit"`` (its exact
            converged footprint, much faster).
        seed: Seed of the walk's random headings.
        tol: The walk stops when the untouched area shrank by less than this
            fraction over the last ``window`` bounces.
        window: Bounces over which the shrinkage is judged.
        max_bounces: Hard stop of the walk.
        point_radius: Radius of the solid disc each point becomes (m).
        margin: Distance from the points' bounding box to the walls of the
            virtual space (m). Default ``6 * detector_radius``.
        max_cells: Largest raster allowed (default 64 M cells, 256 MB).
        closed_min_fraction: The largest untouched region is a closed section
            only if its area is at least this fraction of the points' hull area.
        keep_footprint: Keep the footprint raster (for plots).
        noise: How range noise is handled (:mod:`vdt.noise`). ``"compensate"``
            (default): the tape runs on the points denoised along their
            local surface normal, and the bark relief that denoising
            flattens is added back, estimated as raw minus re-noised points
            (two extra runs of the exact limit). ``"denoise"``: only the
            first step. ``"off"``: the raw points, as in the paper (reads
            about three noise sigmas too large in diameter). The estimated
            noise is in ``noise_info``.
        fill_gaps: Close the gaps the detector could slip through with
            synthetic points on a fitted ellipse before measuring (the
            paper's amelioration, :func:`vdt.fill_gaps`): ``True`` or
            ``"auto"`` (a geometric least-squares ellipse where at least half
            the outline is recorded, else a circle), ``"geometric"``,
            ``"paper"`` (the paper's three-step ellipse), ``"circle"``, or
            ``False`` (default). Gaps are found on the denoised points; what was done
            is in ``gap_fill`` (with the slice's completeness class).

    Returns:
        The measurement; ``girth_diameter`` is the DBH a tape would read.

    Raises:
        ValueError: empty slice, fewer than 3 points, NaN or inf coordinates,
            a slice wider than 15 m (not metres?), non-positive radii or cell,
            or a raster over ``max_cells``.
        TypeError: non-numeric points.

    Example:
        >>> import numpy as np, vdt
        >>> t = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
        >>> m = vdt.measure_slice(np.c_[0.15 * np.cos(t), 0.15 * np.sin(t)], method="limit")
        >>> round(m.girth_diameter, 3)
        0.3
    """
    result = measure_slices(
        [xy],
        detector_radius=detector_radius,
        cell=cell,
        method=method,
        seed=seed,
        tol=tol,
        window=window,
        max_bounces=max_bounces,
        point_radius=point_radius,
        margin=margin,
        max_cells=max_cells,
        closed_min_fraction=closed_min_fraction,
        keep_footprint=keep_footprint,
        noise=noise,
        fill_gaps=fill_gaps,
        threads=1,
        on_error="raise",
        progress=False,
    )
    return result[0]


def measure_slices(
    slices: Sequence[npt.ArrayLike],
    *,
    threads: int | None = None,
    on_error: Literal["raise", "record"] = "raise",
    progress: bool | None = None,
    keep_footprint: bool = False,
    detector_radius: float | None = None,
    cell: float | None = None,
    method: Method = "walk",
    seed: int = 0,
    tol: float = 1e-4,
    window: int = 1000,
    max_bounces: int = 200_000,
    point_radius: float = 0.0005,
    margin: float | None = None,
    max_cells: int = 64 * 1024 * 1024,
    closed_min_fraction: float = 0.5,
    noise: Noise = "compensate",
    fill_gaps: bool | FillMethod = False,
) -> list[SliceMeasurement]:
    """Measures many slices in parallel; the results come back in input order.

    Takes the keywords of :func:`measure_slice` (defaults derived per slice),
    plus:

    Args:
        slices: A sequence of ``(n_k, 2)`` point arrays (metres).
        threads: Threads to use (default: all cores). The result does not
            depend on it: every slice uses the same ``seed`` on its own.
        on_error: ``"raise"`` raises the first slice's error; ``"record"``
            returns a failed :class:`SliceMeasurement` (``closed=False``,
            ``error`` set) for each bad slice and measures the rest.
        progress: Show a progress bar (default: for more than 500 slices
            when stderr is a terminal).
        keep_footprint: Keep every footprint raster (memory: about
            ``4 * (1.12 * 300)**2`` bytes per slice at default settings).
    """
    opts = _options(
        method=method,
        detector_radius=detector_radius,
        point_radius=point_radius,
        cell=cell,
        margin=margin,
        seed=seed,
        tol=tol,
        window=window,
        max_bounces=max_bounces,
        max_cells=max_cells,
        closed_min_fraction=closed_min_fraction,
        keep_footprint=keep_footprint,
    )
    fill_method = _fill_method(fill_gaps)
    if noise not in ("compensate", "denoise", "off"):
        raise ValueError(f'noise must be "compensate", "denoise" or "off", got {noise!r}')
    if on_error not in ("raise", "record"):
        raise ValueError(f'on_error must be "raise" or "record", got {on_error!r}')
    if isinstance(slices, np.ndarray) and slices.dtype != object:
        raise TypeError(
            "slices must be a sequence of (n, 2) arrays; for a single slice use vdt.measure_slice(xy)"
        )
    threads = check_threads(threads)

    pts: list[npt.NDArray[np.float64] | None] = []
    bad: dict[int, BaseException] = {}
    for k, xy in enumerate(slices):
        try:
            pts.append(_as_points(xy, what=f"slice {k}"))
        except (TypeError, ValueError) as e:
            if on_error == "raise":
                raise
            bad[k] = e
            pts.append(None)
    n = len(pts)
    if progress is None:
        progress = n > 500 and sys.stderr.isatty()
    # Chunks keep the progress bar moving without costing parallelism.
    chunk = max(64, 16 * (threads or os.cpu_count() or 1)) if progress else max(n, 1)
    out: list[SliceMeasurement] = []
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=n, desc=f"tape ({method})", unit="slice")
    try:
        for start in range(0, n, chunk):
            part = pts[start : start + chunk]
            good = [p for p in part if p is not None]
            results = iter(_measure_chunk(good, noise=noise, fill_method=fill_method, threads=int(threads),
                                          opts=opts) if good else [])
            for k, p in enumerate(part, start=start):
                if p is None:
                    out.append(SliceMeasurement._failed(bad[k], np.empty((0, 2)), method))
                    continue
                r = next(results)
                if isinstance(r, BaseException):
                    if on_error == "raise":
                        raise type(r)(f"slice {k}: {r}" if n > 1 else str(r))
                    out.append(SliceMeasurement._failed(r, p, method))
                else:
                    out.append(r)
            if bar is not None:
                bar.update(len(part))
    finally:
        if bar is not None:
            bar.close()
    return out
