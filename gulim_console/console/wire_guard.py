"""What a browser tab may send the console's viser server, and who may open a share link.

viser trusts its own client: a frame that does not decode, names an unknown message type
or misses a field ends that tab's connection with a traceback in the log; a
``GuiUpdateMessage`` naming anything but ``value`` fails an assertion (or, naming one of
viser's internal fields such as ``update_cb`` or ``removed``, overwrites it), and a value
of the wrong type is cast or raises. A ``ShareUrlRequest`` from any tab opens viser's
public share tunnel. Every tab can send any of these, supervisors included.

The guard stands between the socket and viser. Each frame a tab sends is decoded and
checked against the message's own schema before viser sees it; GUI updates must name an
input widget the sending tab can reach, only its ``value``, and a value of the kind the
widget holds. A frame that fails is dropped and counted by reason (``WireGuard.dropped``),
and the first few of each reason are logged, then one in a thousand: a flood costs a
counter, not a log. Share links are refused unless ``allow_share(client_id)`` says yes
(the console: ``--allow-share-url`` and the calling tab holds the control lease).

Hooks into viser (checked by ``install``, which raises ``UnsupportedViserError`` when one is
missing): each connection's ``recv`` (reached through ``WebsockServer._live_connections``
in a connect callback), ``_handle_incoming_message`` of the server and of each connection
(a last net for handler exceptions), the registered ``ShareUrlRequest`` and
``ShareUrlDisconnect`` handlers, and the GUI APIs' ``_gui_input_handle_from_uuid``.

Cost: the guard decodes a frame twice before viser decodes it once more (its own msgpack read
and schema check, then viser's decoder as the last word): 20–40 µs for a GUI or camera
message, 1–2 ms for a 1 MiB upload part (the console takes no uploads).
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
import numbers
import threading
from collections.abc import Callable
from typing import Any

import msgspec
import viser
import viser.infra
from viser import _messages

from gulim_console.errors import GulimError

log = logging.getLogger(__name__)

LOG_FIRST = 5
"""Drops of one reason logged one by one before the log thins out."""
LOG_EVERY = 1000
"""After the first ``LOG_FIRST``, every this many-th drop of a reason is logged."""

REASONS = (
    "undecodable",
    "unknown_type",
    "malformed",
    "unknown_widget",
    "unknown_property",
    "bad_value",
    "handler_error",
    "share_refused",
)
"""Why a message was dropped, the keys of ``WireGuard.dropped``:

- ``undecodable``: a text frame, not msgpack, or not a map with a string ``type``.
- ``unknown_type``: ``type`` names no viser message, or one whose schema the guard
  cannot check (server-to-client messages only).
- ``malformed``: a known type with unknown or missing fields, or fields of the wrong type.
- ``unknown_widget``: a GUI update for a widget the sending tab cannot reach.
- ``unknown_property``: a GUI update naming anything but ``value``.
- ``bad_value``: a GUI value of another kind than the widget's (or not finite).
- ``handler_error``: viser's handler raised anyway (the guard missed something).
- ``share_refused``: a share-link request or disconnect that ``allow_share`` refused.
"""

_DETAIL_CHARS = 60


class UnsupportedViserError(GulimError):
    """The installed viser lacks a hook the wire guard needs (viser changed)."""


def plausible_value(current: object, new: object) -> bool:
    """True when ``new`` is a value viser's client could send for a widget holding ``current``.

    viser casts the value it receives to the type of the value it holds
    (``GuiApi._handle_gui_updates``): ``str`` of anything, ``bool`` of anything, and a
    ``TypeError`` or ``ValueError`` for the rest. Only values the cast keeps meaning for
    pass: booleans for booleans, finite numbers for numbers, strings for strings, and
    sequences of the same length and element kind for tuples.

    Args:
        current: the widget's value now (server side).
        new: the value a tab sent, as msgpack decoded it.
    """
    if isinstance(current, tuple):
        if not isinstance(new, (list, tuple)):
            return False
        if not current:
            return all(isinstance(x, (bool, int, float, str)) for x in new)
        return len(new) == len(current) and all(_plausible_scalar(current[0], x) for x in new)
    return _plausible_scalar(current, new)


def _plausible_scalar(current: object, new: object) -> bool:
    if isinstance(current, bool):
        return isinstance(new, bool)
    if isinstance(current, numbers.Real) and not isinstance(current, bool):
        if isinstance(new, bool):
            return False
        return isinstance(new, int) or (isinstance(new, float) and math.isfinite(new))
    if isinstance(current, str):
        return isinstance(new, str)
    return False  # no viser widget a client updates holds anything else


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= _DETAIL_CHARS else text[: _DETAIL_CHARS - 1] + "…"


@dataclasses.dataclass(frozen=True)
class _Schema:
    """What the guard knows of one viser message type."""

    cls: type[_messages.Message]
    fields: frozenset[str]
    checkable: bool
    """msgspec can validate it against its annotations."""


def _schemas() -> dict[str, _Schema]:
    out: dict[str, _Schema] = {}
    for cls in _messages.Message.get_subclasses():
        if not dataclasses.is_dataclass(cls):
            continue
        try:
            msgspec.convert({}, cls)
            checkable = True
        except msgspec.ValidationError:
            checkable = True  # a missing field: msgspec understood the type
        except TypeError:
            checkable = False  # an annotation msgspec cannot validate
        fields = frozenset(f.name for f in dataclasses.fields(cls))
        out[cls.__name__] = _Schema(cls, fields, checkable)
    return out


class WireGuard:
    """Counts and drops what tabs may not send; guards the share link.

    Made by ``install``; the console keeps it as ``ConsoleApp.wire``. Counters are read from
    any thread; everything else runs on viser's event loop.
    """

    def __init__(self, server: viser.ViserServer, allow_share: Callable[[int], bool]) -> None:
        self._server = server
        self._ws = server._websock_server
        self._allow_share = allow_share
        self._schemas = _schemas()
        self._lock = threading.Lock()
        self._dropped = dict.fromkeys(REASONS, 0)
        self._guarded: set[int] = set()
        self.shares_started = 0
        """Share-link requests passed on to viser (each may open a public tunnel)."""

    @property
    def dropped(self) -> dict[str, int]:
        """Messages dropped so far, by reason (every key of ``REASONS``, zeros included)."""
        with self._lock:
            return dict(self._dropped)

    # -- the verdict on one frame -----------------------------------------------------

    def check(self, client_id: int, raw: object) -> tuple[str, str] | None:
        """Why the frame ``raw`` from ``client_id`` must be dropped, or None to pass it on.

        Returns:
            ``(reason, detail)``: ``reason`` one of ``REASONS``, ``detail`` a short text for
            the log (attacker-controlled parts truncated).
        """
        try:
            return self._verdict(client_id, raw)
        except Exception as exc:  # msgspec's RecursionError on deep nesting, and the unforeseen
            return "undecodable", f"unreadable ({type(exc).__name__})"

    def _verdict(self, client_id: int, raw: object) -> tuple[str, str] | None:
        if not isinstance(raw, bytes):
            return "undecodable", "text frame"
        try:
            mapping = msgspec.msgpack.decode(raw)
        except msgspec.DecodeError:
            return "undecodable", "not msgpack"
        if not isinstance(mapping, dict) or not isinstance(mapping.get("type"), str):
            return "undecodable", "not a message (no type)"
        name = mapping.pop("type")
        schema = self._schemas.get(name)
        if schema is None:
            return "unknown_type", _short(name)
        if not schema.checkable:
            return "unknown_type", f"{name} (not a client message)"
        extra = [k for k in mapping if k not in schema.fields]
        if extra:
            return "malformed", f"{name}: unknown field {_short(extra[0])}"
        try:
            msgspec.convert(mapping, schema.cls)
            # What viser does with it next; after the schema check it should not raise.
            message = _messages.Message.deserialize(raw)
        except Exception as exc:
            return "malformed", f"{name}: {_short(str(exc))}"
        if isinstance(message, _messages.GuiUpdateMessage):
            return self._check_gui_update(client_id, message)
        return None

    def _check_gui_update(
        self, client_id: int, message: _messages.GuiUpdateMessage
    ) -> tuple[str, str] | None:
        handle = self._server.gui._gui_input_handle_from_uuid.get(message.uuid)
        if handle is None:
            client = self._server.get_clients().get(client_id)
            if client is not None:
                handle = client.gui._gui_input_handle_from_uuid.get(message.uuid)
        if handle is None or handle._impl.removed:
            return "unknown_widget", _short(message.uuid)
        if list(message.updates) != ["value"]:
            return "unknown_property", _short(sorted(map(str, message.updates)))
        current, new = handle._impl.value, message.updates["value"]
        if not plausible_value(current, new):
            return "bad_value", f"{type(new).__name__} for a {type(current).__name__} widget"
        return None

    def _drop(
        self, reason: str, client_id: int, detail: str, exc: BaseException | None = None
    ) -> None:
        with self._lock:
            self._dropped[reason] += 1
            n = self._dropped[reason]
        if n <= LOG_FIRST or n % LOG_EVERY == 0:
            log.warning(
                "dropped a message from client %d: %s, %s (#%d of this kind)",
                client_id,
                reason,
                detail,
                n,
                # One traceback per process: a handler error means the guard has a gap.
                exc_info=exc if n == 1 else None,
            )

    # -- hooks ------------------------------------------------------------------------

    def _hook(self) -> None:
        ws = self._ws
        # Replace viser's handlers, which open or close the tunnel for any tab.
        ws.unregister_handler(_messages.ShareUrlRequest)
        ws.register_handler(_messages.ShareUrlRequest, self._on_share_request)
        ws.unregister_handler(_messages.ShareUrlDisconnect)
        ws.register_handler(_messages.ShareUrlDisconnect, self._on_share_disconnect)
        self._net(ws, "server")
        ws.on_client_connect(self._on_connect)
        ws.on_client_disconnect(self._on_disconnect)
        # Tabs that reconnected before the guard existed (a restarted console) are closed;
        # they reconnect at once, through the guard.
        loop = ws._background_event_loop
        for client_id, connection in list(ws._live_connections.items()):
            if client_id not in self._guarded and loop is not None:
                asyncio.run_coroutine_threadsafe(connection.close(), loop)

    async def _on_connect(self, conn: viser.infra.WebsockClientConnection) -> None:
        # Runs before viser reads the connection's first frame (infra awaits every connect
        # callback first), after viser's own callbacks registered the tab's handlers.
        client_id = conn.client_id
        connection = self._ws._live_connections.get(client_id)
        if connection is None:
            return
        self._guard_recv(client_id, connection)
        self._net(conn, f"client {client_id}")
        self._guarded.add(client_id)

    async def _on_disconnect(self, conn: viser.infra.WebsockClientConnection) -> None:
        self._guarded.discard(conn.client_id)

    def _guard_recv(self, client_id: int, connection: Any) -> None:
        recv = connection.recv

        async def guarded_recv(decode: bool | None = None) -> Any:
            while True:
                raw = await recv(decode)
                verdict = self.check(client_id, raw)
                if verdict is None:
                    return raw
                self._drop(verdict[0], client_id, verdict[1])
                await asyncio.sleep(0)  # a flood of bad frames must not starve other tabs

        connection.recv = guarded_recv

    def _net(self, handler: viser.infra.WebsockMessageHandler, who: str) -> None:
        dispatch = handler._handle_incoming_message

        async def guarded_dispatch(client_id: viser.infra.ClientId, message: Any) -> None:
            try:
                await dispatch(client_id, message)
            except Exception as exc:
                self._drop(
                    "handler_error", client_id, f"{type(message).__name__} at {who}: {exc!r}", exc
                )

        setattr(handler, "_handle_incoming_message", guarded_dispatch)  # noqa: B010

    # -- share links --------------------------------------------------------------------

    def _on_share_request(
        self, client_id: viser.infra.ClientId, message: _messages.ShareUrlRequest
    ) -> None:
        if not self._allow_share(client_id):
            self._drop("share_refused", client_id, "ShareUrlRequest")
            return
        self.shares_started += 1
        log.warning("client %d opens a public share link to the console", client_id)
        self._in_thread(self._server.request_share_url)

    def _on_share_disconnect(
        self, client_id: viser.infra.ClientId, message: _messages.ShareUrlDisconnect
    ) -> None:
        if not self._allow_share(client_id):
            self._drop("share_refused", client_id, "ShareUrlDisconnect")
            return
        log.info("client %d closes the public share link", client_id)
        self._in_thread(self._server.disconnect_share_url)

    @staticmethod
    def _in_thread(fn: Callable[[], object]) -> None:
        # viser's tunnel calls block (an HTTP round trip, then a wait for the tunnel): never
        # on the event loop.
        def run() -> None:
            try:
                fn()
            except Exception:
                log.exception("share link")

        threading.Thread(target=run, name="console-share-url", daemon=True).start()


def install(
    server: viser.ViserServer, allow_share: Callable[[int], bool] = lambda _: False
) -> WireGuard:
    """Put a ``WireGuard`` between ``server``'s websocket and viser; call right after creating it.

    Connections opened before the call (tabs reconnecting to a restarted console) are closed;
    they reconnect through the guard.

    Args:
        server: a running viser server (viser 1.1).
        allow_share: called with the client id of every share-link request or disconnect;
            False refuses it. The default refuses every one.

    Returns:
        The guard, for its counters.

    Raises:
        UnsupportedViserError: this viser lacks a hook the guard needs.
    """
    _require_hooks(server)
    guard = WireGuard(server, allow_share)
    guard._hook()
    return guard


def _require_hooks(server: viser.ViserServer) -> None:
    ws = getattr(server, "_websock_server", None)
    missing = [
        what
        for what, ok in (
            ("ViserServer._websock_server", ws is not None),
            (
                "WebsockServer._live_connections",
                isinstance(getattr(ws, "_live_connections", None), dict),
            ),
            ("WebsockServer._handle_incoming_message", hasattr(ws, "_handle_incoming_message")),
            ("WebsockServer._background_event_loop", hasattr(ws, "_background_event_loop")),
            (
                "a ShareUrlRequest handler",
                _messages.ShareUrlRequest in getattr(ws, "_incoming_handlers", {}),
            ),
            (
                "a ShareUrlDisconnect handler",
                _messages.ShareUrlDisconnect in getattr(ws, "_incoming_handlers", {}),
            ),
            ("ViserServer.request_share_url", hasattr(server, "request_share_url")),
            ("ViserServer.disconnect_share_url", hasattr(server, "disconnect_share_url")),
            (
                "GuiApi._gui_input_handle_from_uuid",
                isinstance(getattr(server.gui, "_gui_input_handle_from_uuid", None), dict),
            ),
        )
        if not ok
    ]
    if missing:
        raise UnsupportedViserError(
            f"viser {viser.__version__} lacks what the console's wire guard hooks into: "
            + ", ".join(missing)
        )
