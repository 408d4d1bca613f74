"""Expert blending for one layer: ``y = sum_g w_g (W_g h + b_g)`` (thesis eq. 2.6, 3.2, 3.7).

A GFNN, PFNN or MANN layer evaluates the base network's layer with the *interpolated*
parameters ``W(gamma) = sum_g w_g W_g``. Because the layer is linear in its parameters,
blending the parameters and blending the experts' outputs are the same function:

    (sum_g w_g W_g) h + sum_g w_g b_g  ==  sum_g w_g (W_g h + b_g)

so every strategy below is exact; they differ only in cost and memory:

* ``outputs_dense``  every expert on the whole batch as one batched matmul, then a
  weighted sum: ``B E D_in D_out`` multiply-adds, no per-sample weight copies. Best when
  most experts are active (cubic 3x3: 9 of 9; MANN: all).
* ``outputs_sparse`` rows grouped by active expert: for each expert used anywhere in the
  batch, one matmul over just the rows that use it (``index_add``). Work ``B A D_in D_out``
  for ``A`` active experts per row, but one kernel launch per distinct expert: in torch it
  pays only for one frame of large layers (``choose_strategy`` never picks it for batches;
  the numpy runtime's grouped path is where grouping pays).
* ``weights``        blend the weight matrices per sample, then one forward per sample
  (what the PFNN and MANN reference implementations do): ``B A D_in D_out`` for the blend
  plus ``B D_in D_out`` for the product; with sparse indices the gather ``W[idx]`` holds
  ``B A D_in D_out`` floats of temporary memory (bounded by ``GATHER_LIMIT``), dense weights
  ``B D_in D_out``. Kept as the exact reference and as the benchmark's naive baseline.

Weights are stored expert-major, ``W`` of shape (E, D_in, D_out) and ``b`` of shape
(E, D_out), so one expert's matrix is one contiguous block (what a runtime reads).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

STRATEGIES = ("auto", "outputs_dense", "outputs_sparse", "weights")


@dataclass
class Mixture:
    """Per-sample expert weights, sparse (``indices`` (B, A)) or dense (``indices`` None)."""

    num_experts: int
    weights: torch.Tensor  # (B, A) sparse or (B, E) dense
    indices: torch.Tensor | None = None  # (B, A) int64, distinct per row

    @property
    def batch(self) -> int:
        return self.weights.shape[0]

    @property
    def active(self) -> int:
        return self.weights.shape[1]

    def dense(self) -> torch.Tensor:
        if self.indices is None:
            return self.weights
        # one-hot contraction == scatter-add of the (distinct) indices; exportable to ONNX
        hit = self.indices[:, :, None] == torch.arange(
            self.num_experts, device=self.indices.device
        )
        return torch.einsum("ba,bae->be", self.weights, hit.to(self.weights.dtype))


GATHER_LIMIT = 1 << 23  # floats of gathered per-sample weights the "weights" strategy may copy
SINGLE_FRAME_LOOP = 1 << 18  # above this many active weights, one frame loops over experts
#: a multiply-add of the per-sample "weights" strategy (gather + GEMV per row, memory bound)
#: costs about this many of the batched ``outputs_dense`` GEMM's: 33-40 fitted at batch 32,
#: ~60 at batch 256 (core_training.py "strategies"); 50 sits between them
WEIGHTS_COST = 50


def choose_strategy(mix: Mixture, in_features: int, out_features: int) -> str:
    """Pick the exact strategy for this batch and layer (rules fitted to the measurements
    of benchmarks/core_training.py, "strategies", one torch thread; see docs/results/core.md).

    Work in multiply-adds per row: ``outputs_dense`` E I O as one batched GEMM (compute
    bound, cache friendly); ``weights`` a gather + blend of A I O weights and a GEMV per row
    ((2A + 1) I O, memory bound: each of its multiply-adds costs ~WEIGHTS_COST of the
    GEMM's); ``outputs_sparse`` A I O but one kernel launch per distinct expert, which only
    pays for a single frame of large layers.

    * every expert active (cubic grids with N <= 4, MANN): ``outputs_dense``;
    * one frame: ``outputs_sparse`` (a product per active expert block, no copies) for
      large layers (memory bound: read only the A active experts); for small layers
      ``outputs_dense`` while E <= 4 A (dense cubic grids), else ``weights`` (gather,
      blend, one product);
    * a batch: ``outputs_dense`` unless the grid is so large that E > WEIGHTS_COST (2A + 1)
      and the gathered copy stays under GATHER_LIMIT floats.
    """
    if mix.indices is None:
        return "outputs_dense"
    B, A, E = mix.batch, mix.active, mix.num_experts
    if A >= E:
        return "outputs_dense"
    IO = in_features * out_features
    if B == 1:
        if A * IO > SINGLE_FRAME_LOOP:  # large layers: read only the active experts' blocks
            return "outputs_sparse"
        return "outputs_dense" if E <= 4 * A else "weights"
    if B * A * IO <= GATHER_LIMIT and E > WEIGHTS_COST * (2 * A + 1):
        return "weights"
    return "outputs_dense"


def blend_outputs_dense(h: torch.Tensor, W: torch.Tensor, b: torch.Tensor, wd: torch.Tensor):
    """h (B, I), W (E, I, O), b (E, O), wd (B, E) dense weights -> (B, O)."""
    # (E, B, O): one bmm with h broadcast over the experts by a stride-0 view. Not
    # ``torch.matmul(h, W)``: for a 2-D x 3-D product matmul folds the experts into the
    # rows and copies the whole transposed weight tensor, forward and backward (measured:
    # 2.4x slower per layer at B = 32, 9 x 512 x 512; benchmarks/results/core_training.json).
    E = W.shape[0]
    y = torch.bmm(h.unsqueeze(0).expand(E, *h.shape), W)
    y = torch.einsum("be,ebo->bo", wd, y)
    return y + wd @ b


def blend_outputs_sparse(h, W, b, idx: torch.Tensor, w: torch.Tensor):
    """Rows grouped by active expert; idx, w (B, A) with distinct indices per row."""
    B = h.shape[0]
    if B == 1:  # one frame: a product per active expert, straight from its weight block
        out = h.new_zeros((1, W.shape[2]))
        keep_zeros = w.requires_grad  # a zero weight can still have a non-zero gradient
        for e, c in zip(idx[0].tolist(), w[0].unbind()):
            if keep_zeros or c.item() != 0.0:
                out = out + c * torch.addmm(b[e], h, W[e])
        return out
    out = h.new_zeros((B, W.shape[2]))
    flat_e = idx.reshape(-1)
    flat_w = w.reshape(-1)
    rows = torch.arange(B, device=h.device).repeat_interleave(idx.shape[1])
    keep = flat_w != 0
    flat_e, flat_w, rows = flat_e[keep], flat_w[keep], rows[keep]
    order = torch.argsort(flat_e, stable=True)
    flat_e, flat_w, rows = flat_e[order], flat_w[order], rows[order]
    experts, counts = torch.unique_consecutive(flat_e, return_counts=True)
    start = 0
    for e, c in zip(experts.tolist(), counts.tolist()):
        r = rows[start : start + c]
        ww = flat_w[start : start + c, None]
        out = out.index_add(0, r, ww * torch.addmm(b[e], h[r], W[e]))
        start += c
    return out


def blend_weights(h, W, b, idx: torch.Tensor | None, w: torch.Tensor):
    """Per-sample blended parameters, then one product per sample (the naive reference)."""
    if idx is None:  # dense weights (B, E)
        E, I, O = W.shape
        Wb = (w @ W.reshape(E, I * O)).reshape(-1, I, O)
        bb = w @ b
    else:
        Wb = torch.einsum("ba,baio->bio", w, W[idx])
        bb = torch.einsum("ba,bao->bo", w, b[idx])
    return torch.bmm(h[:, None, :], Wb)[:, 0] + bb


def blend(h, W, b, mix: Mixture, strategy: str = "auto"):
    """Evaluate one expert-blended linear layer with the chosen exact strategy."""
    if W.shape[0] == 1:  # a single expert set: a plain linear layer (MLP)
        return torch.addmm(b[0], h, W[0])
    if strategy == "auto":
        strategy = choose_strategy(mix, W.shape[1], W.shape[2])
    if strategy == "outputs_dense":
        return blend_outputs_dense(h, W, b, mix.dense())
    if strategy == "outputs_sparse":
        if mix.indices is None:
            raise ValueError("outputs_sparse needs a sparse mixture (indices); got dense weights")
        return blend_outputs_sparse(h, W, b, mix.indices, mix.weights)
    if strategy == "weights":
        return blend_weights(h, W, b, mix.indices, mix.weights)
    raise ValueError(f"strategy must be one of {STRATEGIES}, got {strategy!r}")
