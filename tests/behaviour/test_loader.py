"""Loading and validating machine files: one test per error class (§5.5; issue 6)."""

from __future__ import annotations

import json
import tomllib
import warnings

import pytest

from gfnn.behaviour import Behaviour, MachineError, MachineWarning, builtin_machines, load_machine

BASE = """
[machine]
name = "t"
initial = "A"
[parameters]
p = 0.5
rate = 1.0
[events.go]
label = "Go"
fields = {{ direction = "direction" }}
[states.A]
[[states.A.transitions]]
to = "B"
on = "go"
probability = "p"
[states.B]
[[states.B.transitions]]
to = "A"
{b_trigger}
{extra}
"""


def _text(b_trigger='timer = { exponential = "rate" }', extra=""):
    return BASE.format(b_trigger=b_trigger, extra=extra)


def _err(write_machine, text, name="m.toml") -> MachineError:
    p = write_machine(text, name)
    with pytest.raises(MachineError) as ei:
        load_machine(p)
    msg = str(ei.value)
    assert str(p) in msg  # names the file
    return ei.value


def test_base_is_valid(write_machine):
    m = load_machine(write_machine(_text()))
    assert set(m.states) == {"A", "B"} and m.warnings == ()


def test_shipped_machines_load_clean():
    assert {"sword_fighting", "greeting"} <= set(builtin_machines())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for name in builtin_machines():
            load_machine(name)


def test_unknown_target_state(write_machine):
    e = _err(write_machine, _text().replace('to = "B"', 'to = "Bee"'))
    assert any(w.endswith("states.A.transitions[0].to") and "unknown state 'Bee'" in m for w, m in e.problems)
    assert "line " in str(e)  # located in the file


def test_unknown_initial_state(write_machine):
    e = _err(write_machine, _text().replace('initial = "A"', 'initial = "Z"'))
    assert "machine.initial" in str(e) and "unknown state 'Z'" in str(e)


def test_unknown_event(write_machine):
    e = _err(write_machine, _text().replace('on = "go"', 'on = "goo"'))
    assert "states.A.transitions[0].on" in str(e) and "unknown event 'goo'" in str(e)


def test_unreachable_state(write_machine):
    e = _err(write_machine, _text(extra='[states.Orphan]\nterminal = true'))
    assert "states.Orphan" in str(e) and "unreachable" in str(e)


@pytest.mark.parametrize("p", ["1.5", "-0.1"])
def test_probability_outside_unit_interval(write_machine, p):
    e = _err(write_machine, _text().replace('probability = "p"', f"probability = {p}"))
    assert "states.A.transitions[0].probability" in str(e) and "outside [0, 1]" in str(e)


def test_probability_parameter_out_of_range_in_a_preset(write_machine):
    e = _err(write_machine, _text(extra="[presets.bad]\np = 2.0"))
    assert "preset bad" in str(e) and "p = 2" in str(e)


def test_probability_override_out_of_range_at_runtime(write_machine):
    m = load_machine(write_machine(_text()))
    with pytest.raises(MachineError, match="outside"):
        Behaviour(m, params={"p": 3.0})
    with pytest.raises(ValueError, match="unknown parameter"):
        Behaviour(m, params={"q": 0.1})
    with pytest.raises(ValueError, match="unknown preset"):
        Behaviour(m, preset="nope")


@pytest.mark.parametrize(
    "timer, fragment",
    [
        ('timer = { gaussian = 1.0 }', "unknown timer kind 'gaussian'"),
        ('timer = { exponential = -1.0 }', "rate -1 must be >= 0"),
        ('timer = { uniform = [2.0, 1.0] }', "0 <= LOW <= HIGH"),
        ('timer = { uniform = 3.0 }', "must be [LOW, HIGH]"),
        ('timer = { after = -2 }', "after -2 s must be >= 0"),
        ('timer = { exponential = "speed" }', "unknown name 'speed'"),
        ('timer = { exponential = 1, after = 2 }', "a timer is one of"),
        ('timer = { exponential = "1 / 0" }', "failed: division by zero"),   # was a raw ExprError
        ('timer = 3', "a timer is one of"),
    ],
)
def test_bad_timer_specs(write_machine, timer, fragment):
    e = _err(write_machine, _text(b_trigger=timer))
    assert "states.B.transitions[0].timer" in str(e) and fragment in str(e), str(e)


@pytest.mark.parametrize(
    "trigger, fragment",
    [
        ("", "needs exactly one trigger"),
        ('always = true\non = "go"', "needs exactly one trigger"),
        ("always = false", "must be true"),
    ],
)
def test_bad_triggers(write_machine, trigger, fragment):
    e = _err(write_machine, _text(b_trigger=trigger))
    assert fragment in str(e)


@pytest.mark.parametrize(
    "guard, fragment",
    [
        ("event.colour == 'red'", "has no field 'colour'"),
        ("__import__('os')", "unknown function '__import__'"),
        ("event.direction.real", "only event.<field>"),
        ("x ==", "cannot parse"),
        ("lambda: 1", "Lambda is not allowed"),
        ("var.count > 1", "unknown variable 'count'"),
    ],
)
def test_bad_guards(write_machine, guard, fragment):
    text = _text().replace('probability = "p"', f'guard = "{guard}"')
    e = _err(write_machine, text)
    assert "states.A.transitions[0].guard" in str(e) and fragment in str(e), str(e)


def test_unknown_keys_and_missing_type(write_machine):
    e = _err(write_machine, _text().replace('probability = "p"', 'probabilty = 0.5'))
    assert "probabilty" in str(e) and "unknown key" in str(e)
    e = _err(write_machine, _text(extra="[states.B.oops]\n"), "k.toml")
    assert "states.B.oops" in str(e)
    e = _err(write_machine, _text().replace("[states.A]", '[states.A]\non_enter = [{ direction = "up" }]'), "t.toml")
    assert "states.A.on_enter[0]" in str(e) and "needs a `type`" in str(e)


def test_unknown_parameter_in_preset(write_machine):
    e = _err(write_machine, _text(extra="[presets.x]\nq = 0.1"))
    assert "presets.x.q" in str(e) and "unknown parameter 'q'" in str(e)


def test_always_loop_is_rejected(write_machine):
    e = _err(write_machine, _text(b_trigger="always = true").replace('on = "go"\nprobability = "p"', "always = true"))
    assert "loop" in str(e) and "A -> B -> A" in str(e)


def test_invalid_toml_and_json_syntax(write_machine):
    e = _err(write_machine, "[machine\ninitial = 'A'")
    assert "invalid TOML" in str(e) and "line 1" in str(e)
    e = _err(write_machine, '{"machine": {', "m.json")
    assert "invalid JSON" in str(e) and "line 1" in str(e)


@pytest.mark.parametrize("old, new, field", [
    ('to = "B"', 'to = ["B"]', "states.A.transitions[0].to"),
    ('on = "go"', 'on = ["go"]', "states.A.transitions[0].on"),
    ('initial = "A"', 'initial = ["A"]', "machine.initial"),
    ('fields = { direction = "direction" }', "fields = [1, {a = 1}]", "events.go.fields"),
])
def test_names_of_the_wrong_type(write_machine, old, new, field):
    """A list or table where a name belongs is a MachineError naming the field, not a raw
    TypeError (unhashable type) from the validator."""
    e = _err(write_machine, _text().replace(old, new))
    assert any(w.endswith(field) for w, _ in e.problems), str(e)


def test_encoding_problems(write_machine, tmp_path):
    p = tmp_path / "m.toml"
    p.write_bytes(_text().encode() + b"# \xff\n")
    with pytest.raises(MachineError, match="not UTF-8") as ei:
        load_machine(p)
    assert str(p) in str(ei.value)
    p.write_bytes(b"\xef\xbb\xbf" + _text().encode())  # a byte order mark (Windows editors)
    assert load_machine(p).initial == "A"


def test_several_problems_are_reported_together(write_machine):
    text = _text().replace('to = "B"', 'to = "Bee"').replace('on = "go"', 'on = "goo"')
    e = _err(write_machine, text)
    assert len(e.problems) >= 2


def test_dead_end_warns_but_terminal_is_legitimate(write_machine):
    text = _text(b_trigger='timer = { after = 1 }').replace('to = "A"\ntimer', 'to = "End"\ntimer')
    with pytest.warns(MachineWarning, match="states.End: no way out"):
        m = load_machine(write_machine(text + "\n[states.End]\n"))
    assert m.warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = load_machine(write_machine(text + "\n[states.End]\nterminal = true\n", "t2.toml"))
    assert m.states["End"].terminal and m.warnings == ()


def test_json_equals_toml(write_machine, sword):
    from importlib import resources

    data = tomllib.loads((resources.files("gfnn.behaviour") / "machines" / "sword_fighting.toml").read_text())
    p = write_machine(json.dumps(data), "sword.json")
    m = load_machine(p)
    assert m.states == sword.states and m.events == sword.events and m.presets == sword.presets


def test_missing_machine_name():
    with pytest.raises(FileNotFoundError, match="sword_fighting"):
        load_machine("no_such_machine")
