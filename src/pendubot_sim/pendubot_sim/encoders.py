"""Incremental optical encoders: integer counts from the power-up angle.

An incremental encoder counts from where it was at power-up, so the reading is
``initial angle + counts * 2 pi / counts_per_rev`` with ``counts`` the nearest integer
to ``(q - initial) / resolution``; the error never exceeds half a count.
"""

from __future__ import annotations

import math

import numpy as np

from pendubot_model.run_defaults import ENCODER_COUNTS_PER_REV


class Encoders:
    """Two encoders (shoulder, elbow).

    counts_per_rev: resolution of both encoders [counts/rev] (1250 on the lab's arm);
    initial: (2,) joint angles at power-up [rad], the zero of the counts.
    """

    def __init__(self, counts_per_rev: int = ENCODER_COUNTS_PER_REV,
                 initial: tuple[float, float] = (-math.pi / 2, 0.0)) -> None:
        if isinstance(counts_per_rev, bool) or int(counts_per_rev) != counts_per_rev:
            raise ValueError(f'counts_per_rev must be an integer, got {counts_per_rev!r}')
        if counts_per_rev < 4:
            raise ValueError(f'counts_per_rev must be at least 4, got {counts_per_rev!r}')
        if len(initial) != 2 or not all(math.isfinite(a) for a in initial):
            raise ValueError(f'initial must be two finite angles, got {initial!r}')
        self.counts_per_rev = int(counts_per_rev)
        self.resolution = 2.0 * math.pi / self.counts_per_rev
        self.initial = (float(initial[0]), float(initial[1]))

    def counts(self, q1: float, q2: float) -> tuple[int, int]:
        """Integer counts of the two encoders at joint angles q1, q2 [rad]."""
        return (round((q1 - self.initial[0]) / self.resolution),
                round((q2 - self.initial[1]) / self.resolution))

    def read(self, q1: float, q2: float) -> tuple[float, float]:
        """Measured angles (2,) [rad]: power-up angle plus counts times the resolution."""
        (i1, i2), r = self.initial, self.resolution  # `counts`, written out
        return i1 + round((q1 - i1) / r) * r, i2 + round((q2 - i2) / r) * r

    def read_array(self, q: np.ndarray) -> np.ndarray:
        """Measured angles for q: (..., 2) [rad]; same rounding as `read`."""
        q = np.asarray(q, dtype=float)
        start = np.asarray(self.initial)
        return start + np.round((q - start) / self.resolution) * self.resolution
