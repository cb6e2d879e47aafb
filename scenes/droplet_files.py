"""Droplets from the files CFD users have: `.npz` (centers, radii), ParaView's `.csv` export,
VTK point sets (`.vtp`, `.vtu`, legacy `.vtk`: points with a radius or diameter point array),
HDF5 (`.h5`, `.hdf5`), and a VoF volume fraction on a VTK image or rectilinear grid (`.vti`,
`.vtr`: droplets by the paper's rule, scenes.vof).

Columns (CSV), point arrays (VTK) and datasets (HDF5) are found by name, any case: positions
from `Points:0/1/2` or `x/y/z` (or one N x 3 array named points/positions/coordinates), size
from `radius` or `diameter`; `points_columns`, `radius_column`, `diameter_column` override
(HDF5: dataset paths), `vof_array` names the VoF array. `length_unit` (m, mm, um) scales files
not in metres. Every problem is one InputError naming the field."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from .errors import InputError
from .model import Droplets, _short

UNITS = {"m": 1.0, "mm": 1e-3, "um": 1e-6}
POINT_NAMES = (("points:0", "points:1", "points:2"), ("x", "y", "z"))
ARRAY_NAMES = ("points", "positions", "position", "coordinates", "centers", "centres")
SUFFIXES = (".npz", ".csv", ".vtp", ".vtu", ".vtk", ".h5", ".hdf5", ".vti", ".vtr")
KEYS = ("points_columns", "radius_column", "diameter_column", "length_unit", "vof_array",
        "vof_threshold")


def check_options(spec: dict) -> dict:
    """The [droplets] keys that say how to read the file, checked."""
    opts = {k: spec[k] for k in KEYS if k in spec}
    for k in ("radius_column", "diameter_column", "vof_array"):
        if k in opts and (not isinstance(opts[k], str) or not opts[k]):
            raise InputError(f"droplets.{k}", f"expected a column or array name, got "
                             f"{_short(opts[k])}")
    if "radius_column" in opts and "diameter_column" in opts:
        raise InputError("droplets.diameter_column", "give radius_column or diameter_column, "
                         "not both")
    pc = opts.get("points_columns")
    if pc is not None and (not isinstance(pc, list) or len(pc) not in (1, 3)
                           or not all(isinstance(x, str) and x for x in pc)):
        raise InputError("droplets.points_columns", "expected a list of 3 column names (or one "
                         f"N x 3 array), e.g. ['Points:0', 'Points:1', 'Points:2']; got "
                         f"{_short(pc)}")
    unit = opts.get("length_unit", "m")
    if unit not in UNITS:
        raise InputError("droplets.length_unit", f"must be one of {', '.join(UNITS)}; got "
                         f"{_short(unit)}")
    th = opts.get("vof_threshold", 0.05)
    if isinstance(th, bool) or not isinstance(th, (int, float)) or not 0 < th < 1:
        raise InputError("droplets.vof_threshold", f"must be a number in (0, 1), got "
                         f"{_short(th)}")
    return opts


def read(path: Path, opts: dict | None = None) -> Droplets:
    """The droplets of a file, in metres."""
    opts = check_options(opts or {})
    path = Path(path)
    if not path.is_file():
        raise InputError("droplets.file", f"no such file: {path}")
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise InputError("droplets.file", f"{path.name}: expected one of "
                         f"{', '.join(SUFFIXES)}")
    scale = UNITS[opts.get("length_unit", "m")]
    if suffix == ".npz":              # its arrays are checked as the scene's own (model.Droplets)
        d = Droplets(*_npz(path, opts))
        if not len(d):
            raise InputError("droplets.file", f"{path} holds no droplets")
        return d if scale == 1 else Droplets(d.centers * scale, d.radii * scale)
    if suffix in (".vti", ".vtr"):
        centers, radii = _vof(path, opts)
    else:
        reader = {".csv": _csv, ".h5": _hdf5, ".hdf5": _hdf5}.get(suffix, _vtk)
        centers, radii = reader(path, opts)
    centers, radii = np.asarray(centers, np.float64), np.asarray(radii, np.float64)
    if centers.ndim != 2 or centers.shape[1] != 3:
        raise InputError("droplets.points_columns", f"{path.name}: positions must be N x 3, "
                         f"got shape {centers.shape}")
    if radii.shape != (len(centers),):
        raise InputError("droplets.radius_column", f"{path.name}: {len(centers)} positions "
                         f"but sizes of shape {radii.shape}")
    if not len(radii):
        raise InputError("droplets.file", f"{path.name} holds no droplets")
    for what, a in (("position", centers), ("size", radii)):
        bad = ~np.isfinite(a).reshape(len(a), -1).all(axis=1)
        if bad.any():
            raise InputError("droplets.file", f"{path.name}: droplet {int(np.argmax(bad))} has "
                             f"a non-finite {what}")
    return Droplets(centers * scale, radii * scale)


def _size(named: dict, opts: dict, where: str):
    """Radius from a `radius`/`diameter` entry of `named` (name -> array loader), or the
    override; the field named in errors is the key the user would set."""
    lower = {k.lower(): k for k in named}
    for key, half in (("radius_column", False), ("diameter_column", True)):
        if key in opts:
            name = _find(opts[key], named, lower, f"droplets.{key}", where)
            return np.asarray(named[name](), np.float64) * (0.5 if half else 1.0)
    for want, half in (("radius", False), ("diameter", True)):
        if want in lower:
            return np.asarray(named[lower[want]](), np.float64) * (0.5 if half else 1.0)
    raise InputError("droplets.radius_column", f"{where} has no column named radius or "
                     f"diameter (it has: {_names(named)}); set radius_column or "
                     "diameter_column")


def _points(named: dict, opts: dict, where: str):
    lower = {k.lower(): k for k in named}
    if "points_columns" in opts:
        cols = [_find(c, named, lower, "droplets.points_columns", where)
                for c in opts["points_columns"]]
    else:
        cols = next((list(map(lower.get, trio)) for trio in POINT_NAMES
                     if all(c in lower for c in trio)), None)
        if cols is None:
            one = next((lower[n] for n in ARRAY_NAMES if n in lower), None)
            if one is None:
                raise InputError("droplets.points_columns", f"{where} has no Points:0/1/2 "
                                 f"or x/y/z columns (it has: {_names(named)}); set "
                                 "points_columns")
            cols = [one]
    arrays = [np.asarray(named[c](), np.float64) for c in cols]
    return arrays[0] if len(arrays) == 1 else np.stack(arrays, axis=-1)


def _find(name, named, lower, field, where):
    if name in named:
        return name
    if name.lower() in lower:
        return lower[name.lower()]
    raise InputError(field, f"{where} has no column {name!r} (it has: {_names(named)})")


def _names(named) -> str:
    names = list(named)
    return ", ".join(names[:12]) + (f", ... ({len(names)} in all)" if len(names) > 12 else "") \
        or "none"


# --- formats -------------------------------------------------------------------------------

def _npz(path, opts):
    try:
        z = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as e:
        raise InputError("droplets.file", f"{path} is not a readable .npz ({_short(str(e))})") \
            from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise InputError("droplets.file", f"{path} must be an .npz holding arrays 'centers' and "
                         "'radii' (np.savez), not a single array")
    with z:
        missing = [k for k in ("centers", "radii") if k not in z.files]
        if missing:
            raise InputError("droplets.file", f"{path} has no array {missing[0]!r} (it has: "
                             f"{', '.join(z.files) or 'none'})")
        try:
            return z["centers"], z["radii"]
        except (ValueError, OSError, EOFError) as e:
            raise InputError("droplets.file", f"{path} is damaged ({_short(str(e))})") from None


def _csv(path, opts):
    try:
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError) as e:
        raise InputError("droplets.file", f"{path} is not a readable CSV ({e})") from None
    if not rows:
        raise InputError("droplets.file", f"{path.name} is empty")
    header, body = [h.strip() for h in rows[0]], [r for r in rows[1:] if r]
    where = path.name

    def column(i):
        def load():
            try:
                return np.array([float(r[i]) for r in body])
            except (ValueError, IndexError):
                bad = next(n for n, r in enumerate(body) if not _is_number(r, i))
                raise InputError("droplets.file", f"{where} line {bad + 2}: column "
                                 f"{header[i]!r} is not a number") from None
        return load
    named = {h: column(i) for i, h in enumerate(header)}
    return _points(named, opts, where), _size(named, opts, where)


def _is_number(row, i) -> bool:
    try:
        float(row[i])
        return True
    except (ValueError, IndexError):
        return False


def _hdf5(path, opts):
    import h5py
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise InputError("droplets.file", f"{path} is not a readable HDF5 file ({e})") from None
    with f:
        named = {}

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                named[name] = obj
                named.setdefault(name.rsplit("/", 1)[-1], obj)     # by its own name too
        f.visititems(visit)
        loaders = {k: (lambda d=d: d[()]) for k, d in named.items()}
        for k in ("points_columns", "radius_column", "diameter_column"):
            for v in ([opts[k]] if isinstance(opts.get(k), str) else opts.get(k) or []):
                if v.strip("/") in loaders:
                    loaders[v] = loaders[v.strip("/")]
        return _points(loaders, opts, path.name), _size(loaders, opts, path.name)


def _vtk_read(path):
    """A VTK XML or legacy file -> its data object (vtk readers, no window needed)."""
    from vtkmodules.vtkIOLegacy import vtkGenericDataObjectReader
    from vtkmodules.vtkIOXML import (vtkXMLImageDataReader, vtkXMLPolyDataReader,
                                     vtkXMLRectilinearGridReader,
                                     vtkXMLUnstructuredGridReader)
    readers = {".vtp": vtkXMLPolyDataReader, ".vtu": vtkXMLUnstructuredGridReader,
               ".vti": vtkXMLImageDataReader, ".vtr": vtkXMLRectilinearGridReader,
               ".vtk": vtkGenericDataObjectReader}
    r = readers[path.suffix.lower()]()
    r.SetFileName(str(path))
    if hasattr(r, "CanReadFile") and not r.CanReadFile(str(path)):
        raise InputError("droplets.file", f"{path} is not a readable {path.suffix} file")
    r.Update()
    out = r.GetOutput()
    if out is None:
        raise InputError("droplets.file", f"{path} is not a readable {path.suffix} file")
    return out


def _vtk_arrays(data) -> dict:
    from vtkmodules.util.numpy_support import vtk_to_numpy
    out = {}
    for attr in (data.GetPointData(), data.GetCellData()):
        for i in range(attr.GetNumberOfArrays()):
            a = attr.GetAbstractArray(i)
            if a is not None and a.GetName() and hasattr(a, "GetNumberOfComponents"):
                out.setdefault(a.GetName(), lambda a=a: vtk_to_numpy(a))
    return out


def _vtk(path, opts):
    from vtkmodules.util.numpy_support import vtk_to_numpy
    data = _vtk_read(path)
    if not hasattr(data, "GetPoints") or data.GetPoints() is None:
        raise InputError("droplets.file", f"{path.name} holds no points")
    named = _vtk_arrays(data)
    pts = data.GetPoints().GetData()
    named.setdefault("Points", lambda: vtk_to_numpy(pts))
    if "points_columns" not in opts:
        opts = {**opts, "points_columns": ["Points"]}
    return _points(named, opts, path.name), _size(named, opts, path.name)


def _vof(path, opts):
    """A volume fraction on an image or rectilinear grid (cell data, or point data taken as
    voxels around the points) -> droplets by the paper's rule (scenes.vof.droplets_on_grid)."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from .vof import droplets_on_grid
    data = _vtk_read(path)
    name = opts.get("vof_array")
    cells, points = data.GetCellData(), data.GetPointData()
    arrays = {**{points.GetArrayName(i): ("point", i) for i in range(points.GetNumberOfArrays())},
              **{cells.GetArrayName(i): ("cell", i) for i in range(cells.GetNumberOfArrays())}}
    if name is None:
        cand = [n for n in arrays if n and ("vof" in n.lower() or "alpha" in n.lower()
                                           or "fraction" in n.lower())]
        if len(arrays) == 1:
            cand = list(arrays)
        if len(cand) != 1:
            raise InputError("droplets.vof_array", f"{path.name}: set vof_array to the volume "
                             f"fraction's name (arrays: {', '.join(map(str, arrays)) or 'none'})")
        name = cand[0]
    if name not in arrays:
        raise InputError("droplets.vof_array", f"{path.name} has no array {name!r} (arrays: "
                         f"{', '.join(map(str, arrays)) or 'none'})")
    where, i = arrays[name]
    vals = vtk_to_numpy((cells if where == "cell" else points).GetArray(i)).astype(np.float64)
    nx, ny, nz = data.GetDimensions()               # points per axis
    if where == "cell":
        if min(nx, ny, nz) < 2:
            raise InputError("droplets.file", f"{path.name}: a VoF field needs a 3D grid, got "
                             f"{nx} x {ny} x {nz} points")
        shape = (nz - 1, ny - 1, nx - 1)
        edges = _edges(data, (nx, ny, nz))
    else:
        shape = (nz, ny, nx)
        edges = [_voxel_edges(e) for e in _edges(data, (nx, ny, nz))]
    if vals.ndim != 1 or vals.size != np.prod(shape):
        raise InputError("droplets.vof_array", f"{path.name}: {name!r} must be one value per "
                         f"{where}, got shape {vals.shape}")
    vof = vals.reshape(shape).transpose(2, 1, 0)    # VTK order: x fastest -> [i, j, k]
    return droplets_on_grid(vof, edges, opts.get("vof_threshold", 0.05))


def _edges(data, dims):
    """Point coordinates along each axis (image: origin + spacing * i; rectilinear: given)."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    if hasattr(data, "GetXCoordinates"):
        return [vtk_to_numpy(c).astype(np.float64) for c in
                (data.GetXCoordinates(), data.GetYCoordinates(), data.GetZCoordinates())]
    o, s = data.GetOrigin(), data.GetSpacing()
    return [o[a] + s[a] * np.arange(dims[a]) for a in range(3)]


def _voxel_edges(p):
    """Cell edges around point coordinates p (midpoints; the ends extended by half a step)."""
    if len(p) == 1:
        return np.array([p[0] - 0.5, p[0] + 0.5])
    mid = 0.5 * (p[1:] + p[:-1])
    return np.concatenate([[p[0] - (mid[0] - p[0])], mid, [p[-1] + (p[-1] - mid[-1])]])
