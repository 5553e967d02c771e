"""How well the plot's points are given to their trees, against simulator truth.

Issue 6's heights (within 0.2 m) and crown widths (within 0.3 m) are as good
as the segmentation. For the three rubber plots of
``benches/skeleton_metrics.py`` (5, 10, 20 years) this runs the stages of
``vdt.measure_plot`` up to the segmentation once (noise filter, ground,
wood/leaf score, stem detection) and then ``segment_trees`` with:

- ``pipeline``: the pipeline's settings (wood mask at
  ``vdt.pipeline.PATH_WOOD_THRESHOLD``, ``leaf_cost`` 5, ``float_gap`` 1.5 m);
- ``float_gap=0``: no longer jumps for floating crown tops;
- ``true wood``: the simulator's stem and branch labels as the wood mask,
  what a perfect wood/leaf score would give;
- ``true trees``: the simulator's tree of every point, what a perfect
  segmentation would give (of the points the noise filter keeps).

For each it prints the share of branch points and of leaf points given to
their own tree, and the share of trees with height within 0.2 m and crown
widths within 0.3 m (crown points above the truth's crown base; the
pipeline uses its own crown base and takes back points the noise filter
dropped, so its figures in ``skeleton_metrics`` differ a little). About 3
minutes on 2 cores::

    python benches/segmentation.py              # all three
    python benches/segmentation.py rubber-20y   # one
"""

from __future__ import annotations

import sys
import time

import numpy as np


def main() -> None:
    from vdt.ground import filter_noise, ground_stage
    from vdt.pipeline import PATH_WOOD_THRESHOLD
    from vdt.pointcloud import PointCloud
    from vdt.segmentation import detect_stems, segment_trees
    from vdt.synthetic import plot
    from vdt.synthetic.trees import BRANCH, LEAF, STEM
    from vdt.woodleaf import separate_wood

    head = ("| plot | segmentation | branch points right | leaf points right | height within 0.2 m (MAE) | "
            "N-S width within 0.3 m (MAE) | E-W width within 0.3 m (MAE) | time (s) |")
    plots = (("rubber-5y", 0), ("rubber-10y", 1), ("rubber-20y", 2))
    only = sys.argv[1:]
    if set(only) - {p for p, _ in plots}:
        raise SystemExit(__doc__)
    print(head + "\n|" + " --- |" * 8, flush=True)
    for preset, seed in [p for p in plots if not only or p[0] in only]:
        scan = plot(preset, seed=seed).scan(seed=seed)
        cloud = scan.points
        # the pipeline's order of stages, on coordinates shifted as it shifts them
        offset = np.floor(cloud.xyz.min(axis=0))
        denoised, kept, _ = filter_noise(PointCloud(cloud.xyz - offset, cloud.attributes, dict(cloud.meta)))
        g = ground_stage(denoised, denoise=False)
        xyz, height = g.cloud.xyz, g.height
        above = np.flatnonzero(~g.ground)
        path_wood = np.zeros(len(xyz), bool)
        path_wood[above] = separate_wood(xyz[above]).at(PATH_WOOD_THRESHOLD)
        det = detect_stems(xyz, height)
        true_tree = np.asarray(cloud.attributes["tree_id"])[kept]
        cls = np.asarray(cloud.attributes["classification"])[kept]
        truth = scan.truth.trees
        base = truth[["x", "y", "z"]].to_numpy() - offset
        # the true tree of each detected stem: the nearest true base
        stem_truth = {s.tree_id: int(truth.tree_id.iloc[np.argmin(np.hypot(*(base[:, :2] - [s.x, s.y]).T))])
                      for s in det.stems}

        def row(name: str, labels: np.ndarray, seconds: float) -> None:
            right = {c: f"{np.mean(labels[(cls == c) & (true_tree >= 0)] == true_tree[(cls == c) & (true_tree >= 0)]):.1%}"
                     for c in (BRANCH, LEAF)}
            err = {k: [] for k in ("height", "crown_width_ns", "crown_width_ew")}
            for (_, tr), b in zip(truth.iterrows(), base):
                mine = labels == tr.tree_id
                h = xyz[mine, 2] - b[2]
                crown = xyz[mine][h >= tr.crown_base_height]
                err["height"].append(abs(h.max() - tr.height) if len(h) else np.inf)
                ext = np.ptp(crown[:, :2], axis=0) if len(crown) else np.zeros(2)
                err["crown_width_ew"].append(abs(ext[0] - tr.crown_width_ew))
                err["crown_width_ns"].append(abs(ext[1] - tr.crown_width_ns))
            cell = {k: f"{np.mean(np.array(v) <= tol):.0%} ({np.mean(v):.2f})"
                    for (k, v), tol in zip(err.items(), (0.2, 0.3, 0.3))}
            print(f"| {preset} seed {seed} | {name} | {right[BRANCH]} | {right[LEAF]} | {cell['height']} | "
                  f"{cell['crown_width_ns']} | {cell['crown_width_ew']} | {seconds:.1f} |", flush=True)

        def run(name: str, **kw) -> None:
            t0 = time.perf_counter()
            seg = segment_trees(xyz, height, det, exclude=g.ground, **{"wood": path_wood, "leaf_cost": 5.0, **kw})
            dt = time.perf_counter() - t0
            row(name, np.array([stem_truth.get(int(t), -2) for t in range(seg.tree_id.max() + 1)])[seg.tree_id]
                if len(det.stems) else np.full(len(xyz), -2), dt)

        run("pipeline")
        run("float_gap=0", float_gap=0.0)
        run("true wood", wood=(cls == STEM) | (cls == BRANCH))
        row("true trees", true_tree, 0.0)


if __name__ == "__main__":
    main()
