"""Per-client limits, so that one client cannot crowd out the others: a request rate and a
number of RQL programs running at once, per API key (or, without a valid key, per client
address). Over either, the API answers 429 with ``Retry-After``.

Why per key and not global: a hostile or buggy robot should slow only itself. Keys that are
not in ``settings.api_keys`` share their address's allowance, so inventing keys buys nothing.
``/healthz`` and ``/readyz`` are never limited (an orchestrator's probes must always answer).
"""

from __future__ import annotations

import asyncio
import hmac
import math
import sys
import threading
import time

from starlette.types import ASGIApp, Receive, Scope, Send

from api.deps import SESSION_COOKIE, key_user
from api.errors import error_response
from engine.settings import Settings
from rql.budget import configure_long_runs

EXEMPT = frozenset(("/healthz", "/readyz"))
RQL_PATHS = frozenset(("/rql", "/rql/explain"))
TARPIT_S = 0.5  # a 429 is sent this late: a client that ignores Retry-After cannot spin
SWITCH_INTERVAL_S = 0.001  # how long a busy thread may keep the interpreter from the others
MAX_CLIENTS = 10_000  # buckets kept; the idlest are dropped beyond this


def serve_fairly(settings: Settings, limits: KeyLimits) -> None:
    """Process-wide set-up of a server: long RQL runs take turns (``rql_max_long_runs``,
    rql/budget.py), and a thread busy in Python hands the interpreter over after 1 ms
    instead of 5, so the event loop and short queries wait at most that for a long one."""
    configure_long_runs(settings.rql_max_long_runs or None, lambda: limits.in_flight)
    sys.setswitchinterval(SWITCH_INTERVAL_S)


class KeyLimits:
    """Token buckets (``rate_limit_per_s``, bursts of twice that) and RQL slots
    (``rql_max_concurrent_per_key``), per client; thread-safe."""

    def __init__(self, settings: Settings) -> None:
        self.rate = settings.rate_limit_per_s
        self.burst = max(2 * self.rate, 1.0)
        self.max_concurrent = settings.rql_max_concurrent_per_key
        self._known = list(settings.api_keys)
        self._lock = threading.Lock()
        self._buckets: dict[str, tuple[float, float]] = {}  # client -> (tokens, at)
        self._running: dict[str, int] = {}
        self.in_flight = 0  # requests being answered (probes aside), kept by RateLimit

    def client(self, key: str | None, address: str | None) -> str:
        """Who a request counts against: its key's user if the key is valid, else its
        address."""
        if key:
            for known in self._known:
                if hmac.compare_digest(known.encode(), key.encode()):
                    return key_user(key)
        return f"addr-{address or 'unknown'}"

    def take(self, client: str) -> float | None:
        """Take one request's token: None when allowed, else seconds until one is back."""
        if self.rate <= 0:
            return None
        now = time.monotonic()
        with self._lock:
            tokens, at = self._buckets.get(client, (self.burst, now))
            tokens = min(self.burst, tokens + (now - at) * self.rate)
            if tokens < 1.0:
                self._buckets[client] = (tokens, now)
                return (1.0 - tokens) / self.rate
            self._buckets[client] = (tokens - 1.0, now)
            if len(self._buckets) > MAX_CLIENTS:
                self._forget_idlest()
        return None

    def _forget_idlest(self) -> None:
        idle = sorted(self._buckets.items(), key=lambda kv: kv[1][1])
        for client, _ in idle[: len(idle) // 2]:
            if not self._running.get(client):
                del self._buckets[client]

    def enter_rql(self, client: str) -> bool:
        """Take one of the client's RQL slots; False when all are taken."""
        with self._lock:
            n = self._running.get(client, 0)
            if n >= self.max_concurrent:
                return False
            self._running[client] = n + 1
            return True

    def leave_rql(self, client: str) -> None:
        with self._lock:
            left = self._running[client] - 1
            if left:
                self._running[client] = left
            else:
                del self._running[client]

    def busy_message(self) -> str:
        return (f"this client already runs {self.max_concurrent} RQL programs at once (the "
                "limit, ROBOBRAIN_RQL_MAX_CONCURRENT_PER_KEY); wait for one to finish")


def request_key(scope: Scope) -> str | None:
    """The API key a request carries (header, bearer token or the visualizer's cookie)."""
    key = None
    for name, value in scope.get("headers", ()):
        if name == b"x-api-key":
            return value.decode("latin-1")
        if name == b"authorization" and value[:7].lower() == b"bearer ":
            key = value[7:].decode("latin-1").strip()
        elif name == b"cookie" and key is None:
            for part in value.decode("latin-1").split(";"):
                k, _, v = part.strip().partition("=")
                if k == SESSION_COOKIE and v:
                    key = v
    return key


def client_of(limits: KeyLimits, scope: Scope) -> str:
    client = scope.get("client")
    return limits.client(request_key(scope), client[0] if client else None)


class RateLimit:
    """ASGI middleware: one token per request from the client's bucket, and one of its RQL
    slots for ``POST /rql`` and ``/rql/explain`` while they run; else 429, answered before
    the body is read (a client over its limits costs the server next to nothing)."""

    def __init__(self, app: ASGIApp, *, limits: KeyLimits) -> None:
        self.app = app
        self.limits = limits

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["path"] in EXEMPT:
            await self.app(scope, receive, send)
            return
        limits = self.limits
        client = client_of(limits, scope)
        wait = limits.take(client)
        if wait is not None:
            await self._refuse_rate(wait, scope, receive, send)
            return
        rql_slot = scope["path"] in RQL_PATHS and scope["method"] == "POST"
        if rql_slot and not limits.enter_rql(client):
            await asyncio.sleep(TARPIT_S)
            await error_response(429, "too_many_requests", limits.busy_message(),
                                 {"limit": limits.max_concurrent},
                                 headers={"Retry-After": "1"})(scope, receive, send)
            return
        limits.in_flight += 1  # long RQL runs step aside while this is > their number
        try:
            await self.app(scope, receive, send)
        finally:
            limits.in_flight -= 1
            if rql_slot:
                limits.leave_rql(client)

    async def _refuse_rate(self, wait: float, scope: Scope, receive: Receive,
                           send: Send) -> None:
        await asyncio.sleep(TARPIT_S)
        retry = max(1, math.ceil(wait - TARPIT_S))
        await error_response(
            429, "too_many_requests",
            f"too many requests from this client (ROBOBRAIN_RATE_LIMIT_PER_S = "
            f"{self.limits.rate:g} per second); retry after {retry} s",
            {"limit_per_s": self.limits.rate}, headers={"Retry-After": str(retry)},
        )(scope, receive, send)
