"""The add-on ships only itself: Blender's builder makes the zip, Blender's validator accepts it,
it installs and renders in a clean process; a file made with it renders the same without it."""

import ast
import os
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from . import tolerances as tol
from .helpers import import_script

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ADDON = os.path.join(ROOT, "addon", "lama_layers")

INSTALL_AND_RENDER = r"""
import sys
import bpy, numpy as np
zpath, out = sys.argv[1], sys.argv[2]
assert bpy.ops.extensions.package_install_files(filepath=zpath, repo="user_default",
                                                enable_on_install=True) == {"FINISHED"}
import importlib
addon = importlib.import_module("bl_ext.user_default.lama_layers")
assert addon.__file__.startswith(sys.argv[4]), addon.__file__  # the installed copy, not the checkout
api = importlib.import_module("bl_ext.user_default.lama_layers.api")
sys.modules["lama_layers"] = addon  # the lab's probe imports the add-on by its plain name
spec = api.layer(top=api.dielectric(roughness=0.1), base=api.conductor(preset="gold"), mode="ROUGH_COATING")
mat = api.build_material("m", spec)
sys.path.insert(0, sys.argv[3])
from lama_lab import probe
for backend in ("osl", "svm"):
    px, _ = probe.render_material(bpy.context.scene, mat, out, resolution=16, samples=4, backend=backend)
    assert np.isfinite(px).all() and px[probe.inside(16)].mean() > 0.3, (backend, px[probe.inside(16)].mean())
print("INSTALLED AND RENDERED")
"""


@pytest.mark.unit
def test_01_the_addon_imports_nothing_from_the_lab():
    for folder, _dirs, files in os.walk(ADDON):
        for name in files:
            if not name.endswith(".py"):
                continue
            path = os.path.join(folder, name)
            tree = ast.parse(open(path, encoding="utf-8").read(), path)
            for node in ast.walk(tree):
                mods = []
                if isinstance(node, ast.Import):
                    mods = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.module:
                    mods = [node.module]
                for m in mods:
                    assert not m.startswith(("lama_lab", "tests")), f"{path} imports {m}"


@pytest.fixture(scope="module")
def zip_path(tmp_path_factory):
    return import_script("build_extension").build(str(tmp_path_factory.mktemp("dist")))


@pytest.mark.bpy
def test_02_zip_is_built_and_validated_by_blender_and_holds_only_the_addon(zip_path):
    tracked = set(import_script("build_extension").tracked_files())
    with zipfile.ZipFile(zip_path) as zf:
        names = {n for n in zf.namelist() if not n.endswith("/")}
    assert names == tracked  # every tracked add-on file, and nothing else
    assert "blender_manifest.toml" in names and "osl/lama_physics.h" in names
    assert not [n for n in names if "lama_lab" in n or n.startswith(("tests", "lab"))]


@pytest.mark.render
def test_03_zip_installs_and_renders_in_a_clean_process(zip_path, tmp_path):
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    proc = subprocess.run([sys.executable, "-c", INSTALL_AND_RENDER, zip_path, str(tmp_path / "r.exr"),
                           os.path.join(ROOT, "lab"), str(tmp_path / "user")],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path, env=env)
    assert "INSTALLED AND RENDERED" in proc.stdout, proc.stdout[-2000:] + proc.stderr[-2000:]


RENDER_WITHOUT_ADDON = r"""
import sys
import bpy, numpy as np
bpy.ops.wm.open_mainfile(filepath=sys.argv[1])
scene = bpy.context.scene
assert not [n for m in bpy.data.materials if m.node_tree for n in m.node_tree.nodes if n.bl_idname == "NodeUndefined"]
for backend in ("osl", "svm", "eevee"):  # the settings the file was saved with; only the engine changes
    scene.render.engine = "BLENDER_EEVEE" if backend == "eevee" else "CYCLES"
    scene.cycles.shading_system = backend == "osl"
    scene.render.filepath = f"{sys.argv[2]}_{backend}.exr"
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(scene.render.filepath)
    w, h = img.size
    px = np.empty(w * h * 4, np.float32)
    img.pixels.foreach_get(px)
    np.save(f"{sys.argv[2]}_{backend}.npy", px.reshape(h, w, 4)[::-1])
print("RENDERED WITHOUT THE ADDON", "lama_layers" in sys.modules)
"""


@pytest.mark.render
def test_04_a_saved_file_renders_the_same_without_the_addon(blender, scene, tmp_path):
    """Nested Lama materials saved with the add-on, reopened in a fresh process without it: the same
    pixels in Cycles OSL, Cycles SVM and EEVEE (Lama nodes are plain node groups)."""
    from lama_lab import probe, render
    from lama_layers import api
    from lama_layers.core import specs

    spec = specs.Layer(top=specs.Dielectric(roughness=0.2, absorption_color=(0.8, 0.3, 0.8)),
                       base=specs.Layer(top=specs.Dielectric(roughness=0.4), base=specs.Diffuse(color=(0.2, 0.5, 0.3))),
                       mode="ROUGH_COATING", top_thickness=1.0, top_mix=0.7)
    mat = api.build_material("farm", spec)
    probe.build(scene, mat, resolution=16, samples=8)
    render.render_exr(scene, str(tmp_path / "settings.exr"))  # leaves the EXR output settings on the scene
    path = str(tmp_path / "farm.blend")
    blender.ops.wm.save_as_mainfile(filepath=path)
    before = {}
    for backend in ("osl", "svm", "eevee"):
        scene.render.engine = "BLENDER_EEVEE" if backend == "eevee" else "CYCLES"
        scene.cycles.shading_system = backend == "osl"
        before[backend], _ = render.render_exr(scene, str(tmp_path / f"before_{backend}.exr"))
    out = str(tmp_path / "after")
    proc = subprocess.run([sys.executable, "-c", RENDER_WITHOUT_ADDON, path, out],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert "RENDERED WITHOUT THE ADDON False" in proc.stdout, proc.stdout[-2000:] + proc.stderr[-2000:]
    for backend, px in before.items():
        after = np.load(f"{out}_{backend}.npy")
        assert px[probe.inside(16)].mean() > 0.05
        assert np.abs(after - px).max() < tol.CONVERT_IDENTICAL, backend
