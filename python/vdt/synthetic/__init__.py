"""Synthetic trees with known truth, for tests, benchmarks and method planning.

For now: stem cross-section outlines of known shape (:mod:`vdt.synthetic.outlines`)
and their sampling as a scanner would see them. All lengths are metres.
"""

from .outlines import Outline, buttressed, circle, ellipse, fluted, lobed

__all__ = ["Outline", "buttressed", "circle", "ellipse", "fluted", "lobed"]
