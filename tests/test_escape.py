"""The coat's escape model (formulas.coating_weight for a glossy base) against numerical integration
and a random walk through the layer (lab/lama_lab/escape.py)."""

import numpy as np
import pytest

from lama_lab import escape
from lama_layers.core.physics import formulas as F
from lama_layers.core.physics.ops import evaluate

pytestmark = pytest.mark.unit

def test_01_shipped_escape_fit_is_current():
    """The constants in formulas.ESCAPE_FIT are the fit to today's integration: refitting them does
    not do noticeably better (a changed integrator or table shows up here). Measured: T within 0.017 on
    average, P within 0.015 (the previous 4-constant form of x alone: 0.036 and 0.043, 0.35 at most)."""
    t, p = escape.table()
    assert np.all((t >= 0) & (t <= p + 1e-9) & (p <= 1 + 1e-9)), "T is a part of P, P a share"
    shipped = escape.fit_error(t, p)
    refit = escape.fit_error(t, p, escape.fit(t, p, iterations=40))
    assert shipped[0] <= 1.05 * refit[0] + 1e-4, f"rerun python -m lama_lab.escape: shipped {shipped}, refit {refit}"
    assert shipped[1] <= 0.02 and shipped[2] <= 0.13 and shipped[3] <= 0.02, shipped


def _escape(c, r, e):
    return tuple(float(v) for v in evaluate(F.escape_in_cone, cos_o=np.float64(c), roughness=np.float64(r),
                                            eta=np.float64(e)))


def test_02_escape_limits():
    """A mirror's lobe stays inside the cone (P = x = 1) but at grazing, where its mirror direction is on the
    edge (half); without an interface the cone is the hemisphere (P = 1 however rough); a rough lobe spreads
    (P falls with alpha and eta, and toward grazing); always a share."""
    for e in (1.1, 1.5, 3.0):
        assert _escape(1.0, 0.0, e) == pytest.approx((1.0, 1.0), abs=1e-9)
        assert _escape(0.3, 0.0, e)[0] == pytest.approx(1.0, abs=1e-6)
        assert _escape(0.0, 0.0, e)[0] == pytest.approx(0.5, abs=1e-6)
    for c in (1.0, 0.5, 0.0):
        assert _escape(c, 1.0, 1.0) == (1.0, 1.0)
    assert _escape(1.0, 0.3, 1.5)[0] > _escape(1.0, 0.3, 3.0)[0] > _escape(1.0, 0.6, 3.0)[0]
    assert _escape(1.0, 0.3, 2.2)[0] > _escape(0.34, 0.3, 2.2)[0]
    grid = [_escape(c, r, e) for c in np.linspace(0, 1, 11) for r in (0, 0.3, 1) for e in (1.0, 1.0001, 1.5, 3.0)]
    assert all(0.0 <= p <= 1.0 and 0.0 <= x <= 1.0 for p, x in grid), grid


def test_03_mirror_base_is_the_exact_series():
    """x = 1 (roughness 0): the weight is tau^2 (1 - F) / (1 - E tau^2 F), the smooth coat's series."""
    for eta in (1.1, 1.5, 3.0):
        for c in (1.0, 0.5, 0.1):
            e = np.array([0.9, 0.5, 0.1])
            w, f = escape.model_weight(c, eta, 0.0, albedo=e)
            np.testing.assert_allclose(w, (1 - f) / (1 - e * f), rtol=1e-6)


def test_04_rough_conductor_under_a_coat_matches_the_random_walk():
    """Directional albedo of the base's share, (1 - F) w E, with the albedos the layer gives the weight
    (albedo_under), against escape.random_walk through a smooth coat over rough gold and copper
    (escape.WEIGHT_CASES: IOR 1.5-3, roughness 0.1-0.7, views 0-70 degrees). Measured: mean 0.023, max 0.066
    (the previous escape model: 0.041 and 0.111). This walk approximates the base's multiple scattering
    (a masked reflection reflects once more, mirrored up), which keeps a rough metal's trapped light trapped
    longer than the full walk does (stochastic.py, which ESCAPE_TRAP is fitted to: tests/test_escape_chain.py)."""
    e = np.abs(escape.weight_errors(escape.weight_walk())).max(axis=1)
    assert e.mean() <= 0.026 and e.max() <= 0.075, (e.mean(), e.max())
    # the case: rough gold (0.3) under IOR 2.2 at 70 degrees, which the first model had 0.12 too bright
    (err,) = np.abs(escape.weight_errors(escape.weight_walk(8000, cases=((0.342, 2.2, 0.3, "gold"),)))).max(axis=1)
    assert err <= 0.03, err


def _rough_escape(c, eta, r):
    fo = evaluate(F.fresnel_dielectric, cos_i=np.float64(c), eta=np.float64(eta))
    return float(evaluate(F.rough_escape, cos_o=np.float64(c), fresnel_o=fo, eta=np.float64(eta),
                          roughness=np.float64(r))), float(fo)


def test_05_rough_coat_lets_out_less_than_a_smooth_one():
    """formulas.rough_escape: what a rough coat lets out of the light inside heading up along the refracted
    view, against the random walk over its multiple-scattering microsurface, on points and seeds apart from the
    fit's (test_05b): mean |error| 0.0106, max 0.034 (0.0194 / 0.109 before the second facet's escape,
    ROUGH_ESCAPE_AGAIN), where the smooth interface's 1 - F is 0.12 off on average (0.39 at IOR 3, roughness 0.6,
    normal view: 0.75 against 0.36)."""
    errors, smooth = [], []
    for eta in (1.1, 1.5, 2.2, 3.0):
        for r in (0.3, 0.6):
            for deg in (0.0, 50.0, 75.0):
                c = float(np.cos(np.radians(deg)))
                walk = escape.rough_transmission(c, eta, r, paths=6000, seed=int(100 * eta + 10 * r + deg))
                model, fo = _rough_escape(c, eta, r)
                errors.append(abs(model - walk))
                smooth.append(abs(1.0 - fo - walk))
    assert np.mean(errors) <= 0.012 and np.max(errors) <= 0.04, (np.mean(errors), np.max(errors))
    assert np.mean(smooth) >= 3 * np.mean(errors), "the smooth interface is not what the walk does"


def test_05b_the_second_facets_escape_is_the_fit_and_earns_its_place():
    """formulas.ROUGH_ESCAPE_AGAIN is the least-squares fit of rough_escape to its walk (escape.rough_walk: IOR
    1.1-3, roughness 0.1-0.6, views 0-85 degrees, 120 points): refitting does not do better. Measured: mean |error|
    0.0117, max 0.090; without it (q0 = 0) 0.0189 / 0.106, too little let out under low-IOR rough coats (IOR 1.1,
    roughness 0.6, 75 degrees: -0.106 -> 0.000)."""
    walk = escape.rough_walk()
    shipped = np.abs(escape.rough_model(None) - walk)
    refit = np.abs(escape.rough_model(tuple(escape.fit_rough_again(walk, iterations=10))) - walk)
    assert shipped.mean() <= 1.01 * refit.mean() + 1e-5, ("rerun python -m lama_lab.escape", shipped.mean(),
                                                          refit.mean())
    assert shipped.mean() <= 0.013 and shipped.max() <= 0.1, (shipped.mean(), shipped.max())
    q0, k, p = F.ROUGH_ESCAPE_AGAIN
    without = np.abs(escape.rough_model((0.0, k, p)) - walk)
    assert without.mean() > shipped.mean() + 0.005, (without.mean(), shipped.mean())


def test_06_rough_escape_limits():
    """Smooth: exactly 1 - F. IOR 1 (no interface): everything, however rough. At normal view: the GGX slopes
    within the critical angle, g = 1 / (1 + alpha^2 (eta^2 - 1)), of 1 - F, and of the rest the share q that a
    second facet lets out (ROUGH_ESCAPE_AGAIN): (g + (1 - g) q) (1 - F). Always within [0, 1]."""
    q0, k, p = F.ROUGH_ESCAPE_AGAIN
    for eta in (1.1, 1.5, 3.0):
        for c in (1.0, 0.5, 0.1, 0.0):
            t, fo = _rough_escape(c, eta, 0.0)
            assert t == pytest.approx(1.0 - fo, abs=1e-12)
        t, fo = _rough_escape(1.0, eta, 0.6)
        g = 1.0 / (1.0 + 0.36**2 * (eta * eta - 1.0))
        q = min(q0 * 0.36**p * np.exp(-k * (eta - 1.0)), 1.0)
        assert t == pytest.approx((g + (1.0 - g) * q) * (1.0 - fo), rel=1e-9)
    for c in (1.0, 0.5, 0.01):
        assert _rough_escape(c, 1.0, 0.8)[0] == pytest.approx(1.0, abs=1e-12)
    grid = [_rough_escape(c, e, r) for c in np.linspace(0, 1, 11) for e in (1.001, 1.5, 3.0) for r in (0, 0.5, 1)]
    assert all(0.0 <= t <= 1.0 for t, _ in grid)
