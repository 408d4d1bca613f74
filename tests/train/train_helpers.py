"""Shared helpers for the trainer tests: a tiny model with dropout and a smooth target."""

from __future__ import annotations

import pytest
import torch


class TinyNet(torch.nn.Module):
    """2 -> 16 -> 1 MLP with dropout, plus an optional gamma input (like a GFNN)."""

    def __init__(self, in_features: int = 2, hidden: int = 16, dropout: float = 0.1,
                 gamma_features: int = 0):
        super().__init__()
        self.l1 = torch.nn.Linear(in_features + gamma_features, hidden)
        self.drop = torch.nn.Dropout(dropout)
        self.l2 = torch.nn.Linear(hidden, 1)

    def forward(self, x, gamma=None):
        if gamma is not None:
            x = torch.cat([x, gamma], dim=-1)
        return self.l2(self.drop(torch.relu(self.l1(x))))


def make_data(n: int = 512, seed: int = 0, gamma: bool = False) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(n, 2, generator=g) * 2 - 1
    y = (torch.sin(3 * x[:, :1]) + x[:, 1:] ** 2)
    data = {"x": x, "y": y}
    if gamma:
        data["gamma"] = torch.sigmoid(x)
    return data


def make_model(seed: int = 0, **kw) -> TinyNet:
    torch.manual_seed(seed)
    return TinyNet(**kw)


def params_of(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in model.state_dict().items()}


def assert_identical(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> None:
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), f"{k} differs: max |diff| {(a[k] - b[k]).abs().max()}"


@pytest.fixture(autouse=True)
def one_thread():
    """The test machine has 2 shared cores: 1 thread avoids oversubscription (and keeps the
    bit-exact comparisons on a single thread count)."""
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)
