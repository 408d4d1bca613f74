"""Feature layouts: the columns of an input or output vector, declared once as named blocks.

The PFNN and MANN reference code address features through magic slices such as
``15*(nbones-1)+6``. Here a layout is declared once as an ordered list of ``(name, size)``
blocks; offsets, slices, per-column names, pooled normalisation groups (thesis §2.6 / PFNN:
one std per block), plots and engine exports are all derived from it.

    >>> lay = FeatureLayout([("trajectory_pos", 24), ("joint_pos", 3 * 21)])
    >>> lay.size, lay.slice("joint_pos")
    (87, slice(24, 87, None))
    >>> lay.block(x, "joint_pos").shape          # x (B, 87) -> (B, 63)

A layout is JSON-serialisable (:meth:`to_json` / :meth:`from_json`) and travels inside
model files and export manifests. Pure Python + numpy; no torch.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_.:/-]*$")


@dataclass(frozen=True)
class Block:
    """One named block of consecutive columns ``[offset, offset + size)``."""

    name: str
    size: int
    offset: int

    @property
    def stop(self) -> int:
        return self.offset + self.size

    @property
    def slice(self) -> slice:
        return slice(self.offset, self.stop)


class FeatureLayout:
    """An ordered sequence of named feature blocks.

    ``blocks``: iterable of ``(name, size)`` pairs (or :class:`Block`). Names must be unique
    identifiers (letters, digits, ``_ . : / -``); sizes positive integers.
    """

    def __init__(self, blocks: Iterable[tuple[str, int] | Block]):
        out: list[Block] = []
        seen: set[str] = set()
        off = 0
        for i, b in enumerate(blocks):
            if isinstance(b, Block):
                name, size = b.name, b.size
            else:
                try:
                    name, size = b
                except (TypeError, ValueError):
                    raise ValueError(f"layout block {i} must be a (name, size) pair, got {b!r}") from None
            if not isinstance(name, str) or not _NAME.match(name):
                raise ValueError(f"layout block {i}: invalid name {name!r}")
            if name in seen:
                raise ValueError(f"layout block {i}: duplicate name {name!r}")
            if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or int(size) < 1:
                raise ValueError(f"layout block {i} ({name!r}): size must be a positive integer, got {size!r}")
            seen.add(name)
            out.append(Block(name, int(size), off))
            off += int(size)
        self._blocks = tuple(out)
        self._by_name = {b.name: b for b in out}
        self.size = off

    # -- construction -------------------------------------------------------------
    @classmethod
    def flat(cls, size: int, name: str = "x") -> FeatureLayout:
        """A layout of one anonymous block (what a model without a declared layout gets)."""
        return cls([(name, int(size))])

    @classmethod
    def from_dict(cls, d: dict) -> FeatureLayout:
        try:
            blocks = d["blocks"]
            return cls((str(b["name"]), b["size"]) for b in blocks)   # the constructor checks the size
        except (KeyError, TypeError) as exc:
            raise ValueError(f"feature layout: malformed dict ({exc!r}); expected "
                             "{'blocks': [{'name': str, 'size': int}, ...]}") from None

    def to_dict(self) -> dict:
        return {"blocks": [{"name": b.name, "size": b.size} for b in self._blocks], "size": self.size}

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    @classmethod
    def from_json(cls, text: str) -> FeatureLayout:
        return cls.from_dict(json.loads(text))

    # -- queries ------------------------------------------------------------------
    @property
    def blocks(self) -> tuple[Block, ...]:
        return self._blocks

    @property
    def block_names(self) -> list[str]:
        return [b.name for b in self._blocks]

    def __len__(self) -> int:
        return len(self._blocks)

    def __iter__(self):
        return iter(self._blocks)

    def __contains__(self, name: str) -> bool:
        return name in self._by_name

    def __getitem__(self, name: str) -> Block:
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f"feature layout has no block {name!r}; blocks: {self.block_names}") from None

    def __eq__(self, other) -> bool:
        return isinstance(other, FeatureLayout) and self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(tuple((b.name, b.size) for b in self._blocks))

    def __repr__(self) -> str:
        inner = ", ".join(f"{b.name}:{b.size}" for b in self._blocks)
        return f"FeatureLayout({inner}; size={self.size})"

    def offset(self, name: str) -> int:
        return self[name].offset

    def slice(self, name: str) -> slice:
        return self[name].slice

    def indices(self, names: str | Sequence[str]) -> np.ndarray:
        """Column indices of one block or of several blocks (in the order given)."""
        if isinstance(names, str):
            names = [names]
        return np.concatenate([np.arange(self[n].offset, self[n].stop) for n in names]).astype(np.int64)

    def block(self, x, name: str):
        """The columns of block ``name`` of ``x`` (..., size): a view for numpy and torch."""
        if x.shape[-1] != self.size:
            raise ValueError(f"array has {x.shape[-1]} columns, the layout has {self.size}")
        return x[..., self[name].slice]

    def column_names(self) -> list[str]:
        """One name per column: ``block`` for size-1 blocks, ``block[i]`` otherwise."""
        out: list[str] = []
        for b in self._blocks:
            if b.size == 1:
                out.append(b.name)
            else:
                out.extend(f"{b.name}[{i}]" for i in range(b.size))
        return out

    def groups(self, pooled: Iterable[str] | bool = ()) -> np.ndarray:
        """Group id per column for pooled statistics.

        Columns of a block named in ``pooled`` (or of every block if ``pooled is True``)
        share one group; every other column is its own group. Shape (size,), int64.
        """
        if pooled is True:
            pooled = set(self.block_names)
        elif pooled is False:
            pooled = set()
        pooled = set(pooled)
        unknown = pooled - set(self.block_names)
        if unknown:
            raise KeyError(f"pooled blocks {sorted(unknown)} are not in the layout {self.block_names}")
        g = np.empty(self.size, dtype=np.int64)
        nxt = 0
        for b in self._blocks:
            if b.name in pooled:
                g[b.slice] = nxt
                nxt += 1
            else:
                g[b.slice] = np.arange(nxt, nxt + b.size)
                nxt += b.size
        return g
