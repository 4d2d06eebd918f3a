"""The two truths against each other: the geometric ground truth in a white furnace and in a highlight
probe, beside the random walk and a Lama mode.

The comparison set's truth (a glass shell around the bare base, path traced by Cycles) and the random
walk (``stochastic``, a flat slab) are independent; where they agree on a material's directional albedo,
an image error of a mode that has the albedo right is in how its light is spread over directions, not in
its energy. ``furnace`` renders the truth's shell and base on ``probe``'s orthographic sphere in a
uniform white world (pixel radius r sees cos_o = sqrt(1 - r^2)); ``highlight`` lights it with a small area
light behind the camera in a black world (retro-reflection: the profile over r is the lobe seen at the
view angle asin(r)).

    blender --background --python-expr "..."  or  python -m lama_lab.truth_furnace [case ...]
"""

import sys

import numpy as np

from . import comparison as cmp
from . import stochastic as st

VIEWS = (0.0, 20.0, 35.0, 50.0, 65.0, 75.0)
RESOLUTION = 160
HALF_WIDTH = 2.5  # degrees of view angle averaged per view
PROFILE_EDGES = np.linspace(0.0, 0.9, 10)  # highlight: rings of the sphere's radius


def case(name):
    """The comparison case named ``name`` (any set)."""
    for s in cmp.SETS:
        for c in cmp.cases(s):
            if c.name == name:
                return c
    raise cmp.SpecError(f"no comparison case {name!r}")


def walk_slab(stack):
    """The random walk's slab for a one-shell truth over a conductor (what this module compares)."""
    from lama_layers.core import presets, specs

    if len(stack.shells) != 1 or not isinstance(stack.base, specs.Conductor) or stack.base.preset == "custom":
        raise cmp.SpecError("truth_furnace compares one shell over a preset conductor")
    s = stack.shells[0]
    if s.bump is not None or any(t > 0.0 for t in s.optical_depth):
        raise cmp.SpecError("truth_furnace compares clear, flat shells")
    n, k = presets.conductor(stack.base.preset)
    return st.Slab(coats=(st.Coat(ior=s.ior, roughness=s.roughness),), base=st.Conductor(n, k, stack.base.roughness))


def walk_albedo(stack, views=VIEWS, paths=30000, seed=0):
    """The walk's directional albedo (views x RGB)."""
    slab = walk_slab(stack)
    return np.array([st.albedo(slab, float(np.cos(np.radians(v))), paths, seed).mean[0] for v in views])


def _scene_with_truth(scene, stack, kind, resolution, samples, bounces):
    import bpy

    from lama_layers import api

    from . import comparison_stage as cs
    from . import probe, render
    from .meshes import uv_sphere

    base = api.build_material(".truth furnace base", stack.base, outside_ior=stack.base_outside_ior)
    probe.build(scene, base, kind=kind, resolution=resolution, samples=samples, seed=0)
    render.configure(scene, samples=samples, resolution=(resolution, resolution), seed=0, bounces=bounces,
                     film_filter=0.01)
    gap = cs.SHELL_GAP
    mesh = uv_sphere(".truth furnace shell", 1.0, 128, 64)
    shell = bpy.data.objects.new(".truth furnace shell", mesh)
    shell.scale = (1.0 + gap,) * 3
    scene.collection.objects.link(shell)
    mesh.materials.append(cs.shell_material(".truth furnace shell", stack.shells[0],
                                            cmp.shell_densities(stack, gap)[0]))


def _render(scene, path):
    from . import render

    px, _ = render.render_exr(scene, path)
    return px[..., :3]


def read_views(px, views=VIEWS):
    """Mean of the pixels wholly on the sphere within HALF_WIDTH of each view angle (views x RGB)."""
    from . import probe

    res = px.shape[0]
    angle = np.degrees(np.arccos(np.clip(probe.cos_view(res), 0.0, 1.0)))
    ok = probe.inside(res)
    return np.array([px[ok & (np.abs(angle - v) < HALF_WIDTH)].mean(axis=0) for v in views])


def ring_profile(px):
    """Mean luminance in rings of the sphere's radius (PROFILE_EDGES)."""
    res = px.shape[0]
    c = (np.arange(res) + 0.5) / res * 2.0 - 1.0
    x, y = np.meshgrid(c, -c)
    r = np.sqrt(x * x + y * y)
    lum = px @ np.array([0.2126, 0.7152, 0.0722])
    rings = zip(PROFILE_EDGES[:-1], PROFILE_EDGES[1:], strict=True)
    return np.array([lum[(r >= a) & (r < b)].mean() for a, b in rings])


def truth(scene, stack, path, kind="furnace", resolution=RESOLUTION, samples=256, bounces=32):
    """The geometric truth's pixels in the probe."""
    _scene_with_truth(scene, stack, kind, resolution, samples, bounces)
    return _render(scene, path)


def mode(scene, spec, path, kind="furnace", resolution=RESOLUTION, samples=64, backend="osl"):
    """A Lama material's pixels in the same probe."""
    from lama_layers import api

    from . import probe

    probe.build(scene, api.build_material(".truth furnace mode", spec), kind=kind, resolution=resolution,
                samples=samples, seed=0, backend=backend)
    return _render(scene, path)


def _main(argv):
    import os
    import tempfile

    import bpy

    names = argv or ["ior_1.50", "ior_2.50", "coated_rough_conductor"]
    tmp = tempfile.mkdtemp(prefix="lama_truth_furnace_")
    scene = bpy.context.scene
    for name in names:
        c = case(name)
        stack = c.truth()
        t = read_views(truth(scene, stack, os.path.join(tmp, "t.exr"), samples=256))
        w = walk_albedo(stack)
        m = read_views(mode(scene, c.spec("ROUGH_COATING"), os.path.join(tmp, "m.exr")))
        print(f"{name}: white furnace, RGB per view (truth / walk / Rough Coating OSL)")
        for v, a, b, d in zip(VIEWS, t, w, m, strict=True):
            print(f"  {v:4.0f} deg  {np.round(a, 3)}  {np.round(b, 3)}  {np.round(d, 3)}")
        ht = ring_profile(truth(scene, stack, os.path.join(tmp, "ht.exr"), kind="highlight", samples=2048,
                                resolution=128))
        hm = ring_profile(mode(scene, c.spec("ROUGH_COATING"), os.path.join(tmp, "hm.exr"), kind="highlight",
                               samples=256, resolution=128))
        print(f"  highlight, Rough Coating OSL over truth per ring of 0.1 radius: {np.round(hm / ht, 2)}")


if __name__ == "__main__":
    _main(sys.argv[1:])
