"""Evaluate a formula *in the renderer*: inputs from float textures, outputs as emission.

One pixel per sample: a float image per input (closest-texel lookup on the UV
of a quad that fills an orthographic camera), the formula -- as its node group
(``nodemath.formula_group``) or as the generated OSL function in a one-line
test shader -- and each output as the emission of that pixel, rendered at
1 spp with a box filter 0.01 px wide into a float EXR. What comes back is what
the shaders that render compute, to float32.
"""

import math
import os

import numpy as np

from lama_layers.core.physics.ops import FLOAT

SIZE = 64  # pixels per row


def _scene(bpy, width, height, backend):
    from lama_lab import render

    scene = bpy.context.scene
    for obj in list(scene.collection.all_objects):
        bpy.data.objects.remove(obj)
    render.configure(scene, backend=backend, samples=1, resolution=(width, height), seed=0, bounces=0,
                     film_filter=0.01)
    scene.cycles.pixel_filter_type = "BOX"
    scene.cycles.filter_width = 0.01
    scene.world = bpy.data.worlds.new("black")
    scene.world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
    mesh = bpy.data.meshes.new("quad")
    aspect = width / height
    mesh.from_pydata([(-aspect, -1, 0), (aspect, -1, 0), (aspect, 1, 0), (-aspect, 1, 0)], [], [(0, 1, 2, 3)])
    uv = mesh.uv_layers.new(name="UVMap")
    for loop, (u, v) in zip(uv.data, ((0, 0), (1, 0), (1, 1), (0, 1)), strict=True):
        loop.uv = (u, v)
    obj = bpy.data.objects.new("quad", mesh)
    scene.collection.objects.link(obj)
    cam = bpy.data.cameras.new("cam")
    cam.type = "ORTHO"
    cam.ortho_scale = 2.0 * max(aspect, 1.0)
    cam.sensor_fit = "AUTO"
    cam_obj = bpy.data.objects.new("cam", cam)
    cam_obj.location = (0.0, 0.0, 5.0)
    scene.collection.objects.link(cam_obj)
    scene.camera = cam_obj
    return scene, obj


def _image(bpy, name, values, width, height):
    """A float image holding ``values`` ((N,) or (N, 3)), pixel i at row i // width from the bottom."""
    n = len(values)
    px = np.zeros((width * height, 4), np.float32)
    v = np.asarray(values, np.float64).reshape(n, -1)
    px[:n, : v.shape[1]] = v
    px[n:, : v.shape[1]] = v[-1]
    px[:, 3] = 1.0
    img = bpy.data.images.new(name, width, height, alpha=True, float_buffer=True)
    img.colorspace_settings.name = "Non-Color"
    img.pixels.foreach_set(px.ravel())
    img.pack()
    return img


def evaluate(bpy, f, inputs, implementation, backend, tmp_path):
    """Render formula ``f`` on ``inputs`` (name -> array); returns {output name: array}.

    ``implementation`` is "nodes" (its node group) or "osl" (the generated header's function);
    ``backend`` is what renders it (``lama_lab.render.BACKENDS``: the node group renders in all).
    """
    from lama_lab import render
    from lama_layers.blender import nodemath
    from lama_layers.blender import osl as lama_osl

    n = len(next(iter(inputs.values())))
    width = min(n, SIZE)
    height = math.ceil(n / width)
    scene, obj = _scene(bpy, width, height, backend)
    mat = bpy.data.materials.new(f"parity {f.name}")
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    uv = nt.nodes.new("ShaderNodeTexCoord")
    socks = []
    for name, kind in f.inputs:
        tex = nt.nodes.new("ShaderNodeTexImage")
        tex.image = _image(bpy, f"in_{name}", inputs[name], width, height)
        tex.interpolation = "Closest"
        tex.extension = "EXTEND"
        nt.links.new(uv.outputs["UV"], tex.inputs["Vector"])
        if kind == FLOAT:
            sep = nt.nodes.new("ShaderNodeSeparateColor")
            nt.links.new(tex.outputs["Color"], sep.inputs[0])
            socks.append(sep.outputs[0])
        else:
            socks.append(tex.outputs["Color"])
    if implementation == "nodes":
        outs = nodemath.call_formula(nt, f, socks)
        outs = outs if f.multiple else (outs,)
    else:
        script = lama_osl.script_node_from_source(nt, f"parity_{f.name}", parity_shader(f))
        for (name, _kind), sock in zip(f.inputs, socks, strict=True):
            nt.links.new(sock, script.inputs[name])
        outs = tuple(script.outputs[f"out_{name}"] for name, _k in f.outputs)
    emission = nt.nodes.new("ShaderNodeEmission")
    emission.inputs["Strength"].default_value = 1.0
    nt.links.new(emission.outputs[0], out.inputs["Surface"])
    obj.data.materials.append(mat)
    results = {}
    for (name, kind), sock in zip(f.outputs, outs, strict=True):
        for link in list(emission.inputs["Color"].links):
            nt.links.remove(link)
        nt.links.new(sock, emission.inputs["Color"])
        path = os.path.join(str(tmp_path), f"{f.name}_{name}_{implementation}_{backend}.exr")
        px, _ = render.render_exr(scene, path)
        vals = px[::-1].reshape(-1, 4)[:n, :3].astype(np.float64)  # bottom row first, as the images
        results[name] = vals[:, 0] if kind == FLOAT else vals
    return results


def parity_shader(f):
    """OSL source of a shader that calls ``lama_<f.name>`` on its inputs (header inlined)."""
    from lama_layers.core import oslsource
    from lama_layers.core.physics.oslgen import OSL_TYPES, PREFIX

    params = [f"    {OSL_TYPES[k]} {n} = 0" for n, k in f.inputs]
    params += [f"    output color out_{n} = 0" for n, _k in f.outputs]
    body = []
    if f.multiple:
        body += [f"    {OSL_TYPES[k]} r_{n};" for n, k in f.outputs]
        args = ", ".join([n for n, _ in f.inputs] + [f"r_{n}" for n, _ in f.outputs])
        body.append(f"    {PREFIX}{f.name}({args});")
        body += [f"    out_{n} = color(r_{n});" for n, _k in f.outputs]
    else:
        (n, _k), = f.outputs
        body.append(f"    out_{n} = color({PREFIX}{f.name}({', '.join(n for n, _ in f.inputs)}));")
    src = f'#include "lama_physics.h"\n\nshader parity_{f.name}(\n' + ",\n".join(params) + ")\n{\n" + \
        "\n".join(body) + "\n}\n"
    return oslsource.inline_includes(src)
