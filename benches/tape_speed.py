"""Speed of the tape: slices per second for `walk` and `limit`, on 1 and 2
threads, bounces per second, and how long the walk takes to come within
0.1 % of the exact limit.

The slice is the issue's reference case: a 30 cm stem, 2,000 points, default
settings (1 mm cells). Run:

    python benches/tape_speed.py            # prints a Markdown table
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

import vdt
from vdt.synthetic import circle, lobed


def rate(slices, threads: int, **kw) -> tuple[float, list]:
    vdt.measure_slices(slices[:2], threads=threads, **kw)  # warm up
    t0 = time.perf_counter()
    out = vdt.measure_slices(slices, threads=threads, **kw)
    return len(slices) / (time.perf_counter() - t0), out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--walk-slices", type=int, default=40)
    ap.add_argument("--limit-slices", type=int, default=400)
    args = ap.parse_args()

    stem = circle(0.15)
    walk_slices = [stem.sample(2000, seed=k) for k in range(args.walk_slices)]
    limit_slices = [stem.sample(2000, seed=k) for k in range(args.limit_slices)]
    m = vdt.measure_slice(walk_slices[0], method="limit", noise="off")
    print(f"# vdt {vdt.__version__} tape speed, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores, {time.strftime('%Y-%m-%d')}")
    print(f"slice: 30 cm circle, 2000 points, cell {m.params['cell'] * 1000:.2f} mm, "
          f"detector radius {m.params['detector_radius'] * 1000:.2f} mm, raster "
          f"{m.footprint_distance.shape[1]} x {m.footprint_distance.shape[0]} cells\n")

    rows = []
    res = {}
    # The tape itself (noise="off"), then the default path with noise compensation.
    for noise in ("off", "compensate"):
        for method, slices in (("limit", limit_slices), ("walk", walk_slices)):
            if noise == "compensate":
                slices = slices[: len(walk_slices)]
            for threads in (1, 2):
                r, out = rate(slices, threads, method=method, noise=noise)
                res[noise, method, threads] = r
                extra = ""
                if method == "walk":
                    b = np.mean([o.diagnostics.bounces for o in out])
                    extra = f"{b:.0f} bounces/slice, {b * r:,.0f} bounces/s"
                rows.append((method, noise, threads, r, extra))
    print("| method | noise | threads | slices/s | notes |")
    print("| --- | --- | --- | --- | --- |")
    for method, noise, threads, r, extra in rows:
        print(f"| {method} | {noise} | {threads} | {r:,.1f} | {extra} |")
    print()
    for noise in ("off", "compensate"):
        for method in ("limit", "walk"):
            print(f"- {method}, noise={noise}: 2 threads / 1 thread = "
                  f"{res[noise, method, 2] / res[noise, method, 1]:.2f}x")

    # Bounces and time until the walk is within 0.1 % of the limit.
    print("\n| shape | seed | bounces to 0.1 % | time to 0.1 % (ms) | default stop: bounces | error at stop |")
    print("| --- | --- | --- | --- | --- | --- |")
    for shape in (circle(0.15), lobed(0.15, 0.15, 5)):
        xy = shape.sample(2000, seed=1)
        exact = vdt.measure_slice(xy, method="limit", noise="off").area
        for seed in range(3):
            full = vdt.measure_slice(xy, seed=seed, noise="off")
            budgets = np.unique(np.geomspace(200, full.diagnostics.bounces, 25).astype(int))
            hit = None
            for b in budgets:
                t0 = time.perf_counter()
                w = vdt.measure_slice(xy, seed=seed, max_bounces=int(b), keep_footprint=False, noise="off")
                dt = time.perf_counter() - t0
                if w.closed and abs(w.area / exact - 1) < 1e-3:
                    hit = (w.diagnostics.bounces, dt * 1000)
                    break
            err = (full.area / exact - 1) * 100
            h = f"{hit[0]} | {hit[1]:.1f}" if hit else "not reached | -"
            print(f"| {shape.name} | {seed} | {h} | {full.diagnostics.bounces} | {err:+.4f} % |")


if __name__ == "__main__":
    main()
