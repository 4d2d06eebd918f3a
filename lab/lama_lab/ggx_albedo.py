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

from lama_layers.core.physics import formulas as F

from .escape import _strata, least_squares, sample_visible_normal
from .stochastic import _lambda

ALPHAS = tuple(np.round(np.linspace(0.1, 1.0, 19), 3))


def single_scatter_albedo(cos_o, alpha, n=160):
    """E(mu): the white GGX lobe's single-scattering albedo at a view cosine (Smith height-correlated
    shadowing; visible normals sampled on n x n strata, weight G2 / G1)."""
    u1, u2 = _strata(n)
    wo = np.broadcast_to(np.array([np.sqrt(max(1.0 - cos_o * cos_o, 0.0)), 0.0, cos_o]), (u1.size, 3))
    m = sample_visible_normal(wo, alpha, u1, u2)
    wi = 2.0 * np.sum(wo * m, -1, keepdims=True) * m - wo
    up = wi[..., 2] > 0.0
    lo, li = _lambda(cos_o, alpha), _lambda(np.where(up, wi[..., 2], 1.0), alpha)
    return float(np.mean(np.where(up, (1.0 + lo) / (1.0 + lo + li), 0.0)))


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


if __name__ == "__main__":
    t = table()
    th = fit(t)
    print("alpha  E_avg  shipped fit")
    shipped = fitted(F.GGX_EAVG_FIT, ALPHAS)
    for a, e, s in zip(ALPHAS, t, shipped, strict=True):
        print(f"{a:5.3f}  {e:.4f}  {s:.4f}")
    print("refit:", tuple(round(float(x), 4) for x in th), "max |error|", float(np.abs(fitted(th, ALPHAS) - t).max()))
