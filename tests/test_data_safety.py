"""Nothing lost: copying, duplicating, appending, linking, undoing and reopening Lama materials keeps what
renders (issue: a copied material's original lost its layer tree on save); Auto picks the right mode in a
fresh file; the sidebar and the render report say what renders."""

import numpy as np
import pytest

from lama_layers.core import specs

RES = 16
SPEC = specs.Layer(top=specs.Dielectric(roughness=0.1), base=specs.Conductor(preset="gold"), mode="SMOOTH_COATING")


def _render(bpy, mat, path):
    from lama_lab import probe

    px, _ = probe.render_material(bpy.context.scene, mat, path, resolution=RES, samples=4)
    return px


def _layer(mat):
    return next(n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeGroup" and n.node_tree.name == "Lama Layer")


def _object_with(bpy, mat):
    mesh = bpy.data.meshes.new("m")
    mesh.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [(0, 1, 2)])
    obj = bpy.data.objects.new("o", mesh)
    bpy.context.scene.collection.objects.link(obj)
    obj.data.materials.append(mat)
    bpy.context.view_layer.objects.active = obj
    return obj


@pytest.mark.render
def test_01_copy_new_button_save_reopen_render(blender, tmp_path):
    """Material.copy() and the slot's New button (bpy.ops.material.new) keep the original and the copy whole."""
    from lama_layers import api

    orig = api.build_material("orig", SPEC)
    orig.use_fake_user = True
    before = _render(blender, orig, str(tmp_path / "before.exr"))
    copy = orig.copy()
    copy.use_fake_user = True
    _object_with(blender, orig)
    assert blender.ops.material.new() == {"FINISHED"}
    new = [m for m in blender.data.materials if m.name.startswith("orig.")]
    assert new, "the New button made no copy"
    names = [orig.name, copy.name] + [m.name for m in new]
    for m in new:
        m.use_fake_user = True
    path = str(tmp_path / "dup.blend")
    blender.ops.wm.save_as_mainfile(filepath=path)
    blender.ops.wm.open_mainfile(filepath=path)
    for name in names:
        mat = blender.data.materials[name]
        layer = next(n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeGroup" and
                     n.node_tree and n.node_tree.name == "Lama Layer")
        assert layer.node_tree is not None
        after = _render(blender, mat, str(tmp_path / f"{name}.exr"))
        assert np.abs(after - before).max() < 1e-6, name


@pytest.mark.render
@pytest.mark.parametrize("link", [False, True], ids=["append", "link"])
def test_02_append_and_link_into_a_fresh_file(blender, tmp_path, link):
    from lama_layers import api

    mat = api.build_material("coated gold", SPEC)
    mat.use_fake_user = True
    before = _render(blender, mat, str(tmp_path / "before.exr"))
    path = str(tmp_path / "lib.blend")
    blender.ops.wm.save_as_mainfile(filepath=path)
    blender.ops.wm.read_factory_settings(use_empty=True)
    with blender.data.libraries.load(path, link=link) as (src, dst):
        dst.materials = ["coated gold"]
    after = _render(blender, dst.materials[0], str(tmp_path / "after.exr"))
    assert np.abs(after - before).max() < 1e-6


@pytest.mark.render
def test_03_a_users_group_holding_lama_nodes_survives_copy_and_reopen(blender, tmp_path):
    """A user's own node group wrapping a Lama Layer, used by two materials, copied, saved, reopened."""
    from lama_layers import api
    from lama_layers.blender import materials

    group = blender.data.node_groups.new("My Car Paint", "ShaderNodeTree")
    group.interface.new_socket("BSDF", in_out="OUTPUT", socket_type="NodeSocketShader")
    node = materials.add_node(group, SPEC)
    out = group.nodes.new("NodeGroupOutput")
    group.links.new(node.outputs["BSDF"], out.inputs[0])
    mats = []
    for name in ("a", "b"):
        mat = blender.data.materials.new(name)
        mat.node_tree.nodes.clear()
        g = mat.node_tree.nodes.new("ShaderNodeGroup")
        g.node_tree = group
        o = mat.node_tree.nodes.new("ShaderNodeOutputMaterial")
        mat.node_tree.links.new(g.outputs[0], o.inputs["Surface"])
        mat.use_fake_user = True
        mats.append(mat.name)
    group.copy().use_fake_user = True
    before = _render(blender, blender.data.materials["a"], str(tmp_path / "before.exr"))
    direct = _render(blender, api.build_material("direct", SPEC), str(tmp_path / "direct.exr"))
    assert np.abs(before - direct).max() < 1e-6
    path = str(tmp_path / "g.blend")
    blender.ops.wm.save_as_mainfile(filepath=path)
    blender.ops.wm.open_mainfile(filepath=path)
    for name in mats:
        after = _render(blender, blender.data.materials[name], str(tmp_path / f"{name}.exr"))
        assert np.abs(after - before).max() < 1e-6


@pytest.mark.bpy
def test_04_undo_and_redo_keep_the_mode_and_the_group(blender):
    from lama_layers import api

    mat = api.build_material("m", SPEC)
    layer = _layer(mat)
    name = layer.name
    blender.ops.ed.undo_push(message="built")
    layer.inputs["Mode"].default_value = "Fresnel Blend"
    blender.ops.ed.undo_push(message="mode")
    assert blender.ops.ed.undo() == {"FINISHED"}
    layer = blender.data.materials["m"].node_tree.nodes[name]
    assert layer.inputs["Mode"].default_value == "Smooth Coating" and layer.node_tree.name == "Lama Layer"
    assert blender.ops.ed.redo() == {"FINISHED"}
    layer = blender.data.materials["m"].node_tree.nodes[name]
    assert layer.inputs["Mode"].default_value == "Fresnel Blend"


@pytest.mark.render
def test_05_auto_over_a_diffuse_is_fresnel_blend_in_a_fresh_file(blender, tmp_path):
    """Regression (issue: linking a Lama Diffuse into an Auto layer kept Rough Coating): Auto is resolved
    inside the tree, from what is linked now."""
    from lama_layers import api
    from lama_layers.blender import engine, groups

    coat = specs.Dielectric(roughness=0.1, absorption_color=(0.3, 0.3, 0.9))
    white = specs.Diffuse(color=(1, 1, 1))
    auto = api.build_material("auto", specs.Layer(top=coat, base=white, mode="AUTO", top_thickness=1.0))
    fb = api.build_material("fb", specs.Layer(top=coat, base=white, mode="FRESNEL_BLEND", top_thickness=1.0))
    a = _render(blender, auto, str(tmp_path / "a.exr"))
    assert np.abs(a - _render(blender, fb, str(tmp_path / "f.exr"))).max() < 1e-6
    layer = _layer(auto)
    assert engine.resolved_mode(layer) == ("FRESNEL_BLEND", "the base is diffuse")
    # relink a conductor into Base: now Rough Coating, with no handler and no refresh
    gold = auto.node_tree.nodes.new("ShaderNodeGroup")
    gold.node_tree = groups.get_group("conductor")
    auto.node_tree.links.new(gold.outputs["Lama"], layer.inputs["Base"])
    assert engine.resolved_mode(layer) == ("ROUGH_COATING", "the base is not diffuse")
    rc = api.build_material("rc", specs.Layer(top=coat, base=specs.Conductor(), mode="ROUGH_COATING",
                                              top_thickness=1.0))
    relinked = _render(blender, auto, str(tmp_path / "a2.exr"))
    assert np.abs(relinked - _render(blender, rc, str(tmp_path / "r.exr"))).max() < 1e-6


class _Layout:
    """Records what a draw function puts in the UI (the bpy module has no GUI)."""

    def __init__(self):
        self.labels = []

    def column(self):
        return self

    def label(self, text="", **_kw):
        self.labels.append(text)


@pytest.mark.bpy
def test_06_the_sidebar_says_what_renders_and_what_is_missing(blender, scene):
    from lama_layers import api
    from lama_layers.blender import ui

    mat = api.build_material("m", specs.Layer(top=specs.Dielectric(), base=specs.Diffuse()))
    layer = _layer(mat)
    scene.render.engine = "CYCLES"
    scene.cycles.shading_system = True
    layout = _Layout()
    ui.draw_node_info(layout, layer, scene)
    assert any("exact OSL" in t for t in layout.labels) and "Auto: Fresnel Blend (the base is diffuse)" in layout.labels
    assert any("ignores the coat's absorption" in t for t in layout.labels)  # and what to pick instead
    scene.cycles.shading_system = False
    layout = _Layout()
    ui.draw_node_info(layout, layer, scene)
    assert any("SVM" in t for t in layout.labels) and any(t.startswith("Native:") for t in layout.labels)
    mat.node_tree.links.remove(layer.inputs["Top"].links[0])
    layout = _Layout()
    ui.draw_node_info(layout, layer, scene)
    assert "Connect a Lama output to Top" in layout.labels


@pytest.mark.render
def test_07_a_render_reports_its_implementation_once_without_false_gpu_warnings(blender, tmp_path, capfd):
    from lama_lab import probe, render
    from lama_layers import api
    from lama_layers.blender import handlers

    scene = blender.context.scene
    mat = api.build_material("reported", SPEC)
    probe.build(scene, mat, resolution=8, samples=1, backend="svm")
    handlers._reported.clear()  # what earlier tests rendered
    capfd.readouterr()
    render.render_exr(scene, str(tmp_path / "r.exr"))
    render.render_exr(scene, str(tmp_path / "r2.exr"))  # frame after frame: said once
    out = capfd.readouterr().out
    assert out.count("Lama Layers:") == 1 and "native implementation" in out and "reported" in out
    # a GPU device type chosen but no GPU present: Cycles renders on the CPU, with OSL -- no warning
    prefs = blender.context.preferences.addons["cycles"].preferences
    prefs.compute_device_type = "CUDA"
    scene.cycles.device = "GPU"
    scene.cycles.shading_system = True
    render.render_exr(scene, str(tmp_path / "g.exr"))
    out = capfd.readouterr().out
    assert "exact OSL implementation" in out and "Lama Layers: WARNING" not in out
    prefs.compute_device_type = "NONE"
