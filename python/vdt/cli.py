"""The ``vdt`` command.

- ``vdt measure INPUT -o OUTDIR``: the whole pipeline on a plot scan
  (:func:`vdt.measure_plot`), writing the trees and sections tables, a
  labelled copy of the points and ``run.json``.
- ``vdt demo``: simulates a 10-tree plot, scans it, measures it and prints
  the trees beside the truth, with the outputs and a figure.
- ``vdt tape-demo``: stem cross-sections of known shape measured by the tape,
  truth beside measurement, with figures of the footprints.
- ``vdt simulate``: writes a simulated scan and its truth.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


from . import __version__, measure_slice, measure_slices
from .export import atomic_path
from .synthetic import buttressed, circle, ellipse, fluted, lobed


def _demo_cases() -> list[tuple[str, object, np.ndarray]]:
    cases = []
    for shape, n, noise in [
        (circle(0.15), 2000, 0.0),
        (ellipse(0.19, 0.13, angle=0.5), 2000, 0.0),
        (lobed(0.14, 0.12, 5), 2000, 0.0),
        (fluted(0.16, depth=0.006, flutes=14), 2500, 0.0),
        (buttressed(0.2, 4), 3000, 0.0),
        (circle(0.05), 600, 0.0),
    ]:
        cases.append((shape.name, shape, shape.sample(n, noise=noise, seed=len(cases))))
    return cases


def _write_figure_atomically(fig, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=130)


def tape_demo(outdir: Path, method: str, threads: int | None) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = _demo_cases()
    print(f"vdt {__version__}: virtual diameter tape on {len(cases)} simulated stem cross-sections "
          f"(method={method})\n")
    t0 = time.perf_counter()
    results = measure_slices([xy for _, _, xy in cases], method=method, threads=threads,
                             keep_footprint=True, on_error="record")
    elapsed = time.perf_counter() - t0
    head = (f"{'shape':22s} {'points':>6s} {'true tape D':>11s} {'VDT girth D':>11s} {'error':>8s} "
            f"{'true area':>10s} {'VDT area':>10s} {'error':>7s} {'bounces':>7s}")
    print(head)
    print(f"{'':22s} {'':>6s} {'(cm)':>11s} {'(cm)':>11s} {'(mm)':>8s} {'(cm2)':>10s} {'(cm2)':>10s} "
          f"{'(%)':>7s}")
    for (name, shape, xy), m in zip(cases, results):
        if not m.closed:
            print(f"{name:22s} {len(xy):6d}  not closed: {m.error or 'detector got inside'}")
            continue
        print(f"{name:22s} {len(xy):6d} {shape.tape_diameter * 100:11.2f} {m.girth_diameter * 100:11.2f} "
              f"{(m.girth_diameter - shape.tape_diameter) * 1000:+8.2f} {shape.area * 1e4:10.1f} "
              f"{m.area * 1e4:10.1f} {(m.area / shape.area - 1) * 100:+7.2f} {m.diagnostics.bounces:7d}")
    print(f"\nmeasured in {elapsed:.2f} s")
    fig, axes = plt.subplots(2, 3, figsize=(13, 8.6))
    for ax, (name, _, _), m in zip(axes.flat, cases, results):
        m.plot(ax=ax, title=f"{name}\ngirth D {m.girth_diameter * 100:.2f} cm")
    fig.suptitle("Virtual diameter tape: footprint (green), points (black), cross-section (red)")
    fig.tight_layout()
    path = outdir / "demo-footprints.png"
    _write_figure_atomically(fig, path)
    print(f"figure: {path}")

    # The walk in progress on one stem: the paper's Fig. 5e-h.
    name, shape, xy = cases[2]
    stages = [measure_slice(xy, max_bounces=b) for b in (20, 200)] + [results[2]]
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.6))
    for ax, m in zip(axes, stages):
        d = m.diagnostics
        state = f"converged after {d.bounces} bounces" if d.converged else f"after {d.bounces} bounces"
        m.plot(ax=ax, title=f"{state}\n" + (f"area {m.area * 1e4:.1f} cm² (true {shape.area * 1e4:.1f})"
                                             if m.closed else "not yet closed around the stem"))
    fig.suptitle(f"The tape shrinking onto a {name} stem")
    fig.tight_layout()
    path = outdir / "demo-walk.png"
    _write_figure_atomically(fig, path)
    print(f"figure: {path}")
    return 0 if all(m.closed for m in results) else 1


def _units(text: str | None) -> str | float | None:
    """``--units``: a name as it stands, a number as metres per unit."""
    if text is None:
        return None
    try:
        return float(text)
    except ValueError:
        return text


def measure(args: argparse.Namespace) -> int:
    from .pipeline import measure_plot

    if not Path(args.input).exists():
        print(f"vdt measure: {args.input}: no such file", file=sys.stderr)
        return 2
    try:
        result = measure_plot(args.input, step=args.step, thickness=args.thickness, method=args.method,
                              jobs=args.jobs, seed=args.seed, progress=not args.quiet,
                              branch_step=0.25 if args.branches else None, crown_alpha=args.crown_alpha,
                              units=_units(args.units))
    except (ValueError, TypeError, OSError) as e:
        print(f"vdt measure: {e}", file=sys.stderr)
        return 2
    paths = result.write(args.outdir, points=not args.no_points)
    if args.export:
        paths.update(result.export(args.outdir))
    print(result.summary())
    for kind, path in paths.items():
        print(f"{kind}: {path}")
    return 0


def _demo_figure(result, truth, matched, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(13, 6))
    a.scatter(truth["x"], truth["y"], s=80, facecolors="none", edgecolors="k", label="true stem bases")
    t = result.trees
    a.scatter(t["x"], t["y"], s=12, c="tab:red", label="found by vdt")
    for _, row in t.iterrows():
        if np.isfinite(row["dbh"]):
            a.add_patch(plt.Circle((row["x_dbh"], row["y_dbh"]), row["dbh"] * 2, fill=False, color="tab:green"))
        a.annotate(str(row["tree_id"]), (row["x"], row["y"]), textcoords="offset points", xytext=(6, 6))
    a.set_aspect("equal")
    a.set_xlabel("x (m)")
    a.set_ylabel("y (m)")
    a.set_title("Plot map: stems found (DBH circles drawn 4x)")
    a.legend(loc="best", fontsize=8, framealpha=0.9)
    a.margins(0.15)
    ok = matched.dropna(subset=["dbh"])
    lo, hi = ok["true_dbh"].min() * 100 - 1, ok["true_dbh"].max() * 100 + 1
    b.plot([lo, hi], [lo, hi], "k--", lw=1)
    b.scatter(ok["true_dbh"] * 100, ok["dbh"] * 100, label="virtual diameter tape")
    b.scatter(ok["true_dbh"] * 100, ok["dbh_circle"] * 100, marker="x", label="circle fit (least squares)")
    b.set_xlabel("true DBH (cm)")
    b.set_ylabel("measured DBH (cm)")
    b.set_title("DBH against the simulator's truth")
    b.legend()
    fig.tight_layout()
    _write_figure_atomically(fig, path)
    plt.close(fig)


def demo(args: argparse.Namespace) -> int:
    import pandas as pd

    from .pipeline import measure_plot
    from .synthetic import plot

    outdir: Path = args.outdir
    print(f"vdt {__version__} demo: a simulated {args.preset} plot of 10 trees, scanned from five positions "
          f"({args.resolution} mrad, 4 mm noise), measured by the whole pipeline\n")
    t0 = time.perf_counter()
    scene = plot(args.preset, seed=args.seed)
    scan = scene.scan(resolution=args.resolution * 1e-3, seed=args.seed, threads=args.jobs)
    t1 = time.perf_counter()
    print(f"simulated scan: {len(scan.points):,} points in {t1 - t0:.1f} s")
    result = measure_plot(scan, jobs=args.jobs, seed=args.seed, progress=not args.quiet,
                          branch_step=None if args.no_branches else 0.25)
    t2 = time.perf_counter()
    print(f"measured in {t2 - t1:.1f} s (" + ", ".join(f"{k} {v:.1f} s" for k, v in result.timings.items()
                                                      if k != "total") + ")\n")
    truth = scan.truth.trees
    rows = []
    for _, tr in truth.iterrows():
        t = result.trees
        d = np.hypot(t["x"] - tr["x"], t["y"] - tr["y"]) if len(t) else pd.Series(dtype=float)
        k = int(d.idxmin()) if len(d) and d.min() < 0.3 else None
        got = t.loc[k] if k is not None else None
        rows.append({"true_id": int(tr["tree_id"]), "tree_id": got["tree_id"] if got is not None else None,
                     "offset_cm": d.min() * 100 if got is not None else np.nan, "true_dbh": tr["dbh"],
                     "dbh": got["dbh"] if got is not None else np.nan,
                     "dbh_circle": got["dbh_circle"] if got is not None else np.nan,
                     "true_height": tr["height"], "height": got["height"] if got is not None else np.nan,
                     "true_crown_base": tr["crown_base_height"],
                     "stem_top": got["stem_top"] if got is not None else np.nan})
    m = pd.DataFrame(rows)
    print(f"{'true':>4s} {'found':>5s} {'offset':>6s} {'true DBH':>8s} {'VDT DBH':>8s} {'error':>6s} "
          f"{'circle':>7s} {'true h':>6s} {'height':>6s}")
    print(f"{'tree':>4s} {'as':>5s} {'(cm)':>6s} {'(cm)':>8s} {'(cm)':>8s} {'(mm)':>6s} {'(cm)':>7s} "
          f"{'(m)':>6s} {'(m)':>6s}")
    for _, r in m.iterrows():
        found = "-" if pd.isna(r["tree_id"]) else str(int(r["tree_id"]))
        print(f"{int(r['true_id']):4d} {found:>5s} {r['offset_cm']:6.1f} {r['true_dbh'] * 100:8.2f} {r['dbh'] * 100:8.2f} "
              f"{(r['dbh'] - r['true_dbh']) * 1000:+6.1f} {r['dbh_circle'] * 100:7.2f} {r['true_height']:6.2f} "
              f"{r['height']:6.2f}")
    err = (m["dbh"] - m["true_dbh"]).dropna()
    found = int(m["tree_id"].notna().sum())
    false = len(result.trees) - found
    print(f"\n{found} of {len(truth)} trees found, {false} false; DBH RMSE {np.sqrt(np.mean(err ** 2)) * 100:.2f} cm "
          f"(circle fit {np.sqrt(np.nanmean((m['dbh_circle'] - m['true_dbh']) ** 2)) * 100:.2f} cm)")
    cols = ["height", "crown_width_ns", "crown_width_ew", "crown_volume", "tilt"]
    if not args.no_branches:
        cols += ["n_branches", "branch_length_mean", "included_angle_mean"]
    ours = result.table2()
    from .metrics import plot_summary

    theirs = plot_summary(truth, cols)
    print("\nTable 2 (mean ± sd over the trees): vdt | truth")
    for c in cols:
        print(f"  {c:19s} {ours.loc[c, 'text']:>14s} | {theirs.loc[c, 'text']}")
    paths = result.write(outdir, points=not args.no_points)
    paths.update(result.export(outdir))
    fig = outdir / "demo-plot.png"
    _demo_figure(result, truth, m, fig)
    for kind, path in {**paths, "figure": fig}.items():
        print(f"{kind}: {path}")
    return 0 if found == len(truth) and false == 0 else 1


def simulate(args: argparse.Namespace) -> int:
    from .synthetic import plot

    t0 = time.perf_counter()
    scene = plot(args.preset, seed=args.seed)
    n_triangles = scene.mesh().n_triangles
    t1 = time.perf_counter()
    positions = None
    result = scene.scan(positions, resolution=args.resolution * 1e-3, range_sigma=args.noise * 1e-3,
                        seed=args.seed, threads=args.jobs, mixed_pixels=args.mixed_pixels)
    t2 = time.perf_counter()
    paths = result.write(args.output)
    trees = result.truth.trees
    print(f"{args.preset} (seed {args.seed}): {len(trees)} trees, {n_triangles:,} triangles "
          f"({t1 - t0:.1f} s); {len(result.positions)} scans, {len(result.points):,} points ({t2 - t1:.1f} s)")
    cols = [c for c in ("tree_id", "x", "y", "dbh", "height") if c in trees.columns]
    print(trees[cols].to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    for kind, path in paths.items():
        print(f"{kind}: {path}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vdt", description="Virtual diameter tape: tree measurement from laser scans.")
    parser.add_argument("--version", action="version", version=f"vdt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("measure", help="measure every tree of a plot scan (LAS/LAZ/PLY/XYZ/NPY, metres)")
    p.add_argument("input", help="the point cloud file")
    p.add_argument("-o", "--outdir", type=Path, required=True,
                   help="where to write trees.csv, sections.csv, rejected.csv, points.la[sz] and run.json")
    p.add_argument("--step", type=float, default=0.5, help="slice spacing along the stem, m (default 0.5)")
    p.add_argument("--thickness", type=float, default=0.05, help="slice thickness, m (default 0.05)")
    p.add_argument("--method", choices=["walk", "limit"], default="walk",
                   help="the random tape (walk, default) or its exact limit (faster)")
    p.add_argument("--seed", type=int, default=0, help="seed of the fits and the tape")
    p.add_argument("--no-points", action="store_true", help="do not write the labelled copy of the points")
    p.add_argument("--export", action="store_true",
                   help="also write the reconstructed trees: trees.ply/.obj/.glb, cylinders.csv, table2.csv, plot.png")
    p.add_argument("--branches", action="store_true",
                   help="trace first-order branches (experimental) for the branch columns and the skeletons; "
                        "they also carry interlocking crowns out to their branches' ends (a run 3 to 4 times as long)")
    p.add_argument("--crown-alpha", type=float, default=None, metavar="M",
                   help="also measure each crown's alpha-shape volume with this radius, m (e.g. 1.0): the "
                        "crown_volume_alpha column, beside the convex hull's crown_volume")
    p.add_argument("--units", default=None, metavar="U",
                   help="what the coordinates are in: crs (convert by the file's CRS), m, ft, us-ft, or metres "
                        "per unit (default: metres; a LAS/LAZ file whose CRS says feet is refused)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    p.add_argument("-j", "--jobs", type=int, default=None, help="threads (default: all cores)")
    p = sub.add_parser("demo", help="simulate a 10-tree plot, measure it with the whole pipeline, compare with the truth")
    p.add_argument("-o", "--outdir", type=Path, default=Path("vdt-demo"), help="where to write (default: ./vdt-demo)")
    p.add_argument("--preset", default="rubber-10y", help="rubber-5y, rubber-10y (default) or rubber-20y")
    p.add_argument("--resolution", type=float, default=3.0, help="scan step, mrad (default 3)")
    p.add_argument("--seed", type=int, default=0, help="seed of the scene, the scan and the tape")
    p.add_argument("--no-points", action="store_true", help="do not write the labelled points")
    p.add_argument("--no-branches", action="store_true",
                   help="do not trace first-order branches (under half the time; no branch columns, stems-only "
                        "skeletons, crowns from the first segmentation)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    p.add_argument("-j", "--jobs", type=int, default=None, help="threads (default: all cores)")
    p = sub.add_parser("tape-demo", help="measure simulated stem cross-sections of known shape and compare with the truth")
    p.add_argument("-o", "--outdir", type=Path, default=Path("vdt-demo"), help="where to write the figures (default: ./vdt-demo)")
    p.add_argument("--method", choices=["walk", "limit"], default="walk", help="the random tape (walk, default) or its exact limit")
    p.add_argument("-j", "--jobs", type=int, default=None, help="threads (default: all cores)")
    p = sub.add_parser("simulate", help="simulate a terrestrial laser scan of a synthetic plot, with ground truth")
    p.add_argument("--preset", default="rubber-10y", help="rubber-5y, rubber-10y (default) or rubber-20y")
    p.add_argument("-o", "--output", type=Path, default=Path("plot.laz"),
                   help="LAS/LAZ file to write; the truth goes beside it as <name>_trees.csv and <name>_sections.csv")
    p.add_argument("--seed", type=int, default=0, help="seed of the scene and the scan noise")
    p.add_argument("--resolution", type=float, default=2.0, help="angular step between pulses, mrad (default 2: 1 cm at 5 m)")
    p.add_argument("--noise", type=float, default=4.0, help="range noise sigma, mm (default 4, the paper's Leica C10)")
    p.add_argument("--mixed-pixels", action="store_true", help="simulate mixed pixels at edges")
    p.add_argument("-j", "--jobs", type=int, default=None, help="threads (default: all cores)")
    args = parser.parse_args(argv)
    if args.command == "measure":
        return measure(args)
    if args.command == "demo":
        return demo(args)
    if args.command == "tape-demo":
        return tape_demo(args.outdir, args.method, args.jobs)
    if args.command == "simulate":
        return simulate(args)
    return 2  # pragma: no cover


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
