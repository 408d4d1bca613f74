"""Cost accounting reproduces every thesis figure under its own convention (SPEC slips)."""

import pytest

from gfnn.nn import GFNN, MANN, MLP
from gfnn.nn.bake import bake
from gfnn.nn.cost import (
    cost,
    flops_eq_3_8,
    flops_eq_3_12,
    mlp_flops,
    thesis_flops_table_3,
    thesis_flops_table_4_1,
)

TABLE_3_1 = [((1, 1), 100, 20801), ((2, 2), 48, 27960), ((3, 3), 31, 24587), ((4, 4), 23, 23852),
             ((5, 5), 18, 15352), ((6, 6), 14, 9884), ((7, 7), 12, 7594)]
TABLE_3_3 = [((7, 7), 33, 46402), ((8, 8), 29, 36494), ((9, 9), 25, 27770), ((10, 10), 22, 22004),
             ((11, 11), 20, 18530), ((12, 12), 18, 15352), ((13, 13), 17, 13874), ((14, 14), 15, 11140),
             ((15, 15), 14, 9884)]


@pytest.mark.parametrize("sizes,h,flops", TABLE_3_1 + TABLE_3_3)
def test_tables_3_1_and_3_3(sizes, h, flops):
    assert thesis_flops_table_3(sizes, (h, h)) == flops


def test_table_3_3_mlp_slip():
    assert thesis_flops_table_3((1, 1), (250, 250)) == 127_001
    assert thesis_flops_table_3((1, 1), (250, 250), mlp_plus_T=True) == 190_752


def test_table_4_1():
    assert thesis_flops_table_4_1("cubic") == 12_119_323
    assert thesis_flops_table_4_1("linear") == 3_307_237
    assert thesis_flops_table_4_1("mann", num_experts=8) == 9_365_492
    assert thesis_flops_table_4_1("mann", num_experts=9) == 10_466_994


def test_our_convention_is_consistent():
    g = cost(GFNN(210, 351, (512, 512), (3, 3)))
    m8 = cost(MANN(210, 351, (512, 512), 8, list(range(17))))
    mlp = cost(MLP(210, 351, (512, 512)))
    assert (g.params, m8.params) == (4_956_759, 4_407_904)
    assert round(g.memory_mib, 1) == 18.9 and round(m8.memory_mib, 1) == 16.8
    assert mlp.flops == mlp_flops([210, 512, 512, 351]) == 1_100_127
    # direct tensor-product blending is cheaper than the recursion of eq. 3.8
    assert g.flops < g.flops_eq_3_8
    # 9 expert evaluations vs MANN's 8: cost ratio close to 9/8
    assert 1.1 < g.flops / m8.flops < 1.15
    lin = cost(bake(GFNN(210, 351, (64,), (3, 3)), (11, 11), "linear"))
    assert lin.active_experts == 4 and lin.num_experts == 121
    # a size-1 grid dimension computes no spline weights: a (1, 3) grid costs what a (3,) grid costs
    for mode in ("cubic", "linear", "constant"):
        one, flat = cost(GFNN(8, 4, (16,), (1, 3), mode=mode)), cost(GFNN(8, 4, (16,), (3,), mode=mode))
        assert (one.flops, one.params) == (flat.flops, flat.params), mode
    assert cost(GFNN(8, 4, (16,), (1, 1))).flops == cost(MLP(8, 4, (16,))).flops


def test_eq_3_8_order_matters_as_in_section_3_2_2():
    T = 1000
    # thesis example: 4x2 needs 5 interpolations, 2x4 only 3 (reducing the largest first)
    assert flops_eq_3_8(T, (4, 2), f_w=0, ascending=False) == 7 * T * 5
    assert flops_eq_3_8(T, (2, 4), f_w=0, ascending=False) == 7 * T * 3
    assert flops_eq_3_8(T, (4, 2), f_w=0) == 7 * T * 3
    assert flops_eq_3_12(T, 2, f_l=0) == 4 * (T + 1)
