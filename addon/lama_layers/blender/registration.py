"""Symmetric registration: classes in order, unregistered in reverse; handlers likewise."""

import bpy

from . import engine, handlers, ui

_CLASSES = (*ui.CLASSES,)
_registered = False


def register():
    global _registered
    if _registered:
        return
    engine.fix_oslquery_path()
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    ui.register()
    handlers.register()
    _registered = True


def unregister():
    global _registered
    if not _registered:
        return
    handlers.unregister()
    ui.unregister()
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
    _registered = False


def is_registered():
    return _registered
