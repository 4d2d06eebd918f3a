"""Rough Coating through the whole chain against the random walk, and the fit of ESCAPE_TRAP to it.

``formulas.ESCAPE_FIT`` is the fit to ``escape.py``'s integration of the share of a base's lobe inside the escape
cone (and of what leaves at once); the light beyond the cone, trapped by total internal reflection, leaves at
``formulas.ESCAPE_TRAP``'s rate per bounce, which only a walk through the layer measures. ``fit_trap`` fits it to
the full walk (``stochastic.albedo_grid``: the microsurface walk validated against the geometric truth,
``truth_furnace``) through the chain, on METALS: gold and copper of roughness 0.1-0.7 under smooth clear coats of
IOR 1.5-3, views 0-80 degrees. ``errors`` measures the chain on the reference table's metals under smooth coats
(``stochastic.reference_table()``: clear and tinted, IOR 1.1-3, roughness up to 0.3, views 0-85 degrees), or under
its rough ones; ``rough_grid_errors`` on ROUGH_CASES, 432 metals under rough coats walked once and stored (what the
rough coat's terms, formulas.SCATTER_INSIDE and FORWARD_ETA, are fitted on with the table's rough coats: fit_rough).
``mean_path`` measures, on the walk and the chain alike, how far the light that leaves has travelled in the coat (what
its absorption sees, and the albedo of a clear coat does not: how much light was trapped, and for how long).

The chain, per slab and view (numpy, the formulas as the layer evaluates them): the top's reflection F (the
Fresnel under a smooth coat, top_albedo under a rough one), then the base's share (1 - F) F_b(mu_t) M(f0, alpha) w,
F_b the metal's Fresnel relative to the coat at the refracted angle, M its own multi-GGX darkening
(``multiscatter_fresnel``: what the closure keeps with ``lobe_energy``), w ``base_weight`` (Rough Coating) with
``albedo_under``'s albedos. ``tests/test_escape_chain.py`` holds its levels and that the shipped ESCAPE_TRAP and
ROUGH_TERMS are the fits.

    PYTHONPATH=addon:lab python -m lama_lab.escape_chain    (the chain's errors, and ESCAPE_TRAP refitted)
    PYTHONPATH=addon:lab python -m lama_lab.escape_chain --split [--paths N]   (first and later light, chain
        against the walk split by base visits, on METALS of roughness >= 0.2: about 10 min at 3000 paths)
    PYTHONPATH=addon:lab python -m lama_lab.escape_chain rough-grid   (walks ROUGH_CASES again into ROUGH_GRID_PATH:
        about 4 min on 2 cores)
    PYTHONPATH=addon:lab python -m lama_lab.escape_chain rough-fit   (ROUGH_TERMS refitted: about 1 min)
"""

import dataclasses
from pathlib import Path

import numpy as np

from lama_layers.core import presets
from lama_layers.core.physics import formulas as F
from lama_layers.core.physics import reference as R
from lama_layers.core.physics.ops import evaluate

from . import escape, trapped
from . import stochastic as S

GOLD = presets.conductor("gold")


def slabs(table, rough=False):
    """Indices of the table's metals under one smooth coat (rough: under one rough coat)."""
    return [i for i, s in enumerate(table.slabs)
            if len(s.coats) == 1 and isinstance(s.base, S.Conductor) and (s.coats[0].roughness > 0.0) == rough]


def albedo(slab, cos_o):
    """Rough Coating's directional albedo of ``slab`` (a metal under one coat) at cos_o (M,): (M, 3). Under a rough
    coat the top's reflection is top_albedo (the native top's fit to the walk, 0.006 off on average), which is the
    smooth Fresnel exactly under a smooth one."""
    coat, base = slab.coats[0], slab.base
    eta = coat.ior
    n, k = np.array(base.n), np.array(base.k)
    f0 = evaluate(F.conductor_albedo, n=n / eta, k=k / eta, tint=np.ones(3))
    E, Et = R.conductor_albedos_under(n, k, eta)
    own = evaluate(F.multiscatter_fresnel, fresnel=f0, alpha=evaluate(F.alpha, roughness=base.roughness))
    mu = np.asarray(cos_o, float)
    top = evaluate(F.top_albedo, cos_o=mu, eta=np.full(mu.shape, eta),
                   roughness=np.full(mu.shape, coat.roughness))[..., None]
    mu_t = evaluate(F.refracted_cos, cos_o=mu, eta=np.full(mu.shape, eta))
    fb = evaluate(F.fresnel_conductor, cos_i=mu_t, n=n / eta, k=k / eta)
    w = R.base_weight("ROUGH_COATING", mu, top_ior=eta, absorption_color=coat.absorption_color,
                      absorption_radius=coat.absorption_radius, top_thickness=coat.thickness,
                      base_roughness=base.roughness, base_albedo=E, trapped_albedo=Et, top_roughness=coat.roughness)
    return top + (1.0 - top) * fb * own * w


def errors(table, rough=False):
    """Rough Coating minus the reference table's walk, (slabs, views, RGB), for its metals under smooth coats
    (rough: under rough coats)."""
    return np.array([albedo(table.slabs[i], table.cos_o) - table.mean[i] for i in slabs(table, rough)])


# The metals ESCAPE_TRAP is fitted on: gold and copper of roughness 0.1-0.7 under smooth clear coats of IOR 1.5-3,
# views 0-80 degrees, walked by stochastic.albedo_grid (deterministic per point).
METALS = tuple((metal, eta, r) for metal in ("gold", "copper") for eta in (1.5, 2.0, 2.5, 3.0)
               for r in (0.1, 0.2, 0.3, 0.4, 0.5, 0.7))
METAL_COS = (1.0, 0.866, 0.643, 0.342, 0.174)
METAL_PATHS = 8000
# Errors count as much of an image as they cover: each view's share of a sphere seen orthographically (the band of
# the disc between the views' midpoints, sin^2 theta).
_THETA = np.degrees(np.arccos(METAL_COS))
_EDGES = np.radians(np.r_[0.0, 0.5 * (_THETA[1:] + _THETA[:-1]), 90.0])
METAL_WEIGHTS = np.diff(np.sin(_EDGES) ** 2)


def metal_slab(metal, eta, roughness):
    """A preset metal of this roughness under one smooth clear coat of IOR eta."""
    return S.Slab(coats=(S.Coat(ior=eta),), base=S.Conductor(*presets.conductor(metal), roughness))


def metal_slabs():
    return [metal_slab(*c) for c in METALS]


def metal_walk(paths=METAL_PATHS):
    """The walk's directional albedo of metal_slabs() at METAL_COS: (slabs, views, RGB)."""
    return S.albedo_grid(metal_slabs(), METAL_COS, paths=paths).mean


def metal_errors(walk, trap=None):
    """Rough Coating minus metal_walk()'s walk, (slabs, views, RGB), with ESCAPE_TRAP = trap (the shipped one)."""
    with escape.constants(trap=trap):
        return np.array([albedo(s, np.array(METAL_COS)) - w for s, w in zip(metal_slabs(), walk, strict=True)])


def fit_trap(walk, start=None, iterations=40):
    """Least squares (Levenberg-Marquardt) of ESCAPE_TRAP to metal_walk(), each view weighted by METAL_WEIGHTS,
    ESCAPE_FIT as shipped."""
    weights = np.sqrt(METAL_WEIGHTS)[None, :, None]
    return escape.least_squares(lambda x: (metal_errors(walk, x) * weights).ravel(),
                                start if start is not None else F.ESCAPE_TRAP, iterations)


def split_parts(slab, cos_o):
    """Rough Coating's light from the base of ``slab`` (a metal under one smooth coat) at cos_o (M,), split as the
    layer splits it: (what leaves after the base's first visit, what leaves after further visits), (M, 3) each --
    the base's light in ``albedo`` (the top's Fresnel taken off) split by the share the layer hands its base
    (``reference.trapped_share``)."""
    coat, base = slab.coats[0], slab.base
    mu = np.asarray(cos_o, float)
    top = evaluate(F.fresnel_dielectric, cos_i=mu, eta=np.full(mu.shape, coat.ior))[..., None]
    E, Et = R.conductor_albedos_under(np.array(base.n), np.array(base.k), coat.ior)
    share = R.trapped_share("ROUGH_COATING", mu, top_ior=coat.ior, base_roughness=base.roughness, base_albedo=E,
                            trapped_albedo=Et, top_roughness=0.0)
    light = albedo(slab, mu) - top
    return light * (1.0 - share), light * share


# The split walk's exit directions (trapped.HEMISPHERE, 600 points) resolve a base's lobe from roughness 0.2 up: there
# the split's sum is within 0.007 of metal_walk()'s albedo, at roughness 0.1 (GGX alpha 0.01) 0.3 off.
SPLIT_MIN_ROUGHNESS = 0.2
SPLIT_CASES = tuple(c for c in METALS if c[2] >= SPLIT_MIN_ROUGHNESS)


def split_walk(paths=3000, cases=None, cos_o=METAL_COS):
    """The walk split by base visits (``trapped.split_albedo``) against split_parts, at each case (SPLIT_CASES by
    default: METALS of roughness >= SPLIT_MIN_ROUGHNESS) and view: (walk first, walk later, chain first, chain later),
    (cases, views, RGB) each. Deterministic; about 3 s per point at 3000 paths on the project's machine."""
    cases = SPLIT_CASES if cases is None else cases
    rough = [c for c in cases if c[2] < SPLIT_MIN_ROUGHNESS]
    if rough:
        raise ValueError(f"split_walk cannot resolve a base smoother than roughness {SPLIT_MIN_ROUGHNESS} with its "
                         f"600 exit directions: {rough}; give cases of roughness >= {SPLIT_MIN_ROUGHNESS}")
    shape = (len(cases), len(cos_o), 3)
    out = [np.zeros(shape) for _ in range(4)]
    for i, case in enumerate(cases):
        slab = metal_slab(*case)
        for j, c in enumerate(cos_o):
            wo = np.array([np.sqrt(max(1.0 - c * c, 0.0)), 0.0, c])
            out[0][i, j], out[1][i, j] = trapped.split_albedo(slab, wo, paths)
        first, later = split_parts(slab, np.array(cos_o))
        out[2][i], out[3][i] = first, later
    return tuple(out)


# The metals under rough coats the rough coat's terms are judged on through the chain (ROUGH_TERMS fitted,
# rough_refracted_cos and the trapped light's rough escape judged, docs/NOTES.md): gold, copper and silver of
# roughness 0-0.45 under one coat of IOR 1.3 / 1.8 / 2.5 and roughness 0 / 0.2 / 0.45 / 0.7, clear or with one of two
# absorptions, at the reference table's views; walked by stochastic.albedo_grid (a seed per point), stored in
# ROUGH_GRID_PATH (python -m lama_lab.escape_chain rough-grid writes it: about 4 min on 2 cores).
ROUGH_ABSORPTIONS = {"clear": ((1.0, 1.0, 1.0), 1.0, 0.0), "blue": ((0.6, 0.7, 0.9), 1.0, 0.4),
                     "red": ((0.9, 0.45, 0.3), 1.0, 0.7)}
ROUGH_CASES = tuple((metal, r_base, eta, r_coat, absorption) for metal in ("gold", "copper", "silver")
                    for r_base in (0.0, 0.15, 0.3, 0.45) for eta in (1.3, 1.8, 2.5)
                    for r_coat in (0.0, 0.2, 0.45, 0.7) for absorption in ROUGH_ABSORPTIONS)
ROUGH_PATHS, ROUGH_SEED = 16384, 7
ROUGH_COS = np.cos(np.radians(S.TABLE_VIEWS_DEG))
ROUGH_GRID_PATH = Path(__file__).parent / "data" / "rough_metals.npz"


def rough_slab(case):
    """The slab of a ROUGH_CASES entry: (metal, base roughness, coat IOR, coat roughness, absorption name)."""
    metal, r_base, eta, r_coat, absorption = case
    color, radius, thickness = ROUGH_ABSORPTIONS[absorption]
    return S.Slab(coats=(S.Coat(eta, r_coat, color, radius, thickness),),
                  base=S.Conductor(*presets.conductor(metal), r_base))


def _rough_walk_one(case):
    return S.albedo_grid([rough_slab(case)], ROUGH_COS, paths=ROUGH_PATHS, seed=ROUGH_SEED).mean[0]


def rough_walk(cases=ROUGH_CASES, processes=1):
    """The walk's directional albedo of these cases at the table's views: (cases, views, RGB)."""
    if processes > 1:
        import multiprocessing

        with multiprocessing.Pool(processes) as pool:
            return np.array(pool.map(_rough_walk_one, cases, chunksize=4))
    return np.array([_rough_walk_one(c) for c in cases])


def write_rough_grid(path=ROUGH_GRID_PATH, processes=2):
    np.savez_compressed(path, mean=rough_walk(processes=processes), paths=ROUGH_PATHS, seed=ROUGH_SEED)


def rough_grid(path=ROUGH_GRID_PATH):
    """The stored walk of ROUGH_CASES: (cases, views, RGB)."""
    with np.load(path) as z:
        return z["mean"]


def rough_grid_errors(walk=None):
    """The chain minus the stored walk over ROUGH_CASES: (cases, views, RGB)."""
    walk = rough_grid() if walk is None else walk
    return np.array([albedo(rough_slab(c), ROUGH_COS) - w for c, w in zip(ROUGH_CASES, walk, strict=True)])


# The rough coat's terms fitted together through the chain (fit_rough), in this order (ROUGH_ESCAPE_FLOOR is
# rough_escape's own, chosen against its walk, escape.rough_transmission: through the chain it moves the means by
# 0.0001).
ROUGH_TERMS = ("SCATTER_INSIDE", "FORWARD_ETA")


def rough_terms():
    """The shipped values of ROUGH_TERMS."""
    return tuple(float(getattr(F, name)) for name in ROUGH_TERMS)


def rough_errors(terms=None, walk=None, table=None):
    """(the stored grid's errors, the reference table's rough-coat errors) with ROUGH_TERMS = terms (the shipped
    ones by default)."""
    table = S.reference_table() if table is None else table
    with escape.patched(**dict(zip(ROUGH_TERMS, terms or (None,) * len(ROUGH_TERMS), strict=True))):
        return rough_grid_errors(walk), errors(table, rough=True)


def fit_rough(start=None, iterations=12, walk=None, table=None):
    """Least squares (Levenberg-Marquardt) of ROUGH_TERMS to the stored grid and the reference table's metals under
    rough coats together, every view and channel counted once (the walk's own noise is under 0.002)."""
    walk = rough_grid() if walk is None else walk
    table = S.reference_table() if table is None else table

    def residuals(x):
        x = (x[0], max(x[1], 1e-2))
        grid, tab = rough_errors(x, walk, table)
        return np.concatenate([grid.ravel(), tab.ravel()])

    return escape.least_squares(residuals, rough_terms() if start is None else start, iterations)


# The path the coat's absorption sees: -d ln A / d sigma at a faint absorption (colour 1 - PATH_EPS against clear, the
# walk's two runs on one seed), in units of the coat's thickness. It tells how far the light that leaves has travelled
# in the coat, which the directional albedo of a clear coat does not: how much of it was trapped, and for how long.
PATH_EPS = 0.03


def _faint(slab, colour):
    coat = slab.coats[0]
    return S.Slab((dataclasses.replace(coat, absorption_color=(colour,) * 3, absorption_radius=1.0),) + slab.coats[1:],
                  slab.base)


def mean_path(slab, cos_o, paths=16384, seed=1):
    """(walk, chain): the mean path in the coat, over its thickness, of the light a metal under one coat (thickness >
    0) sends out at cos_o (M,), red channel, (M,) each; the walk's standard error is about 3 % at 16384 paths."""
    thickness = slab.coats[0].thickness
    if thickness <= 0.0:
        raise ValueError("mean_path needs a coat of some thickness")
    sigma = -np.log(1.0 - PATH_EPS)
    clear, faint = _faint(slab, 1.0), _faint(slab, 1.0 - PATH_EPS)
    mu = np.atleast_1d(np.asarray(cos_o, float))
    out = []
    for a0, a1 in ((S.albedo(clear, mu, paths, seed).mean, S.albedo(faint, mu, paths, seed).mean),
                   (albedo(clear, mu), albedo(faint, mu))):
        out.append(((a0 - a1) / (sigma * thickness * a0))[:, 0])
    return tuple(out)


def summary(e):
    """(mean |error|, mean |error| at the first five views, max |error|) of an errors() array (for the reference
    table those are 0-75 degrees)."""
    return float(np.abs(e).mean()), float(np.abs(e[:, :5]).mean()), float(np.abs(e).max())


def _print_split(paths):
    wf, wl, mf, ml = split_walk(paths)
    print("metal  IOR  rough | red, views", np.round(np.degrees(np.arccos(METAL_COS))), "| first: chain - walk | "
          "later: chain - walk")
    for i, (metal, eta, r) in enumerate(SPLIT_CASES):
        print(f"{metal:6s} {eta:3.1f}  {r:3.1f} | {np.round(mf[i, :, 0] - wf[i, :, 0], 3)} | "
              f"{np.round(ml[i, :, 0] - wl[i, :, 0], 3)}", flush=True)
    w = METAL_WEIGHTS[None, :, None]
    for name, d in (("first", mf - wf), ("later", ml - wl), ("sum", mf + ml - wf - wl)):
        print(f"{name}: weighted rms {np.sqrt(np.mean(w * d**2)):.4f}, mean signed per view "
              f"{np.round(d.mean(axis=(0, 2)), 4)}")


if __name__ == "__main__":
    import sys

    if "rough-grid" in sys.argv:
        write_rough_grid()
        sys.exit()
    if "rough-fit" in sys.argv:
        walk, table = rough_grid(), S.reference_table()
        refit = tuple(round(float(x), 4) for x in fit_rough(walk=walk, table=table))
        for label, terms in (("shipped ", rough_terms()), ("refitted", refit)):
            grid, tab = rough_errors(terms, walk, table)
            print(f"{label} {dict(zip(ROUGH_TERMS, terms, strict=True))}: grid mean / 0-75 / max",
                  np.round(summary(grid), 4), " table", np.round(summary(tab), 4))
        sys.exit()
    if "--split" in sys.argv:
        _print_split(int(sys.argv[sys.argv.index("--paths") + 1]) if "--paths" in sys.argv else 3000)
        sys.exit()
    print("reference table's metals, chain mean / 0-75 / max", np.round(summary(errors(S.reference_table())), 4))
    walk = metal_walk()
    for label, trap in (("shipped ", F.ESCAPE_TRAP), ("refitted", tuple(round(float(x), 4) for x in fit_trap(walk)))):
        print(f"{label} ESCAPE_TRAP {trap}  metals mean / max", np.round(summary(metal_errors(walk, trap))[::2], 4))
