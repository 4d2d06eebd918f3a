"""Rough Coating through the whole chain (numpy) against the random walk, for metals under smooth coats
(lab/lama_lab/escape_chain.py): the level it holds today, and that the chain is the one the layer evaluates (a
smooth, clear coat of IOR 1 gives the bare metal's Fresnel times its own multi-GGX darkening)."""

import numpy as np
import pytest

from lama_lab import escape_chain as EC
from lama_lab import stochastic as S
from lama_layers.core.physics import formulas as F
from lama_layers.core.physics.ops import evaluate

pytestmark = pytest.mark.unit


def test_01_the_chain_holds_its_level():
    """Measured on the reference table's metals under smooth coats (24 slabs x 6 views x RGB): mean |error|
    0.0044, 0.0043 at 0-75 degrees, max 0.039, within 0.004 at every view on average (the previous escape model:
    0.0110, 0.0096 and 0.090, 0.005-0.011 too bright at 30-75 degrees). The test allows 10 % more."""
    table = S.reference_table()
    e = EC.errors(table)
    assert e.shape == (24, 6, 3) and np.isfinite(e).all()
    mean, mean_0_75, worst = EC.summary(e)
    assert mean <= 1.1 * 0.0044 and mean_0_75 <= 1.1 * 0.0043 and worst <= 1.1 * 0.039, (mean, mean_0_75, worst)
    assert np.all(np.abs(e.mean(axis=(0, 2))) < 0.006), "no view is biased"


def test_03_shipped_escape_trap_is_the_fit():
    """formulas.ESCAPE_TRAP is the fit of the trapped light's escape to the full walk through the chain
    (escape_chain.METALS: gold and copper of roughness 0.1-0.7 under clear coats of IOR 1.5-3, views 0-80
    degrees, each view weighted by the share of a sphere's image it covers): refitting does not do noticeably
    better. Measured: mean |error| 0.0053, max 0.068 (the rate fitted to escape.random_walk instead, (0.4708,
    0.0283) with n = 2: 0.0125, 0.089)."""
    walk = EC.metal_walk()
    shipped = EC.metal_errors(walk)
    refit = EC.metal_errors(walk, EC.fit_trap(walk, iterations=8))
    weights = EC.METAL_WEIGHTS[None, :, None]
    rms = [float(np.sqrt(np.mean(weights * e**2))) for e in (shipped, refit)]
    assert rms[0] <= 1.05 * rms[1] + 1e-4, f"rerun python -m lama_lab.escape_chain: shipped {rms[0]}, refit {rms[1]}"
    mean, _, worst = EC.summary(shipped)
    assert mean <= 0.006 and worst <= 0.075, (mean, worst)


def test_02_without_an_interface_the_chain_is_the_bare_metal():
    """A coat of IOR 1 (no interface, no absorption) over gold of roughness 0.3: the chain gives the metal's
    Fresnel times its own darkening M(f0, alpha), exactly (what the comparison set's IOR 1 case renders)."""
    n, k = (np.array(v) for v in EC.GOLD)
    slab = S.Slab((S.Coat(ior=1.0),), S.Conductor(tuple(n), tuple(k), 0.3))
    mu = np.array([1.0, 0.5, 0.1])
    got = EC.albedo(slab, mu)
    f0 = evaluate(F.conductor_albedo, n=n, k=k, tint=np.ones(3))
    own = evaluate(F.multiscatter_fresnel, fresnel=f0, alpha=evaluate(F.alpha, roughness=0.3))
    expect = evaluate(F.fresnel_conductor, cos_i=mu, n=n, k=k) * own
    np.testing.assert_allclose(got, expect, rtol=1e-9, atol=1e-12)
