"""The light view: the page with the 3D view drawn at reduced resolution, for PCs with no GPU.

On a PC without a graphics card the browser draws the 3D view in software, and its main
thread, which also handles the EMERGENCY STOP click, is busy drawing: on a two-core machine
beside the demo a click waited 0.3–1.4 s to reach the bus. viser's page reads a fixed pixel
ratio from its address (``?fixedDpr=0.3``: the scene at 30 % of the CSS resolution), and
then the same click took 0.1–0.3 s. The console cannot change a page's resolution after it
has loaded, so a tab whose page answers slowly (``pacing``'s round trip) is shown a notice
with the link; following it reloads the page (an operator then takes control again).

What the console can change without a reload it changes at once for that tab alone: viser's
default scene casts shadows from a light with three shadow cascades (three more passes over
the whole scene every frame) and lights it with an environment map; a slow tab gets plain
lights, no shadows and no environment map (``plain_lighting``). Quick tabs keep both (the
shadows under the grippers help judge their height above the table).
"""

from __future__ import annotations

import html

import viser

from gulim_console.console.panels import AMBER, MUTED

LIGHT_DPR = 0.3
"""Pixel ratio of the light view's 3D canvas (of CSS pixels)."""
SLOW_RTT_S = 0.15
"""A page answering slower than this [s] is told about the light view."""
FAST_RTT_S = 0.08
"""... and the notice goes again once it answers faster than this [s]."""


def light_url(dpr: float = LIGHT_DPR) -> str:
    """The light view's address, relative to the page (keeps host, port and path)."""
    return f"?fixedDpr={dpr:g}"


def notice_html(rtt_s: float, dpr: float = LIGHT_DPR) -> str:
    """The notice a slow tab shows: how slow, why it matters, the link."""
    url = html.escape(light_url(dpr))
    return (
        f'<div style="border:2px solid {AMBER};border-radius:6px;padding:4px 10px;'
        f'margin:2px 0"><b style="color:{AMBER}">This PC draws the 3D view slowly</b>'
        f'<div style="font-size:0.95em;color:{MUTED}">the page answers in '
        f"{rtt_s * 1e3:.0f} ms, and the EMERGENCY STOP waits for it; shadows are off. "
        f'<a href="{url}">Open the light view</a> (3D at {dpr * 100:.0f} % resolution; '
        "an operator takes control again after it loads).</div></div>"
    )


def plain_lighting(client: viser.ClientHandle) -> None:
    """Draw ``client``'s scene with the default lights only: no shadows, no environment map."""
    client.scene.configure_default_lights(enabled=True, cast_shadow=False)
    client.scene.configure_environment_map(hdri=None)


class SlowTabNotice:
    """One tab's notice: shown while its page is slow, hidden once it is quick again.

    The first time the tab is slow its lighting is made plain (``plain_lighting``) for
    good: switching back and forth would redraw the scene's materials each time.
    """

    def __init__(self, client: viser.ClientHandle, order: float, dpr: float = LIGHT_DPR):
        self._client = client
        self._dpr = dpr
        self._handle = client.gui.add_html("", order=order, visible=False)
        self.shown = False
        self.plain = False
        """The tab's lighting was made plain."""

    def update(self, rtt_s: float | None) -> None:
        """Follow the tab's round-trip estimate [s] (None: not measured yet)."""
        if rtt_s is None:
            return
        if rtt_s > SLOW_RTT_S:
            if not self.plain:
                plain_lighting(self._client)
                self.plain = True
            content = notice_html(rtt_s, self._dpr)
            # The figure moves by milliseconds every probe: redraw only on 50 ms steps.
            if not self.shown or abs(rtt_s * 1e3 - self._shown_ms) >= 50:
                self._handle.content = content
                self._shown_ms = rtt_s * 1e3
            if not self.shown:
                self._handle.visible = True
                self.shown = True
        elif rtt_s < FAST_RTT_S and self.shown:
            self._handle.visible = False
            self.shown = False

    _shown_ms = 0.0
