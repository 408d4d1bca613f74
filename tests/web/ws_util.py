"""Shared by the socket tests (test_server.py, test_play_server.py): an aiohttp test client on
an application, and receiving JSON messages with a timeout."""

from __future__ import annotations

import json

import aiohttp
from aiohttp.test_utils import TestClient, TestServer


async def start_client(app) -> TestClient:
    client = TestClient(TestServer(app))
    await client.start_server()
    return client


async def recv_json(ws, timeout: float = 10.0) -> dict:
    """The next message, which must be a JSON text frame."""
    msg = await ws.receive(timeout=timeout)
    assert msg.type == aiohttp.WSMsgType.TEXT, msg
    return json.loads(msg.data)
