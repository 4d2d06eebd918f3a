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
    """Measured (shipped ESCAPE_FIT, 24 slabs x 6 views x RGB): mean |error| 0.0110, 0.0096 at 0-75 degrees,
    max 0.090 -- right at normal view (mean signed error -0.0005), too bright by 0.005-0.011 at 30-75 degrees
    (the escape model's view dependence, docs/NOTES.md). The test allows 10 % more; lower it as it improves."""
    table = S.reference_table()
    e = EC.errors(table)
    assert e.shape == (24, 6, 3) and np.isfinite(e).all()
    mean, mean_0_75, worst = EC.summary(e)
    assert mean <= 1.1 * 0.0110 and mean_0_75 <= 1.1 * 0.0096 and worst <= 1.1 * 0.090, (mean, mean_0_75, worst)
    assert abs(e.mean(axis=(0, 2))[0]) < 0.003, "right at normal view"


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
