"""The outputs opened by the real clients: ParaView (pvpython under xvfb-run) and Blender
headless (``blender -b --python-expr``), each reporting what it read as JSON.

Both are Debian packages (``.ci/run`` installs them where it runs as root: paraview,
python3-paraview, blender, xvfb); a test skips, saying which program is missing, where one is
absent. Known limits of Debian's builds, checked rather than hidden: ParaView 5.11 picks its
Xdmf3 reader for ``.xdmf``, which reads no HDF5 data there, so the XDMF index is opened with
the XDMF (2) reader, as pyvista does; Blender 3.4 is built without USD (the USD test skips
when ``bpy.app.build_options.usd`` is off). The USD cache is then imported by Blender 5 as a
Python module (PyPI's ``bpy``, the extra ``blender``, which pins numpy < 2: install it with
``pip install --no-deps bpy``; its audio module then fails to load, which the import does not
need), in a subprocess of this Python; that test skips where ``bpy`` is not installed.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from riverstudy import methods
from riverstudy.cli import main
from riverstudy.io.atomic import save_mesh
from riverstudy.io.particles import Frame, ParticleSequenceWriter, read_sequence
from riverstudy.io.vtk import index_path

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "workflows" / "config" / "tiny.yaml"
RADIUS = 0.01
FRAME_RATE = 20.0
COUNTS = (300, 320, 340)

pytestmark = pytest.mark.slow


def _need(*programs: str) -> None:
    missing = [program for program in programs if shutil.which(program) is None]
    if missing:
        pytest.skip(f"{', '.join(missing)} not installed (Debian: apt-get install paraview python3-paraview "
                    "blender xvfb; .ci/run does this as root)")


def _client_json(command: list[str], timeout: float = 300) -> dict:
    result = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
    lines = [line[len("RESULT "):] for line in result.stdout.splitlines() if line.startswith("RESULT ")]
    assert result.returncode == 0 and lines, f"{command[0]} failed ({result.returncode}):\n{result.stdout}\n{result.stderr}"
    return json.loads(lines[-1])


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    """A particle sequence (H5Part + its XDMF index), PLY points, a USD cache and surface meshes."""
    root = tmp_path_factory.mktemp("clients")
    rng = np.random.default_rng(0)
    sequence = root / "run.h5"
    with ParticleSequenceWriter(sequence, {}, RADIUS, FRAME_RATE) as writer:
        for index, count in enumerate(COUNTS):
            positions = rng.uniform([0, 0, 0], [0.3, 0.15, 0.08], (count, 3))
            writer.write(Frame(index / FRAME_RATE, positions, rng.normal(size=(count, 3)), np.full(count, 1000.0),
                               np.arange(count, dtype=np.int64)))
    for kind, out in (("points-ply", root / "ply"), ("surface-obj", root / "obj"), ("surface-ply", root / "mesh"),
                      ("points-usd", root / "points.usdc")):
        assert main(["export", "--config", str(TINY), "--input", str(sequence), "--kind", kind, "--out", str(out)]) == 0
    # method A's field as VTK image data, as the export stage writes it (--kind field-vti)
    p0 = rng.uniform([-0.05, -0.05, -0.05], [0.35, 0.2, 0.13], (200, 3))
    field = methods.deform_field([np.zeros((1, 3)) + 0.1], (p0, p0 + [0.0, 0.02, 0.0]),
                                 methods.FieldSettings.defaults(lattice_spacing=0.05))
    save_mesh(field.field_image(), root / "field.vti")
    return root


PARAVIEW_SCRIPT = r"""
import json, sys
from paraview.simple import *
root = sys.argv[1]
out = {}
xdmf = XDMFReader(FileNames=[root + "/run.xdmf"])
out["xdmf_times"] = list(xdmf.TimestepValues)
out["xdmf_points"], out["xdmf_velocity_components"] = [], []
for time in xdmf.TimestepValues:
    xdmf.UpdatePipeline(time)
    out["xdmf_points"].append(xdmf.GetDataInformation().GetNumberOfPoints())
    out["xdmf_velocity_components"].append(xdmf.PointData["velocity"].GetNumberOfComponents())
h5part = H5PartReader(FileName=root + "/run.h5")
h5part.UpdatePipeline(max(h5part.TimestepValues))
out["h5part_times"] = list(h5part.TimestepValues)
out["h5part_points_last"] = h5part.GetDataInformation().GetNumberOfPoints()
for name in ("obj/frame_00002.obj", "mesh/frame_00002.ply"):
    mesh = OpenDataFile(root + "/" + name)
    mesh.UpdatePipeline()
    out[name] = mesh.GetDataInformation().GetNumberOfCells()
field = OpenDataFile(root + "/field.vti")
field.UpdatePipeline()
out["field_points"] = field.GetDataInformation().GetNumberOfPoints()
out["field_displacement_components"] = field.PointData["displacement"].GetNumberOfComponents()
out["field_displacement_y_range"] = list(field.PointData["displacement"].GetRange(1))
print("RESULT " + json.dumps(out))
"""


def test_paraview_reads_the_particle_files_and_the_meshes(outputs):
    _need("pvpython", "xvfb-run")
    import pyvista as pv

    script = outputs / "paraview_check.py"
    script.write_text(PARAVIEW_SCRIPT)
    assert index_path(outputs / "run.h5").exists()
    read = _client_json(["xvfb-run", "-a", "pvpython", str(script), str(outputs)])
    times = [index / FRAME_RATE for index in range(len(COUNTS))]
    assert read["xdmf_times"] == pytest.approx(times) and read["h5part_times"] == pytest.approx(times)
    assert read["xdmf_points"] == list(COUNTS) and read["h5part_points_last"] == COUNTS[-1]
    assert read["xdmf_velocity_components"] == [3] * len(COUNTS)  # one vector, not vx vy vz
    for name in ("obj/frame_00002.obj", "mesh/frame_00002.ply"):
        assert read[name] == pv.read(outputs / name).n_cells > 0
    field = pv.read(outputs / "field.vti")
    assert read["field_points"] == field.n_points and read["field_displacement_components"] == 3
    assert read["field_displacement_y_range"] == pytest.approx([0.02, 0.02], abs=1e-8)  # the pure shift


BLENDER_SCRIPT = r"""
import bpy, glob, json, os, sys
root = sys.argv[sys.argv.index("--") + 1]
out = {"usd_built": bool(getattr(bpy.app.build_options, "usd", False))}
def imported(before):
    return [o for o in bpy.data.objects if o.name not in before]
counts = []
for path in sorted(glob.glob(os.path.join(root, "ply", "*.ply"))):
    before = {o.name for o in bpy.data.objects}
    bpy.ops.import_mesh.ply(filepath=path)
    counts.append(sum(len(o.data.vertices) for o in imported(before)))
out["ply_vertices"] = counts
before = {o.name for o in bpy.data.objects}
bpy.ops.wm.obj_import(filepath=os.path.join(root, "obj", "frame_00002.obj"))
out["obj_faces"] = sum(len(o.data.polygons) for o in imported(before))
if out["usd_built"]:
    bpy.ops.wm.usd_import(filepath=os.path.join(root, "points.usdc"))
    scene = bpy.context.scene
    out["usd_frames"] = [scene.frame_start, scene.frame_end]
print("RESULT " + json.dumps(out))
"""


@pytest.fixture(scope="module")
def blender_read(outputs) -> dict:
    _need("blender")
    return _client_json(["blender", "-b", "--factory-startup", "--python-expr", BLENDER_SCRIPT, "--", str(outputs)])


def test_blender_imports_the_ply_points_and_a_surface_mesh(outputs, blender_read):
    import pyvista as pv

    assert blender_read["ply_vertices"] == list(COUNTS)  # every frame, every particle
    # Blender's OBJ importer merges nothing: as many faces as the file's triangles
    assert blender_read["obj_faces"] == pv.read(outputs / "obj" / "frame_00002.obj").n_cells > 0


def test_blender_imports_the_usd_point_cache(blender_read):
    if not blender_read["usd_built"]:
        pytest.skip("Blender here is built without USD (bpy.app.build_options.usd is off): the USD point cache "
                    "is imported by bpy instead (test_blender_as_a_python_module_imports_the_usd_point_cache)")
    assert blender_read["usd_frames"] == [0, len(COUNTS) - 1]


BPY_SCRIPT = r"""
import bpy, json, sys
import numpy as np
path = sys.argv[1]
bpy.ops.wm.read_factory_settings(use_empty=True)
before = {o.name for o in bpy.data.objects}
result = bpy.ops.wm.usd_import(filepath=path)
scene = bpy.context.scene
new = [o for o in bpy.data.objects if o.name not in before]
out = {"version": bpy.app.version_string, "result": sorted(result), "types": [o.type for o in new],
       "frames": [scene.frame_start, scene.frame_end], "fps": scene.render.fps / scene.render.fps_base,
       "counts": [], "last_positions": None}
for frame in range(scene.frame_start, scene.frame_end + 1):
    scene.frame_set(frame)
    cloud = new[0].evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    out["counts"].append(len(cloud.points))
    positions = np.zeros(3 * len(cloud.points), dtype=np.float32)
    cloud.attributes["position"].data.foreach_get("vector", positions)
    out["last_positions"] = positions.reshape(-1, 3).tolist()
print("RESULT " + json.dumps(out))
"""


def test_blender_as_a_python_module_imports_the_usd_point_cache(outputs):
    """The USD cache read by Blender's own USD importer (``bpy``, Blender as a Python module):
    one point cloud, every frame's particle count, the cache's frame range and the last frame's
    positions (USD stores single precision)."""
    if importlib.util.find_spec("bpy") is None:
        pytest.skip("bpy (Blender as a Python module) is not installed: pip install --no-deps bpy "
                    "(the extra 'blender'; PyPI's wheel for Python 3.11, about 375 MB)")
    read = _client_json([sys.executable, "-c", BPY_SCRIPT, str(outputs / "points.usdc")])
    frames = read_sequence(outputs / "run.h5")
    assert read["result"] == ["FINISHED"] and read["types"] == ["POINTCLOUD"], read
    assert read["frames"] == [0, len(COUNTS) - 1]
    assert read["counts"] == list(COUNTS)
    np.testing.assert_allclose(read["last_positions"], frames[-1].positions, rtol=1e-6, atol=1e-7)
