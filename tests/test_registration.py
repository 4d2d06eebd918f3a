"""Registering twice and unregistering leaves nothing behind."""

import pytest

pytestmark = pytest.mark.bpy


def _lama_state(bpy):
    from lama_layers.blender import menus, nodes

    classes = [c.bl_idname for c in nodes.CLASSES if bpy.types.Node.bl_rna_get_subclass_py(c.bl_idname)]
    classes += [n for n in ("LAMA_OT_enable_osl", "LAMA_OT_convert_to_groups", "NODE_MT_lama_add")
                if hasattr(bpy.types, n)]
    host = getattr(bpy.types, menus.HOST_MENU)
    drawn = [f for f in getattr(host.draw, "_draw_funcs", []) if f is menus.draw_add_menu]
    return classes, drawn


def test_01_register_unregister_twice(blender):
    import lama_layers
    from lama_layers.blender import registration

    lama_layers.unregister()
    assert _lama_state(blender) == ([], [])
    for _ in range(2):
        lama_layers.register()
        classes, drawn = _lama_state(blender)
        assert len(classes) == 8 and len(drawn) == 1
        lama_layers.unregister()
        assert _lama_state(blender) == ([], [])
    assert not registration.is_registered()
    lama_layers.register()  # leave it as the session fixture expects


def test_02_osl_import_path_fixed(blender):
    import oslquery  # noqa: F401 - the add-on put Blender's own oslquery on sys.path
