"""Where the light a coat traps over a glossy base leaves: the random walk split by base visits.

``formulas.coating_weight`` gets the energy of a rough conductor under a coat right, but the light that
leaves only after further bounces on the base -- returned by the coat's Fresnel, or trapped by total
internal reflection -- does not leave in the first lobe. The walk (``stochastic.brdf_cos`` with
``split_base``) shows it leaves in a lobe around the same mirror direction, about twice as wide
(each further visit spreads it by the base's slopes once more). This module measures both lobes' GGX
alpha and the share of light in the later one, against ``formulas.trapped_alpha`` and the share the
layer hands its base (``formulas.base_weight``'s second output); ``tests/test_trapped.py`` checks them on a
few points.

    python -m lama_lab.trapped [--paths N] [--retro]
"""

import sys

import numpy as np

from lama_layers.core.physics import formulas as F
from lama_layers.core.physics import reference as R
from lama_layers.core.physics.ops import evaluate

from . import stochastic as st

THETA_I = np.linspace(-85.0, 85.0, 35)
ALPHAS = np.geomspace(0.02, 1.0, 120)
# Exit directions over the hemisphere (Fibonacci points, equal solid angle) for the shares.
_K = 600
_Z = 1.0 - (np.arange(_K) + 0.5) / _K
_PHI = (np.arange(_K) + 0.5) * np.pi * (3.0 - 5.0**0.5)
HEMISPHERE = np.stack([np.sqrt(1 - _Z**2) * np.cos(_PHI), np.sqrt(1 - _Z**2) * np.sin(_PHI), _Z], axis=1)
HEMISPHERE_W = np.full(_K, 2.0 * np.pi / _K)


def ggx_slice(theta_o, theta_i, alpha):
    """Single-scattering GGX f cos(theta_i) (Fresnel 1) in the plane of incidence, view at theta_o."""
    wo, wi = st.in_plane(theta_o), st.in_plane(theta_i)
    h = wo[None] + wi
    h = h / np.linalg.norm(h, axis=1, keepdims=True)
    g2 = 1.0 / (1.0 + st._lambda(np.array([wo[2]]), alpha)[0] + st._lambda(wi[:, 2], alpha))
    return st._ggx_d(h[:, 2], alpha) * g2 / (4.0 * wo[2])


def fit_alpha(theta_o, values):
    """The GGX alpha whose in-plane shape (normalised) is nearest to values over THETA_I (least squares)."""
    y = values / values.sum()
    err = [((g / g.sum() - y) ** 2).sum() for g in (ggx_slice(theta_o, THETA_I, a) for a in ALPHAS)]
    return float(ALPHAS[int(np.argmin(err))])


def seen_alpha(eta, roughness):
    """The first lobe's alpha the conductor draws under a clear coat of IOR eta (formulas.seen_alpha, no floor)."""
    return float(evaluate(F.seen_alpha, roughness=roughness, roughness_floor=0.0, view_eta=eta))


def slab(eta, roughness):
    return st.Slab(coats=(st.Coat(ior=eta),), base=st.Conductor(roughness=roughness))


def lobes(eta, roughness, theta_o, paths=3000, seed=0):
    """(first-visit alpha, later-visit alpha) fitted to the walk's in-plane slices (mean over RGB)."""
    e = st.brdf_cos(slab(eta, roughness), st.in_plane(theta_o), st.in_plane(THETA_I), paths, seed, split_base=True)
    return fit_alpha(theta_o, e.mean.mean(axis=1)), fit_alpha(theta_o, e.later.mean(axis=1))


def split_albedo(s, omega_o, paths=3000, seed=0):
    """(what leaves after the base's first visit, what leaves after further visits) of slab s seen from omega_o,
    RGB each: the walk split by base visits, integrated over HEMISPHERE."""
    e = st.brdf_cos(s, omega_o, HEMISPHERE, paths, seed, split_base=True)
    return (e.mean * HEMISPHERE_W[:, None]).sum(axis=0), (e.later * HEMISPHERE_W[:, None]).sum(axis=0)


def share(eta, roughness, theta_o, paths=3000, seed=0):
    """(walk, model) share of the base's light that leaves after later visits, RGB each."""
    s = slab(eta, roughness)
    first, later = split_albedo(s, st.in_plane(theta_o), paths, seed)
    returned, trapped = R.conductor_albedos_under(s.base.n, s.base.k, eta)
    model = R.trapped_share("SMOOTH_COATING", np.cos(np.radians(theta_o)), top_ior=eta, base_roughness=roughness,
                            base_albedo=returned, trapped_albedo=trapped)
    return later / (first + later), np.asarray(model)


def retro(eta, roughness, views=(0.0, 10.0, 20.0, 30.0, 40.0, 50.0), paths=6000, seed=0):
    """Retro-reflection (light at the view, f(v, v) cos) over views: what the truth furnace's highlight probe
    reads ring by ring, which at view theta is the lobe 2 theta from its mirror direction -- its tail, not its
    peak. Returns (first, whole) per view: the walk's first lobe over one GGX of alpha eta, and the walk's
    whole over the shipped two lobes (alpha eta, and trapped_alpha's with the walk's later share); single-
    scatter GGX, each ratio normalised at the first view (> 1: the walk is heavier there than the model)."""
    s = slab(eta, roughness)
    a1 = seen_alpha(eta, roughness)
    a2 = float(evaluate(F.trapped_alpha, seen_alpha=a1))
    out = []
    for v in views:
        e = st.brdf_cos(s, st.in_plane(v), st.in_plane(np.array([v])), paths, seed, split_base=True)
        first, later = float(e.mean.mean()), float(e.later.mean())
        g1, g2 = ggx_slice(v, np.array([v]), a1)[0], ggx_slice(v, np.array([v]), a2)[0]
        share = later / (first + later)
        out.append((first / g1, (first + later) / ((1.0 - share) * g1 + share * g2)))
    out = np.array(out)
    return out / out[0]


def _main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    paths = int(argv[argv.index("--paths") + 1]) if "--paths" in argv else 3000
    if "--retro" in argv:
        print("eta  rough | retro-reflection at views 0-50 deg, walk over model, normalised at 0: "
              "first lobe over alpha eta / whole over the two lobes")
        for eta in (1.5, 2.5):
            r = retro(eta, 0.3, paths=2 * paths)
            print(f"{eta:3.1f}  0.30  {np.round(r[:, 0], 2)} / {np.round(r[:, 1], 2)}", flush=True)
        return
    print("eta  rough  view | alpha: first  later  model(later) | share (R,G,B): walk / model")
    for eta in (1.5, 2.0, 2.5, 3.0):
        for r in (0.2, 0.3, 0.45, 0.6):
            for view in (0.0, 30.0, 55.0):
                first, later = lobes(eta, r, view, paths)
                model = float(evaluate(F.trapped_alpha, seen_alpha=seen_alpha(eta, r)))
                walk, ms = share(eta, r, view, paths)
                print(f"{eta:3.1f}  {r:4.2f}  {view:4.0f} | {first:.3f}  {later:.3f}  {model:.3f} | "
                      f"{np.round(walk, 3)} / {np.round(ms, 3)}", flush=True)


if __name__ == "__main__":
    _main()
