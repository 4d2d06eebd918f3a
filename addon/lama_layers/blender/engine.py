"""Which implementation a scene renders Lama materials with, and the bpy quirks of compiling OSL.

Every Lama node group carries two implementations of each material: an OSL
shader (exact: Cycles' own closures, ``layer()``, colour weights) and native
Blender nodes. The renderer picks, with no setting and no handler: a Mix
Shader between them is driven by an output of the OSL shader, which only OSL
runs (docs/engines.md). So

* Cycles with Open Shading Language on the CPU, or on an OptiX GPU: OSL;
* Cycles with SVM (every CUDA, HIP, Metal and oneAPI GPU, and the CPU with
  OSL off) and EEVEE (the viewport's Material Preview): native.
"""

import os
import sys

import bpy

OSL, NATIVE = "osl", "native"


def fix_oslquery_path():
    """Put Blender's bundled ``oslquery`` on sys.path (the bpy wheel ships it off sys.path).

    The bpy wheel has it in ``<LOCAL>/python/lib/python3.x/site-packages``,
    which Cycles' script-node compiler imports from. Idempotent.
    """
    local = bpy.utils.resource_path("LOCAL")
    ver = f"python{sys.version_info.major}.{sys.version_info.minor}"
    for folder in (os.path.join(local, "python", "lib", ver, "site-packages"),
                   os.path.join(local, "python", "lib", "site-packages")):
        if os.path.isdir(folder) and folder not in sys.path:
            sys.path.insert(0, folder)


def gpu_backend():
    """Cycles' compute device type in the preferences (NONE, CUDA, OPTIX, HIP, METAL, ONEAPI)."""
    prefs = bpy.context.preferences.addons.get("cycles")
    return getattr(prefs.preferences, "compute_device_type", "NONE") if prefs else "NONE"


def gpu_devices_enabled(backend):
    prefs = bpy.context.preferences.addons.get("cycles")
    if prefs is None or backend == "NONE":
        return False
    try:
        devices = prefs.preferences.get_devices_for_type(backend)
    except (AttributeError, TypeError, ValueError):
        return False
    return any(d.use and d.type == backend for d in devices)


def implementation(scene):
    """(OSL or NATIVE, a sentence saying why) for what ``scene`` renders Lama materials with."""
    engine = scene.render.engine
    if engine != "CYCLES":
        name = {"BLENDER_EEVEE": "EEVEE", "BLENDER_WORKBENCH": "Workbench"}.get(engine, engine)
        return NATIVE, f"{name} renders the native implementation"
    if not scene.cycles.shading_system:
        return NATIVE, "Cycles with SVM renders the native implementation (Open Shading Language is off)"
    if scene.cycles.device == "GPU":
        backend = gpu_backend()
        if backend == "OPTIX" and gpu_devices_enabled(backend):
            return OSL, "Cycles OSL on OptiX renders the exact OSL implementation"
        if backend not in ("NONE", "OPTIX") and gpu_devices_enabled(backend):
            return NATIVE, (f"Cycles on {backend} cannot run OSL and renders the native implementation "
                            "(only the CPU and OptiX run OSL)")
        # no usable GPU: Cycles falls back to the CPU, which runs OSL
    return OSL, "Cycles with Open Shading Language renders the exact OSL implementation"


# -- what a scene's Lama materials render as, and what is lost ----------------------------------------------

# What the native implementation (Cycles SVM, every GPU but OptiX, EEVEE) does differently from the exact
# OSL one, per node kind (docs/engines.md has the measurements).
NATIVE_DIFFERENCES = {
    "diffuse": "same closure as OSL (Oren-Nayar)",
    "conductor": "exact in air; under a coat a glossy lobe coloured by the Fresnel at the refracted angle",
    "dielectric": "as a top: a Fresnel mix (the smooth Fresnel at the view angle instead of Cycles' rough "
                  "albedo); standalone: a Glass BSDF tinted by the transmission tint (the reflection tint is not used)",
    "shader": "the coats' colour on it becomes grey (a shader can only be weighted)",
    "layer": "the same base situation and weight; the top's albedo as above",
}


def lama_kind(node):
    """The Lama kind of a group node ('diffuse', ..., 'layer'), or None."""
    from . import groups

    if node is None or node.bl_idname != "ShaderNodeGroup" or not groups.is_lama_group(node.node_tree):
        return None
    return node.node_tree.get(groups.KIND_KEY)


def linked_node(socket):
    """The node feeding ``socket`` through reroutes, or None."""
    if socket is None or not socket.is_linked:
        return None
    node = socket.links[0].from_node
    while node.bl_idname == "NodeReroute" and node.inputs[0].is_linked:
        node = node.inputs[0].links[0].from_node
    return node


def is_diffuse(node):
    """Whether a Lama node is diffuse for Auto (a layer: its top), or None when it cannot be told."""
    kind = lama_kind(node)
    if kind == "diffuse":
        return True
    if kind == "shader":
        sock = node.inputs.get("Diffuse")
        return bool(sock is not None and not sock.is_linked and sock.default_value > 0.5)
    if kind == "layer":
        return is_diffuse(linked_node(node.inputs.get("Top")))
    return False if kind else None


def resolved_mode(node):
    """(mode id, why) a Lama Layer group node renders with; Auto resolved as its tree does."""
    from ..core import nodedefs

    label = node.inputs["Mode"].default_value
    item = nodedefs.LAYER.input("mode").item(label)
    mode = item.id if item else "AUTO"
    if mode != "AUTO":
        return mode, ""
    base = linked_node(node.inputs["Base"])
    diffuse = is_diffuse(base)
    if diffuse is None:
        return nodedefs.auto_mode(False), "the base is not a Lama node"
    return nodedefs.auto_mode(diffuse), "the base is diffuse" if diffuse else "the base is not diffuse"


def material_problems(material):
    """Sentences about a material's Lama nodes that render something other than what they say."""
    from ..core import protocol

    out = []
    tree = material.node_tree
    if tree is None:
        return out
    for node in tree.nodes:
        if lama_kind(node) == "layer":
            missing = [s for s in ("Top", "Base") if not node.inputs[s].is_linked]
            if missing:
                out.append(f"{material.name}: {node.name} has no {' or '.join(missing)} connected "
                           "(connect a Lama output)")
            depth = nesting_depth(node)
            if depth > protocol.DEPTH:
                out.append(f"{material.name}: {node.name} nests {depth} layers of one group; one Lama Layer group "
                           f"nests {protocol.DEPTH} deep (build deeper stacks with lama_layers.api)")
    return out


def nesting_depth(node, seen=None):
    """Layers of the same group nested under (and including) this layer node."""
    seen = seen or set()
    if lama_kind(node) != "layer" or node.as_pointer() in seen:
        return 0
    seen = seen | {node.as_pointer()}
    below = [linked_node(node.inputs[s]) for s in ("Top", "Base")]
    deepest = max((nesting_depth(n, seen) for n in below
                   if n is not None and n.node_tree == node.node_tree), default=0)
    return 1 + deepest


def scene_materials(scene):
    mats = []
    for obj in scene.objects:
        for slot in getattr(obj, "material_slots", ()):
            if slot.material is not None and slot.material not in mats:
                mats.append(slot.material)
    return mats


def uses_lama(material):
    tree = material.node_tree
    return tree is not None and any(lama_kind(n) for n in tree.nodes)


def report(scene):
    """Lines for a render of ``scene``: which implementation renders its Lama materials, and problems."""
    mats = [m for m in scene_materials(scene) if uses_lama(m)]
    if not mats:
        return []
    impl, why = implementation(scene)
    names = ", ".join(m.name for m in mats[:6]) + (" ..." if len(mats) > 6 else "")
    lines = [f"Lama Layers: {why}: {len(mats)} material(s) ({names})"]
    if impl == NATIVE:
        shaders = [m.name for m in mats for n in m.node_tree.nodes if lama_kind(n) == "shader"]
        if shaders:
            lines.append("Lama Layers: WARNING: a Lama Shader under a coloured coat renders the coat's colour grey "
                         f"in the native implementation ({', '.join(dict.fromkeys(shaders))}); "
                         "Cycles with OSL renders it exactly")
    for m in mats:
        lines += [f"Lama Layers: WARNING: {p}" for p in material_problems(m)]
    return lines
