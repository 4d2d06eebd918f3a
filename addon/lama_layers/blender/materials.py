"""Specs -> Blender materials wired from Lama node groups (the bpy half of the API)."""

import bpy

from ..core import nodedefs as nd
from ..core import protocol, specs
from . import groups

LAYER_COPY = "{} (depth {})"


def set_input(node, inp, value):
    """Set group-node input ``inp`` (a nodedef Input) to a spec value."""
    sock = node.inputs[inp.label]
    if inp.type == nd.MENU:
        sock.default_value = inp.item(value).label
    else:
        groups.set_default(sock, value)


def _layer_group(depth):
    """The Lama Layer group for a layer at nesting ``depth``: one group nests protocol.DEPTH deep; deeper
    stacks get a copy of it per DEPTH levels (a closure zone may not run inside itself)."""
    tree = groups.get_group("layer")
    copy = depth // protocol.DEPTH
    if copy == 0:
        return tree
    name = LAYER_COPY.format(tree.name, copy * protocol.DEPTH)
    other = bpy.data.node_groups.get(name)
    if other is None or other.get(groups.STAMP_KEY) != tree.get(groups.STAMP_KEY):
        if other is not None:
            bpy.data.node_groups.remove(other)
        other = tree.copy()
        other.name = name
    return other


def add_node(tree, spec, x=0.0, y=0.0, depth=0):
    """Create the Lama group node(s) for ``spec`` in ``tree``; return the outermost node."""
    kind = specs.kind_of(spec)
    node = tree.nodes.new("ShaderNodeGroup")
    node.node_tree = _layer_group(depth) if kind == "layer" else groups.get_group(kind)
    node.location = (x, y)
    node.width = 240
    for inp in spec.NODEDEF.spec_inputs:
        value = getattr(spec, inp.key)
        if value is not None:
            set_input(node, inp, value)
    if spec.bump is not None:
        tree.links.new(add_bump(tree, spec.bump, (x - 400, y - 200)), node.inputs["Normal"])
    if kind == "layer":
        top = add_node(tree, spec.top, x - 320, y + 300, depth + 1)
        base = add_node(tree, spec.base, x - 320, y - 300, depth + 1)
        tree.links.new(top.outputs[protocol.OUTPUT_LAMA], node.inputs["Top"])
        tree.links.new(base.outputs[protocol.OUTPUT_LAMA], node.inputs["Base"])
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
    b = groups.Builder(tree)
    sep = groups.separate(b, lama_socket, location[0], location[1], "Lama")
    return groups.evaluate(b, sep.outputs[protocol.build_name(0)], location[0] + 200, location[1],
                            {"outside_ior": outside_ior}, label=f"under IOR {outside_ior:g}")
