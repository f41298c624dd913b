"""The network address a browser tab connects from, for throttling token guesses.

viser's ``ClientHandle`` does not expose its connection; the viser server keeps the
websockets ``ServerConnection`` of every live client (``_websock_server._live_connections``
in viser 1.1.1, the version pinned here). Its ``remote_address`` is the TCP peer, which is
the browser when the console is reached directly.

Behind the TLS reverse proxy of the README (nginx or Caddy on the console's host, the
console bound to 127.0.0.1) every peer is the proxy, on loopback. From a loopback peer the
``X-Forwarded-For`` header is believed, and only its last entry: the address the proxy
itself saw (entries before it are whatever the browser sent). That needs a proxy that sets
or appends the header: Caddy does by default, nginx with
``proxy_set_header X-Forwarded-For $proxy_add_x_forwarded_for``. A client that reaches the
console directly from another host cannot name another address; a local process could,
and is trusted as the proxy is. An address that cannot be read is ``UNKNOWN``: all such
clients share one address and are throttled together, never not at all.
"""

from __future__ import annotations

import ipaddress
from typing import Any

import viser

UNKNOWN = "unknown"
"""The address of a client whose connection cannot be read (closed, or another viser)."""


def _ip(host: object) -> str | None:
    """``host`` as a canonical IP string (IPv4-mapped IPv6 as IPv4), or None."""
    if not isinstance(host, str):
        return None
    text = host.strip()
    if text.startswith("[") and "]" in text:  # "[2001:db8::1]:443"
        text = text[1 : text.index("]")]
    elif text.count(":") == 1:  # "192.0.2.7:51234"
        text = text.split(":", 1)[0]
    try:
        ip = ipaddress.ip_address(text.split("%", 1)[0])  # drop an IPv6 zone ("fe80::1%eth0")
    except ValueError:
        return None
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        ip = ip.ipv4_mapped
    return str(ip)


def _connection(client: viser.ClientHandle) -> Any:
    """The live websockets connection of ``client``, or None."""
    server = getattr(getattr(client, "_viser_server", None), "_websock_server", None)
    connections = getattr(server, "_live_connections", None)
    return connections.get(client.client_id) if isinstance(connections, dict) else None


def _forwarded_for(connection: Any) -> str | None:
    """The last ``X-Forwarded-For`` entry of the connection's opening request, or None."""
    headers = getattr(getattr(connection, "request", None), "headers", None)
    if headers is None:
        return None
    entries = [e for h in headers.get_all("X-Forwarded-For") for e in h.split(",")]
    return _ip(entries[-1]) if entries else None


def client_address(client: viser.ClientHandle | None, trust_forwarded: bool = True) -> str:
    """The IP address ``client`` connects from, e.g. "127.0.0.1" or "2001:db8::7".

    Args:
        client: A connected viser client (None, e.g. a tab already gone: ``UNKNOWN``).
        trust_forwarded: Believe the last ``X-Forwarded-For`` entry when the peer is on
            loopback (the reverse proxy). False: always the TCP peer.

    Returns:
        The address without port, or ``UNKNOWN`` when it cannot be read.
    """
    connection = _connection(client) if client is not None else None
    if connection is None:
        return UNKNOWN
    try:
        peer_address = connection.remote_address
    except Exception:  # a transport already torn down
        return UNKNOWN
    peer = _ip(peer_address[0]) if isinstance(peer_address, tuple) and peer_address else None
    if peer is None:
        return UNKNOWN
    if trust_forwarded and ipaddress.ip_address(peer).is_loopback:
        forwarded = _forwarded_for(connection)
        if forwarded is not None:
            return forwarded
    return peer
