"""Skeletons and the tree metrics of the paper's Table 2 against simulator truth.

For the paper's three rubber plots (ages 5, 10, 20; ten trees; five
scanners, 2 mrad, 4 mm noise) ``vdt.measure_plot`` runs with branch tracing
on (``branch_step=0.25``) and every found tree (stem base within 30 cm of a
true one) is compared with its truth:

- height (target within 0.2 m), crown widths N-S and E-W (within 0.3 m),
  stem tilt (within 1 degree): the share of trees within the target and the
  mean absolute error;
- first-order branches: the share of true branches found (traced branches
  and true ones are paired one to one with the least total distance
  between their origins, where each branch's axis meets the stem's, and a
  pair within 35 cm counts), of those the share with length within 20 % and
  included angle within 5 degrees (targets 80 %, and the two tolerances);
  the share of traced branches that are true ones, and the mean error of
  the number of branches per tree (Table 2's count);
- stem volume: the skeleton's frusta against the true sections (area x 0.5 m).

Prints a table and writes ``benches/out/skeleton_metrics.md``. About 6
minutes on 2 cores::

    python benches/skeleton_metrics.py              # all three
    python benches/skeleton_metrics.py rubber-10y   # one
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "benches" / "out"
#: Largest distance (m) between a traced branch's origin and the true one it is paired with.
MATCH = 0.35


def main() -> None:
    import vdt
    from vdt.synthetic import plot

    head = ("| plot | trees found | height within 0.2 m (MAE) | N-S width within 0.3 m (MAE) | "
            "E-W width within 0.3 m (MAE) | tilt within 1 deg (MAE) | branches found | length within 20 % | "
            "angle within 5 deg | traced that are true | branch count error | stem volume / truth | time (s) |")
    rows = [head, "|" + " --- |" * 13]
    print(head, flush=True)
    plots = (("rubber-5y", 0), ("rubber-10y", 1), ("rubber-20y", 2))
    only = sys.argv[1:]  # e.g. ``rubber-10y``: just that plot
    for preset, seed in [p for p in plots if not only or p[0] in only]:
        scan = plot(preset, seed=seed).scan(seed=seed)
        t0 = time.perf_counter()
        res = vdt.measure_plot(scan, progress=False, branch_step=0.25)
        dt = time.perf_counter() - t0
        truth, sec = scan.truth.trees, scan.truth.sections
        t = res.trees
        err: dict[str, list[float]] = {k: [] for k in ("height", "crown_width_ns", "crown_width_ew", "tilt")}
        vol = []
        found = 0
        n_true_b = n_found_b = n_len = n_ang = n_ours_b = 0
        n_count_err: list[int] = []
        for _, tr in truth.iterrows():
            d = np.hypot(t["x"] - tr["x"], t["y"] - tr["y"])
            if not len(d) or d.min() > 0.3:
                continue
            found += 1
            got = t.loc[d.idxmin()]
            for k in err:
                err[k].append(abs(float(got[k]) - float(tr[k])))
            ts = sec[(sec.tree_id == tr["tree_id"]) & (sec.kind == "stem")]
            vol.append(float(got["stem_volume"]) / float((ts["area"] * 0.5).sum()))
            tb = sec[(sec.tree_id == tr["tree_id"]) & (sec.kind == "branch_base")].reset_index(drop=True)
            fb = res.branches[res.branches.tree_id == got["tree_id"]].reset_index(drop=True)
            n_true_b += len(tb)
            n_ours_b += len(fb)
            n_count_err.append(abs(len(fb) - len(tb)))
            if not len(fb) or not len(tb):
                continue
            # one traced branch per true one: the pairing with the least total
            # distance between origins, where the branch's axis meets the
            # stem's (a traced branch's x, y, z; the truth's base section
            # centre less its arc length s along the tangent)
            true_origin = tb[["x", "y", "z"]].to_numpy() - tb[["s"]].to_numpy() * tb[["tx", "ty", "tz"]].to_numpy()
            dist = np.linalg.norm(true_origin[:, None] - fb[["x", "y", "z"]].to_numpy()[None], axis=2)
            ti, fi = linear_sum_assignment(np.where(dist <= MATCH, dist, 1e6))
            for i, j in zip(ti, fi):
                if dist[i, j] > MATCH:
                    continue
                n_found_b += 1
                n_len += abs(fb.loc[j, "length"] / tb.loc[i, "length"] - 1) <= 0.2
                n_ang += abs(fb.loc[j, "included_angle"] - tb.loc[i, "included_angle"]) <= 5.0

        def cell(k: str, tol: float) -> str:
            e = np.array(err[k])
            return f"{np.mean(e <= tol):.0%} ({np.mean(e):.2f})" if len(e) else "--"

        pct = lambda a, b: f"{a / b:.0%}" if b else "--"  # noqa: E731
        rows.append(f"| {preset} seed {seed} | {found}/{len(truth)} | {cell('height', 0.2)} | "
                    f"{cell('crown_width_ns', 0.3)} | {cell('crown_width_ew', 0.3)} | {cell('tilt', 1.0)} | "
                    f"{n_found_b}/{n_true_b} ({pct(n_found_b, n_true_b)}) | {pct(n_len, n_found_b)} | "
                    f"{pct(n_ang, n_found_b)} | {pct(n_found_b, n_ours_b)} | {np.mean(n_count_err):.1f} (mean) | "
                    f"{np.median(vol):.2f} (median) | {dt:.0f} |")
        print(rows[-1], flush=True)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "skeleton_metrics.md").write_text(f"# Skeletons and Table 2 metrics ({time.strftime('%Y-%m-%d')})\n\n"
                                             + "\n".join(rows) + "\n")
    print(f"\nwritten: {OUT / 'skeleton_metrics.md'}")


if __name__ == "__main__":
    main()
