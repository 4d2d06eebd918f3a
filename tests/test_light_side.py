"""A diffuse base under a coat sees the light through it as it is seen through it (formulas.light_side,
light_ramp, below_transmittance): the coated diffuse's BRDF is reciprocal, T(mu_i) T(mu_o) rho / (pi eta^2
(1 - rho R_in)) in the thin-layer model, and the OSL diffuse under a coat draws the light side with Cycles'
diffuse_ramp, its albedo kept. Before, a Lambert lobe weighted by the view alone spread the light side evenly:
0.3-0.7 off the exact BRDF for light toward grazing under clear coats of IOR 1.1-3, and the comparison set's
diffuse bases 1-3 % too dark under its top lights."""

import math

import numpy as np
import pytest

from lama_lab import exact
from lama_layers.core.physics import formulas as F
from lama_layers.core.physics import reference as R
from lama_layers.core.physics.ops import evaluate

N = F.LIGHT_RAMP_SIZE - 1
NODES = np.arange(F.LIGHT_RAMP_SIZE) / N


def _ramp(eta, transmittance):
    return np.array(evaluate(F.light_ramp, eta=eta, transmittance=np.asarray(transmittance, float)))


def _ramp_albedo(ramp):
    """The diffuse_ramp closure's albedo, 2 * the integral of its piecewise-linear colour over the cosine."""
    return 2.0 * (ramp[1:-1].sum(axis=0) + 0.5 * (ramp[0] + ramp[-1])) / N


def _view_side(cos_o, eta, rho, c, x):
    """The layer's coated diffuse as a view-only Lambert draws it, (1 - F(mu_o)) rho w(mu_o) / pi (w = base_weight
    under a smooth coat), (views, RGB): the light side spread evenly, what light_ramp redistributes."""
    cos_o = np.atleast_1d(np.asarray(cos_o, float))
    w = R.base_weight("SMOOTH_COATING", cos_o, top_ior=eta, absorption_color=c, absorption_radius=1.0,
                      top_thickness=x, base_roughness=1.0, base_is_diffuse=True, base_albedo=rho)
    fo = exact.fresnel(cos_o, np.full(cos_o.shape, eta))[:, None]
    return (1.0 - fo) * np.asarray(rho, float) * w / math.pi


@pytest.mark.unit
def test_01_the_ramp_keeps_the_albedo_and_is_lambert_without_a_coat():
    np.testing.assert_allclose(_ramp(1.0, (1.0, 1.0, 1.0)), NODES[:, None] * np.ones(3), atol=1e-12)
    for eta in (1.0, 1.0 + 1e-5, 1.05, 1.5, 3.0, 10.0):
        for t in ((1.0, 1.0, 1.0), (0.9, 0.5, 0.1), (0.0, 1e-7, 0.02)):  # black absorption included
            ramp = _ramp(eta, t)
            assert np.all(np.isfinite(ramp)) and np.all(ramp >= 0.0), (eta, t, ramp)
            np.testing.assert_array_equal(ramp[0], 0.0)  # no light at the horizon
            np.testing.assert_allclose(_ramp_albedo(ramp), 1.0, atol=1e-12)
            assert np.all(np.diff(ramp, axis=0) >= 0.0), (eta, t)  # more light the nearer the normal
    # a coat lets less in toward grazing: the ramp leans toward the normal, 1 % at IOR 1.05, 5 % at 1.5 (beyond
    # about 2 the Fresnel at normal incidence rises as fast as at grazing and the lean falls again), and an
    # absorbing coat's longer oblique paths lean it further
    lean = [_ramp(eta, (1, 1, 1))[-1, 0] for eta in (1.05, 1.1, 1.3, 1.5)]
    assert lean[0] > 1.005 and np.all(np.diff(lean) > 0.0) and lean[-1] > 1.04, lean
    assert _ramp(1.5, (0.3, 0.3, 0.3))[-1, 0] > lean[-1] + 0.05


@pytest.mark.unit
def test_02_the_coated_diffuse_brdf_is_the_thin_layer_models():
    """The layer's diffuse base as the OSL implementation draws it under a smooth coat, (1 - F(mu_o)) rho w(mu_o)
    ramp(mu_i) / (pi mu_i) (w = base_weight, the view side), against the exact reciprocal BRDF at the ramp's
    nodes: within 0.4 % under clear coats of IOR 1.1-3 and 1.1 % under absorbing ones (the trapezoid over eight
    cosines and the weight's 4-point exchange). The view-only Lambert it replaces is 30-70 % off toward grazing."""
    rho = np.array([0.8, 0.5, 0.9])
    levels = {0.0: 0.004, 1.0: 0.011}
    for eta in (1.1, 1.5, 2.2, 3.0):
        for x, c in ((0.0, (1.0, 1.0, 1.0)), (1.0, (0.9, 0.6, 0.3))):
            t = evaluate(F.transmittance, absorption_color=np.array(c), length_over_radius=x)
            ramp = _ramp(eta, t)
            new, old = [], []
            for mo in (1.0, 0.7, 0.4, 0.15):
                mi = NODES[1:]
                truth = exact.coated_lambert_brdf(mi, np.full(mi.shape, mo), eta, rho, c, x)
                view_side = _view_side(mo, eta, rho, c, x)[0]
                new.append(view_side * ramp[1:] / mi[:, None] / truth - 1.0)
                old.append(view_side / truth - 1.0)
            assert np.abs(new).max() < levels[x], (eta, x, np.abs(new).max())
            assert np.abs(old).max() > 0.3, (eta, x, np.abs(old).max())


@pytest.mark.unit
def test_03_what_reaches_the_base_below():
    clear, red = np.ones(3), np.array([0.9, 0.5, 0.2])
    above = np.array([0.8, 0.9, 1.0])

    def below(**kw):
        args = dict(coat_transmittance=above, coating=1.0, top_mix=1.0, absorption_color=red, absorption_radius=2.0,
                    thickness=1.0)
        return evaluate(F.below_transmittance, **{**args, **kw})

    np.testing.assert_allclose(below(), above * red ** 0.5)
    np.testing.assert_allclose(below(coating=0.0), above)  # Fresnel Blend: as if the top were absent
    np.testing.assert_allclose(below(top_mix=0.0), above)
    np.testing.assert_allclose(below(top_mix=0.5), above * (0.5 + 0.5 * red ** 0.5))
    np.testing.assert_allclose(below(thickness=0.0), above)  # no path, no absorption
    np.testing.assert_allclose(below(absorption_color=clear), above)
    np.testing.assert_allclose(below(absorption_color=np.zeros(3), coat_transmittance=clear), 0.0)


@pytest.mark.unit
def test_04_the_ramp_gives_way_to_a_rough_diffuse_and_needs_a_coat():
    share = [float(evaluate(F.light_ramp_share, roughness=r, coated=1.0)) for r in (0.0, 0.3, 0.4, 0.5, 1.0)]
    np.testing.assert_allclose(share, [1.0, 1.0, 0.5, 0.0, 0.0], atol=1e-12)
    assert float(evaluate(F.light_ramp_share, roughness=0.0, coated=0.0)) == 0.0


@pytest.mark.render
def test_05_rendered_a_coated_diffuse_follows_the_reciprocal_brdf(scene, tmp_path):
    """Cycles OSL, the probe sphere lit by a sun behind the camera (each pixel sees the light at its view angle):
    radiance / (E mu) is f(mu, mu), within 1.5 % of coated_lambert_brdf at 20-70 degrees per channel under an
    absorbing IOR-1.5 coat (measured: 0.8 %), where the view-only Lambert drawn before is 6-30 % off
    (the BRDF's ratio between 20 and 70 degrees is the light side's squared). The coat's mirror reflection of the
    sun (the centre) is left out."""
    import bpy

    from lama_lab import comparison as cmp
    from lama_lab import probe, render
    from lama_layers import api
    from lama_layers.core.specs import Dielectric, Diffuse, Layer

    rho, c, x, eta = (0.8, 0.8, 0.8), (0.9, 0.6, 0.3), 1.0, 1.5
    spec = cmp.with_mode(Layer(top=Dielectric(ior=eta, roughness=0.0, absorption_color=c, absorption_radius=1.0),
                               base=Diffuse(color=rho), top_thickness=x), "SMOOTH_COATING")
    res, strength = 96, 3.0
    probe.build(scene, api.build_material("light side", spec), kind="highlight", resolution=res, samples=64)
    bpy.data.lights["lama_probe_key"].type = "SUN"
    key = bpy.data.lights["lama_probe_key"]  # a SunLight now
    key.energy = strength
    key.angle = math.radians(0.5)
    px, _ = render.render_exr(scene, str(tmp_path / "sun.exr"))
    mu = probe.cos_view(res)
    ok = probe.inside(res)
    views = np.radians([20.0, 35.0, 50.0, 60.0, 70.0])
    rendered, truth = [], []
    for v in views:
        ring = ok & (np.abs(np.arccos(np.clip(mu, 0.0, 1.0)) - v) < math.radians(2.5))
        m = mu[ring]
        rendered.append(px[ring][:, :3].mean(axis=0))
        truth.append((exact.coated_lambert_brdf(m, m, eta, rho, c, x) * (strength * m)[:, None]).mean(axis=0))
    rendered, truth = np.array(rendered), np.array(truth)
    assert np.all(rendered[:, 0] > 0.05), rendered  # lit, not black
    np.testing.assert_allclose(rendered, truth, rtol=0.015)  # measured: within 0.8 %
    # what the view-only Lambert would render: the same albedo per view, spread evenly over the light
    lambert = _view_side(np.cos(views), eta, rho, c, x) * (strength * np.cos(views))[:, None]
    assert np.abs(lambert / truth - 1.0).max() > 0.15  # measured: 0.83-1.30 of it
