"""bpy-free core of Lama Layers: the protocol, material specs, presets and
the numpy reference. Plain ``pytest`` imports everything here without Blender."""
