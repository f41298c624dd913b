"""The e-stop as the operator presses it: click or key in the real page → ``EStop`` on the bus.

Used by ``gulim bench console`` with the demo running on the same machine. Each press is
timed from the moment the input is sent to the page (Playwright's mouse click at the
button's centre, or the Escape key) to the arrival of ``EStop(engaged=True)`` on a bus
subscriber of the bench, so it holds everything a person waits for: the page's main thread
getting to the event, the websocket, the console and Zenoh. Between presses the operator
re-arms with the Re-arm button once the robot side reports the e-stop, and the next press
comes after a random pause. Also timed: a JavaScript round trip into the page (how long any
input waits for that page's main thread).
"""

from __future__ import annotations

import random
import threading
import time
from typing import Any

import numpy as np
import zenoh

from gulim_console.bus import keys, messages
from gulim_console.errors import GulimError, MessageError

METHODS = ("click", "key")


class _EStopWatch:
    def __init__(self, session: zenoh.Session) -> None:
        self._lock = threading.Lock()
        self.seen: list[tuple[float, messages.EStop]] = []
        self._sub = session.declare_subscriber(keys.CONTROL_ESTOP, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        t = time.monotonic()
        try:
            msg = messages.decode(sample.payload.to_bytes(), messages.EStop)
        except MessageError:
            return
        with self._lock:
            self.seen.append((t, msg))

    def first_after(self, t0: float, engaged: bool, timeout_s: float) -> float:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                for t, m in self.seen:
                    if t >= t0 and m.engaged == engaged and m.source.startswith("console:"):
                        return t
            time.sleep(0.002)
        raise GulimError(f"no EStop(engaged={engaged}) on the bus within {timeout_s:.0f} s")

    def close(self) -> None:
        self._sub.undeclare()


def _pct(values: list[float], q: float) -> float:
    return round(float(np.percentile(values, q)), 1) if values else float("nan")


def measure(page: Any, session: zenoh.Session, presses: int, seed: int = 0) -> dict[str, Any]:
    """Press the e-stop ``presses`` times, alternately by mouse and by key; the figures [ms].

    Args:
        page: the operator's Playwright page (it holds the lease).
        session: a Zenoh session on the demo's bus.
        presses: presses in all (half by mouse, half by the Escape key).
        seed: of the pauses between presses.
    """
    rng = random.Random(seed)
    watch = _EStopWatch(session)
    lat: dict[str, list[float]] = {m: [] for m in METHODS}
    roundtrip: list[float] = []
    try:
        button = page.get_by_role("button", name="EMERGENCY STOP")
        rearm = page.get_by_role("button", name="Re-arm")
        for i in range(presses):
            method = METHODS[i % 2]
            t = time.monotonic()
            page.evaluate("1")
            roundtrip.append(1e3 * (time.monotonic() - t))
            time.sleep(rng.uniform(0.3, 0.8))
            # Where the button is now (a notice above it may have come or gone), untimed.
            button.scroll_into_view_if_needed(timeout=60_000)
            box = button.bounding_box(timeout=60_000)
            if box is None:
                page.screenshot(path="/tmp/gulim-estop-missing.png")
                raise GulimError("the EMERGENCY STOP button is not on the operator's page")
            x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
            t0 = time.monotonic()
            if method == "click":
                page.mouse.click(x, y)
            else:
                page.keyboard.press("Escape")
            try:
                lat[method].append(1e3 * (watch.first_after(t0, True, 60.0) - t0))
                # Re-arm as the operator would, once the page offers it (the robot side
                # says it is in e-stop), then wait for the re-arm on the bus.
                t1 = time.monotonic()
                rearm.click(timeout=60_000)
                watch.first_after(t1, False, 60.0)
            except Exception as exc:
                shot = "/tmp/gulim-estop-press-failed.png"
                page.screenshot(path=shot)
                raise GulimError(
                    f"e-stop press {i + 1} of {presses} ({method}): {exc}; the page is in {shot}"
                ) from exc
    finally:
        watch.close()
    both = lat["click"] + lat["key"]
    return {
        "estop_presses": len(both),
        "estop_to_bus_ms_p50": _pct(both, 50),
        "estop_to_bus_ms_p99": _pct(both, 99),
        "estop_to_bus_ms_max": round(max(both), 1) if both else float("nan"),
        "estop_click_to_bus_ms_p50": _pct(lat["click"], 50),
        "estop_click_to_bus_ms_p99": _pct(lat["click"], 99),
        "estop_key_to_bus_ms_p50": _pct(lat["key"], 50),
        "estop_key_to_bus_ms_p99": _pct(lat["key"], 99),
        "page_roundtrip_ms_p50": _pct(roundtrip, 50),
        "page_roundtrip_ms_p99": _pct(roundtrip, 99),
        "estop_to_bus_ms": [round(v, 1) for v in both],
    }
