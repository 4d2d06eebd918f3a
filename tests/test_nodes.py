"""Every Lama node: created, interface = OSL metadata, bundle = protocol, copied, saved, rendered."""

import numpy as np
import pytest

from lama_layers.core import nodespec, protocol

BASE_KINDS = [k for k in nodespec.BASE_NODES if k != "shader"]
ALL_IDNAMES = [v[1] for v in nodespec.BASE_NODES.values()] + [nodespec.LAYER_IDNAME]


def _material(bpy, idname):
    mat = bpy.data.materials.new(idname)
    node = mat.node_tree.nodes.new(idname)
    return mat, node


@pytest.mark.bpy
@pytest.mark.parametrize("kind", list(nodespec.BASE_NODES))
def test_01_interface_matches_osl_metadata(blender, kind):
    from lama_layers.blender import osl, trees

    shader, idname, _label, _diffuse = nodespec.BASE_NODES[kind]
    _mat, node = _material(blender, idname)
    items = {s.name: s for s in node.node_tree.interface.items_tree if s.in_out == "INPUT"}
    for p in trees.main_params(shader):
        meta = p["meta"]
        assert {"label", "help", "page"} <= set(meta), f"{shader}.{p['name']} lacks metadata"
        sock = items[meta["label"]]
        assert sock.description == meta["help"]
        if "min" in meta and hasattr(sock, "min_value"):
            assert sock.min_value == pytest.approx(meta["min"]) and sock.max_value == pytest.approx(meta["max"])
    # and every shader, also the coating one, documents every parameter
    for s in ("lama_coating", shader):
        for p in osl.shader_params(s):
            assert p["meta"].get("label") and p["meta"].get("help"), f"{s}.{p['name']} lacks label/help"
            if not p["is_output"] and p["type"] in ("float", "int"):
                assert "min" in p["meta"] and "max" in p["meta"], f"{s}.{p['name']} lacks min/max"


@pytest.mark.bpy
@pytest.mark.parametrize("idname", ALL_IDNAMES)
def test_02_outputs_follow_the_protocol(blender, idname):
    _mat, node = _material(blender, idname)
    assert [s.name for s in node.outputs][:2] == list(protocol.OUTPUTS)
    tree = node.node_tree
    out = next(n for n in tree.nodes if n.bl_idname == "NodeGroupOutput")
    bundle = out.inputs[protocol.OUTPUT_LAMA].links[0].from_node
    assert bundle.bl_idname == "NodeCombineBundle"
    assert [(i.name, i.socket_type) for i in bundle.bundle_items] == \
        [(f.name, f.socket) for f in protocol.bundle_fields()]
    zone_out = bundle.inputs["build"].links[0].from_node
    assert [i.name for i in zone_out.input_items] == [f.name for f in protocol.BUILD_INPUTS]
    assert [i.name for i in zone_out.output_items] == [f.name for f in protocol.BUILD_OUTPUTS]
    assert bundle.inputs["version"].is_linked or bundle.inputs["version"].default_value == protocol.VERSION


@pytest.mark.bpy
def test_03_copy_save_reload_keeps_values(blender, tmp_path):
    mat, node = _material(blender, "ShaderNodeLamaConductor")
    node.preset = "COPPER"
    node.inputs["Roughness"].default_value = 0.37
    dup = mat.node_tree.nodes.new("ShaderNodeLamaConductor")
    dup.node_tree = node.node_tree
    copy = mat.copy()
    assert copy.node_tree.nodes[node.name].inputs["Roughness"].default_value == pytest.approx(0.37)
    mat.use_fake_user = True
    mat_name, node_name = mat.name, node.name
    path = str(tmp_path / "n.blend")
    blender.ops.wm.save_as_mainfile(filepath=path)
    blender.ops.wm.open_mainfile(filepath=path)
    n2 = blender.data.materials[mat_name].node_tree.nodes[node_name]
    assert n2.bl_idname == "ShaderNodeLamaConductor"
    assert n2.preset == "COPPER"
    assert tuple(n2.inputs["IOR"].default_value) == pytest.approx((0.27105, 0.67693, 1.31640), abs=1e-5)
    assert n2.inputs["Roughness"].default_value == pytest.approx(0.37)


@pytest.mark.bpy
def test_04_layer_mode_swaps_tree_and_keeps_links(blender):
    mat, layer = _material(blender, "ShaderNodeLamaLayer")
    tree = mat.node_tree
    top = tree.nodes.new("ShaderNodeLamaDielectric")
    base = tree.nodes.new("ShaderNodeLamaDiffuse")
    tree.links.new(top.outputs["Lama"], layer.inputs["Top"])
    tree.links.new(base.outputs["Lama"], layer.inputs["Base"])
    layer.inputs["Top Mix"].default_value = 0.6
    layer.lama_refresh()
    assert layer.node_tree["lama_template"] == ".lama_layer_fresnel_blend"  # Auto over diffuse
    seen = set()
    for mode in ("ROUGH_COATING", "SMOOTH_COATING", "FRESNEL_BLEND"):
        layer.mode = mode
        seen.add(layer.node_tree["lama_template"])
        assert layer.inputs["Top"].is_linked and layer.inputs["Base"].is_linked
        assert layer.inputs["Top Mix"].default_value == pytest.approx(0.6)
        scripts = [n.label for n in layer.node_tree.nodes if n.bl_idname == "ShaderNodeScript"]
        assert scripts == ([] if mode == "FRESNEL_BLEND" else ["lama_coating"])  # only the chosen mode's nodes
    assert len(seen) == 3
    # the private trees of the modes left behind were freed
    assert len([g for g in blender.data.node_groups if g.get("lama_template")]) == 1


@pytest.mark.bpy
def test_05_broken_shader_leaves_tree_intact(blender, monkeypatch):
    from lama_layers.blender import osl, trees
    from lama_layers.core import oslsource

    mat, node = _material(blender, "ShaderNodeLamaDiffuse")
    before = node.node_tree
    n_nodes = len(before.nodes)
    monkeypatch.setattr(oslsource, "inlined_source", lambda name, folder=None: "shader broken( {")
    monkeypatch.setattr(trees, "tree_stamp", lambda kind, mode=None: "forced-rebuild")
    with pytest.raises(osl.OSLCompileError, match="failed to compile"):
        trees.get_tree("diffuse")
    assert node.node_tree == before and len(before.nodes) == n_nodes
    assert blender.data.node_groups.get(".lama_diffuse") == before


@pytest.mark.render
@pytest.mark.parametrize("idname", ALL_IDNAMES)
def test_06_renders_standalone_without_nan(scene, blender, idname, tmp_exr):
    from lama_layers.blender import probe

    mat, node = _material(blender, idname)
    tree = mat.node_tree
    out = tree.nodes["Material Output"]
    if idname == nodespec.LAYER_IDNAME:
        top = tree.nodes.new("ShaderNodeLamaDielectric")
        base = tree.nodes.new("ShaderNodeLamaConductor")
        tree.links.new(top.outputs["Lama"], node.inputs["Top"])
        tree.links.new(base.outputs["Lama"], node.inputs["Base"])
        node.lama_refresh()
    elif idname == "ShaderNodeLamaShader":
        tree.links.new(tree.nodes["Principled BSDF"].outputs[0], node.inputs["Shader"])
    tree.links.new(node.outputs["BSDF"], out.inputs["Surface"])
    px, _ = probe.render_material(scene, mat, tmp_exr(), kind="furnace", resolution=16, samples=4, world=0.8)
    assert np.isfinite(px).all()
    inside = probe.inside(16)
    assert px[inside].mean() > 0.01, "rendered black"


@pytest.mark.bpy
def test_07_add_menu_lists_every_node(blender):
    from lama_layers.blender import menus, nodes

    class Layout:
        """Stands in for the UI layout the bpy module cannot draw (no GUI)."""

        def __init__(self):
            self.ops = []

        def operator(self, op, text="", **_kw):
            self.ops.append((op, text))
            return type("OpProps", (), {})()

        def separator(self):
            pass

    layout = Layout()
    menus.NODE_MT_lama_add.draw(type("Menu", (), {"layout": layout})(), None)
    assert [t for _op, t in layout.ops][:len(nodes.CLASSES)] == [c.bl_label for c in nodes.CLASSES]
    assert ("lama.convert_to_groups", "") in layout.ops and ("lama.enable_osl", "") in layout.ops
