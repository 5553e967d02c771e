"""The synthetic outlines' truth matches closed-form geometry."""

import math

import numpy as np
import pytest

from vdt.synthetic import buttressed, circle, ellipse, fluted, lobed


def test_circle_truth():
    c = circle(0.2)
    assert c.area == pytest.approx(math.pi * 0.04, rel=1e-8)
    assert c.perimeter == pytest.approx(2 * math.pi * 0.2, rel=1e-8)
    assert c.tape_diameter == pytest.approx(0.4, rel=1e-8)


def test_ellipse_truth():
    a, b = 0.2, 0.1
    e = ellipse(a, b, angle=1.0)
    assert e.area == pytest.approx(math.pi * a * b, rel=1e-8)
    h = ((a - b) / (a + b)) ** 2  # Ramanujan's second approximation, ~1e-10 here
    ramanujan = math.pi * (a + b) * (1 + 3 * h / (10 + math.sqrt(4 - 3 * h)))
    assert e.perimeter == pytest.approx(ramanujan, rel=1e-7)
    assert e.hull_perimeter == pytest.approx(e.perimeter, rel=1e-8)  # convex


def test_lobed_area_is_analytic_and_hull_bridges_the_bays():
    r0, amp, k = 0.15, 0.15, 5
    s = lobed(r0, amp, k)
    assert s.area == pytest.approx(math.pi * r0**2 * (1 + amp**2 / 2), rel=1e-8)
    assert s.hull_perimeter < s.perimeter
    assert fluted(0.15).hull_perimeter <= fluted(0.15).perimeter
    assert buttressed(0.2).hull_perimeter < buttressed(0.2).perimeter


def test_sampling_is_even_noisy_as_asked_and_gaps_are_empty():
    c = circle(0.15)
    xy = c.sample(3000, noise=0.004, seed=3)
    resid = np.hypot(*xy.T) - 0.15
    assert resid.std() == pytest.approx(0.004, rel=0.05)
    xy = c.sample(3000, gaps=[(0.0, math.pi / 2)])
    ang = np.mod(np.arctan2(xy[:, 1], xy[:, 0]), 2 * np.pi)
    assert not np.any(ang < math.pi / 2)
    assert len(xy) == pytest.approx(2250, abs=2)
