"""Write addon/lama_layers/lama_node_groups.blend: the Lama node groups, prebuilt.

    python scripts/build_node_groups.py

The builders in addon/lama_layers/blender/groups.py are the source of truth;
this library is generated from them. The add-on appends a group from it when
the group's stamp is current (a fraction of a second, where building takes
seconds), and anyone -- with or without the add-on -- can append (or drag
from the Asset Browser) "Lama Layer", "Lama Conductor", ... into a file. The
groups are the same plain node groups the add-on builds; a test fails while
this file is stale. It is built from the builders, never from itself.
"""

import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "addon"))

OUT = os.path.join(ROOT, "addon", "lama_layers", "lama_node_groups.blend")


def main():
    import bpy

    import lama_layers
    from lama_layers.blender import groups
    from lama_layers.core import nodedefs

    lama_layers.register()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    groups.LIBRARY = ""  # build every group from the builders, not from the library being replaced
    made = []
    for kind, d in nodedefs.NODES.items():
        tree = groups.get_group(kind)
        tree.asset_mark()
        tree.asset_data.description = d.doc
        made.append(tree)
    os.makedirs(os.path.dirname(OUT), exist_ok=True)
    bpy.data.libraries.write(OUT, set(made), fake_user=True, compress=True)
    print(OUT, [g.name for g in made])
    lama_layers.unregister()
    return 0


if __name__ == "__main__":
    sys.exit(main())
