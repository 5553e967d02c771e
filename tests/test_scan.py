"""The laser-scanning simulator against scenes whose answer is known."""

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from vdt.pointcloud import PointCloud
from vdt.synthetic.scan import scan


def _cylinder(radius=0.15, height=3.0, around=256, rings=60, centre=(0.0, 0.0)):
    t = np.linspace(0, 2 * np.pi, around, endpoint=False)
    z = np.linspace(0.0, height, rings)
    v = np.array([[centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a), h] for h in z for a in t])
    tris = []
    for r in range(rings - 1):
        for k in range(around):
            a, b = r * around + k, r * around + (k + 1) % around
            c, d = a + around, b + around
            tris += [[a, b, d], [a, d, c]]
    return v, np.array(tris, dtype=np.uint32)


def _ground(half=10.0):
    v = np.array([[-half, -half, 0.0], [half, -half, 0.0], [half, half, 0.0], [-half, half, 0.0]])
    return v, np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32)


def _scene(radius=0.15, ground_half=10.0):
    """A lone vertical cylinder (tree 0, class 64) on flat ground (class 2)."""
    cv, ct = _cylinder(radius)
    gv, gt = _ground(ground_half)
    vertices = np.vstack([cv, gv])
    triangles = np.vstack([ct, gt + len(cv)])
    n_stem = len(ct)
    mesh = SimpleNamespace(
        vertices=vertices,
        triangles=triangles,
        label=np.r_[np.full(n_stem, 64), np.full(2, 2)].astype(np.uint8),
        tree_id=np.r_[np.zeros(n_stem), -np.ones(2)].astype(np.int32),
        part_id=np.r_[np.zeros(n_stem), -np.ones(2)].astype(np.int32),
    )
    truth = pd.DataFrame({"tree_id": [0], "x": [0.0], "y": [0.0], "dbh": [2 * radius], "height": [3.0]})
    return SimpleNamespace(
        mesh=lambda: mesh,
        ground=SimpleNamespace(height=lambda x, y: np.zeros_like(np.asarray(x, dtype=float))),
        tree_bounds=lambda: (-0.15, -0.15, 0.15, 0.15),
        truth_trees=lambda: truth,
        truth_sections=lambda: pd.DataFrame({"tree_id": [0], "s": [1.3]}),
    )


QUIET = dict(range_sigma=0.0, angle_sigma=0.0, beam_exit_diameter=0.0, beam_divergence=0.0,
             registration_sigma=0.0, registration_yaw_sigma=0.0)


def _stem_points(result):
    pc = result.points
    m = (pc["classification"] == 64) & (np.abs(pc.xyz[:, 2] - 1.3) < 0.3)
    return pc.xyz[m]


def test_a_single_scanner_sees_no_point_on_the_far_side_of_a_stem():
    r = scan(_scene(), positions=[[-5.0, 0.0, 1.5]], resolution=2e-3, **QUIET)
    xyz = _stem_points(r)
    assert len(xyz) > 100
    # Only the half facing the scanner (x < 0); the tangent rays graze x ~ -r^2/5.
    assert xyz[:, 0].max() < 0.0
    assert np.allclose(np.hypot(xyz[:, 0], xyz[:, 1]), 0.15, atol=2e-4)


def test_five_scanners_see_most_of_a_lone_stem():
    pos = [[-5, -5], [5, -5], [5, 5], [-5, 5], [0.5, 2.0]]
    r = scan(_scene(), positions=pos, resolution=2e-3, **QUIET)
    xyz = _stem_points(r)
    ang = np.arctan2(xyz[:, 1], xyz[:, 0])
    covered = np.histogram(ang, bins=72, range=(-np.pi, np.pi))[0] > 0  # 5-degree sectors
    assert covered.mean() > 0.95
    assert set(np.unique(r.points["scan_id"])) == {0, 1, 2, 3, 4}


def test_range_noise_matches_sigma():
    r = scan(_scene(), positions=[[-5.0, 0.0, 1.5]], resolution=2e-3, **{**QUIET, "range_sigma": 0.004})
    pc = r.points
    ground = pc.xyz[pc["classification"] == 2]
    # Seen from 1.5 m up, range noise moves ground points along the beam; the
    # vertical part of the error is sigma * sin(elevation) per point.
    d = ground - np.array([-5.0, 0.0, 1.5])
    sin_el = -d[:, 2] / np.linalg.norm(d, axis=1)
    ok = sin_el > 0.3
    z_err = ground[ok, 2] / sin_el[ok]
    assert z_err.std() == pytest.approx(0.004, rel=0.05)
    assert abs(z_err.mean()) < 0.0005


def test_same_seed_same_scan_and_labels_follow_the_triangles():
    a = scan(_scene(), positions=[[-4.0, 1.0]], resolution=4e-3, seed=3)
    b = scan(_scene(), positions=[[-4.0, 1.0]], resolution=4e-3, seed=3, threads=1)
    c = scan(_scene(), positions=[[-4.0, 1.0]], resolution=4e-3, seed=4)
    assert np.array_equal(a.points.xyz, b.points.xyz)
    assert not np.array_equal(a.points.xyz, c.points.xyz)
    stem = a.points["classification"] == 64
    assert np.all(a.points["tree_id"][stem] == 0) and np.all(a.points["tree_id"][~stem] == -1)
    assert a.positions[0, 2] == pytest.approx(1.5)


def test_scan_writes_laz_and_truth_csvs_that_read_back(tmp_path):
    r = scan(_scene(), positions=[[-4.0, 1.0]], resolution=4e-3)
    paths = r.write(tmp_path / "plot.laz")
    back = PointCloud.read_las(paths["points"])
    assert len(back) == len(r.points)
    assert np.abs(back.xyz - r.points.xyz).max() < 1e-4
    assert np.array_equal(back["classification"], r.points["classification"])
    assert np.array_equal(back["tree_id"], r.points["tree_id"])
    trees = pd.read_csv(paths["trees"])
    assert trees["dbh"].iloc[0] == pytest.approx(0.30)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plot.laz", "plot_sections.csv", "plot_trees.csv"]


def test_bad_scan_settings_raise_clear_errors():
    with pytest.raises(ValueError, match="step"):
        scan(_scene(), positions=[[-4.0, 1.0]], resolution=0.0)
    with pytest.raises(ValueError, match="positions"):
        scan(_scene(), positions=[1.0, 2.0])



def test_a_corrupt_file_raises_an_error_naming_it(tmp_path):
    p = tmp_path / "broken.laz"
    p.write_bytes(b"this is not a laz file")
    with pytest.raises(ValueError, match="broken.laz: not a valid LAS/LAZ"):
        PointCloud.read_las(p)


def test_mixed_pixels_appear_only_at_edges_and_only_when_asked():
    pos = [[-5.0, 0.0, 1.5]]
    settings = {**QUIET, "beam_exit_diameter": 0.02, "beam_divergence": 0.002}
    # Ground far enough behind the stem for its edges to have a second surface.
    plain = scan(_scene(ground_half=40.0), positions=pos, resolution=2e-3, **settings)
    mixed = scan(_scene(ground_half=40.0), positions=pos, resolution=2e-3, mixed_pixels=True, **settings)
    assert not plain.points["mixed"].any()
    m = mixed.points["mixed"]
    assert 0 < m.sum() < 0.05 * len(m)
    # Ghost points lie along beams that graze the stem's silhouette (seen from
    # the scanner at azimuth +-asin(r / d)), between the stem and what is behind.
    # (Away from the stem's foot and top, where other edges are.)
    xyz = mixed.points.xyz[m & (mixed.points["classification"] == 64)]
    xyz = xyz[(xyz[:, 2] > 0.5) & (xyz[:, 2] < 2.5)]
    assert len(xyz) > 10
    az = np.arctan2(xyz[:, 1], xyz[:, 0] + 5.0)
    half_beam = (0.02 / 2 + 0.002 / 2 * 5.0) / 5.0
    assert np.all(np.abs(np.abs(az) - np.arcsin(0.15 / 5.0)) < half_beam + 2e-3)
    assert np.all(np.hypot(xyz[:, 0] + 5.0, xyz[:, 1]) > 5.0 - 0.15)
