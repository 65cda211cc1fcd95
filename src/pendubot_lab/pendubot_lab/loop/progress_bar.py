"""A plain-text progress bar over an ensemble's runs: in-process ones, then graph runs.

Free of ROS; what the experiment and the scorecard show while their ensembles run.
"""

from __future__ import annotations

import sys
import time

#: [s of wall clock per s of simulated time] a lockstep graph run's pace guessed before one
#: has been measured (about 1.3 on a 2-core machine with the recorder attached).
GRAPH_PACE_GUESS = 1.5


def format_left(seconds: float) -> str:
    """``'~1 min 05 s left'`` (``'~12 s left'``)."""
    seconds = max(0, int(round(seconds)))
    return f'~{seconds // 60} min {seconds % 60:02d} s left' if seconds >= 60 \
        else f'~{seconds} s left'


class ProgressBar:
    """A plain-text progress bar over an ensemble's runs, in-process ones first, then the
    graph runs, filled by the share of the time (spent and estimated) done, with the
    estimate of the time left:
    ``[#####-----] 40/80 in-process, 0/5 graph  conditional #0 graph  31.0/60 s  ~3 min 10 s
    left``. The estimate extrapolates the pace measured so far (a guess,
    `GRAPH_PACE_GUESS`, for graph runs before the first has shown its pace)."""

    def __init__(self, total: int, duration: float, width: int = 30,
                 graph_runs: int = 0) -> None:
        self.total, self.duration, self.width, self.graph_runs = (total, duration, width,
                                                                  graph_runs)
        self.done = 0
        self.graph_done = 0
        self.name = ''
        self._last = 0.0
        self._sim_time = 0.0
        self._started = time.monotonic()
        self._graph_started: float | None = None
        self.tty = sys.stdout.isatty()

    def start(self, name: str) -> None:
        self.name = name
        self._sim_time = 0.0
        if self.done == self.total and self._graph_started is None:
            self._graph_started = time.monotonic()
        self.show(0.0, force=True)

    def seconds_left(self) -> float | None:
        """Estimated wall seconds until every run is done (None: nothing to go by yet)."""
        now = time.monotonic()
        graph_sim_left = (self.graph_runs - self.graph_done) * self.duration - self._sim_time
        if self._graph_started is None:
            if self.done == 0:
                return None
            per_run = (now - self._started) / self.done
            return (self.total - self.done) * per_run + graph_sim_left * GRAPH_PACE_GUESS
        graph_sim_done = self.graph_done * self.duration + self._sim_time
        pace = ((now - self._graph_started) / graph_sim_done if graph_sim_done > 1.0
                else GRAPH_PACE_GUESS)
        return graph_sim_left * pace

    def show(self, sim_time: float, force: bool = False, status: str = '') -> None:
        self._sim_time = sim_time
        now = time.monotonic()
        if not force and now - self._last < (0.2 if self.tty else 5.0):
            return
        self._last = now
        left = self.seconds_left()
        elapsed = now - self._started
        frac = (elapsed / (elapsed + left) if left is not None and elapsed + left > 0
                else (self.done + self.graph_done) / (self.total + self.graph_runs))
        filled = int(round(frac * self.width))
        status = status or (f'{sim_time:6.1f}/{self.duration:g} s'
                            if self._graph_started is not None else '')
        graph = f', {self.graph_done}/{self.graph_runs} graph' if self.graph_runs else ''
        line = (f"[{'#' * filled}{'-' * (self.width - filled)}] {self.done}/{self.total} "
                f'in-process{graph}  {self.name:20s} {status}'
                f"{'  ' + format_left(left) if left is not None else ''}")
        print(line.ljust(79), end='\r' if self.tty else '\n', flush=True)

    def finish_one(self) -> None:
        """An in-process run is done."""
        self.done += 1
        self.show(0.0, force=self.done == self.total or self.tty)
        self._end_line()

    def finish_graph_run(self) -> None:
        self.graph_done += 1
        self._sim_time = 0.0
        self.show(0.0, force=True, status='done')
        self._end_line()

    def _end_line(self) -> None:
        if self.done == self.total and self.graph_done == self.graph_runs and self.tty:
            print(flush=True)
