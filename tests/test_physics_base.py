"""Physics of the base nodes against Cycles' own closures, in the furnace probe."""

import numpy as np
import pytest

from lama_layers.core import presets, specs

from . import tolerances as tol

pytestmark = pytest.mark.render
RES = 32


def _render(scene, mat, tmp_exr, samples=16, backend="osl"):
    from lama_lab import probe

    px, _ = probe.render_material(scene, mat, tmp_exr(), resolution=RES, samples=samples, backend=backend)
    return px


def _native(bpy, build):
    mat = bpy.data.materials.new("native")
    tree = mat.node_tree
    tree.nodes.clear()
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(build(tree), out.inputs["Surface"])
    return mat


def _inside():
    from lama_lab import probe

    return probe.inside(RES)


@pytest.mark.parametrize("backend", ["osl", "svm"])
@pytest.mark.parametrize("preset", ["gold", "aluminium"])
def test_01_conductor_matches_metallic_bsdf(scene, blender, tmp_exr, preset, backend):
    from lama_layers import api

    n, k = presets.conductor(preset)

    def metallic(tree):
        m = tree.nodes.new("ShaderNodeBsdfMetallic")
        m.fresnel_type = "PHYSICAL_CONDUCTOR"
        m.distribution = "MULTI_GGX"
        m.inputs["IOR"].default_value = n
        m.inputs["Extinction"].default_value = k
        m.inputs["Roughness"].default_value = 0.3
        return m.outputs[0]

    ours = _render(scene, api.build_material("lama", specs.Conductor(preset=preset, roughness=0.3)), tmp_exr,
                   backend=backend)
    theirs = _render(scene, _native(blender, metallic), tmp_exr, backend=backend)
    m = _inside()
    assert np.sqrt(np.mean((ours[m] - theirs[m]) ** 2)) < tol.CONDUCTOR_VS_METALLIC


@pytest.mark.parametrize("backend", ["osl", "svm"])
def test_02_diffuse_roughness_zero_is_lambert(scene, blender, tmp_exr, backend):
    from lama_layers import api

    def diffuse(tree):
        d = tree.nodes.new("ShaderNodeBsdfDiffuse")
        d.inputs["Color"].default_value = (0.5, 0.3, 0.1, 1.0)
        d.inputs["Roughness"].default_value = 0.0
        return d.outputs[0]

    ours = _render(scene, api.build_material("lama", specs.Diffuse(color=(0.5, 0.3, 0.1))), tmp_exr, backend=backend)
    theirs = _render(scene, _native(blender, diffuse), tmp_exr, backend=backend)
    m = _inside()
    assert np.sqrt(np.mean((ours[m] - theirs[m]) ** 2)) < tol.DIFFUSE_VS_LAMBERT


@pytest.mark.parametrize("backend", ["osl", "svm"])
def test_03_white_diffuse_furnace_is_one(scene, tmp_exr, backend):
    from lama_layers import api

    for rough in (0.0, 1.0):
        px = _render(scene, api.build_material("w", specs.Diffuse(color=(1, 1, 1), roughness=rough)), tmp_exr,
                     backend=backend)
        assert px[_inside()].mean() == pytest.approx(1.0, abs=0.01)


@pytest.mark.parametrize("backend", ["osl", "svm"])
def test_04_dielectric_under_its_own_ior_reflects_nothing(scene, tmp_exr, backend):
    """outside_ior = base IOR: relative IOR 1, no interface, no reflection."""
    from lama_layers import api

    # A reflection-only view: the dielectric evaluated as a top over black.
    layer = specs.Layer(top=specs.Dielectric(ior=1.4, roughness=0.0),
                        base=specs.Diffuse(color=(0, 0, 0)), mode="FRESNEL_BLEND")
    alone = _render(scene, api.build_material("air", layer), tmp_exr, backend=backend)[_inside()].mean()
    under = _render(scene, api.build_material("under", layer, outside_ior=1.4), tmp_exr,
                    backend=backend)[_inside()].mean()
    assert alone > 0.05  # a bare dielectric reflects (F0 = 0.028 at normal, 1 at grazing)
    assert under == pytest.approx(0.0, abs=1e-4)


@pytest.mark.parametrize("backend", ["osl", "svm"])
def test_05_conductor_relative_ior_divides_n_and_k(scene, tmp_exr, backend):
    """Under water (1.33) gold reflects less at normal incidence: F0(n/1.33, k/1.33) < F0(n, k)."""
    from lama_lab import probe
    from lama_layers import api

    gold = specs.Conductor(preset="gold", roughness=0.05)
    air = _render(scene, api.build_material("air", gold), tmp_exr, backend=backend)
    water = _render(scene, api.build_material("water", gold, outside_ior=1.33), tmp_exr, backend=backend)
    centre = probe.cos_view(RES) > 0.9
    n, k = (np.array(v) for v in presets.conductor("gold"))
    f0 = lambda n, k: ((n - 1) ** 2 + k**2) / ((n + 1) ** 2 + k**2)  # noqa: E731
    expect = f0(n / 1.33, k / 1.33) / f0(n, k)
    got = water[centre].mean(0) / air[centre].mean(0)
    assert got == pytest.approx(expect, rel=0.03)


def test_06_standalone_dielectric_absorbs_its_colour_at_its_radius(scene, blender, tmp_exr):
    """A unit cube of IOR 1 (no refraction, no Fresnel) seen through against a white world:
    one absorptionRadius of travel leaves exactly absorptionColor."""
    from lama_lab import probe, render
    from lama_layers import api

    colour = (0.5, 0.25, 0.8)
    mat = api.build_material("glass", specs.Dielectric(ior=1.0, roughness=0.0, absorption_color=colour,
                                                       absorption_radius=2.0))
    probe.build(scene, mat, resolution=8, samples=16)
    obj = blender.data.objects["lama_probe"]
    mesh = blender.data.meshes.new("cube")
    s = 0.5  # 2 units deep along the view axis (y): one absorptionRadius
    verts = [(x, y, z) for x in (-s, s) for y in (-1.0, 1.0) for z in (-s, s)]
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    mesh.from_pydata(verts, [], faces)
    mesh.materials.append(mat)
    obj.data = mesh
    px, _ = render.render_exr(scene, tmp_exr())
    centre = px[3:5, 3:5, :3].reshape(-1, 3).mean(0)
    assert centre == pytest.approx(colour, abs=0.01)
