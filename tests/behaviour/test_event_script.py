"""A designer's own scenario: a CSV of timed events run through any machine
(``read_event_script``, ``simulate_script``, ``gfnn behaviour simulate --events``)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from gfnn.behaviour.cli import app
from gfnn.behaviour.machine import load_machine
from gfnn.behaviour.simulate import EventScriptError, read_event_script, simulate_script

runner = CliRunner(env={"COLUMNS": "200"})

GREETING = """t,event,label,progress
0.5,gesture,hello,0.2
1.0,gesture,hello,0.6
1.0,gesture,hello,0.9
2.0,animation_done,,
2.5,gesture,come_here,0.7
3.0,arrived,,
"""


def test_greeting_script_takes_the_transitions_it_implies(tmp_path):
    """Hello at 20 % does nothing, at 60 % the character waves back (once: it is then Waving
    back, where a gesture means nothing), animation_done brings it back, Come here at 70 %
    (p_come = 1) sends it over and Arrived ends the walk; boredom (>= 4 s) never comes."""
    (tmp_path / "s.csv").write_text(GREETING)
    m = load_machine("greeting")
    script = read_event_script(tmp_path / "s.csv", m)
    assert [(t, e.name, dict(e.payload)) for t, e in script][:2] == [
        (0.5, "gesture", {"label": "hello", "progress": 0.2}), (1.0, "gesture", {"label": "hello", "progress": 0.6})]
    assert dict(script[3][1].payload) == {}
    stats, b = simulate_script(m, script, keep_trace=True)
    assert stats["seconds"] == pytest.approx(4.0, abs=1 / 90)
    taken = [(round(e.time, 3), e.source, e.target) for e in b.trace if e.taken and e.source]
    assert [(s, t) for _, s, t in taken] == [("Idle", "WavingBack"), ("WavingBack", "Idle"), ("Idle", "Approaching"),
                                            ("Approaching", "Idle")]
    assert taken[0][0] == pytest.approx(1.0, abs=1 / 90) and taken[3][0] == pytest.approx(3.0, abs=1 / 90)
    assert stats["expressions"] == {"idle": 3, "walk": 1, "wave": 1}
    assert stats["script_events_delivered"] == 6
    short, _ = simulate_script(m, script, seconds=1.5)             # events past the end are not delivered
    assert short["script_events_delivered"] == 3 and short["transitions"]["Idle->WavingBack"] == 1


def test_sword_machine_runs_a_script(tmp_path):
    """The shipped sword machine against a hand-written fight: close, then one strike
    recognised early and late; preset A counters nothing it is not told to, and the payload's
    direction is parsed as the thesis spells it."""
    (tmp_path / "s.csv").write_text("t,event,direction\n0.2,is_close,\n1.0,player_attacking,Up-right\n"
                                    "1.3,player_attacked,up_right\n")
    m = load_machine("sword_fighting")
    script = read_event_script(tmp_path / "s.csv", m)
    assert dict(script[1][1].payload) == {"direction": "up_right"}
    stats, b = simulate_script(m, script, preset="A", seed=1)
    assert stats["events"].get("Defending:player_attacking", 0) + stats["events"].get("Attacking:player_attacking", 0) == 1
    assert stats["state_seconds"].get("Walking", 0) == pytest.approx(0.2, abs=1 / 90)


@pytest.mark.parametrize("text,match", [
    ("time,event\n0,gesture\n", r"line 1: the header must name the columns t,event"),
    ("t,event,label\n0,wave,hello\n", r"line 2: column 'event': 'wave' is not declared by greeting"),
    ("t,event,label\n1,gesture,hello\n0.5,gesture,hello\n", r"line 3: column 't' must be .* not before the row above \(1 s\)"),
    ("t,event,label\nx,gesture,hello\n", r"line 2: column 't' is not a number"),
    ("t,event,label\n0,gesture,goodbye\n", r"line 2: column 'label': 'goodbye' is not one of hello, come_here"),
    ("t,event,progress\n0,gesture,1.5\n", r"line 2: column 'progress': must be in \[0, 1\]"),
    ("t,event,progress\n0,arrived,0.5\n", r"line 2: column 'progress': event 'arrived' has no such field"),
    ("t,event,speed\n0,arrived,1\n", r"line 1: column 'speed' is no field of the machine's events"),
    ("t,event,label\n0,gesture\n", r"line 2: the row's cells do not match the header"),
    ("t,event\n", r"no events"),
])
def test_script_errors_name_line_and_column(tmp_path, text, match):
    (tmp_path / "bad.csv").write_text(text)
    with pytest.raises(EventScriptError, match=r"bad\.csv: " + match if "line" in match else match):
        read_event_script(tmp_path / "bad.csv", load_machine("greeting"))


def test_cli_events(tmp_path):
    (tmp_path / "s.csv").write_text(GREETING)
    r = runner.invoke(app, ["simulate", "--machine", "greeting", "--events", str(tmp_path / "s.csv"), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["scenario_kind"] == f"event script {tmp_path / 's.csv'} (6 of 6 events delivered)"
    assert d["transitions"]["Idle->Approaching"] == 1 and "--events" in d["command"] and "--seconds" not in d["command"]
    r = runner.invoke(app, ["simulate", "--machine", "greeting", "--events", str(tmp_path / "s.csv")])
    assert r.exit_code == 0 and "scenario: event script" in r.output and "wave" in r.output
    (tmp_path / "bad.csv").write_text("t,event\n0,wave\n")
    r = runner.invoke(app, ["simulate", "--machine", "greeting", "--events", str(tmp_path / "bad.csv")])
    assert r.exit_code == 2 and "bad.csv: line 2: column 'event'" in r.output
    r = runner.invoke(app, ["simulate", "--machine", "greeting", "--events", str(tmp_path / "none.csv")])
    assert r.exit_code == 2 and "none.csv" in r.output
