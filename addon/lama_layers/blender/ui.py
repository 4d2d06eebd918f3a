"""The shader editor's Add > Lama menu and the Lama sidebar panel."""

import bpy

from ..core import nodedefs as nd
from . import groups


class LAMA_OT_add_node(bpy.types.Operator):
    """Add a Lama node (a Lama node group) to the shader editor"""

    bl_idname = "lama.add_node"
    bl_label = "Add Lama Node"
    bl_options = {"REGISTER", "UNDO"}

    kind: bpy.props.EnumProperty(name="Kind", items=[(k, d.label, d.doc) for k, d in nd.NODES.items()])

    @classmethod
    def poll(cls, context):
        space = context.space_data
        return space is not None and getattr(space, "tree_type", "") == "ShaderNodeTree" and space.edit_tree is not None

    def execute(self, context):
        tree = groups.get_group(self.kind)
        bpy.ops.node.add_node(type="ShaderNodeGroup", use_transform=True,
                              settings=[{"name": "node_tree", "value": f"bpy.data.node_groups[{tree.name!r}]"}])
        return {"FINISHED"}


class NODE_MT_lama_add(bpy.types.Menu):
    bl_idname = "NODE_MT_lama_add"
    bl_label = "Lama"

    def draw(self, context):
        for kind, d in nd.NODES.items():
            self.layout.operator(LAMA_OT_add_node.bl_idname, text=d.label).kind = kind


def draw_add_menu(self, context):
    if context.space_data is not None and getattr(context.space_data, "tree_type", "") == "ShaderNodeTree":
        self.layout.menu(NODE_MT_lama_add.bl_idname)


HOST_MENU = "NODE_MT_shader_node_add_all"
CLASSES = (LAMA_OT_add_node, NODE_MT_lama_add)


def register():
    getattr(bpy.types, HOST_MENU).append(draw_add_menu)


def unregister():
    getattr(bpy.types, HOST_MENU).remove(draw_add_menu)
