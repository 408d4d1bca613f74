"""Typed training configuration (thesis app. A; settings of §4.4 and §5.6.5).

:class:`TrainConfig` holds every knob of :func:`gfnn.train.train`. It is a frozen dataclass
that loads from a TOML table (``[train]`` by default) and maps CLI overrides onto itself
(:func:`resolve_config`), so every application shares one vocabulary:

* ``lr``, ``betas``, ``eps``: Adam (eq. A.3; the thesis prints ``sqrt(v_hat) - eps`` where
  Kingma and Ba add eps; we use PyTorch's Adam, i.e. ``+ eps``).
* ``l2``, ``l2_reading``, ``l2_biases``: the L2 term of eq. A.10 (see ``docs/training.md``
  for why ``l2_reading = "mean"`` is the default reading of the thesis's lambda = 1 and 100).
* ``batch_size``, ``steps``, ``sampling``, ``seed``: random batches (§4.4: 32 per step).
* ``grid_smoothness``: ``lambda_s`` of a penalty on neighbouring experts' weight differences
  (ours, not the thesis's; GFNN only; :mod:`gfnn.nn.smooth`), 0 (off) by default.

Dropout is a property of the model (``GFNN(..., dropout=0.3)``); the trainer only switches
``train()`` / ``eval()``.
"""

from __future__ import annotations

import dataclasses
import math
import re
import sys
import warnings
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping, Sequence

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on 3.10 only
    import tomli as tomllib

from gfnn.fsutil import read_text

__all__ = ["TrainConfig", "ConfigError", "load_config", "resolve_config"]

L2_READINGS = ("mean", "sum")
SAMPLINGS = ("replacement", "permutation")
LOSSES = ("mse", "sse")


class ConfigError(ValueError):
    """A training configuration value is invalid; the message names file, line and field."""


@dataclass(frozen=True)
class TrainConfig:
    """Hyper-parameters and bookkeeping of one training run.

    Defaults follow §4.4 of the thesis where it gives values (Adam, batch 32) and are
    otherwise small enough for a CPU test. ``0`` disables the periodic actions
    (``grad_clip``, ``checkpoint_every``, ``val_every``, ``log_every``).
    """

    steps: int = 1000
    batch_size: int = 32
    lr: float = 1e-3
    betas: tuple[float, float] = (0.9, 0.999)
    eps: float = 1e-8
    fused: bool = True
    l2: float = 0.0
    l2_reading: str = "mean"
    l2_biases: bool = False
    grid_smoothness: float = 0.0
    loss: str = "mse"
    grad_clip: float = 0.0
    sampling: str = "replacement"
    seed: int = 0
    log_every: int = 50
    val_every: int = 500
    val_batch_size: int = 4096
    checkpoint_every: int = 1000
    keep_checkpoints: int = 2
    progress: bool = True
    tensorboard: bool = False
    num_threads: int = 0
    retain_memory: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "betas", tuple(float(b) for b in self.betas))
        problems = self.problems()
        if problems:
            name, msg = problems[0]
            raise ConfigError(f"TrainConfig.{name}: {msg}")

    # -- validation -------------------------------------------------------------------
    def problems(self) -> list[tuple[str, str]]:
        """All (field, message) pairs that make this configuration invalid."""
        out: list[tuple[str, str]] = []

        def need(cond: bool, name: str, msg: str) -> None:
            if not cond:
                out.append((name, msg))

        typed = _type_problems(self)
        if typed:   # the range checks below would compare strings or truncate 1.5 steps
            return typed
        need(self.steps >= 0, "steps", f"must be >= 0, got {self.steps}")
        need(self.batch_size >= 1, "batch_size", f"must be >= 1, got {self.batch_size}")
        need(self.lr > 0, "lr", f"must be > 0, got {self.lr}")
        need(len(self.betas) == 2 and all(0 <= b < 1 for b in self.betas), "betas",
             f"must be two values in [0, 1), got {self.betas}")
        need(self.eps > 0, "eps", f"must be > 0, got {self.eps}")
        need(self.l2 >= 0, "l2", f"must be >= 0, got {self.l2}")
        need(self.grid_smoothness >= 0, "grid_smoothness", f"must be >= 0 (0 = off), got {self.grid_smoothness}")
        need(self.l2_reading in L2_READINGS, "l2_reading",
             f"must be one of {L2_READINGS}, got {self.l2_reading!r}")
        need(self.loss in LOSSES, "loss", f"must be one of {LOSSES}, got {self.loss!r}")
        need(self.grad_clip >= 0, "grad_clip", f"must be >= 0 (0 = off), got {self.grad_clip}")
        need(self.sampling in SAMPLINGS, "sampling",
             f"must be one of {SAMPLINGS}, got {self.sampling!r}")
        for name in ("log_every", "val_every", "checkpoint_every", "num_threads"):
            need(getattr(self, name) >= 0, name, f"must be >= 0 (0 = off), got {getattr(self, name)}")
        need(self.val_batch_size >= 1, "val_batch_size", f"must be >= 1, got {self.val_batch_size}")
        need(self.keep_checkpoints >= 1, "keep_checkpoints",
             f"must be >= 1, got {self.keep_checkpoints}")
        return out

    # -- conversions ------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON/TOML-ready dict (tuples become lists)."""
        d = dataclasses.asdict(self)
        d["betas"] = list(self.betas)
        return d

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "<dict>",
                  text: str | None = None) -> "TrainConfig":
        """Build from a mapping; unknown keys and wrong types raise :class:`ConfigError`
        naming ``source``, the line (when ``text`` is the TOML source) and the field."""
        known = {f.name: f for f in fields(cls)}
        kwargs: dict[str, Any] = {}
        for key, value in data.items():
            where = _where(source, text, key)
            if key not in known:
                raise ConfigError(f"{where}: unknown training option {key!r}; "
                                  f"known: {', '.join(sorted(known))}")
            kwargs[key] = _coerce(known[key], value, where)
        try:
            cfg = cls(**kwargs)
        except ConfigError as exc:
            name = str(exc).split(":", 1)[0].removeprefix("TrainConfig.")
            raise ConfigError(f"{_where(source, text, name)}: {str(exc).split(':', 1)[1].strip()}") from None
        return cfg

    @classmethod
    def from_toml(cls, path: str | Path, section: str | None = "train") -> "TrainConfig":
        """Load from a TOML file; ``section`` names the table (``None``: the top level)."""
        return load_config(path, section)

    def replace(self, **changes: Any) -> "TrainConfig":
        """A copy with ``changes`` applied (validated)."""
        return self.from_dict({**self.to_dict(), **changes}, source="override")


def _type_problems(cfg: "TrainConfig") -> list[tuple[str, str]]:
    """Fields whose value is not of the declared kind (a whole number, a finite number,
    true/false, a string): what a direct ``TrainConfig(...)`` call could pass unchecked."""
    import numbers

    out = []
    for f in fields(cfg):
        v = getattr(cfg, f.name)
        kind = type(f.default) if f.default is not dataclasses.MISSING else None
        if kind is bool and not isinstance(v, bool):
            out.append((f.name, f"must be True or False, got {v!r}"))
        elif kind is int and (isinstance(v, bool) or not isinstance(v, numbers.Integral)):
            out.append((f.name, f"must be a whole number, got {v!r}"))
        elif kind is float and (isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v)):
            out.append((f.name, f"must be a finite number, got {v!r}"))
        elif kind is str and not isinstance(v, str):
            out.append((f.name, f"must be a string, got {v!r}"))
    return out


def _where(source: str, text: str | None, key: str) -> str:
    if text is not None:
        m = re.search(rf"^[ \t]*{re.escape(key)}[ \t]*=", text, flags=re.MULTILINE)   # \s would cross lines
        if m is None:   # a sub-table (``[train.sub]``, ``[[train.sub]]`` or ``sub.x = 1``) reads as the key ``sub``
            k = re.escape(key)
            m = re.search(rf"^[ \t]*(\[\[?[^\]\n]*\.[ \t]*{k}[ \t]*\]|{k}[ \t]*\.)", text, flags=re.MULTILINE)
        if m:
            line = text.count("\n", 0, m.start()) + 1
            return f"{source}:{line}: field {key!r}"
    return f"{source}: field {key!r}"


def _coerce(f: dataclasses.Field, value: Any, where: str) -> Any:
    """Check/convert a TOML or CLI value to the field's declared type."""
    default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
    kind = type(default)
    if kind is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "1", "0", "yes", "no"):
            return value.lower() in ("true", "1", "yes")
        raise ConfigError(f"{where}: expected true/false, got {value!r}")
    if kind is int:
        if isinstance(value, bool):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        if isinstance(value, int):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        if isinstance(value, str):
            try:
                return int(value.replace("_", ""))
            except ValueError:
                pass
        raise ConfigError(f"{where}: expected an integer, got {value!r}")
    if kind is float:
        if isinstance(value, bool):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        x = None
        if isinstance(value, (int, float)):
            x = float(value)
        elif isinstance(value, str):
            try:
                x = float(value)
            except ValueError:
                pass
        if x is not None and math.isfinite(x):
            return x
        raise ConfigError(f"{where}: expected a finite number, got {value!r}")
    if kind is str:
        if isinstance(value, str):
            return value
        raise ConfigError(f"{where}: expected a string, got {value!r}")
    if kind is tuple:
        if isinstance(value, str):
            value = [v for v in value.strip("()[] ").split(",") if v.strip()]
        if isinstance(value, (list, tuple)):
            try:
                return tuple(float(v) for v in value)
            except (TypeError, ValueError):
                pass
        raise ConfigError(f"{where}: expected a list of numbers, got {value!r}")
    if kind is dict:
        if isinstance(value, Mapping):
            return dict(value)
        raise ConfigError(f"{where}: expected a table, got {value!r}")
    return value  # pragma: no cover


def load_config(path: str | Path, section: str | None = "train") -> TrainConfig:
    """Read a :class:`TrainConfig` from TOML.

    With ``section="train"`` the file holds ``[train]`` (other tables, e.g. ``[model]``, are
    ignored); a missing table gives the defaults with a warning naming the file, and training
    options written above it (at the top level) are an error. Errors name the file, line and field.
    """
    path = Path(path)
    text = read_text(path, error=ConfigError)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None
    if section is not None:
        top, missing = data, False
        for part in section.split("."):
            missing = missing or part not in data
            data = data.get(part, {})
            if not isinstance(data, Mapping):
                raise ConfigError(f"{path}: [{section}] must be a table")
        known = {f.name for f in fields(TrainConfig)}
        stray = [k for k, v in top.items() if k in known and not isinstance(v, Mapping)]
        if stray:   # options above the table would otherwise be dropped without a word
            raise ConfigError(f"{_where(str(path), _only_table(text, None), stray[0])}: training options go in the "
                              f"[{section}] table "
                              f"(found {', '.join(repr(k) for k in stray)} outside it): add a [{section}] line above them")
        if missing:   # e.g. a model-only file passed as the training config
            warnings.warn(f"{path}: no [{section}] table: the training defaults are used", stacklevel=2)
        text = _only_table(text, section)   # a field's line is looked for in its own table
    return TrainConfig.from_dict(data, source=str(path), text=text)


def _only_table(text: str, section: str | None) -> str:
    """``text`` with every line outside the table ``[section]`` (``None``: the top level, above
    any table) blanked, so line numbers stay those of the file."""
    out, inside = [], section is None
    for line in text.split("\n"):
        m = re.match(r"^\s*\[+\s*([^\]]+?)\s*\]+", line)
        if m:
            name = m.group(1).strip()
            inside = section is not None and name == section
            child = section is not None and re.fullmatch(rf"{re.escape(section)}\s*\.\s*[^.]+", name)
            out.append(line if child else "")   # kept: ``[train.sub]`` is the field ``sub`` of [train]
            continue
        out.append(line if inside else "")
    return "\n".join(out)


def resolve_config(base: TrainConfig | str | Path | None = None,
                   overrides: Sequence[str] = (), **named: Any) -> TrainConfig:
    """Combine a base config, ``key=value`` strings and named overrides (CLI helper).

    ``base`` is a config, a TOML path (``[train]`` table) or ``None`` (defaults).
    ``overrides`` are ``"lr=1e-4"``-style strings (e.g. repeated ``--set`` options); named
    overrides whose value is ``None`` are ignored, so a CLI can pass its optional
    ``--steps``/``--seed``/``--batch-size`` straight through::

        cfg = resolve_config(config_path, set_options, steps=steps, seed=seed)
        train(model, data, cfg, out_dir=out, resume=resume)
    """
    if base is None:
        cfg = TrainConfig()
    elif isinstance(base, TrainConfig):
        cfg = base
    else:
        cfg = load_config(base)
    changes: dict[str, Any] = {}
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r}: expected key=value")
        key, value = item.split("=", 1)
        changes[key.strip().replace("-", "_")] = value.strip()
    changes.update({k: v for k, v in named.items() if v is not None})
    if not changes:
        return cfg
    return TrainConfig.from_dict({**cfg.to_dict(), **changes}, source="override")
