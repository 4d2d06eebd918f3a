"""The two truths agree on energy: the geometric ground truth (a glass shell around the base, path traced
by Cycles) in a white furnace against the random walk through the same flat layer (lab/lama_lab/
truth_furnace.py). Measured (160 px, 256 spp, 32 bounces; Blender 5.0.1): rough gold (0.3) under a 0.1-rough
clear coat of IOR 2.5 within 0.009 per view and channel at 0-75 degrees, copper (0.4) under IOR 1.5 within
0.006, gold under IOR 1.5 within 0.009 -- while Rough Coating is up to 0.07 off in the same furnace. So
where a mode's image is off and its albedo is not, the error is in how it spreads its light."""

import numpy as np
import pytest

from lama_lab import truth_furnace as TF


@pytest.mark.parametrize("name", ["ior_2.50"])
def test_01_geometric_truth_and_random_walk_agree_in_a_white_furnace(scene, tmp_path, name):
    stack = TF.case(name).truth()
    views = (0.0, 35.0, 65.0)
    truth = TF.read_views(TF.truth(scene, stack, str(tmp_path / "t.exr"), resolution=128, samples=128), views)
    walk = TF.walk_albedo(stack, views, paths=20000)
    assert np.all(truth > 0.2), truth  # a lit image, not a black one
    np.testing.assert_allclose(truth, walk, atol=0.015)


@pytest.mark.unit
def test_02_only_what_the_walk_models_is_compared():
    with pytest.raises(TF.cmp.SpecError, match="clear, flat"):
        TF.walk_slab(TF.case("rough_bumpy_coat").truth())
    with pytest.raises(TF.cmp.SpecError, match="one shell"):
        TF.walk_slab(TF.case("car_paint").truth())
