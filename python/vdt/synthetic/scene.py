"""Virtual forest plots: trees on rough sloping ground, with ground truth.

:func:`plot` builds a :class:`Scene` of rubber trees (*Hevea brasiliensis*)
like the seed paper's three plots (Section 2.1, Table 2): ten trees of
5, 10 or 20 years in a narrow-wide-row planting, on terrain with a slope and
smooth bumps, optionally with understory clutter. The scene's triangle mesh
(:meth:`Scene.mesh`) is what a scanner ray-casts; its truth
(:meth:`Scene.truth_trees`, :meth:`Scene.truth_sections`) is exact.

**Layout.** The paper plants "in a narrow-wide-row planting pattern (2 m by
4 m)". We read it as: trees 2 m apart along rows that run north-south (y),
and rows alternately 2 m (the narrow row) and 4 m (the wide alley) apart
east-west (x). Ten trees make two rows of five: a narrow pair 2 m apart,
with the wide 4 m alleys beyond it on both outer sides (not in the plot).
This is why the trees' crowns reach further east-west than north-south (the
paper's explanation of its Table 2). ``row_gaps`` changes the reading, e.g.
``(4.0,)`` for plain 2 m x 4 m rows.

All lengths are metres, angles degrees, and everything is deterministic for
a seed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np
import numpy.typing as npt

from .trees import (
    GROUND,
    UNDERSTORY,
    Branch,
    FloatArray,
    Mesh,
    MeshResolution,
    Stem,
    Tree,
    _leaf_quads,
    _Tube,
    concat,
)

__all__ = ["Ground", "Scene", "RubberPreset", "PRESETS", "plot", "paper_layout", "random_layout", "understory_mesh"]


# --------------------------------------------------------------------------
# Ground


@dataclass(frozen=True)
class Ground:
    """Terrain ``z(x, y)``: a plane through ``(0, 0, z0)`` rising at
    ``slope_deg`` towards ``slope_azimuth_deg``, plus Gaussian bumps.

    Attributes:
        z0: Height at the origin (m).
        slope_deg: Steepest slope of the plane.
        slope_azimuth_deg: Direction it rises towards (0 east, 90 north).
        bumps: ``(k, 4)`` rows ``(cx, cy, amplitude, sigma)`` in metres;
            negative amplitudes are hollows.
    """

    z0: float = 0.0
    slope_deg: float = 0.0
    slope_azimuth_deg: float = 0.0
    bumps: FloatArray = field(default_factory=lambda: np.zeros((0, 4)))

    @classmethod
    def random(
        cls,
        extent: tuple[float, float, float, float],
        rng: np.random.Generator,
        *,
        slope_deg: float = 2.0,
        slope_azimuth_deg: float = 0.0,
        roughness: float = 0.05,
        n_bumps: int = 8,
    ) -> Ground:
        """A plane with ``n_bumps`` smooth bumps and hollows of about
        ``roughness`` metres, 1-4 m wide, scattered over ``extent``
        ``(xmin, ymin, xmax, ymax)``."""
        x0, y0, x1, y1 = extent
        b = np.c_[
            rng.uniform(x0, x1, n_bumps),
            rng.uniform(y0, y1, n_bumps),
            rng.normal(0.0, roughness, n_bumps),
            rng.uniform(1.0, 4.0, n_bumps),
        ]
        return cls(0.0, slope_deg, slope_azimuth_deg, b)

    def height(self, x: npt.ArrayLike, y: npt.ArrayLike) -> FloatArray:
        """Terrain height (m) at ``(x, y)``, vectorised."""
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        a = math.radians(self.slope_azimuth_deg)
        g = math.tan(math.radians(self.slope_deg))
        z = self.z0 + g * (x * math.cos(a) + y * math.sin(a))
        for cx, cy, amp, sig in self.bumps:
            z = z + amp * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * sig * sig))
        return z

    __call__ = height

    def mesh(self, extent: tuple[float, float, float, float], step: float = 0.25) -> Mesh:
        """A regular grid of about ``step`` metres over ``extent``
        ``(xmin, ymin, xmax, ymax)``, label :data:`GROUND`, facing up."""
        x0, y0, x1, y1 = extent
        nx = max(2, math.ceil((x1 - x0) / step) + 1)
        ny = max(2, math.ceil((y1 - y0) / step) + 1)
        gx, gy = np.meshgrid(np.linspace(x0, x1, nx), np.linspace(y0, y1, ny), indexing="ij")
        v = np.c_[gx.ravel(), gy.ravel(), self.height(gx, gy).ravel()]
        i, j = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1), indexing="ij")
        a = (i * ny + j).ravel()
        b, c, d = a + ny, a + 1, a + ny + 1  # b: +x, c: +y
        tri = np.concatenate([np.c_[a, b, d], np.c_[a, d, c]])
        return Mesh(v, tri, GROUND, -1, -1)


def understory_mesh(
    ground: Ground,
    extent: tuple[float, float, float, float],
    rng: np.random.Generator,
    *,
    density: float = 0.3,
    avoid: npt.ArrayLike = (),
    clearance: float = 0.6,
) -> Mesh:
    """Shrubs and seedlings: ``density`` per square metre over ``extent``,
    none within ``clearance`` metres of the points in ``avoid`` (tree stems).
    Each has 1-3 thin stems (5-30 mm across, 0.3-1.5 m tall, starting 5 cm
    under the ground) and a tuft of small leaves; label :data:`UNDERSTORY`."""
    x0, y0, x1, y1 = extent
    n = int(rng.poisson(density * (x1 - x0) * (y1 - y0)))
    xy = np.c_[rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)]
    av = np.asarray(avoid, dtype=float).reshape(-1, 2)
    if len(av) and n:
        xy = xy[np.min(np.hypot(*(xy[:, None, :] - av[None, :, :]).transpose(2, 0, 1)), axis=1) > clearance]
    parts = []
    for px, py in xy:
        for _ in range(int(rng.integers(1, 4))):
            h = rng.uniform(0.3, 1.5)
            base = np.array([px, py, 0.0]) + np.r_[rng.normal(0.0, 0.05, 2), 0.0]
            base[2] = float(ground.height(base[0], base[1])) - 0.05
            spec = Branch(0.0, rng.uniform(0, 360), rng.uniform(0.0, 15.0) + 1e-3, h, rng.uniform(0.005, 0.03),
                          tip_diameter=0.003, bend_deg=0.0)
            tube = _Tube(spec, base, np.array([0.0, 0.0, 1.0]), -1, 2)
            m = tube.mesh(8, 0.1, -1)
            k = int(rng.integers(5, 25))
            c = tube.axis.point(rng.uniform(0.5 * h, h, k)) + rng.normal(0.0, 0.12, (k, 3))
            lv, lt = _leaf_quads(c, rng.uniform(0.03, 0.08, k), rng)
            parts += [m, Mesh(lv, lt, UNDERSTORY, -1, -1)]
    if not parts:
        return Mesh.empty()
    out = concat(parts)
    out.label[:] = UNDERSTORY
    out.part_id[:] = -1
    return out


# --------------------------------------------------------------------------
# Scene


@dataclass
class Scene:
    """A plot: trees standing on the ground, and understory.

    Attributes:
        trees: The trees (each stem's base ``z`` is the terrain height there).
        ground: The terrain (``ground.height(x, y)``).
        understory: The understory mesh (possibly empty).
        extent: ``(xmin, ymin, xmax, ymax)`` the ground mesh covers (m).
        resolution: Mesh resolution of the ground (and trees).
        info: How the scene was made (preset, seed, layout...).
    """

    trees: list[Tree]
    ground: Ground
    understory: Mesh
    extent: tuple[float, float, float, float]
    resolution: MeshResolution = field(default_factory=MeshResolution)
    info: dict[str, Any] = field(default_factory=dict)

    @cached_property
    def ground_mesh(self) -> Mesh:
        """The terrain as a triangle grid over :attr:`extent`."""
        return self.ground.mesh(self.extent, self.resolution.ground_step)

    @cached_property
    def _mesh(self) -> Mesh:
        return concat([self.ground_mesh, self.understory] + [t.mesh() for t in self.trees])

    def mesh(self) -> Mesh:
        """Everything as one mesh (cached): ground, understory, trees."""
        return self._mesh

    @property
    def bounds(self) -> FloatArray:
        """``[[xmin, ymin, zmin], [xmax, ymax, zmax]]`` of the whole mesh (m)."""
        return self.mesh().bounds()

    def tree_bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of the stem bases (m)."""
        xy = np.array([[t.stem.x, t.stem.y] for t in self.trees]).reshape(-1, 2)
        if not len(xy):
            return self.extent
        return (float(xy[:, 0].min()), float(xy[:, 1].min()), float(xy[:, 0].max()), float(xy[:, 1].max()))

    def truth_trees(self) -> Any:
        """One row per tree: :meth:`vdt.synthetic.Tree.truth` (``tree_id``,
        ``x``, ``y``, ``z``, ``dbh``, ``dbh_area``, ``height``, crown widths
        and volume, branch statistics, ``tilt``, ``crown_base_height``...)."""
        import pandas as pd

        return pd.DataFrame([t.truth() for t in self.trees])

    def truth_sections(self) -> Any:
        """True cross-sections of every tree (:meth:`vdt.synthetic.Tree.sections`):
        ``tree_id, kind, part_id, s, x, y, z, area, girth_diameter,
        area_diameter, length, included_angle``."""
        import pandas as pd

        frames = [t.sections() for t in self.trees]
        return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()

    def scan(self, positions: Any = None, **settings: Any) -> Any:
        """Scans the scene with a terrestrial laser scanner: see
        :func:`vdt.synthetic.scan.scan` for the settings (default: the paper's
        five positions, 2 mrad steps, Leica C10 noise). Returns a
        :class:`~vdt.synthetic.scan.ScanResult` with ``.points`` and ``.truth``."""
        from .scan import scan

        return scan(self, positions, **settings)


# --------------------------------------------------------------------------
# Layouts


def paper_layout(
    n_trees: int = 10,
    *,
    trees_per_row: int = 5,
    in_row: float = 2.0,
    row_gaps: Sequence[float] = (2.0, 4.0),
) -> FloatArray:
    """Tree positions ``(n, 2)`` of a narrow-wide-row planting, centred on
    the origin: rows of ``trees_per_row`` along y (north-south), ``in_row``
    metres apart, rows spaced east-west by ``row_gaps`` in turn."""
    n_rows = math.ceil(n_trees / trees_per_row)
    gaps = [row_gaps[i % len(row_gaps)] for i in range(n_rows - 1)]
    xs = np.concatenate([[0.0], np.cumsum(gaps)])
    ys = np.arange(trees_per_row) * in_row
    xy = np.array([(x, y) for x in xs for y in ys])[:n_trees]
    return xy - 0.5 * (xy.min(axis=0) + xy.max(axis=0))


def random_layout(
    n_trees: int,
    extent: tuple[float, float, float, float],
    rng: np.random.Generator,
    min_distance: float = 1.5,
) -> FloatArray:
    """``n_trees`` uniform positions in ``extent`` no closer than
    ``min_distance`` metres (dart throwing; raises if they do not fit)."""
    x0, y0, x1, y1 = extent
    pts: list[tuple[float, float]] = []
    for _ in range(1000 * max(n_trees, 1)):
        if len(pts) == n_trees:
            break
        p = (rng.uniform(x0, x1), rng.uniform(y0, y1))
        if all(math.hypot(p[0] - q[0], p[1] - q[1]) >= min_distance for q in pts):
            pts.append(p)
    if len(pts) < n_trees:
        raise ValueError(f"cannot place {n_trees} trees {min_distance} m apart in {extent}")
    return np.array(pts).reshape(-1, 2)


# --------------------------------------------------------------------------
# Rubber tree presets


@dataclass(frozen=True)
class RubberPreset:
    """Magnitudes trees are drawn around: ``(mean, sd)`` pairs from the seed
    paper's Table 2 (heights, crown widths, primary branch lengths, included
    angles, stem tilts) plus plausible values it does not give (DBH, branch
    counts, shape, bark).

    Attributes:
        height: Tree height (m).
        dbh: Nominal DBH (m); the true one follows from the outline.
        crown_ns, crown_ew: Mean crown widths (m) N-S and E-W; their ratio
            stretches branch lengths by azimuth.
        branch_length: Primary branch length (m), gamma distributed.
        included_angle: Between stem and primary branches (deg), clipped to 15-85.
        tilt: Stem tilt (deg), gamma distributed, clipped to ``max_tilt``.
        n_branches: Range of the number of primary branches.
        twigs: Mean number of twigs per primary branch (Poisson).
        lobe_amplitude, flute_amplitude, eccentricity: Upper bounds of the
            stem shape terms (3-5 lobes, 10-16 flutes, an ellipse).
        buttresses: Buttress count range and maximal reach (relative to R).
        bark: Bark roughness rms (m).
        leaf_density: Leaves per metre of leafy axis.
        bend: Range of the branches' upward bending (deg); with
            ``max_length`` (longest branch, in mean lengths) it sets how far
            crowns reach out, tuned so crown widths come near Table 2's.
    """

    height: tuple[float, float]
    dbh: tuple[float, float]
    crown_ns: float
    crown_ew: float
    branch_length: tuple[float, float]
    included_angle: tuple[float, float]
    tilt: tuple[float, float]
    n_branches: tuple[int, int]
    twigs: float = 3.0
    max_tilt: float = 25.0
    lobe_amplitude: float = 0.03
    flute_amplitude: float = 0.006
    eccentricity: float = 0.25
    min_lobe_amplitude: float = 0.0
    min_eccentricity: float = 0.0
    buttresses: tuple[int, int, float] = (0, 0, 0.0)
    bark: float = 0.0015
    leaf_density: float = 300.0
    bend: tuple[float, float] = (10.0, 40.0)
    max_length: float = 3.0


PRESETS: dict[str, RubberPreset] = {
    "rubber-5y": RubberPreset(
        height=(7.46, 0.61), dbh=(0.12, 0.015), crown_ns=3.02, crown_ew=3.09,
        branch_length=(1.84, 0.44), included_angle=(39.53, 4.84), tilt=(3.92, 3.33),
        n_branches=(6, 9), twigs=2.0, lobe_amplitude=0.02, eccentricity=0.2, bark=0.001,
    ),
    "rubber-10y": RubberPreset(
        height=(9.18, 0.48), dbh=(0.20, 0.025), crown_ns=2.89, crown_ew=4.21,
        branch_length=(2.49, 0.68), included_angle=(41.11, 10.66), tilt=(7.86, 7.67),
        n_branches=(8, 12), twigs=3.0, lobe_amplitude=0.03, buttresses=(0, 3, 0.12), bark=0.0015,
        bend=(20.0, 50.0),
    ),
    "rubber-20y": RubberPreset(
        height=(14.47, 3.99), dbh=(0.30, 0.05), crown_ns=2.66, crown_ew=5.22,
        branch_length=(2.57, 2.33), included_angle=(45.91, 18.75), tilt=(14.22, 13.9),
        n_branches=(10, 15), twigs=4.0, lobe_amplitude=0.04, eccentricity=0.3,
        buttresses=(3, 5, 0.3), bark=0.002, bend=(30.0, 60.0), max_length=2.0,
    ),
}


#: Stem shape classes for :func:`plot`: overrides of a preset's shape terms.
STEM_SHAPES: dict[str, dict[str, Any]] = {
    "preset": {},
    "circular": {"lobe_amplitude": 0.0, "flute_amplitude": 0.0, "eccentricity": 0.0, "buttresses": (0, 0, 0.0)},
    "elliptic": {"lobe_amplitude": 0.0, "flute_amplitude": 0.0, "eccentricity": 0.6, "min_eccentricity": 0.35,
                 "buttresses": (0, 0, 0.0)},
    "lobed": {"lobe_amplitude": 0.12, "min_lobe_amplitude": 0.08, "eccentricity": 0.0, "buttresses": (0, 0, 0.0)},
    "buttressed": {"buttresses": (3, 5, 0.6)},
}


def _gamma(rng: np.random.Generator, mean: float, sd: float, size: int | None = None) -> Any:
    """Gamma draws with this mean and sd: positive, right-skewed like tilts
    and lengths whose sd is close to their mean (a normal would go negative)."""
    k = (mean / sd) ** 2
    return rng.gamma(k, sd * sd / mean, size)


def _rubber_tree(
    p: RubberPreset,
    tree_id: int,
    xy: tuple[float, float],
    z: float,
    rng: np.random.Generator,
    *,
    leaf_density: float,
    twigs: bool,
    resolution: MeshResolution,
) -> Tree:
    h_mean, h_sd = p.height
    height = float(np.clip(rng.normal(h_mean, h_sd), max(4.0, 0.6 * h_mean), 1.6 * h_mean))
    d_mean, d_sd = p.dbh
    dbh = d_mean * (height / h_mean) ** 0.7 * math.exp(rng.normal(0.0, d_sd / d_mean))
    length = height - 0.35  # leaves around the top make up the rest
    tilt = float(min(_gamma(rng, *p.tilt), p.max_tilt))
    # rows run N-S: trees lean out into the alleys, east or west
    lean_az = float(rng.choice([0.0, 180.0]) + rng.normal(0.0, 40.0))
    n_butt = int(rng.integers(p.buttresses[0], p.buttresses[1] + 1))
    lobes = ((int(rng.integers(3, 6)), float(rng.uniform(p.min_lobe_amplitude, p.lobe_amplitude)),
              float(rng.uniform(0, 360))),
             (int(rng.integers(10, 17)), float(rng.uniform(0, p.flute_amplitude)), float(rng.uniform(0, 360))))
    stem = Stem(
        xy[0], xy[1], z, length=length, radius=0.5 * dbh,
        lean_deg=tilt, lean_azimuth_deg=lean_az % 360.0, lean_recovery=float(rng.uniform(0.2, 0.6)),
        sweep=float(rng.uniform(0.0, 0.01) * length), sweep_azimuth_deg=float(rng.uniform(0, 360)),
        eccentricity=float(rng.uniform(p.min_eccentricity, p.eccentricity)), ellipse_angle_deg=float(rng.uniform(0, 180)),
        lobes=lobes,
        buttresses=n_butt, buttress_reach=float(rng.uniform(0.3, 1.0) * p.buttresses[2]),
        buttress_height=float(rng.uniform(0.8, 1.5)), buttress_phase_deg=float(rng.uniform(0, 360)),
        bark_amplitude=p.bark, bark_seed=int(rng.integers(2**31)),
    )
    crown_base = float(np.clip(rng.normal(0.38, 0.05) * height, 2.2, 0.6 * height))
    n_b = int(rng.integers(p.n_branches[0], p.n_branches[1] + 1))
    # the crown's N-S / E-W ratio as an affine squash of the branches'
    # horizontal reach (y by the ratio): headings crowd towards the alleys
    # (east, west) and those heading north or south are shorter; lengths are
    # renormalised to keep the preset's mean. The ratio is sharpened because
    # leaves widen every crown alike.
    ratio = (p.crown_ns / p.crown_ew) ** 1.8
    a = np.radians(rng.uniform(0, 360) + 137.5 * np.arange(n_b) + rng.normal(0, 15, n_b))
    az = np.degrees(np.arctan2(ratio * np.sin(a), np.cos(a))) % 360.0
    stretch = np.hypot(np.cos(a), ratio * np.sin(a))
    stretch /= stretch.mean()
    l_mean, l_sd = p.branch_length
    lengths = np.clip(_gamma(rng, l_mean, l_sd, n_b) * stretch, 0.4, p.max_length * l_mean)
    angles = np.clip(rng.normal(*p.included_angle, n_b), 15.0, 85.0)
    branches = []
    for k in range(n_b):
        L = float(lengths[k])
        spec = Branch(
            0.0, float(az[k]), float(angles[k]), L,
            base_diameter=float(dbh * np.clip(rng.normal(0.35, 0.05), 0.2, 0.5) * (L / l_mean) ** 0.3),
            bend_deg=float(rng.uniform(*p.bend)),
        )
        # insert low enough that the branch tip stays under the stem top
        p0, t0, _, _ = stem.frame_at(crown_base)
        tip = _Tube(spec, p0, t0, 0, 1).axis.point(L)[0]
        s_hi = max(crown_base, length - 0.2 - (tip[2] - p0[2]))
        s_ins = float(rng.uniform(crown_base, s_hi))
        r_stem = float(stem.radius_at(s_ins))
        # the tube starts at the stem axis: keep it inside the stem there
        spec = replace(spec, position=s_ins, base_diameter=min(spec.base_diameter, 1.6 * r_stem))
        tw = []
        if twigs:
            for _ in range(int(rng.poisson(p.twigs))):
                sig = float(rng.uniform(0.3, 0.9) * L)
                parent_d = 2 * float(_Tube(spec, p0, t0, 0, 1).radius_at(sig))
                tw.append(Branch(
                    sig, float(rng.uniform(0, 360)), float(rng.uniform(30, 60)),
                    float(min(rng.uniform(0.3, 0.6) * L, 1.0)),
                    base_diameter=0.5 * parent_d, tip_diameter=min(0.004, 0.5 * parent_d), bend_deg=10.0,
                ))
        branches.append(replace(spec, twigs=tuple(tw)))
    branches.sort(key=lambda b: b.position)
    return Tree(
        tree_id, stem, tuple(branches), leaf_density=leaf_density, leaf_spread=0.15,
        seed=int(rng.integers(2**31)), resolution=resolution,
    )


def plot(
    preset: str = "rubber-10y",
    seed: int = 0,
    *,
    layout: str | None = None,
    positions: npt.ArrayLike | None = None,
    extent: tuple[float, float, float, float] | None = None,
    n_trees: int | None = None,
    row_gaps: Sequence[float] = (2.0, 4.0),
    in_row: float = 2.0,
    jitter: float = 0.05,
    leaf_density: float | None = None,
    twigs: bool = True,
    understory: bool = False,
    understory_density: float = 0.3,
    slope_deg: float = 2.0,
    slope_azimuth_deg: float = 0.0,
    roughness: float = 0.05,
    margin: float = 6.0,
    resolution: MeshResolution | None = None,
    stem_shape: str = "preset",
) -> Scene:
    """A plot of rubber trees with exact truth.

    Args:
        preset: ``"rubber-5y"``, ``"rubber-10y"`` or ``"rubber-20y"``
            (:data:`PRESETS`), the paper's three plots.
        seed: Seed of everything; same seed, same scene.
        layout: ``"paper"`` (default without ``positions``): the
            narrow-wide rows of :func:`paper_layout`; ``"free"``: at
            ``positions``, or random (1.5 m apart at least) in ``extent``.
        positions: Tree positions ``(n, 2)`` (m) for ``layout="free"``.
        extent: ``(xmin, ymin, xmax, ymax)`` for random free positions
            (default 10 m x 10 m around the origin).
        n_trees: Number of trees (default 10, or ``len(positions)``).
        row_gaps, in_row: Spacings of the paper layout (m).
        jitter: Planting error, sd of each position (m), paper layout only.
        leaf_density: Leaves per metre of leafy branch (default: the preset's;
            0 for leafless trees).
        twigs: Add second-order branches.
        understory: Add shrubs and seedlings (:func:`understory_mesh`).
        understory_density: Their number per square metre.
        slope_deg, slope_azimuth_deg: Terrain slope and the direction it rises to.
        roughness: Terrain bump amplitude sd (m).
        margin: Ground beyond the outermost stems (m), room for scanners.
        resolution: Mesh resolution (:class:`MeshResolution`).
        stem_shape: ``"preset"`` (the preset's mix), or one class for every
            stem (:data:`STEM_SHAPES`): ``"circular"`` (bark relief only),
            ``"elliptic"`` (eccentricity 0.35 to 0.6), ``"lobed"`` (3 to 5
            lobes of up to 12 %, non-convex), ``"buttressed"`` (3 to 5
            buttresses reaching up to 0.6 radii, fading by 1 to 1.6 m).
    """
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose one of {sorted(PRESETS)}")
    if stem_shape not in STEM_SHAPES:
        raise ValueError(f"unknown stem_shape {stem_shape!r}; choose one of {list(STEM_SHAPES)}")
    p = replace(PRESETS[preset], **STEM_SHAPES[stem_shape])
    res = resolution or MeshResolution()
    layout = layout or ("free" if positions is not None else "paper")
    # independent streams: changing the understory or the count of trees
    # leaves every other part of the scene as it was
    ss_layout, ss_ground, ss_trees, ss_under = np.random.SeedSequence(seed).spawn(4)
    rng_layout = np.random.default_rng(ss_layout)
    if layout == "paper":
        if positions is not None:
            raise ValueError('positions are for layout="free"')
        xy = paper_layout(n_trees or 10, in_row=in_row, row_gaps=row_gaps)
        if jitter > 0:
            xy = xy + rng_layout.normal(0.0, jitter, xy.shape)
    elif layout == "free":
        if positions is not None:
            xy = np.asarray(positions, dtype=float).reshape(-1, 2)
            if n_trees is not None and n_trees != len(xy):
                raise ValueError(f"n_trees={n_trees} but {len(xy)} positions given")
        else:
            xy = random_layout(n_trees or 10, extent or (-5.0, -5.0, 5.0, 5.0), rng_layout)
    else:
        raise ValueError(f'layout must be "paper" or "free", got {layout!r}')
    if len(xy):
        lo, hi = xy.min(axis=0) - margin, xy.max(axis=0) + margin
    else:
        lo, hi = np.array([-margin, -margin]), np.array([margin, margin])
    if extent is not None:
        lo, hi = np.minimum(lo, extent[:2]), np.maximum(hi, extent[2:])
    ground_extent = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
    ground = Ground.random(ground_extent, np.random.default_rng(ss_ground), slope_deg=slope_deg,
                           slope_azimuth_deg=slope_azimuth_deg, roughness=roughness)
    density = p.leaf_density if leaf_density is None else leaf_density
    trees = [
        _rubber_tree(p, k, (float(x), float(y)), float(ground.height(x, y)), np.random.default_rng(s),
                     leaf_density=density, twigs=twigs, resolution=res)
        for k, ((x, y), s) in enumerate(zip(xy, ss_trees.spawn(len(xy))))
    ]
    under = (understory_mesh(ground, ground_extent, np.random.default_rng(ss_under),
                             density=understory_density, avoid=xy) if understory else Mesh.empty())
    info = {"preset": preset, "seed": seed, "layout": layout, "row_gaps": tuple(row_gaps), "in_row": in_row}
    return Scene(trees, ground, under, ground_extent, res, info)
