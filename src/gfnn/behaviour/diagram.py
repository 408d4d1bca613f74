"""Diagram export of behaviour machines: Mermaid ``stateDiagram-v2`` and Graphviz DOT.

The sword fighting machine exported here is fig. 5-5 of the thesis (§5.5.1). With a live
``trace`` (``Behaviour.trace``) and ``active`` state, the diagram highlights where the
character is now, which states it has visited and how often each transition was taken;
the last transition taken is drawn in red in DOT.
"""

from __future__ import annotations

from collections import Counter
from typing import Iterable, Mapping

from gfnn.behaviour.engine import TraceEntry
from gfnn.behaviour.expr import Expr
from gfnn.behaviour.machine import Machine, Transition

__all__ = ["to_mermaid", "to_dot", "edge_label"]


def _num(v, params: Mapping[str, float] | None) -> str:
    if isinstance(v, Expr):
        if params is not None and v.constant:
            from gfnn.behaviour.expr import Scope

            return f"{v.source} = {float(v.evaluate(Scope(dict(params), {}, {}))):g}"
        return v.source
    return f"{float(v):g}"


def edge_label(t: Transition, params: Mapping[str, float] | None = None) -> str:
    """Human label of a transition: trigger, guard, probability."""
    parts = []
    if t.trigger == "event":
        parts.append(t.label or t.event or "")
    elif t.trigger == "timer":
        tm = t.timer
        desc = tm.describe() if tm else "timer"
        if tm is not None and tm.kind == "exponential":
            desc = f"Exp(rate {_num(tm.rate, params)})"
        elif tm is not None and tm.kind == "uniform":
            desc = f"U[{_num(tm.low, params)}, {_num(tm.high, params)}] s"
        elif tm is not None:
            desc = f"after {_num(tm.low, params)} s"
        parts.append(f"{t.label} {desc}" if t.label and t.label != "timer" else desc)
    elif t.label:
        parts.append(t.label)
    if t.guard is not None:
        parts.append(f"[{t.guard.source}]")
    if not (isinstance(t.probability, float) and t.probability == 1.0):
        pv = _num(t.probability, params)
        parts.append(f"with p = {pv}" if not isinstance(t.probability, Expr) else f"with {pv}")
    return " ".join(p for p in parts if p)


def _counts(trace: Iterable[TraceEntry] | None) -> tuple[Counter, set[str], str | None]:
    c: Counter = Counter()
    visited: set[str] = set()
    last = None
    for e in trace or ():
        if not e.taken:
            continue
        visited.add(e.target)
        if e.transition:
            c[e.transition] += 1
            last = e.transition
    return c, visited, last


def _mermaid_text(s: str) -> str:
    # characters with a meaning in Mermaid transition labels
    return s.replace(":", " -").replace(";", ",").replace("#", "").replace('"', "'")


def to_mermaid(
    machine: Machine,
    *,
    active: str | None = None,
    trace: Iterable[TraceEntry] | None = None,
    params: Mapping[str, float] | None = None,
    direction: str = "LR",
) -> str:
    """Mermaid ``stateDiagram-v2`` source. ``active`` gets class ``active``, visited ``visited``."""
    counts, visited, _ = _counts(trace)
    lines = ["stateDiagram-v2", f"    direction {direction}"]
    for s in machine.states.values():
        lines.append(f'    state "{_mermaid_text(s.label)}" as {s.name}')
    lines.append(f"    [*] --> {machine.initial} : Start")
    for t in machine.transitions():
        lab = _mermaid_text(edge_label(t, params))
        if counts.get(t.key):
            lab += f" (x{counts[t.key]})"
        lines.append(f"    {t.source} --> {t.target}" + (f" : {lab}" if lab else ""))
    for s in machine.states.values():
        if s.terminal:
            lines.append(f"    {s.name} --> [*]")
    lines.append("    classDef active fill:#f96,stroke:#c30,stroke-width:3px")
    lines.append("    classDef visited fill:#fde8d0")
    vis = sorted(v for v in visited if v != active and v in machine.states)
    if vis:
        lines.append(f"    class {','.join(vis)} visited")
    if active is not None:
        if active not in machine.states:
            raise ValueError(f"unknown active state {active!r}")
        lines.append(f"    class {active} active")
    return "\n".join(lines) + "\n"


def _dot_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def to_dot(
    machine: Machine,
    *,
    active: str | None = None,
    trace: Iterable[TraceEntry] | None = None,
    params: Mapping[str, float] | None = None,
) -> str:
    """Graphviz DOT source; active state filled orange, visited pale, last edge red."""
    if active is not None and active not in machine.states:
        raise ValueError(f"unknown active state {active!r}")
    counts, visited, last = _counts(trace)
    out = [
        f"digraph {_dot_str(machine.name)} {{",
        "  rankdir=LR;",
        '  node [shape=box, style="rounded,filled", fillcolor=white, fontname="Helvetica"];',
        '  edge [fontname="Helvetica", fontsize=10];',
        '  __start [shape=circle, label="", width=0.2, style=filled, fillcolor=black];',
    ]
    for s in machine.states.values():
        attrs = [f"label={_dot_str(s.label)}"]
        if s.name == active:
            attrs += ['fillcolor="#ff9966"', "penwidth=3"]
        elif s.name in visited:
            attrs.append('fillcolor="#fde8d0"')
        if s.terminal:
            attrs.append("peripheries=2")
        out.append(f"  {s.name} [{', '.join(attrs)}];")
    out.append(f'  __start -> {machine.initial} [label="Start"];')
    for t in machine.transitions():
        lab = edge_label(t, params)
        n = counts.get(t.key, 0)
        if n:
            lab += f" (x{n})"
        attrs = [f"label={_dot_str(lab)}"]
        if t.trigger == "always":
            attrs.append("style=dashed")
        if n:
            attrs.append(f"penwidth={1 + min(4.0, n ** 0.5 / 3):.2f}")
        if t.key == last:
            attrs.append("color=red")
        out.append(f"  {t.source} -> {t.target} [{', '.join(attrs)}];")
    out.append("}")
    return "\n".join(out) + "\n"
