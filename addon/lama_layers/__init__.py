"""Lama Layers: RenderMan Lama's layering modes for Blender Cycles (OSL).

``import lama_layers`` stays bpy-free so the core (``lama_layers.core``) and
the spec half of ``lama_layers.api`` work in plain Python; registration
imports the Blender side.
"""

bl_info = {  # legacy add-on metadata for Blender's add-on preferences; the extension uses the manifest
    "name": "Lama Layers",
    "blender": (5, 0, 0),
    "category": "Node",
}


def register():
    from .blender import registration

    registration.register()


def unregister():
    from .blender import registration

    registration.unregister()
