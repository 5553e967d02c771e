"""Ground stage: noise removal, PMF ground classification, DTM and heights,
checked against the simulator's labels and true terrain.

The plots are scanned coarsely (8 mrad) and their stems meshed coarsely
(48 vertices around instead of 384): the ground filter sees stems only as
objects a few decimetres wide, so the fine bark mesh, built for diameter
tests, would only cost time here.
"""

from __future__ import annotations

import numpy as np
import pytest

import vdt
from vdt import PointCloud, _core
from vdt import ground as G
from vdt.synthetic import plot
from vdt.synthetic.trees import MeshResolution

GROUND, STEM = 2, 64
COARSE = MeshResolution(stem_around=48, stem_step=0.1, stem_around_upper=24)
#: Points and DTM checks stay this far (m) inside the ground's extent, where
#: the outermost cells see few points at grazing angles.
EDGE = 1.0

_cache: dict[float, tuple] = {}


def _scene(slope_deg: float):
    if slope_deg not in _cache:
        scene = plot("rubber-5y", seed=0, slope_deg=slope_deg, resolution=COARSE)
        _cache[slope_deg] = (scene, scene.scan(resolution=8e-3).points)
    return _cache[slope_deg]


def _inside(scene, xy: np.ndarray, margin: float) -> np.ndarray:
    x0, y0, x1, y1 = scene.extent
    return (xy[:, 0] > x0 + margin) & (xy[:, 0] < x1 - margin) & (xy[:, 1] > y0 + margin) & (xy[:, 1] < y1 - margin)


# -- known answers on simulated plots -------------------------------------


@pytest.mark.parametrize("slope_deg", [2.0, 10.0])
def test_pmf_matches_simulator_labels(slope_deg: float) -> None:
    scene, pc = _scene(slope_deg)
    found = G.classify_ground(pc)
    true = pc["classification"] == GROUND
    sel = _inside(scene, pc.xyz, EDGE)
    tp = (found & true & sel).sum()
    recall = tp / (true & sel).sum()
    precision = tp / (found & sel).sum()
    assert recall > 0.95 and precision > 0.95, (recall, precision)
    # what the filter wrongly calls ground is at most the stems' lowest few centimetres
    wrong = found & ~true
    h_true = pc.xyz[wrong, 2] - scene.ground.height(pc.xyz[wrong, 0], pc.xyz[wrong, 1])
    assert (h_true < G.classify_ground.__kwdefaults__["initial_distance"] + 0.05).all()


@pytest.mark.parametrize("slope_deg", [2.0, 10.0])
def test_dtm_matches_true_terrain(slope_deg: float) -> None:
    scene, pc = _scene(slope_deg)
    model = G.dtm(pc.subset(G.classify_ground(pc)))
    x0, y0, x1, y1 = scene.extent
    xx, yy = np.meshgrid(np.linspace(x0 + 2 * EDGE, x1 - 2 * EDGE, 150), np.linspace(y0 + 2 * EDGE, y1 - 2 * EDGE, 150))
    err = model.height(xx, yy) - scene.ground.height(xx, yy)
    assert err.shape == xx.shape
    assert np.sqrt(np.mean(err**2)) < 0.05
    assert abs(err.mean()) < 0.02


def test_stem_bases_stand_at_height_zero() -> None:
    scene, pc = _scene(10.0)
    r = G.ground_stage(pc, use_existing=False)
    assert r.params["source"] == "pmf"
    assert len(r.height) == len(r.cloud) == len(r.ground)
    cls, tid = r.cloud["classification"], r.cloud["tree_id"]
    xyz = r.cloud.xyz
    truth = xyz[:, 2] - scene.ground.height(xyz[:, 0], xyz[:, 1])
    low = (cls == STEM) & (truth < 0.5)
    assert np.abs(r.height[low] - truth[low]).max() < 0.03
    for t in np.unique(tid[cls == STEM]):
        base = r.height[(cls == STEM) & (tid == t)].min()
        assert abs(base) < 0.05, (t, base)


def test_ground_stage_reports_params_and_timings() -> None:
    _, pc = _scene(2.0)
    r = G.ground_stage(pc)
    assert r.params["source"] == "existing"  # the simulator labels its ground
    assert {"noise", "ground", "dtm", "height", "total"} <= r.timings.keys()
    assert r.params["cell"] == 0.5 and r.params["dtm_cell"] == 0.25


# -- noise -----------------------------------------------------------------


def test_sor_removes_far_outliers_and_keeps_the_scan() -> None:
    scene, pc = _scene(2.0)
    rng = np.random.default_rng(1)
    x0, y0, x1, y1 = scene.extent
    top = pc.xyz[:, 2].max()
    fake = np.c_[rng.uniform(x0, x1, 50), rng.uniform(y0, y1, 50), top + 5.0 + rng.uniform(0, 1, 50)]
    cloud = PointCloud(np.r_[pc.xyz, fake], {"tag": np.r_[np.zeros(len(pc), int), np.ones(50, int)]})
    kept, mask = G.remove_noise(cloud)
    assert not mask[len(pc):].any()
    assert mask[: len(pc)].mean() > 0.99
    assert len(kept) == mask.sum() and (kept["tag"] == 0).all()


def test_sor_distances_are_a_kd_trees_on_any_number_of_threads() -> None:
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(2)
    # dense and sparse parts, a flat patch, and repeated points
    xyz = np.r_[rng.normal(size=(4000, 3)), 0.01 * rng.normal(size=(2000, 3)) + 5.0,
                np.c_[rng.uniform(0, 1, (1000, 2)), np.zeros(1000)]]
    xyz = np.ascontiguousarray(np.r_[xyz, xyz[:300]])
    want = cKDTree(xyz).query(xyz, k=9)[0][:, 1:].mean(axis=1)
    for threads in (1, 2):
        np.testing.assert_allclose(_core.mean_neighbour_distances(xyz, k=8, threads=threads), want, rtol=1e-12, atol=1e-15)
    twice = np.ascontiguousarray(np.r_[xyz[:50], xyz[:50]])
    assert (_core.mean_neighbour_distances(twice, k=1) == 0).all()  # a repeat is a neighbour at 0
    with pytest.raises(ValueError, match="k must be at least 1"):
        _core.mean_neighbour_distances(xyz, k=0)


_RESIDENT_GROWTH = """
import numpy as np
from vdt import _core

def resident_mb():
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:")) / 1024

xyz = np.random.default_rng(5).uniform(0, 25, (2_000_000, 3))
_core.mean_neighbour_distances(xyz[:1000].copy(), k=8, threads=1)  # the allocator's own start-up
before = resident_mb()
for threads in (1, 2):
    d = _core.mean_neighbour_distances(xyz, k=8, threads=threads)
    del d
print(resident_mb() - before)
"""


@pytest.mark.skipif(not __import__("os").path.exists("/proc/self/status"), reason="reads Linux's /proc")
def test_the_core_gives_a_whole_cloud_calls_memory_back() -> None:
    # the core's allocator keeps freed pages until its next allocation on the
    # same thread; a Python thread makes few, so without handing them back
    # each whole-cloud call left its grid resident (over 100 MB for these 2 M
    # points, 250 MB for a 5.75 M-point plot's noise filter). In a process of
    # its own: in the test run's, hundreds of megabytes of other tests' heap
    # move its resident size by as much (76 MB once in CI)
    import subprocess
    import sys

    run = subprocess.run([sys.executable, "-c", _RESIDENT_GROWTH], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert float(run.stdout) < 40.0


# -- DTM -------------------------------------------------------------------


def _plane(n: int = 20000, hole: bool = False) -> np.ndarray:
    rng = np.random.default_rng(3)
    xy = rng.uniform(0, 10, (n, 2))
    if hole:
        xy = xy[np.hypot(xy[:, 0] - 5, xy[:, 1] - 5) > 1.5]
    return np.c_[xy, 1.0 + 0.2 * xy[:, 0] - 0.1 * xy[:, 1]]


def test_dtm_of_a_plane_with_a_hole() -> None:
    model = G.dtm(_plane(hole=True), cell=0.25)
    assert model.filled.any()
    xx, yy = np.meshgrid(np.linspace(0.5, 9.5, 60), np.linspace(0.5, 9.5, 60))
    # cell means sit at the points' centroid, not the centre: a few mm on this slope
    np.testing.assert_allclose(model.height(xx, yy), 1.0 + 0.2 * xx - 0.1 * yy, atol=0.02)
    assert model.height(5.0, 5.0).shape == ()


def test_dtm_extrapolates_by_the_edge_cell() -> None:
    model = G.dtm(_plane(), cell=0.5)
    ny, nx = model.z.shape
    assert model.height(-50.0, -50.0) == pytest.approx(model.z[0, 0])
    assert model.height(500.0, 500.0) == pytest.approx(model.z[ny - 1, nx - 1])


def test_dtm_min_statistic_is_below_mean() -> None:
    pts = _plane()
    pts[:, 2] += np.random.default_rng(4).normal(0, 0.01, len(pts))
    low = G.dtm(pts).z - G.dtm(pts, statistic="min").z
    assert (low > 0).mean() > 0.95  # the minimum is biased low by noise and in-cell slope


def _clipped_plot(rise: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Ground (terrain ``z = rise * y``) scanned on x < 16 m only, under a
    crown layer 7 to 9 m up from x = 12 m to the cloud's edge at 20 m: past
    16 m nothing lies under it, as where a clip cut the ground away. At the
    edge of the grid the PMF's opening keeps such a strip (a window there
    sees the edge cell repeated), so it passed as terrain. The points, and
    which are ground."""
    rng = np.random.default_rng(5)
    g = rng.uniform([0, 0], [16, 20], (40000, 2))
    ground = np.c_[g, rise * g[:, 1] + rng.normal(0, 0.01, len(g))]
    c = rng.uniform([12, 0, 7], [20, 20, 9], (40000, 3))
    c[:, 2] += rise * c[:, 1]
    return np.vstack([ground, c]), np.r_[np.ones(len(g), bool), np.zeros(len(c), bool)]


@pytest.mark.parametrize("rise", [0.0, 0.5])
def test_a_crown_with_no_ground_under_it_is_not_terrain(rise: float) -> None:
    pts, true = _clipped_plot(rise)
    found = G.classify_ground(pts, slope=max(0.3, rise))
    assert not (found & ~true).any()  # no crown point is ground
    assert found[true].mean() > 0.95
    # and the terrain model runs on under the crown from the ground beside it
    model = G.dtm(pts[found])
    xx, yy = np.meshgrid(np.linspace(16.5, 19.5, 4), np.linspace(1, 19, 10))
    np.testing.assert_allclose(model.height(xx, yy), rise * yy, atol=0.2)


def test_a_tree_without_its_ground_stands_on_its_stem_base() -> None:
    # a tree clipped at its stem's foot, no ground scanned: the PMF takes the
    # underside of the crown for terrain, with the whole stem below it
    rng = np.random.default_rng(7)
    t, z = rng.uniform(0, 2 * np.pi, 30000), rng.uniform(0, 12, 30000)
    stem = np.c_[10 + 0.3 * np.cos(t), 10 + 0.3 * np.sin(t), z]
    crown = rng.uniform([3, 3, 12], [17, 17, 15], (80000, 3))  # wider than the largest window
    pts = np.vstack([stem, crown])
    found = G.classify_ground(pts)
    assert found.any() and pts[found, 2].max() < 0.2  # the stem's foot, not the crown
    model = G.dtm(pts[found])
    np.testing.assert_allclose(model.height([3.5, 16.5, 10.0], [3.5, 16.5, 10.0]), 0.0, atol=0.2)


def test_a_stray_cluster_below_the_ground_is_not_the_terrain() -> None:
    rng = np.random.default_rng(8)
    g = rng.uniform(0, 20, (40000, 2))
    ground = np.c_[g, 0.1 * g[:, 0] + rng.normal(0, 0.01, len(g))]
    stray = rng.normal([5.0, 5.0, -3.0], 0.1, (200, 3))  # a ghost of multipath, 3 m under
    pts = np.vstack([ground, stray])
    found = G.classify_ground(pts)
    assert found[:len(ground)].mean() > 0.99  # (points under the terrain count as ground, the stray ones too)
    xx, yy = np.meshgrid(np.linspace(1, 19, 10), np.linspace(1, 19, 10))
    away = np.hypot(xx - 5.0, yy - 5.0) > 1.0
    np.testing.assert_allclose(G.dtm(pts[found]).height(xx, yy)[away], 0.1 * xx[away], atol=0.1)


def _sparse_ground_scene() -> tuple[PointCloud, np.ndarray]:
    """Ground on a 10 % slope scanned at 5 points per m2 (tens of cm apart,
    as on the real spanner TLS_Clip), two dense stems, a dense low crown
    3 m up, and 30 points of noise 1 to 3 m under the ground, each alone.
    The points, and what each is: 0 ground, 1-2 stems, 3 crown, 4 noise."""
    rng = np.random.default_rng(11)
    g = rng.uniform(0, 20, (2000, 2))
    parts = [np.c_[g, 0.1 * g[:, 0] + rng.normal(0, 0.01, len(g))]]
    for cx, cy in ((6.0, 6.0), (14.0, 13.0)):
        t, z = rng.uniform(0, 2 * np.pi, 60000), rng.uniform(0, 12, 60000)
        parts.append(np.c_[cx + 0.3 * np.cos(t), cy + 0.3 * np.sin(t), 0.1 * cx + z])
    crown = rng.uniform([3, 9, 3.0], [11, 12, 3.3], (60000, 3))
    crown[:, 2] += 0.1 * crown[:, 0]
    under = np.c_[rng.uniform(1, 19, (30, 2)), np.zeros(30)]
    under[:, 2] = 0.1 * under[:, 0] - rng.uniform(1, 3, 30)
    parts += [crown, under]
    kind = np.concatenate([np.full(len(p), k) for k, p in enumerate(parts)])
    return PointCloud(np.vstack(parts)), kind


def test_ground_scanned_sparsely_is_given_back_from_the_noise_filter(monkeypatch: pytest.MonkeyPatch) -> None:
    pc, kind = _sparse_ground_scene()
    _, kept = G.remove_noise(pc)
    assert (~kept[kind == 0]).mean() > 0.9  # the filter takes sparse ground for noise
    back = G.dropped_ground(pc, kept)
    assert back[(kind == 0) & ~kept].mean() > 0.95
    assert not back[kind > 0].any()  # not the noise under the ground, nor anything else
    xx, yy = np.meshgrid(np.linspace(1, 19, 10), np.linspace(1, 19, 10))
    r = G.ground_stage(pc)
    np.testing.assert_allclose(r.dtm.height(xx, yy), 0.1 * xx, atol=0.05)
    assert not r.ground[kind[r.kept] == 3].any()
    assert r.kept[kind == 0].mean() > 0.95 and not r.kept[kind == 4].any()
    assert r.params["n_ground_back"] == int((r.kept & ~kept).sum()) > 1800
    # and so does the pipeline, which runs the filter on its own
    m = vdt.measure_plot(pc, progress=False, method="limit")
    assert m.params["ground"]["n_ground_back"] == r.params["n_ground_back"]
    assert len(m.trees) == 2
    np.testing.assert_allclose(m.trees["z"], 0.1 * m.trees["x"], atol=0.1)  # the stems stand on the ground
    # the file's own ground class is given back the same way
    cls = np.where(kind == 0, G.GROUND_CLASS, 1).astype(np.uint8)
    labelled = PointCloud(pc.xyz, {"classification": cls})
    given = G.dropped_ground(labelled, kept)
    assert given[(kind == 0) & ~kept].mean() > 0.95 and not given[kind > 0].any()
    assert G.dropped_ground(pc, np.ones(len(kind), bool)).sum() == 0
    with pytest.raises(ValueError, match="kept must be a mask of the cloud's"):
        G.dropped_ground(pc, kept[:10])
    # without it the crown 3 m up is the terrain, as on TLS_Clip
    monkeypatch.setattr(G, "dropped_ground", lambda cloud, kept, **kw: np.zeros(len(kept), bool))
    r = G.ground_stage(pc)
    assert r.ground[kind[r.kept] == 3].sum() > 1000
    assert np.abs(r.dtm.height(xx, yy) - 0.1 * xx).max() > 2.0


def test_the_climb_limit_leaves_steep_terrain_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    # a 30 degree slope with a 0.9 m step, no canopy: the climb limit (45
    # degrees between stretches, give or take 1 m) takes nothing from what the PMF finds
    rng = np.random.default_rng(6)
    g = rng.uniform(0, 20, (40000, 2))
    z = np.tan(np.radians(30.0)) * g[:, 0] + 0.9 * (g[:, 1] > 10) + rng.normal(0, 0.01, len(g))
    pts = np.c_[g, z]
    found = G.classify_ground(pts, slope=0.6)
    assert found.mean() > 0.8
    monkeypatch.setattr(G, "TERRAIN_ROUGHNESS", 1e9)
    np.testing.assert_array_equal(found, G.classify_ground(pts, slope=0.6))
    # while on the clipped plot it is what keeps the crown off the ground
    pts, true = _clipped_plot()
    assert (G.classify_ground(pts) & ~true).any()


# -- use_existing ----------------------------------------------------------


def test_use_existing_honours_given_classes() -> None:
    _, pc = _scene(2.0)
    cls = np.zeros(len(pc), np.uint8)
    # an arbitrary "file" labelling the PMF would never produce: ground only on x < 0
    given = (pc["classification"] == GROUND) & (pc.xyz[:, 0] < 0)
    cls[given] = GROUND
    cloud = PointCloud(pc.xyz, {"classification": cls})
    for mode in ("auto", True):
        r = G.ground_stage(cloud, use_existing=mode, denoise=False)
        np.testing.assert_array_equal(r.ground, given)
        assert r.params["source"] == "existing"
    r = G.ground_stage(cloud, use_existing=False, denoise=False)
    assert r.params["source"] == "pmf" and r.ground[pc.xyz[:, 0] > 1].any()

    few = np.zeros(len(pc), np.uint8)
    few[np.flatnonzero(given)[: len(pc) // 200]] = GROUND  # 0.5 % of the points
    r = G.ground_stage(PointCloud(pc.xyz, {"classification": few}), denoise=False)
    assert r.params["source"] == "pmf"
    r = G.ground_stage(PointCloud(pc.xyz, {"classification": few}), use_existing=True, denoise=False)
    assert r.ground.sum() == len(pc) // 200


# -- errors ----------------------------------------------------------------


def test_bad_inputs_raise_clear_errors() -> None:
    pts = _plane(500)
    with pytest.raises(ValueError, match="empty"):
        G.classify_ground(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="empty"):
        G.remove_noise(PointCloud(np.zeros((0, 3))))
    bad = pts.copy()
    bad[7, 2] = np.nan
    for f in (G.classify_ground, G.dtm):
        with pytest.raises(ValueError, match="non-finite"):
            f(bad)
    with pytest.raises(ValueError, match="non-finite"):
        G.remove_noise(PointCloud(bad))
    with pytest.raises(ValueError, match="cells .*larger cell"):
        G.classify_ground(pts, cell=1e-4, max_window=1e-3)
    with pytest.raises(ValueError, match="cells .*larger cell"):
        G.dtm(pts, cell=1e-4)
    with pytest.raises(ValueError, match="no ground points.*use_existing=False or a larger max_window"):
        G.dtm(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="no ground points.*use_existing=False"):
        G.ground_stage(PointCloud(pts, {"classification": np.full(len(pts), 5, np.uint8)}), use_existing=True)
    with pytest.raises(ValueError, match="max_window"):
        G.classify_ground(pts, cell=0.5, max_window=1.0)
    with pytest.raises(ValueError, match="cell must be a positive"):
        G.classify_ground(pts, cell=0.0)
    with pytest.raises(ValueError, match="k="):
        G.remove_noise(PointCloud(pts[:5]), k=8)
    with pytest.raises(ValueError, match="use_existing"):
        G.ground_stage(PointCloud(pts), use_existing="yes")  # type: ignore[arg-type]


def test_the_ground_modules_examples_run() -> None:
    import doctest

    failed, tried = doctest.testmod(G, raise_on_error=False, verbose=False)
    assert tried >= 2 and failed == 0
