"""A tiny, safe expression language for guards, probabilities, rates and action fields.

Designers write expressions as strings in the machine file (§5.5: the planner is a
transparent, designer-owned description). They are parsed with :mod:`ast` and evaluated by
walking a whitelisted subset of nodes; nothing is ever passed to ``eval``.

Grammar (Python syntax, restricted):

* literals: numbers, strings, ``True``/``False``, lists/tuples of literals;
* names: machine parameters (``lambda_A``, ``p_C``), named sets (``STRIKES`` and the
  machine's ``[sets]``), ``event.<field>`` (payload of the event that triggered the
  current reaction; ``event.name`` is its name) and ``var.<name>`` (machine variables);
* operators: ``and or not``, comparisons ``== != < <= > >= in not in``, ``+ - * /``, unary ``-``;
* calls: ``mirror(d)``, ``to_character_frame(d)``, ``to_player_frame(d)``,
  ``counter(d)`` (= mirror, refuses "none"), ``choice(seq)`` (uniform, seeded), ``random()``
  (U(0, 1)), ``uniform(a, b)``, ``min``, ``max``, ``abs``, and the machine's ``[maps]``
  tables called like functions (``my_map(event.label)``).
"""

from __future__ import annotations

import ast
import operator
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from gfnn.behaviour import directions as _dirs

__all__ = ["Expr", "ExprError", "compile_expr", "Scope"]


class ExprError(ValueError):
    """An expression that does not parse, names something unknown, or fails at runtime."""


_CMP: dict[type, Callable[[Any, Any], bool]] = {
    ast.Eq: operator.eq,
    ast.NotEq: operator.ne,
    ast.Lt: operator.lt,
    ast.LtE: operator.le,
    ast.Gt: operator.gt,
    ast.GtE: operator.ge,
    ast.In: lambda a, b: a in b,
    ast.NotIn: lambda a, b: a not in b,
}
_BIN: dict[type, Callable[[Any, Any], Any]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
}

#: Functions that need the random generator (called as f(rng, *args)).
_RANDOM_FUNCS = {"choice", "random", "uniform"}
_PURE_FUNCS: dict[str, Callable[..., Any]] = {
    "mirror": _dirs.mirror,
    "to_character_frame": _dirs.to_character_frame,
    "to_player_frame": _dirs.to_player_frame,
    "counter": _dirs.counter_direction,
    "min": min,
    "max": max,
    "abs": abs,
}
BUILTIN_FUNCS = frozenset(_PURE_FUNCS) | _RANDOM_FUNCS
BUILTIN_SETS: dict[str, tuple[str, ...]] = {
    "STRIKES": _dirs.STRIKES,
    "LABELS": _dirs.LABELS,
}


@dataclass
class Scope:
    """What an expression may see at evaluation time."""

    params: dict[str, float]
    sets: dict[str, tuple]
    maps: dict[str, dict]
    event: dict[str, Any] | None = None
    var: dict[str, Any] = field(default_factory=dict)
    rng: np.random.Generator | None = None


@dataclass(frozen=True)
class Expr:
    """A compiled expression: its source, the names it uses, and whether it is constant."""

    source: str
    tree: ast.AST = field(compare=False, repr=False)
    params: frozenset[str]
    event_fields: frozenset[str]
    var_names: frozenset[str]
    random: bool

    @property
    def constant(self) -> bool:
        """True when the value depends only on parameters (checkable at load time)."""
        return not self.event_fields and not self.var_names and not self.random

    def evaluate(self, scope: Scope) -> Any:
        try:
            return _eval(self.tree, scope)
        except ExprError:
            raise
        except Exception as exc:  # a type error etc. inside the designer's expression
            raise ExprError(f"expression {self.source!r} failed: {exc}") from exc


def compile_expr(
    source: str,
    *,
    params: set[str] | frozenset[str],
    sets: set[str] | frozenset[str] = frozenset(),
    maps: set[str] | frozenset[str] = frozenset(),
) -> Expr:
    """Parse ``source`` and check every name against the machine; raises :class:`ExprError`."""
    try:
        tree = ast.parse(source.strip(), mode="eval")
    except SyntaxError as exc:
        raise ExprError(f"cannot parse expression {source!r}: {exc.msg}") from None
    used_params: set[str] = set()
    ev: set[str] = set()
    vs: set[str] = set()
    rnd = False
    all_sets = set(sets) | set(BUILTIN_SETS)
    for node in ast.walk(tree):
        if isinstance(
            node,
            (
                ast.Expression, ast.Constant, ast.Load, ast.List, ast.Tuple, ast.Compare,
                ast.BoolOp, ast.And, ast.Or, ast.UnaryOp, ast.Not, ast.USub, ast.BinOp,
                *_CMP, *_BIN,
            ),
        ):
            continue
        if isinstance(node, ast.Attribute):
            if not isinstance(node.value, ast.Name) or node.value.id not in ("event", "var"):
                raise ExprError(
                    f"in {source!r}: only event.<field> and var.<name> may use a dot"
                )
            (ev if node.value.id == "event" else vs).add(node.attr)
            continue
        if isinstance(node, ast.Name):
            continue  # checked below with context
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name) or node.keywords:
                raise ExprError(f"in {source!r}: only plain calls f(a, b) are allowed")
            fn = node.func.id
            if fn not in BUILTIN_FUNCS and fn not in maps:
                raise ExprError(
                    f"in {source!r}: unknown function {fn!r} (known: "
                    + ", ".join(sorted(BUILTIN_FUNCS | set(maps))) + ")"
                )
            rnd = rnd or fn in _RANDOM_FUNCS
            continue
        raise ExprError(f"in {source!r}: {type(node).__name__} is not allowed")
    # names: resolve the ones not used as call targets or attribute bases
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            skip.add(id(node.func))
        elif isinstance(node, ast.Attribute):
            skip.add(id(node.value))
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and id(node) not in skip:
            if node.id in params:
                used_params.add(node.id)
            elif node.id in all_sets:
                pass
            elif node.id in ("event", "var"):
                raise ExprError(f"in {source!r}: write event.<field> or var.<name>")
            else:
                raise ExprError(
                    f"in {source!r}: unknown name {node.id!r} (not a parameter or set; "
                    f"parameters: {', '.join(sorted(params)) or 'none'})"
                )
    return Expr(
        source=source,
        tree=tree,
        params=frozenset(used_params),
        event_fields=frozenset(ev),
        var_names=frozenset(vs),
        random=rnd,
    )


def _eval(node: ast.AST, s: Scope) -> Any:  # noqa: C901 - a flat dispatcher reads best
    if isinstance(node, ast.Expression):
        return _eval(node.body, s)
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, (ast.List, ast.Tuple)):
        return tuple(_eval(e, s) for e in node.elts)
    if isinstance(node, ast.Name):
        if node.id in s.params:
            return s.params[node.id]
        if node.id in s.sets:
            return s.sets[node.id]
        if node.id in BUILTIN_SETS:
            return BUILTIN_SETS[node.id]
        raise ExprError(f"unknown name {node.id!r}")
    if isinstance(node, ast.Attribute):
        base = node.value.id  # type: ignore[attr-defined]
        if base == "event":
            if s.event is None or node.attr not in s.event:
                have = sorted(s.event) if s.event else []
                raise ExprError(
                    f"event.{node.attr} is not in the triggering event's payload {have}"
                )
            return s.event[node.attr]
        if node.attr not in s.var:
            raise ExprError(f"var.{node.attr} is not a machine variable")
        return s.var[node.attr]
    if isinstance(node, ast.BoolOp):
        if isinstance(node.op, ast.And):
            out: Any = True
            for v in node.values:
                out = _eval(v, s)
                if not out:
                    return out
            return out
        out = False
        for v in node.values:
            out = _eval(v, s)
            if out:
                return out
        return out
    if isinstance(node, ast.UnaryOp):
        v = _eval(node.operand, s)
        return (not v) if isinstance(node.op, ast.Not) else -v
    if isinstance(node, ast.BinOp):
        return _BIN[type(node.op)](_eval(node.left, s), _eval(node.right, s))
    if isinstance(node, ast.Compare):
        left = _eval(node.left, s)
        for op, comp in zip(node.ops, node.comparators):
            right = _eval(comp, s)
            if not _CMP[type(op)](left, right):
                return False
            left = right
        return True
    if isinstance(node, ast.Call):
        fn = node.func.id  # type: ignore[attr-defined]
        args = [_eval(a, s) for a in node.args]
        if fn in s.maps:
            if len(args) != 1:
                raise ExprError(f"map {fn}() takes one argument")
            table = s.maps[fn]
            if args[0] not in table:
                raise ExprError(f"map {fn}() has no entry for {args[0]!r}")
            return table[args[0]]
        if fn in _PURE_FUNCS:
            return _PURE_FUNCS[fn](*args)
        if s.rng is None:
            raise ExprError(f"{fn}() needs the behaviour's random generator")
        if fn == "random":
            return float(s.rng.random())
        if fn == "uniform":
            a, b = args
            return float(a + (b - a) * s.rng.random())
        (seq,) = args
        seq = tuple(seq)
        if not seq:
            raise ExprError("choice() of an empty sequence")
        return seq[int(s.rng.integers(len(seq)))]
    raise ExprError(f"cannot evaluate {type(node).__name__}")
