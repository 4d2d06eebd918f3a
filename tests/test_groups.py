"""Every Lama node group: its interface is its node definition, its bundle is the protocol, and
copies, saves, reopens and rebuilds keep a user's values."""

import re

import pytest

from lama_layers.core import nodedefs as nd
from lama_layers.core import protocol

pytestmark = pytest.mark.bpy

_SOCKET = {nd.FLOAT: "NodeSocketFloat", nd.COLOR: "NodeSocketColor", nd.VECTOR: "NodeSocketVector",
           nd.NORMAL: "NodeSocketVector", nd.MENU: "NodeSocketMenu", nd.BUNDLE: "NodeSocketBundle",
           nd.SHADER: "NodeSocketShader"}


def _group(kind):
    from lama_layers.blender import groups

    return groups.get_group(kind)


def _items(tree, in_out):
    return [i for i in tree.interface.items_tree if i.item_type == "SOCKET" and i.in_out == in_out]


@pytest.mark.parametrize("kind", list(nd.NODES))
def test_01_interface_is_the_node_definition(blender, kind):
    d = nd.NODES[kind]
    tree = _group(kind)
    assert tree.name == d.label and tree.description == d.doc
    inputs = _items(tree, "INPUT")
    assert [s.name for s in inputs] == [i.label for i in d.inputs]
    for sock, inp in zip(inputs, d.inputs, strict=True):
        assert sock.bl_socket_idname == _SOCKET[inp.type], inp.label
        assert sock.description == inp.doc
        if inp.type == nd.FLOAT:
            assert sock.default_value == pytest.approx(inp.default)
            assert (sock.min_value, sock.max_value) == pytest.approx((inp.min, inp.max))
        elif inp.type in (nd.COLOR, nd.VECTOR):
            assert tuple(sock.default_value)[:3] == pytest.approx(inp.default)
        elif inp.type == nd.MENU:
            assert sock.default_value == inp.item(inp.default).label
        if inp.page != "Main":
            assert sock.parent.name == inp.page
    assert [s.name for s in _items(tree, "OUTPUT")] == [o.name for o in d.outputs]


@pytest.mark.parametrize("kind", list(nd.NODES))
def test_02_bundle_and_closures_follow_the_protocol(blender, kind):
    tree = _group(kind)
    out = next(n for n in tree.nodes if n.bl_idname == "NodeGroupOutput")
    bundle = out.inputs[protocol.OUTPUT_LAMA].links[0].from_node
    assert [(i.name, i.socket_type) for i in bundle.bundle_items] == \
        [(f.name, f.socket) for f in protocol.bundle_fields()]
    zones = {link.from_node for f in protocol.BUILD_FIELDS for link in bundle.inputs[f.name].links}
    assert len(zones) == (protocol.DEPTH if kind == "layer" else 1)  # a layer: one zone per nesting depth
    for zone in zones:
        assert [i.name for i in zone.input_items] == [f.name for f in protocol.BUILD_INPUTS]
        assert [i.name for i in zone.output_items] == [f.name for f in protocol.BUILD_OUTPUTS]
    version = bundle.inputs["version"]
    assert version.is_linked or version.default_value == protocol.VERSION


def test_03_every_shader_takes_the_whole_situation(blender):
    from lama_layers.blender import osl
    from lama_layers.core import oslsource

    for shader in oslsource.SHADERS:
        names = [p["name"] for p in osl.shader_params(shader) if not p["is_output"]]
        assert [n for n in names if n in {f.name for f in protocol.BUILD_INPUTS}] == \
            [f.name for f in protocol.BUILD_INPUTS], shader
        for p in osl.shader_params(shader):
            assert p["meta"].get("label") and p["meta"].get("help"), f"{shader}.{p['name']} lacks label/help"


def _material(bpy, kind, name="m"):
    mat = bpy.data.materials.new(name)
    node = mat.node_tree.nodes.new("ShaderNodeGroup")
    node.node_tree = _group(kind)
    node.name = "Lama"
    return mat, node


def test_04_copy_save_reopen_keeps_values_and_groups(blender, tmp_path):
    mat, node = _material(blender, "conductor")
    node.inputs["Preset"].default_value = "Copper"
    node.inputs["Roughness"].default_value = 0.37
    mat.use_fake_user = True
    copy = mat.copy()
    copy.use_fake_user = True
    assert copy.node_tree.nodes["Lama"].node_tree == node.node_tree
    names = (mat.name, copy.name)
    path = str(tmp_path / "n.blend")
    blender.ops.wm.save_as_mainfile(filepath=path)
    blender.ops.wm.open_mainfile(filepath=path)
    for name in names:
        n2 = blender.data.materials[name].node_tree.nodes["Lama"]
        assert n2.node_tree is not None and n2.node_tree.name == "Lama Conductor"
        assert n2.inputs["Preset"].default_value == "Copper"
        assert n2.inputs["Roughness"].default_value == pytest.approx(0.37)


def test_05_a_stale_group_is_rebuilt_keeping_the_nodes_values(blender, monkeypatch):
    from lama_layers.blender import groups

    mat, node = _material(blender, "layer")
    node.inputs["Mode"].default_value = "Smooth Coating"
    node.inputs["Top Thickness"].default_value = 2.5
    old = node.node_tree
    old[groups.STAMP_KEY] = "an older add-on"
    fresh = groups.get_group("layer")
    assert fresh is not old and node.node_tree == fresh and fresh.name == "Lama Layer"
    assert node.inputs["Mode"].default_value == "Smooth Coating"
    assert node.inputs["Top Thickness"].default_value == pytest.approx(2.5)


def test_06_a_broken_shader_leaves_the_groups_intact(blender, monkeypatch):
    from lama_layers.blender import groups, osl
    from lama_layers.core import oslsource

    mat, node = _material(blender, "diffuse")
    before = node.node_tree
    n_nodes = len(before.nodes)
    monkeypatch.setattr(oslsource, "inlined_source", lambda name: "shader broken( {")
    monkeypatch.setattr(groups, "group_stamp", lambda kind: "forced-rebuild")
    with pytest.raises(osl.OSLCompileError, match="failed to compile"):
        groups.get_group("diffuse")
    assert node.node_tree == before and len(before.nodes) == n_nodes
    assert blender.data.node_groups.get("Lama Diffuse") == before
    assert not [g for g in blender.data.node_groups if g.name.endswith(".building")]
    copies = [d.name for d in [*blender.data.node_groups, *blender.data.texts] if re.search(r"\.\d{3,}$", d.name)]
    assert not copies, f"the library's stale copy left behind: {copies}"


def test_06b_compiling_leaves_no_folder_behind(blender, monkeypatch, tmp_path):
    """Each compile works in a lama_osl_* folder and removes it, whether the shader compiles or not
    (the first build left 340 of them in a day)."""
    import tempfile

    from lama_layers.blender import osl

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    assert osl.compile_source("shader ok(output color c = 1) { c = 0.5; }", "ok")
    with pytest.raises(osl.OSLCompileError):
        osl.compile_source("shader broken( {", "broken")
    assert list(tmp_path.iterdir()) == []


def test_07_add_menu_lists_every_node(blender):
    from lama_layers.blender import ui

    class Layout:
        """Stands in for the UI layout the bpy module cannot draw (no GUI)."""

        def __init__(self):
            self.ops = []

        def operator(self, op, text="", **_kw):
            props = type("OpProps", (), {})()
            self.ops.append((op, text, props))
            return props

    layout = Layout()
    ui.NODE_MT_lama_add.draw(type("Menu", (), {"layout": layout})(), None)
    assert [t for _op, t, _p in layout.ops] == [d.label for d in nd.NODES.values()]
    assert [p.kind for _op, _t, p in layout.ops] == list(nd.NODES)
