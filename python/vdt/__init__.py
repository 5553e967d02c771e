"""vdt: the virtual diameter tape.

Measures cross-sections of stems and branches from laser-scan points the way
a diameter tape does: by physics, not by fitting a shape. Every point of a
slice becomes a small solid disc in a 2D rapier2d world, a detector disc
bounces around them, and the region it never touches is the cross-section,
whatever its shape. All lengths are metres.

>>> import numpy as np, vdt
>>> t = np.linspace(0, 2 * np.pi, 1500, endpoint=False)
>>> m = vdt.measure_slice(np.c_[0.2 * np.cos(t), 0.1 * np.sin(t)])
>>> m.closed
True
"""

from ._core import __version__
from .amelioration import Completeness, Ellipse, FilledSlice, completeness, fill_gaps, fit_ellipse
from .measurement import GapFill, NoiseInfo, Region, SliceMeasurement, TapeDiagnostics
from .metrics import branch_metrics, crown_metrics, plot_summary, stem_tilt
from .pipeline import PlotResult, measure_plot
from .pointcloud import PointCloud
from .reading import read
from .reference import CIRCLE_METHODS, CYLINDER_METHODS, CircleFit, CylinderFit, fit_circle, fit_cylinder
from .skeleton import Skeleton, build_skeleton
from .tape import default_params, measure_slice, measure_slices

__all__ = [
    "CIRCLE_METHODS",
    "CYLINDER_METHODS",
    "CircleFit",
    "Completeness",
    "Ellipse",
    "FilledSlice",
    "GapFill",
    "CylinderFit",
    "NoiseInfo",
    "PlotResult",
    "PointCloud",
    "Region",
    "Skeleton",
    "SliceMeasurement",
    "TapeDiagnostics",
    "__version__",
    "branch_metrics",
    "build_skeleton",
    "crown_metrics",
    "completeness",
    "default_params",
    "fill_gaps",
    "fit_ellipse",
    "fit_circle",
    "fit_cylinder",
    "measure_plot",
    "measure_slice",
    "measure_slices",
    "plot_summary",
    "read",
    "stem_tilt",
]
