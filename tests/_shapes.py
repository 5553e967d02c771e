"""Shapes the slicing and branch tests share: point clouds with a known axis."""

from __future__ import annotations

import math

import numpy as np

def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """The angle between ``a`` and ``b`` in degrees."""
    return math.degrees(math.acos(min(1.0, float(a @ b) / float(np.linalg.norm(a) * np.linalg.norm(b)))))


def tube(p0, d, r, length, n, rng):
    """Points on the surface of a straight cylinder from p0 along unit d."""
    d = np.asarray(d, float) / np.linalg.norm(d)
    a = np.cross(d, [0.0, 0.0, 1.0] if abs(d[2]) < 0.9 else [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(d, a)
    t = rng.uniform(0, 2 * np.pi, n)
    s = rng.uniform(0, length, n)
    return np.asarray(p0) + np.outer(s, d) + r * (np.outer(np.cos(t), a) + np.outer(np.sin(t), b))
