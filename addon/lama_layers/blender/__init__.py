"""The bpy side of Lama Layers: nodes, trees, operators, rendering helpers."""
