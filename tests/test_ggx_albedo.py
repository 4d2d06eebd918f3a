"""A lobe drawn wider than its surface keeps the surface's energy (formulas.multiscatter_fresnel, lobe_energy) and
its Fresnel (formulas.lobe_fresnel_cos, drawn_fresnel): the fits of the GGX lobe's average albedo and of the
Fresnel a conductor lobe applies are current, the models reproduce Cycles' multi-GGX closures in a white furnace,
and they change nothing where the lobe is drawn at its own roughness or without a coat."""

import numpy as np
import pytest

from lama_lab import ggx_albedo as G
from lama_layers.core import presets
from lama_layers.core.physics import formulas as F
from lama_layers.core.physics.ops import evaluate


@pytest.mark.unit
def test_01_shipped_fit_is_current():
    """formulas.GGX_EAVG_FIT against today's integral (alpha 0.1-1): within 0.004, and a refit does not do
    noticeably better (a changed integrator shows up here)."""
    t = G.table()
    assert np.all(np.diff(t) < 0) and t[0] < 1.0 and t[-1] > 0.3, t  # rougher loses more, never all
    shipped = np.abs(G.fitted(F.GGX_EAVG_FIT, G.ALPHAS) - t).max()
    refit = np.abs(G.fitted(G.fit(t, iterations=100), G.ALPHAS) - t).max()
    assert shipped <= 0.004 and shipped <= 1.1 * refit + 2e-4, f"rerun python -m lama_lab.ggx_albedo: {shipped} {refit}"
    np.testing.assert_allclose(evaluate(F.ggx_average_albedo, alpha=np.array(G.ALPHAS)),
                               G.fitted(F.GGX_EAVG_FIT, G.ALPHAS), atol=1e-12)


@pytest.mark.unit
def test_02_limits():
    """A white lobe loses nothing (M = 1), nor does a smooth one; a black one keeps its single scattering;
    a lobe drawn at its own roughness and colour gets exactly 1; wider, it gets more, the more the
    darker its colour."""
    a = np.linspace(0.0, 1.0, 11)
    np.testing.assert_allclose(evaluate(F.multiscatter_fresnel, fresnel=np.ones(3), alpha=a), 1.0, atol=1e-12)
    np.testing.assert_allclose(evaluate(F.multiscatter_fresnel, fresnel=np.array([0.1, 0.5, 0.9]), alpha=0.0), 1.0,
                               atol=1e-12)
    np.testing.assert_allclose(evaluate(F.multiscatter_fresnel, fresnel=np.zeros(3), alpha=a),
                               evaluate(F.ggx_average_albedo, alpha=a)[..., None] * np.ones(3), atol=1e-12)
    f = np.array([0.9, 0.65, 0.4])
    for x in a:
        assert np.all(evaluate(F.lobe_energy, fresnel_true=f, alpha_true=x, fresnel_drawn=f, alpha_drawn=x) == 1.0)
    c = evaluate(F.lobe_energy, fresnel_true=f, alpha_true=0.16, fresnel_drawn=f, alpha_drawn=0.48)
    assert np.all(c > 1.0) and c[2] > c[1] > c[0], c


def test_03_cycles_closures_darken_as_the_model_says(scene, tmp_path):
    """Copper under an IOR 1.5 coat (its n, k relative to the coat) as Cycles' multi-GGX conductor, and a
    Glossy BSDF of that copper's colour, in a white furnace at normal view: the albedo is f M(f, alpha)
    (measured within 0.006 at alpha 0.16, 0.24, 0.48; the lobe's Fresnel f, or its colour, at normal
    incidence; Blender 5.0.1, 96 px, 32 spp) -- up to 18 % below f in blue at alpha 0.48."""
    n, k = (np.array(v) / 1.5 for v in presets.conductor("copper"))
    f = evaluate(F.fresnel_conductor, cos_i=1.0, n=n, k=k)
    for color in (None, f):  # Cycles' conductor closure of that n, k; a Glossy BSDF of colour f
        for alpha in (0.16, 0.48):
            got = _furnace_views(scene, tmp_path, alpha, (0.0,), n, k, color)[0]
            expect = f * evaluate(F.multiscatter_fresnel, fresnel=f, alpha=alpha)
            lobe = "conductor" if color is None else "glossy"
            np.testing.assert_allclose(got, expect, atol=0.012, err_msg=f"{lobe} alpha {alpha}")
            if alpha > 0.4:
                assert got[2] < 0.85 * f[2], (got, f)


GOLD_UNDER_22 = tuple(np.array(v) / 2.2 for v in presets.conductor("gold"))


@pytest.mark.unit
@pytest.mark.parametrize("kind", G.LOBE_KINDS)
def test_04_lobe_fresnel_fits_are_current(kind):
    """formulas.LOBE_FRESNEL_FIT (conductors: gold and copper under IOR 1.5-3, in the Fresnel) and
    LOBE_FRESNEL_FIT_DIELECTRIC (relative IOR 1.2-2, relative to the Fresnel) against today's lobe averages
    (alpha 0.02-1, views 0-85 degrees): within their documented level, a refit no better by more than a little,
    and more than ten times closer than the Fresnel at the view itself. The lab's average reaches F(cos_o) for a
    smooth lobe (an independent limit of its integrator)."""
    t = G.lobe_fresnel_table(kind)
    shipped = np.abs(G.lobe_fresnel_errors(t, kind=kind))
    refit = np.abs(G.lobe_fresnel_errors(t, G.fit_lobe_cos(t, kind, iterations=60), kind))
    at_view = np.abs(G.lobe_fresnel_errors(t, (0.0, 1.0, 0.0, 1.0), kind))  # s = t = 0: the cosine is cos_o
    level = {"conductor": (0.004, 0.03), "dielectric": (0.035, 0.35)}[kind]
    assert shipped.mean() <= level[0] and shipped.max() <= level[1], (shipped.mean(), shipped.max())
    assert shipped.mean() <= 1.1 * refit.mean() + 2e-4, f"rerun python -m lama_lab.ggx_albedo: {shipped.mean()}"
    assert at_view.mean() > 10.0 * shipped.mean(), (at_view.mean(), shipped.mean())
    a, c = np.meshgrid(G.LOBE_ALPHAS, G.LOBE_COS, indexing="ij")
    name = {"conductor": F.lobe_fresnel_cos, "dielectric": F.lobe_fresnel_cos_dielectric}[kind]
    np.testing.assert_allclose(evaluate(name, cos_o=c, alpha=a), G.fitted_cos(G.shipped_fit(kind)), atol=1e-12)
    f = G._fresnels(kind)[0]
    for c in (1.0, 0.5, 0.1):
        np.testing.assert_allclose(G.lobe_fresnel(c, 1e-4, f), f(np.array(c)), atol=2e-4)


@pytest.mark.unit
def test_05_drawn_fresnel_limits():
    """Without a coat exactly 1 (Cycles' own closure); for a smooth lobe 1 within 0.002; for a wide one below 1
    at normal view (its facets meet the light further from the normal, where gold reflects more) and above it
    at grazing, the more so the wider. A dielectric base's ratio likewise, and 1 where it is no interface (eta 1)."""
    n, k = GOLD_UNDER_22
    c = np.array([1.0, 0.7, 0.3, 0.1])
    for a in (0.0, 0.2, 1.0):
        np.testing.assert_array_equal(evaluate(F.drawn_fresnel, cos_o=c, view_eta=1.0, alpha=a, n=n, k=k), 1.0)
    np.testing.assert_allclose(evaluate(F.drawn_fresnel, cos_o=c, view_eta=2.2, alpha=1e-5, n=n, k=k), 1.0,
                               atol=2e-3)
    narrow = evaluate(F.drawn_fresnel, cos_o=c, view_eta=2.2, alpha=0.2, n=n, k=k)
    wide = evaluate(F.drawn_fresnel, cos_o=c, view_eta=2.2, alpha=0.5, n=n, k=k)
    assert np.all(wide[0] < narrow[0]) and np.all(narrow[0] < 1.0), (narrow[0], wide[0])
    assert np.all(wide[-1] > narrow[-1]) and np.all(narrow[-1] > 1.0), (narrow[-1], wide[-1])
    # a dielectric base (seen_fresnel_dielectric, one ratio with the refracted angle's Fresnel): 1 without a coat
    # or an interface; for a smooth lobe the ratio to the refracted angle's Fresnel alone; a wide one brighter at
    # grazing; the share tir a rough coat sends beyond the base's critical angle reflected whole (tir = 1: 1 / F_lobe),
    # and leaving as the trapped light does (beyond_tint, per channel: 0 takes it away, 1 keeps it all)
    beyond = (1.0, 0.5, 0.0)
    for eta in (1.0, 1.47):
        np.testing.assert_array_equal(evaluate(F.seen_fresnel_dielectric, cos_o=c, view_eta=1.0, eta=eta,
                                               alpha=0.5, tir=0.3, beyond_tint=beyond), 1.0)
    np.testing.assert_array_equal(evaluate(F.seen_fresnel_dielectric, cos_o=c, view_eta=2.2, eta=1.0, alpha=0.5,
                                           tir=0.3, beyond_tint=beyond), 1.0)
    t = evaluate(F.fresnel_dielectric, cos_i=evaluate(F.refracted_cos, cos_o=c, eta=2.2), eta=1.47)
    lobe = evaluate(F.fresnel_dielectric, cos_i=c, eta=1.47)
    np.testing.assert_allclose(evaluate(F.seen_fresnel_dielectric, cos_o=c, view_eta=2.2, eta=1.47, alpha=1e-5,
                                        tir=0.0, beyond_tint=beyond), (t / lobe)[:, None] * np.ones(3), rtol=3e-3)
    tir1 = evaluate(F.seen_fresnel_dielectric, cos_o=c, view_eta=2.2, eta=1.47, alpha=1e-5, tir=1.0,
                    beyond_tint=beyond)
    np.testing.assert_allclose(tir1[:, 0], 1.0 / lobe, rtol=3e-3)
    np.testing.assert_allclose(tir1[:, 1], (t + 0.5 * (1.0 - t)) / lobe, rtol=3e-3)
    np.testing.assert_allclose(tir1[:, 2], t / lobe, rtol=3e-3)
    narrow, wide = (evaluate(F.seen_fresnel_dielectric, cos_o=c, view_eta=2.2, eta=1.47, alpha=a, tir=0.0,
                             beyond_tint=beyond)[:, 0] for a in (0.2, 0.5))
    assert wide[-1] > narrow[-1], (narrow, wide)


def test_06_cycles_conductor_applies_its_lobes_fresnel(scene, tmp_path):
    """Cycles' multi-GGX conductor (gold relative to an IOR 2.2 coat, alpha 0.5) against a Glossy BSDF of the
    same roughness whose colour is that gold's Fresnel, in a white furnace at 0, 45 and 70 degrees. Coloured with
    F at lobe_fresnel_cos the two agree within 4.5 % in every channel (measured, blue: +3.6 %, +1.3 %, -2.9 %);
    coloured with F at the view, blue is -5 % at 45 and -38 % at 70 degrees (Blender 5.0.1, 128 px, 32 spp).
    The two closures differ only in where the Fresnel is taken and in their F_ms darkening (the conductor's from
    its hemispherical average, the glossy's from its colour: most of the few per cent left in blue)."""
    n, k = GOLD_UNDER_22
    alpha, views = 0.5, (0.0, 45.0, 70.0)
    mu = np.cos(np.radians(views))

    def furnace(color=None):
        return _furnace_views(scene, tmp_path, alpha, views, n, k, color)

    metal = furnace()
    at_lobe = evaluate(F.fresnel_conductor, cos_i=evaluate(F.lobe_fresnel_cos, cos_o=mu, alpha=alpha), n=n, k=k)
    at_view = evaluate(F.fresnel_conductor, cos_i=mu, n=n, k=k)
    for i, v in enumerate(views):
        lobe = furnace(at_lobe[i])[i]
        view = furnace(at_view[i])[i]
        np.testing.assert_allclose(metal[i] / lobe, 1.0, atol=0.045, err_msg=f"{v} degrees")
        if v > 0.0:
            assert abs(metal[i][2] / lobe[2] - 1.0) < 0.5 * abs(metal[i][2] / view[2] - 1.0), (v, metal[i], lobe, view)
        if v == 70.0:
            assert metal[i][2] / view[2] < 0.75, (metal[i], view)


def _furnace_views(scene, tmp_path, alpha, views, n, k, color=None):
    """A multi-GGX lobe of this alpha in Cycles' white furnace, its albedo at the views (views x RGB): Cycles'
    conductor closure of complex IOR n + ik (Metallic BSDF, physical conductor) when color is None, else a Glossy
    BSDF of that colour."""
    import bpy

    from lama_lab import probe
    from lama_lab import truth_furnace as TF

    node = "ShaderNodeBsdfMetallic" if color is None else "ShaderNodeBsdfAnisotropic"
    mat = bpy.data.materials.new(f"{node} {alpha}")
    nt = mat.node_tree
    nt.nodes.clear()
    lobe = nt.nodes.new(node)
    lobe.distribution = "MULTI_GGX"
    if color is None:
        lobe.fresnel_type = "PHYSICAL_CONDUCTOR"
        lobe.inputs["IOR"].default_value = tuple(n)
        lobe.inputs["Extinction"].default_value = tuple(k)
    else:
        lobe.inputs["Color"].default_value = (*color, 1.0)
    lobe.inputs["Roughness"].default_value = float(np.sqrt(alpha))
    nt.links.new(lobe.outputs[0], nt.nodes.new("ShaderNodeOutputMaterial").inputs[0])
    probe.build(scene, mat, kind="furnace", resolution=128, samples=32, seed=0)
    return TF.read_views(TF._render(scene, str(tmp_path / "f.exr")), views)
