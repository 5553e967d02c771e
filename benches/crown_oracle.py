"""How far better twigs could take the crown widths: the pipeline with its twigs helped by the truth.

After the second segmentation, each traced branch's twigs
(``vdt.branches.twig_lines``) claim the leaves round them for their tree
(``vdt.segmentation.claim_round``), and the crown widths of
``skeleton_metrics.py`` hang on those claims. This runs
``skeleton_metrics.evaluate`` (one draw, ``measure_plot(seed=0)``) with
``crowns.traced_reach`` patched so that the claims are the pipeline's
twigs plus, from the simulator's labels:

- ``none``: nothing (the pipeline as it is);
- ``extend``: every point of each twig the pipeline's lines found (three
  of the tree's line points on it), its leaves too: what finding the
  same twigs to their tips would give;
- ``alltwigs``: every point of every twig of each first-order branch the
  tree's traced branches follow (20 of their points on it), its leaves
  too: what a perfect twig finder on the traced branches would give.

A twig is a part of the tree that is not the stem or a first-order branch
(``Tree.first_order``); a leaf carries the part that bears it. About 2.5
minutes per plot on 2 cores::

    python benches/crown_oracle.py alltwigs rubber-10y 1 3 4   # mode, preset, seeds
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import skeleton_metrics as sm  # noqa: E402

MODES = ("none", "extend", "alltwigs")


def _helped(mode: str, truth: dict[str, Any]) -> tuple[Any, Any]:
    """``crowns.traced_reach`` with its twigs helped by the truth
    (``truth``: each scan point's tree and part, each tree's parts'
    first-order branch, and the rows the noise filter kept, filled in as
    the run goes); and ``filter_noise``, wrapped to record those rows."""
    from vdt import crowns, pipeline

    reach, denoise = crowns.traced_reach, pipeline.filter_noise

    def kept_rows(cloud: Any, *args: Any, **kwargs: Any) -> Any:
        out = denoise(cloud, *args, **kwargs)
        truth["rows"] = np.flatnonzero(out[1])  # the pipeline's points are these rows, in order
        return out

    def helped(first: Any, xyz: Any, free: Any, *args: Any, **kwargs: Any) -> Any:
        known, twigs = reach(first, xyz, free, *args, **kwargs)
        if mode == "none":
            return known, twigs
        tree, part = truth["tree"][truth["rows"]], truth["part"][truth["rows"]]
        first_of = truth["first_of"]
        out = dict(twigs)
        for tid in set(known) | set(twigs):
            mine = known[tid] if tid in known else twigs[tid]
            ids, counts = np.unique(tree[mine][tree[mine] >= 0], return_counts=True)
            if not len(ids):
                continue
            true_id = int(ids[counts.argmax()])
            parts: set[int] = set()
            if mode == "extend" and tid in twigs:
                t = twigs[tid][tree[twigs[tid]] == true_id]
                p, n = np.unique(part[t], return_counts=True)
                parts = {int(q) for q in p[n >= 3] if q > 0 and first_of[true_id].get(int(q), -1) != q}
            elif mode == "alltwigs" and tid in known:
                k = known[tid][tree[known[tid]] == true_id]
                fo = np.array([first_of[true_id].get(int(q), -1) for q in part[k]], dtype=int)
                b, n = np.unique(fo[fo > 0], return_counts=True)
                followed = set(b[n >= 20].tolist())
                parts = {q for q, f in first_of[true_id].items() if f in followed and q != f and q > 0}
            if parts:
                add = np.flatnonzero((tree == true_id) & np.isin(part, list(parts)))
                out[tid] = np.unique(np.r_[twigs.get(tid, np.zeros(0, np.intp)), add])
        return known, out

    return helped, kept_rows


def main() -> None:
    args = sys.argv[1:]
    if len(args) < 3 or args[0] not in MODES:
        raise SystemExit(__doc__)
    from vdt import crowns, pipeline
    from vdt.synthetic import plot

    mode, preset, seeds = args[0], args[1], [int(s) for s in args[2:]]
    truth: dict[str, Any] = {}
    saved = crowns.traced_reach, pipeline.filter_noise
    crowns.traced_reach, pipeline.filter_noise = _helped(mode, truth)
    runs = []
    print(sm.HEAD)
    try:
        for seed in seeds:
            scene = plot(preset, seed=seed)
            scan = scene.scan(seed=seed)
            tree, _ = sm.point_labels(scene, scan)
            part, first_of = sm.part_labels(scene, scan, tree)
            truth.update(tree=tree, part=part, first_of=first_of)
            runs.append(sm.evaluate(preset, seed, 0, scanned=(scene, scan)))
            print(sm.row(f"{mode}: {preset} seed {seed}", runs[-1]), flush=True)
    finally:
        crowns.traced_reach, pipeline.filter_noise = saved
    if len(runs) > 1:
        print(sm.row(f"**{mode}: {preset}, {len(runs)} seeds**", sm.pool(runs)), flush=True)


if __name__ == "__main__":
    main()
