"""The plot pipeline on a simulated plot with known truth, its outputs, and
its behaviour on bad input and on trees that fail."""

import json
import os
import re

import laspy
import numpy as np
import pandas as pd
import pytest

import vdt
from vdt import pipeline
from vdt.cli import main
from vdt.export import atomic_path
from vdt.synthetic import plot


@pytest.fixture(scope="module")
def scan():
    # one row of four 5-year trees, five scanners, 4 mrad: ~1.4 M points
    return plot("rubber-5y", seed=3, n_trees=4).scan(resolution=4e-3, seed=3)


@pytest.fixture(scope="module")
def result(scan):
    return vdt.measure_plot(scan, progress=False)


def _match(result, truth):
    t = result.trees
    out = []
    for _, tr in truth.iterrows():
        d = np.hypot(t["x"] - tr["x"], t["y"] - tr["y"])
        out.append((tr, t.loc[d.idxmin()], float(d.min())))
    return out


def test_every_tree_found_once_with_its_dbh(scan, result):
    truth = scan.truth.trees
    assert len(result.trees) == len(truth) == 4
    matches = _match(result, truth)
    assert len({int(got["tree_id"]) for _, got, _ in matches}) == 4  # one to one: no false or doubled trees
    for tr, got, off in matches:
        assert off < 0.03  # stem base within 3 cm
        assert got["status"] == "ok", got["reason"]
        assert got["dbh"] == pytest.approx(tr["dbh"], abs=0.01)
        # (the outlier filter drops sparse twig tips; they are given back to
        # the tree they touch, so the top is kept)
        assert got["height"] == pytest.approx(tr["height"], abs=0.2)
        assert got["n_points"] > 10_000


def test_stem_sections_every_half_metre_up_to_the_crown_base(scan, result):
    truth_sec = scan.truth.sections
    for tr, got, _ in _match(result, scan.truth.trees):
        sec = result.sections[(result.sections.tree_id == got["tree_id"]) & (result.sections.kind == "stem")]
        need = np.arange(0.5, tr["crown_base_height"] + 1e-9, 0.5)
        assert set(np.round(need, 3)) <= set(np.round(sec["s"], 3))
        assert sec[sec["s"] <= tr["crown_base_height"]]["closed"].all()
        assert sec["closed"].mean() > 0.85  # in the crown too, mostly
        # centres and diameters against the true sections at the same arc length
        ts = truth_sec[(truth_sec.tree_id == tr["tree_id"]) & truth_sec.kind.isin(["stem", "dbh"])]
        ts = ts.assign(s=ts["s"].round(3)).drop_duplicates("s").set_index("s")
        for _, row in sec[sec["s"] <= tr["crown_base_height"]].iterrows():
            true = ts.loc[round(row["s"], 3)]
            assert np.hypot(row["x"] - true["x"], row["y"] - true["y"]) < 0.02
            assert row["girth_diameter"] == pytest.approx(true["girth_diameter"], abs=0.012)
        dbh = sec[sec.is_dbh]
        assert len(dbh) == 1 and dbh["s"].iloc[0] == pytest.approx(1.3)


def test_labels_cover_the_input(scan, result):
    n = len(scan.points)
    lab = result.labels
    assert all(len(v) == n for v in lab.values())
    tid = lab["tree_id"]
    true_tree = scan.points["tree_id"]
    stem_pts = scan.points["classification"] == 64
    # the stems' points are given to trees, and (mostly) to one tree per true stem
    assert (tid[stem_pts] > 0).mean() > 0.99
    for t in np.unique(true_tree[stem_pts]):
        got = tid[stem_pts & (true_tree == t)]
        assert np.bincount(got).max() / len(got) > 0.99
    assert (lab["wood_leaf"][tid == 0] == pipeline.WOOD_LEAF_CODES["not_tree"]).all()
    # every measured section's points are labelled with its id
    ids, counts = np.unique(lab["slice_id"][lab["slice_id"] > 0], return_counts=True)
    sec = result.sections.set_index("section_id")
    assert set(ids) <= set(sec.index)
    assert (counts <= sec.loc[ids, "n_points"].to_numpy()).all()


def test_write_outputs_whole(scan, result, tmp_path):
    paths = result.write(tmp_path)
    trees = pd.read_csv(paths["trees"])
    assert len(trees) == 4 and {"tree_id", "x", "y", "dbh", "dbh_circle", "height", "status"} <= set(trees.columns)
    sections = pd.read_csv(paths["sections"])
    assert len(sections) == len(result.sections)
    run = json.loads(paths["run"].read_text())
    assert run["counts"]["trees"] == 4 and "vdt" in run["versions"] and run["timings"]["total"] > 0
    las = laspy.read(paths["points"])
    assert len(las.points) == len(scan.points)
    # the simulator's own tree_id is kept; ours is added beside it
    assert np.array_equal(np.asarray(las["vdt_tree_id"]), result.labels["tree_id"])
    assert np.array_equal(np.asarray(las["wood_leaf"]), result.labels["wood_leaf"])
    assert not list(tmp_path.glob(".*"))  # no temporary files left
    umask = os.umask(0)
    os.umask(umask)
    for path in paths.values():  # as a plain write leaves them, not owner-only like a temporary file
        assert path.stat().st_mode & 0o777 == 0o666 & ~umask, path


def test_atomic_path_replaces_whole_or_leaves_the_old_file(tmp_path):
    target = tmp_path / "t.csv"
    target.write_text("old")
    target.chmod(0o640)
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("disk full")
    assert target.read_text() == "old" and list(tmp_path.iterdir()) == [target]
    with atomic_path(target) as tmp:
        tmp.write_text("new")
    assert target.read_text() == "new" and target.stat().st_mode & 0o777 == 0o640  # its own mode kept


def test_cli_measure_on_a_laz_copies_records_and_adds_labels(scan, tmp_path, capsys):
    src = tmp_path / "plot.laz"
    scan.points.subset(np.arange(len(scan.points)) % 2 == 0).write(src)
    out = tmp_path / "out"
    assert main(["measure", str(src), "-o", str(out), "-q", "--method", "limit", "--export"]) == 0
    text = capsys.readouterr().out
    assert "4 trees detected" in text
    las = laspy.read(out / "points.laz")
    orig = laspy.read(src)
    assert len(las.points) == len(orig.points)
    assert np.array_equal(las.x, orig.x) and np.array_equal(las.classification, orig.classification)
    ours, true = np.asarray(las["vdt_tree_id"]) > 0, np.asarray(orig["tree_id"]) >= 0
    assert (ours & true).sum() > 0.95 * true.sum() and (ours & ~true).sum() < 0.01 * true.sum()
    assert (out / "trees.csv").exists() and (out / "run.json").exists()
    for name in ("trees.glb", "trees.ply", "trees.obj", "cylinders.csv", "table2.csv", "plot.png"):
        assert (out / name).stat().st_size > 0


def test_a_failing_tree_is_recorded_and_the_run_goes_on(scan, monkeypatch):
    real = pipeline.slicing.stem_axis
    calls = {"n": 0}

    def flaky(*a, **k):
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("simulated failure")
        return real(*a, **k)

    monkeypatch.setattr(pipeline.slicing, "stem_axis", flaky)
    res = vdt.measure_plot(scan, progress=False, method="limit", noise="denoise")
    status = res.trees["status"].tolist()
    assert status.count("failed") == 1 and status.count("ok") == 3
    bad = res.trees[res.trees.status == "failed"].iloc[0]
    assert "simulated failure" in bad["reason"]
    assert not (res.sections.tree_id == bad["tree_id"]).any()


def test_same_seed_same_result_whatever_the_threads(scan):
    a = vdt.measure_plot(scan, progress=False, jobs=1, method="limit", noise="denoise")
    b = vdt.measure_plot(scan, progress=False, jobs=2, method="limit", noise="denoise")
    pd.testing.assert_frame_equal(a.trees, b.trees)
    pd.testing.assert_frame_equal(a.sections, b.sections)


def test_bad_inputs_named(tmp_path):
    with pytest.raises(ValueError, match="empty"):
        vdt.measure_plot(vdt.PointCloud(np.zeros((0, 3))))
    with pytest.raises(ValueError, match="NaN"):
        vdt.measure_plot(vdt.PointCloud(np.array([[0.0, 0.0, np.nan]] * 20)))
    rng = np.random.default_rng(0)
    mm = rng.uniform(0, 20000, (1000, 3))  # a 20 m plot in millimetres
    with pytest.raises(ValueError, match="metres"):
        vdt.measure_plot(vdt.PointCloud(mm))
    with pytest.raises(TypeError, match="source"):
        vdt.measure_plot(42)
    with pytest.raises(ValueError, match="step"):
        vdt.measure_plot(vdt.PointCloud(mm), step=0)
    with pytest.raises(ValueError, match="float_gap"):
        vdt.measure_plot(vdt.PointCloud(mm), float_gap=-1.0)
    missing = tmp_path / "nope.laz"
    with pytest.raises((ValueError, FileNotFoundError), match="nope.laz"):
        vdt.measure_plot(missing)
    assert main(["measure", str(missing), "-o", str(tmp_path / "o")]) == 2


def test_a_plot_without_trees_gives_empty_tables(tmp_path):
    rng = np.random.default_rng(1)
    xy = rng.uniform(0, 10, (20000, 2))
    ground = np.c_[xy, 0.02 * xy[:, 0] + rng.normal(0, 0.01, len(xy))]
    res = vdt.measure_plot(vdt.PointCloud(ground), progress=False)
    assert len(res.trees) == 0 and len(res.sections) == 0
    assert (res.labels["tree_id"] == 0).all()
    assert (res.table2()["n"] == 0).all()
    paths = {**res.write(tmp_path), **res.export(tmp_path)}
    assert all(p.exists() for p in paths.values())
    assert len(pd.read_csv(paths["trees"])) == 0


def test_short_stems_are_rejected_not_trees():
    rng = np.random.default_rng(2)
    xy = rng.uniform(-3, 3, (40000, 2))
    ground = np.c_[xy, rng.normal(0, 0.005, len(xy))]

    def cyl(x, y, r, z1, n):
        t, z = rng.uniform(0, 2 * np.pi, n), rng.uniform(0.02, z1, n)
        return np.c_[x + r * np.cos(t), y + r * np.sin(t), z]

    tree = cyl(-1.0, 0.0, 0.12, 6.0, 60000)
    stump = cyl(1.5, 1.0, 0.15, 1.8, 20000)  # reaches into the detection band, no higher
    res = vdt.measure_plot(vdt.PointCloud(np.vstack([ground, tree, stump])), progress=False, method="limit")
    assert len(res.trees) == 1 and res.trees.tree_id.tolist() == [1]
    assert res.trees.dbh.iloc[0] == pytest.approx(0.24, abs=0.005)
    short = res.rejected[res.rejected.kind == "short"]
    assert len(short) == 1 and short.x.iloc[0] == pytest.approx(1.5, abs=0.02)
    assert "min_tree_height" in short.reason.iloc[0]
    assert (res.labels["tree_id"][-len(stump):] == 0).all()


def test_a_tree_lower_than_the_dbh_height_says_so():
    rng = np.random.default_rng(3)
    xy = rng.uniform(-3, 3, (40000, 2))
    ground = np.c_[xy, rng.normal(0, 0.005, len(xy))]
    t, z = rng.uniform(0, 2 * np.pi, 40000), rng.uniform(0.02, 4.0, 40000)
    pole = np.c_[0.15 * np.cos(t), 0.15 * np.sin(t), z]  # 4 m tall, its DBH asked for at 6 m
    res = vdt.measure_plot(vdt.PointCloud(np.vstack([ground, pole])), progress=False, method="limit", dbh_height=6.0)
    row = res.trees.iloc[0]
    assert row.status == "no_dbh" and np.isnan(row.dbh)
    assert row.reason == f"the tree is {row.height:.2f} m tall, lower than the DBH height (6 m)"
    assert row.height == pytest.approx(4.0, abs=0.1)


def test_a_squat_tree_is_noted_as_such():
    """A 3 m cylinder of 0.6 m (a stump of a big tree, a rock) is tall enough
    to be a tree, but 5 times its DBH tall: noted, and still measured; the
    6 m stem of 0.24 m beside it (25 times) is not."""
    rng = np.random.default_rng(4)
    xy = rng.uniform(-3, 3, (40000, 2))
    parts = [np.c_[xy, rng.normal(0, 0.005, len(xy))]]
    for x, r, top, n in ((-1.0, 0.12, 6.0, 60000), (1.5, 0.3, 3.0, 60000)):
        parts.append(_tube(rng, [x, 0.5, 0.02], [0, 0, 1], r, top, n))
    res = vdt.measure_plot(vdt.PointCloud(np.vstack(parts)), progress=False, method="limit")
    t = res.trees.sort_values("x").reset_index(drop=True)
    assert len(t) == 2 and (t.status == "ok").all()
    assert t.dbh.tolist() == pytest.approx([0.24, 0.6], abs=0.01)
    assert "squat" not in t.reason[0]
    assert "squat: 3.0 m tall with a DBH of 0.60 m (under 10 times it)" in t.reason[1]


def test_height_is_from_the_ground_at_the_stems_foot_on_a_slope():
    """On a 20 % slope, a 6 m stem whose highest point is the tip of a
    branch reaching 1.8 m upslope: the tree's height is that tip above the
    ground at the stem's foot, as foresters take it (and the simulator's
    truth), not above the ground under the tip, 0.36 m higher."""
    rng = np.random.default_rng(6)
    xy = rng.uniform(-4, 4, (40000, 2))
    ground = np.c_[xy, 0.2 * xy[:, 0] + rng.normal(0, 0.005, len(xy))]
    stem = _tube(rng, [0, 0, -0.1], [0, 0, 1], 0.12, 6.1, 80000)
    d = np.array([1.0, 0.0, 1.0]) / np.sqrt(2)
    branch = _tube(rng, [0, 0, 5.0], d, 0.04, 2.5, 20000)
    branch = branch[np.hypot(branch[:, 0], branch[:, 1]) > 0.12]
    res = vdt.measure_plot(vdt.PointCloud(np.vstack([ground, stem, branch])), progress=False, method="limit")
    t = res.trees.iloc[0]
    tip = branch[np.argmax(branch[:, 2])]
    assert t["z"] == pytest.approx(0.0, abs=0.03)
    assert t["height"] == pytest.approx(tip[2], abs=0.05)  # about 6.8 m; above the ground under the tip 6.4
    assert (t["x_top"], t["y_top"]) == pytest.approx((tip[0], tip[1]), abs=0.05)


def test_a_dbh_unlike_the_stem_round_it_is_noted():
    """A 24 cm stem with a swelling on one side from 1.22 to 1.38 m (8 cm
    out at most): the tape reads the swollen slice, 29 cm, and the tree's
    reason says its sections round it read 24 cm (foresters measure above
    and below a swelling); without the swelling, no note."""
    rng = np.random.default_rng(8)
    xy = rng.uniform(-3, 3, (40000, 2))
    ground = np.c_[xy, rng.normal(0, 0.005, len(xy))]
    stem = _tube(rng, [0, 0, 0.02], [0, 0, 1], 0.12, 6.0, 80000)
    plain = vdt.measure_plot(vdt.PointCloud(np.vstack([ground, stem])), progress=False, method="limit").trees.iloc[0]
    band = (stem[:, 2] > 1.22) & (stem[:, 2] < 1.38)
    t, z = rng.uniform(-np.pi, np.pi, 4000), rng.uniform(1.22, 1.38, 4000)
    r = 0.12 + 0.08 * np.clip(np.cos(t), 0, None) ** 2
    swelling = np.c_[r * np.cos(t), r * np.sin(t), z]
    res = vdt.measure_plot(vdt.PointCloud(np.vstack([ground, stem[~band], swelling])), progress=False, method="limit")
    t = res.trees.iloc[0]
    assert plain["dbh"] == pytest.approx(0.24, abs=0.003) and "DBH slice reads" not in plain["reason"]
    assert t["status"] == "ok" and t["dbh"] == pytest.approx(0.29, abs=0.01)
    assert "the DBH slice reads 0.29" in t["reason"] and "within 1.25 m of it 0.240 m (median)" in t["reason"]


def _tube(rng, p0, d, r, length, n):
    """``n`` points on the surface of a tube of radius ``r`` from ``p0`` along ``d``."""
    d = np.asarray(d, float) / np.linalg.norm(d)
    a = np.cross(d, [0.0, 0.0, 1.0] if abs(d[2]) < 0.9 else [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(d, a)
    t, s = rng.uniform(0, 2 * np.pi, n), rng.uniform(0, length, n)
    return np.asarray(p0) + np.outer(s, d) + r * (np.outer(np.cos(t), a) + np.outer(np.sin(t), b))


@pytest.fixture(scope="module")
def branched_tree():
    """A 7 m stem of 24 cm with two 2 m branches of 7 cm at 45 degrees,
    leaving at 4.0 and 4.8 m, on flat ground: the cloud and the branches'
    heights."""
    import math

    rng = np.random.default_rng(3)

    def tube(p0, d, r, length, n):
        return _tube(rng, p0, d, r, length, n)

    xy = rng.uniform(-4, 4, (40000, 2))
    parts = [np.c_[xy, rng.normal(0, 0.005, len(xy))], tube([0, 0, 0], [0, 0, 1], 0.12, 7.0, 80000)]
    true = []
    for z, az in [(4.0, 0.0), (4.8, 180.0)]:
        d = np.array([math.sin(math.radians(45)) * math.cos(math.radians(az)),
                      math.sin(math.radians(45)) * math.sin(math.radians(az)), math.cos(math.radians(45))])
        b = tube([0, 0, z], d, 0.035, 2.0, 15000)
        parts.append(b[np.hypot(b[:, 0], b[:, 1]) > 0.12])
        true.append(z)
    return vdt.PointCloud(np.vstack(parts)), true


def test_a_crowns_alpha_shape_volume_on_request(branched_tree, tmp_path, capsys):
    """With ``crown_alpha`` the trees gain ``crown_volume_alpha``: on a 24 cm
    stem with two 7 cm branches in a V, the convex hull fills the V, an
    alpha shape of 0.3 m keeps about the wood's own volume above the crown
    base (gaps where branch and stem meet bridged), a 1 m one fills more."""
    import pandas as pd

    cloud, _ = branched_tree
    plain = vdt.measure_plot(cloud, progress=False, method="limit")
    assert "crown_volume_alpha" not in plain.trees
    small = vdt.measure_plot(cloud, progress=False, method="limit", crown_alpha=0.3)
    large = vdt.measure_plot(cloud, progress=False, method="limit", crown_alpha=1.0)
    a, b, c = plain.trees.iloc[0], small.trees.iloc[0], large.trees.iloc[0]
    cb = a["crown_base"]
    wood = np.pi * 0.12**2 * (7.0 - cb) + 2 * np.pi * 0.035**2 * 2.0  # both branches leave at or above cb
    assert 4.0 <= cb <= 4.5
    assert 0.9 * wood < b["crown_volume_alpha"] < 1.4 * wood
    assert b["crown_volume_alpha"] < c["crown_volume_alpha"] < a["crown_volume"]
    assert b["crown_volume"] == a["crown_volume"]  # the hull's stays as it was
    pd.testing.assert_frame_equal(small.trees.drop(columns="crown_volume_alpha"), plain.trees)
    assert small.table2().loc["crown_volume_alpha", "n"] == 1
    assert "crown_volume_alpha" not in plain.table2().index
    with pytest.raises(ValueError, match="crown_alpha must be a positive length in metres or None"):
        vdt.measure_plot(cloud, progress=False, crown_alpha=0.0)
    # from the command line
    src = tmp_path / "tree.laz"
    cloud.write(src)
    assert main(["measure", str(src), "-o", str(tmp_path / "out"), "-q", "--method", "limit",
                 "--crown-alpha", "0.3", "--no-points"]) == 0
    table = pd.read_csv(tmp_path / "out" / "trees.csv")
    assert table["crown_volume_alpha"].iloc[0] == pytest.approx(b["crown_volume_alpha"], rel=0.01)
    assert main(["measure", str(src), "-o", str(tmp_path / "bad"), "-q", "--crown-alpha", "-1"]) == 2
    assert "crown_alpha must be" in capsys.readouterr().err


def test_branches_traced_on_request(branched_tree):
    cloud, true = branched_tree
    res = vdt.measure_plot(cloud, progress=False, method="limit", branch_step=0.25)
    br = res.branches.sort_values("z")
    assert len(res.trees) == 1 and len(br) == 2
    assert br["z"].to_numpy() == pytest.approx(true, abs=0.1)
    assert br["included_angle"].to_numpy() == pytest.approx([45.0, 45.0], abs=5.0)
    assert br["base_diameter"].to_numpy() == pytest.approx([0.07, 0.07], abs=0.01)
    assert br["length"].to_numpy() == pytest.approx([2.0, 2.0], rel=0.05)
    sec = res.sections
    assert set(sec[sec.kind == "branch"]["branch_id"]) == {1, 2}
    assert (sec[sec.kind == "stem"]["branch_id"] == 0).all()


def test_traced_branches_keep_their_far_ends_where_crowns_interlock():
    """Tree A's branch (from 4 m, 60 degrees off the vertical, 4 m long)
    runs over the top of tree B's stem, 2 m away, and on. The paths give
    its far end to B (up B's stem, across where they touch); traced from
    A's stem and followed on through the plot's points, it is A's."""
    rng = np.random.default_rng(8)
    xy = rng.uniform(-3, 6, (60000, 2))
    d = np.array([np.sin(np.radians(60)), 0.0, np.cos(np.radians(60))])
    branch = _tube(rng, [0, 0, 4.0], d, 0.035, 4.0, 30000)
    branch = branch[np.hypot(branch[:, 0], branch[:, 1]) > 0.12]
    parts = [np.c_[xy, rng.normal(0, 0.005, len(xy))], _tube(rng, [0, 0, 0], [0, 0, 1], 0.12, 7.0, 80000),
             _tube(rng, [2.0, 0, 0], [0, 0, 1], 0.12, 5.05, 60000), branch]
    cloud = vdt.PointCloud(np.vstack(parts))
    n0 = sum(len(q) for q in parts[:3])
    far = n0 + np.flatnonzero(branch[:, 0] > 2.6)
    plain = vdt.measure_plot(cloud, progress=False, method="limit")
    traced = vdt.measure_plot(cloud, progress=False, method="limit", branch_step=0.25)
    a_id = int(traced.trees.sort_values("x").tree_id.iloc[0])
    assert len(plain.trees) == len(traced.trees) == 2
    assert (plain.labels["tree_id"][far] == a_id).mean() < 0.2  # what the paths alone get wrong
    assert (traced.labels["tree_id"][far] == a_id).mean() > 0.9
    assert traced.params["branch_reach"]["n_known"] > 0
    a = traced.trees.set_index("tree_id").loc[a_id]
    assert a["crown_width_ew"] == pytest.approx(0.12 + branch[:, 0].max(), abs=0.15)
    b = traced.branches[traced.branches.tree_id == a_id]
    assert len(b) == 1 and b["length"].iloc[0] == pytest.approx(4.0, rel=0.1)



def test_a_traced_branchs_twig_keeps_its_leaves_beside_a_neighbours_stem(monkeypatch):
    """Tree A's branch (from 4 m, 60 degrees off the vertical) has a twig
    (0.7 m, at 45 degrees) with leaves round its outer half, 0.4 m from
    tree B's stem: through the leaves B's stem is nearer, and the paths give
    B a third of them. The twig, found along A's branch, claims them."""
    rng = np.random.default_rng(8)
    xy = rng.uniform(-3, 5, (60000, 2))
    d = np.array([np.sin(np.radians(60)), 0.0, np.cos(np.radians(60))])
    branch = _tube(rng, [0, 0, 4.0], d, 0.035, 3.0, 25000)
    branch = branch[np.hypot(branch[:, 0], branch[:, 1]) > 0.12]
    base, td = np.array([0, 0, 4.0]) + 2.0 * d, np.array([0.0, 1.0, 1.0]) / np.sqrt(2)
    twig = base + np.outer(rng.uniform(0.04, 0.7, 400), td) + rng.normal(0, 0.003, (400, 3))
    leaves = base + np.outer(rng.uniform(0.35, 0.7, 1500), td) + rng.normal(0, 0.07, (1500, 3))
    parts = [np.c_[xy, rng.normal(0, 0.005, len(xy))], _tube(rng, [0, 0, 0], [0, 0, 1], 0.12, 7.0, 80000),
             _tube(rng, [1.75, 0.85, 0], [0, 0, 1], 0.12, 6.5, 60000), branch, twig, leaves]
    cloud = vdt.PointCloud(np.vstack(parts))
    n0 = sum(len(q) for q in parts[:4])
    res = vdt.measure_plot(cloud, progress=False, method="limit", branch_step=0.25)
    a_id = int(res.trees.sort_values("x").tree_id.iloc[0])
    assert (res.labels["tree_id"][n0:] == a_id).mean() > 0.98
    assert res.params["branch_reach"]["n_twig_points"] > 300 and res.params["branch_reach"]["n_claimed"] > 300
    a = res.trees.set_index("tree_id").loc[a_id]
    assert a["crown_width_ns"] == pytest.approx(0.12 + leaves[:, 1].max(), abs=0.05)
    one = vdt.measure_plot(cloud, progress=False, method="limit", branch_step=0.25, jobs=1)
    assert np.array_equal(one.labels["tree_id"], res.labels["tree_id"])  # whatever the thread count
    monkeypatch.setattr(pipeline, "claim_round", lambda tree_id, *args, **kwargs: np.array(tree_id))
    paths = vdt.measure_plot(cloud, progress=False, method="limit", branch_step=0.25)
    assert (paths.labels["tree_id"][n0 + len(twig):] == a_id).mean() < 0.8  # what the paths alone get wrong


def test_a_failure_while_mending_crowns_keeps_the_first_segmentation(branched_tree, monkeypatch):
    cloud, _ = branched_tree
    plain = vdt.measure_plot(cloud, progress=False, method="limit", branch_step=0.25)

    def broken(*args, **kwargs):
        raise RuntimeError("a bug in following branches on")

    monkeypatch.setattr(pipeline.branches, "follow_on", broken)
    res = vdt.measure_plot(cloud, progress=False, method="limit", branch_step=0.25)
    assert res.params["branch_reach"]["error"] == ("crowns not mended by the traced branches: "
                                                   "RuntimeError: a bug in following branches on")
    assert len(res.trees) == 1 and res.trees.status.iloc[0] == "ok" and len(res.branches) == 2
    assert res.params["segmentation"]["n_known"] == 0  # the first segmentation's
    assert res.trees.dbh.iloc[0] == pytest.approx(plain.trees.dbh.iloc[0], abs=1e-9)


def test_a_stem_without_an_axis_fails_in_plain_words(branched_tree, monkeypatch):
    from vdt import slicing

    cloud, _ = branched_tree
    real = slicing.stem_axis

    def hidden(xyz, height, **kwargs):  # as if the scanners saw the stem at one height only
        at = np.abs(np.asarray(height) - 1.0) < 0.04
        return real(np.asarray(xyz)[at], np.asarray(height)[at], **kwargs)

    monkeypatch.setattr(slicing, "stem_axis", hidden)
    res = vdt.measure_plot(cloud, progress=False, method="limit")
    row = res.trees.iloc[0]
    assert row["status"] == "failed"
    # in the plot's terms, not the axis fit's; no exception's name
    assert row["reason"].startswith("no stem axis: ") and row["reason"].endswith("(a stem the scanners hardly saw, or not a stem)")
    assert re.search(r"the \d+ points of its stem up to \d+\.\d\d m above the terrain lie at too few heights",
                     row["reason"]) and "Error" not in row["reason"]


def test_failed_branch_tracing_keeps_the_stem(branched_tree, monkeypatch):
    cloud, _ = branched_tree
    plain = vdt.measure_plot(cloud, progress=False, method="limit")

    real = pipeline._trace_branches

    def broken(*args, **kwargs):
        real(*args, **kwargs)  # its sections and branches are added, then it fails
        raise RuntimeError("a bug in branch tracing")

    monkeypatch.setattr(pipeline, "_trace_branches", broken)
    res = vdt.measure_plot(cloud, progress=False, method="limit", branch_step=0.25)
    row = res.trees.iloc[0]
    assert row["status"] == "ok" and "branches not traced: RuntimeError: a bug in branch tracing" in row["reason"]
    assert row["dbh"] == pytest.approx(plain.trees.dbh.iloc[0], abs=1e-9)
    # the branch sections it had added are gone: the sections are those of a run without tracing
    assert len(res.branches) == 0 and "branch" not in set(res.sections.kind)
    assert res.sections.kind.tolist() == plain.sections.kind.tolist()
    assert res.sections.area.to_numpy() == pytest.approx(plain.sections.area.to_numpy(), abs=1e-12, nan_ok=True)


def test_tree_metrics_against_truth(scan, result):
    for tr, got, _ in _match(result, scan.truth.trees):
        assert abs(got["tilt"] - tr["tilt"]) < 1.0
        # crowns of neighbours 2 m apart in a row interlock: the segmentation
        # splits the overlap, so widths are good to about half a metre here
        assert abs(got["crown_width_ns"] - tr["crown_width_ns"]) < 0.5
        assert abs(got["crown_width_ew"] - tr["crown_width_ew"]) < 0.5
        assert 0.6 < got["crown_volume"] / tr["crown_volume"] < 1.1
        # the stem's volume: the skeleton's frusta against the true stem's
        assert got["stem_volume"] == pytest.approx(tr["stem_volume"], rel=0.15)
    summary = result.table2()
    assert summary.loc["height", "n"] == 4 and "±" in summary.loc["height", "text"]


def test_export_writes_meshes_cylinders_and_a_picture(result, tmp_path):
    import trimesh
    from matplotlib.image import imread

    paths = result.export(tmp_path)
    scene = trimesh.load(paths["mesh_glb"])
    assert sorted(scene.geometry) == sorted(f"tree_{t}" for t in result.trees.tree_id)
    ply = trimesh.load(paths["mesh_ply"])
    assert len(ply.faces) > 0
    cyl = pd.read_csv(paths["cylinders"])
    assert len(cyl) == sum(len(sk.cylinders()) for sk in result.skeletons)
    assert set(cyl["source"]) <= {"measured", "gap_filled", "inferred"} and "measured" in set(cyl["source"])
    img = imread(paths["render"])
    assert img.shape[0] > 500 and img.std() > 0.05
    # the mesh volume of a tree is its skeleton's, to the polygon's shortfall
    sk = result.skeletons[0]
    assert scene.geometry[f"tree_{sk.tree_id}"].volume == pytest.approx(sk.volume(), rel=0.06)
    assert not list(tmp_path.glob(".*"))


def test_a_section_the_detector_got_into_says_so_and_has_no_sizes():
    # half a ring, no gap filling: the detector gets in, even when larger
    t = np.linspace(0.0, np.pi, 200)
    xy = np.ascontiguousarray(np.c_[0.1 * np.cos(t), 0.1 * np.sin(t)])
    results, radii = pipeline._measure([xy], method="limit", fill_gaps=False)
    assert not results[0].closed
    meta = [{"tree_id": 0, "branch_id": 0, "s": 1.3, "height": 1.3, "thickness": 0.05, "is_dbh": True, "kind": "stem",
             "component": 0, "centre": np.zeros(3), "u": np.array([1.0, 0.0, 0.0]), "v": np.array([0.0, 1.0, 0.0])}]
    row = pipeline._sections_table(meta, [xy], results, radii, np.zeros(3)).iloc[0]
    assert not row["closed"] and np.isnan(row["area"]) and np.isnan(row["girth_diameter"])
    assert row["error"].startswith("the detector got inside through an opening in the outline")
    assert row["detector_radius"] > 0


def test_the_upper_stem_does_not_widen_into_what_it_runs_into():
    # a 24 cm stem that at 3 m opens into a funnel, a third wider every half
    # metre (as a sparse stem running into a crown clump or a fork looks):
    # the tracker's growth limit (half again per slice) alone would follow it
    rng = np.random.default_rng(4)
    xy = rng.uniform(-4, 4, (40000, 2))
    t, z = rng.uniform(0, 2 * np.pi, 60000), rng.uniform(0, 3.0, 60000)
    stem = np.c_[0.12 * np.cos(t), 0.12 * np.sin(t), z]
    t, z = rng.uniform(0, 2 * np.pi, 60000), rng.uniform(3.0, 6.0, 60000)
    r = 0.12 * 1.33 ** ((z - 3.0) / 0.5)
    funnel = np.c_[r * np.cos(t), r * np.sin(t), z]
    cloud = vdt.PointCloud(np.vstack([np.c_[xy, rng.normal(0, 0.005, len(xy))], stem, funnel]))
    res = vdt.measure_plot(cloud, progress=False, method="limit")
    stem_sections = res.sections[res.sections.kind == "stem"]
    assert res.trees.dbh.iloc[0] == pytest.approx(0.24, abs=0.01)
    # no section wider than half again the stem at breast height, and the row says where it stopped
    assert stem_sections.girth_diameter.max() <= 1.5 * 0.24 + 0.02
    assert "stem sections stop at 4.0 m: wider there than 1.5 times the stem below" in res.trees.reason.iloc[0]


def test_the_trees_top_is_where_its_highest_point_stands(branched_tree):
    cloud, _ = branched_tree
    res = vdt.measure_plot(cloud, progress=False, method="limit")
    row = res.trees.iloc[0]
    # the 7 m stem's top (its branches end lower, at 5.4 and 6.2 m)
    assert row["height"] == pytest.approx(7.0, abs=0.1)
    assert abs(row["x_top"]) <= 0.13 and abs(row["y_top"]) <= 0.13
    # and the skeleton reaches it: the stem is measured to within 5 cm of
    # its end (the slabs at its sparse end are cut thicker and stand where
    # their points are), so no tip need be inferred above
    tip = res.skeletons[0].nodes.iloc[-1]
    assert tip["source"] == "measured"
    assert row["z"] + row["height"] - 0.05 <= tip["z"] <= row["z"] + row["height"]
    assert np.hypot(tip["x"], tip["y"]) <= 0.01


def test_points_the_noise_filter_dropped_are_measured_with_their_tree(branched_tree, monkeypatch):
    """The statistical outlier filter is for the ground's sake, and in a
    crown it takes the sparse points of an upper stem. Here it is made to
    drop every third point of the stem above 5 m: those points come back
    to the tree before its slices are cut, so they are in its sections
    (their slice ids say so), and the tree's point count and top are what
    its labels say."""
    from vdt import ground

    cloud, _ = branched_tree
    xyz = cloud.xyz
    stem_top = np.flatnonzero((np.hypot(xyz[:, 0], xyz[:, 1]) < 0.14) & (xyz[:, 2] > 5.0))
    dropped = stem_top[::3]
    real = ground.filter_noise

    def filter_more(c, *args, **kwargs):
        _, kept, n_back = real(c, *args, **kwargs)
        kept = kept.copy()
        kept[dropped] = False
        return c.subset(kept), kept, n_back

    monkeypatch.setattr(pipeline, "filter_noise", filter_more)
    res = vdt.measure_plot(cloud, progress=False, method="limit")
    lab = res.labels
    assert (lab["tree_id"][dropped] == 1).all()
    # cut with the stem's slabs as often as the points the filter kept (a
    # 5 cm slab every 0.5 m: about one point in ten); before, never
    kept = np.setdiff1d(stem_top, dropped)
    rate_dropped, rate_kept = (lab["slice_id"][dropped] > 0).mean(), (lab["slice_id"][kept] > 0).mean()
    assert rate_kept > 0.05 and rate_dropped == pytest.approx(rate_kept, rel=0.3)
    row = res.trees.iloc[0]
    assert row["n_points"] == int((lab["tree_id"] == 1).sum())
    assert row["height"] == pytest.approx(7.0, abs=0.1)


def test_a_section_that_cannot_be_tabled_is_recorded_and_the_others_kept() -> None:
    # a result whose values raise (as a negative area once did) costs its own
    # row's values only, and says why
    class Broken:
        closed = True
        centre = (0.0, 0.0)
        gap_fill = None
        error = ""

        @property
        def area(self) -> float:
            raise ValueError("math domain error")

    good = vdt.measure_slices([vdt.synthetic.circle(0.1).sample(400)])[0]
    meta = {"tree_id": 1, "branch_id": 0, "s": 1.3, "height": 1.3, "thickness": 0.05, "is_dbh": True,
            "kind": "stem", "component": 0, "centre": np.array([1.0, 2.0, 1.3]), "u": np.array([1.0, 0.0, 0.0]),
            "v": np.array([0.0, 1.0, 0.0])}
    xy = np.c_[np.cos(np.linspace(0, 6, 30)), np.sin(np.linspace(0, 6, 30))] * 0.1
    table = pipeline._sections_table([meta, meta], [xy, xy], [Broken(), good], [0.01, 0.01], np.zeros(3))
    assert len(table) == 2
    bad, ok = table.iloc[0], table.iloc[1]
    assert not bad["closed"] and np.isnan(bad["area"]) and "not measured: ValueError: math domain error" in bad["error"]
    assert bad["x"] == pytest.approx(1.0 + xy[:, 0].mean()) and bad["z"] == pytest.approx(1.3)
    assert ok["closed"] and ok["area"] == pytest.approx(np.pi * 0.01, rel=0.02) and ok["error"] == ""


def test_a_stump_left_out_does_not_take_the_traced_trees_branches(branched_tree) -> None:
    """A 1.8 m stump is detected as a stem and left out as short. The
    traced branches that seed the second segmentation are the kept tree's,
    not the stump's whose detected id it took after renumbering (they once
    went to the stump, which then stood 6 m tall and kept the tree's
    branches, its crown widths NaN)."""
    cloud, _ = branched_tree
    rng = np.random.default_rng(9)
    stump = _tube(rng, [-3.0, -3.0, 0.0], [0, 0, 1], 0.15, 1.8, 20000)
    alone = vdt.measure_plot(cloud, progress=False, method="limit", branch_step=0.25)
    with_stump = vdt.measure_plot(vdt.PointCloud(np.vstack([cloud.xyz, stump])), progress=False, method="limit",
                                  branch_step=0.25)
    assert len(with_stump.trees) == 1 and list(with_stump.rejected["kind"]) == ["short"]
    a, b = alone.trees.iloc[0], with_stump.trees.iloc[0]
    for k in ("height", "crown_width_ns", "crown_width_ew", "n_branches"):
        assert b[k] == pytest.approx(a[k], abs=0.02), k
    n = len(cloud.xyz)
    assert np.array_equal(with_stump.labels["tree_id"][:n] > 0, alone.labels["tree_id"] > 0)


def test_a_branch_base_is_not_read_wider_than_its_stem() -> None:
    """A branch's first section cut within centimetres of the bark holds
    stem too: the base diameter passes over it to the first section no
    wider than the stem where the branch leaves it."""
    sections = pd.DataFrame({
        "tree_id": [1, 1, 1, 1, 1, 1],
        "branch_id": [0, 0, 1, 1, 1, 2],
        "kind": ["stem", "stem", "branch", "branch", "branch", "branch"],
        "s": [4.5, 5.0, 0.18, 0.43, 0.68, 0.2],
        "z": [4.5, 5.0, 5.1, 5.3, 5.5, 4.6],
        "girth_diameter": [0.15, 0.14, 0.21, 0.085, 0.08, 0.05],
        "closed": [True, True, True, True, True, True],
    })
    rows = [{"tree_id": 1, "branch_id": k, "origin": np.array([0.0, 0.0, z]), "direction": np.array([0.6, 0.0, 0.8]),
             "included_angle": 37.0, "length": 2.0, "n_sections": 3} for k, z in ((1, 4.9), (2, 4.5))]
    table = pipeline._branches_table(rows, sections, np.zeros(3))
    assert table["base_diameter"].tolist() == [0.085, 0.05]


def test_an_array_of_points_is_measured_as_its_cloud_and_left_unchanged(scan):
    xyz = np.asarray(scan.points.xyz)[::4].copy()
    before = xyz.copy()
    a = vdt.measure_plot(xyz, progress=False, method="limit", noise="denoise")
    b = vdt.measure_plot(vdt.PointCloud(xyz), progress=False, method="limit", noise="denoise")
    assert len(a.trees) >= 3  # the fixture's four stems, a quarter of their points
    pd.testing.assert_frame_equal(a.trees, b.trees)
    assert np.array_equal(xyz, before)  # the pipeline shifts its own copy, not the caller's array
    with pytest.raises(ValueError, match=r"shape \(n, 3\).*\(10, 2\)"):
        vdt.measure_plot(np.zeros((10, 2)))


def test_a_cloud_of_a_few_points_is_named_too_few():
    pts = np.random.default_rng(2).uniform(0, 5, (12, 3))
    with pytest.raises(ValueError, match="12 points, too few"):
        vdt.measure_plot(pts)


def test_a_plot_in_feet_is_refused_then_measured_in_metres(scan, tmp_path, capsys):
    import laspy
    from laspy.vlrs.known import WktCoordinateSystemVlr

    ftus = 1200 / 3937
    xyz = np.asarray(scan.points.xyz)[::4]
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales, header.offsets = np.full(3, 1e-4), np.floor(xyz.min(axis=0) / ftus)
    header.vlrs.append(WktCoordinateSystemVlr(
        'PROJCS["NAD83 / California zone 3 (ftUS)",GEOGCS["NAD83",UNIT["degree",0.0174532925199433]],'
        'PROJECTION["Lambert_Conformal_Conic_2SP"],UNIT["US survey foot",0.3048006096012192]]'))
    header.global_encoding.wkt = True
    las = laspy.LasData(header)
    las.x, las.y, las.z = (xyz / ftus).T
    las.write(tmp_path / "feet.las")
    with pytest.raises(ValueError, match="US survey foot.*units='crs'"):
        vdt.measure_plot(tmp_path / "feet.las", progress=False)
    assert main(["measure", str(tmp_path / "feet.las"), "-o", str(tmp_path / "refused"), "-q"]) == 2
    assert "--units crs" in capsys.readouterr().err
    assert main(["measure", str(tmp_path / "feet.las"), "-o", str(tmp_path / "out"), "-q", "--method", "limit",
                 "--units", "crs", "--no-points"]) == 0
    got = pd.read_csv(tmp_path / "out" / "trees.csv")
    assert json.loads((tmp_path / "out" / "run.json").read_text())["params"]["units"]["horizontal"] == "US survey foot"
    metres = vdt.measure_plot(xyz, progress=False, method="limit")
    assert len(got) == len(metres.trees) >= 3
    # the same trees, in metres (the file holds them to 0.03 mm)
    np.testing.assert_allclose(got[["x", "y"]], metres.trees[["x", "y"]], atol=0.01)
    np.testing.assert_allclose(got["dbh"], metres.trees["dbh"], atol=0.003)
    with pytest.raises(ValueError, match="units='crs' is for a file path"):
        vdt.measure_plot(xyz, units="crs")
