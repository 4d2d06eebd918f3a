"""Application handlers: keep a file's Lama groups current, and say what a render renders."""

import bpy

from ..core import nodedefs as nd
from . import engine, groups


def upgrade_groups():
    """Rebuild the Lama groups of the open file that an older add-on made (values are kept)."""
    for kind in nd.NODES:
        tree = bpy.data.node_groups.get(groups.group_name(kind))
        if tree is not None and groups.is_lama_group(tree) and tree.get(groups.STAMP_KEY) != groups.group_stamp(kind):
            groups.get_group(kind)


@bpy.app.handlers.persistent
def _load_post(*_args):
    upgrade_groups()


_reported = []  # the last report printed: a script rendering frame after frame says it once


@bpy.app.handlers.persistent
def _render_init(scene, *_args):
    # A farm log says what rendered the Lama materials: once, and again whenever that changes.
    lines = list(engine.report(scene))
    if lines != _reported:
        _reported[:] = lines
        for line in lines:
            print(line, flush=True)


def register():
    bpy.app.handlers.load_post.append(_load_post)
    bpy.app.handlers.render_init.append(_render_init)


def unregister():
    for lst, fn in ((bpy.app.handlers.load_post, _load_post), (bpy.app.handlers.render_init, _render_init)):
        if fn in lst:
            lst.remove(fn)
