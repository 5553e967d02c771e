"""The ``vdt`` command.

``vdt demo`` simulates stem cross-sections of known shape as a scanner sees
them (dense, noisy, or with an occluded sector), measures them with the
virtual diameter tape, prints the truth beside the measurements and writes a
figure of the footprints.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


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


def demo(outdir: Path, method: str, threads: int | None) -> int:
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
    p = sub.add_parser("demo", help="measure simulated stem cross-sections of known shape and compare with the truth")
    p.add_argument("-o", "--outdir", type=Path, default=Path("vdt-demo"), help="where to write the figure (default: ./vdt-demo)")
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
    if args.command == "demo":
        return demo(args.outdir, args.method, args.jobs)
    if args.command == "simulate":
        return simulate(args)
    return 2  # pragma: no cover


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
