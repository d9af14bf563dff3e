"""Sign-in rate limit: failed attempts per (user name, client) and per client in a sliding window.

In memory, per server process (several processes behind a balancer each count their own): it
slows password guessing down to `login_max_failures` tries per window and user, and one client to
four times that over all names. A successful sign-in clears its (user, client) count."""

from __future__ import annotations

import threading
import time
from collections import deque

CLIENT_FACTOR = 4  # one client may fail this many times the per-user limit, summed over user names
MAX_KEYS = 100_000  # bound on the memory of the limiter: the oldest keys are dropped first


class LoginLimiter:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._failures: dict[tuple[str, str], deque[float]] = {}
        self._refused: dict[str, float] = {}  # client -> when its last refusal was logged

    def _recent(self, key: tuple[str, str], window_s: float, now: float) -> deque[float]:
        times = self._failures.get(key)
        if times is None:
            return deque()
        while times and times[0] <= now - window_s:
            times.popleft()
        if not times:
            del self._failures[key]
        return times

    def retry_after(self, user: str, client: str, max_failures: int, window_s: float) -> float:
        """0 when a sign-in may be tried now, else seconds until it may."""
        now = time.monotonic()
        with self._lock:
            waits = []
            for key, limit in (
                ((user.lower(), client), max_failures),
                (("", client), max_failures * CLIENT_FACTOR),
            ):
                times = self._recent(key, window_s, now)
                if len(times) >= limit:
                    waits.append(times[len(times) - limit] + window_s - now)
            return max(waits, default=0.0)

    def failed(self, user: str, client: str) -> None:
        now = time.monotonic()
        with self._lock:
            if len(self._failures) >= MAX_KEYS:
                for key in list(self._failures)[: MAX_KEYS // 10]:
                    del self._failures[key]
            for key in ((user.lower(), client), ("", client)):
                self._failures.setdefault(key, deque(maxlen=1000)).append(now)

    def first_refusal(self, client: str, window_s: float) -> bool:
        """True for the first refused sign-in of `client` within `window_s` (the one worth logging)."""
        now = time.monotonic()
        with self._lock:
            last = self._refused.get(client)
            if last is not None and now - last < window_s:
                return False
            if len(self._refused) >= MAX_KEYS:
                self._refused.clear()
            self._refused[client] = now
            return True

    def succeeded(self, user: str, client: str) -> None:
        with self._lock:
            self._failures.pop((user.lower(), client), None)

    def clear(self) -> None:
        with self._lock:
            self._failures.clear()
            self._refused.clear()


limiter = LoginLimiter()
