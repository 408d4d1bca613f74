"""Several training seeds of one model in one process, in lock-step (issue 5's compute plan).

The thesis's seed study (§4.5.1: six "random initialisations" of GFNN cubic and MANN 8)
needs S independent trainings of the same architecture on the same data. An ensemble
runs them in one process; it is *not* cheaper per seed on this CPU: re-measured
interleaved (2026-12-14, one torch thread, GFNN 3x3 512x2, batch 32, the other core
training): one single-model step 23 ms (median of 6 rounds), an ensemble step 26 ms with 1
member and 82 ms with 3 (> 3 x 23). The first measurement (3 members ~90 ms against 3 x ~70
ms single) was a single model timed cold. Use it for fewer processes (one per core holding
several seeds), on an accelerator (where batching seeds pays), or for lock-step seeds. A
:class:`SeedEnsemble` holds the S models' parameters stacked on a leading seed axis and
evaluates all of them at once with the dense expert blend (the strategy the core models use
for cubic 3x3 and MANN):

* each member keeps its own initialisation (built with its own seed by
  :func:`gfnn.locomotion.train.build_model`) and its own dropout masks;
* all members see the same batches (one sampler, seeded by the first seed) - the seeds
  differ in initialisation and dropout, which is what the thesis varied;
* the loss is the *sum* of the members' losses, so each member's gradient is exactly its
  own loss's gradient; Adam and the L2 term are element-wise, so with the L2 lambda scaled by
  S (the trainer divides by the total parameter count, S times one model's) every member
  follows exactly the trajectory of a single-model run with the same batches and masks;
* :meth:`SeedEnsemble.member` returns member i as an ordinary GFNN / MANN / MLP.

Not bit-identical to separate single-seed runs (those draw their own batch orders and
masks); equivalent in distribution. Tested: member outputs equal the unstacked models', and
with dropout off an ensemble step equals the single-model steps.
"""

from __future__ import annotations

import copy

import torch
from torch import nn

from gfnn.nn.models import GFNN, MANN, MLP

__all__ = ["SeedEnsemble", "ensemble_l2", "ensemble_loss"]


def _dense(mix, E: int) -> torch.Tensor:
    if mix.indices is None:
        return mix.weights
    wd = mix.weights.new_zeros((mix.weights.shape[0], E))
    return wd.scatter_add(1, mix.indices, mix.weights)


class SeedEnsemble(nn.Module):
    """S models of one architecture, parameters stacked as ``(S, ...)``; ``forward(x[,
    gamma])`` returns ``(S, B, D_out)``."""

    def __init__(self, models: list[nn.Module]):
        super().__init__()
        if not models:
            raise ValueError("SeedEnsemble needs at least one model")
        cfg = models[0].config()
        for m in models[1:]:
            if m.config() != cfg:
                raise ValueError("SeedEnsemble members must share one architecture")
        if not isinstance(models[0], (GFNN, MANN, MLP)):
            raise TypeError(f"SeedEnsemble takes GFNN, MANN or MLP models, got {type(models[0]).__name__}")
        self.template = copy.deepcopy(models[0]).requires_grad_(False)
        self.kind = cfg["type"]
        self.size = len(models)
        self._names = [n for n, _ in models[0].named_parameters()]
        self.stacked = nn.ParameterDict({
            n.replace(".", "__"): nn.Parameter(torch.stack([dict(m.named_parameters())[n].detach() for m in models]))
            for n in self._names})

    def _p(self, name: str) -> torch.Tensor:
        return self.stacked[name.replace(".", "__")]

    def _stack(self, h, prefix: str, n_layers: int, wd, dropout: float, act, shared_mix: bool):
        """h (S, B, I); wd (B, E) shared or (S, B, E) per member or None (one expert)."""
        for i in range(n_layers):
            if dropout > 0.0:
                h = nn.functional.dropout(h, dropout, self.training)
            W = self._p(f"{prefix}layers.{i}.weight")   # (S, E, I, O)
            b = self._p(f"{prefix}layers.{i}.bias")     # (S, E, O)
            if wd is None:
                h = torch.baddbmm(b[:, 0, None, :], h, W[:, 0])
            else:
                z = torch.matmul(h[:, None], W)         # (S, E, B, O)
                if shared_mix:
                    h = torch.einsum("be,sebo->sbo", wd, z) + torch.einsum("be,seo->sbo", wd, b)
                else:
                    h = torch.einsum("sbe,sebo->sbo", wd, z) + torch.einsum("sbe,seo->sbo", wd, b)
            if i < n_layers - 1:
                h = act(h)
        return h

    def forward(self, x: torch.Tensor, gamma: torch.Tensor | None = None) -> torch.Tensor:
        t = self.template
        S, B = self.size, x.shape[0]
        h = x.unsqueeze(0).expand(S, B, x.shape[1])
        n = len(t.layers)
        if self.kind == "gfnn":
            if gamma is None:
                raise ValueError("a GFNN ensemble needs gamma")
            wd = _dense(t.mixture(gamma), t.num_experts) if t.num_experts > 1 else None
            return self._stack(h, "", n, wd, t.dropout, t._act, True)
        if self.kind == "mann":
            g = x.index_select(1, t.gating_index).unsqueeze(0).expand(S, B, -1)
            logits = self._stack(g, "gating.", len(t.gating.layers), None, t.gating.dropout, t.gating._act, True)
            wd = torch.softmax(logits, dim=-1)          # (S, B, E)
            return self._stack(h, "", n, wd, t.dropout, t._act, False)
        return self._stack(h, "", n, None, t.dropout, t._act, True)

    def grid_smoothness(self) -> torch.Tensor:
        """GFNN members: the sum of the members' own grid smoothness (:mod:`gfnn.nn.smooth`), so
        that ``TrainConfig.grid_smoothness`` gives each member a single model's gradient with
        the same lambda (no scaling by the size, unlike the L2 term's mean)."""
        from gfnn.nn.smooth import grid_smoothness

        return grid_smoothness(self._grid_weights(), self.template.grid_laplacian(), members=True)

    def add_grid_smoothness_grad_(self, lam: float) -> None:
        """Each GFNN member's gradient of ``lam * grid_smoothness`` added to its stacked weights."""
        from gfnn.nn.smooth import add_grid_smoothness_grad_

        add_grid_smoothness_grad_(self._grid_weights(), self.template.grid_laplacian(), lam, members=True)

    def _grid_weights(self) -> list[torch.Tensor]:
        if self.kind != "gfnn":
            raise TypeError(f"grid smoothness needs GFNN members, these are {self.kind.upper()}")
        return [self._p(f"layers.{i}.weight") for i in range(len(self.template.layers))]

    def member(self, i: int) -> nn.Module:
        """Member ``i`` as an ordinary model (a copy; eval mode)."""
        m = copy.deepcopy(self.template).requires_grad_(True)
        with torch.no_grad():
            for n, p in m.named_parameters():
                p.copy_(self._p(n)[i])
        return m.eval()

    def config(self) -> dict:
        return {**self.template.config(), "ensemble": self.size}


def ensemble_l2(l2: float, reading: str, members: int) -> float:
    """The trainer's L2 lambda that gives each of ``members`` stacked models the penalty of its
    own run with ``l2``: with ``reading="mean"`` the trainer divides by the parameter count of
    all members together, so the lambda is scaled by ``members``; with ``"sum"`` each member's
    sum of squares is added as it is."""
    if reading not in ("mean", "sum"):
        raise ValueError(f"l2_reading must be 'mean' or 'sum', got {reading!r}")
    return float(l2) * (members if reading == "mean" else 1)


def ensemble_loss(kind: str = "sse"):
    """Sum over members of each member's batch-mean loss (``"sse"``: summed over outputs,
    eq. 4.6; ``"mse"``: mean over outputs), against ``batch["y"]`` (B, D)."""
    if kind == "sse":
        return lambda pred, batch: ((pred - batch["y"]) ** 2).sum(-1).mean(-1).sum()
    if kind == "mse":
        return lambda pred, batch: ((pred - batch["y"]) ** 2).mean(-1).mean(-1).sum()
    raise ValueError(f"loss must be 'sse' or 'mse', got {kind!r}")
