"""Symmetric registration: classes in order, unregistered in reverse."""

import bpy

from . import menus, nodes, operators, render

_CLASSES = (*nodes.CLASSES, *operators.CLASSES, *menus.CLASSES)
_registered = False


def register():
    global _registered
    if _registered:
        return
    render.fix_oslquery_path()
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    menus.register()
    _registered = True


def unregister():
    global _registered
    if not _registered:
        return
    menus.unregister()
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
    _registered = False


def is_registered():
    return _registered
