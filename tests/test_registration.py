"""Registering twice and unregistering leaves nothing behind."""

import pytest

pytestmark = pytest.mark.bpy


def _lama_state(bpy):
    from lama_layers.blender import handlers, ui

    classes = [c.__name__ for c in ui.CLASSES if hasattr(bpy.types, c.__name__)]
    host = getattr(bpy.types, ui.HOST_MENU)
    drawn = [f for f in getattr(host.draw, "_draw_funcs", []) if f is ui.draw_add_menu]
    hooks = [h for lst in (bpy.app.handlers.load_post, bpy.app.handlers.render_init)
             for h in lst if getattr(h, "__module__", "") == handlers.__name__]
    return classes, drawn, hooks


def test_01_register_unregister_twice(blender):
    import lama_layers
    from lama_layers.blender import registration, ui

    lama_layers.unregister()
    assert _lama_state(blender) == ([], [], [])
    for _ in range(2):
        lama_layers.register()
        classes, drawn, hooks = _lama_state(blender)
        assert len(classes) == len(ui.CLASSES) and len(drawn) == 1 and hooks
        lama_layers.unregister()
        assert _lama_state(blender) == ([], [], [])
    assert not registration.is_registered()
    lama_layers.register()  # leave it as the session fixture expects


def test_02_osl_import_path_fixed(blender):
    import oslquery  # noqa: F401 - the add-on put Blender's own oslquery on sys.path
