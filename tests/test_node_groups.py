"""The shipped node-group library is generated from the current builders."""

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
