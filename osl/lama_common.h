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

// Cosine of the view ray refracted into a top of relative IOR eta >= 1 (Snell);
// never below sqrt(1 - 1/eta^2), so 1/cos stays finite except at eta = 1.
float lama_refracted_cos(float cos_o, float eta)
{
    float c = clamp(cos_o, 1e-4, 1.0);
    return sqrt(max(1.0 - (1.0 - c * c) / (eta * eta), 1e-8));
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

// Light exchanged between a diffuse base and the coat above it, all bounces
// in the thin-layer limit (Weidlich & Wilkie's assumptions, pbrt-v4's
// LayeredBxDF without scattering in the medium): light scattered up by the
// base, cosine-distributed inside the coat, leaves with
//     e_out = int_{mu_c}^1 2 mu tau(mu) (1 - F_int(mu)) dmu
// and comes back down (internal reflection, TIR below mu_c) with
//     r_in = int_0^1 2 mu tau(mu)^2 dmu - int_{mu_c}^1 2 mu tau(mu)^2 (1 - F_int(mu)) dmu,
// tau(mu) = c^(x / mu), x = thickness / radius. Written so that without
// absorption e_out + r_in = 1 exactly (a lossless stack keeps its energy).
// 4-point Gauss-Legendre on each interval; on [mu_c, 1] in s with
// mu = mu_c + (1 - mu_c) s^2, which removes the sqrt(mu - mu_c) of the Fresnel
// transmission at the critical angle: e_out within 3e-4 of the exact integral
// (tests/test_core_reference.py).
void lama_diffuse_exchange(float eta, color c, float x, output color e_out, output color r_in)
{
    float gx[4] = { -0.8611363116, -0.3399810436, 0.3399810436, 0.8611363116 };
    float gw[4] = { 0.3478548451, 0.6521451549, 0.6521451549, 0.3478548451 };
    float mu_c = sqrt(max(1.0 - 1.0 / (eta * eta), 0.0));
    color all = color(0.0);
    e_out = color(0.0);
    color escaped2 = color(0.0);
    for (int i = 0; i < 4; ++i) {
        float m = 0.5 * (gx[i] + 1.0);  // on [0, 1]
        color t = lama_transmittance(c, x / m);
        all += 0.5 * gw[i] * 2.0 * m * t * t;
        float u = mu_c + (1.0 - mu_c) * m * m;  // on [mu_c, 1]
        float du = 0.5 * gw[i] * (1.0 - mu_c) * 2.0 * m;
        color tu = lama_transmittance(c, x / u);
        float T = 1.0 - lama_fresnel(u, 1.0 / eta);
        e_out += du * 2.0 * u * tu * T;
        escaped2 += du * 2.0 * u * tu * tu * T;
    }
    r_in = max(all - escaped2, color(0.0));
}

// Weight of the base under a coating, beyond the view-side Fresnel that
// Cycles' layer() already applies (LAYERING_PHYSICS.md sections 1, 2, 8):
//   smooth base:  the light ray mirrors the view ray, both cross the coat at
//                 the refracted angle:  tau^2 (1 - F) / (1 - E tau^2 F);
//   diffuse base: the view ray crosses once, light is exchanged over the whole
//                 hemisphere inside:    tau e_out / (1 - E r_in);
// 1/(1 - E ...) sums the inter-reflections between base (albedo E) and coat.
// base_roughness in [0, 1] blends the two (1 = diffuse).
color lama_coating_weight(float cos_o, float eta, color absorption_color, float absorption_radius,
                          float thickness, float base_roughness, color base_albedo)
{
    float e = max(eta, 1.0);
    float r_b = clamp(base_roughness, 0.0, 1.0);
    float x = max(thickness, 0.0) / max(absorption_radius, 1e-6);
    color E = clamp(base_albedo, 0.0, 1.0);
    color tau = lama_transmittance(absorption_color, x / lama_refracted_cos(cos_o, e));
    color w_smooth = color(0.0);
    if (r_b < 1.0) {
        float F = lama_fresnel(cos_o, e);
        w_smooth = tau * tau * (1.0 - F) / max(1.0 - E * tau * tau * F, 1e-6);
    }
    color w_diffuse = color(0.0);
    if (r_b > 0.0) {
        color e_out, r_in;
        lama_diffuse_exchange(e, absorption_color, x, e_out, r_in);
        w_diffuse = tau * e_out / max(1.0 - E * r_in, 1e-6);
    }
    return mix(w_smooth, w_diffuse, r_b);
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
