"""The one sphere builder of the lab (the comparison stage, the lookdev stage and the probes use it)."""

import bpy


def uv_sphere(name, radius=1.0, segments=48, rings=24):
    """A smooth-shaded UV sphere mesh (no bpy.ops: it works in any context)."""
    import bmesh  # here, not at the top: the bpy wheel makes bmesh importable only once bpy is

    mesh = bpy.data.meshes.new(name)
    bm = bmesh.new()
    try:
        bmesh.ops.create_uvsphere(bm, u_segments=segments, v_segments=rings, radius=radius)
        for f in bm.faces:
            f.smooth = True
        bm.to_mesh(mesh)
    finally:
        bm.free()
    return mesh
