"""Every formula of Lama Layers, defined once (see ``ops`` for how they run).

Sources: Weidlich & Wilkie 2007 (thin-layer model), OpenPBR's coat, RenderMan
Lama / MaterialX ``libraries/bxdf/lama``, pbrt-v4's LayeredBxDF; the guards
follow ``docs/physics.md`` ("Numerical pitfalls"). ``o`` is the ops object;
FLOAT, COLOR and VECTOR annotate each input and output. A formula's
docstring becomes the comment over its OSL function in ``osl/lama_physics.h``.
"""

from .ops import COLOR, FLOAT, VECTOR, formula

# The interface is absent below this |eta - 1|: Fresnel is 0, nothing refracts
# (Cycles' microfacet code is singular at IOR 1, pbrt treats eta == 1 as a pass-through).
ETA_EPS = 1e-4


def _connected(o, v):
    """1 where a Normal input is connected: an unconnected one reads (0,0,0) (a constant, which folds)."""
    return o.gt(o.length(v), 1e-6)


@formula
def lerp(o, a: FLOAT, b: FLOAT, t: FLOAT) -> FLOAT:
    """(1 - t) a + t b."""
    return o.mix(a, b, t)


# -- parameters as the nodes take them ----------------------------------------------------------


@formula
def alpha(o, roughness: FLOAT) -> FLOAT:
    """Lama/MaterialX roughness mapping: alpha = roughness^2, floored at 1e-6
    (lama_conductor.mtlx, roughness_anisotropic_squared_clamped)."""
    r = o.let("r", o.clamp(roughness, 0.0, 1.0))
    return o.max(r * r, 1e-6)


def _bare_alpha(o, roughness):
    """roughness^2 without alpha()'s floor: exactly 0 for a smooth surface, where a formula takes its smooth
    limit (selected on it, or because its terms in alpha vanish)."""
    r = o.let("r", o.clamp(roughness, 0.0, 1.0))
    return r * r


@formula
def ior_from_reflectivity(o, f0: FLOAT) -> FLOAT:
    """IOR of a dielectric whose normal-incidence reflectance is f0 (the Artistic Fresnel mode)."""
    f = o.let("f", o.clamp(f0, 0.0, 0.99))
    s = o.let("s", o.sqrt(f))
    return (1.0 + s) * (1.0 + s) / (1.0 - f)  # = (1 + s) / (1 - s), without the cancellation in 1 - s


@formula(outputs=("n", "k"))
def artistic_ior(o, reflectivity: COLOR, edge_color: COLOR) -> (COLOR, COLOR):
    """Artistic conductor Fresnel (reflectivity, edge colour) -> complex IOR n + ik
    (Gulbrandsen 2014, "Artist Friendly Metallic Fresnel", JCGT 3(4); MaterialX's artistic_ior)."""
    r = o.let("r", o.clamp(reflectivity, 0.0, 0.99))
    g = o.let("g", o.clamp(edge_color, 0.0, 1.0))
    sr = o.let("sr", o.sqrt(r))
    n_min = o.let("n_min", (1.0 - r) / (1.0 + r))
    n_max = o.let("n_max", (1.0 + sr) * (1.0 + sr) / (1.0 - r))  # = (1 + sr) / (1 - sr), better conditioned
    n = o.let("n", o.mix(n_max, n_min, g))
    # k^2 = ((n+1)^2 r - (n-1)^2) / (1 - r), rewritten as a sum of positive terms: both terms of the
    # difference grow like 1/(1-r)^2 as r -> 1 and cancel at the ends of the edge-colour range. With
    # D = n_max - n_min and n = n_min + (1 - g) D:  (n+1) sr - (n-1) = (1 - sr) g D  and
    # (n+1) sr + (n-1) = (1 - g) D (1 + sr) + 2 sr (1 - r) / ((1 + r)(1 + sr)).
    d = o.let("d", n_max - n_min)
    k2 = o.let("k2", g * d * ((1.0 - g) * d + 2.0 * sr * (1.0 - r) / ((1.0 + r) * (1.0 + sr) * (1.0 + sr))))
    return n, o.sqrt(o.max(k2, 0.0))


@formula(outputs=("n", "k"))
def conductor_ior(o, fresnel_mode: FLOAT, ior: COLOR, extinction: COLOR, reflectivity: COLOR,
                  edge_color: COLOR) -> (COLOR, COLOR):
    """Complex IOR of a Lama Conductor whichever Fresnel Mode (0 Scientific: n, k; 1 Artistic)."""
    an, ak = artistic_ior(o, reflectivity, edge_color)
    artistic = o.gt(fresnel_mode, 0.5)
    return o.select(artistic, an, o.max(ior, 0.0)), o.select(artistic, ak, o.max(extinction, 0.0))


@formula
def dielectric_ior(o, fresnel_mode: FLOAT, ior: FLOAT, reflectivity: FLOAT) -> FLOAT:
    """IOR of a Lama Dielectric whichever Fresnel Mode (0 Scientific: IOR; 1 Artistic: reflectivity)."""
    return o.select(o.gt(fresnel_mode, 0.5), ior_from_reflectivity(o, reflectivity), o.clamp(ior, 1.0, 3.0))


# -- interfaces ---------------------------------------------------------------------------------


@formula
def relative_ior(o, ior: FLOAT, outside_ior: FLOAT) -> FLOAT:
    """Relative IOR of a dielectric under a medium: below 1 it is inverted (no spurious
    TIR ring: OpenPBR's specular_to_coat_ior_ratio_tir_fix), near 1 it snaps to exactly 1."""
    eta = o.let("eta", ior / o.max(outside_ior, 1e-4))
    eta = o.let("eta_up", o.select(o.lt(eta, 1.0), 1.0 / eta, eta))
    return o.select(o.lt(o.abs(eta - 1.0), ETA_EPS), 1.0, eta)


@formula
def fresnel_dielectric(o, cos_i: FLOAT, eta: FLOAT) -> FLOAT:
    """Unpolarised Fresnel reflectance of a smooth dielectric interface, eta = n_inside / n_outside:
    (R_s + R_p) / 2, R_s = ((c - g) / (c + g))^2, R_p = ((eta^2 c - g) / (eta^2 c + g))^2, g = sqrt(eta^2 - 1 + c^2)
    (Walter et al. 2007, eq. 22, in its two polarisations); 1 under total internal reflection, 0 when there is no
    interface. Total internal reflection needs eta < 1: from outside (eta >= 1, a constant in a material) its test
    folds away."""
    c = o.let("c", o.clamp(cos_i, 0.0, 1.0))
    e2 = o.let("e2", eta * eta)
    g2 = o.let("g2", e2 - 1.0 + c * c)
    g = o.let("g", o.sqrt(o.max(g2, 0.0)))
    rs = o.let("rs", (c - g) / o.max(c + g, 1e-12))
    rp = o.let("rp", (e2 * c - g) / o.max(e2 * c + g, 1e-12))
    f = o.select(o.lt(eta, 1.0) * o.lt(g2, 0.0), 1.0, 0.5 * (rs * rs + rp * rp))
    return o.select(o.lt(o.abs(eta - 1.0), ETA_EPS), 0.0, f)


@formula
def refracted_cos(o, cos_o: FLOAT, eta: FLOAT) -> FLOAT:
    """Cosine of a ray refracted into a medium of relative IOR eta >= 1 (Snell): never below
    sqrt(1 - 1/eta^2), so a path length 1/cos stays finite except at eta = 1 (kept >= 1e-4)."""
    c = o.let("c", o.clamp(cos_o, 1e-4, 1.0))
    inv2 = o.let("inv2", 1.0 / o.max(eta * eta, 1.0))
    return o.sqrt(o.max(o.fma(c * c, inv2, 1.0 - inv2), 1e-8))


# The path the light a rough top refracts takes through the coat (rough_refracted_cos): its cosine's inverse
# 1 / mu_t + c1 alpha sin^2 theta_o / (cos theta_o + c2 alpha) (ROUGH_PATH_FIT = (c1, c2)), the fit
# (lab/lama_lab/rough_path.py) to a sampling of the light the interface refracts, in its transmittance through an
# optical depth of 0.5 (IOR 1.05-3, roughness 0.1-1, views 0-85 degrees): within 0.016 on average, 0.18 at most,
# where the smooth refraction's path is 0.053 / 0.25 off.
ROUGH_PATH_FIT = (0.5694, 0.4201)


@formula
def rough_refracted_cos(o, cos_o: FLOAT, eta: FLOAT, roughness: FLOAT) -> FLOAT:
    """The cosine of the path the light a rough top of relative IOR eta >= 1 refracts from a view at cos_o takes
    through the coat, for its absorption. The visible facets lean toward the view, so the light they refract runs
    further from the normal than the smooth refraction mu_t (refracted_cos), the more the rougher and the more
    grazing the view, and the share they mask meets them again and is scattered about: the path grows by
    c1 alpha sin^2 theta_o / (cos theta_o + c2 alpha) (ROUGH_PATH_FIT), which saturates toward grazing. A 0.45-rough
    IOR 1.3 top seen at 85 degrees: a path 1.4 times the smooth one. Exactly refracted_cos when smooth; cos_o
    where the top is no interface (eta = 1). (A form that follows the facets' mean tilt, the refraction through it
    and the share they mask fits the sampling within 0.009 but costs 40 nodes where this takes 9, and the walk
    through the layer is no closer to it: docs/NOTES.md.)"""
    c1, c2 = ROUGH_PATH_FIT
    c = o.let("c", o.clamp(cos_o, 1e-4, 1.0))
    a = o.let("a", _bare_alpha(o, roughness))
    extra = (c1 * a) * (1.0 - c * c) / o.fma(c2, a, c)
    rough = 1.0 / (1.0 / refracted_cos(o, c, eta) + extra)
    return o.select(o.gt(eta, 1.0 + ETA_EPS), rough, c)  # no interface: the ray runs straight


@formula
def transmittance(o, absorption_color: COLOR, length_over_radius: FLOAT) -> COLOR:
    """absorption_color^(length / radius): the colour is reached after absorption_radius of travel
    (Lama Dielectric). No path means no absorption whatever the colour (avoids pow(0, 0), 0 * inf)."""
    x = o.max(length_over_radius, 0.0)
    return o.select(o.gt(length_over_radius, 0.0), o.pow(o.clamp(absorption_color, 0.0, 1.0), x), o.color(1.0))


# 4-point Gauss-Legendre nodes and weights on [-1, 1].
_GL_X = (-0.8611363115940526, -0.3399810435848563, 0.3399810435848563, 0.8611363115940526)
_GL_W = (0.3478548451374538, 0.6521451548625461, 0.6521451548625461, 0.3478548451374538)
_GL2_X = (-0.2886751345948129, 0.2886751345948129)  # 2-point Gauss-Legendre nodes on [-1/2, 1/2] (weights 1/2)


@formula
def critical_cos(o, eta: FLOAT) -> FLOAT:
    """Cosine of the critical angle inside a coat of relative IOR eta >= 1, mu_c = sqrt(1 - 1 / eta^2): the
    escape cone's edge (0 at eta = 1, where the cone is the hemisphere). (eta - 1)(eta + 1) for eta^2 - 1:
    no cancellation near eta = 1."""
    e = o.max(eta, 1.0)
    return o.sqrt((e - 1.0) * (e + 1.0)) / e


@formula(outputs=("e_out", "r_in", "escaped2"))
def diffuse_exchange(o, eta: FLOAT, absorption_color: COLOR, x: FLOAT) -> (COLOR, COLOR, COLOR):
    """Light exchanged between a diffuse base and the coat above it, all bounces, thin-layer limit
    (Weidlich & Wilkie's assumptions; pbrt-v4's LayeredBxDF without scattering in the medium).
    Light scattered up by the base, cosine-distributed inside the coat, leaves with
        e_out = int_{mu_c}^1 2 mu tau(mu) (1 - F_int(mu)) dmu
    and comes back down (internal reflection; total below mu_c) with
        r_in = int_0^1 2 mu tau(mu)^2 dmu - int_{mu_c}^1 2 mu tau(mu)^2 (1 - F_int(mu)) dmu,
    tau(mu) = c^(x / mu), x = thickness / radius; so without absorption e_out + r_in = 1 exactly.
    4-point Gauss-Legendre on each interval; on [mu_c, 1] in s with mu = mu_c + (1 - mu_c) s^2,
    which removes the sqrt(mu - mu_c) of the Fresnel transmission at the critical angle. escaped2: the second
    integral, what of the escaping light would have come back down (r_in = all - escaped2), for a coat that lets
    out a different share (rough_let_out)."""
    mu_c = o.let("mu_c", critical_cos(o, eta))
    all_ = e_out = escaped2 = 0.0
    for i in range(4):
        m = 0.5 * (_GL_X[i] + 1.0)  # on [0, 1]
        t = o.let(f"t{i}", transmittance(o, absorption_color, x / m))
        all_ = o.let("all_paths", all_ + (0.5 * _GL_W[i] * 2.0 * m) * t * t)
        u = o.let(f"u{i}", o.fma(1.0 - mu_c, m * m, mu_c))  # on [mu_c, 1]
        du = (1.0 - mu_c) * (0.5 * _GL_W[i] * 2.0 * m)
        tu = o.let(f"tu{i}", transmittance(o, absorption_color, x / u))
        escape = o.let(f"escape{i}", du * 2.0 * u * (1.0 - fresnel_dielectric(o, u, 1.0 / o.max(eta, 1.0))))
        e_out = o.let("e_out", e_out + escape * tu)
        escaped2 = o.let("escaped2", escaped2 + escape * tu * tu)
    return e_out, o.max(all_ - escaped2, 0.0), escaped2


# Escape of a glossy lobe through the coat: lab/lama_lab/escape.py fits ESCAPE_FIT (alpha's scale s, the masking
# constants c and u, the near-mirror exponent m) to a numerical integration of GGX reflection under a smooth
# interface (tests/test_escape.py checks it is current); lab/lama_lab/escape_chain.py fits ESCAPE_TRAP (kappa_max,
# c_k, n: the trapped light's escape rate) to the random walk through the layer (tests/test_escape_chain.py).
ESCAPE_FIT = (1.0483, 3.9743, 1.5194, 1.634)
ESCAPE_TRAP = (0.9185, 0.5269, 0.6823)


@formula
def fresnel_average(o, eta: FLOAT) -> FLOAT:
    """Cosine-weighted hemispherical average of the dielectric Fresnel reflectance, eta >= 1
    (Kulla & Conty 2017's fit; within 0.007 of the integral over 1-3). It is also the average
    reflectance inside the escape cone seen from below: the cone maps onto the whole hemisphere."""
    e = o.max(eta, 1.0)
    return (e - 1.0) / (4.08567 + 1.00071 * e)


@formula
def rough_let_out(o, eta: FLOAT, roughness: FLOAT) -> FLOAT:
    """How many times more of the light a diffuse base scatters up a rough coat lets out than a smooth one: k = (1 -
    A_avg) / (1 - F_avg), by reciprocity the ratio of their cosine-weighted average transmittances from outside (so
    also from inside), F_avg = fresnel_average, A_avg the average of top_albedo. Its facets let in more light
    toward grazing (A falls below F) and, turned, let out some beyond the escape cone. With top_albedo's shifted
    cosine c'^2 = c^2 (1 - u^2) + u^2 the average is (F_avg - u^2 F(u / sqrt 2)) / ((1 - u^2) D), the Fresnel over
    c' < u taken at its midpoint, in Schlick's form (u^2 < 0.12 weighs it): k within 0.009 of the ratio of the
    numerical averages (IOR 1.05-3, roughness 0-1). k = 1 for a smooth coat; 1.04 for a 0.6-rough IOR-1.5 one,
    1.08 at IOR 3. Constants for a constant IOR and roughness; a varying roughness costs a diffuse base's weight 30
    nodes in the native implementation (a second Fresnel there cost 47)."""
    e = o.max(eta, 1.0)
    return _rough_let_out(o, e, _bare_alpha(o, roughness), fresnel_average(o, e))


def _rough_let_out(o, e, a, f_avg):
    """rough_let_out from e = max(eta, 1), the coat's alpha a and f_avg = fresnel_average(e), which coating_weight
    has already."""
    u, divisor = _top_shift(o, a)
    u2 = o.let("u2_out", u * u)
    f0 = _normal_reflectance(o, e)
    grazing = f0 + (1.0 - f0) * o.pow(1.0 - u * 0.7071067811865476, 5.0)  # Schlick's F(u / sqrt 2): u^2 weighs it
    a_avg = (f_avg - u2 * grazing) / ((1.0 - u2) * divisor)
    return (1.0 - o.clamp(a_avg, 0.0, f_avg)) / o.max(1.0 - f_avg, 1e-6)


@formula(outputs=("c2", "st", "sin_m", "cos_m", "cos_p", "sin_p"))
def view_in_coat(o, cos_o: FLOAT, eta: FLOAT) -> (FLOAT, FLOAT, FLOAT, FLOAT, FLOAT, FLOAT):
    """A view at cos_o outside refracted into a coat of relative IOR eta > 1, against the coat's escape cone
    (half-angle theta_c, sin theta_c = 1 / eta): c2 = cos_o^2, the sine st of the refracted angle theta', the sine
    and cosine of theta_c - theta' (sin_m, cos_m: how far the refracted ray, or its mirror reflection, is from the
    cone's edge) and of theta_c + theta' (cos_p, sin_p: the edge on the other side). Both escape shares
    (escape_in_cone, rough_escape) are taken from these, so a coating weight works them out once. With
    S = sin theta_o and Q = eta cos theta' = sqrt(eta^2 - 1 + cos_o^2), each is one product away:
    sin(theta_c - theta') = cos_o^2 / (Q + eta mu_c S) has no cancellation at grazing, where theta' nears theta_c.
    eta is taken at least 1 + ETA_EPS (Q > 0); the escapes have no interface below that."""
    e = o.let("e", o.max(eta, 1.0 + ETA_EPS))
    inv = o.let("inv", 1.0 / e)
    mu_c = o.let("mu_c", critical_cos(o, e))
    c = o.let("c", o.clamp(cos_o, 0.0, 1.0))
    c2 = o.let("c2", c * c)
    S = o.let("S", o.sqrt((1.0 - c) * (1.0 + c)))
    Q = o.let("Q", o.sqrt((e - 1.0) * (e + 1.0) + c2))
    k, i2 = mu_c * inv, inv * inv  # cos theta' = Q / eta and sin theta' = S / eta: the 1 / eta goes into these
    return (c2, S * inv, c2 / o.fma(e * mu_c, S, Q), o.fma(k, Q, i2 * S), o.fma(k, Q, -i2 * S),
            o.fma(i2, Q, k * S))


def _slope_share(o, a2, u, w):
    """Share g = t / sqrt(alpha^2 + t^2) of GGX's one-dimensional slope distribution (a2 = alpha^2) within the slope
    t = tan(A / 2) of a facet that turns a reflection by A, from u = 1 - cos A and w = 1 + cos A:
    g^2 = u / (u + a2 w) (where u cancels, A near 0, _in_cone takes sin A instead). u + w = 2, so the denominator
    is at least 2 a2 > 0 (alpha()'s floor): no guard, which would be a node at every shading point."""
    return o.sqrt(u / (u + a2 * w))


@formula(outputs=("inside", "near"))
def escape_in_cone(o, cos_o: FLOAT, roughness: FLOAT, eta: FLOAT) -> (FLOAT, FLOAT):
    """Of the GGX lobe (alpha = roughness^2) a base reflects a view ray refracted into a coat of relative IOR eta
    into, the share P inside the escape cone and the share x near the mirror direction (view_in_coat's angles)."""
    return _in_cone(o, view_in_coat(o, cos_o, eta), roughness, eta)


def _lobe_slopes(o, roughness, eta):
    """What _in_cone takes of the lobe and the cone alone, whatever the view: (s alpha)^2 (GGX's alpha), the half-angle
    tangent across the plane tan(theta_c / 2) = 1 / (eta (1 + mu_c)), and the masking gamma (ESCAPE_FIT's s, c, u);
    worked out once where the escape is taken at two views (coating_weight)."""
    s, cg, u, _m = ESCAPE_FIT
    e = o.max(eta, 1.0)
    a = o.let("a", alpha(o, roughness))
    t_perp = o.let("t_perp", 1.0 / (e * (1.0 + critical_cos(o, e))))
    return o.let("sa2", (s * s) * a * a), t_perp, 1.0 / (1.0 + cg * a * a * o.pow(e, -u))


def _in_cone(o, view, roughness, eta, slopes=None):
    """escape_in_cone from view_in_coat's angles (slopes: _lobe_slopes of this roughness and eta, worked out here if
    not given). A facet tilted by t turns the reflection by 2 t, so the slopes
    that keep the reflection inside the cone are those within the half-angles to its edge: in the plane of
    incidence toward it (theta_c - theta') / 2, away from it (theta_c + theta') / 2, across the plane theta_c / 2;
    q of GGX's (a box of slopes, each side's share from the one-dimensional slope distribution, at s alpha), and q_h
    within the half-angles to the horizon ((90 deg -+ theta') / 2 in the plane, 45 deg across). The directions
    between, beyond the cone, are the more often masked the rougher the base, so of the light that leaves the base
        P = q / (q + (q_h - q) gamma),   gamma = 1 / (1 + c alpha^2 eta^-u),
    and x = q^m (ESCAPE_FIT = (s, c, u, m)). 1 for a mirror and at eta = 1 (the cone is the hemisphere), about half
    at grazing, where the mirror direction is on the edge. Fitted to the numerical integral where the layer draws a
    glossy lobe (base roughness 0.05-0.7, IOR 1.2-3, views 0-84 degrees: lab/lama_lab/escape.py's region): P within
    0.008 on average there, 0.043 at most (0.019 / 0.14 over roughness 0.05-1 and IOR 1.05-3)."""
    m = ESCAPE_FIT[3]
    _c2, st, sin_m, cos_m, cos_p, _sin_p = view
    sa2, t_perp, gamma = _lobe_slopes(o, roughness, eta) if slopes is None else slopes
    # toward the edge tan((theta_c - theta') / 2) = sin_m / (1 + cos_m), 0 at grazing: from the sine (cos_m > 0)
    w_m = o.let("w_m", 1.0 + cos_m)
    g_minus = sin_m / o.sqrt(sin_m * sin_m + sa2 * w_m * w_m)
    # across the plane t_perp = tan(theta_c / 2); the horizon across it at tan 45 deg = 1
    g_plus = _slope_share(o, sa2, 1.0 - cos_p, 1.0 + cos_p)
    q = o.let("q", t_perp / o.sqrt(sa2 + t_perp * t_perp) * 0.5 * (g_minus + g_plus))
    # the horizon in the plane: cos(90 deg -+ theta') = +-sin theta'
    below, above = 1.0 - st, 1.0 + st
    horizon = 1.0 / o.sqrt(sa2 + 1.0) * 0.5 * (_slope_share(o, sa2, below, above) + _slope_share(o, sa2, above, below))
    beyond = o.max(horizon - q, 0.0)
    interface = o.gt(eta, 1.0 + ETA_EPS)
    return o.select(interface, q / o.max(q + beyond * gamma, 1e-9), 1.0), o.select(interface, o.pow(q, m), 1.0)


# The rough interface's transmission from inside: facets tilted beyond the critical angle reflect
# what a smooth one would let out; at grazing those tilted toward the ray still do (rough_escape). ROUGH_ESCAPE_AGAIN
# = (q0, k, p): the share of what those facets reflect that leaves through another, q0 alpha^p exp(-k (eta - 1)),
# fitted to the walk over the microsurface (lab/lama_lab/escape.py: fit_rough_again).
ROUGH_ESCAPE_FLOOR = 0.013
ROUGH_ESCAPE_AGAIN = (1.061, 3.676, 0.849)


@formula
def rough_escape(o, cos_o: FLOAT, fresnel_o: FLOAT, eta: FLOAT, roughness: FLOAT) -> FLOAT:
    """Share of the light inside a coat of relative IOR eta >= 1 and this roughness, heading up along the
    refraction of an outside direction at cos_o (fresnel_o = F(cos_o, eta)), that the interface lets out
    at once; exactly 1 - F for a smooth one (view_in_coat's angles)."""
    f_avg = fresnel_average(o, o.max(eta, 1.0 + ETA_EPS))
    return _rough_escape(o, view_in_coat(o, cos_o, eta), fresnel_o, eta, roughness, f_avg)


def _escape_again(o, a, e):
    """rough_escape's q: the share of what a rough coat's facets (GGX alpha a, relative IOR e > 1) totally reflect
    that leaves through the next facet it meets, min(q0 a^p exp(-k (e - 1)), 1) (ROUGH_ESCAPE_AGAIN)."""
    q0, k, p = ROUGH_ESCAPE_AGAIN
    return o.let("again", o.min(q0 * o.pow(a, p) * o.exp(-k * (e - 1.0)), 1.0))  # constant for a constant coat


def _rough_escape(o, view, fresnel_o, eta, roughness, f_avg, again=None):
    """rough_escape from view_in_coat's angles and f_avg = fresnel_average(eta), which coating_weight also needs, as
    it needs the second facet's share (again: _escape_again of this roughness's alpha; worked out here if not given)
    (within ETA_EPS of eta = 1 the smooth 1 - F is selected, so how eta is clamped for it does not matter). A facet
    transmits a ray within the critical angle theta_c of its normal, so of GGX facets (alpha) a ray at theta'
    inside meets, about
        g(tan theta_c) (g(tan(theta_c - theta')) + g(tan(theta_c + theta'))) / 2,  g(u) = u / sqrt(alpha^2 + u^2),
    transmit (g = 1 beyond 90 degrees), of the (1 + g(cot theta')) / 2 it can meet at all (at theta' = 0 that is
    g(tan theta_c)^2 = 1 / (1 + alpha^2 (eta^2 - 1)), the GGX slope disc of radius tan theta_c; about half at the
    critical angle; all as eta -> 1, where no facet reflects); those that do let out 1 - F, or toward grazing,
    where they face the ray more squarely than the surface, (1 - F_avg) alpha / (alpha + ROUGH_ESCAPE_FLOOR).
    g(tan A) = sin A / sqrt(sin^2 A + alpha^2 cos^2 A), and g(cot theta')^2 = (eta^2 - 1 + cos_o^2) /
    (eta^2 - 1 + alpha^2 + (1 - alpha^2) cos_o^2). What the tilted facets reflect goes on along the surface and
    meets another facet; under a low-IOR coat, whose critical angle is wide, most of it leaves through that one: of
    the share 1 - facets, q = min(q0 alpha^p exp(-k (eta - 1)), 1) leaves as the rest does (ROUGH_ESCAPE_AGAIN; 0.36
    at IOR 1.1 and roughness 0.6, 0.13 at roughness 0.3, 0.06 at IOR 1.5 and roughness 0.6). Against a random walk
    over a multiple-scattering GGX microsurface (escape.rough_transmission in lab/lama_lab/escape.py: IOR 1.1-3,
    roughness 0.1-0.6, views 0-85 degrees): mean |error| 0.012, max 0.09, where without q it is 0.019 / 0.11 (0.106
    too little at IOR 1.1, roughness 0.6, 75 degrees) and the smooth 1 - F 0.12 off on average. What it keeps is
    reflected back toward the base."""
    c2, _st, sin_m, cos_m, cos_p, sin_p = view
    e = o.let("e", o.max(eta, 1.0 + ETA_EPS))
    e2m1 = o.let("e2m1", (e - 1.0) * (e + 1.0))
    a = o.let("a", _bare_alpha(o, roughness))  # exactly 1 - F when smooth (selected below) ...
    a2 = o.let("a2", o.max(a * a, 1e-12))  # ... so a floor keeps the denominators (cos_m, sin_p > 0) from 0 here
    g_minus = sin_m / o.sqrt(sin_m * sin_m + a2 * cos_m * cos_m)
    cos_p = o.max(cos_p, 0.0)  # beyond 90 degrees g is 1
    g_plus = sin_p / o.sqrt(sin_p * sin_p + a2 * cos_p * cos_p)
    # of the facets the ray can meet at all (those within 90 degrees of it): g(cot theta')
    visible = 1.0 + o.sqrt((e2m1 + c2) / o.fma(1.0 - a2, c2, e2m1 + a2))
    facets = (g_minus + g_plus) / (visible * o.sqrt(1.0 + a2 * e2m1))
    smooth = o.let("smooth", 1.0 - o.clamp(fresnel_o, 0.0, 1.0))
    through = o.max(smooth, (1.0 - f_avg) * a / (a + ROUGH_ESCAPE_FLOOR))
    again = _escape_again(o, a, e) if again is None else again
    # a smooth coat (or none) takes 1 - F as it is: what facets * through comes to there, without its nodes
    return o.select(o.gt(eta, 1.0 + ETA_EPS) * o.gt(a, 0.0), o.fma(facets, 1.0 - again, again) * through, smooth)


@formula(outputs=("inside", "direct"))
def cone_escape(o, cos_o: FLOAT, eta: FLOAT, roughness: FLOAT, through: FLOAT) -> (FLOAT, FLOAT):
    """Of the lobe a glossy base of this roughness reflects under a coat of relative IOR eta >= 1, seen at
    cos_o outside: the share P inside the escape cone and the share T1 = P (T x + (1 - F_avg)(1 - x)) that
    leaves at once (escape_in_cone's P and x, the share near the mirror direction; T = through: what the coat
    lets out of it, 1 - F(cos_o, eta) when smooth, rough_escape when rough)."""
    P, _near, T1 = _cone_escape(o, view_in_coat(o, cos_o, eta), eta, roughness, through, fresnel_average(o, eta))
    return P, T1


def _cone_escape(o, view, eta, roughness, through, f_avg, slopes=None):
    """cone_escape's P and T1 from view_in_coat's view, with the share near the mirror direction (f_avg =
    fresnel_average(eta), which coating_weight also needs; slopes: _in_cone's)."""
    P, near = _in_cone(o, view, roughness, eta, slopes)
    return P, near, o.let("T1", P * o.mix(1.0 - f_avg, through, near))


@formula(outputs=("light", "later", "beyond"))
def glossy_bounces(o, albedo: COLOR, trapped_albedo: COLOR, tau: COLOR, inside: FLOAT, direct: FLOAT, tir: FLOAT,
                   e_out: COLOR, r_in: COLOR, edge: COLOR, first_escape: FLOAT, edge_share: FLOAT, rebound: FLOAT,
                   roughness: FLOAT, eta: FLOAT, top_alpha: FLOAT) -> (COLOR, COLOR, COLOR):
    """The light a glossy base (this albedo E and roughness) sends out through a coat of relative IOR eta, per unit
    it reflects first, and the share of it that leaves only after further bounces on the base.
    Of its lobe the share P = inside is within the escape cone and T1 = direct leaves at once (cone_escape); of the
    rest of it, D = tir is what a rough coat's facets totally reflect where a smooth one would let it out: sent
    far from the normal, it joins the light beyond the cone.
    The share 1 - P + D beyond the cone is totally reflected and goes on bouncing on the base, each bounce turning
    it by the base's slopes, until it scatters into the cone, or a rough coat's facets let it out: escape
    K = e_out (kappa + (1 - kappa) alpha_top) per bounce (alpha_top = top_alpha, the coat's GGX alpha),
    kappa = kappa_max z / (z + c_k), z = (alpha / tan(theta_c / 2))^n (ESCAPE_TRAP = (kappa_max, c_k, n)): a smooth
    base's trapped light is far beyond the edge for its slopes and stays trapped longer. Its first bounce back on
    the base is the exception: the light the lobe sent beyond the cone lies just beyond the edge when the lobe
    straddles it (a view toward grazing), and the base's slopes turn a good part of it back into the cone at once:
    it leaves at K1 = K + w max(b t - K, 0), b = rebound (half what a lobe centred on the edge lets out at once,
    cone_escape's T1 at grazing), w = edge_share = (1 - P) / (1 - P_g), how much of the lobe is beyond the edge
    against a lobe centred on it (P_g: its P; at normal view only a glossy lobe's far tail is beyond, w near 0, unless
    the base is rough for a dense coat's narrow cone: 0.39 for roughness 0.3 under IOR 3).
    With S = E' K / (1 - E' (s - K)) the later bounces' series,
        trapped = q t + (1 - q) t^2 E' (K1 + (s - K1) S),
    E' = trapped_albedo: the base's albedo for light meeting it beyond the cone (albedo_under); s = r_in + e_out: what
    survives a round trip through the coat (1 when it is clear). The light first goes up to the top just beyond the
    cone's edge, where the lobe's light beyond it lies (t = edge: the absorption along that path, one way; 1 when
    clear); there q = first_escape of it leaves through the facets of a rough coat (rough_escape's second facet:
    what one facet totally reflects meets the next, which under a low-IOR coat lets most of it out; 0 when smooth),
    and the rest comes back down (t again) to the base. The in-cone rest P - T1 - D returns like the first
    time and bounces with E, again in the cone or beyond it:
        again = E y / (1 - E tau^2 (P - T1 - D)),   y = tau^2 T1 + tau (1 - P + D) trapped
    (tau: the absorption along the refracted view ray, once each way; e_out, r_in: diffuse_exchange's). What leaves
    at the first try is first = tau^2 T1, after further bounces later = tau^2 (P - T1 - D) again
    + tau (1 - P + D) trapped; together
        light = first + later = y / (1 - E tau^2 (P - T1 - D)),
    of which later / light = (tau (1 - P + D) trapped + E tau^2 (P - T1 - D) first) / y leaves later: the series in
    two divisions, where adding its parts takes twice the nodes. With a smooth coat D = 0 and alpha_top = 0.
    beyond = tau trapped: what leaves of a unit of light the base sends beyond the cone (a glass's total reflection
    under a rough denser coat, tir_share)."""
    E = o.let("E", o.clamp(albedo, 0.0, 1.0))
    P = o.let("P", inside)
    T1 = o.let("T1", direct)
    kappa_max, c_k, n_k = ESCAPE_TRAP
    e = o.max(eta, 1.0)
    a = o.let("a", alpha(o, o.clamp(roughness, 0.0, 1.0)))
    # (alpha / tan(theta_c / 2))^n, tan(theta_c / 2) = 1 / (eta (1 + mu_c)) (_in_cone's t_perp)
    z = o.let("z", o.pow(a * e * (1.0 + critical_cos(o, e)), n_k))
    kappa = o.let("kappa", kappa_max * z / (z + c_k))
    K = o.let("K", e_out * o.fma(1.0 - kappa, top_alpha, kappa))  # top_alpha in [0, 1] (coating_weight)
    Et = o.let("Et", o.clamp(trapped_albedo, 0.0, 1.0))
    t_edge = o.let("t_edge", edge)
    q = o.let("q", first_escape)
    s = o.let("s", r_in + e_out)
    later = o.let("S", Et * K / o.max(1.0 - Et * (s - K), 1e-6))
    # with K1 = K + w lift, E' (K1 + (s - K1) S) = E' (K + (s - K) S) + w E' lift (1 - S): the view enters through w
    # alone, so the series is a constant plus w times another (constants for a constant material)
    lift = o.max(rebound * t_edge - K, 0.0)
    w = o.let("w", edge_share)
    t2q = o.let("t2q", t_edge * t_edge * (1.0 - q))
    base = t_edge * q + t2q * (Et * o.fma(s - K, later, K))
    trapped = o.let("trapped", o.fma(w, t2q * (Et * lift * (1.0 - later)), base))
    tau2 = o.let("tau2", tau * tau)
    first = o.let("first", tau2 * T1)
    D = o.let("D", tir)  # at most P - T1 (coating_weight)
    beyond = o.let("beyond", tau * (1.0 - P + D) * trapped)
    y = o.let("y", first + beyond)
    returned = o.let("returned", E * tau2 * (P - T1 - D))  # what the base sends back into the cone, per bounce
    return y / o.max(1.0 - returned, 1e-6), (beyond + returned * first) / o.max(y, 1e-6), tau * trapped


@formula(outputs=("weight", "share", "beyond"))
def coating_weight(o, cos_o: FLOAT, fresnel_o: FLOAT, cos_mirror: FLOAT, fresnel_mirror: FLOAT, eta: FLOAT,
                   absorption_color: COLOR, absorption_radius: FLOAT, thickness: FLOAT, base_roughness: FLOAT,
                   base_albedo: COLOR, trapped_albedo: COLOR, top_roughness: FLOAT) -> (COLOR, COLOR, COLOR):
    """Weight of the base under a coat beyond the view-side Fresnel that the top's layering
    already applies (Cycles' layer(), or the native top's Fresnel mix), per unit of the light the
    base reflects first (its albedo E is the closure's own), and the share of it that leaves only after
    further bounces on the base.
      glossy base: glossy_bounces' two parts, what leaves through the escape cone at once and what
                   leaves after further bounces (cone_escape: the share P of the lobe inside the cone and
                   what of it leaves at once; a rough coat lets out less, rough_escape, and what its facets
                   totally reflect, tir, joins the trapped light, which a rough coat lets out faster and whose
                   round trips are absorbed as beyond the cone's, mu < mu_c); of the light a rough
                   coat lets in, the share forward_share that only its facets facing the view let in
                   is refracted beyond the cone and leaves as the trapped light does (glossy_bounces'
                   beyond). A mirror under a smooth coat gives tau^2 (1 - F) / (1 - E tau^2 F).
                   share = later / (first + later):
                   returned by the coat's Fresnel inside the cone or trapped by total internal reflection
                   beyond it, that light has met the base's slopes more than once and leaves in a wider lobe
                   around the same mirror direction (trapped_alpha; the conductor draws it so). The share is
                   taken as if the coat were clear (no absorption along the view ray nor in the exchange),
                   as the conductor took it before the layer handed it over: with the absorption the
                   comparison set's absorbing coats came out further from the truth (docs/NOTES.md).
      diffuse base: the view ray crosses once, light is exchanged over the whole hemisphere
                   inside: tau e_out / (1 - E' r_in), E' = trapped_albedo (most of r_in is total
                   internal reflection, which meets the base beyond the escape cone).
    beyond: what leaves of a unit of light the base sends beyond the escape cone (glossy_bounces' third part; the
    diffuse exchange's where the base blends into it).
    tau: the absorption along the refracted view ray (rough_refracted_cos: through a rough coat it runs further
    from the normal; the smooth refraction's path left the walk's absorbing 0.45-rough coats over metals up to 0.08
    too bright at grazing, docs/NOTES.md). A base of roughness 0.9-1 blends into the
    diffuse exchange. fresnel_o = F(cos_o, max(eta, 1)): the caller has it (Blender's Fresnel node in
    the native implementation, one node where the formula takes twenty). cos_mirror, fresnel_mirror: the view a flat
    base would be seen at to reflect where this one does, and F there (mirror_view; cos_o and fresnel_o for a flat
    base): the glossy lobe's escape is taken there."""
    e = o.let("e", o.max(eta, 1.0))
    r_b = o.let("r_b", o.clamp(base_roughness, 0.0, 1.0))
    x = o.let("x", o.max(thickness, 0.0) / o.max(absorption_radius, 1e-6))
    E = o.let("E", o.clamp(base_albedo, 0.0, 1.0))
    # the refracted path is never shorter than the thickness: no path, no absorption, decided on x alone
    path = o.pow(o.clamp(absorption_color, 0.0, 1.0), x / rough_refracted_cos(o, cos_o, e, top_roughness))
    tau = o.let("tau", o.select(o.gt(x, 0.0), path, o.color(1.0)))
    e_out, r_in, escaped2 = diffuse_exchange(o, e, absorption_color, x)
    # glossy base: its lobe around the mirror of the refracted view about its own normal (mirror_view), the coat's
    # escape cone around the coat's
    F = o.let("F", o.clamp(fresnel_mirror, 0.0, 1.0))
    view = view_in_coat(o, cos_mirror, e)  # for both escapes: the lobe's from the cone, the coat's own
    f_avg = o.let("f_avg", fresnel_average(o, e))
    a_top = o.let("a_top", _bare_alpha(o, top_roughness))
    # the rough coat's second-facet share: in its escape from within the cone, and for the light beyond it (below)
    again = _escape_again(o, a_top, o.max(e, 1.0 + ETA_EPS))
    through = o.let("through", _rough_escape(o, view, F, e, top_roughness, f_avg, again))
    slopes = _lobe_slopes(o, r_b, e)  # the lobe's, for its escape at this view and at grazing (below)
    P, near, T1 = _cone_escape(o, view, e, r_b, through, f_avg, slopes)
    # what a rough coat's facets totally reflect of what a smooth one would let out: beyond the cone, trapped
    tir = o.let("tir", P * near * o.max(1.0 - F - through, 0.0))
    # a lobe centred on the cone's edge (the view at grazing, where a smooth coat lets nothing of its mirror
    # direction out): its share inside and half what leaves of it at once, for the trapped light's first bounce back
    # (w = (1 - P) / (1 - P_g) is at most 1.05 over views, base roughness 0-1 and IOR 1-10: no clamp; 0 where the
    # coat is no interface, P = P_g = 1)
    P_g, near_g = _in_cone(o, view_in_coat(o, 0.0, e), r_b, e, slopes)
    w_edge = o.let("w_edge", (1.0 - P) * (1.0 / o.max(1.0 - P_g, 1e-6)))
    rebound = o.let("rebound", 0.5 * P_g * (1.0 - f_avg) * (1.0 - near_g))
    Et = o.let("Et", o.clamp(trapped_albedo, 0.0, 1.0))
    # the trapped light runs beyond the cone (mu < mu_c): its round trip's absorption averaged there, cosine-weighted
    # (2-point Gauss-Legendre; r_in, the hemisphere's, kept the most oblique light's absorption from it)
    mu_c = o.let("mu_cw", critical_cos(o, e))
    survive = 0.0
    for i in range(2):
        m = o.let(f"mw{i}", mu_c * (0.5 + _GL2_X[i]))
        t = transmittance(o, absorption_color, x / o.max(m, 1e-4))
        survive = o.let("survive", survive + m * t * t)
    survive = o.select(o.gt(x, 0.0), survive / o.max(mu_c, 1e-6), o.color(1.0))
    # the light sent beyond the cone first goes up to the top just beyond the cone's edge (mu = mu_c), where a rough
    # coat's facets let out some of it (the second facet's share, again), the rest back down
    edge = o.select(o.gt(x, 0.0), transmittance(o, absorption_color, x / o.max(mu_c, 1e-4)), o.color(1.0))
    q = o.select(o.gt(e, 1.0 + ETA_EPS), again, 0.0)
    w_lobe, _later, w_beyond = glossy_bounces(o, E, Et, tau, P, T1, tir, e_out, survive - e_out, edge, q, w_edge,
                                              rebound, r_b, e, a_top)
    # the light a rough top lets in beyond what a smooth one would enters refracted forward, beyond the escape cone
    # of the base's reflection: it leaves as the trapped light does (forward_share)
    t_fwd = o.let("t_fwd", forward_share(o, fresnel_o, e, top_roughness))
    w_lobe = o.mix(w_lobe, w_beyond, t_fwd)
    # diffuse base
    # a rough coat lets out k >= 1 times what a smooth one does of the light the base scatters up (rough_let_out)
    k = o.let("k_out", _rough_let_out(o, e, a_top, f_avg))
    w_diffuse = o.let("w_diffuse", tau * (k * e_out) / o.max(1.0 - Et * (r_in - (k - 1.0) * escaped2), 1e-6))
    # the share as if the coat were clear (docstring): then e_out is the hemispherical transmittance from
    # inside, (1 - F_avg) / eta^2, and r_in = 1 - e_out. It leaves out the forward light, which leaves later: at
    # grazing, where a lobe's width hardly shows, for 8 nodes
    e_clear = o.let("e_clear", (1.0 - f_avg) / (e * e))
    _light, share, _beyond = glossy_bounces(o, E, Et, 1.0, P, T1, tir, e_clear, 1.0 - e_clear, 1.0, q, w_edge,
                                            rebound, r_b, e, a_top)
    blend = o.let("blend", o.clamp((r_b - 0.9) * 10.0, 0.0, 1.0))
    return o.mix(w_lobe, w_diffuse, blend), share, o.mix(w_beyond, w_diffuse, blend)


# The white GGX lobe's average single-scattering albedo, E_avg = 1 - c0 a^2 / (1 + c1 a + c2 a^2): the fit
# (lab/lama_lab/ggx_albedo.py) to its integral, within 0.003 for alpha 0.1-1 (tests/test_ggx_albedo.py).
GGX_EAVG_FIT = (3.1301, 2.1291, 2.1522)


@formula
def ggx_average_albedo(o, alpha: FLOAT) -> FLOAT:
    """Cosine-weighted average of a white GGX lobe's single-scattering albedo (GGX_EAVG_FIT): 1 when smooth,
    0.41 at alpha 1."""
    c0, c1, c2 = GGX_EAVG_FIT
    a = o.clamp(alpha, 0.0, 1.0)
    # 1 - c0 a^2 / (1 + c1 a + c2 a^2), as one quotient of two Horner forms
    return o.fma(a, o.fma(c2 - c0, a, c1), 1.0) / o.fma(a, o.fma(c2, a, c1), 1.0)


@formula
def multiscatter_fresnel(o, fresnel: COLOR, alpha: FLOAT) -> COLOR:
    """The albedo of Cycles' multi-GGX lobe over its Fresnel or colour f (fresnel): the energy a single scattering
    loses, 1 - E, bounces between the facets with f once more (Kulla & Conty 2017's F_ms, as Cycles'
    microfacet_ggx_preserve_energy has it), M = E + (1 - E) F_ms, F_ms = f E / (1 - f (1 - E)), with the
    lobe's average E = E_avg(alpha) for its albedo at the view: M = E / (1 - f (1 - E)). 1 for a white or a smooth
    lobe; a metal's darker channels lose more (copper under an IOR 1.5 coat, alpha 0.48: 18 % in blue, 4 % in
    red)."""
    E = o.let("E", ggx_average_albedo(o, alpha))
    fc = o.clamp(fresnel, 0.0, 1.0)
    return E / o.max(1.0 - fc * (1.0 - E), 1e-6)


@formula
def lobe_energy(o, fresnel_true: COLOR, alpha_true: FLOAT, fresnel_drawn: COLOR, alpha_drawn: FLOAT) -> COLOR:
    """The factor that gives a multi-GGX lobe drawn at alpha_drawn with Fresnel or colour fresnel_drawn the
    energy of the surface it stands for (fresnel_true, alpha_true): M(true) / M(drawn)
    (multiscatter_fresnel). A base seen through a coat is drawn at eta alpha, its trapped light wider still:
    the lobe's shape stands for the refraction and the further bounces, whose loss the coating weight already
    counts, not for a rougher metal; exactly 1 when drawn as it is."""
    drawn = multiscatter_fresnel(o, fresnel_drawn, alpha_drawn)
    return multiscatter_fresnel(o, fresnel_true, alpha_true) / o.max(drawn, 1e-6)


@formula
def trapped_alpha(o, seen_alpha: FLOAT) -> FLOAT:
    """GGX alpha of the lobe the trapped light leaves in, from the first lobe's (seen_alpha): twice as
    wide -- it bounces about four times, and the slope variances add -- saturating toward 1,
    2a / (1 + (2a)^3)^(1/3). Fitted to the random walk's later-bounce lobe (lab/lama_lab/trapped.py:
    rough gold under IOR 1.5-3, roughness 0.2-0.6, views 0-55 degrees)."""
    a2 = o.let("a2", 2.0 * o.max(seen_alpha, 0.0))
    return o.min(a2 / o.pow(1.0 + a2 * a2 * a2, 1.0 / 3.0), 1.0)


# -- a layer: what it tells its base, and what it tells the layer above ---------------------------------


@formula
def refraction_roughness(o, top_roughness: FLOAT, eta: FLOAT) -> FLOAT:
    """Roughness a rough top of relative IOR eta gives the base it covers, seen from outside
    (Rough Coating's clamp). A facet tilted by t deviates a ray crossing it by about (eta - 1) t
    (small angles); the ray crosses twice through independent facets, so the base's reflection
    spreads by (eta - 1) sqrt(2) t where a facet reflecting it would spread it by 2 t: the base acts
    as if its slopes were (eta - 1) / sqrt(2) of the top's. alpha scales with slope, roughness =
    sqrt(alpha): r_top sqrt((eta - 1) / sqrt 2), capped at Lama's clamp (the top's own roughness),
    0 at eta = 1 where a rough top is no interface (OpenPBR issue #239)."""
    return o.clamp(top_roughness, 0.0, 1.0) * _floor_ratio(o, eta)


def _floor_ratio(o, eta):
    """refraction_roughness's floor over the top's roughness, min(sqrt((eta - 1) / sqrt 2), 1); tir_share inverts
    it."""
    return o.min(o.sqrt(o.max((eta - 1.0) * 0.7071067811865476, 0.0)), 1.0)


def _coverage(o, top_mix, coating):
    """m: how much of the base a coating top covers (topMix in Rough and Smooth Coating, 0 in Fresnel Blend, which
    evaluates the base as if the top were absent); the base's situation, weight and transmittance blend by it."""
    return o.let("m", o.clamp(top_mix, 0.0, 1.0) * o.clamp(coating, 0.0, 1.0))


@formula(outputs=("outside_ior", "roughness_floor", "view_eta", "above_normal", "coated", "scatter_floor"))
def base_situation(o, coating: FLOAT, rough: FLOAT, top_mix: FLOAT, outside_ior: FLOAT, roughness_floor: FLOAT,
                   view_eta: FLOAT, above_normal: VECTOR, coated: FLOAT, top_ior: FLOAT, top_roughness: FLOAT,
                   top_normal: VECTOR, absorption_color: COLOR, absorption_radius: FLOAT,
                   thickness: FLOAT, scatter_floor: FLOAT) -> (FLOAT, FLOAT, FLOAT, VECTOR, FLOAT, FLOAT):
    """The situation a layer evaluates its base in. coating = 1 for Rough and Smooth Coating (0 for
    Fresnel Blend, which evaluates the base as if the top were absent), rough = 1 for Rough Coating.
    Relative IOR: the medium above the base is the top (OpenPBR's lerp by coverage). Refraction
    through the top, treated as smooth: the base is seen through eta = top IOR / outside IOR, blended
    toward 1 by coverage and compounded with the interfaces above; a bumpy top's normal distorts it.
    Rough Coating clamps the base's roughness up to what the top's refraction scatters it to (roughness_floor);
    scatter_floor is that roughness in both coating modes, whether or not the base is drawn with it: what the
    top's spread of the light it lets through does to the light's energy (base_weight, tir_share).
    coated says the base is under a coat that does something -- an interface or absorption -- so its
    tint varies with the view (the native conductor then leaves Cycles' exact closure)."""
    m = _coverage(o, top_mix, coating)
    eta = o.let("eta", top_ior / o.max(outside_ior, 1e-4))
    below_ior = o.fma(top_ior - outside_ior, m, outside_ior)
    below_view_eta = view_eta * o.fma(eta - 1.0, m, 1.0)
    spread = o.let("spread", refraction_roughness(o, top_roughness, eta) * m)
    floor = o.max(roughness_floor, spread * o.clamp(rough, 0.0, 1.0))
    normal = o.select(o.gt(coating, 0.5), top_normal, above_normal)
    interface = o.gt(o.abs(eta - 1.0), ETA_EPS)
    absorbs = o.gt(o.max(thickness, 0.0) * (1.0 - o.min_channel(absorption_color)), 0.0)
    active = o.gt(m, 0.0) * o.max(interface, absorbs)
    return below_ior, floor, below_view_eta, normal, o.max(coated, active), o.max(scatter_floor, spread)


@formula
def coat_eta(o, top_ior: FLOAT, outside_ior: FLOAT) -> FLOAT:
    """The relative IOR a coating weight sees the coat with (at least 1)."""
    return o.max(top_ior / o.max(outside_ior, 1e-4), 1.0)


@formula(outputs=("cos_mirror", "fresnel_mirror"))
def mirror_view(o, cos_o: FLOAT, fresnel_o: FLOAT, incoming: VECTOR, geometric_normal: VECTOR, normal_input: VECTOR,
                eta: FLOAT) -> (FLOAT, FLOAT):
    """The outside view cosine at which a flat base under a coat of relative IOR eta would reflect the refracted view
    where this base, of its own normal (its Normal input: a bump), does, and the coat's Fresnel there: the escape cone
    stays around the coat's normal (geometric_normal), the base's lobe goes around the mirror of the refracted view
    ray about the base's normal. A base tilted toward the view sends its lobe nearer the cone's edge or beyond it
    (total internal reflection: the cosine 0). cos_o and fresnel_o (F(cos_o, eta)) themselves when the Normal input
    is not connected ((0,0,0)): a constant there, so the renderer folds the rest away and a flat base pays nothing."""
    n = o.let("n", o.normalize(geometric_normal))
    c = o.let("c", o.clamp(cos_o, 0.0, 1.0))
    e = o.let("e", o.max(eta, 1.0))
    nb = o.let("nb", o.normalize(normal_input))
    v = o.let("v", o.normalize(incoming))
    t = o.let("t", (c / e - refracted_cos(o, c, e)) * n - v * (1.0 / e))  # the refracted view ray, downward
    cm = o.let("cm", o.clamp(o.dot(t - (2.0 * o.dot(t, nb)) * nb, n), 0.0, 1.0))  # its mirror about nb, inside
    cos_m = o.let("cos_m", o.sqrt(o.max(1.0 - e * e * (1.0 - cm * cm), 0.0)))
    bumped = _connected(o, normal_input)
    return o.select(bumped, cos_m, cos_o), o.select(bumped, fresnel_dielectric(o, cos_m, e), fresnel_o)


# The top's scattering a base's escape is taken with: the floor's roughness times eta^-SCATTER_INSIDE (base_weight),
# fitted through the chain with FORWARD_ETA (lab/lama_lab/escape_chain.py: fit_rough).
SCATTER_INSIDE = 0.209


@formula(outputs=("weight", "trapped_share", "beyond_tint"))
def base_weight(o, cos_o: FLOAT, fresnel_o: FLOAT, cos_mirror: FLOAT, fresnel_mirror: FLOAT, coating: FLOAT,
                top_mix: FLOAT, top_ior: FLOAT, outside_ior: FLOAT, absorption_color: COLOR, absorption_radius: FLOAT,
                thickness: FLOAT, base_roughness: FLOAT, base_floor: FLOAT, base_is_diffuse: FLOAT, base_albedo: COLOR,
                trapped_albedo: COLOR, top_roughness: FLOAT) -> (COLOR, COLOR, COLOR):
    """The colour a layer puts on its base (1 in Fresnel Blend): the coating weight at the base's roughness with
    the top's scattering added (alpha^2 + alpha_floor^2, base_floor = base_situation's scatter_floor: the floor Rough
    Coating raises the base's drawn roughness to, in Smooth Coating too; a diffuse base is fully rough), blended
    toward 1 by coverage so that topMix = 0 gives exactly the base; the share of that light that leaves only after
    further bounces on the base (coating_weight's share, of the covered part; 0 where nothing covers it); and what
    leaves of the light the base sends beyond the escape cone, over the weight (beyond_tint: coating_weight's
    third output, blended with 1 by coverage as the weight is; 1 in a lossless stack), both of which the layer
    hands its base in the situation. fresnel_o = F(cos_o, coat_eta); cos_mirror, fresnel_mirror: mirror_view's."""
    # the top's scattering (the floor) and the base's own slopes add as variances: a rough base under a rough coat
    # traps more than either alone (the drawn lobe keeps Lama's clamp, seen_alpha); a diffuse base is fully rough
    # (alpha = roughness^2 without alpha()'s floor, so that a mirror under a smooth coat stays one). base_floor is
    # base_situation's scatter_floor: the top scatters the light it lets through whether or not the mode clamps the
    # base's drawn roughness, so only the drawn lobe tells the two coating modes apart
    # the floor is the spread seen from outside; inside the denser coat refraction narrows it (to first order a
    # facet tilted by t turns the light it lets in by (1 - 1 / eta) t inside, (eta - 1) t outside): eta^-SCATTER_INSIDE
    # of it, an exponent fitted through the chain, well under first order's 1 / 2, because the same floor also
    # stands for the exit's and the trapped light's share of the top's scattering (docs/NOTES.md)
    e = o.let("eta_coat", coat_eta(o, top_ior, outside_ior))
    r = o.let("r", o.clamp(o.max(base_roughness, base_is_diffuse), 0.0, 1.0))
    f = o.let("f", o.clamp(base_floor, 0.0, 1.0) * o.pow(e, -SCATTER_INSIDE))
    r_b = o.sqrt(o.sqrt(r * r * r * r + f * f * f * f))
    w, share, beyond = coating_weight(o, cos_o, fresnel_o, cos_mirror, fresnel_mirror, e, absorption_color,
                                      absorption_radius, thickness, r_b, base_albedo, trapped_albedo, top_roughness)
    m = _coverage(o, top_mix, coating)
    weight = o.let("weight", o.mix(o.color(1.0), w, m))
    # fully covered (m = 1, a constant in most materials) the share is coating_weight's as it is: no nodes
    partial = o.lt(m, 1.0)
    share = o.select(partial, o.clamp(m * share * w / o.max(weight, 1e-6), 0.0, 1.0), share)
    beyond = o.select(partial, o.mix(o.color(1.0), beyond, m), beyond)
    return weight, share, o.max(beyond, 0.0) / o.max(weight, 1e-6)


@formula
def below_transmittance(o, coat_transmittance: COLOR, coating: FLOAT, top_mix: FLOAT, absorption_color: COLOR,
                        absorption_radius: FLOAT, thickness: FLOAT) -> COLOR:
    """The one-way transmittance at normal incidence of the coats above a layer's base: those above the layer
    (coat_transmittance, the situation's) times its own top's absorption_color^(thickness / absorption_radius),
    blended toward 1 by coverage as the weight is (1 in Fresnel Blend, which evaluates the base as if the top were
    absent). What light_ramp takes the light's absorption on its way down from."""
    m = _coverage(o, top_mix, coating)
    own = transmittance(o, absorption_color, o.max(thickness, 0.0) / o.max(absorption_radius, 1e-6))
    return o.clamp(coat_transmittance, 0.0, 1.0) * o.mix(o.color(1.0), own, m)


# Cycles' diffuse_ramp closure (OSL only; kernel/closure/bsdf_diffuse_ramp.h): a Lambert lobe whose colour is a
# function of the light's cosine, given at LIGHT_RAMP_SIZE cosines 0, 1/7, ..., 1 and linear between; it evaluates
# colour(cos) / pi, the cosine included. Its albedo is 2 * the integral of the colour over the cosine, which for a
# piecewise-linear colour the trapezoid rule gives exactly.
LIGHT_RAMP_SIZE = 8
# A rough diffuse base's own light-dependent shape (Oren-Nayar) is not a function of the light's cosine alone, so no
# ramp carries it: under a coat a diffuse of roughness up to the first value draws the ramp, from the second its
# Oren-Nayar lobe, mixed linearly between (light_ramp_share). Oren-Nayar at roughness 0.3 (sigma 0.045) is within
# about 1 % of Lambert, the coat's light side 5-17 % (IOR 1.5).
LIGHT_RAMP_ROUGHNESS = (0.3, 0.5)


@formula
def light_side(o, cos_i: FLOAT, eta: FLOAT, transmittance: COLOR) -> COLOR:
    """What of light arriving at cos_i outside reaches a diffuse base under coats of relative IOR eta >= 1 and
    one-way transmittance `transmittance` at normal incidence, relative to light at normal incidence's path:
    (1 - F(cos_i, eta)) transmittance^(1 / mu' - 1), mu' the refracted cosine (refracted_cos). The coated diffuse's
    BRDF is reciprocal, f = T(mu_i) T(mu_o) rho / (pi eta^2 (1 - rho R_in)) in the thin-layer model (Weidlich &
    Wilkie 2007; lab/lama_lab/exact.py: coated_lambert_brdf), so the light side has the view side's angular
    dependence; a Lambert closure weighted by the view alone spreads it evenly over the light's directions. The
    relative path keeps the shape finite for a black absorption (the light at normal incidence then carries it)."""
    c = o.let("c", o.clamp(cos_i, 0.0, 1.0))
    t = o.clamp(transmittance, 1e-6, 1.0)
    path = 1.0 / refracted_cos(o, c, eta) - 1.0  # >= 0: refracted_cos keeps cos_i >= 1e-4
    return (1.0 - fresnel_dielectric(o, c, o.max(eta, 1.0))) * o.pow(t, path)


@formula(outputs=tuple(f"c{j}" for j in range(LIGHT_RAMP_SIZE)))
def light_ramp(o, eta: FLOAT, transmittance: COLOR) -> (COLOR,) * LIGHT_RAMP_SIZE:
    """The colours of Cycles' diffuse_ramp (LIGHT_RAMP_SIZE of them, at the light's cosines j / 7) that draw a
    diffuse base under coats of relative IOR eta and one-way transmittance `transmittance` (below_transmittance)
    with the light side's angular dependence: mu light_side(mu), scaled so that the ramp's albedo is exactly 1
    per channel (the trapezoid rule over its nodes; the closure's own weight, the view side's, keeps the energy).
    Exactly Lambert (the colour mu) without an interface or absorption."""
    n = LIGHT_RAMP_SIZE - 1
    h = [o.let(f"h{j}", (j / n) * light_side(o, j / n, eta, transmittance)) for j in range(1, n + 1)]
    total = h[-1] * 0.5
    for x in h[:-1]:
        total = total + x
    scale = o.let("scale", (0.5 * n) / o.max(total, 1e-9))  # albedo 2 (total / n) = 1; total >= h_n / 2 > 0
    return (o.color(0.0), *(x * scale for x in h))


@formula
def light_ramp_share(o, roughness: FLOAT, coated: FLOAT) -> FLOAT:
    """How much of a diffuse base of this roughness (its own, or the floor a rough coat raises it to) is drawn with
    light_ramp rather than its Oren-Nayar lobe: 1 up to LIGHT_RAMP_ROUGHNESS[0], 0 from [1], linear between; 0 where
    it is not under a coat (coated = 0: nothing above changes its light side)."""
    lo, hi = LIGHT_RAMP_ROUGHNESS
    return o.clamp((hi - roughness) * (1.0 / (hi - lo)), 0.0, 1.0) * o.gt(coated, 0.5)


@formula
def layer_roughness(o, top_roughness: FLOAT, base_roughness: FLOAT, base_is_diffuse: FLOAT) -> FLOAT:
    """Roughness a layer reports to the layer above: the roughest of its levels (1 over a diffuse:
    the layer above must trap the diffuse light it sends up as it would a bare diffuse's)."""
    return o.max(o.max(top_roughness, base_roughness), base_is_diffuse)


@formula
def layer_albedo(o, top_mix: FLOAT, top_ior: FLOAT, top_albedo: COLOR, base_albedo: COLOR, coat_albedo: COLOR,
                 absorption_color: COLOR, absorption_radius: FLOAT, thickness: FLOAT) -> COLOR:
    """Rough albedo a layer reports for the inter-reflections of a coat above it, seen from inside its top's
    interface (the layer above applies that interface, surface_ior: albedo_under): the base's albedo under
    the top (coat_albedo: albedo_under's, a conductor's made relative to the top) through the top's
    absorption down and up, E tau_avg^2, tau_avg the cosine-weighted transmittance (diffuse_exchange at
    eta = 1), blended toward the bare base's albedo by coverage. A top without an interface (a conductor
    or diffuse top, which hides the base) gives 1 - (1 - topMix E_top)(1 - E_base)."""
    m = o.let("m", o.clamp(top_mix, 0.0, 1.0))
    x = o.max(thickness, 0.0) / o.max(absorption_radius, 1e-6)
    tau_avg, _r, _e = diffuse_exchange(o, 1.0, absorption_color, x)
    through = o.mix(base_albedo, coat_albedo * tau_avg * tau_avg, m)
    hides = 1.0 - (1.0 - m * top_albedo) * (1.0 - base_albedo)
    return o.select(o.gt(o.abs(top_ior - 1.0), ETA_EPS), through, hides)


# -- a base seen through a coat (Rough and Smooth Coating) -----------------------------------------


@formula
def shading_normal(o, normal_input: VECTOR, geometric_normal: VECTOR) -> VECTOR:
    """A material's Normal input, or the surface's shading normal when it is not connected ((0,0,0))."""
    return o.select(_connected(o, normal_input), o.normalize(normal_input), geometric_normal)


@formula
def seen_alpha(o, roughness: FLOAT, roughness_floor: FLOAT, view_eta: FLOAT) -> FLOAT:
    """Lobe widening seen through a coat of relative IOR view_eta: near the normal Snell's law scales
    angles by eta, and a reflection inside, theta_o' = 2h - theta_i', leaves at 2 eta h - theta_i:
    the facet slopes seen from outside are eta times steeper, alpha_seen = eta alpha; then the
    roughness floor, and at most 1."""
    a = alpha(o, roughness) * o.max(view_eta, 1.0)
    return o.clamp(o.max(a, alpha(o, roughness_floor)), 1e-6, 1.0)


@formula
def seen_normal(o, base_normal: VECTOR, geometric_normal: VECTOR, view_eta: FLOAT, above_normal: VECTOR) -> VECTOR:
    """Distortion by a bumpy coat: to first order a tilt d of the interface tilts the refracted rays
    by (1 - 1/eta) d, as if the base's normal were tilted so. Unchanged without a coat or a bump."""
    tilted = o.normalize(base_normal + (1.0 - 1.0 / o.max(view_eta, 1.0)) *
                         (o.normalize(above_normal) - geometric_normal))
    bumpy = _connected(o, above_normal)
    coated = o.gt(view_eta, 1.0 + ETA_EPS)
    return o.select(coated, o.select(bumpy, tilted, base_normal), base_normal)


@formula
def fresnel_conductor(o, cos_i: FLOAT, n: COLOR, k: COLOR) -> COLOR:
    """Unpolarised Fresnel reflectance of a conductor of complex IOR n + ik relative to the medium
    above, exact (Born & Wolf 14.4.1; pbrt-v4's FrComplex): with sqrt(eta^2 - sin^2) = u + iv,
        R_s = |cos - (u + iv)|^2 / |cos + (u + iv)|^2,
        R_p = |eta^2 cos - (u + iv)|^2 / |eta^2 cos + (u + iv)|^2,  eta^2 = n^2 - k^2 + 2ink.
    (The common closed form that assumes n^2 + k^2 >> 1 is off by 0.02 for gold's blue under a coat,
    where n, k are divided by the coat's IOR: n 0.62, k 0.80 at IOR 2.2.)"""
    c = o.let("c", o.clamp(cos_i, 0.0, 1.0))
    re = o.let("re", n * n - k * k)  # Re(eta^2)
    im = o.let("im", 2.0 * n * k)  # Im(eta^2)
    a = o.let("a", re - (1.0 - c * c))
    t = o.let("t", o.sqrt(a * a + im * im))
    # u^2 = (t + a) / 2, v^2 = (t - a) / 2; the one that cancels is taken as im^2 / (4 u^2) instead
    positive = o.positive(a)
    im2 = o.let("im2", 0.5 * im * im)
    u2 = o.let("u2", o.select(positive, 0.5 * (t + a), im2 / o.max(t - a, 1e-30)))
    v2 = o.let("v2", o.select(positive, im2 / o.max(t + a, 1e-30), 0.5 * (t - a)))
    u = o.let("u", o.sqrt(u2))
    v = o.let("v", o.sqrt(v2))
    rs = ((c - u) * (c - u) + v2) / o.max((c + u) * (c + u) + v2, 1e-12)
    p_re = o.let("p_re", re * c)
    p_im = o.let("p_im", im * c)
    rp = ((p_re - u) * (p_re - u) + (p_im - v) * (p_im - v)) / o.max((p_re + u) * (p_re + u) + (p_im + v) * (p_im + v),
                                                                    1e-12)
    return 0.5 * (rs + rp)


@formula(outputs=("n", "k"))
def conductor_under(o, n: COLOR, k: COLOR, outside_ior: FLOAT) -> (COLOR, COLOR):
    """A conductor's n, k relative to the medium above it (pbrt-v4's CoatedConductor divides by the
    interface's eta)."""
    eta = o.max(outside_ior, 1e-4)
    return o.max(n, 1e-4) / eta, o.max(k, 0.0) / eta


@formula
def seen_fresnel_conductor(o, cos_o: FLOAT, view_eta: FLOAT, n: COLOR, k: COLOR) -> COLOR:
    """The conductor closure evaluates its Fresnel at the outside angle; under a coat the light meets
    the base at the refracted one: the factor F(cos_t) / F(cos_o) (1 without a coat)."""
    f = fresnel_conductor(o, cos_o, n, k)
    ft = fresnel_conductor(o, refracted_cos(o, cos_o, view_eta), n, k)
    ratio = o.clamp(ft / o.max(f, 1e-4), 0.0, 1.0)
    return o.select(o.gt(view_eta, 1.0 + ETA_EPS), ratio, o.color(1.0))


# The Fresnel a microfacet closure applies over its lobe, as F at one cosine, sqrt((cos_o^2 + s) / (1 + s)) (1 - t),
# s = s1 alpha^p1, t = t1 alpha^p2: (s1, p1, t1, p2) fitted in lab/lama_lab/ggx_albedo.py to the lobe's average,
# for a conductor (gold and copper under coats of IOR 1.5-3) and a dielectric (relative IOR 1.2-2): a dielectric's
# Fresnel rises later and more steeply toward grazing, so it takes its own constants (the conductor's are 0.11 off
# it on average, relatively). tests/test_ggx_albedo.py checks both are current.
LOBE_FRESNEL_FIT = (1.3327, 1.5066, 0.1196, 0.7297)
LOBE_FRESNEL_FIT_DIELECTRIC = (0.6521, 1.3202, 0.1082, 0.5491)


def _lobe_cos(o, cos_o, alpha, fit):
    s1, p1, t1, p2 = fit
    a = o.max(alpha, 1e-6)
    s = o.let("s", s1 * o.pow(a, p1))
    c = o.clamp(cos_o, 0.0, 1.0)
    return o.sqrt((c * c + s) / (1.0 + s)) * (1.0 - t1 * o.pow(a, p2))


@formula
def lobe_fresnel_cos(o, cos_o: FLOAT, alpha: FLOAT) -> FLOAT:
    """The cosine at which a conductor's Fresnel equals what Cycles' GGX conductor closure (alpha) applies at a view
    cos_o: it takes F(h . wi) at each visible facet, so a wide lobe seen at the normal meets the light further from
    it, seen at grazing nearer to it (alpha 0.4: about 0.94 at normal view, 0.48 at cos_o 0.1). LOBE_FRESNEL_FIT: the
    Fresnel there within 0.0035 of the lobe's average on average, 0.027 at most (0.054 and 0.52 at cos_o itself)."""
    return _lobe_cos(o, cos_o, alpha, LOBE_FRESNEL_FIT)


@formula
def lobe_fresnel_cos_dielectric(o, cos_o: FLOAT, alpha: FLOAT) -> FLOAT:
    """lobe_fresnel_cos for a dielectric's reflection (LOBE_FRESNEL_FIT_DIELECTRIC): the Fresnel there within 3 % of
    the lobe's average on average (F at cos_o itself is 0.12 off on average, several times the average at grazing)."""
    return _lobe_cos(o, cos_o, alpha, LOBE_FRESNEL_FIT_DIELECTRIC)


@formula
def drawn_fresnel(o, cos_o: FLOAT, view_eta: FLOAT, alpha: FLOAT, n: COLOR, k: COLOR) -> COLOR:
    """The factor that makes a conductor lobe drawn at alpha under a coat apply the Fresnel at the view,
    F(cos_o) / F(lobe_fresnel_cos): seen_fresnel_conductor divides that Fresnel out for the one at the refracted
    angle, but the closure applies its lobe's average, which the drawn widening (seen_alpha, trapped_alpha) moves.
    Without a coat 1: the base is Cycles' own closure. (Rough gold under smooth clear coats of IOR 1.5-3 was 0.011-0.019
    too dark at 75-85 degrees against the walk without it, 0.001-0.007 with it; tests/test_ggx_albedo.py test_06 shows
    Cycles' closure doing so.)"""
    f = fresnel_conductor(o, o.clamp(cos_o, 1e-4, 1.0), n, k)
    lobe = fresnel_conductor(o, lobe_fresnel_cos(o, cos_o, alpha), n, k)
    return o.select(o.gt(view_eta, 1.0 + ETA_EPS), f / o.max(lobe, 1e-4), o.color(1.0))


# A rough coat's facets that lean toward the view refract its light further from the normal (rough_refracted_cos);
# over a less dense base those beyond tan t* send it past the base's critical angle, where it reflects whole
# (tir_share). The in-plane slope marginal of the visible facets gives the share in closed form; TIR_SHARE_ALPHA
# scales the coat's alpha for the facets' tilts across the plane, which turn the light away from the normal too:
# fitted (lab/lama_lab/rough_path.py) to a sampling of the refraction (coats of IOR 1.3-3 over bases of 1.33-1.7,
# roughness 0.1-0.8, views 0-85 degrees), within 0.016 on average, 0.25 at most.
TIR_SHARE_ALPHA = 1.202


@formula
def tir_share(o, cos_o: FLOAT, view_eta: FLOAT, ior_ratio: FLOAT, scatter_floor: FLOAT) -> FLOAT:
    """Of the light a rough coat (relative IOR view_eta to the medium above it) refracts from a view at cos_o onto a
    base of IOR ior_ratio times the coat's (below 1: a glass under a denser coat), the share that meets the base
    beyond its critical angle and is totally reflected. A facet tilted toward the view by t refracts the light to
    theta' + t from the normal, theta' = asin(sin(theta_o - t) / eta), which reaches the base's critical angle
    (sin = ior_ratio) at tan t* = (n_b - sin theta_o) / (sqrt(eta^2 - n_b^2) - cos theta_o), n_b = ior_ratio eta;
    of the visible facets (the in-plane slope marginal of GGX, weighted by cos theta_o + u sin theta_o) those
    beyond it: (c G(u*) + S H(u*)) / (c G(-c/S) + S H(-c/S)), G(u) = (1 - u / sqrt(a^2 + u^2)) / 2,
    H(u) = a^2 / (2 sqrt(a^2 + u^2)), a = TIR_SHARE_ALPHA alpha. The coat's roughness is the one its scatter floor
    stands for (refraction_roughness inverted; both coating modes hand their base that floor, scatter_floor, whether
    or not they draw it rougher). 0 over a base as dense as the coat or denser, without a coat and under a smooth
    one."""
    e = o.let("e", o.max(view_eta, 1.0))
    n_b = o.let("n_b", o.max(ior_ratio, 0.0) * e)
    r = o.clamp(scatter_floor / o.max(_floor_ratio(o, e), 1e-3), 0.0, 1.0)
    a = o.let("a", TIR_SHARE_ALPHA * r * r)
    a2 = o.let("a2", a * a)
    c = o.let("c", o.clamp(cos_o, 0.0, 1.0))
    S = o.let("S", o.sqrt((1.0 - c) * (1.0 + c)))
    u = o.let("u", o.max(n_b - S, 0.0) / o.max(o.sqrt(o.max(e * e - n_b * n_b, 0.0)) - c, 1e-4))
    q = o.let("q", o.sqrt(a2 + u * u))
    beyond = c * 0.5 * (1.0 - u / o.max(q, 1e-12)) + S * a2 / (2.0 * o.max(q, 1e-12))
    w = o.let("w", o.sqrt(a2 * S * S + c * c + 1e-12))
    visible = 0.5 * c * (1.0 + c / w) + a2 * S / (2.0 * w)
    share = o.clamp(beyond / o.max(visible, 1e-9), 0.0, 1.0)
    return o.select(o.gt(e, 1.0 + ETA_EPS) * o.lt(ior_ratio, 1.0) * o.gt(a, 0.0), share, 0.0)


@formula
def seen_fresnel_dielectric(o, cos_o: FLOAT, view_eta: FLOAT, eta: FLOAT, alpha: FLOAT, tir: FLOAT,
                            beyond_tint: COLOR) -> COLOR:
    """As seen_fresnel_conductor, for a dielectric base of relative IOR eta whose closure is drawn at alpha, in one
    ratio: the Fresnel at the refracted angle over the one its drawn lobe applies, its lobe's average
    (lobe_fresnel_cos_dielectric; as drawn_fresnel for a conductor); of the light a rough coat sends beyond the base's
    critical angle (tir = tir_share) all is reflected, F_t + tir (1 - F_t) beyond_tint: that light runs beyond the
    coat's escape cone and leaves as the coat's trapped light does (beyond_tint, the layer's, over the coat_tint the
    whole closure carries: the first reflection's; leaving as it, the glass bases under 0.6-rough coats of IOR 2.2-3
    came out up to 0.10 too bright at grazing). 1 without a coat or where it is no interface. (The view's Fresnel as
    the divisor left the albedo check's glass bases 0.0106 and rough glass 0.0122 from the walk, too dark at
    grazing.)"""
    t = fresnel_dielectric(o, refracted_cos(o, cos_o, view_eta), eta)
    t = o.fma(o.clamp(tir, 0.0, 1.0) * o.max(beyond_tint, 0.0), 1.0 - t, t)
    lobe = fresnel_dielectric(o, lobe_fresnel_cos_dielectric(o, cos_o, alpha), eta)
    interface = o.gt(o.abs(eta - 1.0), 1e-6)
    return o.select(o.gt(view_eta, 1.0 + ETA_EPS) * interface, t / o.max(lobe, 1e-4), 1.0)


# -- what the bundle tells a layer about a material -----------------------------------------------------


@formula
def conductor_albedo(o, n: COLOR, k: COLOR, tint: COLOR) -> COLOR:
    """Normal-incidence reflectance tint ((n-1)^2 + k^2) / ((n+1)^2 + k^2): the conductor's albedo
    estimate for the inter-reflection under a coat."""
    num = (n - 1.0) * (n - 1.0) + k * k
    return o.clamp(tint, 0.0, 1.0) * num / o.max((n + 1.0) * (n + 1.0) + k * k, 1e-6)


# 3-point Gauss-Legendre nodes and weights on [-1, 1].
_GL3_X = (-0.7745966692414834, 0.0, 0.7745966692414834)
_GL3_W = (0.5555555555555556, 0.8888888888888888, 0.5555555555555556)


@formula(outputs=("cone", "beyond"))
def conductor_fresnel_averages(o, n: COLOR, k: COLOR, mu_c: FLOAT) -> (COLOR, COLOR):
    """Cosine-weighted averages of a conductor's Fresnel (complex IOR n + ik relative to the medium above)
    over the directions inside a cone, mu in [mu_c, 1], and beyond it, mu in [0, mu_c]: 3-point
    Gauss-Legendre on each (the light a coat returns to its base: within the escape cone, returned by the
    coat's Fresnel; beyond it, totally reflected)."""
    cone = beyond = o.color(0.0)
    for i in range(3):
        s = 0.5 * (_GL3_X[i] + 1.0)
        # on [mu_c, 1]: sum w m F(m) / (1 + mu_c), m = mu_c + (1 - mu_c) s; on [0, mu_c]: sum w s F(mu_c s)
        m = o.let(f"m{i}", o.fma(1.0 - mu_c, s, mu_c))
        cone = o.let("cone", cone + _GL3_W[i] * m * fresnel_conductor(o, m, n, k))
        beyond = o.let("beyond", beyond + (_GL3_W[i] * s) * fresnel_conductor(o, mu_c * s, n, k))
    return cone / (1.0 + mu_c), beyond


@formula(outputs=("returned", "trapped"))
def conductor_albedos(o, n: COLOR, k: COLOR, eta: FLOAT) -> (COLOR, COLOR):
    """A conductor's albedos (complex IOR n + ik relative to the coat above it) under a coat of relative IOR eta:
    its Fresnel averaged over the escape cone (mu in [mu_c, 1], mu_c = sqrt(1 - 1 / eta^2)), for the light the
    coat's Fresnel returns (it comes back down inside the cone), and over the directions beyond it, for the light
    the coat traps. (The hemisphere's average, used for the returned light before, put smooth gold under smooth
    clear coats of IOR 2.2 / 3 at 0.0041 / 0.0080 from the walk; the cone's at 0.0008 / 0.0009.)"""
    mu_c = o.let("mu_c", critical_cos(o, eta))
    return conductor_fresnel_averages(o, n, k, mu_c)


@formula(outputs=("returned", "trapped"))
def dielectric_albedos(o, eta_b: FLOAT, eta: FLOAT) -> (FLOAT, FLOAT):
    """A smooth dielectric base's albedos (its IOR relative to the coat above it, eta_b, below 1 under a denser
    coat) under a coat of relative IOR eta: its Fresnel averaged, cosine-weighted, over the escape cone
    (mu in [mu_c, 1]), for the light the coat's Fresnel returns (that light comes back down inside the cone), and
    beyond it (mu < mu_c), for the light the coat traps. Under a denser coat the base totally reflects the light
    beyond its own critical cosine mu_t = sqrt(1 - eta_b^2) (< mu_c: glass under IOR 3 reflects 87 % of the
    trapped light, where its albedo in air is 4 %), and its Fresnel has a square-root kink there: both averages
    are taken in s with mu = mu_t + (1 - mu_t) s^2 (cone) and mu = mu_t + (mu_c - mu_t) s^2 (beyond), which
    removes it. F = 1 below mu_t; 3-point Gauss-Legendre on [mu_t, mu_c], the midpoint in s on the cone: four
    Fresnel evaluations (each costs every layer's graph ~25 nodes to build), within 0.008 of the integral for
    coats of IOR 1.3-3 over bases of IOR 1.05-3 (tests/test_trapped.py test_06b)."""
    mu_c = o.let("mu_c", critical_cos(o, eta))
    mu_t = o.let("mu_t", o.min(o.sqrt(o.max((1.0 - eta_b) * (1.0 + eta_b), 0.0)), mu_c))
    span = o.let("span", mu_c - mu_t)
    beyond = mu_t * mu_t  # the cosine-weighted share below mu_t, where F = 1
    for i in range(3):
        s = 0.5 * (_GL3_X[i] + 1.0)
        m = o.let(f"mb{i}", o.fma(span, s * s, mu_t))
        beyond = o.let("beyond", beyond + (_GL3_W[i] * 2.0 * s) * span * m * fresnel_dielectric(o, m, eta_b))
    up = o.let("up", 1.0 - mu_t)
    a = o.let("a", o.sqrt(span / o.max(up, 1e-12)))  # s at the cone's edge
    s_m = o.let("s_m", 0.5 * (1.0 + a))
    m = o.let("mc", o.fma(up, s_m * s_m, mu_t))
    # cosine-weighted averages: the cone's integral over its measure (1 - mu_c^2) / 2; beyond's over mu_c^2 / 2
    cone = o.let("cone", (1.0 - a) * 4.0 * up * s_m * m * fresnel_dielectric(o, m, eta_b) /
                 o.max((1.0 - mu_c) * (1.0 + mu_c), 1e-12))
    return cone, beyond / o.max(mu_c * mu_c, 1e-12)


@formula(outputs=("returned", "trapped"))
def albedo_under(o, albedo: COLOR, conductor_n: COLOR, conductor_k: COLOR, surface_ior: FLOAT,
                 interior_ior: FLOAT, ior: FLOAT) -> (COLOR, COLOR):
    """The albedos a coat of absolute IOR ``ior`` (under air) sees its base with in the inter-reflections
    (coating_weight's E): for the light the coat's Fresnel returns, and for the light it traps by total
    internal reflection, which meets the base beyond the escape cone (mu < mu_c = sqrt(1 - 1 / ior^2)
    inside).
      A conductor (conductor_n > 0: its complex IOR in vacuum): conductor_albedos relative to the coat, the
      average of its Fresnel over the escape cone and beyond it, times its tint (recovered from the albedo in
      air, tint F0). A metal under a dense coat reflects less near the normal and more, and whiter, toward
      grazing (gold's blue under IOR 1.5: F0 0.28, 0.35 over the hemisphere, 0.41 beyond the cone).
      A layer (surface_ior > 1: its top's IOR; its albedo is seen from inside that top, layer_albedo):
      its top's interface, relative IOR eta to the coat, over that albedo A as a diffuse exchange:
      F_avg + (1 - F_avg) e A / (1 - A (1 - e)), e = (1 - F_avg) / eta^2 the share of diffuse light
      inside that leaves (both returned and trapped).
      A dielectric (interior_ior > 1: its IOR in vacuum, the bundle's ior): dielectric_albedos relative to the
      coat, times its tint (recovered as the conductor's, tint F0). Under a denser coat it totally reflects
      most of the trapped light.
      Any other material's albedo is used as it is."""
    n_rel = o.let("n_rel", conductor_n / o.max(ior, 1e-4))
    k_rel = o.let("k_rel", conductor_k / o.max(ior, 1e-4))
    tint = o.clamp(albedo / o.max(conductor_albedo(o, conductor_n, conductor_k, o.color(1.0)), 1e-6), 0.0, 1.0)
    e = o.max(ior, 1.0)
    cone, beyond = conductor_albedos(o, n_rel, k_rel, e)
    eta = o.let("eta_s", relative_ior(o, o.max(surface_ior, 1.0), e))
    f_avg = o.let("f_avg", fresnel_average(o, eta))
    leave = o.let("leave", (1.0 - f_avg) / (eta * eta))
    a = o.clamp(albedo, 0.0, 1.0)
    layer = f_avg + (1.0 - f_avg) * leave * a / o.max(1.0 - a * (1.0 - leave), 1e-6)
    d_tint = o.let("d_tint", o.clamp(albedo / o.max(dielectric_albedo(o, interior_ior, o.color(1.0)), 1e-6), 0.0, 1.0))
    d_returned, d_trapped = dielectric_albedos(o, interior_ior / o.max(ior, 1e-4), e)
    dielectric = o.gt(interior_ior, 1.0 + ETA_EPS) * o.gt(ior, 1.0 + ETA_EPS)  # without a coat: its albedo
    layered = o.gt(surface_ior, 1.0 + ETA_EPS)
    returned = o.select(layered, layer, o.select(dielectric, d_tint * d_returned, albedo))
    trapped = o.select(layered, layer, o.select(dielectric, d_tint * d_trapped, albedo))
    conductor = o.gt(o.max_channel(conductor_n), 0.0)
    return o.select(conductor, tint * cone, returned), o.select(conductor, tint * beyond, trapped)


def _normal_reflectance(o, ior):
    """((ior - 1) / (ior + 1))^2: a smooth dielectric's Fresnel at normal incidence, F0."""
    r = o.let("r0", (ior - 1.0) / (ior + 1.0))
    return r * r


@formula
def dielectric_albedo(o, ior: FLOAT, reflection_tint: COLOR) -> COLOR:
    """Normal-incidence reflectance of a dielectric, tint ((ior - 1) / (ior + 1))^2."""
    return o.clamp(reflection_tint, 0.0, 1.0) * _normal_reflectance(o, ior)


@formula(outputs=("color", "density"))
def absorption_volume(o, absorption_color: COLOR, absorption_radius: FLOAT) -> (COLOR, FLOAT):
    """Volume Absorption inputs for a Lama Dielectric's interior: sigma_a = -ln(absorptionColor) /
    absorptionRadius per channel (a unit of absorptionRadius leaves exactly absorptionColor). Cycles'
    Volume Absorption has sigma_a = density (1 - color), so the density carries the largest channel
    and the colour the ratios."""
    sigma = o.let("sigma", -o.log(o.max(absorption_color, 1e-6)) / o.max(absorption_radius, 1e-6))
    density = o.let("density", o.max_channel(sigma))
    return 1.0 - sigma / o.max(density, 1e-9), density


# -- the native implementation (Blender's own BSDF nodes: Cycles SVM, every GPU, EEVEE) -------------------
# A native BSDF node takes a colour but cannot be multiplied by one afterwards, and has no layer():
# what these compute goes into BSDF colour inputs and Mix Shader factors.


@formula
def mean_channel(o, c: COLOR) -> FLOAT:
    """The grey a colour weight becomes where only a grey weight can be applied (an opaque shader)."""
    return o.channel_sum(c) * (1.0 / 3.0)


@formula(outputs=("color", "approximate"))
def native_conductor(o, cos_o: FLOAT, view_eta: FLOAT, n: COLOR, k: COLOR, tint: COLOR, coat_tint: COLOR,
                     coated: FLOAT) -> (COLOR, FLOAT):
    """A conductor under a coat (or tinted): a glossy lobe whose colour is the conductor's Fresnel at
    the refracted view angle times the tints -- Schlick's form from its normal-incidence reflectance,
    which under a coat is all but exact (the refracted cosine never nears grazing: (1 - cos_t)^5 <
    0.002 inside IOR 1.5). approximate = 1 then; 0 where Cycles' conductor closure is exact (no coat,
    no tint)."""
    f0 = conductor_albedo(o, n, k, o.color(1.0))
    m = o.let("m", 1.0 - refracted_cos(o, cos_o, view_eta))
    m2 = o.let("m2", m * m)
    f = o.fma(1.0 - f0, m2 * m2 * m, f0)
    t = o.clamp(tint, 0.0, 1.0)
    tinted = o.gt(3.0 - o.channel_sum(t), 1e-6)
    return t * coat_tint * f, o.max(o.clamp(coated, 0.0, 1.0), tinted)


@formula
def native_seen_alpha(o, seen_alpha: FLOAT, share: COLOR) -> FLOAT:
    """The native conductor's one lobe under a coat: its alpha moved toward the trapped light's
    (trapped_alpha) by the mean trapped share -- a second closure would cost every native render and
    EEVEE's closure budget; the OSL implementation emits both lobes."""
    return o.mix(seen_alpha, trapped_alpha(o, seen_alpha), mean_channel(o, share))


# The rough dielectric top's reflection albedo, F(sqrt(c^2 + (1 - c^2) u^2), eta) / (1 + v1 a^q), u = u1 a^p1 / (1 +
# u2 a^p2): (u1, p1, u2, p2, v1, q) fitted (lab/lama_lab/top_albedo.py) to the random walk over black, IOR 1.05-3,
# roughness 0-1, views 0-89 degrees.
TOP_ALBEDO_FIT = (1.1385, 0.8241, 2.2899, 1.5828, 0.8546, 1.6558)


def _top_shift(o, a):
    """top_albedo's (u, divisor) at the top's alpha a (TOP_ALBEDO_FIT): constants for a constant roughness."""
    u1, p1, u2, p2, v1, q = TOP_ALBEDO_FIT
    return o.let("u", u1 * o.pow(a, p1) / (1.0 + u2 * o.pow(a, p2))), 1.0 + v1 * o.pow(a, q)


def _top_fresnel(o, cos_o, eta, u):
    """The smooth Fresnel at top_albedo's shifted cosine sqrt(c^2 + (1 - c^2) u^2): c at normal view, u at grazing."""
    c = o.let("c_top", o.clamp(cos_o, 0.0, 1.0))
    c2 = o.let("c2_top", c * c)
    return fresnel_dielectric(o, o.sqrt(o.fma(1.0 - c2, u * u, c2)), eta)


@formula
def top_albedo(o, cos_o: FLOAT, eta: FLOAT, roughness: FLOAT) -> FLOAT:
    """Directional albedo of a rough dielectric top's reflection (what Cycles' layer() takes from its
    LUT): the smooth Fresnel at a cosine moved toward the normal, sqrt(c^2 + (1 - c^2) u^2), over 1 + v1 alpha^q
    (TOP_ALBEDO_FIT; u and the divisor depend on the roughness alone, so for a constant one the mix costs what the
    smooth Fresnel does and a few nodes). Rough facets face a grazing view more squarely -- the visible facets'
    tilt adds to the view's in quadrature, so the shift grows toward grazing -- and the roughest lose light into the
    interior by multiple scattering. Against the random walk over black (IOR 1.05-3, roughness 0-1): 0.0044 off on
    average at 0-85 degrees, 0.064 at most (at roughness 1 under IOR 3); the linear shift c + (1 - c) u before,
    0.0061, too dark by 0.02-0.03 at 65-80 degrees and too bright by 0.02 at 85 under roughness 0.2-0.45, where it
    rose too steeply (docs/NOTES.md); exactly the smooth Fresnel at roughness 0."""
    u, divisor = _top_shift(o, _bare_alpha(o, roughness))  # 0 and 1 at roughness 0
    return _top_fresnel(o, cos_o, eta, u) / divisor  # in [0, 1]: F is, u, a >= 0


# forward_share's (1 - alpha)^FORWARD_SPREAD, what a rougher coat's spread leaves beyond the escape cone, chosen on
# the albedo check among 0, 1 and 2 (docs/NOTES.md; through the chain, lab/lama_lab/escape_chain.py, on the stored
# grid of metals under rough coats and the reference table's, they are within 0.0004), and its (eta - 1) /
# FORWARD_ETA (at most 1), how far beyond the cone's edge the forward light lies, fitted through the chain with
# SCATTER_INSIDE (escape_chain.fit_rough).
FORWARD_SPREAD = 1.0
FORWARD_ETA = 0.377


@formula
def forward_share(o, fresnel_o: FLOAT, eta: FLOAT, roughness: FLOAT) -> FLOAT:
    """Share of the light a rough top of relative IOR eta >= 1 lets in (1 - A) that enters beyond what a smooth one
    would because its facets face the view more squarely: (F - F')+ / (1 - A), fresnel_o = F = F(cos_o, eta), F' the
    Fresnel at a cosine shifted toward the normal by top_albedo's u and A = F' / its divisor. Toward grazing those
    facets lean toward the view and refract the light forward, far from the normal, so that the base's reflection of
    it lies beyond the coat's escape cone and leaves as trapped light (coating_weight). Times (1 - alpha)^
    FORWARD_SPREAD, what a rougher coat's spread leaves beyond, and min((eta - 1) / FORWARD_ETA, 1): under a coat of
    low IOR the cone's edge is near grazing and the forward light just beyond it, where the coat's slopes let it out
    about as readily as from within (the trapped light's per-bounce escape does not follow that edge). F' is the
    linear shift c + (1 - c) u's, with the rise from F0 scaled as that shift scales Schlick's, F0 + (F - F0)(1 -
    u)^5: linear in F, so for a constant IOR and roughness it costs a few nodes and no second Fresnel. Through the
    chain (escape_chain's rough grid / the reference table's rough coats, before SCATTER_INSIDE) it was the better:
    0.0108 / 0.0130, where top_albedo's own quadrature shift, exact, gave 0.0112 / 0.0138 and needs a second
    Fresnel. 0 for a smooth top, at IOR 1 and at normal view."""
    e = o.max(eta, 1.0)
    a = o.let("a", _bare_alpha(o, roughness))
    u, divisor = _top_shift(o, a)
    s5 = o.let("s5", o.pow(1.0 - u, 5.0))
    f0 = o.let("f0", _normal_reflectance(o, e))
    # with rise = F - F0: F - F' = (1 - s5) rise and 1 - A = 1 - (F0 + s5 rise) / divisor, the constants grouped so
    # that a constant IOR and roughness leave 7 nodes on the view (fresnel_o is a Fresnel, within [0, 1])
    rise = o.let("rise", fresnel_o - f0)
    scale = (1.0 - s5) * o.pow(1.0 - a, FORWARD_SPREAD) * o.clamp((e - 1.0) / FORWARD_ETA, 0.0, 1.0)
    let_in = (1.0 - f0 / divisor) - rise * (s5 / divisor)
    return o.clamp(rise * scale, 0.0, 1.0) / o.max(let_in, 1e-6)


@formula(outputs=("color", "fac"))
def native_dielectric_top(o, cos_o: FLOAT, eta: FLOAT, roughness: FLOAT, reflection_tint: COLOR, coat_tint: COLOR,
                          top_weight: FLOAT) -> (COLOR, FLOAT):
    """A dielectric top as a Fresnel mix: (1 - fac) below + fac glossy(color). fac = topMix x the
    top's albedo x its largest tint channel -- Cycles' layer() dims the base by the largest channel
    too -- and the glossy lobe carries the tint's hue and the coats above. eta =
    relative_ior(ior, outside_ior)."""
    t = o.clamp(reflection_tint, 0.0, 1.0)
    m = o.let("m", o.max_channel(t))
    fac = o.clamp(top_weight, 0.0, 1.0) * top_albedo(o, cos_o, eta, roughness) * m
    return t / o.max(m, 1e-6) * coat_tint, fac


@formula
def glass_eta(o, ior: FLOAT, outside_ior: FLOAT, view_eta: FLOAT) -> FLOAT:
    """The IOR a standalone dielectric's closure gets: relative to the medium above. Seen through a coat
    (view_eta > 1) the closure is evaluated at the outside angle, where a ratio below 1 would put it in
    total internal reflection that light refracted into the coat never reaches (a 1.5 glass under a 2.2
    coat: beyond 43 degrees outside, while inside the coat no ray is steeper than 27): then the ratio is
    inverted, as relative_ior does (the same Fresnel at the angle on the other side). Under real glass
    (view_eta 1: the ground truth's shells, where the renderer refracts) the ratio is kept."""
    raw = ior / o.max(outside_ior, 1e-4)
    return o.select(o.gt(view_eta, 1.0 + ETA_EPS), relative_ior(o, ior, outside_ior), raw)


@formula(outputs=("color", "eta"))
def native_glass(o, ior: FLOAT, outside_ior: FLOAT, view_eta: FLOAT, transmission_tint: COLOR,
                 coat_tint: COLOR) -> (COLOR, FLOAT):
    """A standalone dielectric as Blender's Glass BSDF: one colour for both lobes (the transmission
    tint, and the coats above), the IOR as glass_eta gives it."""
    return o.clamp(transmission_tint, 0.0, 1.0) * coat_tint, glass_eta(o, ior, outside_ior, view_eta)
