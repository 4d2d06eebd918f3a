"""The GGX microfacet lobe's own albedo, which Cycles' multi-GGX closures darken and saturate with their Fresnel.

Cycles' multiple-scattering GGX (a conductor's lobe, a coloured Glossy BSDF) keeps the energy a single
scattering loses, 1 - E(mu), but lets it bounce between the facets with the lobe's Fresnel or colour f once
more: its albedo is about f (E + (1 - E) F_ms), F_ms = f E_avg / (1 - f (1 - E_avg)) (Kulla & Conty 2017,
"Revisiting Physically Based Shading at Imageworks", appendix). Where a lobe is drawn wider than the surface
it stands for (a base seen through a coat, its trapped light), that darkening is counted at the wrong
roughness: ``formulas.multiscatter_fresnel`` takes it with E_avg(alpha) from the fit ``formulas.GGX_EAVG_FIT``
to the integral here, and ``tests/test_ggx_albedo.py`` checks the fit is current and the closures' albedo in
Cycles' white furnace.

    python -m lama_lab.ggx_albedo    (prints the table and a refit)
"""

import numpy as np

from lama_layers.core import presets
from lama_layers.core.physics import formulas as F

from . import exact
from .escape import _fresnel, _strata, least_squares, sample_visible_normal
from .stochastic import _lambda

ALPHAS = tuple(np.round(np.linspace(0.1, 1.0, 19), 3))


def _single_scatter(cos_o, alpha, n):
    """A GGX lobe's single scattering at a view cosine: visible normals sampled on n x n strata, each with the
    cosine wo . m at which it reflects and its weight G2 / G1 (Smith height-correlated; 0 below the horizon)."""
    u1, u2 = _strata(n)
    wo = np.broadcast_to(np.array([np.sqrt(max(1.0 - cos_o * cos_o, 0.0)), 0.0, cos_o]), (u1.size, 3))
    m = sample_visible_normal(wo, alpha, u1, u2)
    c = np.sum(wo * m, -1)
    wi = 2.0 * c[..., None] * m - wo
    up = wi[..., 2] > 0.0
    lo, li = _lambda(cos_o, alpha), _lambda(np.where(up, wi[..., 2], 1.0), alpha)
    return c, np.where(up, (1.0 + lo) / (1.0 + lo + li), 0.0)


def single_scatter_albedo(cos_o, alpha, n=160):
    """E(mu): the white GGX lobe's single-scattering albedo at a view cosine (the mean of _single_scatter's
    weights)."""
    return float(np.mean(_single_scatter(cos_o, alpha, n)[1]))


def average_albedo(alpha, n_mu=48, n=120):
    """E_avg = 2 int_0^1 E(mu) mu dmu (midpoint rule in mu)."""
    mu = (np.arange(n_mu) + 0.5) / n_mu
    return float(np.sum(2.0 * mu * np.array([single_scatter_albedo(m, alpha, n) for m in mu])) / n_mu)


def table(alphas=ALPHAS):
    return np.array([average_albedo(a) for a in alphas])


def fitted(theta, alphas):
    """E_avg as formulas.ggx_average_albedo models it, with constants theta."""
    a = np.asarray(alphas, float)
    c0, c1, c2 = theta
    return 1.0 - c0 * a * a / (1.0 + c1 * a + c2 * a * a)


def fit(values, alphas=ALPHAS, start=None, iterations=300):
    """Least squares (Levenberg-Marquardt) of the three constants to a table of E_avg."""
    def res(x):
        return fitted(x, alphas) - values

    return least_squares(res, start if start is not None else F.GGX_EAVG_FIT, iterations)


# -- the Fresnel a microfacet lobe applies over its facets (formulas.LOBE_FRESNEL_FIT, _DIELECTRIC) --------------

# Cycles' microfacet closures take the Fresnel at each visible facet, F(h . wi), so a lobe's albedo is about E(mu)
# times its Fresnel averaged over the lobe, not F(mu) at the view: at normal view a wide lobe's facets meet the light
# further from the normal, at grazing nearer to it. The layer divides the closure's Fresnel at the view out and puts
# in the one the base has under the coat (formulas.seen_fresnel_conductor, seen_fresnel_dielectric);
# formulas.drawn_fresnel and seen_fresnel_dielectric make the divisor the lobe's own. The lobe's average is F at
# one cosine, which a fit gives from the view and alpha alone: one for conductors (every channel and metal alike,
# fitted in the Fresnel), one for a dielectric's reflection (fitted relative to it: it is small near the normal).
LOBE_METALS = tuple((metal, eta) for metal in ("gold", "copper") for eta in (1.5, 2.2, 3.0))
LOBE_DIELECTRICS = (1.2, 1.36, 1.47, 1.5, 2.0)  # a closure's relative IOR (glass_eta: 1.5 glass under 1.1-3 coats)
LOBE_ALPHAS = (0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0)
LOBE_COS = (1.0, 0.9, 0.8, 0.6, 0.4, 0.25, 0.15, 0.08)
LOBE_KINDS = ("conductor", "dielectric")


def _fresnels(kind):
    """Per material of the kind, its Fresnel as a function of the cosine, with a channel axis last."""
    if kind == "conductor":
        return [lambda c, n=n, k=k: exact.fresnel_conductor(c, n, k)
                for n, k in (tuple(np.array(v) / eta for v in presets.conductor(metal)) for metal, eta in LOBE_METALS)]
    return [lambda c, eta=eta: _fresnel(np.asarray(c, float), eta)[..., None] for eta in LOBE_DIELECTRICS]


def lobe_fresnel(cos_o, alpha, fresnel, strata=120):
    """The white-weighted average of a Fresnel F(h . wi) (``fresnel``: cosine -> (..., channels)) over a GGX lobe's
    single scattering at a view cosine: sum F G2/G1 / sum G2/G1 over _single_scatter's visible normals, per
    channel."""
    c, g = _single_scatter(cos_o, alpha, strata)
    f = fresnel(np.clip(c, 1e-6, 1.0))
    return (g[:, None] * f).sum(0) / g.sum()


def lobe_fresnel_table(kind="conductor", alphas=LOBE_ALPHAS, cos_o=LOBE_COS):
    """lobe_fresnel per material of the kind, alpha and view: (materials, alphas, views, channels). Deterministic."""
    return np.array([[[lobe_fresnel(c, a, f) for c in cos_o] for a in alphas] for f in _fresnels(kind)])


def fitted_cos(theta, alphas=LOBE_ALPHAS, cos_o=LOBE_COS):
    """formulas.lobe_fresnel_cos with constants theta, on the grid: (alphas, views)."""
    s1, p1, t1, p2 = theta
    a = np.asarray(alphas, float)[:, None]
    mu = np.asarray(cos_o, float)[None, :]
    s, t = s1 * a ** p1, t1 * a ** p2
    return np.sqrt((mu * mu + s) / (1.0 + s)) * (1.0 - t)


def shipped_fit(kind):
    return F.LOBE_FRESNEL_FIT if kind == "conductor" else F.LOBE_FRESNEL_FIT_DIELECTRIC


def lobe_fresnel_errors(t, theta=None, kind="conductor"):
    """F at the fitted cosine minus the lobe's average (the shape of t): absolute for conductors, relative to the
    average (at least 0.02) for dielectrics."""
    c = fitted_cos(theta if theta is not None else shipped_fit(kind))
    d = np.array([f(c) for f in _fresnels(kind)]) - t
    return d if kind == "conductor" else d / np.maximum(t, 0.02)


def fit_lobe_cos(t, kind="conductor", start=None, iterations=200):
    """Least squares of the four constants to lobe_fresnel_table(kind), in lobe_fresnel_errors' terms (in the
    Fresnel: the cosine itself is ill-defined where a Fresnel is flat, near the normal)."""
    return least_squares(lambda x: lobe_fresnel_errors(t, x, kind).ravel(),
                         start if start is not None else shipped_fit(kind), iterations)


if __name__ == "__main__":
    t = table()
    th = fit(t)
    print("alpha  E_avg  shipped fit")
    shipped = fitted(F.GGX_EAVG_FIT, ALPHAS)
    for a, e, s in zip(ALPHAS, t, shipped, strict=True):
        print(f"{a:5.3f}  {e:.4f}  {s:.4f}")
    print("refit:", tuple(round(float(x), 4) for x in th), "max |error|", float(np.abs(fitted(th, ALPHAS) - t).max()))
    for kind in LOBE_KINDS:
        lf = lobe_fresnel_table(kind)
        at_view = np.abs(lobe_fresnel_errors(lf, (0.0, 1.0, 0.0, 1.0), kind))  # s = t = 0: F at the view itself
        for label, theta in (("shipped", shipped_fit(kind)), ("refit  ", fit_lobe_cos(lf, kind))):
            e = np.abs(lobe_fresnel_errors(lf, theta, kind))
            print(f"lobe Fresnel, {kind} {label}", tuple(round(float(x), 4) for x in theta), f"mean |error| "
                  f"{e.mean():.4f} max {e.max():.4f} (at the view: {at_view.mean():.4f} / {at_view.max():.4f})")
