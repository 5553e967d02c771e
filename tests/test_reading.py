"""vdt.reading.read: known answers for every format, and every documented error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vdt import PointCloud
from vdt.reading import read

REAL = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real"


def _cloud(n: int = 1000, seed: int = 0) -> PointCloud:
    """Georeferenced coordinates (UTM-like, x ~ 5e5, y ~ 4e6) on the 0.1 mm grid LAS stores."""
    rng = np.random.default_rng(seed)
    xyz = np.c_[5e5 + rng.random(n) * 20, 4e6 + rng.random(n) * 20, 100 + rng.random(n) * 30]
    xyz = np.round(xyz, 4)
    attrs = {
        "classification": rng.integers(0, 10, n).astype(np.uint8),
        "intensity": rng.integers(0, 65535, n).astype(np.uint16),
        "tree_id": rng.integers(-5, 50, n).astype(np.int32),
        "range": rng.random(n).astype(np.float32),
    }
    return PointCloud(xyz, attrs)


# -- LAS / LAZ ------------------------------------------------------------------
@pytest.mark.parametrize("ext", ["las", "laz"])
def test_las_round_trip(tmp_path, ext):
    pc = _cloud()
    p = pc.write(tmp_path / f"c.{ext}")
    got = read(p)
    assert got.xyz.dtype == np.float64
    assert np.abs(got.xyz - pc.xyz).max() < 1e-4  # the 0.1 mm scale
    assert got.xyz[:, 0].min() > 4.9e5 and got.xyz[:, 1].min() > 3.9e6  # not shifted
    for k in ("classification", "intensity", "tree_id", "range"):
        np.testing.assert_array_equal(got[k], pc[k])
    assert got["tree_id"].dtype == np.int32
    assert set(got.attributes) == {"classification", "intensity", "return_number", "number_of_returns", "tree_id", "range"}
    assert got.meta["format"] == ext and got.meta["crs"] is None
    assert got.meta["scales"] == (1e-4, 1e-4, 1e-4)
    assert got.meta["offsets"] == tuple(np.floor(pc.xyz.min(axis=0)))


@pytest.mark.parametrize("ext", ["las", "laz"])
def test_las_chunked_equals_one_chunk(tmp_path, ext):
    pc = _cloud(1003)
    p = pc.write(tmp_path / f"c.{ext}")
    whole = read(p, chunk_size=10_000)
    parts = read(p, chunk_size=97, progress=False)
    np.testing.assert_array_equal(parts.xyz, whole.xyz)
    for k in whole.attributes:
        np.testing.assert_array_equal(parts[k], whole[k])


def test_las_progress_bar_when_asked(tmp_path, capsys):
    p = _cloud(500).write(tmp_path / "c.laz")
    read(p, chunk_size=50, progress=True)
    assert "c.laz" in capsys.readouterr().err


def test_las_columns_and_crs(tmp_path):
    import laspy
    from laspy.vlrs.known import WktCoordinateSystemVlr

    pc = _cloud(50)
    p = pc.write(tmp_path / "c.las")
    wkt = 'PROJCS["WGS 84 / UTM zone 33N",GEOGCS["WGS 84"]]'
    las = laspy.read(p)
    las.header.vlrs.append(WktCoordinateSystemVlr(wkt))
    las.header.global_encoding.wkt = True
    las.write(tmp_path / "crs.las")
    got = read(tmp_path / "crs.las", columns=["intensity", "gps_time"])
    assert got.meta["crs"] == wkt
    assert set(got.attributes) == {"intensity", "gps_time"}
    with pytest.raises(ValueError, match=r"crs\.las.*no column 'nope'"):
        read(tmp_path / "crs.las", columns=["nope"])


# CRSs as LAS files carry them: a state plane zone in US survey feet (WKT1,
# the EPSG:2227 form), the same in WKT2, UTM in metres with heights in feet
# (a compound CRS), and plain longitude and latitude
_FTUS = 0.3048006096012192
_WKT1_FTUS = ('PROJCS["NAD83 / California zone 3 (ftUS)",GEOGCS["NAD83",DATUM["North_American_Datum_1983",'
              'SPHEROID["GRS 1980",6378137,298.257222101]],PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433]],'
              'PROJECTION["Lambert_Conformal_Conic_2SP"],PARAMETER["standard_parallel_1",38.43],'
              'PARAMETER["false_easting",6561666.667],UNIT["US survey foot",0.3048006096012192,'
              'AUTHORITY["EPSG","9003"]],AXIS["Easting",EAST],AXIS["Northing",NORTH],AUTHORITY["EPSG","2227"]]')
_WKT2_FTUS = ('PROJCRS["NAD83 / California zone 3 (ftUS)",BASEGEOGCRS["NAD83",DATUM["North American Datum 1983",'
              'ELLIPSOID["GRS 1980",6378137,298.257222101,LENGTHUNIT["metre",1]]],'
              'ANGLEUNIT["degree",0.0174532925199433]],CONVERSION["SPCS83 California zone 3 (US survey foot)",'
              'METHOD["Lambert Conic Conformal (2SP)"],PARAMETER["Easting at false origin",6561666.667,'
              'LENGTHUNIT["US survey foot",0.304800609601219]]],CS[Cartesian,2],'
              'AXIS["easting (X)",east,LENGTHUNIT["US survey foot",0.304800609601219]],'
              'AXIS["northing (Y)",north,LENGTHUNIT["US survey foot",0.304800609601219]]]')
_WKT1_UTM_FT_HEIGHTS = ('COMPD_CS["UTM 33N + heights in feet",PROJCS["WGS 84 / UTM zone 33N",GEOGCS["WGS 84",'
                        'UNIT["degree",0.0174532925199433]],PROJECTION["Transverse_Mercator"],UNIT["metre",1]],'
                        'VERT_CS["NAVD88 height (ft)",VERT_DATUM["North American Vertical Datum 1988",2005],'
                        'UNIT["foot",0.3048],AXIS["Up",UP]]]')
_WKT1_GEOGRAPHIC = ('GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563]],'
                    'UNIT["degree",0.0174532925199433]]')


def _las_with_vlr(tmp_path: Path, vlr, name: str) -> Path:
    """The plain test cloud (also written as ``plain.las``) with a CRS record added."""
    import laspy
    from laspy.vlrs.known import WktCoordinateSystemVlr

    las = laspy.read(_cloud(50).write(tmp_path / "plain.las"))
    las.header.vlrs.append(vlr)
    las.header.global_encoding.wkt = isinstance(vlr, WktCoordinateSystemVlr)
    las.write(tmp_path / name)
    return tmp_path / name


def _las_with_wkt(tmp_path: Path, wkt: str, name: str = "crs.las") -> Path:
    from laspy.vlrs.known import WktCoordinateSystemVlr

    return _las_with_vlr(tmp_path, WktCoordinateSystemVlr(wkt), name)


def test_wkt_units():
    from vdt.reading import wkt_units

    for wkt in (_WKT1_FTUS, _WKT2_FTUS):
        u = wkt_units(wkt)
        assert u["horizontal"][0] == "US survey foot" and u["horizontal"][1] == pytest.approx(_FTUS)
        assert u["vertical"] == u["horizontal"] and not u["geographic"]
    u = wkt_units(_WKT1_UTM_FT_HEIGHTS)
    assert u["horizontal"] == ("metre", 1.0) and u["vertical"] == ("foot", 0.3048)
    assert wkt_units(_WKT1_GEOGRAPHIC)["geographic"]
    # ESRI's WKT names a vertical CRS VERTCS
    esri = ('PROJCS["NAD_1983_UTM_Zone_10N",GEOGCS["GCS_North_American_1983",UNIT["Degree",0.0174532925199433]],'
            'PROJECTION["Transverse_Mercator"],UNIT["Meter",1.0]],VERTCS["NAVD_1988",VDATUM["North_American_Vertical_'
            'Datum_1988"],PARAMETER["Vertical_Shift",0.0],UNIT["Foot_US",0.3048006096012192]]')
    u = wkt_units(esri)
    assert u["horizontal"] == ("Meter", 1.0) and u["vertical"] == ("Foot_US", pytest.approx(_FTUS))
    # the metres of the ellipsoid and of a UTM zone are no foot
    assert wkt_units('PROJCS["WGS 84 / UTM zone 33N",GEOGCS["WGS 84"],UNIT["metre",1]]')["horizontal"] == ("metre", 1.0)


def test_las_crs_in_feet_refused_then_converted(tmp_path):
    for wkt in (_WKT1_FTUS, _WKT2_FTUS):
        p = _las_with_wkt(tmp_path, wkt)
        with pytest.raises(ValueError, match=r"crs\.las: its CRS gives coordinates in US survey foot.*units='crs'"):
            read(p)
        plain = read(tmp_path / "plain.las").xyz
        got = read(p, units="crs")
        np.testing.assert_allclose(got.xyz, plain * _FTUS, rtol=1e-12)
        assert got.meta["units"]["to_metres"] == pytest.approx((_FTUS,) * 3)


def test_las_heights_in_feet_and_geographic(tmp_path):
    p = _las_with_wkt(tmp_path, _WKT1_UTM_FT_HEIGHTS)
    with pytest.raises(ValueError, match=r"metre \(x, y\) and foot \(z\)"):
        read(p)
    plain = read(tmp_path / "plain.las").xyz
    got = read(p, units="crs").xyz
    np.testing.assert_allclose(got[:, :2], plain[:, :2], rtol=1e-12)
    np.testing.assert_allclose(got[:, 2], plain[:, 2] * 0.3048, rtol=1e-12)
    g = _las_with_wkt(tmp_path, _WKT1_GEOGRAPHIC, "geo.las")
    for units in (None, "crs"):
        with pytest.raises(ValueError, match=r"geo\.las: its CRS is geographic.*reproject"):
            read(g, units=units)
    # told the unit outright, the CRS is not asked
    np.testing.assert_allclose(read(g, units="m").xyz, plain)


def _las_with_geokeys(tmp_path: Path, keys: list[tuple[int, int]], name: str) -> Path:
    """The plain test cloud with a GeoTIFF key directory of (key, value) pairs."""
    from laspy.vlrs.geotiff import GeoKeyEntryStruct
    from laspy.vlrs.known import GeoKeyDirectoryVlr

    vlr = GeoKeyDirectoryVlr()
    vlr.geo_keys_header.number_of_keys = len(keys)
    vlr.geo_keys = [GeoKeyEntryStruct(k, 0, 1, v) for k, v in keys]
    return _las_with_vlr(tmp_path, vlr, name)


def test_las_geokeys_in_feet(tmp_path):
    # a projected CRS (EPSG:2227) with its linear unit key: US survey feet
    p = _las_with_geokeys(tmp_path, [(3072, 2227), (3076, 9003)], "keys.las")
    with pytest.raises(ValueError, match="US survey foot"):
        read(p)
    np.testing.assert_allclose(read(p, units="crs").xyz, read(tmp_path / "plain.las").xyz * _FTUS)
    # model type 2: latitude and longitude
    with pytest.raises(ValueError, match="geographic"):
        read(_las_with_geokeys(tmp_path, [(1024, 2), (2048, 4326)], "latlon.las"))


def test_units_given(tmp_path):
    xyz = np.array([[0.0, 0.0, 0.0], [10.0, 20.0, 4.5]])
    np.savetxt(tmp_path / "feet.xyz", xyz)
    for units, f in (("ft", 0.3048), ("us-ft", 1200 / 3937), (0.5, 0.5), ("m", 1.0), ("crs", 1.0), (None, 1.0)):
        np.testing.assert_allclose(read(tmp_path / "feet.xyz", units=units).xyz, xyz * f, rtol=1e-12)
    for bad in ("yards", -1.0, 0.0, float("nan")):
        with pytest.raises(ValueError, match="units"):
            read(tmp_path / "feet.xyz", units=bad)


@pytest.mark.parametrize("ext", ["las", "laz"])
def test_las_truncated(tmp_path, ext):
    p = _cloud(5000).write(tmp_path / f"c.{ext}")
    b = p.read_bytes()
    cut = tmp_path / f"cut.{ext}"
    cut.write_bytes(b[: len(b) // 2])
    with pytest.raises(ValueError, match=rf"cut\.{ext}: truncated: header says 5000 points, found \d+"):
        read(cut, chunk_size=1000)


def test_las_that_is_text(tmp_path):
    p = tmp_path / "fake.las"
    p.write_text("1 2 3\n4 5 6\n")
    with pytest.raises(ValueError, match=r"fake\.las: not a valid LAS/LAZ file \("):
        read(p)


# -- PLY ------------------------------------------------------------------------
def _write_ply(path: Path, fmt: str, xyz, extra: dict) -> None:
    """A tiny PLY writer: vertex element (x, y, z as double, extras by dtype), then a face element."""
    names = {"f4": "float", "f8": "double", "u1": "uchar", "i4": "int", "u2": "ushort"}
    props = [("x", "f8"), ("y", "f8"), ("z", "f8")] + [(k, v.dtype.str[1:]) for k, v in extra.items()]
    head = ["ply", f"format {fmt} 1.0", "comment made by the test", f"element vertex {len(xyz)}"]
    head += [f"property {names[t]} {n}" for n, t in props]
    head += ["element face 1", "property list uchar int vertex_indices", "end_header"]
    cols = {"x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2], **extra}
    with open(path, "wb") as f:
        f.write(("\n".join(head) + "\n").encode())
        if fmt == "ascii":
            for i in range(len(xyz)):
                f.write((" ".join(repr(cols[n][i].item()) for n, _ in props) + "\n").encode())
            f.write(b"3 0 1 2\n")
        else:
            e = "<" if fmt == "binary_little_endian" else ">"
            rec = np.empty(len(xyz), dtype=[(n, e + t) for n, t in props])
            for n, _ in props:
                rec[n] = cols[n]
            f.write(rec.tobytes())
            f.write(np.array([3], "u1").tobytes() + np.array([0, 1, 2], e + "i4").tobytes())


@pytest.mark.parametrize("fmt", ["ascii", "binary_little_endian", "binary_big_endian"])
def test_ply_round_trip(tmp_path, fmt):
    rng = np.random.default_rng(1)
    xyz = np.c_[5e5 + rng.random(200) * 20, 4e6 + rng.random(200) * 20, rng.random(200)]
    extra = {"intensity": rng.random(200).astype(np.float32), "label": rng.integers(0, 255, 200).astype(np.uint8)}
    p = tmp_path / f"c_{fmt}.ply"
    _write_ply(p, fmt, xyz, extra)
    got = read(p)
    np.testing.assert_array_equal(got.xyz, xyz)  # exact: doubles and repr round-trip
    np.testing.assert_array_equal(got["intensity"], extra["intensity"])
    np.testing.assert_array_equal(got["label"], extra["label"])
    assert got["label"].dtype == np.uint8 and got["intensity"].dtype == np.float32


def test_ply_truncated_and_invalid(tmp_path):
    xyz = np.arange(30.0).reshape(10, 3)
    for fmt in ("ascii", "binary_little_endian"):
        p = tmp_path / f"c_{fmt}.ply"
        _write_ply(p, fmt, xyz, {})
        b = p.read_bytes()
        cut = tmp_path / f"cut_{fmt}.ply"
        cut.write_bytes(b[: b.index(b"end_header") + 11 + (50 if fmt == "ascii" else 8 * 3 * 4)])
        with pytest.raises(ValueError, match=rf"cut_{fmt}\.ply: truncated: header says 10 points, found 4"):
            read(cut)
    bad = tmp_path / "bad.ply"
    bad.write_text("1 2 3\n")
    with pytest.raises(ValueError, match=r"bad\.ply: not a valid PLY file"):
        read(bad)


# -- text -----------------------------------------------------------------------
def test_text_without_header(tmp_path):
    pc = _cloud(100)
    p = tmp_path / "c.xyz"
    p.write_text("".join(f"{float(x)!r} {float(y)!r}\t{float(z)!r}  {i}\n" for (x, y, z), i in zip(pc.xyz, pc["intensity"])))
    got = read(p)
    np.testing.assert_array_equal(got.xyz, pc.xyz)
    np.testing.assert_array_equal(got["col3"], pc["intensity"])
    assert got.meta["columns"] == ["x", "y", "z", "col3"]


def test_text_with_header_and_commas(tmp_path):
    pc = _cloud(100)
    p = tmp_path / "c.csv"
    rows = [f"{i},{float(z)!r}, {float(x)!r},{float(y)!r},oak\n" for (x, y, z), i in zip(pc.xyz, pc["intensity"])]
    p.write_text("Intensity,Z,X,Y,species\n" + "".join(rows))
    got = read(p)
    np.testing.assert_array_equal(got.xyz, pc.xyz)
    np.testing.assert_array_equal(got["Intensity"], pc["intensity"])
    assert list(got.attributes) == ["Intensity"] and got.meta["dropped_columns"] == ["species"]


def test_text_pts_count_line(tmp_path):
    p = tmp_path / "c.pts"
    p.write_text("2\n1 2 3 7\n4 5 6 8\n")
    np.testing.assert_array_equal(read(p).xyz, [[1, 2, 3], [4, 5, 6]])
    p.write_text("3\n1 2 3 7\n4 5 6 8\n")
    with pytest.raises(ValueError, match=r"c\.pts: truncated: header says 3 points, found 2"):
        read(p)


def test_text_errors(tmp_path):
    p = tmp_path / "short.txt"
    p.write_text("1 2 3\n4 5 6\n7 8\n")
    with pytest.raises(ValueError, match=r"short\.txt: line 3 has 2 values, expected at least 3"):
        read(p)
    p = tmp_path / "two.txt"
    p.write_text("x y\n1 2\n")
    with pytest.raises(ValueError, match=r"two\.txt: line 2 has 2 values, expected at least 3"):
        read(p)
    p = tmp_path / "long.txt"
    p.write_text("1 2 3\n4 5 6\n7 8 9 10\n")
    with pytest.raises(ValueError, match=r"long\.txt: line 3 has 4 values, expected 3"):
        read(p)
    p = tmp_path / "word.csv"
    p.write_text("x,y,z\n1,2,3\n4,five,6\n")
    with pytest.raises(ValueError, match=r"word\.csv: line 3: y is not a number"):
        read(p)
    p = tmp_path / "nan.txt"
    p.write_text("1 2 3\nnan 5 6\n7 8 inf\n1 1 1\n")
    with pytest.raises(ValueError, match=r"nan\.txt: 2 of 4 points have NaN or infinite coordinates, at point indices 1, 2 \(lines 2, 3\)"):
        read(p)
    for name, text in (("empty.txt", ""), ("blank.txt", "\n\n"), ("head.csv", "x,y,z\n")):
        p = tmp_path / name
        p.write_text(text)
        with pytest.raises(ValueError, match=rf"{name.replace('.', chr(92) + '.')}: (empty|contains no points)"):
            read(p)


# -- npy ------------------------------------------------------------------------
def test_npy_plain_and_structured(tmp_path):
    pc = _cloud(100)
    a = np.c_[pc.xyz, pc["range"]]
    np.save(tmp_path / "plain.npy", a)
    got = read(tmp_path / "plain.npy")
    np.testing.assert_array_equal(got.xyz, pc.xyz)
    np.testing.assert_array_equal(got["col3"], a[:, 3])
    s = np.empty(100, dtype=[("x", "f8"), ("y", "f8"), ("z", "f8"), ("tree_id", "i4")])
    s["x"], s["y"], s["z"], s["tree_id"] = *pc.xyz.T, pc["tree_id"]
    np.save(tmp_path / "struct.npy", s)
    got = read(tmp_path / "struct.npy")
    np.testing.assert_array_equal(got.xyz, pc.xyz)
    np.testing.assert_array_equal(got["tree_id"], pc["tree_id"])


def test_npy_errors(tmp_path):
    np.save(tmp_path / "flat.npy", np.zeros((5, 2)))
    with pytest.raises(ValueError, match=r"flat\.npy: \.npy must be an \(n, 3\+\)"):
        read(tmp_path / "flat.npy")
    np.save(tmp_path / "big.npy", np.ones((100, 3)))
    b = (tmp_path / "big.npy").read_bytes()
    (tmp_path / "cut.npy").write_bytes(b[: len(b) - 24 * 10 - 5])
    with pytest.raises(ValueError, match=r"cut\.npy: truncated: header says 100 points, found 89"):
        read(tmp_path / "cut.npy")
    (tmp_path / "text.npy").write_text("1 2 3\n")
    with pytest.raises(ValueError, match=r"text\.npy: not a valid \.npy file"):
        read(tmp_path / "text.npy")
    np.save(tmp_path / "inf.npy", np.array([[0, 0, 0], [np.inf, 0, 0.0]]))
    with pytest.raises(ValueError, match=r"inf\.npy: 1 of 2 points have NaN or infinite coordinates, at point indices 1"):
        read(tmp_path / "inf.npy")


# -- general errors -------------------------------------------------------------
def test_missing_and_unknown(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nothere\.laz"):
        read(tmp_path / "nothere.laz")
    (tmp_path / "c.e57").write_bytes(b"x")
    with pytest.raises(ValueError, match=r"c\.e57: unknown file type '\.e57'; supported: \.las, \.laz, \.ply"):
        read(tmp_path / "c.e57")
    (tmp_path / "zero.laz").write_bytes(b"")
    with pytest.raises(ValueError, match=r"zero\.laz: empty file"):
        read(tmp_path / "zero.laz")


@pytest.mark.skipif(not REAL.is_dir(), reason="no ../shared/data/real beside the project")
def test_real_files():
    assert len(read(REAL / "treels" / "pine.laz", progress=False)) == 73_851
    assert len(read(REAL / "itsme" / "pc_tree.txt")) == 30_826


def test_text_nan_attribute_is_kept(tmp_path):
    p = tmp_path / "c.txt"
    p.write_text("x y z r\n1 2 3 nan\n4 5 6 0.5\n")
    got = read(p)
    assert np.isnan(got["r"][0]) and got["r"][1] == 0.5
