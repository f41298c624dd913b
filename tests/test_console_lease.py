"""Token guessing is limited per address across connections, not only per connection.

A reload is a new connection (a new client id), so the per-connection lock-out alone let a
tab guess five tokens per reload. ``ControlLease`` also counts wrong tokens per source
address: after ``FREE_FAILURES_PER_SOURCE`` each attempt from that address is refused
until a delay that doubles per wrong token has passed. Time is a fake clock: no test sleeps.
"""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gulim_console.console.app import ConsoleConfig
from gulim_console.console.lease import (
    BACKOFF_FIRST_S,
    BACKOFF_MAX_S,
    FREE_FAILURES_PER_SOURCE,
    MAX_FAILED_CLAIMS,
    MIN_TOKEN_CHARS,
    ControlLease,
    backoff_s,
    new_token,
)
from gulim_console.errors import ConfigError

TOKEN = "lease-test-token"
ADDRESS = "192.0.2.7"
OTHER = "198.51.100.4"


class FakeClock:
    """Monotonic seconds that move only when told."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now

    def advance(self, s: float) -> None:
        self.now += s


def _lease() -> tuple[ControlLease, FakeClock]:
    clock = FakeClock()
    return ControlLease(TOKEN, clock=clock), clock


def _fail_until_throttled(lease: ControlLease, source: str) -> None:
    """The free wrong tokens from ``source``, one connection each (a reload every time)."""
    for n in range(FREE_FAILURES_PER_SOURCE):
        assert not lease.claim(100 + n, "guess", "x", source=source).granted
        lease.forget(100 + n)


def test_reconnecting_from_the_same_address_stays_throttled() -> None:
    lease, _ = _lease()
    _fail_until_throttled(lease, ADDRESS)
    for client_id in range(200, 240):  # 40 reloads, each a fresh client id
        result = lease.claim(client_id, "guess", "x", source=ADDRESS)
        assert not result.granted and "try again" in result.reason
        lease.forget(client_id)
    backoff = lease.backoff(ADDRESS)
    assert backoff is not None and backoff.failures == FREE_FAILURES_PER_SOURCE


def test_forgetting_a_client_keeps_its_address_count() -> None:
    lease, _ = _lease()
    assert not lease.claim(1, "guess", "x", source=ADDRESS).granted
    lease.forget(1)
    backoff = lease.backoff(ADDRESS)
    assert backoff is not None and backoff.failures == 1


def test_another_address_is_not_throttled() -> None:
    lease, _ = _lease()
    _fail_until_throttled(lease, ADDRESS)
    assert not lease.claim(300, "guess", "x", source=OTHER).granted  # checked, just wrong
    assert lease.claim(301, TOKEN, "dr-lee", source=OTHER).granted
    assert not lease.claim(302, TOKEN, "x", source=ADDRESS).granted  # still waiting


def test_back_off_doubles_with_each_wrong_token_up_to_the_cap() -> None:
    lease, clock = _lease()
    waits = []
    for n in range(FREE_FAILURES_PER_SOURCE + 12):
        result = lease.claim(n, "guess", "x", source=ADDRESS)
        assert not result.granted and result.reason.startswith("wrong operator token")
        waits.append(result.retry_after_s)
        clock.advance(result.retry_after_s)  # wait exactly as long as told
    free = FREE_FAILURES_PER_SOURCE - 1
    assert waits[:free] == [0.0] * free
    throttled = waits[free:]
    assert throttled[0] == BACKOFF_FIRST_S
    for before, after in itertools.pairwise(throttled):
        assert after == min(2 * before, BACKOFF_MAX_S)
    assert throttled[-1] == BACKOFF_MAX_S


@given(st.integers(min_value=1, max_value=10_000))
def test_back_off_never_shrinks_and_never_passes_the_cap(failures: int) -> None:
    assert 0.0 <= backoff_s(failures) <= backoff_s(failures + 1) <= BACKOFF_MAX_S


def test_right_token_during_the_back_off_is_refused() -> None:
    lease, clock = _lease()
    _fail_until_throttled(lease, ADDRESS)
    clock.advance(BACKOFF_FIRST_S * 0.99)
    result = lease.claim(50, TOKEN, "dr-lee", source=ADDRESS)
    assert not result.granted and result.retry_after_s == pytest.approx(BACKOFF_FIRST_S * 0.01)
    assert lease.holder is None


def test_waiting_attempts_do_not_lengthen_the_wait() -> None:
    lease, clock = _lease()
    _fail_until_throttled(lease, ADDRESS)
    for _ in range(20):
        lease.claim(60, "guess", "x", source=ADDRESS)
    clock.advance(BACKOFF_FIRST_S)
    assert lease.claim(61, TOKEN, "dr-lee", source=ADDRESS).granted


def test_right_token_after_the_delay_is_granted_and_clears_the_address() -> None:
    lease, clock = _lease()
    _fail_until_throttled(lease, ADDRESS)
    clock.advance(BACKOFF_FIRST_S)
    result = lease.claim(70, TOKEN, "dr-lee", source=ADDRESS)
    assert result.granted and lease.is_holder(70)
    assert lease.backoff(ADDRESS) is None
    assert not lease.claim(71, "guess", "x", source=ADDRESS).granted
    assert lease.claim(72, TOKEN, "dr-kim", source=ADDRESS).granted  # counting starts over


@given(st.lists(st.sampled_from([ADDRESS, OTHER, "203.0.113.1"]), max_size=40))
def test_an_address_is_throttled_by_its_own_wrong_tokens_only(sources: list[str]) -> None:
    lease, _ = _lease()  # the clock stands still: once throttled, an address stays so
    counted: dict[str, int] = {}
    for client_id, source in enumerate(sources):  # every attempt on a fresh connection
        result = lease.claim(client_id, "guess", "x", source=source)
        lease.forget(client_id)
        if counted.get(source, 0) < FREE_FAILURES_PER_SOURCE:
            counted[source] = counted.get(source, 0) + 1
            assert result.reason.startswith("wrong operator token")
        else:
            assert "try again" in result.reason
    for source in (ADDRESS, OTHER, "203.0.113.1"):
        backoff = lease.backoff(source)
        assert (backoff.failures if backoff else 0) == counted.get(source, 0)


def test_without_a_source_only_the_connection_is_limited() -> None:
    lease, _ = _lease()  # the positional call of callers that do not know the address
    for _ in range(MAX_FAILED_CLAIMS):
        assert not lease.claim(7, "guess", "x").granted
    assert "reload" in lease.claim(7, TOKEN, "x").reason
    assert lease.claim(8, TOKEN, "x").granted


def test_a_connection_is_still_locked_out_after_its_own_wrong_tokens() -> None:
    lease, clock = _lease()
    for _ in range(MAX_FAILED_CLAIMS):
        lease.claim(9, "guess", "x", source=ADDRESS)
        clock.advance(BACKOFF_MAX_S)
    result = lease.claim(9, TOKEN, "x", source=ADDRESS)
    assert not result.granted and "reload" in result.reason


# --- token length ---------------------------------------------------------------------


@given(st.text(max_size=MIN_TOKEN_CHARS - 1))
def test_tokens_shorter_than_12_are_refused_by_the_lease(token: str) -> None:
    with pytest.raises(ValueError, match="12 characters"):
        ControlLease(token)


@given(st.text(min_size=1, max_size=MIN_TOKEN_CHARS - 1).filter(lambda t: t.strip() == t))
def test_tokens_shorter_than_12_are_refused_by_the_console_config(token: str) -> None:
    with pytest.raises(ConfigError, match="12 characters"):
        ConsoleConfig(operator_token=token)


def test_a_padded_short_token_is_refused_by_the_console_config() -> None:
    with pytest.raises(ConfigError, match="12 characters"):
        ConsoleConfig(operator_token="   short-token   ")  # 11 characters once stripped


def test_generated_tokens_are_accepted() -> None:
    for _ in range(50):
        token = new_token()
        assert len(token) == MIN_TOKEN_CHARS
        ControlLease(token)
        ConsoleConfig(operator_token=token)
