"""Write node_groups/lama_node_groups.blend: every Lama inner tree as a plain node group.

    python scripts/build_node_groups.py

The builders in addon/lama_layers/blender/trees.py are the source of truth;
this library is generated from them (and packed into the extension zip) so a
user without the add-on can append the groups in any Blender 5.0+.
"""

import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "addon"))

OUT = os.path.join(ROOT, "node_groups", "lama_node_groups.blend")


def library_names():
    """(inner tree name, name in the library) of every group the library holds."""
    from lama_layers.blender import trees
    from lama_layers.core import nodespec

    out = [(trees.tree_name(kind), label) for kind, (_s, _i, label, _d) in nodespec.BASE_NODES.items()]
    out += [(trees.tree_name("layer", m), f"Lama Layer ({label})") for m, label, _d in nodespec.MODES if m != "AUTO"]
    return out


def main():
    import bpy

    import lama_layers
    from lama_layers.blender import trees
    from lama_layers.core import nodespec

    lama_layers.register()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    labels = {tree_name: label for tree_name, label in library_names()}
    groups = []
    for tree in [trees.get_tree(kind) for kind in nodespec.BASE_NODES] + \
            [trees.get_tree("layer", m) for m, _l, _d in nodespec.MODES if m != "AUTO"]:
        copy = tree.copy()  # visible names: dot-names are hidden in Blender's Append browser
        copy.name = labels[tree.name]
        copy["lama_stamp"] = tree["lama_stamp"]
        groups.append(copy)
    bpy.data.libraries.write(OUT, set(groups), fake_user=True, compress=True)
    print(OUT, [g.name for g in groups])
    lama_layers.unregister()
    return 0


if __name__ == "__main__":
    sys.exit(main())
