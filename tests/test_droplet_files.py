"""CFD droplet files as scenes, written with the real libraries (csv, VTK, h5py) the way
ParaView and solvers write them, read back through scene files and the CLI."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from scenes import InputError, io
from scenes.droplet_files import read
from tests.conftest import run_cli

RNG = np.random.default_rng(7)
N = 120
# a little spray in front of the default camera of the template scene below, in millimetres
CENTERS_MM = np.column_stack([RNG.uniform(-300, 300, N), RNG.uniform(50, 400, N),
                              RNG.uniform(-200, 200, N)])
DIAMETERS_MM = RNG.uniform(4, 12, N)

SCENE = """name = "cfd"
[camera]
position = [0.0, 0.3, 2.0]
target = [0.0, 0.2, 0.0]
fov_y_deg = 40.0
resolution = [96, 54]
[droplets]
file = "{file}"
{extra}
"""


def write_csv(path, header=("Points:0", "Points:1", "Points:2", "Diameter")):
    with open(path, "w", newline="") as f:          # ParaView's export: quoted header
        w = csv.writer(f, quoting=csv.QUOTE_NONNUMERIC)
        w.writerow(header)
        for c, d in zip(CENTERS_MM, DIAMETERS_MM):
            w.writerow([*c, d])


def _vtk_points():
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonCore import vtkPoints
    pts = vtkPoints()
    pts.SetData(numpy_to_vtk(CENTERS_MM.copy()))
    arr = numpy_to_vtk(DIAMETERS_MM.copy())
    arr.SetName("diameter")
    return pts, arr


def _vtk_write(writer, path, data):
    w = writer()
    w.SetFileName(str(path))
    w.SetInputData(data)
    assert w.Write() == 1


def write_vtp(path):
    from vtkmodules.vtkCommonDataModel import vtkPolyData
    from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter
    pts, arr = _vtk_points()
    pd = vtkPolyData()
    pd.SetPoints(pts)
    pd.GetPointData().AddArray(arr)
    _vtk_write(vtkXMLPolyDataWriter, path, pd)


def write_vtu(path, legacy=False):
    from vtkmodules.vtkCommonDataModel import vtkUnstructuredGrid
    from vtkmodules.vtkIOLegacy import vtkUnstructuredGridWriter
    from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridWriter
    pts, arr = _vtk_points()
    ug = vtkUnstructuredGrid()
    ug.SetPoints(pts)
    ug.GetPointData().AddArray(arr)
    _vtk_write(vtkUnstructuredGridWriter if legacy else vtkXMLUnstructuredGridWriter, path, ug)


def write_h5(path):
    import h5py
    with h5py.File(path, "w") as f:
        g = f.create_group("lagrangian")
        g["position"] = CENTERS_MM
        g["d"] = DIAMETERS_MM


def check_droplets(d):
    assert len(d) == N
    assert np.allclose(d.centers, CENTERS_MM * 1e-3, rtol=1e-6)
    assert np.allclose(d.radii, DIAMETERS_MM * 0.5e-3, rtol=1e-6)


@pytest.mark.parametrize("suffix, writer, extra", [
    (".csv", write_csv, ""),
    (".vtp", write_vtp, ""),
    (".vtu", write_vtu, ""),
    (".vtk", lambda p: write_vtu(p, legacy=True), ""),
    (".h5", write_h5, 'points_columns = ["lagrangian/position"]\ndiameter_column = "d"'),
])
def test_each_format_reads_back_through_a_scene_file(tmp_path, suffix, writer, extra):
    writer(tmp_path / f"spray{suffix}")
    toml = tmp_path / "scene.toml"
    toml.write_text(SCENE.format(file=f"spray{suffix}",
                                 extra='length_unit = "mm"\n' + extra))
    check_droplets(io.load(toml).droplets)


def test_csv_columns_found_by_name_and_overridden(tmp_path):
    write_csv(tmp_path / "a.csv", header=("X", "Y", "Z", "RADIUS"))
    d = read(tmp_path / "a.csv", {"length_unit": "mm"})
    assert np.allclose(d.radii, DIAMETERS_MM * 1e-3, rtol=1e-6)     # a radius this time
    write_csv(tmp_path / "b.csv", header=("px", "py", "pz", "size"))
    with pytest.raises(InputError) as e:
        read(tmp_path / "b.csv")
    assert e.value.field == "droplets.points_columns" and "px" in e.value.message
    with pytest.raises(InputError) as e:
        read(tmp_path / "b.csv", {"points_columns": ["px", "py", "pz"]})
    assert e.value.field == "droplets.radius_column"
    d = read(tmp_path / "b.csv", {"points_columns": ["px", "py", "pz"], "diameter_column": "SIZE",
                                  "length_unit": "mm"})
    check_droplets(d)


@pytest.mark.parametrize("body, field, words", [
    ("", "droplets.file", "empty"),
    ('"x","y","z","radius"\n', "droplets.file", "no droplets"),
    ('"x","y","z","radius"\n1,2,3,0.1\n1,2,nan,0.1\n', "droplets.file", "non-finite"),
    ('"x","y","z","radius"\n1,2,3,0.1\n1,2,oops,0.1\n', "droplets.file", "line 3"),
    ('"x","y","radius"\n1,2,0.1\n', "droplets.points_columns", "x/y/z"),
])
def test_bad_csv_files_are_one_line_errors_through_the_cli(tmp_path, body, field, words):
    (tmp_path / "s.csv").write_text(body)
    (tmp_path / "scene.toml").write_text(SCENE.format(file="s.csv", extra=""))
    p = run_cli("run", tmp_path / "scene.toml", "--no-gt", "--backend", "gl-impostor",
                "--results", tmp_path / "r")
    assert p.returncode == 2, p.stderr
    assert p.stderr.startswith(f"error: {field}:") and words in p.stderr, p.stderr
    assert p.stderr.count("\n") == 1 and "Traceback" not in p.stderr


def test_bad_options_name_their_key(tmp_path):
    write_csv(tmp_path / "a.csv")
    for extra, field in (('length_unit = "inch"', "droplets.length_unit"),
                         ('radius_column = "r"\ndiameter_column = "d"', "droplets.diameter_column"),
                         ("points_columns = [\"x\", \"y\"]", "droplets.points_columns"),
                         ('radius_column = "nope"', "droplets.radius_column")):
        (tmp_path / "scene.toml").write_text(SCENE.format(file="a.csv", extra=extra))
        with pytest.raises(InputError) as e:
            io.load(tmp_path / "scene.toml")
        assert e.value.field == field, (extra, e.value)


def write_vti(path, vof, spacing, origin, name="alpha.water"):
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonDataModel import vtkImageData
    from vtkmodules.vtkIOXML import vtkXMLImageDataWriter
    img = vtkImageData()
    nx, ny, nz = vof.shape
    img.SetDimensions(nx + 1, ny + 1, nz + 1)           # points: cells + 1
    img.SetSpacing(*spacing)
    img.SetOrigin(*origin)
    arr = numpy_to_vtk(np.ascontiguousarray(vof.transpose(2, 1, 0)).ravel())  # x fastest
    arr.SetName(name)
    img.GetCellData().AddArray(arr)
    _vtk_write(vtkXMLImageDataWriter, path, img)


def test_a_vof_image_yields_the_droplets_the_rule_says(tmp_path):
    """Isolated cells above the threshold become droplets at their centres with volume
    VoF x cell volume; a resolved blob (cells with liquid neighbours) and cells below the
    threshold do not."""
    shape, h, origin = (12, 10, 8), (0.01, 0.02, 0.015), (-0.06, 0.0, -0.05)
    vof = np.zeros(shape)
    vof[1:4, 1:4, 1:4] = 0.9                       # resolved liquid
    planted = {(8, 2, 2): 0.3, (10, 7, 5): 0.12, (6, 8, 6): 0.6}
    for ijk, v in planted.items():
        vof[ijk] = v
    vof[5, 5, 1] = 0.01                            # below the threshold
    write_vti(tmp_path / "field.vti", vof, h, origin)
    (tmp_path / "scene.toml").write_text(SCENE.format(file="field.vti", extra=""))
    d = io.load(tmp_path / "scene.toml").droplets
    assert len(d) == len(planted)
    cell = np.prod(h)
    want = {tuple(np.round(np.array(origin) + (np.array(ijk) + 0.5) * h, 6)):
            np.cbrt(3 * v * cell / (4 * np.pi)) for ijk, v in planted.items()}
    got = {tuple(np.round(c.astype(np.float64), 6)): r for c, r in zip(d.centers, d.radii)}
    assert set(got) == set(want)
    for k in want:
        assert got[k] == pytest.approx(want[k], rel=1e-6)
    # a name the reader cannot guess: say which to set
    write_vti(tmp_path / "two.vti", vof, h, origin, name="field0")
    (tmp_path / "scene.toml").write_text(SCENE.format(file="two.vti", extra=""))
    assert len(io.load(tmp_path / "scene.toml").droplets) == 3       # the only array
    (tmp_path / "scene.toml").write_text(SCENE.format(file="two.vti",
                                                      extra='vof_array = "alpha"'))
    with pytest.raises(InputError) as e:
        io.load(tmp_path / "scene.toml")
    assert e.value.field == "droplets.vof_array" and "field0" in e.value.message


@pytest.mark.gl
def test_csv_vtp_and_hdf5_scenes_run_and_sweep(tmp_path):
    """The user's path: a scene file naming a CFD export, through `run` and `sweep`."""
    files = {"csv": (write_csv, ""), "vtp": (write_vtp, ""),
             "h5": (write_h5, 'points_columns = ["position"]\ndiameter_column = "d"')}
    ids = set()
    for suffix, (writer, extra) in files.items():
        writer(tmp_path / f"spray.{suffix}")
        toml = tmp_path / f"{suffix}.toml"
        toml.write_text(SCENE.format(file=f"spray.{suffix}", extra='length_unit = "mm"\n' + extra))
        p = run_cli("run", toml, "--no-gt", "--backend", "gl-impostor", "--results",
                    tmp_path / "r", "--name", suffix)
        assert p.returncode == 0, p.stderr
        s = json.loads((tmp_path / "r" / suffix / "summary.json").read_text())
        e = s["point"]["entries"]["gl-impostor"]
        assert e["status"] == "ok" and e["scene"]["droplets"] == N
        ids.add(s["scene"]["id"].rsplit("-", 1)[1])
        img = np.load(tmp_path / "r" / suffix / "gl-impostor" / "coverage.npy")
        assert img.sum() > 0                                       # droplets in view
    assert len(ids) == 1           # the same droplets, whichever file they came from
    for suffix in files:
        p = run_cli("sweep", tmp_path / f"{suffix}.toml", "--no-gt", "--backend", "gl-impostor",
                    "--grid", "supersample=1,2", "--results", tmp_path / "r", "--name",
                    f"sw-{suffix}")
        assert p.returncode == 0, p.stderr
        sw = json.loads((tmp_path / "r" / f"sw-{suffix}" / "sweep.json").read_text())
        assert [pt["entries"]["gl-impostor"]["status"] for pt in sw["points"]] == ["ok", "ok"]
        assert all(pt["entries"]["gl-impostor"]["scene"]["droplets"] == N for pt in sw["points"])


def test_a_vof_rectilinear_grid_uses_its_own_cell_sizes(tmp_path):
    """.vtr: cells of different widths; a droplet's volume is VoF x its own cell's volume."""
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonDataModel import vtkRectilinearGrid
    from vtkmodules.vtkIOXML import vtkXMLRectilinearGridWriter
    xs = np.cumsum(np.r_[0.0, np.linspace(0.005, 0.02, 10)]) - 0.05    # widening cells
    ys, zs = np.linspace(0.0, 0.12, 7), np.linspace(-0.05, 0.05, 6)
    vof = np.zeros((len(xs) - 1, len(ys) - 1, len(zs) - 1))
    planted = {(1, 1, 1): 0.4, (8, 4, 3): 0.25}
    for ijk, v in planted.items():
        vof[ijk] = v
    g = vtkRectilinearGrid()
    g.SetDimensions(len(xs), len(ys), len(zs))
    for setter, c in ((g.SetXCoordinates, xs), (g.SetYCoordinates, ys), (g.SetZCoordinates, zs)):
        setter(numpy_to_vtk(c.copy(), deep=True))
    arr = numpy_to_vtk(np.ascontiguousarray(vof.transpose(2, 1, 0)).ravel(), deep=True)
    arr.SetName("vof")
    g.GetCellData().AddArray(arr)
    _vtk_write(vtkXMLRectilinearGridWriter, tmp_path / "f.vtr", g)
    d = read(tmp_path / "f.vtr")
    assert len(d) == 2
    for (i, j, k), v in planted.items():
        c = [(xs[i] + xs[i + 1]) / 2, (ys[j] + ys[j + 1]) / 2, (zs[k] + zs[k + 1]) / 2]
        vol = (xs[i + 1] - xs[i]) * (ys[j + 1] - ys[j]) * (zs[k + 1] - zs[k])
        n = int(np.argmin(np.linalg.norm(d.centers - np.float32(c), axis=1)))
        assert np.allclose(d.centers[n], c, atol=1e-7)
        assert d.radii[n] == pytest.approx(np.cbrt(3 * v * vol / (4 * np.pi)), rel=1e-6)
