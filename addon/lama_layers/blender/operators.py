"""Operators: switch a scene to OSL, make files farm-safe."""

import bpy

from . import nodes, render


class LAMA_OT_enable_osl(bpy.types.Operator):
    """Render this scene with Cycles and Open Shading Language on the CPU (Lama nodes need OSL)"""

    bl_idname = "lama.enable_osl"
    bl_label = "Use Cycles OSL on CPU"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        render.enable_osl(context.scene)
        self.report({"INFO"}, "Scene now renders with Cycles OSL on the CPU")
        return {"FINISHED"}


def convert_tree(tree):
    """Replace every Lama node in ``tree`` by a plain group node with the same tree, values and links.

    Returns the number of nodes converted. A plain group node renders the same
    without the add-on (a file opened without it would otherwise turn Lama
    nodes into NodeUndefined, which renders the inner tree's defaults).
    """
    count = 0
    for node in list(tree.nodes):
        if not isinstance(node, nodes.LamaNodeMixin):
            continue
        plain = tree.nodes.new("ShaderNodeGroup")
        plain.node_tree = node.node_tree
        plain.location, plain.width = node.location, node.width
        plain.label = node.label or node.bl_label
        plain.parent = node.parent
        for old, new in zip(node.inputs, plain.inputs, strict=True):
            if hasattr(old, "default_value"):
                new.default_value = old.default_value
            new.hide = old.hide
            for link in old.links:
                tree.links.new(link.from_socket, new)
        for old, new in zip(node.outputs, plain.outputs, strict=True):
            for link in old.links:
                tree.links.new(new, link.to_socket)
        name = node.name
        tree.nodes.remove(node)
        plain.name = name
        count += 1
    return count


def convert_file():
    """Convert the Lama nodes of every material and node group of the file; returns the count."""
    count = 0
    for mat in bpy.data.materials:
        if mat.node_tree is not None:
            count += convert_tree(mat.node_tree)
    for group in bpy.data.node_groups:
        if group.bl_idname == "ShaderNodeTree" and not group.name.startswith(".lama_"):
            count += convert_tree(group)
    return count


class LAMA_OT_convert_to_groups(bpy.types.Operator):
    """Replace Lama nodes by plain group nodes that render identically without the add-on (farm-safe files)"""

    bl_idname = "lama.convert_to_groups"
    bl_label = "Convert Lama Nodes to Plain Groups"
    bl_options = {"REGISTER", "UNDO"}

    scope: bpy.props.EnumProperty(
        name="Scope",
        items=(("MATERIAL", "Active Material", "Only the active object's active material"),
               ("FILE", "Whole File", "Every material and node group in the file")),
        default="MATERIAL")

    def execute(self, context):
        if self.scope == "FILE":
            count = convert_file()
        else:
            obj = context.object
            mat = obj.active_material if obj else None
            if mat is None or mat.node_tree is None:
                self.report({"ERROR"}, "No active material with nodes: select an object, or use Scope 'Whole File'")
                return {"CANCELLED"}
            count = convert_tree(mat.node_tree)
        self.report({"INFO"}, f"Converted {count} Lama node(s) to plain groups")
        return {"FINISHED"}


CLASSES = (LAMA_OT_enable_osl, LAMA_OT_convert_to_groups)
