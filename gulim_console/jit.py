"""Compiled kernels: ``kernel(signature)`` is numba's ``njit`` as the engine's hot path uses it.

On small arrays (a 7-joint arm, a few bones of a frame) every numpy call costs about a
microsecond of dispatch, more than its arithmetic, and several with cold caches, as between
engine cycles. The few kernels that replace dozens of such calls a cycle are compiled by
numba. Their signatures are given, so each is compiled (or loaded from numba's cache) when
its module is imported, never on its first call in the middle of a cycle.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from numba import njit

log = logging.getLogger(__name__)


def kernel(signature: Any) -> Callable[[Callable[..., Any]], Any]:
    """``njit(signature, cache=True)``; where numba finds nowhere to write its cache (the
    package read-only to this user and no writable home: a service's dynamic user), compiled
    without it, at every start (about 1 s), instead of the stage failing to import. Set
    ``NUMBA_CACHE_DIR`` to a writable directory to keep the cache there."""

    def compile_(fn: Callable[..., Any]) -> Any:
        try:
            return njit(signature, cache=True)(fn)
        except RuntimeError as exc:
            if "no locator available" not in str(exc):
                raise
            log.warning(
                "numba has no writable cache directory for %s: compiling at every start "
                "(set NUMBA_CACHE_DIR to keep the cache)",
                fn.__name__,
            )
            return njit(signature)(fn)

    return compile_
