"""A lobe drawn wider than its surface keeps the surface's energy (formulas.multiscatter_fresnel, lobe_energy):
the fit of the GGX lobe's average albedo is current, the model reproduces Cycles' multi-GGX closures in a
white furnace, and it changes nothing where the lobe is drawn at its own roughness."""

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
    import bpy

    from lama_lab import probe
    from lama_lab import truth_furnace as TF

    n, k = (np.array(v) / 1.5 for v in presets.conductor("copper"))
    f = evaluate(F.fresnel_conductor, cos_i=1.0, n=n, k=k)
    for node in ("ShaderNodeBsdfMetallic", "ShaderNodeBsdfAnisotropic"):
        for alpha in (0.16, 0.48):
            mat = bpy.data.materials.new(f"{node} {alpha}")
            nt = mat.node_tree
            nt.nodes.clear()
            lobe = nt.nodes.new(node)
            lobe.distribution = "MULTI_GGX"
            if node == "ShaderNodeBsdfMetallic":
                lobe.fresnel_type = "PHYSICAL_CONDUCTOR"
                lobe.inputs["IOR"].default_value = tuple(n)
                lobe.inputs["Extinction"].default_value = tuple(k)
            else:
                lobe.inputs["Color"].default_value = (*f, 1.0)
            lobe.inputs["Roughness"].default_value = float(np.sqrt(alpha))
            nt.links.new(lobe.outputs[0], nt.nodes.new("ShaderNodeOutputMaterial").inputs[0])
            probe.build(scene, mat, kind="furnace", resolution=128, samples=32, seed=0)
            got = TF.read_views(TF._render(scene, str(tmp_path / "f.exr")), (0.0,))[0]
            expect = f * evaluate(F.multiscatter_fresnel, fresnel=f, alpha=alpha)
            np.testing.assert_allclose(got, expect, atol=0.012, err_msg=f"{node} alpha {alpha}")
            if alpha > 0.4:
                assert got[2] < 0.85 * f[2], (got, f)
