"""The path the light a rough top refracts takes through the coat (formulas.rough_refracted_cos): the fit
ROUGH_PATH_FIT is current against lab/lama_lab/rough_path.py's sampling, far closer to it than the smooth
refraction, exactly the smooth refraction for a smooth top and the straight ray where the top is no interface, and
further from the normal than the smooth refraction, the more the rougher and the more grazing the view."""

import numpy as np
import pytest

from lama_lab import rough_path as P
from lama_layers.core.physics import formulas as F
from lama_layers.core.physics.ops import evaluate


@pytest.mark.unit
def test_01_shipped_fit_is_current():
    """Against today's sampling (IOR 1.05-3, roughness 0.1-1, views 0-85 degrees), in the transmittance through an
    optical depth of 0.5: within 0.02 on average and 0.2 at most, a refit no better by more than a little, and
    more than three times closer than the smooth refraction's path."""
    t = P.table()
    shipped = np.abs(P.errors(t, P.fitted()))
    refit = np.abs(P.errors(t, P.fitted(P.fit(t, iterations=60))))
    smooth = np.abs(P.errors(t, P.smooth()))
    assert shipped.mean() <= 0.02 and shipped.max() <= 0.2, (shipped.mean(), shipped.max())
    assert shipped.mean() <= 1.1 * refit.mean() + 2e-4, f"rerun python -m lama_lab.rough_path: {shipped.mean()}"
    assert smooth.mean() > 3.0 * shipped.mean(), (smooth.mean(), shipped.mean())


@pytest.mark.unit
def test_02_limits():
    """Smooth: refracted_cos. No interface (eta 1): cos_o, the straight ray, however rough. Rough: further from the
    normal than the smooth refraction, the more the rougher and the more grazing the view; at normal view exactly
    the smooth refraction (the normal itself). Always a cosine in (0, 1]."""
    c = np.cos(np.radians([0.0, 30.0, 60.0, 75.0, 85.0, 89.9]))
    for eta in (1.05, 1.5, 3.0):
        np.testing.assert_allclose(evaluate(F.rough_refracted_cos, cos_o=c, eta=eta, roughness=0.0),
                                   evaluate(F.refracted_cos, cos_o=c, eta=eta), rtol=1e-12)
    for r in (0.0, 0.5, 1.0):
        np.testing.assert_allclose(evaluate(F.rough_refracted_cos, cos_o=c, eta=1.0, roughness=r),
                                   np.clip(c, 1e-4, 1.0), rtol=1e-12)
    for eta in (1.1, 1.5, 2.2, 3.0):
        smooth = evaluate(F.refracted_cos, cos_o=c, eta=eta)
        mu = np.array([evaluate(F.rough_refracted_cos, cos_o=c, eta=eta, roughness=r) for r in (0.2, 0.45, 0.7, 1.0)])
        assert np.all(mu > 0.0) and np.all(mu <= smooth + 1e-12), (eta, mu)
        assert np.all(np.diff(mu[:, 1:], axis=0) < 0.0) and np.all(np.diff(mu, axis=1) < 0.0), (eta, mu)
        np.testing.assert_allclose(mu[:, 0], 1.0, rtol=1e-12)


@pytest.mark.unit
def test_03_tir_share_fit_is_current():
    """formulas.tir_share (TIR_SHARE_ALPHA) against today's sampling of a rough coat's refraction beyond a less dense
    base's critical angle (coats of IOR 1.3-3 over bases of 1.33-1.7, roughness 0.1-0.8, views 0-85 degrees): within
    0.02 on average, 0.3 at most, a refit no better by more than a little; the coat's roughness reaching it as Rough
    Coating's floor. The sampling's share is 0 for a smooth-ish coat near the normal and most of the light at
    grazing under rough dense coats (IOR 3 over 1.33, roughness 0.6, 75 degrees: above 0.75)."""
    t = P.tir_table()
    shipped = np.abs(P.tir_fitted() - t)
    refit = np.abs(P.tir_fitted(P.fit_tir(t, iterations=30)) - t)
    assert shipped.mean() <= 0.02 and shipped.max() <= 0.3, (shipped.mean(), shipped.max())
    assert shipped.mean() <= 1.1 * refit.mean() + 2e-4, f"rerun python -m lama_lab.rough_path: {shipped.mean()}"
    cases = P.tir_cases()
    assert t[cases.index((3.0, 1.33, 0.6, 75.0))] > 0.75 and t[cases.index((1.6, 1.5, 0.1, 0.0))] < 1e-6


@pytest.mark.unit
def test_04_tir_share_limits():
    """0 without a coat, under a smooth one (no floor), over a base as dense as the coat or denser, and where the
    coat is no interface; in [0, 1], growing with the coat's roughness and toward grazing."""
    c = np.cos(np.radians([0.0, 30.0, 60.0, 75.0, 85.0]))

    def share(view_eta=3.0, ratio=0.5, floor=0.6):
        return evaluate(F.tir_share, cos_o=c, view_eta=view_eta, ior_ratio=ratio, scatter_floor=floor)

    for kw in ({"view_eta": 1.0}, {"floor": 0.0}, {"ratio": 1.0}, {"ratio": 1.4}):
        np.testing.assert_array_equal(share(**kw), 0.0, err_msg=str(kw))
    rising = np.array([share(floor=f) for f in (0.1, 0.3, 0.6, 0.9)])
    assert np.all((rising >= 0.0) & (rising <= 1.0)), rising
    assert np.all(np.diff(rising, axis=0) >= -1e-12) and np.all(np.diff(rising, axis=1) >= -1e-12), rising
    assert rising[2, -1] > 0.5 and rising[0, 0] < 1e-3, rising
