"""Grid smoothness: a penalty on the differences of neighbouring experts (ours; no thesis equation).

A GFNN's experts sit on the knots of its grid and are blended by the spline weights of
eq. 3.6-3.7. An expert whose knot no training example comes near is trained only through the
small weights of examples far from it, and nothing in the thesis's objective (data loss plus
``lambda * mean(theta^2)``, app. A) holds it: on the locomotion data such experts grow the
largest weights of the grid, and a request that moves gamma towards them makes the pose
explode (docs/results/locomotion.md, "Why the corners blow up"). The penalty

    S(theta) = 1 / (P * N) * sum over neighbour pairs (a, b) of ||W_a - W_b||^2

(``W_e``: expert e's weight matrices of every layer, biases excluded as in the L2 term; ``N``:
the weights of one expert, summed over the layers; ``P``: the number of neighbour pairs)
pulls each expert towards its grid neighbours, with the same "mean" reading as the trainer's
L2 term (:mod:`gfnn.train.trainer`), so ``lambda_s * S`` and ``lambda * mean(theta^2)`` are on
one scale per weight. Its gradient on expert e is ``2 / (P N) * sum over neighbours n of
(W_e - W_n)``: negligible where the data pull hard (a well covered expert's data gradient is
orders of magnitude larger) and what is left where they do not, so an empty corner takes
its neighbours' weights instead of growing. It is zero when every expert is the same
(a GFNN that is an MLP) and does not change under adding one tensor to every expert.

Neighbours are adjacent knots along one axis (the other coordinates equal); a periodic axis
of three or more knots also pairs its last knot with its first (an axis of two has one pair,
not two). Training uses it through ``TrainConfig.grid_smoothness``: the trainer adds the
penalty's gradient (:func:`add_grid_smoothness_grad_`, via ``GFNN.add_grid_smoothness_grad_``)
after the data gradient, as it adds the L2 gradient, and logs the value
(``GFNN.grid_smoothness``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

__all__ = ["grid_neighbour_pairs", "grid_laplacian", "grid_smoothness", "add_grid_smoothness_grad_"]


def grid_neighbour_pairs(sizes: Sequence[int], periodic: Sequence[bool]) -> np.ndarray:
    """``(P, 2)`` expert indices (C order, as :func:`gfnn.grid.grid_weights`) of every pair of
    knots adjacent along one axis; each unordered pair once, sorted."""
    sizes = tuple(int(s) for s in sizes)
    periodic = tuple(bool(p) for p in periodic)
    if len(sizes) != len(periodic) or min(sizes, default=1) < 1:
        raise ValueError(f"grid sizes {sizes} and periodic flags {periodic}: need one positive size per flag")
    idx = np.arange(int(np.prod(sizes))).reshape(sizes)
    pairs = []
    for d, (n, p) in enumerate(zip(sizes, periodic)):
        if n < 2:
            continue
        a = idx.take(range(n - 1), axis=d)
        b = idx.take(range(1, n), axis=d)
        pairs.append(np.stack([a.ravel(), b.ravel()], 1))
        if p and n > 2:   # the wrap-around pair (for n = 2 it is the pair above again)
            pairs.append(np.stack([idx.take([n - 1], axis=d).ravel(), idx.take([0], axis=d).ravel()], 1))
    if not pairs:
        return np.zeros((0, 2), dtype=np.int64)
    out = np.sort(np.concatenate(pairs), axis=1).astype(np.int64)
    return out[np.lexsort((out[:, 1], out[:, 0]))]


def grid_laplacian(sizes: Sequence[int], periodic: Sequence[bool]) -> np.ndarray:
    """``(E, E)`` graph Laplacian ``D - A`` of the grid's neighbour pairs
    (:func:`grid_neighbour_pairs`): ``trace / 2`` is the number of pairs ``P``, and
    ``sum over pairs ||W_a - W_b||^2 = trace(W^T L W)`` for experts stacked as the rows of W."""
    pairs = grid_neighbour_pairs(sizes, periodic)
    E = int(np.prod([int(n) for n in sizes]))
    lap = np.zeros((E, E))
    np.add.at(lap, (pairs[:, 0], pairs[:, 0]), 1.0)
    np.add.at(lap, (pairs[:, 1], pairs[:, 1]), 1.0)
    np.add.at(lap, (pairs[:, 0], pairs[:, 1]), -1.0)
    np.add.at(lap, (pairs[:, 1], pairs[:, 0]), -1.0)
    return lap


def _expert_axis(members: bool) -> int:
    return 1 if members else 0


def _scale(weights: Sequence[torch.Tensor], laplacian, members: bool) -> float:
    """``1 / (P N)`` (``N``: one expert's weights over the layers), 0 for a grid without pairs."""
    lap = laplacian if isinstance(laplacian, np.ndarray) else laplacian.detach().cpu().numpy()
    pairs = float(np.trace(lap)) / 2.0
    ax = _expert_axis(members)
    n = sum(int(np.prod(w.shape[ax + 1:])) for w in weights)
    return 0.0 if pairs == 0 or n == 0 else 1.0 / (pairs * n)


def _as_laplacian(laplacian, like: torch.Tensor, members: bool) -> torch.Tensor:
    lap = torch.as_tensor(np.asarray(laplacian) if isinstance(laplacian, np.ndarray) else laplacian,
                          dtype=like.dtype, device=like.device)
    E = like.shape[_expert_axis(members)]
    if lap.ndim != 2 or lap.shape[0] != lap.shape[1] or lap.shape[0] != E:
        raise ValueError(f"a Laplacian of shape {tuple(lap.shape)} does not fit {E} experts")
    return lap


def grid_smoothness(weights: Sequence[torch.Tensor], laplacian, members: bool = False) -> torch.Tensor:
    """``S`` of the module docstring for expert weight tensors ``(E, ...)`` (one per layer, the
    same ``E``) and their grid's :func:`grid_laplacian`, summed over its pairs' differences (exact
    and never negative, where ``trace(W^T L W)`` would cancel; differentiable, for values and
    tests: training adds the gradient with :func:`add_grid_smoothness_grad_`); 0 for a grid
    without pairs. ``members=True``: the tensors are ``(S, E, ...)``, S models' experts stacked
    (a seed ensemble), and the result is the sum of the S models' own ``S`` (so each model's
    gradient is its own)."""
    if not weights:
        raise ValueError("grid_smoothness needs at least one weight tensor")
    lap = _as_laplacian(laplacian, weights[0], members)
    a, b = torch.nonzero(torch.triu(lap, diagonal=1) < 0, as_tuple=True)
    if a.numel() == 0:
        return weights[0].sum() * 0.0
    coupling = -lap[a, b]
    if members:
        total = sum((coupling * ((w[:, a] - w[:, b]) ** 2).reshape(w.shape[0], a.numel(), -1).sum(2)).sum()
                    for w in weights)
    else:
        total = sum((coupling * ((w[a] - w[b]) ** 2).reshape(a.numel(), -1).sum(1)).sum() for w in weights)
    return total * _scale(weights, laplacian, members)


def add_grid_smoothness_grad_(weights: Sequence[torch.Tensor], laplacian, lam: float, members: bool = False) -> None:
    """Add the gradient of ``lam * S``, ``2 lam / (P N) * L W``, to every weight's ``.grad``
    in place (a missing ``.grad`` starts at zero): what differentiating the penalty gives,
    without a graph, in one matrix product per layer (~2.5 ms a step for the locomotion GFNN
    on one CPU thread, against ~120 ms through autograd's indexing). ``members=True``: as
    :func:`grid_smoothness`, each stacked model gets its own gradient."""
    if not weights or not lam:
        return
    alpha = 2.0 * float(lam) * _scale(weights, laplacian, members)
    if alpha == 0.0:
        return
    lap = _as_laplacian(laplacian, weights[0], members)
    with torch.no_grad():
        for w in weights:
            if w.grad is None:
                w.grad = torch.zeros_like(w)
            if members:
                S, E = w.shape[:2]
                w.grad.view(S, E, -1).add_(torch.matmul(lap, w.detach().reshape(S, E, -1)), alpha=alpha)
            else:
                w.grad.view(w.shape[0], -1).addmm_(lap, w.detach().reshape(w.shape[0], -1), alpha=alpha)
