"""Exact cost accounting: parameters, flops per forward and memory (thesis eq. 3.8, 3.12, 3.14).

Two things are reported for every model:

1. **One consistent convention** (:func:`cost`): 2 flops per multiply-add, 1 per lone add
   or multiply; activations and the gamma function (e.g. eq. 4.1-4.3) are not counted (they
   are per-unit or per-input costs that do not depend on the grid), the MANN gating softmax
   is (``3 E``, in ``flops_blend``). A base network with weight count ``W`` and bias count ``B`` costs
   ``F_MLP = 2 W + B``. The expert blend is what the per-frame runtime runs (numpy, one
   character: :mod:`gfnn.runtime.kernel`): the active experts' outputs blended per layer,
   ``A`` expert evaluations plus ``(2A - 1)`` flops per output unit, where
   ``A = prod(min(N_k, 4))`` (cubic), ``prod(min(N_k, 2))`` (linear), 1 (constant) or the
   number of MANN experts. (Batched torch training picks its strategy per batch,
   :func:`gfnn.nn.blend.choose_strategy`: with ``E > A`` it often evaluates all ``E`` experts,
   ``outputs_dense``, or blends parameters, ``weights``; those costs depend on the batch and
   are not this count.) Weight computation: ``17`` flops per cubic dimension (``a^2``,
   ``a^3`` and the four Catmull-Rom polynomials of eq. 2.4), ``3`` per linear dimension and
   ``2`` per constant one (a dimension of size 1 computes nothing), plus ``K' - 1``
   multiplies per active expert for the tensor product of the ``K'`` dimensions larger than 1.
   Blending the active experts directly with tensor-product weights is cheaper than the
   dimension-by-dimension recursion of eq. 3.8, whose count (:func:`flops_eq_3_8`, in any
   order, the ascending order of §3.2.2 being the cheapest) is reported beside ours.

2. **The thesis's own figures**, each under the convention it was computed with (SPEC,
   known slips), so every printed number can be reproduced:

   * Tables 3-1 / 3-3 (GFNN): ``F_MLP + sum_i [F_W(N) + (2 min(N_{i+1}, 4) - 1) T prod_{j<=i}
     min(N_j, 4)]`` - eq. 3.8 with the ``7T`` of a four-point blend replaced by
     ``(2m - 1)T`` for ``m`` distinct points, as §3.2.2 suggests for N = 2, 3. The weight
     cost ``F_W`` is not printed; the tables imply 31 (N = 2), 38 (N = 3) and 17 (N >= 4).
   * Table 3-3's MLP "190 752" is ``F_MLP + T`` (Table 3-1's convention gives 127 001).
   * Table 4-1: GFNN cubic ``F_MLP + 20 T + 2 * 38 + 4100``, linear ``F_MLP + 4 T + 4106``
     (the 2^K T multiplies of eq. 3.12, no adds), MANN-M ``F_MLP + (2M - 1) T + 4100``: the
     same unexplained residual ``4100`` appears in every row (perhaps the 1 024 hidden
     activations at 4 flops each, plus 4); the gating network's ~3.7 k flops are not in it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

from gfnn.grid import active_count

F_W_CUBIC = 17  # flops of one dimension's four Catmull-Rom weights (ours)
F_W_LINEAR = 3  # beta - floor(beta), 1 - alpha, and the scale by N
THESIS_F_W = {2: 31, 3: 38}  # implied by Tables 3-1 / 3-3; 17 for N >= 4
TABLE_4_1_RESIDUAL = 4100


def layer_dims(in_features: int, hidden: Sequence[int], out_features: int) -> list[int]:
    return [int(in_features), *map(int, hidden), int(out_features)]


def base_counts(dims: Sequence[int]) -> tuple[int, int]:
    """(weights W, biases B) of one expert set of the base MLP."""
    W = sum(a * b for a, b in zip(dims[:-1], dims[1:]))
    B = sum(dims[1:])
    return W, B


def mlp_flops(dims: Sequence[int]) -> int:
    """F_MLP = 2 W + B (a multiply-add is 2 flops; the bias add 1)."""
    W, B = base_counts(dims)
    return 2 * W + B


def flops_eq_3_8(T: int, sizes: Sequence[int], f_w: int = F_W_CUBIC, ascending: bool = True) -> int:
    """Interpolation cost of eq. 3.8 (recursion over dimensions, 7T per 4-point blend)."""
    sizes = sorted(sizes) if ascending else list(sizes)
    total = 0
    for i in range(len(sizes)):
        total += f_w + 7 * T * math.prod(min(n, 4) for n in sizes[:i])
    return total


def flops_eq_3_12(T: int, K: int, f_l: int = F_W_LINEAR) -> int:
    """Linear baked-grid cost of eq. 3.12: 2^K (T + K F_L + K - 1)."""
    return 2**K * (T + K * f_l + K - 1)


def flops_eq_3_14(K: int, f_c: int = 2) -> int:
    """Constant baked-grid cost of eq. 3.14: K F_C (choosing the nearest expert)."""
    return K * f_c


@dataclass
class Cost:
    model: str
    params: int
    flops: int  # our convention, what the library runs
    flops_base: int  # F_MLP of one expert set
    flops_blend: int  # extra flops of the expert blend (incl. weights)
    flops_eq_3_8: int | None  # eq. 3.8's interpolation count + F_MLP, for comparison
    memory_mib: float  # float32 parameters
    active_experts: int
    num_experts: int
    bytes_touched: int  # float32 bytes of weights read per single-sample forward

    def to_dict(self) -> dict:
        return asdict(self)


def _blend_cost(dims, A: int) -> int:
    """A expert evaluations blended per layer: A F_MLP + (2A - 1) per output unit."""
    if A == 1:
        return 0
    _, B = base_counts(dims)
    return (A - 1) * mlp_flops(dims) + (2 * A - 1) * B


def cost(model) -> Cost:
    """Cost of a gfnn model (GFNN in any mode, MANN, MLP) under our one convention."""
    from gfnn.nn.models import GFNN, MANN, MLP  # torch only when given a torch model

    if not isinstance(model, (GFNN, MANN, MLP)):
        hint = (" (a loaded runtime: cost its torch model, gfnn.io.load_model(path).model)"
                if hasattr(model, "predict") else "")
        raise TypeError(f"cost needs a gfnn GFNN, MANN or MLP, got {type(model).__name__}{hint}")
    dims = layer_dims(model.in_features, model.hidden, model.out_features)
    W, B = base_counts(dims)
    T = W + B
    f_mlp = mlp_flops(dims)
    if isinstance(model, GFNN):
        E = model.num_experts
        K = sum(n > 1 for n in model.grid_sizes)   # a size-1 dimension has weight 1: no spline (gfnn.grid)
        A = active_count(model.grid_sizes, model.mode)
        f_w = {"cubic": F_W_CUBIC, "linear": F_W_LINEAR, "constant": 2}[model.mode] * K
        weights = f_w + A * max(K - 1, 0)
        blend = _blend_cost(dims, A) + (weights if E > 1 else 0)
        eq38 = f_mlp + flops_eq_3_8(T, model.grid_sizes) if model.mode == "cubic" and E > 1 else None
        params = T * E
        name = f"gfnn_{model.mode}_{'x'.join(map(str, model.grid_sizes))}"
        gating = 0
    elif isinstance(model, MANN):
        E = A = model.num_experts
        gdims = layer_dims(len(model.gating_features), model.gating.hidden, E)
        gating = sum(a * b for a, b in zip(gdims[:-1], gdims[1:])) + sum(gdims[1:])
        softmax = 3 * E  # exp, sum, divide
        blend = _blend_cost(dims, A) + mlp_flops(gdims) + softmax
        eq38, params, name = None, T * E + gating, f"mann{E}"
    elif isinstance(model, MLP):
        E = A = 1
        blend, eq38, params, name, gating = 0, None, T, "mlp", 0
    else:
        raise TypeError(f"no cost model for {type(model).__name__}")
    return Cost(
        model=name,
        params=params,
        flops=f_mlp + blend,
        flops_base=f_mlp,
        flops_blend=blend,
        flops_eq_3_8=eq38,
        memory_mib=params * 4 / 2**20,
        active_experts=A,
        num_experts=E,
        bytes_touched=4 * (A * T + gating),
    )


# ----------------------------------------------------------------------------------------
# the thesis's own conventions
# ----------------------------------------------------------------------------------------
def thesis_flops_table_3(sizes: Sequence[int], hidden: Sequence[int], in_features=2, out_features=1, mlp_plus_T=False) -> int:
    """Tables 3-1 and 3-3 (see the module docstring). ``mlp_plus_T``: Table 3-3's MLP row."""
    dims = layer_dims(in_features, hidden, out_features)
    W, B = base_counts(dims)
    T = W + B
    f = mlp_flops(dims)
    if math.prod(sizes) == 1:
        return f + (T if mlp_plus_T else 0)
    for i in range(len(sizes)):
        m_next = min(sizes[i], 4)
        f += THESIS_F_W.get(sizes[i], 17) + (2 * m_next - 1) * T * math.prod(min(n, 4) for n in sizes[:i])
    return f


def thesis_flops_table_4_1(kind: str, dims=(210, 512, 512, 351), num_experts: int = 8, sizes=(3, 3)) -> int:
    """Table 4-1 figures: kind in {"cubic", "linear", "mann"}."""
    W, B = base_counts(dims)
    T = W + B
    f = mlp_flops(dims) + TABLE_4_1_RESIDUAL
    if kind == "cubic":
        return thesis_flops_table_3(sizes, dims[1:-1], dims[0], dims[-1]) + TABLE_4_1_RESIDUAL
    if kind == "linear":
        return f + 2 ** len(sizes) * T + 6
    if kind == "mann":
        return f + (2 * num_experts - 1) * T
    raise ValueError(f"kind must be cubic, linear or mann, got {kind!r}")
