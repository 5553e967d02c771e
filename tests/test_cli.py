"""The command line: `vdt demo` and `vdt simulate` write what they promise."""

import pandas as pd

from vdt.cli import main
from vdt.pointcloud import PointCloud


def test_demo_prints_truth_beside_measurement_and_writes_figures(tmp_path, capsys):
    assert main(["tape-demo", "-o", str(tmp_path), "--method", "limit"]) == 0
    out = capsys.readouterr().out
    assert "true tape D" in out and "circle r=0.15" in out
    assert (tmp_path / "demo-footprints.png").stat().st_size > 10_000
    assert (tmp_path / "demo-walk.png").stat().st_size > 10_000


def test_simulate_writes_a_laz_and_its_truth(tmp_path, capsys):
    path = tmp_path / "plot.laz"
    assert main(["simulate", "--preset", "rubber-5y", "-o", str(path), "--resolution", "8"]) == 0
    trees = pd.read_csv(tmp_path / "plot_trees.csv")
    sections = pd.read_csv(tmp_path / "plot_sections.csv")
    assert len(trees) == 10 and {"tree_id", "x", "y", "dbh", "height"} <= set(trees.columns)
    assert set(sections.kind) == {"dbh", "stem", "branch_base"}
    pc = PointCloud.read_las(path)
    assert len(pc) > 10_000
    assert set(pc["tree_id"]) == set(range(10)) | {-1}
    assert "10 trees" in capsys.readouterr().out


def test_demo_measures_a_simulated_plot_and_compares_with_truth(tmp_path, capsys):
    # a sparse scan (6 mrad) keeps the test quick; the default is 3 mrad
    code = main(["demo", "-o", str(tmp_path), "--preset", "rubber-5y", "--resolution", "6", "-q", "--no-points"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "10 of 10 trees found, 0 false" in out
    trees = pd.read_csv(tmp_path / "trees.csv")
    assert len(trees) == 10 and trees["dbh"].between(0.05, 0.3).all()
    # branches are traced: Table 2's branch rows, beside the truth's
    assert "n_branches" in out and "included_angle_mean" in out
    # (this sparse scan shows few of them: the default 3 mrad finds most)
    assert (trees["n_branches"] > 0).sum() >= 5
    assert trees["included_angle_mean"].dropna().between(25, 55).all()  # the truth's: 38 to 43 degrees
    assert (tmp_path / "demo-plot.png").stat().st_size > 20_000
    assert (tmp_path / "run.json").exists() and (tmp_path / "sections.csv").exists()


def test_python_dash_m_vdt_runs_the_command_line():
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "vdt", "--version"], capture_output=True, text=True, check=True)
    assert out.stdout.strip().startswith("vdt ")
