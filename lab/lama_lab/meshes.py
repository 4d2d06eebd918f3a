"""The one sphere builder of the lab (the comparison stage, the lookdev stage and the probes use it)."""

import math

import bpy


def uv_sphere(name, radius=1.0, segments=48, rings=24):
    """A smooth-shaded UV sphere mesh, poles on z, built from vertex and face lists (no bpy.ops).

    Not bmesh's create_uvsphere: measured, two spheres it made in one process differed in their
    vertex normals by an ulp, enough for two renders of one material to differ by 1e-4 (a saved and
    reopened file must render identically: tests/test_data_safety.py)."""
    verts = [(0.0, 0.0, radius)]
    for i in range(1, rings):
        th = math.pi * i / rings
        for j in range(segments):
            ph = 2 * math.pi * j / segments
            verts.append((radius * math.sin(th) * math.cos(ph), radius * math.sin(th) * math.sin(ph),
                          radius * math.cos(th)))
    verts.append((0.0, 0.0, -radius))
    faces = [(0, 1 + j, 1 + (j + 1) % segments) for j in range(segments)]
    for i in range(rings - 2):
        a, b = 1 + i * segments, 1 + (i + 1) * segments
        for j in range(segments):
            j2 = (j + 1) % segments
            faces.append((a + j, b + j, b + j2, a + j2))
    last = len(verts) - 1
    a = 1 + (rings - 2) * segments
    faces += [(a + j, last, a + (j + 1) % segments) for j in range(segments)]
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts, [], faces)
    mesh.shade_smooth()
    mesh.update()
    return mesh
