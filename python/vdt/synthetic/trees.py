"""Synthetic trees as triangle meshes with exact ground truth.

A :class:`Tree` is a :class:`Stem` (a tapered, leaning, swept axis carrying a
cross-section of any star shape plus bark roughness), first-order
:class:`Branch` tubes with optional second-order twigs, and leaves. It gives
its triangle :class:`Mesh` for ray casting and its truth: the tape diameter at
breast height, height, crown, branch statistics, and true cross-sections
every 0.5 m along the stem.

The truth of every stem cross-section is an :class:`~vdt.synthetic.Outline`
(:meth:`Stem.outline_at`), the same function the mesh's rings are sampled
from, so a mesh ring lies exactly on its true outline and the truth is
computed one way only.

Conventions: lengths in metres, angles in degrees (names end in ``_deg``);
world x is east, y north, z up; an azimuth is counter-clockwise from +x
(east), so 90 degrees points north.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import numpy.typing as npt

from .outlines import DENSE, Outline, ellipse

__all__ = [
    "GROUND",
    "UNDERSTORY",
    "LEAF",
    "STEM",
    "BRANCH",
    "BREAST_HEIGHT",
    "BRANCH_BASE_OFFSET",
    "Mesh",
    "concat",
    "MeshResolution",
    "Stem",
    "Branch",
    "Tree",
]

#: LAS classification codes of the mesh's triangles (ground, low vegetation,
#: high vegetation for leaves, and two user codes for wood).
GROUND = 2
UNDERSTORY = 3
LEAF = 5
STEM = 64
BRANCH = 65

#: Breast height (m), measured along the stem axis from the ground.
BREAST_HEIGHT = 1.3
#: Where a branch's base diameter is true: this far (m) along the branch
#: axis beyond the point where the axis leaves the stem surface, clear of the
#: junction's swelling a forester would avoid.
BRANCH_BASE_OFFSET = 0.10

FloatArray = npt.NDArray[np.float64]


# --------------------------------------------------------------------------
# Mesh


@dataclass
class Mesh:
    """A triangle soup with per-triangle labels.

    Attributes:
        vertices: ``(V, 3)`` float64 world coordinates (m).
        triangles: ``(T, 3)`` uint32 vertex indices; wood and ground
            triangles wind counter-clockwise seen from outside.
        label: ``(T,)`` uint8 class code (:data:`GROUND`, :data:`UNDERSTORY`,
            :data:`LEAF`, :data:`STEM`, :data:`BRANCH`).
        tree_id: ``(T,)`` int32 tree of the triangle, -1 off trees.
        part_id: ``(T,)`` int32: 0 the stem, ``k >= 1`` branch ``k`` of the
            tree (leaves carry the part that bears them), -1 off trees.
    """

    vertices: FloatArray
    triangles: npt.NDArray[np.uint32]
    label: npt.NDArray[np.uint8]
    tree_id: npt.NDArray[np.int32]
    part_id: npt.NDArray[np.int32]

    def __post_init__(self) -> None:
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float64).reshape(-1, 3)
        self.triangles = np.ascontiguousarray(self.triangles, dtype=np.uint32).reshape(-1, 3)
        n = len(self.triangles)
        self.label = np.broadcast_to(np.asarray(self.label, dtype=np.uint8), (n,)).copy()
        self.tree_id = np.broadcast_to(np.asarray(self.tree_id, dtype=np.int32), (n,)).copy()
        self.part_id = np.broadcast_to(np.asarray(self.part_id, dtype=np.int32), (n,)).copy()
        if n and int(self.triangles.max()) >= len(self.vertices):
            raise ValueError("triangle indices exceed the vertex count")

    @classmethod
    def empty(cls) -> Mesh:
        """A mesh with no vertices and no triangles."""
        return cls(np.zeros((0, 3)), np.zeros((0, 3), np.uint32), 0, -1, -1)

    @property
    def n_triangles(self) -> int:
        """Number of triangles."""
        return len(self.triangles)

    @property
    def n_vertices(self) -> int:
        """Number of vertices."""
        return len(self.vertices)

    def bounds(self) -> FloatArray:
        """``[[xmin, ymin, zmin], [xmax, ymax, zmax]]`` of the vertices (m)."""
        if not len(self.vertices):
            return np.full((2, 3), np.nan)
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    def select(self, mask: npt.ArrayLike) -> Mesh:
        """The triangles where ``mask`` is true (vertices are kept as they are)."""
        m = np.asarray(mask, dtype=bool)
        return Mesh(self.vertices, self.triangles[m], self.label[m], self.tree_id[m], self.part_id[m])


def concat(meshes: Sequence[Mesh]) -> Mesh:
    """One mesh holding all of ``meshes`` (indices offset, labels kept)."""
    meshes = [m for m in meshes if m.n_triangles or m.n_vertices]
    if not meshes:
        return Mesh.empty()
    offsets = np.cumsum([0] + [m.n_vertices for m in meshes[:-1]])
    if offsets[-1] + meshes[-1].n_vertices > np.iinfo(np.uint32).max:
        raise ValueError("too many vertices for uint32 indices")
    return Mesh(
        np.concatenate([m.vertices for m in meshes]),
        np.concatenate([m.triangles.astype(np.int64) + o for m, o in zip(meshes, offsets)]),
        np.concatenate([m.label for m in meshes]),
        np.concatenate([m.tree_id for m in meshes]),
        np.concatenate([m.part_id for m in meshes]),
    )


@dataclass(frozen=True)
class MeshResolution:
    """How finely trees are meshed.

    The stem is meshed finely up to ``stem_fine_top`` (where diameters are
    measured): with 384 vertices around and rings every 1.5 cm, a chord of a
    30 cm stem is 2.5 mm and bark harmonics up to 64 per turn get six
    vertices a wavelength, so between vertices the mesh strays from the true
    surface by at most ~0.3 mm (rms < 0.1 mm) for 1.5 mm rms bark, and the
    rings themselves lie on the true outlines. Above, ``stem_around_upper`` (a divisor of
    ``stem_around``, so the two parts stitch without a crack) and coarser rings.

    Attributes:
        stem_around: Vertices around the stem below ``stem_fine_top``.
        stem_step: Ring spacing (m) below ``stem_fine_top``.
        stem_fine_top: Arc length (m) where the fine part ends.
        stem_around_upper: Vertices around the stem above.
        stem_step_upper: Ring spacing (m) above.
        branch_around: Vertices around a first-order branch.
        branch_step: Ring spacing (m) along branches.
        twig_around: Vertices around a twig.
        ground_step: Grid spacing (m) of the terrain mesh.
    """

    stem_around: int = 384
    stem_step: float = 0.015
    stem_fine_top: float = 3.0
    stem_around_upper: int = 192
    stem_step_upper: float = 0.05
    branch_around: int = 32
    branch_step: float = 0.05
    twig_around: int = 12
    ground_step: float = 0.25

    def __post_init__(self) -> None:
        if self.stem_around % self.stem_around_upper:
            raise ValueError("stem_around must be a multiple of stem_around_upper (to stitch the two parts)")
        if min(self.stem_step, self.stem_step_upper, self.branch_step, self.ground_step) <= 0:
            raise ValueError("mesh steps must be positive (metres)")
        if min(self.stem_around_upper, self.branch_around, self.twig_around) < 3:
            raise ValueError("at least 3 vertices around")


def _ring_triangles(n_rings: int, n_around: int, start: int = 0) -> npt.NDArray[np.int64]:
    """Quads between consecutive closed rings of ``n_around`` vertices each,
    ring ``i`` vertex ``j`` at ``start + i n_around + j``; outward-facing when
    the angle runs counter-clockwise about the direction of increasing ring."""
    i = np.arange(n_rings - 1)[:, None]
    j = np.arange(n_around)[None, :]
    a = start + i * n_around + j
    b = start + i * n_around + (j + 1) % n_around
    c, d = a + n_around, b + n_around
    return np.stack([np.stack([a, b, d], -1), np.stack([a, d, c], -1)], axis=2).reshape(-1, 3)


def _stitch_triangles(fine: int, n_fine: int, coarse: int, n_coarse: int) -> npt.NDArray[np.int64]:
    """Triangles joining a fine ring to the next, coarser ring whose vertex
    ``j`` coincides in angle with fine vertex ``m j`` (``m = n_fine / n_coarse``):
    a watertight seam."""
    m = n_fine // n_coarse
    j = np.arange(n_coarse)
    i = np.arange(m)
    fa = fine + (m * j[:, None] + i[None, :]) % n_fine
    fb = fine + (m * j[:, None] + i[None, :] + 1) % n_fine
    fan = np.stack([fa, fb, np.broadcast_to(coarse + j[:, None], fa.shape)], -1).reshape(-1, 3)
    closing = np.stack([fine + (m * (j + 1)) % n_fine, coarse + (j + 1) % n_coarse, coarse + j], -1)
    return np.concatenate([fan, closing])


def _cap_triangles(ring: int, n_around: int, apex: int) -> npt.NDArray[np.int64]:
    """A fan closing the ring starting at vertex ``ring`` onto vertex ``apex``."""
    j = np.arange(n_around)
    return np.stack([ring + j, ring + (j + 1) % n_around, np.full(n_around, apex)], -1)


# --------------------------------------------------------------------------
# Axes: curves by arc length with a twist-free-enough frame


def _rotate(w: FloatArray, vec: FloatArray) -> FloatArray:
    """Rotates ``vec`` (3,) by the tilt vectors ``w`` (n, 2): by ``|w|`` about
    the horizontal axis ``ez x w``, the rotation taking ez to the direction
    leaning ``|w|`` radians towards azimuth ``atan2(wy, wx)``."""
    ang = np.hypot(w[:, 0], w[:, 1])
    safe = np.where(ang > 0, ang, 1.0)
    kx, ky = -w[:, 1] / safe, w[:, 0] / safe
    k = np.stack([kx, ky, np.zeros_like(kx)], -1)
    c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]
    v = np.broadcast_to(vec, k.shape)
    return v * c + np.cross(k, v) * s + k * np.sum(k * v, -1, keepdims=True) * (1 - c)


class _Axis:
    """A curve parametrised by arc length ``s`` in ``[s_min, s_max]``,
    defined by its tilt vector ``w(s)`` (its tangent leans ``|w|`` radians
    from vertical towards azimuth ``atan2(wy, wx)``), with ``point(0) = origin``.

    Positions integrate the tangent by Simpson's rule on a 2 mm grid and are
    read by cubic Hermite interpolation (errors ~1e-12 m for the gentle
    curvatures of stems and branches). The frame ``(u, v)`` at ``s`` is ex, ey
    rotated with the tangent, so a vertical stem's local x, y are east, north.
    """

    def __init__(self, origin: FloatArray, tilt: Callable[[FloatArray], FloatArray], s_min: float, s_max: float):
        self.tilt = tilt
        self.s_min, self.s_max = float(s_min), float(s_max)
        step = 0.002
        lo = np.linspace(s_min, 0.0, max(2, math.ceil(-s_min / step) + 1)) if s_min < 0 else np.zeros(1)
        hi = np.linspace(0.0, s_max, max(2, math.ceil(s_max / step) + 1))
        self._s = np.concatenate([lo[:-1], hi]) if s_min < 0 else hi
        t = self.tangent(self._s)
        tm = self.tangent(0.5 * (self._s[:-1] + self._s[1:]))
        h = np.diff(self._s)[:, None]
        p = np.concatenate([np.zeros((1, 3)), np.cumsum(h / 6 * (t[:-1] + 4 * tm + t[1:]), axis=0)])
        zero = int(np.searchsorted(self._s, 0.0))
        self._p = p - p[zero] + np.asarray(origin, dtype=float)
        self._t = t

    def tangent(self, s: npt.ArrayLike) -> FloatArray:
        s = np.atleast_1d(np.asarray(s, dtype=float))
        return _rotate(self.tilt(s), np.array([0.0, 0.0, 1.0]))

    def point(self, s: npt.ArrayLike) -> FloatArray:
        s = np.atleast_1d(np.asarray(s, dtype=float))
        g = self._s
        k = np.clip(np.searchsorted(g, s, side="right") - 1, 0, len(g) - 2)
        h = (g[k + 1] - g[k])[:, None]
        x = (s - g[k])[:, None] / h
        x2, x3 = x * x, x * x * x
        return (
            (2 * x3 - 3 * x2 + 1) * self._p[k]
            + (x3 - 2 * x2 + x) * h * self._t[k]
            + (-2 * x3 + 3 * x2) * self._p[k + 1]
            + (x3 - x2) * h * self._t[k + 1]
        )

    def frame(self, s: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(point, tangent, u, v)``, each ``(n, 3)``."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        w = self.tilt(s)
        return (
            self.point(s),
            _rotate(w, np.array([0.0, 0.0, 1.0])),
            _rotate(w, np.array([1.0, 0.0, 0.0])),
            _rotate(w, np.array([0.0, 1.0, 0.0])),
        )


# --------------------------------------------------------------------------
# Stem


def _bark_terms(seed: int, n: int, max_harmonic: int, rms: float) -> tuple[np.ndarray, ...]:
    """Random bark: ``n`` terms ``a cos(k theta + m s + phi)`` with integer
    ``k`` in ``[6, max_harmonic]`` (ridges a few cm wide around the stem),
    vertical wavelengths 0.15-0.8 m either way (ridges run obliquely and
    fade), amplitudes falling as ``k^-1/2``, scaled to ``rms`` metres."""
    rng = np.random.default_rng(seed)
    k = rng.integers(6, max_harmonic + 1, n)
    m = 2 * np.pi / rng.uniform(0.15, 0.8, n) * rng.choice([-1.0, 1.0], n)
    phi = rng.uniform(0, 2 * np.pi, n)
    a = rng.rayleigh(1.0, n) / np.sqrt(k)
    a *= rms / math.sqrt(np.sum(a * a) / 2) if rms > 0 else 0.0
    return k, m, phi, a


class _SectionRadius:
    """``r(theta)`` of a stem's cross-section at arc length ``s``; evaluates
    on the equispaced truth polygon by FFT (the bark is a trigonometric
    polynomial), the same function to rounding, at ~1/20 of the cost."""

    def __init__(self, stem: Stem, s: float):
        self.stem, self.s = stem, float(s)

    def __call__(self, theta: npt.ArrayLike) -> FloatArray:
        t = np.asarray(theta, dtype=float)
        return self.stem.section_radius(t, np.full_like(t, self.s))

    def on_grid(self, n: int) -> FloatArray:
        t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
        st = self.stem
        base = st._shape_radius(t, np.full_like(t, self.s))
        k, m, phi, a = st._bark
        if not len(k) or st.bark_amplitude <= 0:
            return base
        if 2 * int(k.max()) >= n:  # the FFT would alias; evaluate directly
            return base + st._bark_radius(t, np.full_like(t, self.s))
        coef = np.zeros(n // 2 + 1, dtype=complex)
        np.add.at(coef, k, a * np.exp(1j * (m * self.s + phi)))
        bark = np.fft.irfft(coef * (n / 2), n)
        return base + bark * st._bark_fade(np.asarray(self.s))


class _StemOutline(Outline):
    """An :class:`Outline` whose dense truth polygon is sampled by FFT."""

    def polygon(self, n: int = DENSE) -> FloatArray:
        on_grid = getattr(self.radius, "on_grid", None)
        if on_grid is None:
            return super().polygon(n)
        t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
        r = on_grid(n)
        return np.c_[self.centre[0] + r * np.cos(t), self.centre[1] + r * np.sin(t)]


@dataclass(frozen=True)
class Stem:
    """A stem: axis, taper, cross-section shape and bark.

    The axis starts at the ground point ``(x, y, z)`` (``s = 0``) and runs
    ``length`` metres of arc; it continues straight ``below_ground`` metres
    under the ground so a mesh on sloping or rough terrain leaves no gap. Its
    tangent leans ``lean_deg`` from vertical towards ``lean_azimuth_deg`` at
    the base, recovering ``lean_recovery`` of that lean linearly by the top (a
    crooked stem turning back up); ``sweep`` bows it sideways by about that
    many metres at mid-length towards ``sweep_azimuth_deg``.

    The cross-section perpendicular to the axis at ``s`` is, in polar form
    around the axis in the local frame (u, v) of :meth:`frame_at`::

        r(theta, s) = R(s) [E(theta) (1 + sum_k a_k cos(k (theta - p_k))) + B(theta, s)]
                      + bark(theta, s)

    ``R`` the taper (``radius`` at breast height), ``E`` an ellipse of unit
    area-radius, ``lobes`` the Fourier harmonics (lobed with ``k`` 2-6,
    fluted with ``k`` ~10-20 and small ``a``), ``B`` buttresses (Gaussian
    flanges of ``buttress_reach`` R at the ground decaying as
    ``(1 - s/buttress_height)^3``) and ``bark`` random ridges of
    ``bark_amplitude`` metres rms.

    Attributes:
        x, y, z: Base on the ground (m).
        length: Axis arc length from the ground to the tip (m).
        radius: Taper scale: ``R(1.3)`` (m); the true DBH follows from the
            whole outline (:meth:`outline_at`).
        taper_exponent: ``R`` falls as ``(1 - s/length)^p``.
        butt_swell: Extra relative radius at the ground, decaying over ~0.5 m.
        tip_radius: Radius at the tip (m).
        taper: Optional ``R(s)`` (m) replacing the built-in profile.
        lean_deg, lean_azimuth_deg: Lean of the base from vertical and its direction.
        lean_recovery: Fraction of the lean recovered by the top (0 straight).
        sweep: Sideways bow (m) at mid-length; sweep_azimuth_deg its direction.
        eccentricity: Of the elliptic part (0 circle); ellipse_angle_deg the
            major axis in the local frame.
        lobes: ``(k, amplitude, phase_deg)`` harmonics, amplitude relative to R.
        buttresses: Number of buttresses; buttress_reach (relative to R),
            buttress_width_deg (full width at half height), buttress_height
            (m, where they vanish), buttress_phase_deg (first one's angle).
        bark_amplitude: RMS bark roughness (m); bark_seed, bark_terms,
            bark_max_harmonic shape it.
        below_ground: Axis length under the ground (m).
    """

    x: float
    y: float
    z: float
    length: float
    radius: float
    taper_exponent: float = 0.8
    butt_swell: float = 0.08
    tip_radius: float = 0.01
    taper: Callable[[FloatArray], FloatArray] | None = field(default=None, repr=False)
    lean_deg: float = 0.0
    lean_azimuth_deg: float = 0.0
    lean_recovery: float = 0.0
    sweep: float = 0.0
    sweep_azimuth_deg: float = 0.0
    eccentricity: float = 0.0
    ellipse_angle_deg: float = 0.0
    lobes: tuple[tuple[int, float, float], ...] = ()
    buttresses: int = 0
    buttress_reach: float = 0.4
    buttress_width_deg: float = 30.0
    buttress_height: float = 1.5
    buttress_phase_deg: float = 0.0
    bark_amplitude: float = 0.0015
    bark_seed: int = 0
    bark_terms: int = 48
    bark_max_harmonic: int = 64
    below_ground: float = 0.3

    def __post_init__(self) -> None:
        if self.length <= BREAST_HEIGHT:
            raise ValueError(f"stem length must exceed breast height {BREAST_HEIGHT} m, got {self.length}")
        if self.radius <= 0 or self.tip_radius <= 0:
            raise ValueError("stem radii must be positive (metres)")
        if not 0 <= self.eccentricity < 1:
            raise ValueError("eccentricity must be in [0, 1)")

    # -- axis -------------------------------------------------------------

    def _tilt(self, s: FloatArray) -> FloatArray:
        sc = np.clip(s, 0.0, self.length)
        lean = math.radians(self.lean_deg) * (1.0 - self.lean_recovery * sc / self.length)
        a = math.radians(self.lean_azimuth_deg)
        bow = self.sweep * math.pi / self.length * np.cos(math.pi * sc / self.length)
        b = math.radians(self.sweep_azimuth_deg)
        return np.stack([lean * math.cos(a) + bow * math.cos(b), lean * math.sin(a) + bow * math.sin(b)], -1)

    @cached_property
    def axis(self) -> _Axis:
        """The stem axis (arc length from ``-below_ground`` to ``length``)."""
        return _Axis(np.array([self.x, self.y, self.z]), self._tilt, -self.below_ground, self.length)

    def frame_at(self, s: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(point, tangent, u, v)`` at arc length ``s`` (each ``(3,)``): local
        ``(x, y)`` of :meth:`outline_at` maps to ``point + x u + y v``."""
        p, t, u, v = self.axis.frame(s)
        return p[0], t[0], u[0], v[0]

    def point_at(self, s: npt.ArrayLike) -> FloatArray:
        """Axis points ``(n, 3)`` at arc lengths ``s`` (m)."""
        return self.axis.point(s)

    # -- radius -----------------------------------------------------------

    def radius_at(self, s: npt.ArrayLike) -> FloatArray:
        """The taper ``R(s)`` (m) before shape and bark."""
        s = np.asarray(s, dtype=float)
        if self.taper is not None:
            return np.asarray(self.taper(s), dtype=float)
        L = self.length

        def g(u: FloatArray) -> FloatArray:
            u = np.clip(u, 0.0, L)
            return (1.0 - u / L) ** self.taper_exponent + self.butt_swell * np.exp(-u / 0.5)

        return self.tip_radius + (self.radius - self.tip_radius) * g(s) / g(np.asarray(BREAST_HEIGHT))

    @cached_property
    def _ellipse(self) -> Callable[[FloatArray], FloatArray]:
        q = (1.0 - self.eccentricity**2) ** 0.25  # semi-axes 1/q, q: unit area-radius
        return ellipse(1.0 / q, q, math.radians(self.ellipse_angle_deg)).radius

    def _shape_radius(self, theta: FloatArray, s: FloatArray) -> FloatArray:
        rel = self._ellipse(theta) if self.eccentricity > 0 else np.ones_like(theta)
        if self.lobes:
            lob = np.ones_like(theta)
            for k, amp, ph in self.lobes:
                lob = lob + amp * np.cos(k * (theta - math.radians(ph)))
            rel = rel * lob
        if self.buttresses:
            sc = np.clip(s, 0.0, None)
            decay = np.clip(1.0 - sc / self.buttress_height, 0.0, None) ** 3
            sigma = math.radians(self.buttress_width_deg) / 2.3548
            flange = np.zeros_like(theta)
            for b in range(self.buttresses):
                # uneven spacing: real buttresses are not a regular star
                c = math.radians(self.buttress_phase_deg) + 2 * math.pi * b / self.buttresses + 0.3 * math.sin(2.1 * b)
                d = np.mod(theta - c + math.pi, 2 * math.pi) - math.pi
                flange = flange + np.exp(-0.5 * (d / sigma) ** 2)
            rel = rel + self.buttress_reach * decay * flange
        return self.radius_at(s) * rel

    @cached_property
    def _bark(self) -> tuple[np.ndarray, ...]:
        return _bark_terms(self.bark_seed, self.bark_terms, self.bark_max_harmonic, self.bark_amplitude)

    def _bark_fade(self, s: FloatArray) -> FloatArray:
        # thin tops carry finer bark: keep the ridges small against the radius
        return np.clip(self.radius_at(s) / 0.05, 0.0, 1.0)

    def _bark_radius(self, theta: FloatArray, s: FloatArray) -> FloatArray:
        k, m, phi, a = self._bark
        out = np.zeros(np.broadcast(theta, s).shape)
        for kj, mj, pj, aj in zip(k, m, phi, a):
            out += aj * np.cos(kj * theta + mj * s + pj)
        return out * self._bark_fade(s)

    def section_radius(self, theta: npt.ArrayLike, s: npt.ArrayLike) -> FloatArray:
        """Radius (m) of the cross-section at arc length ``s`` towards local
        polar angle ``theta`` (rad), vectorised with broadcasting."""
        theta, s = np.broadcast_arrays(np.asarray(theta, float), np.asarray(s, float))
        r = self._shape_radius(theta, s)
        if self.bark_amplitude > 0:
            r = r + self._bark_radius(theta, s)
        return r

    def outline_at(self, s: float) -> Outline:
        """The true cross-section perpendicular to the axis at arc length
        ``s`` (m), centred at (0, 0) in the local frame of :meth:`frame_at`."""
        return _StemOutline(f"stem s={s:g}", _SectionRadius(self, s))

    # -- mesh -------------------------------------------------------------

    def ring_positions(self, res: MeshResolution) -> tuple[FloatArray, FloatArray]:
        """Arc lengths of the fine and the coarse rings (m); the fine set
        holds breast height and every 0.5 m section exactly."""
        fine_top = min(res.stem_fine_top, self.length)
        fine = np.arange(-self.below_ground, fine_top, res.stem_step)
        keys = np.arange(0.5, fine_top, 0.5)
        keys = np.union1d(keys, [BREAST_HEIGHT] if BREAST_HEIGHT < fine_top else [])
        gap = np.min(np.abs(fine[:, None] - keys[None, :]), axis=1) if len(keys) else np.full(len(fine), np.inf)
        fine = np.union1d(fine[gap > 0.3 * res.stem_step], keys)
        fine = np.union1d(fine, [fine_top])
        if fine_top >= self.length:
            return fine, np.zeros(0)
        n = max(1, math.ceil((self.length - fine_top) / res.stem_step_upper))
        coarse = np.linspace(fine_top, self.length, n + 1)[1:]
        return fine, coarse

    def mesh(self, res: MeshResolution = MeshResolution(), tree_id: int = -1) -> Mesh:
        """The stem surface: rings of :meth:`outline_at` (vertex ``j`` of a
        ring at local angle ``2 pi j / n``), closed at the tip."""
        fine, coarse = self.ring_positions(res)
        parts_v, parts_t = [], []
        start = 0
        for s, n in ((fine, res.stem_around), (coarse, res.stem_around_upper)):
            if not len(s):
                continue
            theta = np.linspace(0, 2 * np.pi, n, endpoint=False)
            r = self.section_radius(theta[None, :], s[:, None])
            p, _, u, v = self.axis.frame(s)
            x, y = r * np.cos(theta), r * np.sin(theta)
            parts_v.append((p[:, None, :] + x[..., None] * u[:, None, :] + y[..., None] * v[:, None, :]).reshape(-1, 3))
            parts_t.append(_ring_triangles(len(s), n, start))
            if start:  # stitch the last fine ring to the first coarse one
                parts_t.append(_stitch_triangles(start - res.stem_around, res.stem_around, start, n))
            start += len(s) * n
            last_n = n
        apex = start
        parts_v.append(self.axis.point(self.length))
        parts_t.append(_cap_triangles(apex - last_n, last_n, apex))
        tri = np.concatenate(parts_t)
        return Mesh(np.concatenate(parts_v), tri, STEM, tree_id, 0)


# --------------------------------------------------------------------------
# Branches


@dataclass(frozen=True)
class Branch:
    """A branch of a stem (first order) or of a branch (a twig).

    Its axis leaves the parent's axis at arc length ``position`` of the
    parent, at ``included_angle_deg`` to the parent's tangent, on the side
    of compass azimuth ``azimuth_deg``; it runs straight for
    ``straight_fraction`` of its length, then bends upwards in its vertical
    plane by ``bend_deg`` in total (uniform curvature), never closer to
    vertical than ``min_zenith_deg``. Cross-sections are circles of radius
    ``tip + (base - tip) (1 - sigma/length)^taper_exponent`` at arc length
    sigma from the parent's axis.

    Attributes:
        position: Insertion, arc length along the parent's axis (m).
        azimuth_deg: Compass direction the branch heads to.
        included_angle_deg: Angle between parent tangent and branch at the base.
        length: Axis arc length from the parent's axis to the tip (m).
        base_diameter: Diameter at the parent's axis (m); the truth reports
            the diameter :data:`BRANCH_BASE_OFFSET` beyond the parent's surface.
        taper_exponent, tip_diameter: The taper.
        bend_deg, straight_fraction, min_zenith_deg: The upward curvature.
        twigs: Second-order branches on this one.
    """

    position: float
    azimuth_deg: float
    included_angle_deg: float
    length: float
    base_diameter: float
    taper_exponent: float = 0.7
    tip_diameter: float = 0.01
    bend_deg: float = 15.0
    straight_fraction: float = 0.3
    min_zenith_deg: float = 15.0
    twigs: tuple[Branch, ...] = ()

    def __post_init__(self) -> None:
        if self.length <= 0 or self.base_diameter <= 0:
            raise ValueError("branch length and base diameter must be positive (metres)")
        if not 0 < self.included_angle_deg < 180:
            raise ValueError("included angle must be in (0, 180) degrees")


class _Tube:
    """A branch placed in the world: axis, circular sections, parentage."""

    def __init__(self, spec: Branch, base: FloatArray, parent_tangent: FloatArray, part_id: int, order: int):
        self.spec, self.part_id, self.order = spec, part_id, order
        t = parent_tangent / np.linalg.norm(parent_tangent)
        az = math.radians(spec.azimuth_deg)
        h = np.array([math.cos(az), math.sin(az), 0.0])
        n = h - np.dot(h, t) * t
        if np.linalg.norm(n) < 1e-9:  # heading along the parent: any side will do
            n = np.cross(t, [1.0, 0.0, 0.0]) if abs(t[0]) < 0.9 else np.cross(t, [0.0, 1.0, 0.0])
        n /= np.linalg.norm(n)
        g = math.radians(spec.included_angle_deg)
        d0 = math.cos(g) * t + math.sin(g) * n
        self.direction0 = d0
        self.included_angle_deg = math.degrees(math.acos(float(np.clip(np.dot(d0, t), -1, 1))))
        zen0 = math.acos(float(np.clip(d0[2], -1, 1)))
        hor = np.hypot(d0[0], d0[1])
        eh = d0[:2] / hor if hor > 1e-9 else h[:2]
        L = spec.length
        l0 = spec.straight_fraction * L
        bend = math.radians(spec.bend_deg)
        floor = min(zen0, math.radians(spec.min_zenith_deg))

        def tilt(sig: FloatArray) -> FloatArray:
            f = np.clip((sig - l0) / max(L - l0, 1e-9), 0.0, 1.0)
            zen = np.maximum(zen0 - bend * f, floor)
            return zen[:, None] * eh[None, :]

        self.axis = _Axis(base, tilt, 0.0, L)

    def radius_at(self, sig: npt.ArrayLike) -> FloatArray:
        sp = self.spec
        u = np.clip(np.asarray(sig, dtype=float) / sp.length, 0.0, 1.0)
        return 0.5 * sp.tip_diameter + 0.5 * (sp.base_diameter - sp.tip_diameter) * (1.0 - u) ** sp.taper_exponent

    def mesh(self, n_around: int, step: float, tree_id: int) -> Mesh:
        L = self.spec.length
        sig = np.linspace(0.0, L, max(2, math.ceil(L / step) + 1))
        theta = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
        p, _, u, v = self.axis.frame(sig)
        r = self.radius_at(sig)[:, None]
        x, y = r * np.cos(theta), r * np.sin(theta)
        vert = (p[:, None, :] + x[..., None] * u[:, None, :] + y[..., None] * v[:, None, :]).reshape(-1, 3)
        nv = len(vert)
        tri = np.concatenate([_ring_triangles(len(sig), n_around), _cap_triangles(nv - n_around, n_around, nv)])
        return Mesh(np.vstack([vert, p[-1:]]), tri, BRANCH, tree_id, self.part_id)


# --------------------------------------------------------------------------
# Leaves


def _leaf_quads(
    centres: FloatArray, sizes: FloatArray, rng: np.random.Generator
) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    """Diamond leaves (two triangles each, ``size`` long and half as wide)
    at ``centres``, facing mostly upwards."""
    n = len(centres)
    normal = rng.normal(0.0, 1.0, (n, 3)) + np.array([0.0, 0.0, 1.2])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    ref = rng.normal(0.0, 1.0, (n, 3))
    a = np.cross(normal, ref)
    a /= np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-12)
    b = np.cross(normal, a)
    half = 0.5 * sizes[:, None]
    v = np.stack([centres + a * half, centres + b * half * 0.5, centres - a * half, centres - b * half * 0.5], 1)
    base = 4 * np.arange(n)[:, None]
    tri = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]], axis=1).reshape(-1, 3)
    return v.reshape(-1, 3), tri


# --------------------------------------------------------------------------
# Tree


@dataclass(frozen=True)
class Tree:
    """A stem with its branches and leaves.

    Leaves are diamonds :attr:`leaf_size` long scattered (Gaussian,
    :attr:`leaf_spread` metres) around the outer :attr:`leafy_fraction` of
    each first-order branch, around each whole twig, and around the top
    metre of the stem, :attr:`leaf_density` of them per metre of leafy axis.

    Attributes:
        tree_id: Identifier carried by the mesh and the truth.
        stem: The stem.
        branches: First-order branches (part ids 1..n in this order; twigs
            follow, numbered after all first-order branches).
        leaf_density: Leaves per metre of leafy axis (0: leafless).
        leaf_size: Range of leaf lengths (m).
        leaf_spread: Standard deviation of leaf offsets from the axis (m),
            Gaussian clipped at two of them.
        leafy_fraction: Outer fraction of a first-order branch that bears leaves.
        seed: Seed of the leaves' placement.
        resolution: Mesh resolution.
    """

    tree_id: int
    stem: Stem
    branches: tuple[Branch, ...] = ()
    leaf_density: float = 300.0
    leaf_size: tuple[float, float] = (0.05, 0.10)
    leaf_spread: float = 0.2
    leafy_fraction: float = 0.5
    seed: int = 0
    resolution: MeshResolution = field(default_factory=MeshResolution)

    @cached_property
    def tubes(self) -> list[_Tube]:
        """First-order branches then twigs, placed in the world."""
        first: list[_Tube] = []
        for k, b in enumerate(self.branches, start=1):
            s = float(np.clip(b.position, 0.0, self.stem.length))
            p, t, _, _ = self.stem.frame_at(s)
            first.append(_Tube(b, p, t, k, 1))
        twigs: list[_Tube] = []
        pid = len(first) + 1
        for parent in first:
            for tw in parent.spec.twigs:
                sig = float(np.clip(tw.position, 0.0, parent.spec.length))
                p, t, _, _ = parent.axis.frame(sig)
                twigs.append(_Tube(tw, p[0], t[0], pid, 2))
                pid += 1
        return first + twigs

    @cached_property
    def _leaves(self) -> Mesh:
        if self.leaf_density <= 0:
            return Mesh.empty()
        rng = np.random.default_rng(self.seed)
        axes: list[tuple[Callable[[FloatArray], FloatArray], float, float, int]] = []
        top = max(0.0, self.stem.length - 1.0)
        axes.append((self.stem.point_at, top, self.stem.length, 0))
        for tb in self.tubes:
            L = tb.spec.length
            lo = (1.0 - self.leafy_fraction) * L if tb.order == 1 else 0.3 * L
            axes.append((tb.axis.point, lo, L, tb.part_id))
        centres, parts = [], []
        for point, lo, hi, pid in axes:
            n = int(rng.poisson(self.leaf_density * (hi - lo)))
            if n == 0:
                continue
            # clipped at 2 sigma so no stray leaf sets the tree's height or crown width
            off = np.clip(rng.normal(0.0, 1.0, (n, 3)), -2.0, 2.0) * self.leaf_spread
            c = point(rng.uniform(lo, hi, n)) + off
            centres.append(c)
            parts.append(np.full(n, pid))
        if not centres:
            return Mesh.empty()
        c = np.concatenate(centres)
        sizes = rng.uniform(*self.leaf_size, len(c))
        v, tri = _leaf_quads(c, sizes, rng)
        return Mesh(v, tri, LEAF, self.tree_id, np.repeat(np.concatenate(parts), 2))

    @cached_property
    def _mesh(self) -> Mesh:
        res = self.resolution
        parts = [self.stem.mesh(res, self.tree_id)]
        for tb in self.tubes:
            n = res.branch_around if tb.order == 1 else res.twig_around
            parts.append(tb.mesh(n, res.branch_step, self.tree_id))
        parts.append(self._leaves)
        return concat(parts)

    def mesh(self) -> Mesh:
        """The whole tree (stem, branches, twigs, leaves), cached."""
        return self._mesh

    def first_order(self, part_id: npt.ArrayLike) -> npt.NDArray[np.int32]:
        """The first-order branch each part belongs to: 0 for the stem, ``k``
        for branch ``k``, its twigs and their leaves, -1 for anything else.

        Tells which true branch a traced one followed, from the ``part_id``
        of the scanned points it holds.

        Example:
            >>> import numpy as np
            >>> from vdt.synthetic import Branch, Stem, Tree
            >>> twig = Branch(0.5, 0.0, 40.0, 0.3, 0.01)
            >>> tree = Tree(0, Stem(0.0, 0.0, 0.0, 6.0, 0.2), (Branch(3.0, 0.0, 45.0, 1.5, 0.05, twigs=(twig,)),
            ...                                              Branch(4.0, 180.0, 45.0, 1.5, 0.05)))
            >>> tree.first_order(np.array([0, 1, 2, 3, -1, 9])).tolist()  # part 3 is branch 1's twig
            [0, 1, 2, 1, -1, -1]
        """
        # part ids: the stem, branches 1..n, then each branch's twigs in turn
        lookup = np.concatenate([np.arange(len(self.branches) + 1)]
                                + [np.full(len(b.twigs), k) for k, b in enumerate(self.branches, start=1)])
        p = np.asarray(part_id, dtype=np.int64)
        inside = (p >= 0) & (p < len(lookup))
        return np.where(inside, lookup[np.clip(p, 0, len(lookup) - 1)], -1).astype(np.int32)

    # -- truth ------------------------------------------------------------

    def _exit_sigma(self, tb: _Tube) -> float:
        """Arc length where a first-order branch's axis leaves the stem
        surface, found on a 1 mm grid in the stem frame at the insertion."""
        sig = np.arange(0.0, min(tb.spec.length, 2.0), 0.001)
        s0 = float(np.clip(tb.spec.position, 0.0, self.stem.length))
        p0, t, u, v = self.stem.frame_at(s0)
        d = tb.axis.point(sig) - p0
        x, y, a = d @ u, d @ v, d @ t
        r = self.stem.section_radius(np.arctan2(y, x), np.clip(s0 + a, 0.0, self.stem.length))
        out = np.nonzero(np.hypot(x, y) > r)[0]
        return float(sig[out[0]]) if len(out) else float(sig[-1])

    def branch_bases(self) -> list[dict[str, Any]]:
        """Per first-order branch: its true base section (a circle)
        :data:`BRANCH_BASE_OFFSET` beyond the stem surface, length and
        included angle."""
        rows = []
        for tb in self.tubes:
            if tb.order != 1:
                continue
            sig = min(self._exit_sigma(tb) + BRANCH_BASE_OFFSET, 0.5 * tb.spec.length)
            r = float(tb.radius_at(sig))
            c, t = tb.axis.point(sig)[0], tb.axis.tangent(sig)[0]
            rows.append({
                "part_id": tb.part_id,
                "s": sig,
                "x": c[0], "y": c[1], "z": c[2],
                "tx": t[0], "ty": t[1], "tz": t[2],
                # a circle: closed forms, which its Outline reproduces to 1e-10
                "area": math.pi * r * r,
                "girth_diameter": 2 * r,
                "area_diameter": 2 * r,
                "length": tb.spec.length,
                "included_angle": tb.included_angle_deg,
                "insertion_height": float(self.stem.point_at(tb.spec.position)[0, 2] - self.stem.z),
            })
        return rows

    def sections(self, step: float = 0.5) -> Any:
        """True cross-sections as a :class:`pandas.DataFrame`: the DBH section
        at ``s = 1.3`` (``kind="dbh"``), stem rows at
        ``s = step, 2 step, ...`` up to the stem top (``kind="stem"``,
        ``part_id`` 0, centre = the axis point, i.e. the outline's polar
        centre), then one row per first-order branch base
        (``kind="branch_base"``, ``s`` the arc length along the branch from
        the stem axis, with ``length`` and ``included_angle`` in degrees).
        ``tx, ty, tz`` is the unit axis tangent there: the section is the
        cut perpendicular to it through ``x, y, z``."""
        import pandas as pd

        rows = []
        heights = [(float(s), "stem") for s in np.arange(step, self.stem.length + 1e-9, step)]
        # The DBH section too (kind "dbh"), so a benchmark can cut it like the others.
        for s, kind in [(BREAST_HEIGHT, "dbh")] + heights:
            o = self.stem.outline_at(s)
            c, t = self.stem.point_at(s)[0], self.stem.axis.tangent(s)[0]
            rows.append({
                "tree_id": self.tree_id, "kind": kind, "part_id": 0, "s": s,
                "x": c[0], "y": c[1], "z": c[2], "tx": t[0], "ty": t[1], "tz": t[2],
                "area": o.area, "girth_diameter": o.tape_diameter, "area_diameter": o.area_diameter,
                "length": np.nan, "included_angle": np.nan,
            })
        for b in self.branch_bases():
            b.pop("insertion_height")
            rows.append({"tree_id": self.tree_id, "kind": "branch_base", **b})
        return pd.DataFrame(rows)

    def truth(self) -> dict[str, Any]:
        """Per-tree truth (metres, degrees, cubic metres).

        - ``x, y, z``: stem base on the ground.
        - ``dbh``: tape diameter (convex-hull girth / pi) of the true outline
          at ``s = 1.3`` m along the axis; ``dbh_area`` its area-equivalent
          diameter; ``dbh_perimeter`` perimeter / pi.
        - ``height``: highest point of the tree mesh above ``z``.
        - ``crown_width_ns`` / ``crown_width_ew``: extent along y / x of
          branch, twig and leaf vertices; ``crown_volume`` their convex hull.
        - ``n_branches``, ``branch_length_mean`` (axis arc length from the
          stem axis), ``included_angle_mean`` (between stem tangent and
          branch base direction) over first-order branches.
        - ``tilt``: angle from vertical of the chord from the base to the
          axis point at 1.3 m (equal to ``lean_deg`` for a straight stem),
          ``tilt_azimuth`` its direction; ``tilt_top``: of the chord base to tip.
        - ``crown_base_height``: height above ``z`` of the lowest first-order
          branch's insertion on the stem axis (NaN without branches).
        - ``stem_volume``: the stem's volume, its true cross-sections'
          areas integrated along the axis from the ground to its top
          (Simpson's rule on sections at most 0.5 m apart: within 0.03 %
          of a 1 cm integration on the rubber presets; the sum of
          :meth:`sections`' areas times 0.5 m leaves out the bottom quarter
          metre and reads 4 to 9 % short).
        """
        from scipy.integrate import simpson
        from scipy.spatial import ConvexHull

        st = self.stem
        o = st.outline_at(BREAST_HEIGHT)
        base = np.array([st.x, st.y, st.z])

        def zenith(p: FloatArray) -> tuple[float, float]:
            d = p - base
            return (
                math.degrees(math.atan2(math.hypot(d[0], d[1]), d[2])),
                math.degrees(math.atan2(d[1], d[0])) % 360.0,
            )

        tilt, tilt_az = zenith(st.point_at(BREAST_HEIGHT)[0])
        n_sec = int(math.ceil(st.length / 0.5)) + 1
        along = np.linspace(0.0, st.length, n_sec + (n_sec % 2 == 0))  # an odd count, for Simpson's rule
        stem_volume = float(simpson([st.outline_at(float(v)).area for v in along], x=along))
        tilt_top, _ = zenith(st.point_at(st.length)[0])
        m = self.mesh()
        crown_tri = (m.label == BRANCH) | (m.label == LEAF)
        crown = m.vertices[np.unique(m.triangles[crown_tri])] if crown_tri.any() else np.zeros((0, 3))
        first = [tb for tb in self.tubes if tb.order == 1]
        if len(crown) >= 4:
            lo, hi = crown.min(axis=0), crown.max(axis=0)
            ns, ew = float(hi[1] - lo[1]), float(hi[0] - lo[0])
            volume = float(ConvexHull(crown).volume)
        else:
            ns = ew = volume = 0.0
        return {
            "tree_id": self.tree_id,
            "x": st.x, "y": st.y, "z": st.z,
            "dbh": o.tape_diameter,
            "dbh_area": o.area_diameter,
            "dbh_perimeter": o.perimeter / math.pi,
            "height": float(m.vertices[:, 2].max() - st.z),
            "stem_length": st.length,
            "stem_volume": stem_volume,
            "crown_width_ns": ns,
            "crown_width_ew": ew,
            "crown_volume": volume,
            "n_branches": len(first),
            "branch_length_mean": float(np.mean([tb.spec.length for tb in first])) if first else math.nan,
            "included_angle_mean": float(np.mean([tb.included_angle_deg for tb in first])) if first else math.nan,
            "tilt": tilt,
            "tilt_azimuth": tilt_az,
            "tilt_top": tilt_top,
            "crown_base_height": (
                float(min(st.point_at(tb.spec.position)[0, 2] for tb in first) - st.z) if first else math.nan
            ),
        }
