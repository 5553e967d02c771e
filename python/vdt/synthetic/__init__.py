"""Synthetic trees with known truth, for tests, benchmarks and method planning.

Stem cross-section outlines of known shape (:mod:`vdt.synthetic.outlines`)
and their sampling as a scanner would see them; whole trees as triangle
meshes with exact truth (:mod:`vdt.synthetic.trees`) and forest plots on
rough ground (:mod:`vdt.synthetic.scene`, :func:`plot`). All lengths are metres.
"""

from .outlines import Outline, buttressed, circle, ellipse, fluted, lobed
from .scene import PRESETS, Ground, RubberPreset, Scene, paper_layout, plot, random_layout, understory_mesh
from .trees import (
    BRANCH,
    BRANCH_BASE_OFFSET,
    BREAST_HEIGHT,
    GROUND,
    LEAF,
    STEM,
    UNDERSTORY,
    Branch,
    Mesh,
    MeshResolution,
    Stem,
    Tree,
    concat,
)

__all__ = [
    "Outline", "buttressed", "circle", "ellipse", "fluted", "lobed",
    "GROUND", "UNDERSTORY", "LEAF", "STEM", "BRANCH", "BREAST_HEIGHT", "BRANCH_BASE_OFFSET",
    "Mesh", "concat", "MeshResolution", "Stem", "Branch", "Tree",
    "Ground", "Scene", "RubberPreset", "PRESETS", "plot", "paper_layout", "random_layout", "understory_mesh",
]
