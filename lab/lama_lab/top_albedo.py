"""The directional albedo of a rough dielectric top's reflection: what the native top's Fresnel mix takes.

Cycles' ``layer()`` dims what lies under a dielectric top by the albedo of its reflection, which it takes from a
table; the native implementation mixes the base with a Glossy BSDF by a factor it has to compute
(``formulas.native_dielectric_top``), ``formulas.top_albedo``: the smooth Fresnel at a cosine moved toward the
normal, scaled, F(sqrt(c^2 + (1 - c^2) u^2), eta) v, with u and v functions of the roughness alone
(``formulas.TOP_ALBEDO_FIT``), so that for a constant roughness and IOR they fold and the mix costs what the
smooth Fresnel does and a few nodes.

``table`` is the random walk's albedo of a rough dielectric interface over ``Black`` (what it transmits does not
come back; ``lama_lab.stochastic``, multiple scattering between the facets included) over ``IORS`` x
``ROUGHNESS`` x ``VIEWS_DEG``; it is stored in ``data/top_albedo.npz`` (``python -m lama_lab.top_albedo table``
rewrites it, about a minute). ``fit`` fits the constants to it; ``tests/test_top_albedo.py`` checks both are
current. The hand-made form before (F(c + (1 - c) alpha) / (1 + 1.5 alpha^2)) was 0.012 off it on average at
0-85 degrees, too dark by 0.02-0.03 at 65-75 degrees under roughness 0.3-0.6, which left the native coatings
darker than the OSL ones there; its fitted linear shift F(c + (1 - c) u) 0.0061, still too dark at 65-80 degrees
and too bright at 85 under roughness 0.2-0.45; the quadrature shift 0.0044 (docs/NOTES.md).

    PYTHONPATH=addon:lab python -m lama_lab.top_albedo          (the fit's errors, and a refit)
    PYTHONPATH=addon:lab python -m lama_lab.top_albedo table    (rewrite the stored walk)
"""

import sys
import time
from pathlib import Path

import numpy as np

from lama_layers.core.physics import formulas as F
from lama_layers.core.physics.ops import evaluate

from . import stochastic as S
from .escape import least_squares, patched

IORS = (1.05, 1.1, 1.3, 1.5, 1.8, 2.2, 2.6, 3.0)
ROUGHNESS = (0.0, 0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0)
VIEWS_DEG = (0.0, 20.0, 40.0, 55.0, 65.0, 75.0, 80.0, 85.0, 89.0)
PATHS = 20000
SEED = 3
GRAZING_WEIGHT = 0.3  # the 89-degree column counts less in the fit: a sliver of any image
TABLE_PATH = Path(__file__).resolve().parent / "data" / "top_albedo.npz"


def slab(ior, roughness):
    """A dielectric interface over Black: the walk's albedo of it is the interface's reflection alone."""
    return S.Slab((S.dielectric(ior, roughness),), S.Black())


def walk(iors=IORS, roughness=ROUGHNESS, views_deg=VIEWS_DEG, paths=PATHS, seed=SEED):
    """(albedo, stderr), each (iors, roughness, views): the walk's, grey (the interface has no colour)."""
    cos_o = np.cos(np.radians(views_deg))
    mean = np.zeros((len(iors), len(roughness), len(views_deg)))
    err = np.zeros_like(mean)
    for i, ior in enumerate(iors):
        for j, r in enumerate(roughness):
            e = S.albedo_grid([slab(ior, r)], cos_o, paths, seed)
            mean[i, j], err[i, j] = e.mean[0].mean(-1), e.stderr[0].mean(-1)
    return mean, err


def write_table(path=TABLE_PATH, log=print):
    t0 = time.perf_counter()
    mean, err = walk()
    np.savez(path, iors=IORS, roughness=ROUGHNESS, views_deg=VIEWS_DEG, paths=PATHS, seed=SEED, mean=mean,
             stderr=err)
    log(f"{path}: {mean.size} points, stderr max {err.max():.4f}, {time.perf_counter() - t0:.0f} s")


def table(path=TABLE_PATH):
    """(albedo, stderr) as stored; the grid it was computed on must be today's."""
    with np.load(path, allow_pickle=False) as z:
        for name, value in (("iors", IORS), ("roughness", ROUGHNESS), ("views_deg", VIEWS_DEG)):
            if not np.array_equal(z[name], value):
                raise ValueError(f"{path}: its {name} is not today's grid; rerun python -m lama_lab.top_albedo table")
        return z["mean"], z["stderr"]


def _grid():
    e, r, d = np.meshgrid(IORS, ROUGHNESS, VIEWS_DEG, indexing="ij")
    return np.cos(np.radians(d)), e, r


def fitted(theta=None):
    """formulas.top_albedo on the grid with TOP_ALBEDO_FIT = theta (the shipped one by default)."""
    c, e, r = _grid()
    with patched(TOP_ALBEDO_FIT=theta):
        return evaluate(F.top_albedo, cos_o=c, eta=e, roughness=r)


def weights():
    w = np.ones((len(IORS), len(ROUGHNESS), len(VIEWS_DEG)))
    w[..., np.asarray(VIEWS_DEG) > 85.0] = GRAZING_WEIGHT
    return w


def fit(t, start=None, iterations=300):
    """Least squares (Levenberg-Marquardt) of TOP_ALBEDO_FIT to the walk's albedo t, the grazing column weighted
    by GRAZING_WEIGHT."""
    w = weights()
    return least_squares(lambda x: (w * (fitted(x) - t)).ravel(),
                         F.TOP_ALBEDO_FIT if start is None else start, iterations)


def main(argv):
    if argv[:1] == ["table"]:
        write_table()
        return 0
    t, _err = table()
    below = np.asarray(VIEWS_DEG) <= 85.0
    e = np.abs(fitted() - t)
    print(f"shipped TOP_ALBEDO_FIT: mean {e.mean():.4f}, at 0-85 degrees {e[..., below].mean():.4f} "
          f"(max {e[..., below].max():.4f})")
    th = fit(t)
    e = np.abs(fitted(th) - t)
    print("refit", tuple(round(float(x), 4) for x in th), f"mean {e.mean():.4f}, at 0-85 degrees "
          f"{e[..., below].mean():.4f} (max {e[..., below].max():.4f})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
