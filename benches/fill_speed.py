"""Speed of the amelioration stage: the geometric ellipse fit and gap filling.

Slices like those of a plot's branches and upper stems: ellipses and
circles of 3 to 15 cm radius, 20 to 400 points, 4 mm of range noise, one
occluded sector of 60 to 240 degrees. Times ``fit_ellipse(method=
"geometric")`` and ``fill_gaps(method="auto")`` (what ``measure_plot``
runs on every incomplete slice) over 400 such slices, one thread, and
prints slices per second; and ``fill_gaps(method="paper")`` on one dense
slice (2,000 points drawn round an ellipse, the 1,511 outside a
103-degree gap kept; best of three, after a warm-up), which a unit test
used to time::

    python benches/fill_speed.py
"""

from __future__ import annotations

import time

import numpy as np


def main() -> None:
    from vdt.amelioration import fill_gaps, fit_ellipse
    from vdt.synthetic import circle, ellipse

    rng = np.random.default_rng(0)
    slices = []
    while len(slices) < 400:
        r = rng.uniform(0.03, 0.15)
        shape = circle(r) if rng.uniform() < 0.5 else ellipse(r, r * rng.uniform(0.6, 0.95), rng.uniform(0, np.pi))
        n = int(rng.uniform(20, 400))
        start = rng.uniform(0, 2 * np.pi)
        gap = np.radians(rng.uniform(60, 240))
        xy = shape.sample(int(n * 2 * np.pi / (2 * np.pi - gap)), noise=0.004, gaps=[(start, start + gap)],
                          seed=len(slices))
        if len(xy) >= 10:
            slices.append(xy)
    print("| step | slices | points (median) | time (s) | slices/s |")
    print("| --- | --- | --- | --- | --- |")
    median = int(np.median([len(s) for s in slices]))
    for name, run in (("fit_ellipse geometric", lambda xy: fit_ellipse(xy, "geometric")),
                      ("fill_gaps auto", lambda xy: fill_gaps(xy, method="auto"))):
        t0 = time.perf_counter()
        failed = 0
        for xy in slices:
            try:
                run(xy)
            except ValueError:
                failed += 1  # an implausible fit refused: counted, as the pipeline does
        dt = time.perf_counter() - t0
        print(f"| {name} | {len(slices)} ({failed} refused) | {median} | {dt:.2f} | {len(slices) / dt:,.0f} |")
    dense = ellipse(0.2, 0.12, 0.4).sample(2000, gaps=[(1.2, 3.0)], seed=1)
    fill_gaps(dense)  # warm-up
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        fill_gaps(dense, method="paper")
        best = min(best, time.perf_counter() - t0)
    print(f"| fill_gaps paper, one dense slice | 1 | {len(dense)} | {best:.3f} | {1 / best:,.0f} |")


if __name__ == "__main__":
    main()
