"""Specs: JSON round trip, errors that name the key, presets, Auto resolution."""

import json

import pytest

from lama_layers.core import presets, specs

pytestmark = pytest.mark.unit


def test_01_round_trip_through_json(tmp_path):
    spec = specs.Layer(top=specs.Dielectric(ior=1.33, roughness=0.2, absorption_color=(0.9, 0.5, 0.5)),
                       base=specs.Layer(top=specs.Dielectric(), base=specs.Diffuse(color=(0.2, 0.3, 0.4))),
                       mode="ROUGH_COATING", top_thickness=2.0)
    path = tmp_path / "s.json"
    specs.save_spec(spec, path)
    assert specs.load_spec(path) == spec
    assert json.loads(path.read_text())["layer"]["mode"] == "ROUGH_COATING"


def test_02_preset_fills_n_and_k():
    gold = specs.spec_from_dict({"conductor": {"preset": "gold", "roughness": 0.2}})
    assert gold.ior == presets.CONDUCTORS["gold"][0] and gold.extinction == presets.CONDUCTORS["gold"][1]
    assert specs.Conductor(preset="aluminum").ior == presets.CONDUCTORS["aluminium"][0]


@pytest.mark.parametrize("doc, key", [
    ({"conductor": {"roughnes": 0.2}}, "conductor.roughnes"),
    ({"conductor": {"preset": "unobtainium"}}, "conductor.preset"),
    ({"dielectric": {"ior": "glass"}}, "dielectric.ior"),
    ({"dielectric": {"ior": 7.0}}, "dielectric.ior"),
    ({"layer": {"top": {"dielectric": {}}}}, "layer"),
    ({"layer": {"top": {"dielectric": {}}, "base": {"diffuse": {"color": [1, 2]}}}}, "layer.base.diffuse.color"),
    ({"layer": {"top": {"dielectric": {}}, "base": {"diffuse": {}}, "mode": "FANCY"}}, "layer.mode"),
    ({"metal": {}}, "metal"),
])
def test_03_errors_name_the_key(doc, key):
    with pytest.raises(specs.SpecError) as err:
        specs.spec_from_dict(doc)
    assert key in str(err.value)


def test_04_missing_file_and_bad_json(tmp_path):
    with pytest.raises(specs.SpecError, match="not found"):
        specs.load_spec(tmp_path / "nope.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{nope")
    with pytest.raises(specs.SpecError, match="not valid JSON"):
        specs.load_spec(bad)


def test_05_auto_is_fresnel_blend_over_diffuse_only():
    spec = specs.Layer(top=specs.Dielectric(), base=specs.Diffuse())
    assert specs.resolve_mode(spec) == "FRESNEL_BLEND"
    assert specs.resolve_mode(specs.Layer(top=specs.Dielectric(), base=specs.Conductor())) == "ROUGH_COATING"
    # a clearcoat over (specular over diffuse) sees a specular base
    assert specs.resolve_mode(specs.Layer(top=specs.Dielectric(), base=spec)) == "ROUGH_COATING"


def test_06_artistic_dielectric_ior():
    assert specs.Dielectric(fresnel_mode="artistic", reflectivity=0.04).effective_ior == pytest.approx(1.5)
