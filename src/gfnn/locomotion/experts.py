"""Per-expert usage of a trained locomotion model, and its unsupported grid experts (ours).

* :func:`blend_weights`: each training example's blend weight per expert, over the draw the
  run trained on (GFNN: the Catmull-Rom weights of eq. 3.6 at its gamma, eq. 4.3; MANN: the
  gating softmax of eq. 3.2; the KDE draw of eq. 4.4-4.5 where the run restructured).
* :func:`expert_usage`: those weights against how large each expert grew and how much the
  L2 term can hold it (the results page's "Expert usage and weight growth" table).
* :class:`ExpertNormLog`, :func:`read_expert_norms`: every expert's weight norm per layer at
  each checkpoint of a training (``<out>/expert_norms.jsonl``): how fast the rarely weighted
  experts grow, or are held (the L2 and grid-smoothness entries).
* :func:`prune_model_file`: entry ``gfnn_cubic_3x3_pruned`` (protocol amendment of
  2026-12-14 03:45): every expert whose mean |blend weight| is below
  :data:`SUPPORT_THRESHOLD` takes the parameters of the nearest supported expert along the
  direction axis (:func:`gfnn.nn.prune.nearest_supported`, :func:`gfnn.nn.prune.replace_experts`).

Training data only: nothing here reads the evaluation path.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from gfnn.fsutil import atomic_write_text
from gfnn.train import Callback

__all__ = ["SUPPORT_THRESHOLD", "trained_draw", "blend_weights", "expert_usage", "cached_expert_usage", "unsupported_experts",
           "prune_model_file", "EXPERT_NORMS", "ExpertNormLog", "read_expert_norms", "expert_norms", "weight_norms"]

#: the per-checkpoint expert-norm log of a training folder (:class:`ExpertNormLog`)
EXPERT_NORMS = "expert_norms.jsonl"


def weight_norms(W: np.ndarray) -> np.ndarray:
    """Frobenius norm of each expert's matrix of one layer's weights ``(E, in, out)``."""
    W = np.asarray(W)
    return np.linalg.norm(W.reshape(W.shape[0], -1).astype(np.float64), axis=1)


def expert_norms(model) -> list[list[float]]:
    """:func:`weight_norms` of every layer (``[layer][expert]``) of a model whose ``layers``
    hold expert weights ``(E, in, out)`` (GFNN, MANN's experts, MLP)."""
    return [weight_norms(layer.weight.detach().cpu().numpy()).tolist() for layer in model.layers]


class ExpertNormLog(Callback):
    """Appends ``{"step", "layers": expert_norms(model)}`` to ``<out>/expert_norms.jsonl``
    after every checkpoint (rank 0). ``fresh=True`` (a training that starts from step 0)
    removes an earlier training's log; otherwise the first checkpoint of this session drops
    the rows at or after its step (steps redone after a resume), as the CSV log is cut back."""

    def __init__(self, model, out_dir: str | os.PathLike, fresh: bool = False):
        self.model, self.path, self._first = model, Path(out_dir) / EXPERT_NORMS, True
        if fresh:
            self.path.unlink(missing_ok=True)

    def on_checkpoint(self, step: int, path) -> None:
        if self._first and self.path.is_file():
            keep = [r for r in read_expert_norms(self.path.parent) if r["step"] < step]
            atomic_write_text(self.path, "".join(json.dumps(r) + "\n" for r in keep))
        self._first = False
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(json.dumps({"step": int(step), "layers": expert_norms(self.model)}) + "\n")
            f.flush()


def read_expert_norms(folder: str | os.PathLike) -> list[dict]:
    """The rows of a training folder's ``expert_norms.jsonl`` by step (the last row of a step
    wins; a torn or malformed line, e.g. from a killed process, is skipped); [] without one."""
    path = Path(folder) / EXPERT_NORMS
    if not path.is_file():
        return []
    rows: dict[int, dict] = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            r = json.loads(line)
            rows[int(r["step"])] = {"step": int(r["step"]), "layers": [[float(v) for v in layer] for layer in r["layers"]]}
        except (ValueError, KeyError, TypeError):
            continue
    return [rows[s] for s in sorted(rows)]

#: an expert whose mean |blend weight| over the trained-on draw is below this is unsupported
#: (amendment 2026-12-14 03:45; the fast outer experts of the thesis's axes get 0.003-0.006 on
#: both datasets, every other expert of the seed-0 grids at least 0.019)
SUPPORT_THRESHOLD = 0.01


def trained_draw(folder: str | os.PathLike) -> dict | None:
    """A run folder's model file, run record and training arrays, with the indices of the
    examples it trained on (the KDE draw, recomputed with the run's ``data_seed`` and
    ``kde_n``, where it restructured). None without ``model.json``, ``data.npz`` or ``run.json``."""
    from gfnn.io.modelfile import read_model_file
    from gfnn.locomotion.features import LocomotionSpec
    from gfnn.locomotion.gamma import locomotion_gamma
    from gfnn.locomotion.kde import restructure

    folder = Path(folder)
    if not all((folder / f).is_file() for f in ("model.json", "data.npz", "run.json")):
        return None
    header, arrays = read_model_file(folder / "model.json")
    kind = header.get("model", {}).get("type")
    try:
        run = json.loads((folder / "run.json").read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{folder / 'run.json'}: not valid JSON ({exc})") from None
    cfg = run.get("config") or {}
    meta = (header.get("meta") or {}).get("locomotion")
    if not isinstance(meta, dict):
        raise ValueError(f"{folder / 'model.json'}: no meta.locomotion (not a locomotion model file)")
    spec = LocomotionSpec.from_dict(meta["spec"]) if "spec" in meta else LocomotionSpec()
    with np.load(folder / "data.npz", allow_pickle=False) as z:
        missing = [k for k in ("x_train", "y_train") if k not in z.files]
        if missing:
            raise ValueError(f"{folder / 'data.npz'}: missing arrays {missing}")
        x, y = z["x_train"], z["y_train"]
    gamma = locomotion_gamma(spec, float(meta.get("v_max", 300.0)), float(meta.get("a_max", np.pi)),
                             meta.get("a_envelope")).numpy(x, None)
    idx = np.arange(len(x))
    r = cfg.get("restructure")   # None: the thesis's default, GFNN restructured, MANN not (LocomotionTrainConfig)
    if (cfg.get("model", "gfnn") == "gfnn") if r is None else bool(r):
        kde = restructure(gamma, n=int(cfg.get("kde_n", 30_000)), seed=int(cfg.get("data_seed", 0)))
        rec = run.get("restructure") or {}
        got = kde.summary()
        for k in ("n_restructured", "n_distinct"):   # the recorded draw, if any, must be the one recomputed
            if k in rec and int(rec[k]) != int(got[k]):
                raise ValueError(f"{folder}: the recomputed KDE draw has {k} = {got[k]}, run.json records "
                                 f"{rec[k]}: the data or the restructuring code changed since training")
        idx = kde.indices
    return {"folder": folder, "header": header, "arrays": arrays, "kind": kind, "config": cfg,
            "x": x, "y": y, "gamma": gamma, "indices": idx}


def blend_weights(draw: dict) -> np.ndarray | None:
    """(N, E) blend weights of the trained-on examples of a :func:`trained_draw`; None for a
    model with a single expert set or a GFNN grid that is not 2-D."""
    import torch

    from gfnn.grid import grid_weights
    from gfnn.io.modelfile import load_model

    grid = draw["header"].get("grid") or {}
    sizes = tuple(grid.get("sizes") or ())
    if draw["kind"] == "gfnn" and len(sizes) == 2:
        return np.asarray(grid_weights(draw["gamma"][draw["indices"]], sizes,
                                       tuple(grid.get("periodic") or (False,) * len(sizes)), grid.get("mode", "cubic")))
    if draw["kind"] == "mann":
        p = load_model(draw["folder"] / "model.json")
        with torch.no_grad():
            xn, _ = p.inputs(torch.as_tensor(draw["x"], dtype=torch.float32), None)
            return p.model.mixture(xn).dense().double().numpy()[draw["indices"]]
    return None


def unsupported_experts(mass, threshold: float = SUPPORT_THRESHOLD) -> np.ndarray:
    """Boolean mask: experts whose mean |blend weight| is below ``threshold``."""
    return np.asarray(mass, dtype=np.float64) < float(threshold)


def prune_model_file(src_folder: str | os.PathLike, dst: str | os.PathLike,
                     threshold: float = SUPPORT_THRESHOLD, axis: int = 0) -> tuple[Path, dict[int, int]]:
    """Save the run's GFNN with every unsupported expert (:func:`unsupported_experts` of its
    mean |Catmull-Rom weight| over the trained-on draw) replaced by the nearest supported
    one along grid ``axis`` (0: direction), as ``<dst>.json`` + ``.safetensors`` with the
    same statistics, gamma, layouts and metadata plus ``meta.pruned_from``. Returns the
    header path and the mapping ``{replaced expert: source expert}``."""
    from gfnn.io import load_model, save_model
    from gfnn.nn.predictor import Predictor
    from gfnn.nn.prune import nearest_supported, replace_experts

    src_model = (Path(src_folder) / "model.json").resolve()
    if Path(str(dst) + ".json").resolve() == src_model or Path(dst).resolve() == src_model:
        raise ValueError(f"{dst}: the pruned model would overwrite its source {src_model}")
    draw = trained_draw(src_folder)
    if draw is None or draw["kind"] != "gfnn":
        raise ValueError(f"{src_folder}: prune needs a trained GFNN run folder (model.json, data.npz, run.json)")
    w = blend_weights(draw)
    if w is None:
        raise ValueError(f"{src_folder}: prune needs a 2-D GFNN grid")
    mass = np.abs(w).mean(0)
    sizes = tuple(draw["header"]["grid"]["sizes"])
    mapping = nearest_supported(sizes, ~unsupported_experts(mass, threshold), axis=axis)
    pred = load_model(Path(src_folder) / "model.json")
    meta = dict(pred.meta)
    meta["pruned_from"] = {"file": str(Path(src_folder) / "model.json"), "threshold": float(threshold),
                           "axis": int(axis), "mean_weight": mass.tolist(),
                           "replaced": {str(e): s for e, s in mapping.items()}}
    out = Predictor(replace_experts(pred.model, mapping), pred.input_norm.stats(), pred.output_norm.stats(),
                    pred.gamma_spec(), pred.input_layout, pred.output_layout, meta=meta)
    return save_model(dst, out), mapping


def expert_usage(folder: Path, gradient_batches: int = 200) -> dict | None:
    """How much of the training data each expert sees, against how large its weights grew
    (descriptive, for the discussion of the GFNN grid's empty corners; MANN for comparison):
    per expert, the mean |blend weight| it gets over the examples the run trained on
    (:func:`blend_weights`), its signed mean, the share of examples that give it a negative
    weight (Catmull-Rom's negative lobes, eq. 3.4) and the largest weight any example gives it,
    the share of examples in which it has the largest weight, and
    the Frobenius norm of its weights per layer beside the Glorot-uniform initial norm
    (``sqrt(2 I O / (I + O))`` in expectation); ``spearman`` per layer ranks norm against
    mean weight over the experts, and ``data_over_l2_gradient`` compares, per expert, the
    norm of the mean training-loss gradient over ``gradient_batches`` batches
    (:func:`_mean_data_gradients`) with the norm of the run's L2 gradient ``2 c W`` (how much
    the L2 term can hold it). None for a run without its model file, data or run record,
    or with a single expert set."""
    from scipy.stats import spearmanr

    from gfnn.train.config import TrainConfig
    from gfnn.train.trainer import l2_coefficient

    draw = trained_draw(folder)
    if draw is None or draw["kind"] not in ("gfnn", "mann"):
        return None
    w = blend_weights(draw)
    if w is None:
        return None
    arrays, cfg = draw["arrays"], draw["config"]
    mass = np.abs(w).mean(0)
    dominant = np.bincount(np.abs(w).argmax(1), minlength=w.shape[1]) / len(w)
    grads = _mean_data_gradients(Path(folder) / "model.json", draw["x"], draw["y"], draw["indices"],
                                 gradient_batches) if gradient_batches else {}
    n_reg = sum(v.size for k, v in arrays.items() if k.startswith("model.") and k.endswith(".weight"))
    c = l2_coefficient(TrainConfig(l2=float(cfg.get("l2", 1.0)), l2_reading=cfg.get("l2_reading", "mean")), n_reg)
    layers = {}
    for k in sorted(k for k in arrays if k.startswith("model.layers.") and k.endswith(".weight")):
        W = arrays[k]
        norms = weight_norms(W)
        layers[k] = {"norms": norms.tolist(), "init_norm": float(np.sqrt(2.0 * W.shape[1] * W.shape[2]
                                                                          / (W.shape[1] + W.shape[2]))),
                     "spearman": float(spearmanr(mass, norms)[0])}
        if k in grads:  # |mean data-loss gradient| over |L2 gradient 2 c W| per expert
            layers[k]["data_over_l2_gradient"] = (grads[k] / (2.0 * c * norms)).tolist()
    grid = draw["header"].get("grid") or {}
    return {"kind": draw["kind"], "grid_sizes": list(grid["sizes"]) if draw["kind"] == "gfnn" else None,
            "experts": int(w.shape[1]), "examples": int(len(w)), "mean_weight": mass.tolist(),
            "signed_mean_weight": w.mean(0).tolist(), "negative_share": (w < 0).mean(0).tolist(),
            "max_weight": w.max(0).tolist(),
            "dominant_share": dominant.tolist(), "layers": layers, "l2_coefficient": c,
            "gradient_batches": int(gradient_batches) if grads else 0}


#: the file :func:`cached_expert_usage` keeps in a run folder
USAGE_CACHE = "expert_usage.json"


def cached_expert_usage(folder: Path, gradient_batches: int = 200) -> dict | None:
    """:func:`expert_usage`, kept in ``<folder>/expert_usage.json`` and reused while the run's
    inputs to it are unchanged (the model, weight and data files' versions, the run record's
    content, ``gradient_batches``; :func:`gfnn.fsutil.cached_json`): the KDE redraw and the
    gradient batches take tens of seconds a model, and a report reads every seed-0 model."""
    from gfnn.fsutil import cached_json, versions_key

    folder = Path(folder)
    rj = folder / "run.json"
    record = json.dumps(json.loads(rj.read_text()), sort_keys=True) if rj.is_file() else ""
    key = versions_key(sorted(folder.glob("model.*")) + [folder / "data.npz"], str(int(gradient_batches)), record)
    return cached_json(folder / USAGE_CACHE, key, lambda: expert_usage(folder, gradient_batches))


def _mean_data_gradients(model_file: Path, x: np.ndarray, y: np.ndarray, idx: np.ndarray,
                         batches: int, batch_size: int = 32, seed: int = 0) -> dict[str, np.ndarray]:
    """Per expert, the norm of the mean gradient of the training loss (eq. 4.6, summed squared
    error in normalised units, batch mean; dropout on as in training) over ``batches`` seeded
    batches of the trained-on draw, per blended layer's weights."""
    import torch

    from gfnn.io.modelfile import load_model

    p = load_model(model_file)
    model = p.model
    model.train(True)
    gen = np.random.default_rng(seed)
    torch.manual_seed(seed)
    sums = {f"model.layers.{i}.weight": torch.zeros_like(layer.weight) for i, layer in enumerate(model.layers)}
    for _ in range(int(batches)):
        i = idx[gen.integers(0, len(idx), batch_size)]
        xn, g = p.inputs(torch.as_tensor(x[i], dtype=torch.float32), None)
        yn = p.output_norm(torch.as_tensor(y[i], dtype=torch.float32))
        model.zero_grad()
        ((p.forward_normalized(xn, g) - yn) ** 2).sum(1).mean().backward()
        for (k, acc), layer in zip(sums.items(), model.layers):
            acc += layer.weight.grad
    return {k: (acc / batches).reshape(acc.shape[0], -1).norm(dim=1).double().numpy() for k, acc in sums.items()}
