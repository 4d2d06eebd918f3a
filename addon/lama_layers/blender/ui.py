"""The shader editor's Add > Lama menu and the Lama sidebar panel."""

import bpy

from ..core import nodedefs as nd
from . import engine, groups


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


class NODE_PT_lama(bpy.types.Panel):
    """The active Lama node: which implementation renders it, what its Auto mode is, what is missing."""

    bl_space_type = "NODE_EDITOR"
    bl_region_type = "UI"
    bl_category = "Lama"
    bl_label = "Lama"

    @classmethod
    def poll(cls, context):
        node = getattr(context, "active_node", None)
        return engine.lama_kind(node) is not None

    def draw(self, context):
        draw_node_info(self.layout, context.active_node, context.scene)


def draw_node_info(layout, node, scene):
    kind = engine.lama_kind(node)
    impl, why = engine.implementation(scene)
    col = layout.column()
    col.label(text=why, icon="SHADING_RENDERED")
    if impl == engine.NATIVE:
        col.label(text="Native: " + engine.NATIVE_DIFFERENCES[kind], icon="INFO")
    if kind == "layer":
        mode, reason = engine.resolved_mode(node)
        label = nd.LAYER.input("mode").item(mode).label
        if node.inputs["Mode"].default_value == "Auto":
            col.label(text=f"Auto: {label}" + (f" ({reason})" if reason else ""))
            if mode == "FRESNEL_BLEND":
                col.label(text="It ignores the coat's absorption and IOR: Smooth Coating models them", icon="INFO")
        missing = [s for s in ("Top", "Base") if not node.inputs[s].is_linked]
        if missing:
            col.label(text=f"Connect a Lama output to {' and '.join(missing)}", icon="ERROR")
    return col


HOST_MENU = "NODE_MT_shader_node_add_all"
CLASSES = (LAMA_OT_add_node, NODE_MT_lama_add, NODE_PT_lama)


def register():
    getattr(bpy.types, HOST_MENU).append(draw_add_menu)


def unregister():
    getattr(bpy.types, HOST_MENU).remove(draw_add_menu)
