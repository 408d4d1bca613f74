"""Regenerate the thesis's explanatory figures 2-3, 2-4, 3-3 and 3-4 from the library.

    .venv/bin/python docs/figures/core_figures.py [--out docs/images]

Every curve is computed by :func:`gfnn.grid_weights` (and :func:`gfnn.nn.bake.bake`'s
arithmetic for fig. 3-4), so the figures document what the code does.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from gfnn.grid import grid_weights, knots  # noqa: E402

THETA = np.array([0.2, 1.0, 0.35, 0.8])  # four scalar control values (T = 1)
G = np.linspace(0, 1, 801)[:, None]


def fig_2_3(out: Path):
    fig, ax = plt.subplots(figsize=(6, 3.2))
    for mode, col in (("cubic", "C0"), ("linear", "C1"), ("constant", "C2")):
        ax.plot(G[:, 0], grid_weights(G, (4,), (True,), mode) @ THETA, col, label=mode)
    ax.plot(knots((4,), (True,))[:, 0], THETA, "ko", label="control points")
    ax.axvline(0.4, color="k", lw=0.8)
    ax.set(xlabel="gamma (periodic)", ylabel="interpolated parameter", title="Fig. 2-3: spline vs linear vs constant")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "core_fig_2_3_interpolation.png", dpi=90)
    plt.close(fig)


def fig_2_4(out: Path):
    w = grid_weights(G, (4,), (True,))
    fig, ax = plt.subplots(figsize=(6, 3.2))
    for e in range(4):
        ax.plot(G[:, 0], w[:, e], label=f"expert {e} (c = {e / 4:.2f})")
    ax.axhline(0, color="k", lw=0.5)
    ax.set(xlabel="gamma (periodic)", ylabel="weight", title="Fig. 2-4: Catmull-Rom weight of each expert")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "core_fig_2_4_expert_weights.png", dpi=90)
    plt.close(fig)


def fig_3_3(out: Path, g1=0.4, g2=0.9):
    rng = np.random.default_rng(3)
    theta = rng.uniform(0, 1, (4, 4))
    # step 1 (eq. 3.5): interpolate dimension 2 at g2 for each row -> 4 intermediate experts
    w2 = grid_weights(np.array([[g2]]), (4,), (False,))[0]
    psi = theta @ w2
    w1 = grid_weights(np.array([[g1]]), (4,), (False,))[0]
    final = psi @ w1
    direct = grid_weights(np.array([[g1, g2]]), (4, 4), (False, False))[0] @ theta.reshape(-1)
    assert abs(final - direct) < 1e-12  # the recursion equals the tensor-product weights
    fig = plt.figure(figsize=(5.5, 4.2))
    ax = fig.add_subplot(projection="3d")
    c = np.arange(4) / 3
    X, Y = np.meshgrid(c, c, indexing="ij")
    ax.scatter(X, Y, theta, c="C0", label="grid parameters")
    ax.scatter(c, np.full(4, g2), psi, c="C1", label=f"step 1: gamma2 = {g2}")
    ax.scatter([g1], [g2], [final], c="C2", s=60, label=f"step 2: gamma1 = {g1}")
    line = np.linspace(0, 1, 100)[:, None]
    for i in range(4):
        ax.plot(np.full(100, c[i]), line[:, 0], grid_weights(line, (4,), (False,)) @ theta[i], "C0", lw=0.6)
    ax.plot(line[:, 0], np.full(100, g2), grid_weights(line, (4,), (False,)) @ psi, "C1", lw=0.8)
    ax.set(xlabel="gamma1", ylabel="gamma2", zlabel="theta", title="Fig. 3-3: 2-D spline interpolation")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(out / "core_fig_3_3_2d_interpolation.png", dpi=90)
    plt.close(fig)


def fig_3_4(out: Path):
    # baked grids: linear over 8 points, constant over 16 (eq. 3.9-3.10, 3.11, 3.13)
    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.plot(G[:, 0], grid_weights(G, (4,), (True,)) @ THETA, "C0", label="cubic (4 points)")
    for n, mode, col in ((8, "linear", "C1"), (16, "constant", "C2")):
        baked = grid_weights(knots((n,), (True,)), (4,), (True,)) @ THETA  # eq. 3.10
        ax.plot(G[:, 0], grid_weights(G, (n,), (True,), mode) @ baked, col, label=f"{mode} ({n} baked points)")
    ax.set(xlabel="gamma (periodic)", ylabel="interpolated parameter", title="Fig. 3-4: baked approximations")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "core_fig_3_4_baked.png", dpi=90)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "images")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    for f in (fig_2_3, fig_2_4, fig_3_3, fig_3_4):
        f(a.out)
    print(f"figures written to {a.out}")


if __name__ == "__main__":
    main()
