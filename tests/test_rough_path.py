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
