"""Rough Coating through the whole chain against the random walk, and a calibration of the escape constants to it.

``formulas.ESCAPE_FIT`` is the fit to ``escape.py``'s integration of the quantity ``escape_in_cone`` stands for
(the share of the base's lobe near the mirror direction). Through the coating weight's other approximations (the
trapped light's escape, the albedos it meets, the lobe drawn at alpha eta) that leaves Rough Coating 0.005-0.011
too bright at 30-75 degrees for metals under smooth coats, against the walk (``stochastic.reference_table()``),
which the geometric truth confirms in a white furnace (``truth_furnace``). ``fit`` calibrates the same four
constants to that walk through the chain and, so that the weight of a metal rougher than the table's (at most
0.3) does not drift, to the weight's own walk (``escape.random_walk``, tests/test_escape.py::test_04's cases).
The calibration is measured, not shipped: docs/NOTES.md has what it did to the comparison set.

The chain, per slab and view (numpy, the formulas as the layer evaluates them): the top's Fresnel F, then the
base's share (1 - F) F_b(mu_t) M(f0, alpha) w, F_b the metal's Fresnel relative to the coat at the refracted
angle, M its own multi-GGX darkening (``multiscatter_fresnel``: what the closure keeps with ``lobe_energy``), w
``base_weight`` (Rough Coating) with ``albedo_under``'s albedos. Slabs: every metal under a smooth coat of the
table (clear and tinted, IOR 1.1-3), the views 0-85 degrees. ``tests/test_escape_chain.py`` holds its level.

    PYTHONPATH=addon:lab python -m lama_lab.escape_chain    (the shipped constants' errors and a calibration)
"""

import contextlib

import numpy as np

from lama_layers.core import presets
from lama_layers.core.physics import formulas as F
from lama_layers.core.physics import reference as R
from lama_layers.core.physics.ops import evaluate

from . import escape
from . import stochastic as S

GOLD, COPPER = presets.conductor("gold"), presets.conductor("copper")
# the weight walk's cases: metals of roughness 0.1-0.7 under smooth coats of IOR 1.5-3, views 0-70 degrees
WEIGHT_CASES = tuple((c, eta, r, n, k) for n, k in (GOLD, COPPER) for eta in (1.5, 2.2, 3.0)
                     for r in (0.1, 0.3, 0.5, 0.7) for c in (1.0, 0.707, 0.342))


def slabs(table):
    """Indices of the table's metals under one smooth coat."""
    return [i for i, s in enumerate(table.slabs)
            if len(s.coats) == 1 and isinstance(s.base, S.Conductor) and s.coats[0].roughness == 0.0]


def albedo(slab, cos_o):
    """Rough Coating's directional albedo of ``slab`` (a metal under one smooth coat) at cos_o (M,): (M, 3)."""
    coat, base = slab.coats[0], slab.base
    eta = coat.ior
    n, k = np.array(base.n), np.array(base.k)
    f0 = evaluate(F.conductor_albedo, n=n / eta, k=k / eta, tint=np.ones(3))
    E, Et = evaluate(F.albedo_under, albedo=evaluate(F.conductor_albedo, n=n, k=k, tint=np.ones(3)),
                     conductor_n=n, conductor_k=k, surface_ior=1.0, ior=eta)
    own = evaluate(F.multiscatter_fresnel, fresnel=f0, alpha=evaluate(F.alpha, roughness=base.roughness))
    mu = np.asarray(cos_o, float)
    top = evaluate(F.fresnel_dielectric, cos_i=mu, eta=np.full(mu.shape, eta))[..., None]
    mu_t = evaluate(F.refracted_cos, cos_o=mu, eta=np.full(mu.shape, eta))
    fb = evaluate(F.fresnel_conductor, cos_i=mu_t, n=n / eta, k=k / eta)
    w = R.base_weight("ROUGH_COATING", mu, top_ior=eta, absorption_color=coat.absorption_color,
                      absorption_radius=coat.absorption_radius, top_thickness=coat.thickness,
                      base_roughness=base.roughness, base_albedo=E, trapped_albedo=Et, top_roughness=0.0)
    return top + (1.0 - top) * fb * own * w


@contextlib.contextmanager
def _escape_fit(theta):
    """The formulas evaluated with ESCAPE_FIT = theta (None: the shipped constants) inside the block."""
    shipped = F.ESCAPE_FIT
    try:
        if theta is not None:
            F.ESCAPE_FIT = tuple(float(x) for x in theta)
        yield
    finally:
        F.ESCAPE_FIT = shipped


def errors(table, theta=None):
    """Rough Coating minus the walk, (slabs, views, RGB), with ESCAPE_FIT = theta (the shipped one by default)."""
    with _escape_fit(theta):
        return np.array([albedo(table.slabs[i], table.cos_o) - table.mean[i] for i in slabs(table)])


def weight_walk(paths=4000):
    """The weight walk at WEIGHT_CASES: (cos_o, eta, roughness, the base's albedo, the weight), deterministic."""
    out = []
    for c, eta, r, n, k in WEIGHT_CASES:
        truth, albedo = escape.random_walk(c, eta, r, n, k, paths=paths)
        out.append((c, eta, r, albedo, truth))
    return out


def weight_errors(walk, theta=None):
    """The coating weight minus the weight walk, as light: (w - truth) E (1 - F), (cases, RGB)."""
    out = []
    with _escape_fit(theta):
        for c, eta, r, albedo, truth in walk:
            fo = evaluate(F.fresnel_dielectric, cos_i=np.float64(c), eta=np.float64(eta))
            w = evaluate(F.coating_weight, cos_o=np.float64(c), fresnel_o=fo, eta=np.float64(eta),
                         absorption_color=np.ones(3), absorption_radius=np.float64(1.0), thickness=np.float64(0.0),
                         base_roughness=np.float64(r), base_albedo=albedo, trapped_albedo=albedo,
                         top_roughness=np.float64(0.0))
            out.append((np.asarray(w) - truth) * albedo * (1.0 - float(fo)))
    return np.array(out)


def residuals(table, walk, theta=None):
    return np.concatenate([errors(table, theta).ravel(), weight_errors(walk, theta).ravel()])


def fit(table, walk, start=None, iterations=40):
    """Least squares (Levenberg-Marquardt) of ESCAPE_FIT to both walks (the shipped constants to start)."""
    return escape.least_squares(lambda x: residuals(table, walk, x),
                                start if start is not None else F.ESCAPE_FIT, iterations)


def rms(table, walk, theta=None):
    return float(np.sqrt(np.mean(residuals(table, walk, theta) ** 2)))


def summary(e):
    """(mean |error|, mean |error| at 0-75 degrees, max |error|) of an errors() array."""
    return float(np.abs(e).mean()), float(np.abs(e[:, :5]).mean()), float(np.abs(e).max())


if __name__ == "__main__":
    t, walk = S.reference_table(), weight_walk()
    th = fit(t, walk)
    for label, theta in (("shipped", F.ESCAPE_FIT), ("calibrated", tuple(round(float(x), 4) for x in th))):
        e, we = errors(t, theta), np.abs(weight_errors(walk, theta)).max(axis=1)
        print(f"{label:10s} ESCAPE_FIT {tuple(theta)}  chain mean / 0-75 / max {np.round(summary(e), 4)}, "
              f"weight walk mean {we.mean():.4f} max {we.max():.3f}")
