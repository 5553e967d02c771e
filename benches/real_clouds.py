"""Real point clouds: agreement between diameter methods, and occlusion.

No public scan comes with a tape-measured DBH, so on real clouds this script
measures what can be measured without truth:

1. Agreement. For every single-tree cloud (and every trunk of the segmented
   TLS_to_FDS plot) a DBH slice is cut at 1.25-1.35 m above ground and
   measured by the tape (three variants), by every circle fit of
   ``vdt.CIRCLE_METHODS`` (the hull's girth among them) and by a cylinder fit
   on a 30 cm section. The table gives each tree's diameters in cm, its
   coverage, and per method the mean absolute difference from the per-tree
   median of all methods.
2. Occlusion. On three near-complete real slices every method's full-slice
   answer is its own reference; angular sectors are then removed (one sector
   of 45, 90 or 135 degrees at 8 start angles; two opposite 45 degree
   sectors) and the table reports each method's mean and max change (cm) and
   how often it still gave an answer.

Run from anywhere (under 10 s on 2 cores; needs scikit-learn for DBSCAN):

    python benches/real_clouds.py

The clouds are read from ``../shared/data/real`` beside the project root
(see ``../shared/data/README.md``) and are never copied into the project; if
that folder is absent the script says so and exits with status 0. The
tables go to stdout and to ``benches/out/real_clouds.md``.

Choices, documented here because they move the numbers:

- Ground of a single-tree cloud is the 1st percentile of z of the whole
  cloud (the clouds are clipped to about one tree, and the ITSMe ones have no
  ground points, so this is the stem base). Ground of a trunk of the
  TLS_to_FDS plot is the 1st percentile of z within 1 m horizontally of that
  trunk (the plot slopes by metres). That file has trunks only, no ground, so
  its "ground" is the lowest trunk points (about 5 cm above the terrain per
  its ``Z0`` field).
- The trunks of TLS_to_FDS are found with the file's own height above ground
  (``Z0``, 1.2-1.4 m), clustered in xy by DBSCAN (eps 10 cm); each cluster of
  more than 100 points is a stem. Only the finding uses ``Z0``; the slice
  itself uses the ground defined above, like every other tree.
- ``lidr/dbh.laz`` is already a slice (1.29-1.54 m above ground by its
  ``hag`` field, but only 10 cm in z, as the terrain under it slopes): all
  its points are the DBH slice, and also the cylinder's section (there is no
  30 cm of stem to give it).
- Every slice keeps only the stem's DBSCAN cluster in xy, to drop branches
  and leaves that reach into the band: the cluster holding the point nearest
  a stem seed (the densest 5 cm column of points 0.5-3 m up; for a trunk of
  the plot, already segmented, the largest cluster within its 1.3 m
  cluster's reach; for lidr/dbh the median point). eps is 3 cm,
  6 cm for the ITSMe clouds (thinned to about 2 cm: at 3 cm an occluded
  buttressed outline falls apart). The cylinder's section keeps its cluster
  in xyz by the same rule.
- A fit counts as failed if it raises, reports ``converged=False``, or gives
  a diameter over 3 times the slice's larger extent; a cylinder also if its
  axis is tilted more than 30 degrees. The tape fails when the slice is not
  closed. Failures are "--" in the tables and are left out of the means.
- Coverage is ``vdt.completeness`` of the 10 cm slice: on thinned or sparse
  slices it counts many small gaps as uncovered, so it reads lower than the
  data README's eyeballed coverage.
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from sklearn.cluster import DBSCAN

import vdt

ROOT = Path(__file__).resolve().parents[1]
DATA = (ROOT / ".." / "shared" / "data" / "real").resolve()
OUT = ROOT / "benches" / "out" / "real_clouds.md"

DBH_BAND = (1.25, 1.35)          # slice, metres above ground
CYL_BAND = (1.15, 1.45)          # 30 cm section for the cylinder, centred on 1.3 m
CLUTTER_EPS = 0.03               # DBSCAN eps for keeping the stem's cluster (at least)
THINNED_EPS = 0.06               # the same for the ITSMe clouds, thinned to ~2 cm
MAX_TILT_DEG = 30.0              # a cylinder axis tilted more is a failed fit
THREADS = 2

# Tape variants: (label, keywords of vdt.measure_slices).
TAPE_AGREEMENT = [
    ("VDT comp", dict(noise="compensate", fill_gaps=False)),
    ("VDT comp+fill", dict(noise="compensate", fill_gaps=True)),
    ("VDT paper", dict(noise="off", fill_gaps="paper")),
]
TAPE_OCCLUSION = [
    ("VDT comp+fill", dict(noise="compensate", fill_gaps=True)),
    ("VDT comp+paper", dict(noise="compensate", fill_gaps="paper")),
]
SINGLE_TREES = [
    "treels/pine.laz", "treels/spruce.laz",
    "itsme/pc_tree.txt", "itsme/tree_2_pc.txt",
    "itsme/buttressed_tree_1_pc.txt", "itsme/buttressed_tree_2_pc.txt",
]
OCCLUSION_TREES = ["itsme/pc_tree.txt", "treels/pine.laz", "lidr/dbh.laz"]


@dataclass
class Tree:
    """A stem's DBH slice (xy) and the 30 cm section (xyz) for the cylinder."""

    name: str
    xy: np.ndarray
    section: np.ndarray


# ----------------------------------------------------------------- loading

def load_xyz(rel: str) -> np.ndarray:
    path = DATA / rel
    if path.suffix in (".las", ".laz"):
        return vdt.PointCloud.read_las(path).xyz
    # ITSMe text files: whitespace-separated x y z, no header.
    return np.loadtxt(path, usecols=(0, 1, 2))


def stem_cluster(pts: np.ndarray, seed_xy=None, eps: float = CLUTTER_EPS) -> np.ndarray:
    """The DBSCAN cluster holding the point nearest the stem seed (or the
    largest cluster, without a seed).

    Nearest to the seed, not the largest: the spruce's largest cluster at
    1.3 m is a clump of branches a metre from its stem.
    """
    if len(pts) < 5:
        return pts
    lab = DBSCAN(eps=eps, min_samples=5).fit_predict(pts)
    if (lab >= 0).sum() == 0:
        return pts
    if seed_xy is None:
        return pts[lab == np.bincount(lab[lab >= 0]).argmax()]
    d = np.linalg.norm(pts[:, :2] - seed_xy, axis=1)
    d[lab < 0] = np.inf
    return pts[lab == lab[d.argmin()]]


def stem_seed(xyz: np.ndarray, ground: float) -> np.ndarray:
    """A point on the stem's surface: the densest 5 cm column 0.5-3 m up.

    A vertical stem stacks its points in a few columns; branches and leaves
    spread theirs, so the densest column is stem even where branches
    outnumber stem points in any one thin slice.
    """
    b = band(xyz, ground, (0.5, 3.0))[:, :2]
    cells, count = np.unique(np.floor(b / 0.05).astype(np.int64), axis=0, return_counts=True)
    return (cells[count.argmax()] + 0.5) * 0.05


def band(xyz: np.ndarray, ground: float, lo_hi: tuple[float, float]) -> np.ndarray:
    z = xyz[:, 2] - ground
    return xyz[(z >= lo_hi[0]) & (z < lo_hi[1])]


def tree_from_points(name: str, xyz: np.ndarray, ground: float, seed_xy, eps: float = CLUTTER_EPS) -> Tree:
    xy = stem_cluster(band(xyz, ground, DBH_BAND)[:, :2], seed_xy, eps)
    section = stem_cluster(band(xyz, ground, CYL_BAND), seed_xy, eps)
    return Tree(name, xy, section)


def single_tree(rel: str) -> Tree:
    xyz = load_xyz(rel)
    ground = np.percentile(xyz[:, 2], 1)
    # The ITSMe clouds are thinned to about 2 cm: at 3 cm the occluded outline
    # of buttressed_tree_1 falls apart into four pieces.
    eps = THINNED_EPS if rel.startswith("itsme/") else CLUTTER_EPS
    return tree_from_points(rel.rsplit(".", 1)[0], xyz, ground, stem_seed(xyz, ground), eps)


def lidr_slice() -> Tree:
    xyz = load_xyz("lidr/dbh.laz")
    seed = np.median(xyz[:, :2], axis=0)
    return Tree("lidr/dbh", stem_cluster(xyz[:, :2], seed), stem_cluster(xyz, seed))


def plot_trunks(rel: str = "tls_to_fds/test_trunks.laz") -> list[Tree]:
    """Each trunk of the segmented plot, found at 1.3 m by its own Z0 field."""
    pc = vdt.PointCloud.read_las(DATA / rel)
    xyz, hag = pc.xyz, np.asarray(pc["Z0"], float)
    near13 = xyz[(hag > 1.2) & (hag < 1.4)]
    lab = DBSCAN(eps=0.1, min_samples=10).fit_predict(near13[:, :2])
    trees = []
    stems = [k for k in np.unique(lab[lab >= 0]) if (lab == k).sum() > 100]
    # Order stems by x so the names are stable between runs.
    stems.sort(key=lambda k: near13[lab == k, 0].mean())
    for i, k in enumerate(stems):
        c = near13[lab == k, :2]
        centre = c.mean(axis=0)
        reach = np.linalg.norm(c - centre, axis=1).max()
        d = np.linalg.norm(xyz[:, :2] - centre, axis=1)
        ground = np.percentile(xyz[d < 1.0, 2], 1)
        # Trunks only (no branches), so the largest cluster is the stem once
        # the neighbours are cut away; the seed rule would fail here on the
        # trunks clipped at the plot edge, whose centroid is off their arc.
        own = xyz[d < reach + 0.05]
        trees.append(tree_from_points(f"tls_to_fds/trunk{i + 1}", own, ground, None))
    return trees


# ----------------------------------------------------------------- methods

def extent(xy: np.ndarray) -> float:
    return float(np.ptp(xy, axis=0).max()) if len(xy) else 0.0


def circle_diameter(xy: np.ndarray, method: str) -> float:
    try:
        f = vdt.fit_circle(xy, method=method)
    except ValueError:
        return math.nan
    return f.diameter if f.converged and f.diameter <= 3 * extent(xy) else math.nan


def cylinder_diameter(section: np.ndarray, xy: np.ndarray) -> float:
    try:
        f = vdt.fit_cylinder(section)
    except ValueError:
        return math.nan
    # The slice's extent, not the section's: a tilted fit can make the section
    # look wide, and the slice is what the other methods saw.
    # A tilt over 30 degrees is a fit lying across the section, not along the
    # stem (what a 10 cm section such as lidr/dbh invites).
    ok = f.converged and f.diameter <= 3 * extent(xy) and f.tilt_deg <= MAX_TILT_DEG
    return f.diameter if ok else math.nan


def tape_diameters(slices: list[np.ndarray], **kw) -> list[float]:
    ms = vdt.measure_slices(slices, method="limit", on_error="record", threads=THREADS, **kw)
    return [m.girth_diameter if m.closed else math.nan for m in ms]


def all_methods(xys: list[np.ndarray], sections: list[np.ndarray], tape_variants) -> dict[str, list[float]]:
    """Diameters (m) of every method for a batch of slices, NaN where it failed."""
    out = {label: tape_diameters(xys, **kw) for label, kw in tape_variants}
    for m in vdt.CIRCLE_METHODS:
        out[m] = [circle_diameter(xy, m) for xy in xys]
    out["cylinder"] = [cylinder_diameter(s, xy) for s, xy in zip(sections, xys)]
    return out


# ----------------------------------------------------------------- occlusion

def without_sectors(pts: np.ndarray, centre, sectors_deg) -> np.ndarray:
    """Points outside every (start, width) sector, angles around centre."""
    a = np.degrees(np.arctan2(pts[:, 1] - centre[1], pts[:, 0] - centre[0])) % 360
    keep = np.ones(len(pts), bool)
    for start, width in sectors_deg:
        keep &= ((a - start) % 360) >= width
    return pts[keep]


def occlusion_cases() -> list[tuple[str, list[tuple[float, float]]]]:
    cases = []
    for width in (45, 90, 135):
        for start in range(0, 360, 45):
            cases.append((f"1 x {width}°", [(start, width)]))
    # Two opposite sectors repeat after 180 degrees: 4 distinct starts.
    for start in range(0, 180, 45):
        cases.append(("2 x 45° opposite", [(start, 45), (start + 180, 45)]))
    return cases


# ----------------------------------------------------------------- output

def md_table(headers: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(headers) + " |", "| " + " | ".join("---" for _ in headers) + " |"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def cm(v: float, fmt: str = "{:.1f}") -> str:
    return "--" if not np.isfinite(v) else fmt.format(100 * v)


# ----------------------------------------------------------------- parts

def agreement(trees: list[Tree]) -> str:
    xys = [t.xy for t in trees]
    d = all_methods(xys, [t.section for t in trees], TAPE_AGREEMENT)
    methods = list(d)
    table = np.array([d[m] for m in methods]).T          # trees x methods
    with np.errstate(all="ignore"):
        median = np.nanmedian(table, axis=1)
    rows = []
    for t, row, med in zip(trees, table, median):
        c = vdt.completeness(t.xy)
        rows.append([t.name, len(t.xy), f"{360 * c.coverage:.0f}° {c.grade}", f"{c.largest_gap_deg:.0f}°"]
                    + [cm(v) for v in row] + [cm(med)])
    dev = np.abs(table - median[:, None])
    summary = ["mean abs diff from median", "", "", ""]
    for j in range(len(methods)):
        ok = np.isfinite(dev[:, j])
        summary.append(f"{100 * dev[ok, j].mean():.1f} ({ok.sum()}/{len(trees)})" if ok.any() else "--")
    rows.append(summary + [""])
    head = ["tree", "n", "coverage", "largest gap"] + methods + ["median"]
    return ("## Agreement: diameter at 1.3 m (cm) by method\n\n"
            "Diameters in cm; `--` = no answer (tape not closed, fit not converged or absurd). "
            "Last row: mean |method - median of all methods| in cm (trees with an answer).\n\n"
            + md_table(head, rows))


def occlusion(trees: list[Tree]) -> str:
    cases = occlusion_cases()
    kinds = list(dict.fromkeys(k for k, _ in cases))
    parts = ["## Occlusion: change from each method's own full-slice answer\n\n"
             "Cells: mean / max |change| in cm, and the fraction of cases with an answer. "
             "Sectors are removed around the full slice's circle-fit (lm) centre; "
             "one sector at 8 start angles, opposite pairs at 4.\n"]
    for t in trees:
        centre = vdt.fit_circle(t.xy, method="lm").centre
        xys = [t.xy] + [without_sectors(t.xy, centre, s) for _, s in cases]
        secs = [t.section] + [without_sectors(t.section, centre, s) for _, s in cases]
        d = all_methods(xys, secs, TAPE_OCCLUSION)
        rows = []
        for m, vals in d.items():
            ref, vals = vals[0], np.array(vals[1:])
            row = [m, cm(ref)]
            for kind in kinds:
                v = vals[[k == kind for k, _ in cases]]
                ok = np.isfinite(v)
                change = np.abs(v[ok] - ref)
                stat = (f"{100 * change.mean():.1f} / {100 * change.max():.1f}"
                        if ok.any() and np.isfinite(ref) else "--")
                row.append(f"{stat} ({ok.mean():.0%})")
            rows.append(row)
        c = vdt.completeness(t.xy)
        parts.append(f"### {t.name}: {len(t.xy)} points, coverage {360 * c.coverage:.0f}° ({c.grade})\n\n"
                     + md_table(["method", "full slice (cm)"] + kinds, rows))
    return "\n\n".join(parts)


def main() -> int:
    if not DATA.is_dir():
        print(f"real_clouds: no real point clouds at {DATA} (../shared/data/real beside the project); skipping.")
        return 0
    t0 = time.perf_counter()
    singles = {rel: single_tree(rel) for rel in SINGLE_TREES}
    lidr = lidr_slice()
    trunks = plot_trunks()
    trees = list(singles.values()) + [lidr] + trunks
    occ = [lidr if rel == "lidr/dbh.laz" else singles[rel] for rel in OCCLUSION_TREES]

    text = "# Real point clouds: method agreement and occlusion\n\n" + agreement(trees) + "\n\n" + occlusion(occ)
    elapsed = time.perf_counter() - t0
    text += f"\n\nRuntime: {elapsed:.1f} s ({THREADS} threads), vdt from {Path(vdt.__file__).parent}.\n"
    print(text)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(text)
    print(f"written to {OUT.relative_to(ROOT)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
