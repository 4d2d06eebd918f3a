"""The light a coat traps over a glossy base: the share the layer hands its base (formulas.base_weight) and
trapped_alpha against the random walk split by base visits (lab/lama_lab/trapped.py)."""

import numpy as np
import pytest

from lama_lab import stochastic as st
from lama_lab import trapped
from lama_layers.core.physics import formulas as F
from lama_layers.core.physics import reference as R
from lama_layers.core.physics.ops import evaluate

pytestmark = pytest.mark.unit


def test_01_split_walk_adds_up_to_the_whole():
    """First-visit plus later-visit light is the unsplit walk's BRDF (statistically: the split draws
    its random numbers in another order)."""
    s = trapped.slab(2.5, 0.3)
    wo, wi = st.in_plane(30.0), st.in_plane(np.array([-60.0, -30.0, -10.0, 20.0]))
    whole = st.brdf_cos(s, wo, wi, paths=4000, seed=3)
    split = st.brdf_cos(s, wo, wi, paths=4000, seed=3, split_base=True)
    assert whole.later is None and split.later is not None
    assert np.all(split.later > 0) and np.all(split.mean > split.later), "most light leaves after one visit"
    np.testing.assert_allclose(split.mean + split.later, whole.mean, rtol=0.08, atol=1e-3)
    rough_top = st.Slab(coats=(st.Coat(ior=1.5, roughness=0.3),), base=st.Conductor(roughness=0.3))
    with pytest.raises(ValueError, match="split_base needs a rough conductor base"):
        st.brdf_cos(rough_top, wo, wi, paths=16, split_base=True)


@pytest.mark.parametrize("eta,roughness,view", [(1.5, 0.3, 0.0), (2.5, 0.3, 45.0), (2.5, 0.6, 0.0), (3.0, 0.2, 30.0)])
def test_02_share_matches_the_walk(eta, roughness, view):
    """The share that leaves after later visits, per channel, within 0.06 of the walk's."""
    walk, model = trapped.share(eta, roughness, view, paths=1500, seed=1)
    assert np.all(np.abs(model - walk) <= 0.06), (walk, model)


@pytest.mark.parametrize("eta,roughness,view", [(1.5, 0.2, 0.0), (2.5, 0.3, 30.0), (2.0, 0.45, 30.0)])
def test_03_later_lobe_is_twice_as_wide(eta, roughness, view):
    """The walk's first lobe has the seen alpha (alpha eta) and the later one trapped_alpha's, within 25 %."""
    first, later = trapped.lobes(eta, roughness, view, paths=1500, seed=2)
    seen = trapped.seen_alpha(eta, roughness)
    model = float(evaluate(F.trapped_alpha, seen_alpha=seen))
    assert abs(first / seen - 1.0) <= 0.25, (first, seen)
    assert abs(later / model - 1.0) <= 0.25, (later, model)
    assert later > 1.3 * first


def test_04_limits():
    """No coat (IOR 1, or no coverage, or Fresnel Blend), no trapped light; the share is a share; the wide lobe
    never passes alpha 1."""
    gold = np.array([0.9, 0.7, 0.35])
    c = np.array([1.0, 0.5, 1e-4])
    for mode in ("ROUGH_COATING", "SMOOTH_COATING"):
        np.testing.assert_array_equal(R.trapped_share(mode, c, top_ior=1.0, base_roughness=0.4, base_albedo=gold), 0.0)
        np.testing.assert_array_equal(R.trapped_share(mode, c, top_ior=2.0, top_mix=0.0, base_roughness=0.4,
                                                      base_albedo=gold), 0.0)
    np.testing.assert_array_equal(R.trapped_share("FRESNEL_BLEND", c, top_ior=2.0, base_roughness=0.4,
                                                  base_albedo=gold), 0.0)
    cs = np.linspace(0.0, 1.0, 11)
    for eta in (1.0001, 1.5, 3.0):
        for r in (0.0, 0.3, 1.0):
            for E in (np.zeros(3), gold, np.ones(3)):
                for mix in (0.3, 1.0):
                    s = R.trapped_share("ROUGH_COATING", cs, top_ior=eta, top_mix=mix, base_roughness=r,
                                        base_albedo=E, trapped_albedo=np.sqrt(E), absorption_color=(0.5, 0.8, 1.0),
                                        top_thickness=0.5, top_roughness=0.3)
                    assert np.all((s >= 0) & (s <= 1)) and np.all(np.isfinite(s)), (eta, r, E, s)
    # more of a darker base's light is lost before it can leave late; under partial coverage the share falls
    s = R.trapped_share("SMOOTH_COATING", np.array([0.5]), top_ior=2.0, base_roughness=0.3, base_albedo=gold)
    assert np.all(np.diff(s[0]) < 0), s  # gold: red > green > blue
    half = R.trapped_share("SMOOTH_COATING", np.array([0.5]), top_ior=2.0, top_mix=0.5, base_roughness=0.3,
                           base_albedo=gold)
    assert np.all(half < s) and np.all(half > 0), (half, s)
    assert evaluate(F.trapped_alpha, seen_alpha=0.0) == 0.0
    assert evaluate(F.trapped_alpha, seen_alpha=1.0) <= 1.0
    a = np.linspace(0.0, 1.0, 101)
    assert np.all(np.diff(evaluate(F.trapped_alpha, seen_alpha=a)) >= 0), "monotone"


def test_04b_beyond_tint():
    """What of the base's light sent beyond the escape cone leaves, over the weight (reference.beyond_tint, which a
    glass base takes its total reflection under a rough denser coat with): 1 where nothing covers the base; 1 in a
    lossless stack (a clear coat over a white base lets all light out, wherever it goes); at most 1 over a base
    that absorbs, or under a coat that does, since the trapped light meets the base and crosses the coat more
    often (the more the darker the base); under partial coverage the covered part's, mixed with 1 by coverage as
    the weight is."""
    gold = np.array([0.9, 0.7, 0.35])
    c = np.linspace(0.0, 1.0, 11)
    for mode in ("ROUGH_COATING", "SMOOTH_COATING"):
        np.testing.assert_array_equal(R.beyond_tint(mode, c, top_ior=2.0, top_mix=0.0, base_roughness=0.4,
                                                    base_albedo=gold, top_roughness=0.5), 1.0)
    np.testing.assert_array_equal(R.beyond_tint("FRESNEL_BLEND", c, top_ior=2.0, base_roughness=0.4,
                                                base_albedo=gold, top_roughness=0.5), 1.0)
    for eta in (1.3, 2.2, 3.0):
        for r in (0.0, 0.3, 0.6):
            for r_top in (0.1, 0.6, 1.0):
                layer = dict(top_ior=eta, base_roughness=r, top_roughness=r_top)
                white = R.beyond_tint("ROUGH_COATING", c, base_albedo=np.ones(3), **layer)
                np.testing.assert_allclose(white, 1.0, atol=1e-9, err_msg=str(layer))
                dark = R.beyond_tint("ROUGH_COATING", c, base_albedo=gold, trapped_albedo=np.sqrt(gold), **layer)
                tinted = R.beyond_tint("ROUGH_COATING", c, base_albedo=np.ones(3), absorption_color=(0.5, 0.8, 1.0),
                                       top_thickness=0.5, **layer)
                for b in (dark, tinted):
                    assert np.all(np.isfinite(b)) and np.all((b >= 0.0) & (b < 1.0 + 1e-9)), (layer, b)
                assert np.all(dark[..., 2] <= dark[..., 0] + 1e-12), (layer, dark)  # gold loses its blue sooner (a base
                # rough enough to blend into the diffuse exchange sends all its light alike: 1)
    # (a smooth coat: a rough one's scattering, the floor, scales with coverage, so its covered part is not the full
    # coat's)
    layer = dict(top_ior=2.2, base_roughness=0.3, base_albedo=gold, top_roughness=0.0,
                 absorption_color=(0.5, 0.8, 1.0), top_thickness=0.5)
    w_full, b_full = R.base_weight("ROUGH_COATING", c, **layer), R.beyond_tint("ROUGH_COATING", c, **layer)
    w_half = R.base_weight("ROUGH_COATING", c, top_mix=0.5, **layer)
    b_half = R.beyond_tint("ROUGH_COATING", c, top_mix=0.5, **layer)
    np.testing.assert_allclose(b_half * w_half, 0.5 + 0.5 * b_full * w_full, rtol=1e-12)


def test_04c_the_light_beyond_the_cone_first_crosses_the_coat_at_its_edge():
    """glossy_bounces' light sent beyond the escape cone (its third output, per unit of that light) first goes up to
    the top just beyond the cone's edge and, totally reflected, back down before it meets the base again: the coat's
    absorption along that path (edge, one way) counts twice, once if a rough coat's facets let the share q of it out
    at that first meeting (first_escape), never for a clear coat. The chain series after it is unchanged."""
    E, Et = np.array([0.9, 0.7, 0.35]), np.array([0.92, 0.78, 0.45])
    e_out, survive = np.array([0.40, 0.33, 0.20]), np.array([0.80, 0.55, 0.25])  # an absorbing coat's exchange
    common = dict(albedo=E, trapped_albedo=Et, tau=np.array([0.9, 0.7, 0.5]), inside=0.8, direct=0.6, tir=0.05,
                  e_out=e_out, r_in=survive - e_out, roughness=0.3, eta=2.0, top_alpha=0.2, edge_share=0.0,
                  rebound=0.2)
    rest = evaluate(F.glossy_bounces, edge=np.ones(3), first_escape=0.0, **common)[2]  # tau x the series
    for t in (np.ones(3), np.array([0.8, 0.5, 0.1]), np.zeros(3)):
        for q in (0.0, 0.3, 1.0):
            beyond = evaluate(F.glossy_bounces, edge=t, first_escape=q, **common)[2]
            np.testing.assert_allclose(beyond, common["tau"] * q * t + (1.0 - q) * t * t * rest, rtol=1e-12)
    # a clear coat (edge 1): all of it leaves at the first meeting (q = 1) or after the series; more the sooner
    clear = [evaluate(F.glossy_bounces, edge=np.ones(3), first_escape=q, **common)[2] for q in (0.0, 0.5, 1.0)]
    assert np.all(np.diff(np.array(clear), axis=0) > 0) and np.allclose(clear[2], common["tau"])
    # through the layer: finite, and an absorbing coat's weight below the clear one's at every base roughness
    layer = dict(top_ior=2.2, base_albedo=E, trapped_albedo=Et, top_roughness=0.3)
    c = np.array([1.0, 0.5])
    for r in (0.0, 0.3, 0.6):
        w_clear = R.base_weight("ROUGH_COATING", c, base_roughness=r, **layer)
        w_tint = R.base_weight("ROUGH_COATING", c, base_roughness=r, absorption_color=(0.8, 0.5, 0.2),
                               top_thickness=0.5, **layer)
        assert np.all(w_tint < w_clear) and np.all(np.isfinite(w_tint)), (r, w_tint, w_clear)


def test_04d_the_trapped_lights_first_bounce_back():
    """The light sent beyond the cone meets the base again just beyond the edge when the lobe straddles it, and its
    first bounce back leaves at K1 = K + w max(b t - K, 0) (w = edge_share, b = rebound, t = edge), the later
    bounces at K as before: glossy_bounces' series is t q + (1 - q) t^2 E' (K1 + (s - K1) S), S the old series
    E' K / (1 - E' (s - K)). w = 0 is the old series exactly (S = E' K + E' (s - K) S); a clear coat lets more out
    the larger w; through the layer w is 1 at grazing (a lobe centred on the edge), near 0 at normal view for a
    glossy base (only the lobe's far tail is beyond the edge), 0 without an interface, and at most 1.05 (no clamp
    in the formula)."""
    E, Et = np.array([0.9, 0.7, 0.35]), np.array([0.92, 0.78, 0.45])
    e_out, survive = np.array([0.40, 0.33, 0.20]), np.array([0.80, 0.55, 0.25])
    common = dict(albedo=E, trapped_albedo=Et, tau=np.array([0.9, 0.7, 0.5]), inside=0.8, direct=0.6, tir=0.05,
                  e_out=e_out, r_in=survive - e_out, roughness=0.3, eta=2.0, top_alpha=0.2)
    a = evaluate(F.alpha, roughness=0.3)
    kappa_max, c_k, n_k = F.ESCAPE_TRAP
    mu_c = evaluate(F.critical_cos, eta=2.0)
    z = (a * 2.0 * (1.0 + mu_c)) ** n_k
    K = e_out * (kappa_max * z / (z + c_k) * (1 - 0.2) + 0.2)
    S_old = Et * K / (1.0 - Et * (survive - K))
    t, q, b = np.array([0.9, 0.6, 0.3]), 0.3, 0.25
    for w in (0.0, 0.4, 1.0):
        beyond = evaluate(F.glossy_bounces, edge=t, first_escape=q, edge_share=w, rebound=b, **common)[2]
        K1 = K + w * np.maximum(b * t - K, 0.0)
        expect = t * q + (1 - q) * t * t * Et * (K1 + (survive - K1) * S_old)
        np.testing.assert_allclose(beyond, common["tau"] * expect, rtol=1e-12)
        if w == 0.0:
            np.testing.assert_allclose(beyond, common["tau"] * (t * q + (1 - q) * t * t * S_old), rtol=1e-12)
    clear = dict(common, e_out=np.full(3, 0.1), r_in=np.full(3, 0.9))
    leaves = [evaluate(F.glossy_bounces, edge=np.ones(3), first_escape=0.0, edge_share=w, rebound=0.3, **clear)[2]
              for w in (0.0, 0.5, 1.0)]
    assert np.all(np.diff(np.array(leaves), axis=0) > 0) and np.all(np.array(leaves) <= common["tau"] + 1e-12)
    # through the layer, as coating_weight hands it over: (1 - P) / (1 - P_g)
    c = np.linspace(0.0, 1.0, 101)[:, None, None]
    r = np.linspace(0.0, 1.0, 51)[None, :, None]
    e = np.array([1.0, 1.0001, 1.01, 1.1, 1.5, 2.2, 3.0, 5.0, 10.0])[None, None, :]
    C, Rb, Eta = np.broadcast_arrays(c, r, e)
    P = evaluate(F.escape_in_cone, cos_o=C, roughness=Rb, eta=Eta)[0]
    P_g = evaluate(F.escape_in_cone, cos_o=np.zeros_like(C), roughness=Rb, eta=Eta)[0]
    w = (1.0 - P) / np.maximum(1.0 - P_g, 1e-6)
    assert np.all(w >= 0.0) and w.max() <= 1.05, w.max()
    assert np.all(w[:, :, :2] == 0.0), "no interface (IOR within ETA_EPS of 1): the cone is the hemisphere"
    np.testing.assert_allclose(w[0, 1:, 2:], 1.0, atol=1e-9)  # grazing: the lobe is the one centred on the edge
    # normal view, bases up to roughness 0.1 under coats of IOR 1.1-3: only the lobe's far tail is beyond the edge
    # (rougher bases under dense coats send a good part just beyond it: 0.39 for roughness 0.3 under IOR 3)
    assert np.all(w[-1, 1:6, 3:7] < 0.01), w[-1, 1:6, 3:7]


def test_05_albedo_under_a_coat():
    """A conductor's albedos under a coat are its relative Fresnel averaged over the coat's escape cone (returned
    light: the coat's Fresnel sends it back down inside the cone) and over the directions beyond it (trapped
    light), times its tint; at IOR 1 the cone is the hemisphere and the first the average in air; any other
    material's albedo passes unchanged."""
    n, k = np.array([0.18299, 0.42108, 1.3734]), np.array([3.4242, 2.3459, 1.7704])
    tint = np.array([0.9, 0.8, 1.0])
    f0 = evaluate(F.conductor_albedo, n=n, k=k, tint=tint)
    mu = (np.arange(4000) + 0.5) / 4000
    for ior in (1.0, 1.5, 3.0):
        fr = np.array([evaluate(F.fresnel_conductor, cos_i=m, n=n / ior, k=k / ior) for m in mu])
        w = (2 * mu / mu.size)[:, None]
        inside = mu >= np.sqrt(1 - 1 / ior**2)
        fcone = (fr * w)[inside].sum(axis=0) / w[inside].sum()
        returned, trapped = evaluate(F.albedo_under, albedo=f0, conductor_n=n, conductor_k=k, surface_ior=1.0,
                                     interior_ior=1.0, ior=ior)
        np.testing.assert_allclose(returned, tint * fcone, atol=1.5e-3)
        if ior > 1.0:
            beyond = mu < np.sqrt(1 - 1 / ior**2)
            fbeyond = (fr * w)[beyond].sum(axis=0) / (w[beyond].sum())
            np.testing.assert_allclose(trapped, tint * fbeyond, atol=1.5e-3)
            assert np.all(trapped > returned), "beyond the cone a metal reflects more than inside it"
    returned, trapped = evaluate(F.albedo_under, albedo=f0, conductor_n=n, conductor_k=k, surface_ior=1.0,
                                 interior_ior=1.0, ior=3.0)
    assert np.all(returned < f0), "under a dense coat gold reflects less near the normal than in air"
    assert trapped[2] / trapped[0] > f0[2] / f0[0], "and beyond the cone it is less saturated than in air"
    diffuse = np.array([0.8, 0.6, 0.3])
    for got in evaluate(F.albedo_under, albedo=diffuse, conductor_n=np.zeros(3), conductor_k=np.zeros(3),
                        surface_ior=1.0, interior_ior=1.0, ior=2.0):
        np.testing.assert_array_equal(got, diffuse)


def test_06_a_layer_seen_through_its_top():
    """A layer's albedo (seen from inside its top) under a coat: the top's interface, relative to the coat,
    over it as a diffuse exchange. No interface (the same IOR above) gives the albedo unchanged; a black
    interior gives the interface's average Fresnel; a white one loses nothing; in between it matches
    the exact diffuse exchange (exact.coated_lambert_albedo's hemispherical average, no absorption)."""
    from lama_lab import exact

    a = np.array([0.0, 0.4, 1.0])
    zeros = np.zeros(3)
    for coat in (1.0, 1.5, 2.2):
        r, t = evaluate(F.albedo_under, albedo=a, conductor_n=zeros, conductor_k=zeros, surface_ior=coat,
                        interior_ior=1.0, ior=coat)
        np.testing.assert_allclose(r, a, atol=1e-6)
        np.testing.assert_array_equal(r, t)
    for surface, coat in ((1.8, 1.5), (1.5, 1.0), (2.5, 1.0)):
        got, _ = evaluate(F.albedo_under, albedo=a, conductor_n=zeros, conductor_k=zeros, surface_ior=surface,
                          interior_ior=1.0, ior=coat)
        eta = surface / coat
        f_avg = float(evaluate(F.fresnel_average, eta=eta))
        assert abs(got[0] - f_avg) < 1e-6 and abs(got[2] - 1.0) < 1e-6, (surface, coat, got)
        mu = (np.arange(400) + 0.5) / 400
        lambert = exact.coated_lambert_albedo(mu, eta, 0.4)[:, 0]
        expect = float(np.sum(2 * mu * lambert) / mu.size)
        assert abs(got[1] - expect) < 0.01, (surface, coat, got, expect)


def _fresnel_from_inside(mu, n):
    """Unpolarised Fresnel of a smooth interface met at cosine mu, n = IOR beyond it / IOR on the ray's side
    (n < 1: total internal reflection below sqrt(1 - n^2)), written out here independently of formulas."""
    g2 = n * n - (1.0 - mu * mu)
    g = np.sqrt(np.maximum(g2, 0.0))
    rs = ((mu - g) / (mu + g)) ** 2
    rp = ((n * n * mu - g) / (n * n * mu + g)) ** 2
    return np.where(g2 <= 0.0, 1.0, 0.5 * (rs + rp))


def test_06b_a_dielectric_seen_through_a_coat():
    """A dielectric base's albedos under a coat: its Fresnel relative to the coat averaged, cosine-weighted, inside
    the escape cone (returned light) and beyond it (trapped light), times its tint, within 0.008 of the integral
    (four Fresnel evaluations) for coats of IOR 1.3-3 over bases of IOR 1.05-3. Under a denser coat the base
    totally reflects most of the trapped light (glass under IOR 3: 87 %, where its albedo in air is 4 %); under
    a coat of its own IOR it is no interface; without a coat (IOR 1) it is its albedo in air."""
    tint = np.array([1.0, 0.5, 0.0])
    mu = (np.arange(200000) + 0.5) / 200000
    for glass in np.linspace(1.05, 3.0, 14):
        for coat in np.linspace(1.3, 3.0, 13):
            albedo = evaluate(F.dielectric_albedo, ior=glass, reflection_tint=tint)
            returned, trapped = evaluate(F.albedo_under, albedo=albedo, conductor_n=np.zeros(3),
                                         conductor_k=np.zeros(3), surface_ior=1.0, interior_ior=glass, ior=coat)
            mu_c = np.sqrt(1.0 - 1.0 / coat**2)
            f = _fresnel_from_inside(mu, glass / coat)
            inside, beyond = mu >= mu_c, mu < mu_c
            cone = np.sum((2 * mu * f)[inside]) / np.sum(2 * mu[inside])
            expect = np.sum((2 * mu * f)[beyond]) / np.sum(2 * mu[beyond])
            np.testing.assert_allclose(returned, tint * cone, atol=0.008, err_msg=f"{glass} under {coat}")
            np.testing.assert_allclose(trapped, tint * expect, atol=0.008, err_msg=f"{glass} under {coat}")
    _, trapped = evaluate(F.albedo_under, albedo=np.full(3, 0.04), conductor_n=np.zeros(3), conductor_k=np.zeros(3),
                          surface_ior=1.0, interior_ior=1.5, ior=3.0)
    assert np.all(trapped > 0.85), trapped
    for got in evaluate(F.albedo_under, albedo=np.full(3, 0.04), conductor_n=np.zeros(3), conductor_k=np.zeros(3),
                        surface_ior=1.0, interior_ior=1.5, ior=1.5):
        np.testing.assert_allclose(got, 0.0, atol=1e-12)
    for got in evaluate(F.albedo_under, albedo=np.full(3, 0.04), conductor_n=np.zeros(3), conductor_k=np.zeros(3),
                        surface_ior=1.0, interior_ior=1.5, ior=1.0):
        np.testing.assert_array_equal(got, np.full(3, 0.04))


def test_07_retro_reflection_reads_the_lobes_tail():
    """What the truth furnace's highlight probe reads at a view theta is the lobe 2 theta from its mirror
    direction. There the walk's first lobe is lighter than one GGX of alpha eta (the refracted lobe's tail is
    the inside GGX's, compressed by Snell's law), and the walk's whole is lighter than the shipped two lobes:
    the probe's OSL-over-truth ratios above 1 at oblique views are a heavy tail, not a high peak."""
    for eta in (1.5, 2.5):
        first, whole = trapped.retro(eta, 0.3, views=(0.0, 10.0, 40.0), paths=3000, seed=4).T
        assert abs(first[1] - 1.0) < 0.1 and abs(whole[1] - 1.0) < 0.1, (first, whole)  # near the peak: alike
        assert first[2] < 0.85 and whole[2] < 0.85, (first, whole)  # measured 0.72 / 0.59 (IOR 1.5), 0.59 / 0.60
