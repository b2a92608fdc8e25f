"""The executive's clock: free-running (as fast as possible) or the wall clock, whose deadlines are re-based on a late
step (no catch-up bursts), and the timing figures of a run (compute time, lateness, deadline misses, jitter).

Part of :mod:`marths.loop.executive` (which re-exports every name).
"""

from __future__ import annotations

import time

import numpy as np


class FreeClock:
    """As fast as possible (rehearsal, campaigns): no waiting, no deadlines."""

    realtime = False

    def __init__(self, period_s: float):
        self.period_ns = int(round(period_s * 1e9))

    def start(self, now_ns: int) -> None:
        self.deadline = now_ns

    def wait(self, now_ns: int) -> tuple[int, bool]:
        """Called after a step's work; returns (lateness of the next step's start in ns, missed)."""
        return 0, False


class WallClock(FreeClock):
    """Each step starts at its deadline (sleeping, then spinning the last ``spin_us``); a step that starts late
    re-bases the deadlines on itself: the next deadline is one period after the late start, never a burst."""

    realtime = True

    def __init__(self, period_s: float, spin_us: float = 300.0, clock=None, sleep=None, yield_gil: bool = False):
        """``spin_us``: the last part of each wait is a busy wait (the sleep before it may overrun by tens of us;
        a spin of the whole period keeps the CPU awake, at the price of the core)."""
        super().__init__(period_s)
        self.spin_ns = int(spin_us * 1e3)
        self._clock = clock or time.perf_counter_ns
        self._sleep = sleep or time.sleep
        self.yield_gil = bool(yield_gil)

    def start(self, now_ns: int) -> None:
        self.deadline = now_ns + self.period_ns

    def wait(self, now_ns: int) -> tuple[int, bool]:
        """Wait for the next deadline; returns (lateness of the next step's start, ns; whether it is late)."""
        clock = self._clock
        d = self.deadline
        if now_ns > d:                       # the next step is already late: start it now, re-base on it
            self.deadline = now_ns + self.period_ns
            return now_ns - d, True
        rest = d - now_ns - self.spin_ns
        if rest > 0:
            self._sleep(rest / 1e9)
        t = clock()
        if self.yield_gil:                   # let a model thread run while waiting (a few us of jitter)
            while t < d:
                time.sleep(0)
                t = clock()
        else:
            while t < d:
                t = clock()
        late = t - d
        if late > self.period_ns // 10:      # woken too late (the sleep overran): a miss, and re-base on it
            self.deadline = t + self.period_ns
            return late, True
        self.deadline = d + self.period_ns
        return late, False


def timing_summary(compute_ns: np.ndarray, lateness_ns: np.ndarray, missed: np.ndarray, starts_ns: np.ndarray,
                   period_s: float) -> dict:
    """Per-step compute time and lateness percentiles, deadline misses (count and longest run), the closest and
    widest spacing of consecutive plant steps (jitter)."""
    n = len(compute_ns)
    if n == 0:
        return {"deadline_misses": 0, "longest_miss_run": 0, "lateness_us_p99": None, "compute_us_p999": None}
    c = compute_ns / 1e3
    lat = lateness_ns / 1e3
    runs, cur = 0, 0
    for m in missed:
        cur = cur + 1 if m else 0
        runs = max(runs, cur)
    out = {"deadline_misses": int(np.count_nonzero(missed)), "longest_miss_run": int(runs),
           "lateness_us_p50": float(np.percentile(lat, 50)), "lateness_us_p99": float(np.percentile(lat, 99)),
           "lateness_us_max": float(lat.max()), "compute_us_p50": float(np.percentile(c, 50)),
           "compute_us_p99": float(np.percentile(c, 99)), "compute_us_p999": float(np.percentile(c, 99.9)),
           "compute_us_max": float(c.max())}
    if n > 1:
        gaps = np.diff(starts_ns) / 1e3
        out.update({"step_gap_us_min": float(gaps.min()), "step_gap_us_max": float(gaps.max()),
                    "jitter_us_p99": float(np.percentile(np.abs(gaps - period_s * 1e6), 99))})
    return out
