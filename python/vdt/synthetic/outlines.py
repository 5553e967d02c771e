"""Cross-section outlines of known shape and their true measures.

An :class:`Outline` is a closed curve given by its radius as a function of
the polar angle around its centre, ``r(theta)``. Its truth (area, perimeter,
hull perimeter, the diameter a tape reads) is computed on a dense polygon of
``DENSE`` vertices, exact to a few 1e-9 relative for the smooth shapes here.
Lengths in metres.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
import numpy.typing as npt

from .. import _core

__all__ = ["Outline", "circle", "ellipse", "lobed", "fluted", "buttressed"]

DENSE = 50_000

RadiusFn = Callable[[npt.NDArray[np.float64]], npt.NDArray[np.float64]]


@dataclass(frozen=True)
class Outline:
    """A star-shaped closed outline ``r(theta)`` around ``centre`` (metres).

    Attributes:
        name: A label for tables.
        radius: ``r(theta)`` in metres, vectorised over ``theta``.
        centre: Centre ``(x, y)`` of the polar parametrisation.
    """

    name: str
    radius: RadiusFn = field(repr=False)
    centre: tuple[float, float] = (0.0, 0.0)

    def polygon(self, n: int = DENSE) -> npt.NDArray[np.float64]:
        """The outline as ``n`` vertices equally spaced in angle, counter-clockwise."""
        t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
        r = self.radius(t)
        return np.c_[self.centre[0] + r * np.cos(t), self.centre[1] + r * np.sin(t)]

    @cached_property
    def _dense(self) -> npt.NDArray[np.float64]:
        return self.polygon()

    @cached_property
    def area(self) -> float:
        """True area (m²)."""
        p = self._dense
        x, y = p[:, 0], p[:, 1]
        return float(0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))

    @cached_property
    def perimeter(self) -> float:
        """True perimeter (m)."""
        p = self._dense
        return float(np.sum(np.hypot(*(np.roll(p, -1, axis=0) - p).T)))

    @cached_property
    def hull_perimeter(self) -> float:
        """Perimeter of the convex hull (m): the girth a tape measures."""
        h = _core.convex_hull(np.ascontiguousarray(self._dense))
        return float(np.sum(np.hypot(*(np.roll(h, -1, axis=0) - h).T)))

    @property
    def tape_diameter(self) -> float:
        """``hull_perimeter / pi`` (m): the DBH a diameter tape reads."""
        return self.hull_perimeter / math.pi

    @property
    def area_diameter(self) -> float:
        """``2 sqrt(area / pi)`` (m)."""
        return 2.0 * math.sqrt(self.area / math.pi)

    def sample(
        self,
        n: int,
        *,
        noise: float = 0.0,
        gaps: Sequence[tuple[float, float]] = (),
        seed: int | None = 0,
    ) -> npt.NDArray[np.float64]:
        """``n`` points equally spaced along the outline (before gaps are cut).

        Args:
            n: Number of points around the whole outline.
            noise: Standard deviation (m) of a Gaussian offset of each point
                along the outline's normal (range noise seen head-on).
            gaps: Angular sectors ``(start, end)`` in radians (around
                ``centre``, counter-clockwise) left without points, like
                occlusion.
            seed: Seed of the random start and noise.
        """
        rng = np.random.default_rng(seed)
        p = self._dense
        seg = np.hypot(*(np.roll(p, -1, axis=0) - p).T)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        total = s[-1]
        u = (np.arange(n) + rng.uniform()) / n * total
        k = np.searchsorted(s, u, side="right") - 1
        f = (u - s[k]) / seg[k]
        a, b = p[k], p[(k + 1) % len(p)]
        xy = a + (b - a) * f[:, None]
        if noise > 0:
            tangent = (b - a) / seg[k][:, None]
            normal = np.c_[tangent[:, 1], -tangent[:, 0]]
            xy = xy + normal * rng.normal(0.0, noise, n)[:, None]
        if gaps:
            ang = np.mod(np.arctan2(xy[:, 1] - self.centre[1], xy[:, 0] - self.centre[0]), 2 * np.pi)
            keep = np.ones(n, dtype=bool)
            for start, end in gaps:
                lo, hi = np.mod(start, 2 * np.pi), np.mod(end, 2 * np.pi)
                inside = (ang >= lo) & (ang < hi) if lo <= hi else (ang >= lo) | (ang < hi)
                keep &= ~inside
            xy = xy[keep]
        return xy


def circle(radius: float, centre: tuple[float, float] = (0.0, 0.0)) -> Outline:
    """A circle of ``radius`` metres."""
    return Outline(f"circle r={radius:g}", lambda t: np.full_like(t, radius), centre)


def ellipse(a: float, b: float, angle: float = 0.0, centre: tuple[float, float] = (0.0, 0.0)) -> Outline:
    """An ellipse with semi-axes ``a`` and ``b`` (m), major axis at ``angle`` radians."""

    def r(t: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        u = t - angle
        return a * b / np.sqrt((b * np.cos(u)) ** 2 + (a * np.sin(u)) ** 2)

    return Outline(f"ellipse {a:g}x{b:g}", r, centre)


def lobed(
    radius: float,
    amplitude: float = 0.15,
    lobes: int = 5,
    phase: float = 0.0,
    centre: tuple[float, float] = (0.0, 0.0),
) -> Outline:
    """``r = radius (1 + amplitude cos(lobes (theta - phase)))``: non-convex
    when ``amplitude (1 + lobes**2) > 1``."""
    return Outline(
        f"lobed k={lobes} a={amplitude:g}",
        lambda t: radius * (1.0 + amplitude * np.cos(lobes * (t - phase))),
        centre,
    )


def fluted(radius: float, depth: float = 0.004, flutes: int = 12, centre: tuple[float, float] = (0.0, 0.0)) -> Outline:
    """A stem with ``flutes`` shallow grooves ``depth`` metres deep (peak to
    trough): a lobed outline of many small lobes."""
    return replace(lobed(radius, depth / (2.0 * radius), flutes, 0.0, centre), name=f"fluted n={flutes}")


def buttressed(
    radius: float,
    buttresses: int = 4,
    reach: float = 0.6,
    width: float = 0.25,
    centre: tuple[float, float] = (0.0, 0.0),
) -> Outline:
    """A stem of ``radius`` with ``buttresses`` flanges reaching ``reach``
    times the radius beyond it, each ``width`` radians wide at half height;
    deep concave bays lie between them."""

    def r(t: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        out = np.ones_like(t)
        for k in range(buttresses):
            c = 2 * np.pi * k / buttresses + 0.3 * k
            d = np.angle(np.exp(1j * (t - c)))
            out += reach * np.exp(-0.5 * (d / (width / 2.355)) ** 2)
        return radius * out

    return Outline(f"buttressed n={buttresses}", r, centre)
