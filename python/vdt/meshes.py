"""Skeletons as meshes: every cylinder of :meth:`vdt.skeleton.Skeleton.cylinders`
drawn as a closed tapered cylinder (a frustum), coloured by where its
radius came from, and written as PLY, OBJ or binary glTF (``.glb``); the
cylinder tables themselves written as CSV in TreeQSM's layout.

All lengths are metres, in the skeletons' coordinates.

>>> mesh = plot_mesh(skeletons)                      # doctest: +SKIP
>>> write_mesh(mesh, "out/trees.glb")                # doctest: +SKIP
>>> write_cylinders(skeletons, "out/cylinders.csv")  # doctest: +SKIP
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import pandas as pd
import trimesh

from .export import atomic_path, write_csv

if TYPE_CHECKING:  # pragma: no cover
    from .skeleton import Skeleton

__all__ = ["SOURCE_COLOURS", "CYLINDER_COLUMNS", "MESH_FORMATS", "skeleton_mesh", "plot_mesh", "plot_scene",
           "write_mesh", "write_cylinders"]

#: Default colour (RGBA, 0-255) of each node source: measured green,
#: gap-filled orange, inferred grey.
SOURCE_COLOURS: dict[str, tuple[int, int, int, int]] = {
    "measured": (46, 160, 67, 255),
    "gap_filled": (255, 140, 0, 255),
    "inferred": (150, 150, 150, 255),
}

# The sources (:data:`vdt.skeleton.SOURCES`, in its order), named here so
# that this module needs only the skeletons it is given.
SOURCES = tuple(SOURCE_COLOURS)

#: Columns of :meth:`Skeleton.cylinders` (TreeQSM's cylinder table), used
#: for the header when there are no cylinders at all.
CYLINDER_COLUMNS = ["tree_id", "cylinder_id", "parent_cylinder", "branch_id", "order", "start_x", "start_y",
                    "start_z", "axis_x", "axis_y", "axis_z", "length", "radius", "radius_start", "radius_end",
                    "source"]

#: File suffixes :func:`write_mesh` writes, and trimesh's name of each format.
MESH_FORMATS = {".ply": "ply", ".obj": "obj", ".glb": "glb"}

FloatArray = npt.NDArray[np.float64]


def skeleton_mesh(skeleton: Skeleton, *, sides: int = 12,
                  colours: Mapping[str, Any] | None = None) -> trimesh.Trimesh:
    """One tree's skeleton as a mesh of closed frusta.

    Every row of ``skeleton.cylinders()`` becomes a tapered cylinder from its
    start to its end (``start + length * axis``), radius ``radius_start`` at
    the start and ``radius_end`` at the end, its side a ring of ``sides``
    quads (two triangles each) and each end closed by a fan of ``sides``
    triangles: each frustum is watertight on its own, with outward normals
    (the union of frusta is not merged into one solid). Its volume is that of
    the inscribed ``sides``-gon frustum, ``sin(2 pi / sides) sides / (2 pi)``
    of the round one (99.4 % at 32 sides, 95.5 % at 12).

    Frusta do not share vertices: each has ``2 sides + 2`` vertices and
    ``4 sides`` faces, in the order of the cylinder table, so the faces
    ``[4 sides k, 4 sides (k + 1))`` are the k-th cylinder drawn. Cylinders
    of zero length or with a non-finite or negative value are skipped (with a
    warning), as they cannot be drawn.

    Args:
        skeleton: The tree.
        sides: Vertices round each ring (at least 3).
        colours: Colour per source, overriding :data:`SOURCE_COLOURS` for the
            sources given: a matplotlib colour (a name, ``"#rrggbb"``, or a
            tuple of floats in 0-1) or a tuple of 3 or 4 integers in 0-255.

    Returns:
        A :class:`trimesh.Trimesh` (not processed: vertices are not merged)
        with RGBA vertex colours by the cylinder's ``source`` (the less
        certain of its two nodes). Units metres.
    """
    v, f, c = _frusta(skeleton.cylinders(), sides=sides, palette=_palette(colours))
    return _trimesh(v, f, c)


def plot_mesh(skeletons: Iterable[Skeleton], *, sides: int = 12,
              colours: Mapping[str, Any] | None = None) -> trimesh.Trimesh:
    """All trees' skeletons as one mesh: :func:`skeleton_mesh` of each, in the
    order given, concatenated (an empty mesh if there are no cylinders)."""
    palette = _palette(colours)
    parts = [_frusta(s.cylinders(), sides=sides, palette=palette) for s in skeletons]
    if not parts:
        return _trimesh(*_empty())
    offsets = np.cumsum([0] + [len(v) for v, _, _ in parts[:-1]])
    vertices = np.concatenate([v for v, _, _ in parts])
    faces = np.concatenate([f + o for (_, f, _), o in zip(parts, offsets)])
    colour = np.concatenate([c for _, _, c in parts])
    return _trimesh(vertices, faces, colour)


def plot_scene(skeletons: Iterable[Skeleton], *, sides: int = 12,
               colours: Mapping[str, Any] | None = None) -> trimesh.Scene:
    """The trees as a scene with one named node per tree (``tree_<id>``):
    what a glTF viewer, Blender or Unity shows as separate objects."""
    scene = trimesh.Scene()
    for sk in skeletons:
        mesh = skeleton_mesh(sk, sides=sides, colours=colours)
        if len(mesh.faces):
            scene.add_geometry(mesh, node_name=f"tree_{sk.tree_id}", geom_name=f"tree_{sk.tree_id}")
    return scene


def write_mesh(mesh: trimesh.Trimesh | trimesh.Scene, path: str | os.PathLike[str], *,
               origin: Sequence[float] | None = None) -> Path:
    """Writes a mesh whole or not at all, its format from the suffix:
    ``.ply`` (binary PLY), ``.obj`` (Wavefront OBJ, colours on the vertex
    lines) or ``.glb`` (binary glTF 2.0). Vertex colours are kept in all
    three. A :class:`trimesh.Scene` (:func:`plot_scene`) keeps its named
    nodes in ``.glb``; PLY holds one mesh, so a scene is joined first.

    PLY and glTF store coordinates as 32-bit floats (as trimesh writes
    them), which resolve only about 6 cm at 500 km (UTM eastings) and 0.5 m
    at 5000 km (northings); OBJ is text with 8 decimals. For map
    coordinates pass ``origin`` (e.g. the plot centre), which is subtracted
    from every vertex before writing (any format). A ``.ply`` or ``.glb`` of
    coordinates beyond 8 km (worse than 1 mm resolution) without an
    ``origin`` is written with a warning.

    Returns:
        The path written.

    Raises:
        ValueError: For a suffix other than ``.ply``, ``.obj``, ``.glb``
            (nothing is written).
    """
    path = Path(path)
    file_type = MESH_FORMATS.get(path.suffix.lower())
    if file_type is None:
        raise ValueError(f"cannot write a mesh as {path.name!r}: the suffix must be one of "
                         f"{', '.join(MESH_FORMATS)} (got {path.suffix or 'none'!r})")
    if isinstance(mesh, trimesh.Scene) and not len(mesh.geometry):
        mesh = trimesh.Trimesh()  # a plot without trees: an empty file, not an error
    if origin is not None:
        o = np.asarray(origin, dtype=float)
        if o.shape != (3,) or not np.all(np.isfinite(o)):
            raise ValueError(f"origin must be three finite numbers (x, y, z), got {origin!r}")
        mesh = mesh.copy()
        if isinstance(mesh, trimesh.Scene):
            mesh.apply_translation(-o)
        else:
            mesh.vertices = mesh.vertices - o
    elif file_type in ("ply", "glb") and _far(mesh) > 8192.0:
        far = _far(mesh)
        warnings.warn(f"{path.name}: coordinates reach {far:.0f} m, where its 32-bit floats resolve only "
                      f"{float(np.spacing(np.float32(far))):.3g} m; pass origin= (e.g. the plot centre) to keep "
                      f"them exact", stacklevel=2)
    if isinstance(mesh, trimesh.Scene) and file_type == "ply":
        mesh = mesh.to_geometry() if len(mesh.geometry) else trimesh.Trimesh()
    with atomic_path(path) as tmp:
        mesh.export(tmp, file_type=file_type)
    return path


def _far(mesh: trimesh.Trimesh | trimesh.Scene) -> float:
    """The largest absolute coordinate of a mesh or scene (0 if empty)."""
    b = mesh.bounds
    return 0.0 if b is None else float(np.abs(b).max())


def write_cylinders(skeletons: Iterable[Skeleton], path: str | os.PathLike[str]) -> Path:
    """Writes all trees' cylinder tables (:meth:`Skeleton.cylinders`, TreeQSM's
    layout, one row per cylinder with its ``tree_id``) concatenated as one CSV,
    atomically; a tree without cylinders adds no rows, and with none at all
    the file is the header alone (:data:`CYLINDER_COLUMNS`). Returns the
    path."""
    frames = [c for c in (s.cylinders() for s in skeletons) if len(c)]
    table = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=CYLINDER_COLUMNS)
    return write_csv(table, path)


# -- building -----------------------------------------------------------------


def _palette(colours: Mapping[str, Any] | None) -> dict[str, npt.NDArray[np.uint8]]:
    """The RGBA uint8 colour of every source: the defaults, with ``colours``
    over them."""
    given = dict(colours or {})
    unknown = set(given) - set(SOURCES)
    if unknown:
        raise ValueError(f"colours for unknown sources {sorted(unknown)}; the sources are {SOURCES}")
    return {s: _rgba(given.get(s, SOURCE_COLOURS[s]), s) for s in SOURCES}


def _rgba(colour: Any, source: str) -> npt.NDArray[np.uint8]:
    if isinstance(colour, (tuple, list, np.ndarray)) and len(colour) in (3, 4) and all(
            isinstance(x, (int, np.integer)) and not isinstance(x, bool) for x in colour):
        rgba = np.array(list(colour) + [255] * (4 - len(colour)), dtype=np.int64)
        if rgba.min() < 0 or rgba.max() > 255:
            raise ValueError(f"colour of {source!r}: integers must be in 0-255, got {colour!r}")
        return rgba.astype(np.uint8)
    from matplotlib.colors import to_rgba

    try:
        return np.round(np.array(to_rgba(colour)) * 255).astype(np.uint8)
    except ValueError as e:
        raise ValueError(f"colour of {source!r}: {e}") from None


def _rings(cylinders: pd.DataFrame, sides: int) -> tuple[FloatArray, FloatArray, npt.NDArray[np.int64]]:
    """The start and end rings (``(n, sides, 3)`` each) of the drawable
    cylinders, and the row positions of those cylinders in the table. A ring
    runs counter-clockwise seen from the end the axis points to."""
    sides = int(sides)
    if sides < 3:
        raise ValueError(f"sides must be at least 3, got {sides}")
    empty = np.zeros((0, sides, 3)), np.zeros((0, sides, 3)), np.zeros(0, np.int64)
    if not len(cylinders):
        return empty
    start = cylinders[["start_x", "start_y", "start_z"]].to_numpy(float)
    axis = cylinders[["axis_x", "axis_y", "axis_z"]].to_numpy(float)
    length = cylinders["length"].to_numpy(float)
    r0 = cylinders["radius_start"].to_numpy(float)
    r1 = cylinders["radius_end"].to_numpy(float)
    norm = np.linalg.norm(axis, axis=1)
    ok = (np.all(np.isfinite(start), axis=1) & np.isfinite(norm) & (norm > 0) & np.isfinite(length)
          & (length > 0) & np.isfinite(r0) & np.isfinite(r1) & (r0 >= 0) & (r1 >= 0))
    if not ok.all():
        warnings.warn(f"{int((~ok).sum())} of {len(ok)} cylinders skipped in the mesh (zero length, or a "
                      f"non-finite or negative value)", stacklevel=3)
    keep = np.flatnonzero(ok)
    if not len(keep):
        return empty
    start, length, r0, r1 = start[keep], length[keep], r0[keep], r1[keep]
    axis = axis[keep] / norm[keep, None]
    # A unit vector u across each axis (from the world axis least aligned
    # with it), and v = axis x u, so (u, v, axis) is right-handed.
    helper = np.eye(3)[np.argmin(np.abs(axis), axis=1)]
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(axis, u)
    t = 2.0 * np.pi * np.arange(sides) / sides
    round_ = np.cos(t)[None, :, None] * u[:, None, :] + np.sin(t)[None, :, None] * v[:, None, :]
    end = start + length[:, None] * axis
    ring0 = start[:, None, :] + r0[:, None, None] * round_
    ring1 = end[:, None, :] + r1[:, None, None] * round_
    return ring0, ring1, keep


def _frusta(cylinders: pd.DataFrame, *, sides: int, palette: Mapping[str, npt.NDArray[np.uint8]]
            ) -> tuple[FloatArray, npt.NDArray[np.int64], npt.NDArray[np.uint8]]:
    """Vertices, faces and RGBA vertex colours of the closed frusta of a
    cylinder table."""
    ring0, ring1, keep = _rings(cylinders, sides)
    n = len(keep)
    if not n:
        return _empty()
    sides = ring0.shape[1]
    # Per frustum: ring0 (0..sides-1), ring1 (sides..2 sides-1), centre of
    # the start cap (2 sides), centre of the end cap (2 sides + 1).
    vertices = np.concatenate([ring0, ring1, ring0.mean(axis=1, keepdims=True),
                               ring1.mean(axis=1, keepdims=True)], axis=1)
    i = np.arange(sides)
    j = (i + 1) % sides
    a0, b0, a1, b1 = i, j, i + sides, j + sides
    c0 = np.full(sides, 2 * sides)
    c1 = np.full(sides, 2 * sides + 1)
    local = np.concatenate([
        np.c_[a0, b0, b1], np.c_[a0, b1, a1],  # side, outward (rings counter-clockwise about the axis)
        np.c_[c0, b0, a0],                     # start cap, facing -axis
        np.c_[c1, a1, b1],                     # end cap, facing +axis
    ])
    per = 2 * sides + 2
    faces = (local[None, :, :] + per * np.arange(n)[:, None, None]).reshape(-1, 3)
    source = cylinders["source"].to_numpy()[keep]
    colour = np.stack([palette[s] for s in source])
    return vertices.reshape(-1, 3), faces.astype(np.int64), np.repeat(colour, per, axis=0)


def _empty() -> tuple[FloatArray, npt.NDArray[np.int64], npt.NDArray[np.uint8]]:
    return np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros((0, 4), np.uint8)


def _trimesh(vertices: FloatArray, faces: npt.NDArray[np.int64], colours: npt.NDArray[np.uint8]) -> trimesh.Trimesh:
    if not len(faces):
        return trimesh.Trimesh(vertices=np.zeros((0, 3)), faces=np.zeros((0, 3), np.int64), process=False)
    return trimesh.Trimesh(vertices=vertices, faces=faces, vertex_colors=colours, process=False)
