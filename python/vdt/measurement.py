"""Results of the tape: the cross-sections found in a slice's footprint.

All lengths are metres, areas square metres, coordinates those of the input.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

__all__ = ["GapFill", "NoiseInfo", "Region", "SliceMeasurement", "TapeDiagnostics"]

_NAN = float("nan")


@dataclass(frozen=True)
class Region:
    """One untouched region enclosed by the tape's footprint.

    Attributes:
        area: Area inside the sub-cell contour, holes removed (m²).
        perimeter: Length of the outer contour (m). On rough or fluted bark it
            is longer than a tape would read.
        hull_perimeter: Perimeter of the contour's convex hull (m): the length
            a physical girth tape wraps around the section.
        centre: Area centroid ``(x, y)`` of the outer contour (m).
        contour: Outer contour, counter-clockwise, shape ``(k, 2)`` (m).
        cells: Raster cells in the region.
    """

    area: float
    perimeter: float
    hull_perimeter: float
    centre: tuple[float, float]
    contour: npt.NDArray[np.float64]
    cells: int

    @property
    def girth_diameter(self) -> float:
        """``hull_perimeter / pi`` (m): the diameter a girth tape reads (DBH by tape)."""
        return self.hull_perimeter / math.pi

    @property
    def perimeter_diameter(self) -> float:
        """``perimeter / pi`` (m)."""
        return self.perimeter / math.pi

    @property
    def area_diameter(self) -> float:
        """``2 sqrt(area / pi)`` (m): the circle of the same area."""
        return 2.0 * math.sqrt(self.area / math.pi)

    @classmethod
    def _from_raw(cls, d: dict[str, Any]) -> Region:
        return cls(
            area=d["area"],
            perimeter=d["perimeter"],
            hull_perimeter=d["hull_perimeter"],
            centre=tuple(d["centre"]),
            contour=d["contour"],
            cells=d["cells"],
        )


@dataclass(frozen=True)
class TapeDiagnostics:
    """What the tape did on a slice.

    Attributes:
        method: ``"walk"`` or ``"limit"``.
        bounces: Collisions of the walk (0 for the limit).
        point_hits: Collisions with points (the rest hit the walls).
        converged: Whether the walk met its stopping rule before ``max_bounces``
            (always ``True`` for the limit).
        change_rate: Relative shrinkage of the untouched area over the last
            window of bounces (0 for the limit).
        distance: Distance the detector flew (m).
        reachable_cells: Raster cells the detector's centre can reach (limit only).
    """

    method: str
    bounces: int = 0
    point_hits: int = 0
    converged: bool = True
    change_rate: float = 0.0
    distance: float = 0.0
    reachable_cells: int = 0


@dataclass(frozen=True)
class NoiseInfo:
    """How range noise was handled on a slice (see :mod:`vdt.noise`).

    Attributes:
        mode: ``"compensate"`` or ``"denoise"``.
        sigma: Noise estimated from the points (m).
        window: Width of the local surface fits (m).
        correction: What was added to the denoised section's ``area`` (m²),
            ``perimeter`` and ``hull_perimeter`` (m): the bark relief the raw
            points show beyond noise. ``None`` when not applied (mode
            ``"denoise"``, the raw or re-noised slice was not closed, or the
            correction would leave no area or perimeter: noise as wide as
            the section).
    """

    mode: str
    sigma: float
    window: float
    correction: dict[str, float] | None = None


@dataclass(frozen=True)
class GapFill:
    """The gap filling (amelioration) done before measuring a slice.

    Attributes:
        method: The ellipse fit used (``"geometric"`` or ``"paper"``).
        synthetic: The synthetic points added, ``(m, 2)`` (m).
        n_synthetic: How many.
        completeness: The slice's completeness before filling (coverage,
            largest gap, class ``"ideal"`` / ``"medium"`` / ``"low"``), or
            ``None`` if the fill failed.
        ellipse: The fitted ellipse, or ``None``.
        error: Why the slice could not be filled, if it could not (then it
            was measured as it was).
    """

    method: str
    synthetic: npt.NDArray[np.float64]
    n_synthetic: int
    completeness: Any
    ellipse: Any
    error: str | None = None


@dataclass(frozen=True)
class SliceMeasurement:
    """The virtual diameter tape's measurement of one slice.

    The headline numbers describe the main region (the largest one) and are
    NaN when the slice is not ``closed``: the detector got inside it, so no
    cross-section can be read (fill the gaps first), or the slice failed and
    ``error`` says why.

    Attributes:
        closed: Whether a closed cross-section was found.
        regions: Every enclosed untouched region, largest first.
        points: The slice's points as measured, shape ``(n, 2)`` (m).
        points_hull_area: Area of the points' convex hull (m²); a region
            counts as closed when its area is at least
            ``params["closed_min_fraction"]`` of it.
        params: The settings used, every default filled in (lengths in m),
            including ``spacing``, the point spacing the defaults came from.
        diagnostics: What the tape did.
        footprint_distance: Signed distance (m) from each raster cell's centre
            to the footprint's edge, negative inside the footprint, ``+inf``
            far outside it; exact within two cells of the edge (deeper inside
            the footprint it is only a negative bound); shape ``(ny, nx)``,
            row ``j`` at ``y = origin[1] + (j + 0.5) * cell``. ``None`` when
            not kept.
        origin: Lower-left corner of the raster (m).
        cell: Raster cell size (m).
        error: Why the slice failed, when it did (batches with
            ``on_error="record"``).
        noise_info: The noise handling, when on. The footprint and contour
            are those of the denoised points; with ``"compensate"`` the main
            region's area, perimeter and hull perimeter include the
            correction.
        gap_fill: The gap filling, when asked for (``fill_gaps``).
    """

    closed: bool
    regions: list[Region]
    points: npt.NDArray[np.float64]
    points_hull_area: float
    params: dict[str, Any]
    diagnostics: TapeDiagnostics
    footprint_distance: npt.NDArray[np.float32] | None = None
    origin: tuple[float, float] | None = None
    cell: float | None = None
    error: str | None = None
    noise_info: NoiseInfo | None = None
    gap_fill: GapFill | None = None
    _main: Region | None = field(default=None, repr=False)

    # -- the main region -------------------------------------------------
    def _get(self, name: str) -> float:
        return getattr(self._main, name) if self._main is not None else _NAN

    @property
    def area(self) -> float:
        """Cross-sectional area (m²), NaN if not closed."""
        return self._get("area")

    @property
    def perimeter(self) -> float:
        """Perimeter of the section's contour (m), NaN if not closed."""
        return self._get("perimeter")

    @property
    def hull_perimeter(self) -> float:
        """Convex-hull perimeter of the section (m): a tape's girth; NaN if not closed."""
        return self._get("hull_perimeter")

    @property
    def girth_diameter(self) -> float:
        """Girth-equivalent diameter ``hull_perimeter / pi`` (m): what a diameter tape reads."""
        return self._get("girth_diameter")

    @property
    def perimeter_diameter(self) -> float:
        """Perimeter-equivalent diameter ``perimeter / pi`` (m)."""
        return self._get("perimeter_diameter")

    @property
    def area_diameter(self) -> float:
        """Area-equivalent diameter ``2 sqrt(area / pi)`` (m)."""
        return self._get("area_diameter")

    @property
    def centre(self) -> tuple[float, float]:
        """Centroid of the section (m), NaNs if not closed."""
        return self._main.centre if self._main is not None else (_NAN, _NAN)

    @property
    def contour(self) -> npt.NDArray[np.float64]:
        """Outline of the section, shape ``(k, 2)`` (m); empty if not closed."""
        return self._main.contour if self._main is not None else np.empty((0, 2))

    @property
    def footprint(self) -> npt.NDArray[np.bool_] | None:
        """Cells the detector touched, shape ``(ny, nx)``; ``None`` when not kept."""
        if self.footprint_distance is None:
            return None
        return self.footprint_distance <= 0

    @property
    def extent(self) -> tuple[float, float, float, float] | None:
        """Raster extent ``(xmin, xmax, ymin, ymax)`` for ``imshow`` (m)."""
        if self.footprint_distance is None or self.origin is None or self.cell is None:
            return None
        ny, nx = self.footprint_distance.shape
        x0, y0 = self.origin
        return (x0, x0 + nx * self.cell, y0, y0 + ny * self.cell)

    # -- construction ------------------------------------------------------
    @classmethod
    def _from_raw(cls, raw: dict[str, Any], points: npt.NDArray[np.float64],
                  noise: NoiseInfo | None = None, gap_fill: GapFill | None = None) -> SliceMeasurement:
        regions = [Region._from_raw(r) for r in raw["regions"]]
        if noise is not None and noise.correction is not None and raw["closed"] and regions:
            c = noise.correction
            fixed = replace(regions[0], area=regions[0].area + c["area"],
                            perimeter=regions[0].perimeter + c["perimeter"],
                            hull_perimeter=regions[0].hull_perimeter + c["hull_perimeter"])
            if min(fixed.area, fixed.perimeter, fixed.hull_perimeter) > 0:
                regions[0] = fixed
            else:
                # noise as wide as the section (a 2 cm branch seen with 1 cm
                # of noise): the relief estimate would take away more than
                # there is, so the denoised section stands
                noise = replace(noise, correction=None)
        run = dict(raw["run"])
        diagnostics = TapeDiagnostics(**run)
        return cls(
            closed=raw["closed"],
            regions=regions,
            points=points,
            points_hull_area=raw["points_hull_area"],
            params=raw["params"],
            diagnostics=diagnostics,
            footprint_distance=raw["footprint_distance"],
            origin=raw.get("origin"),
            cell=raw.get("cell"),
            noise_info=noise,
            gap_fill=gap_fill,
            _main=regions[0] if raw["closed"] and regions else None,
        )

    @classmethod
    def _failed(cls, error: BaseException, points: npt.NDArray[np.float64], method: str) -> SliceMeasurement:
        return cls(
            closed=False,
            regions=[],
            points=points,
            points_hull_area=_NAN,
            params={"method": method},
            diagnostics=TapeDiagnostics(method=method, converged=False),
            error=f"{type(error).__name__}: {error}",
        )

    def summary(self) -> dict[str, Any]:
        """The headline numbers as a flat dict (for a data-frame row)."""
        d = self.diagnostics
        return {
            "closed": self.closed,
            "area": self.area,
            "perimeter": self.perimeter,
            "hull_perimeter": self.hull_perimeter,
            "girth_diameter": self.girth_diameter,
            "perimeter_diameter": self.perimeter_diameter,
            "area_diameter": self.area_diameter,
            "centre_x": self.centre[0],
            "centre_y": self.centre[1],
            "n_points": len(self.points),
            "n_regions": len(self.regions),
            "method": d.method,
            "bounces": d.bounces,
            "converged": d.converged,
            "detector_radius": self.params.get("detector_radius", _NAN),
            "noise_sigma": self.noise_info.sigma if self.noise_info else _NAN,
            "completeness": (self.gap_fill.completeness.grade
                             if self.gap_fill is not None and self.gap_fill.completeness is not None else None),
            "n_synthetic": self.gap_fill.n_synthetic if self.gap_fill is not None else 0,
            "cell": self.params.get("cell", _NAN),
            "error": self.error,
        }

    # -- pictures ----------------------------------------------------------
    def plot(self, ax: Axes | None = None, *, show_footprint: bool = True, title: str | None = None) -> Axes:
        """Draws the points, the footprint and the section's contour (the
        paper's Fig. 6): footprint in green, untouched area white, points
        black, contour red. Returns the matplotlib axes."""
        import matplotlib.pyplot as plt
        from matplotlib.colors import ListedColormap

        if ax is None:
            _, ax = plt.subplots(figsize=(6, 6))
        fp = self.footprint
        if show_footprint and fp is not None:
            ax.imshow(
                fp,
                origin="lower",
                extent=self.extent,
                cmap=ListedColormap(["white", "#7fc97f"]),
                interpolation="nearest",
                vmin=0,
                vmax=1,
            )
        ax.plot(self.points[:, 0], self.points[:, 1], ".", color="black", ms=1.5, label="points")
        if self.gap_fill is not None and self.gap_fill.n_synthetic:
            g = self.gap_fill.synthetic
            ax.plot(g[:, 0], g[:, 1], ".", color="purple", ms=1.5, label="gap filling")
        for k, r in enumerate(self.regions):
            c = np.vstack([r.contour, r.contour[:1]])
            main = k == 0 and self.closed
            ax.plot(c[:, 0], c[:, 1], "-", color="red" if main else "orange", lw=1.2 if main else 0.8,
                    label="section contour" if main else None)
        if title is None:
            if self.closed:
                title = (f"girth diameter {self.girth_diameter * 100:.2f} cm, "
                         f"area {self.area * 1e4:.1f} cm²")
            else:
                title = "not closed: no section" if self.error is None else self.error
        ax.set_title(title, fontsize=10)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        return ax
