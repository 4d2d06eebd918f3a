"""The comparison set's stage in Blender: one sphere, the geometric ground truth, the peer.

``comparison_run`` renders on it; the cases, the truth's layer model and the
report live in the bpy-free ``comparison``.

The stage
    A unit UV sphere, a camera, an environment (a soft sky/ground gradient)
    and one large AREA key light. No sun or point lights: light from a delta
    lamp reaching the base through a *smooth* shell is a caustic path that
    next-event estimation cannot sample (docs/ground_truth.md, "References that measure
    accuracy"), so the truth would be missing it. Every light here is hit by
    BSDF sampling too, so the truth is unbiased (and noisy); no shadow
    caustics (MNEE: it halved the mean of a measured truth scene).

The ground truth
    The base object (scale 1) carries the base material built with
    ``outside_ior`` = the IOR of the layer above it. Each coating layer is a
    closed sphere mesh around it, shell k (counted from the inside, k = 1..n)
    at scale 1 + k * SHELL_GAP, so every shell is SHELL_GAP thick. A shell's
    surface is a Glass BSDF (multiscatter GGX, like Lama's ``multi_ggx``) with
    the layer's IOR relative to the medium outside it and the layer's
    roughness, bumped by the same ``api.add_bump`` noise the Lama top uses
    (object coordinates: all objects share one unit-sphere mesh and differ by
    object scale, so the noise pattern is the same on every one). Its Volume
    output is a Volume Absorption with the layer's optical depth spread over
    the shell's thickness (``comparison.shell_densities``). The Lama
    renders put the layered material on a sphere of the outer shell's size,
    so truth and modes have the same silhouette.

    Volume Absorption convention (*measured*, Blender 5.0.1, 16^2 slab of
    thickness L = 0.5 through a Transparent BSDF, background 1): transmittance
    exp(-(1 - Color) * Density * L), to 3e-6 for Color (0.2, 0.5, 0.8),
    Density 2 -- so sigma_a = (1 - Color) * Density. A slab inside a slab
    transmits exp(-(sigma_1 + sigma_2) L) (within 0.4 %): nested volumes add.
    To get a per-channel sigma: Density = max_c sigma_c, Color_c = 1 - sigma_c / Density.
"""

import os

import bpy

from lama_layers import api

from . import comparison as cmp
from . import meshes, render
from .comparison_scratch import scratch_dir

STAGE_VERSION = 5  # 5: the sphere from meshes.uv_sphere (vertex lists), not bmesh
# Shell thickness relative to the sphere radius. The Lama renders use a sphere
# of the outer shell's size, so the truth's base sits this much deeper.
# Measured (64^2, gold, IOR 1 = no interface, so truth and mode should agree):
# a gap of 0.01 alone gave a 4x4-block RMSE of 0.0195 -- the reflected horizon
# moves with the radius -- against 0.0014 at equal radii (the noise floor is
# 0.0009). 0.001 shifts the image by ~0.03 px at 64^2 and leaves the volume
# homogeneous, which Cycles integrates analytically whatever its density.
SHELL_GAP = 0.001
STAGE = {
    "version": STAGE_VERSION,
    "sphere": {"segments": 128, "rings": 64, "radius": 1.0},
    "shell_gap": SHELL_GAP,
    "camera": {"location": (0.0, -5.7, 0.9), "target": (0.0, 0.0, 0.0), "lens": 85.0, "sensor": 36.0},
    # A large square key light up left in front. Light reaches the truth's base only through
    # BSDF-sampled paths that escape the shell and hit it, so the key light's radiance sets the
    # truth's noise. Measured (48^2, 128 spp, gold under IOR 1.5, 4x4-downsampled noise floor
    # relative to the mean luminance): size 3 m / 500 W / sky 1.0: 3.4 %; size 6 / 500 W: 2.1 %;
    # size 4 / 250 W / sky 1.8: 1.8 % with a still compact highlight (chosen); no key: 0.6 %.
    "key_light": {"location": (-3.2, -3.6, 3.8), "size": 4.0, "power": 250.0},
    # Environment: ground (below), horizon and zenith colours of a vertical gradient.
    "world": {"ground": (0.05, 0.045, 0.04), "horizon": (0.55, 0.55, 0.55), "zenith": (0.20, 0.30, 0.55),
              "strength": 1.8},
}
SCENE_NAME = "Lama Comparison"
OBJECT_NAME = "Lama Object"
TRUTH_BASE_NAME = "Truth Base"
TRUTH_SHELL_NAME = "Truth Shell {}"
MAX_SHELLS = 2
STAGE_SAVE_BOUNCES = 32  # enough for the truth shells, should an artist unhide them


class ComparisonError(RuntimeError):
    """A case could not be rendered or compared; the message says which and why."""


# -- stage ------------------------------------------------------------------------


class Stage:
    """Handles of the stage's scene and objects (see the module docstring)."""

    constants = STAGE

    def __init__(self, scene):
        self.scene = scene
        self.obj = bpy.data.objects[OBJECT_NAME]
        self.base = bpy.data.objects[TRUTH_BASE_NAME]
        self.shells = [bpy.data.objects[TRUTH_SHELL_NAME.format(k)] for k in range(1, MAX_SHELLS + 1)]
        self._masks = {}

    def show_object(self, n_shells):
        """Show the Lama object at the size of an ``n_shells`` truth; hide the truth."""
        s = 1.0 + SHELL_GAP * n_shells
        self.obj.scale = (s, s, s)
        self.obj.hide_render = False
        for o in [self.base, *self.shells]:
            o.hide_render = True

    def show_truth(self, n_shells):
        self.obj.hide_render = True
        self.base.hide_render = False
        for k, o in enumerate(self.shells, start=1):
            o.hide_render = k > n_shells

    def mask(self, n_shells, resolution):
        """Object pixels (HxW bool): fully covered by the sphere at this size.

        Rendered once per size with a transparent film (alpha = coverage);
        pixels with alpha < 0.999 are silhouette, where the background mixes in.
        """
        key = (n_shells, resolution)
        if key not in self._masks:
            self.show_object(n_shells)
            mat = bpy.data.materials.new(".lama_mask")
            previous = self.obj.material_slots[0].material
            self.obj.material_slots[0].material = mat
            try:
                render.configure(self.scene, samples=4, resolution=(resolution, resolution), seed=0,
                                 bounces=1, transparent=True)
                px, _ = render.render_exr(self.scene, os.path.join(scratch_dir(), "mask.exr"))
            finally:
                self.scene.render.film_transparent = False
                self.obj.material_slots[0].material = previous
                bpy.data.materials.remove(mat)
            self._masks[key] = px[..., 3] >= 0.999
        return self._masks[key]




def _look_at(obj, target):
    from mathutils import Vector

    direction = Vector(target) - obj.location
    obj.rotation_euler = direction.to_track_quat("-Z", "Y").to_euler()


def build_world(scene):
    w = STAGE["world"]
    world = bpy.data.worlds.new("Lama Comparison Sky")
    scene.world = world
    nt = world.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputWorld")
    bg = nt.nodes.new("ShaderNodeBackground")
    bg.inputs["Strength"].default_value = w["strength"]
    # Direction -> z in [-1, 1] -> ramp ground | horizon | zenith. The world's
    # Generated coordinate is the normalised view direction.
    coords = nt.nodes.new("ShaderNodeTexCoord")
    sep = nt.nodes.new("ShaderNodeSeparateXYZ")
    remap = nt.nodes.new("ShaderNodeMapRange")
    remap.inputs["From Min"].default_value = -1.0
    remap.inputs["From Max"].default_value = 1.0
    ramp = nt.nodes.new("ShaderNodeValToRGB")
    els = ramp.color_ramp.elements
    els[0].position, els[0].color = 0.0, (*w["ground"], 1.0)
    els[1].position, els[1].color = 0.49, (*w["ground"], 1.0)
    e = els.new(0.51)
    e.color = (*w["horizon"], 1.0)
    e = els.new(1.0)
    e.color = (*w["zenith"], 1.0)
    nt.links.new(coords.outputs["Generated"], sep.inputs["Vector"])
    nt.links.new(sep.outputs["Z"], remap.inputs["Value"])
    nt.links.new(remap.outputs["Result"], ramp.inputs["Fac"])
    nt.links.new(ramp.outputs["Color"], bg.inputs["Color"])
    nt.links.new(bg.outputs["Background"], out.inputs["Surface"])
    return world


def build_stage(fresh=True):
    """Build the stage by code (the builder is the source of truth); return a :class:`Stage`.

    ``fresh`` loads an empty file first, so the saved stage holds nothing else.
    """
    if fresh:
        bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.name = SCENE_NAME
    sp = STAGE["sphere"]
    mesh = meshes.uv_sphere("Lama Sphere", sp["radius"], sp["segments"], sp["rings"])
    mesh.materials.append(None)

    def add(name, scale=1.0):
        obj = bpy.data.objects.new(name, mesh)
        # Materials on the object, not the shared mesh, so each object has its own.
        obj.material_slots[0].link = "OBJECT"
        obj.scale = (scale, scale, scale)
        scene.collection.objects.link(obj)
        return obj

    add(OBJECT_NAME)
    add(TRUTH_BASE_NAME).hide_render = True
    for k in range(1, MAX_SHELLS + 1):
        add(TRUTH_SHELL_NAME.format(k), 1.0 + SHELL_GAP * k).hide_render = True

    c = STAGE["camera"]
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.data.lens = c["lens"]
    cam.data.sensor_width = c["sensor"]
    cam.location = c["location"]
    _look_at(cam, c["target"])
    scene.collection.objects.link(cam)
    scene.camera = cam

    k = STAGE["key_light"]
    light = bpy.data.lights.new("Key", "AREA")
    light.shape = "SQUARE"
    light.size = k["size"]
    light.energy = k["power"]
    key = bpy.data.objects.new("Key Light", light)
    key.location = k["location"]
    _look_at(key, (0.0, 0.0, 0.0))
    scene.collection.objects.link(key)

    build_world(scene)
    render.configure(scene)
    return Stage(scene)


def save_stage(stage, path):
    """Save the stage as a .blend artists can open: a neutral Principled sphere, truth objects hidden."""
    mat = bpy.data.materials.get("Neutral") or bpy.data.materials.new("Neutral")
    stage.show_object(0)
    stage.obj.material_slots[0].material = mat
    for o in [stage.base, *stage.shells]:
        o.hide_viewport = True
    # Saved with settings for a look in the viewport or an F12 render, not the run's tiny ones.
    render.configure(stage.scene, samples=128, resolution=(512, 512), bounces=STAGE_SAVE_BOUNCES)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(path), copy=True, compress=True)
    for o in [stage.base, *stage.shells]:
        o.hide_viewport = False


# -- materials of the three kinds of render ----------------------------------------


def _assign(obj, mat):
    old = obj.material_slots[0].material
    obj.material_slots[0].material = mat
    if old is not None and old.users == 0:
        bpy.data.materials.remove(old)


def clear_materials(stage):
    for o in [stage.obj, stage.base, *stage.shells]:
        _assign(o, None)


def setup_mode(stage, case, mode):
    """The case's Lama material in ``mode`` on the Lama object."""
    n = len(case.truth().shells)
    stage.show_object(n)
    _assign(stage.obj, api.build_material(f"{case.name} {mode}", case.spec(mode)))


def setup_peer(stage, case):
    """Principled BSDF with coat, set as ``comparison.principled_equivalent`` says."""
    inputs, bumps = case.peer()
    mat = bpy.data.materials.new(f"{case.name} {cmp.PEER}")
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    p = nt.nodes.new("ShaderNodeBsdfPrincipled")
    p.distribution = "MULTI_GGX"
    sockets = {s.identifier: s for s in p.inputs}
    for ident, value in inputs.items():
        sock = sockets[ident]
        if isinstance(value, tuple) and len(sock.default_value) == 4:
            value = (*value, 1.0)
        sock.default_value = value
    for ident, bump in bumps.items():
        if bump is not None:
            nt.links.new(api.add_bump(nt, bump, (-300, -300)), sockets[ident])
    nt.links.new(p.outputs["BSDF"], out.inputs["Surface"])
    stage.show_object(len(case.truth().shells))
    _assign(stage.obj, mat)


def shell_material(name, shell, sigma):
    """Glass (or, without an interface, Transparent) surface plus Volume Absorption ``sigma`` (RGB, 1/length)."""
    mat = bpy.data.materials.new(name)
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    if shell.has_interface:
        surf = nt.nodes.new("ShaderNodeBsdfGlass")
        surf.distribution = "MULTI_GGX"
        surf.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
        surf.inputs["IOR"].default_value = shell.ior_relative
        surf.inputs["Roughness"].default_value = shell.roughness
        if shell.bump is not None:
            nt.links.new(api.add_bump(nt, shell.bump, (-300, -300)), surf.inputs["Normal"])
    else:
        # Relative IOR 1: no interface, physically and numerically (Cycles'
        # refraction is singular at IOR 1); the absorbing interior stays.
        surf = nt.nodes.new("ShaderNodeBsdfTransparent")
        surf.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    nt.links.new(surf.outputs["BSDF"], out.inputs["Surface"])
    density = max(sigma)
    if density > 0.0:
        vol = nt.nodes.new("ShaderNodeVolumeAbsorption")
        # sigma_a = (1 - Color) * Density (measured, module docstring).
        vol.inputs["Color"].default_value = (*[1.0 - s / density for s in sigma], 1.0)
        vol.inputs["Density"].default_value = density
        nt.links.new(vol.outputs["Volume"], out.inputs["Volume"])
    return mat


def setup_truth(stage, case):
    stack = case.truth()
    n = len(stack.shells)
    if n > MAX_SHELLS:
        raise ComparisonError(f"{case.name}: {n} layers; the stage has {MAX_SHELLS} shells")
    stage.show_truth(n)
    thickness = SHELL_GAP * STAGE["sphere"]["radius"]
    sigmas = cmp.shell_densities(stack, thickness)
    _assign(stage.base, api.build_material(f"{case.name} truth base", stack.base, outside_ior=stack.base_outside_ior))
    # Shells are listed outermost first; shell object k (from the inside) is stack.shells[n - k].
    for k in range(1, n + 1):
        i = n - k
        _assign(stage.shells[k - 1], shell_material(f"{case.name} truth shell {k}", stack.shells[i], sigmas[i]))
    for k in range(n + 1, MAX_SHELLS + 1):
        _assign(stage.shells[k - 1], None)
    return stack


