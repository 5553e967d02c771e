"""Accuracy of the tape and of the reference methods on simulated plots with
known truth, laid out like the paper's Table 1, with scatter plots like its
Figures 7 to 9.

Subsets (as in the paper): DBH slices at 1.3 m ("ideal"), stem slices every
0.5 m up to the crown base ("medium"), first-order branch bases ("low").
Truth is the tape diameter of the true outline (hull perimeter / pi).
Slices are cut where the truth says the sections are (5 cm slabs
perpendicular to the true axis; 30 cm for the cylinder fit, which needs
length to find an axis), so measurement is judged apart from tree finding.

    python benches/accuracy.py                 # all tables (about 15 min on 2 cores)
    python benches/accuracy.py --quick         # the default condition only
Outputs: Markdown tables on stdout and in benches/out/, scatter PNGs there.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd

import vdt
from vdt.synthetic import plot
from vdt.synthetic.scan import default_positions
from vdt.synthetic.slices import truth_slices

OUT = Path(__file__).parent / "out"
SUBSETS = {"dbh": "DBH (ideal)", "stem": "stem (medium)", "branch_base": "branch bases (low)"}
CIRCLES = ["kasa", "pratt", "taubin", "lm", "ransac", "hough", "hull"]


def make_slices(preset: str, *, seed: int = 0, scanners: int = 5, noise: float = 0.004,
                stem_shape: str = "preset") -> list:
    scene = plot(preset, seed=seed, stem_shape=stem_shape)
    pos = default_positions(scene.tree_bounds(), scene.ground.height)
    pos = pos[{1: [4], 3: [0, 2, 4], 5: [0, 1, 2, 3, 4]}[scanners]]
    scan = scene.scan(pos, range_sigma=noise, seed=seed)
    crown_base = scan.truth.trees.set_index("tree_id")["crown_base_height"]
    # Cylinders need a longer section than a 5 cm slab to find their axis: 30 cm.
    key = lambda t: (t["tree_id"], t["kind"], t["part_id"], round(t["s"], 6))
    long = {key(s.truth): s.xyz for s in truth_slices(scan.points, scan.truth.sections, thickness=0.3)}
    out = []
    for s in truth_slices(scan.points, scan.truth.sections):
        t = s.truth
        if t["kind"] == "stem" and t["s"] > crown_base[t["tree_id"]]:
            continue  # above the crown base the stem is among branches: not in the paper's subset
        if len(s.xy) < 10:
            continue
        out.append((s, long.get(key(s.truth), s.xyz)))
    return out


def measure(slices: list, tape: str) -> pd.DataFrame:
    """One row per slice and method: truth and estimate (m), NaN if no answer."""
    rows = []
    cylinders = [c for _, c in slices]
    slices = [s for s, _ in slices]
    xy = [s.xy for s in slices]
    tapes = {
        "VDT as in the paper (raw points, paper's gap filling)": dict(noise="off", fill_gaps="paper"),
        "VDT (noise compensated, paper's gap filling)": dict(fill_gaps="paper"),
        "VDT (noise compensated, gaps filled: vdt's default)": dict(fill_gaps=True),
        "VDT (noise compensated, no gap filling)": dict(),
    }
    for name, kw in tapes.items():
        ms = vdt.measure_slices(xy, method=tape, on_error="record", **kw)
        rows += [(s, name, m.girth_diameter) for s, m in zip(slices, ms)]
    def plausible(fit, pts) -> float:
        # A fit that did not converge, or wider than three times the points
        # it was given, is counted as no answer rather than as a number.
        span = float(np.ptp(pts[:, :2], axis=0).max())
        return fit.diameter if fit.converged and fit.diameter < 3 * span else np.nan

    for method in CIRCLES:
        for s in slices:
            try:
                d = plausible(vdt.fit_circle(s.xy, method=method), s.xy)
            except (ValueError, RuntimeError):
                d = np.nan
            rows.append((s, f"circle {method}" if method != "hull" else "convex hull", d))
    for s, xyz in zip(slices, cylinders):
        try:
            d = plausible(vdt.fit_cylinder(xyz), xyz)
        except (ValueError, RuntimeError):
            d = np.nan
        rows.append((s, "cylinder (30 cm section)", d))
    return pd.DataFrame([{
        "subset": s.truth["kind"], "tree_id": s.truth["tree_id"], "s": s.truth["s"], "n_points": len(s.xy),
        "method": m, "truth": s.truth["girth_diameter"], "estimate": d,
    } for s, m, d in rows])


def table(df: pd.DataFrame) -> pd.DataFrame:
    out = []
    for (subset, method), g in df.groupby(["subset", "method"], sort=False):
        ok = g.dropna(subset=["estimate"])
        e = (ok.estimate - ok.truth) * 100
        ss = ((ok.truth - ok.truth.mean()) ** 2).sum()
        r2 = 1 - ((ok.estimate - ok.truth) ** 2).sum() / ss if ss > 0 else np.nan
        out.append({"subset": SUBSETS.get(subset, subset), "method": method, "n": f"{len(ok)}/{len(g)}",
                    "bias (cm)": e.mean(), "RMSE (cm)": np.sqrt((e ** 2).mean()), "R²": r2})
    return pd.DataFrame(out)


def scatter(df: pd.DataFrame, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = list(dict.fromkeys(df.method))
    for subset, g in df.groupby("subset", sort=False):
        fig, axes = plt.subplots(3, 4, figsize=(15, 11))
        for ax, method in zip(axes.flat, methods):
            h = g[g.method == method].dropna(subset=["estimate"])
            lim = [0, max(g.truth.max(), 0.01) * 100 * 1.1]
            ax.plot(lim, lim, "-", color="grey", lw=0.8)
            ax.plot(h.truth * 100, h.estimate * 100, ".", ms=4)
            e = (h.estimate - h.truth) * 100
            ax.set_title(f"{method}\nRMSE {np.sqrt((e ** 2).mean()):.2f} cm, bias {e.mean():+.2f} cm (n={len(h)})",
                         fontsize=8)
            ax.set_xlim(lim)
            ax.set_ylim(lim)
            ax.set_aspect("equal")
            ax.set_xlabel("true tape diameter (cm)", fontsize=8)
            ax.set_ylabel("estimated (cm)", fontsize=8)
        for ax in axes.flat[len(methods):]:
            ax.axis("off")
        fig.suptitle(f"{title}: {SUBSETS.get(subset, subset)}")
        fig.tight_layout()
        fig.savefig(path.with_name(f"{path.stem}-{subset}.png"), dpi=80)
        plt.close(fig)


def fmt(t: pd.DataFrame) -> str:
    """A Markdown table (numbers to 2 decimals)."""
    cell = lambda v: f"{v:.2f}" if isinstance(v, float) else str(v)
    lines = ["| " + " | ".join(t.columns) + " |", "|" + " --- |" * len(t.columns)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in t.itertuples(index=False)]
    return "\n".join(lines)


def run(label: str, presets: list[str], tape: str, **condition) -> pd.DataFrame:
    t0 = time.perf_counter()
    df = pd.concat([measure(make_slices(p, **condition), tape).assign(preset=p) for p in presets], ignore_index=True)
    df["condition"] = label
    print(f"\n### {label} ({time.perf_counter() - t0:.0f} s)\n")
    print(fmt(table(df)))
    return df


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="only the default condition")
    ap.add_argument("--tape", default="limit", choices=["limit", "walk"],
                    help="the tape's method (limit: the walk's exact limit, much faster)")
    args = ap.parse_args()
    OUT.mkdir(exist_ok=True)
    print(f"# vdt {vdt.__version__} accuracy, {time.strftime('%Y-%m-%d')}, tape method {args.tape}")
    ages = ["rubber-5y", "rubber-10y", "rubber-20y"]
    frames = [run("default: 3 plots (5, 10, 20 y), 5 scanners, 4 mm noise", ages, args.tape)]
    scatter(frames[0], OUT / "accuracy-default.png", "5 scanners, 4 mm noise, 3 plots")
    if not args.quick:
        for n in (1, 3):
            frames.append(run(f"{n} scanner(s), 4 mm, rubber-10y", ["rubber-10y"], args.tape, scanners=n))
        for noise in (0.002, 0.008):
            frames.append(run(f"5 scanners, {noise * 1000:.0f} mm, rubber-10y", ["rubber-10y"], args.tape, noise=noise))
        for shape in ("circular", "elliptic", "lobed", "buttressed"):
            frames.append(run(f"{shape} stems, 5 scanners, 4 mm, rubber-10y", ["rubber-10y"], args.tape,
                              stem_shape=shape))
    pd.concat(frames).to_csv(OUT / "accuracy-rows.csv", index=False)


if __name__ == "__main__":
    main()
