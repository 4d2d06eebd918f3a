"""Specs: JSON round trip, errors that name the key, presets, Auto resolution, one vocabulary."""

import dataclasses
import json
import math

import numpy as np
import pytest

from lama_layers import api
from lama_layers.core import nodedefs, presets, specs

pytestmark = pytest.mark.unit


def test_01_round_trip_through_json(tmp_path):
    spec = specs.Layer(top=specs.Dielectric(ior=1.33, roughness=0.2, absorption_color=(0.9, 0.5, 0.5)),
                       base=specs.Layer(top=specs.Dielectric(), base=specs.Diffuse(color=(0.2, 0.3, 0.4))),
                       mode="ROUGH_COATING", top_thickness=2.0)
    path = tmp_path / "s.json"
    specs.save_spec(spec, path)
    assert specs.load_spec(path) == spec
    assert json.loads(path.read_text())["layer"]["mode"] == "ROUGH_COATING"


def test_02_preset_gives_n_and_k():
    gold = specs.spec_from_dict({"conductor": {"preset": "gold", "roughness": 0.2}})
    assert gold.nk == presets.CONDUCTORS["gold"]
    assert specs.Conductor(preset="aluminum").nk == presets.CONDUCTORS["aluminium"]
    assert specs.Conductor().nk == (nodedefs.GOLD_N, nodedefs.GOLD_K)  # the node's default
    custom = specs.Conductor(ior=(1, 1, 1), extinction=(2, 2, 2))
    assert custom.nk == ((1.0, 1.0, 1.0), (2.0, 2.0, 2.0))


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


def test_07_spec_fields_are_the_node_inputs():
    """One vocabulary: a spec's fields, defaults and ranges are its node definition's inputs."""
    for cls in specs.SPEC_TYPES:
        nd = cls.NODEDEF
        fields = {f.name for f in dataclasses.fields(cls)}
        assert {i.key for i in nd.spec_inputs} <= fields
        assert fields - {i.key for i in nd.spec_inputs} <= {"bump", "top", "base"}
        spec = _default(cls)
        for i in nd.spec_inputs:
            if i.type == nodedefs.MENU:
                assert getattr(spec, i.key) == i.item(i.default).id
    # the same menus everywhere: one mode list, one Fresnel-mode enum in one order
    assert nodedefs.CONDUCTOR.input("fresnel_mode").items == nodedefs.DIELECTRIC.input("fresnel_mode").items
    assert specs.MODES == tuple(m.id for m in nodedefs.LAYER.input("mode").items)


def _default(cls):
    if cls is specs.Layer:
        return cls(top=specs.Dielectric(), base=specs.Diffuse())
    return cls()


# Every value a spec or the API accepts renders as asked, or is refused with the key path and the range.
BAD_VALUES = [
    (lambda: api.dielectric(reflection_tint=(2, 1, 1)), "dielectric.reflection_tint[0]", "[0, 1]"),
    (lambda: api.conductor(tint=(math.inf, 1, 1)), "conductor.tint[0]", "finite"),
    (lambda: api.layer(api.dielectric(), api.diffuse(), top_thickness=1e300), "layer.top_thickness", "1e+06"),
    (lambda: api.layer(api.dielectric(), api.diffuse(), top_thickness=math.inf), "layer.top_thickness", "finite"),
    (lambda: api.dielectric(bump={"strength": 0.3}), "dielectric.bump", "Bump"),
    (lambda: api.bump(strength=2.0), "bump.strength", "[0, 1]"),
    (lambda: api.conductor(preset="gold", ior=(1, 1, 1)), "conductor", "not both"),
    (lambda: api.layer(api.dielectric(), api.diffuse(), mode=None), "layer.mode", "AUTO"),
    (lambda: api.conductor(preset=3), "conductor.preset", "gold"),
    (lambda: api.diffuse(color=(0.5, 0.5)), "diffuse.color", "three numbers"),
    (lambda: api.diffuse(roughness=True), "diffuse.roughness", "a number"),
    (lambda: api.diffuse(roughness=float("nan")), "diffuse.roughness", "finite"),
    (lambda: api.dielectric(ior=0.5), "dielectric.ior", "[1, 3]"),
    (lambda: api.layer(api.dielectric(), "gold"), "layer.base", "material spec"),
    (lambda: api.diffuse(colour=(1, 1, 1)), "diffuse", "unknown keyword 'colour'; valid keywords are color,"),
    (lambda: api.layer(api.dielectric(), api.diffuse(), thickness=1), "layer", "valid keywords are top, base,"),
    (lambda: api.conductor(0.1, 2, 3, 4, 5, 6, 7, 8, 9, 10), "conductor", "at most 9 values"),
]


@pytest.mark.parametrize("make, path, what", BAD_VALUES, ids=[b[1] + ":" + b[2] for b in BAD_VALUES])
def test_08_bad_values_are_refused_with_the_key_and_range(make, path, what):
    with pytest.raises(specs.SpecError) as err:
        make()
    assert str(err.value).startswith(path) and what in str(err.value)


def test_09_numpy_numbers_are_numbers():
    d = api.diffuse(roughness=np.float32(0.5), color=np.array([0.2, 0.3, 0.4], np.float32))
    assert d.roughness == pytest.approx(0.5) and isinstance(d.roughness, float)
    assert d.color == pytest.approx((0.2, 0.3, 0.4)) and isinstance(d.color, tuple)


def test_10_menus_take_labels_and_ids():
    layer = api.layer(api.dielectric(), api.diffuse(), mode="Rough Coating")
    assert layer.mode == "ROUGH_COATING"
    assert api.dielectric(fresnel_mode="Artistic").fresnel_mode == "artistic"


def test_11_deeply_nested_and_odd_documents_are_clear_errors(tmp_path):
    doc = {"diffuse": {}}
    for _ in range(specs.MAX_DEPTH + 2):
        doc = {"layer": {"top": {"dielectric": {}}, "base": doc}}
    with pytest.raises(specs.SpecError, match="deeper than"):
        specs.spec_from_dict(doc)
    p = tmp_path / "latin1.json"
    p.write_bytes('{"diffuse": {"color": "caf\xe9"}}'.encode("latin-1"))
    with pytest.raises(specs.SpecError, match="not UTF-8"):
        specs.load_spec(p)
    with pytest.raises(specs.SpecError, match="is a folder"):
        specs.load_spec(tmp_path)
