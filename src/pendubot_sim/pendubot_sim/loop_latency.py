"""The sim's loop latency over one diagnostics period: ``encoders`` publish to the answer.

A sample's latency is the monotonic time from its ``encoders`` publish to the arrival of
the next valid ``motor_voltage``. An answer that comes after later samples counts from the
oldest unanswered one, so a late answer shows its whole delay. Free of ROS: the node passes
its monotonic clock's readings [ns] in.
"""

from __future__ import annotations

import math


class LatencyWindow:
    """The loop latencies since the diagnostics were last published."""

    def __init__(self) -> None:
        self._unanswered_since_ns: int | None = None  # the oldest unanswered sample's publish
        self._latencies_ns: list[int] = []

    def published(self, now_ns: int) -> None:
        """A sample was published at monotonic time ``now_ns`` [ns]."""
        if self._unanswered_since_ns is None:
            self._unanswered_since_ns = now_ns

    def answered(self, now_ns: int) -> None:
        """A valid command arrived at monotonic time ``now_ns`` [ns]: the latency of the
        oldest unanswered sample, if any, is kept."""
        if self._unanswered_since_ns is not None:
            self._latencies_ns.append(now_ns - self._unanswered_since_ns)
            self._unanswered_since_ns = None

    def forget_unanswered(self) -> None:
        """No answer is awaited any more (the realtime watchdog applies 0 V)."""
        self._unanswered_since_ns = None

    def take(self) -> dict[str, float | int]:
        """The period's ``loop_latency_samples`` and ``loop_latency_us_median`` and
        ``loop_latency_us_p99`` [us] (nan when there were none); starts a new period."""
        latencies, self._latencies_ns = sorted(self._latencies_ns), []
        n = len(latencies)
        if n == 0:
            return {'loop_latency_samples': 0, 'loop_latency_us_median': math.nan,
                    'loop_latency_us_p99': math.nan}
        return {'loop_latency_samples': n,
                'loop_latency_us_median': latencies[n // 2] * 1e-3,
                'loop_latency_us_p99': latencies[min(n - 1, int(0.99 * n))] * 1e-3}
