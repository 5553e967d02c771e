"""Twig finding replayed on captured plots: how many of the traced branches' twigs are found.

A traced branch's twigs (second-order branches, a centimetre thick) claim
the leaves round them for their tree's crown (``vdt.branches.twig_lines``,
then ``vdt.segmentation.claim_round``); the crown widths of
``skeleton_metrics.py`` hang on them. This captures, per simulated plot,
what the pipeline hands its branch reach (``crowns.traced_reach``: the
first pass's traced branches and the plot's points), with every point's
true tree and part, into ``benches/out/twigs/``, stopping the run there;
and replays the branches' reach and their twigs on every capture.

A true twig counts if at least 10 of its points were scanned and one lies
within 15 cm of its traced branch's axis (as far as the branch was
followed, and on over its thin end: ``branches.with_thin_end``); it is found if 3 of the points a twig line takes are its own.
Per age the table gives the twigs found, how far along them the lines
reach (summed over the found ones), how many lines were taken, and the
share of the lines' points that are their branch's tree's (the rest are
a neighbour's: they claim the wrong leaves).

On 2 cores a plot captures in about a minute and replays in one to two::

    python benches/twig_replay.py capture rubber-10y 1 3    # plots (preset, seeds)
    python benches/twig_replay.py replay                    # every capture, the defaults
    python benches/twig_replay.py replay min_cover=0.7 max_gap=0.1   # other twig_lines settings
    python benches/twig_replay.py replay over_thin_end=1   # over the branches' thin ends too
    python benches/twig_replay.py replay over_thin_end=1 clearance=0.3
    python benches/twig_replay.py replay over_thin_end=1 clearance=0.000001 stem_clearance=0.8
"""

from __future__ import annotations

import pickle
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from branch_replay import command  # noqa: E402
from skeleton_metrics import OUT, part_labels, point_labels  # noqa: E402

CAPTURES = OUT / "twigs"


class _Captured(BaseException):
    """Stops a measure_plot once its branch reach's input is kept (not an
    Exception: the pipeline's own fallback must not catch it)."""


def capture(preset: str, seed: int) -> Path:
    """Runs one simulated plot up to its branch reach and keeps that
    stage's input, with each point's true tree, first-order branch and part."""
    import vdt
    from vdt import crowns, pipeline
    from vdt.synthetic import plot

    got: dict[str, Any] = {}
    reach, denoise = crowns.traced_reach, pipeline.filter_noise

    def keep(first: Any, xyz: Any, free: Any, branch_step: float, stem_step: float, thickness: float,
             max_thickness: float, seed: int = 0, tops: Any = None) -> Any:
        _, _, jobs_meta, slice_members, branch_rows = first
        got.update(jobs_meta=jobs_meta, slice_members=slice_members, branch_rows=branch_rows, xyz=xyz.copy(),
                   free=free.copy(), branch_step=branch_step, thickness=thickness, seed=seed)
        raise _Captured

    def kept_rows(cloud: Any, *args: Any, **kwargs: Any) -> Any:
        out = denoise(cloud, *args, **kwargs)
        got["rows"] = np.flatnonzero(out[1])
        return out

    scene = plot(preset, seed=seed)
    scan = scene.scan(seed=seed)
    crowns.traced_reach, pipeline.filter_noise = keep, kept_rows
    try:
        vdt.measure_plot(scan, progress=False, branch_step=0.25, seed=0)
    except _Captured:
        pass
    finally:
        crowns.traced_reach, pipeline.filter_noise = reach, denoise
    if "free" not in got:
        raise SystemExit(f"{preset} seed {seed}: the run never reached its branch reach (no branches traced?)")
    rows = got.pop("rows")
    xyz = np.asarray(scan.points.xyz)
    # the pipeline's points are the denoised rows, in order, less its local origin
    if not np.allclose(got["xyz"], xyz[rows] - np.floor(xyz.min(axis=0)), atol=1e-6):
        raise SystemExit("the captured points are not the denoised rows of the scan: the pipeline changed")
    tree, branch = point_labels(scene, scan)
    part, first_of = part_labels(scene, scan, tree)
    got.update(tree=tree[rows], branch=branch[rows], part=part[rows], first_of=first_of)
    CAPTURES.mkdir(parents=True, exist_ok=True)
    path = CAPTURES / f"{preset}_{seed}.pkl"
    tmp = path.with_suffix(".tmp")
    with open(tmp, "wb") as f:
        pickle.dump(got, f)
    tmp.replace(path)
    return path


def replay(path: Path, **options: Any) -> Counter:
    """The captured branches followed on as the pipeline follows them, their
    twigs found as the pipeline finds them (``crowns.branch_twigs(**options)``) and scored."""
    from scipy.spatial import cKDTree
    from vdt import branches, crowns

    with open(path, "rb") as f:
        c = pickle.load(f)
    xyz, free, tree, part, first_of = c["xyz"], c["free"], c["tree"], c["part"], c["first_of"]
    kd = cKDTree(xyz[free])
    t0 = time.perf_counter()
    first = (None, None, c["jobs_meta"], c["slice_members"], c["branch_rows"])
    pieces, axes, radii, passing = crowns.followed_branches(first, kd, free, c["branch_step"], c["thickness"])
    # each true tree's parts' points, grouped once rather than read off the
    # whole plot for every twig
    key = np.unique(np.c_[tree, part], axis=0, return_inverse=True)
    order = np.argsort(key[1].ravel(), kind="stable")
    groups = np.split(order, np.cumsum(np.bincount(key[1].ravel()))[:-1])
    points_of = {(int(t), int(p)): xyz[g] for (t, p), g in zip(key[0], groups)}
    tot: Counter = Counter()
    twigs = crowns.branch_twigs(kd, c["branch_rows"], axes, radii, passing, c["seed"],
                                stems=crowns.stem_nodes(c["jobs_meta"]), **options)
    for b, axis, r, found in zip(c["branch_rows"], axes, radii, twigs):
        if found is None:
            continue
        own = np.concatenate(pieces[(b["tree_id"], b["branch_id"])])
        labelled = c["branch"][own] > 0
        if not labelled.any():
            continue
        pairs, counts = np.unique(np.c_[tree[own][labelled], c["branch"][own][labelled]], axis=0, return_counts=True)
        true_tree, true_branch = (int(v) for v in pairs[counts.argmax()])
        tot["lines"] += len(found)
        reach: dict[int, float] = {}
        for t in found:
            rows = free[t.points]
            tot["points"] += len(rows)
            mine = rows[tree[rows] == true_tree]
            tot["points_own"] += len(mine)
            for p, n in Counter(part[mine].tolist()).items():
                if n >= 3:
                    reach[p] = max(reach.get(p, 0.0), t.length)
        on_axis = cKDTree(branches.with_thin_end(kd, axis, r)[0])  # the same twigs, either way
        for p, first_order in first_of[true_tree].items():
            if first_order != true_branch or p in (true_branch, 0) or p < 0:
                continue
            pts = points_of.get((true_tree, p), np.zeros((0, 3)))
            if len(pts) < 10:
                continue
            d = on_axis.query(pts)[0]
            if d.min() > 0.15:
                continue
            tot["twigs"] += 1
            if p in reach:
                length = float(np.linalg.norm(pts - pts[d.argmin()], axis=1).max())
                tot["found"] += 1
                tot["length"] += length
                tot["reached"] += min(reach[p], length)
    tot["seconds"] = time.perf_counter() - t0
    return tot


def main() -> None:
    args = command(__doc__, capture)
    if args is None:
        return
    options = {}
    for a in args:
        key, _, value = a.partition("=")
        options[key] = int(value) if key in ("starts", "draws", "over_thin_end") else float(value)
    files = sorted(CAPTURES.glob("*.pkl"))
    if not files:
        raise SystemExit(f"no captures in {CAPTURES}: run `python benches/twig_replay.py capture rubber-10y 1` first")
    print(f"twig_lines({', '.join(f'{k}={v}' for k, v in options.items())})")
    print("| plot | twigs found | length reached | lines | points their tree's | seconds |")
    print("| --- | --- | --- | --- | --- | --- |")
    ages: dict[str, Counter] = {}
    for f in files:
        ages.setdefault(f.stem.rsplit("_", 1)[0], Counter()).update(replay(f, **options))
    for age, t in ages.items():
        n = sum(f.stem.rsplit("_", 1)[0] == age for f in files)
        print(f"| {age} ({n} plot{'s' if n > 1 else ''}) | {t['found']}/{t['twigs']} ({t['found'] / max(t['twigs'], 1):.0%}) | "
              f"{t['reached'] / max(t['length'], 1e-9):.0%} | {t['lines']} | {t['points_own'] / max(t['points'], 1):.0%} | "
              f"{t['seconds']:.0f} |", flush=True)


if __name__ == "__main__":
    main()
