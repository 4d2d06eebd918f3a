"""The shipped node-group library is generated from the current builders."""

import os

import pytest

from .helpers import import_script

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.bpy
def test_01_library_is_up_to_date(blender):
    build_node_groups = import_script("build_node_groups")
    from lama_layers.blender import trees

    with blender.data.libraries.load(build_node_groups.OUT) as (src, dst):
        dst.node_groups = list(src.node_groups)
    loaded = {g.name: g for g in dst.node_groups}
    for tree_name, label in build_node_groups.library_names():
        kind, _, mode = tree_name.removeprefix(".lama_").partition("_")
        stamp = trees.tree_stamp(kind, mode.upper() or None)
        assert loaded[label].get("lama_stamp") == stamp, \
            f"{label} is stale: run `python scripts/build_node_groups.py`"
