"""The Lama Layer's four modes: identities, energy, extremes, and the numpy reference.

The identities and energy bounds hold for both implementations: the exact OSL one (Cycles with OSL)
and the native one (Cycles SVM here; every GPU and EEVEE render the same nodes).
"""

import numpy as np
import pytest

from lama_layers.core import presets, specs
from lama_layers.core.physics import reference

from . import tolerances as tol

pytestmark = pytest.mark.render
RES = 32
MODES = ("FRESNEL_BLEND", "ROUGH_COATING", "SMOOTH_COATING", "AUTO")
WHITE = specs.Diffuse(color=(1.0, 1.0, 1.0))
BLACK = specs.Diffuse(color=(0.0, 0.0, 0.0))


BACKENDS = ("osl", "svm")


@pytest.fixture
def furnace(scene, tmp_exr):
    """Render a spec (or material) in the white furnace; returns RGB pixels."""
    from lama_lab import probe
    from lama_layers import api

    def run(spec, kind="furnace", samples=16, outside_ior=1.0, resolution=RES, backend="osl"):
        mat = spec if not isinstance(spec, specs.SPEC_TYPES) else api.build_material("m", spec, outside_ior)
        px, _ = probe.render_material(scene, mat, tmp_exr(), kind=kind, resolution=resolution, samples=samples,
                                      backend=backend)
        return px

    return run


def _inside():
    from lama_lab import probe

    return probe.inside(RES)


def _rmse(a, b):
    m = _inside()
    return float(np.sqrt(np.mean((a[m] - b[m]) ** 2)))


def _stack(mode):
    """Diffuse < Specular < Clearcoat: the outer layer in ``mode``."""
    inner = specs.Layer(top=specs.Dielectric(ior=1.5, roughness=0.4), base=WHITE, mode="AUTO")
    return specs.Layer(top=specs.Dielectric(ior=1.5, roughness=0.05), base=inner, mode=mode)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("stack", [False, True], ids=["one-level", "three-level"])
def test_01_lossless_furnace(furnace, mode, stack, backend):
    """A lossless coat over a white diffuse in a white world.

    Energy: <= 1 + noise. Bound below: physically exactly 1 (nothing absorbs);
    our single-exit estimate plus the inter-reflection term 1/(1 - E K) gives
    1 for a white base, so we require >= FURNACE_LOSSLESS_MIN only to allow for
    Cycles' own approximations (its albedo LUT for the top, grey layering).
    """
    spec = _stack(mode) if stack else specs.Layer(top=specs.Dielectric(ior=1.5, roughness=0.2), base=WHITE, mode=mode)
    px = furnace(spec, backend=backend)
    assert np.isfinite(px).all()
    mean = px[_inside()].mean()
    assert mean <= tol.FURNACE_MAX
    assert mean >= tol.FURNACE_LOSSLESS_MIN


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("mode", MODES)
def test_02_top_mix_zero_is_the_base(furnace, mode, backend):
    base = specs.Conductor(preset="gold", roughness=0.3)
    top = specs.Dielectric(ior=2.0, roughness=0.6, absorption_color=(0.2, 0.9, 0.2))
    layered = furnace(specs.Layer(top=top, base=base, mode=mode, top_mix=0.0, top_thickness=3.0), backend=backend)
    assert _rmse(layered, furnace(base, backend=backend)) < tol.SAME_IMAGE_RMSE


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("mode", MODES)
def test_03_invisible_top_is_the_base(furnace, mode, backend):
    """A top of IOR 1 and no absorption is no interface at all -- rough or not (OpenPBR #239)."""
    base = specs.Conductor(preset="copper", roughness=0.25)
    top = specs.Dielectric(ior=1.0, roughness=0.7)
    layered = furnace(specs.Layer(top=top, base=base, mode=mode, top_thickness=2.0), backend=backend)
    assert _rmse(layered, furnace(base, backend=backend)) < tol.SAME_IMAGE_RMSE


def test_04_thickness_darkens_and_tints_monotonically(furnace):
    """The base as seen through the top (the top's own grey reflection subtracted) gets darker and redder."""
    top = specs.Dielectric(ior=1.5, roughness=0.1, absorption_color=(0.9, 0.5, 0.5))
    e_top = furnace(specs.Layer(top=top, base=BLACK, mode="FRESNEL_BLEND"))[_inside()].mean(0)
    means = []
    for d in (0.0, 0.5, 1.0, 1.6):
        spec = specs.Layer(top=top, base=WHITE, mode="ROUGH_COATING", top_thickness=d)
        means.append(furnace(spec)[_inside()].mean(0) - e_top)
    for a, b in zip(means, means[1:], strict=False):
        assert (b < a + 1e-3).all() and b.sum() < a.sum()
        assert b[0] / b[1] > a[0] / a[1]  # redder


def _highlight_area(px):
    """Effective area (sum / peak, in pixels) of the gold's own highlight; R - B cancels the coat's grey reflection."""
    gold = np.maximum(px[..., 0] - px[..., 2], 0.0)
    return float(gold.sum() / gold.max())


def test_05_rough_top_widens_the_highlight_only_in_rough_coating(furnace):
    """Smooth gold (0.2): a rough top (0.5) against a smooth one (0.02) of the same IOR.

    Only Rough Coating's roughness clamp widens the gold's highlight (to the
    roughness the top's refractions give it: 0.5 * sqrt(0.5 / sqrt 2) = 0.30
    at IOR 1.5); every coating mode also widens it by the refraction
    (alpha * eta), whatever the top's roughness, and Fresnel Blend not at all.
    """
    gold = specs.Conductor(preset="gold", roughness=0.2)

    def area(mode, top_roughness):
        top = specs.Dielectric(ior=1.5, roughness=top_roughness)
        layer = specs.Layer(top=top, base=gold, mode=mode)
        return _highlight_area(furnace(layer, kind="highlight", samples=32, resolution=64))

    bare = _highlight_area(furnace(gold, kind="highlight", samples=32, resolution=64))
    # measured (64 px, 32 spp): bare 8.3, Smooth 13.6 with either top, Rough 24.6 with the rough top
    assert area("ROUGH_COATING", 0.5) > 1.5 * area("ROUGH_COATING", 0.02)
    assert area("SMOOTH_COATING", 0.5) == pytest.approx(area("SMOOTH_COATING", 0.02), rel=0.1)
    assert area("SMOOTH_COATING", 0.02) > 1.2 * bare  # refraction widens the lobe by eta
    assert area("FRESNEL_BLEND", 0.5) == pytest.approx(bare, rel=0.1)


def test_06_water_over_skin_reflects_less(furnace):
    """Water (1.33) over a dielectric of IOR 1.4: the base's Fresnel uses 1.4/1.33."""
    skin = specs.Dielectric(ior=1.4, roughness=0.1)
    wet = specs.Layer(top=specs.Dielectric(ior=1.33, roughness=0.1), base=skin, mode="ROUGH_COATING")
    bare_px, wet_px = furnace(skin, kind="highlight", samples=32), furnace(wet, kind="highlight", samples=32)
    assert wet_px.max() < 0.9 * bare_px.max()


EXTREMES = [
    dict(ior=1.0), dict(ior=3.0), dict(roughness=0.0), dict(roughness=1.0),
    dict(absorption_color=(0.0, 0.0, 0.0), thickness=1.0), dict(absorption_color=(1.0, 1.0, 1.0), thickness=10.0),
    dict(absorption_color=(0.0, 0.0, 0.0), thickness=0.0), dict(absorption_color=(0.5, 0.2, 0.1), thickness=10.0),
]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("mode", ["FRESNEL_BLEND", "ROUGH_COATING", "SMOOTH_COATING"])
@pytest.mark.parametrize("extreme", EXTREMES, ids=lambda e: ",".join(f"{k}={v}" for k, v in e.items()))
def test_07_extremes_render_clean(furnace, mode, extreme, backend):
    """Silhouette pixels are grazing: the furnace covers cos_o from 1 down to ~0."""
    e = dict(extreme)
    thickness = e.pop("thickness", 1.0)
    top = specs.Dielectric(**{"ior": 1.5, "roughness": 0.3, **e})
    for base in (specs.Conductor(preset="gold", roughness=e.get("roughness", 0.2)), WHITE):
        px = furnace(specs.Layer(top=top, base=base, mode=mode, top_thickness=thickness), samples=8, backend=backend)
        assert np.isfinite(px).all() and (px >= 0).all()
        assert px[_inside()].mean() <= tol.FURNACE_MAX


def _measured_weight(furnace, layer, base_under):
    """w = (R - E_top) / ((1 - E_top) E_base) from three furnace renders: E_top (the top over black) comes
    from Cycles' own albedo estimate in layer(), the weight on the base is ours."""
    from lama_lab import probe

    e_top = furnace(specs.Layer(top=layer.top, base=BLACK, mode="FRESNEL_BLEND"))
    full = furnace(layer)
    e_base = furnace(layer.base, outside_ior=base_under)
    cos = probe.cos_view(RES)
    m = _inside() & (cos > 0.35)  # keep pixels where E_base and 1 - E_top are well away from 0
    w = (full[m] - e_top[m]) / np.maximum((1 - e_top[m]) * e_base[m], 1e-3)
    return cos[m], w


@pytest.mark.parametrize("thickness", [0.0, 2.0])
def test_08_coating_weight_matches_numpy_over_diffuse(furnace, thickness):
    top = specs.Dielectric(ior=1.5, roughness=0.05, absorption_color=(0.9, 0.5, 0.3))
    layer = specs.Layer(top=top, base=WHITE, mode="SMOOTH_COATING", top_thickness=thickness)
    cos, w = _measured_weight(furnace, layer, base_under=1.5)
    expect = reference.base_weight("SMOOTH_COATING", cos, top_ior=1.5, absorption_color=top.absorption_color,
                                   top_thickness=thickness, base_is_diffuse=True, base_albedo=(1, 1, 1))
    assert np.abs(np.median(w - expect, axis=0)).max() < tol.WEIGHT_VS_NUMPY
    assert np.abs(w.mean(0) - expect.mean(0)).max() < tol.WEIGHT_VS_NUMPY


def test_09_coating_weight_matches_numpy_over_gold(furnace):
    gold = specs.Conductor(preset="gold", roughness=0.3)
    top = specs.Dielectric(ior=1.8, roughness=0.0, absorption_color=(0.6, 0.6, 0.9))
    layer = specs.Layer(top=top, base=gold, mode="SMOOTH_COATING", top_thickness=1.0)
    cos, w = _measured_weight(furnace, layer, base_under=1.8)
    n, k = (np.array(v) for v in presets.conductor("gold"))
    f0 = reference.evaluate(reference.F.conductor_albedo, n=n, k=k, tint=(1, 1, 1))  # the bundle's albedo estimate
    under, trapped = reference.evaluate(reference.F.albedo_under, albedo=f0, conductor_n=n, conductor_k=k,
                                        surface_ior=1.0, interior_ior=1.0, ior=1.8)
    expect = reference.base_weight("SMOOTH_COATING", cos, top_ior=1.8, absorption_color=top.absorption_color,
                                   top_thickness=1.0, base_roughness=0.3, base_albedo=under,
                                   trapped_albedo=trapped)
    # the gold's Fresnel taken at the refracted angle (its lobe also widens by eta; energy-neutral with multi_ggx)
    seen = reference.evaluate(reference.F.seen_fresnel_conductor, cos_o=cos, view_eta=np.full(cos.shape, 1.8),
                              n=n / 1.8, k=k / 1.8)
    expect = expect * seen
    assert np.abs(w.mean(0) - expect.mean(0)).max() < tol.WEIGHT_VS_NUMPY


@pytest.mark.parametrize("backend", BACKENDS)
def test_10_same_node_feeds_two_layers_and_a_layer_can_be_a_top(blender, scene, tmp_exr, backend):
    from lama_lab import probe
    from lama_layers.blender import groups

    mat = blender.data.materials.new("shared")
    tree = mat.node_tree
    tree.nodes.clear()
    out = tree.nodes.new("ShaderNodeOutputMaterial")

    def lama(kind):
        node = tree.nodes.new("ShaderNodeGroup")
        node.node_tree = groups.get_group(kind)
        return node

    coat, gold, inner, outer = lama("dielectric"), lama("conductor"), lama("layer"), lama("layer")
    # inner: coat over gold; outer: (coat over gold) as a top over the same gold
    for layer, top, base in ((inner, coat, gold), (outer, inner, gold)):
        tree.links.new(top.outputs["Lama"], layer.inputs["Top"])
        tree.links.new(base.outputs["Lama"], layer.inputs["Base"])
        layer.inputs["Mode"].default_value = "Rough Coating"
    tree.links.new(outer.outputs["BSDF"], out.inputs["Surface"])
    px, _ = probe.render_material(scene, mat, tmp_exr(), resolution=RES, samples=8, backend=backend)
    assert np.isfinite(px).all()
    assert 0.05 < px[_inside()].mean() <= tol.FURNACE_MAX


@pytest.mark.parametrize("depth", [1.0, 3.2])
def test_11_smooth_coat_over_diffuse_against_the_exact_layered_albedo(furnace, depth):
    """Weidlich & Wilkie's thickness sweep in the furnace: a red absorbing smooth coat over
    a Lambertian, against the all-bounce thin-layer integral (lama_lab.exact.coated_lambert_albedo).

    Our coatings reduce to that integral except for the top's albedo, which Cycles takes from
    its LUT (measured difference 0.0012); Fresnel Blend, which ignores absorption, is far off.
    """
    from lama_lab import exact as truth
    from lama_lab import probe

    coat = specs.Dielectric(ior=1.5, roughness=0.0, absorption_color=(0.9, 0.3, 0.2))
    base = specs.Diffuse(color=(0.8, 0.8, 0.8))
    cos = probe.cos_view(RES)
    m = _inside()
    exact = truth.coated_lambert_albedo(cos[m], 1.5, 0.8, coat.absorption_color, depth)
    err = {}
    for mode in ("SMOOTH_COATING", "ROUGH_COATING", "FRESNEL_BLEND"):
        px = furnace(specs.Layer(top=coat, base=base, mode=mode, top_thickness=depth))
        err[mode] = float(np.abs(px[m].mean(0) - exact.mean(0)).max())
    assert err["SMOOTH_COATING"] < tol.LAYERED_ALBEDO_EXACT
    assert err["ROUGH_COATING"] < tol.LAYERED_ALBEDO_EXACT  # the top is smooth: the clamp changes nothing
    assert err["FRESNEL_BLEND"] > 10 * err["SMOOTH_COATING"]


def test_12_rough_top_of_ior_one_does_not_roughen_the_base(furnace):
    """A rough top with no interface (IOR 1) scatters nothing: Rough Coating = Smooth Coating = the base
    (OpenPBR issue #239: roughening must vanish at IOR 1)."""
    gold = specs.Conductor(preset="gold", roughness=0.2)
    top = specs.Dielectric(ior=1.0, roughness=0.8)
    rough = furnace(specs.Layer(top=top, base=gold, mode="ROUGH_COATING"), kind="highlight", samples=32)
    bare = furnace(gold, kind="highlight", samples=32)
    assert _highlight_area(rough) == pytest.approx(_highlight_area(bare), rel=0.05)
