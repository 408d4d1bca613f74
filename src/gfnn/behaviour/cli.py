"""``gfnn behaviour``: show, simulate and validate behaviour machines (thesis §5.5).

``gfnn behaviour simulate --preset {A,D} --seconds S --seed N --json`` prints the JSON of
:func:`gfnn.behaviour.simulate.simulate_sword_fight` (contract in SPEC.md: at least
``attacks_per_defending_second`` and ``counter_attacks``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from gfnn.cliutil import load_machine_or_fail
from gfnn.fsutil import atomic_write_text
from gfnn.fsutil import json_clean as _clean

app = typer.Typer(no_args_is_help=True, help="Behaviour planning state machines (thesis §5.5).")


def _write(path: Path, text: str) -> None:
    atomic_write_text(path, text)


def _is_sword(m) -> bool:
    need = {"is_close", "player_attacking", "player_attacked", "attack_finished", "hit_by_player"}
    return need <= set(m.events) and {"Defending", "Attacking"} <= set(m.states)


@app.command()
def show(
    machine: str = typer.Argument("sword_fighting", help="shipped machine name or a .toml/.json file"),
    fmt: str = typer.Option("mermaid", "--format", "-f", help="mermaid or dot"),
    preset: Optional[str] = typer.Option(None, help="show parameter values of this preset"),
    active: Optional[str] = typer.Option(None, help="highlight this state"),
    simulate_seconds: float = typer.Option(
        0.0, "--simulate", help="run a simulated fight this long and highlight its live trace"
    ),
    seed: int = typer.Option(0, help="seed of --simulate"),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="write here instead of stdout"),
) -> None:
    """Print the machine as a Mermaid or Graphviz DOT diagram (fig. 5-5 for sword_fighting)."""
    from gfnn.behaviour.diagram import to_dot, to_mermaid

    m = load_machine_or_fail(machine)
    if fmt not in ("mermaid", "dot"):
        typer.echo(f"--format must be mermaid or dot, got {fmt!r}", err=True)
        raise typer.Exit(2)
    try:
        params = m.resolve_parameters(preset) if preset else None
    except ValueError as exc:
        typer.echo(str(exc), err=True)
        raise typer.Exit(2) from None
    trace = None
    if simulate_seconds > 0:
        from gfnn.behaviour.simulate import simulate_random, simulate_sword_fight

        if _is_sword(m):
            _, b = simulate_sword_fight(preset, simulate_seconds, seed, machine=m, keep_trace=True)
        else:
            _, b = simulate_random(m, simulate_seconds, seed, preset=preset, keep_trace=True)
        trace = b.trace
        active = active or b.state
    if active is not None and active not in m.states:
        typer.echo(f"unknown state {active!r} (states: {', '.join(m.states)})", err=True)
        raise typer.Exit(2)
    fn = to_mermaid if fmt == "mermaid" else to_dot
    text = fn(m, active=active, trace=trace, params=params)
    if out is None:
        typer.echo(text, nl=False)
    else:
        _write(out, text)
        typer.echo(f"wrote {out}", err=True)


@app.command()
def simulate(
    preset: Optional[str] = typer.Option(None, help="parameter preset (sword fighting: A or D; default: the machine defaults)"),
    seconds: Optional[float] = typer.Option(None, help="simulated seconds (default 600; with --events, 1 s past the last event)"),
    seed: int = typer.Option(0, help="random seed (environment and behaviour)"),
    as_json: bool = typer.Option(False, "--json", help="print the statistics as JSON"),
    machine: str = typer.Option("sword_fighting", help="shipped machine name or file"),
    dt: float = typer.Option(1.0 / 90.0, help="tick length in seconds (default 1/90: the VR frame rate)"),
    event_rate: float = typer.Option(1.0, min=0.0, help="per-event Poisson rate for non-sword machines"),
    events: Optional[Path] = typer.Option(None, "--events", help="your own scenario: a CSV of timed events "
                                          "(t,event and a column per payload field) instead of the built-in one"),
    trace_out: Optional[Path] = typer.Option(None, "--trace", help="write the trace as JSON lines"),
) -> None:
    """Run a machine against an event stream and report its rates.

    With --events, the machine runs your CSV of timed events. Otherwise a machine with the sword
    fight's events (is_close, player_attacking, player_attacked, attack_finished, hit_by_player)
    and states Defending and Attacking runs the scripted sword scenario, and any other machine
    runs against independent Poisson events (--event-rate). The output says which."""
    from dataclasses import replace

    from gfnn.behaviour.engine import BehaviourError
    from gfnn.behaviour.simulate import (EventScriptError, SwordScenario, read_event_script, simulate_random,
                                         simulate_script, simulate_sword_fight)

    m = load_machine_or_fail(machine)
    if not ((seconds is None or seconds > 0) and dt > 0):
        typer.echo("--seconds and --dt must be > 0", err=True)
        raise typer.Exit(2)
    keep = trace_out is not None
    sword = events is None and _is_sword(m)
    try:
        if events is not None:
            script = read_event_script(events, m)
            stats, b = simulate_script(m, script, seconds, seed, preset=preset, dt=dt, keep_trace=keep)
            kind = f"event script {events} ({stats['script_events_delivered']} of {len(script)} events delivered)"
        elif sword:
            stats, b = simulate_sword_fight(
                preset, seconds or 600.0, seed, machine=m, scenario=replace(SwordScenario(), dt=dt), keep_trace=keep
            )
            kind = "sword fight"
        else:
            stats, b = simulate_random(m, seconds or 600.0, seed, preset=preset, event_rate=event_rate, dt=dt,
                                       keep_trace=keep)
            kind = f"random events ({event_rate:g} per second each)"
    except (EventScriptError, ValueError, BehaviourError) as exc:   # a bad script or parameter, a failing guard
        typer.echo(str(exc), err=True)
        raise typer.Exit(2) from None
    stats["scenario_kind"] = kind
    stats["command"] = (
        f"gfnn behaviour simulate --machine {machine}" + (f" --preset {preset}" if preset else "")
        + ("" if seconds is None else f" --seconds {seconds:g}") + f" --seed {seed}"
        + ("" if dt == 1.0 / 90.0 else f" --dt {dt!r}") + ("" if events is None else f" --events {events}")
        + ("" if sword or events is not None or event_rate == 1.0 else f" --event-rate {event_rate!r}")
        + (" --json" if as_json else "")
    )
    if keep:
        _write(trace_out, "".join(json.dumps(_clean(e.to_dict())) + "\n" for e in b.trace))
    if as_json:
        typer.echo(json.dumps(_clean(stats), indent=2, sort_keys=True))
        return
    typer.echo(f"machine {stats['machine']}  preset {stats['preset'] or '(defaults)'}  {stats['seconds']:.1f} s  seed {seed}  "
               f"scenario: {stats['scenario_kind']}")
    typer.echo(f"parameters: {stats['parameters']}")
    for s, v in stats["state_seconds"].items():
        typer.echo(f"  {s:<20s} {v:10.2f} s")
    for k, v in stats["transitions"].items():
        typer.echo(f"  {k:<32s} {v:8d}")
    typer.echo("expressions emitted:" + ("" if stats["expressions"] else " none"))
    for k, v in stats["expressions"].items():
        typer.echo(f"  {k:<32s} {v:8d}")
    if "attacks_per_defending_second" in stats:
        lo, hi = stats["attacks_per_defending_second_ci95"]
        typer.echo(
            f"proactive attacks per Defending second: {stats['attacks_per_defending_second']:.3f}"
            f" (95% CI {lo:.3f}-{hi:.3f}; lambda_A = {stats['lambda_A']})"
        )
        typer.echo(f"counter attacks: {stats['counter_attacks']} of {stats['counter_opportunities']} opportunities")
        typer.echo(f"quick defences: {stats['quick_defences']} of {stats['quick_defence_opportunities']} opportunities")


@app.command()
def validate(
    machines: list[str] = typer.Argument(..., help="machine files or shipped names"),
) -> None:
    """Load and validate machine files; print every problem (exit 2) or 'ok'."""
    bad = False
    for name in machines:
        try:
            m = load_machine_or_fail(name)
        except typer.Exit:   # its problems are printed; go on with the next file
            bad = True
            continue
        typer.echo(f"ok {m.source}: {len(m.states)} states, {len(m.transitions())} transitions")
    if bad:
        raise typer.Exit(2)
