"""OSL, honestly: SVM scenes are refused with a message that says what to do."""

import pytest

from lama_layers.core import specs

pytestmark = pytest.mark.bpy


class _Layout:
    """Records what a draw function puts in the UI (the bpy module has no GUI)."""

    def __init__(self):
        self.labels, self.ops, self.alert = [], [], False

    def box(self):
        return self

    def label(self, text="", **_kw):
        self.labels.append(text)

    def operator(self, op, **_kw):
        self.ops.append(op)

    def prop(self, *_a, **_kw):
        pass


def test_01_svm_scene_is_refused_and_one_click_fixes_it(blender, scene, tmp_exr):
    from lama_layers import api
    from lama_layers.blender import nodes, render

    mat = api.build_material("m", specs.Conductor(preset="gold"))
    scene.render.engine = "CYCLES"
    scene.cycles.shading_system = False
    with pytest.raises(render.OSLUnavailable, match="SVM.*lama.enable_osl"):
        render.render_exr(scene, tmp_exr())
    layout = _Layout()
    node = next(n for n in mat.node_tree.nodes if isinstance(n, nodes.LamaNodeMixin))
    nodes.LamaNodeMixin.draw_buttons(node, blender.context, layout)
    assert "lama.enable_osl" in layout.ops and any("OSL" in t for t in layout.labels)
    assert blender.ops.lama.enable_osl() == {"FINISHED"}
    assert render.osl_problem(scene) is None
    layout = _Layout()
    nodes.LamaNodeMixin.draw_buttons(node, blender.context, layout)
    assert layout.ops == []


def test_02_other_engines_are_refused(scene):
    from lama_layers.blender import render

    scene.render.engine = "BLENDER_EEVEE"
    assert "Cycles" in render.osl_problem(scene)


def test_03_unconnected_layer_says_what_to_connect(blender):
    from lama_layers.blender import nodes

    mat = blender.data.materials.new("m")
    layer = mat.node_tree.nodes.new("ShaderNodeLamaLayer")
    layout = _Layout()
    nodes.LamaNodeMixin.draw_buttons(layer, blender.context, layout)
    assert any("Top and Base" in t for t in layout.labels)
    base = mat.node_tree.nodes.new("ShaderNodeLamaDiffuse")
    mat.node_tree.links.new(base.outputs["Lama"], layer.inputs["Base"])
    layout = _Layout()
    nodes.LamaNodeMixin.draw_buttons(layer, blender.context, layout)
    assert any(t.endswith("to Top") for t in layout.labels)
