"""Calibrated probe scenes for tests and benchmarks: known view angles, known light.

* ``furnace``: a unit sphere seen by an orthographic camera in a uniform white
  world. A pixel at distance r from the centre (in sphere radii) sees the
  surface at cos_o = sqrt(1 - r^2), and its value is the material's
  directional albedo at that angle -- the white furnace.
* ``highlight``: the sphere under one small area light in a black world; the
  width of the highlight measures the lobe.
"""

import math

import bpy
import numpy as np

from . import render
from .meshes import uv_sphere


def _clear_scene(scene):
    for obj in list(scene.collection.all_objects):
        bpy.data.objects.remove(obj)


def build(scene, material, kind="furnace", resolution=32, samples=16, seed=0, world=1.0, backend="osl"):
    _clear_scene(scene)
    render.configure(scene, backend=backend, samples=samples, resolution=(resolution, resolution), seed=seed,
                     film_filter=0.01)
    mesh = uv_sphere("lama_probe", 1.0, 128, 64)
    obj = bpy.data.objects.new("lama_probe", mesh)
    scene.collection.objects.link(obj)
    mesh.materials.append(material)

    cam = bpy.data.cameras.new("lama_probe_cam")
    cam.type = "ORTHO"
    cam.ortho_scale = 2.0
    cam_obj = bpy.data.objects.new("lama_probe_cam", cam)
    cam_obj.location = (0.0, -5.0, 0.0)
    cam_obj.rotation_euler = (math.pi / 2, 0.0, 0.0)
    scene.collection.objects.link(cam_obj)
    scene.camera = cam_obj

    w = bpy.data.worlds.new("lama_probe_world")
    scene.world = w
    bg = w.node_tree.nodes["Background"]
    bg.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    bg.inputs["Strength"].default_value = world if kind == "furnace" else 0.0
    if kind == "highlight":
        light = bpy.data.lights.new("lama_probe_key", "AREA")
        light.size = 0.2
        light.energy = 400.0
        lo = bpy.data.objects.new("lama_probe_key", light)
        # behind the camera, so the highlight sits at the sphere's centre
        lo.location = (0.0, -5.0, 0.0)
        lo.rotation_euler = (math.pi / 2, 0.0, 0.0)
        scene.collection.objects.link(lo)
    return obj


def cos_view(resolution):
    """cos_o per pixel of the orthographic probe (NaN off the sphere), pixel centres."""
    c = (np.arange(resolution) + 0.5) / resolution * 2.0 - 1.0
    x, y = np.meshgrid(c, -c)
    r2 = x * x + y * y
    with np.errstate(invalid="ignore"):
        return np.where(r2 < 1.0, np.sqrt(1.0 - r2), np.nan)


def render_material(scene, material, path, **kw):
    build(scene, material, **kw)
    px, seconds = render.render_exr(scene, path)
    return px[..., :3], seconds


def inside(resolution):
    """Pixels wholly on the sphere (no background in their footprint)."""
    c = (np.arange(resolution) + 0.5) / resolution * 2.0 - 1.0
    x, y = np.meshgrid(c, -c)
    half_diagonal = np.sqrt(2.0) / resolution
    return np.sqrt(x * x + y * y) + half_diagonal < 1.0
