"""Lookdev stage and turntables: the code behind ``scripts/turntable.py``.

The stage is built by code so a turntable renders the same on every machine
and needs no asset files:

* a **shader ball** -- a sphere with one octant cut away (a concave corner:
  the cavity), a groove round its lower half, every cut edge bevelled, on a
  neutral pedestal -- so a material shows convex and concave curvature,
  rounded edges and self-occlusion, not only a sphere's smooth falloff;
* an **18 % grey** diffuse sphere and a **chrome** sphere (exposure and
  environment references) and a small **colour chart** (eight ColorChecker
  patches, linear sRGB);
* a ground plane, a procedural **gradient environment** with one soft
  hot spot (so reflections and a light spin show direction), and a **key
  area light**; a camera.

A turntable spins the ball (pass ``object``); ``light`` is the optional
second pass that holds the ball still and spins key light and environment.
Frames are written one by one as PNG (and EXR on request) and a frame whose
file exists is skipped unless ``overwrite``: an interrupted or chunked farm
job resumes where it stopped. When every frame of a pass is on disk, the pass
is encoded to MP4 with Blender's own FFmpeg output and read back to check the
frame count, and a contact sheet of evenly spaced frames is written with the
material's name and layering mode stamped by a small built-in bitmap font
(headless bpy has no text drawing API).

Frame numbers are 1-based (``name.0001.png`` is the spin's 0 degrees); frame
``i`` of ``n`` shows the ball turned by ``360 * (i - 1) / n`` degrees, so the
loop is seamless.
"""

import math
import os
import tempfile
import time
from dataclasses import dataclass

import bpy
import numpy as np

# isort: split
# bmesh and mathutils exist only once bpy is imported.
import bmesh
from mathutils import Vector

from lama_layers.core import specs as specs_mod

from . import images, render, sheets

STAGE_NAME = "lama_lookdev"
PASSES = ("object", "light")
PASS_LABELS = {"object": "OBJECT SPIN", "light": "LIGHT SPIN"}

# Quality presets; --samples / --resolution override them. Preview is sized
# for a laptop minute, final for a farm: bounces high enough for a clearcoat
# over a metal seen in the chrome sphere.
QUALITY = {
    "preview": {"samples": 16, "resolution": (256, 256), "bounces": 6},
    "final": {"samples": 256, "resolution": (1024, 1024), "bounces": 12},
}

# Stage dimensions (metres). The ball sits on a pedestal, centre at BALL_Z.
BALL_RADIUS = 0.5
PEDESTAL_HEIGHT = 0.08
BALL_Z = PEDESTAL_HEIGHT + 0.94 * BALL_RADIUS
REF_RADIUS = 0.13
GREY_XY = (0.72, -0.78)
CHROME_XY = (1.0, -0.62)
CHART_XY = (-0.74, -0.78)
CHART_TURN = 20.0  # degrees, toward the camera
CAMERA_LOCATION = (0.0, -3.7, 1.05)
CAMERA_TARGET = (0.0, 0.0, 0.42)

# Eight ColorChecker Classic patches (X-Rite sRGB values, converted to linear):
# a saturated primary row and a neutral/skin row.
CHART_PATCHES = (
    ("red", (0.429, 0.037, 0.045)),
    ("green", (0.061, 0.296, 0.067)),
    ("blue", (0.040, 0.047, 0.305)),
    ("yellow", (0.799, 0.571, 0.013)),
    ("white", (0.896, 0.896, 0.888)),
    ("neutral 5", (0.195, 0.195, 0.191)),
    ("black", (0.034, 0.034, 0.034)),
    ("light skin", (0.539, 0.305, 0.223)),
)


class InputError(ValueError):
    """Bad command-line input other than a spec (missing .blend, bad chunk, ...)."""


class RenderFailed(RuntimeError):
    """A frame, the MP4 or the contact sheet could not be produced."""


# -- the stage ------------------------------------------------------------------


@dataclass
class Stage:
    """Handles on a built lookdev stage; ``spin`` poses it for one frame."""

    scene: object
    ball: object  # carries the material under test
    pivot: object  # empty the ball and pedestal hang from: object spin
    light_rig: object  # empty the key light hangs from: light spin
    world_mapping: object  # Mapping node rotating the environment lookup
    camera: object

    def set_material(self, material):
        self.ball.data.materials.clear()
        self.ball.data.materials.append(material)

    def spin(self, angle, pass_name="object"):
        """Pose the stage for ``angle`` radians of the given pass."""
        if pass_name not in PASSES:
            raise ValueError(f"pass {pass_name!r} is not one of {', '.join(PASSES)}")
        ball_angle, light_angle = (angle, 0.0) if pass_name == "object" else (0.0, angle)
        self.pivot.rotation_euler = (0.0, 0.0, ball_angle)
        self.light_rig.rotation_euler = (0.0, 0.0, light_angle)
        # The Mapping node rotates the lookup vector, which turns the
        # environment the opposite way: negate so it turns with the key light.
        self.world_mapping.inputs["Rotation"].default_value = (0.0, 0.0, -light_angle)


def build_stage(scene, material=None):
    """Build the lookdev stage into ``scene`` (objects in a ``lama_lookdev`` collection).

    ``material`` goes on the shader ball (``Stage.set_material`` swaps it
    later). The scene's world is replaced. Render settings are left alone:
    call :func:`render.configure_cycles` for those.
    """
    coll = bpy.data.collections.new(STAGE_NAME)
    scene.collection.children.link(coll)

    pivot = _empty(coll, "lama_turntable_pivot")
    ball = _shader_ball(scene, coll)
    ball.parent = pivot
    pedestal = _link(coll, "lama_pedestal", _pedestal_mesh())
    pedestal.parent = pivot
    pedestal.data.materials.append(_diffuse_material(".lama_lookdev_pedestal", (0.05, 0.05, 0.05), roughness=0.5))

    ground = _link(coll, "lama_ground", _grid_mesh(".lama_lookdev_ground", 30.0, 30.0))
    ground.data.materials.append(_diffuse_material(".lama_lookdev_ground", (0.12, 0.12, 0.12)))

    # Reference spheres front right, side by side so neither hides the other.
    r = REF_RADIUS
    grey = _link(coll, "lama_grey_18", _sphere_mesh(".lama_lookdev_ref_sphere", r))
    grey.location = (*GREY_XY, r)
    grey.data.materials.append(_diffuse_material(".lama_lookdev_grey18", (0.18, 0.18, 0.18)))
    chrome = bpy.data.objects.new("lama_chrome", grey.data.copy())
    coll.objects.link(chrome)
    chrome.location = (*CHROME_XY, r)
    chrome.data.materials.clear()
    chrome.data.materials.append(_chrome_material())

    chart = _colour_chart(coll)
    chart.location = (*CHART_XY, 0.0)
    chart.rotation_euler = (0.0, 0.0, math.radians(CHART_TURN))

    _key, light_rig = _key_light(coll)
    world_mapping = _gradient_world(scene)
    camera = _camera(scene, coll)

    stage = Stage(scene, ball, pivot, light_rig, world_mapping, camera)
    if material is not None:
        stage.set_material(material)
    stage.spin(0.0)
    return stage


def _link(coll, name, mesh):
    obj = bpy.data.objects.new(name, mesh)
    coll.objects.link(obj)
    return obj


def _empty(coll, name):
    obj = bpy.data.objects.new(name, None)
    coll.objects.link(obj)
    return obj


def _bm_to_mesh(bm, name, smooth=True):
    mesh = bpy.data.meshes.new(name)
    bm.to_mesh(mesh)
    bm.free()
    if smooth:
        mesh.shade_smooth()
    return mesh


def _sphere_mesh(name, radius, segments=48, rings=24):
    bm = bmesh.new()
    bmesh.ops.create_uvsphere(bm, u_segments=segments, v_segments=rings, radius=radius)
    return _bm_to_mesh(bm, name)


def _box_mesh(name, lo, hi):
    bm = bmesh.new()
    bmesh.ops.create_cube(bm, size=1.0)
    lo, hi = Vector(lo), Vector(hi)
    for v in bm.verts:
        v.co = Vector(((lo.x + hi.x) / 2 + v.co.x * (hi.x - lo.x),
                       (lo.y + hi.y) / 2 + v.co.y * (hi.y - lo.y),
                       (lo.z + hi.z) / 2 + v.co.z * (hi.z - lo.z)))
    return _bm_to_mesh(bm, name, smooth=False)


def _torus_mesh(name, major, minor, z, segments=96, ring_segments=16):
    """A closed torus around the Z axis at height ``z`` (bmesh has no torus primitive)."""
    bm = bmesh.new()
    rings = []
    for i in range(segments):
        u = 2 * math.pi * i / segments
        ring = []
        for j in range(ring_segments):
            v = 2 * math.pi * j / ring_segments
            rad = major + minor * math.cos(v)
            ring.append(bm.verts.new((rad * math.cos(u), rad * math.sin(u), z + minor * math.sin(v))))
        rings.append(ring)
    for i in range(segments):
        a, b = rings[i], rings[(i + 1) % segments]
        for j in range(ring_segments):
            k = (j + 1) % ring_segments
            bm.faces.new((a[j], b[j], b[k], a[k]))
    bmesh.ops.recalc_face_normals(bm, faces=bm.faces[:])
    return _bm_to_mesh(bm, name, smooth=False)


def _grid_mesh(name, size_x, size_y):
    bm = bmesh.new()
    hx, hy = size_x / 2, size_y / 2
    verts = [bm.verts.new(co) for co in ((-hx, -hy, 0), (hx, -hy, 0), (hx, hy, 0), (-hx, hy, 0))]
    bm.faces.new(verts)
    return _bm_to_mesh(bm, name, smooth=False)


def _pedestal_mesh():
    bm = bmesh.new()
    bmesh.ops.create_cone(bm, cap_ends=True, segments=64, radius1=0.32, radius2=0.28, depth=PEDESTAL_HEIGHT)
    bmesh.ops.translate(bm, verts=bm.verts[:], vec=(0.0, 0.0, PEDESTAL_HEIGHT / 2))
    mesh = _bm_to_mesh(bm, ".lama_lookdev_pedestal")
    mesh.set_sharp_from_angle(angle=math.radians(40.0))
    return mesh


def _shader_ball(scene, coll):
    """The shader ball: sphere minus an octant and a groove, bevelled, modifiers applied.

    The octant faces the camera at 0 degrees so the first frame shows the
    cavity; the spin then shows it from the side and hides it behind.
    """
    ball = _link(coll, "lama_shader_ball", _sphere_mesh(".lama_lookdev_ball_src", BALL_RADIUS, 96, 48))
    ball.location = (0.0, 0.0, BALL_Z)
    # Cut planes sit just off the sphere's centre and poles so the boolean
    # never meets coplanar or degenerate faces.
    e = 0.004
    cutters = [
        _link(coll, ".lama_cut_octant", _box_mesh(".lama_cut_octant", (e, -1.0, e), (1.0, -e, 1.0))),
        _link(coll, ".lama_cut_groove", _torus_mesh(".lama_cut_groove", BALL_RADIUS * 0.87, 0.045, -0.24)),
    ]
    solver = "MANIFOLD" if "MANIFOLD" in bpy.types.BooleanModifier.bl_rna.properties["solver"].enum_items else "EXACT"
    for cutter in cutters:
        cutter.parent = ball
        mod = ball.modifiers.new(cutter.name, "BOOLEAN")
        mod.operation = "DIFFERENCE"
        mod.solver = solver
        mod.object = cutter
    bevel = ball.modifiers.new("bevel", "BEVEL")
    bevel.width = 0.018
    bevel.segments = 4
    bevel.limit_method = "ANGLE"
    bevel.angle_limit = math.radians(35.0)
    bevel.harden_normals = False

    # Apply the modifiers: the ball is static geometry, so no render re-runs
    # the booleans and the saved mesh is what every frame shows.
    depsgraph = scene.view_layers[0].depsgraph
    depsgraph.update()
    mesh = bpy.data.meshes.new_from_object(ball.evaluated_get(depsgraph))
    if not mesh.polygons:
        raise RenderFailed("the shader ball's boolean modifiers produced an empty mesh")
    src = ball.data
    ball.modifiers.clear()
    ball.data = mesh
    mesh.name = ".lama_lookdev_ball"
    for cutter in cutters:
        cut_mesh = cutter.data
        bpy.data.objects.remove(cutter)
        bpy.data.meshes.remove(cut_mesh)
    bpy.data.meshes.remove(src)
    mesh.shade_smooth()
    mesh.set_sharp_from_angle(angle=math.radians(30.0))
    mesh.materials.clear()
    return ball


def _colour_chart(coll):
    """A 4x2 patch chart on a black card standing on the ground, leaning back 15 degrees."""
    bm = bmesh.new()
    patch, gap, cols, rows = 0.1, 0.012, 4, 2
    width = cols * patch + (cols + 1) * gap
    height = rows * patch + (rows + 1) * gap
    tilt = math.radians(15.0)

    def quad(x0, z0, x1, z1, mat_index, offset=0.0):
        # Card plane: x across, up the tilted z; -y faces the camera. ``offset``
        # lifts patches a hair off the card so they never z-fight.
        pts = []
        for x, z in ((x0, z0), (x1, z0), (x1, z1), (x0, z1)):
            pts.append(bm.verts.new((x, -offset + z * math.sin(tilt), z * math.cos(tilt))))
        face = bm.faces.new(pts)
        face.material_index = mat_index
        if face.normal.y > 0:
            face.normal_flip()

    quad(-width / 2, 0.0, width / 2, height, 0)
    for i in range(len(CHART_PATCHES)):
        c, r = i % cols, i // cols
        x0 = -width / 2 + gap + c * (patch + gap)
        z0 = height - (r + 1) * (patch + gap)
        quad(x0, z0, x0 + patch, z0 + patch, i + 1, offset=0.002)
    chart = _link(coll, "lama_colour_chart", _bm_to_mesh(bm, ".lama_lookdev_chart", smooth=False))
    chart.data.materials.append(_diffuse_material(".lama_lookdev_chart_card", (0.02, 0.02, 0.02)))
    for name, colour in CHART_PATCHES:
        chart.data.materials.append(_diffuse_material(f".lama_lookdev_chart_{name}", colour))
    return chart


def _diffuse_material(name, colour, roughness=0.0):
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    bsdf = nt.nodes.new("ShaderNodeBsdfDiffuse")
    bsdf.inputs["Color"].default_value = (*colour, 1.0)
    bsdf.inputs["Roughness"].default_value = roughness
    nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    return mat


def _chrome_material():
    mat = bpy.data.materials.get(".lama_lookdev_chrome") or bpy.data.materials.new(".lama_lookdev_chrome")
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    bsdf = nt.nodes.new("ShaderNodeBsdfGlossy")
    bsdf.distribution = "GGX"
    bsdf.inputs["Color"].default_value = (0.9, 0.9, 0.9, 1.0)
    bsdf.inputs["Roughness"].default_value = 0.0
    nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    return mat


def _key_light(coll):
    rig = _empty(coll, "lama_light_rig")
    data = bpy.data.lights.new(".lama_lookdev_key", "AREA")
    data.shape = "DISK"
    data.size = 1.2
    data.energy = 350.0
    key = bpy.data.objects.new("lama_key_light", data)
    coll.objects.link(key)
    key.parent = rig
    key.location = (-2.4, -2.2, 3.0)
    _aim(key, Vector((0.0, 0.0, BALL_Z)))
    return key, rig


def _gradient_world(scene):
    """Ground / horizon / zenith gradient plus one soft hot spot; returns the Mapping node.

    Procedural, so no image file travels with the scene. The hot spot sits
    on the key light's side: it gives the chrome sphere and glossy materials
    a readable reflection and makes an environment spin visible.
    """
    world = bpy.data.worlds.new(STAGE_NAME)
    scene.world = world
    # Automatic importance-map resolution took ~1.4 s per frame to bake here
    # (2 cores, OSL); 256 resolves the ~25 degree hot spot and costs ~0.1 s.
    world.cycles.sampling_method = "MANUAL"
    world.cycles.sample_map_resolution = 256
    nt = world.node_tree
    nt.nodes.clear()
    links = nt.links
    coord = nt.nodes.new("ShaderNodeTexCoord")
    mapping = nt.nodes.new("ShaderNodeMapping")
    mapping.vector_type = "VECTOR"
    links.new(coord.outputs["Generated"], mapping.inputs["Vector"])
    norm = nt.nodes.new("ShaderNodeVectorMath")
    norm.operation = "NORMALIZE"
    links.new(mapping.outputs["Vector"], norm.inputs[0])

    # Height gradient: z of the view direction drives a ramp.
    sep = nt.nodes.new("ShaderNodeSeparateXYZ")
    links.new(norm.outputs["Vector"], sep.inputs["Vector"])
    to01 = nt.nodes.new("ShaderNodeMapRange")
    to01.inputs["From Min"].default_value = -1.0
    to01.inputs["From Max"].default_value = 1.0
    links.new(sep.outputs["Z"], to01.inputs["Value"])
    ramp = nt.nodes.new("ShaderNodeValToRGB")
    els = ramp.color_ramp.elements
    els[0].position, els[0].color = 0.0, (0.05, 0.045, 0.04, 1.0)  # nadir: dark ground bounce
    els[1].position, els[1].color = 1.0, (0.18, 0.26, 0.45, 1.0)  # zenith: blue sky
    horizon = ((0.47, (0.12, 0.11, 0.10, 1.0)), (0.515, (0.55, 0.54, 0.52, 1.0)), (0.62, (0.45, 0.52, 0.65, 1.0)))
    for pos, colour in horizon:
        el = els.new(pos)
        el.color = colour
    links.new(to01.outputs["Result"], ramp.inputs["Fac"])

    # Soft hot spot: smoothstep of the cosine to a fixed direction.
    dot = nt.nodes.new("ShaderNodeVectorMath")
    dot.operation = "DOT_PRODUCT"
    links.new(norm.outputs["Vector"], dot.inputs[0])
    dot.inputs[1].default_value = Vector((-0.55, -0.45, 0.7)).normalized()
    spot = nt.nodes.new("ShaderNodeMapRange")
    spot.interpolation_type = "SMOOTHSTEP"
    spot.inputs["From Min"].default_value = 0.9
    spot.inputs["From Max"].default_value = 1.0
    spot.inputs["To Max"].default_value = 6.0
    links.new(dot.outputs["Value"], spot.inputs["Value"])
    add = nt.nodes.new("ShaderNodeMix")
    add.data_type = "RGBA"
    add.blend_type = "ADD"
    add.inputs["Factor"].default_value = 1.0
    links.new(ramp.outputs["Color"], add.inputs["A"])
    links.new(spot.outputs["Result"], add.inputs["B"])

    bg = nt.nodes.new("ShaderNodeBackground")
    bg.inputs["Strength"].default_value = 1.0
    links.new(add.outputs["Result"], bg.inputs["Color"])
    out = nt.nodes.new("ShaderNodeOutputWorld")
    links.new(bg.outputs["Background"], out.inputs["Surface"])
    return mapping


def _camera(scene, coll):
    data = bpy.data.cameras.new(".lama_lookdev_camera")
    data.lens = 50.0
    data.sensor_fit = "HORIZONTAL"
    cam = bpy.data.objects.new("lama_camera", data)
    coll.objects.link(cam)
    cam.location = CAMERA_LOCATION
    _aim(cam, Vector(CAMERA_TARGET))
    scene.camera = cam
    return cam


def _aim(obj, target):
    direction = target - Vector(obj.location)
    obj.rotation_euler = direction.to_track_quat("-Z", "Y").to_euler()


# -- materials to turn ------------------------------------------------------------


@dataclass
class Job:
    """One material to turn: where it comes from and how it is labelled."""

    name: str  # output folder and file prefix
    label: str  # stamped on the contact sheet
    mode: str  # layering mode(s), stamped beside the label
    spec: object = None  # a spec (from JSON) ...
    blend: str = None  # ... or a material appended from this .blend
    material_name: str = None

    def material(self):
        """The Blender material (built from the spec, or appended from the .blend)."""
        if self.spec is not None:
            from lama_layers import api

            return api.build_material(self.label, self.spec)
        with bpy.data.libraries.load(self.blend, link=False) as (_src, dst):
            dst.materials = [self.material_name]
        mat = dst.materials[0]
        if mat is None:
            raise InputError(f"{self.blend}: material {self.material_name!r} could not be appended")
        return mat


def jobs_from_specs(paths):
    """One job per spec JSON file; raises ``SpecError`` naming the file and key."""
    jobs = []
    for path in paths:
        spec = specs_mod.load_spec(path)
        stem = os.path.splitext(os.path.basename(path))[0]
        jobs.append(Job(name=slug(stem), label=stem, mode=describe_modes(spec), spec=spec))
    _check_unique(jobs)
    return jobs


def jobs_from_blend(path, names=None):
    """One job per material of a .blend (all of them, or ``names``) without opening it."""
    if not os.path.isfile(path):
        raise InputError(f"{path}: .blend file not found")
    try:
        with bpy.data.libraries.load(path, link=False) as (src, _dst):
            available = list(src.materials)
    except OSError as e:
        raise InputError(f"{path}: cannot read as a .blend ({e})") from None
    if names:
        missing = [n for n in names if n not in available]
        if missing:
            raise InputError(f"{path}: no material named {', '.join(map(repr, missing))}; "
                             f"it has {', '.join(map(repr, available)) or 'none'}")
    else:
        # Dot-names are internal (the add-on's own trees and materials).
        names = [n for n in available if not n.startswith(".")]
        if not names:
            raise InputError(f"{path}: has no materials")
    jobs = [Job(name=slug(n), label=n, mode="", blend=path, material_name=n) for n in names]
    _check_unique(jobs)
    return jobs


def _check_unique(jobs):
    seen = {}
    for job in jobs:
        if job.name in seen:
            raise InputError(f"materials {seen[job.name]!r} and {job.label!r} would share the output folder "
                             f"{job.name!r}")
        seen[job.name] = job.label


def slug(text):
    out = "".join(c if c.isalnum() or c in "-_" else "_" for c in text.strip())
    return out.strip("_") or "material"


def describe_modes(spec):
    """What a spec layers, outermost first: ``ROUGH COATING / FRESNEL BLEND``; a base's kind otherwise.

    Auto is shown with what it resolves to, because that is what renders.
    """
    if isinstance(spec, specs_mod.Layer):
        mode = specs_mod.resolve_mode(spec).replace("_", " ")
        if spec.mode == "AUTO":
            mode = f"AUTO={mode}"
        inner = describe_modes(spec.base) if isinstance(spec.base, specs_mod.Layer) else ""
        return f"{mode} / {inner}" if inner else mode
    return specs_mod.kind_of(spec).upper()


def describe_material_modes(material):
    """Modes of the Lama Layer nodes in a material's tree (for a .blend material)."""
    modes = []
    seen = set()

    def walk(tree):
        if tree is None or tree.name in seen:
            return
        seen.add(tree.name)
        for node in tree.nodes:
            mode = getattr(node, "mode", None) if node.bl_idname.startswith("ShaderNodeLama") else None
            if isinstance(mode, str):
                modes.append(mode.replace("_", " "))
            if node.bl_idname == "ShaderNodeGroup":
                walk(node.node_tree)

    walk(material.node_tree)
    return " / ".join(dict.fromkeys(modes)) or "NO LAMA LAYER"


# -- planning -------------------------------------------------------------------


@dataclass
class Settings:
    frames: int = 24
    samples: int = 16
    resolution: tuple = (256, 256)
    bounces: int = 6
    frame_start: int = 1  # 1-based, inclusive
    frame_end: int = None  # None: the last frame
    overwrite: bool = False
    light_spin: bool = False
    exr: bool = False
    seed: int = 0
    # Lookdev, not measurement: clamp indirect samples so caustic fireflies
    # (ground seeing the ball's glossy lobes) do not swamp a low-sample
    # preview. 0 turns clamping off, as render.configure_cycles pins it.
    clamp_indirect: float = 2.0
    fps: int = 24
    sheet_frames: int = 8
    sheet_columns: int = 4

    @property
    def passes(self):
        return PASSES if self.light_spin else PASSES[:1]

    @property
    def frame_range(self):
        return range(self.frame_start, (self.frame_end or self.frames) + 1)


def parse_resolution(text):
    """``256`` or ``640x360`` -> (w, h); H.264 needs even sizes."""
    parts = text.lower().split("x")
    try:
        size = tuple(int(p) for p in parts)
    except ValueError:
        raise InputError(f"--resolution {text!r}: expected N or WxH, e.g. 256 or 640x360") from None
    if len(size) == 1:
        size = size * 2
    if len(size) != 2 or min(size) < 2:
        raise InputError(f"--resolution {text!r}: expected N or WxH with sizes of at least 2")
    if size[0] % 2 or size[1] % 2:
        raise InputError(f"--resolution {text!r}: width and height must be even (the MP4 uses H.264 4:2:0)")
    return size


def frame_window(frames, frame_start=None, frame_end=None, chunk=None):
    """The (start, end) 1-based inclusive frames to render; ``chunk`` is ``"I/N"`` (I from 1).

    Chunks split the sequence into N contiguous parts whose sizes differ by
    at most one frame, so N farm tasks cover every frame exactly once.
    """
    if frames < 1:
        raise InputError(f"--frames {frames}: need at least 1 frame")
    if chunk is not None:
        if frame_start is not None or frame_end is not None:
            raise InputError("use either --chunk or --frame-start/--frame-end, not both")
        try:
            i, n = (int(p) for p in chunk.split("/"))
        except ValueError:
            raise InputError(f"--chunk {chunk!r}: expected I/N, e.g. 2/4") from None
        if not (1 <= i <= n):
            raise InputError(f"--chunk {chunk!r}: I must be between 1 and N")
        if n > frames:
            raise InputError(f"--chunk {chunk!r}: more chunks than the {frames} frames")
        return (i - 1) * frames // n + 1, i * frames // n
    start = 1 if frame_start is None else frame_start
    end = frames if frame_end is None else frame_end
    if not (1 <= start <= end <= frames):
        raise InputError(f"frames {start}..{end}: need 1 <= --frame-start <= --frame-end <= --frames ({frames})")
    return start, end


@dataclass
class PassPaths:
    """Where one pass of one material writes (all under ``<out>/<job.name>/``)."""

    folder: str
    prefix: str

    def png(self, frame):
        return os.path.join(self.folder, f"{self.prefix}.{frame:04d}.png")

    def exr(self, frame):
        return os.path.join(self.folder, "exr", f"{self.prefix}.{frame:04d}.exr")

    @property
    def mp4(self):
        return os.path.join(self.folder, f"{self.prefix}.mp4")


def pass_paths(out_dir, job, pass_name):
    folder = os.path.join(out_dir, job.name)
    prefix = job.name if pass_name == "object" else f"{job.name}_light"
    return PassPaths(folder, prefix)


def sheet_path(out_dir, job):
    return os.path.join(out_dir, job.name, f"{job.name}_sheet.png")


def overview_path(out_dir):
    return os.path.join(out_dir, "turntables_sheet.png")


def frame_done(paths, frame, settings):
    return os.path.isfile(paths.png(frame)) and (not settings.exr or os.path.isfile(paths.exr(frame)))


def describe_plan(jobs, out_dir, settings):
    """Lines saying what a run would render and skip (``--dry-run``)."""
    lines = []
    for job in jobs:
        for pass_name in settings.passes:
            paths = pass_paths(out_dir, job, pass_name)
            todo = [f for f in settings.frame_range if settings.overwrite or not frame_done(paths, f, settings)]
            skip = len(settings.frame_range) - len(todo)
            lines.append(f"{job.label} [{pass_name} spin]: render {_frames_text(todo)}, skip {skip} existing -> "
                         f"{paths.png(0).replace('.0000.', '.####.')}")
        lines.append(f"{job.label}: MP4 and contact sheet once frames 1..{settings.frames} exist -> "
                     f"{sheet_path(out_dir, job)}")
    if len(jobs) > 1:
        lines.append(f"side-by-side sheet -> {overview_path(out_dir)}")
    w, h = settings.resolution
    lines.append(f"{w}x{h}, {settings.samples} samples, {settings.bounces} bounces, seed {settings.seed}")
    return lines


def _frames_text(frames):
    if not frames:
        return "nothing"
    runs, start, prev = [], frames[0], frames[0]
    for f in frames[1:] + [None]:
        if f is not None and f == prev + 1:
            prev = f
            continue
        runs.append(str(start) if start == prev else f"{start}-{prev}")
        if f is not None:
            start = prev = f
    return f"frames {','.join(runs)} ({len(frames)})"


# -- rendering ------------------------------------------------------------------


class Progress:
    """Elapsed time and a remaining estimate from the mean time of frames rendered so far."""

    def __init__(self, to_render):
        self.to_render = to_render
        self.done = 0
        self.start = time.perf_counter()

    def tick(self):
        self.done += 1
        elapsed = time.perf_counter() - self.start
        left = (elapsed / self.done) * (self.to_render - self.done)
        return f"elapsed {_clock(elapsed)}, remaining ~{_clock(left)}"


def _clock(seconds):
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def new_scene(settings, backend="osl"):
    """An empty scene with the lab's pinned render settings (``render.configure``)."""
    scene = bpy.data.scenes.new(STAGE_NAME)
    render.configure(scene, backend=backend, samples=settings.samples, resolution=settings.resolution,
                     seed=settings.seed, bounces=settings.bounces)
    scene.cycles.sample_clamp_indirect = settings.clamp_indirect
    return scene


def render_pass(stage, job, out_dir, settings, pass_name="object", log=print):
    """Render the frames of ``settings.frame_range`` for one pass; return the number rendered.

    Existing frames are skipped unless ``settings.overwrite``. A PNG is
    written under a temporary name and renamed, so a killed render never
    leaves a truncated frame that a resumed run would take as done.
    """
    paths = pass_paths(out_dir, job, pass_name)
    os.makedirs(paths.folder, exist_ok=True)
    frames = list(settings.frame_range)
    todo = [f for f in frames if settings.overwrite or not frame_done(paths, f, settings)]
    progress = Progress(len(todo))
    tag = f"{job.label} [{pass_name} spin]"
    for frame in frames:
        if frame not in todo:
            log(f"{tag} frame {frame}/{settings.frames} skipped (exists: {paths.png(frame)})")
    if not todo:
        return 0
    with tempfile.TemporaryDirectory(prefix="lama_tt_") as tmp:
        for frame in todo:
            stage.spin(2 * math.pi * (frame - 1) / settings.frames, pass_name)
            exr = paths.exr(frame) if settings.exr else os.path.join(tmp, "frame.exr")
            try:
                pixels, seconds = render.render_exr(stage.scene, exr)
            except RuntimeError as e:
                raise RenderFailed(f"{tag} frame {frame}: render failed ({e})") from None
            bad = int(np.count_nonzero(~np.isfinite(pixels)))
            if bad:
                log(f"{tag} frame {frame}: WARNING {bad} non-finite pixel values (NaN/inf) in the render")
            images.write_linear_png(np.nan_to_num(pixels, nan=0.0, posinf=1.0, neginf=0.0), paths.png(frame))
            log(f"{tag} frame {frame}/{settings.frames} rendered in {seconds:.1f} s | {progress.tick()}")
    return len(todo)


def finish_pass(job, out_dir, settings, pass_name="object", rendered=0, log=print):
    """Encode the MP4 once every frame of the pass exists; return the frame paths, or None if incomplete."""
    paths = pass_paths(out_dir, job, pass_name)
    frames = [paths.png(f) for f in range(1, settings.frames + 1)]
    missing = [i + 1 for i, p in enumerate(frames) if not os.path.isfile(p)]
    tag = f"{job.label} [{pass_name} spin]"
    if missing:
        log(f"{tag}: MP4 waits for {_frames_text(missing)} (render the remaining frames or chunks)")
        return None
    if rendered or settings.overwrite or not os.path.isfile(paths.mp4):
        count = encode_mp4(frames, paths.mp4, settings.fps)
        log(f"{tag}: wrote {paths.mp4} ({count} frames, checked by reading it back)")
    else:
        log(f"{tag}: MP4 up to date: {paths.mp4}")
    return frames


def encode_mp4(frame_paths, mp4_path, fps=24):
    """Encode PNG frames to an H.264 MP4 with Blender's FFmpeg output; return the frame count read back.

    A temporary scene holds an image strip of the sequence; rendering its
    sequencer writes the movie. Written under a temporary name and renamed,
    then reopened as a movie clip to check the frame count.
    """
    first = bpy.data.images.load(frame_paths[0], check_existing=False)
    width, height = first.size
    bpy.data.images.remove(first)
    scene = bpy.data.scenes.new(".lama_mp4_encode")
    part = mp4_path[:-4] + ".part.mp4"
    try:
        editor = scene.sequence_editor_create()
        strip = editor.strips.new_image("frames", frame_paths[0], 1, 1)
        folder = os.path.dirname(frame_paths[0])
        for path in frame_paths[1:]:
            if os.path.dirname(path) != folder:
                raise ValueError("an image strip needs every frame in one folder")
            strip.elements.append(os.path.basename(path))
        r = scene.render
        r.resolution_x, r.resolution_y, r.resolution_percentage = width, height, 100
        r.fps, r.fps_base = fps, 1.0
        scene.frame_start, scene.frame_end = 1, len(frame_paths)
        # The PNGs are already display-encoded: pass them through untouched.
        scene.view_settings.view_transform = "Standard"
        scene.view_settings.look = "None"
        scene.sequencer_colorspace_settings.name = "sRGB"
        r.use_sequencer = True
        # 5.x: media_type must be VIDEO before FFMPEG is a valid file_format.
        r.image_settings.media_type = "VIDEO"
        r.image_settings.file_format = "FFMPEG"
        r.ffmpeg.format = "MPEG4"
        r.ffmpeg.codec = "H264"
        r.ffmpeg.constant_rate_factor = "HIGH"
        r.ffmpeg.gopsize = max(1, fps // 2)
        r.filepath = part
        try:
            bpy.ops.render.render(animation=True, scene=scene.name)
        except RuntimeError as e:
            raise RenderFailed(f"{mp4_path}: FFmpeg encode failed ({e})") from None
    finally:
        bpy.data.scenes.remove(scene)
    if not os.path.isfile(part):
        raise RenderFailed(f"{mp4_path}: FFmpeg wrote no file (expected {part})")
    os.replace(part, mp4_path)
    count = movie_frame_count(mp4_path)
    if count != len(frame_paths):
        raise RenderFailed(f"{mp4_path}: has {count} frames, expected {len(frame_paths)}")
    return count


def movie_frame_count(path):
    """Frames in a movie file, as Blender's movie clip reader counts them."""
    clip = bpy.data.movieclips.load(path)
    try:
        return clip.frame_duration
    finally:
        bpy.data.movieclips.remove(clip)


def run(jobs, out_dir, settings, log=print):
    """Render every job's passes, then the MP4s and sheets that are complete; return a summary dict.

    The stage is built once; each job swaps its material onto the ball.
    """
    scene = new_scene(settings)
    stage = build_stage(scene)
    overview_rows = []
    overview_fresh = False
    summary = {"rendered": 0, "mp4": [], "sheets": []}
    for job in jobs:
        mat = job.material()
        if not job.mode:
            job.mode = describe_material_modes(mat)
        stage.set_material(mat)
        rows = []
        rendered = 0
        for pass_name in settings.passes:
            n = render_pass(stage, job, out_dir, settings, pass_name, log)
            rendered += n
            frames = finish_pass(job, out_dir, settings, pass_name, n, log)
            if frames is not None:
                summary["mp4"].append(pass_paths(out_dir, job, pass_name).mp4)
                rows.append((PASS_LABELS[pass_name], pick_frames(frames, settings.sheet_frames)))
        summary["rendered"] += rendered
        if len(rows) < len(settings.passes):
            continue
        # A resumed run with nothing new leaves the sheet (and its mtime) alone.
        path = sheet_path(out_dir, job)
        title = [job.label, job.mode]
        fresh = bool(rendered) or settings.overwrite or not os.path.isfile(path)
        if fresh:
            write_contact_sheet(path, title, rows, settings.sheet_columns)
            log(f"{job.label}: wrote contact sheet {path}")
        summary["sheets"].append(path)
        overview_fresh |= fresh
        overview_rows.append((title, pick_frames(rows[0][1], settings.sheet_columns)))
    if len(jobs) > 1 and len(overview_rows) == len(jobs):
        path = overview_path(out_dir)
        if overview_fresh or not os.path.isfile(path):
            write_contact_sheet(path, "Lama Layers turntables", overview_rows, settings.sheet_columns)
            log(f"wrote side-by-side sheet {path}")
        summary["sheets"].append(path)
    return summary


# -- contact sheets ----------------------------------------------------------------


def pick_frames(frames, count):
    """``count`` evenly spaced items of ``frames``, first included."""
    if count >= len(frames):
        return list(frames)
    return [frames[i * len(frames) // count] for i in range(count)]


def read_png(path):
    """Display-encoded RGBA float pixels of an 8-bit image, top row first."""
    px = images.read(path)
    if px.shape[2] == 3:
        px = np.concatenate([px, np.ones(px.shape[:2] + (1,), np.float32)], axis=2)
    return px


def write_contact_sheet(path, title, rows, columns=4, thumb=320):
    """A sheet of frames: a title band, then per row a label band and a grid of thumbnails.

    ``title`` and each row's label are a string or a list of lines (first
    line largest); ``rows`` is ``[(label, [png paths])]``. Thumbnails are at
    most ``thumb`` pixels wide (box-filtered down from larger frames). Text
    shrinks to fit the sheet's width and is cut with ``..`` below the
    smallest size.
    """
    thumbs = [[_shrink(read_png(p), thumb) for p in paths] for _, paths in rows]
    h, w = thumbs[0][0].shape[:2]
    cols = max(1, min(columns, max(len(t) for t in thumbs)))
    gap = max(2, w // 40)
    sheet_w = cols * w + (cols + 1) * gap
    text_w = sheet_w - 2 * gap
    scale = max(1, min(4, sheet_w // 260))
    title = _fit_lines(title, [scale, scale if scale <= 2 else scale - 1], text_w)
    labels = [_fit_lines(label, [max(1, scale - 1)], text_w) for label, _ in rows]
    grid_rows = [math.ceil(len(row) / cols) for row in thumbs]
    sheet_h = (_lines_height(title) + gap
               + sum(_lines_height(lab) + g * (h + gap) for lab, g in zip(labels, grid_rows, strict=True)))
    sheet = np.zeros((sheet_h, sheet_w, 4), dtype=np.float32)
    sheet[..., :3] = 0.08
    sheet[..., 3] = 1.0
    y = _draw_lines(sheet, title, gap, 0, [(1.0, 1.0, 1.0), (0.85, 0.78, 0.55)])
    y += gap
    for lines, row, g in zip(labels, thumbs, grid_rows, strict=True):
        y = _draw_lines(sheet, lines, gap, y, [(0.75, 0.75, 0.75)])
        for i, img in enumerate(row):
            r, c = divmod(i, cols)
            y0, x0 = y + r * (h + gap), gap + c * (w + gap)
            sheet[y0:y0 + h, x0:x0 + w] = img
        y += g * (h + gap)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    images.write_png(sheet, path)  # display-encoded already
    return path


def _fit_lines(text, scales, width):
    """[(line, scale)]: each line at its wanted scale (the last one repeats) or smaller to fit ``width``."""
    lines = [text] if isinstance(text, str) else [t for t in text if t]
    out = []
    for i, line in enumerate(lines):
        line = line.upper()
        s = scales[min(i, len(scales) - 1)]
        while s > 1 and sheets.text_width(line, s) > width:
            s -= 1
        if sheets.text_width(line, s) > width:
            line = line[:max(0, (width + 1) // 6 - 2)] + ".."
        out.append((line, s))
    return out


def _lines_height(lines):
    return 3 + sum(9 * s + 2 for _, s in lines)  # as _draw_lines advances


def _draw_lines(image, lines, x, y, colours):
    y += 3
    for i, (line, s) in enumerate(lines):
        sheets.draw_text(image[..., :3], line, x, y + s, colours[min(i, len(colours) - 1)], s)
        y += 9 * s + 2
    return y


def _shrink(img, max_width):
    factor = math.ceil(img.shape[1] / max_width)
    if factor <= 1:
        return img
    h, w = (img.shape[0] // factor) * factor, (img.shape[1] // factor) * factor
    return img[:h, :w].reshape(h // factor, factor, w // factor, factor, 4).mean(axis=(1, 3))
