"""The crowns stage (:mod:`vdt.crowns`): stem tops followed on through the
crown and the noise filter's outliers, on shapes with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from _shapes import tube
from vdt import crowns


def test_a_stems_top_is_followed_through_a_gap_into_the_leaves_round_it() -> None:
    """What a second segmentation is seeded with at a tree's top: its stem
    measured to 5 m, seen again above a half-metre gap in the scan up to
    its end at 7 m, and leaves within 10 cm round it to 7.3 m; a taller
    neighbour's crown 0.7 m to the side is none of it."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(5)
    stem = tube([0.0, 0.0, 0.0], [0, 0, 1], 0.06, 7.0, 40000, rng)
    stem = stem[(stem[:, 2] < 5.5) | (stem[:, 2] > 6.0)]
    leaves = np.c_[rng.normal(0.0, 0.04, 300), rng.normal(0.0, 0.04, 300), rng.uniform(7.0, 7.3, 300)]
    neighbour = np.c_[rng.normal(0.7, 0.1, 3000), rng.normal(0.0, 0.1, 3000), rng.uniform(6.0, 8.0, 3000)]
    pts = np.vstack([stem, leaves, neighbour])
    nodes = [(z, np.array([0.0, 0.0, z]), 0.06) for z in (4.0, 4.5, 5.0)]
    rows = crowns.stem_top(cKDTree(pts), nodes, 0.5, 0.05, 0.2)
    got = pts[rows]
    assert not np.isin(rows, np.arange(len(stem) + len(leaves), len(pts))).any()
    assert got[:, 2].max() == pytest.approx(7.3, abs=0.02)
    assert np.isin(np.arange(len(stem), len(stem) + len(leaves)), rows).mean() > 0.9  # the leaves round the top
    # the stem's slabs above the gap, every half metre to its end
    above = np.unique(np.round(pts[rows[rows < len(stem)], 2] * 2) / 2)
    assert {6.5, 7.0} <= set(above[above > 6.0].tolist())
    # with fewer than three sections there is no line to follow
    assert len(crowns.stem_top(cKDTree(pts), nodes[:2], 0.5, 0.05, 0.2)) == 0


def test_a_stems_top_is_followed_through_the_noise_filters_outliers() -> None:
    """An upper stem seen in glimpses, most of whose points the noise
    filter set aside: its top's seeds are the kept points along it up to
    its end, found only with the outliers' help, and never an outlier."""
    rng = np.random.default_rng(6)
    stem = tube([0.0, 0.0, 0.0], [0, 0, 1], 0.06, 9.0, 60000, rng)
    low, high = stem[stem[:, 2] < 5.0], stem[stem[:, 2] >= 5.0]
    # above 5 m the filter kept two glimpses, a quarter of a metre each
    glimpse = ((high[:, 2] >= 7.0) & (high[:, 2] < 7.25)) | ((high[:, 2] >= 8.5) & (high[:, 2] < 8.75))
    kept_high, outliers = high[glimpse], high[~glimpse]
    ground = np.c_[rng.uniform(-3, 3, (2000, 2)), np.zeros(2000)]
    xyz = np.vstack([ground, low, kept_high])
    free = np.arange(len(ground), len(xyz))
    nodes = {1: [(z, np.array([0.0, 0.0, z]), 0.06) for z in (3.5, 4.0, 4.5)]}
    alone = crowns.top_seeds(nodes, crowns.top_points(xyz, free, None), len(xyz), 0.5, 0.05, 0.2)[1]
    helped = crowns.top_seeds(nodes, crowns.top_points(xyz, free, outliers), len(xyz), 0.5, 0.05, 0.2)[1]
    assert helped.max() < len(xyz) and np.isin(helped, free).all()  # rows of the kept points only
    assert xyz[alone, 2].max() < 5.5  # two metres without a kept point: the track stops
    assert xyz[helped, 2].max() > 8.5  # both glimpses, the last 0.25 m below the end at 9 m
    assert xyz[helped[xyz[helped, 2] > 5.0], 2].min() >= 7.0


def test_crowns_docstring_examples_run() -> None:
    import doctest

    failed, tried = doctest.testmod(crowns, raise_on_error=False, verbose=False)
    assert tried >= 1 and failed == 0
