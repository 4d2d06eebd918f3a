"""The formulas themselves (numpy): identities, energy, extremes, and exact results they must reproduce."""

import numpy as np
import pytest

from lama_lab import exact
from lama_layers.core.physics import formulas as F
from lama_layers.core.physics import reference as ref
from lama_layers.core.physics.ops import evaluate

pytestmark = pytest.mark.unit

COS = np.linspace(0.0, 1.0, 101)  # includes exactly grazing
MODES = ("FRESNEL_BLEND", "ROUGH_COATING", "SMOOTH_COATING")


def test_01_fresnel_known_values():
    f = lambda c, e: float(evaluate(F.fresnel_dielectric, cos_i=c, eta=e))  # noqa: E731
    assert f(1.0, 1.5) == pytest.approx(0.04, abs=1e-6)
    assert f(0.0, 1.5) == pytest.approx(1.0)
    assert f(0.5, 1.0) == 0.0 and f(0.5, 1.0 + 1e-6) == 0.0  # no interface
    assert f(0.1, 1 / 1.5) == 1.0  # total internal reflection beyond the critical angle


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("diffuse", [False, True])
def test_02_top_of_ior_one_without_absorption_is_identity(mode, diffuse):
    w = ref.base_weight(mode, COS, top_ior=1.0, base_is_diffuse=diffuse, base_albedo=(0.8, 0.8, 0.8),
                        top_roughness=0.7)
    assert np.allclose(w, 1.0)
    ior, floor, eta, _c, scatter = ref.base_situation(mode, top_ior=1.0, top_roughness=0.7)
    assert (ior, floor, eta, scatter) == (1.0, 0.0, 1.0, 0.0)  # a rough top of IOR 1 roughens nothing (OpenPBR #239)


@pytest.mark.parametrize("mode", MODES)
def test_03_top_mix_zero_is_identity(mode):
    w = ref.base_weight(mode, COS, top_ior=2.0, top_mix=0.0, absorption_color=(0, 0, 0), top_thickness=5.0,
                        top_roughness=0.8)
    assert np.allclose(w, 1.0)
    assert ref.base_situation(mode, top_ior=2.0, top_roughness=0.8, top_mix=0.0) == (1.0, 0.0, 1.0, 0.0, 0.0)


@pytest.mark.parametrize("eta", [1.0, 1.5, 3.0])
@pytest.mark.parametrize("rough", [0.0, 0.5, 1.0])
@pytest.mark.parametrize("color, thickness", [((0, 0, 0), 0.0), ((0, 0, 0), 10.0), ((1, 1, 1), 10.0),
                                              ((0.8, 0.1, 0.1), 3.2), ((0.5, 0.5, 0.5), 1e6)])
def test_04_extremes_are_finite_and_bounded(eta, rough, color, thickness):
    w = ref.base_weight("ROUGH_COATING", COS, top_ior=eta, absorption_color=color, top_thickness=thickness,
                        base_roughness=rough, base_albedo=(1, 1, 1), top_roughness=1.0)
    assert np.isfinite(w).all()
    assert (w >= 0).all() and (w <= 1.0 + 1e-9).all()


def test_05_black_absorption_with_zero_thickness_absorbs_nothing():
    w = ref.base_weight("SMOOTH_COATING", COS, top_ior=1.0, absorption_color=(0, 0, 0), top_thickness=0.0)
    assert np.allclose(w, 1.0)


def test_06_thickness_darkens_and_tints_monotonically():
    ws = [ref.base_weight("ROUGH_COATING", np.array([0.8]), top_ior=1.5, absorption_color=(0.9, 0.3, 0.3),
                          top_thickness=d)[0] for d in (0.0, 1.0, 1.6, 2.2, 3.2)]
    for a, b in zip(ws, ws[1:], strict=False):
        assert (b <= a).all()
        assert b[1] / b[0] < a[1] / a[0]  # redder with thickness


def test_07_grazing_path_stays_finite_through_refraction():
    # 1/cos diverges without refraction; inside an eta = 1.5 top it is bounded by 1/sqrt(1 - 1/eta^2).
    mu_t = float(evaluate(F.refracted_cos, cos_o=0.0, eta=1.5))
    assert mu_t == pytest.approx(np.sqrt(1 - 1 / 1.5**2), rel=1e-3)


@pytest.mark.parametrize("eta", [1.0, 1.33, 1.5, 2.0, 3.0])
def test_08_diffuse_exchange_conserves_energy_and_matches_the_mean_fresnel(eta):
    e_out, r_in, escaped2 = evaluate(F.diffuse_exchange, eta=eta, absorption_color=(1, 1, 1), x=0.0)
    assert np.allclose(e_out + r_in, 1.0)
    np.testing.assert_allclose(escaped2, e_out, rtol=1e-12)  # without absorption what escapes is what would return
    # light leaving a Lambertian under a smooth interface: (1 - F_avg) / eta^2
    assert e_out == pytest.approx(np.full(3, (1 - exact.fresnel_avg(eta)) / eta**2), abs=3e-4)


@pytest.mark.parametrize("eta", [1.33, 1.5, 2.0, 3.0])
@pytest.mark.parametrize("colour, depth", [((0.9, 0.5, 0.1), 1.0), ((0.9, 0.5, 0.1), 3.2), ((1, 1, 1), 0.0)])
def test_09_coating_over_lambert_is_exact_in_the_thin_layer_limit(eta, colour, depth):
    """F + (1 - F) w rho against the all-bounce integral of exact.coated_lambert_albedo."""
    mu = np.linspace(0.05, 1.0, 20)
    f = evaluate(F.fresnel_dielectric, cos_i=mu, eta=np.full(mu.shape, eta))[:, None]
    w = ref.base_weight("SMOOTH_COATING", mu, top_ior=eta, absorption_color=colour, top_thickness=depth,
                        base_is_diffuse=True, base_albedo=(0.8, 0.8, 0.8))
    truth = exact.coated_lambert_albedo(mu, eta, 0.8, colour, depth)
    assert np.abs(f + (1 - f) * w * 0.8 - truth).max() < 1e-3


@pytest.mark.parametrize("r, g", [((0.9, 0.5, 0.04), (0.0, 0.0, 0.0)), ((0.95, 0.6, 0.3), (0.5, 0.8, 1.0)),
                                  ((0.02, 0.2, 0.97), (1.0, 0.3, 0.0))])
def test_10_artistic_ior_reproduces_its_reflectivity(r, g):
    n, k = evaluate(F.artistic_ior, reflectivity=r, edge_color=g)
    assert np.allclose(exact.fresnel_conductor(1.0, n, k), r, atol=1e-6)


def test_11_refraction_roughness_vanishes_without_an_interface_and_is_capped():
    rr = lambda r, eta: float(evaluate(F.refraction_roughness, top_roughness=r, eta=eta))  # noqa: E731
    assert rr(0.8, 1.0) == 0.0
    assert rr(0.5, 1.5) == pytest.approx(0.5 * np.sqrt(0.5 / np.sqrt(2)))  # 0.297: Rough Coating's floor
    assert rr(0.5, 3.0) == 0.5  # at most the top's own roughness (Lama's clamp)


def test_12_nested_coats_compound_the_view_eta_and_keep_the_largest_floor():
    """The view eta compounds; each floor keeps the largest of the coats': the drawn one (roughness_floor) Rough
    Coating's alone, the scatter floor every coating mode's (a Smooth Coating over Rough Coating: the outer's
    scatter, the inner's drawn floor 0)."""
    outside, floor, eta, coated, scatter = ref.base_situation("ROUGH_COATING", top_ior=1.5, top_roughness=0.5)
    assert scatter == floor > 0.0
    inner = ref.base_situation("SMOOTH_COATING", outside_ior=outside, roughness_floor=floor, view_eta=eta,
                               coated=coated, top_ior=1.8, top_roughness=0.1, scatter_floor=scatter)
    assert inner[0] == pytest.approx(1.8) and inner[2] == pytest.approx(1.5 * 1.8 / 1.5)
    assert inner[1] == pytest.approx(floor) and inner[3] == 1.0 and inner[4] == pytest.approx(scatter)
    rough_inner = float(evaluate(F.refraction_roughness, top_roughness=0.9, eta=1.8 / 1.5))
    smooth_outer = ref.base_situation("SMOOTH_COATING", top_ior=1.5, top_roughness=0.5)
    assert smooth_outer[1] == 0.0 and smooth_outer[4] == pytest.approx(floor)
    under_smooth = ref.base_situation("SMOOTH_COATING", outside_ior=1.5, top_ior=1.8, top_roughness=0.9,
                                      scatter_floor=smooth_outer[4])
    assert under_smooth[1] == 0.0 and under_smooth[4] == pytest.approx(max(floor, rough_inner))


def test_13_seen_alpha_widens_by_eta_and_respects_the_floor():
    a = lambda r, f, e: float(evaluate(F.seen_alpha, roughness=r, roughness_floor=f, view_eta=e))  # noqa: E731
    assert a(0.3, 0.0, 1.0) == pytest.approx(0.09)
    assert a(0.3, 0.0, 1.5) == pytest.approx(0.135)
    assert a(0.3, 0.6, 1.5) == pytest.approx(0.36)
    assert a(1.0, 0.0, 3.0) == 1.0


def test_13b_the_weight_adds_the_floor_to_the_base_slopes():
    """The weight sees the base with alpha^2 = alpha_base^2 + alpha_floor^2 (slope variances add; the floor is the
    top's scattering, refraction_roughness, narrowed inside the coat by eta^-SCATTER_INSIDE): a rough base under a
    rough coat traps more light, so it is weighted as one rougher than either alone; a smooth base as the floor.
    The top scatters in both coating modes: their weights are the same, only the base's drawn roughness differs
    (Smooth Coating hands its base no floor)."""
    cos = np.linspace(0.05, 1.0, 20)
    gold = (0.9, 0.7, 0.4)
    coat = dict(top_ior=3.0, top_roughness=0.3, base_albedo=gold)
    floor = float(evaluate(F.refraction_roughness, top_roughness=0.3, eta=3.0))
    assert floor == pytest.approx(0.3)
    fresnel = evaluate(F.fresnel_dielectric, cos_i=cos, eta=3.0)

    def weight(r):  # the coating weight itself for a base of roughness r under this coat
        return evaluate(F.coating_weight, cos_o=cos, fresnel_o=fresnel, cos_mirror=cos, fresnel_mirror=fresnel,
                        eta=3.0, absorption_color=(1, 1, 1), absorption_radius=1.0, thickness=0.0, base_roughness=r,
                        base_albedo=gold, trapped_albedo=gold, top_roughness=0.3)[0]
    inside = floor * 3.0 ** -F.SCATTER_INSIDE
    assert 0.2 < inside < floor, "narrowed, not gone"
    both = ref.base_weight("ROUGH_COATING", cos, base_roughness=0.3, **coat)
    np.testing.assert_allclose(both, weight((0.3**4 + inside**4) ** 0.25), rtol=1e-9)
    # from 84 degrees on (cos[1], 84; cos[0], 87) the light the rough top lets in forward (forward_share) leaves as
    # trapped light for either base, which the rougher one lets out faster
    assert np.all(both[2:] < weight(0.3)[2:] - 1e-3), "rougher than either alone: more is trapped under IOR 3"
    assert np.all(both[1] < weight(0.3)[1])
    np.testing.assert_allclose(ref.base_weight("ROUGH_COATING", cos, base_roughness=0.0, **coat), weight(inside),
                               rtol=1e-6)
    for r in (0.0, 0.3, 0.7):
        np.testing.assert_array_equal(ref.base_weight("SMOOTH_COATING", cos, base_roughness=r, **coat),
                                      ref.base_weight("ROUGH_COATING", cos, base_roughness=r, **coat))


def test_13c_a_rough_top_sends_its_extra_light_beyond_the_cone():
    """forward_share: the share of what a rough top lets in beyond what a smooth one would, because its facets face
    the view more squarely: 0 for a smooth top, without an interface and at normal view, within [0, 1], rising
    toward grazing; in the weight that light leaves as the trapped light does (coating_weight's mix toward its
    third output), so a rough coat over a metal weighs it less toward grazing than the same weight without it,
    never more, and a smooth coat exactly as before (no forward light)."""
    cos = np.linspace(0.0, 1.0, 51)
    eta = np.full(cos.shape, 1.5)

    def share(e, r):
        f = evaluate(F.fresnel_dielectric, cos_i=cos, eta=np.full(cos.shape, e))
        return evaluate(F.forward_share, fresnel_o=f, eta=np.full(cos.shape, e), roughness=np.full(cos.shape, r))

    np.testing.assert_array_equal(share(1.5, 0.0), 0.0)
    np.testing.assert_array_equal(share(1.0, 0.5), 0.0)
    for e in (1.1, 1.5, 3.0):
        for r in (0.1, 0.3, 0.6, 1.0):
            s = share(e, r)
            assert np.all((s >= 0.0) & (s <= 1.0)) and s[-1] < 1e-12, (e, r, s[-1])
    s = share(1.5, 0.3)
    assert s[cos <= 0.1].min() > 0.1 and np.all(np.diff(s[cos >= 0.05]) <= 1e-9), "rises toward grazing"
    assert share(1.5, 1.0).max() == 0.0, "the roughest coat spreads it all back: (1 - alpha)^n = 0"
    fresnel = evaluate(F.fresnel_dielectric, cos_i=cos, eta=eta)
    gold = (0.9, 0.7, 0.4)

    def weight(top_roughness):
        return evaluate(F.coating_weight, cos_o=cos, fresnel_o=fresnel, cos_mirror=cos, fresnel_mirror=fresnel,
                        eta=1.5, absorption_color=(1, 1, 1), absorption_radius=1.0, thickness=0.0, base_roughness=0.2,
                        base_albedo=gold, trapped_albedo=gold, top_roughness=top_roughness)

    from lama_lab import escape

    with_it, _share, beyond = weight(0.3)
    with escape.patched(FORWARD_SPREAD=1e9):
        without, _, _ = weight(0.3)
    grazing = cos <= 0.1
    assert np.all(with_it[grazing] < without[grazing] - 1e-3), "the forward light is partly lost to the metal"
    np.testing.assert_allclose(with_it[s < 1e-12], without[s < 1e-12], rtol=1e-12)
    # what leaves of the light beyond the cone is less than what leaves of the rest: the mix only darkens
    assert np.all(with_it <= without + 1e-12) and np.all(beyond <= 1.0 + 1e-12)
    smooth = weight(0.0)
    with escape.patched(FORWARD_SPREAD=1e9):
        np.testing.assert_array_equal(weight(0.0)[0], smooth[0])


def test_14_absorption_volume_leaves_the_colour_after_one_radius():
    colour, density = evaluate(F.absorption_volume, absorption_color=(0.5, 0.25, 0.8), absorption_radius=2.0)
    sigma = density * (1.0 - colour)  # Cycles: sigma_a = density (1 - color)
    assert np.exp(-sigma * 2.0) == pytest.approx((0.5, 0.25, 0.8))


def test_glass_under_a_denser_coat_is_not_totally_reflecting():
    """A 1.5 glass under a 2.2 coat, seen through it (view_eta > 1), is evaluated at the outside angle:
    its closure gets the inverted ratio (no total internal reflection, which no ray refracted into the
    coat reaches); under real glass (view_eta 1, the ground truth's shells) it keeps the ratio 1.5 / 2.2."""
    def eta(view_eta):
        return float(evaluate(F.glass_eta, ior=1.5, outside_ior=2.2, view_eta=view_eta))

    assert eta(2.2) == pytest.approx(2.2 / 1.5)
    assert eta(1.0) == pytest.approx(1.5 / 2.2)
    assert float(evaluate(F.glass_eta, ior=1.5, outside_ior=1.0, view_eta=1.0)) == pytest.approx(1.5)


def test_a_layers_albedo_seen_from_inside_its_top():
    """What a layer reports to a coat above (layer_albedo): topMix 0 gives its base's albedo exactly; a clear
    top gives the base's albedo under it; absorption darkens it by the cosine-averaged transmittance down and
    up (black and thick: nothing); a top without an interface keeps 1 - (1 - topMix E_top)(1 - E_base);
    and it never leaves [0, 1]."""
    base, under, top = np.array([0.6, 0.3, 0.05]), np.array([0.5, 0.25, 0.04]), np.array([0.08, 0.08, 0.08])

    def layer(mix=1.0, ior=1.8, color=(1, 1, 1), thickness=0.0, top_albedo=top):
        return evaluate(F.layer_albedo, top_mix=mix, top_ior=ior, top_albedo=top_albedo, base_albedo=base,
                        coat_albedo=under, absorption_color=color, absorption_radius=1.0, thickness=thickness)

    np.testing.assert_array_equal(layer(mix=0.0, color=(0, 0, 0), thickness=3.0), base)
    np.testing.assert_allclose(layer(), under, rtol=1e-12)
    np.testing.assert_allclose(layer(color=(0, 0, 0), thickness=1e3), 0.0, atol=1e-12)
    mu = (np.arange(4000) + 0.5) / 4000
    tau_avg = np.sum(2 * mu * 0.9 ** (0.5 / mu)) / mu.size
    np.testing.assert_allclose(layer(color=(0.9, 0.9, 0.9), thickness=0.5), under * tau_avg**2, rtol=2e-3)
    np.testing.assert_allclose(layer(ior=1.0), 1.0 - (1.0 - top) * (1.0 - base), rtol=1e-12)
    for mix in (0.0, 0.3, 1.0):
        for color, thickness in (((0, 0, 0), 0.0), ((1, 1, 1), 10.0), ((0.2, 0.5, 0.9), 1e6)):
            a = layer(mix=mix, color=color, thickness=thickness, top_albedo=np.ones(3))
            assert np.isfinite(a).all() and (a >= 0).all() and (a <= 1).all(), (mix, color, thickness, a)


def test_a_bumped_base_is_seen_through_the_coat_at_its_mirror_direction():
    """mirror_view: with the Normal input unconnected, the view cosine and Fresnel given, exactly; with it equal to
    the surface's, the same to rounding; a base normal bisecting the refracted view ray and the coat's normal mirrors
    it straight up (seen as at normal view, F at normal incidence); one tilted so far that the mirror direction is
    beyond the escape cone, 0 (F = 1)."""
    n, eta = np.array([0.0, 0.0, 1.0]), 1.5

    def mirror(c, normal_input, fresnel_o=0.123):
        incoming = np.array([np.sqrt(1 - c * c), 0.0, c])
        return [float(x) for x in evaluate(F.mirror_view, cos_o=c, fresnel_o=fresnel_o, incoming=incoming,
                                           geometric_normal=n, normal_input=normal_input, eta=eta)]

    def fresnel(c):
        return float(evaluate(F.fresnel_dielectric, cos_i=c, eta=eta))

    for c in (1.0, 0.7, 0.2):
        assert mirror(c, np.zeros(3)) == [c, 0.123]
        cm, fm = mirror(c, n)
        assert cm == pytest.approx(c, abs=1e-9) and fm == pytest.approx(fresnel(c), abs=1e-9)
        ct = np.sqrt(1 - (1 - c * c) / eta**2)
        t = (c / eta - ct) * n - np.array([np.sqrt(1 - c * c), 0.0, c]) / eta  # the refracted view ray, downward
        cm, fm = mirror(c, (n - t) / np.linalg.norm(n - t))
        assert cm == pytest.approx(1.0, abs=1e-9) and fm == pytest.approx(fresnel(1.0), abs=1e-9)
    # tilted 30 degrees, seen at normal view: the mirror direction 60 degrees from the normal inside, beyond 41.8
    assert mirror(1.0, np.array([-0.5, 0.0, np.sqrt(0.75)])) == [0.0, 1.0]
