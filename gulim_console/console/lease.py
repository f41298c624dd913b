"""The control lease: which browser tab, if any, is the operator.

Exactly one viser client holds the lease; every other client is a supervisor. A client
gets the lease by presenting the operator token (printed when the console starts, or
given with ``--operator-token`` / ``GULIM_OPERATOR_TOKEN``). Presenting the token while
someone else holds the lease is an explicit take-over: the previous holder becomes a
supervisor. The lease knows nothing of viser or the bus; the console asks it on every
callback whether the calling client id is the holder.

Guessing is limited twice. A connection (client id) that presents ``MAX_FAILED_CLAIMS``
wrong tokens is refused until it reloads; a reload is a new connection, so the address it
comes from (``source``) is throttled as well, across connections: after
``FREE_FAILURES_PER_SOURCE`` wrong tokens from one address, each further attempt from it
is refused unchecked until a delay has passed that doubles with every wrong token
(``BACKOFF_FIRST_S``, then twice that, ... up to ``BACKOFF_MAX_S``). The right token
after the delay clears the address. Time comes from the ``clock`` the lease is given.
"""

from __future__ import annotations

import hmac
import math
import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

MAX_FAILED_CLAIMS = 5
"""Wrong tokens a client may present before it is refused for the rest of its connection."""
MIN_TOKEN_CHARS = 12
"""Shortest operator token accepted; ``new_token()`` draws exactly this many."""
FREE_FAILURES_PER_SOURCE = 3
"""Wrong tokens from one address before every further attempt from it has to wait."""
BACKOFF_FIRST_S = 1.0
"""Wait [s] after the ``FREE_FAILURES_PER_SOURCE``-th wrong token; doubles with each next one."""
BACKOFF_MAX_S = 300.0
"""Longest wait [s] between two attempts from one address."""


def new_token() -> str:
    """A fresh operator token: 12 URL-safe characters (72 bits)."""
    return secrets.token_urlsafe(9)


@dataclass(frozen=True)
class Holder:
    """Who holds the lease."""

    client_id: int
    operator: str
    """The operator's name, which also names their profile."""


class ClaimResult(NamedTuple):
    """What a claim did."""

    granted: bool
    previous: Holder | None
    """The holder that was displaced by this claim (a take-over), if any."""
    reason: str
    retry_after_s: float = 0.0
    """How long [s] the claim's address must wait before its next attempt is checked."""


@dataclass(frozen=True)
class SourceBackoff:
    """Wrong tokens from one address, and until when its attempts are refused."""

    failures: int
    retry_at: float
    """Clock time [s] before which an attempt from this address is refused unchecked."""


def backoff_s(failures: int) -> float:
    """The wait [s] after the ``failures``-th wrong token from one address.

    0 for the first ``FREE_FAILURES_PER_SOURCE - 1``, then ``BACKOFF_FIRST_S`` doubling per
    wrong token, capped at ``BACKOFF_MAX_S``.
    """
    if failures < FREE_FAILURES_PER_SOURCE:
        return 0.0
    doublings = min(failures - FREE_FAILURES_PER_SOURCE, 62)  # 2**62 s is past any cap
    return min(BACKOFF_FIRST_S * 2.0**doublings, BACKOFF_MAX_S)


class ControlLease:
    """Thread-safe lease: one holder at most, token-checked claims, explicit release.

    Args:
        token: The operator token, at least ``MIN_TOKEN_CHARS`` characters.
        clock: Monotonic time [s] for the per-address back-off (tests pass a fake one).
    """

    def __init__(self, token: str, clock: Callable[[], float] = time.monotonic) -> None:
        if len(token) < MIN_TOKEN_CHARS:
            raise ValueError(f"the operator token needs at least {MIN_TOKEN_CHARS} characters")
        self._token = token.encode()
        self._clock = clock
        self._lock = threading.Lock()
        self._holder: Holder | None = None
        self._failed: dict[int, int] = {}
        self._sources: dict[str, SourceBackoff] = {}

    @property
    def holder(self) -> Holder | None:
        with self._lock:
            return self._holder

    def is_holder(self, client_id: int) -> bool:
        """True when ``client_id`` holds the lease now (checked on every operator callback)."""
        with self._lock:
            return self._holder is not None and self._holder.client_id == client_id

    def claim(self, client_id: int, token: str, operator: str, source: str = "") -> ClaimResult:
        """Take the lease with ``token``; displaces the current holder (explicit take-over).

        Args:
            client_id: The connection claiming.
            token: What it presented.
            operator: The operator's name.
            source: The address it connects from (``client_address.client_address``);
                attempts are throttled per address across connections. "" (unknown to
                the caller) skips that limit and keeps only the per-connection one.

        Returns:
            Granted or not, whom it displaced, why, and how long the address must wait.
        """
        with self._lock:
            now = self._clock()
            if self._failed.get(client_id, 0) >= MAX_FAILED_CLAIMS:
                return ClaimResult(False, None, "too many wrong tokens; reload the page")
            backoff = self._sources.get(source) if source else None
            if backoff is not None and now < backoff.retry_at:
                # Refused unchecked: a guess during the wait learns nothing and costs nothing.
                wait = backoff.retry_at - now
                why = f"too many wrong tokens from {source}; try again in {math.ceil(wait)} s"
                return ClaimResult(False, None, why, wait)
            # Constant-time comparison: the token is the only secret between a tab and control.
            if not hmac.compare_digest(token.strip().encode(), self._token):
                self._failed[client_id] = self._failed.get(client_id, 0) + 1
                if not source:
                    return ClaimResult(False, None, "wrong operator token")
                failures = (backoff.failures if backoff is not None else 0) + 1
                wait = backoff_s(failures)
                self._sources[source] = SourceBackoff(failures, now + wait)
                why = "wrong operator token" + (
                    f"; next try in {math.ceil(wait)} s" if wait > 0 else ""
                )
                return ClaimResult(False, None, why, wait)
            previous = self._holder
            if previous is not None and previous.client_id == client_id:
                previous = None
            self._holder = Holder(client_id, operator)
            self._failed.pop(client_id, None)
            if source:
                self._sources.pop(source, None)
            return ClaimResult(True, previous, "taken over" if previous else "granted")

    def backoff(self, source: str) -> SourceBackoff | None:
        """The wrong tokens counted against ``source`` and its wait, if any."""
        with self._lock:
            return self._sources.get(source)

    def release(self, client_id: int) -> Holder | None:
        """Drop the lease if ``client_id`` holds it; returns the holder that was dropped."""
        with self._lock:
            if self._holder is None or self._holder.client_id != client_id:
                return None
            dropped, self._holder = self._holder, None
            return dropped

    def forget(self, client_id: int) -> Holder | None:
        """A client disconnected: drop its lease (if any) and its failed-claim count.

        Its address keeps its back-off: reconnecting must not start the guessing over.
        """
        with self._lock:
            self._failed.pop(client_id, None)
            if self._holder is None or self._holder.client_id != client_id:
                return None
            dropped, self._holder = self._holder, None
            return dropped
