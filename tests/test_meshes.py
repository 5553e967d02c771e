"""Skeleton meshes: closed frusta of the right volume, coloured by source,
written as PLY/OBJ/GLB that load back the same, and cylinder tables as CSV."""

import math
import warnings

import numpy as np
import pandas as pd
import pytest
import trimesh

from vdt.meshes import (CYLINDER_COLUMNS, SOURCE_COLOURS, plot_mesh, skeleton_mesh, write_cylinders,
                        write_mesh)
from vdt.meshes import SOURCES as MESH_SOURCES
from vdt.skeleton import NODE_COLUMNS, SOURCES, Skeleton

STEM_R = [0.20, 0.18, 0.15, 0.11, 0.06]
STEM_SRC = ["measured", "measured", "gap_filled", "measured", "inferred"]


def make_skeleton(tree_id=1, offset=(0.0, 0.0, 0.0)):
    """A vertical stem of 5 nodes 1 m apart, tapering, and a branch of 3
    nodes hanging from the third stem node; sources mixed."""
    ox, oy, oz = offset
    rows = [dict(node_id=k, parent=k - 1, branch_id=0, order=0, x=ox, y=oy, z=oz + k, radius=STEM_R[k],
                 s=float(k), source=STEM_SRC[k], section_id=k if STEM_SRC[k] != "inferred" else -1)
            for k in range(5)]
    branch = [((0.5, 0.1, 2.6), 0.08, "measured"), ((1.1, 0.2, 3.1), 0.05, "gap_filled"),
              ((1.6, 0.4, 3.4), 0.02, "inferred")]
    for k, ((x, y, z), r, src) in enumerate(branch):
        rows.append(dict(node_id=5 + k, parent=2 if k == 0 else 4 + k, branch_id=1, order=1, x=ox + x, y=oy + y,
                         z=oz + z, radius=r, s=0.5 * (k + 1), source=src, section_id=-1))
    return Skeleton(tree_id, pd.DataFrame(rows)[NODE_COLUMNS])


@pytest.fixture
def skeleton():
    return make_skeleton()


def frustum_volume(r0, r1, h):
    return math.pi * h * (r0 * r0 + r0 * r1 + r1 * r1) / 3.0


def test_each_frustum_is_closed_with_the_analytic_volume(skeleton):
    cyl = skeleton.cylinders()
    mesh = skeleton_mesh(skeleton, sides=32)
    assert len(mesh.vertices) == len(cyl) * (2 * 32 + 2) and len(mesh.faces) == len(cyl) * 4 * 32
    pieces = mesh.split(only_watertight=False)
    assert len(pieces) == len(cyl) == 7
    mids = cyl[["start_x", "start_y", "start_z"]].to_numpy() + 0.5 * (
        cyl["length"].to_numpy()[:, None] * cyl[["axis_x", "axis_y", "axis_z"]].to_numpy())
    matched = set()
    for piece in pieces:
        assert piece.is_watertight and piece.is_winding_consistent
        k = int(np.argmin(np.linalg.norm(mids - piece.vertices.mean(axis=0), axis=1)))
        matched.add(k)
        c = cyl.iloc[k]
        expected = frustum_volume(c["radius_start"], c["radius_end"], c["length"])
        assert piece.volume > 0  # outward normals
        assert piece.volume == pytest.approx(expected, rel=0.02)
        # the inscribed 32-gon: sin(2 pi / 32) * 32 / (2 pi) of the round frustum
        assert piece.volume == pytest.approx(expected * math.sin(2 * math.pi / 32) * 32 / (2 * math.pi), rel=1e-9)
    assert matched == set(range(7))
    assert mesh.volume == pytest.approx(skeleton.volume(), rel=0.02)


def test_frusta_run_from_start_to_end_with_their_radii(skeleton):
    cyl = skeleton.cylinders()
    sides = 16
    mesh = skeleton_mesh(skeleton, sides=sides)
    per = 2 * sides + 2
    for k, c in cyl.iterrows():
        v = mesh.vertices[k * per:(k + 1) * per]
        start = c[["start_x", "start_y", "start_z"]].to_numpy(float)
        end = start + c["length"] * c[["axis_x", "axis_y", "axis_z"]].to_numpy(float)
        np.testing.assert_allclose(v[2 * sides], start, atol=1e-12)  # start cap centre
        np.testing.assert_allclose(v[2 * sides + 1], end, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(v[:sides] - start, axis=1), c["radius_start"], atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(v[sides:2 * sides] - end, axis=1), c["radius_end"], atol=1e-12)
    np.testing.assert_allclose(mesh.bounds[0, 2], 0.0, atol=1e-12)
    np.testing.assert_allclose(mesh.bounds[1, 2], 4.0, atol=1e-12)


def test_colours_by_source(skeleton):
    assert MESH_SOURCES == SOURCES
    cyl = skeleton.cylinders()
    assert set(cyl["source"]) == {"measured", "gap_filled", "inferred"}
    sides = 8
    per = 2 * sides + 2
    mesh = skeleton_mesh(skeleton, sides=sides)
    colours = mesh.visual.vertex_colors
    for k, src in enumerate(cyl["source"]):
        assert (colours[k * per:(k + 1) * per] == SOURCE_COLOURS[src]).all()
    assert SOURCE_COLOURS["measured"][1] > SOURCE_COLOURS["measured"][0]  # green
    custom = skeleton_mesh(skeleton, sides=sides, colours={"inferred": "red", "gap_filled": (0, 0, 255)})
    got = {tuple(c) for c in custom.visual.vertex_colors}
    assert got == {(255, 0, 0, 255), (0, 0, 255, 255), SOURCE_COLOURS["measured"]}
    with pytest.raises(ValueError, match="unknown sources"):
        skeleton_mesh(skeleton, colours={"guessed": "red"})
    with pytest.raises(ValueError, match="sides"):
        skeleton_mesh(skeleton, sides=2)


def test_a_zero_length_cylinder_is_skipped_with_a_warning(skeleton):
    nodes = skeleton.nodes.copy()
    extra = nodes.iloc[[4]].copy()
    extra["node_id"], extra["parent"] = 8, 4  # on top of its parent
    s = Skeleton(1, pd.concat([nodes, extra], ignore_index=True))
    with pytest.warns(UserWarning, match="1 of 8 cylinders skipped"):
        mesh = skeleton_mesh(s, sides=8)
    assert len(mesh.faces) == 7 * 4 * 8


def test_plot_mesh_concatenates_trees(skeleton):
    other = make_skeleton(2, offset=(10.0, 5.0, 1.0))
    one, two = skeleton_mesh(skeleton), skeleton_mesh(other)
    both = plot_mesh([skeleton, other])
    assert len(both.vertices) == len(one.vertices) + len(two.vertices)
    assert len(both.faces) == len(one.faces) + len(two.faces)
    np.testing.assert_allclose(both.bounds, [np.minimum(one.bounds[0], two.bounds[0]),
                                             np.maximum(one.bounds[1], two.bounds[1])])
    np.testing.assert_array_equal(both.faces[len(one.faces):], two.faces + len(one.vertices))
    assert both.volume == pytest.approx(one.volume + two.volume)
    assert len(both.visual.vertex_colors) == len(both.vertices)
    empty = plot_mesh([])
    assert len(empty.vertices) == 0 and len(empty.faces) == 0
    lone = Skeleton(3, skeleton.nodes.iloc[:1].copy())  # a root alone: no cylinders
    assert len(plot_mesh([lone]).faces) == 0
    assert len(plot_mesh([lone, skeleton]).faces) == len(one.faces)


@pytest.mark.parametrize("suffix", [".ply", ".obj", ".glb", ".PLY"])
def test_written_meshes_load_back_the_same(tmp_path, skeleton, suffix):
    mesh = plot_mesh([skeleton, make_skeleton(2, offset=(3.0, -2.0, 0.5))])
    path = tmp_path / f"trees{suffix}"
    assert write_mesh(mesh, path) == path
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temp file left
    back = trimesh.load(path, force="mesh", process=False)
    assert back.vertices.shape == mesh.vertices.shape and back.faces.shape == mesh.faces.shape
    np.testing.assert_allclose(back.bounds, mesh.bounds, atol=1e-5)  # PLY and glTF store float32
    np.testing.assert_allclose(back.vertices, mesh.vertices, atol=1e-5)
    np.testing.assert_array_equal(back.faces, mesh.faces)
    assert back.visual.kind == "vertex"
    assert np.abs(back.visual.vertex_colors.astype(int) - mesh.visual.vertex_colors.astype(int)).max() <= 1
    got = {tuple(c) for c in back.visual.vertex_colors}
    assert {SOURCE_COLOURS[s] for s in ("measured", "gap_filled", "inferred")} <= got


def test_map_coordinates_glb_warns_and_origin_keeps_them(tmp_path):
    far = make_skeleton(offset=(512345.678, 5401234.567, 20.0))
    mesh = skeleton_mesh(far)
    with pytest.warns(UserWarning, match="origin="):
        write_mesh(mesh, tmp_path / "far.glb")
    origin = (512300.0, 5401200.0, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        write_mesh(mesh, tmp_path / "near.glb", origin=origin)
        write_mesh(mesh, tmp_path / "far.obj")  # text: exact enough
    back = trimesh.load(tmp_path / "near.glb", force="mesh", process=False)
    np.testing.assert_allclose(back.vertices + origin, mesh.vertices, atol=1e-5)
    assert np.abs(mesh.vertices).max() > 5e6  # the caller's mesh is not moved
    with pytest.raises(ValueError, match="origin"):
        write_mesh(mesh, tmp_path / "bad.glb", origin=(1.0, 2.0))


def test_bad_suffix_raises_and_writes_nothing(tmp_path, skeleton):
    mesh = skeleton_mesh(skeleton)
    for name in ("trees.stl", "trees.gltf", "trees"):
        with pytest.raises(ValueError, match=r"\.ply, \.obj, \.glb"):
            write_mesh(mesh, tmp_path / name)
    assert list(tmp_path.iterdir()) == []


def test_a_failed_write_leaves_the_old_file_and_no_temp(tmp_path, skeleton, monkeypatch):
    path = tmp_path / "trees.ply"
    path.write_bytes(b"old")

    def broken(self, file_obj=None, file_type=None, **kw):
        with open(file_obj, "wb") as f:
            f.write(b"half a mesh")
        raise RuntimeError("disk full")

    monkeypatch.setattr(trimesh.Trimesh, "export", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        write_mesh(skeleton_mesh(skeleton), path)
    assert [p.name for p in tmp_path.iterdir()] == ["trees.ply"] and path.read_bytes() == b"old"


def test_write_cylinders_concatenates_treeqsm_tables(tmp_path, skeleton):
    other = make_skeleton(2, offset=(10.0, 0.0, 0.0))
    assert list(skeleton.cylinders().columns) == CYLINDER_COLUMNS
    path = write_cylinders([skeleton, other], tmp_path / "cylinders.csv")
    assert [p.name for p in tmp_path.iterdir()] == ["cylinders.csv"]
    table = pd.read_csv(path)
    assert list(table.columns) == CYLINDER_COLUMNS
    assert len(table) == 14 and table["tree_id"].tolist() == [1] * 7 + [2] * 7
    pd.testing.assert_frame_equal(table[table.tree_id == 2].reset_index(drop=True), other.cylinders(),
                                  check_dtype=False)
    vol = np.pi * table["length"] * (table["radius_start"] ** 2 + table["radius_start"] * table["radius_end"]
                                     + table["radius_end"] ** 2) / 3
    assert vol.sum() == pytest.approx(skeleton.volume() + other.volume())
    empty = write_cylinders([], tmp_path / "none.csv")
    assert empty.read_text().strip() == ",".join(CYLINDER_COLUMNS)
    assert len(pd.read_csv(empty)) == 0
