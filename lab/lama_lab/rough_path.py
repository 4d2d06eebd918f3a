"""The path the light a rough top refracts takes through the coat: what its absorption sees.

A smooth top refracts a view at theta_o to theta_t = asin(sin theta_o / eta); the absorption along it is
c^(x / cos theta_t). A rough top refracts through its visible facets, which lean toward the view, so the light
runs further from the normal than theta_t, and the share the facets mask meets them again and is scattered about
(``formulas.rough_refracted_cos``): a 0.45-rough IOR 1.3 top seen at 85 degrees sends it along a path 1.4 times
the smooth one. Taking the smooth path left the random walk's absorbing 0.45-rough coats over metals up to 0.08
too bright toward grazing (docs/NOTES.md).

``table`` samples the light the interface refracts (visible normals on strata, each weighted by its Fresnel
transmission; of each ray the share G1 the microsurface does not mask runs straight, the rest takes the
hemisphere's mean path) and takes the cosine whose path gives its mean transmittance through an absorption of
optical depth ``DEPTH`` at normal incidence; ``fit`` fits ``formulas.ROUGH_PATH_FIT`` to it, in the transmittance;
``errors`` measures it; ``tests/test_rough_path.py`` checks the shipped fit is current. Against the walk itself
(a diffuse base under absorbing rough coats, the path its absorption implies) the sampling holds within about 15 %
up to 75 degrees; at 85 degrees under 0.6-0.8-rough coats of IOR 1.1-1.5 the walk's path is up to 30 % shorter,
which the shipped form's saturation follows more closely than a form fitted to the sampling within 0.009.

Over a base less dense than its coat (glass under IOR 2.2-3) the same refraction sends part of the light beyond the
base's critical angle, where it reflects whole: ``tir_table`` samples that share and ``fit_tir`` fits
``formulas.TIR_SHARE_ALPHA`` (``formulas.tir_share``) to it.

    PYTHONPATH=addon:lab python -m lama_lab.rough_path    (the fit's errors, and a refit)
"""

import numpy as np

from lama_layers.core.physics import formulas as F
from lama_layers.core.physics.ops import evaluate

from .escape import _fresnel, _strata, least_squares, patched, sample_visible_normal, smith_g1
from .stochastic import _refract

ETAS = (1.05, 1.1, 1.2, 1.3, 1.5, 1.8, 2.2, 2.5, 3.0)
ROUGHNESS = (0.1, 0.2, 0.3, 0.45, 0.6, 0.7, 0.85, 1.0)
VIEWS_DEG = (0.0, 20.0, 35.0, 50.0, 60.0, 70.0, 75.0, 80.0, 85.0)
DEPTH = 0.5  # the optical depth (-ln c) x at normal incidence the effective path is taken at, and fitted in


def refracted(cos_o, roughness, eta, strata=160):
    """The cosines (downward, > 0) of the light a rough interface (GGX alpha = roughness^2, relative IOR eta)
    refracts from a view at cos_o, their weights (the Fresnel transmission; 0 for a facet that sends it upward) and
    the share G1 of each refracted ray the microsurface does not mask (Smith)."""
    u1, u2 = _strata(strata)
    s = np.sqrt(max(1.0 - cos_o * cos_o, 0.0))
    wo = np.broadcast_to(np.array([s, 0.0, cos_o]), (u1.size, 3))
    m = sample_visible_normal(wo, roughness * roughness, u1, u2)
    c = np.sum(wo * m, -1)
    w = 1.0 - _fresnel(c, eta)
    wt = _refract(wo, m, np.full(u1.size, float(eta)))
    mu = -wt[..., 2]
    g = smith_g1(-wt, roughness * roughness)
    return np.maximum(mu, 1e-4), np.where(mu > 1e-4, w, 0.0), g


def path_cos(cos_o, roughness, eta, depth=DEPTH):
    """The cosine whose path c^(x / mu) gives the refracted light's mean transmittance at optical depth x = depth:
    of each refracted ray the share G1 the microsurface does not mask runs straight (its path x / mu), the rest
    meets the facets again and is scattered about (the cosine-weighted hemisphere's mean path, 2 x)."""
    mu, w, g = refracted(cos_o, roughness, eta)
    t = np.sum(w * (g * np.exp(-depth / mu) + (1.0 - g) * np.exp(-2.0 * depth))) / np.sum(w)
    return float(-depth / np.log(t))


# The share of a rough coat's refraction beyond a less dense base's critical angle (formulas.tir_share,
# TIR_SHARE_ALPHA): coats of IOR 1.3-3 over bases of IOR 1.33-1.7 (below the coat's), roughness 0.1-0.8.
TIR_ETAS = (1.3, 1.6, 2.0, 2.2, 2.5, 3.0)
TIR_BASES = (1.33, 1.5, 1.7)
TIR_ROUGHNESS = (0.1, 0.2, 0.3, 0.45, 0.6, 0.8)
TIR_VIEWS_DEG = (0.0, 30.0, 50.0, 65.0, 75.0, 85.0)


def tir_share(cos_o, roughness, eta, n_b, strata=100):
    """Of the light a rough coat (relative IOR eta) refracts from a view at cos_o, the share that meets a base of IOR
    n_b (relative to the medium above the coat, n_b < eta) beyond its critical angle: the rays the microsurface does
    not mask by their direction, the masked share as scattered about (a cosine-distributed share mu_c^2)."""
    mu, w, g = refracted(cos_o, roughness, eta, strata)
    mu_c = np.sqrt(max(1.0 - (n_b / eta) ** 2, 0.0))
    return float(np.sum(w * (g * (mu < mu_c) + (1.0 - g) * mu_c * mu_c)) / np.sum(w))


def tir_cases():
    """(eta, n_b, roughness, view degrees) of the TIR share's grid, bases less dense than their coat."""
    return [(e, n, r, d) for e in TIR_ETAS for n in TIR_BASES if n < e for r in TIR_ROUGHNESS for d in TIR_VIEWS_DEG]


def tir_table():
    """tir_share over tir_cases(): (cases,). Deterministic, about a second."""
    return np.array([tir_share(np.cos(np.radians(d)), r, e, n) for e, n, r, d in tir_cases()])


def tir_fitted(alpha_scale=None):
    """formulas.tir_share on tir_cases() with TIR_SHARE_ALPHA = alpha_scale (the shipped one by default); the coat's
    roughness reaches it as the coating modes' scatter floor (refraction_roughness)."""
    e, n, r, d = np.array(tir_cases(), float).T
    floor = evaluate(F.refraction_roughness, top_roughness=r, eta=e)
    with patched(TIR_SHARE_ALPHA=alpha_scale):
        return evaluate(F.tir_share, cos_o=np.cos(np.radians(d)), view_eta=e, ior_ratio=n / e, scatter_floor=floor)


def fit_tir(t, iterations=60):
    """Least squares of TIR_SHARE_ALPHA to tir_table()."""
    return least_squares(lambda x: tir_fitted(x) - t, [F.TIR_SHARE_ALPHA], iterations)


def table():
    """path_cos over ETAS x ROUGHNESS x VIEWS_DEG. Deterministic (strata), a few seconds."""
    cos_o = np.cos(np.radians(VIEWS_DEG))
    return np.array([[[path_cos(c, r, eta) for c in cos_o] for r in ROUGHNESS] for eta in ETAS])


def fitted(theta=None):
    """formulas.rough_refracted_cos on the grid with ROUGH_PATH_FIT = theta (the shipped one by default)."""
    e, r, d = np.meshgrid(ETAS, ROUGHNESS, VIEWS_DEG, indexing="ij")
    with patched(ROUGH_PATH_FIT=theta):
        return evaluate(F.rough_refracted_cos, cos_o=np.cos(np.radians(d)), eta=e, roughness=r)


def smooth():
    """The smooth refraction's cosine on the grid (formulas.refracted_cos): what the layer took before."""
    e, _r, d = np.meshgrid(ETAS, ROUGHNESS, VIEWS_DEG, indexing="ij")
    return evaluate(F.refracted_cos, cos_o=np.cos(np.radians(d)), eta=e)


def errors(t, mu):
    """The transmittance at DEPTH through cosines mu minus the table's (t): the quantity the absorption uses."""
    return np.exp(-DEPTH / mu) - np.exp(-DEPTH / t)


def fit(t, start=None, iterations=200):
    """Least squares (Levenberg-Marquardt) of ROUGH_PATH_FIT to the table, in the transmittance."""
    return least_squares(lambda x: errors(t, fitted(x)).ravel(), start if start is not None else F.ROUGH_PATH_FIT,
                         iterations)


if __name__ == "__main__":
    t = table()
    for label, mu in (("smooth refraction", smooth()), ("shipped ROUGH_PATH_FIT", fitted())):
        e = np.abs(errors(t, mu))
        print(f"{label}: transmittance error mean {e.mean():.4f} rms {np.sqrt(np.mean(e**2)):.4f} max {e.max():.4f}")
    th = fit(t)
    e = np.abs(errors(t, fitted(th)))
    print("refit", tuple(round(float(x), 4) for x in th), f"mean {e.mean():.4f} max {e.max():.4f}")
    s = tir_table()
    e = np.abs(tir_fitted() - s)
    print(f"TIR share, shipped TIR_SHARE_ALPHA {F.TIR_SHARE_ALPHA}: mean {e.mean():.4f} max {e.max():.4f}; refit "
          f"{float(fit_tir(s)[0]):.4f}")
