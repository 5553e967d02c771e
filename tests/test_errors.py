"""Bad input raises a clear exception naming the problem and the fix."""

from pathlib import Path

import numpy as np
import pytest

import vdt
from vdt import _core, branches, ground, slicing, woodleaf
from vdt.synthetic import circle, plot

XY = circle(0.15).sample(1000)


@pytest.mark.parametrize(
    "xy, match",
    [
        (np.empty((0, 2)), "empty"),
        (XY[:2], "at least 3 points"),
        (np.vstack([XY, [[np.nan, 0.0]]]), "not finite"),
        (np.vstack([XY, [[np.inf, 0.0]]]), "not finite"),
        (XY * 1000.0, "metres"),
        (np.ones((5, 2)), "one spot"),
    ],
)
def test_bad_points(xy, match):
    with pytest.raises(ValueError, match=match):
        vdt.measure_slice(xy)


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"detector_radius": 0.0}, "detector_radius must be a positive"),
        ({"detector_radius": -0.01}, "detector_radius must be a positive"),
        ({"point_radius": 0.0}, "point_radius must be a positive"),
        ({"cell": 0.0}, "cell must be a positive"),
        ({"cell": float("nan")}, "cell must be a positive"),
        ({"cell": 0.01}, "at most half the detector radius"),
        ({"tol": 0.0}, "tol"),
        ({"method": "bounce"}, "walk"),
        ({"margin": 0.001}, "margin"),
        ({"closed_min_fraction": 2.0}, "closed_min_fraction"),
    ],
)
def test_bad_parameters(kw, match):
    with pytest.raises(ValueError, match=match):
        vdt.measure_slice(XY, **kw)


def test_raster_over_the_cap_says_what_to_do():
    with pytest.raises(ValueError, match=r"over the cap of 1000 cells.*larger `cell`"):
        vdt.measure_slice(XY, max_cells=1000)
    # A 12 m wide slice at 0.1 mm cells would need 14 G cells.
    with pytest.raises(ValueError, match="cap"):
        vdt.measure_slice(circle(6.0).sample(5000), detector_radius=0.001, cell=0.0001)


def test_wrong_shape_and_dtype_in_the_python_api():
    with pytest.raises(ValueError, match=r"shape \(n, 2\)"):
        vdt.measure_slice(np.zeros(10))
    with pytest.raises(TypeError, match="real numbers"):
        vdt.measure_slice(np.array([["a", "b"]] * 5))
    with pytest.raises(TypeError, match="sequence"):
        vdt.measure_slices(XY)
    with pytest.raises(ValueError, match="threads"):
        vdt.measure_slices([XY], threads=0)


def test_lossless_conversions_are_accepted():
    ref = vdt.measure_slice(XY, method="limit")
    f32 = vdt.measure_slice(XY.astype(np.float32).astype(np.float64), method="limit")
    as_list = vdt.measure_slice(XY.tolist(), method="limit")
    strided = vdt.measure_slice(np.asfortranarray(XY), method="limit")
    assert as_list.area == ref.area and strided.area == ref.area
    assert f32.area == pytest.approx(ref.area, rel=1e-5)


def test_core_rejects_wrong_dtype_and_non_contiguous_arrays():
    offsets = np.array([0, len(XY)], dtype=np.int64)
    with pytest.raises(TypeError, match="float64"):
        _core.measure_slices(XY.astype(np.float32), offsets)
    with pytest.raises(TypeError, match="C-contiguous"):
        _core.measure_slices(np.asfortranarray(XY), offsets)
    with pytest.raises(TypeError, match="int64"):
        _core.measure_slices(XY, offsets.astype(np.int32))
    with pytest.raises(ValueError, match="offsets must start at 0"):
        _core.measure_slices(XY, np.array([0, 5], dtype=np.int64))
    with pytest.raises(ValueError, match="shape"):
        _core.measure_slices(np.zeros((10, 3)), np.array([0, 10], dtype=np.int64))


@pytest.mark.parametrize("call", [
    lambda v: vdt.measure_plot(np.zeros((10, 3)), step=v),
    lambda v: vdt.fit_circle(XY, method="ransac", threshold=v),
    lambda v: ground.classify_ground(np.zeros((10, 3)), cell=v),
    lambda v: slicing.components(XY, eps=v),
    lambda v: branches.extent_along(np.zeros((3, 3)), [0, 0, 0], [1, 0, 0], radius=v),
])
@pytest.mark.parametrize("bad", [0.0, -0.1, float("nan"), "0.1", True])
def test_every_stage_names_a_bad_length_in_the_same_words(call, bad):
    with pytest.raises(ValueError, match=r"^\w+ must be a positive length in metres( or None)?, got "):
        call(bad)


@pytest.mark.parametrize("call", [
    lambda v: vdt.measure_plot(np.zeros((10, 3)), seed=v),
    lambda v: vdt.measure_slice(XY, seed=v),
    lambda v: vdt.fit_circle(XY, method="ransac", seed=v),
    lambda v: vdt.segmentation.detect_stems(np.zeros((10, 3)), np.zeros(10), seed=v),
    lambda v: branches.branch_seeds(np.zeros((10, 3)), np.zeros((2, 3)), np.ones(2), z_min=0.0, seed=v),
    lambda v: branches.twig_lines(np.zeros((10, 3)), np.eye(3)[:2], np.ones(2), seed=(v, 1)),
    lambda v: plot("rubber-5y", seed=0, n_trees=1, leaf_density=0.0).scan(seed=v, resolution=0.05),
])
@pytest.mark.parametrize("bad", [-1, 1.5, 2**64, "7", True])
def test_every_entry_point_names_a_bad_seed_in_the_same_words(call, bad):
    # before any work: a bad seed had been taken for a failed fit of every
    # stem candidate (no trees, the reason only in the rejected table), and
    # one past 64 bits reached the core as an OverflowError
    with pytest.raises(ValueError, match=r"^seed must be a whole number from 0 to 2\*\*63 - 1 .*, got "):
        call(bad)


@pytest.mark.parametrize("kw, match", [
    ({"branch_step": 0.0}, "branch_step must be a positive length in metres or None"),
    ({"branch_step": float("nan")}, "branch_step must be a positive length"),
    ({"min_tree_height": float("nan")}, "min_tree_height must be a height in metres >= 0"),
    ({"min_tree_height": -1.0}, "min_tree_height must be a height in metres >= 0"),
])
def test_measure_plot_names_a_bad_branch_step_or_tree_height(kw, match):
    with pytest.raises(ValueError, match=match):
        vdt.measure_plot(np.zeros((10, 3)), **kw)


@pytest.mark.parametrize("kw", [{"thickness": 5.0}, {"dbh_height": 130.0}, {"step": 50.0}, {"max_thickness": 20.0},
                                {"voxel": 8.0}, {"wood_radius": 10.0}, {"branch_step": 25.0}])
def test_measure_plot_says_a_length_in_centimetres_is_not_metres(kw):
    # each is a positive number, and had been measured with: slices 5 m
    # thick, or a DBH looked for 130 m up (every tree without one)
    (name, v), = kw.items()
    with pytest.raises(ValueError, match=rf"^{name} = {v:g} m is more than it can be .* lengths are in metres "
                                         rf"\({v:g} cm is {v / 100:g}\)"):
        vdt.measure_plot(np.zeros((10, 3)), **kw)


@pytest.mark.parametrize("call, name", [
    (lambda v: vdt.measure_plot(np.zeros((10, 3)), jobs=v), "jobs"),
    (lambda v: vdt.measure_slices([XY], threads=v), "threads"),
    (lambda v: woodleaf.separate_wood(np.zeros((10, 3)), threads=v), "threads"),
])
@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_every_parallel_entry_point_names_a_bad_thread_count_in_the_same_words(call, name, bad):
    # True and 1.5 had been taken as 1 thread by some and refused by others
    with pytest.raises(ValueError, match=rf"^{name} must be a whole number of threads >= 1, or None \(all cores\), got "):
        call(bad)


def test_the_stubs_cover_every_function_of_the_core():
    stubs = (Path(vdt.__file__).parent / "_core.pyi").read_text()
    public = [n for n in dir(_core) if not n.startswith("_") and callable(getattr(_core, n))]
    assert public and [n for n in public if f"def {n}(" not in stubs] == []


def test_pointcloud_docstring_examples_run() -> None:
    import doctest

    from vdt import pointcloud

    failed, tried = doctest.testmod(pointcloud, raise_on_error=False, verbose=False)
    assert tried >= 1 and failed == 0
