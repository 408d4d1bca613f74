"""``gfnn serve`` through typer's CliRunner: model loading shared with ``gfnn fight`` and its errors.

The server itself is replaced by a stub that records what it was given (tests/web/test_server.py
runs the real one over sockets).
"""

from __future__ import annotations

import pytest

pytest.importorskip("aiohttp", reason="gfnn serve needs the [web] extra (aiohttp)")

from typer.testing import CliRunner  # noqa: E402

from gfnn.cli import app  # noqa: E402

runner = CliRunner()


@pytest.fixture
def served(monkeypatch):
    import gfnn.web.server as server

    calls = []
    monkeypatch.setattr(server, "run", lambda host, port, g, s, **kw: calls.append((host, port, g, s, kw)))
    return calls


def test_serve_loads_the_shipped_models(served):
    from gfnn.gesture.runtime import GestureModel

    r = runner.invoke(app, ["serve", "--port", "9999", "--max-fights", "3"])
    assert r.exit_code == 0, r.output
    (host, port, g, s, kw), = served
    assert host == "127.0.0.1" and port == 9999 and kw["max_fights"] == 3
    from gfnn.runtime.model import RuntimeModel

    assert isinstance(g, GestureModel) and isinstance(s, RuntimeModel)


def test_serve_without_default_models_warns_and_serves_condition_c(served, tmp_path, monkeypatch):
    import gfnn.interaction.cli as icli

    monkeypatch.setattr(icli, "DEFAULT_SWORD", tmp_path / "missing" / "sword.json")
    r = runner.invoke(app, ["serve"])
    assert r.exit_code == 0, r.output
    assert "only condition C" in r.output and "--sword-model" in r.output and "gfnn sword train" in r.output
    (_, _, g, s, _), = served
    assert g is not None and s is None


def test_serve_bad_model_or_arguments_exit_2(served, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    r = runner.invoke(app, ["serve", "--gesture-model", str(bad)])
    assert r.exit_code == 2 and "--gesture-model" in r.output and "gfnn gesture train" in r.output
    r = runner.invoke(app, ["serve", "--port", "0"])
    assert r.exit_code == 2 and "--port" in r.output
    r = runner.invoke(app, ["serve", "--max-fights", "0"])
    assert r.exit_code == 2 and "--max-fights" in r.output
    assert served == []


def test_serve_takes_a_designers_machine_with_both_presets(served, tmp_path):
    from importlib import resources

    text = resources.files("gfnn.behaviour").joinpath("machines/sword_fighting.toml").read_text()
    mine = tmp_path / "mine.toml"
    mine.write_text(text)
    r = runner.invoke(app, ["serve", "--machine", str(mine)])
    assert r.exit_code == 0, r.output
    assert served[-1][4]["machine"].label == str(mine)     # the checked machine itself, not its path
    mine.write_text(text.replace("[presets.A]", "[presets.Aggressive]"))
    r = runner.invoke(app, ["serve", "--machine", str(mine)])
    assert r.exit_code == 2 and "no preset A" in r.output and len(served) == 1   # not served


def _states_of_a_fight(app, seconds: float = 1.5) -> tuple[set[str], dict]:
    """The behaviour states the frames of one short bot fight (condition A) report, and what
    /health says (one event loop: an aiohttp app serves in one)."""
    import asyncio
    import json

    from ws_util import recv_json, start_client

    async def go():
        client = await start_client(app)
        try:
            health = await (await client.get("/health")).json()
            ws = await client.ws_connect("/ws")
            await ws.send_str(json.dumps({"type": "start", "player": "bot", "condition": "A", "bot": "aggressive",
                                          "seed": 1, "seconds": seconds}))
            assert (await recv_json(ws, 60))["type"] == "ready"
            states = set()
            while True:
                m = await recv_json(ws, 15)
                if m["type"] == "frame":
                    states.add(m["state"])
                elif m["type"] == "end":
                    return states, health
        finally:
            await client.close()
    return asyncio.run(go())


@pytest.fixture(scope="module")
def fight_models():
    from gfnn.interaction.cli import DEFAULT_GESTURE, DEFAULT_SWORD
    from gfnn.interaction.session import load_models

    return load_models(DEFAULT_GESTURE, DEFAULT_SWORD)


def _renamed_machine(tmp_path):
    from importlib import resources

    text = resources.files("gfnn.behaviour").joinpath("machines/sword_fighting.toml").read_text()
    mine = tmp_path / "mine.toml"
    mine.write_text(text.replace("Defending", "Guarding"))       # renamed everywhere: still a sword machine
    return mine


def test_the_server_runs_its_machine_in_every_fight(tmp_path, fight_models):
    """create_app(machine=...) keeps the machine for its fights (FightConfig.machine) and /health
    says which: a fight's frames report the edited machine's states, not the shipped one's."""
    import asyncio

    from gfnn.web.server import _STATE, create_app

    app = create_app(None, None, machine="greeting")
    assert app[_STATE].machine.label == "greeting"

    async def health():
        from aiohttp.test_utils import TestClient, TestServer

        async with TestClient(TestServer(app)) as c:
            return await (await c.get("/health")).json()

    assert asyncio.run(health())["machine"] == "greeting"
    mine = _renamed_machine(tmp_path)
    states, health = _states_of_a_fight(create_app(*fight_models, machine=str(mine)))
    assert "Guarding" in states and "Defending" not in states, states
    assert health["machine"] == str(mine)


def test_listen_errors_hint_at_the_option_that_is_wrong():
    """A bad --host was told "is another server running? pass --port"."""
    import socket

    from gfnn.cliutil import listen_error

    held = socket.socket()
    held.bind(("127.0.0.1", 0))
    held.listen()
    port = held.getsockname()[1]
    try:
        with socket.socket() as s, pytest.raises(OSError) as ei:
            s.bind(("127.0.0.1", port))
        assert "another server running? pass --port" in listen_error("127.0.0.1", port, ei.value)
    finally:
        held.close()
    with socket.socket() as s, pytest.raises(OSError) as ei:
        s.bind(("192.0.2.1", 0))          # TEST-NET-1: an address no machine here has
    assert "check --host" in listen_error("192.0.2.1", 8765, ei.value)
    assert "check --host" in listen_error("nohost.invalid", 8765, socket.gaierror(-2, "Name or service not known"))


def test_the_server_keeps_the_machine_it_checked_when_the_file_changes(tmp_path, fight_models):
    """The machine is read once at start: a fight started after the file was broken still
    runs the machine that passed the start-up check."""
    from gfnn.web.server import _STATE, create_app

    mine = _renamed_machine(tmp_path)
    app = create_app(*fight_models, machine=str(mine))
    mine.write_text("[broken")
    st = app[_STATE]
    assert st.machine.label == str(mine) and "Guarding" in st.machine.states
    states, health = _states_of_a_fight(app)           # a fight started after the file broke
    assert health["machine"] == str(mine) and "Guarding" in states and "Defending" not in states
