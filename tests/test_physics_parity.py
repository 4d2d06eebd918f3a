"""One physics: every formula is the numpy reference, the OSL header and the native node math at once.

* the generated OSL headers are what the definitions give (a change to a formula without
  regenerating fails here);
* every formula evaluated by the shaders that render -- its node group under Cycles SVM and OSL,
  its OSL function under Cycles OSL, its node group under EEVEE -- equals numpy on a grid with the
  extremes (IOR 1, 1 + 1e-6 and 3, grazing and normal views, roughness 0 and 1, black and white
  absorption, thickness 0 and huge);
* the check bites: a wrong node emission is caught;
* a Lama Layer hands its base the situation and weight numpy says, in every mode and nested.
"""

import zlib

import numpy as np
import pytest

from lama_layers.core.physics import formulas as F
from lama_layers.core.physics import ops, oslgen

from . import parity
from . import tolerances as tol
from .helpers import import_script

N = 192  # samples per formula (a 64 x 3 image)
rng = np.random.default_rng(7)


def _with(values, n, lo, hi):
    """n samples: the given extremes first, then uniform in [lo, hi]."""
    values = list(values)
    return np.array(values + list(rng.uniform(lo, hi, n - len(values))))


def _unit_vectors(n, zero=False):
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    if zero:
        v[: n // 4] = 0.0  # not connected / flat
    return v


def _colors(n, lo=0.0, hi=1.0, extremes=((0, 0, 0), (1, 1, 1))):
    c = rng.uniform(lo, hi, (n, 3))
    for i, e in enumerate(extremes):
        c[i] = e
    return c


IOR_EDGES = (1.0, 1.0 + 1e-6, 1.001, 3.0)
# Domain of every formula input by name: what the shaders can pass it. A new formula input needs a row.
DOMAINS = {
    "cos_i": lambda n: _with((0.0, 1.0, 1e-4, 0.5), n, 0.0, 1.0),
    "cos_o": lambda n: _with((0.0, 1.0, 1e-4, 0.05), n, 0.0, 1.0),
    "fresnel_o": lambda n: _with((0.0, 1.0, 0.04), n, 0.0, 1.0),
    "cos_mirror": lambda n: _with((0.0, 1.0, 1e-4, 0.05), n, 0.0, 1.0),
    "fresnel_mirror": lambda n: _with((0.0, 1.0, 0.04), n, 0.0, 1.0),
    "eta": lambda n: _with(IOR_EDGES + (0.7,), n, 1.0, 3.0),
    "view_eta": lambda n: _with(IOR_EDGES, n, 1.0, 3.0),
    "ior": lambda n: _with(IOR_EDGES, n, 1.0, 3.0),
    "top_ior": lambda n: _with(IOR_EDGES, n, 1.0, 3.0),
    "outside_ior": lambda n: _with((1.0, 1.5, 3.0), n, 1.0, 3.0),
    "surface_ior": lambda n: _with(IOR_EDGES + (0.0,), n, 1.0, 3.0),
    "interior_ior": lambda n: _with(IOR_EDGES + (0.0,), n, 1.0, 3.0),
    # a dielectric base's IOR relative to the coat: below 1 under a denser one
    "eta_b": lambda n: _with((1.0, 1.0 / 3.0, 0.5, 1.0 + 1e-6, 3.0), n, 1.0 / 3.0, 3.0),
    # the cosine of a coat's critical angle inside, sqrt(1 - 1 / eta^2)
    "mu_c": lambda n: _with((0.0, 0.943), n, 0.0, 0.943),
    "roughness": lambda n: _with((0.0, 1.0), n, 0.0, 1.0),
    "top_roughness": lambda n: _with((0.0, 1.0), n, 0.0, 1.0),
    "base_roughness": lambda n: _with((0.0, 1.0, 0.5), n, 0.0, 1.0),
    "roughness_floor": lambda n: _with((0.0, 1.0), n, 0.0, 1.0),
    "scatter_floor": lambda n: _with((0.0, 1.0), n, 0.0, 1.0),
    "base_floor": lambda n: _with((0.0, 1.0), n, 0.0, 1.0),
    "f0": lambda n: _with((0.0, 0.04, 0.99, 1.0), n, 0.0, 1.0),
    "reflectivity": lambda n: rng.uniform(0.0, 1.0, n),
    "x": lambda n: _with((0.0, 5.0), n, 0.0, 5.0),
    "length_over_radius": lambda n: _with((0.0, 1e3), n, 0.0, 10.0),
    "thickness": lambda n: _with((0.0, 1e3), n, 0.0, 5.0),
    "absorption_radius": lambda n: _with((1e-6, 1.0, 1e6), n, 0.1, 5.0),
    "top_mix": lambda n: _with((0.0, 1.0), n, 0.0, 1.0),
    "top_weight": lambda n: _with((0.0, 1.0), n, 0.0, 1.0),
    "coating": lambda n: rng.integers(0, 2, n).astype(float),
    "rough": lambda n: rng.integers(0, 2, n).astype(float),
    "coated": lambda n: rng.integers(0, 2, n).astype(float),
    "fresnel_mode": lambda n: rng.integers(0, 2, n).astype(float),
    "base_is_diffuse": lambda n: rng.integers(0, 2, n).astype(float),
    "a": lambda n: rng.uniform(-2, 2, n),
    "b": lambda n: rng.uniform(-2, 2, n),
    "t": lambda n: _with((0.0, 1.0), n, 0.0, 1.0),
    # colours and vectors
    "absorption_color": lambda n: _colors(n),
    "base_albedo": lambda n: _colors(n),
    "top_albedo": lambda n: _colors(n),
    "albedo": lambda n: _colors(n),
    "trapped_albedo": lambda n: _colors(n),
    "coat_albedo": lambda n: _colors(n),
    "conductor_n": lambda n: _colors(n, 0.0, 3.0, extremes=((0, 0, 0), (0.18, 0.42, 1.37), (1.0, 1.0, 1.0))),
    "conductor_k": lambda n: _colors(n, 0.0, 5.0, extremes=((0, 0, 0), (3.42, 2.35, 1.77), (0.0, 5.0, 0.0))),
    "share": lambda n: _colors(n),
    # base_weight's: over the weight, at most about 1 (above 1 only at grazing under a smooth low-IOR absorbing coat)
    "beyond_tint": lambda n: _colors(n, 0.0, 1.2, extremes=((0, 0, 0), (1, 1, 1))),
    # glossy_bounces: the absorption along the view ray, cone_escape's shares, diffuse_exchange's exchange
    "tau": lambda n: _colors(n),
    "inside": lambda n: _with((0.0, 1.0, 1.0 / 9.0), n, 0.0, 1.0),
    "direct": lambda n: _with((0.0, 1.0), n, 0.0, 1.0),
    "through": lambda n: _with((0.0, 1.0), n, 0.0, 1.0),
    "tir": lambda n: _with((0.0,), n, 0.0, 0.3),
    "ior_ratio": lambda n: _with((0.5, 1.0, 1.4), n, 0.3, 1.5),  # a base's IOR over its coat's
    "top_alpha": lambda n: _with((0.0, 1.0), n, 0.0, 1.0),
    # (e_out + r_in <= 1: what leaves plus what returns)
    "e_out": lambda n: _colors(n, 0.0, 0.5),
    "r_in": lambda n: _colors(n, 0.0, 0.5),
    "edge": lambda n: _colors(n),  # a transmittance
    "first_escape": lambda n: _with((0.0, 1.0), n, 0.0, 1.0),
    "edge_share": lambda n: _with((0.0, 1.0, 1.05), n, 0.0, 1.05),  # (1 - P) / (1 - P_g): at most 1.05
    "rebound": lambda n: _with((0.0, 0.5), n, 0.0, 0.5),  # half of what leaves at once
    "seen_alpha": lambda n: _with((0.0, 1e-6, 1.0), n, 0.0, 1.0),
    "alpha": lambda n: _with((0.0, 1e-6, 1.0), n, 0.0, 1.0),
    "alpha_true": lambda n: _with((0.0, 1e-6, 1.0), n, 0.0, 1.0),
    "alpha_drawn": lambda n: _with((0.0, 1e-6, 1.0), n, 0.0, 1.0),
    # a lobe's Fresnel or colour
    "fresnel": lambda n: _colors(n),
    "fresnel_true": lambda n: _colors(n),
    "fresnel_drawn": lambda n: _colors(n),
    "tint": lambda n: _colors(n),
    "coat_tint": lambda n: _colors(n),
    # one-way transmittances at normal incidence (black absorption included)
    "coat_transmittance": lambda n: _colors(n),
    "transmittance": lambda n: _colors(n, extremes=((0, 0, 0), (1, 1, 1), (1e-7, 0.5, 1.0))),
    "reflection_tint": lambda n: _colors(n, extremes=((1, 1, 1), (0, 0, 0), (0.2, 0.5, 1.0))),
    "transmission_tint": lambda n: _colors(n),
    # a metal's artistic reflectivity: up to 0.97 (silver); toward the 0.99 clamp n = (1 + sqrt r) / (1 - sqrt r)
    # has a condition number 1 / (1 - sqrt r) ~ 200, and float32 cannot hold 1e-5 there
    "reflectivity_color": lambda n: _colors(n, 0.0, 0.97, extremes=((0, 0, 0), (0.97, 0.97, 0.97))),
    "ior_color": lambda n: _colors(n, 0.05, 3.0, extremes=((0.18, 0.42, 1.37), (1.0, 1.0, 1.0))),
    "edge_color": lambda n: _colors(n),
    "c": lambda n: _colors(n, extremes=((0, 0, 0), (1, 1, 1), (0.3, 0.6, 0.9))),
    "n": lambda n: _colors(n, 0.05, 3.0, extremes=((0.18, 0.42, 1.37), (1.0, 1.0, 1.0))),
    # a metal's k, also divided by a coat's IOR; toward k = 0 with n < 1 the conductor's Fresnel has a
    # critical angle where float32 cannot hold 1e-5
    "k": lambda n: _colors(n, 0.2, 8.0, extremes=((3.42, 2.35, 1.77), (0.2, 0.2, 0.2))),
    "extinction": lambda n: _colors(n, 0.0, 8.0),
    "normal_input": lambda n: _unit_vectors(n, zero=True),
    "geometric_normal": lambda n: _unit_vectors(n),
    "incoming": lambda n: _unit_vectors(n),
    "base_normal": lambda n: _unit_vectors(n),
    "above_normal": lambda n: _unit_vectors(n, zero=True),
    "top_normal": lambda n: _unit_vectors(n, zero=True),
}


def grid(f):
    """Each formula's samples from its own seed (its name's CRC), so that adding a formula or an input elsewhere does
    not move them."""
    global rng
    rng = np.random.default_rng(zlib.crc32(f.name.encode()))
    out = {}
    for name, kind in f.inputs:
        # a colour input sharing its name with a float input elsewhere has its own row, NAME_color
        key = f"{name}_color" if kind != ops.FLOAT and f"{name}_color" in DOMAINS else name
        if key not in DOMAINS:
            raise KeyError(f"tests/test_physics_parity.py: give formula input {f.name}.{name} a domain in DOMAINS")
        out[name] = DOMAINS[key](N)
    # what a float texture holds: float32
    return {k: np.asarray(v, np.float32).astype(np.float64) for k, v in out.items()}


def _reference(f, inputs):
    out = ops.evaluate(f, **inputs)
    outs = out if f.multiple else (out,)
    return {name: np.asarray(v) for (name, _k), v in zip(f.outputs, outs, strict=True)}


def _mismatch(got, want):
    """Largest error relative to max(1, |value|) (float32 arithmetic on values up to ~400)."""
    scale = np.maximum(1.0, np.abs(want))
    return float(np.max(np.abs(got - want) / scale))


FORMULAS = sorted(ops.REGISTRY.values(), key=lambda f: f.name)


@pytest.mark.unit
def test_01_generated_headers_are_current():
    generate = import_script("generate_osl")
    assert generate.stale() == [], "run `python scripts/generate_osl.py` and commit the headers"


@pytest.mark.unit
def test_02_every_formula_input_has_a_domain():
    for f in FORMULAS:
        grid(f)


@pytest.mark.unit
def test_03_the_header_has_every_formula_once():
    text = oslgen.header_text()
    names = oslgen.function_names(text)
    assert sorted(names) == sorted(oslgen.PREFIX + f.name for f in FORMULAS)


@pytest.mark.render
@pytest.mark.parametrize("implementation, backend", [("nodes", "svm"), ("nodes", "osl"), ("osl", "osl")])
def test_04_shaders_equal_numpy(blender, tmp_path, implementation, backend):
    failures = []
    for f in FORMULAS:
        inputs = grid(f)
        want = _reference(f, inputs)
        got = parity.evaluate(blender, f, inputs, implementation, backend, tmp_path)
        limit = tol.PARITY_ILL_CONDITIONED.get(f.name, tol.PARITY)
        for name in want:
            err = _mismatch(got[name], want[name])
            if err > limit:
                rel = np.abs(got[name] - want[name]) / np.maximum(1.0, np.abs(want[name]))
                worst = int(np.argmax(rel.reshape(N, -1).max(axis=1)))
                where = ", ".join(f"{k}={np.round(v[worst], 7).tolist()}" for k, v in inputs.items())
                failures.append(f"{f.name}.{name}: {err:.2e} at {where} -> {np.round(got[name][worst], 7).tolist()} "
                                f"vs {np.round(want[name][worst], 7).tolist()}")
    assert not failures, "\n".join(failures)


@pytest.mark.render
def test_05_eevee_node_math_equals_numpy_to_half_float(blender, tmp_path):
    """EEVEE keeps textures and the render result in half floats: compare at that precision, on the
    formulas whose outputs are smooth in their inputs (no selects near the grid's values)."""
    failures = []
    for f in (F.transmittance, F.refracted_cos, F.coating_weight, F.base_weight, F.seen_alpha, F.alpha):
        inputs = {k: np.clip(v, -6e4, 6e4).astype(np.float16).astype(np.float64) for k, v in grid(f).items()}
        want = _reference(f, inputs)
        got = parity.evaluate(blender, f, inputs, "nodes", "eevee", tmp_path)
        for name in want:
            err = float(np.median(np.abs(got[name] - want[name]) / np.maximum(1.0, np.abs(want[name]))))
            if err > tol.PARITY_EEVEE:
                failures.append(f"{f.name}.{name}: median error {err:.2e}")
    assert not failures, "\n".join(failures)


@pytest.mark.render
def test_06_the_check_bites(blender, tmp_path, monkeypatch):
    """A one-token change to how a formula becomes nodes (fma's addend dropped) is caught."""
    from lama_layers.blender import nodemath

    monkeypatch.setattr(nodemath.NodeOps, "fma", lambda self, a, b, c: a * b)
    monkeypatch.setattr(nodemath, "VERSION", -1)  # a fresh formula group, not the cached one
    f = F.refracted_cos
    inputs = grid(f)
    got = parity.evaluate(blender, f, inputs, "nodes", "svm", tmp_path)["result"]
    assert _mismatch(got, _reference(f, inputs)["result"]) > 100 * tol.PARITY


@pytest.mark.render
@pytest.mark.parametrize("backend", ["svm", "osl"])
def test_07_blenders_fresnel_node_is_the_formula_at_the_view_angle(blender, scene, tmp_path, backend):
    """The native branches take F at the view angle from Blender's Fresnel node (one node): it is
    fresnel_dielectric at |N.I|, pixel for pixel on a sphere seen from every angle."""
    from lama_lab import probe, render
    from lama_layers.blender import groups, nodemath

    def emission_of(eta, use_node):
        mat = blender.data.materials.new(f"fresnel {eta} {use_node}")
        tree = mat.node_tree
        tree.nodes.clear()
        b = groups.Builder(tree)
        if use_node:
            f = groups.fresnel_view(b, eta, None, 0, 0)
        else:
            ng, incoming = groups.view(b, None, 0, 0)
            f = nodemath.call_formula(tree, F.fresnel_dielectric, [groups.cos_view(b, ng, incoming, 0, 0), eta])
        em = b.node("ShaderNodeEmission", 400, 0)
        b.link(f, em.inputs["Color"])
        out = b.node("ShaderNodeOutputMaterial", 600, 0)
        b.link(em.outputs[0], out.inputs["Surface"])
        return mat

    m = probe.inside(48)
    for eta in (1.0, 1.0 + 1e-6, 1.33, 1.5, 3.0):
        px = []
        for use_node in (True, False):
            probe.build(scene, emission_of(eta, use_node), resolution=48, samples=1, world=0.0, backend=backend)
            px.append(render.render_exr(scene, str(tmp_path / f"f{eta}{use_node}.exr"))[0][..., 0])
        assert np.abs(px[0][m] - px[1][m]).max() < tol.PARITY, eta
