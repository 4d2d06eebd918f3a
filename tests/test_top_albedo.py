"""The rough dielectric top's reflection albedo the native Fresnel mix takes (formulas.top_albedo): its fit
TOP_ALBEDO_FIT is current against the random walk over black (lab/lama_lab/top_albedo.py, stored in
lab/lama_lab/data/top_albedo.npz), the stored walk is today's, and its limits are the smooth Fresnel's."""

import numpy as np
import pytest

from lama_lab import stochastic as S
from lama_lab import top_albedo as T
from lama_layers.core.physics import formulas as F
from lama_layers.core.physics import reference as ref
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


def _diffuse_under_rough_coats(table):
    """The layer (top_albedo over Rough Coating's weight, formulas evaluated in numpy) minus the walk, (slabs, views,
    RGB), for the reference table's diffuse bases under 0.3- and 0.6-rough coats (clear and tinted, IOR 1.1-3)."""
    mu = np.asarray(table.cos_o)
    out = []
    for label, slab in zip(table.labels, table.slabs, strict=True):
        if not label.startswith("diffuse|") or "|r=0.0|" in label:
            continue
        coat, rho = slab.coats[0], np.array(slab.base.albedo)
        top = evaluate(F.top_albedo, cos_o=mu, eta=np.full(mu.shape, coat.ior),
                       roughness=np.full(mu.shape, coat.roughness))[:, None]
        w = ref.base_weight("ROUGH_COATING", mu, top_ior=coat.ior, top_roughness=coat.roughness,
                            absorption_color=coat.absorption_color, absorption_radius=coat.absorption_radius,
                            top_thickness=coat.thickness, base_is_diffuse=True, base_albedo=tuple(rho))
        out.append(top + (1.0 - top) * w * rho - table.mean[table.labels.index(label)])
    return np.abs(np.array(out))


@pytest.mark.unit
def test_04_a_rough_coat_lets_out_more_of_a_diffuse_base(monkeypatch):
    """rough_let_out, k = (1 - A_avg) / (1 - F_avg): exactly 1 for a smooth coat and at IOR 1, rising with the
    roughness (to within 0.001), within 0.01 of the ratio from a numerical cosine-weighted average of top_albedo;
    and what it is for: a diffuse base under the reference table's rough coats (16 slabs) through the layer's
    formulas against the walk, mean / max |error| 0.0036 / 0.021, where the smooth coat's exchange (k = 1) is
    0.0050 / 0.026, too dark under 0.6-rough clear coats by about 0.01 at every view."""
    k = lambda e, r: float(evaluate(F.rough_let_out, eta=e, roughness=r))  # noqa: E731
    x, w = np.polynomial.legendre.leggauss(64)
    m, wm = 0.5 * (x + 1.0), 0.5 * w

    def numerical(e, r):
        avg = [np.sum(wm * 2.0 * m * evaluate(F.top_albedo, cos_o=m, eta=np.full(m.shape, e),
                                               roughness=np.full(m.shape, rr))) for rr in (0.0, r)]
        return (1.0 - avg[1]) / (1.0 - avg[0])

    for e in (1.05, 1.5, 2.2, 3.0):
        assert k(e, 0.0) == 1.0
        ks = [k(e, r) for r in np.linspace(0.0, 1.0, 11)]
        assert np.all(np.diff(ks) >= -1e-3), (e, ks)  # at IOR 1.05 the midpoint's error is the rise's size
        for r in (0.3, 0.6, 1.0):
            assert abs(k(e, r) - numerical(e, r)) < 0.01, (e, r, k(e, r), numerical(e, r))
    assert k(1.0, 0.6) == 1.0
    table = S.reference_table()
    shipped = _diffuse_under_rough_coats(table)
    def smooth_let_out(o, e, a, f_avg):  # what coating_weight calls (rough_let_out's body), k = 1
        return o.max(e, 1.0) * 0.0 + 1.0

    monkeypatch.setattr(F, "_rough_let_out", smooth_let_out)
    smooth = _diffuse_under_rough_coats(table)
    assert len(shipped) == 16
    assert shipped.mean() <= 0.0040 and shipped.max() <= 0.024, (shipped.mean(), shipped.max())
    assert shipped.mean() < smooth.mean() - 0.001, (shipped.mean(), smooth.mean())
