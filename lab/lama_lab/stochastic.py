"""A second, independent truth: a stochastic layered BSDF of a flat slab (numpy only, bpy-free).

The position-free random walk of Guo et al. 2018 ("Position-Free Monte Carlo Simulation for Arbitrary
Layered BSDFs") as pbrt-v4's ``LayeredBxDF`` runs it, generalised to a stack of coats: a flat, infinite
slab has no lateral structure, so a path is only (which boundary it is about to hit, its direction, its
RGB weight). Between boundaries a layer's medium absorbs and does not scatter (Lama's thin-layer
assumptions, ``docs/physics.md`` §1): crossing layer j at cosine mu multiplies the weight by
``c_j^(d_j / (R_j mu))``. Rough interfaces are multiple-scattering GGX microsurfaces (Heitz, Hanika,
d'Eon, Dachsbacher 2016, "Multiple-Scattering Microfacet BSDFs with the Smith Model"): each interaction
is itself a random walk over the microsurface's heights (uniform height distribution, GGX slopes), so a
rough dielectric reflects plus transmits exactly what arrives and a rough conductor loses energy only
to its Fresnel. ``multiple_scattering=False`` keeps each microsurface walk's first scattering only
(the classic single-scattering microfacet BSDF, height-correlated Smith G2), which loses energy.

Model (``Slab``): coats outermost first (``Coat``: IOR relative to vacuum, roughness r with GGX
alpha = r^2, absorption colour and radius, thickness), over a base: ``Lambert`` (RGB albedo),
``Conductor`` (n, k in vacuum terms: under a coat of IOR n_c the interface sees n / n_c, k / n_c) or
``Black`` (opaque, absorbs all). Outside is vacuum. An interface whose relative IOR is within
``ETA_EPS`` of 1 is no interface (no reflection, no refraction, no roughening); one with alpha at most
``SMOOTH_ALPHA`` (Lama's alpha floor) is a mirror / smooth refractor.

Estimators (every random number from ``numpy.random.Generator(PCG64)`` seeded by the caller: results are
deterministic for a given seed, path count and arguments):

* ``albedo``: a random walk from the view direction with energy weights (analogue choices between
  reflection and refraction by Fresnel inside the slab, a conductor's Fresnel and a Lambertian's albedo
  multiply the weight, absorption multiplies it, Russian roulette below ``RR_WEIGHT``); at a smooth top
  the branch that leaves (the mirror reflection on the way in, the transmission on the way out) is
  scored by its expectation and the path walks on with the rest of its weight (no Bernoulli noise from
  the top's Fresnel); a rough top is entered by ``TOP_SPLIT`` microsurface walks, the reflected share
  scored, one entering walk continued with the entering share. The directional albedo is the mean
  weight that leaves the top per path, its standard error the sample standard deviation of the
  per-path totals / sqrt(paths).
* ``brdf_cos``: the same walk from omega_o with next-event estimation towards each omega_i (Heitz 2016's
  stochastic evaluation, extended through the stack): at every microfacet vertex (or Lambert bounce) of
  the first boundary from the top that is not a delta -- ``Stack.nee_boundary`` -- it adds the density of
  scattering towards the connecting direction, times the probability that the scattered ray escapes the
  microsurface (G1 at the vertex's height), times the exact transmission of the smooth interfaces above
  (inter-reflections between them included, absorption, and the solid-angle Jacobian
  cos(theta_i) / (n^2 cos(theta))). Every exiting path has exactly one last non-delta vertex, so the sum
  is unbiased for the density of leaving towards omega_i, which is f(omega_o, omega_i) cos(theta_i).
  Delta components (the mirror reflection of a smooth top, a stack of smooth interfaces over a smooth
  conductor) are not in the slice; their energy is in the albedo.

``albedo_grid`` evaluates many slabs at a few thousand paths per point (for other tests); each point's
seed is derived from its parameters, so a point gives the same numbers wherever it sits in a grid.
``reference_table()`` loads a precomputed grid (``reference_grid()``: diffuse, smooth and rough conductor
and dielectric bases, bare and under coats of IOR 1.1-3, roughness 0-0.6, clear or tinted, views
0-85 degrees; ``data/stochastic_albedo.npz``, written by ``python -m lama_lab.stochastic table`` with
addon/ and lab/ on the path, staleness-tested).

Usage::

    from lama_lab import stochastic as S
    slab = S.Slab((S.Coat(ior=1.6, roughness=0.3, absorption_color=(0.8, 0.5, 0.2), thickness=0.5),),
                  S.Conductor(n=(0.18, 0.42, 1.37), k=(3.42, 2.35, 1.77), roughness=0.3))
    a = S.albedo(slab, cos_o=[1.0, 0.5, 0.1], paths=20000, seed=0)       # a.mean, a.stderr: (3, 3)
    f = S.brdf_slice(slab, 30.0, [-60, -30, 0, 45], paths=20000)         # f cos(theta_i): (4, 3)
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from pathlib import Path

import numpy as np

from lama_lab import exact
from lama_layers.core.physics.formulas import ETA_EPS

SMOOTH_ALPHA = 1e-6  # alpha at or below this (Lama's floor, roughness 1e-3) is a delta interface
H_START = 2.0  # start height of a microsurface walk: above the uniform heights' support [-1, 1]
MAX_EVENTS = 2000  # boundary interactions per path before it is dropped (its weight counted as lost)
MAX_ORDER = 100  # microfacet scatterings per interface interaction before the path is dropped
RR_WEIGHT = 0.05  # Russian roulette below this largest channel weight (survival max / RR_WEIGHT)
BATCH = 1 << 14  # paths walked at once
TOP_SPLIT = 8  # microsurface walks per path entering a rough top (albedo only): variance x cost 1.4-3x lower
_INV_PI = 1.0 / np.pi


# -- the model ------------------------------------------------------------------------------------------


def _rgb(v):
    a = np.asarray(v, float) * np.ones(3)
    return tuple(float(x) for x in a)


@dataclasses.dataclass(frozen=True)
class Coat:
    """A dielectric layer: ``ior`` relative to vacuum, GGX alpha = ``roughness``^2 on its top interface,
    transmittance ``absorption_color^(L / absorption_radius)`` along a path of length L inside it."""

    ior: float = 1.5
    roughness: float = 0.0
    absorption_color: tuple = (1.0, 1.0, 1.0)
    absorption_radius: float = 1.0
    thickness: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "absorption_color", _rgb(self.absorption_color))
        for name in ("ior", "roughness", "absorption_radius", "thickness"):  # plain floats: reprs seed the grid
            object.__setattr__(self, name, float(getattr(self, name)))
        if self.ior <= 0 or self.absorption_radius <= 0 or self.thickness < 0 or not 0 <= self.roughness <= 1:
            raise ValueError(f"bad coat {self}")


@dataclasses.dataclass(frozen=True)
class Lambert:
    albedo: tuple = (1.0, 1.0, 1.0)

    def __post_init__(self):
        object.__setattr__(self, "albedo", _rgb(self.albedo))


@dataclasses.dataclass(frozen=True)
class Conductor:
    """A conductor of complex IOR n + ik (RGB, vacuum terms), GGX alpha = ``roughness``^2."""

    n: tuple = (0.18299, 0.42108, 1.37340)
    k: tuple = (3.42420, 2.34590, 1.77040)
    roughness: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "n", _rgb(self.n))
        object.__setattr__(self, "k", _rgb(self.k))
        object.__setattr__(self, "roughness", float(self.roughness))


@dataclasses.dataclass(frozen=True)
class Black:
    """An opaque base that absorbs everything (also: the inside of an infinitely thick dielectric)."""


def dielectric(ior=1.5, roughness=0.0) -> Coat:
    """A dielectric *base* as a layer: its interface as a coat of no thickness; put ``Black()`` under it
    (the light it transmits never comes back from an infinitely thick, or transmissive, object)."""
    return Coat(ior, roughness)


@dataclasses.dataclass(frozen=True)
class Slab:
    coats: tuple = ()
    base: object = Black()

    def __post_init__(self):
        object.__setattr__(self, "coats", tuple(self.coats))


@dataclasses.dataclass
class Estimate:
    """mean and stderr: shape (..., 3); paths per estimate; lost: mean weight dropped by the event caps."""

    mean: np.ndarray
    stderr: np.ndarray
    paths: int
    lost: float = 0.0
    seconds: float = 0.0
    integral: tuple | None = None  # brdf_cos with weights: (mean (3,), stderr (3,)) of sum_k weights_k value_k
    later: np.ndarray | None = None  # brdf_cos with split_base: what leaves after later base visits (K, 3)


def _alpha(roughness):
    r = min(max(float(roughness), 0.0), 1.0)
    return max(r * r, 1e-6)


@dataclasses.dataclass
class Stack:
    """A slab flattened for the walk. Boundary b < B is the top interface of coat b (between the medium
    above, IOR ``n_above[b]``, and coat b); boundary B = len(coats) is the base."""

    kind: list  # per interface: "pass" | "smooth" | "rough"
    eta: np.ndarray  # n_below / n_above per interface
    n_medium: np.ndarray  # IOR of coat j
    alpha: np.ndarray  # per interface
    log_c: np.ndarray  # (B, 3) ln(absorption colour), -inf for 0
    x: np.ndarray  # (B,) thickness / radius
    base: str  # "lambert" | "black" | "mirror" | "rough_conductor"
    albedo: np.ndarray
    n_rel: np.ndarray
    k_rel: np.ndarray
    base_alpha: float

    @property
    def B(self):
        return len(self.kind)

    @property
    def nee_boundary(self):
        """First boundary from the top whose scattering has a density (not a delta), or None."""
        for b, kind in enumerate(self.kind):
            if kind == "rough":
                return b
        return self.B if self.base in ("lambert", "rough_conductor") else None


def flatten(slab: Slab) -> Stack:
    kind, eta, alpha, n_med, log_c, x = [], [], [], [], [], []
    n_above = 1.0
    for coat in slab.coats:
        e = coat.ior / n_above
        a = _alpha(coat.roughness)
        kind.append("pass" if abs(e - 1.0) < ETA_EPS else ("smooth" if a <= SMOOTH_ALPHA else "rough"))
        eta.append(e)
        alpha.append(a)
        n_med.append(coat.ior)
        with np.errstate(divide="ignore"):
            log_c.append(np.log(np.clip(coat.absorption_color, 0.0, 1.0)))
        x.append(coat.thickness / coat.absorption_radius)
        n_above = coat.ior
    base = slab.base
    albedo = np.zeros(3)
    n_rel = k_rel = np.zeros(3)
    base_alpha = 1.0
    if isinstance(base, Lambert):
        kind_b, albedo = "lambert", np.clip(np.asarray(base.albedo), 0.0, 1.0)
    elif isinstance(base, Conductor):
        n_rel, k_rel = np.asarray(base.n) / n_above, np.asarray(base.k) / n_above
        base_alpha = _alpha(base.roughness)
        kind_b = "mirror" if base_alpha <= SMOOTH_ALPHA else "rough_conductor"
    elif isinstance(base, Black):
        kind_b = "black"
    else:
        raise TypeError(f"unknown base {base!r}")
    return Stack(kind, np.array(eta), np.array(n_med), np.array(alpha), np.array(log_c).reshape(-1, 3),
                 np.array(x), kind_b, albedo, n_rel, k_rel, base_alpha)


# -- vectors and the GGX microsurface ------------------------------------------------------------------


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


def _normalize(v):
    return v / np.sqrt(_dot(v, v))[..., None]


def _lambda(z, alpha):
    """Smith Lambda of isotropic GGX for a direction of cosine z, either hemisphere (Lambda(-w) = -1 - Lambda(w))."""
    z = np.where(np.abs(z) < 1e-12, 1e-12, z)
    return 0.5 * (np.sqrt(z * z + alpha * alpha * (1.0 - z * z)) / z - 1.0)


def _proj_area(z, alpha):
    """Projected area of the microsurface seen from cosine z, per unit geometric area ((1 + Lambda) z for z > 0)."""
    return 0.5 * (z + np.sqrt(z * z + alpha * alpha * (1.0 - z * z)))


def _ggx_d(mz, alpha):
    """GGX normal distribution of a unit normal with cosine mz (0 below the horizon)."""
    c2 = mz * mz
    d = 1.0 / (np.pi * alpha * alpha * (c2 + (1.0 - c2) / (alpha * alpha)) ** 2)
    return np.where(mz > 0, d, 0.0)


def _c1(h):
    return np.clip(0.5 * (h + 1.0), 0.0, 1.0)  # uniform heights on [-1, 1]: their CDF


def _inv_c1(u):
    return np.clip(2.0 * u - 1.0, -1.0, 1.0)


def _sample_height(z, h, u, alpha):
    """Height of the next intersection of a ray of cosine z leaving height h, or +inf when it escapes
    (Heitz 2016, Microsurface::sampleHeight, uniform heights)."""
    c1 = _c1(h)
    lam = _lambda(z, alpha)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore", under="ignore"):
        g1 = np.where(z > 0, c1 ** np.maximum(lam, 0.0), 0.0)
        hit = _inv_c1(c1 / (1.0 - u) ** (1.0 / lam))
    out = np.where(u > 1.0 - g1, np.inf, hit)
    out = np.where(z > 0.9999, np.inf, out)
    out = np.where(z < -0.9999, _inv_c1(u * c1), out)
    return np.where(np.abs(z) < 1e-4, h, out)


def _vndf(wi, alpha, u1, u2):
    """A GGX normal visible from wi (any direction with wi.z > -1): Dupuy & Benyoub 2023, spherical caps."""
    v = _normalize(wi * np.array([alpha, alpha, 1.0]))
    phi = 2.0 * np.pi * u1
    z = (1.0 - u2) * (1.0 + v[:, 2]) - v[:, 2]
    s = np.sqrt(np.clip(1.0 - z * z, 0.0, 1.0))
    h = np.stack([s * np.cos(phi) + v[:, 0], s * np.sin(phi) + v[:, 1], z + v[:, 2]], axis=-1)
    return _normalize(h * np.array([alpha, alpha, 1.0]))


def _fresnel(c, eta):
    """Unpolarised Fresnel reflectance for cosine c > 0 from the incident side, eta = n_t / n_i (any eta)."""
    t2 = 1.0 - (1.0 - c * c) / (eta * eta)
    ct = np.sqrt(np.maximum(t2, 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        rs = (c - eta * ct) / (c + eta * ct)
        rp = (eta * c - ct) / (eta * c + ct)
    return np.where(t2 > 0, 0.5 * (rs * rs + rp * rp), 1.0)


def _refract(wi, m, eta):
    """Refraction of wi (pointing away, on m's side) through normal m, eta = n_t / n_i (no TIR here)."""
    c = _dot(wi, m)[..., None]
    ct = -np.sqrt(np.maximum(1.0 - (1.0 - c * c) / (eta * eta)[..., None], 0.0))
    return _normalize(m * (c / eta[..., None] + ct) - wi / eta[..., None])


def _conductor_f(c, n, k):
    return exact.fresnel_conductor(np.clip(c, 0.0, 1.0), n, k)


# -- next-event estimation: the connection through the smooth interfaces above ---------------------------


@dataclasses.dataclass
class _Nee:
    u: np.ndarray  # (K, 3) directions, in the medium above the NEE boundary, pointing up
    s: np.ndarray  # (K, 3) transmission of the stack above, absorption, Jacobian to vacuum
    acc: np.ndarray  # (paths, K, 3) per-path sums
    # with split_base: what a conductor base sends after its first visit goes here instead (lama_lab.trapped)
    later: np.ndarray | None = None


def connection(stack: Stack, omega_i):
    """For exit directions omega_i (K, 3) in vacuum (z > 0): the direction u each has in the medium above
    the NEE boundary m, and the factor S of the smooth interfaces 0..m-1 between it and vacuum:
    S = a_{m-1} T_up(stack 0..m-1) cos(theta_i) / (n_{m-1}^2 cos(theta_{m-1})), inter-reflections among
    those interfaces included (adding), paths that return to boundary m excluded (they meet it again)."""
    w = np.asarray(omega_i, float).reshape(-1, 3)
    m = stack.nee_boundary
    K = len(w)
    s = np.ones((K, 3))
    if m is None or m == 0:
        return w.copy(), s
    sin_t = np.linalg.norm(w[:, :2], axis=1)
    azim = np.where(sin_t[:, None] > 0, w[:, :2] / np.maximum(sin_t[:, None], 1e-300), 0.0)
    n_prev, cos_prev = 1.0, w[:, 2]
    t_up = r_below = a_prev = None
    ok = np.ones(K, bool)
    for j in range(m):
        n_j = stack.n_medium[j]
        sin_j = sin_t * (1.0 / n_j)  # n_vac sin(theta_i) = n_j sin(theta_j)
        ok &= sin_j < 1.0
        cos_j = np.sqrt(np.clip(1.0 - sin_j * sin_j, 1e-12, 1.0))
        if stack.kind[j] == "pass":
            r = np.zeros(K)
        else:
            r = _fresnel(np.clip(cos_prev, 0.0, 1.0), np.full(K, n_j / n_prev))
        r = np.where(ok, r, 1.0)[:, None]
        t = 1.0 - r
        if j == 0:
            t_up, r_below = t * np.ones(3), r * np.ones(3)
        else:
            a = a_prev
            den = 1.0 - a * a * r_below * r
            t_up = t * a * t_up / den
            r_below = r + t * t * a * a * r_below / den
        a_prev = _layer_t(stack, j, cos_j)
        n_prev, cos_prev = n_j, cos_j
    s = a_prev * t_up * (w[:, 2] / (n_prev * n_prev * cos_prev))[:, None]
    s = np.where(ok[:, None], s, 0.0)
    u = np.concatenate([azim * np.sqrt(np.clip(1 - cos_prev**2, 0, 1))[:, None], cos_prev[:, None]], axis=1)
    return u, s


def _layer_t(stack, j, mu):
    """Transmittance of coat j for one crossing at cosine mu: c^(x / mu); no thickness, no absorption."""
    if stack.x[j] <= 0:
        return np.ones((np.size(mu), 3))
    with np.errstate(invalid="ignore"):
        return np.exp(np.where(np.isfinite(stack.log_c[j]), stack.log_c[j], -np.inf)
                      * (stack.x[j] / np.maximum(np.abs(mu), 1e-12))[:, None])


def _nee_dielectric(w, out, h, eta, alpha, u):
    """Density (per solid angle, in the upper medium) that a microfacet vertex -- a ray travelling along w
    hitting the microsurface at height h, from above (out) or below -- sends light along u (K, 3), times
    G1(u, h), the chance it then escapes. (n, K)."""
    n, K = len(w), len(u)
    val = np.zeros((n, K))
    wi = -w
    g1 = _c1(h)[:, None] ** _lambda(u[:, 2], alpha)[None, :]
    o = np.nonzero(out)[0]
    if o.size:  # reflection
        a = wi[o, None, :]
        m = _normalize(a + u[None])
        c = _dot(a, m)
        d_wi = np.maximum(c, 0.0) * _ggx_d(m[..., 2], alpha) / _proj_area(a[..., 2], alpha)
        with np.errstate(invalid="ignore", divide="ignore"):
            v = 0.25 * d_wi * _fresnel(np.maximum(c, 1e-12), np.full(c.shape, eta)) / c
        val[o] = np.where(c > 0, v, 0.0)
    i = np.nonzero(~out)[0]
    if i.size:  # transmission from below into the upper medium: eta_t = n_above / n_below
        e = 1.0 / eta
        a = wi[i, None, :]
        m = _normalize(a + e * u[None])
        m = m * -np.sign(m[..., 2:3])  # the normals the incident (lower) side sees point down
        ci, co = _dot(a, m), _dot(u[None], m)
        d_wi = np.maximum(ci, 0.0) * _ggx_d(-m[..., 2], alpha) / _proj_area(-a[..., 2], alpha)
        with np.errstate(invalid="ignore", divide="ignore"):
            v = (e * e * (1.0 - _fresnel(np.maximum(ci, 1e-12), np.full(ci.shape, e))) * d_wi * np.abs(co)
                 / (ci + e * co) ** 2)
        val[i] = np.where((ci > 0) & (co < 0), v, 0.0)
    return np.nan_to_num(val * g1, nan=0.0, posinf=0.0)


def _nee_conductor(w, h, alpha, n_rel, k_rel, u):
    """As _nee_dielectric for a conductor's microfacet vertex (always from above); (n, K, 3)."""
    a = -w[:, None, :]
    m = _normalize(a + u[None])
    c = _dot(a, m)
    d_wi = np.maximum(c, 0.0) * _ggx_d(m[..., 2], alpha) / _proj_area(a[..., 2], alpha)
    g1 = _c1(h)[:, None] ** _lambda(u[:, 2], alpha)[None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        v = np.where(c > 0, 0.25 * d_wi / c * g1, 0.0)
    return np.nan_to_num(v)[..., None] * _conductor_f(c, n_rel, k_rel)


# -- the walks ------------------------------------------------------------------------------------------


def _micro_walk(rng, w, thr, alpha, eta=None, n_rel=None, k_rel=None, single=False, nee=None, rows=None):
    """Random walk over a GGX microsurface (Heitz 2016) for rays arriving along w (n, 3); a dielectric when
    eta (n_below / n_above) is given, else a conductor (n_rel, k_rel; weights thr multiplied in place by
    its Fresnel). Returns (direction leaving, ok); ok False where the walk was dropped (single-scattering
    cut or MAX_ORDER)."""
    n0 = len(w)
    res = np.zeros((n0, 3))
    ok = np.zeros(n0, bool)
    a = np.arange(n0)
    out = w[:, 2] < 0  # arriving from above
    h = np.where(out, H_START, -H_START)
    w = w.copy()
    sign = np.where(out, 1.0, -1.0)
    for order in range(MAX_ORDER + 1):
        z = w[:, 2] * sign
        hn = _sample_height(z, h * sign, rng.random(a.size), alpha) * sign
        esc = ~np.isfinite(hn)
        res[a[esc]] = w[esc]
        ok[a[esc]] = True
        keep = ~esc
        a, w, out, h, sign = a[keep], w[keep], out[keep], hn[keep], sign[keep]
        if a.size == 0 or order == MAX_ORDER or (single and order == 1):
            break
        if nee is not None:  # every vertex: the density of leaving towards nee.u
            t = thr[a]
            if eta is None:
                nee.acc[rows[a]] += t[:, None, :] * _nee_conductor(w, h, alpha, n_rel, k_rel, nee.u) * nee.s[None]
            else:
                v = _nee_dielectric(w, out, h, eta, alpha, nee.u)
                nee.acc[rows[a]] += t[:, None, :] * v[..., None] * nee.s[None]
        wi = -w
        r = rng.random((3, a.size))
        m = _vndf(wi * sign[:, None], alpha, r[0], r[1]) * sign[:, None]
        c = _dot(wi, m)
        refl_dir = 2.0 * c[:, None] * m - wi
        if eta is None:
            thr[a] *= _conductor_f(c, n_rel, k_rel)
            w = refl_dir
        else:
            e = np.where(out, eta, 1.0 / eta)
            f = _fresnel(np.maximum(c, 0.0), e)
            refl = r[2] < f
            w = np.where(refl[:, None], refl_dir, _refract(wi, m, e))
            out = np.where(refl, out, ~out)
            sign = np.where(out, 1.0, -1.0)
    return res, ok


def _split_top(rng, w, thr, alpha, eta, single, exit_w, rows):
    """TOP_SPLIT microsurface walks per path entering a rough top: the share reflected out of the slab is
    scored (its expectation, estimated from TOP_SPLIT samples), the path walks on with the share that
    entered, along one entering direction drawn uniformly among them (unbiased: each is a draw conditioned
    on entering)."""
    n, k = len(w), TOP_SPLIT
    wk, okk = _micro_walk(rng, np.repeat(w, k, axis=0), np.ones((n * k, 3)), alpha, eta=eta, single=single)
    wk, okk = wk.reshape(n, k, 3), okk.reshape(n, k)
    leaves, stays = okk & (wk[..., 2] > 0), okk & (wk[..., 2] < 0)
    n_stay = stays.sum(axis=1)
    exit_w[rows] += thr * (leaves.sum(axis=1) / k)[:, None]
    gone = thr * ((k - leaves.sum(axis=1) - n_stay) / k)[:, None]  # walks dropped by MAX_ORDER or the cut
    pick = np.floor(rng.random(n) * n_stay).astype(int) + 1
    j = np.argmax(np.cumsum(stays, axis=1) >= pick[:, None], axis=1)
    return wk[np.arange(n), j], thr * (n_stay / k)[:, None], n_stay > 0, gone


def _split_base_walk(rng, w, thr, stack, single, nee, rows, visits):
    """The rough conductor base's micro-walk with next-event estimation into nee.acc on a path's first
    visit and into nee.later on every later one (rows index the paths and their visit counts)."""
    res, ok = np.zeros_like(w), np.zeros(len(w), bool)
    first = visits[rows] == 0
    for sel, into in ((np.nonzero(first)[0], nee), (np.nonzero(~first)[0], _Nee(nee.u, nee.s, nee.later))):
        if sel.size:
            t = thr[sel]
            res[sel], ok[sel] = _micro_walk(rng, w[sel], t, stack.base_alpha, n_rel=stack.n_rel,
                                            k_rel=stack.k_rel, single=single, nee=into, rows=rows[sel])
            thr[sel] = t
    visits[rows] += 1
    return res, ok


def _walk(stack: Stack, w0, rng, nee: _Nee | None = None, single=False):
    """Walk rays entering the top along w0 (n, 3) (z < 0). Returns (exit weight (n, 3), lost weight (n, 3))."""
    N = len(w0)
    rows = np.arange(N)
    w = np.array(w0, float)
    b = np.zeros(N, int)
    thr = np.ones((N, 3))
    exit_w = np.zeros((N, 3))
    lost = np.zeros((N, 3))
    visits = np.zeros(N, int)  # base visits per path (split_base)
    B = stack.B
    m_nee = stack.nee_boundary if nee is not None else None
    for _event in range(MAX_EVENTS):
        if rows.size == 0:
            break
        alive = np.ones(rows.size, bool)
        for bv in np.unique(b):
            sel = np.nonzero(b == bv)[0]
            ws = w[sel]
            ts = thr[sel]
            nee_here = nee if bv == m_nee else None
            if bv < B:
                kind = stack.kind[bv]
                if kind == "pass":
                    continue
                if kind == "smooth":
                    down = ws[:, 2] < 0
                    e = np.where(down, stack.eta[bv], 1.0 / stack.eta[bv])
                    f = _fresnel(np.abs(ws[:, 2]), e)
                    if bv == 0:  # the branch that leaves is scored by its expectation, the rest walks on
                        leave = np.where(down, f, 1.0 - f)[:, None]
                        exit_w[rows[sel]] += ts * leave
                        ts = ts * (1.0 - leave)
                        refl = ~down
                    else:
                        refl = rng.random(sel.size) < f
                    nrm = np.where(down, 1.0, -1.0)[:, None] * np.array([0.0, 0.0, 1.0])
                    wt = _refract(-ws, nrm, e)
                    ws = np.where(refl[:, None], ws * np.array([1.0, 1.0, -1.0]), wt)
                    ok = np.ones(sel.size, bool)
                elif bv == 0 and nee is None and _event == 0 and TOP_SPLIT > 1:
                    ws, ts, ok, gone = _split_top(rng, ws, ts, stack.alpha[0], stack.eta[0], single, exit_w, rows[sel])
                    lost[rows[sel]] += gone
                else:
                    ws, ok = _micro_walk(rng, ws, ts, stack.alpha[bv], eta=stack.eta[bv], single=single,
                                         nee=nee_here, rows=rows[sel])
            else:
                base = stack.base
                if base == "black":
                    ok = np.zeros(sel.size, bool)
                    ts = ts * 0.0
                elif base == "lambert":
                    r = rng.random((2, sel.size))
                    if nee_here is not None:
                        nee.acc[rows[sel]] += (ts * stack.albedo)[:, None, :] * (nee.u[:, 2] * _INV_PI)[None, :, None] \
                            * nee.s[None]
                    ts = ts * stack.albedo
                    ct = np.sqrt(1.0 - r[0])
                    st = np.sqrt(r[0])
                    phi = 2 * np.pi * r[1]
                    ws = np.stack([st * np.cos(phi), st * np.sin(phi), ct], axis=-1)
                    ok = np.ones(sel.size, bool)
                elif base == "mirror":
                    ts = ts * _conductor_f(-ws[:, 2], stack.n_rel, stack.k_rel)
                    ws = ws * np.array([1.0, 1.0, -1.0])
                    ok = np.ones(sel.size, bool)
                elif nee_here is not None and nee_here.later is not None:
                    ws, ok = _split_base_walk(rng, ws, ts, stack, single, nee_here, rows[sel], visits)
                else:
                    ws, ok = _micro_walk(rng, ws, ts, stack.base_alpha, n_rel=stack.n_rel, k_rel=stack.k_rel,
                                         single=single, nee=nee_here, rows=rows[sel])
            if not (bv == B and stack.base == "black"):  # a cap or cut, not absorption by a black base
                lost[rows[sel[~ok]]] += ts[~ok]
            w[sel] = ws
            thr[sel] = ts
            alive[sel] = ok
        up = w[:, 2] > 0
        done = up & (b == 0) & alive
        exit_w[rows[done]] += thr[done]
        layer = np.where(up, b - 1, b)
        b = np.where(up, b - 1, b + 1)
        for j in np.unique(layer[alive & ~done]):
            if j < 0 or stack.x[j] <= 0:
                continue
            sel = np.nonzero((layer == j) & alive & ~done)[0]
            thr[sel] *= _layer_t(stack, j, w[sel, 2])
        mx = thr.max(axis=1)
        q = np.clip(mx / RR_WEIGHT, 0.0, 1.0)
        rr = mx < RR_WEIGHT
        if rr.any():
            survive = rng.random(rows.size) < q
            thr[rr & survive] /= q[rr & survive, None]
            alive &= ~rr | survive
        keep = alive & ~done & (mx > 0)
        rows, w, b, thr = rows[keep], w[keep], b[keep], thr[keep]
    lost[rows] += thr  # still walking after MAX_EVENTS
    return exit_w, lost


# -- public estimators ---------------------------------------------------------------------------------


def _seed_for(obj, seed):
    digest = hashlib.sha256(repr((obj, int(seed))).encode()).digest()
    return int.from_bytes(digest[:8], "little")


def _incoming(cos_o):
    c = np.clip(np.asarray(cos_o, float), 1e-6, 1.0)
    s = np.sqrt(1.0 - c * c)
    return np.stack([-s, np.zeros_like(c), -c], axis=-1)  # travelling down, arriving from +x


def albedo(slab: Slab, cos_o, paths=20000, seed=0, multiple_scattering=True) -> Estimate:
    """Directional albedo A(mu_o) of the slab for view cosines cos_o (M,): Estimate with mean, stderr (M, 3).
    ``paths`` per cosine; all cosines walk together, so a result depends on (slab, cos_o, paths, seed)."""
    t0 = time.perf_counter()
    stack = flatten(slab)
    cos_o = np.atleast_1d(np.asarray(cos_o, float))
    M = cos_o.size
    w0 = np.repeat(_incoming(cos_o), paths, axis=0)
    which = np.repeat(np.arange(M), paths)
    total = np.zeros((M, 3))
    total2 = np.zeros((M, 3))
    lost = 0.0
    ss = np.random.SeedSequence(seed)
    for start, child in zip(range(0, len(w0), BATCH), ss.spawn((len(w0) + BATCH - 1) // BATCH), strict=True):
        rng = np.random.Generator(np.random.PCG64(child))
        sl = slice(start, start + BATCH)
        ew, lw = _walk(stack, w0[sl], rng, single=not multiple_scattering)
        for c in range(3):
            total[:, c] += np.bincount(which[sl], ew[:, c], minlength=M)
            total2[:, c] += np.bincount(which[sl], ew[:, c] ** 2, minlength=M)
        lost += float(lw.sum())
    mean = total / paths
    var = np.maximum(total2 / paths - mean * mean, 0.0)
    return Estimate(mean, np.sqrt(var / max(paths - 1, 1)), paths, lost / (M * paths * 3),
                    time.perf_counter() - t0)


def brdf_cos(slab: Slab, omega_o, omega_i, paths=20000, seed=0, multiple_scattering=True, weights=None,
             split_base=False) -> Estimate:
    """f(omega_o, omega_i) cos(theta_i) for one view direction omega_o (3,) and exit directions omega_i
    (K, 3) (unit, z > 0; azimuth is free): Estimate with mean, stderr (K, 3). The non-delta part of the
    BSDF (module docstring); a slab whose every boundary is a delta returns zeros. With quadrature
    ``weights`` (K,) over the hemisphere, ``integral`` is the non-delta albedo with its own standard error
    (the K values of one path are correlated, so it is estimated per path). With ``split_base`` (a rough
    conductor base under smooth coats) ``mean`` is what leaves after the base's first visit and ``later``
    the mean of what leaves after further visits (``lama_lab.trapped``)."""
    t0 = time.perf_counter()
    stack = flatten(slab)
    if split_base and (stack.base != "rough_conductor" or stack.nee_boundary != stack.B):
        raise ValueError("split_base needs a rough conductor base under smooth (or no) coats: the light is "
                         "split where it leaves the base")
    wo = np.asarray(omega_o, float) / np.linalg.norm(omega_o)
    wi = np.asarray(omega_i, float).reshape(-1, 3)
    wi = wi / np.linalg.norm(wi, axis=1, keepdims=True)
    K = len(wi)
    u, s = connection(stack, wi)
    total = np.zeros((K, 3))
    total2 = np.zeros((K, 3))
    q = np.zeros((2, 3))
    wq = None if weights is None else np.asarray(weights, float).reshape(K)
    lost = 0.0
    later = np.zeros((K, 3))
    batch = max(256, min(BATCH, (1 << 19) // max(K, 1)))
    ss = np.random.SeedSequence(seed)
    for start, child in zip(range(0, paths, batch), ss.spawn((paths + batch - 1) // batch), strict=True):
        n = min(batch, paths - start)
        rng = np.random.Generator(np.random.PCG64(child))
        nee = _Nee(u, s, np.zeros((n, K, 3)), np.zeros((n, K, 3)) if split_base else None)
        if stack.nee_boundary is not None:
            _ew, lw = _walk(stack, np.tile(-wo, (n, 1)), rng, nee=nee, single=not multiple_scattering)
            lost += float(lw.sum())
        total += nee.acc.sum(axis=0)
        total2 += (nee.acc**2).sum(axis=0)
        if split_base:
            later += nee.later.sum(axis=0)
        if wq is not None:
            per_path = np.einsum("nkc,k->nc", nee.acc, wq)
            q += [per_path.sum(axis=0), (per_path**2).sum(axis=0)]
    mean = total / paths
    var = np.maximum(total2 / paths - mean * mean, 0.0)
    integral = None
    if wq is not None:
        qm = q[0] / paths
        integral = (qm, np.sqrt(np.maximum(q[1] / paths - qm * qm, 0.0) / max(paths - 1, 1)))
    return Estimate(mean, np.sqrt(var / max(paths - 1, 1)), paths, lost / (paths * 3), time.perf_counter() - t0,
                    integral, later / paths if split_base else None)


def in_plane(theta_deg):
    """Unit directions in the plane of incidence (x, z) at signed angles from the normal, degrees: the view
    omega_o = in_plane(theta_o) lies on +x, its mirror direction is in_plane(-theta_o)."""
    t = np.radians(np.asarray(theta_deg, float))
    return np.stack([np.sin(t), np.zeros_like(t), np.cos(t)], axis=-1)


def brdf_slice(slab: Slab, theta_o_deg, theta_i_deg, paths=20000, seed=0, multiple_scattering=True) -> Estimate:
    """f cos(theta_i) in the plane of incidence: view at theta_o, exits at signed theta_i (degrees, (K,))."""
    return brdf_cos(slab, in_plane(theta_o_deg), in_plane(np.atleast_1d(theta_i_deg)), paths, seed,
                    multiple_scattering)


def point_seed(slab: Slab, cos_o: float, paths: int, seed=0) -> int:
    """The seed ``albedo_grid`` gives one point: derived from its parameters, not from its place in a grid."""
    return _seed_for((slab, float(cos_o), int(paths)), seed)


def albedo_grid(slabs, cos_o, paths=4096, seed=0, multiple_scattering=True) -> Estimate:
    """Directional albedos of many slabs (S,) at cosines cos_o (M,): mean, stderr (S, M, 3). Each point walks
    alone with ``point_seed(slab, mu, paths, seed)``, so an entry does not depend on the rest of the grid.
    About (S M paths) / (1e5 .. 6e5) seconds on one core (``paths_per_second``)."""
    t0 = time.perf_counter()
    cos_o = np.atleast_1d(np.asarray(cos_o, float))
    slabs = list(slabs)
    mean = np.zeros((len(slabs), cos_o.size, 3))
    err = np.zeros_like(mean)
    lost = 0.0
    for i, slab in enumerate(slabs):
        for j, mu in enumerate(cos_o):
            e = albedo(slab, [mu], paths, point_seed(slab, mu, paths, seed), multiple_scattering)
            mean[i, j], err[i, j] = e.mean[0], e.stderr[0]
            lost += e.lost
    return Estimate(mean, err, paths, lost / max(mean.size // 3, 1), time.perf_counter() - t0)


def paths_per_second(slab: Slab, paths=20000, cos_o=(1.0, 0.5), seed=0) -> float:
    """Measured throughput of ``albedo`` on this machine (paths walked to the end per second)."""
    e = albedo(slab, cos_o, paths, seed)
    return len(np.atleast_1d(cos_o)) * paths / e.seconds


# -- a precomputed reference table (issue #10 item 4's grid) ---------------------------------------------

TABLE_PATH = Path(__file__).resolve().parent / "data" / "stochastic_albedo.npz"
TABLE_PATHS = 1 << 15  # paths per point (standard errors: see the table)
TABLE_SEED = 10
TABLE_VIEWS_DEG = (0.0, 30.0, 50.0, 65.0, 75.0, 85.0)
TABLE_COAT_IORS = (1.1, 1.5, 2.2, 3.0)
TABLE_COAT_ROUGHNESS = (0.0, 0.3, 0.6)
TABLE_ABSORPTION = {"clear": ((1.0, 1.0, 1.0), 1.0, 0.0), "tinted": ((0.8, 0.5, 0.2), 1.0, 0.5)}  # colour, radius, d


def table_bases():
    """The bases of the reference grid, by name: (coats under the coat, base). A dielectric base is its
    interface over Black (what it transmits does not come back)."""
    from lama_layers.core import presets

    gold, copper = presets.conductor("gold"), presets.conductor("copper")
    return {
        "diffuse": ((), Lambert((0.8, 0.6, 0.3))),
        "gold": ((), Conductor(*gold, 0.0)),
        "rough_gold": ((), Conductor(*gold, 0.3)),
        "rough_copper": ((), Conductor(*copper, 0.2)),
        "glass": ((dielectric(1.5, 0.0),), Black()),
        "rough_glass": ((dielectric(1.5, 0.3),), Black()),
    }


def reference_grid():
    """(labels, slabs, cos_o) of the reference table: every base bare (label "<base>") and under every coat
    ("<base>|ior=<n>|r=<r>|<clear|tinted>"), at the views TABLE_VIEWS_DEG."""
    labels, slabs = [], []
    for name, (under, base) in table_bases().items():
        labels.append(name)
        slabs.append(Slab(under, base))
        for ior in TABLE_COAT_IORS:
            for r in TABLE_COAT_ROUGHNESS:
                for absorb, (c, radius, d) in TABLE_ABSORPTION.items():
                    labels.append(f"{name}|ior={ior}|r={r}|{absorb}")
                    slabs.append(Slab((Coat(ior, r, c, radius, d),) + under, base))
    return labels, slabs, np.cos(np.radians(TABLE_VIEWS_DEG))


def slab_to_dict(slab: Slab) -> dict:
    return {"coats": [dataclasses.asdict(c) for c in slab.coats], "base": type(slab.base).__name__,
            "base_args": dataclasses.asdict(slab.base)}


def slab_from_dict(d: dict) -> Slab:
    kinds = {"Lambert": Lambert, "Conductor": Conductor, "Black": Black}
    return Slab(tuple(Coat(**c) for c in d["coats"]), kinds[d["base"]](**d["base_args"]))


@dataclasses.dataclass
class ReferenceTable:
    labels: list
    slabs: list
    cos_o: np.ndarray  # (M,)
    mean: np.ndarray  # (S, M, 3)
    stderr: np.ndarray  # (S, M, 3)
    paths: int
    seed: int

    def row(self, key):
        """(mean (M, 3), stderr (M, 3)) of a slab, by label or by Slab (KeyError if it is not in the table)."""
        i = self.labels.index(key) if isinstance(key, str) else self.slabs.index(key)
        return self.mean[i], self.stderr[i]


def write_reference_table(path=TABLE_PATH, paths=TABLE_PATHS, seed=TABLE_SEED, log=print):
    """Compute the reference grid (albedo_grid, point seeds) and write it as a small .npz."""
    labels, slabs, cos_o = reference_grid()
    t0 = time.perf_counter()
    mean = np.zeros((len(slabs), cos_o.size, 3))
    err = np.zeros_like(mean)
    for i, slab in enumerate(slabs):
        e = albedo_grid([slab], cos_o, paths, seed)
        mean[i], err[i] = e.mean[0], e.stderr[0]
        if log:
            log(f"{i + 1}/{len(slabs)} {labels[i]}: {e.seconds:.1f} s, max SE {e.stderr.max():.4f}")
    spec = json.dumps([slab_to_dict(s) for s in slabs])
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        np.savez_compressed(f, labels=np.array(labels), spec=np.array(spec), cos_o=cos_o, mean=mean, stderr=err,
                            paths=paths, seed=seed)
    if log:
        log(f"wrote {path}: {len(slabs)} slabs x {cos_o.size} views, {time.perf_counter() - t0:.0f} s")


def reference_table(path=TABLE_PATH) -> ReferenceTable:
    """The precomputed table (``python -m lama_lab.stochastic table`` writes it; tests/test_stochastic.py
    checks it is not stale)."""
    with np.load(path, allow_pickle=False) as z:
        slabs = [slab_from_dict(d) for d in json.loads(str(z["spec"]))]
        return ReferenceTable([str(s) for s in z["labels"]], slabs, z["cos_o"], z["mean"], z["stderr"],
                              int(z["paths"]), int(z["seed"]))


def _main(argv=None):
    import argparse

    p = argparse.ArgumentParser(prog="python -m lama_lab.stochastic", description=__doc__.split("\n")[0])
    p.add_argument("what", choices=("table", "speed"))
    p.add_argument("--paths", type=int, default=TABLE_PATHS)
    a = p.parse_args(argv)
    if a.what == "table":
        write_reference_table(paths=a.paths)
    else:
        for label, slab in zip(*reference_grid()[:2], strict=True):
            if label.endswith("|ior=1.5|r=0.3|tinted") or label.endswith("|ior=2.2|r=0.0|clear"):
                print(f"{label:32s} {paths_per_second(slab, paths=20000):9.0f} paths/s")


if __name__ == "__main__":
    _main()
