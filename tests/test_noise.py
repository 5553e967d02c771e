"""Noise estimation and compensation against shapes with known noise."""

import numpy as np
import pytest

import vdt
from vdt.noise import fit_surface, renoise
from vdt.synthetic import buttressed, circle, ellipse, lobed


@pytest.mark.parametrize("shape", [circle(0.12), lobed(0.13, 0.1, 5), buttressed(0.2)], ids=lambda s: s.name)
@pytest.mark.parametrize("sigma", [0.002, 0.008])
def test_noise_is_estimated_from_the_points(shape, sigma):
    fit = fit_surface(shape.sample(int(shape.perimeter / 0.002), noise=sigma, seed=2))
    # Sharp buttress edges read as a little extra noise.
    assert fit.sigma == pytest.approx(sigma, rel=0.12)


def test_denoised_points_lie_closer_to_the_true_surface():
    xy = circle(0.12).sample(400, noise=0.004, seed=1)
    fit = fit_surface(xy)
    before = np.abs(np.hypot(*xy.T) - 0.12).std()
    after = np.abs(np.hypot(*fit.points.T) - 0.12).std()
    assert after < before / 2.5
    assert np.allclose(np.linalg.norm(fit.normals, axis=1), 1.0)


def test_noise_free_points_are_left_as_they_are():
    xy = ellipse(0.15, 0.1).sample(1500)
    fit = fit_surface(xy)
    assert fit.sigma < 1e-5
    assert np.abs(renoise(fit) - xy).max() < 1e-4
    comp = vdt.measure_slice(xy, method="limit")
    raw = vdt.measure_slice(xy, method="limit", noise="off")
    assert comp.girth_diameter == pytest.approx(raw.girth_diameter, abs=2e-4)


@pytest.mark.parametrize("shape", [circle(0.12), ellipse(0.16, 0.11, 0.4), lobed(0.13, 0.1, 5)], ids=lambda s: s.name)
def test_compensation_removes_the_noise_bias_of_the_tape(shape):
    xy = shape.sample(int(shape.perimeter / 0.002), noise=0.004, seed=3)
    off = vdt.measure_slice(xy, method="limit", noise="off")
    on = vdt.measure_slice(xy, method="limit")
    # Raw: about +3 sigma in diameter. Compensated: within 3 mm of the tape truth.
    assert off.girth_diameter - shape.tape_diameter > 0.008
    assert abs(on.girth_diameter - shape.tape_diameter) < 0.003
    assert on.area == pytest.approx(shape.area, rel=0.02)
    assert on.noise_info.mode == "compensate" and on.noise_info.correction is not None
    assert on.noise_info.sigma == pytest.approx(0.004, rel=0.1)


def test_noise_mode_is_checked():
    with pytest.raises(ValueError, match="noise must be"):
        vdt.measure_slice(circle(0.1).sample(300), noise="median")


def test_a_stray_point_is_not_flung_off_by_its_fit():
    # The upper half of a branch and one stray point below it, as a twig would be.
    xy = circle(0.0575).sample(840, noise=0.0017, gaps=[(np.pi + 0.25, 2 * np.pi)], seed=0)
    xy = np.vstack([xy, [[0.0, -0.03]]])
    fit = fit_surface(xy)
    # Its own quadratic fit extrapolates metres away (1.78 m here); it goes onto the surface near it instead.
    assert np.linalg.norm(fit.points[-1] - xy[-1]) < 0.1
    assert np.abs(np.hypot(*fit.points.T) - 0.0575).max() < 0.01


def test_a_correction_larger_than_the_section_is_not_applied():
    # 15 points of a 2 cm branch in a simulated 10-year plot, with about 1 cm
    # of noise: the relief estimate (raw less re-noised) took away more area
    # than the denoised section had, and a negative area ended the whole run
    xy = np.array([[0.01903, -0.01822], [0.02296, -0.02318], [0.02132, -0.02045], [0.0116, 0.0436],
                   [0.00865, 0.00582], [0.01368, -0.01031], [-0.02938, -0.01161], [0.01183, -0.00775],
                   [-0.023, -0.01068], [-0.01794, -0.01074], [-0.02683, -0.00142], [-0.01809, 0.00128],
                   [0.01133, 0.0039], [0.003, 0.02148], [0.00611, 0.01989]])
    radius = 2 * vdt.tape.default_params(xy)["detector_radius"]
    on = vdt.measure_slice(xy, detector_radius=radius, seed=0)
    denoised = vdt.measure_slice(xy, detector_radius=radius, seed=0, noise="denoise")
    assert on.closed and on.area > 0 and on.perimeter > 0
    assert on.noise_info.correction is None
    assert on.area == denoised.area and on.area_diameter == pytest.approx(0.038, abs=0.003)
