"""Specs -> Blender materials wired from Lama nodes (the bpy half of the API)."""

import bpy

from ..core import protocol, specs
from . import trees

# spec field -> socket label, per node kind
_SOCKETS = {
    specs.Diffuse: {"color": "Color", "roughness": "Roughness"},
    specs.Conductor: {"tint": "Tint", "ior": "IOR", "extinction": "Extinction", "reflectivity": "Reflectivity",
                      "edge_color": "Edge Color", "roughness": "Roughness"},
    specs.Dielectric: {"reflection_tint": "Reflection Tint", "transmission_tint": "Transmission Tint", "ior": "IOR",
                       "reflectivity": "Reflectivity", "roughness": "Roughness",
                       "absorption_color": "Absorption Color", "absorption_radius": "Absorption Radius"},
    specs.Layer: {"top_mix": "Top Mix", "top_thickness": "Top Thickness"},
}
_IDNAMES = {specs.Diffuse: "ShaderNodeLamaDiffuse", specs.Conductor: "ShaderNodeLamaConductor",
            specs.Dielectric: "ShaderNodeLamaDielectric", specs.Layer: "ShaderNodeLamaLayer"}


def _value(sock, v):
    if isinstance(v, tuple) and len(getattr(sock, "default_value", ())) == 4:
        return (*v, 1.0)
    return v


def add_node(tree, spec, x=0, y=0):
    """Create the Lama node(s) for ``spec`` in ``tree``; return the top node."""
    node = tree.nodes.new(_IDNAMES[type(spec)])
    node.location = (x, y)
    for field, label in _SOCKETS[type(spec)].items():
        sock = node.inputs[label]
        sock.default_value = _value(sock, getattr(spec, field))
    if isinstance(spec, specs.Conductor):
        node.fresnel_mode = "1" if spec.fresnel_mode == "artistic" else "0"
    elif isinstance(spec, specs.Dielectric):
        node.fresnel_mode = "0" if spec.fresnel_mode == "artistic" else "1"
    if spec.bump is not None:
        tree.links.new(add_bump(tree, spec.bump, (x - 400, y - 200)), node.inputs["Normal"])
    if isinstance(spec, specs.Layer):
        node.mode = spec.mode
        top = add_node(tree, spec.top, x - 320, y + 260)
        base = add_node(tree, spec.base, x - 320, y - 260)
        tree.links.new(top.outputs[protocol.OUTPUT_LAMA], node.inputs["Top"])
        tree.links.new(base.outputs[protocol.OUTPUT_LAMA], node.inputs["Base"])
        node.lama_refresh()  # Auto resolves from the base now linked
    return node


def add_bump(tree, bump, location=(0, 0)):
    """Noise texture on object coordinates -> Bump; returns the Normal output socket."""
    x, y = location
    coords = tree.nodes.new("ShaderNodeTexCoord")
    coords.location = (x - 400, y)
    noise = tree.nodes.new("ShaderNodeTexNoise")
    noise.location = (x - 200, y)
    noise.inputs["Scale"].default_value = bump.scale
    noise.inputs["Detail"].default_value = 2.0
    tree.links.new(coords.outputs["Object"], noise.inputs["Vector"])
    node = tree.nodes.new("ShaderNodeBump")
    node.location = (x, y)
    node.inputs["Strength"].default_value = bump.strength
    node.inputs["Distance"].default_value = bump.distance
    tree.links.new(noise.outputs["Fac"], node.inputs["Height"])
    return node.outputs["Normal"]


def build_material(name, spec, outside_ior=1.0):
    mat = bpy.data.materials.new(name)
    tree = mat.node_tree
    try:
        tree.nodes.clear()
        out = tree.nodes.new("ShaderNodeOutputMaterial")
        out.location = (600, 0)
        node = add_node(tree, spec, 0, 0)
        if outside_ior == 1.0:
            tree.links.new(node.outputs[protocol.OUTPUT_BSDF], out.inputs["Surface"])
        else:
            tree.links.new(evaluate_under(tree, node.outputs[protocol.OUTPUT_LAMA], outside_ior), out.inputs["Surface"])
        if isinstance(spec, specs.Dielectric):
            tree.links.new(node.outputs["Volume"], out.inputs["Volume"])
    except Exception:
        bpy.data.materials.remove(mat)  # no half-built material left behind
        raise
    mat["lama_spec"] = repr(specs.spec_to_dict(spec))
    return mat


def evaluate_under(tree, lama_socket, outside_ior, location=(300, -200)):
    """The shader of a Lama bundle evaluated under a medium of IOR ``outside_ior``."""
    g = trees._Graph(tree)
    sep = trees._separate(g, lama_socket, location[0], location[1], "Lama")
    ev = trees._evaluate(g, sep.outputs["build"], location[0] + 200, location[1], label=f"under IOR {outside_ior:g}")
    ev.inputs["outside_ior"].default_value = outside_ior
    return ev.outputs["bsdf"]

