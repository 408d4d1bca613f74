"""Behaviour machines as data: schema, loading (TOML or JSON) and validation (thesis §5.5).

A machine is the designer's "completely abstract description of the character behaviour"
(§5.5): states, the events that move between them, timers (eq. 5.9), probabilities
(p_C, p_D of §5.5.2), guards and the *expressions* each state asks the animation module to
perform. This module only describes and checks; :mod:`gfnn.behaviour.engine` runs it.

File layout (see ``docs/behaviour.md`` for the designer's guide)::

    [machine]     name, description, initial
    [parameters]  name = number            (defaults; referenced by name in expressions)
    [presets.X]   name = number            (overrides of some parameters)
    [variables]   name = initial value     (memory, written by `set` actions)
    [sets]        name = [values]          (named lists for choice(...) and `in`)
    [maps.X]      key = value              (lookup tables called like functions: X(key))
    [events.E]    label, description, fields = {field = type}
    [states.S]    label, description, terminal, on_enter = [...], on_exit = [...]
    [[states.S.transitions]]
                  to, label, one trigger of: on = "E" | timer = {...} | always = true,
                  guard = "expr", probability = number | "expr", actions = [...]

Timers (armed on entering the state, see the engine for exactness):
``{exponential = RATE}`` (eq. 5.9, RATE in events per second; 0 means never),
``{uniform = [LOW, HIGH]}`` seconds, ``{after = SECONDS}``. Numbers or parameter names.

Actions are tables. ``{set = {name = value}}`` writes variables; any other table is an
*expression* emitted for the animation module, e.g. ``{type = "attack", direction =
"=choice(STRIKES)"}``. A string value starting with ``=`` is an expression (see
:mod:`gfnn.behaviour.expr`); anything else is a literal.

Errors are :class:`MachineError` (a ``ValueError``) listing every problem found, each one
naming the file, its line when it can be located, and the field path
(``states.Defending.transitions[1].probability``).
"""

from __future__ import annotations

import json
import math
import re
import tomllib
import warnings
from collections import deque
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from gfnn.behaviour.expr import BUILTIN_SETS, Expr, ExprError, compile_expr
from gfnn.fsutil import read_text

__all__ = [
    "Action",
    "EventSpec",
    "Machine",
    "MachineError",
    "MachineWarning",
    "State",
    "TimerSpec",
    "Transition",
    "builtin_machines",
    "load_machine",
    "machine_from_dict",
]

FIELD_TYPES = ("direction", "float", "unit", "string", "bool", "int")


class MachineError(ValueError):
    """A machine file that cannot be used; ``problems`` lists (where, message) pairs."""

    def __init__(self, source: str, problems: list[tuple[str, str]]):
        self.source = source
        self.problems = problems
        lines = [f"{source}: {w}: {m}" if w else f"{source}: {m}" for w, m in problems]
        super().__init__(
            f"{len(problems)} problem(s) in behaviour machine {source}:\n  " + "\n  ".join(lines)
        )


class MachineWarning(UserWarning):
    """Legal but suspicious (a state with no way out that is not marked terminal)."""


# --------------------------------------------------------------------------- schema


Value = Any  # a literal or an Expr


@dataclass(frozen=True)
class TimerSpec:
    """``exponential`` (rate), ``uniform`` (low, high) or ``after`` (low) in seconds."""

    kind: str
    rate: Expr | float | None = None
    low: Expr | float | None = None
    high: Expr | float | None = None

    def describe(self) -> str:
        def s(v: Any) -> str:
            return v.source if isinstance(v, Expr) else f"{v:g}"

        if self.kind == "exponential":
            return f"Exp(rate={s(self.rate)})"
        if self.kind == "uniform":
            return f"U[{s(self.low)}, {s(self.high)}] s"
        return f"after {s(self.low)} s"


@dataclass(frozen=True)
class Action:
    """``kind`` is "emit" (an expression for the animation module) or "set" (variables)."""

    kind: str
    fields: Mapping[str, Value]


@dataclass(frozen=True)
class Transition:
    source: str
    target: str
    trigger: str  # "event" | "timer" | "always"
    index: int  # position within the source state's list
    event: str | None = None
    timer: TimerSpec | None = None
    guard: Expr | None = None
    probability: Expr | float = 1.0
    actions: tuple[Action, ...] = ()
    label: str = ""

    @property
    def where(self) -> str:
        return f"states.{self.source}.transitions[{self.index}]"

    @property
    def key(self) -> str:
        """Stable id used in traces and statistics: ``Source->Target#index``."""
        return f"{self.source}->{self.target}#{self.index}"


@dataclass(frozen=True)
class State:
    name: str
    label: str
    transitions: tuple[Transition, ...] = ()
    on_enter: tuple[Action, ...] = ()
    on_exit: tuple[Action, ...] = ()
    terminal: bool = False
    description: str = ""


@dataclass(frozen=True)
class EventSpec:
    name: str
    label: str
    fields: Mapping[str, Any] = field(default_factory=dict)  # field -> type or list of choices
    description: str = ""


@dataclass(frozen=True)
class Machine:
    """A validated behaviour machine (immutable). Build with :func:`load_machine`."""

    name: str
    source: str
    initial: str
    states: Mapping[str, State]
    events: Mapping[str, EventSpec]
    parameters: Mapping[str, float]
    presets: Mapping[str, Mapping[str, float]]
    variables: Mapping[str, Any]
    sets: Mapping[str, tuple]
    maps: Mapping[str, Mapping[str, Any]]
    description: str = ""
    warnings: tuple[str, ...] = ()

    def transitions(self) -> list[Transition]:
        return [t for s in self.states.values() for t in s.transitions]

    @property
    def label(self) -> str:
        """What names this machine to ``--machine``: a shipped machine's name, else its file."""
        shipped = _builtin_path(self.name)
        return self.name if shipped is not None and str(shipped) == self.source else self.source

    def resolve_parameters(
        self, preset: str | None = None, overrides: Mapping[str, float] | None = None
    ) -> dict[str, float]:
        """Defaults, then ``presets[preset]``, then ``overrides``; range-checked.

        Raises ``ValueError`` naming the parameter and the transition that uses it when a
        probability leaves [0, 1] or a rate/time is negative.
        """
        params = dict(self.parameters)
        label = "defaults"
        if preset is not None:
            if preset not in self.presets:
                raise ValueError(
                    f"{self.source}: unknown preset {preset!r} (known: "
                    f"{', '.join(sorted(self.presets)) or 'none'})"
                )
            params.update(self.presets[preset])
            label = f"preset {preset}"
        for k, v in (overrides or {}).items():
            if k not in params:
                raise ValueError(
                    f"{self.source}: unknown parameter {k!r} (known: {', '.join(sorted(params))})"
                )
            params[k] = float(v)
            label += f" + {k}={v}"
        problems = _check_ranges(self, params, label)
        if problems:
            raise MachineError(self.source, problems)
        return params


# --------------------------------------------------------------------------- loading


def builtin_machines() -> list[str]:
    """Names of the machines shipped in ``gfnn/behaviour/machines/``."""
    folder = resources.files("gfnn.behaviour") / "machines"
    return sorted(
        p.name.rsplit(".", 1)[0] for p in folder.iterdir() if p.name.endswith((".toml", ".json"))
    )


def _builtin_path(name: str) -> Path | None:
    folder = resources.files("gfnn.behaviour") / "machines"
    for ext in (".toml", ".json"):
        p = folder / f"{name}{ext}"
        if p.is_file():
            return Path(str(p))
    return None


def load_machine(path_or_name: str | Path) -> Machine:
    """Load and validate a machine from a ``.toml``/``.json`` file or a shipped name.

    Warnings (state with no way out) are issued as :class:`MachineWarning` and kept in
    ``Machine.warnings``.
    """
    p = Path(path_or_name)
    if not p.suffix and not p.exists():
        bp = _builtin_path(str(path_or_name))
        if bp is None:
            raise FileNotFoundError(
                f"no behaviour machine {str(path_or_name)!r}: not a file and not a shipped "
                f"machine ({', '.join(builtin_machines())})"
            )
        p = bp
    source = str(p)
    text = read_text(p, error=lambda msg: MachineError(source, [("", msg.removeprefix(f"{source}: "))]))
    if p.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise MachineError(source, [(f"line {exc.lineno}", f"invalid JSON: {exc.msg}")]) from None
    else:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise MachineError(source, [("", f"invalid TOML: {exc}")]) from None
    return machine_from_dict(data, source=source, text=text)


def machine_from_dict(data: Mapping[str, Any], source: str = "<dict>", text: str | None = None) -> Machine:
    """Validate a parsed machine document and build the :class:`Machine`."""
    b = _Builder(data, source, text)
    m = b.build()
    for w in m.warnings:
        warnings.warn(f"{source}: {w}", MachineWarning, stacklevel=2)
    return m


_TOP_KEYS = {"machine", "parameters", "presets", "variables", "sets", "maps", "events", "states"}
_STATE_KEYS = {"label", "description", "terminal", "on_enter", "on_exit", "transitions"}
_TRANS_KEYS = {"to", "label", "on", "timer", "always", "guard", "probability", "actions"}
_EVENT_KEYS = {"label", "description", "fields"}
_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class _Builder:
    def __init__(self, data: Mapping[str, Any], source: str, text: str | None):
        self.data = data
        self.source = source
        self.text = text
        self.problems: list[tuple[str, str]] = []

    # -- helpers
    def err(self, where: str, msg: str) -> None:
        line = self._locate(where)
        self.problems.append((f"line {line}: {where}" if line else where, msg))

    def _locate(self, where: str) -> int | None:
        """Best-effort line number of a field path in the TOML text."""
        if not self.text or not where:
            return None
        lines = self.text.splitlines()
        m = re.match(r"states\.([A-Za-z0-9_]+)\.transitions\[(\d+)\](?:\.(\w+))?", where)
        if m:
            st, idx, key = m.group(1), int(m.group(2)), m.group(3)
            hdr = re.compile(rf"^\s*\[\[\s*states\.{re.escape(st)}\.transitions\s*\]\]")
            hits = [i for i, ln in enumerate(lines) if hdr.match(ln)]
            if idx < len(hits):
                start = hits[idx]
                if key:
                    for j in range(start + 1, len(lines)):
                        if lines[j].lstrip().startswith("["):
                            break
                        if re.match(rf"^\s*{key}\s*=", lines[j]):
                            return j + 1
                return start + 1
            return None
        parts = where.split(".")
        for n in range(len(parts), 0, -1):
            head = ".".join(parts[:n])
            pat = re.compile(rf"^\s*\[+\s*{re.escape(head)}\s*\]+")
            for i, ln in enumerate(lines):
                if pat.match(ln):
                    if n < len(parts):
                        key = parts[n].split("[")[0]
                        for j in range(i + 1, len(lines)):
                            if lines[j].lstrip().startswith("["):
                                break
                            if re.match(rf"^\s*{re.escape(key)}\s*=", lines[j]):
                                return j + 1
                    return i + 1
        return None

    def table(self, where: str, v: Any) -> dict:
        if v is None:
            return {}
        if not isinstance(v, Mapping):
            self.err(where, f"must be a table, got {type(v).__name__}")
            return {}
        return dict(v)

    def unknown_keys(self, where: str, d: Mapping, allowed: set[str]) -> None:
        for k in d:
            if k not in allowed:
                self.err(f"{where}.{k}" if where else k, f"unknown key (allowed: {', '.join(sorted(allowed))})")

    def number(self, where: str, v: Any) -> float | None:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            self.err(where, f"must be a finite number, got {v!r}")
            return None
        return float(v)

    def expr(self, where: str, src: str) -> Expr | None:
        try:
            return compile_expr(
                src, params=set(self.params), sets=set(self.sets), maps=set(self.maps)
            )
        except ExprError as exc:
            self.err(where, str(exc))
            return None

    def num_or_expr(self, where: str, v: Any) -> Expr | float | None:
        if isinstance(v, str):
            e = self.expr(where, v.lstrip("="))
            if e is not None and e.constant and len(e.params) == 0:
                try:
                    return float(e.evaluate(self.scope()))
                except ExprError as exc:
                    self.err(where, str(exc))
                except (TypeError, ValueError):   # a constant that is not a number: probability = "'abc'"
                    self.err(where, f"must be a number or a numeric expression, got {v!r}")
                    return None
            return e
        return self.number(where, v)

    def scope(self):
        from gfnn.behaviour.expr import Scope

        return Scope(params=dict(self.params), sets=dict(self.sets), maps=dict(self.maps))

    # -- the build
    def build(self) -> Machine:
        d = self.data
        if not isinstance(d, Mapping):
            raise MachineError(self.source, [("", "top level must be a table")])
        self.unknown_keys("", d, _TOP_KEYS)
        meta = self.table("machine", d.get("machine"))
        self.unknown_keys("machine", meta, {"name", "description", "initial"})
        name = str(meta.get("name", Path(self.source).stem))

        self.params: dict[str, float] = {}
        for k, v in self.table("parameters", d.get("parameters")).items():
            if not _NAME_RE.match(k):
                self.err(f"parameters.{k}", "parameter names must be identifiers")
            x = self.number(f"parameters.{k}", v)
            if x is not None:
                self.params[k] = x
        presets: dict[str, dict[str, float]] = {}
        for pn, pv in self.table("presets", d.get("presets")).items():
            pt = self.table(f"presets.{pn}", pv)
            presets[pn] = {}
            for k, v in pt.items():
                if k not in self.params:
                    self.err(f"presets.{pn}.{k}", f"unknown parameter {k!r} (declare it in [parameters])")
                    continue
                x = self.number(f"presets.{pn}.{k}", v)
                if x is not None:
                    presets[pn][k] = x
        self.sets: dict[str, tuple] = {}
        for k, v in self.table("sets", d.get("sets")).items():
            if not isinstance(v, list):
                self.err(f"sets.{k}", "must be a list")
                continue
            if k in BUILTIN_SETS:
                self.err(f"sets.{k}", f"{k} is a built-in set")
            self.sets[k] = tuple(v)
        self.maps: dict[str, dict] = {}
        for k, v in self.table("maps", d.get("maps")).items():
            self.maps[k] = self.table(f"maps.{k}", v)
        variables = self.table("variables", d.get("variables"))

        events: dict[str, EventSpec] = {}
        for en, ev in self.table("events", d.get("events")).items():
            where = f"events.{en}"
            et = self.table(where, ev)
            self.unknown_keys(where, et, _EVENT_KEYS)
            fields = et.get("fields", {})
            if isinstance(fields, list):  # a plain list of names: untyped strings
                if not all(isinstance(f, str) for f in fields):
                    self.err(f"{where}.fields", f"a list of fields holds field names, got {fields!r}")
                    fields = [f for f in fields if isinstance(f, str)]
                fields = {f: "string" for f in fields}
            fields = self.table(f"{where}.fields", fields)
            for fk, ft in fields.items():
                if not (isinstance(ft, list) or ft in FIELD_TYPES):
                    self.err(f"{where}.fields.{fk}", f"type must be one of {FIELD_TYPES} or a list of values, got {ft!r}")
            events[en] = EventSpec(en, str(et.get("label", en)), fields, str(et.get("description", "")))

        raw_states = self.table("states", d.get("states"))
        if not raw_states:
            self.err("states", "a machine needs at least one state")
        initial = meta.get("initial")
        if initial is None:
            self.err("machine.initial", "missing: name the state entered at Start")
        elif not isinstance(initial, str):
            self.err("machine.initial", f"must be a state name, got {initial!r}")
        elif initial not in raw_states:
            self.err("machine.initial", f"unknown state {initial!r} (states: {', '.join(raw_states)})")

        all_fields = {f for e in events.values() for f in e.fields}
        states: dict[str, State] = {}
        for sn, sv in raw_states.items():
            where = f"states.{sn}"
            if not _NAME_RE.match(sn):
                self.err(where, "state names must be identifiers (use `label` for display)")
            st = self.table(where, sv)
            self.unknown_keys(where, st, _STATE_KEYS)
            on_enter = self.actions(f"{where}.on_enter", st.get("on_enter", []), None, all_fields, variables)
            on_exit = self.actions(f"{where}.on_exit", st.get("on_exit", []), None, all_fields, variables)
            trs = []
            raw_t = st.get("transitions", [])
            if not isinstance(raw_t, list):
                self.err(f"{where}.transitions", "must be an array of tables ([[states.X.transitions]])")
                raw_t = []
            for i, tv in enumerate(raw_t):
                t = self.transition(sn, i, tv, raw_states, events, all_fields, variables)
                if t is not None:
                    trs.append(t)
            terminal = st.get("terminal", False)
            if not isinstance(terminal, bool):
                self.err(f"{where}.terminal", "must be true or false")
                terminal = False
            states[sn] = State(
                sn, str(st.get("label", sn)), tuple(trs), on_enter, on_exit, terminal,
                str(st.get("description", "")),
            )

        warns: list[str] = []
        if isinstance(initial, str) and initial in states:   # with the other problems: all reported at once
            self.check_graph(states, initial, warns, partial=bool(self.problems))
        m = Machine(
            name=name, source=self.source, initial=str(initial), states=states, events=events,
            parameters=self.params, presets=presets, variables=variables, sets=self.sets,
            maps=self.maps, description=str(meta.get("description", "")), warnings=tuple(warns),
        )
        # ranges are checkable even when the graph is broken
        ranges = _check_ranges(m, dict(self.params), "defaults")
        for pn, pv in presets.items():
            ranges += _check_ranges(m, {**self.params, **pv}, f"preset {pn}")
        for w, msg in ranges:
            self.err(w, msg)
        if self.problems:
            raise MachineError(self.source, self.problems)
        return m

    def actions(self, where, raw, event: EventSpec | None, all_fields, variables) -> tuple[Action, ...]:
        if raw is None:
            return ()
        if isinstance(raw, Mapping):
            raw = [raw]
        if not isinstance(raw, list):
            self.err(where, "must be a list of tables")
            return ()
        out = []
        for i, a in enumerate(raw):
            w = f"{where}[{i}]"
            if not isinstance(a, Mapping):
                self.err(w, f"an action must be a table, got {a!r}")
                continue
            if "set" in a:
                if len(a) != 1 or not isinstance(a["set"], Mapping):
                    self.err(w, "a set action is {set = {variable = value}} and nothing else")
                    continue
                fields = {}
                for k, v in a["set"].items():
                    if k not in variables:
                        self.err(f"{w}.set.{k}", f"unknown variable {k!r} (declare it in [variables])")
                    fields[k] = self.value(f"{w}.set.{k}", v, event, all_fields, variables)
                out.append(Action("set", fields))
            else:
                if "type" not in a:
                    self.err(w, "an emitted expression needs a `type` (e.g. type = \"attack\")")
                fields = {k: self.value(f"{w}.{k}", v, event, all_fields, variables) for k, v in a.items()}
                out.append(Action("emit", fields))
        return tuple(out)

    def value(self, where, v, event: EventSpec | None, all_fields, variables):
        if isinstance(v, str) and v.startswith("="):
            e = self.expr(where, v[1:])
            if e is not None:
                self.check_refs(where, e, event, all_fields, variables)
            return e
        return v

    def check_refs(self, where, e: Expr, event: EventSpec | None, all_fields, variables) -> None:
        for f in e.event_fields:
            if f == "name":
                continue
            if event is not None:
                if f not in event.fields:
                    self.err(where, f"event {event.name!r} has no field {f!r} (fields: {', '.join(event.fields) or 'none'})")
            elif f not in all_fields:
                self.err(where, f"no event declares a field {f!r}")
        for vn in e.var_names:
            if vn not in variables:
                self.err(where, f"unknown variable {vn!r} (declare it in [variables])")

    def transition(self, sn, i, tv, raw_states, events, all_fields, variables) -> Transition | None:
        where = f"states.{sn}.transitions[{i}]"
        if not isinstance(tv, Mapping):
            self.err(where, "must be a table")
            return None
        self.unknown_keys(where, tv, _TRANS_KEYS)
        target = tv.get("to")
        if target is None:
            self.err(f"{where}.to", "missing target state")
        elif not isinstance(target, str):
            self.err(f"{where}.to", f"must be a state name, got {target!r}")
            target = None
        elif target not in raw_states:
            self.err(f"{where}.to", f"unknown state {target!r} (states: {', '.join(raw_states)})")
        triggers = [k for k in ("on", "timer", "always") if k in tv]
        if len(triggers) != 1:
            self.err(where, "needs exactly one trigger: on = \"event\", timer = {...} or always = true"
                     + (f" (has {', '.join(triggers)})" if triggers else ""))
            return None
        trig = triggers[0]
        ev = None
        timer = None
        if trig == "on":
            ev = tv["on"]
            if not isinstance(ev, str):
                self.err(f"{where}.on", f"must be an event name, got {ev!r}")
                return None
            if ev not in events:
                self.err(f"{where}.on", f"unknown event {ev!r} (declared events: {', '.join(events) or 'none'})")
                ev_spec = None
            else:
                ev_spec = events[ev]
            trigger = "event"
        elif trig == "timer":
            timer = self.timer(f"{where}.timer", tv["timer"])
            ev_spec = None
            trigger = "timer"
        else:
            if tv["always"] is not True:
                self.err(f"{where}.always", "must be true")
            ev_spec = None
            trigger = "always"
        # what `event` is inside this transition: its event, nothing (timer), or the event
        # that started the chain of immediate transitions (always: any declared field)
        ctx_spec = ev_spec if trigger == "event" else (_NO_EVENT if trigger == "timer" else None)
        guard = None
        if "guard" in tv:
            g = tv["guard"]
            if not isinstance(g, str):
                self.err(f"{where}.guard", "must be an expression string")
            else:
                guard = self.expr(f"{where}.guard", g.lstrip("="))
                if guard is not None:
                    self.check_refs(f"{where}.guard", guard, ctx_spec, all_fields, variables)
        prob: Any = 1.0
        if "probability" in tv:
            prob = self.num_or_expr(f"{where}.probability", tv["probability"])
            if isinstance(prob, Expr):
                self.check_refs(f"{where}.probability", prob, ctx_spec, all_fields, variables)
            if prob is None:
                prob = 1.0
        acts = self.actions(f"{where}.actions", tv.get("actions", []),
                            ctx_spec, all_fields, variables)
        return Transition(
            source=sn, target=str(target), trigger=trigger, index=i, event=ev, timer=timer,
            guard=guard, probability=prob, actions=acts,
            label=str(tv.get("label", events[ev].label if ev in events else ("timer" if timer else ""))),
        )

    def timer(self, where, tv) -> TimerSpec | None:
        if not isinstance(tv, Mapping) or len(tv) != 1:
            self.err(where, "a timer is one of {exponential = RATE}, {uniform = [LOW, HIGH]}, {after = SECONDS}")
            return None
        (kind, v), = tv.items()
        if kind == "exponential":
            r = self.num_or_expr(f"{where}.exponential", v)
            return TimerSpec("exponential", rate=r) if r is not None else None
        if kind == "uniform":
            if not isinstance(v, list) or len(v) != 2:
                self.err(f"{where}.uniform", f"must be [LOW, HIGH] seconds, got {v!r}")
                return None
            lo = self.num_or_expr(f"{where}.uniform[0]", v[0])
            hi = self.num_or_expr(f"{where}.uniform[1]", v[1])
            return TimerSpec("uniform", low=lo, high=hi) if lo is not None and hi is not None else None
        if kind == "after":
            a = self.num_or_expr(f"{where}.after", v)
            return TimerSpec("after", low=a) if a is not None else None
        self.err(where, f"unknown timer kind {kind!r} (exponential, uniform, after)")
        return None

    def check_graph(self, states: dict[str, State], initial, warns: list[str], partial: bool = False) -> None:
        """Reachability, dead ends and unconditional loops. ``partial``: other problems were found,
        so a transition they dropped may be what made a state unreachable (said so)."""
        seen = {initial}
        q = deque([initial])
        while q:
            s = q.popleft()
            for t in states[s].transitions:
                if t.target in states and t.target not in seen:
                    seen.add(t.target)
                    q.append(t.target)
        for s in states:
            if s not in seen:
                self.err(f"states.{s}", f"unreachable from the initial state {initial!r}"
                         + (" (a transition left out for another problem above does not count)" if partial else ""))
        for s, st in states.items():
            if not st.transitions and not st.terminal:
                warns.append(f"states.{s}: no way out (mark it `terminal = true` if intended)")
        # cycles of unconditional immediate transitions would never settle
        uncond = {
            s: [t.target for t in st.transitions
                if t.trigger == "always" and t.guard is None and t.probability == 1.0 and t.target in states]
            for s, st in states.items()
        }
        color: dict[str, int] = {}

        def dfs(u: str, path: list[str]) -> None:
            color[u] = 1
            for v in uncond[u]:
                if color.get(v) == 1:
                    cyc = path[path.index(v):] + [v] if v in path else [u, v]
                    self.err(f"states.{u}", "unconditional `always` transitions form a loop: " + " -> ".join(cyc))
                elif v not in color:
                    dfs(v, path + [v])
            color[u] = 2

        for s in states:
            if s not in color:
                dfs(s, [s])


_NO_EVENT = EventSpec("<timer/always>", "", {})


def _const(v: Any, params: dict[str, float]) -> float | None:
    from gfnn.behaviour.expr import Scope

    if isinstance(v, Expr):
        if not v.constant:
            return None
        return float(v.evaluate(Scope(params=params, sets={}, maps={})))
    return None if v is None else float(v)


def _check_ranges(m: Machine, params: dict[str, float], label: str) -> list[tuple[str, str]]:
    from gfnn.behaviour.expr import ExprError

    out: list[tuple[str, str]] = []

    def name(v: Any) -> str:
        return f" ({v.source} = {_const(v, params):g}, {label})" if isinstance(v, Expr) else f" ({label})"

    def const(v: Any, where: str) -> float | None:   # a constant that fails (1/0) is a problem here
        try:
            return _const(v, params)
        except (ExprError, ArithmeticError) as exc:
            out.append((where, f"{exc} ({label})"))
            return None

    for t in m.transitions():
        p = const(t.probability, f"{t.where}.probability")
        if p is not None and not (0.0 <= p <= 1.0):
            out.append((f"{t.where}.probability", f"probability {p:g} outside [0, 1]" + name(t.probability)))
        if t.timer is not None:
            tm = t.timer
            if tm.kind == "exponential":
                r = const(tm.rate, f"{t.where}.timer")
                if r is not None and (r < 0 or not math.isfinite(r)):
                    out.append((f"{t.where}.timer", f"exponential rate {r:g} must be >= 0 events/s" + name(tm.rate)))
            elif tm.kind == "uniform":
                lo, hi = const(tm.low, f"{t.where}.timer"), const(tm.high, f"{t.where}.timer")
                if lo is not None and hi is not None and not (0 <= lo <= hi):
                    out.append((f"{t.where}.timer", f"uniform range [{lo:g}, {hi:g}] needs 0 <= LOW <= HIGH ({label})"))
            else:
                a = const(tm.low, f"{t.where}.timer")
                if a is not None and a < 0:
                    out.append((f"{t.where}.timer", f"after {a:g} s must be >= 0" + name(tm.low)))
    return out
