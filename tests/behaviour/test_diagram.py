"""Mermaid / DOT export of fig. 5-5 with a live trace highlighted."""

from __future__ import annotations

import pytest

from gfnn.behaviour import Behaviour, Event
from gfnn.behaviour.diagram import to_dot, to_mermaid

FIG_5_5 = [
    ("Walking", "Defending", "Is close"),
    ("Defending", "ProactiveAttack", "Random timer"),
    ("Defending", "CounterAttack", "Player attacked"),
    ("ProactiveAttack", "Attacking", None),
    ("CounterAttack", "Attacking", None),
    ("Attacking", "Defending", "Attack finished"),
    ("Attacking", "QuickDefence", "Player attacking"),
    ("Attacking", "AttackInterrupted", "Hit by player"),
    ("QuickDefence", "Defending", None),
    ("AttackInterrupted", "Defending", None),
]


def test_mermaid_has_every_edge_of_fig_5_5(sword):
    text = to_mermaid(sword)
    lines = text.splitlines()
    assert lines[0] == "stateDiagram-v2"
    assert "    [*] --> Walking : Start" in lines
    edges = [ln.strip() for ln in lines if "-->" in ln and "[*]" not in ln]
    assert len(edges) == len(FIG_5_5)
    for src, dst, lab in FIG_5_5:
        hit = [e for e in edges if e.startswith(f"{src} --> {dst}")]
        assert len(hit) == 1, (src, dst)
        if lab:
            assert lab in hit[0]
    assert 'state "Proactive attack" as ProactiveAttack' in text
    assert "with p_C" in text and "with p_D" in text and "lambda_A" in text
    assert "class " not in text.split("classDef visited")[1]  # nothing highlighted


def test_parameter_values_shown_for_a_preset(sword):
    text = to_mermaid(sword, params=sword.resolve_parameters("D"))
    assert "lambda_A = 0.3" in text and "p_C = 1" in text


def _live(sword):
    b = Behaviour(sword, preset="D", seed=0, params={"lambda_A": 0.0})
    b.tick(0.1, ["is_close"])
    b.tick(0.1, [Event("player_attacked", {"direction": "up"})])
    return b


def test_live_trace_highlight_mermaid(sword):
    b = _live(sword)
    assert b.state == "Attacking"
    text = to_mermaid(sword, active=b.state, trace=b.trace)
    assert "    class Attacking active" in text
    assert "    class CounterAttack,Defending,Walking visited" in text
    assert "Defending --> CounterAttack : Player attacked with p_C (x1)" in text
    with pytest.raises(ValueError):
        to_mermaid(sword, active="Nowhere")


def test_live_trace_highlight_dot(sword):
    b = _live(sword)
    text = to_dot(sword, active=b.state, trace=b.trace)
    assert text.startswith('digraph "sword_fighting" {') and text.rstrip().endswith("}")
    assert 'Attacking [label="Attacking", fillcolor="#ff9966", penwidth=3];' in text
    assert 'Walking [label="Walking", fillcolor="#fde8d0"];' in text
    assert 'QuickDefence [label="Quick defence"];' in text
    # the last transition taken (CounterAttack -> Attacking) is red, immediate ones dashed
    (last,) = [ln for ln in text.splitlines() if ln.strip().startswith("CounterAttack -> Attacking")]
    assert "color=red" in last and "style=dashed" in last
    assert text.count(" -> ") == len(FIG_5_5) + 1  # plus the start arrow


def test_greeting_diagram_shows_guards(greeting):
    text = to_dot(greeting)
    assert "event.progress >= react_at" in text
    assert text.replace('\\"', "").count('"') % 2 == 0   # unescaped quotes come in pairs
