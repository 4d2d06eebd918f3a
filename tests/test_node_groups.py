"""The shipped node-group library is generated from the current builders."""

import os
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.bpy
def test_01_library_is_up_to_date(blender):
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    try:
        import build_node_groups
    finally:
        sys.path.pop(0)
    from lama_layers.blender import trees

    with blender.data.libraries.load(build_node_groups.OUT) as (src, dst):
        dst.node_groups = list(src.node_groups)
    loaded = {g.name: g for g in dst.node_groups}
    for tree_name, label in build_node_groups.library_names():
        kind, _, mode = tree_name.removeprefix(".lama_").partition("_")
        stamp = trees.tree_stamp(kind, mode.upper() or None)
        assert loaded[label].get("lama_stamp") == stamp, \
            f"{label} is stale: run `python scripts/build_node_groups.py`"
