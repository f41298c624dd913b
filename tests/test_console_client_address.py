"""The address a viser client connects from: a real ViserServer and websocket on loopback.

The console throttles token guesses per address (``ControlLease.claim(..., source=)``), so
the address must be the peer's, or, behind the reverse proxy on loopback, the last
``X-Forwarded-For`` entry (the one the proxy wrote; earlier ones are the browser's).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from types import SimpleNamespace

import msgspec
import pytest
import viser
from hypothesis import given
from hypothesis import strategies as st
from websockets.sync.client import ClientConnection, connect

from gulim_console.console.client_address import UNKNOWN, client_address
from tests.buslib import free_port
from tests.socket_operator import CAMERA


class Server:
    """A ViserServer that keeps each connecting client's handle."""

    def __init__(self) -> None:
        self.port = free_port()
        self.viser = viser.ViserServer(host="127.0.0.1", port=self.port, verbose=False)
        self.clients: list[viser.ClientHandle] = []
        self._connected = threading.Condition()
        self.viser.on_client_connect(self._on_connect)

    def _on_connect(self, client: viser.ClientHandle) -> None:
        with self._connected:
            self.clients.append(client)
            self._connected.notify_all()

    def connect(
        self, headers: dict[str, str] | None = None
    ) -> tuple[ClientConnection, viser.ClientHandle]:
        """A websocket speaking viser's subprotocol, and the server's handle of it."""
        n = len(self.clients)
        ws = connect(
            f"ws://127.0.0.1:{self.port}",
            subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
            additional_headers=headers,
        )
        # viser counts a client as connected at its first camera report, as a page sends.
        ws.send(msgspec.msgpack.encode(CAMERA))
        with self._connected:
            assert self._connected.wait_for(lambda: len(self.clients) > n, timeout=20.0)
            return ws, self.clients[n]


@pytest.fixture
def server() -> Iterator[Server]:
    s = Server()
    try:
        yield s
    finally:
        s.viser.stop()


def test_a_direct_client_is_read_as_loopback(server: Server) -> None:
    ws, client = server.connect()
    try:
        assert client_address(client) == "127.0.0.1"
    finally:
        ws.close()


def test_behind_the_proxy_the_last_forwarded_entry_is_the_address(server: Server) -> None:
    # The browser wrote the first entry (anything it likes), the proxy appended the second.
    ws, client = server.connect({"X-Forwarded-For": "203.0.113.9, 198.51.100.4"})
    try:
        assert client_address(client) == "198.51.100.4"
        assert client_address(client, trust_forwarded=False) == "127.0.0.1"
    finally:
        ws.close()


def test_an_unreadable_forwarded_entry_falls_back_to_the_peer(server: Server) -> None:
    ws, client = server.connect({"X-Forwarded-For": "198.51.100.4, not-an-address"})
    try:
        assert client_address(client) == "127.0.0.1"
    finally:
        ws.close()


def test_a_client_that_is_gone_or_missing_is_unknown(server: Server) -> None:
    ws, client = server.connect()
    ws.close()
    pause = threading.Event()
    for _ in range(200):  # the server drops the connection a moment after the close
        if client_address(client) == UNKNOWN:
            break
        pause.wait(0.05)
    assert client_address(client) == UNKNOWN
    assert client_address(None) == UNKNOWN


# --- peers that loopback cannot produce: a stand-in connection --------------------------


def _fake_client(peer: tuple[object, ...], forwarded: list[str]) -> viser.ClientHandle:
    headers = SimpleNamespace(get_all=lambda name: forwarded if name == "X-Forwarded-For" else [])
    conn = SimpleNamespace(remote_address=peer, request=SimpleNamespace(headers=headers))
    websock = SimpleNamespace(_live_connections={3: conn})
    return SimpleNamespace(client_id=3, _viser_server=SimpleNamespace(_websock_server=websock))  # type: ignore[return-value]


def test_a_remote_peer_cannot_name_another_address() -> None:
    client = _fake_client(("192.0.2.7", 50123), ["10.9.9.9"])
    assert client_address(client) == "192.0.2.7"


@given(st.ip_addresses(v=4), st.integers(1, 65535))
def test_an_ipv4_mapped_peer_reads_as_ipv4(ip: object, port: int) -> None:
    client = _fake_client((f"::ffff:{ip}", port, 0, 0), [])
    assert client_address(client) == str(ip)


@given(st.ip_addresses(v=6), st.integers(1, 65535))
def test_forwarded_ipv6_with_a_port_reads_without_it(ip: object, port: int) -> None:
    client = _fake_client(("::1", 443, 0, 0), [f"203.0.113.1, [{ip}]:{port}"])
    expected = getattr(ip, "ipv4_mapped", None) or ip
    assert client_address(client) == str(expected)
