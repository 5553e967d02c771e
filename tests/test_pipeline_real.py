"""The plot pipeline on real scans (skipped when ../shared/data is absent):
it runs end to end, finds plausible trees, and says why it could not
measure the rest."""

from pathlib import Path

import numpy as np
import pytest

import vdt

REAL = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "real"
pytestmark = pytest.mark.skipif(not REAL.exists(), reason="real clouds not present (../shared/data/real)")


def _check_reasons(res):
    for _, row in res.trees.iterrows():
        assert row["status"] in ("ok", "no_dbh", "failed")
        if row["status"] != "ok":
            assert row["reason"], f"tree {row['tree_id']} not measured without a reason"
        else:
            assert 0.03 < row["dbh"] < 2.0


@pytest.mark.parametrize("name, min_trees", [("treels/pine_plot.laz", 10), ("spanner/TLS_Clip.laz", 5)])
def test_real_plots_run_end_to_end(name, min_trees):
    res = vdt.measure_plot(REAL / name, progress=False)
    _check_reasons(res)
    ok = res.trees[res.trees.status == "ok"]
    assert len(ok) >= min_trees
    # the tape and a circle fit agree on most real stems (round pines):
    # a median disagreement of a few percent, not a different answer
    rel = np.abs(ok["dbh"] - ok["dbh_circle"]) / ok["dbh_circle"]
    assert float(np.median(rel)) < 0.05
    assert len(res.labels["tree_id"]) == len(vdt.read(REAL / name))


@pytest.mark.parametrize("name", ["treels/spruce.laz", "itsme/buttressed_tree_1_pc.txt",
                                  "itsme/buttressed_tree_2_pc.txt"])
def test_hard_trees_do_not_crash(name):
    res = vdt.measure_plot(REAL / name, progress=False)
    _check_reasons(res)
    assert len(res.trees) >= 1
