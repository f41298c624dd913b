"""An operator tab without a browser: viser's websocket protocol spoken from a thread.

It does what an operator's tab does that matters to the control side: it reports a camera
(so the console counts it as a client), fills the take-control form and presses its
button, answers the console's heartbeat (a ``localStorage`` round trip), and clicks
buttons by label (EMERGENCY STOP, Re-arm). ``answer_heartbeats = False`` makes it a frozen
tab whose socket stays open. For the fault rigs, where a Chromium per process would not
fit on two cores; the browser tests drive real Chromium.
"""

from __future__ import annotations

import contextlib
import threading
import time
from typing import Any

import msgspec
import viser
import zstandard
from websockets.sync.client import connect

from gulim_console.bench.console import VIEWER_CAMERA as CAMERA


class SocketOperator:
    """One viser connection that can take control and answer like a live tab."""

    def __init__(self, port: int, token: str, name: str = "dr-socket") -> None:
        self.port, self.token, self.name = port, token, name
        self.answer_heartbeats = True
        self.answer_delay_s = 0.0
        """Answer each round trip this late [s]: a tab whose page is busy."""
        self.batches = 0
        """Frames (update batches) received."""
        self.heartbeats = 0
        self.lights: list[dict[str, Any]] = []
        """Every lighting message the tab got (lights, environment map)."""
        self.error: Exception | None = None
        """Why the reader stopped (None while it runs, or after a clean close)."""
        self._lock = threading.Lock()
        self._widgets: dict[tuple[str, str], str] = {}  # (type, label) -> uuid
        self._props: dict[str, dict[str, Any]] = {}  # uuid -> latest props
        self._html: dict[str, str] = {}  # uuid -> content
        self._closed = threading.Event()
        self._ws = self._connect()
        self._zstd = zstandard.ZstdDecompressor()
        self._thread = threading.Thread(target=self._read, name="socket-operator", daemon=True)
        self._thread.start()

    def _connect(self):
        ws = connect(
            f"ws://127.0.0.1:{self.port}",
            subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
            max_size=None,
        )
        ws.send(msgspec.msgpack.encode(CAMERA))
        return ws

    # -- reading -----------------------------------------------------------------------

    def _read(self) -> None:
        # Like viser's page: a connection the server closes is opened again (the console
        # closes tabs that connected before its guard was installed), with a fresh GUI.
        while not self._closed.is_set():
            try:
                self._read_frames()
            except Exception as exc:
                self.error = exc
            if self._closed.wait(0.2):
                return
            with self._lock:
                self._widgets.clear()
                self._props.clear()
                self._html.clear()
            try:
                self._ws = self._connect()
            except Exception as exc:  # the console is gone: keep trying, as a page does
                self.error = exc

    def _read_frames(self) -> None:
        for frame in self._ws:
            assert isinstance(frame, bytes)
            self.batches += 1
            n = int.from_bytes(frame[:8], "little")
            c = int.from_bytes(frame[8:16], "little")
            inner = msgspec.msgpack.decode(
                self._zstd.decompress(frame[16 : 16 + c], max_output_size=n)
            )
            for m in inner["messages"]:
                self._on_message(m)

    def _on_message(self, m: dict[str, Any]) -> None:
        kind = m.get("type", "")
        if kind == "LocalStorageGetItemRequestMessage":
            if self.answer_heartbeats:
                self.heartbeats += 1
                answer = {
                    "type": "LocalStorageGetItemResponseMessage",
                    "value": None,
                    "error": None,
                    "request_uuid": m["request_uuid"],
                }
                if self.answer_delay_s > 0:  # a page whose main thread is busy
                    threading.Timer(self.answer_delay_s, self._send_quietly, (answer,)).start()
                else:
                    self._send(answer)
            return
        if kind in ("EnableLightsMessage", "EnvironmentMapMessage"):
            self.lights.append(m)
            return
        uuid = m.get("uuid")
        if not isinstance(uuid, str):
            return
        with self._lock:
            if kind == "GuiRemoveMessage":
                self._props.pop(uuid, None)
                self._html.pop(uuid, None)
                for k, v in list(self._widgets.items()):
                    if v == uuid:
                        del self._widgets[k]
            elif kind == "GuiUpdateMessage":
                props = self._props.get(uuid)
                if props is not None:
                    props.update(m.get("updates", {}))
                    if "content" in m.get("updates", {}):
                        self._html[uuid] = str(m["updates"]["content"])
            elif kind.startswith("Gui") and isinstance(m.get("props"), dict):
                props = dict(m["props"])
                self._props[uuid] = props
                label = props.get("label")
                if isinstance(label, str):
                    self._widgets[(kind, label)] = uuid
                if kind == "GuiHtmlMessage":
                    self._html[uuid] = str(props.get("content", ""))

    def _send(self, msg: dict[str, Any]) -> None:
        self._ws.send(msgspec.msgpack.encode(msg))

    def _send_quietly(self, msg: dict[str, Any]) -> None:
        with contextlib.suppress(Exception):  # a late answer after the tab closed
            self._send(msg)

    def _uuid(self, kind: str, label: str, timeout_s: float = 20.0) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                uuid = self._widgets.get((kind, label))
            if uuid is not None:
                return uuid
            time.sleep(0.02)
        raise TimeoutError(f"no {kind} {label!r} on this tab after {timeout_s} s")

    # -- acting ------------------------------------------------------------------------

    def has(self, kind: str, label: str) -> bool:
        with self._lock:
            return (kind, label) in self._widgets

    def disabled(self, label: str) -> bool:
        uuid = self._uuid("GuiButtonMessage", label)
        with self._lock:
            return bool(self._props.get(uuid, {}).get("disabled", False))

    def html(self) -> str:
        """Every HTML block this tab shows, joined (the banners and panels)."""
        with self._lock:
            return "\n".join(self._html.values())

    def click(self, label: str) -> None:
        """Press a button, whatever the page would allow (as a crafted message would)."""
        self._send(
            {
                "type": "GuiUpdateMessage",
                "uuid": self._uuid("GuiButtonMessage", label),
                "updates": {"value": True},
            }
        )

    def type_text(self, label: str, value: str) -> None:
        self._send(
            {
                "type": "GuiUpdateMessage",
                "uuid": self._uuid("GuiTextMessage", label),
                "updates": {"value": value},
            }
        )

    def take_control(self, timeout_s: float = 20.0) -> None:
        """Fill the form with the token and press Take control; wait for the controls."""
        self.type_text("Your name", self.name)
        self.type_text("Operator token", self.token)
        time.sleep(0.1)  # the texts are applied before the click, in order, but settle
        self.click("Take control")
        self._uuid("GuiButtonMessage", "EMERGENCY STOP", timeout_s)

    def is_operator(self) -> bool:
        return self.has("GuiButtonMessage", "EMERGENCY STOP")

    def close(self) -> None:
        self._closed.set()
        with contextlib.suppress(Exception):
            self._ws.close()
        self._thread.join(timeout=5.0)

    def __enter__(self) -> SocketOperator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
