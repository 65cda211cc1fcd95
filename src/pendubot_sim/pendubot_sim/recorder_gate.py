"""The lockstep sim's recorder gate: the loop runs at most a window ahead of its recorders.

Recorders report on ``recorder_progress`` the newest sample time up to which they have
recorded everything. The gate keeps, per recorder, that time and when it was last heard
from; the loop may step from sample time ``t`` [ns] while ``t`` is at most the step limit,
``slowest + (window - 1) * step`` [ns] (no recorder: no limit). An answer that would take the
loop past the limit is held until the slowest recorder catches up, or leaves, or is dropped
for silence (`RecorderGate.sweep`). Free of ROS: the node passes sample times, its
monotonic clock and the period in.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

#: [s] a recorder heard from less recently than this is never taken for one that left.
RECORDER_GRACE = 0.5


@dataclass
class _Recorder:
    recorded_ns: int  # sample time up to which every message is recorded [ns]
    heard_s: float  # monotonic time of its last report [s]


@dataclass(frozen=True)
class Departure:
    """A recorder the gate no longer waits for: it ``left`` (its publisher is gone) or was
    dropped (silent for ``silent_s`` [s], longer than the timeout)."""

    name: str
    left: bool
    silent_s: float


class RecorderGate:
    """Holds lockstep steps back for the slowest recorder (see the module's docstring).

    ``holds``: how often an answer had to wait; ``dropped``: recorders dropped for silence.
    ``held``: the answer [V] waiting for a slow recorder (None: none).
    """

    def __init__(self, window: int, grace_s: float = RECORDER_GRACE) -> None:
        """window: steps the loop may run ahead of the slowest recorder (>= 1); grace_s [s]:
        a recorder heard from less recently is never taken for one that left."""
        if window < 1:
            raise ValueError(f'window must be at least 1 step, not {window}')
        self.window = window
        self.grace_s = grace_s
        self._recorders: dict[str, _Recorder] = {}
        self.limit_ns = math.inf
        self.held: float | None = None
        self.holds = 0
        self.dropped = 0

    def __len__(self) -> int:
        """The recorders the gate waits for."""
        return len(self._recorders)

    def report(self, name: str, stamp_ns: int | None, t_ns: int, now_s: float,
               step_ns: int) -> bool:
        """A report of recorder ``name``: every message up to sample time ``stamp_ns`` [ns]
        recorded (None: none yet). A new recorder has what comes from the current sample
        ``t_ns`` [ns] on. now_s: monotonic time [s]; step_ns: the sample period [ns].

        Returns whether the recorder is new. ValueError for a report that names no recorder.
        """
        if not name:
            raise ValueError('a progress report names no recorder')
        entry = self._recorders.get(name)
        if entry is None:
            self._recorders[name] = _Recorder(t_ns if stamp_ns is None else stamp_ns, now_s)
        else:
            if stamp_ns is not None:
                entry.recorded_ns = max(entry.recorded_ns, stamp_ns)
            entry.heard_s = now_s
        self._update_limit(step_ns)
        return entry is None

    def admit(self, command: float, t_ns: int) -> bool:
        """Whether the loop may step from sample time ``t_ns`` [ns] with ``command`` [V] now;
        if not, ``command`` is held (in place of any answer held before)."""
        if t_ns > self.limit_ns:
            if self.held is None:
                self.holds += 1
            self.held = command
            return False
        self.held = None
        return True

    def release(self, t_ns: int) -> float | None:
        """The held answer [V] once the loop may step from ``t_ns`` [ns] (it is then no longer
        held); None while it must wait or when none is held."""
        if self.held is None or t_ns > self.limit_ns:
            return None
        command, self.held = self.held, None
        return command

    def sweep(self, publishers: int, now_s: float, timeout_s: float,
              step_ns: int) -> list[Departure]:
        """Drop the recorders that left or went silent, oldest heard from first.

        publishers: how many publish on ``recorder_progress`` now (fewer than the recorders
        known: that many left; the ones silent longest beyond the grace are taken for them);
        a recorder silent for more than ``timeout_s`` [s] is dropped. now_s: monotonic time
        [s]; step_ns: the sample period [ns]. Returns the departures, in that order.
        """
        left = len(self._recorders) - publishers
        departures = []
        for name, entry in sorted(self._recorders.items(), key=lambda item: item[1].heard_s):
            silent = now_s - entry.heard_s
            if left > 0 and silent > self.grace_s:
                left -= 1
                departures.append(Departure(name, True, silent))
            elif silent > timeout_s:
                self.dropped += 1
                departures.append(Departure(name, False, silent))
            else:
                continue
            del self._recorders[name]
        self._update_limit(step_ns)
        return departures

    def _update_limit(self, step_ns: int) -> None:
        if not self._recorders:
            self.limit_ns = math.inf
        else:
            slowest = min(entry.recorded_ns for entry in self._recorders.values())
            self.limit_ns = slowest + (self.window - 1) * step_ns
