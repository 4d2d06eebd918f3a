"""The lookdev stage of the turntables, built by code (bpy).

The stage renders the same on every machine and needs no asset files:

* a **shader ball** -- a sphere with one octant cut away (a concave corner: the cavity), a groove
  round its lower half, every cut edge bevelled, on a neutral pedestal -- so a material shows
  convex and concave curvature, rounded edges and self-occlusion, not only a sphere's smooth
  falloff; or **your asset** (``--object`` from ``--blend``), the stage built round it;
* an **18 % grey** diffuse sphere and a **chrome** sphere (exposure and environment references)
  and a small **colour chart** (eight ColorChecker patches, linear sRGB);
* a ground plane and either a procedural **gradient environment** with one soft hot spot and a
  **key area light**, or an **HDRI** (Blender's studio lights by name, or any EXR/HDR), rotated
  and scaled as asked; a camera (the stage's own, one fitted to keep everything in view for an
  elevation and focal length, or one from the .blend).

Everything but the subject hangs from a root empty placed under the subject and scaled to it, so
an asset of any size keeps its real size (a coat's absorption depends on it) and the references
stay in proportion. The object spin turns the subject's pivot; the light spin turns the key
light's rig and the environment.
"""

import math
from dataclasses import dataclass

import bpy
import numpy as np

# isort: split
# bmesh and mathutils exist only once bpy is imported.
import bmesh
from mathutils import Vector

from .lookdev_plan import SPINS, InputError, RenderFailed, cylinder_points, fit_camera
from .meshes import uv_sphere

STAGE_NAME = "lama_lookdev"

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
# The stage camera's elevation and lens: what a fitted camera uses unless --camera says otherwise.
CAMERA_ELEVATION = math.degrees(math.atan2(CAMERA_LOCATION[2] - CAMERA_TARGET[2], -CAMERA_LOCATION[1]))
CAMERA_FOCAL = 50.0
KEY_ENERGY = 350.0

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
# Object types a material can go on.
SHADED_TYPES = ("MESH", "CURVE", "SURFACE", "META", "FONT", "CURVES", "POINTCLOUD")


@dataclass
class Look:
    """How the stage is lit and shot, and what stands on it (defaults: the shader ball, gradient, key light)."""

    hdri: str = None  # image path
    hdri_rotation: float = 0.0  # degrees, counter-clockwise seen from above
    hdri_strength: float = 1.0
    blend: str = None  # the .blend the object and a named camera come from
    object_name: str = None
    camera: object = None  # lookdev_plan.CameraChoice
    aspect: float = 1.0  # render width / height (for the fitted camera)


@dataclass
class Stage:
    """Handles on a built lookdev stage; ``spin`` poses it for one frame."""

    scene: object
    subject: object  # carries the material under test: the shader ball or the asset
    pivot: object  # empty the subject (and the pedestal) hang from: object spin
    light_rig: object  # empty the key light hangs from: light spin
    world_mapping: object  # Mapping node rotating the environment lookup
    camera: object
    root: object = None  # everything but the subject hangs from it
    scale: float = 1.0  # of the stage round the subject
    base_rotation: float = 0.0  # radians, the HDRI's --hdri-rotation

    def set_material(self, material):
        data = self.subject.data
        data.materials.clear()
        data.materials.append(material)
        for slot in self.subject.material_slots:
            if slot.link == "OBJECT":
                slot.material = material

    def spin(self, angle, spin="object"):
        """Pose the stage for ``angle`` radians of the given spin."""
        if spin not in SPINS:
            raise ValueError(f"spin {spin!r} is not one of {', '.join(SPINS)}")
        subject_angle, light_angle = (angle, 0.0) if spin == "object" else (0.0, angle)
        self.pivot.rotation_euler = (0.0, 0.0, subject_angle)
        self.light_rig.rotation_euler = (0.0, 0.0, light_angle)
        # The Mapping node rotates the lookup vector, which turns the environment the opposite
        # way: negate so it turns with the key light (and --hdri-rotation turns it the same way).
        self.world_mapping.inputs["Rotation"].default_value = (0.0, 0.0, -(light_angle + self.base_rotation))


def build_stage(scene, material=None, look=None):
    """Build the lookdev stage into ``scene`` (objects in a ``lama_lookdev`` collection).

    ``material`` goes on the subject (``Stage.set_material`` swaps it later); ``look`` picks the
    HDRI, the asset and the camera. The scene's world is replaced. Render settings are left
    alone: ``render.configure`` sets those. Raises InputError for an asset or camera the .blend
    does not have, or an HDRI Blender cannot load -- before anything renders.
    """
    look = look or Look()
    coll = bpy.data.collections.new(STAGE_NAME)
    scene.collection.children.link(coll)
    root = _empty(coll, "lama_stage_root")
    pivot = _empty(coll, "lama_turntable_pivot")
    pivot.parent = root

    if look.object_name:
        subject = _append_object(look.blend, look.object_name, coll, SHADED_TYPES)
        centre, radius, z0, z1 = _world_bounds(scene, subject)
        # Keep the asset where and as big as it is: the stage is placed under it and scaled to it.
        # The shader ball's measures: radius BALL_RADIUS, 0.97 m above its pedestal.
        scale = max(radius / BALL_RADIUS, (z1 - z0) / (BALL_Z + BALL_RADIUS - PEDESTAL_HEIGHT), 1e-6)
        root.location = (centre[0], centre[1], z0 - PEDESTAL_HEIGHT * scale)
        root.scale = (scale, scale, scale)
        world = _world_matrix(subject)
        subject.parent = pivot
        subject.matrix_parent_inverse = _world_matrix(pivot).inverted()
        subject.matrix_basis = world
    else:
        scale = 1.0
        subject = _shader_ball(scene, coll)
        subject.parent = pivot

    pedestal = _link(coll, "lama_pedestal", _pedestal_mesh())
    pedestal.parent = pivot
    pedestal.data.materials.append(_diffuse_material(".lama_lookdev_pedestal", (0.05, 0.05, 0.05), roughness=0.5))

    ground = _link(coll, "lama_ground", _grid_mesh(".lama_lookdev_ground", 30.0, 30.0))
    ground.parent = root
    ground.data.materials.append(_diffuse_material(".lama_lookdev_ground", (0.12, 0.12, 0.12)))

    # Reference spheres front right, side by side so neither hides the other.
    r = REF_RADIUS
    grey = _link(coll, "lama_grey_18", uv_sphere(".lama_lookdev_ref_sphere", r))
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
    for obj in (grey, chrome, chart):
        obj.parent = root

    light_rig = _empty(coll, "lama_light_rig")
    light_rig.parent = root
    if look.hdri:
        world_mapping = _hdri_world(scene, look.hdri, look.hdri_strength)
    else:
        key = _key_light(coll, light_rig)
        # Area light radiance falls with its area: keep the irradiance of the unscaled stage.
        key.data.energy = KEY_ENERGY * scale * scale
        world_mapping = _gradient_world(scene)

    camera = _camera(scene, coll, look, subject if look.object_name else None, root, scale,
                     [grey, chrome, chart])
    stage = Stage(scene, subject, pivot, light_rig, world_mapping, camera, root, scale,
                  math.radians(look.hdri_rotation))
    if material is not None:
        stage.set_material(material)
    stage.spin(0.0)
    return stage


def _append_object(path, name, coll, types):
    """Append object ``name`` from ``path`` (with what it needs) and link it into ``coll``, parent cleared."""
    with bpy.data.libraries.load(path, link=False) as (src, _dst):
        available = list(src.objects)
    if name not in available:
        shown = ", ".join(map(repr, available[:12])) + (" ..." if len(available) > 12 else "")
        raise InputError(f"{path}: no object named {name!r}; it has {shown or 'none'}")
    with bpy.data.libraries.load(path, link=False) as (_src, dst):
        dst.objects = [name]
    obj = dst.objects[0]
    if obj is None:
        raise InputError(f"{path}: object {name!r} could not be appended")
    if obj.type not in types:
        kind = obj.type.lower()
        bpy.data.objects.remove(obj)
        kinds = ", ".join(t.lower() for t in types)
        raise InputError(f"{path}: object {name!r} is a {kind}; this needs a {kinds} object")
    world = _world_matrix(obj)
    obj.parent = None
    obj.matrix_basis = world
    obj.hide_render = False
    coll.objects.link(obj)
    return obj


def _depsgraph(scene):
    """The scene's evaluated depsgraph (a new scene has none until it is first evaluated)."""
    if scene.view_layers[0].depsgraph is None:
        scene.frame_set(scene.frame_current)
    return scene.view_layers[0].depsgraph


def _world_matrix(obj):
    """``obj``'s world matrix from its own and its parents' transforms (no depsgraph needed: a new
    scene's objects are not written back by an evaluation, so ``matrix_world`` may be stale)."""
    m = obj.matrix_basis.copy()
    while obj.parent is not None:
        m = obj.parent.matrix_basis @ obj.matrix_parent_inverse @ m
        obj = obj.parent
    return m


def _world_corners(obj, depsgraph=None):
    """The 8 corners of ``obj``'s bounding box (evaluated: modifiers applied) in world space."""
    local = obj.evaluated_get(depsgraph).bound_box if depsgraph is not None else obj.bound_box
    m = _world_matrix(obj)
    return np.array([list(m @ Vector(c)) for c in local])


def _world_bounds(scene, obj):
    """(centre xy, radius about it, z min, z max) of the evaluated object in world space.

    The radius is the largest horizontal distance of a vertex from the bounding box's centre (the
    bounding box's corner for objects without a mesh): the cylinder the object sweeps as it turns.
    """
    depsgraph = _depsgraph(scene)
    depsgraph.update()
    corners = _world_corners(obj, depsgraph)
    if not np.isfinite(corners).all() or np.ptp(corners, axis=0).max() <= 0:
        raise InputError(f"object {obj.name!r} has no extent to frame (empty geometry?)")
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    centre = (lo[:2] + hi[:2]) / 2
    points = corners
    ev = obj.evaluated_get(depsgraph)
    try:
        mesh = ev.to_mesh()
    except RuntimeError:
        mesh = None
    if mesh is not None and len(mesh.vertices):
        co = np.empty(len(mesh.vertices) * 3, np.float64)
        mesh.vertices.foreach_get("co", co)
        m = np.array(_world_matrix(obj))
        points = co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3]
    if mesh is not None:
        ev.to_mesh_clear()
    radius = float(np.max(np.linalg.norm(points[:, :2] - centre, axis=1)))
    return centre, radius, float(lo[2]), float(hi[2])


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
    ball = _link(coll, "lama_shader_ball", uv_sphere(".lama_lookdev_ball_src", BALL_RADIUS, 96, 48))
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
    depsgraph = _depsgraph(scene)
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


def _key_light(coll, rig):
    data = bpy.data.lights.new(".lama_lookdev_key", "AREA")
    data.shape = "DISK"
    data.size = 1.2
    data.energy = KEY_ENERGY
    key = bpy.data.objects.new("lama_key_light", data)
    coll.objects.link(key)
    key.parent = rig
    key.location = (-2.4, -2.2, 3.0)
    _aim(key, Vector((0.0, 0.0, BALL_Z)))
    return key


def _world(scene, name, map_resolution):
    """A new world of ``scene`` whose view direction passes a Mapping node (its rotation turns the
    environment); returns (node tree, mapping). The importance map's resolution is given: Automatic
    bakes far finer than a soft environment needs."""
    world = bpy.data.worlds.new(name)
    scene.world = world
    world.cycles.sampling_method = "MANUAL"
    world.cycles.sample_map_resolution = map_resolution
    nt = world.node_tree
    nt.nodes.clear()
    coord = nt.nodes.new("ShaderNodeTexCoord")
    mapping = nt.nodes.new("ShaderNodeMapping")
    mapping.vector_type = "VECTOR"
    nt.links.new(coord.outputs["Generated"], mapping.inputs["Vector"])
    return nt, mapping


def _background(nt, color, strength):
    """``color`` (a socket) as the world's background at ``strength``."""
    bg = nt.nodes.new("ShaderNodeBackground")
    bg.inputs["Strength"].default_value = strength
    nt.links.new(color, bg.inputs["Color"])
    out = nt.nodes.new("ShaderNodeOutputWorld")
    nt.links.new(bg.outputs["Background"], out.inputs["Surface"])


def _gradient_world(scene):
    """Ground / horizon / zenith gradient plus one soft hot spot; returns the Mapping node.

    Procedural, so no image file travels with the scene. The hot spot sits
    on the key light's side: it gives the chrome sphere and glossy materials
    a readable reflection and makes an environment spin visible.
    """
    # Automatic importance-map resolution took ~1.4 s per frame to bake here
    # (2 cores, OSL); 256 resolves the ~25 degree hot spot and costs ~0.1 s.
    nt, mapping = _world(scene, STAGE_NAME, 256)
    links = nt.links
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
    _background(nt, add.outputs["Result"], 1.0)
    return mapping


def _hdri_world(scene, path, strength):
    """Environment Texture of ``path`` behind a Mapping node (rotation) and a Background (strength)."""
    try:
        image = bpy.data.images.load(path, check_existing=True)
    except RuntimeError as e:
        raise InputError(f"--hdri {path}: Blender cannot load it ({e})") from None
    if image.size[0] < 1 or image.size[1] < 1:
        raise InputError(f"--hdri {path}: Blender cannot read its pixels")
    # The importance map resolves the HDRI's sun and windows; its width at most 2048 (or the image's).
    nt, mapping = _world(scene, STAGE_NAME + "_hdri", int(min(2048, max(256, image.size[0] // 2))))
    env = nt.nodes.new("ShaderNodeTexEnvironment")
    env.image = image
    env.interpolation = "Linear"
    nt.links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    _background(nt, env.outputs["Color"], strength)
    return mapping


def _camera(scene, coll, look, asset, root, scale, references):
    """The stage camera; a fitted one for an asset or a --camera elevation/focal/distance; or the .blend's."""
    choice = look.camera
    if choice is not None and choice.name:
        cam = _append_object(look.blend, choice.name, coll, ("CAMERA",))
        scene.camera = cam
        return cam
    data = bpy.data.cameras.new(".lama_lookdev_camera")
    cam = bpy.data.objects.new("lama_camera", data)
    coll.objects.link(cam)
    scene.camera = cam
    if asset is None and (choice is None or choice.is_default):
        data.lens = CAMERA_FOCAL
        data.sensor_fit = "HORIZONTAL"
        cam.location = CAMERA_LOCATION
        _aim(cam, Vector(CAMERA_TARGET))
        return cam
    elevation = CAMERA_ELEVATION if choice is None or choice.elevation is None else choice.elevation
    focal = CAMERA_FOCAL if choice is None or choice.focal is None else choice.focal
    data.lens = focal
    data.sensor_width = 36.0
    data.sensor_fit = "AUTO"
    if asset is not None:
        centre, radius, z0, z1 = _world_bounds(scene, asset)
        subject = cylinder_points(centre, radius, z0, z1)
    else:  # the shader ball, on its pedestal: the sphere's bounding cylinder
        subject = cylinder_points((0.0, 0.0), BALL_RADIUS, 0.0, BALL_Z + BALL_RADIUS)
    points = [subject]
    for obj in references:
        points.append(_world_corners(obj))
    points = np.concatenate(points)
    distance = None if choice is None or choice.distance is None else choice.distance
    location, forward = fit_camera(points, elevation, focal, look.aspect, distance=distance)
    cam.location = Vector(location)
    cam.rotation_euler = Vector(forward).to_track_quat("-Z", "Y").to_euler()
    span = float(np.linalg.norm(points - location, axis=1).max())
    data.clip_start = max(1e-4, 0.01 * scale)
    data.clip_end = max(100.0 * scale, 4 * span)
    return cam


def _aim(obj, target):
    direction = target - Vector(obj.location)
    obj.rotation_euler = direction.to_track_quat("-Z", "Y").to_euler()
