"""The stochastic layered BSDF (lama_lab.stochastic) on cases with an exact answer, before it judges anything.

Tolerances: a Monte Carlo estimate with standard error SE (sample standard deviation / sqrt(paths),
reported by the estimator) is accepted within Z = 4 SE of an exact value (two independent estimates:
4 sqrt(SE1^2 + SE2^2)). Seeds are fixed, so each test is deterministic; Z = 4 means a correct walk would
fail one comparison in ~16 000 if the seeds were drawn again. A small additive term, where present, is the
exact side's own error (midpoint quadrature, 1e-4) and is named where it is used. Estimates with zero
variance (every path carries the same weight) are held to float rounding.
"""

import dataclasses

import numpy as np
import pytest

from lama_lab import exact
from lama_lab import stochastic as S

pytestmark = pytest.mark.unit

Z = 4.0
QUAD = 1e-4  # midpoint / Gauss quadrature error of the exact side (midpoint n = 4096; Gauss 48 x 48)
COS = np.cos(np.radians([0.0, 30.0, 60.0, 85.0]))
GOLD = S.Conductor((0.18299, 0.42108, 1.37340), (3.42420, 2.34590, 1.77040), 0.3)
MIRROR = S.Conductor((0.0, 0.0, 0.0), (1.0, 2.0, 4.0), 0.0)  # n = 0: |r_s| = |r_p| = 1 at every angle, F = 1


def _close(est, exact_value, extra=0.0):
    err = np.abs(est.mean - exact_value)
    assert np.all(err <= Z * est.stderr + extra + 1e-12), (err.max(), (err / np.maximum(est.stderr, 1e-15)).max())
    return err


# -- exact closed forms the walk must reproduce -----------------------------------------------------------


def _cos_in(s, n):
    return np.sqrt(np.clip(1.0 - (s / n) ** 2, 0.0, 1.0))


def _smooth_stack(coats, s):
    """R_above, T_down (from vacuum) and R_below, T_up (from inside the last coat, above its base) of a stack of
    smooth coats for rays of Snell invariant s (n sin(theta), (n,)), per channel (n, 3); the last coat's own
    absorption is left to the caller. Adding: an element (Ra, Td, Rb, Tu) over a layer of transmittance a over
    an element below compose as R_above = Ra + Td a Ra' a Tu / (1 - a^2 Ra' Rb) and so on."""
    n_up = 1.0
    el = None
    a = None
    for coat in coats:
        cu, cd = _cos_in(s, n_up), _cos_in(s, coat.ior)
        blocked = s >= n_up  # a ray from below cannot enter the medium above: total reflection
        if abs(coat.ior / n_up - 1.0) < 1e-4:
            r = np.zeros_like(s)
        else:
            r = np.where(blocked, 1.0, exact.fresnel(np.where(blocked, 1.0, cu), np.full(s.shape, coat.ior / n_up)))
        r = r[:, None] * np.ones(3)
        t = 1.0 - r
        if el is None:
            el = (r, t, r, t)
        else:
            ra, td, rb, tu = el
            den = 1.0 - a * a * r * rb
            el = (ra + td * a * r * a * tu / den, td * a * t / den, r + t * a * rb * a * t / den, t * a * tu / den)
        x = coat.thickness / coat.absorption_radius
        a = np.power(np.asarray(coat.absorption_color), x / np.maximum(cd, 1e-12)[:, None]) if x > 0 else 1.0
        n_up = coat.ior
    return el, a  # a: transmittance of the last coat, one crossing


def _exact_stack_over_lambert(coats, rho, cos_o, n=4096):
    """Exact all-bounce directional albedo of smooth coats over a Lambertian (the stack form of
    exact.coated_lambert_albedo): R_above + T_down a rho E_out / (1 - rho R_in)."""
    n_l = coats[-1].ior
    mu = (np.arange(n) + 0.5) / n  # cosines inside the last coat
    (_, _, rb, tu), a = _smooth_stack(coats, n_l * np.sqrt(1.0 - mu * mu))
    a = np.broadcast_to(a, (n, 3))
    e_out = np.sum(2 * mu[:, None] * a * tu, axis=0) / n
    r_in = np.sum(2 * mu[:, None] * a * a * rb, axis=0) / n
    so = np.sqrt(1.0 - np.asarray(cos_o) ** 2)
    (ra, td, _, _), ao = _smooth_stack(coats, so)
    return ra + td * ao * np.asarray(rho) * e_out / (1.0 - np.asarray(rho) * r_in)


def _exact_stack_over_mirror(coats, base, cos_o):
    """Exact albedo of smooth coats over a smooth conductor: R_above + T_down a^2 F_c T_up / (1 - a^2 F_c R_below)."""
    so = np.sqrt(1.0 - np.asarray(cos_o) ** 2)
    (ra, td, rb, tu), a = _smooth_stack(coats, so)
    n_l = coats[-1].ior
    fc = exact.fresnel_conductor(_cos_in(so, n_l), np.asarray(base.n) / n_l, np.asarray(base.k) / n_l)
    return ra + td * a * a * fc * tu / (1.0 - a * a * fc * rb)


def _lambda(z, alpha):
    return 0.5 * (np.sqrt(z * z + alpha * alpha * (1 - z * z)) / z - 1.0)


def _ggx(mz, alpha):
    c2 = mz * mz
    return np.where(mz > 0, 1.0 / (np.pi * alpha**2 * (c2 + (1 - c2) / alpha**2) ** 2), 0.0)


def _single_scatter_cos(wo, wi, alpha, fresnel):
    """Classic single-scattering microfacet BRDF times cos(theta_i): F D G2 / (4 cos(theta_o)), height-correlated
    Smith G2 = 1 / (1 + Lambda_o + Lambda_i) (what a walk over uniform heights gives at first order)."""
    h = wo + wi
    h = h / np.linalg.norm(h, axis=-1, keepdims=True)
    g2 = 1.0 / (1.0 + _lambda(wo[..., 2], alpha) + _lambda(wi[..., 2], alpha))
    return fresnel(np.sum(h * wo, axis=-1)) * (_ggx(h[..., 2], alpha) * g2 / (4.0 * wo[..., 2]))[..., None]


def _hemisphere(n=24):
    """Gauss-Legendre directions over the hemisphere (mu in [0, 1] x phi in [0, pi], mirrored: the slabs are
    isotropic and the view lies in the x-z plane): (K, 3) and weights summing to 2 pi."""
    x, w = np.polynomial.legendre.leggauss(n)
    mu, ph = np.meshgrid(0.5 * (x + 1), 0.5 * np.pi * (x + 1), indexing="ij")
    wt = np.outer(0.5 * w, 0.5 * np.pi * w).ravel() * 2.0
    s = np.sqrt(1 - mu * mu)
    return np.stack([s * np.cos(ph), s * np.sin(ph), mu], axis=-1).reshape(-1, 3), wt


# -- albedo: analytic cases -------------------------------------------------------------------------------


@pytest.mark.parametrize("eta, rho, color, x", [
    (1.5, (0.8, 0.6, 0.4), (1, 1, 1), 0.0),
    (1.5, (0.8, 0.6, 0.4), (0.8, 0.5, 0.2), 0.5),
    (2.5, (0.9, 0.9, 0.9), (0.9, 0.7, 0.4), 1.0),
    (1.0, (0.7, 0.7, 0.7), (0.8, 0.5, 0.2), 1.0),  # IOR 1: no interface, the absorption alone
])
def test_01_smooth_coat_over_lambert_is_the_exact_all_bounce_albedo(eta, rho, color, x):
    slab = S.Slab((S.Coat(eta, 0.0, color, 1.0, x),), S.Lambert(rho))
    est = S.albedo(slab, COS, paths=12000, seed=1)
    _close(est, exact.coated_lambert_albedo(COS, eta, rho, color, x, n=4096), QUAD)
    assert est.lost == 0.0


@pytest.mark.parametrize("eta", [1.33, 1.5, 2.2, 3.0])
def test_02_black_base_under_a_clear_smooth_coat_is_fresnel(eta):
    est = S.albedo(S.Slab((S.Coat(eta),), S.Black()), COS, paths=20000, seed=2)
    f = exact.fresnel(COS, np.full(COS.shape, eta))
    # the top's mirror reflection is scored by its expectation and nothing comes back: no variance
    assert np.allclose(est.mean, f[:, None] * np.ones(3), rtol=0, atol=1e-12)
    est = S.albedo(S.Slab((S.Coat(1.0), S.Coat(eta)), S.Black()), COS, paths=20000, seed=2)
    _close(est, f[:, None] * np.ones(3))  # below an IOR-1 top, sampled: SE = sqrt(F (1 - F) / paths)


def test_03_stacks_of_smooth_coats_are_the_exact_adding_result():
    """Several smooth coats (a lower IOR under a higher one: total internal reflection inside the stack)
    over a Lambertian, a smooth conductor (n, k divided by the IOR above it) and nothing."""
    coats = (S.Coat(2.0, 0.0, (0.9, 0.7, 0.5), 1.0, 0.3), S.Coat(1.3, 0.0, (0.8, 0.8, 0.6), 1.0, 0.5),
             S.Coat(1.7, 0.0))
    lam = S.albedo(S.Slab(coats, S.Lambert((0.9, 0.6, 0.3))), COS, paths=10000, seed=3)
    _close(lam, _exact_stack_over_lambert(coats, (0.9, 0.6, 0.3), COS), QUAD)
    gold = dataclasses.replace(GOLD, roughness=0.0)
    for cs in (coats, coats[:1]):
        mir = S.albedo(S.Slab(cs, gold), COS, paths=10000, seed=4)
        _close(mir, _exact_stack_over_mirror(cs, gold, COS))
    (ra, _, _, _), _ = _smooth_stack(coats, np.sqrt(1 - COS**2))
    _close(S.albedo(S.Slab(coats, S.Black()), COS, paths=10000, seed=5), ra)


def test_04_bare_smooth_conductor_is_the_exact_complex_fresnel():
    gold = dataclasses.replace(GOLD, roughness=0.0)
    est = S.albedo(S.Slab((), gold), COS, paths=256, seed=6)
    assert np.allclose(est.mean, exact.fresnel_conductor(COS, gold.n, gold.k), atol=1e-12)  # no randomness


def test_05_a_coat_of_ior_one_is_no_coat():
    # a rough conductor: a rough IOR-1 coat neither reflects nor roughens; two independent estimates
    bare = S.albedo(S.Slab((), GOLD), COS, paths=20000, seed=7)
    coated = S.albedo(S.Slab((S.Coat(1.0, 0.7),), GOLD), COS, paths=20000, seed=8)
    err = np.abs(bare.mean - coated.mean)
    assert np.all(err <= Z * np.hypot(bare.stderr, coated.stderr))
    # a Lambertian: every path leaves after one bounce with weight rho (zero variance)
    lam = S.albedo(S.Slab((S.Coat(1.0, 0.5), S.Coat(1.0 + 1e-6, 0.9)), S.Lambert((0.7, 0.5, 0.2))), COS, 2000, 9)
    assert np.allclose(lam.mean, (0.7, 0.5, 0.2), rtol=0, atol=1e-12)


@pytest.mark.parametrize("coats", [
    (S.Coat(1.5, 0.0),),
    (S.Coat(1.5, 0.3),),
    (S.Coat(3.0, 0.7),),
    (S.Coat(1.5, 1.0),),
    (S.Coat(2.0, 0.5), S.Coat(1.3, 0.6), S.Coat(1.6, 0.0)),
])
def test_06_white_furnace_lossless_stack_returns_everything(coats):
    """White Lambert, no absorption, any roughness: 1. Weight is conserved at every microfacet (analogue Fresnel
    choices) and the shares scored at the top add up to it; Russian roulette ends the trapped remainder under a
    smooth top, so 1 within Z SE (zero variance where it never triggers)."""
    est = S.albedo(S.Slab(coats, S.Lambert(1.0)), COS, paths=4000, seed=10)
    assert est.lost < 1e-4  # the event caps drop (almost) nothing
    _close(est, 1.0)


@pytest.mark.parametrize("roughness", [0.5, 1.0])
def test_07_rough_conductor_with_f_one_keeps_energy_only_with_multiple_scattering(roughness):
    slab = S.Slab((), dataclasses.replace(MIRROR, roughness=roughness))
    mu = np.array([1.0, 0.5, 0.1])
    ms = S.albedo(slab, mu, paths=20000, seed=11)
    assert np.allclose(ms.mean, 1.0, rtol=0, atol=1e-4) and ms.lost < 1e-4  # F = 1 at every facet: nothing lost
    ss = S.albedo(slab, mu, paths=20000, seed=11, multiple_scattering=False)
    # single scattering equals the classic microfacet BRDF's albedo (quadrature of F D G2 / (4 mu_o))
    wi, wt = _hemisphere(48)
    alpha = roughness**2
    e_ss = np.array([np.sum(wt[:, None] * _single_scatter_cos(S.in_plane(np.degrees(np.arccos(m))), wi, alpha,
                                                               lambda c: np.ones(c.shape + (3,))), axis=0)
                     for m in mu])
    _close(ss, e_ss, QUAD)
    loss = 1.0 - ss.mean[:, 0]
    assert np.all(loss > (0.05 if roughness == 0.5 else 0.2))  # measurably lost: 1 - E_ss (0.08-0.14 at r 0.5)
    assert np.all(loss > 20 * ss.stderr[:, 0])


# -- BRDF slices ------------------------------------------------------------------------------------------


def test_08_slice_of_a_smooth_coat_over_lambert_is_exact():
    """f cos(theta_i) = (1 - F_o)(1 - F_i) tau_o tau_i rho cos(theta_i) / (pi eta^2 (1 - rho R_in))."""
    eta, rho, c, x = 1.5, np.array([0.8, 0.6, 0.4]), np.array([0.8, 0.5, 0.2]), 0.5
    slab = S.Slab((S.Coat(eta, 0.0, c, 1.0, x),), S.Lambert(rho))
    th_o, th_i = 30.0, np.array([-80.0, -30.0, 0.0, 45.0, 85.0])
    est = S.brdf_slice(slab, th_o, th_i, paths=10000, seed=12)
    n = 4096
    m = (np.arange(n) + 0.5) / n
    tau = c[None] ** (x / m[:, None])
    r_in = np.sum(2 * m[:, None] * tau * tau * exact.fresnel(m, np.full(n, 1 / eta))[:, None], axis=0) / n

    def side(theta):
        mu = np.cos(np.radians(np.atleast_1d(theta)))
        mu_t = np.sqrt(1 - (1 - mu**2) / eta**2)
        return ((1 - exact.fresnel(mu, np.full(mu.shape, eta)))[:, None] * c[None] ** (x / mu_t[:, None]), mu)

    so, _ = side(th_o)
    si, mui = side(th_i)
    _close(est, so * si * rho * mui[:, None] / (np.pi * eta**2 * (1 - rho * r_in)), QUAD)


def test_09_single_scattering_slices_are_the_microfacet_brdf():
    """First-order walks with next-event estimation equal F D G2 / (4 cos(theta_o)): a conductor (complex
    Fresnel) and a rough dielectric's reflection over a black base."""
    wo, wi = S.in_plane(40.0), S.in_plane(np.array([-80.0, -40.0, -10.0, 0.0, 30.0, 70.0]))
    gold = dataclasses.replace(GOLD, roughness=0.5)
    est = S.brdf_cos(S.Slab((), gold), wo, wi, paths=6000, seed=13, multiple_scattering=False)
    _close(est, _single_scatter_cos(wo, wi, 0.25, lambda c: exact.fresnel_conductor(c, gold.n, gold.k)))
    est = S.brdf_cos(S.Slab((S.Coat(1.5, 0.6),), S.Black()), wo, wi, paths=6000, seed=14, multiple_scattering=False)
    _close(est, _single_scatter_cos(wo, wi, 0.36, lambda c: exact.fresnel(c, np.full(c.shape, 1.5))[..., None]
                                    * np.ones(3)))


@pytest.mark.parametrize("slab, delta", [
    (S.Slab((S.Coat(1.5, 0.5, (0.9, 0.6, 0.3), 1.0, 0.3),), dataclasses.replace(GOLD, roughness=0.5)), "none"),
    (S.Slab((S.Coat(2.0, 0.0, (0.9, 0.7, 0.5), 1.0, 0.3), S.Coat(1.3, 0.0), S.Coat(1.7, 0.0)), S.Lambert(0.7)),
     "stack"),
    (S.Slab((S.Coat(2.0, 0.0, (0.9, 0.7, 0.5), 1.0, 0.3), S.Coat(1.3, 0.5)), S.Lambert(0.7)), "top"),
])
def test_10_slice_integrates_to_the_albedo(slab, delta):
    """The hemisphere integral of the slice (12 x 12 Gauss-Legendre) plus the delta part it leaves out
    (a smooth top's mirror reflection; a smooth stack's, exactly) is the walk's albedo: next-event densities
    agree with what the walk samples, through smooth interfaces (Jacobian, inter-reflections) and at rough
    ones (reflection and transmission from either side, a lower IOR under a higher one)."""
    th = 40.0
    wi, wt = _hemisphere(12)
    est = S.brdf_cos(slab, S.in_plane(th), wi, paths=8000, seed=15, weights=wt)
    mu = np.cos(np.radians([th]))
    if delta == "none":
        d = 0.0
    elif delta == "top":
        d = exact.fresnel(mu, np.full(1, slab.coats[0].ior))[0]
    else:
        d = _smooth_stack(slab.coats, np.sqrt(1 - mu**2))[0][0][0]
    alb = S.albedo(slab, mu, paths=40000, seed=16)
    tol = Z * np.hypot(est.integral[1], alb.stderr[0]) + 1e-3  # + the quadrature (vs 48 x 48: < 5e-4 measured)
    assert np.all(np.abs(est.integral[0] + d - alb.mean[0]) <= tol)


@pytest.mark.parametrize("slab", [
    S.Slab((S.Coat(1.5, 0.5, (0.9, 0.6, 0.3), 1.0, 0.3),), dataclasses.replace(GOLD, roughness=0.4)),
    S.Slab((S.Coat(1.5, 0.0),), dataclasses.replace(GOLD, roughness=0.4)),
    S.Slab((S.Coat(2.0, 0.0), S.Coat(1.3, 0.5, (0.8, 0.8, 0.6), 1.0, 0.5)), S.Lambert(0.8)),
])
def test_11_reciprocity(slab):
    """f(o, i) = f(i, o): walks from either end, independent seeds."""
    t1, t2 = 20.0, 60.0
    a = S.brdf_slice(slab, t1, [-t2], paths=25000, seed=17)
    b = S.brdf_slice(slab, t2, [-t1], paths=25000, seed=18)
    c1, c2 = np.cos(np.radians(t1)), np.cos(np.radians(t2))
    fa, fb = a.mean / c2, b.mean / c1
    assert np.all(fa > 0)
    assert np.all(np.abs(fa - fb) <= Z * np.hypot(a.stderr / c2, b.stderr / c1))


# -- determinism and the grid ----------------------------------------------------------------------------


def test_12_deterministic_for_a_seed():
    slab = S.Slab((S.Coat(1.6, 0.4, (0.8, 0.5, 0.3), 1.0, 0.5),), GOLD)
    a, b = S.albedo(slab, COS, 3000, seed=19), S.albedo(slab, COS, 3000, seed=19)
    assert np.array_equal(a.mean, b.mean) and np.array_equal(a.stderr, b.stderr)
    assert not np.array_equal(a.mean, S.albedo(slab, COS, 3000, seed=20).mean)
    s1 = S.brdf_slice(slab, 30, [-30, 10], 500, seed=21)
    assert np.array_equal(s1.mean, S.brdf_slice(slab, 30, [-30, 10], 500, seed=21).mean)


def test_13_albedo_grid_entries_do_not_depend_on_the_grid():
    slabs = [S.Slab((S.Coat(1.5),), S.Lambert(0.5)), S.Slab((S.Coat(2.2, 0.3),), GOLD)]
    grid = S.albedo_grid(slabs, [1.0, 0.5], paths=2000, seed=3)
    assert grid.mean.shape == grid.stderr.shape == (2, 2, 3)
    alone = S.albedo_grid(slabs[1:], [0.5], paths=2000, seed=3)
    assert np.array_equal(alone.mean[0, 0], grid.mean[1, 1])
    one = S.albedo(slabs[1], [0.5], 2000, S.point_seed(slabs[1], 0.5, 2000, 3))
    assert np.array_equal(one.mean[0], grid.mean[1, 1])
    assert np.all(grid.stderr > 0) and np.all(grid.stderr < 0.02)  # a few thousand paths: SE below 0.02


# -- the precomputed reference table ---------------------------------------------------------------------


def test_14_reference_table_is_not_stale():
    """The table is what the code computes now: same grid, paths and seed; four points recomputed (one per
    kind of walk) agree to 0.1 SE (bit-identical on the machine that wrote it; 0.1 SE leaves room for
    last-digit differences of another numpy or CPU, while any change to the walk or the seeds moves an MC
    estimate by ~1 SE). Stale: ``PYTHONPATH=addon:lab python -m lama_lab.stochastic table``."""
    t = S.reference_table()
    labels, slabs, cos_o = S.reference_grid()
    assert t.labels == labels and t.slabs == slabs and np.array_equal(t.cos_o, cos_o)
    assert (t.paths, t.seed) == (S.TABLE_PATHS, S.TABLE_SEED)
    assert np.isfinite(t.mean).all() and (t.mean >= 0).all() and (t.mean <= 1 + Z * t.stderr).all()
    for label, j in [("diffuse|ior=1.5|r=0.0|tinted", 2), ("rough_gold|ior=2.2|r=0.3|clear", 4),
                     ("glass|ior=3.0|r=0.6|tinted", 5), ("rough_copper|ior=1.1|r=0.0|clear", 0)]:
        slab = slabs[labels.index(label)]
        e = S.albedo(slab, [cos_o[j]], t.paths, S.point_seed(slab, cos_o[j], t.paths, t.seed))
        m, se = t.row(label)
        assert np.all(np.abs(e.mean[0] - m[j]) <= 0.1 * se[j] + 1e-12), label


def test_15_reference_table_rows_with_an_exact_answer_agree_with_it():
    """Every smooth row over a Lambertian, a smooth conductor or a smooth dielectric (and the bare bases with a
    closed form) against the exact adding results."""
    t = S.reference_table()
    checked = 0
    for label, slab, mean, se in zip(t.labels, t.slabs, t.mean, t.stderr, strict=True):
        coats = slab.coats
        if any(c.roughness > 0 for c in coats) or (isinstance(slab.base, S.Conductor) and slab.base.roughness > 0):
            continue
        if isinstance(slab.base, S.Lambert):
            ex = _exact_stack_over_lambert(coats, slab.base.albedo, t.cos_o) if coats else np.broadcast_to(
                slab.base.albedo, mean.shape)
        elif isinstance(slab.base, S.Conductor):
            ex = (_exact_stack_over_mirror(coats, slab.base, t.cos_o) if coats
                  else exact.fresnel_conductor(t.cos_o, slab.base.n, slab.base.k))
        else:
            ex = _smooth_stack(coats, np.sqrt(1 - t.cos_o**2))[0][0]
        assert np.all(np.abs(mean - ex) <= Z * se + QUAD + 1e-12), label
        checked += 1
    assert checked == 3 * (1 + len(S.TABLE_COAT_IORS) * len(S.TABLE_ABSORPTION))
