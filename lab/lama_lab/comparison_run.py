"""The comparison set in Cycles: one lookdev stage, the geometric ground truth, the peer.

``scripts/comparison_set.py`` is argument parsing around :func:`run`; the
cases, the truth's layer model and the report live in the bpy-free
``lama_layers.core.comparison``.

The stage
    A unit UV sphere, a camera, an environment (a soft sky/ground gradient)
    and one large AREA key light. No sun or point lights: light from a delta
    lamp reaching the base through a *smooth* shell is a caustic path that
    next-event estimation cannot sample (DESIGN.md, "References that measure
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
    the shell's thickness (``core.comparison.shell_densities``). The Lama
    renders put the layered material on a sphere of the outer shell's size,
    so truth and modes have the same silhouette.

    Volume Absorption convention (*measured*, Blender 5.0.1, 16^2 slab of
    thickness L = 0.5 through a Transparent BSDF, background 1): transmittance
    exp(-(1 - Color) * Density * L), to 3e-6 for Color (0.2, 0.5, 0.8),
    Density 2 -- so sigma_a = (1 - Color) * Density. A slab inside a slab
    transmits exp(-(sigma_1 + sigma_2) L) (within 0.4 %): nested volumes add.
    To get a per-channel sigma: Density = max_c sigma_c, Color_c = 1 - sigma_c / Density.
"""

import json
import math
import os
import shutil
import time
import traceback

import bpy
import numpy as np

from lama_layers import api
from lama_layers.core import specs

from . import comparison as cmp
from . import metrics, render, sheets

STAGE_VERSION = 4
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
SHEET_TILE = 128  # contact-sheet tiles of smaller renders are enlarged (nearest) to about this size


class ComparisonError(RuntimeError):
    """A case could not be rendered or compared; the message says which and why."""


# -- stage ------------------------------------------------------------------------


class Stage:
    """Handles of the stage's scene and objects (see the module docstring)."""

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
                px, _ = render.render_exr(self.scene, os.path.join(_tmpdir(), "mask.exr"))
            finally:
                self.scene.render.film_transparent = False
                self.obj.material_slots[0].material = previous
                bpy.data.materials.remove(mat)
            self._masks[key] = px[..., 3] >= 0.999
        return self._masks[key]


_TMP = None


def _tmpdir():
    global _TMP
    if _TMP is None:
        import tempfile

        _TMP = tempfile.mkdtemp(prefix="lama_comparison_")
    return _TMP


def _unit_sphere_mesh():
    import bmesh  # here, not at the top: the bpy wheel makes bmesh importable only once bpy is

    sp = STAGE["sphere"]
    mesh = bpy.data.meshes.new("Lama Sphere")
    bm = bmesh.new()
    try:
        bmesh.ops.create_uvsphere(bm, u_segments=sp["segments"], v_segments=sp["rings"], radius=sp["radius"])
        for f in bm.faces:
            f.smooth = True
        bm.to_mesh(mesh)
    finally:
        bm.free()
    mesh.materials.append(None)
    return mesh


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
    mesh = _unit_sphere_mesh()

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
    """Principled BSDF with coat, set as ``core.comparison.principled_equivalent`` says."""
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


# -- cache of truth renders ---------------------------------------------------------

_SKIP_PROPS = {
    "rna_type", "name", "label", "location", "location_absolute", "width", "height", "dimensions", "select",
    "show_options", "show_preview", "show_texture", "hide", "mute", "use_custom_color", "color", "parent",
    "bl_idname", "bl_label", "bl_description", "bl_icon", "bl_static_type", "bl_width_default", "bl_width_min",
    "bl_width_max", "bl_height_default", "bl_height_min", "bl_height_max", "type", "inputs", "outputs",
    "internal_links", "bytecode", "bytecode_hash", "filepath", "warning_propagation", "color_tag",
}


def tree_fingerprint(tree, _depth=0):
    """What a node tree computes, as JSON-able data: node types, settings, unlinked input
    values, links, nested groups and OSL script text -- not names or layout.

    Part of the truth cache key, so a change to how the add-on builds the
    truth's base material (its nodes or OSL) invalidates cached truths.
    """
    if _depth > 16:
        raise ComparisonError(f"node tree {tree.name!r} nests groups deeper than 16")
    nodes = list(tree.nodes)
    index = {n.name: i for i, n in enumerate(nodes)}
    out = []
    for n in nodes:
        entry = [n.bl_idname]
        for p in n.bl_rna.properties:
            if p.identifier in _SKIP_PROPS:
                continue
            v = getattr(n, p.identifier, None)
            if p.type == "POINTER":
                if isinstance(v, bpy.types.NodeTree):
                    entry.append(["tree", tree_fingerprint(v, _depth + 1)])
                elif isinstance(v, bpy.types.Text):
                    entry.append(["text", v.as_string()])
                elif v is not None and p.identifier not in ("node_tree",):
                    entry.append([p.identifier, type(v).__name__])
            elif p.type in ("BOOLEAN", "INT", "FLOAT", "STRING", "ENUM") and not p.is_readonly:
                entry.append([p.identifier, _plain(v)])
        for s in n.inputs:
            if not s.is_linked and hasattr(s, "default_value"):
                entry.append([s.identifier, _plain(s.default_value)])
        out.append(entry)
    links = sorted([index[lk.from_node.name], lk.from_socket.identifier,
                    index[lk.to_node.name], lk.to_socket.identifier] for lk in tree.links)
    return {"nodes": out, "links": links}


def _plain(v):
    if isinstance(v, float):
        return round(v, 7)
    if isinstance(v, (bool, int, str)) or v is None:
        return v
    if isinstance(v, set):
        return sorted(v)
    try:
        return [_plain(x) for x in v]
    except TypeError:
        return str(v)


def rna_fingerprint(struct):
    """Writable plain (bool/int/float/string/enum) RNA properties of ``struct`` as a dict."""
    out = {}
    for p in struct.bl_rna.properties:
        if p.is_readonly or p.type not in ("BOOLEAN", "INT", "FLOAT", "STRING", "ENUM") or p.identifier == "name":
            continue
        out[p.identifier] = _plain(getattr(struct, p.identifier))
    return out


def scene_fingerprint(scene):
    """The render-relevant state of the stage as built and configured *now*: every Cycles
    setting, colour management, film, world nodes, lights, camera and visible objects.

    So a change to ``render.configure_cycles`` or to the stage builder invalidates
    cached truths even if nobody bumps STAGE_VERSION.
    """
    # matrix_world is only current after a depsgraph update (a render does one): without
    # this, the first key of a run (before any render) would differ from the same key later.
    for layer in scene.view_layers:
        layer.update()
    objs = {}
    for o in scene.objects:
        if o.hide_render:
            continue
        entry = {"type": o.type, "matrix": _plain([list(r) for r in o.matrix_world])}
        if o.type == "LIGHT":
            entry["light"] = rna_fingerprint(o.data)
        elif o.type == "CAMERA":
            entry["camera"] = rna_fingerprint(o.data)
        elif o.type == "MESH":
            entry["mesh"] = [len(o.data.vertices), len(o.data.polygons)]
        objs[o.name] = entry
    r = scene.render
    return {
        "cycles": rna_fingerprint(scene.cycles),
        "view": rna_fingerprint(scene.view_settings),
        "display": scene.display_settings.display_device,
        "film": {"transparent": r.film_transparent, "x": r.resolution_x, "y": r.resolution_y,
                 "percentage": r.resolution_percentage},
        "world": tree_fingerprint(scene.world.node_tree) if scene.world else None,
        "objects": objs,
    }


def truth_description(stage, case, settings, seed):
    """Everything that changes a truth render's pixels (the cache key's input).

    Call with the truth set up and Cycles configured for this render.
    """
    mats = [o.material_slots[0].material for o in [stage.base, *stage.shells] if not o.hide_render]
    return {
        "truth_version": cmp.TRUTH_VERSION,
        "blender": bpy.app.version_string,
        "stage": STAGE,
        "scene": cmp.truth_key(scene_fingerprint(stage.scene)),
        "truth": case.truth().describe(),
        # Hashed: the fingerprint holds whole OSL sources; the key only needs their identity.
        "materials": cmp.truth_key([tree_fingerprint(m.node_tree) for m in mats if m is not None]),
        "resolution": settings.resolution,
        "samples": settings.truth_samples,
        "seed": seed,
        "bounces": settings.truth_bounces,
    }


class TruthCache:
    """Truth EXRs on disk, ``<key>.exr`` + ``<key>.json`` (description, seconds).

    Looked up in ``write_dir`` first, then in each of ``read_dirs`` (e.g. the
    committed ``blend_files/truth_cache``); new renders go to ``write_dir``.
    """

    def __init__(self, write_dir, read_dirs=()):
        self.write_dir = write_dir
        self.read_dirs = [d for d in read_dirs if d and os.path.isdir(d)]

    def lookup(self, key):
        for d in ([self.write_dir] if self.write_dir else []) + self.read_dirs:
            exr, meta = os.path.join(d, key + ".exr"), os.path.join(d, key + ".json")
            if os.path.isfile(exr) and os.path.isfile(meta):
                with open(meta, encoding="utf-8") as fh:
                    return exr, json.load(fh)
        return None

    def store(self, key, exr_path, meta):
        if not self.write_dir:
            return exr_path
        os.makedirs(self.write_dir, exist_ok=True)
        dst = os.path.join(self.write_dir, key + ".exr")
        shutil.copyfile(exr_path, dst)
        tmp = os.path.join(self.write_dir, key + ".json.tmp")
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(meta, fh, indent=1, default=list)
        os.replace(tmp, os.path.join(self.write_dir, key + ".json"))  # the .json marks the entry complete
        return dst


    def prune(self, keep):
        """Delete entries of ``write_dir`` whose key is not in ``keep``; return the removed keys."""
        removed = []
        if not self.write_dir or not os.path.isdir(self.write_dir):
            return removed
        for name in sorted(os.listdir(self.write_dir)):
            key, ext = os.path.splitext(name)
            if ext in (".exr", ".json") and key not in keep:
                os.remove(os.path.join(self.write_dir, name))
                if ext == ".json":
                    removed.append(key)
        return removed


# -- rendering -----------------------------------------------------------------------


def configure(stage, samples, seed, bounces, resolution):
    render.configure(stage.scene, samples=samples, resolution=(resolution, resolution), seed=seed,
                            bounces=bounces)


def render_to(stage, path, samples, seed, bounces, resolution):
    configure(stage, samples, seed, bounces, resolution)
    px, seconds = render.render_exr(stage.scene, path)
    bad = ~np.isfinite(px[..., :3])
    if bad.any():
        raise ComparisonError(f"{path}: render has {int(bad.any(axis=2).sum())} NaN/Inf pixel(s)")
    return px, seconds


def truth_keys(stage, case, settings):
    """Set up the case's truth and return [(seed, cache key, description)] per truth seed."""
    setup_truth(stage, case)
    out = []
    for seed in settings.truth_seeds:
        configure(stage, settings.truth_samples, seed, settings.truth_bounces, settings.resolution)
        desc = truth_description(stage, case, settings, seed)
        out.append((seed, cmp.truth_key(desc), desc))
    return out


def render_truth(stage, case, settings, cache, log, done=None):
    """The two truth seeds (from the cache or rendered): ([px_a, px_b], [meta_a, meta_b]).

    ``done(i, meta)`` is called after each seed (progress reporting).
    """
    images, metas = [], []
    for i, (seed, key, desc) in enumerate(truth_keys(stage, case, settings)):
        configure(stage, settings.truth_samples, seed, settings.truth_bounces, settings.resolution)
        hit = cache.lookup(key)
        if hit is not None:
            exr, meta = hit
            images.append(render.read_exr(exr))
            metas.append(dict(meta, cached=True, cache_file=exr))
            if done:
                done(i, metas[-1])
            continue
        tmp = os.path.join(_tmpdir(), f"truth_{key}.exr")
        px, seconds = render_to(stage, tmp, settings.truth_samples, seed, settings.truth_bounces, settings.resolution)
        meta = {"key": key, "seconds": seconds, "samples": settings.truth_samples, "seed": seed,
                "created": time.strftime("%Y-%m-%d %H:%M:%S"), "description": desc}
        path = cache.store(key, tmp, meta)
        images.append(px)
        metas.append(dict(meta, cached=False, cache_file=path))
        if done:
            done(i, metas[-1])
    return images, metas


def write_exr(pixels, path):
    """Write float RGBA pixels (top row first) as a 32-bit float EXR (ZIP)."""
    h, w = pixels.shape[:2]
    rgba = np.ones((h, w, 4), dtype=np.float32)
    rgba[..., : min(4, pixels.shape[2])] = pixels[..., :4]
    img = bpy.data.images.new(".lama_exr_tmp", w, h, alpha=True, float_buffer=True)
    try:
        img.pixels.foreach_set(rgba[::-1].ravel())
        scene = bpy.data.scenes[0]
        settings = scene.render.image_settings
        settings.file_format = "OPEN_EXR"
        settings.color_depth = "32"
        settings.exr_codec = "ZIP"
        img.save_render(path, scene=scene)
    finally:
        bpy.data.images.remove(img)


# -- one run ---------------------------------------------------------------------------


class RunResult:
    def __init__(self):
        self.records = []
        self.failures = []
        self.sheets = {}
        self.seconds = 0.0

    @property
    def ok(self):
        return not self.failures


def run(out_dir, settings, cache_dir=None, read_cache_dirs=(), log=print, stage_blend=None):
    """Render the comparison set into ``out_dir``; return a :class:`RunResult`.

    Writes, per set, ``<set>/<case>/<MODE>.exr|.png`` and ``<MODE>_diff.png``,
    ``<set>/<set>_sheet.png`` and ``<set>/<set>_diff_sheet.png``; and
    ``metrics.json`` and ``report.md`` in ``out_dir``. A failed render is
    logged and recorded in ``failures`` and the run goes on.
    """
    settings.validate()
    t0 = time.perf_counter()
    os.makedirs(out_dir, exist_ok=True)
    stage = build_stage()
    if stage_blend:
        save_stage(stage, stage_blend)
    cache = TruthCache(cache_dir, read_cache_dirs)
    case_list = cmp.all_cases(settings.sets, settings.per_set)
    px = settings.resolution ** 2
    jobs = []
    for case in case_list:
        # Cached truths cost nothing: look their keys up first (cheap: materials only, no render),
        # so the remaining-time estimate is right from the start.
        try:
            cached = [cache.lookup(key) is not None for _, key, _ in truth_keys(stage, case, settings)]
        except Exception:  # noqa: BLE001 - only the estimate depends on it; the real pass reports the error
            cached = [False] * len(settings.truth_seeds)
        finally:
            clear_materials(stage)
        jobs += [("truth", 0 if hit else settings.truth_samples * px) for hit in cached]
        jobs += [("mode", settings.samples * px)] * len(settings.modes)
    progress = cmp.Progress(jobs, log)
    result = RunResult()
    job = 0
    for case in case_list:
        cdir = os.path.join(out_dir, case.set, case.name)
        os.makedirs(cdir, exist_ok=True)
        n_shells = len(case.truth().shells)
        log(f"{case.set}/{case.name}")
        # Ground truth: two seeds -> average (compared against) and noise floor.
        truth, floor, mask = None, {}, None
        finished = []

        def seed_done(i, meta, case=case, first=job, finished=finished):
            finished.append(i)
            progress.finish(first + i, 0.0 if meta["cached"] else meta["seconds"],
                            f"{case.set}/{case.name} {cmp.GROUND_TRUTH} seed {settings.truth_seeds[i]}"
                            + (" (cached)" if meta["cached"] else ""), counted=not meta["cached"])

        try:
            mask = stage.mask(n_shells, settings.resolution)
            sheets.write_png(np.repeat(mask[..., None] * np.uint8(255), 3, axis=2), os.path.join(cdir, "mask.png"))
            seeds, metas = render_truth(stage, case, settings, cache, log, seed_done)
            truth = metrics.average(*seeds)
            floor = metrics.noise_floor(seeds[0], seeds[1], mask)
            write_exr(truth.astype(np.float32), os.path.join(cdir, cmp.GROUND_TRUTH + ".exr"))
            for i in range(len(seeds)):
                shutil.copyfile(metas[i]["cache_file"], os.path.join(cdir, f"{cmp.GROUND_TRUTH}_seed{i}.exr"))
            sheets.write_png(sheets.to_display(truth), os.path.join(cdir, cmp.GROUND_TRUTH + ".png"))
            rec = _record(case, cmp.GROUND_TRUTH, settings)
            rec.update(seconds=sum(m["seconds"] for m in metas), samples=settings.truth_samples * len(seeds),
                       samples_per_seed=settings.truth_samples, seeds=list(settings.truth_seeds),
                       bounces=settings.truth_bounces, cached=all(m["cached"] for m in metas),
                       cache_keys=[m["key"] for m in metas],
                       region_mean_rgb=[float(v) for v in metrics.region_mean(truth, mask)],
                       mask_pixels=int(mask.sum()), **floor)
            result.records.append(rec)
        except Exception as e:  # noqa: BLE001 - a failed case is reported and the run continues
            _fail(result, case, cmp.GROUND_TRUTH, e, log)
            for i in range(len(settings.truth_seeds)):
                if i not in finished:
                    progress.finish(job + i, 0.0, f"{case.set}/{case.name} {cmp.GROUND_TRUTH} FAILED", counted=False)
        job += len(settings.truth_seeds)
        # The modes and the peer, each compared with the truth.
        for mode in settings.modes:
            seconds = 0.0
            try:
                if mode == cmp.PEER:
                    setup_peer(stage, case)
                else:
                    setup_mode(stage, case, mode)
                path = os.path.join(cdir, mode + ".exr")
                img, seconds = render_to(stage, path, settings.samples, 0, settings.bounces, settings.resolution)
                # A 1-sample render of the same material measures the fixed cost of a render call
                # (sync, OSL compile and JIT: 1-2 s here), so the per-sample cost of the modes can be
                # compared apart from it.
                _, seconds_1 = render_to(stage, os.path.join(_tmpdir(), "one_sample.exr"), 1, 0, settings.bounces,
                                         settings.resolution)
                sheets.write_png(sheets.to_display(img), os.path.join(cdir, mode + ".png"))
                rec = _record(case, mode, settings)
                rec.update(seconds=seconds, samples=settings.samples, bounces=settings.bounces,
                           seconds_overhead=seconds_1,
                           seconds_per_sample=max(0.0, seconds - seconds_1) / max(1, settings.samples - 1))
                if truth is None:
                    raise ComparisonError("no ground truth to compare with (its render failed, see above)")
                if np.array_equal(img[..., :3], truth[..., :3].astype(np.float32)):
                    raise ComparisonError("render is identical to the ground truth: the comparison would be void")
                rec.update(metrics.compare(img, truth, mask))
                rec.update(floor)
                sheets.write_png(sheets.difference_image(img, truth), os.path.join(cdir, mode + "_diff.png"))
                result.records.append(rec)
            except Exception as e:  # noqa: BLE001 - a failed case is reported and the run continues
                _fail(result, case, mode, e, log)
            finally:
                clear_materials(stage)
            progress.finish(job, seconds, f"{case.set}/{case.name} {mode}")
            job += 1
    # Sheets per set.
    for set_name in settings.sets:
        try:
            result.sheets[set_name] = write_set_sheets(out_dir, set_name, case_list, settings, result.records)
        except Exception as e:  # noqa: BLE001 - a sheet failure must not lose metrics.json
            result.failures.append({"set": set_name, "case": "*", "mode": "SHEET", "error": f"{type(e).__name__}: {e}"})
            log(f"FAILED contact sheet of {set_name}: {e}")
    result.seconds = time.perf_counter() - t0
    write_metrics(out_dir, result, settings)
    with open(os.path.join(out_dir, "report.md"), "w", encoding="utf-8") as fh:
        fh.write(cmp.report_markdown(result.records, result.failures, settings.to_dict(),
                                     {k: os.path.relpath(v, out_dir) for k, v in result.sheets.items()},
                                     result.seconds, bpy.app.version_string))
    _remove_tmpdir()
    return result


def _remove_tmpdir():
    """Drop this run's scratch renders (masks, 1-sample timings, truths before they are cached)."""
    global _TMP
    if _TMP is not None:
        shutil.rmtree(_TMP, ignore_errors=True)
        _TMP = None


def _record(case, mode, settings):
    return {"set": case.set, "case": case.name, "mode": mode, "label": case.label, "parameter": case.parameter,
            "resolution": settings.resolution, "ok": True,
            "resolved_mode": _resolved(case.spec(mode)) if mode in specs.MODES else None}


def _resolved(spec):
    """Modes actually used, outermost layer first (Auto resolved per level)."""
    out = []
    while isinstance(spec, specs.Layer):
        out.append(specs.resolve_mode(spec))
        spec = spec.base
    return out


def _fail(result, case, mode, exc, log):
    msg = f"{type(exc).__name__}: {exc}"
    result.failures.append({"set": case.set, "case": case.name, "mode": mode, "error": msg,
                            "traceback": traceback.format_exc(limit=6)})
    log(f"FAILED {case.set}/{case.name} {mode}: {msg}")


def write_metrics(out_dir, result, settings):
    doc = {
        "format": "lama-comparison-metrics",
        "version": 1,
        "blender": bpy.app.version_string,
        "truth_version": cmp.TRUTH_VERSION,
        "stage": STAGE,
        "settings": settings.to_dict(),
        "seconds": result.seconds,
        "records": result.records,
        "failures": result.failures,
        "summary": cmp.summarize(result.records),
    }
    path = os.path.join(out_dir, "metrics.json")
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(_finite(doc), fh, indent=1, default=list, allow_nan=False)
    return path


def _finite(obj):
    """``obj`` with NaN/Inf floats as None: JSON has no NaN, and other tools read this file."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def write_set_sheets(out_dir, set_name, case_list, settings, records):
    """Contact sheet (rows = modes + truth + peer, columns = cases) and difference sheet of one set."""
    cs = [c for c in case_list if c.set == set_name]
    if not cs:
        return None
    recs = {(r["case"], r["mode"]): r for r in records if r["set"] == set_name}
    rows = [m for m in cmp.SHEET_ROWS if m == cmp.GROUND_TRUTH or m in settings.modes]
    tiles, captions = [], []
    for mode in rows:
        trow, crow = [], []
        for c in cs:
            png = os.path.join(out_dir, set_name, c.name, mode + ".png")
            trow.append(sheets.read_png(png) if os.path.isfile(png) else None)
            r = recs.get((c.name, mode), {})
            if mode == cmp.GROUND_TRUTH and r:
                crow.append(f"FLOOR {r.get('noise_floor_rmse_down4', 0):.3f}")
            elif r.get("rmse_down4") is not None:
                crow.append(f"E {r['rmse_down4']:.3f} {r['seconds']:.1f}S")
            else:
                crow.append("")
        tiles.append(trow)
        captions.append(crow)
    res = settings.resolution
    zoom = max(1, SHEET_TILE // res)
    tiles = [[None if t is None else sheets.upscale(t, zoom) for t in row] for row in tiles]
    title = f"{set_name.upper()}: E = RMSE OF 4X4 BLOCKS VS GROUND TRUTH, SECONDS PER RENDER"
    sheet = sheets.contact_sheet(title, [cmp.MODE_LABELS[m] for m in rows], [c.label for c in cs], tiles, captions,
                                 tile_size=(res * zoom, res * zoom))
    path = os.path.join(out_dir, set_name, f"{set_name}_sheet.png")
    sheets.write_png(sheet, path)
    # Difference sheet: each render minus the truth.
    drows = [m for m in rows if m != cmp.GROUND_TRUTH]
    dtiles = []
    for mode in drows:
        drow = []
        for c in cs:
            png = os.path.join(out_dir, set_name, c.name, mode + "_diff.png")
            drow.append(sheets.upscale(sheets.read_png(png), zoom) if os.path.isfile(png) else None)
        dtiles.append(drow)
    dsheet = sheets.contact_sheet(f"{set_name.upper()}: LUMINANCE MINUS TRUTH ({sheets.DIFF_BLUR}X{sheets.DIFF_BLUR} "
                                  f"BOX), RED BRIGHTER, BLUE DARKER, FULL AT {sheets.DIFF_RANGE:g}",
                                  [cmp.MODE_LABELS[m] for m in drows], [c.label for c in cs], dtiles,
                                  tile_size=(res * zoom, res * zoom))
    sheets.write_png(dsheet, os.path.join(out_dir, set_name, f"{set_name}_diff_sheet.png"))
    return path
