"""Each tab gets scene updates only as fast as its page answers (console/pacing.py).

The rule is pure and tested with hypothesis; then the real console with the synthetic
operator moving the skeleton, one tab that answers its probes at once and one whose page
answers 400 ms late (a weak PC): the slow tab gets far fewer windows, the fast one keeps the
scene rate, and only the slow one is shown the light view's link (console/light_view.py).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gulim_console.bus.session import BusConfig, open_session
from gulim_console.console.app import ConsoleApp, ConsoleConfig
from gulim_console.console.light_view import SLOW_RTT_S
from gulim_console.console.pacing import PacingConfig, interval_s, smoothed_rtt_s
from gulim_console.stages.capture import CaptureStageConfig, run_synthetic
from gulim_console.stages.runner import in_thread, join_all
from tests.buslib import connect, free_port, wait_listening
from tests.socket_operator import SocketOperator

CFG = PacingConfig()
rtts = st.floats(0.0, 100.0, allow_nan=False)


@given(rtts)
def test_the_spacing_stays_between_the_scene_rate_and_once_a_second(rtt_s: float) -> None:
    gap = interval_s(rtt_s, CFG)
    assert CFG.min_interval_s <= gap <= CFG.max_interval_s


@given(rtts, rtts)
def test_a_slower_page_never_gets_updates_more_often(a: float, b: float) -> None:
    lo, hi = sorted((a, b))
    assert interval_s(lo, CFG) <= interval_s(hi, CFG)


def test_a_responsive_or_unmeasured_tab_gets_the_full_rate_and_a_busy_one_is_spaced() -> None:
    assert interval_s(None, CFG) == CFG.min_interval_s
    assert interval_s(0.005, CFG) == CFG.min_interval_s
    assert interval_s(0.3, CFG) == pytest.approx(0.6)


@given(st.floats(0.0, 10.0), st.floats(0.0, 10.0))
def test_the_estimate_backs_off_at_once_and_recovers_slowly(prev: float, new: float) -> None:
    est = smoothed_rtt_s(prev, new, CFG)
    if new > prev:
        assert est == pytest.approx(new)  # rise = 1: a busy page is believed at once
    else:
        assert new - 1e-9 <= est <= prev + 1e-9
        assert est >= prev - CFG.fall * (prev - new) - 1e-9


@pytest.fixture
def console(tmp_path: Path) -> Iterator[ConsoleApp]:
    zport = free_port()
    console_session = open_session(BusConfig(listen=(f"tcp/127.0.0.1:{zport}",)))
    test_session = connect(zport)
    cfg = ConsoleConfig(
        port=free_port(), operator_token="pacing-test-token", profile_dir=tmp_path / "p"
    )
    app = ConsoleApp(console_session, cfg)
    stop = threading.Event()
    threads = [
        in_thread("console", app.serve, stop),
        in_thread(
            "capture", lambda s: run_synthetic(test_session, CaptureStageConfig(30.0), s), stop
        ),
    ]
    try:
        wait_listening(cfg.port)
        yield app
    finally:
        errors = join_all(threads, stop)
        app.close()
        test_session.close()
        console_session.close()
    assert not errors, errors


@pytest.mark.e2e
def test_a_tab_whose_page_answers_late_gets_fewer_updates_and_a_quick_one_keeps_the_rate(
    console: ConsoleApp,
) -> None:
    quick = SocketOperator(console.cfg.port, "")
    slow = SocketOperator(console.cfg.port, "")
    slow.answer_delay_s = 0.4
    try:
        deadline = time.monotonic() + 30.0
        ids = set()
        while time.monotonic() < deadline:
            ids = set(console.server.get_clients())
            if len(ids) == 2 and all(console.pacer.rtt_s(i) is not None for i in ids):
                break
            time.sleep(0.1)
        assert len(ids) == 2, "both tabs connected and probed"
        quick_id = min(ids, key=lambda i: console.pacer.rtt_s(i) or 0.0)
        quick_rtt_max = 0.0

        def watch_quick(seconds: float) -> None:
            nonlocal quick_rtt_max
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                quick_rtt_max = max(quick_rtt_max, console.pacer.rtt_s(quick_id) or 0.0)
                time.sleep(0.05)

        watch_quick(2.0)  # the slow tab's estimate settles; the scene has loaded
        q0, s0 = quick.batches, slow.batches
        watch_quick(4.0)
        n_quick, n_slow = quick.batches - q0, slow.batches - s0
        # The skeleton moves at 30 Hz: a quick tab gets most of it; the slow page answers
        # in 0.4 s, so it is spaced at 0.8 s: about 5 windows in 4 s (one per probe
        # period at most besides, from its own stream).
        assert n_quick > 40, n_quick
        assert n_slow < n_quick / 3, (n_slow, n_quick)
        slow_id = max(ids, key=lambda i: console.pacer.rtt_s(i) or 0.0)
        assert console.pacer.interval_s(slow_id) > 0.5
        # The slow page is told why the e-stop waits for it, and where the light view is.
        assert "Open the light view" in slow.html() and "?fixedDpr=0.3" in slow.html()
        # ... and its scene is lit plainly (no shadow cascades, no environment map).
        assert {"type": "EnableLightsMessage", "enabled": True, "cast_shadow": False} in [
            {k: m[k] for k in ("type", "enabled", "cast_shadow") if k in m} for m in slow.lights
        ]
        assert any(
            m["type"] == "EnvironmentMapMessage" and m.get("hdri_data") is None for m in slow.lights
        )
        # The quick tab is left alone, as long as it stayed quick: on a machine busy with
        # other work even a tab that answers at once can read slow for a moment.
        if quick_rtt_max < SLOW_RTT_S:
            assert "light view" not in quick.html()
            assert quick.lights == []
    finally:
        quick.close()
        slow.close()
