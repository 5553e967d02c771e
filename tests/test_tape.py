"""The tape against shapes whose answer is known exactly."""

import math

import numpy as np
import pytest

import vdt
from vdt.synthetic import circle, ellipse, lobed

SHAPES = {
    "circle": circle(0.15),
    "ellipse": ellipse(0.19, 0.12, angle=0.4),
    # amplitude (1 + k^2) = 0.15 * 26 > 1: a non-convex outline with five bays
    "lobed": lobed(0.15, amplitude=0.15, lobes=5),
}


@pytest.fixture(scope="module")
def measured():
    """Every shape sampled densely (2000 points), measured by walk and limit."""
    out = {}
    for name, shape in SHAPES.items():
        xy = shape.sample(2000, seed=1)
        out[name] = {m: vdt.measure_slice(xy, method=m) for m in ("walk", "limit")}
    return out


def test_lobed_outline_is_not_convex():
    shape = SHAPES["lobed"]
    assert shape.perimeter > shape.hull_perimeter * 1.001


@pytest.mark.parametrize("name", SHAPES)
@pytest.mark.parametrize("method", ["walk", "limit"])
def test_area_and_girth_match_the_analytic_shape(measured, name, method):
    shape, m = SHAPES[name], measured[name][method]
    assert m.closed
    assert m.area == pytest.approx(shape.area, rel=0.005)
    assert abs(m.girth_diameter - shape.tape_diameter) < 0.001
    # A tape's girth bridges the bays; the area-equivalent diameter cannot exceed it.
    assert m.area_diameter <= m.girth_diameter + 1e-9
    assert m.perimeter >= m.hull_perimeter - 1e-9


@pytest.mark.parametrize("name", SHAPES)
def test_walk_converges_to_the_exact_limit(measured, name):
    walk, limit = measured[name]["walk"], measured[name]["limit"]
    assert walk.diagnostics.converged
    assert walk.area == pytest.approx(limit.area, rel=0.002)


def test_circle_centre_and_contour_are_in_input_coordinates():
    offset = np.array([512_345.25, 4_123_456.75])
    xy = circle(0.15).sample(2000) + offset
    m = vdt.measure_slice(xy, method="limit")
    assert np.allclose(m.centre, offset, atol=1e-4)
    radii = np.hypot(*(m.contour - offset).T)
    assert np.all(np.abs(radii - 0.15) < 0.001)
    ox, oy = m.origin
    assert ox < offset[0] - 0.15 and oy < offset[1] - 0.15


def test_georeferenced_coordinates_give_the_same_answer():
    xy = lobed(0.12, 0.1, 4).sample(1500)
    here = vdt.measure_slice(xy, method="limit")
    far = vdt.measure_slice(xy + [700_000.0, 5_500_000.0], method="limit")
    assert far.area == pytest.approx(here.area, rel=1e-6)
    assert far.girth_diameter == pytest.approx(here.girth_diameter, rel=1e-6)


def _circle_with_gap(gap_chord: float, n: int = 2000, r: float = 0.15):
    """A dense circle with one empty sector whose chord is ``gap_chord`` metres."""
    half = math.asin(gap_chord / (2 * r))
    return circle(r).sample(n, gaps=[(-half, half)])


@pytest.mark.parametrize("method", ["walk", "limit"])
def test_a_gap_narrower_than_the_detector_is_not_entered(method):
    # detector diameter 2 (R + r) = 11 mm, gap 6 mm
    m = vdt.measure_slice(_circle_with_gap(0.006), detector_radius=0.005, method=method)
    assert m.closed
    assert m.area == pytest.approx(math.pi * 0.15**2, rel=0.01)


@pytest.mark.parametrize("method", ["walk", "limit"])
def test_a_gap_wider_than_the_detector_gives_an_open_slice(method):
    m = vdt.measure_slice(_circle_with_gap(0.04), detector_radius=0.005, method=method)
    assert not m.closed
    assert math.isnan(m.girth_diameter) and math.isnan(m.area)
    assert m.contour.shape == (0, 2)


def test_same_seed_same_result_and_seeds_differ():
    xy = ellipse(0.1, 0.07).sample(800)
    a = vdt.measure_slice(xy, seed=7)
    b = vdt.measure_slice(xy, seed=7)
    c = vdt.measure_slice(xy, seed=8)
    assert a.area == b.area and a.diagnostics == b.diagnostics
    assert np.array_equal(a.footprint_distance, b.footprint_distance)
    assert c.diagnostics.bounces != a.diagnostics.bounces or c.area != a.area


def test_thread_count_does_not_change_results():
    slices = [s.sample(600, seed=k) for k, s in enumerate([circle(0.05), ellipse(0.12, 0.08), lobed(0.1), circle(0.2)])]
    one = vdt.measure_slices(slices, threads=1, keep_footprint=True)
    two = vdt.measure_slices(slices, threads=2, keep_footprint=True)
    for a, b in zip(one, two):
        assert a.area == b.area and a.girth_diameter == b.girth_diameter
        assert a.diagnostics == b.diagnostics
        assert np.array_equal(a.footprint_distance, b.footprint_distance)


def test_batch_keeps_input_order_and_matches_single_calls():
    shapes = [circle(0.04), circle(0.25), ellipse(0.1, 0.05), circle(0.12)]
    slices = [s.sample(500) for s in shapes]
    batch = vdt.measure_slices(slices, method="limit")
    for s, xy, m in zip(shapes, slices, batch):
        assert abs(m.girth_diameter - s.tape_diameter) < 0.001
        single = vdt.measure_slice(xy, method="limit")
        assert single.area == m.area
    assert batch[0].footprint_distance is None  # batches drop rasters by default


def test_batch_records_bad_slices_and_goes_on():
    good = circle(0.1).sample(500)
    out = vdt.measure_slices([good, np.empty((0, 2)), good[:2], good], method="limit", on_error="record")
    assert [m.closed for m in out] == [True, False, False, True]
    assert "empty" in out[1].error and "3 points" in out[2].error
    with pytest.raises(ValueError, match="slice 1"):
        vdt.measure_slices([good, np.empty((0, 2))], method="limit")


def test_plot_draws_points_footprint_and_contour():
    m = vdt.measure_slice(circle(0.1).sample(600), method="limit")
    ax = m.plot()
    assert len(ax.images) == 1
    assert len(ax.lines) >= 2


@pytest.mark.skipif(not hasattr(__import__("os"), "fork"), reason="needs os.fork")
def test_parallel_batches_work_in_a_forked_child():
    import os

    slices = [circle(0.1).sample(400, seed=k) for k in range(4)]
    parent = vdt.measure_slices(slices, method="limit", threads=2)
    pid = os.fork()
    if pid == 0:  # child: a fresh pool per call, nothing inherited to deadlock on
        try:
            child = vdt.measure_slices(slices, method="limit", threads=2)
            os._exit(0 if [c.area for c in child] == [p.area for p in parent] else 1)
        except BaseException:
            os._exit(2)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0


@pytest.mark.parametrize("fill", [True, "paper"])
def test_gap_filling_closes_an_occluded_noisy_slice(fill):
    shape = ellipse(0.16, 0.11, angle=0.3)
    xy = shape.sample(1500, noise=0.004, gaps=[(2.0, 3.2)], seed=4)  # a 69-degree sector missing
    assert not vdt.measure_slice(xy, method="limit").closed
    m = vdt.measure_slice(xy, method="limit", fill_gaps=fill)
    assert m.closed
    assert abs(m.girth_diameter - shape.tape_diameter) < 0.004
    assert m.area == pytest.approx(shape.area, rel=0.03)
    assert m.gap_fill.n_synthetic > 0 and m.gap_fill.completeness.grade == "medium"
    assert np.array_equal(m.points, xy)  # the recorded points are kept as they were
    with pytest.raises(ValueError, match="fill_gaps"):
        vdt.measure_slice(xy, fill_gaps="spline")
