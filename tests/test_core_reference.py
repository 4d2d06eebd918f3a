"""The numpy reference: identities and extremes of the coating formulas."""

import numpy as np
import pytest

from lama_layers.core import reference as ref

pytestmark = pytest.mark.unit

COS = np.linspace(0.0, 1.0, 101)  # includes exactly grazing


def test_02_fresnel_known_values():
    assert ref.lama_fresnel(1.0, 1.5) == pytest.approx(0.04, abs=1e-6)
    assert ref.lama_fresnel(0.0, 1.5) == pytest.approx(1.0)
    assert ref.lama_fresnel(0.5, 1.0) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("mode", ["ROUGH_COATING", "SMOOTH_COATING", "FRESNEL_BLEND"])
@pytest.mark.parametrize("diffuse", [False, True])
def test_03_top_of_ior_one_without_absorption_is_identity(mode, diffuse):
    w = ref.base_weight(mode, COS, top_ior=1.0, base_is_diffuse=diffuse, base_albedo=(0.8, 0.8, 0.8))
    assert np.allclose(w, 1.0)


def test_04_top_mix_zero_is_identity():
    w = ref.base_weight("ROUGH_COATING", COS, top_ior=2.0, top_mix=0.0, absorption_color=(0, 0, 0),
                        top_thickness=5.0)
    assert np.allclose(w, 1.0)


@pytest.mark.parametrize("eta", [1.0, 1.5, 3.0])
@pytest.mark.parametrize("rough", [0.0, 1.0])
@pytest.mark.parametrize("color, thickness", [((0, 0, 0), 0.0), ((0, 0, 0), 10.0), ((1, 1, 1), 10.0),
                                              ((0.8, 0.1, 0.1), 3.2)])
def test_05_extremes_are_finite_and_bounded(eta, rough, color, thickness):
    w = ref.base_weight("ROUGH_COATING", COS, top_ior=eta, absorption_color=color, top_thickness=thickness,
                        base_roughness=rough, base_albedo=(1, 1, 1))
    assert np.isfinite(w).all()
    assert (w >= 0).all() and (w <= 1.0 + 1e-9).all()


def test_06_black_absorption_with_zero_thickness_absorbs_nothing():
    w = ref.base_weight("SMOOTH_COATING", COS, top_ior=1.0, absorption_color=(0, 0, 0), top_thickness=0.0)
    assert np.allclose(w, 1.0)


def test_07_thickness_darkens_and_tints_monotonically():
    ws = [ref.base_weight("ROUGH_COATING", np.array([0.8]), top_ior=1.5, absorption_color=(0.9, 0.3, 0.3),
                          top_thickness=d)[0] for d in (0.0, 1.0, 1.6, 2.2, 3.2)]
    for a, b in zip(ws, ws[1:], strict=False):
        assert (b <= a).all()
        assert b[1] / b[0] < a[1] / a[0]  # redder with thickness


def test_08_grazing_path_stays_finite_through_refraction():
    # 1/cos diverges without refraction; inside an eta = 1.5 top it is bounded by 1/sqrt(1 - 1/eta^2).
    mu_t = ref.lama_refracted_cos(0.0, 1.5)
    assert mu_t == pytest.approx(np.sqrt(1 - 1 / 1.5**2), rel=1e-3)


@pytest.mark.parametrize("eta", [1.0, 1.33, 1.5, 2.0, 3.0])
def test_09_diffuse_exchange_conserves_energy_and_matches_the_mean_fresnel(eta):
    e_out, r_in = ref.lama_diffuse_exchange(eta, (1, 1, 1), 0.0)
    assert np.allclose(e_out + r_in, 1.0)
    # light leaving a Lambertian under a smooth interface: (1 - F_avg) / eta^2
    assert e_out == pytest.approx(np.full(3, (1 - ref.fresnel_avg_exact(eta)) / eta**2), abs=3e-4)


@pytest.mark.parametrize("eta", [1.33, 1.5, 2.0, 3.0])
@pytest.mark.parametrize("colour, depth", [((0.9, 0.5, 0.1), 1.0), ((0.9, 0.5, 0.1), 3.2), ((1, 1, 1), 0.0)])
def test_11_coating_over_lambert_is_exact_in_the_thin_layer_limit(eta, colour, depth):
    """F + (1 - F) w rho against the all-bounce integral of coated_lambert_albedo."""
    mu = np.linspace(0.05, 1.0, 20)
    f = ref.lama_fresnel(mu, eta)[:, None]
    w = ref.base_weight("SMOOTH_COATING", mu, top_ior=eta, absorption_color=colour, top_thickness=depth,
                        base_is_diffuse=True, base_albedo=(0.8, 0.8, 0.8))
    exact = ref.coated_lambert_albedo(mu, eta, 0.8, colour, depth)
    assert np.abs(f + (1 - f) * w * 0.8 - exact).max() < 1e-3


def test_10_artistic_ior_round_trip():
    n, k = ref.lama_artistic_ior((0.9, 0.5, 0.04), (0.0, 0.0, 0.0))
    f0 = ((n - 1) ** 2 + k**2) / ((n + 1) ** 2 + k**2)
    assert np.allclose(f0, (0.9, 0.5, 0.04), atol=1e-6)
