"""The plot pipeline (`vdt.measure_plot`): detection, accuracy, speed and memory.

Three parts, each a table on stdout and in ``benches/out/plot_pipeline.md``:

1. Simulated plots with truth (``--sim``): the paper's three rubber plots
   (ages 5, 10, 20; ten trees in narrow-wide rows), five scanners, 2 mrad,
   4 mm noise. Per plot: trees found (a detected tree matches a true one
   whose stem base is within 30 cm), false trees, how many found trees have
   a closed stem section at every 0.5 m from 0.5 m to the true crown base,
   DBH RMSE of the tape and of the circle fit, the closed stem sections
   above the true crown base against the truth's at the same arc length
   (their count, the RMSE of their area diameter, and the share within
   10 % of it), and time.
2. Speed and memory (``--speed``): the whole pipeline from a LAZ file on the
   rubber-5y plot (5.7 M points), and on ``treeiso/LPine1_demo.laz`` (1.5 M
   real points), each in a fresh process so that its peak resident memory
   is its own. "Raw arrays" is the float64 coordinates plus the attributes
   as read (what ``vdt.read`` returns); the ratio is peak RSS minus the
   process's RSS before reading (the interpreter and libraries) over that
   (peak from ``VmHWM`` of ``/proc/self/status``, so Linux only).
3. Real plots (``--real``): trees found and their DBH on the real clouds in
   ``../shared/data/real`` (skipped, with a note, when the folder is absent).

Run (about 8 minutes on 2 cores for all three)::

    python benches/plot_pipeline.py            # all
    python benches/plot_pipeline.py --speed    # one part
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
REAL = ROOT.parent / "shared" / "data" / "real"
OUT = ROOT / "benches" / "out"


def _match(result, truth):
    """(truth row, found row or None) per true tree, and the count of false trees."""
    t = result.trees
    used = set()
    pairs = []
    for _, tr in truth.iterrows():
        got = None
        if len(t):
            d = np.hypot(t["x"] - tr["x"], t["y"] - tr["y"])
            k = int(d.idxmin())
            if d[k] < 0.3 and k not in used:
                used.add(k)
                got = t.loc[k]
        pairs.append((tr, got))
    return pairs, len(t) - len(used)


def simulated() -> str:
    import vdt
    from vdt.synthetic import plot

    rows = ["| plot | points | trees | found | false | stem sections to crown base | DBH RMSE tape (cm) | "
            "DBH RMSE circle fit (cm) | stem sections in the crown: n, diameter RMSE (cm), within 10 % | time (s) |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for preset, seed in (("rubber-5y", 0), ("rubber-10y", 1), ("rubber-20y", 2)):
        scan = plot(preset, seed=seed).scan(seed=seed)
        t0 = time.perf_counter()
        res = vdt.measure_plot(scan, progress=False)
        dt = time.perf_counter() - t0
        pairs, false = _match(res, scan.truth.trees)
        found = [(tr, got) for tr, got in pairs if got is not None]
        complete = 0
        upper = []  # (measured, true) area diameters of the stem sections above the crown base
        true_sec = scan.truth.sections[scan.truth.sections.kind != "branch_base"]
        for tr, got in found:
            sec = res.sections[(res.sections.tree_id == got["tree_id"]) & (res.sections.kind == "stem")
                               & res.sections.closed]
            need = np.round(np.arange(0.5, tr["crown_base_height"] + 1e-9, 0.5), 3)
            complete += set(need) <= set(np.round(sec["s"], 3))
            own = true_sec[true_sec.tree_id == tr["tree_id"]]
            for _, m in sec[sec["s"] > tr["crown_base_height"]].iterrows():
                k = int(np.abs(own["s"].to_numpy() - m["s"]).argmin()) if len(own) else -1
                if k >= 0 and abs(own["s"].iloc[k] - m["s"]) < 0.01:
                    upper.append((m["area_diameter"], own["area_diameter"].iloc[k]))
        up = np.array(upper).reshape(-1, 2)
        up_rmse = float(np.sqrt(np.mean((up[:, 0] - up[:, 1]) ** 2))) * 100 if len(up) else float("nan")
        up_ok = float(np.mean(np.abs(up[:, 0] / up[:, 1] - 1) <= 0.1)) * 100 if len(up) else float("nan")
        e_tape = [got["dbh"] - tr["dbh"] for tr, got in found if np.isfinite(got["dbh"])]
        e_circ = [got["dbh_circle"] - tr["dbh"] for tr, got in found if np.isfinite(got["dbh_circle"])]
        rmse = lambda e: float(np.sqrt(np.mean(np.square(e)))) * 100 if e else float("nan")  # noqa: E731
        rows.append(f"| {preset} seed {seed} | {len(scan.points):,} | {len(pairs)} | {len(found)} | {false} | "
                    f"{complete}/{len(found)} | {rmse(e_tape):.2f} ({len(e_tape)}) | {rmse(e_circ):.2f} | "
                    f"{len(up)}, {up_rmse:.2f}, {up_ok:.0f} % | {dt:.1f} |")
        print(rows[-1], flush=True)
    return "\n".join(rows)


_CHILD = r"""
import json, sys, time
import vdt
from vdt.reading import read

def hwm_kb():
    # VmHWM, not ru_maxrss: Linux carries ru_maxrss over from the forking parent across exec
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1])

base = hwm_kb()
pc = read(sys.argv[1], progress=False)
raw = pc.xyz.nbytes + sum(a.nbytes for a in pc.attributes.values())
n = len(pc)
del pc
t0 = time.perf_counter()
res = vdt.measure_plot(sys.argv[1], progress=False)
dt = time.perf_counter() - t0
peak = hwm_kb()
print(json.dumps({"n": n, "raw": raw, "base_kb": base, "peak_kb": peak, "time": dt, "timings": res.timings,
                  "trees": len(res.trees), "ok": int((res.trees.status == "ok").sum())}))
"""


def speed() -> str:
    from vdt.synthetic import plot

    rows = ["| cloud | points | raw arrays (MB) | peak RSS (MB) | (peak - start) / raw | time (s) | stages (s) | trees |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    with tempfile.TemporaryDirectory() as tmp:
        sim = Path(tmp) / "rubber-5y-1.laz"
        scan = plot("rubber-5y", seed=1).scan(seed=1)
        scan.write(sim)
        del scan
        clouds = [("simulated rubber-5y seed 1 (LAZ)", sim)]
        if (REAL / "treeiso" / "LPine1_demo.laz").exists():
            clouds.append(("treeiso/LPine1_demo.laz", REAL / "treeiso" / "LPine1_demo.laz"))
        for name, path in clouds:
            out = subprocess.run([sys.executable, "-c", _CHILD, str(path)], capture_output=True, text=True, check=True)
            r = json.loads(out.stdout.strip().splitlines()[-1])
            raw = r["raw"] / 1e6
            peak = r["peak_kb"] / 1024
            ratio = (r["peak_kb"] - r["base_kb"]) * 1024 / r["raw"]
            stages = ", ".join(f"{k} {v:.1f}" for k, v in r["timings"].items() if k != "total")
            rows.append(f"| {name} | {r['n']:,} | {raw:.0f} | {peak:.0f} | {ratio:.1f} | {r['time']:.1f} | {stages} | "
                        f"{r['trees']} ({r['ok']} with DBH) |")
            print(rows[-1], flush=True)
    return "\n".join(rows)


REAL_FILES = ["treels/pine_plot.laz", "spanner/TLS_Clip.laz", "treeiso/LPine1_demo.laz", "treels/square.laz",
              "treels/spruce.laz", "treels/pine.laz", "itsme/buttressed_tree_1_pc.txt",
              "itsme/buttressed_tree_2_pc.txt", "itsme/pc_tree.txt", "itsme/tree_2_pc.txt", "spanner/MLS_Clip.laz",
              "tls_to_fds/test_trunks.laz"]


def real() -> str:
    import vdt

    if not REAL.exists():
        return f"(real clouds not found at {REAL}: skipped)"
    rows = ["| cloud | points | trees | with DBH | not taken (clusters) | DBH (cm), tape / circle fit | time (s) | failed trees (reasons) |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for f in REAL_FILES:
        path = REAL / f
        if not path.exists():
            continue
        t0 = time.perf_counter()
        try:
            res = vdt.measure_plot(path, progress=False)
        except Exception as e:  # a benchmark reports, it does not stop
            rows.append(f"| {f} | | | | | ERROR {type(e).__name__}: {e} | | |")
            print(rows[-1], flush=True)
            continue
        dt = time.perf_counter() - t0
        t = res.trees
        ok = t[t.status == "ok"]
        dbh = " ".join(f"{a * 100:.1f}/{b * 100:.1f}" for a, b in zip(ok["dbh"], ok["dbh_circle"]))
        reasons: dict[str, int] = {}
        for r in t[t.status != "ok"]["reason"]:
            key = str(r).split("; ")[-1]  # the last reason is the one that stopped the tree
            if len(key) > 100:
                key = key[:key.rfind(" ", 0, 100)] + " ..."
            reasons[key] = reasons.get(key, 0) + 1
        why = "; ".join(f"{v}x {k}" for k, v in reasons.items())
        rows.append(f"| {f} | {len(res.labels['tree_id']):,} | {len(t)} | {len(ok)} | {len(res.rejected)} | {dbh} | "
                    f"{dt:.1f} | {why} |")
        print(rows[-1], flush=True)
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim", action="store_true")
    ap.add_argument("--speed", action="store_true")
    ap.add_argument("--real", action="store_true")
    a = ap.parse_args()
    parts = [p for p in ("sim", "speed", "real") if getattr(a, p)] or ["sim", "speed", "real"]
    text = [f"# Plot pipeline ({time.strftime('%Y-%m-%d')})"]
    for p in parts:
        title = {"sim": "Simulated plots", "speed": "Speed and memory", "real": "Real clouds"}[p]
        print(f"\n## {title}\n", flush=True)
        text += [f"\n## {title}\n", {"sim": simulated, "speed": speed, "real": real}[p]()]
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "plot_pipeline.md").write_text("\n".join(text) + "\n")
    print(f"\nwritten: {OUT / 'plot_pipeline.md'}")


if __name__ == "__main__":
    main()
