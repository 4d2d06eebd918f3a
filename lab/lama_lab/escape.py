"""Escape of a glossy base's lobe through a smooth coat, integrated numerically; the fit behind
``formulas.ESCAPE_FIT`` and a simple random walk that checks ``coating_weight`` against it (ESCAPE_TRAP, the
trapped light's escape, is fitted to the full walk: ``escape_chain.py``).

A view ray refracted into a coat of relative IOR eta meets a GGX base (alpha) at cos_t. Of the light
the base reflects (visible-normal sampling, Heitz 2018; weight G1 of the reflected direction), the
share P leaves the base inside the escape cone and the share T gets through the interface
(1 - F(mu, 1 / eta)). Samples are stratified on a fixed grid: the table is deterministic, so the
test that the shipped fit is current recomputes it exactly.

    PYTHONPATH=addon:lab python -m lama_lab.escape   # integrate, fit, print the constants for formulas.py
"""

import contextlib

import numpy as np

from lama_layers.core import presets
from lama_layers.core.physics import formulas as F
from lama_layers.core.physics import reference as R
from lama_layers.core.physics.ops import evaluate

from . import exact

# the table the fit is made on: outside view sine, base roughness, coat IOR
TABLE_SIN = (0.0, 0.2, 0.4, 0.55, 0.7, 0.8, 0.87, 0.92, 0.95, 0.97, 0.985, 0.995)
TABLE_ROUGHNESS = (0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
TABLE_IOR = (1.05, 1.2, 1.33, 1.5, 1.8, 2.2, 2.6, 3.0)
# The fit is made where the layer draws a glossy lobe under a coat the walk judges it in (escape_chain.METALS and
# the reference table: base roughness up to 0.7; coats of IOR 1.1 and up): fitted over the whole table, the
# roughest bases (0.8-1, which blend into the diffuse exchange from 0.9) and IOR 1.05 pulled it 0.02-0.04 too high
# at IOR 2-3 for the bases of roughness 0.15-0.4 seen beyond 30 degrees, where the cone's edge cuts the lobe
# (docs/NOTES.md).
FIT_MAX_ROUGHNESS = 0.7
FIT_MIN_IOR = 1.2


def _strata(n):
    """n x n stratified points in the unit square, centred in their cells."""
    u = (np.arange(n) + 0.5) / n
    a, b = np.meshgrid(u, u, indexing="ij")
    return a.ravel(), b.ravel()


def sample_visible_normal(wi, alpha, u1, u2):
    """GGX visible normals for directions wi (..., 3) in the upper hemisphere (Heitz 2018)."""
    vh = np.stack([alpha * wi[..., 0], alpha * wi[..., 1], wi[..., 2]], -1)
    vh = vh / np.linalg.norm(vh, axis=-1, keepdims=True)
    lensq = vh[..., 0] ** 2 + vh[..., 1] ** 2
    t1 = np.where(lensq[..., None] > 0,
                  np.stack([-vh[..., 1], vh[..., 0], np.zeros_like(lensq)], -1) /
                  np.sqrt(np.maximum(lensq, 1e-30))[..., None], np.array([1.0, 0.0, 0.0]))
    t2 = np.cross(vh, t1)
    r, phi = np.sqrt(u1), 2.0 * np.pi * u2
    p1, p2 = r * np.cos(phi), r * np.sin(phi)
    s = 0.5 * (1.0 + vh[..., 2])
    p2 = (1.0 - s) * np.sqrt(np.maximum(1.0 - p1 ** 2, 0.0)) + s * p2
    nh = p1[..., None] * t1 + p2[..., None] * t2 + np.sqrt(np.maximum(0.0, 1.0 - p1 ** 2 - p2 ** 2))[..., None] * vh
    ne = np.stack([alpha * nh[..., 0], alpha * nh[..., 1], np.maximum(1e-6, nh[..., 2])], -1)
    return ne / np.linalg.norm(ne, axis=-1, keepdims=True)


def smith_g1(w, alpha):
    c = w[..., 2]
    t2 = np.maximum(1.0 - c * c, 0.0) / np.maximum(c * c, 1e-12)
    return np.where(c > 0, 2.0 / (1.0 + np.sqrt(1.0 + alpha ** 2 * t2)), 0.0)


def _fresnel(cos_i, eta):
    return evaluate(F.fresnel_dielectric, cos_i=np.clip(cos_i, 0.0, 1.0),
                    eta=np.broadcast_to(eta, np.shape(cos_i)).astype(float))


def reflect_lobe(cos_t, alpha, n=80):
    """Directions a GGX base reflects light arriving at cos_t into, with their weights G1."""
    u1, u2 = _strata(n)
    wi = np.broadcast_to(np.array([np.sqrt(max(1.0 - cos_t * cos_t, 0.0)), 0.0, cos_t]), (u1.size, 3))
    m = sample_visible_normal(wi, alpha, u1, u2)
    wr = 2.0 * np.sum(wi * m, -1, keepdims=True) * m - wi
    return wr, smith_g1(wr, alpha)


def escape(sin_o, roughness, eta, n=80):
    """(T, P) for a view of sine sin_o outside: the share of the base's lobe that gets out, and the
    share inside the escape cone."""
    cos_t = float(np.sqrt(1.0 - (sin_o / eta) ** 2))
    wr, g = reflect_lobe(cos_t, roughness ** 2, n)
    mu_c = np.sqrt(1.0 - 1.0 / eta ** 2)
    out = 1.0 - _fresnel(wr[..., 2], 1.0 / eta)
    return float(np.sum(g * out) / np.sum(g)), float(np.sum(g * (wr[..., 2] > mu_c)) / np.sum(g))


def table(n=80):
    """T and P over TABLE_SIN x TABLE_ROUGHNESS x TABLE_IOR."""
    shape = (len(TABLE_SIN), len(TABLE_ROUGHNESS), len(TABLE_IOR))
    t, p = np.zeros(shape), np.zeros(shape)
    for i, s in enumerate(TABLE_SIN):
        for j, r in enumerate(TABLE_ROUGHNESS):
            for k, eta in enumerate(TABLE_IOR):
                t[i, j, k], p[i, j, k] = escape(s, r, eta, n)
    return t, p


def _grid():
    s, r, e = np.meshgrid(TABLE_SIN, TABLE_ROUGHNESS, TABLE_IOR, indexing="ij")
    return np.sqrt(1.0 - s * s), r, e


@contextlib.contextmanager
def patched(**values):
    """The formulas evaluated, in the block, with each fitted constant named here (formulas.ESCAPE_FIT, ...) set
    to its value: a tuple of floats for a tuple constant, a float for a float one; None keeps the shipped one. The
    shipped values are restored however the block ends. What every fit in the lab evaluates its candidates by."""
    shipped = {name: getattr(F, name) for name in values}
    try:
        for name, value in values.items():
            if value is not None:
                old = shipped[name]
                setattr(F, name, tuple(float(x) for x in value) if isinstance(old, tuple)
                        else float(np.asarray(value).ravel()[0]))
        yield
    finally:
        for name, value in shipped.items():
            setattr(F, name, value)


def constants(fit=None, trap=None):
    """The formulas evaluated with ESCAPE_FIT = fit and ESCAPE_TRAP = trap (None: the shipped ones) in the block."""
    return patched(ESCAPE_FIT=fit, ESCAPE_TRAP=trap)


def fitted_escape(theta=None):
    """(T, P) over the table as the formulas model them (cone_escape under a smooth coat), with ESCAPE_FIT = theta
    (the shipped fit by default)."""
    c, r, e = _grid()
    with constants(fit=theta):
        p, t = evaluate(F.cone_escape, cos_o=c, eta=e, roughness=r, through=1.0 - _fresnel(c, e))
    return np.asarray(t).reshape(c.shape), np.asarray(p).reshape(c.shape)


def fit_weights():
    """Errors count as much as the light they concern: the share the view-side Fresnel lets in; outside the fit's
    region (FIT_MAX_ROUGHNESS, FIT_MIN_IOR) not at all."""
    c, r, e = _grid()
    return (1.0 - _fresnel(c, e)) * fit_region()


def fit_region():
    """The table's points the fit is made on: base roughness up to FIT_MAX_ROUGHNESS, coat IOR FIT_MIN_IOR and up."""
    _c, r, e = _grid()
    return (r <= FIT_MAX_ROUGHNESS + 1e-9) & (e >= FIT_MIN_IOR - 1e-9)


def least_squares(res, start, iterations):
    """Levenberg-Marquardt on the residual function res(theta) -> (N,), from start, with a forward-difference
    Jacobian; the lab's fits all use it."""
    th = np.array(start, float)
    lam = 1e-2
    for _ in range(iterations):
        r0 = res(th)
        jac = np.stack([(res(th + d) - r0) / 1e-6 for d in np.eye(th.size) * 1e-6], 1)
        a, g = jac.T @ jac, jac.T @ r0
        step = np.linalg.solve(a + lam * np.diag(np.diag(a)) + 1e-12 * np.eye(th.size), -g)
        if np.sum(res(th + step) ** 2) < np.sum(r0 ** 2):
            th, lam = th + step, lam * 0.5
        else:
            lam *= 4.0
    return th


def _residuals(t, p, theta):
    tm, pm = fitted_escape(theta)
    wgt = fit_weights()
    return np.concatenate([(wgt * (tm - t)).ravel(), (wgt * (pm - p)).ravel()])


def fit(t, p, start=None, iterations=300):
    """Least squares (Levenberg-Marquardt) of ESCAPE_FIT to the table's T and P, both weighted by fit_weights."""
    return least_squares(lambda x: _residuals(t, p, x), start if start is not None else F.ESCAPE_FIT, iterations)


def fit_error(t, p, theta=None):
    """(weighted RMS over T and P, mean |T error|, weighted max |T error|, mean |P error|) of a fit (the shipped
    one by default) on the table (t, p), within the fit's region."""
    tm, pm = fitted_escape(theta)
    region = fit_region()
    we = fit_weights() * (tm - t)
    return (float(np.sqrt(np.mean(_residuals(t, p, theta)[np.tile(region.ravel(), 2)] ** 2))),
            float(np.abs(tm - t)[region].mean()), float(np.abs(we).max()), float(np.abs(pm - p)[region].mean()))


def random_walk(cos_o, eta, roughness, n, k, paths=20000, seed=0, bounces=80):
    """Energy a smooth clear coat (eta) lets out of a rough conductor base (n, k in air), per unit of
    the light the base reflects first: what coating_weight models. The base reflects with GGX and an
    energy-conserving approximation of its multiple scattering (the masked share reflects again with
    the facet's Fresnel, as Cycles' multi_ggx keeps it); the interface transmits 1 - F, reflects F,
    totally reflects beyond the cone. Returns (weight, first-bounce albedo)."""
    rng = np.random.default_rng(seed)
    alpha = roughness ** 2
    cos_t = np.sqrt(1.0 - (1.0 - cos_o ** 2) / eta ** 2)
    d = np.broadcast_to(np.array([np.sqrt(1.0 - cos_t ** 2), 0.0, -cos_t]), (paths, 3)).copy()
    w = np.ones((paths, 3))
    alive = np.ones(paths, bool)
    n_rel, k_rel = np.asarray(n) / eta, np.asarray(k) / eta
    out, first = np.zeros(3), None
    for _ in range(bounces):
        wi = -d
        m = sample_visible_normal(wi, alpha, rng.random(paths), rng.random(paths))
        wr = 2.0 * np.sum(wi * m, -1, keepdims=True) * m - wi
        g1 = smith_g1(wr, alpha)[:, None]
        wr[:, 2] = np.abs(wr[:, 2])
        fm = exact.fresnel_conductor(np.clip(np.sum(wi * m, -1), 0.0, 1.0), n_rel, k_rel)
        w = w * fm * (g1 + (1.0 - g1) * fm)
        if first is None:
            first = w.sum(0) / paths
        leaves = (rng.random(paths) > _fresnel(wr[:, 2], 1.0 / eta)) & alive
        out += w[leaves].sum(0) / paths
        alive &= ~leaves
        w[~alive] = 0.0
        d = wr * np.array([1.0, 1.0, -1.0])
        if not alive.any():
            break
    return out / first, first


# The weight walk's cases: rough gold and copper under smooth clear coats of IOR 1.5-3, roughness 0.1-0.7, views
# 0-70 degrees (tests/test_escape.py::test_04 holds the weight's level on them).
WEIGHT_CASES = tuple((c, eta, r, metal) for metal in ("gold", "copper") for eta in (1.5, 2.2, 3.0)
                     for r in (0.1, 0.3, 0.5, 0.7) for c in (1.0, 0.707, 0.342))


def weight_walk(paths=4000, cases=WEIGHT_CASES):
    """random_walk at each case: [(cos_o, eta, roughness, metal, weight, first-bounce albedo)], deterministic."""
    out = []
    for c, eta, r, metal in cases:
        truth, albedo = random_walk(c, eta, r, *presets.conductor(metal), paths=paths)
        out.append((c, eta, r, metal, truth, albedo))
    return out


def model_weight(cos_o, eta, roughness, metal=None, albedo=None):
    """coating_weight for a smooth clear coat over the metal, with the albedos the layer gives it (albedo_under),
    or over a base of this albedo (for returned and trapped light alike); and the view's Fresnel F."""
    if albedo is None:
        E, Et = R.conductor_albedos_under(*presets.conductor(metal), eta)
    else:
        E = Et = np.asarray(albedo, float)
    fo = evaluate(F.fresnel_dielectric, cos_i=np.float64(cos_o), eta=np.float64(eta))
    w = R.base_weight("SMOOTH_COATING", np.float64(cos_o), top_ior=float(eta), base_roughness=float(roughness),
                      base_albedo=E, trapped_albedo=Et)
    return np.asarray(w), float(fo)


def weight_errors(walk, fit=None, trap=None):
    """The coating weight minus the weight walk, as light: (w - truth) albedo (1 - F), (cases, RGB)."""
    out = []
    with constants(fit=fit, trap=trap):
        for c, eta, r, metal, truth, albedo in walk:
            w, fo = model_weight(c, eta, r, metal)
            out.append((w - truth) * albedo * (1.0 - fo))
    return np.array(out)


def rough_transmission(cos_o, eta, roughness, paths=20000, seed=0):
    """Share of the light inside a coat of relative IOR eta and this roughness, heading up along the
    refraction of an outside direction at cos_o, that the interface lets out at once: the random walk
    over its multiple-scattering GGX microsurface (Heitz 2016, ``stochastic``'s). What
    ``formulas.rough_escape`` fits."""
    from . import stochastic as st

    sin_t = np.sqrt(max(1.0 - cos_o * cos_o, 0.0)) / eta
    w = np.tile([sin_t, 0.0, np.sqrt(1.0 - sin_t * sin_t)], (paths, 1))
    out, ok = st._micro_walk(np.random.default_rng(seed), w, np.ones((paths, 3)), max(roughness, 1e-3) ** 2, eta=eta)
    return float((ok & (out[:, 2] > 0)).mean())


# The grid formulas.ROUGH_ESCAPE_AGAIN is fitted on: rough_transmission at these IORs, roughnesses and views (degrees),
# ROUGH_PATHS paths a point, a seed per point (deterministic).
ROUGH_IOR = (1.1, 1.3, 1.5, 2.2, 3.0)
ROUGH_ROUGHNESS = (0.1, 0.3, 0.45, 0.6)
ROUGH_VIEWS = (0.0, 30.0, 50.0, 65.0, 75.0, 85.0)
ROUGH_PATHS = 4000


def _rough_grid():
    """(view in degrees, eta, roughness) of the grid, in its order."""
    return [(v, eta, r) for eta in ROUGH_IOR for r in ROUGH_ROUGHNESS for v in ROUGH_VIEWS]


def rough_points():
    """(cos_o, eta, roughness) of the grid, (N, 3)."""
    return np.array([(np.cos(np.radians(v)), eta, r) for v, eta, r in _rough_grid()])


def rough_walk():
    """rough_transmission over rough_points(), (N,)."""
    return np.array([rough_transmission(np.cos(np.radians(v)), eta, r, paths=ROUGH_PATHS,
                                        seed=int(1000 * eta + 100 * r + v + 0.5)) for v, eta, r in _rough_grid()])


def rough_model(again=None):
    """formulas.rough_escape over the grid's points, with ROUGH_ESCAPE_AGAIN = again (the shipped one by default)."""
    c, eta, r = rough_points().T
    with patched(ROUGH_ESCAPE_AGAIN=again):
        fo = evaluate(F.fresnel_dielectric, cos_i=c, eta=eta)
        return np.asarray(evaluate(F.rough_escape, cos_o=c, fresnel_o=fo, eta=eta, roughness=r))


def fit_rough_again(walk, start=None, iterations=30):
    """Least squares (Levenberg-Marquardt) of ROUGH_ESCAPE_AGAIN to rough_walk()."""
    return least_squares(lambda x: rough_model(x) - walk, F.ROUGH_ESCAPE_AGAIN if start is None else start, iterations)


if __name__ == "__main__":
    t, p = table()
    print("shipped  ESCAPE_FIT =", F.ESCAPE_FIT, " (weighted RMS, mean |T err|, weighted max, mean |P err|)",
          np.round(fit_error(t, p), 4))
    th = fit(t, p)
    print("refitted ESCAPE_FIT =", tuple(round(float(x), 4) for x in th), np.round(fit_error(t, p, th), 4))
    e = np.abs(weight_errors(weight_walk())).max(axis=1)
    print(f"weight walk (test_04's measure): mean {e.mean():.4f}, max {e.max():.3f}")
    walk = rough_walk()
    for label, again in (("shipped ", F.ROUGH_ESCAPE_AGAIN), ("refitted", tuple(round(float(x), 3) for x in
                                                                                 fit_rough_again(walk)))):
        e = np.abs(rough_model(again) - walk)
        print(f"{label} ROUGH_ESCAPE_AGAIN = {again}: rough_escape against its walk mean {e.mean():.4f}, "
              f"max {e.max():.3f}")
