"""The Lama shader nodes: ShaderNodeCustomGroup subclasses over shared inner trees."""

import bpy

from ..core import nodespec, presets
from . import render, trees

# Fresnel Mode values follow the OSL ints (and MaterialX's Lama enums, which differ per node).
CONDUCTOR_FRESNEL = (("0", "Scientific", "Complex IOR and extinction (measured n, k)"),
                     ("1", "Artistic", "Reflectivity and edge colour (Gulbrandsen)"))
DIELECTRIC_FRESNEL = (("0", "Artistic", "Reflectivity at normal incidence"),
                      ("1", "Scientific", "Index of refraction"))


def _set_input(node, label, value):
    sock = node.inputs.get(label)
    if sock is not None:
        sock.default_value = value


def draw_osl_warning(layout, context):
    scene = context.scene if context else None
    problem = render.osl_problem(scene) if scene else None
    if problem:
        box = layout.box()
        box.alert = True
        box.label(text="Lama nodes need Cycles with OSL on CPU", icon="ERROR")
        box.label(text=problem[:80])
        box.operator("lama.enable_osl", icon="CHECKMARK")


class LamaNodeMixin:
    """Shared behaviour: a shared inner tree per kind, the OSL warning."""

    lama_kind = ""

    @classmethod
    def poll(cls, ntree):
        return ntree.bl_idname == "ShaderNodeTree"

    def lama_tree(self):
        return trees.get_tree(self.lama_kind)

    def init(self, context):
        self.node_tree = self.lama_tree()
        self.width = 220

    def copy(self, node):
        self.node_tree = node.node_tree

    def free(self):
        # Trees are shared between nodes of a kind; Blender frees an unused one on save/reload.
        pass

    def draw_buttons(self, context, layout):
        draw_osl_warning(layout, context)
        self.draw_lama(context, layout)

    def draw_lama(self, context, layout):
        pass

    def lama_is_diffuse(self):
        return nodespec.BASE_NODES[self.lama_kind][3]


class ShaderNodeLamaDiffuse(LamaNodeMixin, bpy.types.ShaderNodeCustomGroup):
    """Lama Diffuse: Oren-Nayar diffuse with energy compensation"""

    bl_idname = "ShaderNodeLamaDiffuse"
    bl_label = "Lama Diffuse"
    lama_kind = "diffuse"


def _conductor_preset_update(self, context):
    if self.preset == "CUSTOM":
        return
    n, k = presets.conductor(self.preset.lower())
    _set_input(self, "IOR", n)
    _set_input(self, "Extinction", k)
    self.fresnel_mode = "0"


def _fresnel_update(self, context):
    _set_input(self, "Fresnel Mode", int(self.fresnel_mode))


class FresnelModeMixin(LamaNodeMixin):
    """The Fresnel Mode is a dropdown on the node, written into a hidden int input
    (so a plain group converted from the node keeps it)."""

    def init(self, context):
        super().init(context)
        self.inputs["Fresnel Mode"].hide = True

    def draw_lama(self, context, layout):
        layout.prop(self, "fresnel_mode", text="")


class ShaderNodeLamaConductor(FresnelModeMixin, bpy.types.ShaderNodeCustomGroup):
    """Lama Conductor: metal with complex Fresnel, presets of measured n, k"""

    bl_idname = "ShaderNodeLamaConductor"
    bl_label = "Lama Conductor"
    lama_kind = "conductor"

    preset: bpy.props.EnumProperty(
        name="Preset",
        description="Measured n, k (refractiveindex.info: Johnson & Christy 1972; Rakic 1995 for aluminium)",
        items=[("CUSTOM", "Custom", "Keep the IOR and Extinction inputs")]
        + [(k.upper(), k.capitalize(), f"Measured {k}") for k in presets.CONDUCTORS],
        default="CUSTOM", update=_conductor_preset_update)
    fresnel_mode: bpy.props.EnumProperty(name="Fresnel Mode", items=CONDUCTOR_FRESNEL, default="0",
                                         update=_fresnel_update)

    def draw_lama(self, context, layout):
        super().draw_lama(context, layout)
        if self.fresnel_mode == "0":
            layout.prop(self, "preset")


class ShaderNodeLamaDielectric(FresnelModeMixin, bpy.types.ShaderNodeCustomGroup):
    """Lama Dielectric: glass standalone; as a top, its reflection and its interior absorption"""

    bl_idname = "ShaderNodeLamaDielectric"
    bl_label = "Lama Dielectric"
    lama_kind = "dielectric"

    fresnel_mode: bpy.props.EnumProperty(name="Fresnel Mode", items=DIELECTRIC_FRESNEL, default="1",
                                         update=_fresnel_update)


class ShaderNodeLamaShader(LamaNodeMixin, bpy.types.ShaderNodeCustomGroup):
    """Lama Shader: wraps any Blender shader as a Lama material. A closure is opaque: under a coat
    its IOR cannot be made relative and its roughness cannot be clamped; the coat still attenuates it"""

    bl_idname = "ShaderNodeLamaShader"
    bl_label = "Lama Shader"
    lama_kind = "shader"

    diffuse: bpy.props.BoolProperty(
        name="Diffuse", default=False,
        description="Treat the wrapped shader as diffuse (Auto then uses Fresnel Blend over it)")

    def draw_lama(self, context, layout):
        layout.prop(self, "diffuse")

    def lama_is_diffuse(self):
        return self.diffuse


def _mode_update(self, context):
    self.lama_refresh()


class ShaderNodeLamaLayer(LamaNodeMixin, bpy.types.ShaderNodeCustomGroup):
    """Lama Layer: a top material over a base, with a layering mode"""

    bl_idname = nodespec.LAYER_IDNAME
    bl_label = "Lama Layer"
    lama_kind = "layer"

    mode: bpy.props.EnumProperty(name="Mode", items=[(m, label, doc) for m, label, doc in nodespec.MODES],
                                 default="AUTO", update=_mode_update)

    def resolved_mode(self):
        if self.mode != "AUTO":
            return self.mode
        base = linked_lama_node(self.inputs.get("Base"))
        return "FRESNEL_BLEND" if base is not None and base.lama_is_diffuse() else "ROUGH_COATING"

    def lama_tree(self):
        # Each layer owns a private copy of its mode's tree: Blender refuses to
        # evaluate a closure zone inside an evaluation of the *same* zone, so two
        # nested layers sharing one tree would lose the inner base (measured:
        # Fresnel Blend over Fresnel Blend rendered only the two coats).
        template = trees.get_tree("layer", self.resolved_mode())
        private = template.copy()
        private["lama_template"] = template.name
        return private

    def _tree_is_current(self):
        tree = self.node_tree
        if tree is None:
            return False
        template = trees.get_tree("layer", self.resolved_mode())
        return tree.get("lama_template") == template.name and tree.get("lama_stamp") == template.get("lama_stamp")

    def lama_refresh(self):
        """Swap in a tree of the resolved mode, keeping input values and links."""
        if self._tree_is_current():
            return
        old = self.node_tree
        self.node_tree = self.lama_tree()
        _remove_if_private(old)

    def copy(self, node):
        self.node_tree = node.node_tree.copy()

    def free(self):
        _remove_if_private(self.node_tree)

    def update(self):
        # Topology changed: Auto may resolve differently now.
        if self.mode == "AUTO" and self.node_tree is not None:
            self.lama_refresh()

    def lama_is_diffuse(self):
        top = linked_lama_node(self.inputs.get("Top"))
        return top is not None and top.lama_is_diffuse()

    def draw_lama(self, context, layout):
        layout.prop(self, "mode", text="")
        missing = [name for name in ("Top", "Base") if not self.inputs[name].is_linked]
        if missing:
            layout.label(text=f"Connect a Lama output to {' and '.join(missing)}", icon="INFO")
        if self.mode == "AUTO":
            label = dict((m, lbl) for m, lbl, _ in nodespec.MODES)[self.resolved_mode()]
            layout.label(text=f"Auto: {label}")


def _remove_if_private(tree):
    """Free a layer's private tree once no node uses it any more."""
    if tree is not None and tree.get("lama_template") and tree.users <= 1:
        bpy.data.node_groups.remove(tree)


def linked_lama_node(socket):
    """The Lama node feeding ``socket`` (through reroutes), or None."""
    if socket is None or not socket.is_linked:
        return None
    node = socket.links[0].from_node
    while node.bl_idname == "NodeReroute" and node.inputs[0].is_linked:
        node = node.inputs[0].links[0].from_node
    return node if isinstance(node, LamaNodeMixin) else None


CLASSES = (ShaderNodeLamaDiffuse, ShaderNodeLamaConductor, ShaderNodeLamaDielectric, ShaderNodeLamaShader,
           ShaderNodeLamaLayer)
