"""Skeletons and the tree metrics of the paper's Table 2 against simulator truth.

For the paper's three rubber plots (ages 5, 10, 20; ten trees; five
scanners, 2 mrad, 4 mm noise) ``vdt.measure_plot`` runs with branch tracing
on (``branch_step=0.25``) and every found tree (stem base within 30 cm of a
true one) is compared with its truth:

- height (target within 0.2 m), crown widths N-S and E-W (within 0.3 m),
  stem tilt (within 1 degree): the share of trees within the target and the
  mean absolute error; and for height and widths the mean signed error
  (measured less true), which says whether the errors lean one way;
- first-order branches: the share of true branches found, of those the
  count and share with length within 20 % and included angle within 5
  degrees (targets 80 %, and the two tolerances), and their base diameters
  (the tape's, where the branch leaves the stem) against the truth's base
  section: RMSE and the share within 20 %; the share of traced branches that
  are true ones, and the mean error of the number of branches per tree
  (Table 2's count). A traced branch is the true branch that most of the
  scanned points in its slices come from (the simulator labels each point
  with its part; a twig and its leaves count with their branch); it finds
  that branch if its origin, where its axis meets the stem's, is within
  35 cm of the true one. Where two traced branches find the same one, the
  nearer origin counts and the other is a false one;
- stem volume: the skeleton's frusta against the true stem's volume (its sections' areas
  integrated from the ground to its top, `Tree.truth()["stem_volume"]`; until
  2026-12-25 the true sections' areas times 0.5 m, 4 to 9 % short);
- stem top: how far short of the stem's true end (arc length) its
  measured sections stop, the share within 0.5 m and the median.
- the same height and widths from each tree's true points (above the
  crown base measured): what a perfect segmentation would give. Where these
  are met and the measured ones are not, the points were given to the wrong
  tree, not measured wrongly.

Ten trees are few: one tree is 10 % of a plot's shares. ``--seeds N``
measures each age at N plots (its benchmark seed, then seeds 3, 4, ...)
and adds a row pooling their trees. The run's own randomness (the stem
fits, the branch seeds' line search, the tape) moves the crown widths by a
tree or more in ten: ``--draws M`` measures every plot M times, with
``measure_plot(seed=0, 1, ...)``, and pools those too.

Prints a table and writes ``benches/out/skeleton_metrics.md``. About 3
minutes on 2 cores, and about 3 more for each further seed::

    python benches/skeleton_metrics.py              # all three
    python benches/skeleton_metrics.py rubber-10y   # one
    python benches/skeleton_metrics.py --seeds 3    # 30 trees per age
    python benches/skeleton_metrics.py --seeds 3 --draws 3  # and three runs of each
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "benches" / "out"
#: Largest distance (m) between a traced branch's origin and the true one it is paired with.
MATCH = 0.35


#: The plots of the paper's three ages and the seed each is benchmarked at.
PLOTS = (("rubber-5y", 0), ("rubber-10y", 1), ("rubber-20y", 2))

HEAD = ("| plot | trees found | height within 0.2 m (MAE) | N-S width within 0.3 m (MAE) | "
        "E-W width within 0.3 m (MAE) | tilt within 1 deg (MAE) | branches found | length within 20 % | "
        "angle within 5 deg | base diameter RMSE (cm), within 20 % | traced that are true | branch count error | "
        "stem volume / truth | "
        "mean signed error (m): height / N-S / E-W | stem top within 0.5 m (median shortfall) | the same from the true points: height / N-S / E-W (MAE) | time (s) |")


def point_labels(scene: Any, scan: Any) -> tuple[np.ndarray, np.ndarray]:
    """Each scanned point's true tree and first-order branch (the branch's
    part id; 0 the stem, -1 none), from the simulator's labels."""
    a = scan.points.attributes
    point_tree = np.asarray(a["tree_id"])
    point_branch = np.full(len(point_tree), -1, np.int32)
    for tree in scene.trees:
        on = point_tree == tree.tree_id
        point_branch[on] = tree.first_order(np.asarray(a["part_id"])[on])
    return point_tree, point_branch


def part_labels(scene: Any, scan: Any, point_tree: np.ndarray) -> tuple[np.ndarray, dict[int, dict[int, int]]]:
    """Each scanned point's part (the simulator's ``part_id``: 0 the stem,
    then the branches and their twigs; a leaf carries the part bearing
    it), and per tree the first-order branch of each of its parts scanned
    (``Tree.first_order``), given ``point_tree`` from :func:`point_labels`."""
    part = np.asarray(scan.points.attributes["part_id"])
    first_of = {}
    for tree in scene.trees:
        parts = np.unique(part[point_tree == tree.tree_id])
        first_of[tree.tree_id] = dict(zip(parts.tolist(), tree.first_order(parts).tolist()))
    return part, first_of


def match_branches(true_branches: Any, tree_id: int, points: list[np.ndarray], origins: np.ndarray,
                   point_tree: np.ndarray, point_branch: np.ndarray) -> list[tuple[int, int]]:
    """Which traced branches find which true ones, as ``(true row, traced
    row)`` pairs.

    A traced branch follows the true first-order branch most of the points
    of its slices (``points[j]``, rows of the labels) come from; it finds
    that branch if its origin (``origins[j]``, where its axis meets the
    stem's) is within :data:`MATCH` of the true one (the truth's base
    section centre less its arc length ``s`` along the tangent). Of two
    traces of one branch the nearer origin counts.

    Args:
        true_branches: The truth's ``branch_base`` sections of the tree.
        tree_id: The true tree's id.
        points, origins: Per traced branch, its points and origin ``(3,)``
            (m, in the labels' coordinates).
        point_tree, point_branch: Every point's true tree and first-order branch.
    """
    part_of = {int(p): i for i, p in enumerate(true_branches["part_id"])}
    ident = np.full(len(points), -1)
    for j, pts in enumerate(points):
        pts = pts[point_branch[pts] >= 0]
        if len(pts):
            pairs, counts = np.unique(np.c_[point_tree[pts], point_branch[pts]], axis=0, return_counts=True)
            tree_k, branch_k = pairs[counts.argmax()]
            if tree_k == tree_id and branch_k in part_of:
                ident[j] = part_of[int(branch_k)]
    true_origin = (true_branches[["x", "y", "z"]].to_numpy()
                   - true_branches[["s"]].to_numpy() * true_branches[["tx", "ty", "tz"]].to_numpy())
    out = []
    for i in range(len(true_branches)):
        cand = np.flatnonzero(ident == i)
        if not len(cand):
            continue
        dist = np.linalg.norm(np.asarray(origins)[cand] - true_origin[i], axis=1)
        if dist.min() <= MATCH:
            out.append((i, int(cand[dist.argmin()])))
    return out


def evaluate(preset: str, seed: int, draw: int = 0, scanned: tuple[Any, Any] | None = None) -> dict[str, list[Any]]:
    """One simulated plot measured (with ``measure_plot(seed=draw)``) and
    compared with its truth: the raw per-tree errors and branch counts, to
    be pooled over plots by :func:`row`. ``scanned``: the plot's scene and
    scan, if the caller has them already (else they are made here)."""
    import vdt
    from vdt.metrics import crown_metrics
    from vdt.synthetic import plot

    if scanned is None:
        scene = plot(preset, seed=seed)
        scanned = scene, scene.scan(seed=seed)
    scene, scan = scanned
    t0 = time.perf_counter()
    res = vdt.measure_plot(scan, progress=False, branch_step=0.25, seed=draw)
    raw: dict[str, list[Any]] = {k: [] for k in ("height", "crown_width_ns", "crown_width_ew", "tilt", "volume",
                                                   "stem_top", "count_error", "length_ok", "angle_ok", "base", "signed",
                                                   "height_true_points", "crown_width_ns_true_points",
                                                   "crown_width_ew_true_points")}
    raw.update(time=[time.perf_counter() - t0], n_true_trees=[len(scan.truth.trees)], found=[0], n_true_b=[0],
               n_found_b=[0], n_ours_b=[0])
    truth, sec = scan.truth.trees, scan.truth.sections
    t = res.trees
    point_tree, point_branch = point_labels(scene, scan)
    xyz = np.asarray(scan.points.xyz)
    slice_id = res.labels["slice_id"]
    by_slice = np.argsort(slice_id, kind="stable")
    bounds = np.searchsorted(slice_id[by_slice], np.arange(int(slice_id.max()) + 2))
    for _, tr in truth.iterrows():
        d = np.hypot(t["x"] - tr["x"], t["y"] - tr["y"])
        if not len(d) or d.min() > 0.3:
            continue
        raw["found"][0] += 1
        got = t.loc[d.idxmin()]
        err = {k: float(got[k]) - float(tr[k]) for k in ("height", "crown_width_ns", "crown_width_ew", "tilt")}
        for k, e in err.items():
            raw[k].append(abs(e))
        # measured less true: whether the errors lean one way (crowns read
        # narrow where a neighbour took their branches' far ends)
        raw["signed"].append((err["height"], err["crown_width_ns"], err["crown_width_ew"]))
        # the same crown metrics from the tree's true points (above the crown
        # base measured, heights from its stem base): what a perfect
        # segmentation would give, so the table tells the segmentation's
        # share of the error from the measurement's
        own = xyz[point_tree == tr["tree_id"]]
        if len(own) >= 4 and np.isfinite(got["crown_base"]):
            cm = crown_metrics(own, own[:, 2] - float(tr["z"]), float(got["crown_base"]))
            for k in ("height", "crown_width_ns", "crown_width_ew"):
                raw[k + "_true_points"].append(abs(cm[k] - float(tr[k])))
        # how far short of the stem's true end (arc length) its sections stop
        raw["stem_top"].append(float(tr["stem_length"]) - float(got["stem_top"]))
        raw["volume"].append(float(got["stem_volume"]) / float(tr["stem_volume"]))
        tb = sec[(sec.tree_id == tr["tree_id"]) & (sec.kind == "branch_base")].reset_index(drop=True)
        fb = res.branches[res.branches.tree_id == got["tree_id"]].reset_index(drop=True)
        raw["n_true_b"][0] += len(tb)
        raw["n_ours_b"][0] += len(fb)
        raw["count_error"].append(abs(len(fb) - len(tb)))
        if not len(fb) or not len(tb):
            continue
        sections = res.sections[res.sections.tree_id == got["tree_id"]]
        points = []
        for _, b in fb.iterrows():
            ids = sections.loc[sections.branch_id == b["branch_id"], "section_id"].to_numpy()
            points.append(np.concatenate([by_slice[bounds[k]:bounds[k + 1]] for k in ids]) if len(ids) else np.zeros(0, int))
        for i, j in match_branches(tb, int(tr["tree_id"]), points, fb[["x", "y", "z"]].to_numpy(), point_tree, point_branch):
            raw["n_found_b"][0] += 1
            raw["length_ok"].append(abs(fb.loc[j, "length"] / tb.loc[i, "length"] - 1) <= 0.2)
            raw["angle_ok"].append(abs(fb.loc[j, "included_angle"] - tb.loc[i, "included_angle"]) <= 5.0)
            raw["base"].append((fb.loc[j, "base_diameter"], tb.loc[i, "area_diameter"]))  # measured, true (m)
    return raw


def pool(runs: list[dict[str, list[Any]]]) -> dict[str, list[Any]]:
    """The raw lists of several plots joined (counts summed)."""
    out: dict[str, list[Any]] = {}
    for r in runs:
        for k, v in r.items():
            out.setdefault(k, []).extend(v)
    return out


def row(label: str, raw: dict[str, list[Any]]) -> str:
    """One table row from raw (possibly pooled) results."""
    def cell(k: str, tol: float) -> str:
        e = np.array(raw[k])
        return f"{np.mean(e <= tol):.0%} ({np.mean(e):.2f})" if len(e) else "--"

    pct = lambda a, b: f"{a / b:.0%}" if b else "--"  # noqa: E731
    short = np.array(raw["stem_top"])
    top = f"{np.mean(np.abs(short) <= 0.5):.0%} ({np.median(short):.2f})" if len(short) else "--"
    got, true = np.array(raw["base"], dtype=float).reshape(-1, 2).T
    ok = np.isfinite(got)
    base = (f"{100 * np.sqrt(np.mean((got[ok] - true[ok]) ** 2)):.2f}, {np.mean(np.abs(got[ok] / true[ok] - 1) <= 0.2):.0%}"
            if ok.any() else "--")
    signed = np.array(raw["signed"], dtype=float).reshape(-1, 3)
    bias = " / ".join(f"{v:+.2f}" for v in np.nanmean(signed, axis=0)) if len(signed) else "--"
    found, n_true = sum(raw["found"]), sum(raw["n_true_trees"])
    n_found_b, n_true_b, n_ours_b = sum(raw["n_found_b"]), sum(raw["n_true_b"]), sum(raw["n_ours_b"])
    return (f"| {label} | {found}/{n_true} | {cell('height', 0.2)} | {cell('crown_width_ns', 0.3)} | "
            f"{cell('crown_width_ew', 0.3)} | {cell('tilt', 1.0)} | {n_found_b}/{n_true_b} ({pct(n_found_b, n_true_b)}) | "
            f"{sum(raw['length_ok'])} ({pct(sum(raw['length_ok']), n_found_b)}) | "
            f"{sum(raw['angle_ok'])} ({pct(sum(raw['angle_ok']), n_found_b)}) | {base} | "
            f"{pct(n_found_b, n_ours_b)} | {np.mean(raw['count_error']):.1f} (mean) | "
            f"{np.median(raw['volume']):.2f} (median) | {bias} | {top} | {cell('height_true_points', 0.2)} / "
            f"{cell('crown_width_ns_true_points', 0.3)} / {cell('crown_width_ew_true_points', 0.3)} | "
            f"{sum(raw['time']):.0f} |")


def main() -> None:
    from vdt.synthetic import plot

    names = [p for p, _ in PLOTS]
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ages", nargs="*", metavar="AGE",
                    help=f"plots to measure, of {', '.join(names)} (default: all)")
    ap.add_argument("--seeds", type=int, default=1,
                    help="plots per age: its benchmark seed, then seeds 3, 4, ... (default 1)")
    ap.add_argument("--draws", type=int, default=1,
                    help="measure_plot runs per plot, with seed=0, 1, ... (default 1)")
    a = ap.parse_args()
    if a.seeds < 1 or a.draws < 1:
        ap.error("--seeds and --draws must be at least 1")
    if set(a.ages) - set(names):
        ap.error(f"unknown plot {sorted(set(a.ages) - set(names))[0]!r}: choose from {', '.join(names)}")
    n_seeds, n_draws, only = a.seeds, a.draws, a.ages
    rows = [HEAD, "|" + " --- |" * HEAD.count(" |")]
    print(HEAD, flush=True)
    for preset, seed in [p for p in PLOTS if not only or p[0] in only]:
        seeds = [seed] + list(range(3, 3 + n_seeds - 1))
        runs = []
        for sd in seeds:
            scene = plot(preset, seed=sd)
            scanned = scene, scene.scan(seed=sd)  # scanned once, measured n_draws times
            for draw in range(n_draws):
                runs.append(evaluate(preset, sd, draw, scanned))
                rows.append(row(f"{preset} seed {sd}" + (f" draw {draw}" if n_draws > 1 else ""), runs[-1]))
                print(rows[-1], flush=True)
        if len(runs) > 1:
            label = f"{len(seeds)} seeds" + (f" x {n_draws} draws" if n_draws > 1 else "")
            rows.append(row(f"**{preset}, {label}**", pool(runs)))
            print(rows[-1], flush=True)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "skeleton_metrics.md").write_text(f"# Skeletons and Table 2 metrics ({time.strftime('%Y-%m-%d')})\n\n"
                                             + "\n".join(rows) + "\n")
    print(f"\nwritten: {OUT / 'skeleton_metrics.md'}")


if __name__ == "__main__":
    main()
