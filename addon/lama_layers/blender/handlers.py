"""Application handlers: keep a file's Lama groups current, and say what a render renders."""

import bpy

from ..core import nodedefs as nd
from . import groups


def upgrade_groups():
    """Rebuild the Lama groups of the open file that an older add-on made (values are kept)."""
    for kind in nd.NODES:
        tree = bpy.data.node_groups.get(groups.group_name(kind))
        if tree is not None and groups.is_lama_group(tree) and tree.get(groups.STAMP_KEY) != groups.group_stamp(kind):
            groups.get_group(kind)


@bpy.app.handlers.persistent
def _load_post(*_args):
    upgrade_groups()


def register():
    bpy.app.handlers.load_post.append(_load_post)


def unregister():
    if _load_post in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_load_post)
