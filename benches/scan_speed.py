"""Speed of the laser-scanning simulator: a 10-tree plot at default settings
(five scan positions, 2 mrad steps, Leica C10 noise), per preset.

    python benches/scan_speed.py [--presets rubber-5y rubber-10y rubber-20y]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

import vdt
from vdt.synthetic import plot


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--presets", nargs="+", default=["rubber-5y", "rubber-10y", "rubber-20y"])
    ap.add_argument("--threads", type=int, nargs="+", default=[2])
    args = ap.parse_args()
    print(f"# vdt {vdt.__version__} scan simulator, {platform.machine()}, {os.cpu_count()} cores, "
          f"{time.strftime('%Y-%m-%d')}\n")
    print("| preset | threads | trees | triangles | scene build (s) | scans | points | scan (s) | Mrays/s | stem points |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for preset in args.presets:
        for threads in args.threads:
            t0 = time.perf_counter()
            scene = plot(preset, seed=0)
            tris = scene.mesh().n_triangles
            t1 = time.perf_counter()
            r = scene.scan(threads=threads)
            t2 = time.perf_counter()
            res = r.settings["resolution"]
            e0, e1 = r.settings["elevation_range"]
            rays = len(r.positions) * round(2 * np.pi / res) * (int((e1 - e0) / res) + 1)
            stem = int(np.sum(r.points["classification"] == 64))
            print(f"| {preset} | {threads} | {len(r.truth.trees)} | {tris:,} | {t1 - t0:.1f} | {len(r.positions)} | "
                  f"{len(r.points):,} | {t2 - t1:.1f} | {rays / (t2 - t1) / 1e6:.1f} | {stem:,} |")


if __name__ == "__main__":
    main()
