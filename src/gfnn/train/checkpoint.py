"""Atomic, pickle-free training checkpoints (safetensors + JSON).

A checkpoint at step ``s`` is two files under ``<out>/checkpoints/`` plus a pointer::

    step-00000100.safetensors   tensors: model/<name>, optim/<i>/<key>, rng/<name>, sampler/<name>
    step-00000100.json          step, config, optimizer hyper-parameters, sampler position,
                                log pointer, sha256 of the .safetensors file, format version
    latest.json                 {"step": 100, "tensors": "step-...safetensors", "meta": "..."}

Every file is written to a temporary name in the same folder, flushed, fsynced and moved
into place with :func:`os.replace`; ``latest.json`` is replaced last, so a crash at any
moment leaves ``latest.json`` naming a complete, verified checkpoint (the previous one).
Old checkpoints beyond ``keep`` are deleted only after the pointer moved on.
No pickle is involved anywhere: loading uses :func:`safetensors.torch.load` and ``json``.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import torch
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from gfnn.fsutil import atomic_write_bytes, atomic_write_text  # noqa: F401 (re-exported)

__all__ = [
    "FORMAT",
    "CheckpointError",
    "Checkpoint",
    "atomic_write_bytes",
    "atomic_write_text",
    "save_checkpoint",
    "load_checkpoint",
    "latest_checkpoint",
    "regroup_optimizer",
    "clear_checkpoints",
    "pack_optimizer",
    "unpack_optimizer",
]

FORMAT = "gfnn-train-checkpoint/1"
CKPT_DIR = "checkpoints"
LATEST = "latest.json"


class CheckpointError(RuntimeError):
    """A checkpoint is missing, corrupt, truncated or does not match the model."""


@dataclass
class Checkpoint:
    """A loaded checkpoint: its tensors, its JSON metadata and where it came from."""

    step: int
    tensors: dict[str, torch.Tensor]
    meta: dict[str, Any]
    path: Path


def _name(step: int) -> str:
    return f"step-{step:08d}"


def save_checkpoint(out_dir: str | Path, step: int, tensors: Mapping[str, torch.Tensor],
                    meta: Mapping[str, Any], keep: int = 2) -> Path:
    """Write checkpoint ``step`` atomically and prune all but the newest ``keep``.

    Returns the path of the ``.safetensors`` file.
    """
    ckdir = Path(out_dir) / CKPT_DIR
    ckdir.mkdir(parents=True, exist_ok=True)
    # safetensors refuses shared/non-contiguous storage: give it private contiguous copies.
    flat = {k: v.detach().cpu().contiguous().clone() for k, v in tensors.items()}
    blob = st_save(flat, metadata={"format": FORMAT, "step": str(step)})
    tpath = ckdir / f"{_name(step)}.safetensors"
    mpath = ckdir / f"{_name(step)}.json"
    atomic_write_bytes(tpath, blob)
    full_meta = {
        "format": FORMAT,
        "step": int(step),
        "tensors_file": tpath.name,
        "tensors_sha256": hashlib.sha256(blob).hexdigest(),
        "tensors_bytes": len(blob),
        **meta,
    }
    atomic_write_text(mpath, json.dumps(full_meta, indent=1, sort_keys=True))
    atomic_write_text(ckdir / LATEST, json.dumps(
        {"format": FORMAT, "step": int(step), "tensors": tpath.name, "meta": mpath.name}))
    _prune(ckdir, keep, int(step))
    return tpath


def _prune(ckdir: Path, keep: int, current: int) -> None:
    """Keep the ``keep`` newest checkpoints up to ``current`` (the one ``latest.json`` names);
    a checkpoint *after* it is a leftover of a run that crashed before its pointer moved, and
    goes first (it would otherwise outrank the current one)."""
    found = {int(p.name.split("-")[1].split(".")[0]) for p in ckdir.glob("step-*.*")
             if p.name.split("-")[1].split(".")[0].isdigit()}
    older = sorted(s for s in found if s <= current)
    drop = [s for s in found if s > current] + (older[:-keep] if keep > 0 else [])
    for s in drop:
        for suffix in (".safetensors", ".json"):
            try:
                (ckdir / f"{_name(s)}{suffix}").unlink()
            except FileNotFoundError:
                pass


def clear_checkpoints(out_dir: str | Path) -> int:
    """Delete the checkpoints of ``out_dir`` (pointer first); returns the files removed."""
    ckdir = Path(out_dir) / CKPT_DIR
    if not ckdir.is_dir():
        return 0
    removed = 0
    for p in [ckdir / LATEST, *sorted(ckdir.glob("step-*"))]:
        try:
            p.unlink()
            removed += 1
        except FileNotFoundError:
            pass
    return removed


def latest_checkpoint(out_dir: str | Path) -> Path | None:
    """Path of the newest complete checkpoint's ``.json`` in ``out_dir`` (or ``None``)."""
    ptr = Path(out_dir) / CKPT_DIR / LATEST
    if not ptr.exists():
        return None
    try:
        data = json.loads(ptr.read_text(encoding="utf-8"))
        return ptr.parent / data["meta"]
    except (ValueError, KeyError, TypeError) as exc:
        raise CheckpointError(f"{ptr}: corrupt checkpoint pointer ({exc})") from None


def load_checkpoint(path: str | Path) -> Checkpoint:
    """Load a checkpoint from its ``.json`` or ``.safetensors`` (``TrainResult.checkpoint``),
    from a run folder or its ``checkpoints/`` folder or ``latest.json`` (the latest one),
    verifying the format and the sha256 of the tensors file. Raises :class:`CheckpointError`."""
    path = Path(path)
    if path.suffix == ".safetensors":       # the tensors of step-N: its metadata sits beside it
        path = path.with_suffix(".json")
    elif path.name == LATEST:
        path = path.parent.parent
    elif path.is_dir() and path.name == CKPT_DIR and not (path / CKPT_DIR).exists():
        path = path.parent
    if path.is_dir() or path.suffix != ".json":
        found = latest_checkpoint(path)
        if found is None:
            raise CheckpointError(f"{path}: no checkpoint ({CKPT_DIR}/{LATEST} missing)")
        path = found
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CheckpointError(f"{path}: checkpoint metadata missing") from None
    except ValueError as exc:
        raise CheckpointError(f"{path}: corrupt checkpoint metadata ({exc})") from None
    if not isinstance(meta, dict):
        raise CheckpointError(f"{path}: checkpoint metadata is not a JSON object")
    if meta.get("format") != FORMAT:
        raise CheckpointError(f"{path}: field 'format' is {meta.get('format')!r}, expected {FORMAT!r}")
    for key, typ in (("step", int), ("tensors_file", str), ("tensors_bytes", int), ("tensors_sha256", str)):
        if not isinstance(meta.get(key), typ) or isinstance(meta.get(key), bool):
            raise CheckpointError(f"{path}: field {key!r} is {meta.get(key)!r}, expected {typ.__name__}")
    tpath = path.parent / meta["tensors_file"]
    try:
        blob = tpath.read_bytes()
    except FileNotFoundError:
        raise CheckpointError(f"{tpath}: checkpoint tensors missing") from None
    if len(blob) != meta["tensors_bytes"] or hashlib.sha256(blob).hexdigest() != meta["tensors_sha256"]:
        raise CheckpointError(
            f"{tpath}: truncated or corrupt ({len(blob)} bytes, expected {meta['tensors_bytes']}; "
            "sha256 mismatch)")
    try:
        tensors = st_load(blob)
    except Exception as exc:  # safetensors raises its own error type
        raise CheckpointError(f"{tpath}: unreadable safetensors ({exc})") from None
    return Checkpoint(step=int(meta["step"]), tensors=tensors, meta=meta, path=path)


# -- optimizer state <-> flat tensors + JSON ---------------------------------------------

def pack_optimizer(optimizer: torch.optim.Optimizer, prefix: str = "optim/"
                   ) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Split ``optimizer.state_dict()`` into tensors (``optim/<i>/<key>``: Adam's
    ``exp_avg``, ``exp_avg_sq`` and ``step``) and JSON (param groups, scalar state)."""
    sd = optimizer.state_dict()
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for idx, st in sd["state"].items():
        for key, value in st.items():
            if isinstance(value, torch.Tensor):
                tensors[f"{prefix}{idx}/{key}"] = value
            else:
                scalars.setdefault(str(idx), {})[key] = value
    groups = []
    for g in sd["param_groups"]:
        groups.append({k: (list(v) if isinstance(v, tuple) else v) for k, v in g.items()})
    return tensors, {"param_groups": groups, "scalar_state": scalars}


def regroup_optimizer(tensors: Mapping[str, torch.Tensor], meta: Mapping[str, Any],
                      saved_groups: list[list[str]], groups: list[list[str]],
                      param_groups_now: list[Mapping[str, Any]], prefix: str = "optim/"
                      ) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """A packed optimizer state (:func:`pack_optimizer`) whose parameters were grouped as
    ``saved_groups`` (parameter names per param group, in order), re-indexed for an optimizer
    grouped as ``groups`` whose hyper-parameters are ``param_groups_now`` (its
    ``state_dict()["param_groups"]``). Each parameter keeps its own state (moments, step);
    the hyper-parameters are the current optimizer's. Raises :class:`CheckpointError` when
    the two groupings do not hold the same parameters."""
    old = [n for g in saved_groups for n in g]
    new = [n for g in groups for n in g]
    if sorted(old) != sorted(new) or len(set(old)) != len(old):
        raise CheckpointError("optimizer parameters differ from the checkpoint's (cannot regroup)")
    where = {n: j for j, n in enumerate(new)}
    out: dict[str, torch.Tensor] = {}
    for key, value in tensors.items():
        if key.startswith(prefix):
            idx, name = key[len(prefix):].split("/", 1)
            out[f"{prefix}{where[old[int(idx)]]}/{name}"] = value
        else:
            out[key] = value
    scalars = {str(where[old[int(i)]]): st for i, st in meta.get("scalar_state", {}).items()}
    pg = [{k: (list(v) if isinstance(v, tuple) else v) for k, v in g.items()} for g in param_groups_now]
    return out, {**meta, "param_groups": pg, "scalar_state": scalars}


#: an optimizer's implementation switches, kept from the optimizer being restored into
_IMPL_FLAGS = ("fused", "foreach", "capturable", "differentiable")


def unpack_optimizer(optimizer: torch.optim.Optimizer, tensors: Mapping[str, torch.Tensor],
                     meta: Mapping[str, Any], prefix: str = "optim/") -> None:
    """Inverse of :func:`pack_optimizer`: load the state into ``optimizer`` exactly."""
    state: dict[int, dict[str, Any]] = {}
    for key, value in tensors.items():
        if not key.startswith(prefix):
            continue
        idx, name = key[len(prefix):].split("/", 1)
        state.setdefault(int(idx), {})[name] = value.clone()
    for idx, st in meta.get("scalar_state", {}).items():
        state.setdefault(int(idx), {}).update(st)
    current = optimizer.state_dict()["param_groups"]
    groups = []
    saved = meta["param_groups"]
    if len(saved) != len(current):
        raise CheckpointError(f"optimizer has {len(current)} param groups, checkpoint {len(saved)}")
    for g_now, g_saved in zip(current, saved):
        if list(g_now["params"]) != list(g_saved["params"]):
            raise CheckpointError("optimizer parameter layout differs from the checkpoint")
        g = dict(g_saved)
        if "betas" in g:
            g["betas"] = tuple(g["betas"])
        # how the step is computed is this session's choice (a fused Adam may have fallen back
        # to foreach here): the hyper-parameters come from the checkpoint, not these flags
        for flag in _IMPL_FLAGS:
            if flag in g_now:
                g[flag] = g_now[flag]
            else:
                g.pop(flag, None)
        groups.append(g)
    optimizer.load_state_dict({"state": state, "param_groups": groups})
