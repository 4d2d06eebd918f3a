"""numpy reference of the layering formulas the OSL implements (bpy-free).

Each function mirrors the OSL function of the same name in ``osl/lama_common.h``
line by line, vectorised over arrays; tests compare renders of calibrated
probe scenes with it. What Cycles computes internally is *not* modelled here:
the view-side albedo of the top, E_top(cos_o), that ``layer()`` uses comes
from Cycles' LUT (``bsdf_microfacet_estimate_albedo``, a generalized-Schlick
fit of the rough dielectric's reflectance, LAYERING_PHYSICS.md section 3).
Probes therefore measure E_top from a render of the top over a black base and
compare only the base weight, which is ours:

    render = E_top + (1 - E_top) * w * E_base   =>   w = (render - E_top) / ((1 - E_top) * E_base)
"""

import numpy as np


def lama_alpha(roughness):
    r = np.clip(roughness, 0.0, 1.0)
    return np.maximum(r * r, 1e-6)


def lama_ior_from_reflectivity(f0):
    s = np.sqrt(np.clip(f0, 0.0, 0.99))
    return (1.0 + s) / (1.0 - s)


def lama_artistic_ior(reflectivity, edge_color):
    r = np.clip(np.asarray(reflectivity, float), 0.0, 0.99)
    g = np.clip(np.asarray(edge_color, float), 0.0, 1.0)
    sr = np.sqrt(r)
    n = (1.0 + sr) / (1.0 - sr) * (1.0 - g) + (1.0 - r) / (1.0 + r) * g
    k2 = ((n + 1.0) ** 2 * r - (n - 1.0) ** 2) / (1.0 - r)
    return n, np.sqrt(np.maximum(k2, 0.0))


def lama_relative_ior(ior, outside_ior):
    eta = np.asarray(ior, float) / np.maximum(outside_ior, 1e-4)
    eta = np.where(eta < 1.0, 1.0 / eta, eta)
    return np.where(np.abs(eta - 1.0) < 1e-4, 1.0, eta)


def lama_fresnel(cos_i, eta):
    c = np.clip(cos_i, 0.0, 1.0)
    g2 = eta * eta - 1.0 + c * c
    g = np.sqrt(np.maximum(g2, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        a = (g - c) / (g + c)
        b = (c * (g + c) - 1.0) / (c * (g - c) + 1.0)
        f = 0.5 * a * a * (1.0 + b * b)
    f = np.where(g2 <= 0.0, 1.0, np.nan_to_num(f, nan=1.0))
    return np.where(np.abs(eta - 1.0) < 1e-4, 0.0, f)  # no interface: nothing reflects, even at grazing


def fresnel_avg_exact(eta, n=4096):
    """2 * integral of F(mu) mu dmu, by the midpoint rule: checks the fit above."""
    mu = (np.arange(n) + 0.5) / n
    return float(np.sum(2.0 * mu * lama_fresnel(mu, eta)) / n)


def lama_refracted_cos(cos_o, eta):
    c = np.clip(cos_o, 1e-4, 1.0)
    return np.sqrt(np.maximum(1.0 - (1.0 - c * c) / (eta * eta), 1e-8))


def lama_transmittance(c, length_over_radius):
    """c^(length / radius) per channel; no path means no absorption, whatever the colour."""
    length = np.asarray(length_over_radius, float)[..., None]
    c = np.clip(np.asarray(c, float), 0.0, 1.0)
    return np.where(length <= 0.0, 1.0, np.power(c, np.maximum(length, 0.0)))


_GX, _GW = np.polynomial.legendre.leggauss(4)


def lama_diffuse_exchange(eta, c, x):
    """(e_out, r_in) of a diffuse base under the coat, 4-point Gauss-Legendre as in the OSL."""
    c = np.asarray(c, float)
    mu_c = np.sqrt(max(1.0 - 1.0 / (eta * eta), 0.0))
    m = 0.5 * (_GX + 1.0)
    u = mu_c + (1.0 - mu_c) * m * m  # see the OSL: removes the sqrt at the critical angle
    du = (0.5 * _GW * (1.0 - mu_c) * 2.0 * m)[:, None]
    t = lama_transmittance(c, x / m)
    tu = lama_transmittance(c, x / u)
    T = (1.0 - lama_fresnel(u, 1.0 / eta))[:, None]
    all_ = np.sum(0.5 * _GW[:, None] * 2 * m[:, None] * t * t, axis=0)
    e_out = np.sum(du * 2 * u[:, None] * tu * T, axis=0)
    escaped2 = np.sum(du * 2 * u[:, None] * tu * tu * T, axis=0)
    return e_out, np.maximum(all_ - escaped2, 0.0)


def lama_coating_weight(cos_o, eta, absorption_color, absorption_radius, thickness, base_roughness, base_albedo):
    """Base weight under a coating (beyond layer()'s view-side Fresnel); shape (..., 3)."""
    cos_o = np.asarray(cos_o, float)
    e = max(eta, 1.0)
    r_b = float(np.clip(base_roughness, 0.0, 1.0))
    x = max(thickness, 0.0) / max(absorption_radius, 1e-6)
    E = np.clip(np.asarray(base_albedo, float), 0.0, 1.0)
    tau = lama_transmittance(absorption_color, x / lama_refracted_cos(cos_o, e))
    F = lama_fresnel(cos_o, e)[..., None]
    w_smooth = tau * tau * (1.0 - F) / np.maximum(1.0 - E * tau * tau * F, 1e-6)
    e_out, r_in = lama_diffuse_exchange(e, absorption_color, x)
    w_diffuse = tau * e_out / np.maximum(1.0 - E * r_in, 1e-6)
    return w_smooth * (1.0 - r_b) + w_diffuse * r_b


def layer_base_situation(mode, outside_ior, top_ior, top_roughness, top_mix, roughness_floor=0.0):
    """(outside_ior, roughness_floor) the base is evaluated with, per resolved mode (trees._build_layer)."""
    if mode == "FRESNEL_BLEND":
        return outside_ior, roughness_floor
    ior = outside_ior + (top_ior - outside_ior) * top_mix
    floor = max(roughness_floor, top_roughness * top_mix) if mode == "ROUGH_COATING" else roughness_floor
    return ior, floor


def base_weight(mode, cos_o, *, top_ior, top_mix=1.0, outside_ior=1.0, absorption_color=(1, 1, 1),
                absorption_radius=1.0, top_thickness=0.0, base_roughness=0.0, base_is_diffuse=False,
                base_albedo=(0, 0, 0), top_roughness=0.0):
    """The factor our shaders put on the base for a resolved mode; shape (..., 3)."""
    cos_o = np.asarray(cos_o, float)
    if mode == "FRESNEL_BLEND":
        return np.ones(cos_o.shape + (3,))
    _, floor = layer_base_situation(mode, outside_ior, top_ior, top_roughness, top_mix)
    r_b = max(base_roughness, floor, 1.0 if base_is_diffuse else 0.0)
    w = lama_coating_weight(cos_o, top_ior / max(outside_ior, 1e-4), absorption_color, absorption_radius,
                            top_thickness, r_b, base_albedo)
    m = np.clip(top_mix, 0.0, 1.0)
    return 1.0 - m + m * w


# -- a base seen through a coat (mirrors the end of lama_common.h) ---------------


def lama_seen_alpha(roughness, roughness_floor, view_eta):
    a = lama_alpha(roughness) * np.maximum(view_eta, 1.0)
    return np.clip(np.maximum(a, lama_alpha(roughness_floor)), 1e-6, 1.0)


def lama_fresnel_conductor(cos_i, n, k):
    c = np.clip(np.asarray(cos_i, float), 0.0, 1.0)[..., None]
    n, k = np.asarray(n, float), np.asarray(k, float)
    c2 = c * c
    t0 = n * n + k * k
    t1 = t0 * c2
    rs = (t0 - 2.0 * n * c + c2) / (t0 + 2.0 * n * c + c2)
    rp = (t1 - 2.0 * n * c + 1.0) / (t1 + 2.0 * n * c + 1.0)
    return 0.5 * (rs + rp)


def lama_seen_fresnel_conductor(cos_o, view_eta, n, k):
    """F(cos_t) / F(cos_o) for a conductor of relative (n, k) seen through eta; shape (..., 3)."""
    if view_eta <= 1.0 + 1e-4:
        return np.ones(np.shape(cos_o) + (3,))
    f = lama_fresnel_conductor(cos_o, n, k)
    ft = lama_fresnel_conductor(lama_refracted_cos(cos_o, view_eta), n, k)
    return np.clip(ft / np.maximum(f, 1e-4), 0.0, 1.0)


# -- exact ground truth for one case: a smooth absorbing coat over a Lambertian ------


def coated_lambert_albedo(cos_o, eta, rho, absorption_color=(1, 1, 1), thickness_over_radius=0.0, n=2048):
    """Exact directional albedo of a smooth dielectric coat (relative IOR eta) with
    per-channel absorption over a Lambertian base of albedo rho, all bounces.

    Light enters at the refracted angle, crosses the coat (tau(mu') = c^(d/R/mu')),
    is scattered cosine-distributed by the base, and each upgoing direction either
    leaves (1 - F) or is reflected back (F, total internal reflection beyond the
    critical angle) after crossing the coat again -- a geometric series:

        A = F(mu_o) + (1 - F(mu_o)) tau(mu_o') rho E_out / (1 - rho R_in),
        E_out = int 2 mu' tau(mu') (1 - F_int(mu')) dmu',  R_in = int 2 mu' tau(mu')^2 F_int(mu') dmu'

    (the thin-layer limit of Weidlich & Wilkie / pbrt's LayeredBxDF, integrated
    by the midpoint rule instead of a random walk). Shape (..., 3).
    """
    cos_o = np.asarray(cos_o, float)
    c = np.clip(np.asarray(absorption_color, float), 1e-12, 1.0)
    rho = np.asarray(rho, float) * np.ones(3)
    mu = (np.arange(n) + 0.5) / n  # cosines inside the coat
    tau = np.power(c, thickness_over_radius / mu[:, None])  # (n, 3)
    f_int = lama_fresnel(mu, 1.0 / eta)[:, None]  # from inside: relative IOR 1/eta, TIR -> 1
    e_out = np.sum(2 * mu[:, None] * tau * (1 - f_int), axis=0) / n
    r_in = np.sum(2 * mu[:, None] * tau * tau * f_int, axis=0) / n
    f = lama_fresnel(cos_o, eta)[..., None]
    mu_t = lama_refracted_cos(cos_o, eta)[..., None]
    tau_o = np.power(c, thickness_over_radius / mu_t)
    return f + (1 - f) * tau_o * rho * e_out / (1 - rho * r_in)
