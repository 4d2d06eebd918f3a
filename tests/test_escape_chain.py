"""Rough Coating through the whole chain (numpy) against the random walk, for metals under smooth coats
(lab/lama_lab/escape_chain.py): the level it holds today, and that the chain is the one the layer evaluates (a
smooth, clear coat of IOR 1 gives the bare metal's Fresnel times its own multi-GGX darkening)."""

import numpy as np
import pytest

from lama_lab import escape_chain as EC
from lama_lab import stochastic as S
from lama_layers.core.physics import formulas as F
from lama_layers.core.physics import reference as R
from lama_layers.core.physics.ops import evaluate

pytestmark = pytest.mark.unit


def test_01_the_chain_holds_its_level():
    """Measured on the reference table's metals under smooth coats (24 slabs x 6 views x RGB): mean |error|
    0.0028, 0.0023 at 0-75 degrees, max 0.039, within 0.006 at every view on average (before the trapped light's
    first bounce back and ESCAPE_FIT's region: 0.0033, 0.0028 and 0.040; when this test was written 0.0044, 0.0043
    and 0.039; the escape model before that 0.0110, 0.0096 and 0.090, 0.005-0.011 too bright at 30-75 degrees). The
    test allows 10 % more."""
    table = S.reference_table()
    e = EC.errors(table)
    assert e.shape == (24, 6, 3) and np.isfinite(e).all()
    mean, mean_0_75, worst = EC.summary(e)
    assert mean <= 1.1 * 0.0028 and mean_0_75 <= 1.1 * 0.0023 and worst <= 1.1 * 0.039, (mean, mean_0_75, worst)
    assert np.all(np.abs(e.mean(axis=(0, 2))) < 0.006), "no view is biased"


def test_03_shipped_escape_trap_is_the_fit():
    """formulas.ESCAPE_TRAP is the fit of the trapped light's escape to the full walk through the chain
    (escape_chain.METALS: gold and copper of roughness 0.1-0.7 under clear coats of IOR 1.5-3, views 0-80
    degrees, each view weighted by the share of a sphere's image it covers): refitting does not do noticeably
    better. Measured: mean |error| 0.0036, max 0.056 (0.0042 and 0.069 before the first bounce back, glossy_bounces'
    rebound, and ESCAPE_FIT's region; the rate fitted to escape.random_walk instead, (0.4708, 0.0283) with n = 2:
    0.0125, 0.089)."""
    walk = EC.metal_walk()
    shipped = EC.metal_errors(walk)
    refit = EC.metal_errors(walk, EC.fit_trap(walk, iterations=8))
    weights = EC.METAL_WEIGHTS[None, :, None]
    rms = [float(np.sqrt(np.mean(weights * e**2))) for e in (shipped, refit)]
    assert rms[0] <= 1.05 * rms[1] + 1e-4, f"rerun python -m lama_lab.escape_chain: shipped {rms[0]}, refit {rms[1]}"
    mean, _, worst = EC.summary(shipped)
    assert mean <= 0.004 and worst <= 0.062, (mean, worst)


def test_02_without_an_interface_the_chain_is_the_bare_metal():
    """A coat of IOR 1 (no interface, no absorption) over gold of roughness 0.3: the chain gives the metal's
    Fresnel times its own darkening M(f0, alpha), exactly (what the comparison set's IOR 1 case renders)."""
    n, k = (np.array(v) for v in EC.GOLD)
    slab = S.Slab((S.Coat(ior=1.0),), S.Conductor(tuple(n), tuple(k), 0.3))
    mu = np.array([1.0, 0.5, 0.1])
    got = EC.albedo(slab, mu)
    f0 = evaluate(F.conductor_albedo, n=n, k=k, tint=np.ones(3))
    own = evaluate(F.multiscatter_fresnel, fresnel=f0, alpha=evaluate(F.alpha, roughness=0.3))
    expect = evaluate(F.fresnel_conductor, cos_i=mu, n=n, k=k) * own
    np.testing.assert_allclose(got, expect, rtol=1e-9, atol=1e-12)


def test_04_the_split_is_the_layers_own():
    """split_parts splits the chain's base light as the layer hands it to the conductor: the two parts and the
    top's Fresnel add up to the chain's albedo, and the later part's share is reference.trapped_share's."""
    slab = S.Slab((S.Coat(ior=2.0),), S.Conductor(*EC.GOLD, 0.4))
    mu = np.array(EC.METAL_COS)
    first, later = EC.split_parts(slab, mu)
    top = evaluate(F.fresnel_dielectric, cos_i=mu, eta=np.full(mu.shape, 2.0))[:, None]
    np.testing.assert_allclose(first + later + top, EC.albedo(slab, mu), rtol=0, atol=1e-12)
    assert np.all(first > 0) and np.all(later > 0)
    E, Et = R.conductor_albedos_under(*(np.array(v) for v in EC.GOLD), 2.0)
    share = R.trapped_share("ROUGH_COATING", mu, top_ior=2.0, base_roughness=0.4, base_albedo=E, trapped_albedo=Et,
                            top_roughness=0.0)
    np.testing.assert_allclose(later / (first + later), share, rtol=1e-9)
    assert np.all(np.diff(share[:, 0]) > 0), "the more oblique the view, the more of the light the coat traps"


def test_05_the_split_walk_adds_up_and_leaves_like_the_table():
    """The walk split by base visits, gold 0.3 under a clear IOR-2 coat at 0 and 50 degrees: its two parts and the
    top's Fresnel are the unsplit walk's albedo (stochastic.albedo_grid), and what leaves after the first visit,
    over (1 - F) and the metal's albedo at the refracted angle, is escape.escape's integral T1 (measured within
    0.012 on METALS of roughness 0.2-0.3; at 0.4-0.5 the walk's is 0.01-0.025 lower, the metal's own multiple
    scattering leaving wider). Smoother bases are refused (the exit directions cannot resolve their lobe)."""
    from lama_lab import escape as X

    case = ("gold", 2.0, 0.3)
    cos_o = (1.0, 0.643)
    wf, wl, mf, ml = EC.split_walk(3000, (case,), cos_o)
    slab = EC.metal_slab(*case)
    mu = np.array(cos_o)
    top = evaluate(F.fresnel_dielectric, cos_i=mu, eta=np.full(2, 2.0))[:, None]
    whole = S.albedo_grid([slab], cos_o, paths=8000).mean[0]
    np.testing.assert_allclose(wf[0] + wl[0] + top, whole, rtol=0, atol=0.012)
    np.testing.assert_allclose(mf[0] + ml[0] + top, EC.albedo(slab, mu), rtol=0, atol=1e-12)
    n, k = (np.array(v) for v in EC.GOLD)
    mu_t = evaluate(F.refracted_cos, cos_o=mu, eta=np.full(2, 2.0))
    bare = evaluate(F.fresnel_conductor, cos_i=mu_t, n=n / 2.0, k=k / 2.0) * evaluate(
        F.multiscatter_fresnel, fresnel=evaluate(F.conductor_albedo, n=n / 2.0, k=k / 2.0, tint=np.ones(3)),
        alpha=evaluate(F.alpha, roughness=0.3))
    t1_walk = wf[0, :, 0] / ((1.0 - top[:, 0]) * bare[:, 0])
    t1_table = np.array([X.escape(np.sqrt(1.0 - c * c), 0.3, 2.0)[0] for c in cos_o])
    np.testing.assert_allclose(t1_walk, t1_table, rtol=0, atol=0.012)
    with pytest.raises(ValueError, match="roughness >= 0.2"):
        EC.split_walk(10, (("gold", 1.5, 0.1),), (1.0,))


def test_06_stored_rough_grid_is_todays():
    """The walk of ROUGH_CASES is deterministic (a seed per point): three stored cases, recomputed, are the stored
    ones."""
    stored = EC.rough_grid()
    assert stored.shape == (len(EC.ROUGH_CASES), len(EC.ROUGH_COS), 3)
    picks = [0, 201, len(EC.ROUGH_CASES) - 1]
    np.testing.assert_allclose(EC.rough_walk([EC.ROUGH_CASES[i] for i in picks]), stored[picks], rtol=1e-9,
                               atol=1e-12, err_msg="rerun python -m lama_lab.escape_chain rough-grid")


def test_07_the_rough_coats_terms_hold_their_level_and_are_the_fit():
    """Metals under rough coats through the chain (the top's reflection top_albedo), on the stored grid (432 slabs) and
    on the reference table's metals under 0.3- and 0.6-rough coats (48 slabs), which escape_chain.fit_rough fits
    ROUGH_TERMS to. Measured: grid mean |error| 0.0086, max 0.067; table 0.0099, max 0.070 (0.0092 / 0.066 and 0.0098
    / 0.076 before the trapped light's first bounce back, glossy_bounces' rebound, and ESCAPE_FIT's region, the terms
    refitted with them; 0.0103 / 0.067 and 0.0107 / 0.075 before the light sent beyond the cone first crossed the coat
    at its edge, where a rough coat lets some of it out: glossy_bounces' edge and first_escape). Each part earns its
    place: without the forward share (its exponent FORWARD_SPREAD made huge) 0.0112 / 0.095 and 0.0135 / 0.101; with the
    top's scattering taken inside the coat as outside (SCATTER_INSIDE = 0) 0.0103 / 0.100 and 0.0120 / 0.075 (when
    this test was written 0.0123 / 0.107 and 0.0142 / 0.097, 0.0107 / 0.092 and 0.0123 / 0.075; as shipped before
    it, FORWARD_SPREAD 2 and FORWARD_ETA 0.4, without the second facet's escape in rough_escape: 0.0108 / 0.092 and
    0.0130 / 0.070; with the narrowing, before that escape: 0.0102 / 0.066 and 0.0112 / 0.070). The shipped terms
    are the fit's optimum: 10 % either way on either does not lower the rms error. The forward share's exponent,
    with the terms refitted for it (before the second facet's escape): 0 / 1 / 2 give grid 0.0103 / 0.0102 / 0.0103,
    table 0.0113 / 0.0112 / 0.0116; on the albedo check 0 and 2 were the worse (docs/NOTES.md)."""
    from lama_lab import escape

    table = S.reference_table()
    walk = EC.rough_grid()

    def measure(terms=None, spread=None):
        with escape.patched(FORWARD_SPREAD=spread):
            grid, tab = EC.rough_errors(terms, walk, table)
        both = np.concatenate([grid.ravel(), tab.ravel()])
        return EC.summary(grid), EC.summary(tab), float(np.sqrt(np.mean(both**2)))

    (grid, _, grid_max), (tab, _, tab_max), rms = measure()
    assert grid <= 1.05 * 0.0086 and grid_max <= 0.075 and tab <= 1.05 * 0.0099 and tab_max <= 0.078, (grid, tab)
    inside, eta = EC.rough_terms()
    for terms, spread in ((None, 1e9), ((0.0, eta), None)):
        (g, _, _), (t, _, _), _ = measure(terms, spread)
        assert g > grid + 4e-4 and t > tab + 0.001, (terms, spread, g, grid, t, tab)
    for terms in ((0.9 * inside, eta), (1.1 * inside, eta), (inside, 0.9 * eta), (inside, 1.1 * eta)):
        assert rms <= measure(terms)[2] + 1e-6, f"rerun python -m lama_lab.escape_chain rough-fit: {terms}"
    smooth = EC.errors(table)
    assert EC.summary(smooth)[0] <= 0.0035, "a smooth coat lets in no forward light: its level is the one above"


def test_08_the_coats_absorption_sees_the_walks_path():
    """The mean path in the coat of the light that leaves (escape_chain.mean_path: -d ln A / d sigma at a faint
    absorption, over the thickness), walk against chain, smooth gold, views 0-75 degrees. Under a smooth coat it is
    the refracted path in and out, 2 / mu_t, in both (within 0.4 %: the diagnostic itself). Under 0.6-rough coats of
    IOR 1.5 and 2.2, where most of the light is trapped for a while, within 13 % (|ln| measured: at most 0.121, the
    IOR-2.2 coat at normal view, where the layer traps too much, and 0.044-0.070 at 50-75 degrees, short; 0.110 and
    0.072-0.086 before the trapped light's first bounce back, glossy_bounces' rebound; before the light beyond the
    escape cone was charged its first crossing at the cone's edge, glossy_bounces' edge, the chain's path was up to
    14 % short at 50-75 degrees and those coats' albedo 0.04-0.05 too bright in red)."""
    from lama_layers.core import presets

    cos_o = np.cos(np.radians([0.0, 30.0, 50.0, 65.0, 75.0]))
    gold = presets.conductor("gold")
    for eta, r_coat, tolerance in ((1.5, 0.0, 0.005), (1.5, 0.6, 0.13), (2.2, 0.6, 0.13)):
        slab = S.Slab(coats=(S.Coat(ior=eta, roughness=r_coat, thickness=0.5),), base=S.Conductor(*gold, 0.0))
        walk, chain = EC.mean_path(slab, cos_o)
        assert np.all(walk > 1.9) and np.all(np.isfinite(chain)), (eta, r_coat, walk, chain)
        assert np.all(np.abs(np.log(chain / walk)) <= tolerance), (eta, r_coat, walk, chain)
    with pytest.raises(ValueError, match="thickness"):
        EC.mean_path(S.Slab(coats=(S.Coat(ior=1.5),), base=S.Conductor(*gold, 0.0)), cos_o)
