"""Branch tracing replayed on captured trees: seconds per try instead of minutes.

``skeleton_metrics.py`` measures whole plots, 1 to 2 minutes each with
branch tracing on. A change to how branches are seeded or followed
(:mod:`vdt.branches`: ``branch_seeds``, ``trace_branches``) only needs the
input of each tree's tracing, though, and that does not change with it.
So this captures, per simulated plot, what the pipeline hands each tree's
branch tracing (its points, wood, measured stem and crown base; the last
pass of each tree), with every point's true tree and first-order branch,
into ``benches/out/replay/``; and then replays ``branches.trace_branches``
on all of them and scores the traces as ``skeleton_metrics.py`` does
(:func:`skeleton_metrics.match_branches`). On 2 cores: a 20-year plot
captures in about 90 s and replays in about 10 s.

The replay sees the segmentation and the stems of the run it captured;
what tracing changes further down (the second segmentation that traced
branches seed, and so the crowns) only a ``skeleton_metrics.py`` run
shows, and its figures are the ones to record.

::

    python benches/branch_replay.py capture rubber-20y 2 3 4   # plots (preset, seeds)
    python benches/branch_replay.py capture rubber-10y 1
    python benches/branch_replay.py replay                     # every capture, a row per age
    python benches/branch_replay.py replay rubber-20y          # one age
"""

from __future__ import annotations

import inspect
import pickle
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from skeleton_metrics import OUT, match_branches, point_labels  # noqa: E402

CAPTURES = OUT / "replay"


def capture(preset: str, seed: int) -> Path:
    """Measures one simulated plot with branch tracing on and keeps the
    input of each tree's last branch tracing, with the truth to score it."""
    import vdt
    from scipy.spatial import cKDTree
    from vdt import pipeline
    from vdt.synthetic import plot

    calls: dict[int, dict[str, Any]] = {}
    traced = pipeline._trace_branches
    signature = inspect.signature(traced)

    def keep(*args: Any, **kwargs: Any) -> Any:
        a = signature.bind(*args, **kwargs).arguments  # by name: an argument moved or added does not shift the rest
        calls[a["tree_id"]] = dict(p=a["p"].copy(), wood=np.array(a["wood"]),
                                   centres=np.array([c for c, _ in a["stem_nodes"]]),
                                   radii=np.array([r for _, r in a["stem_nodes"]]), z_min=a["z_min"],
                                   step=a["step"], thickness=a["thickness"], seed=a["seed"])
        return traced(*args, **kwargs)

    scene = plot(preset, seed=seed)
    scan = scene.scan(seed=seed)
    pipeline._trace_branches = keep
    try:
        vdt.measure_plot(scan, progress=False, branch_step=0.25, seed=0)
    finally:
        pipeline._trace_branches = traced
    point_tree, point_branch = point_labels(scene, scan)
    xyz = np.asarray(scan.points.xyz)
    offset = np.floor(xyz.min(axis=0))  # the pipeline works in these local coordinates
    everything = cKDTree(xyz - offset)
    sec = scan.truth.sections
    trees = []
    for call in calls.values():
        rows = everything.query(call["p"])[1]
        tree, branch = point_tree[rows], point_branch[rows]
        ids, counts = np.unique(tree[tree >= 0], return_counts=True)
        if not len(ids):
            continue
        true_id = int(ids[counts.argmax()])
        tb = sec[(sec.tree_id == true_id) & (sec.kind == "branch_base")].reset_index(drop=True).copy()
        tb[["x", "y", "z"]] -= offset
        trees.append(dict(call, true_id=true_id, point_tree=tree, point_branch=branch, truth=tb))
    # the whole plot too, in the same coordinates: a tree's branch may go on
    # through points the segmentation gave a neighbour
    plot_points = dict(xyz=(xyz - offset).astype(np.float32), tree=point_tree, branch=point_branch)
    CAPTURES.mkdir(parents=True, exist_ok=True)
    path = CAPTURES / f"{preset}_{seed}.pkl"
    tmp = path.with_suffix(".tmp")
    with open(tmp, "wb") as f:
        pickle.dump(dict(trees=trees, plot=plot_points), f)
    tmp.replace(path)
    return path


def replay(path: Path) -> dict[str, int]:
    """``branches.trace_branches`` on every captured tree of one plot, scored:
    true branches, traced, found, of those with length within 20 % and
    angle within 5 degrees, and the seconds spent."""
    from vdt import branches

    with open(path, "rb") as f:
        trees = pickle.load(f)["trees"]
    tot = dict(n_true=0, traced=0, found=0, length_ok=0, angle_ok=0, seconds=0.0)
    for t in trees:
        t0 = time.perf_counter()
        fb = branches.trace_branches(t["p"], t["wood"], t["centres"], t["radii"], z_min=t["z_min"] - 0.3,
                                    step=t["step"], thickness=t["thickness"], seed=t["seed"])
        tot["seconds"] += time.perf_counter() - t0
        tb = t["truth"]
        tot["n_true"] += len(tb)
        tot["traced"] += len(fb)
        points = [np.unique(np.concatenate([sl.index[piece] for sl, piece in b.slices])) for b in fb]
        origins = np.array([b.origin for b in fb]).reshape(-1, 3)
        for i, j in match_branches(tb, t["true_id"], points, origins, t["point_tree"], t["point_branch"]):
            tot["found"] += 1
            tot["length_ok"] += abs(fb[j].length / tb.loc[i, "length"] - 1) <= 0.2
            tot["angle_ok"] += abs(fb[j].included_angle - tb.loc[i, "included_angle"]) <= 5.0
    return tot


def command(usage: str, capture: Callable[[str, int], Path]) -> list[str] | None:
    """A replay script's command line: ``capture PRESET SEED...`` captures
    those plots (and gives None); ``replay ARGS...`` gives ARGS; anything
    else stops with ``usage``."""
    args = sys.argv[1:]
    if len(args) >= 3 and args[0] == "capture":
        for seed in args[2:]:
            print(f"captured: {capture(args[1], int(seed))}", flush=True)
        return None
    if not args or args[0] != "replay":
        raise SystemExit(usage)
    return args[1:]


def main() -> None:
    args = command(__doc__, capture)
    if args is None:
        return
    files = sorted(CAPTURES.glob("*.pkl"))
    if args:
        files = [f for f in files if f.stem.rsplit("_", 1)[0] in args]
    if not files:
        raise SystemExit(f"no captures in {CAPTURES}: run `python benches/branch_replay.py capture rubber-10y 1` first")
    print("| plot | branches found | length within 20 % | angle within 5 deg | traced that are true | seconds |")
    print("| --- | --- | --- | --- | --- | --- |")
    ages: dict[str, dict[str, float]] = {}
    for f in files:
        tot = replay(f)
        age = ages.setdefault(f.stem.rsplit("_", 1)[0], {})
        for k, v in tot.items():
            age[k] = age.get(k, 0) + v
    for age, tot in ages.items():
        found = tot["found"]
        print(f"| {age} ({sum(f.stem.startswith(age + '_') for f in files)} plots) | {found}/{tot['n_true']} "
              f"({found / max(tot['n_true'], 1):.0%}) | {tot['length_ok'] / max(found, 1):.0%} | "
              f"{tot['angle_ok'] / max(found, 1):.0%} | {found / max(tot['traced'], 1):.0%} | {tot['seconds']:.0f} |")


if __name__ == "__main__":
    main()
