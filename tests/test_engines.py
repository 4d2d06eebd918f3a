"""Every engine: each Lama node and layering mode renders in Cycles OSL (exact), Cycles SVM and EEVEE
(native), and the native images are close to the OSL ones."""

import numpy as np
import pytest

from lama_layers.core import specs

from . import tolerances as tol

pytestmark = pytest.mark.render
RES = 24

GOLD = specs.Conductor(preset="gold", roughness=0.3)
COAT = specs.Dielectric(ior=1.6, roughness=0.15, absorption_color=(0.85, 0.55, 0.8))
MATERIALS = {
    "diffuse": specs.Diffuse(color=(0.7, 0.3, 0.2), roughness=0.4),
    "conductor": GOLD,
    "dielectric": specs.Dielectric(ior=1.5, roughness=0.2),
    **{f"layer-{m.lower()}": specs.Layer(top=COAT, base=GOLD, mode=m, top_thickness=1.0) for m in specs.MODES},
    "layer-over-diffuse": specs.Layer(top=COAT, base=specs.Diffuse(color=(0.8, 0.8, 0.8)), mode="SMOOTH_COATING",
                                      top_thickness=1.0),
    "car-paint": specs.Layer(top=specs.Dielectric(roughness=0.0),
                             base=specs.Layer(top=specs.Dielectric(ior=1.8, roughness=0.3,
                                                                   absorption_color=(0.55, 0.7, 0.95)),
                                              base=specs.Diffuse(color=(0.05, 0.15, 0.6)), top_thickness=0.5),
                             mode="ROUGH_COATING"),
}


def _render(scene, tmp_exr, mat, backend, kind="furnace", resolution=RES, samples=16):
    from lama_lab import probe

    px, _ = probe.render_material(scene, mat, tmp_exr(), kind=kind, resolution=resolution, samples=samples,
                                  backend=backend, world=0.8)
    return px


def _inside(resolution=RES):
    from lama_lab import probe

    return probe.inside(resolution)


@pytest.mark.parametrize("name", list(MATERIALS))
def test_01_native_renders_close_to_osl_in_svm(scene, tmp_exr, name):
    from lama_layers import api

    mat = api.build_material(name, MATERIALS[name])
    osl, svm = (_render(scene, tmp_exr, mat, b) for b in ("osl", "svm"))
    m = _inside()
    assert np.isfinite(svm).all() and svm[m].mean() > 0.02, "native rendered black"
    assert svm[m].mean() <= tol.FURNACE_MAX
    assert np.abs(svm[m].mean(0) - osl[m].mean(0)).max() < tol.NATIVE_VS_OSL_MEAN, (svm[m].mean(0), osl[m].mean(0))


def test_02_every_node_renders_in_eevee(scene, tmp_exr):
    """EEVEE (the viewport's Material Preview): nothing black, and no further from Cycles than a Principled
    coat control is, plus a margin. Lit by an environment, as Material Preview is: EEVEE's mirror
    reflections of a small lamp are its weak spot (measured: a smooth coat's highlight of the probe's
    0.2 m lamp comes out 8-14 % off, whatever the material; docs/engines.md)."""
    from lama_layers import api

    def pair(mat):  # EEVEE's lighting needs a few more samples than the Cycles probes
        return [_render(scene, tmp_exr, mat, b, "furnace", resolution=48, samples=32) for b in ("osl", "eevee")]

    cyc, eev = pair(_principled_coat())
    m = _inside(48)
    control_gap = abs(eev[m].mean() - cyc[m].mean()) / cyc[m].mean()
    for name in ("diffuse", "conductor", "layer-rough_coating", "layer-fresnel_blend", "car-paint"):
        osl, eevee = pair(api.build_material(name, MATERIALS[name]))
        assert np.isfinite(eevee).all() and eevee[m].mean() > 0.02, f"{name} rendered black in EEVEE"
        gap = abs(eevee[m].mean() - osl[m].mean()) / osl[m].mean()
        assert gap <= control_gap + tol.EEVEE_MARGIN, (name, gap, control_gap)


def _principled_coat():
    import bpy

    mat = bpy.data.materials.new("principled coat")
    p = mat.node_tree.nodes["Principled BSDF"]
    p.inputs["Metallic"].default_value = 1.0
    p.inputs["Base Color"].default_value = (0.98, 0.82, 0.39, 1.0)
    p.inputs["Roughness"].default_value = 0.3
    p.inputs["Coat Weight"].default_value = 1.0
    p.inputs["Coat Roughness"].default_value = 0.15
    p.inputs["Coat IOR"].default_value = 1.6
    return mat


@pytest.mark.parametrize("mode", specs.MODES)
def test_03_native_identities(scene, tmp_exr, mode):
    """Native: topMix = 0 is the base, a clear top of IOR 1 is the base (also rough, also in Rough Coating)."""
    from lama_layers import api

    base = api.build_material("base", GOLD)
    b = _render(scene, tmp_exr, base, "svm")
    for top, mix in ((COAT, 0.0), (specs.Dielectric(ior=1.0, roughness=0.6), 1.0)):
        mat = api.build_material("l", specs.Layer(top=top, base=GOLD, mode=mode, top_mix=mix, top_thickness=0.0 if
                                                  mix else 2.0))
        px = _render(scene, tmp_exr, mat, "svm")
        m = _inside()
        assert np.sqrt(np.mean((px[m] - b[m]) ** 2)) < tol.SAME_IMAGE_RMSE


def test_04_usd_export_with_materialx_runs(blender, scene, tmp_path):
    """Blender's USD exporter with MaterialX on a Lama material: it runs, and what it writes is reported."""
    from lama_layers import api

    mat = api.build_material("coated gold", specs.Layer(top=COAT, base=GOLD, mode="ROUGH_COATING"))
    mesh = blender.data.meshes.new("m")
    mesh.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [(0, 1, 2)])
    mesh.materials.append(mat)
    obj = blender.data.objects.new("tri", mesh)
    scene.collection.objects.link(obj)
    path = str(tmp_path / "lama.usda")
    assert blender.ops.wm.usd_export(filepath=path, generate_materialx_network=True) == {"FINISHED"}
    text = open(path, encoding="utf-8").read()
    assert "coated_gold" in text or "coated gold" in text
    # what it writes is the native implementation (closures and bundles inlined; OSL has no translation)
    for node in ("ND_conductor_bsdf", "ND_dielectric_bsdf", "ND_mix_bsdf"):
        assert node in text, node

