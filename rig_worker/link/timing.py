"""Soft real-time pacing of a 1 kHz loop on a general-purpose OS, and what it measured.

Deadline scheduling on the monotonic clock: tick k is due at t0 + k * period; the loop waits
for it (in `select` on the link socket, so frames are received as they arrive) and never
catches up in a burst: when a whole deadline has passed, the missed ones are counted and
skipped (the schedule moves on by whole periods). A tick that starts more than LATE_FRACTION
of a period after its deadline is late.

Optional, where the OS allows (documented in docs/rig-link.md): pinning the loop thread to one
CPU (`cpu`), SCHED_FIFO real-time priority (`rt_priority`, needs CAP_SYS_NICE or an rtprio
limit), and a 1 us timer slack (PR_SET_TIMERSLACK) so sleeps end close to the deadline.
"""

from __future__ import annotations

import ctypes
import logging
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

log = logging.getLogger("roadlab.link")

LATE_FRACTION = 0.25  # a tick starting > 25 % of a period after its deadline is late
_PR_SET_TIMERSLACK = 29


@dataclass(frozen=True)
class RealTimeOptions:
    """cpu: pin the loop thread to this CPU (None: leave it); rt_priority: SCHED_FIFO priority 1..99 (None: off)."""

    cpu: int | None = None
    rt_priority: int | None = None


def apply_real_time(options: RealTimeOptions) -> dict[str, Any]:
    """Configure the calling thread; returns what was granted (for the run report). Never raises."""
    granted: dict[str, Any] = {"cpu": None, "rt_priority": None, "timer_slack_ns": None}
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)  # not find_library: it runs ldconfig (tens of ms)
        if libc.prctl(_PR_SET_TIMERSLACK, 1000, 0, 0, 0) == 0:
            granted["timer_slack_ns"] = 1000
    except (OSError, AttributeError):
        pass
    if options.cpu is not None:
        try:
            os.sched_setaffinity(0, {options.cpu})
            granted["cpu"] = options.cpu
        except (OSError, ValueError) as exc:
            log.warning("could not pin the loop to CPU %s: %s", options.cpu, exc)
    if options.rt_priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(options.rt_priority))
            granted["rt_priority"] = options.rt_priority
        except (OSError, AttributeError) as exc:
            log.warning(
                "SCHED_FIFO priority %s not granted (%s): running at normal priority",
                options.rt_priority,
                exc,
            )
    return granted


class LoopStats:
    """Per-tick timing of one run: periods between tick starts, lateness, late and missed deadlines."""

    def __init__(self, capacity: int, period_s: float) -> None:
        self.period_s = period_s
        self.periods_s = np.zeros(max(capacity, 1))
        self.lateness_s = np.zeros(max(capacity, 1))
        self.n = 0
        self.late = 0
        self.missed = 0
        self._last_start: float | None = None

    def tick(self, start: float, deadline: float, skipped: int) -> None:
        late = start - deadline
        if self._last_start is not None and self.n < self.periods_s.size:
            self.periods_s[self.n] = start - self._last_start
            self.lateness_s[self.n] = late
            self.n += 1
        self._last_start = start
        if late > LATE_FRACTION * self.period_s:
            self.late += 1
        self.missed += skipped

    def summary(self) -> dict[str, Any]:
        p = self.periods_s[: self.n]
        if p.size == 0:
            return {"ticks": 0, "late": self.late, "missed": self.missed}
        q = np.percentile(p, [50, 99, 99.9]) * 1e6
        jitter = np.abs(p - self.period_s) * 1e6
        return {
            "ticks": int(self.n + 1),
            "period_us": {
                "p50": float(q[0]),
                "p99": float(q[1]),
                "p99_9": float(q[2]),
                "max": float(p.max() * 1e6),
            },
            "jitter_us": {"rms": float(np.sqrt(np.mean(jitter**2))), "p99": float(np.percentile(jitter, 99))},
            "lateness_us_p99": float(np.percentile(self.lateness_s[: self.n], 99) * 1e6),
            "late": int(self.late),
            "missed": int(self.missed),
        }


class DeadlineClock:
    """t0 + k * period deadlines; `overrun(now)` skips (and counts) deadlines that passed entirely."""

    def __init__(self, t0: float, period_s: float) -> None:
        self.next = t0
        self.period_s = period_s

    def overrun(self, now: float) -> int:
        """Whole periods `now` is past the current deadline; the deadline moves on by as many."""
        behind = int((now - self.next) // self.period_s)
        if behind > 0:
            self.next += behind * self.period_s
            return behind
        return 0

    def advance(self) -> None:
        self.next += self.period_s

    def nudge(self, seconds: float) -> None:
        """Shift the schedule (phase tracking of the rig's cycle)."""
        self.next += seconds
