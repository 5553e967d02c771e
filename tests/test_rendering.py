"""Rendering a plot: points beside reconstructed trees, as a PNG of the
promised size, not blank, with no display."""

import os
import subprocess
import sys
import textwrap

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest

from vdt.meshes import SOURCE_COLOURS
from vdt.rendering import render_plot
from vdt.skeleton import NODE_COLUMNS, Skeleton


def scene(seed=0):
    """Points on a stem (a cylinder, r 0.2 m, 0-4 m) and on the ground, and
    the stem's skeleton with a branch, sources mixed."""
    rng = np.random.default_rng(seed)
    n = 4000
    a, z = rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 4, n)
    stem = np.c_[0.2 * np.cos(a), 0.2 * np.sin(a), z]
    ground = np.c_[rng.uniform(-2, 2, (1000, 2)), rng.normal(0, 0.02, 1000)]
    xyz = np.concatenate([stem, ground])
    tree_id = np.r_[np.ones(n, int), np.zeros(1000, int)]
    src = ["measured", "measured", "gap_filled", "measured", "inferred"]
    rows = [dict(node_id=k, parent=k - 1, branch_id=0, order=0, x=0.0, y=0.0, z=float(k), radius=0.2 - 0.02 * k,
                 s=float(k), source=src[k], section_id=k) for k in range(5)]
    rows += [dict(node_id=5, parent=2, branch_id=1, order=1, x=0.8, y=0.2, z=2.7, radius=0.06, s=0.9,
                  source="inferred", section_id=-1)]
    return xyz, tree_id, [Skeleton(1, pd.DataFrame(rows)[NODE_COLUMNS])]


def check_png(path, size_px):
    img = mpimg.imread(path)
    w, h = size_px
    assert img.shape[:2] == (h, w) and img.shape[2] in (3, 4)
    rgb = img[..., :3]
    assert rgb.var() > 1e-3  # not blank
    return rgb


def test_render_plot_writes_a_png_of_the_expected_size(tmp_path):
    xyz, ids, skeletons = scene()
    out = tmp_path / "figs" / "plot.png"
    got = render_plot(out, xyz, ids, skeletons, figsize=(8, 7), dpi=60, title="a stem")
    assert got == out and out.exists()
    assert [p.name for p in out.parent.iterdir()] == ["plot.png"]  # no temp file left
    rgb = check_png(out, (480, 420))
    left, right = rgb[:, :240], rgb[:, 240:]
    assert left.var() > 1e-3 and right.var() > 1e-3
    # the trees' panels show the source colours (the legend at least), the points' panels the tree colour
    green = np.asarray(SOURCE_COLOURS["measured"][:3]) / 255
    orange = np.asarray(SOURCE_COLOURS["gap_filled"][:3]) / 255
    assert (np.abs(right - green).max(axis=-1) < 0.05).any()
    assert (np.abs(right - orange).max(axis=-1) < 0.05).any()
    assert not (np.abs(left - orange).max(axis=-1) < 0.05).any()


def test_default_size_and_many_points_subsampled(tmp_path):
    xyz, ids, skeletons = scene()
    out = render_plot(tmp_path / "plot.png", xyz, ids, skeletons, max_points=500)
    check_png(out, (1200, 1100))  # 12 x (5.5 per view) inches at 100 dpi


def test_single_view_points_only_and_line_fallback(tmp_path):
    xyz, ids, skeletons = scene()
    check_png(render_plot(tmp_path / "a.png", xyz, ids, [], views=[(90, -90)], figsize=(6, 3), dpi=50), (300, 150))
    # too many faces for the budget: the cylinders are drawn as lines
    check_png(render_plot(tmp_path / "b.png", xyz, ids, skeletons, max_faces=5, figsize=(6, 5), dpi=50), (300, 250))
    # map coordinates are shown relative to a round origin
    far = np.array([512345.0, 5401234.0, 30.0])
    moved = [Skeleton(1, s.nodes.assign(x=s.nodes.x + far[0], y=s.nodes.y + far[1], z=s.nodes.z + far[2]))
             for s in skeletons]
    check_png(render_plot(tmp_path / "c.png", xyz + far, ids, moved, figsize=(6, 5), dpi=50), (300, 250))


def test_panels_frame_the_trees_not_the_far_ground(tmp_path):
    # a scan's ground reaches far past its trees: framed on the trees, the
    # stem's points cover several times the pixels they cover framed on all
    xyz, ids, skeletons = scene()
    rng = np.random.default_rng(1)
    far = np.c_[rng.uniform(-20, 20, (3000, 2)), rng.normal(0, 0.02, 3000)]
    xyz, ids = np.concatenate([xyz, far]), np.r_[ids, np.zeros(3000, int)]
    from vdt.rendering import _tree_colours

    blue = _tree_colours()[0][:3]

    def stem_pixels(frame):
        out = render_plot(tmp_path / f"{frame}.png", xyz, ids, skeletons, frame=frame, figsize=(8, 4), dpi=60,
                          views=[(20, -60)])
        left = check_png(out, (480, 240))[:, :240]
        return int((np.abs(left - blue).max(axis=-1) < 0.08).sum())

    trees, everything = stem_pixels("trees"), stem_pixels("all")
    assert trees > 2 * everything > 0
    # no trees and no skeletons: every point is framed, as with "all"
    check_png(render_plot(tmp_path / "none.png", far, np.zeros(len(far), int), [], figsize=(4, 4), dpi=40,
                          views=[(20, -60)]), (160, 160))


def test_bad_input_raises(tmp_path):
    xyz, ids, skeletons = scene()
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        render_plot(tmp_path / "x.png", xyz[:, :2], ids, skeletons)
    with pytest.raises(ValueError, match="tree_id"):
        render_plot(tmp_path / "x.png", xyz, ids[:-1], skeletons)
    with pytest.raises(ValueError, match="views"):
        render_plot(tmp_path / "x.png", xyz, ids, skeletons, views=[])
    with pytest.raises(ValueError, match="frame"):
        render_plot(tmp_path / "x.png", xyz, ids, skeletons, frame="plot")
    with pytest.raises(ValueError, match="margin"):
        render_plot(tmp_path / "x.png", xyz, ids, skeletons, margin=-1.0)
    assert list(tmp_path.iterdir()) == []


def test_renders_without_a_display_and_without_pyplot(tmp_path):
    code = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {os.path.dirname(__file__)!r})
        from test_rendering import scene
        from vdt.rendering import render_plot
        xyz, ids, sk = scene()
        render_plot({str(tmp_path / "nodisplay.png")!r}, xyz, ids, sk, figsize=(4, 4), dpi=40)
        assert "matplotlib.pyplot" not in sys.modules
    """)
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MPLBACKEND")}
    run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    check_png(tmp_path / "nodisplay.png", (160, 160))
