"""The shader editor's Add > Lama menu."""

import bpy

from . import nodes


class NODE_MT_lama_add(bpy.types.Menu):
    bl_idname = "NODE_MT_lama_add"
    bl_label = "Lama"

    def draw(self, context):
        layout = self.layout
        for cls in nodes.CLASSES:
            op = layout.operator("node.add_node", text=cls.bl_label)
            op.type = cls.bl_idname
            op.use_transform = True
        layout.separator()
        layout.operator("lama.convert_to_groups")
        layout.operator("lama.enable_osl")


def draw_add_menu(self, context):
    if context.space_data is not None and getattr(context.space_data, "tree_type", "") == "ShaderNodeTree":
        self.layout.menu(NODE_MT_lama_add.bl_idname)


HOST_MENU = "NODE_MT_shader_node_add_all"
CLASSES = (NODE_MT_lama_add,)


def register():
    getattr(bpy.types, HOST_MENU).append(draw_add_menu)


def unregister():
    getattr(bpy.types, HOST_MENU).remove(draw_add_menu)
