"""Noise compensation on every shape class, 2 to 8 mm of range noise: the
tape's girth-diameter error (mm) and area error (%) with noise handling
off, denoise only, and compensate (the default), against the true tape
reading. Points every 2 mm along the outline, noise along the normal,
mean over 4 seeds, exact limit.

    python benches/noise.py
"""
import numpy as np

import vdt
from vdt.synthetic import circle, ellipse, lobed, buttressed, fluted
shapes = [circle(0.12), ellipse(0.16, 0.11, 0.4), lobed(0.13, 0.1, 5), fluted(0.14, 0.006, 14), buttressed(0.2, 4)]
print("| shape | noise (mm) | girth error off | denoise | compensate (mm) | area error off | denoise | compensate (%) | estimated noise (mm) |")
print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
for shape in shapes:
    for sig in (0.002, 0.004, 0.008):
        e = {m: [] for m in ("off", "denoise", "compensate")}; a = {m: [] for m in e}; sh = []
        for seed in range(4):
            xy = shape.sample(int(shape.perimeter / 0.002), noise=sig, seed=seed)
            for m in e:
                r = vdt.measure_slice(xy, method="limit", noise=m)
                e[m].append((r.girth_diameter - shape.tape_diameter) * 1000)
                a[m].append((r.area / shape.area - 1) * 100)
                if m == "compensate": sh.append(r.noise_info.sigma * 1000)
        print(f"| {shape.name} | {sig * 1000:.0f} | " + " | ".join(f"{np.mean(e[m]):+.2f}" for m in e) + " | "
              + " | ".join(f"{np.mean(a[m]):+.2f}" for m in a) + f" | {np.mean(sh):.2f} |")
