// Shared math of the Lama Layers shaders. Mirrored line by line by the numpy
// reference in addon/lama_layers/core/reference.py: change both together.
#ifndef LAMA_COMMON_H
#define LAMA_COMMON_H

// Lama/MaterialX roughness mapping: alpha = roughness^2, floored at 1e-6
// (libraries/bxdf/lama/lama_conductor.mtlx, roughness_anisotropic_squared_clamped).
float lama_alpha(float roughness)
{
    float r = clamp(roughness, 0.0, 1.0);
    return max(r * r, 1e-6);
}

// An unconnected group input arrives as (0,0,0): fall back to the shading normal.
normal lama_normal(normal n)
{
    return length(n) > 1e-6 ? normalize(n) : N;
}

// IOR of a dielectric whose normal-incidence reflectance is f0 (artistic mode).
float lama_ior_from_reflectivity(float f0)
{
    float s = sqrt(clamp(f0, 0.0, 0.99));
    return (1.0 + s) / (1.0 - s);
}

// Artistic conductor Fresnel (reflectivity, edge colour) -> complex IOR
// (Gulbrandsen 2014, "Artist Friendly Metallic Fresnel", JCGT 3(4)); what
// MaterialX's artistic_ior node computes.
void lama_artistic_ior(color reflectivity, color edge_color, output color n, output color k)
{
    color r = clamp(reflectivity, 0.0, 0.99);
    color g = clamp(edge_color, 0.0, 1.0);
    color sr = sqrt(r);
    color n_min = (1.0 - r) / (1.0 + r);
    color n_max = (1.0 + sr) / (1.0 - sr);
    n = mix(n_max, n_min, g);
    color k2 = ((n + 1.0) * (n + 1.0) * r - (n - 1.0) * (n - 1.0)) / (1.0 - r);
    k = sqrt(max(k2, color(0.0)));
}

// Relative IOR of a dielectric under a medium; guards the pitfalls of
// LAYERING_PHYSICS.md section 7: below 1 it is inverted (no spurious TIR ring,
// OpenPBR's specular_to_coat_ior_ratio_tir_fix), near 1 it snaps to 1.
float lama_relative_ior(float ior, float outside_ior)
{
    float eta = ior / max(outside_ior, 1e-4);
    if (eta < 1.0)
        eta = 1.0 / eta;
    return fabs(eta - 1.0) < 1e-4 ? 1.0 : eta;
}

// Unpolarised Fresnel reflectance of a smooth dielectric interface, eta = n_inside / n_outside.
float lama_fresnel(float cos_i, float eta)
{
    if (fabs(eta - 1.0) < 1e-4)
        return 0.0;  // no interface: nothing reflects, even at grazing
    float c = clamp(cos_i, 0.0, 1.0);
    float g2 = eta * eta - 1.0 + c * c;
    if (g2 <= 0.0)
        return 1.0;  // total internal reflection
    float g = sqrt(g2);
    float a = (g - c) / (g + c);
    float b = (c * (g + c) - 1.0) / (c * (g - c) + 1.0);
    return 0.5 * a * a * (1.0 + b * b);
}

// Hemispherical average of lama_fresnel for eta in [1, 3] (d'Eon's fit, as
// quoted by OpenPBR's coat darkening section).
float lama_fresnel_avg(float eta)
{
    float e = clamp(eta, 1.0, 3.0);
    if (e < 1.0 + 1e-4)
        return 0.0;  // the fit is 0.0017 at 1: no interface reflects nothing
    return max(log((10893.0 * e - 1438.2) / (-774.4 * e * e + 10212.0 * e + 1.0)), 0.0);
}

// Cosine of the view ray refracted into a top of relative IOR eta >= 1 (Snell);
// never below sqrt(1 - 1/eta^2), so 1/cos stays finite except at eta = 1.
float lama_refracted_cos(float cos_o, float eta)
{
    float c = clamp(cos_o, 1e-4, 1.0);
    return sqrt(max(1.0 - (1.0 - c * c) / (eta * eta), 1e-8));
}

// Mean of 1/cos inside the top for light arriving cosine-weighted from the
// whole hemisphere: integral of 2 mu / mu'(mu) dmu = 2 eta^2 (1 - sqrt(1 - 1/eta^2)).
// The light-side path length of a diffuse base (light direction is unknown in OSL).
float lama_mean_inv_cos(float eta)
{
    float e = max(eta, 1.0);
    return 2.0 * e * e * (1.0 - sqrt(max(1.0 - 1.0 / (e * e), 0.0)));
}

// Transmittance c^(length / radius): absorption_color is reached after
// absorption_radius of travel (Lama Dielectric). pow(0, 0) and 0 * inf are
// avoided: no path length means no absorption whatever the colour.
color lama_transmittance(color c, float length_over_radius)
{
    if (length_over_radius <= 0.0)
        return color(1.0);
    return pow(clamp(c, 0.0, 1.0), length_over_radius);
}

// Weight of the base under a coating, beyond the view-side Fresnel that
// Cycles' layer() already applies (LAYERING_PHYSICS.md sections 2, 8):
//   tau            absorption along both refracted rays; the view ray is exact,
//                  the light ray is the mirror of it for a smooth base and the
//                  cosine-weighted mean for a rough/diffuse one;
//   (1 - K)        light-side Fresnel transmission: smooth base -> T(cos_o)
//                  (mirror-symmetric rays); rough base -> the hemispherical
//                  transmission times the 1/eta^2 of the exit cone;
//   1/(1 - E K)    inter-reflections between base and coat (OpenPBR darkening).
// base_roughness in [0, 1] blends the smooth and rough estimates (1 = diffuse).
color lama_coating_weight(float cos_o, float eta, color absorption_color, float absorption_radius,
                          float thickness, float base_roughness, color base_albedo)
{
    float e = max(eta, 1.0);
    float r_b = clamp(base_roughness, 0.0, 1.0);
    float mu_t = lama_refracted_cos(cos_o, e);
    float inv_mu_i = mix(1.0 / mu_t, lama_mean_inv_cos(e), r_b);
    float path = max(thickness, 0.0) / max(absorption_radius, 1e-6) * (1.0 / mu_t + inv_mu_i);
    color tau = lama_transmittance(absorption_color, path);
    float K_s = lama_fresnel(cos_o, e);
    float K_r = 1.0 - (1.0 - lama_fresnel_avg(e)) / (e * e);
    float K = mix(K_s, K_r, r_b);
    color E = clamp(base_albedo, 0.0, 1.0) * tau;
    return tau * (1.0 - K) / max(1.0 - E * K, 1e-6);  // K = 1 (grazing): 0, not 0/0
}

// -- a base seen through a coat (Rough and Smooth Coating) ----------------------
// The top is treated as smooth for refraction (Lama); view_eta is its
// relative IOR (the product over nested coats), 1 when nothing is above.

// Lobe widening: near the normal Snell's law scales angles by eta, and a
// reflection inside, theta_o' = 2h - theta_i', leaves at theta_o = 2 eta h -
// theta_i: the facet slopes seen from outside are eta times steeper, so
// alpha_seen = eta * alpha (then clamped to the roughness floor and to 1).
float lama_seen_alpha(float roughness, float roughness_floor, float view_eta)
{
    float a = lama_alpha(roughness) * max(view_eta, 1.0);
    return clamp(max(a, lama_alpha(roughness_floor)), 1e-6, 1.0);
}

// Distortion by a bumpy coat: to first order, a tilt d of the interface tilts
// the refracted rays by (1 - 1/eta) d, as if the base's normal were tilted so.
normal lama_seen_normal(normal Nb, float view_eta, normal above_normal)
{
    if (view_eta <= 1.0 + 1e-4 || length(above_normal) < 1e-6)
        return Nb;
    return normalize(Nb + (1.0 - 1.0 / view_eta) * (normalize(above_normal) - N));
}

// Fresnel of a conductor (n, k relative to the medium above), unpolarised.
color lama_fresnel_conductor(float cos_i, color n, color k)
{
    float c = clamp(cos_i, 0.0, 1.0);
    float c2 = c * c;
    color t0 = n * n + k * k;
    color t1 = t0 * c2;
    color rs = (t0 - 2.0 * n * c + c2) / (t0 + 2.0 * n * c + c2);
    color rp = (t1 - 2.0 * n * c + 1.0) / (t1 + 2.0 * n * c + 1.0);
    return 0.5 * (rs + rp);
}

// The closure evaluates its Fresnel at the outside angle; under a coat the
// light meets the base at the refracted one: scale by F(cos_t) / F(cos_o).
color lama_seen_fresnel_conductor(normal Nb, float view_eta, color n, color k)
{
    if (view_eta <= 1.0 + 1e-4)
        return color(1.0);
    float c = fabs(dot(Nb, I));
    color f = lama_fresnel_conductor(c, n, k);
    return clamp(lama_fresnel_conductor(lama_refracted_cos(c, view_eta), n, k) / max(f, color(1e-4)), 0.0, 1.0);
}

float lama_seen_fresnel_dielectric(normal Nb, float view_eta, float eta)
{
    if (view_eta <= 1.0 + 1e-4 || eta == 1.0)
        return 1.0;
    float c = fabs(dot(Nb, I));
    return clamp(lama_fresnel(lama_refracted_cos(c, view_eta), eta) / max(lama_fresnel(c, eta), 1e-4), 0.0, 1.0);
}

#endif  // LAMA_COMMON_H
