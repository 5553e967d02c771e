"""Reading point clouds from disk: LAS/LAZ, PLY, text XYZ and NumPy ``.npy``.

Everything comes back as a :class:`vdt.PointCloud` whose ``xyz`` is float64
metres in the file's own coordinates (never shifted: a georeferenced scan at
x ~ 5e5, y ~ 4e6 keeps its coordinates, and float64 keeps them to well under
a micrometre). Every error names the file and says what to do about it.

>>> import vdt.reading as r
>>> sorted(r.SUPPORTED)[:3]
['.asc', '.csv', '.las']
"""

from __future__ import annotations

import math
import os
import re
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .pointcloud import PointCloud

__all__ = ["read", "wkt_units", "SUPPORTED", "LAS_ATTRIBUTES", "UNIT_NAMES"]

_LAS_EXT = (".las", ".laz")
_PLY_EXT = (".ply",)
_TEXT_EXT = (".txt", ".xyz", ".csv", ".asc", ".pts")
_NPY_EXT = (".npy",)
#: File name endings :func:`read` understands (case-insensitive).
SUPPORTED: tuple[str, ...] = _LAS_EXT + _PLY_EXT + _TEXT_EXT + _NPY_EXT

#: LAS point-record fields kept as attributes by default (extra dimensions
#: are kept too). Others (gps_time, RGB, scan angle, ...) on request via ``columns``.
LAS_ATTRIBUTES: tuple[str, ...] = ("classification", "intensity", "return_number", "number_of_returns")

#: A chunked read shows a progress bar only if it takes more chunks than this.
_PROGRESS_MIN_CHUNKS = 3


def read(
    path: str | os.PathLike[str],
    *,
    columns: Sequence[str] | None = None,
    chunk_size: int = 2_000_000,
    progress: bool | None = None,
    units: str | float | None = None,
) -> PointCloud:
    """Reads a point cloud; the format is chosen by the file name's ending.

    Formats:
        * ``.las``/``.laz`` (laspy, lazrs backend), read ``chunk_size`` points
          at a time into one preallocated float64 array. Attributes:
          ``classification``, ``intensity``, ``return_number``,
          ``number_of_returns`` (:data:`LAS_ATTRIBUTES`) and every extra
          dimension. ``meta`` has ``offsets`` and ``scales`` (metres, x y z),
          ``point_format``, ``version`` and ``crs`` (the WKT string, or None;
          a GeoTIFF-keys CRS becomes WKT only when ``pyproj`` is installed,
          else its EPSG code is in ``crs_epsg``).
        * ``.ply``: ASCII, binary little- or big-endian; the ``vertex``
          element's ``x``, ``y``, ``z`` are the coordinates, its other scalar
          properties attributes of their declared type.
        * ``.txt``, ``.xyz``, ``.csv``, ``.asc``, ``.pts``: comma-, semicolon-
          or whitespace-separated numbers. If the first line has a
          non-numeric token it names the columns (``x``, ``y``, ``z``
          case-insensitive are the coordinates, else the first three
          columns; other numeric columns become attributes, non-numeric ones
          are dropped and listed in ``meta["dropped_columns"]``). Without
          names, columns 0-2 are x, y, z and the rest ``col3``, ``col4``, ....
          A first line holding a single integer (the ``.pts`` convention) is
          the point count and is checked.
        * ``.npy``: an ``(n, 3+)`` numeric array (columns 0-2 are x, y, z,
          the rest ``col3``, ...) or a structured array with ``x``, ``y``,
          ``z`` fields (other fields become attributes).

    Args:
        path: The file.
        columns: Attribute names to keep (coordinates are always read);
            None keeps the defaults above, ``[]`` none. For LAS/LAZ any
            point-record dimension may be named (e.g. ``"gps_time"``).
        chunk_size: Points per chunk for LAS/LAZ (bounds the temporary
            memory beside the result).
        progress: Show a tqdm bar for chunked LAS/LAZ reads: None shows it
            when stderr is a terminal and the read takes more than a few
            chunks; True always; False never.
        units: What the coordinates are in (vdt measures in metres).
            None: metres; a LAS/LAZ file whose CRS says otherwise (feet,
            or degrees of a geographic CRS) is refused with the fix.
            ``"crs"``: converted to metres by the units the file's CRS
            names (horizontal and vertical apart; unchanged without a CRS).
            ``"m"``, ``"ft"`` (international foot, 0.3048 m), ``"us-ft"``
            (US survey foot, 1200/3937 m) or a number of metres per unit:
            all three coordinates scaled so, whatever the CRS says (for a
            text file in feet, or a CRS known to be wrong).

    Returns:
        The points, ``xyz`` in metres; ``meta["source"]`` is the path and
        ``meta["format"]`` one of ``las``, ``laz``, ``ply``, ``text``, ``npy``.
        Where the coordinates were scaled, ``meta["units"]`` says from what
        (``horizontal``, ``vertical``, ``to_metres``: the factors x y z);
        LAS ``offsets`` and ``scales`` stay the file's.

    Raises:
        FileNotFoundError: The file does not exist.
        ValueError: Unknown extension, a file that is not what its name
            says, truncated or malformed content, NaN/infinite coordinates,
            no points, an unknown name in ``columns``, a CRS in other units
            than metres (with ``units=None``), or ``units`` not understood.

    Example:
        >>> import tempfile, pathlib, numpy as np
        >>> f = pathlib.Path(tempfile.mkdtemp()) / "tree_in_feet.xyz"
        >>> np.savetxt(f, [[0.0, 0.0, 0.0], [10.0, 0.0, 4.5]])
        >>> read(f, units="ft").xyz[1].round(4).tolist()
        [3.048, 0.0, 1.3716]
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in SUPPORTED:
        raise ValueError(
            f"{path}: unknown file type {ext or '(no extension)'!r}; supported: {', '.join(SUPPORTED)}. "
            "Rename the file if it is one of these, or convert it (e.g. to .laz with PDAL or CloudCompare)."
        )
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file; check the path (working directory is {Path.cwd()})")
    if path.is_dir():
        raise ValueError(f"{path}: is a directory, not a point-cloud file")
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be a positive number of points, got {chunk_size}")
    if path.stat().st_size == 0:
        raise ValueError(f"{path}: empty file (0 bytes), no points to read")
    scale = _units_asked(units)

    if ext in _LAS_EXT:
        pc = _read_las(path, columns, chunk_size, progress)
    elif ext in _PLY_EXT:
        pc = _read_ply(path, columns)
    elif ext in _NPY_EXT:
        pc = _read_npy(path, columns)
    else:
        pc = _read_text(path, columns)
    _check_finite(path, pc)
    _to_metres(path, pc, units, scale)
    return pc


# -- shared -------------------------------------------------------------------
def _select(path: Path, attrs: dict[str, npt.NDArray[Any]], columns: Sequence[str] | None) -> dict[str, Any]:
    if columns is None:
        return attrs
    missing = [c for c in columns if c not in attrs]
    if missing:
        raise ValueError(f"{path}: no column {', '.join(map(repr, missing))}; available: {', '.join(attrs) or 'none'}")
    return {c: attrs[c] for c in columns}


def _check_finite(path: Path, pc: PointCloud) -> None:
    if len(pc) == 0:
        raise ValueError(f"{path}: contains no points")
    bad = np.flatnonzero(~np.isfinite(pc.xyz).all(axis=1))
    if len(bad):
        where = ", ".join(str(i) for i in bad[:5]) + (", ..." if len(bad) > 5 else "")
        lines = pc.meta.get("_lines")
        extra = ""
        if lines is not None:
            extra = f" (lines {', '.join(str(lines(i)) for i in bad[:5])})"
        raise ValueError(
            f"{path}: {len(bad)} of {len(pc)} points have NaN or infinite coordinates, "
            f"at point indices {where}{extra}; fix or remove them in the file"
        )
    pc.meta.pop("_lines", None)


# -- units ------------------------------------------------------------------
#: Metres per unit, by the names :func:`read`'s ``units`` takes.
UNIT_NAMES: dict[str, float] = {"m": 1.0, "ft": 0.3048, "us-ft": 1200.0 / 3937.0}

#: EPSG's length units by code, as GeoTIFF keys give them (ProjLinearUnitsGeoKey,
#: VerticalUnitsGeoKey): name and metres per unit.
_EPSG_UNITS: dict[int, tuple[str, float]] = {
    9001: ("metre", 1.0), 9002: ("foot", 0.3048), 9003: ("US survey foot", 1200.0 / 3937.0),
    9005: ("Clarke's foot", 0.3047972654), 9036: ("kilometre", 1000.0),
}

_WKT_UNIT = re.compile(r'\b(LENGTHUNIT|ANGLEUNIT|SCALEUNIT|TIMEUNIT|UNIT)\s*[\[(]\s*"([^"]*)"\s*,\s*([-+0-9.eE]+)')
_WKT_VERTICAL = re.compile(r"\b(VERT_CS|VERTCS|VERTCRS|VERTICALCRS)\s*[\[(]")  # VERTCS: ESRI's
_WKT_PROJECTED = re.compile(r"\b(PROJCS|PROJCRS|PROJECTEDCRS|GEOCCS)\s*[\[(]")
_WKT_GEOGRAPHIC = re.compile(r"\b(GEOGCS|GEOGCRS|GEOGRAPHICCRS|GEODCRS|GEODETICCRS)\s*[\[(]")
# a WKT1 UNIT is angular by its name only (WKT2 says ANGLEUNIT)
_ANGULAR = ("degree", "radian", "grad", "gon", "arc", "minute", "second")


def _units_asked(units: str | float | None) -> float | None:
    """``read``'s ``units`` as metres per unit, None for None and "crs"."""
    if units is None or (isinstance(units, str) and units.lower() == "crs"):
        return None
    if isinstance(units, str):
        if units.lower() not in UNIT_NAMES:
            raise ValueError(f"units={units!r} not understood: give None (metres), 'crs' (the file's CRS says), "
                             f"one of {', '.join(map(repr, UNIT_NAMES))} or metres per unit as a number")
        return UNIT_NAMES[units.lower()]
    try:
        f = float(units)
    except (TypeError, ValueError):
        raise ValueError(f"units={units!r} not understood: give None, 'crs', a unit name or metres per unit") from None
    if not (math.isfinite(f) and f > 0):
        raise ValueError(f"units must be a positive number of metres per unit, got {units!r}")
    return f


def wkt_units(wkt: str) -> dict[str, Any]:
    """The length units a CRS in WKT (1 or 2, ESRI's too) gives coordinates in.

    The horizontal unit is the last length unit before any vertical CRS
    (a projected CRS states it after its parameters, or on its axes), the
    vertical one the last in the vertical CRS; without a vertical CRS the
    heights are taken to be in the horizontal unit, as LAS files have them.

    Returns:
        ``horizontal`` and ``vertical``: ``(name, metres per unit)`` or None
        where the WKT names none; ``geographic``: True for longitude and
        latitude in degrees.

    Example:
        >>> wkt_units('PROJCS["NAD83 / zone (ftUS)",GEOGCS["NAD83",UNIT["degree",0.0174532925199433]],'
        ...           'PROJECTION["Lambert_Conformal_Conic_2SP"],UNIT["US survey foot",0.304800609601219]]')["horizontal"]
        ('US survey foot', 0.304800609601219)
    """
    m = _WKT_VERTICAL.search(wkt)
    flat, vert = (wkt[:m.start()], wkt[m.start():]) if m else (wkt, "")

    def last_length(part: str) -> tuple[str, float] | None:
        found = [(name, float(f)) for kw, name, f in _WKT_UNIT.findall(part)
                 if kw == "LENGTHUNIT" or (kw == "UNIT" and not any(a in name.lower() for a in _ANGULAR))]
        return found[-1] if found else None

    geographic = _WKT_PROJECTED.search(flat) is None and _WKT_GEOGRAPHIC.search(flat) is not None
    horizontal = None if geographic else last_length(flat)
    return {"horizontal": horizontal, "vertical": last_length(vert) if vert else horizontal,
            "geographic": geographic}


def _crs_units(meta: dict[str, Any]) -> dict[str, Any] | None:
    """The units a LAS file's CRS (``meta`` from :func:`_las_crs`) names, as
    :func:`wkt_units` gives them; None where it names none."""
    if meta.get("crs"):
        u = wkt_units(meta["crs"])
        return u if u["geographic"] or u["horizontal"] or u["vertical"] else None
    codes = meta.get("_geokeys") or {}
    if codes.get(1024) == 2:  # the model type: geographic (latitude, longitude)
        return {"horizontal": None, "vertical": None, "geographic": True}
    if 3076 in codes or 4099 in codes:  # ProjLinearUnitsGeoKey, VerticalUnitsGeoKey
        def unit(code: int | None) -> tuple[str, float] | None:
            if code is None:
                return None
            return _EPSG_UNITS.get(int(code), (f"EPSG unit {code}", math.nan))
        h = unit(codes.get(3076))
        return {"horizontal": h, "vertical": unit(codes.get(4099)) or h, "geographic": False}
    return None


def _to_metres(path: Path, pc: PointCloud, units: str | float | None, scale: float | None) -> None:
    """Scales ``pc`` to metres as :func:`read`'s ``units`` asks, or refuses
    a file whose CRS is in other units."""
    # the units asked for win over the CRS's, which is then not parsed
    crs = _crs_units(pc.meta) if scale is None else None
    pc.meta.pop("_geokeys", None)
    if scale is not None:
        if scale != 1.0:
            pc.xyz *= scale
            pc.meta["units"] = {"horizontal": str(units), "vertical": str(units), "to_metres": (scale,) * 3}
        return
    if crs is None:
        return
    fix = "reproject the file to a projected CRS in metres (e.g. its UTM zone, with PDAL or CloudCompare)"
    if crs["geographic"]:
        raise ValueError(f"{path}: its CRS is geographic: x and y are degrees of longitude and latitude, not metres; "
                         f"{fix}")
    h, v = crs["horizontal"] or ("metre", 1.0), crs["vertical"] or crs["horizontal"] or ("metre", 1.0)
    if not (math.isfinite(h[1]) and math.isfinite(v[1])):
        name = h[0] if not math.isfinite(h[1]) else v[0]
        raise ValueError(f"{path}: its CRS gives coordinates in {name}, a unit vdt does not know; pass units= "
                         f"metres per unit, or {fix}")
    if abs(h[1] - 1.0) < 1e-9 and abs(v[1] - 1.0) < 1e-9:
        return
    if units is None:
        what = h[0] if abs(v[1] - h[1]) < 1e-12 else f"{h[0]} (x, y) and {v[0]} (z)"
        raise ValueError(f"{path}: its CRS gives coordinates in {what}, and vdt measures in metres. Read it with "
                         "units='crs' to convert them (vdt.read(path, units='crs'), measure_plot(path, units='crs'), "
                         f"or `vdt measure --units crs`), or {fix}")
    pc.xyz[:, :2] *= h[1]
    pc.xyz[:, 2] *= v[1]
    pc.meta["units"] = {"horizontal": h[0], "vertical": v[0], "to_metres": (h[1], h[1], v[1])}


# -- LAS / LAZ ----------------------------------------------------------------
def _read_las(path: Path, columns: Sequence[str] | None, chunk_size: int, progress: bool | None) -> PointCloud:
    import laspy

    fmt = path.suffix.lower()[1:]
    try:
        reader = laspy.open(path)
    except Exception as e:  # laspy raises several types for damaged or foreign files
        raise ValueError(
            f"{path}: not a valid LAS/LAZ file ({e}); check it was written as {fmt.upper()} and copied whole"
        ) from e
    with reader:
        h = reader.header
        n = int(h.point_count)
        if n == 0:
            raise ValueError(f"{path}: contains no points (the LAS header says 0)")
        pf = h.point_format
        dims = list(pf.dimension_names)
        extras = list(pf.extra_dimension_names)
        default = [d for d in LAS_ATTRIBUTES if d in dims] + extras
        wanted = default if columns is None else list(columns)
        unknown = [c for c in wanted if c not in dims]
        if unknown:
            raise ValueError(
                f"{path}: no column {', '.join(map(repr, unknown))}; available: {', '.join(dims)}"
            )
        if not h.are_points_compressed:
            # An uncompressed file's size tells the whole-record count before
            # decoding anything, so a cut file is reported exactly.
            avail = max(0, path.stat().st_size - h.offset_to_point_data) // pf.size
            if avail < n:
                raise ValueError(
                    f"{path}: truncated: header says {n} points, found {avail}; the file was cut short, copy it again"
                )
        # One float64 allocation of the final size: a chunked read then holds
        # only this plus one chunk, not the whole file's records twice.
        xyz = np.empty((n, 3), dtype=np.float64)
        attrs: dict[str, npt.NDArray[Any]] = {}
        n_chunks = math.ceil(n / chunk_size)
        show = (sys.stderr.isatty() and n_chunks > _PROGRESS_MIN_CHUNKS) if progress is None else bool(progress)
        bar = None
        if show:
            from tqdm import tqdm

            bar = tqdm(total=n, unit="pt", unit_scale=True, desc=path.name, file=sys.stderr)
        done = 0
        try:
            for chunk in reader.chunk_iterator(chunk_size):
                k = len(chunk)
                if done + k > n:
                    raise ValueError(f"{path}: header says {n} points but the file holds more; the header is damaged")
                xyz[done : done + k, 0] = chunk.x
                xyz[done : done + k, 1] = chunk.y
                xyz[done : done + k, 2] = chunk.z
                for name in wanted:
                    v = np.asarray(chunk[name])
                    if name not in attrs:
                        attrs[name] = np.empty((n,) + v.shape[1:], dtype=v.dtype)
                    attrs[name][done : done + k] = v
                done += k
                if bar is not None:
                    bar.update(k)
        except ValueError as e:
            if str(path) in str(e):
                raise
            raise _truncated(path, n, done, e) from e
        except Exception as e:  # lazrs reports a cut stream as an IoError
            raise _truncated(path, n, done, e) from e
        finally:
            if bar is not None:
                bar.close()
        if done < n:
            raise _truncated(path, n, done, None)
        meta: dict[str, Any] = {
            "source": str(path),
            "format": fmt,
            "offsets": tuple(float(v) for v in h.offsets),
            "scales": tuple(float(v) for v in h.scales),
            "point_format": int(pf.id),
            "version": str(h.version),
        }
        meta.update(_las_crs(h))
    return PointCloud(xyz, attrs, meta)


def _truncated(path: Path, n: int, found: int, e: Exception | None) -> ValueError:
    why = f" ({e})" if e is not None else ""
    return ValueError(
        f"{path}: truncated: header says {n} points, found {found}{why}; the file was cut short or is "
        "damaged, copy it again"
    )


def _las_crs(h: Any) -> dict[str, Any]:
    """The CRS as WKT (or None), read from the VLRs without requiring pyproj."""
    from laspy.vlrs.known import GeoKeyDirectoryVlr, WktCoordinateSystemVlr

    vlrs = list(h.vlrs) + list(h.evlrs or [])
    for v in vlrs:
        if isinstance(v, WktCoordinateSystemVlr) and v.string.strip("\x00 "):
            return {"crs": v.string.rstrip("\x00")}
    for v in vlrs:
        if isinstance(v, GeoKeyDirectoryVlr):
            try:
                crs = h.parse_crs()
                if crs is not None:
                    return {"crs": crs.to_wkt()}
            except Exception:  # pyproj absent or keys it cannot map
                pass
            # 3072 ProjectedCSTypeGeoKey, 2048 GeographicTypeGeoKey (GeoTIFF spec)
            codes = {k.id: k.value_offset for k in v.geo_keys}
            epsg = codes.get(3072) or codes.get(2048)
            # the keys stay for the units (read drops them): 1024 GTModelTypeGeoKey,
            # 3076 ProjLinearUnitsGeoKey, 4099 VerticalUnitsGeoKey
            return {"crs": None, "crs_epsg": int(epsg) if epsg and epsg != 32767 else None,
                    "_geokeys": {k: codes[k] for k in (1024, 3076, 4099) if k in codes}}
    return {"crs": None}


# -- PLY ----------------------------------------------------------------------
_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip


def _read_ply(path: Path, columns: Sequence[str] | None) -> PointCloud:
    with open(path, "rb") as f:
        if f.readline().strip() != b"ply":
            raise ValueError(f"{path}: not a valid PLY file (it does not start with 'ply'); check its format")
        fmt = None
        elements: list[tuple[str, int, list[tuple[str, str | None]]]] = []
        header_lines = 1
        while True:
            raw = f.readline()
            header_lines += 1
            if not raw:
                raise ValueError(f"{path}: not a valid PLY file (no 'end_header' line); the file is cut or damaged")
            tok = raw.decode("ascii", "replace").split()
            if not tok or tok[0] in ("comment", "obj_info"):
                continue
            if tok[0] == "end_header":
                break
            try:
                if tok[0] == "format":
                    fmt = tok[1]
                elif tok[0] == "element":
                    elements.append((tok[1], int(tok[2]), []))
                elif tok[0] == "property":
                    if tok[1] == "list":
                        elements[-1][2].append((tok[4], None))  # lists (faces) are skipped, not kept
                    else:
                        elements[-1][2].append((tok[2], _PLY_TYPES[tok[1]]))
                else:
                    raise ValueError(f"unknown header keyword {tok[0]!r}")
            except (IndexError, KeyError, ValueError) as e:
                raise ValueError(
                    f"{path}: not a valid PLY file (header line {header_lines}: {raw.strip()!r}: {e})"
                ) from e
        data_start = f.tell()
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise ValueError(f"{path}: not a valid PLY file (format {fmt!r}; expected ascii or binary_little/big_endian)")
    names = [e[0] for e in elements]
    if "vertex" not in names:
        raise ValueError(f"{path}: PLY file has no 'vertex' element (elements: {', '.join(names) or 'none'})")
    iv = names.index("vertex")
    _, n, props = elements[iv]
    pnames = [p[0] for p in props]
    if not {"x", "y", "z"} <= set(pnames):
        raise ValueError(f"{path}: the PLY vertex element has no x, y, z properties (it has {', '.join(pnames)})")
    if n == 0:
        raise ValueError(f"{path}: contains no points (the PLY header says 0 vertices)")

    if fmt == "ascii":
        # Each element instance is one line, so the vertices start after the
        # header and the lines of any elements declared before them.
        skip = header_lines + sum(e[1] for e in elements[:iv])
        # A list property makes the line length vary; scalars come first or the
        # vertex line cannot be split without knowing the list lengths.
        if any(t is None for _, t in props):
            raise ValueError(f"{path}: PLY vertex element with list properties is not supported")
        rows = _ply_ascii_rows(path, skip, n, len(props))
        data = {p: rows[:, i].astype(t) for i, (p, t) in enumerate(props)}
    else:
        if any(t is None for e in elements[: iv + 1] for _, t in e[2]):
            raise ValueError(
                f"{path}: binary PLY with list properties before or in the vertex element is not supported; "
                "re-save it with the vertex element first"
            )
        end = "<" if fmt == "binary_little_endian" else ">"
        dt = np.dtype([(p, end + t) for p, t in props])  # type: ignore[operator]
        before = sum(c * np.dtype([(p, end + t) for p, t in ps]).itemsize for _, c, ps in elements[:iv])  # type: ignore[operator]
        offset = data_start + before
        avail = max(0, path.stat().st_size - offset) // dt.itemsize
        if avail < n:
            raise ValueError(
                f"{path}: truncated: header says {n} points, found {avail}; the file was cut short, copy it again"
            )
        rec = np.fromfile(path, dtype=dt, count=n, offset=offset)
        # Native byte order so downstream numpy/Rust code need not care.
        data = {p: rec[p].astype(rec.dtype[p].newbyteorder("=")) for p in pnames}
    xyz = np.c_[data["x"], data["y"], data["z"]].astype(np.float64)
    attrs = {p: v for p, v in data.items() if p not in ("x", "y", "z")}
    return PointCloud(xyz, _select(path, attrs, columns), {"source": str(path), "format": "ply", "ply_format": fmt})


def _ply_ascii_rows(path: Path, skip: int, n: int, width: int) -> npt.NDArray[np.float64]:
    out = np.empty((n, width), dtype=np.float64)
    i = 0
    with open(path, encoding="ascii", errors="replace") as f:
        for _ in range(skip):
            f.readline()
        for lineno, line in enumerate(f, start=skip + 1):
            if i == n:
                break
            tok = line.split()
            if not tok:
                continue
            if len(tok) < width:
                raise ValueError(f"{path}: line {lineno} has {len(tok)} values, expected {width}; fix or remove it")
            try:
                out[i] = [float(t) for t in tok[:width]]
            except ValueError as e:
                raise ValueError(f"{path}: line {lineno}: {e}; fix or remove it") from e
            i += 1
    if i < n:
        raise ValueError(f"{path}: truncated: header says {n} points, found {i}; the file was cut short, copy it again")
    return out


# -- text ---------------------------------------------------------------------
def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


# Correctly rounded float parsing, so text round-trips are exact: pandas < 3's
# default "high" precision can be one ulp off; pandas 3 is exact by default
# and deprecates the argument.
_precise: dict[str, Any] = {}


def _data_lines(path: Path, first: int) -> Iterator[tuple[int, str]]:
    """(line number, text) of the non-blank lines from line ``first`` on (1-based)."""
    with open(path, encoding="utf-8", errors="replace") as f:
        for lineno, line in enumerate(f, start=1):
            if lineno >= first and line.strip():
                yield lineno, line


def _read_text(path: Path, columns: Sequence[str] | None) -> PointCloud:
    import pandas as pd

    if int(pd.__version__.split(".")[0]) < 3:
        _precise["float_precision"] = "round_trip"
    with open(path, "rb") as f:
        head = f.read(4096)
    if b"\x00" in head:
        raise ValueError(f"{path}: not a valid text point file (it holds binary data); check its format")
    lines = _data_lines(path, 1)
    first = next(lines, None)
    if first is None:
        raise ValueError(f"{path}: empty file (only blank lines), no points to read")
    line1, text1 = first
    sep = "," if "," in text1 else ";" if ";" in text1 else None
    split = (lambda s: [t.strip() for t in s.split(sep)]) if sep else str.split
    tok = split(text1)
    count: int | None = None
    names: list[str] | None = None
    start = line1
    if len(tok) == 1 and re.fullmatch(r"\d+", tok[0]):
        count, start = int(tok[0]), line1 + 1  # .pts: the first line is the point count
    elif not all(_is_number(t) for t in tok):
        names = [t.strip("\"'").lstrip("/#").strip() for t in tok]
        start = line1 + 1
    body = next(_data_lines(path, start), None)
    if body is None:
        raise ValueError(f"{path}: contains no points (only {'a header' if names else 'a count'} line)")
    width = len(split(body[1]))
    if width < 3:
        raise ValueError(f"{path}: line {body[0]} has {width} values, expected at least 3 (x y z); fix the file")
    try:
        df = pd.read_csv(
            path,
            sep=sep if sep else r"\s+",
            header=None,
            skiprows=start - 1,
            skipinitialspace=True,
            skip_blank_lines=True,
            engine="c",
            **_precise,
        )
    except pd.errors.ParserError as e:
        m = re.search(r"Expected (\d+) fields in line (\d+), saw (\d+)", str(e))
        if m:
            lineno = _locate(path, start, lambda t: len(split(t)) != width)
            raise ValueError(
                f"{path}: line {lineno} has {len(split(_line(path, lineno)))} values, expected {width} "
                "like the first data line; fix or remove it"
            ) from e
        raise ValueError(f"{path}: not a valid text point file ({e})") from e
    except (UnicodeDecodeError, pd.errors.EmptyDataError) as e:
        raise ValueError(f"{path}: not a valid text point file ({e})") from e
    ncol = df.shape[1]
    if names is not None and len(names) != ncol:
        raise ValueError(f"{path}: the header names {len(names)} columns but the data has {ncol}; fix the header")
    cols = names if names is not None else ["x", "y", "z"] + [f"col{i}" for i in range(3, ncol)]
    lower = [c.lower() for c in cols]
    ixyz = [lower.index(a) for a in "xyz"] if all(a in lower for a in "xyz") else [0, 1, 2]
    for i in ixyz:
        if not pd.api.types.is_numeric_dtype(df[i]):
            bad = _locate(path, start, lambda t, i=i: not _is_number(split(t)[i]) if len(split(t)) > i else True)
            raise ValueError(f"{path}: line {bad}: {cols[i]} is not a number ({_line(path, bad).strip()!r})")
    xyz = df[ixyz].to_numpy(dtype=np.float64)
    # Short lines are padded with NaN by pandas; tell them apart from a NaN
    # written in the file so the error says what is really wrong.
    short = np.flatnonzero(df.isna().to_numpy().any(axis=1))
    if len(short):
        todo = set(short.tolist())
        for j, (lineno, t) in enumerate(_data_lines(path, start)):
            if j in todo and len(split(t)) < ncol:
                m = len(split(t))
                raise ValueError(
                    f"{path}: line {lineno} has {m} values, expected {'at least 3' if m < 3 else ncol}; "
                    "fix or remove it"
                )
            if j >= short[-1]:
                break
    attrs: dict[str, npt.NDArray[Any]] = {}
    dropped = []
    for i, c in enumerate(cols):
        if i in ixyz:
            continue
        if pd.api.types.is_numeric_dtype(df[i]):
            attrs[c] = df[i].to_numpy()
        else:
            dropped.append(c)
    if count is not None and count != len(xyz):
        raise ValueError(
            f"{path}: truncated: header says {count} points, found {len(xyz)}; the file was cut short, copy it again"
        )
    meta: dict[str, Any] = {
        "source": str(path),
        "format": "text",
        "columns": cols,
        "_lines": lambda k: _nth(path, start, k)[0],
    }
    if dropped:
        meta["dropped_columns"] = dropped
    return PointCloud(xyz, _select(path, attrs, columns), meta)


def _locate(path: Path, start: int, bad: Any) -> int:
    for lineno, t in _data_lines(path, start):
        if bad(t):
            return lineno
    return start  # pragma: no cover - pandas saw a problem we could not find


def _line(path: Path, lineno: int) -> str:
    return next(t for k, t in _data_lines(path, lineno))


def _nth(path: Path, start: int, k: int) -> tuple[int, str]:
    """The k-th (0-based) data line from ``start``: what pandas' row k came from."""
    for j, (lineno, t) in enumerate(_data_lines(path, start)):
        if j == k:
            return lineno, t
    raise IndexError(k)  # pragma: no cover


# -- NumPy --------------------------------------------------------------------
def _read_npy(path: Path, columns: Sequence[str] | None) -> PointCloud:
    fmt = np.lib.format
    try:
        with open(path, "rb") as f:
            version = fmt.read_magic(f)
            shape, fortran, dtype = (
                fmt.read_array_header_1_0(f) if version == (1, 0) else fmt.read_array_header_2_0(f)
            )
            offset = f.tell()
    except Exception as e:  # numpy raises ValueError or EOFError on foreign bytes
        raise ValueError(f"{path}: not a valid .npy file ({e}); save it with numpy.save") from e
    if dtype.hasobject:
        raise ValueError(f"{path}: .npy holds Python objects; save a numeric or structured array instead")
    n = int(shape[0]) if shape else 0
    row = int(np.prod(shape[1:], dtype=np.int64)) * dtype.itemsize
    avail = (path.stat().st_size - offset) // row if row else n
    if avail < n:
        raise ValueError(f"{path}: truncated: header says {n} points, found {avail}; the file was cut short, save it again")
    a = np.load(path, mmap_mode="r", allow_pickle=False)
    meta = {"source": str(path), "format": "npy"}
    if dtype.names:
        lower = {nm.lower(): nm for nm in dtype.names}
        if a.ndim != 1 or not all(c in lower for c in "xyz"):
            raise ValueError(
                f"{path}: structured .npy needs a 1-D array with x, y, z fields, got shape {a.shape} "
                f"and fields {', '.join(dtype.names)}"
            )
        xyz = np.c_[a[lower["x"]], a[lower["y"]], a[lower["z"]]].astype(np.float64)
        attrs = {nm: np.array(a[nm]) for nm in dtype.names if nm.lower() not in ("x", "y", "z")}
    else:
        if a.ndim != 2 or a.shape[1] < 3 or not np.issubdtype(a.dtype, np.number):
            raise ValueError(
                f"{path}: .npy must be an (n, 3+) numeric array (x, y, z first) or have x, y, z fields; "
                f"got shape {a.shape} of {a.dtype}"
            )
        xyz = np.array(a[:, :3], dtype=np.float64)
        attrs = {f"col{i}": np.array(a[:, i]) for i in range(3, a.shape[1])}
    if n == 0:
        raise ValueError(f"{path}: contains no points (the array is empty)")
    return PointCloud(xyz, _select(path, attrs, columns), meta)
