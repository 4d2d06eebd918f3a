"""The extension zip installs and renders from a clean bpy process; converted files need no add-on."""

import os
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from . import tolerances as tol
from .helpers import import_script

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

SMOKE = r"""
import sys
sys.path.insert(0, sys.argv[1])
import lama_layers
lama_layers.register()
import bpy, numpy as np
from lama_layers import api
from lama_layers.blender import probe
from lama_layers.core import oslsource
assert oslsource.osl_dir().startswith(sys.argv[1]), oslsource.osl_dir()
spec = api.layer(top=api.dielectric(roughness=0.1), base=api.conductor(preset="gold"), mode="ROUGH_COATING")
px, _ = probe.render_material(bpy.context.scene, api.build_material("m", spec), sys.argv[2], resolution=16, samples=4)
assert np.isfinite(px).all() and px[probe.inside(16)].mean() > 0.1
lama_layers.unregister()
print("SMOKE OK")
"""


@pytest.mark.render
def test_01_zip_builds_and_works_in_a_clean_process(tmp_path):
    build_extension = import_script("build_extension")
    zpath = build_extension.build(str(tmp_path / "dist"))
    with zipfile.ZipFile(zpath) as zf:
        names = zf.namelist()
        assert "blender_manifest.toml" in names and "osl/lama_common.h" in names
        assert not any("__pycache__" in n for n in names)
        zf.extractall(tmp_path / "ext" / "lama_layers")
    proc = subprocess.run([sys.executable, "-c", SMOKE, str(tmp_path / "ext"), str(tmp_path / "r.exr")],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert "SMOKE OK" in proc.stdout, proc.stdout[-2000:] + proc.stderr[-2000:]


@pytest.mark.render
def test_02_converted_file_renders_identically_without_the_addon(blender, scene, tmp_path, tmp_exr):
    import lama_layers
    from lama_layers import api
    from lama_layers.blender import operators, probe, render
    from lama_layers.core import specs

    spec = specs.Layer(top=specs.Dielectric(roughness=0.2, absorption_color=(0.8, 0.3, 0.8)),
                       base=specs.Layer(top=specs.Dielectric(roughness=0.4), base=specs.Diffuse(color=(0.2, 0.5, 0.3))),
                       mode="ROUGH_COATING", top_thickness=1.0, top_mix=0.7)
    mat = api.build_material("farm", spec)
    probe.build(scene, mat, resolution=16, samples=8)
    before, _ = render.render_exr(scene, tmp_exr())
    assert operators.convert_file() == 5
    assert not [n for n in mat.node_tree.nodes if n.bl_idname.startswith("ShaderNodeLama")]
    path = str(tmp_path / "farm.blend")
    blender.ops.wm.save_as_mainfile(filepath=path)
    lama_layers.unregister()
    try:
        blender.ops.wm.open_mainfile(filepath=path)
        assert not [n for m in blender.data.materials for n in m.node_tree.nodes if n.bl_idname == "NodeUndefined"]
        after, _ = render.render_exr(blender.context.scene, tmp_exr())
    finally:
        lama_layers.register()
    assert np.abs(after - before).max() < tol.CONVERT_IDENTICAL
