"""The native implementation's cost in nodes (lab/lama_lab/nodecount.py): the count folds what Cycles folds, counts
what NodeOps emits, and the native Rough Coating stays within its budget (docs/benchmark.md: per sample it costs
about in proportion to these nodes)."""

import numpy as np
import pytest

from lama_lab import nodecount as NC
from lama_layers.core.physics import formulas as F
from lama_layers.core.physics.ops import FLOAT

# Measured on the benchmark's layer (NC.native_rough_coating): base_weight 163 nodes before the coating weight's
# rewrite, 107 after; the whole native Rough Coating 228 -> 160 (with the cheaper Fresnel and lobe energy); a rough
# coat's light followed (its path, total reflection and trapped light's escape) 107 -> 125 and 160 -> 178, +2.5 %
# per sample native; the light a rough top lets in at grazing leaving as trapped light (forward_share) 125 -> 134
# and 178 -> 187; the native top's albedo at a cosine shifted in quadrature (top_albedo) 187 -> 188; the rough
# coat's reflected light let out at a second facet (rough_escape's ROUGH_ESCAPE_AGAIN) 134 -> 135 and 188 -> 189
# (docs/benchmark.md); the trapped light's first bounce back on the base (glossy_bounces' rebound, its view through
# the share of the lobe beyond the cone's edge) 135 -> 139 and 189 -> 193.
BASE_WEIGHT_NODES = 139
NATIVE_ROUGH_COATING_NODES = 193


@pytest.mark.unit
def test_01_folds_as_cycles_does():
    """Nothing varies: nothing is left. A select on a constant condition keeps only its branch; a varying
    condition keeps both and the Mix; a multiplication by a constant 1 is bypassed, by 0 is the constant 0."""
    layer = dict(NC.BENCHMARK_LAYER, cos_mirror=0.7, fresnel_mirror=0.04)
    assert NC.count(F.base_weight, layer, ())[0] == {}
    # fresnel_dielectric: (eta = 1 selects 0, a constant; else the formula on the view)
    assert NC.count(F.fresnel_dielectric, {"cos_i": 0.5, "eta": 1.0}, {"cos_i"})[0] == {}
    varying_view = sum(NC.count(F.fresnel_dielectric, {"cos_i": 0.5, "eta": 1.5}, {"cos_i"})[0].values())
    both = sum(NC.count(F.fresnel_dielectric, {"cos_i": 0.5, "eta": 1.5}, {"cos_i", "eta"})[0].values())
    assert 15 <= varying_view < both
    o = NC.CountOps()
    x = o.input(0.3, FLOAT, True)
    one, zero = o.input(1.0, FLOAT, False), o.input(0.0, FLOAT, False)
    assert x * one is x and one * x is x and x + zero is x
    assert not isinstance(x * zero, NC.Value) and NC.live([x * 2.0]) == {"<inputs>": 1}
    # a colour's square root: Separate XYZ, three Math, Combine XYZ, as NodeOps emits it
    c = o.input((0.1, 0.2, 0.3), "color", True)
    assert NC.live([o.sqrt(c)]) == {"<inputs>": 5}
    np.testing.assert_allclose(o.sqrt(c).value, np.sqrt([0.1, 0.2, 0.3]))


@pytest.mark.unit
def test_02_native_rough_coating_stays_in_budget():
    """The benchmark's native Rough Coating: its layer's base weight and the whole (base weight, the conductor's
    lobe under the coat, the top's reflection) within the nodes measured when this test was written. A change
    that adds view-dependent nodes raises these on purpose, with its benchmark (docs/benchmark.md)."""
    nodes = NC.native_rough_coating()
    base = sum(nodes["base_weight"].values())
    total = sum(sum(n.values()) for n in nodes.values())
    assert base <= BASE_WEIGHT_NODES and total <= NATIVE_ROUGH_COATING_NODES, (base, total, nodes)
    assert base >= 0.9 * BASE_WEIGHT_NODES, "fewer nodes: lower the budget here (and say so in docs/benchmark.md)"


@pytest.mark.bpy
@pytest.mark.parametrize("name", ["base_weight", "native_conductor", "lobe_energy", "native_dielectric_top",
                                  "view_in_coat", "diffuse_exchange"])
def test_03_counts_the_nodes_nodemath_emits(blender, name):
    """With every input varying nothing folds but what NodeOps folds itself: the count is the number of nodes the
    formula's group (nodemath.formula_group) has between its inputs and its outputs."""
    from lama_layers.blender import nodemath

    f = nodemath.REGISTRY[name]
    counted = sum(NC.count(f, {}, {n for n, _kind in f.inputs})[0].values())
    tree = nodemath.formula_group(f)
    out = next(n for n in tree.nodes if n.bl_idname == "NodeGroupOutput")
    reached, todo = set(), [out]
    while todo:
        node = todo.pop()
        for sock in node.inputs:
            for link in sock.links:
                if link.from_node.name not in reached and link.from_node.bl_idname != "NodeGroupInput":
                    reached.add(link.from_node.name)
                    todo.append(link.from_node)
    assert counted == len(reached) > 0, (counted, len(reached))
