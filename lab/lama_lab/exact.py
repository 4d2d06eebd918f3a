"""Exact results the formulas are judged against (bpy-free): integrals and closed forms that hold
without the shaders' approximations."""

import numpy as np

from lama_layers.core.physics import formulas as F
from lama_layers.core.physics.ops import evaluate


def fresnel(cos_i, eta):
    return evaluate(F.fresnel_dielectric, cos_i=cos_i, eta=eta)


def fresnel_avg(eta, n=4096):
    """2 * integral of F(mu) mu dmu (hemispherical average Fresnel reflectance), midpoint rule."""
    mu = (np.arange(n) + 0.5) / n
    return float(np.sum(2.0 * mu * fresnel(mu, np.full(n, eta))) / n)


def fresnel_conductor(cos_theta, n, k):
    """Exact unpolarised Fresnel reflectance of a conductor n + ik (pbrt-v4's FrComplex), per channel.

    r_s = (cos - t) / (cos + t), r_p = (eta^2 cos - t) / (eta^2 cos + t) with t = sqrt(eta^2 - sin^2),
    in complex arithmetic; returns (|r_s|^2 + |r_p|^2) / 2, shape (..., 3)."""
    c = np.asarray(cos_theta, float)[..., None]
    eta = np.asarray(n, float) + 1j * np.asarray(k, float)
    sin2 = 1.0 - c * c
    t = np.sqrt(eta * eta - sin2)
    r_s = (c - t) / (c + t)
    r_p = (eta * eta * c - t) / (eta * eta * c + t)
    return (np.abs(r_s) ** 2 + np.abs(r_p) ** 2) / 2.0


def _coated_lambert_exchange(eta, absorption_color, thickness_over_radius, n):
    """E_out and R_in of coated_lambert_albedo (per channel), by the midpoint rule over the cosines inside."""
    c = np.clip(np.asarray(absorption_color, float), 1e-12, 1.0)
    mu = (np.arange(n) + 0.5) / n  # cosines inside the coat
    tau = np.power(c, thickness_over_radius / mu[:, None])  # (n, 3)
    f_int = fresnel(mu, np.full(n, 1.0 / eta))[:, None]  # from inside: relative IOR 1/eta, TIR -> 1
    e_out = np.sum(2 * mu[:, None] * tau * (1 - f_int), axis=0) / n
    r_in = np.sum(2 * mu[:, None] * tau * tau * f_int, axis=0) / n
    return e_out, r_in


def _through_coat(cos_o, eta, absorption_color, thickness_over_radius):
    """(1 - F(mu_o)) tau(mu_o'): what crosses the coat once along a direction at cos_o outside, (..., 3)."""
    cos_o = np.asarray(cos_o, float)
    c = np.clip(np.asarray(absorption_color, float), 1e-12, 1.0)
    f = fresnel(cos_o, np.full(cos_o.shape, eta))[..., None]
    mu_t = evaluate(F.refracted_cos, cos_o=cos_o, eta=np.full(cos_o.shape, eta))[..., None]
    return (1 - f) * np.power(c, thickness_over_radius / mu_t)


def coated_lambert_albedo(cos_o, eta, rho, absorption_color=(1, 1, 1), thickness_over_radius=0.0, n=2048):
    """Exact directional albedo of a smooth dielectric coat (relative IOR eta) with per-channel absorption
    over a Lambertian of albedo rho, all bounces (the thin-layer limit of Weidlich & Wilkie / pbrt's
    LayeredBxDF, integrated by the midpoint rule instead of a random walk):

        A = F(mu_o) + (1 - F(mu_o)) tau(mu_o') rho E_out / (1 - rho R_in),
        E_out = int 2 mu' tau(mu') (1 - F_int(mu')) dmu',  R_in = int 2 mu' tau(mu')^2 F_int(mu') dmu',

    tau(mu') = c^(d / R / mu'). Shape (..., 3)."""
    cos_o = np.asarray(cos_o, float)
    rho = np.asarray(rho, float) * np.ones(3)
    e_out, r_in = _coated_lambert_exchange(eta, absorption_color, thickness_over_radius, n)
    f = fresnel(cos_o, np.full(cos_o.shape, eta))[..., None]
    return f + _through_coat(cos_o, eta, absorption_color, thickness_over_radius) * rho * e_out / (1 - rho * r_in)


def coated_lambert_brdf(cos_i, cos_o, eta, rho, absorption_color=(1, 1, 1), thickness_over_radius=0.0, n=2048):
    """The same layer's BRDF without the coat's own reflection (the base's light), reciprocal in the light and the
    view:

        f = T(mu_i) T(mu_o) rho / (pi eta^2 (1 - rho R_in)),   T(mu) = (1 - F(mu)) tau(mu'),

    whose integral over the light, cosine-weighted, is coated_lambert_albedo's second term (mu_i dmu_i = eta^2
    mu' dmu' turns the outside cosines into those inside). Shape (..., 3) for cos_i and cos_o broadcast."""
    rho = np.asarray(rho, float) * np.ones(3)
    _e_out, r_in = _coated_lambert_exchange(eta, absorption_color, thickness_over_radius, n)
    t_i = _through_coat(cos_i, eta, absorption_color, thickness_over_radius)
    t_o = _through_coat(cos_o, eta, absorption_color, thickness_over_radius)
    return t_i * t_o * rho / (np.pi * eta * eta * (1 - rho * r_in))
