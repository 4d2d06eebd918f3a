"""The rough dielectric top's reflection albedo the native Fresnel mix takes (formulas.top_albedo): its fit
TOP_ALBEDO_FIT is current against the random walk over black (lab/lama_lab/top_albedo.py, stored in
lab/lama_lab/data/top_albedo.npz), the stored walk is today's, and its limits are the smooth Fresnel's."""

import numpy as np
import pytest

from lama_lab import top_albedo as T
from lama_layers.core.physics import formulas as F
from lama_layers.core.physics.ops import evaluate

BELOW_85 = np.asarray(T.VIEWS_DEG) <= 85.0


@pytest.mark.unit
def test_01_shipped_fit_is_current():
    """Against the walk (IOR 1.05-3, roughness 0-1) at 0-85 degrees: within 0.007 on average and 0.07 at most, a
    refit no better by more than a little, and more than three times closer than the smooth Fresnel (what the
    native top took before it took the roughness: 0.47 too bright at 85 degrees)."""
    t, _err = T.table()
    shipped = np.abs(T.fitted() - t)[..., BELOW_85]
    refit = np.abs(T.fitted(T.fit(t, iterations=40)) - t)[..., BELOW_85]
    c, e, _r = T._grid()
    smooth = np.abs(evaluate(F.fresnel_dielectric, cos_i=c, eta=e) - t)[..., BELOW_85]
    assert shipped.mean() <= 0.007 and shipped.max() <= 0.07, (shipped.mean(), shipped.max())
    assert shipped.mean() <= 1.1 * refit.mean() + 2e-4, f"rerun python -m lama_lab.top_albedo: {shipped.mean()}"
    assert smooth.mean() > 3.0 * shipped.mean(), (smooth.mean(), shipped.mean())


@pytest.mark.unit
def test_02_stored_walk_is_todays():
    """The walk is deterministic (a seed per point): three of the stored slabs, recomputed, are the stored ones;
    the smooth interfaces' are the Fresnel within their noise."""
    t, err = T.table()
    picks = [(0, 3), (3, 5), (7, 7)]  # (IOR index, roughness index)
    for i, j in picks:
        mean, _e = T.walk(iors=(T.IORS[i],), roughness=(T.ROUGHNESS[j],))
        np.testing.assert_allclose(mean[0, 0], t[i, j], rtol=1e-9, atol=1e-12,
                                   err_msg="rerun python -m lama_lab.top_albedo table")
    c = np.cos(np.radians(T.VIEWS_DEG))
    for i, ior in enumerate(T.IORS):
        exact = evaluate(F.fresnel_dielectric, cos_i=c, eta=ior)
        assert np.all(np.abs(t[i, 0] - exact) <= 4.0 * err[i, 0] + 1e-3), (ior, t[i, 0], exact)


@pytest.mark.unit
def test_03_limits():
    """Roughness 0: exactly the smooth Fresnel. IOR 1: no interface, nothing reflected. An albedo in [0, 1],
    falling with the roughness at normal view and at grazing (the rough facets' light goes in, not back)."""
    c = np.cos(np.radians([0.0, 30.0, 60.0, 75.0, 85.0, 89.9]))
    for eta in (1.05, 1.5, 3.0):
        np.testing.assert_allclose(evaluate(F.top_albedo, cos_o=c, eta=eta, roughness=0.0),
                                   evaluate(F.fresnel_dielectric, cos_i=c, eta=eta), rtol=1e-12)
    for r in (0.0, 0.5, 1.0):
        np.testing.assert_array_equal(evaluate(F.top_albedo, cos_o=c, eta=1.0, roughness=r), 0.0)
    rough = np.linspace(0.0, 1.0, 21)
    for eta in (1.1, 1.5, 2.2, 3.0):
        e = np.array([evaluate(F.top_albedo, cos_o=c, eta=eta, roughness=r) for r in rough])
        assert np.all((e >= 0.0) & (e <= 1.0)), (eta, e)
        assert np.all(np.diff(e[:, [0, -2]], axis=0) <= 1e-12), (eta, e[:, [0, -2]])
