"""Tree and crown metrics (vdt.metrics): analytic shapes with known answers,
the simulator's truth, and bad input."""

import doctest
import math

import numpy as np
import pandas as pd
import pytest

import vdt
import vdt.metrics
from vdt.metrics import branch_metrics, crown_metrics, plot_summary, stem_tilt
from vdt.synthetic import plot

CROWN_CLASSES = (64, 65, 5)  # stem, branch, leaf


def test_exported_and_examples_run():
    assert vdt.crown_metrics is crown_metrics and vdt.plot_summary is plot_summary
    assert vdt.stem_tilt is stem_tilt and vdt.branch_metrics is branch_metrics
    failed, tried = doctest.testmod(vdt.metrics, raise_on_error=False, verbose=False)
    assert tried > 10 and failed == 0


# -- analytic crowns -------------------------------------------------------


def _box(rng, lo, hi, n):
    """Points uniform in the box [lo, hi] with its 8 corners."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    corners = np.array(np.meshgrid(*zip(lo, hi))).reshape(3, -1).T
    return np.vstack([corners, rng.uniform(lo, hi, (n, 3))])


def _ellipsoid_surface(rng, centre, axes, n):
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.asarray(centre) + d * np.asarray(axes)


def test_box_crown_widths_volume_height():
    rng = np.random.default_rng(1)
    # a 3 m (x) by 2 m (y) by 2.5 m crown from 4 to 6.5 m, far from the origin
    crown = _box(rng, [500.0, 300.0, 4.0], [503.0, 302.0, 6.5], 5000)
    # a thin stem below the crown base, and a wide low shrub that must not count
    stem = np.c_[np.full(200, 501.5), np.full(200, 301.0), np.linspace(0.0, 3.9, 200)]
    shrub = _box(rng, [495.0, 295.0, 0.0], [510.0, 310.0, 1.0], 500)
    xyz = np.vstack([crown, stem, shrub])
    m = crown_metrics(xyz, xyz[:, 2], crown_base=4.0)
    assert m["height"] == pytest.approx(6.5, abs=1e-12)
    assert m["crown_width_ew"] == pytest.approx(3.0, abs=1e-9)
    assert m["crown_width_ns"] == pytest.approx(2.0, abs=1e-9)
    assert m["crown_volume"] == pytest.approx(3.0 * 2.0 * 2.5, rel=1e-9)
    assert m["n_crown_points"] == len(crown)
    assert "crown_volume_alpha" not in m
    # trimming 1 % at each end takes 2 % off a uniform crown's widths
    t = crown_metrics(xyz, xyz[:, 2], crown_base=4.0, trim=1.0)
    assert t["crown_width_ew"] == pytest.approx(0.98 * 3.0, abs=0.03)
    assert t["crown_width_ns"] == pytest.approx(0.98 * 2.0, abs=0.02)


def test_ellipsoid_crown():
    rng = np.random.default_rng(2)
    a, b, c = 1.8, 1.2, 2.0  # semi-axes x, y, z (m)
    xyz = _ellipsoid_surface(rng, [10.0, -5.0, 6.0], [a, b, c], 20000)
    height = xyz[:, 2] + 0.3  # terrain 0.3 m below z = 0
    m = crown_metrics(xyz, height, crown_base=0.0)
    assert m["crown_width_ew"] == pytest.approx(2 * a, rel=0.01)
    assert m["crown_width_ns"] == pytest.approx(2 * b, rel=0.01)
    assert m["height"] == pytest.approx(6.0 + c + 0.3, abs=0.01)
    assert m["crown_volume"] == pytest.approx(4 / 3 * math.pi * a * b * c, rel=0.01)
    assert m["crown_volume"] <= 4 / 3 * math.pi * a * b * c  # a hull of surface points is inside
    # the crown base cuts the ellipsoid at its equator: half the volume, same widths
    half = crown_metrics(xyz, height, crown_base=6.3)
    assert half["crown_volume"] == pytest.approx(2 / 3 * math.pi * a * b * c, rel=0.01)
    assert half["crown_width_ew"] == pytest.approx(2 * a, rel=0.01)


def test_few_or_flat_crown_points():
    rng = np.random.default_rng(3)
    xyz = rng.uniform(0, 1, (50, 3))
    h = xyz[:, 2].copy()
    h[:3] += 10.0  # three points above the crown base: not a crown
    m = crown_metrics(xyz, h, crown_base=5.0, alpha=1.0)
    assert m["height"] == pytest.approx(h.max())
    assert m["n_crown_points"] == 3
    for k in ("crown_width_ns", "crown_width_ew", "crown_volume", "crown_volume_alpha"):
        assert math.isnan(m[k]), k
    # no point above the crown base at all
    assert math.isnan(crown_metrics(xyz, xyz[:, 2], crown_base=2.0)["crown_volume"])
    # a flat crown (all points in one plane) has widths and no volume
    flat = np.c_[rng.uniform(0, 2, 100), rng.uniform(0, 1, 100), np.full(100, 5.0)]
    f = crown_metrics(flat, flat[:, 2], crown_base=4.0, alpha=1.0)
    assert f["crown_width_ew"] > 1.9 and f["crown_width_ns"] > 0.9
    assert f["crown_volume"] == 0.0 and f["crown_volume_alpha"] == 0.0


def test_alpha_volume_cube_equals_hull_for_large_alpha():
    rng = np.random.default_rng(4)
    # a solid cube of points 0.2 m apart (a little jitter: no four exactly cospherical)
    g = np.linspace(0.0, 2.0, 11)
    cube = np.array(np.meshgrid(g, g, g + 2.0)).reshape(3, -1).T + rng.normal(0, 1e-3, (11**3, 3))
    for alpha in (0.5, 10.0):  # above the spacing: the whole cube
        m = crown_metrics(cube, cube[:, 2], crown_base=1.9, alpha=alpha)
        assert m["crown_volume"] == pytest.approx(8.0, rel=0.01)
        assert m["crown_volume_alpha"] == pytest.approx(m["crown_volume"], rel=0.01)
    # the alpha shape only loses volume as alpha shrinks; below the spacing it falls apart
    vols = [crown_metrics(cube, cube[:, 2], crown_base=1.9, alpha=a)["crown_volume_alpha"]
            for a in (0.05, 0.1, 0.15, 0.2, 10.0, 1e6)]
    assert np.all(np.diff(vols) >= 0)
    assert vols[0] < 0.01 and vols[-1] == pytest.approx(crown_metrics(cube, cube[:, 2], 1.9)["crown_volume"], rel=1e-9)
    # random points inside a cube with only its corners on the faces: the
    # tetrahedra against the empty faces are slivers of huge circumradius, so
    # only a very large alpha gives the whole hull
    lo, hi = np.array([0.0, 0.0, 2.0]), np.array([2.0, 2.0, 4.0])
    box = _box(rng, lo, hi, 4000)
    assert crown_metrics(box, box[:, 2], 2.0, alpha=1e6)["crown_volume_alpha"] == pytest.approx(8.0, rel=1e-9)
    assert 0.9 * 8.0 < crown_metrics(box, box[:, 2], 2.0, alpha=1.0)["crown_volume_alpha"] < 8.0


def test_alpha_volume_two_blobs_well_below_hull():
    rng = np.random.default_rng(5)

    def ball(centre, r, n):
        d = rng.normal(size=(n, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return np.asarray(centre) + d * r * rng.uniform(0, 1, (n, 1)) ** (1 / 3)

    r = 0.5
    xyz = np.vstack([ball([0.0, 0.0, 5.0], r, 4000), ball([3.0, 0.0, 5.0], r, 4000)])
    m = crown_metrics(xyz, xyz[:, 2], crown_base=0.0, alpha=0.3)
    balls = 2 * 4 / 3 * math.pi * r**3  # 1.047 m³
    # the hull bridges the 2 m gap (two half balls and a 3 m cylinder of radius 0.5: 2.9 m³)
    assert m["crown_volume"] > 2.5
    assert m["crown_volume_alpha"] < 0.4 * m["crown_volume"]
    assert 0.8 * balls < m["crown_volume_alpha"] <= balls


# -- stems and branches ----------------------------------------------------


@pytest.mark.parametrize("tilt, azimuth", [(10.0, 30.0), (0.5, 200.0), (25.0, 359.0), (3.0, 0.0), (80.0, 90.0)])
def test_stem_tilt_known_chord(tilt, azimuth):
    base = np.array([123.4, -56.7, 8.9])
    t, a = math.radians(tilt), math.radians(azimuth)
    point = base + 1.3 * np.array([math.sin(t) * math.cos(a), math.sin(t) * math.sin(a), math.cos(t)])
    got_t, got_a = stem_tilt(base, point)
    assert got_t == pytest.approx(tilt, abs=1e-9)
    assert got_a == pytest.approx(azimuth, abs=1e-9)
    assert 0.0 <= got_a < 360.0


def test_stem_tilt_vertical_and_wrap():
    assert stem_tilt([0, 0, 0], [0, 0, 1.3]) == (0.0, 0.0)
    _, a = stem_tilt([0.0, 0.0, 0.0], [1.0, -1e-17, 1.0])  # atan2 a hair below 0
    assert 0.0 <= a < 360.0


def test_stem_tilt_and_branches_match_simulator_truth():
    scene = plot("rubber-10y", seed=1, n_trees=4)
    for tree, row in zip(scene.trees, scene.truth_trees().itertuples()):
        st = tree.stem
        t, a = stem_tilt([st.x, st.y, st.z], st.point_at(1.3)[0])
        assert t == row.tilt and a == row.tilt_azimuth  # the same formula: exact
        first = [tb for tb in tree.tubes if tb.order == 1]
        b = branch_metrics([tb.spec.length for tb in first], [tb.included_angle_deg for tb in first])
        assert b["n_branches"] == row.n_branches
        assert b["branch_length_mean"] == pytest.approx(row.branch_length_mean, rel=1e-12)
        assert b["included_angle_mean"] == pytest.approx(row.included_angle_mean, rel=1e-12)


def test_branch_metrics():
    b = branch_metrics(np.array([1.5, 2.5]), [30.0, 60.0])
    assert b == {"n_branches": 2, "branch_length_mean": 2.0, "included_angle_mean": 45.0}
    none = branch_metrics([], [])
    assert none["n_branches"] == 0
    assert math.isnan(none["branch_length_mean"]) and math.isnan(none["included_angle_mean"])


# -- plot summary ----------------------------------------------------------


def test_plot_summary_against_numpy():
    rng = np.random.default_rng(6)
    df = pd.DataFrame({
        "tree_id": np.arange(12),
        "height": rng.normal(8.0, 1.0, 12),
        "dbh": rng.normal(0.15, 0.02, 12),
        "crown_volume": rng.gamma(4.0, 3.0, 12),
        "tilt": rng.uniform(0, 5, 12),
        "status": ["ok"] * 12,
    })
    df.loc[[2, 7], "dbh"] = np.nan
    s = plot_summary(df)
    # the default columns present, in Table 2's order; tree_id and status left out
    assert list(s.index) == ["height", "dbh", "crown_volume", "tilt"]
    for c in s.index:
        v = df[c].to_numpy()
        v = v[~np.isnan(v)]
        assert s.loc[c, "mean"] == pytest.approx(np.mean(v), rel=1e-12)
        assert s.loc[c, "sd"] == pytest.approx(np.std(v, ddof=1), rel=1e-12)
        assert s.loc[c, "n"] == len(v)
        assert s.loc[c, "text"] == f"{np.mean(v):.2f} ± {np.std(v, ddof=1):.2f}"
    assert s.loc["dbh", "n"] == 10
    one = plot_summary(df, ["tilt", "height"], digits=3)
    assert list(one.index) == ["tilt", "height"]
    assert one.loc["height", "text"] == f"{df.height.mean():.3f} ± {df.height.std():.3f}"
    per = plot_summary(df, ["height", "dbh"], digits={"dbh": 3})
    assert per.loc["dbh", "text"].startswith(f"{df.dbh.mean():.3f} ± ")
    assert per.loc["height", "text"] == f"{df.height.mean():.2f} ± {df.height.std():.2f}"


def test_plot_summary_few_trees():
    s = plot_summary(pd.DataFrame({"height": [7.25], "dbh": [np.nan]}))
    assert s.loc["height", "text"] == "7.25" and math.isnan(s.loc["height", "sd"])
    assert s.loc["dbh", "n"] == 0 and s.loc["dbh", "text"] == "" and math.isnan(s.loc["dbh", "mean"])
    empty = plot_summary(pd.DataFrame({"height": pd.Series([], dtype=float)}))
    assert empty.loc["height", "n"] == 0


# -- the simulator's truth -------------------------------------------------


@pytest.fixture(scope="module")
def scanned():
    scene = plot("rubber-5y", seed=3, n_trees=2)
    return scene.scan(resolution=4e-3, seed=3)


def _tree_points(scan, tree_id):
    p = scan.points
    m = (np.asarray(p["tree_id"]) == tree_id) & np.isin(np.asarray(p["classification"]), CROWN_CLASSES)
    return p.xyz[m]


def test_crowns_match_simulator_truth(scanned):
    truth = scanned.truth.trees
    rows = []
    for t in truth.itertuples():
        xyz = _tree_points(scanned, t.tree_id)
        assert len(xyz) > 10000
        m = crown_metrics(xyz, xyz[:, 2] - t.z, crown_base=t.crown_base_height)
        assert abs(m["height"] - t.height) < 0.2
        assert abs(m["crown_width_ns"] - t.crown_width_ns) < 0.3
        assert abs(m["crown_width_ew"] - t.crown_width_ew) < 0.3
        # the truth's hull is over all branch and leaf mesh vertices; the scan
        # sees less of the crown (occlusion), so its hull is a little smaller
        assert 0.95 < m["crown_volume"] / t.crown_volume < 1.01  # 0.991 and 0.993 measured
        # the full extent (trim=0) is the truth's definition; trimming narrows
        trimmed = crown_metrics(xyz, xyz[:, 2] - t.z, crown_base=t.crown_base_height, trim=0.5)
        assert abs(trimmed["crown_width_ns"] - t.crown_width_ns) > abs(m["crown_width_ns"] - t.crown_width_ns)
        rows.append({**m, "dbh": t.dbh, "tilt": t.tilt})
    s = plot_summary(pd.DataFrame(rows))
    assert s.loc["height", "mean"] == pytest.approx(truth.height.mean(), abs=0.2)
    assert s.loc["crown_volume", "n"] == len(truth)


# -- bad input -------------------------------------------------------------

GOOD = np.random.default_rng(7).uniform(0, 3, (20, 3))


@pytest.mark.parametrize(
    "xyz, height, crown_base, kw, match",
    [
        (np.empty((0, 3)), np.empty(0), 1.0, {}, "xyz is empty"),
        (GOOD[:, :2], GOOD[:, 2], 1.0, {}, r"\(n, 3\) array"),
        (GOOD.ravel(), GOOD[:, 2], 1.0, {}, r"\(n, 3\) array"),
        (np.vstack([GOOD, [[np.nan, 0, 0]]]), np.r_[GOOD[:, 2], 0], 1.0, {}, "xyz has 1 entry not finite"),
        (GOOD, GOOD[:5, 2], 1.0, {}, r"height must be an \(20,\) array"),
        (GOOD, np.r_[GOOD[:-1, 2], np.inf], 1.0, {}, "height has 1 entry not finite"),
        (GOOD, GOOD[:, 2], float("nan"), {}, "crown_base must be a finite number"),
        (GOOD, GOOD[:, 2], "low", {}, "crown_base must be a number"),
        (GOOD, GOOD[:, 2], 1.0, {"alpha": 0.0}, "alpha must be a positive"),
        (GOOD, GOOD[:, 2], 1.0, {"alpha": -1.0}, "alpha must be a positive"),
        (GOOD, GOOD[:, 2], 1.0, {"trim": 50.0}, r"trim must be a percentage in \[0, 50\)"),
        (GOOD, GOOD[:, 2], 1.0, {"base_z": float("nan")}, "base_z must be a finite number in metres"),
        ([["a", "b", "c"]], [1.0], 1.0, {}, "xyz must be numbers"),
    ],
)
def test_crown_metrics_bad_input(xyz, height, crown_base, kw, match):
    with pytest.raises(ValueError, match=match):
        crown_metrics(xyz, height, crown_base, **kw)


@pytest.mark.parametrize(
    "base, point, match",
    [
        ([0, 0], [0, 0, 1], r"base must be one point x, y, z \(shape \(3,\)\)"),
        ([0, 0, 0], np.zeros((2, 3)), r"point must be one point .* got shape \(2, 3\)"),
        ([0, 0, np.nan], [0, 0, 1], "base is not finite"),
        ([0, 0, 0], [0, 0, 0], "point equals base"),
        ([0, 0, 1.3], [0.1, 0, 0], "below base"),
        ([], [0, 0, 1], r"shape \(0,\)"),
    ],
)
def test_stem_tilt_bad_input(base, point, match):
    with pytest.raises(ValueError, match=match):
        stem_tilt(base, point)


@pytest.mark.parametrize(
    "lengths, angles, match",
    [
        ([1.0, 2.0], [40.0], "2 lengths and 1 angles"),
        ([[1.0, 2.0]], [[40.0, 50.0]], "lengths must be a 1-D array"),
        ([1.0, np.nan], [40.0, 50.0], "lengths has 1 entry not finite.*drop the branches"),
        ([1.0, 2.0], [40.0, np.inf], "angles has 1 entry not finite"),
        ([1.0, 0.0], [40.0, 50.0], "lengths must be positive"),
        ([1.0, 2.0], [0.7, 190.0], r"in \[0, 180\].*radians"),
    ],
)
def test_branch_metrics_bad_input(lengths, angles, match):
    with pytest.raises(ValueError, match=match):
        branch_metrics(lengths, angles)


def test_plot_summary_bad_input():
    with pytest.raises(TypeError, match="must be a pandas DataFrame"):
        plot_summary({"height": [1.0, 2.0]})
    with pytest.raises(ValueError, match="none of the default columns.*columns="):
        plot_summary(pd.DataFrame({"foo": [1.0]}))
    with pytest.raises(ValueError, match=r"no column \['dbh'\]"):
        plot_summary(pd.DataFrame({"height": [1.0]}), ["height", "dbh"])
    with pytest.raises(ValueError, match="'status' is not numeric"):
        plot_summary(pd.DataFrame({"status": ["ok"]}), ["status"])
    with pytest.raises(ValueError, match="infinite"):
        plot_summary(pd.DataFrame({"height": [1.0, np.inf]}))
    with pytest.raises(ValueError, match="digits must be a whole number"):
        plot_summary(pd.DataFrame({"height": [1.0, 2.0]}), digits=-1)
    with pytest.raises(ValueError, match="digits must be a whole number"):
        plot_summary(pd.DataFrame({"height": [1.0, 2.0]}), digits={"height": 1.5})
