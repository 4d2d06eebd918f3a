"""The shipped node-group library is generated from the current builders."""

import re

import pytest

from lama_layers.core import nodedefs

from .helpers import import_script


@pytest.mark.bpy
def test_01_library_is_up_to_date(blender):
    build_node_groups = import_script("build_node_groups")
    from lama_layers.blender import groups

    with blender.data.libraries.load(build_node_groups.OUT) as (src, dst):
        dst.node_groups = [n for n in src.node_groups if n in {d.label for d in nodedefs.NODES.values()}]
    loaded = {g.name: g for g in dst.node_groups}
    for kind, d in nodedefs.NODES.items():
        assert d.label in loaded, f"{d.label} missing: run `python scripts/build_node_groups.py`"
        assert loaded[d.label].get(groups.STAMP_KEY) == groups.group_stamp(kind), \
            f"{d.label} is stale: run `python scripts/build_node_groups.py`"
        assert loaded[d.label].asset_data is not None


def _made(blender):
    """What the file holds of the Lama groups: per node group its nodes, links, stamps and flags; per text its
    source and flags."""
    from lama_layers.blender import groups

    out = {}
    for g in blender.data.node_groups:
        nodes = sorted((n.bl_idname, n.name, n.label, tuple(n.location)) for n in g.nodes)
        links = sorted((lk.from_node.name, lk.from_socket.identifier, lk.to_node.name, lk.to_socket.identifier)
                       for lk in g.links)
        out[g.name] = (nodes, links, g.get(groups.STAMP_KEY), g.get(groups.KIND_KEY), g.use_fake_user,
                       g.asset_data is None)
    for t in blender.data.texts:
        out["text " + t.name] = (t.as_string(), t.use_fake_user)
    return out


@pytest.mark.bpy
def test_02_the_add_on_appends_the_library_and_it_is_what_the_builders_make(blender, monkeypatch):
    """In a fresh file every group comes from the library (the builders are not called), with what it needs merged
    into what the file has (no "X.001" copies); and that is exactly what the builders make without the library."""
    from lama_layers.blender import groups

    def no_build(*_args):
        raise AssertionError("built, not appended from the library")

    with monkeypatch.context() as m:
        m.setattr(groups, "_build_layer", no_build)
        m.setattr(groups, "_build_material", no_build)
        for kind in nodedefs.NODES:
            groups.get_group(kind)
    appended = _made(blender)
    assert not list(blender.data.libraries), "the file keeps no reference to the library"
    assert not [name for name in appended if re.search(r"\.\d{3,}$", name)], sorted(appended)
    blender.ops.wm.read_factory_settings(use_empty=True)
    monkeypatch.setattr(groups, "LIBRARY", "")
    for kind in nodedefs.NODES:
        groups.get_group(kind)
    built = _made(blender)
    assert sorted(built) == sorted(appended)
    different = [name for name in built if built[name] != appended[name]]
    assert not different, different
