"""Debian's Chromium, headless, as every browser benchmark and test launches it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

CHROMIUM = Path("/usr/bin/chromium")
"""Debian's ``chromium`` package; Playwright drives it instead of a downloaded browser."""

CHROMIUM_ARGS = [
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    # This machine has no internet: without these Chromium keeps phoning home.
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    # Background tabs (supervisors) would otherwise be throttled.
    "--disable-background-timer-throttling",
    "--disable-renderer-backgrounding",
    "--disable-backgrounding-occluded-windows",
]
"""Software WebGL (SwiftShader) is what headless Chromium falls back to without a GPU."""

BENCH_TOKEN = "bench-operator-token"
"""The operator token the benchmarks start their consoles with (``GULIM_OPERATOR_TOKEN``)."""


def take_control(page: Any, token: str = BENCH_TOKEN) -> None:
    """Enter the operator token in a Playwright ``page``; wait until it holds the lease.

    The engine moves the arms only while a tab holds control, so a benchmark that wants
    the engine's real work has one tab take it.
    """
    page.get_by_text("Take control").first.click(timeout=60_000)
    page.locator("xpath=//label[normalize-space()='Operator token']/following::input[1]").fill(
        token, timeout=60_000
    )
    page.get_by_role("button", name="Take control").click(timeout=60_000)
    page.get_by_text("You are the OPERATOR").wait_for(timeout=60_000)
